//! The JSBSim aircraft of one configuration, as text: `confN/confN.xml` (metrics, mass balance,
//! propulsion, the external reactions the bridge drives, the flight controls, the rigid
//! aerodynamics of Eq 65), its engine and thruster under `confN/Engines/` ([`super::propulsion`]),
//! the system carrying the integrator choices under `confN/Systems/`, and the initial condition
//! `confN/cruise.xml` at the paper's flight condition (the real-time variant, [`super::realtime`],
//! adds JSBSim's own sockets to the same aircraft). Pure: an [`AircraftModel`] in, file names and contents out;
//! `flexsim gen-aircraft` writes them. The property names other programs use are in
//! [`property`]; `docs/conventions.md` explains every frame and sign.

use std::path::{Path, PathBuf};

use super::property;
use super::propulsion::{ENGINE_FILE, THRUSTER_FILE, engine_xml, propulsion, throttle_channel, thruster_xml};
use super::xml::{Xml, num};
use crate::control::actuator::Actuators;
use crate::model::{AircraftModel, Coef, RIGID_COLUMNS, SURFACES};

/// Exact unit conversions (international foot and pound). JSBSim's own `unit=` table is rounded
/// in places (KG*M2 to SLUG*FT2 by 1.35594, 0.009 % off), so inertias are converted here.
use crate::units;

/// Largest pilot deflections (not in the paper, which gives none): full stick or pedal.
pub const ELEVATOR_MAX_DEG: f64 = 20.0;
pub const AILERON_MAX_DEG: f64 = 20.0;
pub const RUDDER_MAX_DEG: f64 = 25.0;

/// The system file (without `.xml`, under `confN/Systems/`) the integrator choices ride on.
const INTEGRATORS_FILE: &str = "flexsim_integrators";

/// JSBSim's integration schemes, numbered as its `simulation/integrator/...` properties take them
/// (FGPropagate's eIntegrateType).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Integrator {
    RectEuler = 1,
    Trapezoidal = 2,
    AdamsBashforth2 = 3,
    AdamsBashforth3 = 4,
    AdamsBashforth4 = 5,
}

/// The integrator of each of JSBSim's four integrated quantities: the one place to change them.
/// JSBSim's defaults (rotational rate Euler, translational rate AB2, rotational position Euler,
/// translational position AB3) are first order through the two Euler steps, so no run could
/// converge at second order in the frame rate towards the reference model. Adams-Bashforth 3
/// everywhere is the prototype's choice; the final one is to be made by measurement.
pub const INTEGRATORS: [(&str, Integrator); 4] = [
    ("simulation/integrator/rate/rotational", Integrator::AdamsBashforth3),
    ("simulation/integrator/rate/translational", Integrator::AdamsBashforth3),
    ("simulation/integrator/position/rotational", Integrator::AdamsBashforth3),
    ("simulation/integrator/position/translational", Integrator::AdamsBashforth3),
];

/// The planet's radius: a sphere large enough to be flat for these flights, as the paper's Eqs
/// 29-34 are. On a sphere, level flight at V is relieved by V^2 / r: 5e-5 m/s^2 at 1e9 m, the
/// weight of a 2 N lift error, which a 20 s replay against the flat-Earth reference shows as
/// centimetres of altitude. A larger radius shrinks the relief, but JSBSim keeps positions as
/// doubles from the planet's centre, and at 1e11 m their round-off makes the altitude random-walk
/// by about 1 mm in 20 s at 480 Hz. At 1e10 m, with the relief folded into GM ([`planet_gm_ft3_s2`]),
/// the replay's V and h errors stayed at 2e-5 of their excursion at every frame rate.
pub const PLANET_RADIUS_M: f64 = 1.0e10;
/// The initial-condition file (without `.xml`), for `JSBSim --initfile` and `fdm.load_ic`.
pub const CRUISE_IC: &str = "cruise";

/// The heading of the cruise initial condition (north).
pub const CRUISE_HEADING_DEG: f64 = 0.0;

/// One generated file: its path under the JSBSim root (the repository root) and its text.
#[derive(Debug, Clone, PartialEq)]
pub struct AircraftFile {
    pub relative_path: PathBuf,
    pub text: String,
}

/// Every file of one configuration.
pub fn generate(model: &AircraftModel, actuators: &Actuators) -> Vec<AircraftFile> {
    let dir = PathBuf::from("aircraft").join(&model.name);
    let main = AircraftFile {
        relative_path: dir.join(format!("{}.xml", model.name)),
        text: aircraft_xml(model, actuators, None),
    };
    std::iter::once(main).chain(beside_the_aircraft(model, &dir)).collect()
}

/// The files beside an aircraft's own, the same for the real-time variant: engine, thruster,
/// initial condition and integrator system.
pub(super) fn beside_the_aircraft(model: &AircraftModel, dir: &Path) -> Vec<AircraftFile> {
    let engines = dir.join("Engines");
    vec![
        AircraftFile { relative_path: engines.join(format!("{ENGINE_FILE}.xml")), text: engine_xml(model) },
        AircraftFile { relative_path: engines.join(format!("{THRUSTER_FILE}.xml")), text: thruster_xml(model) },
        AircraftFile { relative_path: dir.join(format!("{CRUISE_IC}.xml")), text: cruise_xml(model) },
        AircraftFile {
            relative_path: dir.join("Systems").join(format!("{INTEGRATORS_FILE}.xml")),
            text: integrators_system_xml(model),
        },
    ]
}

/// What the real-time variant changes: its name, and what it writes at the end (the exchange).
pub(super) type Variant<'a> = (&'a str, &'a dyn Fn(&mut Xml));

/// The aircraft; with `realtime`, the real-time variant, identical but for its name, the
/// description and the exchange at the end.
pub(super) fn aircraft_xml(m: &AircraftModel, actuators: &Actuators, realtime: Option<Variant>) -> String {
    let mut x = Xml::new(m);
    let name = match realtime {
        Some((name, _)) => name.to_string(),
        None => m.name.clone(),
    };
    x.open("fdm_config", &[("name", &name), ("version", "2.0"), ("release", "PRODUCTION")]);
    fileheader(&mut x, m, realtime.is_some());
    planet(&mut x, m);
    metrics(&mut x, m);
    mass_balance(&mut x, m);
    // JSBSim requires the section; the paper's aircraft only flies (no gear).
    x.open("ground_reactions", &[]);
    if realtime.is_some() {
        structural_contact(&mut x, m);
    } else {
        x.comment("None: the paper models the aircraft in flight only.");
    }
    x.close("ground_reactions");
    propulsion(&mut x, m);
    external_reactions(&mut x, m);
    integrators(&mut x);
    flight_control(&mut x, m, actuators);
    aerodynamics(&mut x, m);
    if let Some((_, exchange)) = realtime {
        exchange(&mut x);
    }
    x.close("fdm_config");
    x.text
}

/// FlightGear halts a JSBSim aircraft without a contact point ("num gear units = 0"): one
/// structural point well below the fuselage, which touches nothing in flight.
fn structural_contact(x: &mut Xml, m: &AircraftModel) {
    let g = &m.geometry;
    let below = -(g.fuselage_radius_m + STRUCTURE_CLEARANCE_M);
    x.comment(&format!(
        "Not from the paper: FlightGear refuses an aircraft without a contact point. One structural point {}m \
         below the fuselage axis, under the cg; it touches nothing in flight.",
        -below
    ));
    x.open("contact", &[("type", "STRUCTURE"), ("name", "belly")]);
    x.open("location", &[("unit", "M")]);
    x.leaf("x", &[], &m.mass.xcg_m.to_string());
    x.leaf("y", &[], "0");
    x.leaf("z", &[], &below.to_string());
    x.close("location");
    x.leaf("static_friction", &[], "0.8");
    x.leaf("dynamic_friction", &[], "0.5");
    // Stiff enough to hold the aircraft's weight within centimetres, damped, should it ever land.
    let weight_lbf = m.mass.mass_kg * crate::atmosphere::G0_M_S2 / crate::units::N_PER_LBF;
    x.leaf("spring_coeff", &[("unit", "LBS/FT")], &format!("{:.0}", weight_lbf * 10.0));
    x.leaf("damping_coeff", &[("unit", "LBS/FT/SEC")], &format!("{:.0}", weight_lbf));
    x.close("contact");
}

/// How far below the fuselage's skin the structural contact sits (m).
const STRUCTURE_CLEARANCE_M: f64 = 2.5;

fn fileheader(x: &mut Xml, m: &AircraftModel, native: bool) {
    x.open("fileheader", &[]);
    x.leaf("author", &[], "flexsim gen-aircraft");
    let how = if native {
        "set every frame through JSBSim's own sockets by `flexsim serve-native` (the real-time variant)"
    } else {
        "set every frame by the flexsim bridge"
    };
    x.leaf(
        "description",
        &[],
        &format!(
            "{}: the rigid part of the conceptual flexible medium civil jet of da Silva, Paglione and Yoneyama \
         (rigid aerodynamics of Eq 65, Tables 1, 4, 5, 6, 8; thrust as derived in docs/thrust.md). The flexible \
         increments dL, dY, dRoll, dM, dN enter through external_reactions, {how}.",
            m.name
        ),
    );
    x.empty(
        "reference",
        &[
            ("refID", "daSilva"),
            ("author", "A. L. da Silva, P. Paglione, T. Yoneyama"),
            ("title", "Conceptual Flexible Aircraft Model for Modeling, Analysis and Control Studies (AIAA)"),
            ("date", "2010"),
        ],
    );
    x.close("fileheader");
}

/// The cg in the structural frame (Table 6: origin at the nose, x aft, z up; y = 0), metres.
fn cg_m(m: &AircraftModel) -> [f64; 3] {
    [m.mass.xcg_m, 0.0, m.mass.zcg_m]
}

fn metrics(x: &mut Xml, m: &AircraftModel) {
    let g = &m.geometry;
    x.open("metrics", &[]);
    x.comment("Table 1; chord is the mean aerodynamic chord cw. AERORP at the cg: Eq 65's moments are about the cg.");
    x.num("wingarea", Some("M2"), g.sw_m2);
    x.num("wingspan", Some("M"), g.bw_m);
    x.num("chord", Some("M"), g.cw_m);
    x.num("htailarea", Some("M2"), g.sh_m2);
    x.num("htailarm", Some("M"), g.ht_arm_m);
    x.num("vtailarea", Some("M2"), g.sv_m2);
    x.num("vtailarm", Some("M"), g.vt_arm_m);
    x.triplet("location", &[("name", "AERORP"), ("unit", "M")], cg_m(m));
    x.close("metrics");
}

fn mass_balance(x: &mut Xml, m: &AircraftModel) {
    let k = &m.mass;
    let slug_ft2 = |v: f64| v / units::KG_M2_PER_SLUG_FT2;
    // negated_crossproduct_inertia="false": ixz is the integral of x z dm, the paper's Stevens-Lewis
    // sign, so the printed value goes in unchanged (with JSBSim's default "true" it would be negated).
    x.open("mass_balance", &[("negated_crossproduct_inertia", "false")]);
    x.comment(&format!(
        "Table 8 in kg m^2: Ixx {}, Iyy {}, Izz {}, Ixz {} (integral of x z dm); written in SLUG*FT2, converted \
         exactly, because JSBSim's KG*M2 factor is rounded. Constant mass: no fuel, no point masses.",
        num(k.ixx_kg_m2),
        num(k.iyy_kg_m2),
        num(k.izz_kg_m2),
        num(k.ixz_kg_m2)
    ));
    x.num("ixx", Some("SLUG*FT2"), slug_ft2(k.ixx_kg_m2));
    x.num("iyy", Some("SLUG*FT2"), slug_ft2(k.iyy_kg_m2));
    x.num("izz", Some("SLUG*FT2"), slug_ft2(k.izz_kg_m2));
    x.num("ixy", Some("SLUG*FT2"), 0.0);
    x.num("ixz", Some("SLUG*FT2"), slug_ft2(k.ixz_kg_m2));
    x.num("iyz", Some("SLUG*FT2"), 0.0);
    x.num("emptywt", Some("KG"), k.mass_kg);
    x.comment("Table 6, structural frame: origin at the nose, x aft, y right, z up.");
    x.triplet("location", &[("name", "CG"), ("unit", "M")], cg_m(m));
    x.close("mass_balance");
}

fn external_reactions(x: &mut Xml, m: &AircraftModel) {
    x.open("external_reactions", &[]);
    x.comment(
        "The flexible increments of Eqs 52-56, magnitudes set every frame by the bridge. Forces at the cg in the \
         WIND frame (x along the airspeed, y right, z down): lift up is (0,0,-1). Moments about the body axes.",
    );
    let forces = [("flex-lift", [0.0, 0.0, -1.0]), ("flex-side", [0.0, 1.0, 0.0])];
    for (name, direction) in forces {
        x.open("force", &[("name", name), ("frame", "WIND")]);
        x.triplet("location", &[("unit", "M")], cg_m(m));
        x.triplet("direction", &[], direction);
        x.close("force");
    }
    let moments = [("flex-roll", [1.0, 0.0, 0.0]), ("flex-pitch", [0.0, 1.0, 0.0]), ("flex-yaw", [0.0, 0.0, 1.0])];
    for (name, direction) in moments {
        x.open("moment", &[("name", name), ("frame", "BODY")]);
        x.triplet("direction", &[], direction);
        x.close("moment");
    }
    x.close("external_reactions");
}

/// One pilot channel: the normalized commands summed and clipped to +-1, then scaled to radians.
struct PilotChannel {
    name: &'static str,
    commands: [&'static str; 2],
    sum: &'static str,
    pilot_rad: &'static str,
    gain_rad: f64,
    why: &'static str,
    surfaces: &'static [&'static str],
}

const PILOT_CHANNELS: [PilotChannel; 3] = [
    PilotChannel {
        name: "Pitch",
        commands: ["fcs/elevator-cmd-norm", "fcs/pitch-trim-cmd-norm"],
        sum: "fcs/pitch-pilot-norm",
        pilot_rad: "fcs/elevator-pilot-rad",
        gain_rad: ELEVATOR_MAX_DEG * std::f64::consts::PI / 180.0,
        why: "JSBSim's positive elevator command is trailing edge down, nose down; so is the paper's positive \
              dei, deo (Cm_dei < 0). Both elevators move together, as in the paper's trim.",
        surfaces: &["dei", "deo"],
    },
    PilotChannel {
        name: "Roll",
        commands: ["fcs/aileron-cmd-norm", "fcs/roll-trim-cmd-norm"],
        sum: "fcs/roll-pilot-norm",
        pilot_rad: "fcs/aileron-pilot-rad",
        gain_rad: -AILERON_MAX_DEG * std::f64::consts::PI / 180.0,
        why: "JSBSim's positive aileron command rolls right; the paper's positive daai, daao (right-hand rule \
              about a hinge line pointing right: right aileron trailing edge down) roll left (Cl_daai < 0).",
        surfaces: &["daai", "daao"],
    },
    PilotChannel {
        name: "Yaw",
        commands: ["fcs/rudder-cmd-norm", "fcs/yaw-trim-cmd-norm"],
        sum: "fcs/yaw-pilot-norm",
        pilot_rad: "fcs/rudder-pilot-rad",
        gain_rad: -RUDDER_MAX_DEG * std::f64::consts::PI / 180.0,
        why: "JSBSim's positive rudder command is trailing edge left, nose left (FlightGear passes minus its \
              right-pedal-positive rudder); the paper's positive drl, dru (right-hand rule about a hinge line \
              pointing up) are trailing edge right, nose right (Cn_drl > 0).",
        surfaces: &["drl", "dru"],
    },
];

fn flight_control(x: &mut Xml, m: &AircraftModel, actuators: &Actuators) {
    x.open("flight_control", &[("name", &format!("{} surfaces", m.name))]);
    x.comment(
        "Every surface s of Table 5 is fcs/s-rad (radians, the paper's sign) = pilot contribution + fcs/s-act-rad, \
         the actuator's output for the direct, additive command fcs/s-cmd-rad (default 0, what a control law writes: \
         docs/control.md). The pilot path has no actuator and the sum no clipping: the paper models none. A zero \
         command leaves every actuator's output exactly zero.",
    );
    for s in SURFACES {
        x.leaf("property", &[("value", "0")], &property::surface_cmd_rad(s));
    }
    x.open("channel", &[("name", "Control-law actuators")]);
    x.comment(
        "aircraft/actuators.toml: a first-order lag (JSBSim's bilinear form, the one the design model holds), then \
         the rate limit, then the position limit.",
    );
    for (s, a) in SURFACES.iter().zip(&actuators.0) {
        x.open("actuator", &[("name", &property::surface_act_rad(s))]);
        x.leaf("input", &[], &property::surface_cmd_rad(s));
        x.num("lag", None, a.lag_rad_s);
        x.num("rate_limit", None, a.rate_limit_deg_s.to_radians());
        x.open("clipto", &[]);
        x.num("min", None, -a.limit_deg.to_radians());
        x.num("max", None, a.limit_deg.to_radians());
        x.close("clipto");
        x.close("actuator");
    }
    x.close("channel");
    for c in &PILOT_CHANNELS {
        x.open("channel", &[("name", c.name)]);
        x.open("summer", &[("name", c.sum)]);
        for cmd in c.commands {
            x.leaf("input", &[], cmd);
        }
        x.open("clipto", &[]);
        x.num("min", None, -1.0);
        x.num("max", None, 1.0);
        x.close("clipto");
        x.close("summer");
        x.comment(c.why);
        x.open("pure_gain", &[("name", c.pilot_rad)]);
        x.leaf("input", &[], c.sum);
        x.num("gain", None, c.gain_rad);
        x.close("pure_gain");
        for s in c.surfaces {
            surface_sum(x, s, Some(c.pilot_rad));
        }
        x.close("channel");
    }
    x.open("channel", &[("name", "Symmetric ailerons")]);
    x.comment("dasi, daso have no pilot command (neutral in the paper's trim): direct command only.");
    for s in ["dasi", "daso"] {
        surface_sum(x, s, None);
    }
    x.close("channel");
    throttle_channel(x, m);
    acceleration_history(x);
    x.close("flight_control");
}

/// The body axes of JSBSim's `accelerations/<axis>dot-ft_sec2` and `velocities/<axis>-aero-fps`.
const BODY_AXES: [&str; 3] = ["u", "v", "w"];

/// In the flight controls because systems run after the accelerations of the frame before and
/// before the aerodynamics: each frame km2 takes km1's a(k-2) before km1 takes a(k-1), and the
/// aerodynamics extrapolate from both.
fn acceleration_history(x: &mut Xml) {
    x.open("channel", &[("name", "Acceleration history")]);
    x.comment(
        "The body accelerations of the two frames before this one, for alpha_dot and beta_dot extrapolated to this \
         frame (see the aerodynamics). In this order: km2 takes a(k-2) from km1 before km1 takes a(k-1).",
    );
    for a in BODY_AXES {
        let accel = format!("accelerations/{a}dot-ft_sec2");
        let (km1, km2) = (property::body_accel_history_ft_s2(a, 1), property::body_accel_history_ft_s2(a, 2));
        for (to, from) in [(&km2, &km1), (&km1, &accel)] {
            x.open("pure_gain", &[("name", to)]);
            x.leaf("input", &[], from);
            x.num("gain", None, 1.0);
            x.close("pure_gain");
        }
    }
    x.close("channel");
}

/// The integrator choices ([`INTEGRATORS`]) as properties of a `<system file=...>` element:
/// JSBSim loads the file, then sets the element's own properties with override (FGModel::Upload),
/// which is what a property JSBSim has already tied needs; a `<property value=...>` declared in
/// `<flight_control>` keeps the tied value (and warns).
fn integrators(x: &mut Xml) {
    x.comment(
        "JSBSim's integrators (1 Euler, 3 Adams-Bashforth 2, 4 AB3, 5 AB4): its defaults integrate the rotational \
         rate and position by Euler steps, first order in the frame rate, where every state should converge at \
         second order towards the reference model. Set here because the properties of a system element read from \
         a file override tied properties; the file itself is empty.",
    );
    x.open("system", &[("file", INTEGRATORS_FILE)]);
    for (name, integrator) in INTEGRATORS {
        x.leaf("property", &[("value", &(integrator as u8).to_string())], name);
    }
    x.close("system");
}

/// `confN/Systems/flexsim_integrators.xml`: an empty system, the carrier of [`integrators`].
fn integrators_system_xml(m: &AircraftModel) -> String {
    let mut x = Xml::new(m);
    x.comment(
        "Empty: the aircraft's <system file=\"flexsim_integrators\"> element carries the integrator choices, \
        which JSBSim applies over this file's with override.",
    );
    x.open("system", &[("name", "flexsim integrators")]);
    x.close("system");
    x.text
}

fn surface_sum(x: &mut Xml, surface: &str, pilot: Option<&str>) {
    x.open("summer", &[("name", &property::surface_rad(surface))]);
    if let Some(p) = pilot {
        x.leaf("input", &[], p);
    }
    x.leaf("input", &[], &property::surface_act_rad(surface));
    x.close("summer");
}

/// What multiplies a Table 4/5 derivative in Eq 65, as JSBSim properties.
fn variable(column: &str) -> Vec<String> {
    let v: &[&str] = match column {
        "0" => &[],
        "alpha" => &["aero/alpha-rad"],
        "alpha_dot" => &["aero/ci2vel", property::ALPHA_DOT_RAD_SEC],
        "beta" => &["aero/beta-rad"],
        "beta_dot" => &["aero/bi2vel", property::BETA_DOT_RAD_SEC],
        "p" => &["aero/bi2vel", "velocities/p-aero-rad_sec"],
        "q" => &["aero/ci2vel", "velocities/q-aero-rad_sec"],
        "r" => &["aero/bi2vel", "velocities/r-aero-rad_sec"],
        surface => return vec![property::surface_rad(surface)],
    };
    v.iter().map(|s| s.to_string()).collect()
}

/// The JSBSim axis of each row of Tables 4/5, its reference length, and the coefficient's name.
/// LIFT is up and DRAG aft in the wind frame, SIDE along the wind y axis (right): the paper's L,
/// D, Y; the moments are about the body axes through the cg (AERORP = CG).
const AXES: [(&str, Coef, Option<&str>, &str); 6] = [
    ("DRAG", Coef::CD, None, "CD"),
    ("SIDE", Coef::CY, None, "CY"),
    ("LIFT", Coef::CL, None, "CL"),
    ("ROLL", Coef::Cl, Some("metrics/bw-ft"), "Cl"),
    ("PITCH", Coef::Cm, Some("metrics/cbarw-ft"), "Cm"),
    ("YAW", Coef::Cn, Some("metrics/bw-ft"), "Cn"),
];

fn aerodynamics(x: &mut Xml, m: &AircraftModel) {
    x.open("aerodynamics", &[]);
    x.comment(
        "Eq 65 with Tables 4 and 5: each nonzero derivative is one function, qbar Sw [bw or cw] C_x x, with \
         the paper's normalizations (cw/2V for alpha_dot and q, bw/2V for beta_dot, p and r). Zero entries are \
         left out. Angles in radians, surfaces as fcs/s-rad.",
    );
    flow_angle_rates(x);
    for (axis, row, length, coef) in AXES {
        x.open("axis", &[("name", axis)]);
        for (j, column) in RIGID_COLUMNS.iter().enumerate() {
            let value = m.rigid[(row as usize, j)];
            if value == 0.0 {
                continue;
            }
            let name = if *column == "0" {
                format!("aero/coefficient/{coef}0")
            } else {
                format!("aero/coefficient/{coef}_{column}")
            };
            x.open("function", &[("name", &name)]);
            x.leaf(
                "description",
                &[],
                &format!("{coef} {column} = {} (Table {})", num(value), if j < 8 { 4 } else { 5 }),
            );
            x.open("product", &[]);
            x.leaf("property", &[], "aero/qbar-area");
            if let Some(l) = length {
                x.leaf("property", &[], l);
            }
            for p in variable(column) {
                x.leaf("property", &[], &p);
            }
            x.num("value", None, value);
            x.close("product");
            x.close("function");
        }
        x.close("axis");
    }
    x.close("aerodynamics");
}

/// alpha_dot and beta_dot of this frame ([`property::ALPHA_DOT_RAD_SEC`]): FGAuxiliary's
/// formulas, and its guards (zero below u^2 + w^2 = 1e-6 ft^2/s^2), at this frame's velocities,
/// with the accelerations extrapolated from the two frames before. Functions at the
/// aerodynamics' top level run before its axes, in the order written.
fn flow_angle_rates(x: &mut Xml) {
    let (u, v, w, vt) =
        ("velocities/u-aero-fps", "velocities/v-aero-fps", "velocities/w-aero-fps", "velocities/vt-fps");
    let ex = property::body_accel_extrapolated_ft_s2;
    x.comment(
        "alpha_dot and beta_dot for Eq 65 from this frame's velocities and the body accelerations extrapolated to \
         this frame, 2 a(k-1) - a(k-2). JSBSim's own aero/alphadot-rad_sec and betadot use a(k-1) (its accelerations \
         come last in a frame), one frame stale: first order in the frame rate.",
    );
    for a in BODY_AXES {
        x.open("function", &[("name", &ex(a))]);
        x.open("difference", &[]);
        x.open("product", &[]);
        x.num("value", None, 2.0);
        x.leaf("property", &[], &format!("accelerations/{a}dot-ft_sec2"));
        x.close("product");
        x.leaf("property", &[], &property::body_accel_history_ft_s2(a, 2));
        x.close("difference");
        x.close("function");
    }
    // (u wdot - w udot) / (u^2 + w^2)
    x.open("function", &[("name", property::ALPHA_DOT_RAD_SEC)]);
    x.open("ifthen", &[]);
    uw_squared_at_least_threshold(x, u, w);
    x.open("quotient", &[]);
    x.open("difference", &[]);
    product(x, &[u, &ex("w")]);
    product(x, &[w, &ex("u")]);
    x.close("difference");
    sum_of_squares(x, u, w);
    x.close("quotient");
    x.num("value", None, 0.0);
    x.close("ifthen");
    x.close("function");
    // (u udot + v vdot + w wdot) / Vt
    x.open("function", &[("name", property::VT_DOT_FT_S2)]);
    x.open("ifthen", &[]);
    x.open("gt", &[]);
    x.leaf("property", &[], vt);
    x.num("value", None, AUX_MIN_VT_FPS);
    x.close("gt");
    x.open("quotient", &[]);
    x.open("sum", &[]);
    for (velocity, a) in [u, v, w].into_iter().zip(BODY_AXES) {
        product(x, &[velocity, &ex(a)]);
    }
    x.close("sum");
    x.leaf("property", &[], vt);
    x.close("quotient");
    x.num("value", None, 0.0);
    x.close("ifthen");
    x.close("function");
    // (vdot Vt - v Vt_dot) / (Vt sqrt(u^2 + w^2))
    x.open("function", &[("name", property::BETA_DOT_RAD_SEC)]);
    x.open("ifthen", &[]);
    uw_squared_at_least_threshold(x, u, w);
    x.open("quotient", &[]);
    x.open("difference", &[]);
    product(x, &[&ex("v"), vt]);
    product(x, &[v, property::VT_DOT_FT_S2]);
    x.close("difference");
    x.open("product", &[]);
    x.leaf("property", &[], vt);
    x.open("sqrt", &[]);
    sum_of_squares(x, u, w);
    x.close("sqrt");
    x.close("product");
    x.close("quotient");
    x.num("value", None, 0.0);
    x.close("ifthen");
    x.close("function");
}

/// FGAuxiliary's guards: alpha_dot and beta_dot are 0 unless u^2 + w^2 >= 1e-6 ft^2/s^2, Vt_dot
/// unless Vt > 0.001 ft/s (on the ground, at rest, no division by zero).
const AUX_MIN_UW2_FT2_S2: f64 = 1e-6;
const AUX_MIN_VT_FPS: f64 = 0.001;

fn uw_squared_at_least_threshold(x: &mut Xml, u: &str, w: &str) {
    x.open("ge", &[]);
    sum_of_squares(x, u, w);
    x.num("value", None, AUX_MIN_UW2_FT2_S2);
    x.close("ge");
}

fn sum_of_squares(x: &mut Xml, a: &str, b: &str) {
    x.open("sum", &[]);
    product(x, &[a, a]);
    product(x, &[b, b]);
    x.close("sum");
}

fn product(x: &mut Xml, properties: &[&str]) {
    x.open("product", &[]);
    for p in properties {
        x.leaf("property", &[], p);
    }
    x.close("product");
}

/// The paper's Earth: flat, not rotating, gravity g0 = 9.80665 m/s^2. JSBSim's default (WGS84,
/// rotating) moves the trim alpha by up to 0.04 deg with latitude and heading (gravity 0.3 % to
/// 0.6 % weaker, Coriolis 2 Omega V = 0.033 m/s^2), more than the paper's tables allow.
fn planet(x: &mut Xml, m: &AircraftModel) {
    let r_ft = PLANET_RADIUS_M / units::M_PER_FT;
    x.comment(&format!(
        "The paper's Earth: flat (a sphere of {PLANET_RADIUS_M:e} m radius), not rotating. GM = (g0 + V0^2 / r0) r0^2 \
            with \
         g0 = {g0} m/s^2, V0 = {v} m/s and r0 the radius plus the cruise altitude: gravity less the centripetal relief \
         V0^2 / r0 of level flight over the sphere is g0 at the paper's condition, as on the flat Earth. A larger \
         radius \
         would shrink the relief, but the round-off of JSBSim's positions (doubles from the centre) would make the \
         altitude random-walk.",
        g0 = num(crate::atmosphere::G0_M_S2),
        v = num(m.flight.speed_m_s)
    ));
    x.open("planet", &[("name", "flexsim flat Earth")]);
    x.num("semimajor_axis", Some("FT"), r_ft);
    x.num("semiminor_axis", Some("FT"), r_ft);
    x.num("rotation_rate", Some("RAD/SEC"), 0.0);
    x.num("GM", Some("FT3/SEC2"), planet_gm_ft3_s2(m));
    x.num("J2", None, 0.0);
    x.close("planet");
}

/// GM (ft^3/s^2) such that gravity less the centripetal relief of level flight at the paper's
/// speed is g0 at the cruise altitude: GM = (g0 + V0^2 / r0) r0^2, r0 = R + h0 (geometric). The
/// reference model flies a flat Earth with g0; JSBSim's sphere relieves level flight by V^2 / r,
/// and folding that into GM at the cruise condition leaves only its change with V, 2 V0 dV / r0
/// (4.5e-8 m/s^2 per m/s at 1e10 m), and with h, which a manoeuvre of a few m/s does not see.
pub fn planet_gm_ft3_s2(m: &AircraftModel) -> f64 {
    let h_m = crate::atmosphere::geometric_from_geopotential_m(m.flight.altitude_m);
    let r0_ft = (PLANET_RADIUS_M + h_m) / units::M_PER_FT;
    let g_ft_s2 = crate::atmosphere::G0_M_S2 / units::M_PER_FT;
    let v_ft_s = m.flight.speed_m_s / units::M_PER_FT;
    (g_ft_s2 + v_ft_s * v_ft_s / r0_ft) * r0_ft * r0_ft
}

fn cruise_xml(m: &AircraftModel) -> String {
    let mut x = Xml::new(m);
    let f = &m.flight;
    let h_m = crate::atmosphere::geometric_from_geopotential_m(f.altitude_m);
    x.comment(&format!(
        "The paper's flight condition: V = {} m/s at geopotential altitude {} m, i.e. {} m geometric in JSBSim's \
         atmosphere; straight and level, heading north, full trim requested (the bridge makes it the coupled \
         trim). On the aircraft's flat, non-rotating planet the place does not matter.",
        num(f.speed_m_s),
        num(f.altitude_m),
        num(h_m)
    ));
    x.open("initialize", &[("name", CRUISE_IC)]);
    x.num("latitude", Some("DEG"), 0.0);
    x.num("longitude", Some("DEG"), 0.0);
    x.num("altitudeMSL", Some("FT"), h_m / units::M_PER_FT);
    x.num("vt", Some("FT/SEC"), f.speed_m_s / units::M_PER_FT);
    x.num("gamma", Some("DEG"), 0.0);
    x.num("psi", Some("DEG"), CRUISE_HEADING_DEG);
    x.num("phi", Some("DEG"), 0.0);
    x.num("beta", Some("DEG"), 0.0);
    // "full" is do_simple_trim = 1; an initfile's "1" would mean the ground trim.
    x.leaf("trim", &[], "full");
    x.close("initialize");
    x.text
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_papers_altitude_is_32860_ft_in_jsbsims_atmosphere() {
        let h_ft = crate::atmosphere::geometric_from_geopotential_m(10_000.0) / units::M_PER_FT;
        assert!((h_ft - 32_860.09).abs() < 0.01, "{h_ft}");
    }
}
