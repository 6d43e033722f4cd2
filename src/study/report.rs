//! What the command line prints: the JSON layouts other tools read, and the tables that put
//! computed numbers beside the paper's.

use std::fmt::Write;

use nalgebra::DMatrix;
use serde_json::{Map, Value, json};

use crate::model::{AircraftModel, FLEX_VARIABLES, RIGID_COLUMNS, RIGID_ROWS, TrimValues};
use crate::reference::poles::{Pole, PoleMatch, compare};
use crate::reference::trim::Trim;

fn matrix_rows(m: &DMatrix<f64>) -> Value {
    Value::Array(m.row_iter().map(|r| json!(r.iter().copied().collect::<Vec<f64>>())).collect())
}

/// `flexsim model --json`: the loaded data in the documented layout.
pub fn model_json(m: &AircraftModel) -> Value {
    let mut rigid = Map::new();
    for (i, row) in RIGID_ROWS.iter().enumerate() {
        let cols: Map<String, Value> =
            RIGID_COLUMNS.iter().enumerate().map(|(j, c)| (c.to_string(), json!(m.rigid[(i, j)]))).collect();
        rigid.insert(row.to_string(), Value::Object(cols));
    }
    let by_variable = |tables: &[DMatrix<f64>; 5]| -> Value {
        Value::Object(FLEX_VARIABLES.iter().zip(tables).map(|(v, t)| (v.to_string(), matrix_rows(t))).collect())
    };
    json!({
        "name": m.name,
        "n_modes": m.n_modes(),
        "mass_kg": m.mass.mass_kg,
        "inertia_kg_m2": {
            "ixx": m.mass.ixx_kg_m2,
            "iyy": m.mass.iyy_kg_m2,
            "izz": m.mass.izz_kg_m2,
            "ixz": m.mass.ixz_kg_m2,
        },
        "geometry": { "sw_m2": m.geometry.sw_m2, "bw_m": m.geometry.bw_m, "cw_m": m.geometry.cw_m },
        "rigid": rigid,
        "modes": m.modes,
        "loads": by_variable(&m.loads),
        "genforce_rigid": matrix_rows(&m.genforce_rigid),
        "genforce_flex": by_variable(&m.genforce_flex),
    })
}

/// A trim as `flexsim trim` prints it (from the reference model here; the JSBSim one comes from
/// the bridge in the same layout).
impl From<&Trim> for TrimValues {
    fn from(t: &Trim) -> Self {
        TrimValues {
            alpha_deg: t.rigid.alpha_rad.to_degrees(),
            theta_deg: t.rigid.theta_rad.to_degrees(),
            throttle: t.controls.throttle,
            dei_deg: t.controls.surfaces.dei_rad.to_degrees(),
            deo_deg: t.controls.surfaces.deo_rad.to_degrees(),
            eta: t.eta.iter().copied().collect(),
        }
    }
}

/// The trim beside Table 10; `how` says where it comes from.
pub fn trim_table(m: &AircraftModel, t: &TrimValues, how: &str) -> String {
    let p = &m.paper.trim;
    let mut rows = vec![
        ("alpha (deg)", t.alpha_deg, p.alpha_deg),
        ("theta (deg)", t.theta_deg, p.theta_deg),
        ("throttle", t.throttle, p.throttle),
        ("dei (deg)", t.dei_deg, p.dei_deg),
        ("deo (deg)", t.deo_deg, p.deo_deg),
    ];
    let names: Vec<String> = (1..=m.n_modes()).map(|i| format!("eta{i}")).collect();
    rows.extend(names.iter().zip(t.eta.iter().zip(&p.eta)).map(|(n, (c, q))| (n.as_str(), *c, *q)));
    let mut s = format!(
        "{}: straight level flight at H = {} m, V = {} m/s ({how})\n{:<12} {:>10} {:>10} {:>10}\n",
        m.name, m.flight.altitude_m, m.flight.speed_m_s, "", "flexsim", "Table 10", "diff"
    );
    for (name, computed, paper) in rows {
        let _ = writeln!(s, "{name:<12} {computed:>10.4} {paper:>10.4} {:>10.4}", computed - paper);
    }
    s
}

/// `flexsim modes --json`: every pole.
pub fn poles_json(poles: &[Pole]) -> Value {
    json!({ "poles": poles })
}

/// The poles beside the paper's table, then those the paper leaves out (the lag states).
pub fn poles_table(table: &str, matches: &[PoleMatch], poles: &[Pole]) -> String {
    let mut s = format!(
        "{:<18} {:>10} {:>10} {:>9} {:>8}   {:>10} {:>10} {:>8}\n",
        "mode", "re (1/s)", "im (rad/s)", "w (rad/s)", "zeta", "paper re", "paper im", "error %"
    );
    let mut shown = Vec::new();
    for m in matches {
        let Some(c) = m.computed else {
            let _ = writeln!(
                s,
                "{:<18} {:>10} {:>10} {:>9} {:>8}   {:>10.4} {:>10.4} {:>8}",
                m.label, "-", "-", "-", "-", m.paper.re, m.paper.im, "missing"
            );
            continue;
        };
        shown.push(c);
        let Some(pole) = poles.iter().find(|p| p.value() == c) else { continue };
        let _ = writeln!(
            s,
            "{:<18} {:>10.4} {:>10.4} {:>9.4} {:>8.4}   {:>10.4} {:>10.4} {:>8.3}",
            pole.label,
            c.re,
            c.im,
            pole.frequency_rad_s(),
            pole.damping_ratio(),
            m.paper.re,
            m.paper.im,
            100.0 * m.relative_error
        );
    }
    let _ =
        writeln!(s, "(error: |computed - paper| / |paper|, against Table {table}; one pole of each conjugate pair)");
    let rest: Vec<&Pole> = poles.iter().filter(|p| p.im >= 0.0 && !shown.contains(&p.value())).collect();
    if !rest.is_empty() {
        let _ = writeln!(s, "\nnot in the paper's table:");
        for p in rest {
            let _ = writeln!(
                s,
                "{:<18} {:>10.4} {:>10.4} {:>9.4} {:>8.4}",
                p.label,
                p.re,
                p.im,
                p.frequency_rad_s(),
                p.damping_ratio()
            );
        }
    }
    s
}

/// `flexsim rigid-forces`: the reference model's rigid aerodynamics, thrust and state derivative
/// at one state, SI units, for comparison with JSBSim.
pub fn rigid_forces_json(
    aero: &crate::reference::rigid::AeroForces,
    body_force_n: [f64; 3],
    thrust: (f64, f64),
    d: &crate::reference::rigid::RigidState,
) -> Value {
    json!({
        "aero_wind_n": { "lift": aero.lift_n, "drag": aero.drag_n, "side": aero.side_n },
        "aero_body_n": { "x": body_force_n[0], "y": body_force_n[1], "z": body_force_n[2] },
        "aero_moments_n_m": { "roll": aero.roll_n_m, "pitch": aero.pitch_n_m, "yaw": aero.yaw_n_m },
        "thrust": { "force_n": thrust.0, "pitch_n_m": thrust.1 },
        "derivatives": {
            "v_dot_m_s2": d.v_m_s,
            "alpha_dot_rad_s": d.alpha_rad,
            "beta_dot_rad_s": d.beta_rad,
            "p_dot_rad_s2": d.p_rad_s,
            "q_dot_rad_s2": d.q_rad_s,
            "r_dot_rad_s2": d.r_rad_s,
        },
    })
}

/// The README's results: trim beside Table 10 and poles beside Table 11 (12 for conf1's flutter
/// case), for every configuration given, from the reference model with the paper's equations.
pub fn results_markdown(
    analyses: &[(
        &AircraftModel,
        &crate::reference::analysis::Analysis,
        Option<&crate::reference::analysis::Analysis>,
    )],
) -> String {
    let mut s = String::from("Trim at H = 10000 m, V = 224.6 m/s (Table 10):\n\n| | ");
    s += &analyses.iter().map(|(m, _, _)| format!("{0} flexsim | {0} paper", m.name)).collect::<Vec<_>>().join(" | ");
    s += " |\n| --- |";
    s += &" ---: | ---: |".repeat(analyses.len());
    s += "\n";
    type Pick = fn(&TrimValues) -> f64;
    let rows: [(&str, Pick); 5] = [
        ("alpha (deg)", |t| t.alpha_deg),
        ("throttle", |t| t.throttle),
        ("dei = deo (deg)", |t| t.dei_deg),
        ("eta1", |t| t.eta[0]),
        ("eta4 (conf2: eta5)", |t| if t.eta[3] != 0.0 { t.eta[3] } else { t.eta[4] }),
    ];
    for (label, pick) in rows {
        let _ = write!(s, "| {label} |");
        for (m, a, _) in analyses {
            let _ = write!(s, " {:.4} | {:.4} |", pick(&TrimValues::from(&a.trim)), pick(&m.paper.trim));
        }
        s += "\n";
    }
    for (m, a, flutter) in analyses {
        let _ = writeln!(
            s,
            "\n{} poles (Table 11{}), error = |flexsim - paper| / |paper|:\n",
            m.name,
            if flutter.is_some() { "; flutter dampings: Table 12" } else { "" }
        );
        s += "| mode | flexsim | paper | error |\n| --- | ---: | ---: | ---: |\n";
        let mut rows = compare(&a.poles, &m.paper.poles_stable);
        if let (Some(f), Some(paper)) = (flutter, &m.paper.poles_flutter) {
            rows.extend(compare(&f.poles, paper).into_iter().map(|mut r| {
                r.label = format!("flutter: {}", r.label);
                r
            }));
        }
        for r in rows {
            let c = r.computed.map_or("-".into(), complex);
            let _ = writeln!(s, "| {} | {c} | {} | {:.2} % |", r.label, complex(r.paper), 100.0 * r.relative_error);
        }
    }
    s
}

fn complex(z: nalgebra::Complex<f64>) -> String {
    if z.im == 0.0 { format!("{:.4}", z.re) } else { format!("{:.4} ± {:.4}i", z.re, z.im.abs()) }
}

/// A MATLAB/Octave script that builds the linear model as `sys = ss(A, B, C, D)` with every
/// state, input and output named (`run('conf1_linear.m')`).
pub fn matlab_script(lin: &crate::reference::linear::LinearModel, title: &str) -> String {
    let matrix = |name: &str, m: &DMatrix<f64>| {
        let rows: Vec<String> =
            m.row_iter().map(|r| r.iter().map(|v| format!("{v:e}")).collect::<Vec<_>>().join(" ")).collect();
        format!("{name} = [\n{}\n];\n", rows.join(";\n"))
    };
    let names = |s: &[crate::reference::linear::Signal]| {
        s.iter().map(|s| format!("'{}'", s.name)).collect::<Vec<_>>().join(", ")
    };
    let units = |s: &[crate::reference::linear::Signal]| {
        s.iter().map(|s| format!("'{}'", s.unit)).collect::<Vec<_>>().join(", ")
    };
    let mut s =
        format!("% {title}\n% Generated by `flexsim linearize --out`; deviations from the trim x0, u0, y0 below.\n");
    for (name, m) in [("A", &lin.a), ("B", &lin.b), ("C", &lin.c), ("D", &lin.d)] {
        s += &matrix(name, m);
    }
    for (name, v) in [("x0", &lin.x0), ("u0", &lin.u0), ("y0", &lin.y0)] {
        let _ = writeln!(s, "{name} = [{}]';", v.iter().map(|v| format!("{v:e}")).collect::<Vec<_>>().join(" "));
    }
    let _ = writeln!(
        s,
        "sys = ss(A, B, C, D, 'StateName', {{{}}}, 'StateUnit', {{{}}}, 'InputName', {{{}}}, 'InputUnit', {{{}}}, \
            'OutputName', {{{}}}, 'OutputUnit', {{{}}});",
        names(&lin.states),
        units(&lin.states),
        names(&lin.inputs),
        units(&lin.inputs),
        names(&lin.outputs),
        units(&lin.outputs)
    );
    s
}
