//! The flexible subsystem as two independent halves. Table 9 makes every mode symmetric or
//! anti-symmetric, and the data files are validated to that pattern: symmetric modes are driven
//! only by the longitudinal inputs (1, alpha, q, the elevators, the symmetric ailerons), couple
//! only with each other and produce only lift and pitching moment; the anti-symmetric ones the
//! same with the lateral inputs and side force, rolling and yawing moments. Each half is a
//! system of its own, a quarter of the size of the whole: a frame costs half the arithmetic.
//!
//! Each half evaluates the paper's equations at any flow condition directly from the data: the
//! generalized forces (Eq 64) solved for eta_ddot, the incremental loads (Eqs 52-56), the static
//! aeroelastic equilibrium. Nothing here is cached or approximated: the loads of a frame are
//! those of its own V and rho. Only the state transition ([`Part::state_matrix`], discretized
//! by the stepper) is kept per flow condition.

use nalgebra::DMatrix;

use crate::model::{AircraftModel, FlexVar, GENFORCE_COLUMNS, LOAD_ROWS};

/// Table 14's longitudinal columns: the symmetric half's inputs. The others drive the
/// anti-symmetric half.
const SYMMETRIC_INPUTS: [&str; 7] = ["0", "alpha", "q", "dei", "deo", "dasi", "daso"];
/// Lift and pitching moment, the symmetric half's loads.
const SYMMETRIC_LOADS: [&str; 2] = ["dL", "dM"];

/// How an input column of Table 14 is made dimensional: rates by `bw/2V` (p, r) or `cw/2V` (q).
#[derive(Debug, Clone, Copy, PartialEq)]
enum Rate {
    None,
    Span,
    Chord,
}

/// The scalars a flow condition contributes to the equations.
#[derive(Debug, Clone, Copy)]
pub(super) struct Scalars {
    /// Dynamic pressure, Pa.
    qd: f64,
    /// qd Sw cw: the generalized forces' scale.
    force: f64,
    /// cw / 2V and bw / 2V: the rate normalizations.
    chord: f64,
    span: f64,
    /// V / (cw / 2): the lag roots' scale.
    lag: f64,
}

impl Scalars {
    pub(super) fn new(model: &AircraftModel, speed_m_s: f64, density_kg_m3: f64) -> Scalars {
        let g = &model.geometry;
        let qd = 0.5 * density_kg_m3 * speed_m_s * speed_m_s;
        Scalars { qd, force: qd * g.sw_m2 * g.cw_m, chord: g.cw_m / (2.0 * speed_m_s), span: g.bw_m / (2.0 * speed_m_s), lag: speed_m_s / (g.cw_m / 2.0) }
    }

    fn rate(&self, r: Rate) -> f64 {
        match r {
            Rate::None => 1.0,
            Rate::Span => self.span,
            Rate::Chord => self.chord,
        }
    }
}

/// One half: its modes, inputs and loads (indices into the whole model's), and the paper's
/// matrices restricted to them, row-major.
#[derive(Debug, Clone)]
pub(super) struct Part {
    /// Indices of its modes, of its columns of Table 14, of its load rows.
    pub modes: Vec<usize>,
    pub inputs: Vec<usize>,
    pub loads: Vec<usize>,
    rates: Vec<Rate>,
    mu: Vec<f64>,
    stiffness: Vec<f64>,
    damping: Vec<f64>,
    /// Tables 15/18/21 for [eta, eta_dot, eta_ddot, lag1, lag2], nm x nm each.
    genforce: [Vec<f64>; 5],
    /// Table 14's columns of the inputs, nm x m.
    genforce_inputs: Vec<f64>,
    /// Tables 13/16/19, nl x nm each.
    load_tables: [Vec<f64>; 5],
    /// Sw times the reference length of each load row (1 for the forces, bw or cw).
    load_area: Vec<f64>,
    lag_roots: Vec<f64>,
}

const VARS: [FlexVar; 5] = [FlexVar::Eta, FlexVar::EtaDot, FlexVar::EtaDdot, FlexVar::Lag1, FlexVar::Lag2];

impl Part {
    /// The symmetric and the anti-symmetric half (a half without modes is left out).
    pub(super) fn split(model: &AircraftModel, zeta: &[f64]) -> Vec<Part> {
        [true, false].into_iter().filter_map(|symmetric| Part::new(model, zeta, symmetric)).collect()
    }

    fn new(model: &AircraftModel, zeta: &[f64], symmetric: bool) -> Option<Part> {
        let modes: Vec<usize> = (0..model.n_modes()).filter(|&i| model.modes[i].symmetric == symmetric).collect();
        if modes.is_empty() {
            return None;
        }
        let inputs: Vec<usize> = (0..GENFORCE_COLUMNS.len()).filter(|&j| SYMMETRIC_INPUTS.contains(&GENFORCE_COLUMNS[j]) == symmetric).collect();
        let loads: Vec<usize> = (0..LOAD_ROWS.len()).filter(|&r| SYMMETRIC_LOADS.contains(&LOAD_ROWS[r]) == symmetric).collect();
        let rates = inputs
            .iter()
            .map(|&j| match GENFORCE_COLUMNS[j] {
                "p" | "r" => Rate::Span,
                "q" => Rate::Chord,
                _ => Rate::None,
            })
            .collect();
        let pick = |m: &DMatrix<f64>, rows: &[usize], cols: &[usize]| rows.iter().flat_map(|&i| cols.iter().map(move |&j| m[(i, j)])).collect::<Vec<f64>>();
        let g = &model.geometry;
        let reference = [1.0, 1.0, g.bw_m, g.cw_m, g.bw_m];
        Some(Part {
            rates,
            mu: modes.iter().map(|&i| model.modes[i].mu_kg_m2).collect(),
            stiffness: modes.iter().map(|&i| model.modes[i].mu_kg_m2 * model.modes[i].omega_rad_s.powi(2)).collect(),
            damping: modes.iter().map(|&i| 2.0 * model.modes[i].mu_kg_m2 * zeta[i] * model.modes[i].omega_rad_s).collect(),
            genforce: VARS.map(|v| pick(&model.genforce_flex[v as usize], &modes, &modes)),
            genforce_inputs: pick(&model.genforce_rigid, &modes, &inputs),
            load_tables: VARS.map(|v| pick(&model.loads[v as usize], &loads, &modes)),
            load_area: loads.iter().map(|&r| g.sw_m2 * reference[r]).collect(),
            lag_roots: model.flight.lag_roots.clone(),
            modes,
            inputs,
            loads,
        })
    }

    pub(super) fn n_modes(&self) -> usize {
        self.modes.len()
    }

    /// [eta, eta_dot, lag1, lag2] of its modes.
    pub(super) fn n_states(&self) -> usize {
        4 * self.modes.len()
    }

    /// Scratch a frame's solves need: an nm x nm matrix and an nm vector.
    pub(super) fn scratch_len(&self) -> usize {
        let nm = self.n_modes();
        nm * nm + nm
    }

    /// The static aeroelastic equilibrium eta of the inputs `u` (this half's, physical units):
    /// (K - qd Sw cw C_eta) eta = qd Sw cw C_u u. False when that matrix is singular (static
    /// divergence).
    pub(super) fn static_eta(&self, s: &Scalars, u: &[f64], eta: &mut [f64], scratch: &mut [f64]) -> bool {
        let nm = self.n_modes();
        let (a, _) = scratch.split_at_mut(nm * nm);
        for i in 0..nm {
            for j in 0..nm {
                a[i * nm + j] = -s.force * self.genforce[0][i * nm + j];
            }
            a[i * nm + i] += self.stiffness[i];
            eta[i] = s.force * self.input_force(s, i, u);
        }
        solve(a, eta, nm)
    }

    /// sum_j C_u[i][j] u_j with the rate columns made dimensional.
    fn input_force(&self, s: &Scalars, i: usize, u: &[f64]) -> f64 {
        let m = self.inputs.len();
        let row = &self.genforce_inputs[i * m..(i + 1) * m];
        row.iter().zip(u).zip(&self.rates).map(|((c, v), r)| c * v * s.rate(*r)).sum()
    }

    /// The loads (this half's rows) at state `x` and inputs `u`: Eq 64 solved for eta_ddot, then
    /// Eqs 52-56. False when the aerodynamic mass matrix is singular.
    pub(super) fn loads(&self, s: &Scalars, x: &[f64], u: &[f64], y: &mut [f64], scratch: &mut [f64]) -> bool {
        let nm = self.n_modes();
        let (eta, rest) = x.split_at(nm);
        let (eta_dot, rest) = rest.split_at(nm);
        let (lag1, lag2) = rest.split_at(nm);
        let (a, rhs) = scratch.split_at_mut(nm * nm);
        // (diag(mu) - qd Sw cw (cw/2V)^2 C_eta_ddot) eta_ddot = Q(eta, eta_dot, lags, u).
        let accel = s.force * s.chord * s.chord;
        for i in 0..nm {
            let row = |t: usize| &self.genforce[t][i * nm..(i + 1) * nm];
            for j in 0..nm {
                a[i * nm + j] = -accel * row(2)[j];
            }
            a[i * nm + i] += self.mu[i];
            let aero = dot(row(0), eta) + s.chord * dot(row(1), eta_dot) + dot(row(3), lag1) + dot(row(4), lag2) + self.input_force(s, i, u);
            rhs[i] = s.force * aero - self.stiffness[i] * eta[i] - self.damping[i] * eta_dot[i];
        }
        if !solve(a, rhs, nm) {
            return false;
        }
        let eta_ddot = &rhs[..nm];
        for (k, out) in y.iter_mut().enumerate() {
            let row = |t: usize| &self.load_tables[t][k * nm..(k + 1) * nm];
            let c = dot(row(0), eta) + s.chord * dot(row(1), eta_dot) + s.chord * s.chord * dot(row(2), eta_ddot) + dot(row(3), lag1) + dot(row(4), lag2);
            *out = s.qd * self.load_area[k] * c;
        }
        true
    }

    /// The loads at the static equilibrium `eta` (eta_dot, the lags and eta_ddot all zero).
    pub(super) fn static_loads(&self, s: &Scalars, eta: &[f64], y: &mut [f64]) {
        let nm = self.n_modes();
        for (k, out) in y.iter_mut().enumerate() {
            *out = s.qd * self.load_area[k] * dot(&self.load_tables[0][k * nm..(k + 1) * nm], eta);
        }
    }

    /// A of `x_dot = A x + B u` for this half at a flow condition: what the stepper discretizes.
    /// None when the aerodynamic mass matrix is singular.
    pub(super) fn state_matrix(&self, s: &Scalars) -> Option<DMatrix<f64>> {
        let nm = self.n_modes();
        let g = |t: usize| DMatrix::from_row_slice(nm, nm, &self.genforce[t]);
        let diag = |v: &[f64]| DMatrix::from_diagonal(&nalgebra::DVector::from_row_slice(v));
        let m_inv = (diag(&self.mu) - g(2) * (s.force * s.chord * s.chord)).try_inverse()?;
        let blocks = [g(0) * s.force - diag(&self.stiffness), g(1) * (s.force * s.chord) - diag(&self.damping), g(3) * s.force, g(4) * s.force];
        let n = self.n_states();
        let mut a = DMatrix::zeros(n, n);
        let eye = DMatrix::<f64>::identity(nm, nm);
        a.view_mut((0, nm), (nm, nm)).copy_from(&eye);
        for (b, block) in blocks.iter().enumerate() {
            a.view_mut((nm, b * nm), (nm, nm)).copy_from(&(&m_inv * block));
        }
        for (n_lag, root) in self.lag_roots.iter().enumerate() {
            let row = (2 + n_lag) * nm;
            a.view_mut((row, nm), (nm, nm)).copy_from(&eye);
            a.view_mut((row, row), (nm, nm)).copy_from(&(&eye * (-s.lag * root)));
        }
        Some(a)
    }
}

/// Eight partial sums: enough independent additions in flight to hide their latency.
pub(super) fn dot(a: &[f64], b: &[f64]) -> f64 {
    const LANES: usize = 8;
    let mut acc = [0.0; LANES];
    let (a8, b8) = (a.chunks_exact(LANES), b.chunks_exact(LANES));
    let tail: f64 = a8.remainder().iter().zip(b8.remainder()).map(|(x, y)| x * y).sum();
    for (x, y) in a8.zip(b8) {
        for k in 0..LANES {
            acc[k] += x[k] * y[k];
        }
    }
    acc.iter().sum::<f64>() + tail
}

/// Solves `a x = b` in place (`a`: n x n row-major, overwritten; `b` becomes x) by Gaussian
/// elimination with partial pivoting: the systems here are at most one half's modes square, a
/// few dozen operations, and a library's general LU would allocate every frame. False when `a`
/// is singular.
fn solve(a: &mut [f64], b: &mut [f64], n: usize) -> bool {
    for c in 0..n {
        let p = (c..n).max_by(|&i, &j| a[i * n + c].abs().total_cmp(&a[j * n + c].abs())).unwrap_or(c);
        let pivot = a[p * n + c];
        if pivot == 0.0 || !pivot.is_finite() {
            return false;
        }
        if p != c {
            for j in 0..n {
                a.swap(p * n + j, c * n + j);
            }
            b.swap(p, c);
        }
        for i in c + 1..n {
            let f = a[i * n + c] / pivot;
            if f != 0.0 {
                for j in c..n {
                    a[i * n + j] -= f * a[c * n + j];
                }
                b[i] -= f * b[c];
            }
        }
    }
    for c in (0..n).rev() {
        let tail: f64 = (c + 1..n).map(|j| a[c * n + j] * b[j]).sum();
        b[c] = (b[c] - tail) / a[c * n + c];
    }
    true
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::flex::{FlexStateSpace, FlowCondition, RigidInputs, Surfaces};
    use nalgebra::DVector;
    use std::path::Path;

    fn conf(name: &str) -> AircraftModel {
        AircraftModel::load_named(&Path::new(env!("CARGO_MANIFEST_DIR")).join("aircraft"), name).unwrap()
    }

    /// The halves, put back together, are the whole state-space: the same A, the same loads
    /// C x + D u, the same static equilibrium, at flow conditions far from the paper's.
    #[test]
    fn the_halves_are_the_whole_model() {
        for name in ["conf1", "conf2", "conf3"] {
            let m = conf(name);
            let zeta = m.damping_stable.clone();
            let nm = m.n_modes();
            let parts = Part::split(&m, &zeta);
            assert_eq!(parts.len(), 2);
            for (v, rho) in [(224.6, 0.41271), (150.0, 0.9), (260.0, 0.3)] {
                let flow = FlowCondition { speed_m_s: v, density_kg_m3: rho };
                let whole = FlexStateSpace::new(&m, &zeta, flow).unwrap();
                let s = Scalars::new(&m, v, rho);
                let inputs = RigidInputs { alpha_rad: 0.03, beta_rad: -0.02, p_rad_s: 0.05, q_rad_s: -0.04, r_rad_s: 0.03, surfaces: Surfaces::from_array([0.01, -0.02, 0.03, -0.01, 0.02, 0.015, -0.03, 0.01]) };
                let u = inputs.to_vector().unwrap();
                let x = DVector::from_fn(4 * nm, |i, _| 0.1 * ((i as f64) * 0.7).sin());
                let y = &whole.c * &x + &whole.d * &u;
                let eta_s = &whole.static_gain * &u;
                for p in &parts {
                    let pm = p.n_modes();
                    let global = |k: usize| (k / pm) * nm + p.modes[k % pm];
                    let xp: Vec<f64> = (0..p.n_states()).map(|k| x[global(k)]).collect();
                    let up: Vec<f64> = p.inputs.iter().map(|&j| u[j]).collect();
                    let mut scratch = vec![0.0; p.scratch_len()];
                    let mut yp = vec![0.0; p.loads.len()];
                    assert!(p.loads(&s, &xp, &up, &mut yp, &mut scratch));
                    for (k, &r) in p.loads.iter().enumerate() {
                        assert!((yp[k] - y[r]).abs() <= 1e-10 * y.amax(), "{name} {v} {rho}: load {r}: {} vs {}", yp[k], y[r]);
                    }
                    let mut eta = vec![0.0; pm];
                    assert!(p.static_eta(&s, &up, &mut eta, &mut scratch));
                    for (k, &i) in p.modes.iter().enumerate() {
                        assert!((eta[k] - eta_s[i]).abs() <= 1e-12 * eta_s.amax(), "{name}: eta{}", i + 1);
                    }
                    let a = p.state_matrix(&s).unwrap();
                    for r in 0..p.n_states() {
                        for c in 0..p.n_states() {
                            assert!((a[(r, c)] - whole.a[(global(r), global(c))]).abs() <= 1e-12 * whole.a.amax(), "{name}: A[{r}, {c}]");
                        }
                    }
                }
                // Nothing couples the halves: every entry of A between them is zero.
                for (i, j) in (0..4 * nm).flat_map(|i| (0..4 * nm).map(move |j| (i, j))) {
                    if m.modes[i % nm].symmetric != m.modes[j % nm].symmetric {
                        assert_eq!(whole.a[(i, j)], 0.0);
                    }
                }
            }
        }
    }

    #[test]
    fn the_small_solver_solves_and_refuses_a_singular_matrix() {
        let mut a = vec![0.0, 2.0, 1.0, 1.0, 1.0, 0.0, 3.0, 0.0, 1.0];
        let mut b = vec![5.0, 3.0, 6.0];
        // The first pivot is zero: only a row exchange solves it.
        assert!(solve(&mut a, &mut b, 3));
        let a0 = [0.0, 2.0, 1.0, 1.0, 1.0, 0.0, 3.0, 0.0, 1.0];
        for i in 0..3 {
            let lhs: f64 = (0..3).map(|j| a0[i * 3 + j] * b[j]).sum();
            assert!((lhs - [5.0, 3.0, 6.0][i]).abs() < 1e-12, "{b:?}");
        }
        let mut singular = vec![1.0, 2.0, 2.0, 4.0];
        assert!(!solve(&mut singular, &mut [1.0, 1.0], 2));
    }
}
