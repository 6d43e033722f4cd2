//! Campaigns: a matrix of JSBSim runs described by one file (`flexsim campaign SPEC.toml`,
//! docs/campaigns.md). [`spec`] reads and checks the file, [`plan`] turns it into its cases, each
//! one lockstep run with its script's text, and [`theory`] predicts the turbulence cases' RMS
//! from the linear model. Pure: text and loaded models in, cases out; the
//! command line reads the files and the Python bridge (flexbridge.campaign) flies the cases.

pub mod plan;
pub mod spec;
pub mod theory;
