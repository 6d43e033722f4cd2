//! The standalone reference simulation against its own trim and its own linear model.

use std::path::Path;

use flexsim::analysis::trim_at_paper_condition;
use flexsim::discretize::zoh;
use flexsim::flex::Level;
use flexsim::linear::linearize;
use flexsim::model::AircraftModel;
use flexsim::rigid::Controls;
use nalgebra::DVector;

fn conf(name: &str) -> AircraftModel {
    AircraftModel::load_named(&Path::new(env!("CARGO_MANIFEST_DIR")).join("aircraft"), name).unwrap()
}

#[test]
fn a_trimmed_flight_stays_trimmed() {
    let m = conf("conf3");
    let (c, t) = trim_at_paper_condition(&m, m.damping_stable.clone(), Level::Dynamic).unwrap();
    let end = c.simulate(&t.state, |_| t.controls, 1e-3, 10.0, |_, _, _| {}).unwrap();
    let drift = (&end - &t.state).abs();
    assert!(drift[1] < 1e-9 && drift[9] < 1e-6, "alpha drift {} rad, h drift {} m", drift[1], drift[9]);
}

#[test]
fn a_small_elevator_step_follows_the_linear_model() {
    let m = conf("conf1");
    let (c, t) = trim_at_paper_condition(&m, m.damping_stable.clone(), Level::Dynamic).unwrap();
    let lin = linearize(&c, &t).unwrap();
    let step = 0.1f64.to_radians();
    let mut controls = t.controls;
    controls.surfaces.dei_rad += step;
    let end = c.simulate(&t.state, |_| controls, 1e-3, 2.0, |_, _, _| {}).unwrap();

    let d = zoh(&lin.a, &lin.b, 1e-3);
    let mut du = DVector::zeros(Controls::LEN);
    du[0] = step;
    let mut dx = DVector::zeros(lin.a.nrows());
    for _ in 0..2000 {
        dx = &d.ad * &dx + &d.bd * &du;
    }
    let nonlinear = &end - &t.state;
    for (i, name) in [(1, "alpha"), (4, "q"), (7, "theta"), (10, "eta1")] {
        let err = (nonlinear[i] - dx[i]).abs();
        assert!(err < 0.02 * dx[i].abs(), "{name}: nonlinear {} vs linear {}", nonlinear[i], dx[i]);
    }
}
