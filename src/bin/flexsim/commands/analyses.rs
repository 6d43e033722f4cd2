//! The analyses of the reference model: `model`, `trim`, `modes`, `results`, `replay`, `linearize`.

use std::path::PathBuf;

use anyhow::{Context, Result};

use flexsim::flex::Level;
use flexsim::model::AircraftModel;
use flexsim::reference::analysis::{analyse, trim_at_paper_condition};
use flexsim::reference::coupled::CoupledModel;
use flexsim::reference::poles::compare;
use flexsim::reference::rigid::ThrustCoupling;
use flexsim::study::report;

use super::{load, print_json};
use crate::args::*;
use crate::fly;

/// The coupled model a command analyses.
pub fn coupled<'m>(m: &'m AircraftModel, args: &ConfArgs, level: Level) -> Result<CoupledModel<'m>> {
    let mut c = CoupledModel::new(m, args.damping.resolve(m)?, level)?;
    c.thrust = args.thrust.into();
    Ok(c)
}

pub fn model(dir: PathBuf, a: ModelArgs) -> Result<()> {
    let ModelArgs { conf, json } = a;
    let m = load(&dir, &conf)?;
    if json {
        print_json(&report::model_json(&m))?;
    } else {
        println!(
            "{} ({}): {} flexible modes, mass {} kg, Sw {} m^2, bw {} m, cw {} m; use --json for every table",
            m.name,
            m.source.display(),
            m.n_modes(),
            m.mass.mass_kg,
            m.geometry.sw_m2,
            m.geometry.bw_m,
            m.geometry.cw_m
        );
    }
    Ok(())
}

pub fn trim(dir: PathBuf, a: TrimArgs) -> Result<()> {
    let TrimArgs { args, level, jsbsim, bridge } = a;
    let m = load(&dir, &args.conf)?;
    let zeta = args.damping.resolve(&m)?;
    let level: Level = level.into();
    let (summary, how) = if jsbsim {
        let bridge = fly::BridgeSetup::find(&dir, bridge)?;
        let out = bridge.run(&fly::bridge_args(level, &zeta, &["trim".into(), "--aircraft".into(), m.name.clone()]))?;
        (serde_json::from_value(out).context("reading the bridge's trim")?, "coupled trim of JSBSim and the daemon")
    } else {
        let trim = trim_at_paper_condition(&coupled(&m, &args, level)?)?;
        (flexsim::model::TrimValues::from(&trim), "reference model")
    };
    if args.json {
        print_json(&summary)?;
    } else {
        print!("{}", report::trim_table(&m, &summary, how));
    }
    Ok(())
}

pub fn modes(dir: PathBuf, a: ModesArgs) -> Result<()> {
    let ModesArgs { args, control } = a;
    if let Some(law) = control {
        return super::control::modes(&dir, &args.conf, &args.damping, &law, args.json);
    }
    let m = load(&dir, &args.conf)?;
    let c = coupled(&m, &args, Level::Dynamic)?;
    let a = analyse(&c)?;
    if args.json {
        print_json(&report::poles_json(&a.poles))?;
    } else if let Some((table, paper)) = args.damping.paper_poles(&m) {
        println!("{}: poles at trim, dampings {:?}", m.name, c.zeta);
        print!("{}", report::poles_table(table, &compare(&a.poles, paper), &a.poles));
    } else {
        println!("{}: poles at trim (custom dampings: the paper has no table to compare with)", m.name);
        print!("{}", report::poles_table("-", &[], &a.poles));
    }
    Ok(())
}

pub fn results(dir: PathBuf) -> Result<()> {
    let models = AircraftModel::available(&dir).iter().map(|c| load(&dir, c)).collect::<Result<Vec<_>>>()?;
    let mut analyses = Vec::new();
    for m in &models {
        let stable = analyse(&CoupledModel::new(m, m.damping_stable.clone(), Level::Dynamic)?)?;
        let flutter = m
            .damping_flutter
            .clone()
            .map(|z| {
                CoupledModel::new(m, z, Level::Dynamic).map_err(anyhow::Error::from).and_then(|c| Ok(analyse(&c)?))
            })
            .transpose()?;
        analyses.push((m, stable, flutter));
    }
    let refs: Vec<_> = analyses.iter().map(|(m, a, f)| (*m, a, f.as_ref())).collect();
    print!("{}", report::results_markdown(&refs));
    Ok(())
}

pub fn replay(dir: PathBuf, a: ReplayArgs) -> Result<()> {
    let ReplayArgs { csv, args, level } = a;
    let m = load(&dir, &args.conf)?;
    let zeta = args.damping.resolve(&m)?;
    let text = std::fs::read_to_string(&csv).with_context(|| format!("reading the recording {}", csv.display()))?;
    let rec = flexsim::study::replay::Recording::parse(&text)
        .with_context(|| format!("reading the recording {}", csv.display()))?;
    let coupled = flexsim::reference::coupled::CoupledModel::as_jsbsim_flies(&m, zeta, level.into())?;
    let result =
        flexsim::study::replay::replay(&coupled, &rec).with_context(|| format!("replaying {}", csv.display()))?;
    let worst = flexsim::study::replay::worst(&result);
    if args.json {
        let worst = worst.map(|w| serde_json::json!({ "state": w.state, "fraction": w.fraction }));
        let level = coupled.level.name();
        print_json(&serde_json::json!({ "conf": m.name, "level": level, "frames": rec.rows.len(), "states": result,
                "worst": worst }))?;
    } else {
        println!(
            "{}: {} replayed through the reference model at the {} level ({} frames)",
            m.name,
            csv.display(),
            coupled.level.name(),
            rec.rows.len()
        );
        println!("{:<10} {:<6} {:>14} {:>14} {:>12}", "state", "unit", "rms diff", "peak excursion", "rms / peak");
        for r in &result {
            let fraction =
                if r.moved() { format!("{:>11.4}%", 100.0 * r.fraction) } else { "  did not move".to_string() };
            println!(
                "{:<10} {:<6} {:>14.6e} {:>14.6e} {fraction}",
                r.state, r.unit, r.rms_difference, r.peak_excursion
            );
        }
        match worst {
            Some(w) => println!("worst: {} {:.4} %", w.state, 100.0 * w.fraction),
            None => println!(
                "worst: none (no state moved by more than {:e}, loads {:e})",
                flexsim::study::replay::STILL,
                flexsim::study::replay::STILL_LOAD
            ),
        }
    }
    Ok(())
}

pub fn linearize(dir: PathBuf, a: LinearizeArgs) -> Result<()> {
    let LinearizeArgs { args, level, out } = a;
    let m = load(&dir, &args.conf)?;
    let coupled = coupled(&m, &args, level.into())?;
    let trim = trim_at_paper_condition(&coupled)?;
    let lin = flexsim::reference::linear::linearize(&coupled, &trim)?;
    #[derive(serde::Serialize)]
    struct Out<'a> {
        conf: &'a str,
        level: &'static str,
        damping: &'a [f64],
        thrust: &'static str,
        flight_condition: &'a flexsim::model::FlightCondition,
        #[serde(flatten)]
        model: &'a flexsim::reference::linear::LinearModel,
    }
    let thrust = match coupled.thrust {
        ThrustCoupling::Paper => "paper",
        ThrustCoupling::BodyAxis => "body-axis",
    };
    let doc = Out {
        conf: &m.name,
        level: coupled.level.name(),
        damping: &coupled.zeta,
        thrust,
        flight_condition: &m.flight,
        model: &lin,
    };
    if let Some(dir) = out {
        std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
        let stem = format!("{}_linear", m.name);
        let json_path = dir.join(format!("{stem}.json"));
        std::fs::write(&json_path, serde_json::to_string_pretty(&doc)?)
            .with_context(|| format!("writing {}", json_path.display()))?;
        let title =
            format!("{} linearized at trim ({} level), {} states", m.name, coupled.level.name(), lin.states.len());
        let m_path = dir.join(format!("{stem}.m"));
        std::fs::write(&m_path, report::matlab_script(&lin, &title))
            .with_context(|| format!("writing {}", m_path.display()))?;
        eprintln!("wrote {} and {}", json_path.display(), m_path.display());
    }
    if args.json {
        print_json(&doc)?;
    } else {
        let names =
            |s: &[flexsim::reference::linear::Signal]| s.iter().map(|s| s.name.as_str()).collect::<Vec<_>>().join(" ");
        println!("{}: linear model at trim ({} level)", m.name, coupled.level.name());
        println!(
            "{} states: {}\n{} inputs: {}\n{} outputs: {}",
            lin.states.len(),
            names(&lin.states),
            lin.inputs.len(),
            names(&lin.inputs),
            lin.outputs.len(),
            names(&lin.outputs)
        );
        println!(
            "add --json for A, B, C, D with units and the operating point, --out DIR for files python-control and \
                MATLAB load"
        );
    }
    Ok(())
}
