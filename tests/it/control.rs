//! Control studies end to end (docs/control.md): `flexsim control design` (SciPy's Riccati solver
//! in the project venv), `modes --control`, and the laws flown through the real JSBSim by `fly`
//! and `compare --control`, held to the control issue's targets.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::process::Output;
use std::sync::OnceLock;

use serde_json::Value;

use crate::support::{columns, flexsim_cmd, python};

fn run(args: &[&str]) -> Output {
    flexsim_cmd().args(args).env("FLEXSIM_PYTHON", python()).output().unwrap()
}

fn flexsim(args: &[&str]) -> String {
    let out = run(args);
    assert!(out.status.success(), "flexsim {args:?} failed:\n{}", String::from_utf8_lossy(&out.stderr));
    String::from_utf8(out.stdout).unwrap()
}

/// The error of a command that must fail.
fn refused(args: &[&str]) -> String {
    let out = run(args);
    assert!(!out.status.success(), "flexsim {args:?} should have failed");
    String::from_utf8_lossy(&out.stderr).into_owned()
}

fn dir() -> PathBuf {
    let d = std::env::temp_dir().join(format!("flexsim-control-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// The designs, made once for every test that needs them: (law file, its summary).
fn design(name: &str, args: &[&str]) -> (PathBuf, Value) {
    let law = dir().join(format!("{name}.json"));
    let mut all = vec!["control", "design", "--json", "--out", s(&law)];
    all.extend_from_slice(args);
    let summary: Value = serde_json::from_str(&flexsim(&all)).unwrap();
    (law, summary["summary"].clone())
}

fn flutter_law() -> &'static (PathBuf, Value) {
    static LAW: OnceLock<(PathBuf, Value)> = OnceLock::new();
    LAW.get_or_init(|| {
        design("conf1-flutter", &["--conf", "conf1", "--damping", "flutter", "--objective", "flutter-suppression"])
    })
}

fn gust_law() -> &'static (PathBuf, Value) {
    static LAW: OnceLock<(PathBuf, Value)> = OnceLock::new();
    LAW.get_or_init(|| design("conf3-gust", &["--conf", "conf3", "--objective", "gust-alleviation"]))
}

fn f(v: &Value) -> f64 {
    v.as_f64().unwrap_or_else(|| panic!("not a number: {v}"))
}

/// The least damping ratio of the poles labelled `label` (one of each pair in the list).
fn zeta_of(poles: &Value, label: &str) -> f64 {
    poles
        .as_array()
        .unwrap()
        .iter()
        .filter(|p| p["label"] == label)
        .map(|p| {
            let (re, im) = (f(&p["re"]), f(&p["im"]));
            -re / re.hypot(im)
        })
        .fold(f64::INFINITY, f64::min)
}

fn robust(summary: &Value) {
    for case in summary["robustness"].as_array().unwrap() {
        assert!(case["stable"].as_bool().unwrap() && f(&case["max_real_1_s"]) < 0.0, "{case}");
    }
    assert!(summary["stable_and_robust"].as_bool().unwrap(), "{summary}");
}

#[test]
fn the_flutter_law_stabilizes_table_12_on_the_linear_model() {
    let (law, summary) = flutter_law();
    // Every closed-loop pole in the left half plane, every flexible mode damped to 0.02 at least.
    assert!(f(&summary["max_real_1_s"]) < 0.0, "{summary}");
    assert!(f(&summary["min_flexible_zeta"]) >= 0.02, "{summary}");
    robust(summary);
    // Short period and dutch roll no less damped than the paper's stable set open loop.
    let open: Value =
        serde_json::from_str(&flexsim(&["modes", "--conf", "conf1", "--thrust", "body-axis", "--json"])).unwrap();
    for (mode, key) in [("short period", "short_period_zeta"), ("dutch roll", "dutch_roll_zeta")] {
        let open = zeta_of(&open["poles"], mode);
        assert!(f(&summary[key]) >= open, "{mode}: {} against {open}", summary[key]);
    }
    // The law file says what it is.
    let file: Value = serde_json::from_str(&std::fs::read_to_string(law).unwrap()).unwrap();
    assert_eq!(file["format"], "flexsim-control-law/1");
    assert_eq!(file["conf"], "conf1");
    assert_eq!(file["objective"], "flutter-suppression");
    assert!((f(&file["dt_s"]) - 1.0 / 120.0).abs() < 1e-15);
    let outputs: Vec<&str> = file["outputs"].as_array().unwrap().iter().map(|o| o["name"].as_str().unwrap()).collect();
    assert_eq!(outputs, ["dei", "deo", "dasi", "daso", "daai", "daao", "drl", "dru"]);
    assert!(file["inputs"].as_array().unwrap().iter().all(|i| i["name"] != "V"), "V is not fed back");

    // The same law on the stable set: still stable and robust; the pole map is drawn.
    let j: Value = serde_json::from_str(&flexsim(&[
        "modes",
        "--conf",
        "conf1",
        "--damping",
        "stable",
        "--control",
        s(law),
        "--json",
    ]))
    .unwrap();
    robust(&j["summary"]);
    let png = std::fs::read(j["pole_map"].as_str().unwrap()).unwrap();
    assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
}

const SURFACES: [&str; 8] = ["dei", "deo", "dasi", "daso", "daai", "daao", "drl", "dru"];

/// The surfaces inside their actuators' limits (aircraft/actuators.toml: 20 deg, 60 deg/s), and
/// the fraction of frames at the rate limit.
fn surfaces_within_limits(c: &HashMap<String, Vec<f64>>) -> f64 {
    let dt = c["time_s"][1] - c["time_s"][0];
    let (mut limited, mut frames) = (0, 0);
    for s in SURFACES {
        let a = &c[&format!("{s}_act_rad")];
        assert!(a.iter().all(|v| v.abs() <= 20f64.to_radians() + 1e-12), "{s} past 20 deg");
        let rate_limit = 60f64.to_radians() * dt;
        limited += a.windows(2).filter(|w| (w[1] - w[0]).abs() >= 0.999 * rate_limit).count();
        frames += a.len() - 1;
    }
    limited as f64 / frames as f64
}

/// The row of a summary table, a number per run (NaN where the run has no such column).
fn row(summary: &Value, table: &str, label: &str) -> Vec<f64> {
    let rows = summary[table].as_array().unwrap();
    let (_, values) = rows.iter().map(|r| (r[0].as_str().unwrap(), &r[1])).find(|(l, _)| *l == label).unwrap();
    values.as_array().unwrap().iter().map(|v| v.as_f64().unwrap_or(f64::NAN)).collect()
}

#[test]
fn the_flutter_law_flies_conf1_through_jsbsim() {
    let (law, _) = flutter_law();
    let out = dir().join("flutter-compare");
    flexsim(&[
        "compare",
        "scripts/conf1_elevator_doublet.xml",
        "--damping",
        "flutter",
        "--control",
        s(law),
        "--out",
        s(&out),
    ]);
    let summary_text = std::fs::read_to_string(out.join("conf1_elevator_doublet-summary.md")).unwrap();
    assert!(summary_text.contains("The dynamic run stopped"), "open loop, Table 12 diverges:\n{summary_text}");
    // Closed loop: the whole script, every mode bounded and decaying.
    let c = columns(&out.join("conf1_elevator_doublet-dynamic-control.csv"));
    let t = &c["time_s"];
    assert!((t[t.len() - 1] - 20.0).abs() < 1e-6, "the run ends at {}", t[t.len() - 1]);
    for i in 1..=8 {
        let eta = &c[&format!("eta{i}")];
        let dev: Vec<f64> = eta.iter().map(|e| (e - eta[0]).abs()).collect();
        let peak = dev.iter().copied().fold(0.0, f64::max);
        let last: f64 = dev.iter().zip(t).filter(|(_, t)| **t > 18.0).map(|(d, _)| *d).fold(0.0, f64::max);
        assert!(peak < 0.5, "eta{i} moved {peak} from trim");
        assert!(last <= 0.05 * peak + 1e-9, "eta{i}: {last} in the last 2 s against a peak of {peak}");
    }
    assert!(surfaces_within_limits(&c) < 0.01);
    // The first flexible mode identified in the closed-loop run against the closed loop's pole.
    let j: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("conf1_elevator_doublet-summary.json")).unwrap())
            .unwrap();
    let mode = j["closed_loop_modes"].as_array().unwrap().iter().find(|m| m["mode"] == "flexible mode 1").unwrap();
    let (identified, linear) = (f(&mode["identified"]["damping_ratio"]), f(&mode["linear"]["damping_ratio"]));
    assert!((identified - linear).abs() <= 0.2 * linear, "identified zeta {identified}, linear {linear}");

    // 60 s of cruise with Table 12's dampings: open loop, rounding alone would grow into flutter.
    let cruise = dir().join("flutter-cruise.csv");
    flexsim(&["fly", "scripts/conf1_cruise.xml", "--damping", "flutter", "--control", s(law), "--out", s(&cruise)]);
    let c = columns(&cruise);
    let alpha = &c["alpha_rad"];
    assert!((c["time_s"][alpha.len() - 1] - 60.0).abs() < 1e-6);
    assert!(alpha.iter().all(|a| (a - alpha[0]).abs() < 0.05f64.to_radians()), "alpha leaves its trim");
}

#[test]
fn the_flutter_law_leaves_the_stable_aircraft_s_doublet_as_it_was() {
    let (law, _) = flutter_law();
    let out = dir().join("stable-compare");
    flexsim(&["compare", "scripts/conf1_elevator_doublet.xml", "--control", s(law), "--out", s(&out)]);
    let j: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("conf1_elevator_doublet-summary.json")).unwrap())
            .unwrap();
    assert_eq!(j["levels"], serde_json::json!(["rigid", "quasi-static", "dynamic", "closed loop"]));
    let q = row(&j, "peaks", "q (deg/s)");
    assert!((q[3] - q[2]).abs() <= 0.1 * q[2], "peak q closed loop {} against open loop {}", q[3], q[2]);
    let c = columns(&out.join("conf1_elevator_doublet-dynamic-control.csv"));
    assert!(surfaces_within_limits(&c) < 0.01);
}

#[test]
fn the_gust_law_alleviates_conf3_s_turbulence() {
    let (law, summary) = gust_law();
    robust(summary);
    let out = dir().join("gust-compare");
    flexsim(&["compare", "scripts/conf3_turbulence.xml", "--control", s(law), "--out", s(&out)]);
    let j: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("conf3_turbulence-summary.json")).unwrap()).unwrap();
    let eta1 = row(&j, "rms", "eta1");
    let nz = row(&j, "rms", "nz (g)");
    let surfaces = row(&j, "rms", "largest control-law surface (deg)");
    assert!(eta1[3] <= 0.7 * eta1[2], "eta1 RMS {} closed loop against {} open loop", eta1[3], eta1[2]);
    assert!(nz[3] <= nz[2], "nz RMS {} closed loop against {} open loop", nz[3], nz[2]);
    assert!(surfaces[3] < 3.0, "surface RMS {} deg", surfaces[3]);
    // Turbulence forces every run throughout: no free response, so no mode is fitted to it.
    for key in ["modes", "closed_loop_modes"] {
        let modes = j[key].as_array().unwrap();
        assert!(!modes.is_empty() && modes.iter().all(|m| m["identified"].is_null()), "{key}: {modes:?}");
    }
    assert!(j["forced_by"].as_str().unwrap().contains("turbulence"), "{}", j["forced_by"]);
    let c = columns(&out.join("conf3_turbulence-dynamic-control.csv"));
    assert!(surfaces_within_limits(&c) < 0.01);
}

#[test]
fn a_law_for_another_run_is_refused_with_the_mismatch_named() {
    let (law, _) = flutter_law();
    let e = refused(&["fly", "scripts/conf3_elevator_doublet.xml", "--control", s(law)]);
    assert!(e.contains("designed for conf1, not for this run's conf3"), "{e}");
    let e = refused(&["fly", "scripts/conf1_elevator_doublet.xml", "--rate-hz", "240", "--control", s(law)]);
    assert!(e.contains("frame time") && e.contains("--rate-hz"), "{e}");
    let e = refused(&["fly", "scripts/conf1_elevator_doublet.xml", "--level", "rigid", "--control", s(law)]);
    assert!(e.contains("dynamic level"), "{e}");
    let e = refused(&["serve-native", "--conf", "conf3", "--control", s(law)]);
    assert!(e.contains("designed for conf1"), "{e}");

    let text = std::fs::read_to_string(law).unwrap();
    let edited = |name: &str, from: &str, to: &str| {
        assert!(text.contains(from), "{from}");
        let p = dir().join(name);
        std::fs::write(&p, text.replacen(from, to, 1)).unwrap();
        p
    };
    let p = edited("flap.json", "\"name\": \"drl\"", "\"name\": \"flap\"");
    let e = refused(&["fly", "scripts/conf1_elevator_doublet.xml", "--control", s(&p)]);
    assert!(e.contains("\"flap\" is not a surface"), "{e}");
    let p = edited("huge.json", "\"A\": [\n    [\n      ", "\"A\": [\n    [\n      1e999, ");
    let e = refused(&["fly", "scripts/conf1_elevator_doublet.xml", "--control", s(&p)]);
    assert!(e.contains("is not a control law") || e.contains("not finite"), "{e}");
    let p = edited("lag.json", "\"lag_rad_s\": 80.0", "\"lag_rad_s\": 40.0");
    let e = refused(&["fly", "scripts/conf1_elevator_doublet.xml", "--control", s(&p)]);
    assert!(e.contains("actuator") && e.contains("aircraft/actuators.toml"), "{e}");
    let e = refused(&["fly", "scripts/conf1_elevator_doublet.xml", "--control", "no-such-law.json"]);
    assert!(e.contains("cannot read the control law no-such-law.json"), "{e}");
}
