//! The flexible subsystem of the paper (Eqs 28, 51-56, 64): for a flow condition (V, rho) it is
//! linear, `x_dot = A x + B u`, `loads = C x + D u`, with `x = [eta, eta_dot, lag1, lag2]` and
//! `u` the rigid-body variables of Table 14. This module builds that state-space, its static
//! aeroelastic equilibrium, and a stepper that advances it frame by frame at one of three model
//! levels. It knows nothing of sockets, files or JSBSim.
//!
//! [`FlexStateSpace`] is the whole subsystem as one linear system, for the reference model and
//! the linear analyses; the stepper works on its two independent halves ([`part`]), and
//! evaluates their equations exactly at each frame's flow condition ([`stepper`]).

pub mod discretize;
mod part;
pub mod ranges;
mod stepper;

pub use ranges::{Input, InputOutOfRange};
pub use stepper::FlexStepper;

use nalgebra::{DMatrix, DVector};

use crate::model::{AircraftModel, FlexVar, GENFORCE_COLUMNS};

/// Number of rigid inputs to the flexible subsystem: the 14 columns of Table 14 (the first is
/// the constant 1 that carries `C_eta_i_0`).
pub const N_FLEX_INPUTS: usize = GENFORCE_COLUMNS.len();

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FlexError {
    #[error(transparent)]
    OutOfRange(#[from] InputOutOfRange),
    #[error("frame time step {0} s must be finite and > 0")]
    BadTimeStep(f64),
    #[error("{count} dampings given for {n_modes} modes")]
    DampingCount { count: usize, n_modes: usize },
    #[error("damping of mode {mode} is {zeta}; it must be finite and >= 0")]
    BadDamping { mode: usize, zeta: f64 },
    #[error("the aerodynamic mass matrix is singular at V = {speed_m_s} m/s, rho = {density_kg_m3} kg/m^3")]
    SingularMass { speed_m_s: f64, density_kg_m3: f64 },
    #[error(
        "the equations of alpha_dot and beta_dot (whose aerodynamics depend on them) are singular at V = {speed_m_s} \
            m/s, rho = {density_kg_m3} kg/m^3"
    )]
    SingularFlowAngleRates { speed_m_s: f64, density_kg_m3: f64 },
    #[error(
        "no static aeroelastic equilibrium at V = {speed_m_s} m/s, rho = {density_kg_m3} kg/m^3 (divergence: the \
            aerodynamic stiffness cancels the structural one)"
    )]
    NoEquilibrium { speed_m_s: f64, density_kg_m3: f64 },
    #[error(
        "a half of the flexible model has no well-conditioned eigenbasis (its Schur iteration did not converge, or two of its aeroelastic eigenvalues coincide): the generalized force tables under aircraft/ do not make a usable model"
    )]
    NoEigenbasis,
    #[error("a half of the flexible model has {found} modes; the stepper takes at most {max}")]
    TooManyModes { found: usize, max: usize },
    /// Only a diverging damping set (conf1's flutter set) gets here, after many seconds of
    /// exponential growth; the stepper keeps its last finite state, so an equilibrium restarts it.
    #[error(
        "the flexible model diverged: {what} would overflow to a non-finite value (a damping set that flutters?); the \
            state stays at the last finite frame"
    )]
    Diverged { what: &'static str },
}

/// Where the air is: true airspeed and density, each within its physical range ([`ranges`]):
/// [`Self::new`] checks them, and everything downstream trusts them.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FlowCondition {
    speed_m_s: f64,
    density_kg_m3: f64,
}

impl FlowCondition {
    pub fn new(speed_m_s: f64, density_kg_m3: f64) -> Result<Self, InputOutOfRange> {
        Ok(FlowCondition {
            speed_m_s: Input::Speed.check(speed_m_s)?,
            density_kg_m3: Input::Density.check(density_kg_m3)?,
        })
    }

    pub fn speed_m_s(&self) -> f64 {
        self.speed_m_s
    }

    pub fn density_kg_m3(&self) -> f64 {
        self.density_kg_m3
    }

    pub fn dynamic_pressure_pa(&self) -> f64 {
        0.5 * self.density_kg_m3 * self.speed_m_s * self.speed_m_s
    }
}

/// The eight control surfaces of Table 5, in radians, with the paper's signs.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Surfaces {
    pub dei_rad: f64,
    pub deo_rad: f64,
    pub dasi_rad: f64,
    pub daso_rad: f64,
    pub daai_rad: f64,
    pub daao_rad: f64,
    pub drl_rad: f64,
    pub dru_rad: f64,
}

impl Surfaces {
    /// In the order of [`SURFACES`] (Table 5).
    pub fn to_array(self) -> [f64; 8] {
        [
            self.dei_rad,
            self.deo_rad,
            self.dasi_rad,
            self.daso_rad,
            self.daai_rad,
            self.daao_rad,
            self.drl_rad,
            self.dru_rad,
        ]
    }

    pub fn from_array(a: [f64; 8]) -> Self {
        let [dei_rad, deo_rad, dasi_rad, daso_rad, daai_rad, daao_rad, drl_rad, dru_rad] = a;
        Surfaces { dei_rad, deo_rad, dasi_rad, daso_rad, daai_rad, daao_rad, drl_rad, dru_rad }
    }

    /// Both elevators together, as the trim of Table 10 moves them.
    pub fn elevators(de_rad: f64) -> Self {
        Surfaces { dei_rad: de_rad, deo_rad: de_rad, ..Default::default() }
    }
}

/// The rigid-body variables that drive the flexible modes (Eq 64), each within its physical
/// range ([`ranges`]): [`Self::new`] checks them, and everything downstream trusts them.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct RigidInputs {
    alpha_rad: f64,
    beta_rad: f64,
    rates_rad_s: [f64; 3],
    surfaces: Surfaces,
}

impl RigidInputs {
    /// `rates_rad_s`: the body rates [p, q, r].
    pub fn new(
        alpha_rad: f64,
        beta_rad: f64,
        rates_rad_s: [f64; 3],
        surfaces: Surfaces,
    ) -> Result<Self, InputOutOfRange> {
        // In the hosts' order, so that the first bad value is the one named.
        let (alpha_rad, beta_rad) = (Input::Alpha.check(alpha_rad)?, Input::Beta.check(beta_rad)?);
        let [p, q, r] = rates_rad_s;
        let rates_rad_s = [Input::P.check(p)?, Input::Q.check(q)?, Input::R.check(r)?];
        for (k, v) in surfaces.to_array().into_iter().enumerate() {
            Input::Surface(k).check(v)?;
        }
        Ok(RigidInputs { alpha_rad, beta_rad, rates_rad_s, surfaces })
    }

    pub fn alpha_rad(&self) -> f64 {
        self.alpha_rad
    }

    pub fn beta_rad(&self) -> f64 {
        self.beta_rad
    }

    /// [p, q, r].
    pub fn rates_rad_s(&self) -> [f64; 3] {
        self.rates_rad_s
    }

    pub fn surfaces(&self) -> Surfaces {
        self.surfaces
    }

    /// The input vector `u` in the column order of Table 14, physical units.
    pub fn to_vector(self) -> DVector<f64> {
        DVector::from_row_slice(&self.to_array())
    }

    /// As [`Self::to_vector`], on the stack (a frame allocates nothing for it).
    pub(crate) fn to_array(self) -> [f64; N_FLEX_INPUTS] {
        let s = self.surfaces;
        let [p, q, r] = self.rates_rad_s;
        [
            1.0,
            self.alpha_rad,
            self.beta_rad,
            p,
            q,
            r,
            s.daai_rad,
            s.daao_rad,
            s.dei_rad,
            s.deo_rad,
            s.drl_rad,
            s.dru_rad,
            s.dasi_rad,
            s.daso_rad,
        ]
    }
}

/// The incremental loads of Eqs 52-56, SI: lift and side force along the wind axes (lift
/// positive up, i.e. along -z), moments about the body axes through the cg.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Loads {
    pub lift_n: f64,
    pub side_n: f64,
    pub roll_n_m: f64,
    pub pitch_n_m: f64,
    pub yaw_n_m: f64,
}

impl Loads {
    pub fn from_slice(y: &[f64]) -> Self {
        Loads { lift_n: y[0], side_n: y[1], roll_n_m: y[2], pitch_n_m: y[3], yaw_n_m: y[4] }
    }

    pub fn to_array(self) -> [f64; 5] {
        [self.lift_n, self.side_n, self.roll_n_m, self.pitch_n_m, self.yaw_n_m]
    }
}

/// How much of the flexibility is modelled.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Level {
    /// No increments: the rigid aircraft.
    Rigid,
    /// eta at its static aeroelastic equilibrium every frame (no structural dynamics).
    QuasiStatic,
    /// The full modal and lag dynamics.
    #[default]
    Dynamic,
}

impl Level {
    pub fn name(self) -> &'static str {
        match self {
            Level::Rigid => "rigid",
            Level::QuasiStatic => "quasi-static",
            Level::Dynamic => "dynamic",
        }
    }
}

/// Checks a damping vector against the model's mode count.
pub fn check_damping(model: &AircraftModel, zeta: &[f64]) -> Result<(), FlexError> {
    if zeta.len() != model.n_modes() {
        return Err(FlexError::DampingCount { count: zeta.len(), n_modes: model.n_modes() });
    }
    match zeta.iter().position(|z| !(z.is_finite() && *z >= 0.0)) {
        Some(i) => Err(FlexError::BadDamping { mode: i + 1, zeta: zeta[i] }),
        None => Ok(()),
    }
}

/// The continuous flexible state-space at one flow condition.
#[derive(Debug, Clone)]
pub struct FlexStateSpace {
    pub flow: FlowCondition,
    pub n_modes: usize,
    /// 4nm x 4nm.
    pub a: DMatrix<f64>,
    /// 4nm x 14 (Table 14 columns, physical units).
    pub b: DMatrix<f64>,
    /// 5 x 4nm: loads [dL, dY, dRoll, dM, dN] from the state.
    pub c: DMatrix<f64>,
    /// 5 x 14: loads fed through by eta_ddot.
    pub d: DMatrix<f64>,
    /// nm x 14: static equilibrium eta = static_gain u (eta_dot = lag = 0).
    pub static_gain: DMatrix<f64>,
    /// 5 x 14: loads at the static equilibrium.
    pub static_loads: DMatrix<f64>,
}

impl FlexStateSpace {
    pub fn new(model: &AircraftModel, zeta: &[f64], flow: FlowCondition) -> Result<Self, FlexError> {
        check_damping(model, zeta)?;
        let nm = model.n_modes();
        let g = &model.geometry;
        let v = flow.speed_m_s;
        let qd = flow.dynamic_pressure_pa();
        let f = qd * g.sw_m2 * g.cw_m;
        let c1 = g.cw_m / (2.0 * v);
        let c2 = c1 * c1;
        let gf = |var: FlexVar| &model.genforce_flex[var as usize];
        let mu = DVector::from_iterator(nm, model.modes.iter().map(|m| m.mu_kg_m2));
        let stiffness = DMatrix::from_diagonal(&DVector::from_iterator(
            nm,
            model.modes.iter().map(|m| m.mu_kg_m2 * m.omega_rad_s.powi(2)),
        ));
        let damping = DMatrix::from_diagonal(&DVector::from_iterator(
            nm,
            model.modes.iter().zip(zeta).map(|(m, z)| 2.0 * m.mu_kg_m2 * z * m.omega_rad_s),
        ));

        let singular = FlexError::SingularMass { speed_m_s: v, density_kg_m3: flow.density_kg_m3 };
        let m_eff = DMatrix::from_diagonal(&mu) - gf(FlexVar::EtaDdot) * (f * c2);
        let m_inv = m_eff.try_inverse().ok_or(singular)?;

        // Generalized forces per unit of each state block and of u.
        let q_eta = gf(FlexVar::Eta) * f - &stiffness;
        let q_eta_dot = gf(FlexVar::EtaDot) * (f * c1) - &damping;
        let q_lag1 = gf(FlexVar::Lag1) * f;
        let q_lag2 = gf(FlexVar::Lag2) * f;
        let q_u = scaled_rigid_columns(model, v) * f;

        let mut kx = DMatrix::zeros(nm, 4 * nm);
        kx.view_mut((0, 0), (nm, nm)).copy_from(&(&m_inv * &q_eta));
        kx.view_mut((0, nm), (nm, nm)).copy_from(&(&m_inv * &q_eta_dot));
        kx.view_mut((0, 2 * nm), (nm, nm)).copy_from(&(&m_inv * &q_lag1));
        kx.view_mut((0, 3 * nm), (nm, nm)).copy_from(&(&m_inv * &q_lag2));
        let ku = &m_inv * &q_u;

        let mut a = DMatrix::zeros(4 * nm, 4 * nm);
        let eye = DMatrix::<f64>::identity(nm, nm);
        a.view_mut((0, nm), (nm, nm)).copy_from(&eye);
        a.view_mut((nm, 0), (nm, 4 * nm)).copy_from(&kx);
        let b_ref = g.cw_m / 2.0;
        for (n, beta_n) in model.flight.lag_roots.iter().enumerate() {
            let row = (2 + n) * nm;
            a.view_mut((row, nm), (nm, nm)).copy_from(&eye);
            a.view_mut((row, row), (nm, nm)).copy_from(&(&eye * (-(v / b_ref) * beta_n)));
        }
        let mut b = DMatrix::zeros(4 * nm, N_FLEX_INPUTS);
        b.view_mut((nm, 0), (nm, N_FLEX_INPUTS)).copy_from(&ku);

        // Loads: qd S_ref [L_eta eta + c1 L_etadot eta_dot + L_lag1 lag1 + L_lag2 lag2 + c2 L_etaddot eta_ddot].
        let scale = load_scale(model, qd);
        let l = |var: FlexVar| &scale * &model.loads[var as usize];
        let mut c = DMatrix::zeros(5, 4 * nm);
        c.view_mut((0, 0), (5, nm)).copy_from(&l(FlexVar::Eta));
        c.view_mut((0, nm), (5, nm)).copy_from(&(l(FlexVar::EtaDot) * c1));
        c.view_mut((0, 2 * nm), (5, nm)).copy_from(&l(FlexVar::Lag1));
        c.view_mut((0, 3 * nm), (5, nm)).copy_from(&l(FlexVar::Lag2));
        let l_acc = l(FlexVar::EtaDdot) * c2;
        c += &l_acc * &kx;
        let d = &l_acc * &ku;

        let no_eq = FlexError::NoEquilibrium { speed_m_s: v, density_kg_m3: flow.density_kg_m3 };
        let static_gain = (-q_eta).try_inverse().ok_or(no_eq)? * &q_u;
        let static_loads = l(FlexVar::Eta) * &static_gain;
        Ok(FlexStateSpace { flow, n_modes: nm, a, b, c, d, static_gain, static_loads })
    }

    pub fn n_states(&self) -> usize {
        4 * self.n_modes
    }

    /// eta_ddot for a state and input (the eta_dot rows of A x + B u).
    pub fn eta_ddot(&self, x: &DVector<f64>, u: &DVector<f64>) -> DVector<f64> {
        let nm = self.n_modes;
        self.a.rows(nm, nm) * x + self.b.rows(nm, nm) * u
    }

    /// The state at static aeroelastic equilibrium: eta from Table 14's loads, eta_dot = lag = 0.
    pub fn equilibrium_state(&self, u: &DVector<f64>) -> DVector<f64> {
        let mut x = DVector::zeros(self.n_states());
        x.rows_mut(0, self.n_modes).copy_from(&(&self.static_gain * u));
        x
    }
}

/// Table 14's columns with the rate columns made dimensional: `(bw/2V)` on p and r,
/// `(cw/2V)` on q, so that `u` holds rad/s.
fn scaled_rigid_columns(model: &AircraftModel, v: f64) -> DMatrix<f64> {
    let g = &model.geometry;
    let mut m = model.genforce_rigid.clone();
    for (j, col) in GENFORCE_COLUMNS.iter().enumerate() {
        let s = match *col {
            "p" | "r" => g.bw_m / (2.0 * v),
            "q" => g.cw_m / (2.0 * v),
            _ => 1.0,
        };
        m.column_mut(j).scale_mut(s);
    }
    m
}

/// diag(qd Sw [1, 1, bw, cw, bw]): the dimensional scale of each load row.
fn load_scale(model: &AircraftModel, qd: f64) -> DMatrix<f64> {
    let g = &model.geometry;
    let s = qd * g.sw_m2;
    DMatrix::from_diagonal(&DVector::from_vec(vec![s, s, s * g.bw_m, s * g.cw_m, s * g.bw_m]))
}

/// When a cached state transition may be reused: relative changes of V and rho (of the
/// mid-frame flow condition), and of dt. It acts only on the deviation from the static
/// equilibrium (the loads and the equilibrium follow each frame's V and rho exactly). `flows`:
/// how many flow conditions' transitions a stepper keeps (least recently used out), which is
/// what a session's memory is made of ([`FlexStepper::max_cache_bytes`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CacheTolerance {
    pub relative_flow: f64,
    pub relative_dt: f64,
    pub flows: usize,
}

/// Flow conditions a stepper keeps transitions for by default. In turbulence the airspeed
/// wanders over many tolerance bands (conf1's turbulence script: 220-230 m/s) and keeps coming
/// back: with one entry an earlier form of the cache re-discretized every fifth frame, with 16
/// (least recently used out) 63 times in 7201 frames.
pub const DEFAULT_CACHED_FLOWS: usize = 16;

/// Bounds a session's memory at some 1 MB (conf3).
pub const MAX_CACHED_FLOWS: usize = 64;

/// A cache setting no stepper takes; the message names the option (`--cache-tolerance`,
/// `--cached-flows`, the same in the Python API) and the range.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CacheOptionError {
    #[error("--cache-tolerance {0}: give a relative change of V and rho from 0 (no reuse) to below 0.1")]
    Tolerance(f64),
    #[error("--cached-flows {0}: keep at most {MAX_CACHED_FLOWS} flow conditions a session (each some 20 kB)")]
    Flows(usize),
}

impl CacheTolerance {
    /// Reuse only for the very same flow condition and time step: no approximation at all.
    pub const EXACT: CacheTolerance =
        CacheTolerance { relative_flow: 0.0, relative_dt: 0.0, flows: DEFAULT_CACHED_FLOWS };

    /// The default with a user's relative tolerance and number of flow conditions, if given,
    /// checked: what the command line's `--cache-tolerance` and `--cached-flows` and the Python
    /// in-process transport take.
    pub fn with_options(relative_flow: Option<f64>, flows: Option<usize>) -> Result<Self, CacheOptionError> {
        let default = CacheTolerance::default();
        let relative_flow = match relative_flow {
            None => default.relative_flow,
            Some(t) if t.is_finite() && (0.0..0.1).contains(&t) => t,
            Some(t) => return Err(CacheOptionError::Tolerance(t)),
        };
        let flows = match flows {
            None => default.flows,
            Some(n) if n <= MAX_CACHED_FLOWS => n,
            Some(n) => return Err(CacheOptionError::Flows(n)),
        };
        Ok(CacheTolerance { relative_flow, flows, ..default })
    }
}

impl Default for CacheTolerance {
    /// 0.3 % of V or rho, within which the first-order correction leaves an error of some 1e-5
    /// of the transition (its square): over conf1's turbulence script, flown with and without
    /// the cache, no state or load differs by more than 4e-5 of its excursion, and the stepper
    /// computes 19 transitions in 7201 frames (tests/it/jsbsim.rs, README Fidelity).
    fn default() -> Self {
        CacheTolerance { relative_flow: 3e-3, relative_dt: 1e-6, flows: DEFAULT_CACHED_FLOWS }
    }
}

/// What one frame returns: the loads and the modal state at the frame's time t_k, and the
/// loads to apply over the coming frame (those predicted for t_(k+1), where JSBSim's next force
/// evaluation happens).
#[derive(Debug, Clone, PartialEq)]
pub struct FrameOutput {
    pub loads: Loads,
    pub loads_next: Loads,
    pub eta: Modal,
    pub eta_dot: Modal,
}

/// One value per mode, held inline (a slice by `Deref`): a frame allocates nothing (two vectors
/// on the heap were a twentieth of a frame's work).
#[derive(Clone, Copy)]
pub struct Modal {
    len: usize,
    values: [f64; MAX_MODES],
}

/// The most modes a stepper takes (as many per half as [`FlexError::TooManyModes`] allows).
pub const MAX_MODES: usize = 2 * part::MAX_HALF_MODES;

impl Modal {
    /// `len` zeros. Panics beyond [`MAX_MODES`].
    pub fn zeros(len: usize) -> Modal {
        assert!(len <= MAX_MODES, "{len} modes: at most {MAX_MODES}");
        Modal { len, values: [0.0; MAX_MODES] }
    }

    /// A copy of `values`. Panics beyond [`MAX_MODES`].
    pub fn from_slice(values: &[f64]) -> Modal {
        let mut m = Modal::zeros(values.len());
        m.copy_from_slice(values);
        m
    }
}

impl std::ops::Deref for Modal {
    type Target = [f64];
    fn deref(&self) -> &[f64] {
        &self.values[..self.len]
    }
}

impl std::ops::DerefMut for Modal {
    fn deref_mut(&mut self) -> &mut [f64] {
        &mut self.values[..self.len]
    }
}

impl<'a> IntoIterator for &'a Modal {
    type Item = &'a f64;
    type IntoIter = std::slice::Iter<'a, f64>;
    fn into_iter(self) -> Self::IntoIter {
        self.iter()
    }
}

impl PartialEq for Modal {
    fn eq(&self, other: &Modal) -> bool {
        **self == **other
    }
}

impl std::fmt::Debug for Modal {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        (**self).fmt(f)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

    fn conf(name: &str) -> AircraftModel {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("aircraft");
        AircraftModel::load_named(&dir, name).unwrap()
    }

    fn cruise() -> FlowCondition {
        FlowCondition { speed_m_s: 224.6, density_kg_m3: 0.41271 }
    }

    fn inputs() -> RigidInputs {
        RigidInputs::new(0.01, 0.0, [0.01, 0.02, 0.0], Surfaces::elevators(0.02)).unwrap()
    }

    /// The only way to make the core's inputs refuses what is outside its range, by name, in
    /// the order hosts send them; and the stepper and the state space take them on trust.
    #[test]
    fn inputs_are_checked_once_when_made() {
        assert_eq!(FlowCondition::new(224.6, 0.41271).unwrap().speed_m_s(), 224.6);
        for (v, rho, bad) in [(0.0, 0.4, Input::Speed), (f64::NAN, 0.4, Input::Speed), (224.6, 1e-20, Input::Density)] {
            assert_eq!(FlowCondition::new(v, rho).unwrap_err().input, bad);
        }
        let e = FlowCondition::new(1e200, 0.4).unwrap_err().to_string();
        assert!(e.starts_with("speed_m_s = 1e200 m/s is outside its physical range [1, 1000] m/s"), "{e}");
        let ok = RigidInputs::new(0.01, 0.0, [0.01, 0.02, 0.0], Surfaces::elevators(0.02)).unwrap();
        assert_eq!((ok.alpha_rad(), ok.rates_rad_s(), ok.surfaces().deo_rad), (0.01, [0.01, 0.02, 0.0], 0.02));
        let nan = RigidInputs::new(f64::NAN, 0.0, [0.0; 3], Surfaces::default()).unwrap_err();
        assert_eq!((nan.input, nan.value.is_nan()), (Input::Alpha, true));
        let rates = RigidInputs::new(0.0, 0.0, [0.0, 25.0, 0.0], Surfaces::default()).unwrap_err();
        assert_eq!(rates.input, Input::Q);
        let s = Surfaces { drl_rad: 1e300, ..Default::default() };
        let e = RigidInputs::new(0.0, 2.0, [0.0; 3], s).unwrap_err();
        assert_eq!(e.input, Input::Beta, "beta comes before the surfaces");
        let e = RigidInputs::new(0.0, 0.0, [0.0; 3], s).unwrap_err();
        assert_eq!((e.input, e.to_string().starts_with("drl_rad = 1e300 rad")), (Input::Surface(6), true));
    }

    #[test]
    fn zero_state_and_zero_input_give_zero_loads() {
        let m = conf("conf1");
        let s = FlexStateSpace::new(&m, &m.damping_stable, cruise()).unwrap();
        let x = DVector::zeros(s.n_states());
        let mut u = DVector::zeros(N_FLEX_INPUTS);
        assert_eq!(&s.c * &x + &s.d * &u, DVector::zeros(5));
        u[0] = 0.0;
        assert_eq!(s.eta_ddot(&x, &u), DVector::zeros(8));
    }

    #[test]
    fn without_air_the_modes_are_the_structural_oscillators() {
        let m = conf("conf2");
        let zeta = m.damping_stable.clone();
        let s = FlexStateSpace::new(&m, &zeta, FlowCondition { speed_m_s: 224.6, density_kg_m3: 1e-20 }).unwrap();
        let nm = m.n_modes();
        for (i, mode) in m.modes.iter().enumerate() {
            let k = s.a[(nm + i, i)];
            let c = s.a[(nm + i, nm + i)];
            assert!((k + mode.omega_rad_s.powi(2)).abs() < 1e-6 * mode.omega_rad_s.powi(2));
            assert!((c + 2.0 * zeta[i] * mode.omega_rad_s).abs() < 1e-6);
        }
        assert!(s.c.amax() < 1e-6 && s.d.amax() < 1e-6);
    }

    #[test]
    fn the_static_equilibrium_has_no_acceleration() {
        let m = conf("conf3");
        let s = FlexStateSpace::new(&m, &m.damping_stable, cruise()).unwrap();
        let u = inputs().to_vector();
        let x = s.equilibrium_state(&u);
        let xdot = &s.a * &x + &s.b * &u;
        assert!(xdot.amax() < 1e-9, "{xdot}");
    }
}
