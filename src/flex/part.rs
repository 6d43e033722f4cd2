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
//!
//! The two systems a frame solves depend on the flow condition through one scalar each: the
//! static stiffness K - qd Sw cw C_eta through qd, the aerodynamic mass diag(mu) - qd Sw cw
//! (cw/2V)^2 C_eta_ddot through rho. Each is factored once, as a diagonal times (I - s T) with T
//! in real Schur form (an orthogonal Q, T quasi-upper-triangular), so that a frame's solve at any
//! s is two orthogonal products and a back substitution ([`Shifted`]): exact for every flow
//! condition, with no factorization per frame.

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
        Scalars {
            qd,
            force: qd * g.sw_m2 * g.cw_m,
            chord: g.cw_m / (2.0 * speed_m_s),
            span: g.bw_m / (2.0 * speed_m_s),
            lag: speed_m_s / (g.cw_m / 2.0),
        }
    }

    fn rate(&self, r: Rate) -> f64 {
        match r {
            Rate::None => 1.0,
            Rate::Span => self.span,
            Rate::Chord => self.chord,
        }
    }
}

/// `x = (D (I - s X))^-1 b` for a fixed diagonal D and matrix X and any scalar s, with
/// X = Q T Q^T in real Schur form: x = Q (I - s T)^-1 Q^T D^-1 b, T quasi-upper-triangular (its
/// 2 x 2 blocks are X's complex eigenvalue pairs). Q is orthogonal, so the solve is as accurate
/// as a factorization of the whole matrix at s would be.
#[derive(Debug, Clone)]
pub(super) struct Shifted {
    n: usize,
    /// Row-major, n x n.
    q: Vec<f64>,
    t: Vec<f64>,
    d_inv: Vec<f64>,
}

impl Shifted {
    /// For `D (I - s X)` with `X = D^-1 M`: the systems here are `diag - s M`.
    fn new(diag: &[f64], m: &DMatrix<f64>) -> Option<Shifted> {
        let n = diag.len();
        let d_inv: Vec<f64> = diag.iter().map(|d| 1.0 / d).collect();
        let x = DMatrix::from_fn(n, n, |i, j| d_inv[i] * m[(i, j)]);
        let (q, t) = nalgebra::Schur::try_new(x, f64::EPSILON, 10_000)?.unpack();
        let rows = |a: &DMatrix<f64>| {
            (0..n).flat_map(|i| (0..n).map(move |j| (i, j))).map(|(i, j)| a[(i, j)]).collect::<Vec<f64>>()
        };
        Some(Shifted { n, q: rows(&q), t: rows(&t), d_inv })
    }

    /// b = (D (I - s X))^-1 b; false when that matrix is singular.
    fn solve(&self, s: f64, b: &mut [f64]) -> bool {
        // The halves have 4 or 5 modes: with the size known at compile time the loops unroll and
        // the bounds checks go.
        match self.n {
            4 => self.solve_n::<4>(s, b),
            5 => self.solve_n::<5>(s, b),
            _ => self.solve_n::<MAX_HALF_MODES>(s, b),
        }
    }

    #[inline(always)]
    fn solve_n<const N: usize>(&self, s: f64, b: &mut [f64]) -> bool {
        let n = self.n.min(N);
        let (q, t) = (&self.q[..n * n], &self.t[..n * n]);
        let mut c = [0.0; N];
        for i in 0..n {
            c[i] = b[i] * self.d_inv[i];
        }
        // w = Q^T c
        let mut w = [0.0; N];
        for i in 0..n {
            for j in 0..n {
                w[j] += q[i * n + j] * c[i];
            }
        }
        // (I - s T) w = w, from the bottom, a 2 x 2 block at a time where T has one; what is
        // solved already moves to the right.
        let tail =
            |row: usize, from: usize, w: &[f64; N]| -> f64 { (from..n).map(|j| t[row * n + j] * w[j]).sum::<f64>() };
        let mut i = n;
        while i > 0 {
            let r = i - 1;
            if r > 0 && t[r * n + r - 1] != 0.0 {
                let p = r - 1;
                let (cp, cr) = (w[p] + s * tail(p, r + 1, &w), w[r] + s * tail(r, r + 1, &w));
                let (a, b12, c21, d) =
                    (1.0 - s * t[p * n + p], -s * t[p * n + r], -s * t[r * n + p], 1.0 - s * t[r * n + r]);
                let det = a * d - b12 * c21;
                if det == 0.0 || !det.is_finite() {
                    return false;
                }
                w[p] = (cp * d - b12 * cr) / det;
                w[r] = (a * cr - c21 * cp) / det;
                i -= 2;
            } else {
                let diag = 1.0 - s * t[r * n + r];
                if diag == 0.0 || !diag.is_finite() {
                    return false;
                }
                w[r] = (w[r] + s * tail(r, r + 1, &w)) / diag;
                i -= 1;
            }
        }
        // b = Q w
        for i in 0..n {
            b[i] = (0..n).map(|j| q[i * n + j] * w[j]).sum();
        }
        true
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
    /// Tables 15/18/21 and 14 beside each other, [C_eta | C_eta_dot | C_lag1 | C_lag2 | C_u],
    /// nm x (4nm + m): a mode's aerodynamic force is one product over [x scaled; u scaled].
    forces: Vec<f64>,
    /// C_eta_ddot (nm x nm), for the state matrix.
    accel_forces: Vec<f64>,
    /// Tables 13/16/19 the same way, [L_eta | L_eta_dot | L_lag1 | L_lag2 | L_eta_ddot],
    /// nl x 5nm, over [x scaled; (cw/2V)^2 eta_ddot]; and L_eta alone (nl x nm).
    load_rows: Vec<f64>,
    eta_loads: Vec<f64>,
    /// Sw times the reference length of each load row (1 for the forces, bw or cw).
    load_area: Vec<f64>,
    lag_roots: Vec<f64>,
    /// K - s C_eta (s = qd Sw cw) and diag(mu) - s C_eta_ddot (s = qd Sw cw (cw/2V)^2).
    statics: Shifted,
    mass: Shifted,
}

impl Part {
    /// The symmetric and the anti-symmetric half (a half without modes is left out). None when
    /// a half's matrices have no Schur form (they always do; the iteration could fail to converge).
    pub(super) fn split(model: &AircraftModel, zeta: &[f64]) -> Option<Vec<Part>> {
        [true, false]
            .into_iter()
            .filter(|symmetric| model.modes.iter().any(|m| m.symmetric == *symmetric))
            .map(|symmetric| Part::new(model, zeta, symmetric))
            .collect()
    }

    fn new(model: &AircraftModel, zeta: &[f64], symmetric: bool) -> Option<Part> {
        let modes: Vec<usize> = (0..model.n_modes()).filter(|&i| model.modes[i].symmetric == symmetric).collect();
        let inputs: Vec<usize> = (0..GENFORCE_COLUMNS.len())
            .filter(|&j| SYMMETRIC_INPUTS.contains(&GENFORCE_COLUMNS[j]) == symmetric)
            .collect();
        let loads: Vec<usize> =
            (0..LOAD_ROWS.len()).filter(|&r| SYMMETRIC_LOADS.contains(&LOAD_ROWS[r]) == symmetric).collect();
        let rates = inputs
            .iter()
            .map(|&j| match GENFORCE_COLUMNS[j] {
                "p" | "r" => Rate::Span,
                "q" => Rate::Chord,
                _ => Rate::None,
            })
            .collect();
        // Rows `rows` of the tables side by side, the columns `cols` of each.
        let beside = |tables: &[(&DMatrix<f64>, &[usize])], rows: &[usize]| -> Vec<f64> {
            rows.iter()
                .flat_map(|&i| tables.iter().flat_map(move |(t, cols)| cols.iter().map(move |&j| t[(i, j)])))
                .collect()
        };
        let (gf, l) = (&model.genforce_flex, &model.loads);
        let var = |v: FlexVar| v as usize;
        let m = &modes[..];
        let g = &model.geometry;
        let reference = [1.0, 1.0, g.bw_m, g.cw_m, g.bw_m];
        let mu: Vec<f64> = modes.iter().map(|&i| model.modes[i].mu_kg_m2).collect();
        let stiffness: Vec<f64> =
            modes.iter().map(|&i| model.modes[i].mu_kg_m2 * model.modes[i].omega_rad_s.powi(2)).collect();
        let pick = |t: &DMatrix<f64>| DMatrix::from_fn(m.len(), m.len(), |i, j| t[(m[i], m[j])]);
        Some(Part {
            rates,
            damping: modes
                .iter()
                .map(|&i| 2.0 * model.modes[i].mu_kg_m2 * zeta[i] * model.modes[i].omega_rad_s)
                .collect(),
            forces: beside(
                &[
                    (&gf[var(FlexVar::Eta)], m),
                    (&gf[var(FlexVar::EtaDot)], m),
                    (&gf[var(FlexVar::Lag1)], m),
                    (&gf[var(FlexVar::Lag2)], m),
                    (&model.genforce_rigid, &inputs),
                ],
                m,
            ),
            accel_forces: beside(&[(&gf[var(FlexVar::EtaDdot)], m)], m),
            load_rows: beside(
                &[
                    (&l[var(FlexVar::Eta)], m),
                    (&l[var(FlexVar::EtaDot)], m),
                    (&l[var(FlexVar::Lag1)], m),
                    (&l[var(FlexVar::Lag2)], m),
                    (&l[var(FlexVar::EtaDdot)], m),
                ],
                &loads,
            ),
            eta_loads: beside(&[(&l[var(FlexVar::Eta)], m)], &loads),
            load_area: loads.iter().map(|&r| g.sw_m2 * reference[r]).collect(),
            lag_roots: model.flight.lag_roots.clone(),
            statics: Shifted::new(&stiffness, &pick(&gf[var(FlexVar::Eta)]))?,
            mass: Shifted::new(&mu, &pick(&gf[var(FlexVar::EtaDdot)]))?,
            mu,
            stiffness,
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

    /// Scratch a frame needs: [x scaled; u scaled], or [x scaled; eta_ddot scaled].
    pub(super) fn scratch_len(&self) -> usize {
        let nm = self.n_modes();
        4 * nm + self.inputs.len().max(nm)
    }

    /// z = [x with eta_dot times cw/2V; u with the rates made dimensional], into `z`.
    fn scaled(&self, s: &Scalars, x: &[f64], u: &[f64], z: &mut [f64]) {
        let nm = self.n_modes();
        z[..4 * nm].copy_from_slice(x);
        z[nm..2 * nm].iter_mut().for_each(|v| *v *= s.chord);
        for ((o, v), r) in z[4 * nm..].iter_mut().zip(u).zip(&self.rates) {
            *o = v * s.rate(*r);
        }
    }

    /// The static aeroelastic equilibrium eta of the inputs `u` (this half's, physical units):
    /// (K - qd Sw cw C_eta) eta = qd Sw cw C_u u. False when that matrix is singular (static
    /// divergence).
    pub(super) fn static_eta(&self, s: &Scalars, u: &[f64], eta: &mut [f64], scratch: &mut [f64]) -> bool {
        let (nm, m) = (self.n_modes(), self.inputs.len());
        let us = &mut scratch[..m];
        for ((o, v), r) in us.iter_mut().zip(u).zip(&self.rates) {
            *o = v * s.rate(*r);
        }
        for (i, e) in eta.iter_mut().enumerate() {
            *e = s.force * dot(&self.forces[i * (4 * nm + m) + 4 * nm..(i + 1) * (4 * nm + m)], us);
        }
        self.statics.solve(s.force, eta)
    }

    /// The state that `x_dot = A x + [rate; 0; 0; 0]` is at rest in, x1 = A^-1 [rate; 0; 0; 0]:
    /// the quasi-steady response to the static eta moving at `rate`. Its eta_dot is the rate,
    /// each lag the rate over its root, and eta balances the forces they make:
    /// (K - qd Sw cw C_eta) eta = (qd Sw cw (cw/2V) C_eta_dot - D) eta_dot + qd Sw cw sum C_lag lag.
    pub(super) fn rate_response(&self, s: &Scalars, rate: &[f64], x1: &mut [f64], scratch: &mut [f64]) -> bool {
        let (nm, m) = (self.n_modes(), self.inputs.len());
        x1[..nm].fill(0.0);
        x1[nm..2 * nm].copy_from_slice(rate);
        for (n_lag, root) in self.lag_roots.iter().enumerate() {
            let a = s.lag * root;
            for (l, r) in x1[(2 + n_lag) * nm..(3 + n_lag) * nm].iter_mut().zip(rate) {
                *l = r / a;
            }
        }
        let z = &mut scratch[..4 * nm + m];
        z[..4 * nm].copy_from_slice(x1);
        z[nm..2 * nm].iter_mut().for_each(|v| *v *= s.chord);
        let mut eta = [0.0; MAX_HALF_MODES];
        for (i, e) in eta[..nm].iter_mut().enumerate() {
            *e = s.force * dot(&self.forces[i * (4 * nm + m)..i * (4 * nm + m) + 4 * nm], &z[..4 * nm])
                - self.damping[i] * rate[i];
        }
        if !self.statics.solve(s.force, &mut eta[..nm]) {
            return false;
        }
        x1[..nm].copy_from_slice(&eta[..nm]);
        true
    }

    /// The loads (this half's rows) at state `x` and inputs `u`: Eq 64 solved for eta_ddot, then
    /// Eqs 52-56. False when the aerodynamic mass matrix is singular.
    pub(super) fn loads(&self, s: &Scalars, x: &[f64], u: &[f64], y: &mut [f64], scratch: &mut [f64]) -> bool {
        let (nm, m) = (self.n_modes(), self.inputs.len());
        let z = &mut scratch[..4 * nm + m];
        self.scaled(s, x, u, z);
        // (diag(mu) - qd Sw cw (cw/2V)^2 C_eta_ddot) eta_ddot = Q(eta, eta_dot, lags, u).
        let mut rhs = [0.0; MAX_HALF_MODES];
        for (i, r) in rhs[..nm].iter_mut().enumerate() {
            *r = s.force * dot(&self.forces[i * (4 * nm + m)..(i + 1) * (4 * nm + m)], z)
                - self.stiffness[i] * x[i]
                - self.damping[i] * x[nm + i];
        }
        if !self.mass.solve(s.force * s.chord * s.chord, &mut rhs[..nm]) {
            return false;
        }
        // [x scaled; (cw/2V)^2 eta_ddot]: the loads' one product per row.
        let z = &mut z[..5 * nm];
        for (o, a) in z[4 * nm..].iter_mut().zip(&rhs[..nm]) {
            *o = s.chord * s.chord * a;
        }
        for (k, out) in y.iter_mut().enumerate() {
            *out = s.qd * self.load_area[k] * dot(&self.load_rows[k * 5 * nm..(k + 1) * 5 * nm], z);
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
        let m = self.inputs.len();
        let mut forces = DMatrix::from_fn(nm, 4 * nm, |i, j| self.forces[i * (4 * nm + m) + j] * s.force);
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

/// Eight partial sums: enough independent additions in flight to hide their latency (the
/// products here are 4 to 60 long).
#[inline]
pub(super) fn dot(a: &[f64], b: &[f64]) -> f64 {
    const LANES: usize = 8;
    let n = a.len().min(b.len());
    let (a, b) = (&a[..n], &b[..n]);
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

/// The most modes a half may have: the paper's configurations have 4 and 5.
pub(super) const MAX_HALF_MODES: usize = 16;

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
            let parts = Part::split(&m, &zeta).unwrap();
            assert_eq!(parts.len(), 2);
            for (v, rho) in [(224.6, 0.41271), (150.0, 0.9), (260.0, 0.3)] {
                let flow = FlowCondition { speed_m_s: v, density_kg_m3: rho };
                let whole = FlexStateSpace::new(&m, &zeta, flow).unwrap();
                let s = Scalars::new(&m, v, rho);
                let surfaces = Surfaces::from_array([0.01, -0.02, 0.03, -0.01, 0.02, 0.015, -0.03, 0.01]);
                let inputs = RigidInputs::new(0.03, -0.02, [0.05, -0.04, 0.03], surfaces).unwrap();
                let u = inputs.to_vector();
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
                        assert!(
                            (yp[k] - y[r]).abs() <= 1e-10 * y.amax(),
                            "{name} {v} {rho}: load {r}: {} vs {}",
                            yp[k],
                            y[r]
                        );
                    }
                    let mut eta = vec![0.0; pm];
                    assert!(p.static_eta(&s, &up, &mut eta, &mut scratch));
                    for (k, &i) in p.modes.iter().enumerate() {
                        assert!((eta[k] - eta_s[i]).abs() <= 1e-12 * eta_s.amax(), "{name}: eta{}", i + 1);
                    }
                    // The rate response is at rest: A x1 = [rate; 0; 0; 0].
                    let rate: Vec<f64> = (0..pm).map(|i| 0.3 - 0.1 * i as f64).collect();
                    let mut x1 = vec![0.0; p.n_states()];
                    assert!(p.rate_response(&s, &rate, &mut x1, &mut scratch));
                    let ax1 = p.state_matrix(&s).unwrap() * DVector::from_column_slice(&x1);
                    for (k, v) in ax1.iter().enumerate() {
                        let want = if k < pm { rate[k] } else { 0.0 };
                        assert!((v - want).abs() <= 1e-9, "{name}: (A x1)[{k}] = {v}, want {want}");
                    }
                    let a = p.state_matrix(&s).unwrap();
                    for r in 0..p.n_states() {
                        for c in 0..p.n_states() {
                            assert!(
                                (a[(r, c)] - whole.a[(global(r), global(c))]).abs() <= 1e-12 * whole.a.amax(),
                                "{name}: A[{r}, {c}]"
                            );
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

    /// The shifted solve against a plain one, at shifts that make the matrix near-singular, and
    /// through 2 x 2 blocks (a matrix with complex eigenvalues); exactly singular is refused.
    #[test]
    fn the_shifted_solver_solves_at_any_shift_and_refuses_a_singular_matrix() {
        let diag = [2.0, 3.0, 5.0];
        let m = DMatrix::from_row_slice(3, 3, &[0.0, 4.0, 1.0, -4.0, 0.5, 0.0, 1.0, 0.0, 1.5]);
        let solver = Shifted::new(&diag, &m).unwrap();
        assert!(solver.t[3] != 0.0 || solver.t[7] != 0.0, "no 2 x 2 block: {:?}", solver.t);
        for s in [0.0, 0.3, -1.7, 12.0] {
            let a = DMatrix::from_diagonal(&DVector::from_row_slice(&diag)) - &m * s;
            let b = DVector::from_row_slice(&[1.0, -2.0, 0.5]);
            let want = a.clone().lu().solve(&b).unwrap();
            let mut got = [1.0, -2.0, 0.5];
            assert!(solver.solve(s, &mut got));
            for (g, w) in got.iter().zip(want.iter()) {
                assert!((g - w).abs() <= 1e-12 * want.amax(), "s = {s}: {got:?} vs {want}");
            }
        }
        let one = Shifted::new(&[1.0], &DMatrix::from_element(1, 1, 2.0)).unwrap();
        assert!(!one.solve(0.5, &mut [1.0]));
    }
}
