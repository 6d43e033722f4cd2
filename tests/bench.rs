//! `flexsim bench` and `flexsim bench-hosts` end to end, on loads small enough for CI: every load
//! is reported with its frames counted exactly; the speeds are printed, never asserted.

use std::process::Command;

use serde_json::Value;

fn flexsim(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_flexsim")).args(args).current_dir(env!("CARGO_MANIFEST_DIR")).output().unwrap()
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

#[test]
fn bench_hosts_reports_every_load_under_every_idle_strategy() {
    for idle in [&["--idle", "block"][..], &["--idle", "spin"], &["--idle", "spin-then-block", "--spin-us", "50"]] {
        let mut args = vec!["bench-hosts", "--sessions", "1,3", "--frames", "40", "--paced-sessions", "4", "--rate-hz", "200", "--paced-seconds", "0.1", "--json"];
        args.extend_from_slice(idle);
        let j = json(&args);
        assert_eq!(j["idle"], if idle[1] == "spin-then-block" { "spin-then-block 50 us" } else { idle[1] });
        let loads = j["loads"].as_array().unwrap();
        let shape: Vec<(u64, Option<f64>, u64)> = loads.iter().map(|l| (l["sessions"].as_u64().unwrap(), l["rate_hz"].as_f64(), l["frames"].as_u64().unwrap())).collect();
        assert_eq!(shape, [(1, None, 40), (3, None, 120), (4, Some(200.0), 80)], "{idle:?}");
        for l in loads {
            let (p50, p99, max) = (l["p50_us"].as_f64().unwrap(), l["p99_us"].as_f64().unwrap(), l["max_us"].as_f64().unwrap());
            assert!(0.0 < p50 && p50 <= p99 && p99 <= max, "{l}");
            assert!(l["fps"].as_f64().unwrap() > 0.0, "{l}");
        }
    }
}

#[test]
fn bench_bad_options_are_named() {
    assert!(failure(&["bench-hosts", "--sessions", "0"]).contains("at least 1"));
    assert!(failure(&["bench-hosts", "--sessions", "1", "--rate-hz", "0"]).contains("must be finite and > 0"));
    assert!(failure(&["bench-hosts", "--idle", "busy"]).contains("spin-then-block"));
    assert!(failure(&["bench", "--conf", "conf9"]).contains("conf9"));
    assert!(failure(&["serve", "--jsbsim-native", "--idle", "spin"]).contains("always blocks"));
}
