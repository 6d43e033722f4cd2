//! The flexible subsystem of the paper (Eqs 28, 51-56, 64): for a flow condition (V, rho) it is
//! linear, `x_dot = A x + B u`, `loads = C x + D u`, with `x = [eta, eta_dot, lag1, lag2]` and
//! `u` the rigid-body variables of Table 14. This module builds that state-space, its static
//! aeroelastic equilibrium, and a stepper that advances it frame by frame at one of three model
//! levels. It knows nothing of sockets, files or JSBSim.

use std::sync::Arc;

use nalgebra::{DMatrix, DVector};

use crate::discretize::{zoh, Discrete};
use crate::model::{AircraftModel, FlexVar, GENFORCE_COLUMNS};

/// Number of rigid inputs to the flexible subsystem: the 14 columns of Table 14 (the first is
/// the constant 1 that carries `C_eta_i_0`).
pub const N_FLEX_INPUTS: usize = GENFORCE_COLUMNS.len();

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FlexError {
    #[error("airspeed {0} m/s must be finite and > 0")]
    BadSpeed(f64),
    #[error("air density {0} kg/m^3 must be finite and > 0")]
    BadDensity(f64),
    #[error("frame time step {0} s must be finite and > 0")]
    BadTimeStep(f64),
    #[error("{count} dampings given for {n_modes} modes")]
    DampingCount { count: usize, n_modes: usize },
    #[error("damping of mode {mode} is {zeta}; it must be finite and >= 0")]
    BadDamping { mode: usize, zeta: f64 },
    #[error("the aerodynamic mass matrix is singular at V = {speed_m_s} m/s, rho = {density_kg_m3} kg/m^3")]
    SingularMass { speed_m_s: f64, density_kg_m3: f64 },
    #[error("no static aeroelastic equilibrium at V = {speed_m_s} m/s, rho = {density_kg_m3} kg/m^3 (divergence: the aerodynamic stiffness cancels the structural one)")]
    NoEquilibrium { speed_m_s: f64, density_kg_m3: f64 },
    #[error("input {name} = {value} is not finite")]
    BadInput { name: &'static str, value: f64 },
    /// Only a diverging damping set (conf1's flutter set) gets here, after many seconds of
    /// exponential growth; the stepper keeps its last finite state, so an equilibrium restarts it.
    #[error("the flexible model diverged: {what} would overflow to a non-finite value (a damping set that flutters?); the state stays at the last finite frame")]
    Diverged { what: &'static str },
}

/// `Err(Diverged)` unless every value is finite: checked before the state is replaced, so that a
/// non-finite number never leaves the stepper and never becomes its state.
fn finite(values: &[f64], what: &'static str) -> Result<(), FlexError> {
    if values.iter().all(|v| v.is_finite()) { Ok(()) } else { Err(FlexError::Diverged { what }) }
}

/// Where the air is: true airspeed and density.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FlowCondition {
    pub speed_m_s: f64,
    pub density_kg_m3: f64,
}

impl FlowCondition {
    pub fn dynamic_pressure_pa(&self) -> f64 {
        0.5 * self.density_kg_m3 * self.speed_m_s * self.speed_m_s
    }

    pub fn check(&self) -> Result<(), FlexError> {
        if !(self.speed_m_s.is_finite() && self.speed_m_s > 0.0) {
            return Err(FlexError::BadSpeed(self.speed_m_s));
        }
        if !(self.density_kg_m3.is_finite() && self.density_kg_m3 > 0.0) {
            return Err(FlexError::BadDensity(self.density_kg_m3));
        }
        Ok(())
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
        [self.dei_rad, self.deo_rad, self.dasi_rad, self.daso_rad, self.daai_rad, self.daao_rad, self.drl_rad, self.dru_rad]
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

/// The rigid-body variables that drive the flexible modes (Eq 64).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct RigidInputs {
    pub alpha_rad: f64,
    pub beta_rad: f64,
    pub p_rad_s: f64,
    pub q_rad_s: f64,
    pub r_rad_s: f64,
    pub surfaces: Surfaces,
}

impl RigidInputs {
    /// The input vector `u` in the column order of Table 14, physical units.
    pub fn to_vector(&self) -> Result<DVector<f64>, FlexError> {
        let mut u = DVector::zeros(N_FLEX_INPUTS);
        self.write_to(&mut u)?;
        Ok(u)
    }

    /// As [`Self::to_vector`], into `u` (the stepper's own, so that a frame allocates nothing).
    fn write_to(&self, u: &mut DVector<f64>) -> Result<(), FlexError> {
        let s = self.surfaces;
        let named = [
            ("constant", 1.0),
            ("alpha", self.alpha_rad),
            ("beta", self.beta_rad),
            ("p", self.p_rad_s),
            ("q", self.q_rad_s),
            ("r", self.r_rad_s),
            ("daai", s.daai_rad),
            ("daao", s.daao_rad),
            ("dei", s.dei_rad),
            ("deo", s.deo_rad),
            ("drl", s.drl_rad),
            ("dru", s.dru_rad),
            ("dasi", s.dasi_rad),
            ("daso", s.daso_rad),
        ];
        if let Some((name, value)) = named.iter().find(|(_, v)| !v.is_finite()) {
            return Err(FlexError::BadInput { name, value: *value });
        }
        for (slot, (_, v)) in u.iter_mut().zip(named) {
            *slot = v;
        }
        Ok(())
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
        flow.check()?;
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
        let stiffness = DMatrix::from_diagonal(&DVector::from_iterator(nm, model.modes.iter().map(|m| m.mu_kg_m2 * m.omega_rad_s.powi(2))));
        let damping = DMatrix::from_diagonal(&DVector::from_iterator(nm, model.modes.iter().zip(zeta).map(|(m, z)| 2.0 * m.mu_kg_m2 * z * m.omega_rad_s)));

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

/// When the cached discrete matrices may be reused: relative changes of V and rho, and of dt.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CacheTolerance {
    pub relative_flow: f64,
    pub relative_dt: f64,
}

impl Default for CacheTolerance {
    /// 0.1 % of V or rho moves the loads by at most about 0.2 %, far inside what the paper's
    /// coefficients (fitted at one Mach number) can claim.
    fn default() -> Self {
        CacheTolerance { relative_flow: 1e-3, relative_dt: 1e-6 }
    }
}

/// What one frame returns: the loads at the start of the frame and the modal state then.
#[derive(Debug, Clone, PartialEq)]
pub struct FrameOutput {
    pub loads: Loads,
    pub eta: Vec<f64>,
    pub eta_dot: Vec<f64>,
}

/// The state-space at one flow condition, and its discretization over one time step (kept apart:
/// a listener that steps by the host's time stamps changes dt without changing the flow).
#[derive(Clone)]
struct Cached {
    flow: FlowCondition,
    space: FlexStateSpace,
    /// [C D]: the loads from z = [x; u].
    loads: Rows,
    /// The discretization over one time step, and [Ad Bd]: the next state from z.
    discrete: Option<(f64, Rows)>,
}

/// A matrix stored by rows for `out = M z`: each output is one dot product over contiguous
/// memory, which the compiler vectorizes; a frame is two of these products.
#[derive(Clone)]
struct Rows {
    cols: usize,
    values: Vec<f64>,
}

impl Rows {
    /// [left right], row by row.
    fn beside(left: &DMatrix<f64>, right: &DMatrix<f64>) -> Rows {
        let cols = left.ncols() + right.ncols();
        let mut values = Vec::with_capacity(left.nrows() * cols);
        for i in 0..left.nrows() {
            values.extend(left.row(i).iter());
            values.extend(right.row(i).iter());
        }
        Rows { cols, values }
    }

    fn apply(&self, z: &[f64], out: &mut [f64]) {
        for (o, row) in out.iter_mut().zip(self.values.chunks_exact(self.cols)) {
            *o = dot(row, z);
        }
    }
}

/// Eight partial sums: enough independent additions in flight to hide their latency.
fn dot(a: &[f64], b: &[f64]) -> f64 {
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

/// Advances one aircraft's flexible states frame by frame (one per session or run).
#[derive(Clone)]
pub struct FlexStepper {
    model: Arc<AircraftModel>,
    zeta: Vec<f64>,
    level: Level,
    tolerance: CacheTolerance,
    x: DVector<f64>,
    /// Scratch for one frame: the inputs, then z = [x; u], the loads and the next state.
    u: DVector<f64>,
    z: Vec<f64>,
    y: [f64; 5],
    next: Vec<f64>,
    cache: Vec<Cached>,
    discretizations: u64,
}

impl FlexStepper {
    pub fn new(model: Arc<AircraftModel>, zeta: Vec<f64>, level: Level) -> Result<Self, FlexError> {
        check_damping(&model, &zeta)?;
        let n = 4 * model.n_modes();
        let (x, u) = (DVector::zeros(n), DVector::zeros(N_FLEX_INPUTS));
        let (z, next) = (vec![0.0; n + N_FLEX_INPUTS], vec![0.0; n]);
        Ok(FlexStepper { model, zeta, level, tolerance: CacheTolerance::default(), x, u, z, y: [0.0; 5], next, cache: Vec::new(), discretizations: 0 })
    }

    pub fn with_tolerance(mut self, tolerance: CacheTolerance) -> Self {
        self.tolerance = tolerance;
        self
    }

    pub fn level(&self) -> Level {
        self.level
    }

    /// The state `[eta, eta_dot, lag1, lag2]`.
    pub fn state(&self) -> &DVector<f64> {
        &self.x
    }

    /// How many times the discrete matrices were computed (for tests and benchmarks).
    pub fn discretizations(&self) -> u64 {
        self.discretizations
    }

    /// Starts from the static aeroelastic equilibrium of a rigid state (zero at the rigid level).
    pub fn set_equilibrium(&mut self, flow: FlowCondition, inputs: &RigidInputs) -> Result<(), FlexError> {
        self.equilibrium(flow, inputs).map(|_| ())
    }

    /// As [`Self::set_equilibrium`], returning the loads and modal state there (the coupled trim
    /// feeds these loads back to the rigid side until they settle).
    pub fn equilibrium(&mut self, flow: FlowCondition, inputs: &RigidInputs) -> Result<FrameOutput, FlexError> {
        let u = inputs.to_vector()?;
        let nm = self.model.n_modes();
        if self.level == Level::Rigid {
            self.x = DVector::zeros(self.x.len());
            return Ok(FrameOutput { loads: Loads::default(), eta: vec![0.0; nm], eta_dot: vec![0.0; nm] });
        }
        let space = FlexStateSpace::new(&self.model, &self.zeta, flow)?;
        let x = space.equilibrium_state(&u);
        let loads = &space.static_loads * &u;
        finite(x.as_slice(), "the equilibrium modal state")?;
        finite(loads.as_slice(), "the equilibrium loads")?;
        self.x = x;
        Ok(FrameOutput { loads: Loads::from_slice(loads.as_slice()), eta: self.x.rows(0, nm).iter().copied().collect(), eta_dot: vec![0.0; nm] })
    }

    /// Loads at the start of the frame from (x_k, inputs_k); then x_k -> x_{k+1} with the
    /// inputs held over `dt_s` (exact zero-order hold): [`Self::output`] then [`Self::advance`].
    pub fn step(&mut self, flow: FlowCondition, inputs: &RigidInputs, dt_s: f64) -> Result<FrameOutput, FlexError> {
        // Checked before anything changes, so that an error leaves the state as it was.
        check_time_step(dt_s)?;
        flow.check()?;
        inputs.write_to(&mut self.u)?;
        let out = self.output_u(flow)?;
        self.advance_u(flow, dt_s)?;
        Ok(out)
    }

    /// The loads and modal state now, from the current state and `inputs`, without advancing.
    /// At the quasi-static level the state is first put at the static equilibrium of `inputs`.
    pub fn output(&mut self, flow: FlowCondition, inputs: &RigidInputs) -> Result<FrameOutput, FlexError> {
        flow.check()?;
        inputs.write_to(&mut self.u)?;
        self.output_u(flow)
    }

    /// x -> x after `dt_s` with `inputs` held (exact zero-order hold). Only the dynamic level has
    /// a state of its own to advance; the others are set by [`Self::output`].
    pub fn advance(&mut self, flow: FlowCondition, inputs: &RigidInputs, dt_s: f64) -> Result<(), FlexError> {
        flow.check()?;
        check_time_step(dt_s)?;
        inputs.write_to(&mut self.u)?;
        self.advance_u(flow, dt_s)
    }

    /// [`Self::output`] for the checked inputs in `self.u`.
    fn output_u(&mut self, flow: FlowCondition) -> Result<FrameOutput, FlexError> {
        let nm = self.model.n_modes();
        if self.level == Level::Rigid {
            return Ok(FrameOutput { loads: Loads::default(), eta: vec![0.0; nm], eta_dot: vec![0.0; nm] });
        }
        let cached = refresh(&mut self.cache, &self.model, &self.zeta, self.tolerance.relative_flow, flow)?;
        let space = &cached.space;
        if self.level == Level::QuasiStatic {
            let x = space.equilibrium_state(&self.u);
            let loads = &space.static_loads * &self.u;
            finite(x.as_slice(), "the equilibrium modal state")?;
            finite(loads.as_slice(), "the loads")?;
            self.x = x;
            return Ok(FrameOutput { loads: Loads::from_slice(loads.as_slice()), eta: self.x.rows(0, nm).iter().copied().collect(), eta_dot: vec![0.0; nm] });
        }
        fill_z(&mut self.z, &self.x, &self.u);
        cached.loads.apply(&self.z, &mut self.y);
        // x_k was finite when it was stored; the loads are checked before anyone uses them.
        finite(&self.y, "the loads")?;
        Ok(FrameOutput {
            loads: Loads::from_slice(&self.y),
            eta: self.x.rows(0, nm).iter().copied().collect(),
            eta_dot: self.x.rows(nm, nm).iter().copied().collect(),
        })
    }

    /// [`Self::advance`] for the checked inputs in `self.u`.
    fn advance_u(&mut self, flow: FlowCondition, dt_s: f64) -> Result<(), FlexError> {
        if self.level != Level::Dynamic {
            return Ok(());
        }
        let relative_dt = self.tolerance.relative_dt;
        let cached = refresh(&mut self.cache, &self.model, &self.zeta, self.tolerance.relative_flow, flow)?;
        let entry = match cached.discrete.take() {
            Some((cached_dt, d)) if near(dt_s, cached_dt, relative_dt) => (cached_dt, d),
            _ => {
                self.discretizations += 1;
                let Discrete { ad, bd } = zoh(&cached.space.a, &cached.space.b, dt_s);
                (dt_s, Rows::beside(&ad, &bd))
            }
        };
        let (_, step) = cached.discrete.insert(entry);
        fill_z(&mut self.z, &self.x, &self.u);
        step.apply(&self.z, &mut self.next);
        finite(&self.next, "the next modal state")?;
        self.x.as_mut_slice().copy_from_slice(&self.next);
        Ok(())
    }
}

/// z = [x; u], the vector both of a frame's products take. A free function over the fields, as
/// the cache is borrowed when it is called.
fn fill_z(z: &mut [f64], x: &DVector<f64>, u: &DVector<f64>) {
    let (zx, zu) = z.split_at_mut(x.len());
    zx.copy_from_slice(x.as_slice());
    zu.copy_from_slice(u.as_slice());
}

/// Flow conditions a stepper keeps matrices for. In turbulence the airspeed wanders over some
/// 45 tolerance bands (conf1's turbulence script: 220-230 m/s) and keeps coming back: with one
/// entry it re-discretized every fifth frame, with 16 (least recently used out) 63 times in
/// 7201 frames. About 33 kB an entry (conf3): at most half a megabyte a session.
const CACHED_FLOWS: usize = 16;

/// The cached state-space within the tolerance of `flow` (the most recently used last), built
/// when there is none. A free function over the fields, so that the state can be updated while
/// the cache is borrowed.
fn refresh<'c>(cache: &'c mut Vec<Cached>, model: &AircraftModel, zeta: &[f64], relative_flow: f64, flow: FlowCondition) -> Result<&'c mut Cached, FlexError> {
    let fits = |c: &Cached| near(flow.speed_m_s, c.flow.speed_m_s, relative_flow) && near(flow.density_kg_m3, c.flow.density_kg_m3, relative_flow);
    // Most frames hit the entry of the frame before: looked at first, and left in place.
    match cache.iter().rposition(fits) {
        Some(i) if i + 1 < cache.len() => {
            let hit = cache.remove(i);
            cache.push(hit);
        }
        Some(_) => {}
        None => {
            let space = FlexStateSpace::new(model, zeta, flow)?;
            if cache.len() == CACHED_FLOWS {
                cache.remove(0);
            }
            cache.push(Cached { flow, loads: Rows::beside(&space.c, &space.d), space, discrete: None });
        }
    }
    let last = cache.len() - 1;
    Ok(&mut cache[last])
}

fn near(a: f64, b: f64, relative: f64) -> bool {
    (a - b).abs() <= relative * b.abs()
}

fn check_time_step(dt_s: f64) -> Result<(), FlexError> {
    if dt_s.is_finite() && dt_s > 0.0 { Ok(()) } else { Err(FlexError::BadTimeStep(dt_s)) }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

    fn conf(name: &str) -> Arc<AircraftModel> {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("aircraft");
        Arc::new(AircraftModel::load_named(&dir, name).unwrap())
    }

    fn cruise() -> FlowCondition {
        FlowCondition { speed_m_s: 224.6, density_kg_m3: 0.41271 }
    }

    fn inputs() -> RigidInputs {
        RigidInputs { alpha_rad: 0.01, q_rad_s: 0.02, p_rad_s: 0.01, surfaces: Surfaces::elevators(0.02), ..Default::default() }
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
        let u = inputs().to_vector().unwrap();
        let x = s.equilibrium_state(&u);
        let xdot = &s.a * &x + &s.b * &u;
        assert!(xdot.amax() < 1e-9, "{xdot}");
    }

    #[test]
    fn levels_differ_as_documented() {
        let m = conf("conf1");
        let mut rigid = FlexStepper::new(m.clone(), m.damping_stable.clone(), Level::Rigid).unwrap();
        let mut quasi = FlexStepper::new(m.clone(), m.damping_stable.clone(), Level::QuasiStatic).unwrap();
        let mut dynamic = FlexStepper::new(m.clone(), m.damping_stable.clone(), Level::Dynamic).unwrap();
        let r = rigid.step(cruise(), &inputs(), 1.0 / 120.0).unwrap();
        assert_eq!(r.loads, Loads::default());
        let q = quasi.step(cruise(), &inputs(), 1.0 / 120.0).unwrap();
        assert!(q.loads.lift_n.abs() > 0.0 && q.eta_dot.iter().all(|v| *v == 0.0));
        // Held constant long enough, the dynamic level settles on the quasi-static answer.
        let mut last = None;
        for _ in 0..120 * 200 {
            last = Some(dynamic.step(cruise(), &inputs(), 1.0 / 120.0).unwrap());
        }
        let d = last.unwrap();
        for (a, b) in d.eta.iter().zip(&q.eta) {
            assert!((a - b).abs() < 1e-6 * (1.0 + b.abs()), "{a} vs {b}");
        }
        assert!((d.loads.pitch_n_m - q.loads.pitch_n_m).abs() < 1e-3 * q.loads.pitch_n_m.abs());
    }

    #[test]
    fn the_equilibrium_loads_are_those_of_the_quasi_static_level() {
        let m = conf("conf2");
        let mut quasi = FlexStepper::new(m.clone(), m.damping_stable.clone(), Level::QuasiStatic).unwrap();
        let mut dynamic = FlexStepper::new(m.clone(), m.damping_stable.clone(), Level::Dynamic).unwrap();
        let q = quasi.step(cruise(), &inputs(), 0.01).unwrap();
        let e = dynamic.equilibrium(cruise(), &inputs()).unwrap();
        assert_eq!(e, q);
        let first = dynamic.step(cruise(), &inputs(), 0.01).unwrap();
        assert!((first.loads.pitch_n_m - e.loads.pitch_n_m).abs() < 1e-6 * e.loads.pitch_n_m.abs());
        let mut rigid = FlexStepper::new(m.clone(), m.damping_stable.clone(), Level::Rigid).unwrap();
        assert_eq!(rigid.equilibrium(cruise(), &inputs()).unwrap().loads, Loads::default());
    }

    #[test]
    fn the_cache_is_reused_within_tolerance_and_refreshed_outside() {
        let m = conf("conf1");
        let mut s = FlexStepper::new(m.clone(), m.damping_stable.clone(), Level::Dynamic).unwrap();
        let mut flow = cruise();
        s.step(flow, &inputs(), 0.01).unwrap();
        flow.speed_m_s *= 1.0 + 1e-4;
        s.step(flow, &inputs(), 0.01).unwrap();
        assert_eq!(s.discretizations(), 1);
        flow.speed_m_s *= 1.01;
        s.step(flow, &inputs(), 0.01).unwrap();
        s.step(flow, &inputs(), 0.02).unwrap();
        assert_eq!(s.discretizations(), 3);
        // Back at cruise: its matrices are still there (for the dt they were made for).
        s.step(cruise(), &inputs(), 0.01).unwrap();
        assert_eq!(s.discretizations(), 3);
        // Beyond the capacity, the least recently used go first.
        for k in 1..=CACHED_FLOWS {
            s.step(FlowCondition { speed_m_s: 100.0 + k as f64, ..cruise() }, &inputs(), 0.01).unwrap();
        }
        assert_eq!(s.discretizations(), 3 + CACHED_FLOWS as u64);
        s.step(cruise(), &inputs(), 0.01).unwrap();
        assert_eq!(s.discretizations(), 4 + CACHED_FLOWS as u64);
    }

    #[test]
    fn bad_inputs_are_errors() {
        let m = conf("conf1");
        let mut s = FlexStepper::new(m.clone(), m.damping_stable.clone(), Level::Dynamic).unwrap();
        let nan = RigidInputs { alpha_rad: f64::NAN, ..Default::default() };
        assert!(matches!(s.step(cruise(), &nan, 0.01), Err(FlexError::BadInput { name: "alpha", .. })));
        let still = FlowCondition { speed_m_s: 0.0, ..cruise() };
        assert_eq!(s.step(still, &inputs(), 0.01), Err(FlexError::BadSpeed(0.0)));
        assert_eq!(s.step(cruise(), &inputs(), -1.0), Err(FlexError::BadTimeStep(-1.0)));
        assert!(FlexStepper::new(m.clone(), vec![0.1; 3], Level::Dynamic).is_err());
    }

    #[test]
    fn a_diverging_state_is_an_error_and_never_a_non_finite_output() {
        let m = conf("conf1");
        let flutter = m.damping_flutter.clone().unwrap();
        let mut s = FlexStepper::new(m.clone(), flutter, Level::Dynamic).unwrap();
        // The flutter modes grow as e^(0.73 t): f64 overflows after about 1000 s, reached in
        // steps of 1 s. Every frame up to there is finite; then each is refused, unchanged.
        let mut frames = 0;
        let error = loop {
            match s.step(cruise(), &inputs(), 1.0) {
                Ok(out) => {
                    assert!(out.loads.to_array().iter().chain(&out.eta).chain(&out.eta_dot).all(|v| v.is_finite()));
                    frames += 1;
                    assert!(frames < 5000, "no divergence");
                }
                Err(e) => break e,
            }
        };
        assert!(frames > 500, "diverged after {frames} frames");
        assert!(matches!(error, FlexError::Diverged { .. }), "{error}");
        let kept = s.state().clone();
        assert!(kept.iter().all(|v| v.is_finite()));
        assert_eq!(s.step(cruise(), &inputs(), 1.0), Err(error));
        assert_eq!(s.state(), &kept);
        // An equilibrium restarts it from a finite state.
        s.set_equilibrium(cruise(), &inputs()).unwrap();
        assert!(s.step(cruise(), &inputs(), 1.0 / 120.0).is_ok());
    }
}
