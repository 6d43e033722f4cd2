//! End to end in the real JSBSim (the jsbsim PyPI package in the project venv, `make venv`):
//! `flexsim fly` and `flexsim trim --jsbsim` run the Python bridge against an in-process
//! daemon, and the results are held to the JSBSim issue's acceptance criteria.

use std::path::{Path, PathBuf};
use std::process::Command;

use serde_json::Value;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn python() -> PathBuf {
    let p = std::env::var_os("FLEXSIM_PYTHON").map(PathBuf::from).unwrap_or_else(|| root().join(".venv/bin/python"));
    assert!(p.exists(), "{} is missing: run `make venv` (make test does)", p.display());
    p
}

fn flexsim(args: &[&str]) -> String {
    let out = Command::new(env!("CARGO_BIN_EXE_flexsim")).args(args).env("FLEXSIM_PYTHON", python()).current_dir(root()).output().unwrap();
    assert!(out.status.success(), "flexsim {args:?} failed:\n{}", String::from_utf8_lossy(&out.stderr));
    String::from_utf8(out.stdout).unwrap()
}

fn temp_csv(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("flexsim-jsbsim-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

/// A CSV as columns by name.
fn columns(path: &Path) -> std::collections::HashMap<String, Vec<f64>> {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let names: Vec<String> = lines.next().unwrap().split(',').map(String::from).collect();
    let mut cols: Vec<Vec<f64>> = vec![Vec::new(); names.len()];
    for line in lines {
        for (c, v) in cols.iter_mut().zip(line.split(',')) {
            c.push(v.parse().unwrap());
        }
    }
    names.into_iter().zip(cols).collect()
}

fn fly(script: &str, level: &str, out: &Path) {
    flexsim(&["fly", script, "--level", level, "--out", out.to_str().unwrap()]);
}

fn paper_trim(conf: &str) -> toml::Value {
    let text = std::fs::read_to_string(root().join(format!("aircraft/{conf}/flex-model.toml"))).unwrap();
    let t: toml::Table = toml::from_str(&text).unwrap();
    t["paper"]["trim"].clone()
}

fn num(v: &toml::Value) -> f64 {
    v.as_float().or_else(|| v.as_integer().map(|i| i as f64)).unwrap()
}

#[test]
fn the_coupled_trim_matches_table_10() {
    for conf in ["conf1", "conf2", "conf3"] {
        let j: Value = serde_json::from_str(&flexsim(&["trim", "--conf", conf, "--jsbsim", "--json"])).unwrap();
        let p = paper_trim(conf);
        let got = |k: &str| j[k].as_f64().unwrap();
        let report = format!("{conf}: JSBSim {j}\npaper {p}");
        assert!((got("alpha_deg") - num(&p["alpha_deg"])).abs() < 0.02, "alpha\n{report}");
        assert!((got("throttle") - num(&p["throttle"])).abs() < 0.002, "throttle\n{report}");
        let dei = num(&p["dei_deg"]);
        let tolerance = if conf == "conf1" { 0.05 } else { 0.05 * dei.abs() };
        for k in ["dei_deg", "deo_deg"] {
            assert!((got(k) - dei).abs() < tolerance, "{k}\n{report}");
        }
        let eta1 = num(&p["eta"][0]);
        assert!((j["eta"][0].as_f64().unwrap() - eta1).abs() < 0.01 * eta1.abs(), "eta1\n{report}");
    }
}

#[test]
fn after_the_coupled_trim_60_s_hands_off_stay_trimmed() {
    for conf in ["conf1", "conf2", "conf3"] {
        let out = temp_csv(&format!("{conf}-cruise.csv"));
        fly(&format!("scripts/{conf}_cruise.xml"), "dynamic", &out);
        let c = columns(&out);
        assert!(c["time_s"].last().unwrap() >= &59.99, "{conf}: the run stopped early");
        let drift = |k: &str| c[k].iter().map(|v| (v - c[k][0]).abs()).fold(0.0, f64::max);
        assert!(drift("alpha_rad").to_degrees() < 0.02, "{conf}: alpha drifted {} deg", drift("alpha_rad").to_degrees());
        assert!(drift("h_m") < 5.0, "{conf}: h drifted {} m", drift("h_m"));
        // The run starts at the aeroelastic equilibrium: no transient in the modes either.
        assert!(drift("eta1") < 1e-3 * c["eta1"][0].abs(), "{conf}: eta1 moved by {}", drift("eta1"));
    }
}

#[test]
fn an_elevator_doublet_in_jsbsim_matches_the_reference_model() {
    for conf in ["conf1", "conf3"] {
        let out = temp_csv(&format!("{conf}-doublet.csv"));
        fly(&format!("scripts/{conf}_elevator_doublet.xml"), "dynamic", &out);
        let j: Value = serde_json::from_str(&flexsim(&["replay", out.to_str().unwrap(), "--conf", conf, "--json"])).unwrap();
        for state in ["alpha", "q", "theta", "eta1"] {
            let s = j["states"].as_array().unwrap().iter().find(|s| s["state"] == state).unwrap();
            let fraction = s["fraction"].as_f64().unwrap();
            assert!(s["peak_excursion"].as_f64().unwrap() > 0.0, "{conf}: {state} never moved");
            assert!(fraction < 0.02, "{conf}: {state} differs by {:.2} % of its peak excursion\n{j:#}", 100.0 * fraction);
        }
    }
}

#[test]
fn the_rigid_level_is_jsbsim_alone() {
    let script = "scripts/conf1_elevator_doublet.xml";
    let bridged = temp_csv("rigid.csv");
    fly(script, "rigid", &bridged);
    let alone = temp_csv("alone.csv");
    let status = Command::new(python())
        .args(["-m", "flexbridge", "run", script, "--out", alone.to_str().unwrap()])
        .env("PYTHONPATH", root().join("bridge"))
        .current_dir(root())
        .output()
        .unwrap();
    assert!(status.status.success(), "{}", String::from_utf8_lossy(&status.stderr));
    let (b, a) = (columns(&bridged), columns(&alone));
    for load in ["dL_N", "dY_N", "dRoll_N_m", "dM_N_m", "dN_N_m"] {
        assert!(b[load].iter().all(|v| *v == 0.0), "{load} is not zero at the rigid level");
    }
    let mut compared = 0;
    for (name, col) in &a {
        assert_eq!(&b[name], col, "{name} differs between the bridged rigid run and JSBSim alone");
        compared += 1;
    }
    assert!(compared > 20 && a["alpha_rad"].iter().any(|v| (v - a["alpha_rad"][0]).abs() > 1e-3), "the doublet did not fly");
}

#[test]
fn flying_a_missing_script_is_a_clear_error() {
    let out = Command::new(env!("CARGO_BIN_EXE_flexsim")).args(["fly", "scripts/nonexistent.xml"]).env("FLEXSIM_PYTHON", python()).current_dir(root()).output().unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("scripts/nonexistent.xml"), "{err}");
}

/// conf1's flutter dampings diverge by design: the bridge flags the first |eta_i| past
/// --eta-bound, flies on until JSBSim's state leaves the range the daemon accepts, and stops
/// there saying so; the CSV holds every frame up to there, every value in it finite.
#[test]
fn the_flutter_case_is_flagged_flies_on_and_stops_cleanly() {
    let csv = temp_csv("flutter.csv");
    let out = Command::new(env!("CARGO_BIN_EXE_flexsim"))
        .args(["fly", "scripts/conf1_elevator_doublet.xml", "--damping", "flutter", "--eta-bound", "20", "--out", csv.to_str().unwrap()])
        .env("FLEXSIM_PYTHON", python())
        .current_dir(root())
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{err}");
    assert_eq!(err.matches("passed --eta-bound 20 at t = ").count(), 1, "{err}");
    assert!(err.contains("must be within +-90 deg") && err.contains("every line complete"), "{err}");
    let c = columns(&csv);
    assert!(c.values().flatten().all(|v| v.is_finite()));
    let peak = (1..=8).flat_map(|i| c[&format!("eta{i}")].iter().map(|v| v.abs())).fold(0.0, f64::max);
    assert!(peak > 100.0, "peak |eta| {peak}: it did not diverge");
}

/// What a newcomer does from the README: copy a script, make the doublet bigger, compare.
#[test]
fn compare_flies_a_modified_script_at_three_levels() {
    let dir = temp_csv("compare");
    std::fs::create_dir_all(&dir).unwrap();
    let original = std::fs::read_to_string(root().join("scripts/conf3_elevator_doublet.xml")).unwrap();
    let bigger = original.replace("value=\"-0.05\"", "value=\"-0.15\"").replace("value=\"0.05\"", "value=\"0.15\"");
    assert_ne!(bigger, original);
    let script = dir.join("my_doublet.xml");
    std::fs::write(&script, bigger).unwrap();
    flexsim(&["compare", script.to_str().unwrap(), "--out", dir.to_str().unwrap()]);
    for f in ["my_doublet-rigid.csv", "my_doublet-quasi-static.csv", "my_doublet-dynamic.csv", "my_doublet-summary.md"] {
        assert!(dir.join(f).is_file(), "{f} missing");
    }
    let png = std::fs::read(dir.join("my_doublet.png")).unwrap();
    assert!(png.starts_with(b"\x89PNG") && png.len() > 50_000, "not a figure");
    let s: Value = serde_json::from_str(&std::fs::read_to_string(dir.join("my_doublet-summary.json")).unwrap()).unwrap();
    // The flexible aircraft answers a 3 deg doublet less in alpha than the rigid one, and its
    // modes, identified in JSBSim's free response, are the linear model's.
    let alpha = &s["peaks"][0][1];
    assert!(alpha[2].as_f64().unwrap() < alpha[0].as_f64().unwrap(), "{alpha}");
    assert!(alpha[0].as_f64().unwrap() > 1.0, "a 3 deg doublet should move alpha by more than 1 deg: {alpha}");
    for m in s["modes"].as_array().unwrap() {
        let (id, lin) = (&m["identified"], &m["linear"]);
        let (wi, wl) = (id["frequency_rad_s"].as_f64().unwrap(), lin["frequency_rad_s"].as_f64().unwrap());
        let (zi, zl) = (id["damping_ratio"].as_f64().unwrap(), lin["damping_ratio"].as_f64().unwrap());
        // The coupling holds the loads over each 1/120 s frame: light dampings shift by a few 1e-3.
        assert!((wi - wl).abs() < 0.01 * wl && (zi - zl).abs() < 0.01, "{m}");
    }
}

/// `flexsim bench` end to end on a short run: the three ways flown (a script 2400 frames long,
/// flown on to 3000: the count is the bench's, not the script's; the bench checks the bridge's), and the documented keys with
/// ratios that are what they say. No speed is asserted.
#[test]
fn bench_flies_the_script_three_ways_and_reports_the_ratios() {
    for (idle, profile) in [("block", None), ("spin-then-block", Some("--profile"))] {
        let mut args = vec!["bench", "--conf", "conf3", "--script", "scripts/conf3_aileron_pulse.xml", "--frames", "3000", "--repeat", "1", "--idle", idle, "--json"];
        args.extend(profile);
        let out = flexsim(&args);
        let b: Value = serde_json::from_str(&out).unwrap();
        assert_eq!((b["conf"].as_str(), b["frames"].as_u64(), b["idle"].as_str()), (Some("conf3"), Some(3000), Some(idle)));
        let f = |k: &str| b[k].as_f64().unwrap_or_else(|| panic!("{k} missing: {b}"));
        for k in ["jsbsim_fps", "rigid_bridge_fps", "flex_fps"] {
            assert!(f(k) > 0.0, "{k}: {b}");
        }
        assert!((f("flex_over_jsbsim") - f("flex_fps") / f("jsbsim_fps")).abs() < 1e-12, "{b}");
        assert!((f("rigid_over_jsbsim") - f("rigid_bridge_fps") / f("jsbsim_fps")).abs() < 1e-12, "{b}");
        let parts = b.get("flex_profile_us").and_then(Value::as_object).map(|p| p.keys().cloned().collect::<Vec<_>>());
        let expected = profile.map(|_| ["read_and_pack", "round_trip", "set_loads", "jsbsim_run"].map(String::from).to_vec());
        assert_eq!(parts, expected, "{b}");
    }
}
