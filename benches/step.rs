//! The daemon's per-frame cost (README, Performance): `cargo bench --bench step`.
//!
//! - `step/confN`: one `FlexStepper::step` at the dynamic level, the inputs moving as in a
//!   doublet and V and rho with them, by a few 1e-5 (as in flight: every frame's loads and
//!   static equilibrium at its own flow condition, the cached transition corrected for it).
//! - `step-fixed-flow/confN`: the same with V and rho fixed to the bit.
//! - `datagram/confN`: what the daemon does for one Step datagram: decode, step, encode the reply.
//! - `rediscretize/confN`: a step whose V moved beyond the cache tolerance, so that the
//!   state transition and its flow derivatives are computed again (five matrix exponentials
//!   of each half) before the step.
//!
//! Frames are flown in runs of 20 s from the static equilibrium (set up untimed): conf3's
//! flexible subsystem alone, with the rigid body frozen, has a mode growing at 0.03 1/s that
//! the rigid-body coupling stabilizes in flight; over the hours of frames a benchmark flies in
//! one go it would overflow.

use std::hint::black_box;
use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::{Duration, Instant};

use criterion::{Criterion, criterion_group, criterion_main};

use flexsim::flex::{FlexStepper, FlowCondition, Level, RigidInputs, Surfaces};
use flexsim::model::AircraftModel;
use flexsim::serve::daemon::{DaemonConfig, Sessions};
use flexsim::serve::wire::{self, Body, Datagram, FlightState, Frame, Hello};

const DT_S: f64 = 1.0 / 120.0;
const CONFS: [&str; 2] = ["conf1", "conf3"];
/// 20 s of frames: the length of the doublet scripts.
const RUN_FRAMES: u64 = 2400;

fn aircraft_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("aircraft")
}

fn model(conf: &str) -> Arc<AircraftModel> {
    Arc::new(AircraftModel::load_named(&aircraft_dir(), conf).expect("the committed data files load"))
}

/// Cruise: V (m/s) and rho (kg/m^3).
const CRUISE: (f64, f64) = (224.6, 0.41271);

fn cruise() -> FlowCondition {
    FlowCondition::new(CRUISE.0, CRUISE.1).unwrap()
}

/// The flow condition of frame k of the doublet-like input: V by +-0.02 m/s, rho by +-1e-5.
fn flow(k: u64) -> FlowCondition {
    let s = (k as f64 * DT_S * 3.0).sin();
    FlowCondition::new(CRUISE.0 + 0.02 * s, CRUISE.1 * (1.0 + 1e-5 * s)).unwrap()
}

/// Frame k of an elevator doublet-like input, small enough to stay in the linear range.
fn inputs(k: u64) -> RigidInputs {
    let s = (k as f64 * DT_S * 3.0).sin();
    RigidInputs::new(0.02 + 0.002 * s, 0.0, [0.0, 0.01 * s, 0.0], Surfaces::elevators(0.01 + 0.01 * s)).unwrap()
}

/// `iters` calls of `frame(run, k)` timed, in runs of [`RUN_FRAMES`] each set up by `start` untimed.
fn in_runs<R>(iters: u64, mut start: impl FnMut() -> R, mut frame: impl FnMut(&mut R, u64)) -> Duration {
    let mut total = Duration::ZERO;
    let mut done = 0;
    while done < iters {
        let mut run = start();
        let n = RUN_FRAMES.min(iters - done);
        let t = Instant::now();
        for k in 1..=n {
            frame(&mut run, k);
        }
        total += t.elapsed();
        done += n;
    }
    total
}

fn stepper(conf: &str) -> FlexStepper {
    let m = model(conf);
    let mut stepper = FlexStepper::new(m.clone(), m.damping_stable.clone(), Level::Dynamic).unwrap();
    stepper.set_equilibrium(cruise(), &inputs(0)).unwrap();
    // The first step starts from the equilibrium, the second discretizes: done here, untimed.
    stepper.step(cruise(), &inputs(0), DT_S).unwrap();
    stepper.step(cruise(), &inputs(0), DT_S).unwrap();
    stepper
}

fn step(c: &mut Criterion) {
    for conf in CONFS {
        let fresh = stepper(conf);
        c.bench_function(&format!("step/{conf}"), |b| {
            b.iter_custom(|iters| {
                in_runs(
                    iters,
                    || fresh.clone(),
                    |s, k| {
                        black_box(s.step(flow(k), &inputs(k), DT_S).unwrap());
                    },
                )
            })
        });
        c.bench_function(&format!("step-fixed-flow/{conf}"), |b| {
            b.iter_custom(|iters| {
                in_runs(
                    iters,
                    || fresh.clone(),
                    |s, k| {
                        black_box(s.step(cruise(), &inputs(k), DT_S).unwrap());
                    },
                )
            })
        });
    }
}

fn state(k: u64) -> FlightState {
    let u = inputs(k);
    let f = flow(k);
    FlightState {
        v_m_s: f.speed_m_s(),
        rho_kg_m3: f.density_kg_m3(),
        alpha_rad: u.alpha_rad(),
        q_rad_s: u.rates_rad_s()[1],
        surfaces_rad: u.surfaces().to_array(),
        dt_s: DT_S,
        ..Default::default()
    }
}

/// A new session, its frames encoded beforehand (only the daemon's work is timed); its first two
/// frames (the second discretizes) already handled.
fn open(sessions: &mut Sessions, peer: SocketAddr, conf: &str, nonce: u64) -> (u64, Vec<Vec<u8>>) {
    let hello = Hello { nonce, conf: conf.into(), level: 2, damping: vec![], initial: 1, state: state(0), control: 0 };
    let welcome = sessions.handle(Instant::now(), peer, &wire::encode(&Datagram::new(Body::Hello(hello)))).unwrap();
    let Body::Welcome(w) = wire::decode(&welcome).unwrap().body else { panic!("no Welcome") };
    let frames: Vec<Vec<u8>> = (0..=RUN_FRAMES + 1)
        .map(|seq| wire::encode(&Datagram::new(Body::Step(Frame { token: w.token, seq, state: state(seq) }))))
        .collect();
    sessions.handle(Instant::now(), peer, &frames[0]).unwrap();
    sessions.handle(Instant::now(), peer, &frames[1]).unwrap();
    (w.token, frames)
}

fn datagram(c: &mut Criterion) {
    let peer = SocketAddr::from(([127, 0, 0, 1], 9));
    for conf in CONFS {
        let mut sessions = Sessions::new(DaemonConfig::new(aircraft_dir()));
        let mut nonce = 0;
        c.bench_function(&format!("datagram/{conf}"), |b| {
            b.iter_custom(|iters| {
                let mut total = Duration::ZERO;
                let mut done = 0;
                while done < iters {
                    nonce += 1;
                    let (token, frames) = open(&mut sessions, peer, conf, nonce);
                    let n = RUN_FRAMES.min(iters - done) as usize;
                    let now = Instant::now();
                    let t = Instant::now();
                    for d in &frames[2..=n + 1] {
                        black_box(sessions.handle(now, peer, d).unwrap());
                    }
                    total += t.elapsed();
                    done += n as u64;
                    sessions.handle(now, peer, &wire::encode(&Datagram::new(Body::Close { token })));
                }
                total
            })
        });
    }
}

fn rediscretize(c: &mut Criterion) {
    for conf in CONFS {
        let fresh = stepper(conf);
        c.bench_function(&format!("rediscretize/{conf}"), |b| {
            b.iter_custom(|iters| {
                in_runs(
                    iters,
                    || fresh.clone(),
                    |s, k| {
                        // 20 airspeeds 0.7 % apart in turn, within 10 % of cruise: each mid-frame flow
                        // beyond the 0.3 % tolerance of every other, and more than the stepper keeps.
                        let flow = FlowCondition::new(CRUISE.0 * (0.93 + 0.007 * (k % 20) as f64), CRUISE.1).unwrap();
                        black_box(s.step(flow, &inputs(k), DT_S).unwrap());
                    },
                )
            })
        });
    }
}

criterion_group!(benches, step, datagram, rediscretize);
criterion_main!(benches);
