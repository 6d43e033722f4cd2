//! The `flexsim` binary end to end: its JSON layouts and its errors.

use serde_json::Value;

use crate::support::{flexsim_cmd, num};

fn flexsim(args: &[&str]) -> std::process::Output {
    flexsim_cmd().args(args).output().unwrap()
}

fn json(args: &[&str]) -> Value {
    let out = flexsim(args);
    assert!(out.status.success(), "{args:?}: {}", String::from_utf8_lossy(&out.stderr));
    serde_json::from_slice(&out.stdout).unwrap()
}

fn failure(args: &[&str]) -> String {
    let out = flexsim(args);
    assert!(!out.status.success(), "{args:?} should fail");
    String::from_utf8(out.stderr).unwrap()
}

fn data_file(conf: &str) -> toml::Value {
    let path = format!("{}/aircraft/{conf}/flex-model.toml", env!("CARGO_MANIFEST_DIR"));
    let table: toml::Table = toml::from_str(&std::fs::read_to_string(path).unwrap()).expect("the data file is TOML");
    toml::Value::Table(table)
}

fn nums(v: &toml::Value) -> Vec<f64> {
    v.as_array().unwrap().iter().map(num).collect()
}

fn jnums(v: &Value) -> Vec<f64> {
    v.as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect()
}

/// Every number of the data file appears, unchanged, where the documented layout puts it.
#[test]
fn model_json_reproduces_every_table_exactly() {
    for conf in ["conf1", "conf2", "conf3"] {
        let j = json(&["model", "--conf", conf, "--json"]);
        let t = data_file(conf);
        let nm = t["n_modes"].as_integer().unwrap() as usize;
        assert_eq!(j["name"], conf);
        assert_eq!(j["n_modes"], nm);
        assert_eq!(j["mass_kg"].as_f64().unwrap(), num(&t["mass"]["mass_kg"]));
        for k in ["ixx", "iyy", "izz", "ixz"] {
            assert_eq!(j["inertia_kg_m2"][k].as_f64().unwrap(), num(&t["mass"][&format!("{k}_kg_m2")]), "{conf} {k}");
        }
        for k in ["sw_m2", "bw_m", "cw_m"] {
            assert_eq!(j["geometry"][k].as_f64().unwrap(), num(&t["geometry"][k]));
        }
        let cols: Vec<&str> = t["rigid"]["columns"].as_array().unwrap().iter().map(|c| c.as_str().unwrap()).collect();
        for row in ["CL", "CD", "CY", "Cl", "Cm", "Cn"] {
            for (c, v) in cols.iter().zip(nums(&t["rigid"][row])) {
                assert_eq!(j["rigid"][row][c].as_f64().unwrap(), v, "{conf} {row} {c}");
            }
        }
        let omega = nums(&t["modes"]["omega_rad_s"]);
        let mu = nums(&t["modes"]["mu_kg_m2"]);
        for i in 0..nm {
            let mode = &j["modes"][i];
            assert_eq!(mode["omega_rad_s"].as_f64().unwrap(), omega[i]);
            assert_eq!(mode["mu_kg_m2"].as_f64().unwrap(), mu[i]);
            assert_eq!(mode["symmetric"].as_bool().unwrap(), t["modes"]["type"][i].as_str() == Some("S"));
        }
        for var in ["eta", "eta_dot", "eta_ddot", "lag1", "lag2"] {
            for (r, row) in ["dL", "dY", "dRoll", "dM", "dN"].iter().enumerate() {
                assert_eq!(jnums(&j["loads"][var][r]), nums(&t["loads"][var][row]), "{conf} loads {var} {row}");
            }
            for i in 0..nm {
                let row = format!("Q{}", i + 1);
                assert_eq!(
                    jnums(&j["genforce_flex"][var][i]),
                    nums(&t["genforce_flex"][var][&row]),
                    "{conf} genforce_flex {var} {row}"
                );
            }
        }
        for i in 0..nm {
            let row = format!("Q{}", i + 1);
            assert_eq!(jnums(&j["genforce_rigid"][i]), nums(&t["genforce_rigid"][&row]), "{conf} genforce_rigid {row}");
        }
    }
}

#[test]
fn trim_json_has_the_documented_fields() {
    let j = json(&["trim", "--conf", "conf2", "--json"]);
    for k in ["alpha_deg", "theta_deg", "throttle", "dei_deg", "deo_deg"] {
        assert!(j[k].as_f64().unwrap().is_finite(), "{k}");
    }
    assert_eq!(j["eta"].as_array().unwrap().len(), 9);
}

#[test]
fn modes_json_lists_every_pole() {
    let j = json(&["modes", "--conf", "conf1", "--json"]);
    let poles = j["poles"].as_array().unwrap();
    assert_eq!(poles.len(), 9 + 4 * 8);
    for label in [
        "short period",
        "phugoid",
        "height",
        "dutch roll",
        "roll",
        "spiral",
        "flexible mode 1",
        "flexible mode 8",
        "lag",
    ] {
        assert!(poles.iter().any(|p| p["label"] == label), "no {label}");
    }
    // Conjugate pairs come together.
    let im_sum: f64 = poles.iter().map(|p| p["im"].as_f64().unwrap()).sum();
    assert!(im_sum.abs() < 1e-9);
}

#[test]
fn linearize_json_names_every_row_and_column() {
    let j = json(&["linearize", "--conf", "conf3", "--json"]);
    let n = j["states"].as_array().unwrap().len();
    let m = j["inputs"].as_array().unwrap().len();
    let p = j["outputs"].as_array().unwrap().len();
    assert_eq!((n, m, p), (10 + 36, 9, 10 + 9 + 5));
    assert_eq!(j["states"][1]["name"], "alpha");
    assert_eq!(j["states"][1]["unit"], "rad");
    assert_eq!(j["outputs"][p - 1]["name"], "dN");
    for (key, rows, cols) in [("A", n, n), ("B", n, m), ("C", p, n), ("D", p, m)] {
        let mat = j[key].as_array().unwrap();
        assert_eq!(mat.len(), rows, "{key}");
        assert!(mat.iter().all(|r| r.as_array().unwrap().len() == cols), "{key}");
    }
}

#[test]
fn an_unknown_configuration_is_a_clear_error() {
    let err = failure(&["trim", "--conf", "conf7"]);
    assert!(err.contains("conf7") && err.contains("conf1, conf2 or conf3"), "{err}");
}

#[test]
fn flightgear_names_what_is_missing_before_starting_anything() {
    let dir = std::env::temp_dir().join(format!("flexsim-fg-cli-{}", std::process::id()));
    let out = dir.to_str().unwrap();
    let err = failure(&["flightgear", "--conf", "conf1", "--fgfs", "/no/such/fgfs", "--out", out]);
    assert!(err.contains("--fgfs /no/such/fgfs: no such program"), "{err}");
    let err = failure(&["flightgear", "--conf", "conf7", "--out", out]);
    assert!(err.contains("conf7"), "{err}");
    assert!(!dir.join("flightgear.json").exists(), "nothing started");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_wrong_damping_count_is_a_clear_error() {
    let err = failure(&["modes", "--conf", "conf1", "--damping", "0.1,0.1"]);
    assert!(err.contains("2 dampings given for 8 modes"), "{err}");
    let err = failure(&["modes", "--conf", "conf2", "--damping", "flutter"]);
    assert!(err.contains("only conf1"), "{err}");
    let err = failure(&["modes", "--conf", "conf2", "--damping", "lots"]);
    assert!(err.contains("\"lots\" is not a number"), "{err}");
}

#[test]
fn out_of_range_cache_settings_are_clear_errors() {
    let err = failure(&["serve", "--cached-flows", "1000"]);
    assert!(err.contains("--cached-flows 1000") && err.contains("at most 64"), "{err}");
    let err = failure(&["serve", "--cache-tolerance", "0.5"]);
    assert!(err.contains("--cache-tolerance 0.5"), "{err}");
}

#[test]
fn a_missing_data_folder_is_a_clear_error() {
    let err = failure(&["model", "--conf", "conf1", "--aircraft-dir", "/nonexistent"]);
    assert!(err.contains("/nonexistent does not exist") && err.contains("--aircraft-dir"), "{err}");
}

#[test]
fn a_corrupted_data_file_names_the_entry() {
    let dir = std::env::temp_dir().join(format!("flexsim-cli-{}", std::process::id()));
    std::fs::create_dir_all(dir.join("conf1")).unwrap();
    let text =
        std::fs::read_to_string(format!("{}/aircraft/conf1/flex-model.toml", env!("CARGO_MANIFEST_DIR"))).unwrap();
    std::fs::write(
        dir.join("conf1/flex-model.toml"),
        text.replacen("omega_rad_s = [ 10.45,", "omega_rad_s = [ -10.45,", 1),
    )
    .unwrap();
    let err = failure(&["trim", "--conf", "conf1", "--aircraft-dir", dir.to_str().unwrap()]);
    std::fs::remove_dir_all(&dir).unwrap();
    assert!(err.contains("mode 1: omega_rad_s") && err.contains("-10.45"), "{err}");
}

#[test]
fn rigid_forces_prints_eq_65_at_one_state() {
    let state = r#"{"v_m_s": 224.6, "alpha_rad": 0.0, "beta_rad": 0.0, "density_kg_m3": 0.41271, "throttle": 0.5}"#;
    let j = json(&["rigid-forces", "--conf", "conf1", "--state-json", state]);
    let qs = 0.5 * 0.41271 * 224.6 * 224.6 * 95.0;
    assert!((j["aero_wind_n"]["lift"].as_f64().unwrap() - qs * 0.382).abs() < 1e-6, "{j}");
    assert!((j["aero_body_n"]["z"].as_f64().unwrap() + qs * 0.382).abs() < 1e-6, "{j}");
    assert!((j["aero_moments_n_m"]["pitch"].as_f64().unwrap() - qs * 3.67 * 0.0622).abs() < 1e-6, "{j}");
    assert_eq!(j["thrust"]["force_n"].as_f64().unwrap(), 35_000.0);
    for k in ["v_dot_m_s2", "alpha_dot_rad_s", "beta_dot_rad_s", "p_dot_rad_s2", "q_dot_rad_s2", "r_dot_rad_s2"] {
        assert!(j["derivatives"][k].is_f64(), "{k}");
    }
    let err = failure(&[
        "rigid-forces",
        "--conf",
        "conf1",
        "--state-json",
        r#"{"v_m_s": 0, "alpha_rad": 0, "beta_rad": 0, "density_kg_m3": 0.4}"#,
    ]);
    assert!(err.contains("v_m_s and density_kg_m3 > 0"), "{err}");
    let err = failure(&["rigid-forces", "--conf", "conf1", "--state-json", r#"{"v_m_s": 200, "alpha": 0}"#]);
    assert!(err.contains("unknown field `alpha`"), "{err}");
}

#[test]
fn the_readme_results_are_what_flexsim_results_prints() {
    let out = flexsim(&["results"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let readme = std::fs::read_to_string(format!("{}/README.md", env!("CARGO_MANIFEST_DIR"))).unwrap();
    let begin = "<!-- results:begin -->\n";
    let start = readme.find(begin).expect("README has a results block") + begin.len();
    let end = readme.find("<!-- results:end -->").expect("README's results block ends");
    assert_eq!(
        &readme[start..end],
        String::from_utf8(out.stdout).unwrap(),
        "README.md's results are stale: paste the output of `flexsim results` between the markers"
    );
}

/// `flexsim bench-hosts` on loads small enough for CI: every load reported with its frames
/// counted exactly; the speeds are printed, never asserted.
#[test]
fn bench_hosts_reports_every_load_under_every_idle_strategy() {
    for idle in [&["--idle", "block"][..], &["--idle", "spin"], &["--idle", "spin-then-block", "--spin-us", "50"]] {
        let mut args = vec![
            "bench-hosts",
            "--sessions",
            "1,3",
            "--frames",
            "40",
            "--paced-sessions",
            "4",
            "--rate-hz",
            "200",
            "--paced-seconds",
            "0.1",
            "--json",
        ];
        args.extend_from_slice(idle);
        let j = json(&args);
        assert_eq!(j["idle"], if idle[1] == "spin-then-block" { "spin-then-block 50 us" } else { idle[1] });
        let loads = j["loads"].as_array().unwrap();
        let shape: Vec<(u64, Option<f64>, u64)> = loads
            .iter()
            .map(|l| (l["sessions"].as_u64().unwrap(), l["rate_hz"].as_f64(), l["frames"].as_u64().unwrap()))
            .collect();
        assert_eq!(shape, [(1, None, 40), (3, None, 120), (4, Some(200.0), 80)], "{idle:?}");
        for l in loads {
            let (p50, p99, max) =
                (l["p50_us"].as_f64().unwrap(), l["p99_us"].as_f64().unwrap(), l["max_us"].as_f64().unwrap());
            assert!(0.0 < p50 && p50 <= p99 && p99 <= max, "{l}");
            assert!(l["fps"].as_f64().unwrap() > 0.0, "{l}");
        }
    }
}

/// `--abuse`: one more lockstep load, beside a flood whose counts are reported.
#[test]
fn bench_hosts_abuse_adds_a_load_beside_a_flood() {
    let j = json(&[
        "bench-hosts",
        "--sessions",
        "1",
        "--frames",
        "40",
        "--paced-sessions",
        "0",
        "--abuse",
        "2000",
        "--json",
    ]);
    let loads = j["loads"].as_array().unwrap();
    assert_eq!(loads.len(), 2, "{j}");
    assert!(loads[0].get("flood").is_none() && loads[1]["frames"] == 40, "{j}");
    let flood = &loads[1]["flood"];
    assert!(
        flood["sent"].as_u64().unwrap() > 0
            && flood["computed"].as_u64().is_some()
            && flood["over_budget"].as_u64().is_some(),
        "{j}"
    );
}

#[test]
fn bench_bad_options_are_named() {
    assert!(failure(&["bench-hosts", "--abuse=-5"]).contains("give a rate > 0"));
    assert!(failure(&["bench-hosts", "--sessions", "0"]).contains("at least 1"));
    assert!(failure(&["bench-hosts", "--sessions", "1", "--rate-hz", "0"]).contains("must be finite and > 0"));
    assert!(failure(&["bench-hosts", "--idle", "busy"]).contains("spin-then-block"));
    assert!(failure(&["bench", "--conf", "conf9"]).contains("conf9"));
    // The listener always blocks: it has no --idle; the daemon's options are not its own.
    assert!(failure(&["serve-native", "--idle", "spin"]).contains("--idle"));
    assert!(failure(&["serve-native", "--bind", "127.0.0.1:0"]).contains("--bind"));
}

/// The spelling of earlier releases still runs the listener, with a deprecation warning.
#[test]
fn serve_jsbsim_native_is_serve_native_with_a_warning() {
    let e = failure(&["serve", "--jsbsim-native", "--conf", "conf9"]);
    assert!(e.contains("deprecated") && e.contains("flexsim serve-native") && e.contains("conf9"), "{e}");
}

/// `flexsim replay` of a recording laid out as JSBSim alone writes it (no eta columns, zero
/// loads): the documented JSON at the rigid level, and at a flexible level an error naming the
/// missing column and the fix; a malformed line names the line and the value.
#[test]
fn replay_json_has_the_documented_fields_and_its_errors_name_the_column() {
    let header = concat!(
        "time_s,V_m_s,alpha_rad,beta_rad,p_rad_s,q_rad_s,r_rad_s,phi_rad,theta_rad,psi_rad,h_m,nz_g,",
        "dei_rad,deo_rad,dasi_rad,daso_rad,daai_rad,daao_rad,drl_rad,dru_rad,throttle,",
        "dL_N,dY_N,dRoll_N_m,dM_N_m,dN_N_m"
    );
    let row = |k: usize| {
        format!(
            "{},224.6,0.01,0,0,0,0,0,{},0,10015.7,1,0,0,0,0,0,0,0,0,0.35,0,0,0,0,0",
            k as f64 / 120.0,
            0.01 + 1e-3 * k as f64
        )
    };
    let dir = std::env::temp_dir().join(format!("flexsim-cli-replay-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let csv = dir.join("alone.csv");
    std::fs::write(&csv, format!("{header}\n{}\n{}\n{}\n", row(0), row(1), row(2))).unwrap();
    let path = csv.to_str().unwrap();
    let j = json(&["replay", path, "--conf", "conf1", "--level", "rigid", "--json"]);
    assert_eq!(
        (j["conf"].as_str(), j["level"].as_str(), j["frames"].as_u64()),
        (Some("conf1"), Some("rigid"), Some(3)),
        "{j}"
    );
    let states = j["states"].as_array().unwrap();
    let names: Vec<&str> = states.iter().map(|s| s["state"].as_str().unwrap()).collect();
    assert_eq!(
        names,
        ["V", "alpha", "beta", "p", "q", "r", "phi", "theta", "psi", "h", "nz"],
        "zero loads are not compared"
    );
    for s in states {
        for k in ["unit", "rms_difference", "peak_excursion", "fraction"] {
            assert!(!s[k].is_null(), "{k} missing in {s}");
        }
    }
    assert_eq!(j["worst"]["state"], "theta", "{j}");
    assert!(j["worst"]["fraction"].as_f64().unwrap() > 0.0, "{j}");
    let err = failure(&["replay", path, "--conf", "conf1"]);
    assert!(err.contains("\"eta1\"") && err.contains("--level rigid"), "{err}");
    std::fs::write(&csv, format!("{header}\n{}\n{}x\n", row(0), row(1))).unwrap();
    let err = failure(&["replay", path, "--conf", "conf1", "--level", "rigid"]);
    assert!(err.contains("line 3") && err.contains("x\""), "{err}");
    std::fs::remove_dir_all(&dir).ok();
}
