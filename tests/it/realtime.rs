//! The native JSBSim exchange end to end: the PyPI `jsbsim` program in real time (`--realtime`)
//! flies the generated real-time aircraft (`aircraft/conf1-rt`, regenerated into a scratch root
//! on free ports) against the `flexsim serve-native` binary. The run must hold real time,
//! match the lockstep run of the same doublet, and survive a restart of either side.
//!
//! JSBSim 1.3.3 reports no overruns: its real-time loop (`jsbsim/script.py`, as `JSBSim.cpp`)
//! silently runs the frames it is behind in a burst. So the listener's record is the measure:
//! each frame's arrival (wall clock) against its host time.

use std::collections::HashMap;
use std::io::{BufRead, BufReader};
use std::net::{SocketAddr, UdpSocket};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::Mutex;
use std::time::{Duration, Instant};

use crate::support::{flexsim_cmd, python, sigint, wait_until};

/// JSBSim's real-time loop busy-waits on a whole core: one run at a time on a 2-core machine.
static ONE_HOST_AT_A_TIME: Mutex<()> = Mutex::new(());

const FRAME_S: f64 = 1.0 / 120.0;
const DOUBLET_S: f64 = 10.0;
/// Generous against a loaded machine, tight against a hung process.
const HOST_DEADLINE: Duration = Duration::from_secs(90);

/// The PyPI package's command-line program, beside its Python.
fn jsbsim_program() -> PathBuf {
    let p = python().parent().unwrap().join("jsbsim");
    assert!(p.exists(), "{} is missing: the jsbsim package installs it (make venv)", p.display());
    p
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("flexsim-realtime-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// A port nobody holds now (JSBSim binds its input on every interface).
fn free_port() -> u16 {
    UdpSocket::bind("0.0.0.0:0").unwrap().local_addr().unwrap().port()
}

/// `flexsim serve-native` as a child process, its log in a file, its frames recorded.
struct Listener {
    child: Child,
    addr: SocketAddr,
    log: PathBuf,
    record: PathBuf,
}

impl Listener {
    fn start(dir: &Path, name: &str, listen_port: u16, reply_port: u16) -> Listener {
        Listener::start_with(dir, name, listen_port, reply_port, &[])
    }

    /// [`Listener::start`] with more arguments for `serve-native`.
    fn start_with(dir: &Path, name: &str, listen_port: u16, reply_port: u16, extra: &[&str]) -> Listener {
        let (log, record) = (dir.join(format!("{name}.log")), dir.join(format!("{name}.csv")));
        let mut child = flexsim_cmd()
            .args([
                "serve-native",
                "--conf",
                "conf1",
                "--listen",
                &format!("127.0.0.1:{listen_port}"),
                "--reply",
                &format!("127.0.0.1:{reply_port}"),
                "--record",
            ])
            .arg(&record)
            .args(extra)
            .stdout(Stdio::piped())
            .stderr(std::fs::File::create(&log).unwrap())
            .spawn()
            .unwrap();
        let mut line = String::new();
        BufReader::new(child.stdout.take().unwrap()).read_line(&mut line).unwrap();
        let rest = line
            .trim()
            .strip_prefix("flexsim serve-native: listening on ")
            .unwrap_or_else(|| panic!("unexpected first line {line:?}"));
        let addr = rest.split(',').next().unwrap().parse().unwrap();
        Listener { child, addr, log, record }
    }

    /// Ctrl-C, as a user would stop it; its log.
    fn stop(mut self) -> String {
        let interrupted = sigint(&self.child);
        let status = wait_until(&mut self.child, Duration::from_secs(10));
        let log = std::fs::read_to_string(&self.log).unwrap_or_default();
        assert!(
            interrupted && status.is_some_and(|s| s.success()),
            "the listener did not stop cleanly on SIGINT ({status:?}):\n{log}"
        );
        log
    }
}

impl Drop for Listener {
    fn drop(&mut self) {
        if self.child.try_wait().ok().flatten().is_none() {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

/// A JSBSim root holding the real-time aircraft and scripts generated for these ports.
fn real_time_root(dir: &Path, state_port: u16, loads_port: u16) -> PathBuf {
    let out = dir.join("root");
    let status = flexsim_cmd()
        .args([
            "gen-aircraft",
            "--native-state-port",
            &state_port.to_string(),
            "--native-loads-port",
            &loads_port.to_string(),
            "--out",
        ])
        .arg(&out)
        .output()
        .unwrap();
    assert!(status.status.success(), "{}", String::from_utf8_lossy(&status.stderr));
    out
}

/// `jsbsim --realtime` on a script of that root, until `--end`; its console in a file.
struct Host {
    child: Child,
    console: PathBuf,
}

impl Host {
    fn start(root: &Path, script: &str, end_s: f64, console: PathBuf) -> Host {
        let child = Command::new(jsbsim_program())
            .arg(format!("--root={}", root.display()))
            .arg(format!("--script={}", root.join("scripts").join(script).display()))
            .args(["--realtime", "--nohighlight", &format!("--end={end_s}")])
            // Its socket errors are what the tests read: at debug level 0 it would say less.
            .env_remove("JSBSIM_DEBUG")
            .current_dir(root)
            .stdin(Stdio::null())
            .stdout(std::fs::File::create(&console).unwrap())
            .stderr(Stdio::from(std::fs::File::options().append(true).open(&console).unwrap()))
            .spawn()
            .unwrap();
        Host { child, console }
    }

    /// Waits for the end of the flight; the console text.
    fn finish(mut self) -> String {
        let status = wait_until(&mut self.child, HOST_DEADLINE);
        let console = String::from_utf8_lossy(&std::fs::read(&self.console).unwrap_or_default()).replace('\0', "");
        assert!(status.is_some_and(|s| s.success()), "jsbsim did not finish its flight ({status:?}):\n{console}");
        console
    }
}

impl Drop for Host {
    fn drop(&mut self) {
        if self.child.try_wait().ok().flatten().is_none() {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

/// JSBSim's complaints that would mean the exchange is broken.
fn assert_no_socket_trouble(console: &str, allow_refused: bool) {
    for bad in [
        "Could not bind",
        "Mismatch between UDP input",
        "No property by the name",
        "Could not connect",
        "Expecting a numeric",
    ] {
        assert!(!console.contains(bad), "jsbsim said {bad:?}:\n{console}");
    }
    if !allow_refused {
        assert!(!console.contains("Connection refused"), "jsbsim found no listener:\n{console}");
    }
}

/// A CSV's rows as name -> text.
fn rows(path: &Path) -> Vec<HashMap<String, String>> {
    let text = std::fs::read_to_string(path).unwrap_or_default();
    let mut lines = text.lines();
    let names: Vec<String> = lines.next().unwrap_or_default().split(',').map(String::from).collect();
    // A record still being written may end in part of a line.
    lines
        .filter(|l| l.split(',').count() == names.len())
        .map(|l| names.iter().cloned().zip(l.split(',').map(String::from)).collect())
        .collect()
}

fn num(row: &HashMap<String, String>, name: &str) -> f64 {
    row.get(name)
        .unwrap_or_else(|| panic!("no column {name}"))
        .parse()
        .unwrap_or_else(|_| panic!("{name} = {:?}", row[name]))
}

fn frame(row: &HashMap<String, String>) -> i64 {
    (num(row, "time_s") / FRAME_S).round() as i64
}

/// RMS of the difference as a fraction of the reference's peak excursion from its first value.
fn rms_of_peak(
    lockstep: &HashMap<i64, HashMap<String, String>>,
    rt: &[&HashMap<String, String>],
    lock_col: &str,
    rt_col: &str,
) -> f64 {
    let pairs: Vec<(f64, f64)> =
        rt.iter().filter_map(|r| lockstep.get(&frame(r)).map(|l| (num(l, lock_col), num(r, rt_col)))).collect();
    assert!(pairs.len() as f64 > 0.99 * DOUBLET_S / FRAME_S, "only {} frames in common", pairs.len());
    let start = num(&lockstep[&0], lock_col);
    let peak = pairs.iter().map(|(l, _)| (l - start).abs()).fold(0.0, f64::max);
    assert!(peak > 0.0, "{lock_col} never moved");
    let rms = (pairs.iter().map(|(l, r)| (l - r).powi(2)).sum::<f64>() / pairs.len() as f64).sqrt();
    rms / peak
}

/// How late each frame reached the listener against the host's clock, relative to the usual:
/// the median of (arrival - host time) is the fixed offset of the two clocks.
fn lateness_s(rt: &[&HashMap<String, String>]) -> Vec<f64> {
    let mut offsets: Vec<f64> = rt.iter().map(|r| num(r, "wall_s") - num(r, "time_s")).collect();
    let mut sorted = offsets.clone();
    sorted.sort_by(f64::total_cmp);
    let median = sorted[sorted.len() / 2];
    offsets.iter_mut().for_each(|o| *o -= median);
    offsets
}

/// What one real-time doublet showed.
struct Doublet {
    /// RMS of the difference to the lockstep run over its peak excursion, per state.
    figures: Vec<(&'static str, f64)>,
    frames: usize,
    replied: usize,
    worst_lateness_s: f64,
    late_frames: usize,
    drift_s: f64,
}

impl Doublet {
    /// Real time held: the host's clock kept pace with the wall (it catches up after a stall,
    /// so a drift means it could not), no frame far behind, few even two frames behind.
    fn real_time_problem(&self) -> Option<String> {
        if self.drift_s.abs() >= 0.1 {
            Some(format!("the host fell {:.3} s behind real time over the flight", self.drift_s))
        } else if self.worst_lateness_s >= 0.25 {
            Some(format!("a frame came {:.0} ms late", 1e3 * self.worst_lateness_s))
        } else if self.late_frames as f64 >= 0.05 * self.frames as f64 {
            Some(format!("{} of {} frames more than two frames late", self.late_frames, self.frames))
        } else {
            None
        }
    }

    fn summary(&self) -> String {
        format!(
            "real time vs lockstep, RMS of difference / peak excursion: {}; {} frames, {} replied, worst lateness \
                {:.1} ms, {} frames more than 2 frames late, wall - host drift {:.1} ms",
            self.figures.iter().map(|(n, f)| format!("{n} {:.4} %", 100.0 * f)).collect::<Vec<_>>().join(", "),
            self.frames,
            self.replied,
            1e3 * self.worst_lateness_s,
            self.late_frames,
            1e3 * self.drift_s
        )
    }
}

/// How many of the listener's replies the host applied (the echoes that are times it answered),
/// of how many it sent. Whether the host keeps real time or catches up in bursts, it reads them all.
fn applied_replies(rows: &[&HashMap<String, String>]) -> (usize, usize) {
    let sent: std::collections::HashSet<u64> =
        rows.iter().filter(|r| num(r, "replied") == 1.0).map(|r| num(r, "time_s").to_bits()).collect();
    let applied: std::collections::HashSet<u64> =
        rows.iter().map(|r| num(r, "loads_time_s").to_bits()).filter(|e| sent.contains(e)).collect();
    (applied.len(), sent.len())
}

fn assert_applied(rows: &[&HashMap<String, String>], what: &str) {
    let (applied, sent) = applied_replies(rows);
    // The last replies may still be on their way when the host stops.
    assert!(applied as f64 >= 0.95 * sent as f64 - 5.0, "{what}: the host applied {applied} of the {sent} replies");
}

/// One doublet in real time and a host restart against the same listener.
fn real_time_doublet(dir: &Path, lock_csv: &Path) -> Doublet {
    std::fs::create_dir_all(dir).unwrap();
    let (listener, consoles) = fly_with_free_ports(dir, |root, listener_dir| {
        let first =
            Host::start(root, "conf1-rt_elevator_doublet.xml", DOUBLET_S, listener_dir.join("host1.txt")).finish();
        // The host restarts: a new process, its clock back at 0, against the same listener, which
        // serves a new source address only once the old host has been silent this long.
        std::thread::sleep(flexsim::serve::native::HOST_SWITCH_SILENCE + Duration::from_millis(200));
        let second = Host::start(root, "conf1-rt_elevator_doublet.xml", 2.0, listener_dir.join("host2.txt")).finish();
        vec![first, second]
    });
    for c in &consoles {
        assert_no_socket_trouble(c, false);
    }
    let record = listener.record.clone();
    let log = listener.stop();
    let all = rows(&record);

    // The host restart is a new flight, started afresh at the equilibrium, answered from its first frame.
    assert_eq!(all.iter().map(|r| num(r, "flight")).fold(0.0, f64::max), 2.0, "two flights expected:\n{log}");
    let second: Vec<&HashMap<String, String>> = all.iter().filter(|r| num(r, "flight") == 2.0).collect();
    assert!(second[0]["event"] == "start" || second[0]["event"] == "new-host", "{:?}", second[0]);
    assert!(num(second[0], "time_s") < 0.1, "the second flight starts at its host's first frame");
    assert!(
        log.contains("flight=2") && log.contains("initial condition"),
        "the listener did not say a new flight began:\n{log}"
    );
    assert_applied(&second, "the restarted host");

    let rt: Vec<&HashMap<String, String>> =
        all.iter().filter(|r| num(r, "flight") == 1.0 && num(r, "time_s") <= DOUBLET_S + 1e-9).collect();
    assert!(rt.len() as f64 >= 0.99 * DOUBLET_S / FRAME_S, "the listener saw only {} frames", rt.len());
    assert_applied(&rt, "the host");
    let lockstep: HashMap<i64, HashMap<String, String>> = rows(lock_csv).into_iter().map(|r| (frame(&r), r)).collect();
    let figures = [("alpha", "alpha_rad", "alpha_rad"), ("q", "q_rad_s", "q_aero_rad_s"), ("eta1", "eta1", "eta1")]
        .iter()
        .map(|(name, l, r)| (*name, rms_of_peak(&lockstep, &rt, l, r)))
        .collect();
    let late = lateness_s(&rt);
    let (first, last) = (rt[0], rt[rt.len() - 1]);
    Doublet {
        figures,
        frames: rt.len(),
        replied: rt.iter().filter(|r| num(r, "replied") == 1.0).count(),
        worst_lateness_s: late.iter().copied().fold(0.0, f64::max),
        late_frames: late.iter().filter(|l| **l > 2.0 * FRAME_S).count(),
        drift_s: (num(last, "wall_s") - num(first, "wall_s")) - (num(last, "time_s") - num(first, "time_s")),
    }
}

#[test]
fn a_real_time_doublet_holds_real_time_matches_lockstep_and_survives_a_host_restart() {
    let _one = ONE_HOST_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let dir = scratch("doublet");
    let lock_csv = dir.join("lockstep.csv");
    let fly = flexsim_cmd()
        .args(["fly", "scripts/conf1_elevator_doublet.xml", "--out"])
        .arg(&lock_csv)
        .env("FLEXSIM_PYTHON", python())
        .output()
        .unwrap();
    assert!(fly.status.success(), "{}", String::from_utf8_lossy(&fly.stderr));

    // A shared machine can stall any process for a while: a flight that did not hold real time
    // is flown once more before the test says the machine cannot.
    let mut doublet = real_time_doublet(&dir.join("try1"), &lock_csv);
    eprintln!("{}", doublet.summary());
    if let Some(problem) = doublet.real_time_problem() {
        eprintln!("the first flight did not hold real time ({problem}): the machine was busy; flying again");
        doublet = real_time_doublet(&dir.join("try2"), &lock_csv);
        eprintln!("{}", doublet.summary());
    }
    for (name, f) in &doublet.figures {
        assert!(
            *f < 0.05,
            "{name} differs from the lockstep run by {:.2} % of its peak\n{}",
            100.0 * f,
            doublet.summary()
        );
    }
    if let Some(problem) = doublet.real_time_problem() {
        panic!("twice the host did not hold real time ({problem}): the machine is too busy\n{}", doublet.summary());
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_host_flies_on_through_a_listener_restart_and_takes_the_new_replies() {
    let _one = ONE_HOST_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let dir = scratch("restart");
    let end_s = 7.0;
    let (first, host) = fly_with_free_ports(&dir, |root, d| {
        Host::start(root, "conf1-rt_elevator_doublet.xml", end_s, d.join("host.txt"))
    });
    // Stop the listener mid-doublet, while the loads change, as a user would (Ctrl-C).
    let first_record = first.record.clone();
    let reached =
        poll(Duration::from_secs(30), || rows(&first_record).iter().rev().skip(1).any(|r| num(r, "time_s") >= 1.6));
    assert!(reached, "the host never flew 1.6 s with the first listener");
    let (listen_port, reply_port) = (first.addr.port(), reply_port_of(&first.log));
    first.stop();
    let stop_s = rows(&first_record).last().map(|r| num(r, "time_s")).unwrap();
    std::thread::sleep(Duration::from_millis(1000));
    let second = Listener::start(&dir, "second", listen_port, reply_port);
    let console = host.finish();
    // With no listener, each send of JSBSim's connected UDP socket after the first fails with
    // ICMP's refusal: that is how JSBSim says so, and it flies on.
    assert_no_socket_trouble(&console, true);
    assert!(console.contains("Connection refused"), "jsbsim did not notice the listener was gone:\n{console}");
    let record = second.record.clone();
    let log = second.stop();
    assert!(log.contains("no <LABELS> line seen"), "the second listener did not say it assumed the layout:\n{log}");

    let before = rows(&first_record);
    let last_reply = before.iter().rev().find(|r| num(r, "replied") == 1.0).unwrap();
    let after = rows(&record);
    assert!(!after.is_empty(), "the second listener saw nothing:\n{log}");
    let first = &after[0];
    assert!(num(first, "time_s") > stop_s + 0.5, "the host's clock went on: {} after {stop_s}", num(first, "time_s"));
    assert!(num(after.last().unwrap(), "time_s") >= end_s - 0.05, "the host flew to the end");
    // Meanwhile the host kept the last loads it had: the echo and the applied loads are those
    // of the first listener's last reply.
    assert_eq!(num(first, "loads_time_s"), num(last_reply, "time_s"), "the host's last applied reply");
    for (host_col, sent_col) in [("host_dL_N", "next_dL_N"), ("host_dM_N_m", "next_dM_N_m")] {
        let (held, sent) = (num(first, host_col), num(last_reply, sent_col));
        assert!(
            (held - sent).abs() <= 1e-9 * sent.abs().max(1.0),
            "{host_col}: the host applies {held}, the last reply was {sent}"
        );
    }
    // Then it takes the new listener's replies.
    let after_refs: Vec<&HashMap<String, String>> = after.iter().collect();
    let (applied, sent) = applied_replies(&after_refs);
    eprintln!(
        "listener stopped at host time {stop_s:.3} s; the next listener's first frame {:.3} s, the host still applying \
            the reply to {:.3} s; then it applied {applied} of the {sent} new replies",
        num(first, "time_s"),
        num(first, "loads_time_s")
    );
    assert_applied(&after_refs, "after the listener restart");
    let _ = std::fs::remove_dir_all(&dir);
}

/// conf1 with Table 12's dampings in real time, the listener running a flutter-suppression law:
/// JSBSim takes its commands through the real-time aircraft's `<input>`, and the modes stay put
/// (open loop, the doublet's wing bending grows to 3.0 by t = 10 s, 27 times its peak during the
/// doublet).
#[test]
fn a_real_time_host_flies_table_12_held_by_the_listener_s_law() {
    let _one = ONE_HOST_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let dir = scratch("control");
    let law = dir.join("conf1-flutter.json");
    let design = flexsim_cmd()
        .args(["control", "design", "--conf", "conf1", "--damping", "flutter", "--objective", "flutter-suppression"])
        .arg("--out")
        .arg(&law)
        .env("FLEXSIM_PYTHON", python())
        .output()
        .unwrap();
    assert!(design.status.success(), "{}", String::from_utf8_lossy(&design.stderr));
    let extra = ["--damping", "flutter", "--control", law.to_str().unwrap()];
    let (listener, consoles) = fly_with_free_ports_and(&dir, &extra, |root, d| {
        vec![Host::start(root, "conf1-rt_elevator_doublet.xml", DOUBLET_S, d.join("host.txt")).finish()]
    });
    assert_no_socket_trouble(&consoles[0], false);
    let record = listener.record.clone();
    let log = listener.stop();
    let all = rows(&record);
    let flight: Vec<&HashMap<String, String>> = all.iter().filter(|r| num(r, "flight") == 1.0).collect();
    assert!(flight.len() as f64 >= 0.99 * DOUBLET_S / FRAME_S, "the listener saw only {} frames:\n{log}", flight.len());
    assert_applied(&flight, "the host");
    for i in 1..=8 {
        let trim = num(flight[0], &format!("eta{i}"));
        let moved = flight.iter().map(|r| (num(r, &format!("eta{i}")) - trim).abs()).fold(0.0, f64::max);
        assert!(moved < 0.5, "eta{i} moved {moved} from trim");
    }
    let commanded = flight.iter().map(|r| num(r, "dei_cmd_rad").abs()).fold(0.0, f64::max);
    assert!(commanded > 1e-4, "the law commanded nothing (largest dei command {commanded} rad)");
    let _ = std::fs::remove_dir_all(&dir);
}

/// The port the listener replies to, from its log line.
fn reply_port_of(log: &Path) -> u16 {
    let text = std::fs::read_to_string(log).unwrap();
    let at = text
        .find("reply_to=127.0.0.1:")
        .map(|i| i + "reply_to=127.0.0.1:".len())
        .unwrap_or_else(|| panic!("no reply_to in\n{text}"));
    text[at..].chars().take_while(char::is_ascii_digit).collect::<String>().parse().unwrap()
}

fn poll(deadline: Duration, mut done: impl FnMut() -> bool) -> bool {
    let end = Instant::now() + deadline;
    while Instant::now() < end {
        if done() {
            return true;
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    false
}

/// Starts a listener on a free port, generates the real-time root for it and a free input
/// port, and runs `fly`; when JSBSim could not bind the input port (taken in between), again.
fn fly_with_free_ports<T>(dir: &Path, fly: impl Fn(&Path, &Path) -> T) -> (Listener, T)
where
    T: Consoles,
{
    fly_with_free_ports_and(dir, &[], fly)
}

/// [`fly_with_free_ports`] with more arguments for the listener.
fn fly_with_free_ports_and<T>(dir: &Path, extra: &[&str], fly: impl Fn(&Path, &Path) -> T) -> (Listener, T)
where
    T: Consoles,
{
    for attempt in 1..=3 {
        let loads_port = free_port();
        let listener = Listener::start_with(dir, &format!("listener{attempt}"), 0, loads_port, extra);
        let root = real_time_root(&dir.join(format!("attempt{attempt}")), listener.addr.port(), loads_port);
        let result = fly(&root, dir);
        if !result.could_not_bind() || attempt == 3 {
            return (listener, result);
        }
        drop(listener);
    }
    unreachable!("the last attempt returns")
}

/// What a flight left to look at for a port taken under JSBSim.
trait Consoles {
    fn could_not_bind(&self) -> bool;
}

impl Consoles for Vec<String> {
    fn could_not_bind(&self) -> bool {
        self.iter().any(|c| c.contains("Could not bind"))
    }
}

impl Consoles for Host {
    fn could_not_bind(&self) -> bool {
        // JSBSim binds its input while loading: give it a moment, then look at what it said.
        std::thread::sleep(Duration::from_millis(1500));
        String::from_utf8_lossy(&std::fs::read(&self.console).unwrap_or_default()).contains("Could not bind")
    }
}
