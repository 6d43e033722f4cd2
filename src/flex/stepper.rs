//! [`FlexStepper`]: one aircraft's flexible state, advanced frame by frame from the rigid
//! states JSBSim flies.
//!
//! A frame k brings the rigid state at t_k. The stepper advances the flexible state from t_(k-1)
//! to t_k, with the inputs taken linear between the two frames (first-order hold: exact for a
//! ramp, second-order accurate for any smooth input), computes the loads at t_k from that state
//! and the frame's own V and rho, and predicts the loads at t_(k+1), which is where JSBSim will
//! use them: it applies the loads it is given in its next force evaluation, at the end of its
//! next step (docs/coupling.md derives the exchange and its order).
//!
//! The advance splits the state into its static aeroelastic equilibrium at the frame's flow and
//! inputs, computed exactly every frame, and what is left, which the exact solution of the
//! linear system carries over the frame: its transition, and what the equilibrium's rate of
//! change adds. Only those two matrices are cached per flow condition (with their first-order
//! correction for the flow's change): the large static part of the loads (conf3's pitching
//! moment is about -1.4e5 N m at trim) follows V and rho exactly, and a cached matrix only acts
//! on the small remainder and on the rate.

use std::sync::Arc;

use nalgebra::{DMatrix, DVector};

use super::part::{MAX_HALF_MODES, Part, Scalars};
use super::{
    CacheTolerance, FlexError, FlowCondition, FrameOutput, Level, Loads, Modal, N_FLEX_INPUTS, RigidInputs,
    check_damping,
};
use crate::model::AircraftModel;

/// Advances one aircraft's flexible states frame by frame (one per session or run).
#[derive(Clone)]
pub struct FlexStepper {
    model: Arc<AircraftModel>,
    level: Level,
    tolerance: CacheTolerance,
    parts: Vec<Part>,
    /// The last frame; `next` is where a frame is computed before it is committed by a swap,
    /// so that a frame that fails changes nothing.
    now: Snapshot,
    next: Snapshot,
    /// Whether `now` is a stepped frame (else an equilibrium or the start: nothing to advance
    /// from, no trend to extrapolate).
    stepped: bool,
    cache: Vec<Cached>,
    discretizations: u64,
    z: Vec<f64>,
}

/// One frame, per half: the state [eta, eta_dot, lag1, lag2], the inputs' generalized forces,
/// the static equilibrium eta; and the frame's flow, loads and the time to the next frame.
#[derive(Clone)]
struct Snapshot {
    x: Vec<Vec<f64>>,
    input_forces: Vec<Vec<f64>>,
    eta_static: Vec<Vec<f64>>,
    flow: FlowCondition,
    loads: [f64; 5],
    dt_next_s: f64,
}

/// Each half's frame at one flow condition: the transition Ad = exp(A dt_s) and what a unit
/// rate of the static equilibrium adds over the frame, G = (I - Ad) A^-1 [I; 0; 0; 0], with their
/// derivatives with respect to V and rho there: within the tolerance the frame is
/// [Ad | G] + d[Ad | G]/dV (V - V0) + d[Ad | G]/drho (rho - rho0), off by the square of the
/// flow's change.
#[derive(Clone)]
struct Cached {
    flow: FlowCondition,
    dt_s: f64,
    halves: Vec<Columns>,
}

/// A half's corrected frame [Ad G | d/dV | d/drho] (n x 3(n + nm)) by columns: the product is
/// a sum of columns scaled by z's entries, vectorized down the rows with no horizontal sums
/// (with a dot product per row, conf3's frame took a quarter more instructions).
#[derive(Clone)]
struct Columns {
    n: usize,
    values: Vec<f64>,
}

impl Columns {
    /// out = [Ad G | d/dV | d/drho] z.
    #[inline(always)]
    fn apply(&self, z: &[f64], out: &mut [f64]) {
        // The halves have 16 or 20 states: with the size known at compile time the sums stay in
        // registers. Written as blocks of four rows, the compiler keeps each block in vector
        // registers; written row by row, it paired rows five apart and shuffled them every
        // column (twice the instructions).
        match self.n {
            16 => self.apply_blocks::<4>(z, out),
            20 => self.apply_blocks::<5>(z, out),
            _ => self.apply_any(z, out),
        }
    }

    #[inline(always)]
    fn apply_blocks<const B: usize>(&self, z: &[f64], out: &mut [f64]) {
        let mut acc = [[0.0; 4]; B];
        for (col, &zj) in self.values.chunks_exact(4 * B).zip(z) {
            for (a, c) in acc.iter_mut().zip(col.chunks_exact(4)) {
                for l in 0..4 {
                    a[l] += c[l] * zj;
                }
            }
        }
        for (o, a) in out.chunks_exact_mut(4).zip(&acc) {
            o.copy_from_slice(a);
        }
    }

    fn apply_any(&self, z: &[f64], out: &mut [f64]) {
        out.fill(0.0);
        for (col, &zj) in self.values.chunks_exact(self.n).zip(z) {
            out.iter_mut().zip(col).for_each(|(o, c)| *o += c * zj);
        }
    }
}

impl FlexStepper {
    pub fn new(model: Arc<AircraftModel>, zeta: Vec<f64>, level: Level) -> Result<Self, FlexError> {
        check_damping(&model, &zeta)?;
        let parts = Part::split(&model, &zeta).ok_or(FlexError::NoEigenbasis)?;
        let per_half = |len: &dyn Fn(&Part) -> usize| parts.iter().map(|p| vec![0.0; len(p)]).collect::<Vec<_>>();
        let snapshot = Snapshot {
            x: per_half(&|p| p.n_states()),
            input_forces: per_half(&|p| p.n_modes()),
            eta_static: per_half(&|p| p.n_modes()),
            // No flow condition yet (outside the type's range on purpose): read only once a
            // frame or an equilibrium has set it.
            flow: FlowCondition { speed_m_s: 0.0, density_kg_m3: 0.0 },
            loads: [0.0; 5],
            dt_next_s: 0.0,
        };
        if let Some(p) = parts.iter().find(|p| p.n_modes() > MAX_HALF_MODES) {
            return Err(FlexError::TooManyModes { found: p.n_modes(), max: MAX_HALF_MODES });
        }
        let columns = parts.iter().map(|p| p.n_states() + p.n_modes()).max().unwrap_or(0);
        let z = vec![0.0; 3 * columns];
        Ok(FlexStepper {
            model,
            level,
            tolerance: CacheTolerance::default(),
            parts,
            next: snapshot.clone(),
            now: snapshot,
            stepped: false,
            cache: Vec::new(),
            discretizations: 0,
            z,
        })
    }

    /// The same stepper with another cache tolerance (`CacheTolerance::EXACT`: a transition is
    /// reused only for the very same flow condition and time step, as if there were no cache).
    pub fn with_cache_tolerance(mut self, tolerance: CacheTolerance) -> Self {
        self.tolerance = tolerance;
        self
    }

    /// The state `[eta, eta_dot, lag1, lag2]`, modes in the model's order.
    pub fn state(&self) -> DVector<f64> {
        let nm = self.model.n_modes();
        let mut x = DVector::zeros(4 * nm);
        for (p, xp) in self.parts.iter().zip(&self.now.x) {
            let pm = p.n_modes();
            for (k, v) in xp.iter().enumerate() {
                x[(k / pm) * nm + p.modes[k % pm]] = *v;
            }
        }
        x
    }

    /// The most memory the cache of transitions takes (`flows` entries of [Ad G | d/dV | d/drho]
    /// per half, n x 3(n + nm)): what a session's size is made of (conf3 at 16 flows: 315 kB;
    /// the rest of a stepper is some 10 kB).
    pub fn max_cache_bytes(&self) -> usize {
        let entry: usize = self
            .parts
            .iter()
            .map(|p| 3 * p.n_states() * (p.n_states() + p.n_modes()) * std::mem::size_of::<f64>())
            .sum();
        entry * self.tolerance.flows
    }

    /// How many times a state transition was computed (for tests and benchmarks).
    pub fn discretizations(&self) -> u64 {
        self.discretizations
    }

    /// Whether the next frame at `flow` would compute a state transition (the expensive part of a
    /// frame, five matrix exponentials per half), without computing anything: the daemon asks
    /// before a frame, to refuse it cheaply once a session has spent its compute budget.
    /// `elapsed_s` as in [`Self::step_after`]; None for [`Self::step`] (the last frame's time step).
    /// An equilibrium never computes one.
    pub fn would_discretize(&self, flow: FlowCondition, elapsed_s: Option<f64>) -> bool {
        if self.level != Level::Dynamic || !self.stepped {
            return false;
        }
        let elapsed = elapsed_s.unwrap_or(self.now.dt_next_s);
        self.cached(self.mid_flow(flow), elapsed).is_none()
    }

    /// The flow condition halfway from the last frame to one at `flow`, where a frame's transition is taken.
    fn mid_flow(&self, flow: FlowCondition) -> FlowCondition {
        FlowCondition {
            speed_m_s: 0.5 * (self.now.flow.speed_m_s + flow.speed_m_s),
            density_kg_m3: 0.5 * (self.now.flow.density_kg_m3 + flow.density_kg_m3),
        }
    }

    /// The cached transition that serves a frame at `mid` over `elapsed`, the newest first.
    fn cached(&self, mid: FlowCondition, elapsed: f64) -> Option<usize> {
        let t = self.tolerance;
        self.cache.iter().rposition(|c| {
            near(mid.speed_m_s, c.flow.speed_m_s, t.relative_flow)
                && near(mid.density_kg_m3, c.flow.density_kg_m3, t.relative_flow)
                && near(elapsed, c.dt_s, t.relative_dt)
        })
    }

    /// Starts from the static aeroelastic equilibrium of a rigid state (zero at the rigid level).
    pub fn set_equilibrium(&mut self, flow: FlowCondition, inputs: &RigidInputs) -> Result<(), FlexError> {
        self.equilibrium(flow, inputs).map(|_| ())
    }

    /// As [`Self::set_equilibrium`], returning the loads and modal state there (the coupled trim
    /// feeds these loads back to the rigid side until they settle). The next frame starts from
    /// here without advancing.
    pub fn equilibrium(&mut self, flow: FlowCondition, inputs: &RigidInputs) -> Result<FrameOutput, FlexError> {
        let u = inputs.to_array();
        if self.level != Level::Rigid {
            let s = Scalars::new(&self.model, flow.speed_m_s, flow.density_kg_m3);
            self.statics(&s, flow, &u)?;
            for h in 0..self.parts.len() {
                set_static(&mut self.next.x[h], &self.next.eta_static[h]);
            }
            self.next.loads = self.static_loads(&s);
        } else {
            self.next.x.iter_mut().for_each(|x| x.fill(0.0));
            self.next.loads = [0.0; 5];
        }
        finite(self.next.x.iter().flatten(), "the equilibrium modal state")?;
        finite(self.next.loads.iter(), "the equilibrium loads")?;
        self.next.flow = flow;
        std::mem::swap(&mut self.now, &mut self.next);
        self.stepped = false;
        Ok(self.output_of(&self.now, self.now.loads))
    }

    /// Frame k of a lockstep run: `dt_s` is the time from this frame to the next; the state is
    /// advanced from the last frame over the time that frame gave.
    pub fn step(&mut self, flow: FlowCondition, inputs: &RigidInputs, dt_s: f64) -> Result<FrameOutput, FlexError> {
        self.frame(flow, inputs, None, dt_s, &mut |_| Ok(()))
    }

    /// [`FlexStepper::step`], committed only if `accept` takes the frame's output: what runs on
    /// it (a control law) fails with the frame, and a refused frame changes nothing.
    pub fn step_accepting(
        &mut self,
        flow: FlowCondition,
        inputs: &RigidInputs,
        dt_s: f64,
        accept: &mut dyn FnMut(&FrameOutput) -> Result<(), FlexError>,
    ) -> Result<FrameOutput, FlexError> {
        self.frame(flow, inputs, None, dt_s, accept)
    }

    /// Starts a run at the static equilibrium of this frame, as its first frame: the next one
    /// ([`Self::step_after`]) advances from here. (A real-time host's first frame; a lockstep
    /// client sends an Equilibrium, then Step 0 at the same time.)
    pub fn start(&mut self, flow: FlowCondition, inputs: &RigidInputs) -> Result<FrameOutput, FlexError> {
        self.equilibrium(flow, inputs)?;
        // Nothing to advance from and no trend yet: neither time is used.
        self.frame(flow, inputs, Some(1.0), 1.0, &mut |_| Ok(()))
    }

    /// A frame `elapsed_s` after the last one, the next expected `dt_next_s` later (a real-time
    /// host's time stamps).
    pub fn step_after(
        &mut self,
        flow: FlowCondition,
        inputs: &RigidInputs,
        elapsed_s: f64,
        dt_next_s: f64,
    ) -> Result<FrameOutput, FlexError> {
        self.step_after_accepting(flow, inputs, elapsed_s, dt_next_s, &mut |_| Ok(()))
    }

    /// [`FlexStepper::step_after`], committed only if `accept` takes the output (as
    /// [`FlexStepper::step_accepting`]).
    pub fn step_after_accepting(
        &mut self,
        flow: FlowCondition,
        inputs: &RigidInputs,
        elapsed_s: f64,
        dt_next_s: f64,
        accept: &mut dyn FnMut(&FrameOutput) -> Result<(), FlexError>,
    ) -> Result<FrameOutput, FlexError> {
        check_time_step(elapsed_s)?;
        self.frame(flow, inputs, Some(elapsed_s), dt_next_s, accept)
    }

    /// The static equilibrium eta of each half at this frame, into `next`.
    #[inline(always)]
    fn statics(&mut self, s: &Scalars, flow: FlowCondition, u: &[f64; N_FLEX_INPUTS]) -> Result<(), FlexError> {
        for (h, p) in self.parts.iter().enumerate() {
            if !p.static_eta(s, u, &mut self.next.eta_static[h], &mut self.next.input_forces[h]) {
                return Err(FlexError::NoEquilibrium { speed_m_s: flow.speed_m_s, density_kg_m3: flow.density_kg_m3 });
            }
        }
        Ok(())
    }

    fn static_loads(&self, s: &Scalars) -> [f64; 5] {
        let mut loads = [0.0; 5];
        let mut y = [0.0; 5];
        for (h, p) in self.parts.iter().enumerate() {
            p.static_loads(s, &self.next.eta_static[h], &mut y[..p.loads.len()]);
            for (k, &r) in p.loads.iter().enumerate() {
                loads[r] = y[k];
            }
        }
        loads
    }

    /// One frame. With x_s the static equilibrium of the frame's inputs at its flow (exact),
    /// moving linearly from the last frame's at r = (eta_s,k - eta_s,(k-1)) / dt (the inputs'
    /// first-order hold), the state that rests under that motion is x1 = A^-1 [r; 0; 0; 0], the
    /// rest e = x - x_s - x1 obeys e_dot = A e, and over the frame
    /// `x_k = x_s,k + Ad (x_(k-1) - x_s,(k-1)) + G r` with Ad = exp(A dt), G = (I - Ad) A^-1
    /// [I; 0; 0; 0]: exact for a ramp input at a constant flow condition. Ad and G come from the
    /// cache (at the mid-frame flow condition, corrected to first order for its distance from the
    /// cached one) and act only on what is left once the equilibrium is taken out, and on its
    /// rate. The transition waits only for the static equilibrium's solve: with x1 computed by a
    /// second solve every frame, it waited for both, and the frame took a fifth longer.
    fn frame(
        &mut self,
        flow: FlowCondition,
        inputs: &RigidInputs,
        elapsed_s: Option<f64>,
        dt_next_s: f64,
        accept: &mut dyn FnMut(&FrameOutput) -> Result<(), FlexError>,
    ) -> Result<FrameOutput, FlexError> {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx") {
            // SAFETY: the CPU has AVX, checked just above.
            return unsafe { self.frame_avx(flow, inputs, elapsed_s, dt_next_s, accept) };
        }
        self.frame_any(flow, inputs, elapsed_s, dt_next_s, accept)
    }

    /// The same frame compiled for AVX, whose products go four wide instead of two (conf3's
    /// frame: 7,747 instructions instead of 10,893). Rust never fuses or reorders a floating-point
    /// operation it is not asked to, whatever the target features, so every number is the bit
    /// the baseline build gives: the same run on any x86-64 machine (tested).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx")]
    unsafe fn frame_avx(
        &mut self,
        flow: FlowCondition,
        inputs: &RigidInputs,
        elapsed_s: Option<f64>,
        dt_next_s: f64,
        accept: &mut dyn FnMut(&FrameOutput) -> Result<(), FlexError>,
    ) -> Result<FrameOutput, FlexError> {
        self.frame_any(flow, inputs, elapsed_s, dt_next_s, accept)
    }

    #[inline(always)]
    fn frame_any(
        &mut self,
        flow: FlowCondition,
        inputs: &RigidInputs,
        elapsed_s: Option<f64>,
        dt_next_s: f64,
        accept: &mut dyn FnMut(&FrameOutput) -> Result<(), FlexError>,
    ) -> Result<FrameOutput, FlexError> {
        // Checked before anything changes, so that an error leaves the stepper as it was (the
        // flow and the inputs were checked when they were made).
        check_time_step(dt_next_s)?;
        let u = inputs.to_array();
        let elapsed = elapsed_s.unwrap_or(self.now.dt_next_s);
        if self.level == Level::Rigid {
            let out = FrameOutput {
                loads: Loads::default(),
                loads_next: Loads::default(),
                eta: Modal::zeros(self.model.n_modes()),
                eta_dot: Modal::zeros(self.model.n_modes()),
            };
            accept(&out)?;
            return Ok(out);
        }
        let s = Scalars::new(&self.model, flow.speed_m_s, flow.density_kg_m3);
        self.statics(&s, flow, &u)?;

        let (mut fresh, mut found) = (None, None);
        if self.level == Level::QuasiStatic {
            for h in 0..self.parts.len() {
                set_static(&mut self.next.x[h], &self.next.eta_static[h]);
            }
        } else if self.stepped {
            let mid = self.mid_flow(flow);
            found = self.cached(mid, elapsed);
            let transition = match found {
                Some(i) => &self.cache[i],
                None => &*fresh.insert(discretize(&self.model, &self.parts, mid, elapsed)?),
            };
            let (dv, drho) =
                (mid.speed_m_s - transition.flow.speed_m_s, mid.density_kg_m3 - transition.flow.density_kg_m3);
            for (h, p) in self.parts.iter().enumerate() {
                let (nm, n) = (p.n_modes(), p.n_states());
                let (now, next) = (&self.now, &mut self.next);
                // z = [e; r; (V - V0) [e; r]; (rho - rho0) [e; r]]: e the state less its last
                // static equilibrium, r the equilibrium's rate over the frame.
                let w = n + nm;
                let (base, by_flow) = self.z[..3 * w].split_at_mut(w);
                let (e, rate) = base.split_at_mut(n);
                e.copy_from_slice(&now.x[h]);
                for (e, eta) in e.iter_mut().zip(&now.eta_static[h]) {
                    *e -= eta;
                }
                for ((r, new), old) in rate.iter_mut().zip(&next.eta_static[h]).zip(&now.eta_static[h]) {
                    *r = (new - old) / elapsed;
                }
                let (by_v, by_rho) = by_flow.split_at_mut(w);
                for ((v, r), b) in by_v.iter_mut().zip(by_rho.iter_mut()).zip(base.iter()) {
                    *v = dv * b;
                    *r = drho * b;
                }
                let x = &mut next.x[h];
                transition.halves[h].apply(&self.z[..3 * w], x);
                for (o, eta) in x.iter_mut().zip(&next.eta_static[h]) {
                    *o += eta;
                }
            }
        } else {
            for h in 0..self.parts.len() {
                let (now, next) = (&self.now, &mut self.next);
                next.x[h].copy_from_slice(&now.x[h]);
            }
        }

        let mut loads = [0.0; 5];
        let mut y = [0.0; 5];
        for (h, p) in self.parts.iter().enumerate() {
            let yp = &mut y[..p.loads.len()];
            if self.level == Level::QuasiStatic {
                p.static_loads(&s, &self.next.eta_static[h], yp);
            } else if !p.loads(&s, &self.next.x[h], &self.next.input_forces[h], yp) {
                return Err(FlexError::SingularMass { speed_m_s: flow.speed_m_s, density_kg_m3: flow.density_kg_m3 });
            }
            for (k, &r) in p.loads.iter().enumerate() {
                loads[r] = yp[k];
            }
        }
        // JSBSim applies what it is given at its next force evaluation, t_(k+1): the loads
        // extrapolated along their last frame's trend (second-order accurate for smooth loads).
        let mut ahead = loads;
        if self.stepped {
            let ratio = dt_next_s / elapsed;
            for (a, (l, last)) in ahead.iter_mut().zip(loads.iter().zip(&self.now.loads)) {
                *a = l + ratio * (l - last);
            }
        }
        finite(self.next.x.iter().flatten(), "the next modal state")?;
        finite(loads.iter().chain(&ahead), "the loads")?;

        self.next.flow = flow;
        self.next.loads = loads;
        self.next.dt_next_s = dt_next_s;
        let out = self.output_of(&self.next, ahead);
        accept(&out)?;
        std::mem::swap(&mut self.now, &mut self.next);
        self.stepped = true;
        // Only a committed frame touches the cache: a refused one leaves its order as it was.
        match (fresh, found) {
            (Some(entry), _) => {
                self.discretizations += 1;
                let keep = self.tolerance.flows;
                if keep > 0 {
                    while self.cache.len() >= keep {
                        self.cache.remove(0);
                    }
                    self.cache.push(entry);
                }
            }
            (None, Some(i)) if i + 1 < self.cache.len() => {
                let hit = self.cache.remove(i);
                self.cache.push(hit);
            }
            _ => {}
        }
        Ok(out)
    }

    /// A frame's loads and modal state, with `ahead` the loads to apply next.
    fn output_of(&self, frame: &Snapshot, ahead: [f64; 5]) -> FrameOutput {
        let nm = self.model.n_modes();
        let (mut eta, mut eta_dot) = (Modal::zeros(nm), Modal::zeros(nm));
        for (p, x) in self.parts.iter().zip(&frame.x) {
            for (k, &i) in p.modes.iter().enumerate() {
                eta[i] = x[k];
                eta_dot[i] = x[p.n_modes() + k];
            }
        }
        FrameOutput { loads: Loads::from_slice(&frame.loads), loads_next: Loads::from_slice(&ahead), eta, eta_dot }
    }
}

/// x = [eta; 0; 0; 0].
fn set_static(x: &mut [f64], eta: &[f64]) {
    x.fill(0.0);
    x[..eta.len()].copy_from_slice(eta);
}

/// Each half's [Ad | G] at a flow condition, with its flow derivatives.
fn discretize(model: &AircraftModel, parts: &[Part], flow: FlowCondition, dt_s: f64) -> Result<Cached, FlexError> {
    let (v, rho) = (flow.speed_m_s, flow.density_kg_m3);
    let halves = parts
        .iter()
        .map(|p| {
            let (nm, n) = (p.n_modes(), p.n_states());
            let frame = |v: f64, rho: f64| {
                let a = p
                    .state_matrix(&Scalars::new(model, v, rho))
                    .ok_or(FlexError::SingularMass { speed_m_s: v, density_kg_m3: rho })?;
                // A^-1 [I; 0; 0; 0]: the state x_dot = A x + [r; 0; 0; 0] rests in, per unit r.
                let rest = a
                    .clone()
                    .lu()
                    .solve(&DMatrix::identity(n, nm))
                    .ok_or(FlexError::NoEquilibrium { speed_m_s: v, density_kg_m3: rho })?;
                let ad = (a * dt_s).exp();
                let g = (DMatrix::identity(n, n) - &ad) * rest;
                let mut m = DMatrix::zeros(n, n + nm);
                m.view_mut((0, 0), (n, n)).copy_from(&ad);
                m.view_mut((0, n), (n, nm)).copy_from(&g);
                Ok::<_, FlexError>(m)
            };
            // Central differences: off by (FD_STEP)^2 of the third derivative, 1e-8 relative,
            // and by rounding of 1e-16 / FD_STEP.
            let (hv, hr) = (FD_STEP * v, FD_STEP * rho);
            let by_v = (frame(v + hv, rho)? - frame(v - hv, rho)?) / (2.0 * hv);
            let by_rho = (frame(v, rho + hr)? - frame(v, rho - hr)?) / (2.0 * hr);
            let values = [frame(v, rho)?, by_v, by_rho].iter().flat_map(|m| m.as_slice().iter().copied()).collect();
            Ok(Columns { n, values })
        })
        .collect::<Result<Vec<_>, FlexError>>()?;
    Ok(Cached { flow, dt_s, halves })
}

/// The relative step of the finite differences that give a transition's flow derivatives.
const FD_STEP: f64 = 1e-4;

/// `Err(Diverged)` unless every value is finite: checked before the state is replaced, so that a
/// non-finite number never leaves the stepper and never becomes its state.
fn finite<'a>(mut values: impl Iterator<Item = &'a f64>, what: &'static str) -> Result<(), FlexError> {
    if values.all(|v| v.is_finite()) { Ok(()) } else { Err(FlexError::Diverged { what }) }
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
    use crate::flex::{DEFAULT_CACHED_FLOWS, FlexStateSpace, Surfaces};
    use std::path::Path;

    fn conf(name: &str) -> Arc<AircraftModel> {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("aircraft");
        Arc::new(AircraftModel::load_named(&dir, name).unwrap())
    }

    /// The frame built for AVX and the baseline one give the same bits, frame after frame, at
    /// both flexible levels, with the flow moving (cached transitions corrected and refreshed).
    #[cfg(target_arch = "x86_64")]
    #[test]
    fn the_avx_frame_is_the_baseline_frame_to_the_bit() {
        assert!(std::arch::is_x86_feature_detected!("avx"), "this test needs a CPU with AVX");
        let bits = |o: &FrameOutput| -> Vec<u64> {
            let loads = o.loads.to_array().into_iter().chain(o.loads_next.to_array());
            loads.chain(o.eta.iter().chain(o.eta_dot.iter()).copied()).map(f64::to_bits).collect()
        };
        for name in ["conf1", "conf3"] {
            for level in [Level::QuasiStatic, Level::Dynamic] {
                let (mut avx, mut baseline) = (stepper(name, level), stepper(name, level));
                avx.set_equilibrium(moving(0.0), &smooth(0.0)).unwrap();
                baseline.set_equilibrium(moving(0.0), &smooth(0.0)).unwrap();
                let dt = 1.0 / 120.0;
                for k in 0..1200 {
                    let t = k as f64 * dt;
                    let (flow, u) = (moving(t), smooth(t));
                    // SAFETY: the CPU has AVX (asserted above).
                    let a = unsafe { avx.frame_avx(flow, &u, None, dt, &mut |_| Ok(())) }.unwrap();
                    let b = baseline.frame_any(flow, &u, None, dt, &mut |_| Ok(())).unwrap();
                    assert_eq!(bits(&a), bits(&b), "{name} {level:?} frame {k}");
                }
                assert_eq!(avx.discretizations(), baseline.discretizations());
                assert!(level == Level::QuasiStatic || avx.discretizations() > 1, "the cache was never refreshed");
            }
        }
    }

    /// The unrolled product adds the same terms in the same order as the plain one.
    #[test]
    fn the_unrolled_transition_product_is_the_plain_one() {
        for n in [16, 20] {
            let width = 3 * (n + n / 4);
            let columns = Columns { n, values: (0..n * width).map(|i| (i as f64 * 0.37).sin()).collect() };
            let z: Vec<f64> = (0..width).map(|i| (i as f64 * 0.11).cos()).collect();
            let (mut fast, mut plain) = (vec![0.0; n], vec![1.0; n]);
            columns.apply(&z, &mut fast);
            columns.apply_any(&z, &mut plain);
            assert_eq!(fast, plain, "n = {n}");
        }
    }

    fn cruise() -> FlowCondition {
        FlowCondition { speed_m_s: 224.6, density_kg_m3: 0.41271 }
    }

    fn inputs() -> RigidInputs {
        RigidInputs::new(0.01, 0.0, [0.01, 0.02, 0.0], Surfaces::elevators(0.02)).unwrap()
    }

    /// A smooth manoeuvre of every input, symmetric and anti-symmetric, at time t.
    fn smooth(t: f64) -> RigidInputs {
        let (s, c) = ((3.0 * t).sin(), (2.0 * t).cos());
        RigidInputs::new(
            0.01 + 0.01 * s,
            0.005 * c,
            [0.02 * c, 0.03 * (3.0 * t).cos(), -0.01 * s],
            Surfaces::from_array([
                0.01 * s,
                0.012 * s,
                0.004 * c,
                -0.003 * s,
                0.01 * c,
                0.008 * c,
                -0.006 * s,
                0.005 * s,
            ]),
        )
        .unwrap()
    }

    fn stepper(name: &str, level: Level) -> FlexStepper {
        let m = conf(name);
        FlexStepper::new(m.clone(), m.damping_stable.clone(), level).unwrap()
    }

    fn exact(name: &str, level: Level) -> FlexStepper {
        stepper(name, level).with_cache_tolerance(CacheTolerance::EXACT)
    }

    /// `t_end` s of `smooth` at `hz` from the static equilibrium, the flow moving with it
    /// (V by +-2 m/s, rho by +-0.3 %); the state and every frame's output.
    fn fly(s: &mut FlexStepper, hz: f64, t_end: f64, flow: impl Fn(f64) -> FlowCondition) -> Vec<(f64, FrameOutput)> {
        let dt = 1.0 / hz;
        s.set_equilibrium(flow(0.0), &smooth(0.0)).unwrap();
        (0..=(t_end * hz).round() as usize)
            .map(|k| (k as f64 * dt, s.step(flow(k as f64 * dt), &smooth(k as f64 * dt), dt).unwrap()))
            .collect()
    }

    fn moving(t: f64) -> FlowCondition {
        FlowCondition {
            speed_m_s: 224.6 + 2.0 * (0.7 * t).sin(),
            density_kg_m3: 0.41271 * (1.0 + 0.003 * (0.5 * t).cos()),
        }
    }

    #[test]
    fn levels_differ_as_documented() {
        let mut rigid = stepper("conf1", Level::Rigid);
        let mut quasi = stepper("conf1", Level::QuasiStatic);
        let mut dynamic = stepper("conf1", Level::Dynamic);
        let r = rigid.step(cruise(), &inputs(), 1.0 / 120.0).unwrap();
        assert_eq!((r.loads, r.loads_next), (Loads::default(), Loads::default()));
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
        assert!(
            (d.loads_next.pitch_n_m - d.loads.pitch_n_m).abs() < 1e-9 * q.loads.pitch_n_m.abs(),
            "steady: nothing to extrapolate"
        );
    }

    #[test]
    fn the_equilibrium_is_steady_and_its_loads_are_the_quasi_static_ones() {
        let mut quasi = stepper("conf2", Level::QuasiStatic);
        let mut dynamic = stepper("conf2", Level::Dynamic);
        let q = quasi.step(cruise(), &inputs(), 0.01).unwrap();
        let e = dynamic.equilibrium(cruise(), &inputs()).unwrap();
        assert_eq!((&e.loads, &e.eta), (&q.loads, &q.eta));
        // The first frame starts there; at the same inputs nothing moves.
        for _ in 0..100 {
            let f = dynamic.step(cruise(), &inputs(), 0.01).unwrap();
            for (a, b) in f
                .loads
                .to_array()
                .iter()
                .zip(e.loads.to_array())
                .chain(f.loads_next.to_array().iter().zip(e.loads.to_array()))
            {
                assert!((a - b).abs() <= 1e-9 * e.loads.pitch_n_m.abs(), "{a} vs {b}");
            }
        }
        let mut rigid = stepper("conf2", Level::Rigid);
        assert_eq!(rigid.equilibrium(cruise(), &inputs()).unwrap().loads, Loads::default());
    }

    /// Every frame's loads are those of its own V and rho, exactly: the state-space built at
    /// that flow condition gives the same C x + D u, however the transition was cached.
    #[test]
    fn the_loads_are_those_of_each_frames_flow_condition() {
        for (name, level) in [("conf1", Level::Dynamic), ("conf3", Level::Dynamic), ("conf3", Level::QuasiStatic)] {
            let mut s = stepper(name, level);
            let m = conf(name);
            let frames = fly(&mut s, 120.0, 3.0, moving);
            assert!(s.discretizations() < frames.len() as u64 / 4, "the cache was not used: {}", s.discretizations());
            // Re-fly to frame k and compare its state's loads with the full state-space's.
            for k in [1, 57, 200, 360] {
                let mut t = stepper(name, level);
                let (time, out) = &fly(&mut t, 120.0, k as f64 / 120.0, moving)[k];
                let space = FlexStateSpace::new(&m, &m.damping_stable, moving(*time)).unwrap();
                let u = smooth(*time).to_vector();
                let y = match level {
                    Level::QuasiStatic => &space.static_loads * &u,
                    _ => &space.c * t.state() + &space.d * &u,
                };
                for (a, b) in out.loads.to_array().iter().zip(y.iter()) {
                    assert!((a - b).abs() <= 1e-9 * y.amax(), "{name} {level:?} frame {k}: {a} vs {b}");
                }
                assert_eq!(out.loads, frames[k].1.loads);
            }
        }
    }

    /// Frame rate by frame rate, the largest error of eta1 and of dM against the exact solution
    /// (the stepper at 7680 Hz, its error 256 times below the 480 Hz one), and of the predicted
    /// dM against the next frame's; after 0.5 s, once the start at the equilibrium of moving
    /// inputs has set off, and the lag states have shed, a transient of a few milliseconds that
    /// no frame rate here resolves.
    fn errors(name: &str, flow: fn(f64) -> FlowCondition) -> Vec<[f64; 3]> {
        let exact = fly(&mut self::exact(name, Level::Dynamic), 7680.0, 2.0, flow);
        let at = |t: f64| &exact[(t * 7680.0).round() as usize].1;
        [60.0, 120.0, 240.0, 480.0]
            .iter()
            .map(|&hz| {
                let frames = fly(&mut self::exact(name, Level::Dynamic), hz, 2.0, flow);
                let mut e = [0.0f64; 3];
                for w in frames.windows(2).filter(|w| w[0].0 >= 0.5) {
                    let ((t, f), (_, g)) = (&w[0], &w[1]);
                    e[0] = e[0].max((f.eta[0] - at(*t).eta[0]).abs());
                    e[1] = e[1].max((f.loads.pitch_n_m - at(*t).loads.pitch_n_m).abs());
                    e[2] = e[2].max((f.loads_next.pitch_n_m - g.loads.pitch_n_m).abs());
                }
                e
            })
            .collect()
    }

    /// At a constant flow condition, the state, the loads and the prediction of the next
    /// frame's loads all converge at second order with the frame rate.
    #[test]
    fn a_smooth_run_converges_at_second_order() {
        for name in ["conf1", "conf3"] {
            let e = errors(name, |_| cruise());
            for w in e.windows(2) {
                for (q, what) in ["eta1", "dM", "predicted dM"].iter().enumerate() {
                    assert!(w[0][q] / w[1][q] > 3.6, "{name}: {what}: {e:?}");
                }
            }
        }
    }

    /// With V and rho moving (+-2 m/s at 0.7 rad/s: 1.4 m/s^2, more than moderate turbulence
    /// asks), the state still converges at second order. The loads lose some order: over the
    /// frame the lag states (roots up to 800 rad/s) settle to the end of the frame's flow while
    /// the transition holds the mid-frame one; what is left at 120 Hz is 6e-5 (conf1: 2 N m)
    /// to 1.2e-4 (conf3: 23 N m) of the largest pitching moment, and it falls with the frame
    /// rate. The prediction of the next frame's, a straight line through this frame's and the
    /// last, is off by 1e-3 (conf1: 30 N m) to 1.7e-3 (conf3: 330 N m) of it at 120 Hz, where
    /// the modes this start sets off ring at up to 12 rad/s; 4 times less at twice the rate.
    #[test]
    fn a_run_through_a_moving_flow_converges() {
        for name in ["conf1", "conf3"] {
            let e = errors(name, moving);
            let scale = fly(&mut exact(name, Level::Dynamic), 120.0, 2.0, moving)
                .iter()
                .map(|(_, f)| f.loads.pitch_n_m.abs())
                .fold(0.0, f64::max);
            for w in e.windows(2) {
                assert!(w[0][0] / w[1][0] > 3.6, "{name}: eta1: {e:?}");
                assert!(w[0][1] / w[1][1] > 2.5 && w[0][2] / w[1][2] > 2.5, "{name}: dM: {e:?}");
            }
            assert!(e[1][1] < 2e-4 * scale && e[1][2] < 2.5e-3 * scale, "{name} at 120 Hz, dM {scale:.3e}: {e:?}");
        }
    }

    /// A ramp at a constant flow condition is what the first-order hold holds exactly.
    #[test]
    fn a_ramp_is_exact_at_every_frame_rate() {
        let ramp = |t: f64| {
            RigidInputs::new(0.01 + 0.02 * t, 0.0, [0.01 * t, 0.0, 0.0], Surfaces::elevators(-0.01 * t)).unwrap()
        };
        let run = |hz: f64| {
            let mut s = stepper("conf3", Level::Dynamic);
            s.set_equilibrium(cruise(), &ramp(0.0)).unwrap();
            let n = (hz * 0.5).round() as usize;
            let mut out = None;
            for k in 0..=n {
                out = Some(s.step(cruise(), &ramp(k as f64 / hz), 1.0 / hz).unwrap());
            }
            (s.state(), out.unwrap())
        };
        let (x30, _) = run(30.0);
        let (x960, _) = run(960.0);
        assert!((&x30 - &x960).amax() <= 1e-9 * x960.amax(), "{:e}", (&x30 - &x960).amax());
    }

    #[test]
    fn the_cache_is_reused_within_tolerance_and_refreshed_outside() {
        let mut s = stepper("conf1", Level::Dynamic);
        let mut flow = cruise();
        s.step(flow, &inputs(), 0.01).unwrap();
        assert_eq!(s.discretizations(), 0, "the first frame has nothing to advance");
        s.step(flow, &inputs(), 0.01).unwrap();
        flow.speed_m_s *= 1.0 + 1e-4;
        s.step(flow, &inputs(), 0.01).unwrap();
        assert_eq!(s.discretizations(), 1);
        flow.speed_m_s *= 1.01;
        s.step(flow, &inputs(), 0.01).unwrap(); // mid-frame: 0.5 % away
        s.step(flow, &inputs(), 0.02).unwrap();
        s.step(flow, &inputs(), 0.02).unwrap(); // dt 0.02 at the new flow
        assert_eq!(s.discretizations(), 4);
        // Back at cruise: one transition to come back (mid-frame 0.5 % away, over 0.02 s),
        // then cruise's own is still there (for the dt it was made for).
        s.step(cruise(), &inputs(), 0.01).unwrap();
        s.step(cruise(), &inputs(), 0.01).unwrap();
        assert_eq!(s.discretizations(), 5);
        // Beyond the capacity, the least recently used go first.
        let mut s = stepper("conf1", Level::Dynamic);
        s.step(cruise(), &inputs(), 0.01).unwrap();
        s.step(cruise(), &inputs(), 0.01).unwrap();
        for k in 1..=DEFAULT_CACHED_FLOWS {
            let f = FlowCondition { speed_m_s: 100.0 + k as f64, ..cruise() };
            s.step(f, &inputs(), 0.01).unwrap();
            s.step(f, &inputs(), 0.01).unwrap();
        }
        assert_eq!(s.discretizations(), 1 + 2 * DEFAULT_CACHED_FLOWS as u64);
        s.step(cruise(), &inputs(), 0.01).unwrap();
        s.step(cruise(), &inputs(), 0.01).unwrap();
        assert_eq!(s.discretizations(), 3 + 2 * DEFAULT_CACHED_FLOWS as u64);
        // A smaller cache keeps fewer (and is what a session's memory is made of): the same
        // frames through four airspeeds and back, each transition kept with 16, some computed
        // again with 2.
        let fly = |flows: usize| {
            let mut s = stepper("conf1", Level::Dynamic)
                .with_cache_tolerance(CacheTolerance { flows, ..CacheTolerance::default() });
            let start = s.discretizations();
            for v in [200.0, 210.0, 220.0, 230.0, 200.0, 210.0, 220.0, 230.0] {
                s.step(FlowCondition { speed_m_s: v, ..cruise() }, &inputs(), 0.01).unwrap();
            }
            (s.discretizations() - start, s)
        };
        let (kept, _) = fly(16);
        let (small, s) = fly(2);
        // The first frame starts the run (nothing to advance); then mid-frame flows 205, 215,
        // 225, 215, 205, 215, 225: three distinct, and with two kept 225 and 205 push each other out.
        assert_eq!(kept, 3);
        assert_eq!(small, 5);
        assert!(small > kept, "{small} transitions with 2 kept, {kept} with 16");
        assert_eq!(s.max_cache_bytes(), 2 * 3 * 2 * 16 * (16 + 4) * 8);
        let conf3 = FlexStepper::new(conf("conf3"), conf("conf3").damping_stable.clone(), Level::Dynamic).unwrap();
        assert_eq!(conf3.max_cache_bytes(), 16 * 3 * (20 * 25 + 16 * 20) * 8);
    }

    /// The daemon's budget relies on it: the query says beforehand exactly which frames compute
    /// a transition, across cache hits, misses, evictions and changes of time step.
    #[test]
    fn would_discretize_predicts_every_frame() {
        for level in [Level::Rigid, Level::QuasiStatic, Level::Dynamic] {
            let mut s = stepper("conf1", level);
            for k in 0..400u32 {
                let t = f64::from(k) * 0.01;
                let flow = FlowCondition {
                    speed_m_s: 224.6 * (1.0 + 0.05 * (0.7 * t).sin()),
                    density_kg_m3: 0.41271 * (1.0 + 0.01 * (3.0 * t).sin()),
                };
                let dt = if k % 97 < 50 { 0.01 } else { 0.02 };
                let (predicted, before) = (s.would_discretize(flow, None), s.discretizations());
                s.step(flow, &smooth(t), dt).unwrap();
                assert_eq!(predicted, s.discretizations() > before, "{level:?} frame {k}");
            }
            assert_eq!(s.discretizations() > 0, level == Level::Dynamic, "{level:?}");
            let later = FlowCondition { speed_m_s: 150.0, ..cruise() };
            assert_eq!(s.would_discretize(later, Some(0.01)), level == Level::Dynamic);
        }
    }

    /// A refused frame changes nothing: the frames after it are bit for bit those of a stepper
    /// that never saw it, the cache's content and order included.
    #[test]
    fn bad_inputs_are_errors_and_change_nothing() {
        let m = conf("conf1");
        let mut s = FlexStepper::new(m.clone(), m.damping_stable.clone(), Level::Dynamic).unwrap();
        let mut clean = s.clone();
        let far = FlowCondition { speed_m_s: 150.0, ..cruise() };
        let dt = 1.0 / 120.0;
        for k in 0..40 {
            let t = k as f64 * dt;
            let flow = FlowCondition { speed_m_s: 224.6 + 0.5 * k as f64, ..cruise() };
            if k % 7 == 3 {
                assert_eq!(s.step(cruise(), &smooth(t), -1.0), Err(FlexError::BadTimeStep(-1.0)));
                assert!(s.step_after(far, &smooth(t), f64::INFINITY, dt).is_err());
            }
            assert_eq!(s.step(flow, &smooth(t), dt), clean.step(flow, &smooth(t), dt));
        }
        assert_eq!(s.discretizations(), clean.discretizations());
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
                    assert!(
                        out.loads
                            .to_array()
                            .iter()
                            .chain(&out.loads_next.to_array())
                            .chain(&out.eta)
                            .chain(&out.eta_dot)
                            .all(|v| v.is_finite())
                    );
                    frames += 1;
                    assert!(frames < 5000, "no divergence");
                }
                Err(e) => break e,
            }
        };
        assert!(frames > 500, "diverged after {frames} frames");
        assert!(matches!(error, FlexError::Diverged { .. }), "{error}");
        let kept = s.state();
        assert!(kept.iter().all(|v| v.is_finite()));
        assert_eq!(s.step(cruise(), &inputs(), 1.0), Err(error));
        assert_eq!(s.state(), kept);
        // An equilibrium restarts it from a finite state.
        s.set_equilibrium(cruise(), &inputs()).unwrap();
        assert!(s.step(cruise(), &inputs(), 1.0 / 120.0).is_ok());
    }
}
