//! The analyses of the paper's section IV as one call: trim at the paper's flight condition,
//! the linear model there, and its labelled poles, for a chosen set of dampings.

use std::str::FromStr;

use crate::flex::FlexError;
use crate::model::{self, AircraftModel};
use crate::reference::coupled::CoupledModel;
use crate::reference::linear::{LinearModel, linearize};
use crate::reference::poles::{Pole, PoleError, poles};
use crate::reference::trim::{Trim, TrimError, trim_level};

#[derive(Debug, thiserror::Error)]
pub enum AnalysisError {
    #[error(
        "{conf} has no flutter dampings in the paper (only conf1 does); give --damping z1,z2,... with {n_modes} values"
    )]
    NoFlutterSet { conf: String, n_modes: usize },
    #[error(transparent)]
    Flex(#[from] FlexError),
    #[error(transparent)]
    Trim(#[from] TrimError),
    #[error(transparent)]
    Poles(#[from] PoleError),
}

/// Which generalized dampings to use.
#[derive(Debug, Clone, PartialEq)]
pub enum DampingChoice {
    /// Section IV's set with every flexible mode stable (Table 11).
    Stable,
    /// conf1 with zeta = 0.02 everywhere (Table 12).
    Flutter,
    Custom(Vec<f64>),
}

impl FromStr for DampingChoice {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "stable" => Ok(DampingChoice::Stable),
            "flutter" => Ok(DampingChoice::Flutter),
            list => list
                .split(',')
                .map(|z| {
                    z.trim().parse::<f64>().map_err(|_| {
                        format!("{z:?} is not a number: give stable, flutter or a comma-separated list z1,z2,...")
                    })
                })
                .collect::<Result<Vec<f64>, String>>()
                .map(DampingChoice::Custom),
        }
    }
}

impl DampingChoice {
    pub fn resolve(&self, m: &AircraftModel) -> Result<Vec<f64>, AnalysisError> {
        let zeta = match self {
            DampingChoice::Stable => m.damping_stable.clone(),
            DampingChoice::Flutter => m
                .damping_flutter
                .clone()
                .ok_or_else(|| AnalysisError::NoFlutterSet { conf: m.name.clone(), n_modes: m.n_modes() })?,
            DampingChoice::Custom(z) => z.clone(),
        };
        crate::flex::check_damping(m, &zeta)?;
        Ok(zeta)
    }

    /// The paper's table of poles for this choice, if it has one.
    pub fn paper_poles<'m>(&self, m: &'m AircraftModel) -> Option<(&'static str, &'m [model::Pole])> {
        match self {
            DampingChoice::Stable => Some(("11", &m.paper.poles_stable)),
            DampingChoice::Flutter => m.paper.poles_flutter.as_deref().map(|p| ("12", p)),
            DampingChoice::Custom(_) => None,
        }
    }
}

/// Trim, linear model and poles at the paper's flight condition.
#[derive(Debug, Clone)]
pub struct Analysis {
    pub trim: Trim,
    pub linear: LinearModel,
    /// Poles of the linear model without psi (whose pole is the trivial zero).
    pub poles: Vec<Pole>,
}

pub fn trim_at_paper_condition(coupled: &CoupledModel) -> Result<Trim, AnalysisError> {
    let fc = &coupled.model.flight;
    Ok(trim_level(coupled, fc.speed_m_s, fc.altitude_m)?)
}

pub fn analyse(coupled: &CoupledModel) -> Result<Analysis, AnalysisError> {
    let trim = trim_at_paper_condition(coupled)?;
    let linear = linearize(coupled, &trim)?;
    let poles = poles(&linear.without_states(&["psi"]))?;
    Ok(Analysis { trim, linear, poles })
}
