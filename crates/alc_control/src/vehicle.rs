//! Vehicle model: OpenPilot's linear dynamic single-track ("bicycle") model, the same one its
//! MPC's curvature factor comes from, and the kinematic bicycle of the DRP evaluation as an
//! option.
//!
//! Symbols (SI): `m` mass (kg), `j` yaw inertia (kg·m²), `L` wheelbase, `aF`/`aR` CG to
//! front/rear axle (m), `cF`/`cR` front/rear cornering stiffness (N/rad), `sR` steering ratio
//! (steering-wheel angle / road-wheel angle), `u` longitudinal speed (m/s), `v` lateral speed at
//! the CG (m/s, +left), `r` yaw rate (rad/s, +left), `sa` steering-wheel angle (rad, +left).
//!
//! Dynamic model (OpenPilot `vehicle_model.py`): `[v̇, ṙ] = A(u)·[v, r] + B(u)·sa` with
//! `A = [[-(cF+cR)/(m u), -(cF aF − cR aR)/(m u) − u], [-(cF aF − cR aR)/(j u), -(cF aF² + cR aR²)/(j u)]]`,
//! `B = [cF/(m sR), cF aF/(j sR)]` (no rear steering). Its steady-state curvature is
//! `cf(u)·sa/sR` with `cf(u) = 1/((1 − sf·u²)·L)` and slip factor
//! `sf = m (cF aF − cR aR)/(L² cF cR)`.

use serde::{Deserialize, Serialize};

/// Vehicle parameters. [`VehicleParams::rav4`] is OpenPilot's Toyota RAV4.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct VehicleParams {
    pub name: &'static str,
    pub mass_kg: f64,
    pub wheelbase_m: f64,
    pub center_to_front_m: f64,
    pub steer_ratio: f64,
    pub tire_stiffness_factor: f64,
    /// Steering actuator delay, s.
    pub actuator_delay_s: f64,
    /// Steering-wheel rate limit, rad/s (0.25° per 10 ms).
    pub steer_rate_limit_rps: f64,
    /// MPC steer-rate cost (per car).
    pub steer_rate_cost: f64,
    /// Overall width the lane-departure criterion uses, m.
    pub width_m: f64,
}

impl VehicleParams {
    /// OpenPilot's Toyota RAV4.
    pub fn rav4() -> Self {
        VehicleParams {
            name: "toyota-rav4",
            mass_kg: 1791.6,
            wheelbase_m: 2.65,
            center_to_front_m: 0.44 * 2.65,
            steer_ratio: 16.88,
            tire_stiffness_factor: 0.5533,
            actuator_delay_s: 0.12,
            steer_rate_limit_rps: (0.25f64).to_radians() / 0.01,
            steer_rate_cost: 1.0,
            // The width DRP's lane-departure criterion uses for this car (with mirrors).
            width_m: 2.13,
        }
    }

    pub fn center_to_rear_m(&self) -> f64 {
        self.wheelbase_m - self.center_to_front_m
    }

    /// Front cornering stiffness, scaled from OpenPilot's reference car (Honda Civic).
    pub fn c_front(&self) -> f64 {
        192_150.0 * self.tire_stiffness_factor * (self.mass_kg / 1462.0) * (self.center_to_rear_m() / self.wheelbase_m)
            / (1.62 / 2.70)
    }

    pub fn c_rear(&self) -> f64 {
        202_500.0 * self.tire_stiffness_factor * (self.mass_kg / 1462.0) * (self.center_to_front_m / self.wheelbase_m)
            / (1.08 / 2.70)
    }

    /// Yaw moment of inertia.
    pub fn yaw_inertia(&self) -> f64 {
        2500.0 * self.mass_kg * self.wheelbase_m.powi(2) / (1462.0 * 2.70f64.powi(2))
    }

    pub fn slip_factor(&self) -> f64 {
        let (cf, cr) = (self.c_front(), self.c_rear());
        self.mass_kg * (cf * self.center_to_front_m - cr * self.center_to_rear_m())
            / (self.wheelbase_m.powi(2) * cf * cr)
    }

    /// Curvature per road-wheel angle at speed `u`, 1/m per rad.
    pub fn curvature_factor(&self, u: f64) -> f64 {
        1.0 / (1.0 - self.slip_factor() * u * u) / self.wheelbase_m
    }

    /// Steady-state curvature (1/m) of steering-wheel angle `sa` at speed `u`.
    pub fn steady_curvature(&self, sa: f64, u: f64) -> f64 {
        self.curvature_factor(u) * sa / self.steer_ratio
    }

    /// Steering-wheel angle that holds curvature `kappa` at speed `u`.
    pub fn steady_steer(&self, kappa: f64, u: f64) -> f64 {
        kappa * self.steer_ratio / self.curvature_factor(u)
    }
}

/// Which plant the closed loop integrates.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(rename_all = "kebab-case")]
pub enum PlantModel {
    /// OpenPilot's dynamic single-track model (default): plant and MPC agree.
    #[default]
    DynamicBicycle,
    /// The DRP evaluation's kinematic bicycle `ψ̇ = u/L·tan(δ)`.
    KinematicBicycle,
}

impl PlantModel {
    pub fn name(self) -> &'static str {
        match self {
            PlantModel::DynamicBicycle => "dynamic-bicycle",
            PlantModel::KinematicBicycle => "kinematic-bicycle",
        }
    }
}

/// The plant's state: world pose of the CG and its lateral motion.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct PlantState {
    pub x_m: f64,
    pub y_m: f64,
    pub yaw_rad: f64,
    /// Lateral speed at the CG, body frame, m/s (+left).
    pub v_lat_mps: f64,
    pub yaw_rate_rps: f64,
}

impl PlantState {
    /// The state of a car at world pose `(x_m, y_m, yaw_rad)` in a steady turn at `yaw_rate_rps`
    /// with the steering-wheel angle `sa_rad` at speed `u_mps`: the lateral speed that makes
    /// the dynamic model's `v̇ = 0` (0 for the kinematic plant, or below 1 m/s).
    pub fn steady(
        params: &VehicleParams,
        model: PlantModel,
        (x_m, y_m, yaw_rad): (f64, f64, f64),
        u_mps: f64,
        yaw_rate_rps: f64,
        sa_rad: f64,
    ) -> PlantState {
        let p = params;
        let u = u_mps.max(0.1);
        let (cf, cr, af, ar, m) = (p.c_front(), p.c_rear(), p.center_to_front_m, p.center_to_rear_m(), p.mass_kg);
        let v_lat_mps = if model == PlantModel::DynamicBicycle && u > MIN_DYNAMIC_SPEED_MPS {
            -((-(cf * af - cr * ar) / (m * u) - u) * yaw_rate_rps + cf / m / p.steer_ratio * sa_rad)
                / (-(cf + cr) / (m * u))
        } else {
            0.0
        };
        PlantState { x_m, y_m, yaw_rad, v_lat_mps, yaw_rate_rps }
    }
}

/// Below this speed the dynamic model's `1/u` terms are not used (kinematic instead).
const MIN_DYNAMIC_SPEED_MPS: f64 = 1.0;

/// The vehicle as the closed loop integrates it (RK4).
#[derive(Debug, Clone)]
pub struct Plant {
    pub params: VehicleParams,
    pub model: PlantModel,
    pub state: PlantState,
}

impl Plant {
    pub fn new(params: VehicleParams, model: PlantModel, state: PlantState) -> Self {
        Plant { params, model, state }
    }

    fn derivative(&self, s: &[f64; 5], sa: f64, u: f64) -> [f64; 5] {
        let p = &self.params;
        let [_, _, yaw, v, r] = *s;
        let (sin, cos) = yaw.sin_cos();
        match self.model {
            PlantModel::DynamicBicycle if u >= MIN_DYNAMIC_SPEED_MPS => {
                let (cf, cr, af, ar, m, j) =
                    (p.c_front(), p.c_rear(), p.center_to_front_m, p.center_to_rear_m(), p.mass_kg, p.yaw_inertia());
                let dv =
                    -(cf + cr) / (m * u) * v + (-(cf * af - cr * ar) / (m * u) - u) * r + cf / m / p.steer_ratio * sa;
                let dr = -(cf * af - cr * ar) / (j * u) * v - (cf * af * af + cr * ar * ar) / (j * u) * r
                    + cf * af / j / p.steer_ratio * sa;
                [u * cos - v * sin, u * sin + v * cos, r, dv, dr]
            }
            _ => {
                // Kinematic: no lateral slip, yaw rate from the road-wheel angle.
                let r_kin = u / p.wheelbase_m * (sa / p.steer_ratio).tan();
                [u * cos, u * sin, r_kin, 0.0, 0.0]
            }
        }
    }

    /// Advances `dt_s` with steering-wheel angle `sa_rad` and speed `u_mps` held (RK4).
    pub fn step(&mut self, sa_rad: f64, u_mps: f64, dt_s: f64) {
        let s = &self.state;
        let y0 = [s.x_m, s.y_m, s.yaw_rad, s.v_lat_mps, s.yaw_rate_rps];
        let add = |a: &[f64; 5], k: &[f64; 5], h: f64| std::array::from_fn::<f64, 5, _>(|i| a[i] + h * k[i]);
        let k1 = self.derivative(&y0, sa_rad, u_mps);
        let k2 = self.derivative(&add(&y0, &k1, dt_s / 2.0), sa_rad, u_mps);
        let k3 = self.derivative(&add(&y0, &k2, dt_s / 2.0), sa_rad, u_mps);
        let k4 = self.derivative(&add(&y0, &k3, dt_s), sa_rad, u_mps);
        let y: [f64; 5] = std::array::from_fn(|i| y0[i] + dt_s / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]));
        let yaw_rate = if self.model == PlantModel::KinematicBicycle || u_mps < MIN_DYNAMIC_SPEED_MPS {
            u_mps / self.params.wheelbase_m * (sa_rad / self.params.steer_ratio).tan()
        } else {
            y[4]
        };
        let v_lat =
            if self.model == PlantModel::KinematicBicycle || u_mps < MIN_DYNAMIC_SPEED_MPS { 0.0 } else { y[3] };
        self.state = PlantState { x_m: y[0], y_m: y[1], yaw_rad: y[2], v_lat_mps: v_lat, yaw_rate_rps: yaw_rate };
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rav4_derived_parameters() {
        let p = VehicleParams::rav4();
        let (af, ar) = (p.center_to_front_m, p.center_to_rear_m());
        assert!((af - 1.166).abs() < 1e-9 && (ar - 1.484).abs() < 1e-9);
        let cf = 192_150.0 * 0.5533 * (1791.6 / 1462.0) * (1.484 / 2.65) / (1.62 / 2.70);
        assert!((p.c_front() - cf).abs() < 1e-6);
        // Understeer: slip factor negative, curvature factor falls with speed.
        assert!(p.slip_factor() < 0.0);
        assert!(p.curvature_factor(30.0) < p.curvature_factor(10.0));
        assert!((p.curvature_factor(0.0) - 1.0 / 2.65).abs() < 1e-12);
    }

    #[test]
    fn dynamic_plant_reaches_the_curvature_the_mpc_assumes() {
        let p = VehicleParams::rav4();
        for u in [20.0, 29.0, 35.0] {
            let sa = 0.05;
            let mut plant = Plant::new(p, PlantModel::DynamicBicycle, PlantState::default());
            for _ in 0..1000 {
                plant.step(sa, u, 0.01);
            }
            let kappa = plant.state.yaw_rate_rps / u;
            let expect = p.steady_curvature(sa, u);
            assert!((kappa - expect).abs() / expect < 1e-3, "u={u}: {kappa} vs {expect}");
        }
    }

    #[test]
    fn a_steady_turn_starts_in_equilibrium() {
        let p = VehicleParams::rav4();
        let (u, kappa) = (25.0, 1.0 / 800.0);
        let sa = p.steady_steer(kappa, u);
        let start = PlantState::steady(&p, PlantModel::DynamicBicycle, (0.0, 0.0, 0.0), u, u * kappa, sa);
        let mut plant = Plant::new(p, PlantModel::DynamicBicycle, start);
        plant.step(sa, u, 0.01);
        assert!(
            (plant.state.v_lat_mps - start.v_lat_mps).abs() < 1e-9
                && (plant.state.yaw_rate_rps - start.yaw_rate_rps).abs() < 1e-9,
            "{:?} vs {start:?}",
            plant.state
        );
        assert_eq!(
            PlantState::steady(&p, PlantModel::KinematicBicycle, (0.0, 0.0, 0.0), u, u * kappa, sa).v_lat_mps,
            0.0
        );
    }

    #[test]
    fn kinematic_plant_turns_at_one_over_l() {
        let p = VehicleParams::rav4();
        let mut plant = Plant::new(p, PlantModel::KinematicBicycle, PlantState::default());
        plant.step(0.1, 25.0, 0.01);
        let expect = 25.0 / 2.65 * (0.1f64 / 16.88).tan();
        assert!((plant.state.yaw_rate_rps - expect).abs() < 1e-12);
        // Straight at zero steer.
        let mut straight = Plant::new(p, PlantModel::DynamicBicycle, PlantState::default());
        for _ in 0..100 {
            straight.step(0.0, 30.0, 0.01);
        }
        assert!((straight.state.x_m - 30.0).abs() < 1e-9 && straight.state.y_m.abs() < 1e-12);
    }
}
