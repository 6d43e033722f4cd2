//! The rigid reference model coupled with the flexible subsystem: one nonlinear function
//! `x_dot = f(x, u)` with `x = [rigid states, eta, eta_dot, lag1, lag2]` (the flexible part only
//! at the dynamic level) and `u` the [`Controls`]. Trim, linearization and the standalone time
//! simulation all use it.

use nalgebra::DVector;

use crate::atmosphere::{Air, G0_M_S2};
use crate::flex::{FlexError, FlexStateSpace, FlowCondition, Level, Loads, RigidInputs};
use crate::model::AircraftModel;
use crate::reference::rigid::{self, Controls, RigidState, ThrustCoupling};

/// One configuration with its dampings, at one modelling level.
#[derive(Debug, Clone)]
pub struct CoupledModel<'a> {
    pub model: &'a AircraftModel,
    pub zeta: Vec<f64>,
    pub level: Level,
    pub thrust: ThrustCoupling,
    pub altitude: Altitude,
}

/// What the altitude state is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Altitude {
    /// The paper's H: on its flat Earth with constant gravity the geopotential altitude is the
    /// height itself, and the standard atmosphere is read at it (rho(10000 m) = 0.41271).
    #[default]
    Geopotential,
    /// JSBSim's: the geometric height above its planet, the air read at the geopotential altitude
    /// of that height on the real Earth (the US 1976 r0), whose density gradient per metre is
    /// 0.3 % smaller at the paper's altitude. What a replay of a JSBSim run needs.
    Geometric,
}

/// Everything one evaluation of `f` yields.
#[derive(Debug, Clone)]
pub struct Evaluation {
    pub x_dot: DVector<f64>,
    pub loads: Loads,
    /// eta: the state at the dynamic level, the static equilibrium at the quasi-static level.
    pub eta: DVector<f64>,
    pub alpha_dot: f64,
    pub beta_dot: f64,
    /// Every force but gravity (aerodynamics with the flexible increments, and thrust along
    /// body x), in body axes, N: what an accelerometer at the cg measures, times the mass.
    pub body_force_n: [f64; 3],
    /// The normal load factor as JSBSim's `accelerations/Nz` defines it: `-body_force_n[2] / (m g0)`.
    /// Along body z, not the lift axis: cos(theta) in level flight (body-axis thrust), not 1.
    pub nz: f64,
    /// The lateral load factor, JSBSim's `accelerations/Ny`: `body_force_n[1] / (m g0)`, positive
    /// to the right.
    pub ny: f64,
}

impl<'a> CoupledModel<'a> {
    /// The reference model as a JSBSim run needs it: thrust along body x in every equation (JSBSim
    /// is a full 6-DOF model: thrust enters the alpha equation there), and the geometric altitude
    /// JSBSim flies, the air at its geopotential altitude.
    pub fn as_jsbsim_flies(model: &'a AircraftModel, zeta: Vec<f64>, level: Level) -> Result<Self, FlexError> {
        let mut coupled = CoupledModel::new(model, zeta, level)?;
        coupled.thrust = ThrustCoupling::BodyAxis;
        coupled.altitude = Altitude::Geometric;
        Ok(coupled)
    }

    pub fn new(model: &'a AircraftModel, zeta: Vec<f64>, level: Level) -> Result<Self, FlexError> {
        crate::flex::check_damping(model, &zeta)?;
        Ok(CoupledModel { model, zeta, level, thrust: ThrustCoupling::Paper, altitude: Altitude::Geopotential })
    }

    pub fn n_flex_states(&self) -> usize {
        if self.level == Level::Dynamic { 4 * self.model.n_modes() } else { 0 }
    }

    pub fn n_states(&self) -> usize {
        RigidState::LEN + self.n_flex_states()
    }

    /// State names with units: the rigid states, then eta_i, eta_dot_i, lag1_i, lag2_i.
    pub fn state_names(&self) -> Vec<(String, String)> {
        let mut names: Vec<(String, String)> =
            RigidState::NAMES.iter().map(|(n, u)| (n.to_string(), u.to_string())).collect();
        if self.level == Level::Dynamic {
            for (prefix, unit) in [("eta", "1"), ("eta_dot", "1/s"), ("lag1_", "1"), ("lag2_", "1")] {
                names.extend((1..=self.model.n_modes()).map(|i| (format!("{prefix}{i}"), unit.to_string())));
            }
        }
        names
    }

    /// The full state from a rigid state and the flexible part (empty unless dynamic).
    pub fn state(&self, rigid: &RigidState, flex: &DVector<f64>) -> DVector<f64> {
        let mut x = DVector::zeros(self.n_states());
        x.rows_mut(0, RigidState::LEN).copy_from_slice(&rigid.to_array());
        if self.level == Level::Dynamic {
            x.rows_mut(RigidState::LEN, flex.len()).copy_from(flex);
        }
        x
    }

    /// Where the air is for a rigid state: an error once the state leaves the physical range
    /// the flexible model is defined over (as a daemon would refuse it).
    pub fn flow(&self, rigid: &RigidState) -> Result<FlowCondition, FlexError> {
        let air = match self.altitude {
            Altitude::Geopotential => Air::at(rigid.h_m),
            Altitude::Geometric => Air::at_geometric(rigid.h_m),
        };
        Ok(FlowCondition::new(rigid.v_m_s, air.density_kg_m3)?)
    }

    pub fn flex_inputs(rigid: &RigidState, controls: &Controls) -> Result<RigidInputs, FlexError> {
        let rates = [rigid.p_rad_s, rigid.q_rad_s, rigid.r_rad_s];
        Ok(RigidInputs::new(rigid.alpha_rad, rigid.beta_rad, rates, controls.surfaces)?)
    }

    /// `f(x, u)` with the implicit alpha_dot and beta_dot of Eq 65 solved exactly.
    pub fn evaluate(&self, x: &DVector<f64>, controls: &Controls) -> Result<Evaluation, FlexError> {
        let rigid = RigidState::from_slice(x.as_slice());
        let flow = self.flow(&rigid)?;
        let u = Self::flex_inputs(&rigid, controls)?.to_vector();
        let nm = self.model.n_modes();
        let (loads, eta, flex_dot) = match self.level {
            Level::Rigid => (Loads::default(), DVector::zeros(nm), DVector::zeros(0)),
            Level::QuasiStatic => {
                let space = FlexStateSpace::new(self.model, &self.zeta, flow)?;
                let y = &space.static_loads * &u;
                (Loads::from_slice(y.as_slice()), &space.static_gain * &u, DVector::zeros(0))
            }
            Level::Dynamic => {
                let space = FlexStateSpace::new(self.model, &self.zeta, flow)?;
                let xf = x.rows(RigidState::LEN, 4 * nm).into_owned();
                let y = &space.c * &xf + &space.d * &u;
                (Loads::from_slice(y.as_slice()), xf.rows(0, nm).into_owned(), &space.a * &xf + &space.b * &u)
            }
        };
        let (t, mt) = rigid::thrust(self.model, controls.throttle, flow.density_kg_m3());
        let qd = flow.dynamic_pressure_pa();
        let aero_at =
            |ad: f64, bd: f64| rigid::rigid_aero(self.model, &rigid, ad, bd, &controls.surfaces, qd).plus(&loads);
        let rigid_dot = |ad: f64, bd: f64| rigid::derivatives(self.model, &rigid, &aero_at(ad, bd), t, mt, self.thrust);
        // The forces are affine in (alpha_dot, beta_dot), so three evaluations give the
        // fixed point alpha_dot = f_alpha(alpha_dot, beta_dot), beta_dot = f_beta(...) exactly.
        let f0 = rigid_dot(0.0, 0.0);
        let fa = rigid_dot(1.0, 0.0);
        let fb = rigid_dot(0.0, 1.0);
        let m = nalgebra::Matrix2::new(
            1.0 - (fa.alpha_rad - f0.alpha_rad),
            -(fb.alpha_rad - f0.alpha_rad),
            -(fa.beta_rad - f0.beta_rad),
            1.0 - (fb.beta_rad - f0.beta_rad),
        );
        let rhs = nalgebra::Vector2::new(f0.alpha_rad, f0.beta_rad);
        let sol = m.lu().solve(&rhs).ok_or(FlexError::SingularFlowAngleRates {
            speed_m_s: flow.speed_m_s(),
            density_kg_m3: flow.density_kg_m3(),
        })?;
        let (alpha_dot, beta_dot) = (sol[0], sol[1]);
        let aero = aero_at(alpha_dot, beta_dot);
        let rd = rigid::derivatives(self.model, &rigid, &aero, t, mt, self.thrust);
        // Thrust along body x under either coupling: the paper's leaves its alpha-equation term
        // out of the equations of motion, not out of the force (it has no body-z part anyway).
        let mut body_force_n = aero.body_force_n(rigid.alpha_rad, rigid.beta_rad);
        body_force_n[0] += t;
        let weight_n = self.model.mass.mass_kg * G0_M_S2;
        let (nz, ny) = (-body_force_n[2] / weight_n, body_force_n[1] / weight_n);

        let mut x_dot = DVector::zeros(self.n_states());
        x_dot.rows_mut(0, RigidState::LEN).copy_from_slice(&rd.to_array());
        if self.level == Level::Dynamic {
            x_dot.rows_mut(RigidState::LEN, flex_dot.len()).copy_from(&flex_dot);
        }
        Ok(Evaluation { x_dot, loads, eta, alpha_dot, beta_dot, body_force_n, nz, ny })
    }

    /// A standalone time simulation by classical RK4 with a fixed step (1 ms resolves the
    /// fastest lag root of every configuration); `controls(t)` is sampled at each stage.
    pub fn simulate(
        &self,
        x0: &DVector<f64>,
        controls: impl Fn(f64) -> Controls,
        dt_s: f64,
        duration_s: f64,
        mut record: impl FnMut(f64, &DVector<f64>, &Evaluation),
    ) -> Result<DVector<f64>, FlexError> {
        if !(dt_s.is_finite() && dt_s > 0.0) {
            return Err(FlexError::BadTimeStep(dt_s));
        }
        let steps = (duration_s / dt_s).round() as usize;
        let mut x = x0.clone();
        for k in 0..=steps {
            let t = k as f64 * dt_s;
            let e1 = self.evaluate(&x, &controls(t))?;
            record(t, &x, &e1);
            if k == steps {
                break;
            }
            let k1 = e1.x_dot;
            let k2 = self.evaluate(&(&x + &k1 * (dt_s / 2.0)), &controls(t + dt_s / 2.0))?.x_dot;
            let k3 = self.evaluate(&(&x + &k2 * (dt_s / 2.0)), &controls(t + dt_s / 2.0))?.x_dot;
            let k4 = self.evaluate(&(&x + &k3 * dt_s), &controls(t + dt_s))?.x_dot;
            x += (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (dt_s / 6.0);
        }
        Ok(x)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

    fn conf(name: &str) -> AircraftModel {
        AircraftModel::load_named(&Path::new(env!("CARGO_MANIFEST_DIR")).join("aircraft"), name).unwrap()
    }

    #[test]
    fn flexibility_reaches_the_rigid_body_only_through_the_load_tables() {
        let mut m = conf("conf1");
        for l in m.loads.iter_mut() {
            l.fill(0.0);
        }
        let rigid = RigidState {
            v_m_s: 224.6,
            alpha_rad: 0.02,
            q_rad_s: 0.01,
            p_rad_s: 0.02,
            h_m: 10_000.0,
            ..Default::default()
        };
        let controls = Controls { throttle: 0.3, surfaces: crate::flex::Surfaces::elevators(0.01) };
        let r = CoupledModel::new(&m, m.damping_stable.clone(), Level::Rigid).unwrap();
        let d = CoupledModel::new(&m, m.damping_stable.clone(), Level::Dynamic).unwrap();
        let er = r.evaluate(&r.state(&rigid, &DVector::zeros(0)), &controls).unwrap();
        let ed = d.evaluate(&d.state(&rigid, &DVector::from_element(32, 0.1)), &controls).unwrap();
        assert_eq!(er.x_dot, ed.x_dot.rows(0, 10).into_owned());
        assert!(ed.x_dot.rows(10, 32).amax() > 0.0);
    }

    /// JSBSim's Nz is along body z: in level flight the forces other than gravity sum to m g0
    /// straight up, which body z sees as m g0 cos(theta), so nz = 1 only at theta = 0. Exactly so
    /// under the body-axis thrust (JSBSim's, and replay's); the paper's alpha equation lacks the
    /// thrust's part and balances a slightly different lift.
    #[test]
    fn in_trimmed_level_flight_the_forces_balance_the_weight_and_nz_is_cos_theta() {
        for name in ["conf1", "conf3"] {
            let m = conf(name);
            for level in [Level::Rigid, Level::QuasiStatic, Level::Dynamic] {
                let mut c = CoupledModel::new(&m, m.damping_stable.clone(), level).unwrap();
                c.thrust = ThrustCoupling::BodyAxis;
                let t = crate::reference::analysis::trim_at_paper_condition(&c).unwrap();
                let e = c.evaluate(&t.state, &t.controls).unwrap();
                let theta = t.rigid.theta_rad;
                assert!(theta > 1e-3, "{name} {level:?}: theta {theta} would not tell cos(theta) from 1");
                assert!(
                    (e.nz - theta.cos()).abs() < 1e-9,
                    "{name} {level:?}: nz {} against cos(theta) {}",
                    e.nz,
                    theta.cos()
                );
                let w = m.mass.mass_kg * G0_M_S2;
                let weight = [w * theta.sin(), 0.0, -w * theta.cos()];
                for (f, g) in e.body_force_n.iter().zip(weight) {
                    assert!(
                        (f - g).abs() < 1e-9 * w,
                        "{name} {level:?}: body force {:?} against the weight's {weight:?}",
                        e.body_force_n
                    );
                }
            }
        }
    }

    #[test]
    fn alpha_dot_is_consistent_with_the_state_derivative() {
        let m = conf("conf2");
        let c = CoupledModel::new(&m, m.damping_stable.clone(), Level::Dynamic).unwrap();
        let rigid = RigidState {
            v_m_s: 220.0,
            alpha_rad: 0.05,
            beta_rad: 0.02,
            p_rad_s: 0.1,
            q_rad_s: 0.03,
            r_rad_s: -0.02,
            theta_rad: 0.03,
            h_m: 10_000.0,
            ..Default::default()
        };
        let e = c
            .evaluate(
                &c.state(&rigid, &DVector::from_element(36, 0.01)),
                &Controls { throttle: 0.4, ..Default::default() },
            )
            .unwrap();
        assert!((e.alpha_dot - e.x_dot[1]).abs() < 1e-12 && (e.beta_dot - e.x_dot[2]).abs() < 1e-12);
    }
}
