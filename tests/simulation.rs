//! The standalone reference simulation against its own trim and its own linear model.

use std::path::Path;

use flexsim::analysis::trim_at_paper_condition;
use flexsim::discretize::zoh;
use flexsim::coupled::CoupledModel;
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
    let c = CoupledModel::new(&m, m.damping_stable.clone(), Level::Dynamic).unwrap();
    let t = trim_at_paper_condition(&c).unwrap();
    let end = c.simulate(&t.state, |_| t.controls, 1e-3, 10.0, |_, _, _| {}).unwrap();
    let drift = (&end - &t.state).abs();
    assert!(drift[1] < 1e-9 && drift[9] < 1e-6, "alpha drift {} rad, h drift {} m", drift[1], drift[9]);
}

#[test]
fn a_small_elevator_step_follows_the_linear_model() {
    let m = conf("conf1");
    let c = CoupledModel::new(&m, m.damping_stable.clone(), Level::Dynamic).unwrap();
    let t = trim_at_paper_condition(&c).unwrap();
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

/// A recording made by the reference model itself replays with no difference: the plumbing
/// (columns, units, initial state, held controls) is right.
#[test]
fn a_reference_recording_replays_exactly() {
    use flexsim::replay::{replay, Recording};
    let m = conf("conf1");
    let c = CoupledModel::new(&m, m.damping_stable.clone(), Level::Dynamic).unwrap();
    let t = trim_at_paper_condition(&c).unwrap();
    let nm = m.n_modes();
    let mut header: Vec<String> = ["time_s", "V_m_s", "alpha_rad", "beta_rad", "p_rad_s", "q_rad_s", "r_rad_s", "phi_rad", "theta_rad", "psi_rad", "h_m", "nz_g"].iter().map(|s| s.to_string()).collect();
    header.extend(["dei", "deo", "dasi", "daso", "daai", "daao", "drl", "dru"].iter().map(|s| format!("{s}_rad")));
    header.push("throttle".into());
    header.extend((1..=nm).map(|i| format!("eta{i}")));
    header.extend((1..=nm).map(|i| format!("eta_dot{i}_1_s")));
    let mut csv = header.join(",") + "\n";
    let dt = 1.0 / 120.0;
    let controls = |time: f64| {
        let mut u = t.controls;
        if (0.5..1.5).contains(&time) {
            u.surfaces.dei_rad += 0.5f64.to_radians();
        }
        u
    };
    let mut x = t.state.clone();
    for k in 0..360 {
        let time = k as f64 * dt;
        let u = controls(time);
        let mut row = vec![time];
        row.extend(x.iter().take(10).copied());
        row.push(1.0);
        row.extend(u.to_array());
        row.extend(x.iter().skip(10).take(2 * nm).copied());
        csv += &(row.iter().map(|v| format!("{v:e}")).collect::<Vec<_>>().join(",") + "\n");
        x = c.simulate(&x, |_| u, dt / 9.0, dt, |_, _, _| {}).unwrap();
    }
    let rec = Recording::parse(&csv).unwrap();
    for s in replay(&c, &rec).unwrap() {
        assert!(s.fraction < 1e-6, "{}: {} of its peak", s.state, s.fraction);
    }
}
