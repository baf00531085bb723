//! A test-only pipeline, registered exactly as CONTRIBUTING.md's recipe says: this module and one
//! line in [`crate::pipeline::DEFS`]. It is the paper's method with a 3-frame state cache; the
//! tests check that the registry alone makes it a pipeline like the others (by name, in the
//! variants, serialised by name, described from its stack, driven by the engine).

use crate::pipeline::{PipelineDef, Role, StackKind};
use alc_plan::{FrameSourceMode, MitigationConfig};

/// The registry entry.
pub(crate) const DEF: PipelineDef = PipelineDef {
    name: "test-probe",
    role: Role::BeyondPaper,
    what: "test only: the paper's method with a 3-frame state cache",
    stack: |m| StackKind::Mitigated {
        config: MitigationConfig { source: FrameSourceMode::Cache { size: 3, reproject: true }, ..*m },
    },
};

#[cfg(test)]
mod tests {
    use crate::{Engine, LoopConfig, Pipeline, Start};
    use alc_control::{PlantState, VehicleParams};
    use alc_core::{LaneLine, LanePerception, TimeNs};
    use alc_plan::MitigationConfig;

    #[test]
    fn a_pipeline_registered_by_the_recipe_is_one_like_the_others() {
        let p = Pipeline::from_name("test-probe").expect("registered by its one line");
        assert!(Pipeline::variants().any(|v| v == p), "a variant");
        assert!(p.role().mitigates());
        assert_eq!(serde_json::to_string(&p).expect("serialises"), "\"test-probe\"");
        assert_eq!(serde_json::from_str::<Pipeline>("\"test-probe\"").expect("parses"), p);
        let d = p.describe(&MitigationConfig::paper());
        assert!(d.starts_with("beyond the paper: 3-frame state cache (re-projected)"), "{d}");
        // The engine drives its stack.
        let line = |y: f32| LaneLine { y_m: vec![y; 60], std_m: vec![0.1; 60], prob: 0.2, model_std_m: vec![] };
        let low = LanePerception {
            x_m: (0..60).map(|i| i as f32 * 2.0).collect(),
            left: line(1.8),
            right: line(-1.8),
            path: line(0.0),
            ..Default::default()
        };
        let start = Start { state: PlantState::default(), steer_angle_rad: 0.0, speed_mps: 25.0 };
        let mut e =
            Engine::new(&p.stack(&MitigationConfig::paper()), VehicleParams::rav4(), LoopConfig::default(), start);
        let s = e.step(TimeNs(0), Some(&low), &|_| 25.0);
        assert!(s.decision.low_confidence, "its mitigation engages on a low-confidence frame");
    }
}
