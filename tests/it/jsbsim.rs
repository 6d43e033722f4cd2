//! End to end in the real JSBSim (the jsbsim PyPI package in the project venv, `make venv`):
//! `flexsim fly` and `flexsim trim --jsbsim` run the Python bridge against an in-process
//! daemon, and the results are held to the JSBSim issue's acceptance criteria.

use std::path::{Path, PathBuf};
use std::process::Command;

use serde_json::Value;

use crate::support::{columns, flexsim_cmd, num, python, root};

fn flexsim(args: &[&str]) -> String {
    let out = flexsim_cmd().args(args).env("FLEXSIM_PYTHON", python()).output().unwrap();
    assert!(out.status.success(), "flexsim {args:?} failed:\n{}", String::from_utf8_lossy(&out.stderr));
    String::from_utf8(out.stdout).unwrap()
}

fn temp_csv(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("flexsim-jsbsim-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

fn fly(script: &str, level: &str, out: &Path) {
    flexsim(&["fly", script, "--level", level, "--out", out.to_str().unwrap()]);
}

fn paper_trim(conf: &str) -> toml::Value {
    let text = std::fs::read_to_string(root().join(format!("aircraft/{conf}/flex-model.toml"))).unwrap();
    let t: toml::Table = toml::from_str(&text).unwrap();
    t["paper"]["trim"].clone()
}

#[test]
fn the_coupled_trim_matches_table_10() {
    for conf in ["conf1", "conf2", "conf3"] {
        let j: Value = serde_json::from_str(&flexsim(&["trim", "--conf", conf, "--jsbsim", "--json"])).unwrap();
        // In-process (the default) and over UDP: the same trim to the last bit.
        let udp = flexsim(&["trim", "--conf", conf, "--jsbsim", "--transport", "udp", "--json"]);
        assert_eq!(serde_json::from_str::<Value>(&udp).unwrap(), j, "{conf}: over UDP {udp}");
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

/// The coupled trim is refined to the rounding floor: 60 s hands-off, neither level drifts but
/// by what the planet does to a straight flight (it climbs away from a 1e10 m sphere by
/// V^2 t^2 / 2R, 1.0 mm in 20 s), and the dynamic level flies as the rigid one does (before the
/// refinement JSBSim's trim tolerance made conf3's dynamic level lose 1.9 cm in 20 s, the rigid
/// level 0.2 cm).
#[test]
fn after_the_coupled_trim_60_s_hands_off_stay_trimmed() {
    for conf in ["conf1", "conf2", "conf3"] {
        let runs: Vec<_> = ["rigid", "dynamic"]
            .iter()
            .map(|level| {
                let out = temp_csv(&format!("{conf}-cruise-{level}.csv"));
                fly(&format!("scripts/{conf}_cruise.xml"), level, &out);
                columns(&out)
            })
            .collect();
        for (level, c) in ["rigid", "dynamic"].iter().zip(&runs) {
            assert!(c["time_s"].last().unwrap() >= &59.99, "{conf} {level}: the run stopped early");
            let drift = |k: &str| c[k].iter().map(|v| (v - c[k][0]).abs()).fold(0.0, f64::max);
            assert!(
                drift("alpha_rad").to_degrees() < 1e-4,
                "{conf} {level}: alpha drifted {} deg",
                drift("alpha_rad").to_degrees()
            );
            assert!(drift("h_m") < 0.01, "{conf} {level}: h drifted {} m", drift("h_m"));
            assert!(drift("V_m_s") < 1e-3, "{conf} {level}: V drifted {} m/s", drift("V_m_s"));
            if *level == "dynamic" {
                // The run starts at the aeroelastic equilibrium: no transient in the modes either.
                assert!(drift("eta1") < 1e-5 * c["eta1"][0].abs(), "{conf}: eta1 moved by {}", drift("eta1"));
            }
        }
        let at_20_s = |c: &std::collections::HashMap<String, Vec<f64>>| {
            let k = c["time_s"].iter().position(|t| *t >= 20.0 - 1e-9).unwrap();
            c["h_m"][k] - c["h_m"][0]
        };
        let (rigid, dynamic) = (at_20_s(&runs[0]), at_20_s(&runs[1]));
        assert!(
            (dynamic - rigid).abs() < 1e-4 && rigid.abs() < 2e-3,
            "{conf}: h after 20 s: rigid {rigid} m, dynamic {dynamic} m"
        );
    }
}

/// `flexsim replay --json` of a recording.
fn replay(csv: &Path, conf: &str, level: &str) -> Value {
    serde_json::from_str(&flexsim(&["replay", csv.to_str().unwrap(), "--conf", conf, "--level", level, "--json"]))
        .unwrap()
}

/// Every configuration, manoeuvre and level at 120 Hz: every state and load of the run (V, h, nz
/// and ny as much as alpha and q, every eta_i and eta_dot_i) within 1 % of its excursion of the
/// standalone reference model. What each manoeuvre must move, moved.
#[test]
fn every_state_of_every_manoeuvre_matches_the_reference_model() {
    let moves: [(&str, &[&str]); 3] = [
        ("elevator_doublet", &["V", "alpha", "q", "theta", "h", "nz"]),
        ("aileron_pulse", &["beta", "p", "r", "phi", "psi", "ny"]),
        ("rudder_doublet", &["beta", "p", "r", "phi", "psi", "ny"]),
    ];
    let runs: Vec<(String, &str, &str, &[&str])> = ["conf1", "conf2", "conf3"]
        .iter()
        .flat_map(|conf| {
            moves.iter().flat_map(move |(script, moved)| {
                ["rigid", "quasi-static", "dynamic"].map(|level| (conf.to_string(), *script, level, *moved))
            })
        })
        .collect();
    let mut results = Vec::new();
    for (conf, script, level, moved) in &runs {
        let out = temp_csv(&format!("{conf}-{script}-{level}.csv"));
        fly(&format!("scripts/{conf}_{script}.xml"), level, &out);
        let j = replay(&out, conf, level);
        let states = j["states"].as_array().unwrap();
        for s in states {
            let (state, fraction) = (s["state"].as_str().unwrap(), s["fraction"].as_f64().unwrap());
            if fraction > 0.01 {
                results.push(format!(
                    "{conf} {script} {level}: {state} differs by {:.3} % of its excursion",
                    100.0 * fraction
                ));
            }
            if moved.contains(&state) && s["peak_excursion"].as_f64().unwrap() <= 1e-6 {
                results.push(format!("{conf} {script} {level}: {state} never moved"));
            }
        }
        let flexible: &[&str] = match *level {
            "dynamic" => &["eta1", "eta_dot1", "dL", "dM"],
            "quasi-static" => &["eta1", "dL", "dM"],
            _ => &[],
        };
        for name in flexible {
            assert!(states.iter().any(|s| s["state"] == *name), "{conf} {script} {level}: {name} not compared");
        }
    }
    assert!(results.is_empty(), "{}", results.join("\n"));
}

/// `flexsim convergence`: conf1's and conf3's elevator doublets at 30-480 Hz. Over 60-480 Hz
/// every state converges at second order (a fitted order of at least 1.8), but those that stop
/// falling below 1e-4 of their excursion, the floor of JSBSim's arithmetic on its planet (V and
/// h; docs/coupling.md), where an order says nothing of the exchange. README's table is this
/// command's.
#[test]
fn the_doublets_converge_at_second_order_and_the_readme_has_the_table() {
    let dir = temp_csv("convergence");
    let out = flexsim(&["convergence", "--out", dir.to_str().unwrap(), "--json"]);
    let tables: Value = serde_json::from_str(&out).unwrap();
    for t in tables.as_array().unwrap() {
        let conf = t["conf"].as_str().unwrap();
        let states = t["states"].as_array().unwrap();
        assert!(states.iter().filter(|s| !s["order"].is_null()).count() >= 12, "{conf}: too few states moved");
        for s in states.iter().filter(|s| !s["order"].is_null()) {
            let (state, order) = (s["state"].as_str().unwrap(), s["order"].as_f64().unwrap());
            let fractions: Vec<f64> = s["fractions"].as_array().unwrap().iter().map(|f| f.as_f64().unwrap()).collect();
            if s["at_floor"].as_bool().unwrap() {
                assert!(*fractions.last().unwrap() < 1e-4, "{conf} {state}: {fractions:?}");
            } else {
                assert!(order >= 1.8, "{conf} {state}: order {order:.2} over 60-480 Hz: {fractions:?}");
            }
        }
        // What the exchange changes most converges above the floor.
        for name in ["q", "eta1", "dM"] {
            let s = states.iter().find(|s| s["state"] == name).unwrap();
            assert!(!s["at_floor"].as_bool().unwrap(), "{conf}: {name} at the floor: {s}");
        }
    }
    let markdown = std::fs::read_to_string(dir.join("convergence.md")).unwrap();
    let readme = std::fs::read_to_string(root().join("README.md")).unwrap();
    let block = readme
        .split("<!-- convergence:begin -->\n")
        .nth(1)
        .and_then(|r| r.split("<!-- convergence:end -->").next())
        .expect("README.md has the convergence markers");
    assert_eq!(
        block,
        markdown,
        "README.md's convergence table is stale: paste {}",
        dir.join("convergence.md").display()
    );
}

/// The only approximation the daemon makes: a frame's matrices (the state transition and what
/// the static equilibrium's rate adds) reused within 0.3 % of their flow condition, corrected to
/// first order. Over conf1's turbulence script (the airspeed wanders over
/// 220-230 m/s) no state, mode or load differs from a run without the cache by more than 0.1 %
/// of its excursion (measured: 4e-5).
#[test]
fn the_cache_changes_no_state_in_turbulence() {
    let script = "scripts/conf1_turbulence.xml";
    let (cached, exact) = (temp_csv("turbulence-cached.csv"), temp_csv("turbulence-exact.csv"));
    flexsim(&["fly", script, "--out", cached.to_str().unwrap()]);
    flexsim(&["fly", script, "--out", exact.to_str().unwrap(), "--cache-tolerance", "0"]);
    let (a, b) = (columns(&cached), columns(&exact));
    let mut checked = 0;
    for (name, x) in &b {
        let still = if name.starts_with('d') && name.contains("_N") { 1e-3 } else { 1e-6 };
        let excursion = x.iter().map(|v| (v - x[0]).abs()).fold(0.0, f64::max);
        if name == "time_s" || excursion <= still {
            continue;
        }
        let y = &a[name];
        // psi is in [0, 2 pi): a difference across north is a small one.
        let wrap = |d: f64| {
            if name == "psi_rad" {
                (d + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI
            } else {
                d
            }
        };
        let rms = (x.iter().zip(y).map(|(p, q)| wrap(p - q).powi(2)).sum::<f64>() / x.len() as f64).sqrt();
        assert!(
            rms <= 1e-3 * excursion,
            "{name}: the cache moves it by {:.4} % of its excursion",
            100.0 * rms / excursion
        );
        checked += 1;
    }
    assert!(checked > 30, "only {checked} columns moved");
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
    assert!(
        compared > 20 && a["alpha_rad"].iter().any(|v| (v - a["alpha_rad"][0]).abs() > 1e-3),
        "the doublet did not fly"
    );
}

#[test]
fn flying_a_missing_script_is_a_clear_error() {
    let out = flexsim_cmd().args(["fly", "scripts/nonexistent.xml"]).env("FLEXSIM_PYTHON", python()).output().unwrap();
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
    let out = flexsim_cmd()
        .args([
            "fly",
            "scripts/conf1_elevator_doublet.xml",
            "--damping",
            "flutter",
            "--eta-bound",
            "20",
            "--out",
            csv.to_str().unwrap(),
        ])
        .env("FLEXSIM_PYTHON", python())
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{err}");
    assert_eq!(err.matches("passed --eta-bound 20 at t = ").count(), 1, "{err}");
    assert!(err.contains("is outside its physical range") && err.contains("every line complete"), "{err}");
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
    // Over UDP first, then in-process (the default) over it: the same three CSVs and summary.
    flexsim(&["compare", script.to_str().unwrap(), "--transport", "udp", "--out", dir.to_str().unwrap()]);
    let files =
        ["my_doublet-rigid.csv", "my_doublet-quasi-static.csv", "my_doublet-dynamic.csv", "my_doublet-summary.json"];
    let over_udp: Vec<Vec<u8>> = files.iter().map(|f| std::fs::read(dir.join(f)).unwrap()).collect();
    flexsim(&["compare", script.to_str().unwrap(), "--out", dir.to_str().unwrap()]);
    for (f, udp) in files.iter().zip(&over_udp) {
        assert!(std::fs::read(dir.join(f)).unwrap() == *udp, "{f} differs between the transports");
    }
    assert!(dir.join("my_doublet-summary.md").is_file(), "the summary is missing");
    let png = std::fs::read(dir.join("my_doublet.png")).unwrap();
    assert!(png.starts_with(b"\x89PNG") && png.len() > 50_000, "not a figure");
    let s: Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("my_doublet-summary.json")).unwrap()).unwrap();
    // The flexible aircraft answers a 3 deg doublet less in alpha than the rigid one, and its
    // modes, identified in JSBSim's free response, are the linear model's.
    let alpha = &s["peaks"][0][1];
    assert!(alpha[2].as_f64().unwrap() < alpha[0].as_f64().unwrap(), "{alpha}");
    // A symmetric manoeuvre: no lateral rows, no Dutch roll to identify.
    let labels: Vec<&str> = s["peaks"].as_array().unwrap().iter().map(|p| p[0].as_str().unwrap()).collect();
    assert_eq!(labels, ["alpha (deg)", "q (deg/s)", "nz (g)", "theta (deg)", "h (m)", "eta1"]);
    assert!(alpha[0].as_f64().unwrap() > 1.0, "a 3 deg doublet should move alpha by more than 1 deg: {alpha}");
    for m in s["modes"].as_array().unwrap() {
        let (id, lin) = (&m["identified"], &m["linear"]);
        let (wi, wl) = (id["frequency_rad_s"].as_f64().unwrap(), lin["frequency_rad_s"].as_f64().unwrap());
        let (zi, zl) = (id["damping_ratio"].as_f64().unwrap(), lin["damping_ratio"].as_f64().unwrap());
        // The coupling holds the loads over each 1/120 s frame: light dampings shift by a few 1e-3.
        assert!((wi - wl).abs() < 0.01 * wl && (zi - zl).abs() < 0.01, "{m}");
    }
}

/// A rudder doublet's comparison shows what it moves: the lateral states beside the longitudinal
/// ones, and the Dutch roll identified in JSBSim's free response, the linear model's.
#[test]
fn compare_of_a_rudder_doublet_shows_the_lateral_states_and_the_dutch_roll() {
    let dir = temp_csv("compare-rudder");
    flexsim(&["compare", "scripts/conf3_rudder_doublet.xml", "--out", dir.to_str().unwrap()]);
    let s: Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("conf3_rudder_doublet-summary.json")).unwrap()).unwrap();
    let peaks = s["peaks"].as_array().unwrap();
    for label in ["beta (deg)", "p (deg/s)", "r (deg/s)", "phi (deg)", "ny (g)"] {
        let row = peaks.iter().find(|p| p[0] == label).unwrap_or_else(|| panic!("no {label} row: {peaks:?}"));
        assert!(row[1].as_array().unwrap().iter().all(|v| v.as_f64().unwrap() > 1e-3), "{label}: {row}");
    }
    let dutch = s["modes"].as_array().unwrap().iter().find(|m| m["mode"] == "dutch roll").expect("no dutch roll");
    let (id, lin) = (&dutch["identified"], &dutch["linear"]);
    let (wi, wl) = (id["frequency_rad_s"].as_f64().unwrap(), lin["frequency_rad_s"].as_f64().unwrap());
    let (zi, zl) = (id["damping_ratio"].as_f64().unwrap(), lin["damping_ratio"].as_f64().unwrap());
    assert!((wi - wl).abs() < 0.01 * wl && (zi - zl).abs() < 0.01, "{dutch}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// `flexsim bench` end to end on a short run: the three ways flown (a script 2400 frames long,
/// flown on to 3000: the count is the bench's, not the script's; the bench checks the bridge's),
/// and the documented keys with ratios that are what they say. No speed is asserted.
#[test]
fn bench_flies_the_script_three_ways_and_reports_the_ratios() {
    for (idle, profile) in [("block", None), ("spin-then-block", Some("--profile"))] {
        let mut args = vec![
            "bench",
            "--conf",
            "conf3",
            "--script",
            "scripts/conf3_aileron_pulse.xml",
            "--frames",
            "3000",
            "--repeat",
            "1",
            "--idle",
            idle,
            "--json",
        ];
        args.extend(profile);
        let out = flexsim(&args);
        let b: Value = serde_json::from_str(&out).unwrap();
        assert_eq!(
            (b["conf"].as_str(), b["frames"].as_u64(), b["idle"].as_str()),
            (Some("conf3"), Some(3000), Some(idle))
        );
        let f = |k: &str| b[k].as_f64().unwrap_or_else(|| panic!("{k} missing: {b}"));
        for k in ["jsbsim_fps", "rigid_bridge_fps", "flex_fps", "inprocess_fps"] {
            assert!(f(k) > 0.0, "{k}: {b}");
        }
        assert!((f("flex_over_jsbsim") - f("flex_fps") / f("jsbsim_fps")).abs() < 1e-12, "{b}");
        assert!((f("inprocess_over_jsbsim") - f("inprocess_fps") / f("jsbsim_fps")).abs() < 1e-12, "{b}");
        assert!((f("rigid_over_jsbsim") - f("rigid_bridge_fps") / f("jsbsim_fps")).abs() < 1e-12, "{b}");
        let expected =
            profile.map(|_| ["read_and_pack", "round_trip", "set_loads", "jsbsim_run"].map(String::from).to_vec());
        for key in ["flex_profile_us", "inprocess_profile_us"] {
            let parts = b.get(key).and_then(Value::as_object).map(|p| p.keys().cloned().collect::<Vec<_>>());
            assert_eq!(parts, expected, "{key}: {b}");
        }
    }
}

/// `--transport` times one way only; the other's keys are null. `--side-by-side` adds two
/// in-process runs at once.
#[test]
fn bench_over_one_transport_leaves_the_other_s_figures_null() {
    for (transport, timed, null) in [("udp", "flex_fps", "inprocess_fps"), ("inprocess", "inprocess_fps", "flex_fps")] {
        let mut args = vec!["bench", "--conf", "conf1", "--frames", "500", "--repeat", "1", "--transport", transport];
        if transport == "inprocess" {
            args.push("--side-by-side");
        }
        args.push("--json");
        let b: Value = serde_json::from_str(&flexsim(&args)).unwrap();
        assert!(b[timed].as_f64().is_some_and(|f| f > 0.0), "{b}");
        assert!(b[null].is_null(), "{b}");
        let pair = b.get("side_by_side_fps").and_then(Value::as_f64);
        assert_eq!(pair.is_some(), transport == "inprocess", "{b}");
        if let Some(pair) = pair {
            let ratio = b["side_by_side_over_one"].as_f64().unwrap();
            assert!((ratio - pair / b["inprocess_fps"].as_f64().unwrap()).abs() < 1e-12, "{b}");
        }
    }
    let out =
        flexsim_cmd().args(["bench", "--conf", "conf1", "--transport", "udp", "--side-by-side"]).output().unwrap();
    let e = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && e.contains("--side-by-side flies in-process runs"), "{e}");
}
