//! `flexsim control design` and `flexsim modes --control`: the law's design and its closed loop.

use std::ffi::OsStr;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::sync::Arc;

use anyhow::{Context, Result, bail};
use nalgebra::DMatrix;

use flexsim::control::actuator::Actuators;
use flexsim::control::closed_loop;
use flexsim::control::design::{Objective, Riccati};
use flexsim::control::law::Law;
use flexsim::control::plant::DesignPlant;
use flexsim::control::summary::{self, Summary};
use flexsim::control::{Request, make_law};
use flexsim::model::AircraftModel;
use flexsim::reference::analysis::DampingChoice;
use flexsim::reference::linear::{from_rows, rows};
use flexsim::reference::poles::Pole;

use super::{load, print_json};
use crate::args::{ControlCommand, ControlDesignArgs};
use crate::fly::find_python;

pub fn run(dir: PathBuf, c: ControlCommand) -> Result<()> {
    match c {
        ControlCommand::Design(a) => design(dir, a),
    }
}

/// SciPy's Riccati solver in the project's Python (bridge/flexbridge/riccati.py).
struct SciPy {
    root: PathBuf,
    python: PathBuf,
}

impl Riccati for SciPy {
    fn dare(
        &self,
        a: &DMatrix<f64>,
        b: &DMatrix<f64>,
        q: &DMatrix<f64>,
        r: &DMatrix<f64>,
    ) -> Result<DMatrix<f64>, String> {
        #[derive(serde::Serialize)]
        struct Problem {
            #[serde(serialize_with = "rows")]
            a: DMatrix<f64>,
            #[serde(serialize_with = "rows")]
            b: DMatrix<f64>,
            #[serde(serialize_with = "rows")]
            q: DMatrix<f64>,
            #[serde(serialize_with = "rows")]
            r: DMatrix<f64>,
        }
        let problem = Problem { a: a.clone(), b: b.clone(), q: q.clone(), r: r.clone() };
        let problem = serde_json::to_string(&problem).map_err(|e| e.to_string())?;
        let out = python_module(&self.root, &self.python, "riccati", &[], &problem)
            .map_err(|e| format!("running {} -m flexbridge.riccati: {e}", self.python.display()))?;
        if !out.status.success() {
            return Err(format!(
                "{} -m flexbridge.riccati failed ({}): is SciPy installed? `make venv` installs bridge/requirements.txt",
                self.python.display(),
                out.status
            ));
        }
        let reply: serde_json::Value = serde_json::from_slice(&out.stdout).map_err(|e| format!("its reply: {e}"))?;
        if let Some(e) = reply.get("error") {
            return Err(e.as_str().unwrap_or("no message").to_string());
        }
        let x = from_rows(reply["x"].clone()).map_err(|e| format!("its solution is not a matrix: {e}"))?;
        let n = a.nrows();
        if x.shape() != (n, n) {
            return Err(format!("its solution is not {n} x {n}"));
        }
        Ok(x)
    }
}

fn design(dir: PathBuf, a: ControlDesignArgs) -> Result<()> {
    let m = load(&dir, &a.conf)?;
    let dampings = a.damping.resolve(&m)?;
    if !(a.rate_hz.is_finite() && (10.0..=2000.0).contains(&a.rate_hz)) {
        bail!("--rate-hz {}: give the script's frame rate, 10 to 2000 Hz", a.rate_hz);
    }
    let surfaces = a.surfaces.clone().unwrap_or_else(|| default_surfaces(a.objective));
    let actuators = Actuators::load(&dir)?;
    let (root, python) = find_python(&dir, a.python.clone())?;
    let req = Request { dampings, objective: a.objective, surfaces, dt_s: 1.0 / a.rate_hz };
    let (law, plant) = make_law(&m, &actuators, &req, &SciPy { root, python })
        .with_context(|| format!("designing a {} law for {}", a.objective.name(), m.name))?;
    let text = serde_json::to_string_pretty(&law.file)?;
    if let Some(parent) = a.out.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent).with_context(|| format!("creating {}", parent.display()))?;
    }
    std::fs::write(&a.out, text + "\n").with_context(|| format!("writing {}", a.out.display()))?;
    let s = analyse(&plant, &law)?;
    if a.json {
        print_json(&serde_json::json!({ "law": a.out, "summary": s }))?;
    } else {
        println!(
            "{}: {} law on {} at {} Hz, dampings {:?} -> {}",
            m.name,
            a.objective.name(),
            law.surface_names().join(","),
            a.rate_hz,
            law.file.condition.dampings,
            a.out.display()
        );
        print!("{}", summary::table(&law.file.open_loop_poles, &law.file.closed_loop_poles, &s));
    }
    Ok(())
}

fn default_surfaces(o: Objective) -> Vec<String> {
    let names: &[&str] = match o {
        Objective::FlutterSuppression => &flexsim::model::SURFACES,
        Objective::GustAlleviation => &["dei", "deo", "dasi", "daso"],
    };
    names.iter().map(|s| s.to_string()).collect()
}

/// The figures of a law just designed (its closed-loop poles are in its file).
fn analyse(plant: &DesignPlant, law: &Law) -> Result<Summary> {
    Ok(summary::summarize(&law.file.closed_loop_poles, closed_loop::robustness(plant, law)?))
}

/// A law read from `path` and checked against the aircraft's `actuators`, and if given against the
/// configuration `m` and the frame time `dt_s` of the run it is for.
pub fn law_for(actuators: &Actuators, path: &Path, m: Option<&AircraftModel>, dt_s: Option<f64>) -> Result<Arc<Law>> {
    let law = Law::load(path)?;
    law.check_actuators(actuators).with_context(|| format!("the control law {}", path.display()))?;
    if let Some(m) = m {
        law.check_conf(&m.name, m.n_modes()).with_context(|| format!("the control law {}", path.display()))?;
    }
    if let Some(dt) = dt_s {
        law.check_dt(dt).with_context(|| format!("the control law {}", path.display()))?;
    }
    Ok(Arc::new(law))
}

/// `flexsim modes --conf C --damping D --control LAW.json`: the law on the design model of these
/// dampings (the law's surfaces and frame time), and its pole map beside the law.
pub fn modes(dir: &Path, conf: &str, damping: &DampingChoice, path: &Path, json: bool) -> Result<()> {
    let m = load(dir, conf)?;
    let actuators = Actuators::load(dir)?;
    let law = law_for(&actuators, path, Some(&m), None)?;
    let dampings = damping.resolve(&m)?;
    let (plant, closed) = flexsim::control::closed_loop_poles(&m, dampings.clone(), &actuators, &law)?;
    let names: Vec<&str> = plant.states.iter().map(|s| s.name.as_str()).collect();
    let open = flexsim::reference::poles::discrete_poles(&plant.a, &names, plant.dt_s)?;
    let s = summary::summarize(&closed, closed_loop::robustness(&plant, &law)?);
    let png = path.with_extension("poles.png");
    let title = format!("{} with {} (dampings {dampings:?})", m.name, path.display());
    pole_map(dir, &open, &closed, plant.dt_s, &title, &png)?;
    if json {
        print_json(
            &serde_json::json!({ "conf": m.name, "dampings": dampings, "open_loop": open, "closed_loop": closed,
            "summary": s, "pole_map": png }),
        )?;
    } else {
        println!("{}: closed loop with {} (dampings {dampings:?}); pole map {}", m.name, path.display(), png.display());
        print!("{}", summary::table(&open, &closed, &s));
    }
    Ok(())
}

/// The pole map (matplotlib, bridge/flexbridge/polemap.py).
fn pole_map(dir: &Path, open: &[Pole], closed: &[Pole], dt_s: f64, title: &str, png: &Path) -> Result<()> {
    let (root, python) = find_python(dir, None)?;
    let doc = serde_json::json!({ "open": open, "closed": closed, "dt_s": dt_s, "title": title }).to_string();
    let status = python_module(&root, &python, "polemap", &[png.as_os_str()], &doc)
        .with_context(|| format!("running {} -m flexbridge.polemap", python.display()))?
        .status;
    if !status.success() {
        bail!("drawing the pole map {} failed ({status}); the message is above", png.display());
    }
    Ok(())
}

/// `python -m flexbridge.<module> ARGS` with `input` on its standard input: its exit status and
/// standard output (its standard error goes to ours).
fn python_module(root: &Path, python: &Path, module: &str, args: &[&OsStr], input: &str) -> std::io::Result<Output> {
    let mut child = Command::new(python)
        .arg("-m")
        .arg(format!("flexbridge.{module}"))
        .args(args)
        .env("PYTHONPATH", root.join("bridge"))
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()?;
    child.stdin.take().expect("piped").write_all(input.as_bytes())?;
    child.wait_with_output()
}
