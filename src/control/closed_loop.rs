//! The law on its design model: the closed loop's poles, and whether it stays stable when the
//! loops' gains change or a frame of delay enters (docs/control.md, Robustness).

use nalgebra::DMatrix;

use crate::control::law::Law;
use crate::control::plant::DesignPlant;
use crate::reference::poles::{Pole, PoleError, discrete_poles};

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ClosedLoopError {
    #[error("the law measures {0:?}, which the design model has no state for")]
    Unmeasurable(String),
    #[error("the law commands {0}, which the design model was not built with")]
    Surface(String),
    #[error(transparent)]
    Poles(#[from] PoleError),
}

/// A change of the loop: each command scaled by its gain, and optionally one more frame of delay.
#[derive(Debug, Clone, PartialEq)]
pub struct Perturbation {
    pub gains: Vec<f64>,
    pub delay: bool,
}

/// The closed loop's state matrix with `law` and a perturbation, and each state's name.
pub fn matrix(
    plant: &DesignPlant,
    law: &Law,
    p: &Perturbation,
) -> Result<(DMatrix<f64>, Vec<String>), ClosedLoopError> {
    let names = law.surface_names();
    if names != plant.surfaces {
        return Err(ClosedLoopError::Surface(names.join(", ")));
    }
    let f = &law.file;
    let (n, m, nc) = (plant.n_states(), plant.n_inputs(), f.a.nrows());
    let mut cm = DMatrix::zeros(law.file.inputs.len(), n);
    for (row, c) in law.file.inputs.iter().enumerate() {
        let j = plant.state(&c.name).ok_or_else(|| ClosedLoopError::Unmeasurable(c.name.clone()))?;
        cm[(row, j)] = 1.0;
    }
    let bg = &plant.b * DMatrix::from_diagonal(&nalgebra::DVector::from_column_slice(&p.gains));
    let (dcm, bcm) = (&f.d * &cm, &f.b * &cm);
    let size = n + nc + if p.delay { m } else { 0 };
    let mut a = DMatrix::zeros(size, size);
    if p.delay {
        // The plant gets last frame's commands: d' = u, z' = A z + B G d.
        a.view_mut((0, 0), (n, n)).copy_from(&plant.a);
        a.view_mut((0, n + nc), (n, m)).copy_from(&bg);
        a.view_mut((n + nc, 0), (m, n)).copy_from(&dcm);
        a.view_mut((n + nc, n), (m, nc)).copy_from(&f.c);
    } else {
        a.view_mut((0, 0), (n, n)).copy_from(&(&plant.a + &bg * &dcm));
        a.view_mut((0, n), (n, nc)).copy_from(&(&bg * &f.c));
    }
    a.view_mut((n, 0), (nc, n)).copy_from(&bcm);
    a.view_mut((n, n), (nc, nc)).copy_from(&f.a);
    let mut states: Vec<String> = plant.states.iter().map(|s| s.name.clone()).collect();
    states.extend(law.file.states.iter().map(|s| format!("ctl_{s}")));
    if p.delay {
        states.extend(plant.surfaces.iter().map(|s| format!("cmd_prev_delay_{s}")));
    }
    Ok((a, states))
}

/// The closed loop in coordinates where a law that estimates the plant's states (its first states
/// named `est_<each plant state>`, as `flexsim control design` makes them) carries its estimation
/// errors instead of its estimates: the same poles, and eigenvectors in which a mode of the
/// aircraft (error zero) and a mode of the filter (error large) are told apart.
fn in_error_coordinates(
    plant: &DesignPlant,
    law: &Law,
    a: DMatrix<f64>,
    mut states: Vec<String>,
) -> (DMatrix<f64>, Vec<String>) {
    let n = plant.n_states();
    let estimates = law.file.states.len() >= n
        && plant.states.iter().zip(&law.file.states).all(|(p, l)| l.strip_prefix("est_") == Some(p.name.as_str()));
    if !estimates {
        return (a, states);
    }
    // e = xhat - z: T = I with -I below the plant block; T^-1 the same with +I.
    let size = a.nrows();
    let mut t = DMatrix::<f64>::identity(size, size);
    let mut t_inv = DMatrix::<f64>::identity(size, size);
    for i in 0..n {
        t[(n + i, i)] = -1.0;
        t_inv[(n + i, i)] = 1.0;
    }
    for (i, s) in plant.states.iter().enumerate() {
        states[n + i] = format!("ctl_error_{}", s.name);
    }
    (&t * a * &t_inv, states)
}

/// The closed loop's labelled poles (s-plane).
pub fn poles(plant: &DesignPlant, law: &Law, p: &Perturbation) -> Result<Vec<Pole>, ClosedLoopError> {
    let (a, names) = matrix(plant, law, p)?;
    let (a, names) = in_error_coordinates(plant, law, a, names);
    let names: Vec<&str> = names.iter().map(|s| s.as_str()).collect();
    Ok(discrete_poles(&a, &names, plant.dt_s)?)
}

/// One robustness case and its outcome.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Case {
    pub case: String,
    /// The closed loop's largest real part (1/s): stable when negative.
    pub max_real_1_s: f64,
    pub stable: bool,
}

/// The gain of each loop scaled by 0.5 and 2 (the others as designed), all at once by 0.5 and 2,
/// and one extra frame of delay.
pub fn robustness(plant: &DesignPlant, law: &Law) -> Result<Vec<Case>, ClosedLoopError> {
    let m = plant.n_inputs();
    let mut cases: Vec<(String, Perturbation)> = Vec::new();
    for (j, s) in plant.surfaces.iter().enumerate() {
        for f in [0.5, 2.0] {
            let mut gains = vec![1.0; m];
            gains[j] = f;
            cases.push((format!("{s} loop x{f}"), Perturbation { gains, delay: false }));
        }
    }
    for f in [0.5, 2.0] {
        cases.push((format!("all loops x{f}"), Perturbation { gains: vec![f; m], delay: false }));
    }
    cases.push(("one frame of delay".into(), Perturbation { gains: vec![1.0; m], delay: true }));
    cases
        .into_iter()
        .map(|(case, p)| {
            let (a, _) = matrix(plant, law, &p)?;
            let rho = spectral_radius(&a)?;
            let max_real_1_s = rho.ln() / plant.dt_s;
            Ok(Case { case, max_real_1_s, stable: rho < 1.0 })
        })
        .collect()
}

fn spectral_radius(a: &DMatrix<f64>) -> Result<f64, ClosedLoopError> {
    let schur = nalgebra::Schur::try_new(a.clone(), 1e-14, 10_000)
        .ok_or(ClosedLoopError::Poles(PoleError::NoConvergence(a.nrows())))?;
    Ok(schur.complex_eigenvalues().iter().map(|z| z.norm()).fold(0.0, f64::max))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::law::testing::toy;
    use crate::reference::linear::Signal;

    /// z' = 1.02 z + 0.1 u (unstable), one surface, under the static law u = -k q.
    fn scalar(k: f64) -> (DesignPlant, Law) {
        let plant = DesignPlant {
            states: vec![Signal { name: "q".into(), unit: "rad/s".into() }],
            surfaces: vec!["dei".into()],
            dt_s: 0.01,
            a: DMatrix::from_element(1, 1, 1.02),
            b: DMatrix::from_element(1, 1, 0.1),
        };
        let mut file = toy("conf1", 0.01);
        file.inputs.truncate(1);
        file.outputs.truncate(1);
        file.condition.actuators.truncate(1);
        (file.states, file.a, file.b, file.c, file.d) =
            (vec![], DMatrix::zeros(0, 0), DMatrix::zeros(0, 1), DMatrix::zeros(1, 0), DMatrix::from_element(1, 1, -k));
        (plant, Law::new(file).unwrap())
    }

    fn case<'a>(cases: &'a [Case], name: &str) -> &'a Case {
        cases.iter().find(|c| c.case == name).unwrap()
    }

    #[test]
    fn each_perturbation_is_the_loop_it_names() {
        let (plant, law) = scalar(4.0);
        let cases = robustness(&plant, &law).unwrap();
        let ln = |z: f64| z.abs().ln() / 0.01;
        assert!((case(&cases, "dei loop x2").max_real_1_s - ln(1.02 - 0.8)).abs() < 1e-9);
        assert!((case(&cases, "all loops x0.5").max_real_1_s - ln(1.02 - 0.2)).abs() < 1e-9);
        // One frame of delay: z^2 - 1.02 z + 0.4 = 0, complex roots of modulus sqrt(0.4).
        assert!((case(&cases, "one frame of delay").max_real_1_s - ln(0.4f64.sqrt())).abs() < 1e-9);
        assert!(cases.iter().all(|c| c.stable));
        let nominal = poles(&plant, &law, &Perturbation { gains: vec![1.0], delay: false }).unwrap();
        assert!((nominal[0].re - ln(0.62)).abs() < 1e-9 && nominal[0].im == 0.0);

        // A high gain: stable as designed (z = -0.88), unstable doubled (z = -2.78).
        let (plant, law) = scalar(19.0);
        let cases = robustness(&plant, &law).unwrap();
        assert!(case(&cases, "dei loop x0.5").stable && !case(&cases, "all loops x2").stable);
    }
}
