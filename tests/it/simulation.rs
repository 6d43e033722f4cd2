//! The standalone reference simulation against its own trim and its own linear model.

use flexsim::flex::Level;
use flexsim::flex::discretize::zoh;
use flexsim::reference::analysis::trim_at_paper_condition;
use flexsim::reference::coupled::CoupledModel;
use flexsim::reference::linear::linearize;
use flexsim::reference::rigid::Controls;
use nalgebra::DVector;

use crate::support::conf;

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

/// A piecewise-linear function of time through (t, value) knots, constant outside them.
fn ramps(knots: &[(f64, f64)], t: f64) -> f64 {
    let (first, last) = (knots[0], knots[knots.len() - 1]);
    if t <= first.0 {
        return first.1;
    }
    if t >= last.0 {
        return last.1;
    }
    let i = knots.windows(2).position(|w| t < w[1].0).unwrap();
    let ((t0, v0), (t1, v1)) = (knots[i], knots[i + 1]);
    v0 + (t - t0) / (t1 - t0) * (v1 - v0)
}

const FRAME_S: f64 = 1.0 / 120.0;

/// What the bridge writes at `level` (bridge/flexbridge/record.py `csv_header`, in its column
/// order), made by the reference model itself at 120 Hz, its RK4 step 36 to a frame (four times
/// finer than replay's): a 1 deg elevator doublet and a 2 deg anti-symmetric aileron pulse, ramps
/// of 0.1 s between knots on frames, so that the first-order hold of replay is exact and only the
/// integration differs. `modes: false` leaves eta and eta_dot out, as JSBSim alone does.
fn reference_recording(c: &CoupledModel, modes: bool) -> String {
    let t = {
        let mut body_axis = c.clone();
        body_axis.thrust = flexsim::reference::rigid::ThrustCoupling::BodyAxis;
        trim_at_paper_condition(&body_axis).unwrap()
    };
    let nm = c.model.n_modes();
    let mut header: Vec<String> = [
        "time_s",
        "V_m_s",
        "alpha_rad",
        "beta_rad",
        "p_rad_s",
        "q_rad_s",
        "r_rad_s",
        "phi_rad",
        "theta_rad",
        "psi_rad",
        "h_m",
        "nz_g",
        "ny_g",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    header.extend(flexsim::model::SURFACES.iter().map(|s| format!("{s}_rad")));
    header.push("throttle".into());
    if modes {
        header.extend((1..=nm).map(|i| format!("eta{i}")));
        header.extend((1..=nm).map(|i| format!("eta_dot{i}_1_s")));
    }
    header.extend(["dL_N", "dY_N", "dRoll_N_m", "dM_N_m", "dN_N_m"].iter().map(|s| s.to_string()));
    let elevator = [(0.5, 0.0), (0.6, 1.0), (1.0, 1.0), (1.2, -1.0), (1.6, -1.0), (1.7, 0.0)]
        .map(|(t, d): (f64, f64)| (t, d.to_radians()));
    let aileron = [(0.3, 0.0), (0.4, 2.0), (0.8, 2.0), (0.9, 0.0)].map(|(t, d): (f64, f64)| (t, d.to_radians()));
    let controls = |time: f64| {
        let mut u = t.controls;
        u.surfaces.dei_rad += ramps(&elevator, time);
        u.surfaces.deo_rad += ramps(&elevator, time);
        u.surfaces.daai_rad += ramps(&aileron, time);
        u
    };
    let mut x = t.state.clone();
    let mut csv = header.join(",") + "\n";
    for k in 0..360 {
        let time = k as f64 * FRAME_S;
        let u = controls(time);
        let e = c.evaluate(&x, &u).unwrap();
        let mut row = vec![time];
        row.extend(x.iter().take(10).copied());
        row.extend([e.nz, e.ny]);
        row.extend(u.to_array());
        if modes {
            row.extend(e.eta.iter().copied());
            row.extend((0..nm).map(|i| if c.level == Level::Dynamic { x[10 + nm + i] } else { 0.0 }));
        }
        row.extend(e.loads.to_array());
        csv += &(row.iter().map(|v| format!("{v:e}")).collect::<Vec<_>>().join(",") + "\n");
        x = c.simulate(&x, |s| controls(time + s), FRAME_S / 36.0, FRAME_S, |_, _, _| {}).unwrap();
    }
    csv
}

/// The reference's own error: a recording made by the reference model itself, with every
/// column the bridge writes, replays within 1e-6 of every state's excursion at every level, and
/// every state moves (the aileron pulse moves the lateral states and the anti-symmetric modes).
#[test]
fn a_reference_recording_replays_within_a_millionth() {
    use flexsim::study::replay::{Recording, replay, worst};
    let m = conf("conf1");
    for level in [Level::Dynamic, Level::QuasiStatic, Level::Rigid] {
        let mut c = CoupledModel::new(&m, m.damping_stable.clone(), level).unwrap();
        c.thrust = flexsim::reference::rigid::ThrustCoupling::BodyAxis;
        let rec = Recording::parse(&reference_recording(&c, level != Level::Rigid)).unwrap();
        let states = replay(&c, &rec).unwrap();
        let n = match level {
            // The ten rigid states, nz and ny.
            Level::Dynamic => 12 + 2 * m.n_modes() + 5,
            Level::QuasiStatic => 12 + m.n_modes() + 5,
            // JSBSim alone: no modes, and its loads are zeros, which are not compared.
            Level::Rigid => 12,
        };
        assert_eq!(states.len(), n, "{level:?}: {:?}", states.iter().map(|s| &s.state).collect::<Vec<_>>());
        for s in &states {
            assert!(s.moved(), "{level:?}: {} did not move ({} {})", s.state, s.peak_excursion, s.unit);
            assert!(s.fraction < 1e-6, "{level:?}: {} differs by {:e} of its excursion", s.state, s.fraction);
        }
        eprintln!("{level:?}: worst {:?}", worst(&states).map(|w| (&w.state, w.fraction)));
    }
}

/// Without eta columns (JSBSim alone) a flexible replay says which column it lacks and what to do.
#[test]
fn a_flexible_replay_of_jsbsim_alone_names_the_missing_column() {
    use flexsim::study::replay::{Recording, replay};
    let m = conf("conf1");
    let rigid = CoupledModel::new(&m, m.damping_stable.clone(), Level::Rigid).unwrap();
    let rec = Recording::parse(&reference_recording(&rigid, false)).unwrap();
    for level in [Level::Dynamic, Level::QuasiStatic] {
        let c = CoupledModel::new(&m, m.damping_stable.clone(), level).unwrap();
        let err = replay(&c, &rec).unwrap_err().to_string();
        assert!(err.contains("\"eta1\"") && err.contains("--level rigid") && err.contains(level.name()), "{err}");
    }
}
