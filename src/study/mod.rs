//! What is made of JSBSim runs: [`replay`] holds a recorded run against the reference model
//! state by state, [`convergence`] tabulates the replay error over frame rates, [`identify`]
//! finds poles in a free response, [`summary`] is the rigid-versus-flexible study of one script,
//! [`report`] the paper's tables as flexsim computes them, [`gust`] the CS-25 design gust, and
//! [`turbulence`] the RMS response to JSBSim's turbulence predicted from the linear model.
//! Pure: recordings in, results out.

pub mod convergence;
pub mod gust;
pub mod identify;
pub mod replay;
pub mod report;
pub mod summary;
pub mod turbulence;
