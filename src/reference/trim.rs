//! Straight and level trim as in the paper's Table 10: wings level, no sideslip, theta = alpha,
//! both elevators together (dei = deo), symmetric ailerons neutral; Newton on alpha, throttle and
//! elevator, with the flexible modes at their static aeroelastic equilibrium.

use nalgebra::{DVector, Matrix3, Vector3};

use crate::flex::{FlexError, FlexStateSpace, InputOutOfRange, Level, Surfaces};
use crate::reference::coupled::CoupledModel;
use crate::reference::rigid::{Controls, RigidState};

#[derive(Debug, thiserror::Error)]
pub enum TrimError {
    #[error(
        "trim did not converge after {iterations} iterations: residual |(V_dot, alpha_dot, q_dot)| = {residual:.3e} at \
            alpha = {alpha_deg:.4} deg, throttle = {throttle:.4}, elevator = {elevator_deg:.4} deg"
    )]
    NotConverged { iterations: usize, residual: f64, alpha_deg: f64, throttle: f64, elevator_deg: f64 },
    #[error(
        "trim did not converge to a level flight: the iteration settled at alpha = {alpha_deg:.4} deg, beyond +-90 deg \
            (throttle {throttle:.4}, elevator {elevator_deg:.4} deg): is V far below what the aircraft can fly?"
    )]
    Unphysical { alpha_deg: f64, throttle: f64, elevator_deg: f64 },
    #[error(
        "trim did not converge: after {iterations} iterations it reached alpha = {alpha_deg:.4} deg, throttle = \
            {throttle:.4}, elevator = {elevator_deg:.4} deg, where {outside}: is V far below what the aircraft can fly?"
    )]
    LeftRange { iterations: usize, alpha_deg: f64, throttle: f64, elevator_deg: f64, outside: InputOutOfRange },
    #[error("trim failed: {0}")]
    Model(#[from] FlexError),
}

/// A trimmed flight condition.
#[derive(Debug, Clone)]
pub struct Trim {
    pub rigid: RigidState,
    pub controls: Controls,
    /// The static aeroelastic equilibrium (zero at the rigid level).
    pub eta: DVector<f64>,
    /// The full state of the coupled model at this level (rigid, then flexible if dynamic).
    pub state: DVector<f64>,
    pub iterations: usize,
    pub residual: f64,
}

impl Trim {
    pub fn elevator_rad(&self) -> f64 {
        self.controls.surfaces.dei_rad
    }
}

const MAX_ITERATIONS: usize = 50;
const TOLERANCE: f64 = 1e-12;

/// Trims `coupled` in straight level flight at `speed_m_s` and `altitude_m`.
pub fn trim_level(coupled: &CoupledModel, speed_m_s: f64, altitude_m: f64) -> Result<Trim, TrimError> {
    // The equilibrium has eta_dot = lag = 0, where the dynamic model's rigid derivatives are
    // the quasi-static model's: trim that one, then lay the flexible state out.
    let level = if coupled.level == Level::Rigid { Level::Rigid } else { Level::QuasiStatic };
    let statics = CoupledModel { level, ..coupled.clone() };
    let setup = |z: &Vector3<f64>| {
        let rigid =
            RigidState { v_m_s: speed_m_s, alpha_rad: z[0], theta_rad: z[0], h_m: altitude_m, ..Default::default() };
        let controls = Controls { surfaces: Surfaces::elevators(z[2]), throttle: z[1] };
        (rigid, controls)
    };
    let mut iterations = 0;
    // Far from any level flight an iterate can leave the range the model is defined over: that
    // is where the iteration got to, not a failure of the model.
    let residual = |z: &Vector3<f64>, iterations: usize| -> Result<Vector3<f64>, TrimError> {
        let (rigid, controls) = setup(z);
        match statics.evaluate(&statics.state(&rigid, &DVector::zeros(0)), &controls) {
            Ok(e) => Ok(Vector3::new(e.x_dot[0], e.x_dot[1], e.x_dot[4])),
            Err(FlexError::OutOfRange(outside)) => Err(TrimError::LeftRange {
                iterations,
                alpha_deg: z[0].to_degrees(),
                throttle: z[1],
                elevator_deg: z[2].to_degrees(),
                outside,
            }),
            Err(e) => Err(e.into()),
        }
    };

    let mut z = Vector3::new(0.02, 0.4, 0.0);
    let mut r = residual(&z, iterations)?;
    while r.norm() > TOLERANCE {
        if iterations == MAX_ITERATIONS {
            return Err(not_converged(iterations, r.norm(), &z));
        }
        let mut jac = Matrix3::zeros();
        for j in 0..3 {
            let h = 1e-7;
            let (mut zp, mut zm) = (z, z);
            zp[j] += h;
            zm[j] -= h;
            jac.set_column(j, &((residual(&zp, iterations)? - residual(&zm, iterations)?) / (2.0 * h)));
        }
        let step = jac.lu().solve(&(-r)).ok_or_else(|| not_converged(iterations, r.norm(), &z))?;
        z += step;
        iterations += 1;
        r = residual(&z, iterations)?;
    }

    // Angles repeat: far from any level flight Newton can land on an alpha of thousands of
    // radians whose sine and cosine balance the forces.
    if z[0].abs() >= std::f64::consts::FRAC_PI_2 {
        return Err(TrimError::Unphysical {
            alpha_deg: z[0].to_degrees(),
            throttle: z[1],
            elevator_deg: z[2].to_degrees(),
        });
    }
    let (rigid, controls) = setup(&z);
    let flow = coupled.flow(&rigid)?;
    let (eta, flex) = match coupled.level {
        Level::Rigid => (DVector::zeros(coupled.model.n_modes()), DVector::zeros(0)),
        level => {
            let space = FlexStateSpace::new(coupled.model, &coupled.zeta, flow)?;
            let xf = space.equilibrium_state(&CoupledModel::flex_inputs(&rigid, &controls)?.to_vector());
            let eta = xf.rows(0, coupled.model.n_modes()).into_owned();
            (eta, if level == Level::Dynamic { xf } else { DVector::zeros(0) })
        }
    };
    Ok(Trim { rigid, controls, eta, state: coupled.state(&rigid, &flex), iterations, residual: r.norm() })
}

fn not_converged(iterations: usize, residual: f64, z: &Vector3<f64>) -> TrimError {
    TrimError::NotConverged {
        iterations,
        residual,
        alpha_deg: z[0].to_degrees(),
        throttle: z[1],
        elevator_deg: z[2].to_degrees(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::AircraftModel;
    use std::path::Path;

    #[test]
    fn the_trimmed_dynamic_state_is_an_equilibrium() {
        let m = AircraftModel::load_named(&Path::new(env!("CARGO_MANIFEST_DIR")).join("aircraft"), "conf3").unwrap();
        let c = CoupledModel::new(&m, m.damping_stable.clone(), Level::Dynamic).unwrap();
        let t = trim_level(&c, 224.6, 10_000.0).unwrap();
        let e = c.evaluate(&t.state, &t.controls).unwrap();
        assert!(e.x_dot.amax() < 1e-9, "{}", e.x_dot);
    }

    #[test]
    fn an_impossible_trim_says_how_far_it_got() {
        let m = AircraftModel::load_named(&Path::new(env!("CARGO_MANIFEST_DIR")).join("aircraft"), "conf1").unwrap();
        let c = CoupledModel::new(&m, m.damping_stable.clone(), Level::Rigid).unwrap();
        // 1 m/s is far below the stall of a linear lift curve that never stalls: the Newton
        // iteration either fails or lands on an absurd alpha, and says so.
        let err = trim_level(&c, 1.0, 10_000.0).unwrap_err().to_string();
        assert!(err.contains("did not converge") && err.contains("alpha ="), "{err}");
    }
}
