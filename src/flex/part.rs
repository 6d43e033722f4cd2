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
//! (cw/2V)^2 C_eta_ddot through rho. Each is decomposed once, as a diagonal times (I - s X) with
//! X = V B V^-1 block diagonal in a real eigenbasis, so that a frame's solve at any s is two
//! products and a 1 x 1 or 2 x 2 solve per eigenvalue, all independent ([`Shifted`]): exact for
//! every flow condition, with no factorization per frame.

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
    None = 0,
    Span = 1,
    Chord = 2,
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

    /// The scale of each kind of input, indexed by [`Rate`].
    fn rate_scales(&self) -> [f64; 3] {
        [1.0, self.span, self.chord]
    }
}

/// `x = (D (I - s X))^-1 b` for a fixed diagonal D and matrix X and any scalar s, with X
/// block-diagonalized, X = V B V^-1: x = V (I - s B)^-1 V^-1 D^-1 b. B's blocks are those of X's
/// real Schur form T = Q^T X Q (1 x 1 for a real eigenvalue, 2 x 2 for a complex pair), V = Q W
/// with W the block upper triangular matrix that takes T to its diagonal blocks (Bavely and
/// Stewart). Each block is solved on its own: with a back substitution through T instead, each
/// row waited for the one below it, and leaving the frame's solves out took over a third off
/// its time.
/// The solve is as accurate as V is well conditioned, checked when it is made.
#[derive(Debug, Clone)]
pub(super) struct Shifted {
    n: usize,
    /// V^-1 D^-1 and V by columns (each product a sum of columns, which vectorizes).
    left: Vec<f64>,
    right: Vec<f64>,
    /// B: its diagonal and, where row r closes a 2 x 2 block with row r - 1, the block's
    /// entries above and below the diagonal in `above[r]` and `below[r]`.
    diag: Vec<f64>,
    closes_block: Vec<bool>,
    above: Vec<f64>,
    below: Vec<f64>,
}

/// The largest condition number of V (Frobenius norms) a [`Shifted`] accepts: a solve's relative
/// error is about this times the rounding, 2e-10. The paper's configurations have at most 540.
const MAX_CONDITION: f64 = 1e6;

impl Shifted {
    /// For `D (I - s X)` with `X = D^-1 M`: the systems here are `diag - s M`. None when X's
    /// Schur iteration does not converge or two of its blocks' eigenvalues (nearly) coincide.
    fn new(diag: &[f64], m: &DMatrix<f64>) -> Option<Shifted> {
        let n = diag.len();
        let x = DMatrix::from_fn(n, n, |i, j| m[(i, j)] / diag[i]);
        let (q, t) = nalgebra::Schur::try_new(x, f64::EPSILON, 10_000)?.unpack();
        // T's diagonal blocks, (first row, size).
        let closes_block: Vec<bool> = (0..n).map(|r| r > 0 && t[(r, r - 1)] != 0.0).collect();
        let blocks: Vec<(usize, usize)> = (0..n)
            .filter(|&r| !closes_block[r])
            .map(|r| (r, if r + 1 < n && closes_block[r + 1] { 2 } else { 1 }))
            .collect();
        // T W = W B, block by block: T_ii W_ij - W_ij T_jj = -sum over i < k <= j of T_ik W_kj,
        // a Sylvester equation of at most 4 unknowns, from the diagonal up.
        let mut w = DMatrix::<f64>::identity(n, n);
        for (bj, &(j0, pj)) in blocks.iter().enumerate() {
            for &(i0, pi) in blocks[..bj].iter().rev() {
                let (k0, len) = (i0 + pi, j0 + pj - (i0 + pi));
                let rhs = -(t.view((i0, k0), (pi, len)) * w.view((k0, j0), (len, pj)));
                let tii = t.view((i0, i0), (pi, pi)).clone_owned();
                let tjj = t.view((j0, j0), (pj, pj)).clone_owned();
                let sylvester = DMatrix::<f64>::identity(pj, pj).kronecker(&tii)
                    - tjj.transpose().kronecker(&DMatrix::<f64>::identity(pi, pi));
                let z = sylvester.lu().solve(&rhs.reshape_generic(nalgebra::Dyn(pi * pj), nalgebra::Const::<1>))?;
                w.view_mut((i0, j0), (pi, pj)).copy_from_slice(z.as_slice());
            }
        }
        let w_inv = w.solve_upper_triangular(&DMatrix::identity(n, n))?;
        let condition = w.norm() * w_inv.norm();
        // NaN (an overflowing W) is refused too.
        if condition.is_nan() || condition > MAX_CONDITION {
            return None;
        }
        let v_inv = w_inv * q.transpose();
        let left = DMatrix::from_fn(n, n, |i, j| v_inv[(i, j)] / diag[j]);
        let off = |r: usize, i: usize, j: usize| if closes_block[r] { t[(i, j)] } else { 0.0 };
        Some(Shifted {
            n,
            left: left.as_slice().to_vec(),
            right: (q * w).as_slice().to_vec(),
            diag: (0..n).map(|r| t[(r, r)]).collect(),
            above: (0..n).map(|r| off(r, r.saturating_sub(1), r)).collect(),
            below: (0..n).map(|r| off(r, r, r.saturating_sub(1))).collect(),
            closes_block,
        })
    }

    /// b = (D (I - s X))^-1 b; false when that matrix is singular.
    #[inline(always)]
    fn solve(&self, s: f64, b: &mut [f64]) -> bool {
        // The halves have 4 or 5 modes: with the size a constant the loops unroll and the
        // bounds checks go.
        match self.n {
            4 => self.solve_n::<4>(4, s, b),
            5 => self.solve_n::<5>(5, s, b),
            n => self.solve_n::<MAX_HALF_MODES>(n, s, b),
        }
    }

    #[inline(always)]
    fn solve_n<const N: usize>(&self, n: usize, s: f64, b: &mut [f64]) -> bool {
        let (left, right, b) = (&self.left[..n * n], &self.right[..n * n], &mut b[..n]);
        // w = V^-1 D^-1 b
        let mut w = [0.0; N];
        for j in 0..n {
            for i in 0..n {
                w[i] += left[j * n + i] * b[j];
            }
        }
        // (I - s B) w = w, block by block, with the pivots' inverses first, in one go (their
        // divisions vectorize; past n they are 1).
        let mut pivots = [1.0; N];
        self.pivots(s, &mut pivots[..n]);
        let mut inv = [1.0; N];
        for (i, p) in inv.iter_mut().zip(&pivots) {
            *i = 1.0 / p;
        }
        let (diag, closes_block) = (&self.diag[..n], &self.closes_block[..n]);
        let (above, below) = (&self.above[..n], &self.below[..n]);
        for r in 0..n {
            if closes_block[r] {
                // [a -s above; -s below d]^-1 = [d s above; s below a] / det
                let p = r - 1;
                let (a, d) = (1.0 - s * diag[p], 1.0 - s * diag[r]);
                let (cp, cr) = (w[p], w[r]);
                w[p] = (d * cp + s * above[r] * cr) * inv[r];
                w[r] = (a * cr + s * below[r] * cp) * inv[r];
            } else if r + 1 == n || !closes_block[r + 1] {
                w[r] *= inv[r];
            }
        }
        // b = V w
        let mut x = [0.0; N];
        for j in 0..n {
            for i in 0..n {
                x[i] += right[j * n + i] * w[j];
            }
        }
        b.copy_from_slice(&x[..n]);
        // A zero or non-finite pivot makes the result non-finite, so the pivots are looked at
        // only then: a singular matrix, or a non-finite b (the caller's to report).
        b.iter().all(|v| v.is_finite()) || self.regular(s)
    }

    /// Each block's pivot of (I - s B): 1 - s b_rr, and a 2 x 2 block's determinant in its
    /// second row (its first row's entry is then not a pivot).
    #[inline(always)]
    fn pivots(&self, s: f64, out: &mut [f64]) {
        let n = out.len();
        let (diag, closes_block) = (&self.diag[..n], &self.closes_block[..n]);
        let (above, below) = (&self.above[..n], &self.below[..n]);
        for r in 0..n {
            out[r] = 1.0 - s * diag[r];
        }
        for r in 1..n {
            if closes_block[r] {
                out[r] = out[r - 1] * out[r] - s * s * above[r] * below[r];
            }
        }
    }

    /// Whether every pivot of (I - s B) is finite and non-zero.
    #[cold]
    fn regular(&self, s: f64) -> bool {
        let mut pivots = vec![0.0; self.n];
        self.pivots(s, &mut pivots);
        let first_of_block = |r: usize| r + 1 < self.n && self.closes_block[r + 1];
        (0..self.n).all(|r| first_of_block(r) || (pivots[r] != 0.0 && pivots[r].is_finite()))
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
    /// Tables 15/18/21 beside each other, [C_eta | C_eta_dot | C_lag1 | C_lag2] (nm x 4nm): a
    /// mode's aerodynamic force from the state is one product over x scaled; Table 14's
    /// columns of this half's inputs, C_u (nm x m).
    state_forces: Vec<f64>,
    input_forces: Vec<f64>,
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
    /// a half's matrices have no usable eigenbasis ([`Shifted::new`]).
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
            state_forces: beside(
                &[
                    (&gf[var(FlexVar::Eta)], m),
                    (&gf[var(FlexVar::EtaDot)], m),
                    (&gf[var(FlexVar::Lag1)], m),
                    (&gf[var(FlexVar::Lag2)], m),
                ],
                m,
            ),
            input_forces: beside(&[(&model.genforce_rigid, &inputs)], m),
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

    /// The static aeroelastic equilibrium eta of the inputs `u` (all of them, physical units;
    /// this half takes its own): (K - qd Sw cw C_eta) eta = qd Sw cw C_u u, with the right-hand
    /// side, the inputs' generalized forces, left in `input_forces` for [`Part::loads`] at the same
    /// flow condition. False when that matrix is singular (static divergence).
    #[inline(always)]
    pub(super) fn static_eta(&self, s: &Scalars, u: &[f64], eta: &mut [f64], input_forces: &mut [f64]) -> bool {
        let (nm, m) = (self.n_modes(), self.inputs.len());
        let scales = s.rate_scales();
        let mut us = [0.0; MAX_HALF_INPUTS];
        for ((o, &j), &r) in us.iter_mut().zip(&self.inputs).zip(&self.rates) {
            *o = u[j] * scales[r as usize];
        }
        for (i, f) in input_forces[..nm].iter_mut().enumerate() {
            *f = s.force * dot(&self.input_forces[i * m..(i + 1) * m], &us[..m]);
        }
        eta[..nm].copy_from_slice(&input_forces[..nm]);
        self.statics.solve(s.force, eta)
    }

    /// The loads (this half's rows) at state `x`, with `input_forces` those [`Part::static_eta`]
    /// left at this flow condition: Eq 64 solved for eta_ddot, then Eqs 52-56. False when the
    /// aerodynamic mass matrix is singular.
    #[inline(always)]
    pub(super) fn loads(&self, s: &Scalars, x: &[f64], input_forces: &[f64], y: &mut [f64]) -> bool {
        let nm = self.n_modes();
        // [x with eta_dot times cw/2V; (cw/2V)^2 eta_ddot]: each load row's one product.
        let mut z = [0.0; 5 * MAX_HALF_MODES];
        z[..4 * nm].copy_from_slice(&x[..4 * nm]);
        z[nm..2 * nm].iter_mut().for_each(|v| *v *= s.chord);
        // (diag(mu) - qd Sw cw (cw/2V)^2 C_eta_ddot) eta_ddot = Q(eta, eta_dot, lags, u).
        let mut rhs = [0.0; MAX_HALF_MODES];
        for (i, r) in rhs[..nm].iter_mut().enumerate() {
            *r = s.force * dot(&self.state_forces[i * 4 * nm..(i + 1) * 4 * nm], &z[..4 * nm]) + input_forces[i]
                - self.stiffness[i] * x[i]
                - self.damping[i] * x[nm + i];
        }
        if !self.mass.solve(s.force * s.chord * s.chord, &mut rhs[..nm]) {
            return false;
        }
        for (o, a) in z[4 * nm..5 * nm].iter_mut().zip(&rhs[..nm]) {
            *o = s.chord * s.chord * a;
        }
        for (k, out) in y.iter_mut().enumerate() {
            *out = s.qd * self.load_area[k] * dot(&self.load_rows[k * 5 * nm..(k + 1) * 5 * nm], &z[..5 * nm]);
        }
        true
    }

    /// The loads at the static equilibrium `eta` (eta_dot, the lags and eta_ddot all zero).
    #[inline(always)]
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
        let mut forces = DMatrix::from_fn(nm, 4 * nm, |i, j| self.state_forces[i * 4 * nm + j] * s.force);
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
#[inline(always)]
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
/// Room for a half's inputs: all of Table 14's columns (each half takes 7 of them).
const MAX_HALF_INPUTS: usize = GENFORCE_COLUMNS.len();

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
                    let mut eta = vec![0.0; pm];
                    let mut input_forces = vec![0.0; pm];
                    assert!(p.static_eta(&s, u.as_slice(), &mut eta, &mut input_forces));
                    let mut yp = vec![0.0; p.loads.len()];
                    assert!(p.loads(&s, &xp, &input_forces, &mut yp));
                    for (k, &r) in p.loads.iter().enumerate() {
                        assert!(
                            (yp[k] - y[r]).abs() <= 1e-10 * y.amax(),
                            "{name} {v} {rho}: load {r}: {} vs {}",
                            yp[k],
                            y[r]
                        );
                    }
                    for (k, &i) in p.modes.iter().enumerate() {
                        assert!((eta[k] - eta_s[i]).abs() <= 1e-12 * eta_s.amax(), "{name}: eta{}", i + 1);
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
        assert!(solver.closes_block.contains(&true), "no 2 x 2 block: {solver:?}");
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

    /// A matrix with no eigenbasis, or one too ill-conditioned to solve in, is refused when the
    /// solver is made, not solved wrongly later.
    #[test]
    fn a_defective_matrix_has_no_shifted_solver() {
        for second in [1.0, 1.0 + 1e-9] {
            let m = DMatrix::from_row_slice(2, 2, &[1.0, 1.0, 0.0, second]);
            assert!(Shifted::new(&[1.0, 1.0], &m).is_none(), "eigenvalues 1 and {second}");
        }
        let m = DMatrix::from_row_slice(2, 2, &[1.0, 1.0, 0.0, 1.5]);
        assert!(Shifted::new(&[1.0, 1.0], &m).is_some());
    }
}
