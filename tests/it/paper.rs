//! The paper's own answers, computed: trim against Table 10, poles against Tables 11 and 12,
//! with the tolerances of the model-core issue. A failure prints the whole comparison table.

use flexsim::flex::Level;
use flexsim::reference::analysis::{DampingChoice, analyse, trim_at_paper_condition};
use flexsim::reference::coupled::CoupledModel;
use flexsim::reference::poles::compare;
use flexsim::study::report;

use crate::support::conf;

fn check_trim(name: &str, dei_tolerance: impl Fn(f64) -> f64) {
    let m = conf(name);
    let t = trim_at_paper_condition(&CoupledModel::new(&m, m.damping_stable.clone(), Level::Dynamic).unwrap()).unwrap();
    let p = &m.paper.trim;
    let table = report::trim_table(&m, &(&t).into(), "reference model");
    let alpha = t.rigid.alpha_rad.to_degrees();
    assert!((alpha - p.alpha_deg).abs() < 0.01, "alpha off\n{table}");
    assert!((t.rigid.theta_rad.to_degrees() - p.theta_deg).abs() < 0.01, "theta off\n{table}");
    assert!((t.controls.throttle - p.throttle).abs() < 0.001, "throttle off\n{table}");
    for de in [t.controls.surfaces.dei_rad, t.controls.surfaces.deo_rad] {
        assert!((de.to_degrees() - p.dei_deg).abs() < dei_tolerance(p.dei_deg), "elevator off\n{table}");
    }
    assert!((t.eta[0] - p.eta[0]).abs() < 0.01 * p.eta[0].abs(), "eta1 off\n{table}");
    for (i, mode) in m.modes.iter().enumerate() {
        if !mode.symmetric {
            assert!(t.eta[i].abs() < 1e-12, "anti-symmetric eta{} = {} in level flight\n{table}", i + 1, t.eta[i]);
        }
    }
}

#[test]
fn conf1_trim_matches_table_10() {
    check_trim("conf1", |_| 0.02);
}

#[test]
fn conf2_trim_matches_table_10() {
    check_trim("conf2", |dei| 0.04 * dei.abs());
}

#[test]
fn conf3_trim_matches_table_10() {
    check_trim("conf3", |dei| 0.04 * dei.abs());
}

/// Oscillatory rigid and flexible poles within 1 % as complex numbers, roll and spiral within
/// 2 %, the height mode within 5 %.
fn tolerance(label: &str) -> f64 {
    match label {
        "roll" | "spiral" => 0.02,
        "height" => 0.05,
        _ => 0.01,
    }
}

fn check_poles(name: &str, choice: DampingChoice) {
    let m = conf(name);
    let a = analyse(&CoupledModel::new(&m, choice.resolve(&m).unwrap(), Level::Dynamic).unwrap()).unwrap();
    let (table, paper) = choice.paper_poles(&m).unwrap();
    let matches = compare(&a.poles, paper);
    let shown = report::poles_table(table, &matches, &a.poles);
    assert_eq!(matches.len(), paper.len());
    for mm in &matches {
        assert!(
            mm.relative_error < tolerance(&mm.label),
            "{name}: {} pole {} off by {:.3} %\n{shown}",
            mm.label,
            mm.paper,
            100.0 * mm.relative_error
        );
    }
    // Every pole is there: 4 nm flexible and lag states, 9 rigid ones (psi left out).
    assert_eq!(a.poles.len(), 9 + 4 * m.n_modes());
}

#[test]
fn conf1_poles_match_table_11() {
    check_poles("conf1", DampingChoice::Stable);
}

#[test]
fn conf2_poles_match_table_11() {
    check_poles("conf2", DampingChoice::Stable);
}

#[test]
fn conf3_poles_match_table_11() {
    check_poles("conf3", DampingChoice::Stable);
}

#[test]
fn conf1_flutter_poles_match_table_12() {
    check_poles("conf1", DampingChoice::Flutter);
}

#[test]
fn the_rigid_level_trims_without_flexible_loads() {
    // The rigid aircraft needs a different elevator: the elastic increments of Table 10 matter.
    let m = conf("conf1");
    let rigid =
        trim_at_paper_condition(&CoupledModel::new(&m, m.damping_stable.clone(), Level::Rigid).unwrap()).unwrap();
    let flex =
        trim_at_paper_condition(&CoupledModel::new(&m, m.damping_stable.clone(), Level::Dynamic).unwrap()).unwrap();
    assert!(rigid.eta.iter().all(|e| *e == 0.0));
    assert!((rigid.elevator_rad() - flex.elevator_rad()).abs().to_degrees() > 0.1);
}
