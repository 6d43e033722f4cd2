//! Control studies: a feedback law designed on the linear model at trim (with the actuators in
//! front of it, sampled at the frame rate), written as a file, analysed on its design model, and
//! run frame by frame by the services (docs/control.md).
//!
//! - `actuator.rs`  the actuators of aircraft/actuators.toml, discretized as JSBSim runs them
//! - `plant.rs`     the design model: the linear model, triangle hold, actuators
//! - `design.rs`    LQG with loop-transfer recovery; the Riccati equations solved by the caller
//! - `law.rs`       the law file, checked, and the law running a frame at a time
//! - `closed_loop.rs` closed-loop poles and robustness on the design model
//! - `summary.rs`   the figures and the table a control engineer reads

pub mod actuator;
pub mod closed_loop;
pub mod design;
pub mod law;
pub mod plant;
pub mod summary;

use crate::model::AircraftModel;
use crate::reference::analysis::{AnalysisError, trim_at_paper_condition};
use crate::reference::coupled::CoupledModel;
use crate::reference::linear::linearize;
use crate::reference::poles::discrete_poles;

use actuator::Actuators;
use design::{Objective, Riccati, Weights};
use law::{Channel, ControlLaw, DesignCondition, Law};
use plant::DesignPlant;

#[derive(Debug, thiserror::Error)]
pub enum ControlError {
    #[error(transparent)]
    Analysis(#[from] AnalysisError),
    #[error(transparent)]
    Flex(#[from] crate::flex::FlexError),
    #[error(transparent)]
    Plant(#[from] plant::PlantError),
    #[error(transparent)]
    Design(#[from] design::DesignError),
    #[error(transparent)]
    ClosedLoop(#[from] closed_loop::ClosedLoopError),
    #[error("{0}")]
    Law(String),
}

/// What a design is asked for.
#[derive(Debug, Clone, PartialEq)]
pub struct Request {
    pub dampings: Vec<f64>,
    pub objective: Objective,
    pub surfaces: Vec<String>,
    pub dt_s: f64,
}

/// The design model of a configuration: the coupled model as JSBSim flies it, trimmed at the
/// paper's condition, linearized, sampled at `dt_s` with the actuators of `surfaces`. Also the
/// trim it was built at.
pub fn design_plant(
    m: &AircraftModel,
    dampings: Vec<f64>,
    actuators: &Actuators,
    surfaces: &[String],
    dt_s: f64,
) -> Result<(DesignPlant, crate::reference::trim::Trim), ControlError> {
    let coupled = CoupledModel::as_jsbsim_flies(m, dampings, crate::flex::Level::Dynamic)?;
    let trim = trim_at_paper_condition(&coupled)?;
    let lin = linearize(&coupled, &trim)?;
    let symmetric: Vec<bool> = m.modes.iter().map(|mode| mode.symmetric).collect();
    Ok((DesignPlant::new(&lin, actuators, surfaces, &symmetric, dt_s)?, trim))
}

/// Designs a law for `req` and returns it checked, with its design model.
pub fn make_law(
    m: &AircraftModel,
    actuators: &Actuators,
    req: &Request,
    solver: &dyn Riccati,
) -> Result<(Law, DesignPlant), ControlError> {
    let (plant, trim) = design_plant(m, req.dampings.clone(), actuators, &req.surfaces, req.dt_s)?;
    let omega: Vec<f64> = m.modes.iter().map(|mode| mode.omega_rad_s).collect();
    let weights = Weights::of(req.objective, &omega);
    let measured = design::measurements(&plant);
    let ctl = design::design(&plant, &measured, &weights, solver)?;
    let unit = |name: &str| plant.states[plant.state(name).expect("a measured state")].unit.clone();
    let names: Vec<&str> = plant.states.iter().map(|s| s.name.as_str()).collect();
    let file = ControlLaw {
        format: law::FORMAT.into(),
        conf: m.name.clone(),
        objective: req.objective,
        dt_s: req.dt_s,
        method: "LQG: discrete LQR on the design model (eta_dot, rigid and command weights), current-estimator \
                 Kalman filter with loop-transfer recovery at the commands; SciPy solve_discrete_are"
            .into(),
        condition: DesignCondition {
            speed_m_s: trim.state[0],
            altitude_m: m.flight.altitude_m,
            alpha_rad: trim.state[1],
            dampings: req.dampings.clone(),
            actuators: req.surfaces.iter().map(|s| *actuators.of(s).expect("checked by the plant")).collect(),
        },
        inputs: measured.iter().map(|n| Channel { name: n.clone(), unit: unit(n) }).collect(),
        outputs: req.surfaces.iter().map(|s| Channel { name: s.clone(), unit: "rad".into() }).collect(),
        states: ctl.states.clone(),
        a: ctl.a,
        b: ctl.b,
        c: ctl.c,
        d: ctl.d,
        weights,
        closed_loop_poles: Vec::new(),
        open_loop_poles: discrete_poles(&plant.a, &names, plant.dt_s).map_err(closed_loop::ClosedLoopError::from)?,
    };
    let mut law = Law::new(file).map_err(ControlError::Law)?;
    let nominal = closed_loop::Perturbation { gains: vec![1.0; plant.n_inputs()], delay: false };
    law.file.closed_loop_poles = closed_loop::poles(&plant, &law, &nominal)?;
    Ok((law, plant))
}

/// The closed loop's poles of `law` on the design model of `m` with dampings `zeta` (the law's
/// surfaces and frame time): a law checked on another damping set than its own.
pub fn closed_loop_poles(
    m: &AircraftModel,
    zeta: Vec<f64>,
    actuators: &Actuators,
    law: &Law,
) -> Result<(DesignPlant, Vec<crate::reference::poles::Pole>), ControlError> {
    let surfaces: Vec<String> = law.surface_names().iter().map(|s| s.to_string()).collect();
    let (plant, _) = design_plant(m, zeta, actuators, &surfaces, law.file.dt_s)?;
    let nominal = closed_loop::Perturbation { gains: vec![1.0; plant.n_inputs()], delay: false };
    let poles = closed_loop::poles(&plant, law, &nominal)?;
    Ok((plant, poles))
}
