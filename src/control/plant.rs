//! The design model: the linear model at trim, sampled at the frame rate as the lockstep frame
//! sees it, with the chosen surfaces' actuators in front of it.
//!
//! The frame (docs/control.md, The loop): the law reads frame k's state and returns command u_k;
//! JSBSim's next step runs the actuator (`a_(k+1) = ca (u_k + u_(k-1)) + cb a_k`, its bilinear
//! lag) and evaluates the forces with a_(k+1); the flexible state moves with the surfaces linear
//! between frames. So the plant is sampled with a triangle hold on the actuator output:
//! `x_(k+1) = Phi x_k + G0 a_k + G1 a_(k+1)`. The state is `[x; a; u_prev]`, the input `u_k`.

use nalgebra::DMatrix;

use crate::control::actuator::Actuators;
use crate::reference::linear::{LinearModel, Signal};

/// States of the linear model the design leaves out: their poles are the trivial zeros (psi) and
/// the height mode (h, the density gradient: -0.001 1/s), which no law should hold.
pub const LEFT_OUT: [&str; 2] = ["psi", "h"];

/// The surfaces that move symmetrically (Table 5): a law of these alone acts on the symmetric
/// half of the aircraft only (Table 9: the halves never couple at trim).
pub const SYMMETRIC_SURFACES: [&str; 4] = ["dei", "deo", "dasi", "daso"];
const LONGITUDINAL: [&str; 4] = ["V", "alpha", "q", "theta"];
const LATERAL: [&str; 4] = ["beta", "p", "r", "phi"];

/// The mode (from 1) a flexible state belongs to: eta3, eta_dot3, lag1_3, lag2_3 are mode 3's.
fn mode_of(state: &str) -> Option<usize> {
    let k = state
        .strip_prefix("eta_dot")
        .or_else(|| state.strip_prefix("eta"))
        .or_else(|| state.strip_prefix("lag1_"))
        .or_else(|| state.strip_prefix("lag2_"))?;
    k.parse().ok()
}

/// `z_(k+1) = a z_k + b u_k` with `z = [x; a; u_prev]`.
#[derive(Debug, Clone)]
pub struct DesignPlant {
    pub states: Vec<Signal>,
    /// The surfaces the law commands, in its output order.
    pub surfaces: Vec<String>,
    pub dt_s: f64,
    pub a: DMatrix<f64>,
    pub b: DMatrix<f64>,
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PlantError {
    #[error("{0:?} is not a surface of the linear model; the surfaces are dei, deo, dasi, daso, daai, daao, drl, dru")]
    UnknownSurface(String),
    #[error("{0} is named twice in --surfaces")]
    Repeated(String),
    #[error("no surface to command: name at least one in --surfaces")]
    NoSurface,
    #[error("the frame time {0} s is not a positive number")]
    BadDt(f64),
}

impl DesignPlant {
    /// `lin` without [`LEFT_OUT`], sampled at `dt_s`, with the actuators of `surfaces`. When the
    /// surfaces are all symmetric (or all anti-symmetric) the plant is that half alone: its
    /// rigid states and its modes (`symmetric[i]`: mode i+1 is symmetric), since the law can
    /// neither move nor need the other half (whose spiral, unstable open loop, it could not
    /// stabilize).
    pub fn new(
        lin: &LinearModel,
        actuators: &Actuators,
        surfaces: &[String],
        symmetric: &[bool],
        dt_s: f64,
    ) -> Result<Self, PlantError> {
        if !(dt_s.is_finite() && dt_s > 0.0) {
            return Err(PlantError::BadDt(dt_s));
        }
        if surfaces.is_empty() {
            return Err(PlantError::NoSurface);
        }
        let mut columns = Vec::new();
        for (i, s) in surfaces.iter().enumerate() {
            if surfaces[..i].contains(s) {
                return Err(PlantError::Repeated(s.clone()));
            }
            let j = lin.inputs.iter().position(|u| u.name == *s && s != "throttle");
            columns.push(j.ok_or_else(|| PlantError::UnknownSurface(s.clone()))?);
        }
        let all_symmetric = surfaces.iter().all(|s| SYMMETRIC_SURFACES.contains(&s.as_str()));
        let none_symmetric = surfaces.iter().all(|s| !SYMMETRIC_SURFACES.contains(&s.as_str()));
        let other_half: Vec<&str> = lin
            .states
            .iter()
            .map(|s| s.name.as_str())
            .filter(|name| {
                let mode_symmetric = mode_of(name).and_then(|k| symmetric.get(k.checked_sub(1)?)).copied();
                (all_symmetric && (LATERAL.contains(name) || mode_symmetric == Some(false)))
                    || (none_symmetric && (LONGITUDINAL.contains(name) || mode_symmetric == Some(true)))
            })
            .collect();
        let dropped: Vec<&str> = LEFT_OUT.iter().copied().chain(other_half).collect();
        let lin = lin.without_states(&dropped);
        let (n, m) = (lin.a.nrows(), surfaces.len());
        let b = DMatrix::from_fn(n, m, |i, j| lin.b[(i, columns[j])]);
        let (phi, g0, g1) = triangle_hold(&lin.a, &b, dt_s);
        let lags: Vec<(f64, f64)> = surfaces
            .iter()
            .map(|s| actuators.of(s).expect("a surface of the model has an actuator").tustin(dt_s))
            .collect();
        let size = n + 2 * m;
        let mut a = DMatrix::zeros(size, size);
        let mut bd = DMatrix::zeros(size, m);
        a.view_mut((0, 0), (n, n)).copy_from(&phi);
        for (j, (ca, cb)) in lags.iter().enumerate() {
            // x_(k+1) = Phi x + G0 a_k + G1 (cb a_k + ca u_prev + ca u_k)
            let (g0j, g1j) = (g0.column(j), g1.column(j));
            a.view_mut((0, n + j), (n, 1)).copy_from(&(g0j + g1j * *cb));
            a.view_mut((0, n + m + j), (n, 1)).copy_from(&(g1j * *ca));
            bd.view_mut((0, j), (n, 1)).copy_from(&(g1j * *ca));
            a[(n + j, n + j)] = *cb;
            a[(n + j, n + m + j)] = *ca;
            bd[(n + j, j)] = *ca;
            bd[(n + m + j, j)] = 1.0;
        }
        let mut states = lin.states.clone();
        states.extend(surfaces.iter().map(|s| Signal { name: format!("act_{s}"), unit: "rad".into() }));
        states.extend(surfaces.iter().map(|s| Signal { name: format!("cmd_prev_{s}"), unit: "rad".into() }));
        Ok(DesignPlant { states, surfaces: surfaces.to_vec(), dt_s, a, b: bd })
    }

    pub fn n_states(&self) -> usize {
        self.a.nrows()
    }

    pub fn n_inputs(&self) -> usize {
        self.b.ncols()
    }

    /// Index of a state by name.
    pub fn state(&self, name: &str) -> Option<usize> {
        self.states.iter().position(|s| s.name == name)
    }
}

/// `x_(k+1) = Phi x_k + G0 u_k + G1 u_(k+1)` for `x_dot = A x + B u` with u linear over the
/// step: one exponential of `[[A dt, B dt, 0], [0, 0, I], [0, 0, 0]]` (Van Loan).
pub fn triangle_hold(a: &DMatrix<f64>, b: &DMatrix<f64>, dt_s: f64) -> (DMatrix<f64>, DMatrix<f64>, DMatrix<f64>) {
    let (n, m) = (a.nrows(), b.ncols());
    let mut big = DMatrix::zeros(n + 2 * m, n + 2 * m);
    big.view_mut((0, 0), (n, n)).copy_from(&(a * dt_s));
    big.view_mut((0, n), (n, m)).copy_from(&(b * dt_s));
    big.view_mut((n, n + m), (m, m)).fill_with_identity();
    let e = big.exp();
    let phi = e.view((0, 0), (n, n)).into_owned();
    let hold = e.view((0, n), (n, m)).into_owned();
    let ramp = e.view((0, n + m), (n, m)).into_owned();
    (phi, hold - &ramp, ramp)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// x_dot = -x + u with u a ramp from u0 to u1 over dt: the exact solution.
    #[test]
    fn the_triangle_hold_is_exact_for_a_ramp() {
        let a = DMatrix::from_element(1, 1, -2.0);
        let b = DMatrix::from_element(1, 1, 3.0);
        let dt = 0.1;
        let (phi, g0, g1) = triangle_hold(&a, &b, dt);
        let (x0, u0, u1) = (0.7, 0.2, -0.5);
        // Fine RK4 of the continuous system.
        let f = |t: f64, x: f64| -2.0 * x + 3.0 * (u0 + (u1 - u0) * t / dt);
        let (mut x, h) = (x0, dt / 1000.0);
        for i in 0..1000 {
            let t = i as f64 * h;
            let k1 = f(t, x);
            let k2 = f(t + h / 2.0, x + h / 2.0 * k1);
            let k3 = f(t + h / 2.0, x + h / 2.0 * k2);
            let k4 = f(t + h, x + h * k3);
            x += h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4);
        }
        let d = phi[(0, 0)] * x0 + g0[(0, 0)] * u0 + g1[(0, 0)] * u1;
        assert!((d - x).abs() < 1e-12, "{d} vs {x}");
    }
}
