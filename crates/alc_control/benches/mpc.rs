//! MPC µs per step on a closed loop along a straight road with an initial offset.
//! `cargo bench -p alc_control --bench mpc`

use alc_control::{LateralMpc, MpcInput, MpcMode, MpcState, MpcWeights, VehicleParams};
use alc_core::Cubic;
use std::time::Instant;

fn main() {
    let car = VehicleParams::rav4();
    for (name, mode) in [("rti", MpcMode::Rti), ("converge", MpcMode::Converge { max_iter: 10, tol: 1e-6 })] {
        let mut mpc = LateralMpc::new(MpcWeights::default(), mode);
        let mut times = Vec::new();
        let mut qp_its = 0u64;
        for i in 0..4000 {
            let offset = 0.5 * (i as f64 * 0.01).sin();
            let input = MpcInput {
                d_poly: Cubic([1e-7, -1e-5 * offset, 0.001, -offset]),
                l_poly: Cubic::constant(1.8 - offset),
                r_poly: Cubic::constant(-1.8 - offset),
                l_prob: 0.9,
                r_prob: 0.9,
                lane_width_m: 3.6,
                speed_mps: 29.0,
                curvature_factor: car.curvature_factor(29.0),
                x0: MpcState { x: 29.0 * 0.12, ..Default::default() },
            };
            let t = Instant::now();
            let sol = mpc.solve(&input);
            times.push(t.elapsed().as_secs_f64() * 1e6);
            assert!(sol.status.is_ok());
            qp_its += u64::from(sol.qp_iterations);
        }
        times.sort_by(f64::total_cmp);
        let pct = |p: f64| times[((times.len() - 1) as f64 * p) as usize];
        println!(
            "mpc {name:8}: median {:7.1} us  p99 {:7.1} us  max {:7.1} us per step ({} steps, {:.1} interior-point iterations per step)",
            pct(0.5),
            pct(0.99),
            times[times.len() - 1],
            times.len(),
            qp_its as f64 / times.len() as f64
        );
    }
}
