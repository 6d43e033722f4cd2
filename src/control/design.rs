//! The law's design on the [`DesignPlant`]: a linear-quadratic regulator on the whole state and a
//! Kalman filter for what is not measured (the lag states, the attitude, the actuators' inner
//! state), tuned for loop-transfer recovery at the surface commands (docs/control.md, Design).
//! The two Riccati equations are solved by a [`Riccati`] the caller gives: the core does no I/O,
//! and the command line hands them to SciPy's `solve_discrete_are`.

use nalgebra::DMatrix;

use crate::control::plant::DesignPlant;

/// A solver of the discrete algebraic Riccati equation
/// `X = A' X A - A' X B (R + B' X B)^-1 B' X A + Q`, returning its stabilizing solution X.
pub trait Riccati {
    fn dare(
        &self,
        a: &DMatrix<f64>,
        b: &DMatrix<f64>,
        q: &DMatrix<f64>,
        r: &DMatrix<f64>,
    ) -> Result<DMatrix<f64>, String>;
}

/// What the law is for; each sets the regulator's weights.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Objective {
    /// Damp every flexible mode (conf1 with the flutter dampings of Table 12).
    FlutterSuppression,
    /// Hold the first wing bending mode against turbulence.
    GustAlleviation,
}

impl Objective {
    pub fn name(self) -> &'static str {
        match self {
            Objective::FlutterSuppression => "flutter-suppression",
            Objective::GustAlleviation => "gust-alleviation",
        }
    }
}

impl std::str::FromStr for Objective {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "flutter-suppression" => Ok(Objective::FlutterSuppression),
            "gust-alleviation" => Ok(Objective::GustAlleviation),
            other => Err(format!("{other:?} is not an objective: give flutter-suppression or gust-alleviation")),
        }
    }
}

/// The weights of the regulator and the filter, recorded in the law.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Weights {
    /// On each eta_dot_i (1/s)^-2, and on each eta_i, per mode.
    pub eta_dot: Vec<f64>,
    pub eta: Vec<f64>,
    /// On alpha, beta, p, q, r, phi (rad, rad/s): it holds the rigid body (the spiral is unstable
    /// open loop) and sets how much the law changes the pilot's response: the flexible modes'
    /// damping alone raises a doublet's peak q, the rigid weight lowers it (docs/control.md).
    pub rigid: f64,
    /// A command of this size (rad) costs as much as the unit of the state weights (Bryson).
    pub command_rad: f64,
    /// Process noise at the commands (loop-transfer recovery) against the measurement noise.
    pub recovery: f64,
}

impl Weights {
    /// The defaults of an objective, for modes of in-vacuo frequencies `omega_rad_s`.
    ///
    /// Flutter suppression weighs each modal rate by (omega_i / omega_1)^2 times 0.005: the same
    /// weight per unit of modal kinetic energy at each mode's frequency, scaled so that the first
    /// mode stays oscillatory (conf1 flutter set: zeta about 0.24, where a run identifies it) and
    /// the least-damped mode is twice the 0.02 asked for. Larger weights overdamp modes 1-4 into
    /// real poles and drive the surfaces harder, for no gain in the least-damped mode's ratio
    /// (docs/control.md, Design, has the sweep). The rigid weight 4 leaves conf1's elevator
    /// doublet with the peak q it has open loop (0.98 of it on the design model; 1.14 with
    /// weight 1, 0.80 with 10).
    pub fn of(objective: Objective, omega_rad_s: &[f64]) -> Weights {
        let n_modes = omega_rad_s.len();
        let command_rad = 20f64.to_radians();
        match objective {
            Objective::FlutterSuppression => Weights {
                eta_dot: omega_rad_s.iter().map(|w| 0.005 * (w / omega_rad_s[0]).powi(2)).collect(),
                eta: vec![0.0; n_modes],
                rigid: 4.0,
                command_rad,
                recovery: 1e8,
            },
            Objective::GustAlleviation => {
                // The first mode's rate alone: conf3's turbulence script loses 75 % of its eta1
                // RMS, 29 % of its nz RMS and 14 % of eta4's, with 0.7 deg of surface RMS. Ten
                // times the weight takes eta1 to 10 % but raises eta4's RMS by 15 % and needs
                // 3.3 deg peaks (docs/control.md, Gust-load alleviation, has the sweep).
                let mut eta_dot = vec![0.0; n_modes];
                eta_dot[0] = 0.001;
                Weights { eta_dot, eta: vec![0.0; n_modes], rigid: 1.0, command_rad, recovery: 1e8 }
            }
        }
    }
}

/// The rigid measurements a law may read (what a frame carries; with the daemon's eta_i and
/// eta_dot_i, the modal sensors).
pub const RIGID_MEASUREMENTS: [&str; 6] = ["V", "alpha", "beta", "p", "q", "r"];

/// The rigid measurements the design uses. Not V: fed back, the airspeed closes a speed loop
/// through the elevators that diverges at twice its gain (conf1, flutter dampings: a real pole
/// at +0.34 1/s with every loop doubled, against -0.014 1/s without V; docs/control.md).
pub const DESIGN_RIGID_MEASUREMENTS: [&str; 5] = ["alpha", "beta", "p", "q", "r"];

/// A controller `xi_(k+1) = a xi_k + b y_k`, `u_k = c xi_k + d y_k` (y: deviations of the
/// measurements from the trim, u: the surface commands, rad).
#[derive(Debug, Clone, PartialEq)]
pub struct Controller {
    pub a: DMatrix<f64>,
    pub b: DMatrix<f64>,
    pub c: DMatrix<f64>,
    pub d: DMatrix<f64>,
    /// The name of each controller state: `est_<plant state>` and `cmd_prev_<surface>`.
    pub states: Vec<String>,
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DesignError {
    #[error("the plant has no state {0:?} to measure")]
    NoSuchMeasurement(String),
    #[error("the {which} Riccati equation: {message}")]
    Riccati { which: &'static str, message: String },
    #[error("the {0} gain is singular or not finite: the design is ill-posed for these surfaces and weights")]
    Singular(&'static str),
    #[error("{0} weights for a plant with modes up to {1}")]
    WeightCount(usize, usize),
}

/// The measured states of `plant`: the rigid ones of [`DESIGN_RIGID_MEASUREMENTS`] and every
/// eta_i and eta_dot_i.
pub fn measurements(plant: &DesignPlant) -> Vec<String> {
    let mut out: Vec<String> =
        DESIGN_RIGID_MEASUREMENTS.iter().filter(|s| plant.state(s).is_some()).map(|s| s.to_string()).collect();
    out.extend(plant.states.iter().filter(|s| s.name.starts_with("eta")).map(|s| s.name.clone()));
    out
}

/// Designs the controller for `plant` measuring `measured`.
pub fn design(
    plant: &DesignPlant,
    measured: &[String],
    w: &Weights,
    solver: &dyn Riccati,
) -> Result<Controller, DesignError> {
    let (n, m) = (plant.n_states(), plant.n_inputs());
    // Weights are per mode of the configuration; the plant may hold one half of the modes.
    let n_modes = plant
        .states
        .iter()
        .filter_map(|s| s.name.strip_prefix("eta_dot").and_then(|k| k.parse::<usize>().ok()))
        .max()
        .unwrap_or(0);
    if w.eta_dot.len() < n_modes || w.eta.len() < n_modes {
        return Err(DesignError::WeightCount(w.eta_dot.len().min(w.eta.len()), n_modes));
    }
    // The regulator.
    let mut q = DMatrix::zeros(n, n);
    for (i, s) in plant.states.iter().enumerate() {
        let mode = |prefix: &str| s.name.strip_prefix(prefix).and_then(|k| k.parse::<usize>().ok());
        if let Some(k) = mode("eta_dot") {
            q[(i, i)] = w.eta_dot[k - 1];
        } else if let Some(k) = mode("eta") {
            q[(i, i)] = w.eta[k - 1];
        } else if ["alpha", "beta", "p", "q", "r", "phi"].contains(&s.name.as_str()) {
            q[(i, i)] = w.rigid;
        }
    }
    let r = DMatrix::identity(m, m) / (w.command_rad * w.command_rad);
    let (a, b) = (&plant.a, &plant.b);
    let x = solver.dare(a, b, &q, &r).map_err(|message| DesignError::Riccati { which: "regulator", message })?;
    let k = (&r + b.transpose() * &x * b)
        .lu()
        .solve(&(b.transpose() * &x * a))
        .filter(|k| k.iter().all(|v| v.is_finite()))
        .ok_or(DesignError::Singular("regulator"))?;

    // The filter: the measured states, and the law's own last commands (it knows them exactly).
    let first_prev = n - m;
    let p = measured.len() + m;
    let mut cy = DMatrix::zeros(p, n);
    for (row, name) in measured.iter().enumerate() {
        let j = plant.state(name).ok_or_else(|| DesignError::NoSuchMeasurement(name.clone()))?;
        cy[(row, j)] = 1.0;
    }
    for j in 0..m {
        cy[(measured.len() + j, first_prev + j)] = 1.0;
    }
    // Unknown inputs where the commands enter (loop-transfer recovery at the plant input), and a
    // floor on every state so that the filter's equation is well posed.
    let wn = b * b.transpose() * w.recovery + DMatrix::identity(n, n) * 1e-2;
    let vn = DMatrix::identity(p, p);
    let pp = solver
        .dare(&a.transpose(), &cy.transpose(), &wn, &vn)
        .map_err(|message| DesignError::Riccati { which: "filter", message })?;
    let gain = (&cy * &pp * cy.transpose() + &vn)
        .lu()
        .solve(&(&cy * &pp))
        .map(|g| g.transpose())
        .filter(|g| g.iter().all(|v| v.is_finite()))
        .ok_or(DesignError::Singular("filter"))?;

    // The current estimator, x_(k|k) = x_(k|k-1) + M (y_k - C x_(k|k-1)), u_k = -K x_(k|k):
    // with xc = x_(k|k-1), xc' = (A - B K)(I - M C) xc + (A - B K) M y, u = -K (I - M C) xc - K M y.
    let ident = DMatrix::<f64>::identity(n, n);
    let closed = a - b * &k;
    let filt = &ident - &gain * &cy;
    let ac = &closed * &filt;
    let bc = &closed * &gain;
    let cc = -&k * &filt;
    let dc = -&k * &gain;
    // The last commands are the law's own outputs: fold them into its state, so that its inputs
    // are the measurements alone. xi = [xc; u_prev].
    let (pm, nc) = (measured.len(), n + m);
    let mut ax = DMatrix::zeros(nc, nc);
    ax.view_mut((0, 0), (n, n)).copy_from(&ac);
    ax.view_mut((0, n), (n, m)).copy_from(&bc.columns(pm, m));
    ax.view_mut((n, 0), (m, n)).copy_from(&cc);
    ax.view_mut((n, n), (m, m)).copy_from(&dc.columns(pm, m));
    let mut bx = DMatrix::zeros(nc, pm);
    bx.view_mut((0, 0), (n, pm)).copy_from(&bc.columns(0, pm));
    bx.view_mut((n, 0), (m, pm)).copy_from(&dc.columns(0, pm));
    let mut cx = DMatrix::zeros(m, nc);
    cx.view_mut((0, 0), (m, n)).copy_from(&cc);
    cx.view_mut((0, n), (m, m)).copy_from(&dc.columns(pm, m));
    let dx = dc.columns(0, pm).into_owned();
    let mut states: Vec<String> = plant.states.iter().map(|s| format!("est_{}", s.name)).collect();
    states.extend(plant.surfaces.iter().map(|s| format!("cmd_prev_{s}")));
    Ok(Controller { a: ax, b: bx, c: cx, d: dx, states })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::actuator::Actuators;
    use crate::reference::linear::{LinearModel, Signal};

    /// The Riccati equation by its own recursion, to convergence: slow, and enough for a small
    /// plant (the command line hands the real ones to SciPy).
    struct Recursion;

    impl Riccati for Recursion {
        fn dare(
            &self,
            a: &DMatrix<f64>,
            b: &DMatrix<f64>,
            q: &DMatrix<f64>,
            r: &DMatrix<f64>,
        ) -> Result<DMatrix<f64>, String> {
            let mut x = q.clone();
            for _ in 0..200_000 {
                let gain = (r + b.transpose() * &x * b).lu().solve(&(b.transpose() * &x * a)).ok_or("singular")?;
                let next = a.transpose() * &x * a - a.transpose() * &x * b * gain + q;
                if (&next - &x).norm() <= 1e-13 * next.norm() {
                    return Ok(next);
                }
                x = next;
            }
            Err("no convergence".into())
        }
    }

    /// A pitch rate and one wing mode at 10 rad/s with negative damping (it flutters), moved by
    /// the inboard elevator.
    fn fluttering() -> DesignPlant {
        let signal = |n: &str, u: &str| Signal { name: n.into(), unit: u.into() };
        let lin = LinearModel {
            states: vec![signal("q", "rad/s"), signal("eta1", "1"), signal("eta_dot1", "1/s")],
            inputs: vec![signal("dei", "rad")],
            outputs: vec![],
            a: DMatrix::from_row_slice(3, 3, &[-1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.5, -100.0, 0.4]),
            b: DMatrix::from_row_slice(3, 1, &[-2.0, 0.0, 5.0]),
            c: DMatrix::zeros(0, 3),
            d: DMatrix::zeros(0, 1),
            x0: vec![0.0; 3],
            u0: vec![0.0],
            y0: vec![],
        };
        let actuators = Actuators::load(&std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("aircraft")).unwrap();
        DesignPlant::new(&lin, &actuators, &["dei".into()], &[true], 1.0 / 120.0).unwrap()
    }

    fn spectral_radius(a: &DMatrix<f64>) -> f64 {
        a.complex_eigenvalues().iter().map(|z| z.norm()).fold(0.0, f64::max)
    }

    /// The law stabilizes the fluttering mode, and keeps its last command in its state.
    #[test]
    fn the_law_stabilizes_a_fluttering_mode_and_holds_its_last_command() {
        let plant = fluttering();
        assert!(spectral_radius(&plant.a) > 1.0, "the plant flutters");
        let measured = measurements(&plant);
        assert_eq!(measured, ["q", "eta1", "eta_dot1"]);
        let w = Weights::of(Objective::FlutterSuppression, &[10.0]);
        let ctl = design(&plant, &measured, &w, &Recursion).unwrap();
        let (n, m, p) = (plant.n_states(), plant.n_inputs(), measured.len());
        let mut cm = DMatrix::zeros(p, n);
        for (row, name) in measured.iter().enumerate() {
            cm[(row, plant.state(name).unwrap())] = 1.0;
        }
        let nc = ctl.a.nrows();
        let mut closed = DMatrix::zeros(n + nc, n + nc);
        closed.view_mut((0, 0), (n, n)).copy_from(&(&plant.a + &plant.b * &ctl.d * &cm));
        closed.view_mut((0, n), (n, nc)).copy_from(&(&plant.b * &ctl.c));
        closed.view_mut((n, 0), (nc, n)).copy_from(&(&ctl.b * &cm));
        closed.view_mut((n, n), (nc, nc)).copy_from(&ctl.a);
        assert!(spectral_radius(&closed) < 1.0, "closed loop {}", spectral_radius(&closed));

        // The folded law's state is [x_(k|k-1); u_(k-1)]: whatever it is fed, its last rows hold
        // the command it just gave (the filter's exact knowledge of its own output).
        assert_eq!(ctl.states.last().map(String::as_str), Some("cmd_prev_dei"));
        let mut xi = nalgebra::DVector::zeros(nc);
        for k in 0..50 {
            let y = nalgebra::DVector::from_fn(p, |i, _| ((k * (i + 3)) as f64 * 0.37).sin());
            let u = &ctl.c * &xi + &ctl.d * &y;
            xi = &ctl.a * &xi + &ctl.b * &y;
            assert!((xi.rows(n, m) - &u).norm() <= 1e-12 * u.norm().max(1.0), "frame {k}");
        }
    }
}
