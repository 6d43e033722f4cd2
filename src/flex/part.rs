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
#[derive(Debug, Clone, Copy, PartialEq)]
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
/// matrices restricted to them, row-major, laid out for a frame's few dot products over the
/// state `x = [eta, eta_dot, lag1, lag2]` with its eta_dot block scaled by cw/2V.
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
    /// Tables 15/18/21 beside each other, [C_eta | C_eta_dot | C_lag1 | C_lag2], nm x 4nm.
    state_forces: Vec<f64>,
    /// C_eta (nm x nm), for the static equilibrium, and C_eta_ddot (nm x nm).
    eta_forces: Vec<f64>,
    accel_forces: Vec<f64>,
    /// Table 14's columns of the inputs, nm x m.
    input_forces: Vec<f64>,
    /// Tables 13/16/19 the same way: [L_eta | L_eta_dot | L_lag1 | L_lag2] (nl x 4nm), L_eta and
    /// L_eta_ddot (nl x nm).
    state_loads: Vec<f64>,
    eta_loads: Vec<f64>,
    accel_loads: Vec<f64>,
    /// Sw times the reference length of each load row (1 for the forces, bw or cw).
    load_area: Vec<f64>,
    lag_roots: Vec<f64>,
}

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
        // Rows `rows` of the blocks `tables` side by side, over the columns `cols` of each.
        let beside = |tables: &[&DMatrix<f64>], rows: &[usize], cols: &[usize]| -> Vec<f64> { rows.iter().flat_map(|&i| tables.iter().flat_map(move |t| cols.iter().map(move |&j| t[(i, j)]))).collect() };
        let (gf, l) = (&model.genforce_flex, &model.loads);
        let state = [FlexVar::Eta, FlexVar::EtaDot, FlexVar::Lag1, FlexVar::Lag2];
        let g = &model.geometry;
        let reference = [1.0, 1.0, g.bw_m, g.cw_m, g.bw_m];
        Some(Part {
            rates,
            mu: modes.iter().map(|&i| model.modes[i].mu_kg_m2).collect(),
            stiffness: modes.iter().map(|&i| model.modes[i].mu_kg_m2 * model.modes[i].omega_rad_s.powi(2)).collect(),
            damping: modes.iter().map(|&i| 2.0 * model.modes[i].mu_kg_m2 * zeta[i] * model.modes[i].omega_rad_s).collect(),
            state_forces: beside(&state.map(|v| &gf[v as usize]), &modes, &modes),
            eta_forces: beside(&[&gf[FlexVar::Eta as usize]], &modes, &modes),
            accel_forces: beside(&[&gf[FlexVar::EtaDdot as usize]], &modes, &modes),
            input_forces: beside(&[&model.genforce_rigid], &modes, &inputs),
            state_loads: beside(&state.map(|v| &l[v as usize]), &loads, &modes),
            eta_loads: beside(&[&l[FlexVar::Eta as usize]], &loads, &modes),
            accel_loads: beside(&[&l[FlexVar::EtaDdot as usize]], &loads, &modes),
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

    /// Scratch a frame needs: an nm x nm matrix, an nm vector, the scaled state and inputs.
    pub(super) fn scratch_len(&self) -> usize {
        let nm = self.n_modes();
        nm * nm + nm + 4 * nm + self.inputs.len()
    }

    /// The inputs with the rate columns made dimensional, into `out`.
    fn scaled_inputs(&self, s: &Scalars, u: &[f64], out: &mut [f64]) {
        for ((o, v), r) in out.iter_mut().zip(u).zip(&self.rates) {
            *o = v * s.rate(*r);
        }
    }

    /// Factors the static stiffness K - qd Sw cw C_eta into `lu`: what the static equilibrium
    /// and the quasi-steady rate response both solve with. False when it is singular (static
    /// divergence).
    pub(super) fn factor_static(&self, s: &Scalars, lu: &mut Lu) -> bool {
        let nm = self.n_modes();
        for i in 0..nm {
            for j in 0..nm {
                lu.a[i * nm + j] = -s.force * self.eta_forces[i * nm + j];
            }
            lu.a[i * nm + i] += self.stiffness[i];
        }
        lu.factor(nm)
    }

    /// The static aeroelastic equilibrium eta of the inputs `u` (this half's, physical units):
    /// (K - qd Sw cw C_eta) eta = qd Sw cw C_u u, with `lu` from [`Self::factor_static`].
    pub(super) fn static_eta(&self, s: &Scalars, lu: &Lu, u: &[f64], eta: &mut [f64], scratch: &mut [f64]) {
        let m = self.inputs.len();
        let us = &mut scratch[..m];
        self.scaled_inputs(s, u, us);
        for (i, e) in eta.iter_mut().enumerate() {
            *e = s.force * dot(&self.input_forces[i * m..(i + 1) * m], us);
        }
        lu.solve(eta);
    }

    /// The state that `x_dot = A x + [rate; 0; 0; 0]` is at rest in, x1 = A^-1 [rate; 0; 0; 0]:
    /// the quasi-steady response to the static eta moving at `rate`. Its eta_dot is the rate,
    /// each lag the rate over its root, and eta balances the forces they make:
    /// (K - qd Sw cw C_eta) eta = (qd Sw cw (cw/2V) C_eta_dot - D) eta_dot + qd Sw cw sum C_lag lag.
    pub(super) fn rate_response(&self, s: &Scalars, lu: &Lu, rate: &[f64], x1: &mut [f64], scratch: &mut [f64]) {
        let nm = self.n_modes();
        x1[..nm].fill(0.0);
        x1[nm..2 * nm].copy_from_slice(rate);
        for (n_lag, root) in self.lag_roots.iter().enumerate() {
            let a = s.lag * root;
            for (l, r) in x1[(2 + n_lag) * nm..(3 + n_lag) * nm].iter_mut().zip(rate) {
                *l = r / a;
            }
        }
        let xs = &mut scratch[..4 * nm];
        xs.copy_from_slice(x1);
        xs[nm..2 * nm].iter_mut().for_each(|v| *v *= s.chord);
        let mut eta = [0.0; MAX_HALF_MODES];
        for i in 0..nm {
            eta[i] = s.force * dot(&self.state_forces[i * 4 * nm..(i + 1) * 4 * nm], xs) - self.damping[i] * rate[i];
        }
        lu.solve(&mut eta[..nm]);
        x1[..nm].copy_from_slice(&eta[..nm]);
    }

    /// The loads (this half's rows) at state `x` and inputs `u`: Eq 64 solved for eta_ddot, then
    /// Eqs 52-56. False when the aerodynamic mass matrix is singular.
    pub(super) fn loads(&self, s: &Scalars, x: &[f64], u: &[f64], y: &mut [f64], lu: &mut Lu, scratch: &mut [f64]) -> bool {
        let (nm, m) = (self.n_modes(), self.inputs.len());
        let (rhs, rest) = scratch.split_at_mut(nm);
        let (xs, rest) = rest.split_at_mut(4 * nm);
        let us = &mut rest[..m];
        let a = &mut lu.a;
        // The state with eta_dot made dimensionless as Eqs 52-56 and 64 take it (cw/2V).
        xs.copy_from_slice(x);
        xs[nm..2 * nm].iter_mut().for_each(|v| *v *= s.chord);
        self.scaled_inputs(s, u, us);
        // (diag(mu) - qd Sw cw (cw/2V)^2 C_eta_ddot) eta_ddot = Q(eta, eta_dot, lags, u).
        let accel = s.force * s.chord * s.chord;
        for i in 0..nm {
            for j in 0..nm {
                a[i * nm + j] = -accel * self.accel_forces[i * nm + j];
            }
            a[i * nm + i] += self.mu[i];
            let aero = dot(&self.state_forces[i * 4 * nm..(i + 1) * 4 * nm], xs) + dot(&self.input_forces[i * m..(i + 1) * m], us);
            rhs[i] = s.force * aero - self.stiffness[i] * x[i] - self.damping[i] * x[nm + i];
        }
        if !lu.factor(nm) {
            return false;
        }
        lu.solve(rhs);
        for (k, out) in y.iter_mut().enumerate() {
            let c = dot(&self.state_loads[k * 4 * nm..(k + 1) * 4 * nm], xs) + s.chord * s.chord * dot(&self.accel_loads[k * nm..(k + 1) * nm], rhs);
            *out = s.qd * self.load_area[k] * c;
        }
        true
    }

    /// The loads at the static equilibrium `eta` (eta_dot, the lags and eta_ddot all zero).
    pub(super) fn static_loads(&self, s: &Scalars, eta: &[f64], y: &mut [f64]) {
        let nm = self.n_modes();
        for (k, out) in y.iter_mut().enumerate() {
            *out = s.qd * self.load_area[k] * dot(&self.eta_loads[k * nm..(k + 1) * nm], eta);
        }
    }

    /// A of `x_dot = A x + B u` for this half at a flow condition: what the stepper discretizes.
    /// None when the aerodynamic mass matrix is singular.
    pub(super) fn state_matrix(&self, s: &Scalars) -> Option<DMatrix<f64>> {
        let nm = self.n_modes();
        let diag = |v: &[f64]| DMatrix::from_diagonal(&nalgebra::DVector::from_row_slice(v));
        let accel = DMatrix::from_row_slice(nm, nm, &self.accel_forces);
        let m_inv = (diag(&self.mu) - accel * (s.force * s.chord * s.chord)).try_inverse()?;
        // Generalized forces per unit of each state block: the aerodynamic ones (eta_dot's by
        // cw/2V), less the structure's stiffness and damping.
        let g = DMatrix::from_row_slice(nm, 4 * nm, &self.state_forces);
        let mut forces = g * s.force;
        forces.view_mut((0, nm), (nm, nm)).scale_mut(s.chord);
        for i in 0..nm {
            forces[(i, i)] -= self.stiffness[i];
            forces[(i, nm + i)] -= self.damping[i];
        }
        let n = self.n_states();
        let mut a = DMatrix::zeros(n, n);
        let eye = DMatrix::<f64>::identity(nm, nm);
        a.view_mut((0, nm), (nm, nm)).copy_from(&eye);
        a.view_mut((nm, 0), (nm, n)).copy_from(&(&m_inv * forces));
        for (n_lag, root) in self.lag_roots.iter().enumerate() {
            let row = (2 + n_lag) * nm;
            a.view_mut((row, nm), (nm, nm)).copy_from(&eye);
            a.view_mut((row, row), (nm, nm)).copy_from(&(&eye * (-s.lag * root)));
        }
        Some(a)
    }
}

/// Four partial sums: the products here are 4 to 25 long, and independent additions in flight
/// hide their latency.
#[inline]
pub(super) fn dot(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len().min(b.len());
    let (a, b) = (&a[..n], &b[..n]);
    let mut acc = [0.0; 4];
    let (a4, b4) = (a.chunks_exact(4), b.chunks_exact(4));
    let tail: f64 = a4.remainder().iter().zip(b4.remainder()).map(|(x, y)| x * y).sum();
    for (x, y) in a4.zip(b4) {
        for k in 0..4 {
            acc[k] += x[k] * y[k];
        }
    }
    (acc[0] + acc[1]) + (acc[2] + acc[3]) + tail
}

/// The most modes a half may have: the paper's configurations have 4 and 5.
pub(super) const MAX_HALF_MODES: usize = 16;

/// An LU factorization with partial pivoting of a matrix of at most [`MAX_HALF_MODES`] square,
/// on the stack: a library's general LU would allocate every frame, and these are a few dozen
/// operations.
#[derive(Clone)]
pub(super) struct Lu {
    /// The matrix (row-major, `n x n`), then its factors.
    pub(super) a: [f64; MAX_HALF_MODES * MAX_HALF_MODES],
    piv: [usize; MAX_HALF_MODES],
    n: usize,
}

impl Lu {
    pub(super) fn new() -> Lu {
        Lu { a: [0.0; MAX_HALF_MODES * MAX_HALF_MODES], piv: [0; MAX_HALF_MODES], n: 0 }
    }

    /// Factors the `n x n` matrix in `a` (row-major, stride `n`); false when it is singular.
    pub(super) fn factor(&mut self, n: usize) -> bool {
        self.n = n;
        // The halves have 4 or 5 modes: with the size known at compile time the loops unroll
        // and the bounds checks go (five times faster than the general loop).
        match n {
            4 => factor_n::<4>(&mut self.a, &mut self.piv),
            5 => factor_n::<5>(&mut self.a, &mut self.piv),
            _ => factor_any(&mut self.a, &mut self.piv, n),
        }
    }

    /// b = A^-1 b for the factored A.
    pub(super) fn solve(&self, b: &mut [f64]) {
        match self.n {
            4 => solve_n::<4>(&self.a, &self.piv, b),
            5 => solve_n::<5>(&self.a, &self.piv, b),
            n => solve_any(&self.a, &self.piv, b, n),
        }
    }
}

#[inline(always)]
fn factor_n<const N: usize>(a: &mut [f64; MAX_HALF_MODES * MAX_HALF_MODES], piv: &mut [usize; MAX_HALF_MODES]) -> bool {
    factor_any(a, piv, N)
}

#[inline(always)]
fn solve_n<const N: usize>(a: &[f64; MAX_HALF_MODES * MAX_HALF_MODES], piv: &[usize; MAX_HALF_MODES], b: &mut [f64]) {
    let b: &mut [f64; N] = (&mut b[..N]).try_into().expect("a vector of the matrix's size");
    solve_any(a, piv, b, N)
}

/// LU with partial pivoting of the `n x n` matrix at the start of `a`, in place.
#[inline(always)]
fn factor_any(a: &mut [f64], piv: &mut [usize], n: usize) -> bool {
    let a = &mut a[..n * n];
    for c in 0..n {
        let mut p = c;
        for i in c + 1..n {
            if a[i * n + c].abs() > a[p * n + c].abs() {
                p = i;
            }
        }
        piv[c] = p;
        let pivot = a[p * n + c];
        if pivot == 0.0 || !pivot.is_finite() {
            return false;
        }
        if p != c {
            for j in 0..n {
                a.swap(p * n + j, c * n + j);
            }
        }
        let inv = 1.0 / pivot;
        for i in c + 1..n {
            let f = a[i * n + c] * inv;
            a[i * n + c] = f;
            for j in c + 1..n {
                a[i * n + j] -= f * a[c * n + j];
            }
        }
    }
    true
}

#[inline(always)]
fn solve_any(a: &[f64], piv: &[usize], b: &mut [f64], n: usize) {
    let (a, b) = (&a[..n * n], &mut b[..n]);
    // The rows were exchanged whole, L's multipliers with them: all exchanges first.
    for c in 0..n {
        b.swap(c, piv[c]);
    }
    for c in 0..n {
        let bc = b[c];
        for i in c + 1..n {
            b[i] -= a[i * n + c] * bc;
        }
    }
    for c in (0..n).rev() {
        let mut v = b[c];
        for j in c + 1..n {
            v -= a[c * n + j] * b[j];
        }
        b[c] = v / a[c * n + c];
    }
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
                    assert!(p.loads(&s, &xp, &up, &mut yp, &mut Lu::new(), &mut scratch));
                    for (k, &r) in p.loads.iter().enumerate() {
                        assert!((yp[k] - y[r]).abs() <= 1e-10 * y.amax(), "{name} {v} {rho}: load {r}: {} vs {}", yp[k], y[r]);
                    }
                    let mut eta = vec![0.0; pm];
                    let mut lu = Lu::new();
                    assert!(p.factor_static(&s, &mut lu));
                    p.static_eta(&s, &lu, &up, &mut eta, &mut scratch);
                    // The rate response is at rest: A x1 = [rate; 0; 0; 0].
                    let rate: Vec<f64> = (0..pm).map(|i| 0.3 - 0.1 * i as f64).collect();
                    let mut x1 = vec![0.0; p.n_states()];
                    p.rate_response(&s, &lu, &rate, &mut x1, &mut scratch);
                    let ax1 = p.state_matrix(&s).unwrap() * DVector::from_column_slice(&x1);
                    for (k, v) in ax1.iter().enumerate() {
                        let want = if k < pm { rate[k] } else { 0.0 };
                        assert!((v - want).abs() <= 1e-9, "{name}: (A x1)[{k}] = {v}, want {want}");
                    }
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
        let a0 = [0.0, 2.0, 1.0, 1.0, 1.0, 0.0, 3.0, 0.0, 1.0];
        let mut lu = Lu::new();
        lu.a[..9].copy_from_slice(&a0);
        // The first pivot is zero: only a row exchange solves it.
        assert!(lu.factor(3));
        let mut b = [5.0, 3.0, 6.0];
        lu.solve(&mut b);
        for i in 0..3 {
            let lhs: f64 = (0..3).map(|j| a0[i * 3 + j] * b[j]).sum();
            assert!((lhs - [5.0, 3.0, 6.0][i]).abs() < 1e-12, "{b:?}");
        }
        lu.a[..4].copy_from_slice(&[1.0, 2.0, 2.0, 4.0]);
        assert!(!lu.factor(2));
    }
}
