//! The JSBSim aircraft of one configuration, as text: `confN/confN.xml` (metrics, mass balance,
//! propulsion, the external reactions the bridge drives, the flight controls, the rigid
//! aerodynamics of Eq 65), its engine and thruster under `confN/Engines/`, and the initial
//! condition `confN/cruise.xml` at the paper's flight condition; and the real-time variant
//! `confN-rt/` ([`generate_native`]): the same aircraft, plus JSBSim's own sockets for
//! `flexsim serve --jsbsim-native` and a FlightGear `-set.xml`. Pure: an [`AircraftModel`] in,
//! file names and contents out; `flexsim gen-aircraft` writes them. The property names other
//! programs use are in [`property`]; `docs/conventions.md` explains every frame and sign.

use std::path::PathBuf;

use crate::model::{AircraftModel, Coef, RIGID_COLUMNS, SURFACES};
use crate::native;

/// Exact unit conversions (international foot and pound). JSBSim's own `unit=` table is rounded
/// in places (KG*M2 to SLUG*FT2 by 1.35594, 0.009 % off), so inertias are converted here.
use crate::units;

/// JSBSim property names, with their units, that the bridge and users read and write.
pub mod property {
    /// Lift increment dL (lbf), applied at the cg along minus the wind z axis (up).
    pub const FLEX_LIFT_LBF: &str = "external_reactions/flex-lift/magnitude";
    /// Side-force increment dY (lbf), at the cg along the wind y axis (right).
    pub const FLEX_SIDE_LBF: &str = "external_reactions/flex-side/magnitude";
    /// Rolling-moment increment (lbf ft) about the body x axis.
    pub const FLEX_ROLL_LBFFT: &str = "external_reactions/flex-roll/magnitude-lbsft";
    /// Pitching-moment increment dM (lbf ft) about the body y axis.
    pub const FLEX_PITCH_LBFFT: &str = "external_reactions/flex-pitch/magnitude-lbsft";
    /// Yawing-moment increment dN (lbf ft) about the body z axis.
    pub const FLEX_YAW_LBFFT: &str = "external_reactions/flex-yaw/magnitude-lbsft";
    /// The thrust density lapse `(rho / rho_ref)^n` (dimensionless).
    pub const THRUST_LAPSE: &str = "fcs/thrust-lapse";

    /// The deflection of a surface of Table 5 (rad, the paper's sign): pilot plus direct command.
    pub fn surface_rad(surface: &str) -> String {
        format!("fcs/{surface}-rad")
    }

    /// The direct, additive command of a surface (rad, the paper's sign, default 0).
    pub fn surface_cmd_rad(surface: &str) -> String {
        format!("fcs/{surface}-cmd-rad")
    }
}

/// Largest pilot deflections (not in the paper, which gives none): full stick or pedal.
pub const ELEVATOR_MAX_DEG: f64 = 20.0;
pub const AILERON_MAX_DEG: f64 = 20.0;
pub const RUDDER_MAX_DEG: f64 = 25.0;

/// JSBSim's electric engine delivers `power * throttle` with 745.7 W per hp, and its direct
/// thruster turns 1 hp into 550 lbf (FGElectric.cpp, FGThruster.h): thrust is exactly linear.
const JSBSIM_W_PER_HP: f64 = 745.7;
const JSBSIM_LBF_PER_HP_DIRECT: f64 = 550.0;

const ENGINE_FILE: &str = "flexsim_electric";
const THRUSTER_FILE: &str = "flexsim_direct";
/// The planet's radius: large enough that the Earth is flat for these flights, as in the paper's
/// Eqs 29-34. On a sphere, level flight at V feels a centripetal relief V^2 / R: 5e-5 m/s^2 at
/// 1e9 m, the weight of a 2 N lift error, which a replay of 20 s shows as centimetres of altitude;
/// at 1e11 m it is 5e-7 m/s^2, and positions still resolve to 1e-5 m in JSBSim's doubles.
const PLANET_RADIUS_M: f64 = 1.0e11;
/// The initial-condition file (without `.xml`), for `JSBSim --initfile` and `fdm.load_ic`.
pub const CRUISE_IC: &str = "cruise";

/// One generated file: its path under the JSBSim root (the repository root) and its text.
#[derive(Debug, Clone, PartialEq)]
pub struct AircraftFile {
    pub relative_path: PathBuf,
    pub text: String,
}

/// Every file of one configuration.
pub fn generate(model: &AircraftModel) -> Vec<AircraftFile> {
    let dir = PathBuf::from("aircraft").join(&model.name);
    vec![
        AircraftFile { relative_path: dir.join(format!("{}.xml", model.name)), text: aircraft_xml(model, None) },
        AircraftFile { relative_path: dir.join("Engines").join(format!("{ENGINE_FILE}.xml")), text: engine_xml(model) },
        AircraftFile { relative_path: dir.join("Engines").join(format!("{THRUSTER_FILE}.xml")), text: thruster_xml(model) },
        AircraftFile { relative_path: dir.join(format!("{CRUISE_IC}.xml")), text: cruise_xml(model) },
    ]
}

/// Where the real-time variant's sockets point (docs/protocol.md, "The native JSBSim exchange").
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct NativeSockets {
    /// The address the host sends its state lines to: the listener's (`--listen`) address.
    pub listener_host: String,
    /// The listener's port, the host's `<output>` port.
    pub state_port: u16,
    /// The host's `<input>` port, where the listener replies (`--reply`).
    pub loads_port: u16,
}

impl Default for NativeSockets {
    fn default() -> Self {
        NativeSockets { listener_host: "127.0.0.1".into(), state_port: native::DEFAULT_STATE_PORT, loads_port: native::DEFAULT_LOADS_PORT }
    }
}

/// The real-time variant's name, `confN-rt`: JSBSim and FlightGear load it by this name.
pub fn native_name(model: &AircraftModel) -> String {
    format!("{}-rt", model.name)
}

/// The real-time variant `aircraft/confN-rt/`: the aircraft with its sockets, its engine and
/// initial condition (the same as confN's), and `confN-rt-set.xml` for FlightGear.
pub fn generate_native(model: &AircraftModel, sockets: &NativeSockets) -> Vec<AircraftFile> {
    let name = native_name(model);
    let dir = PathBuf::from("aircraft").join(&name);
    vec![
        AircraftFile { relative_path: dir.join(format!("{name}.xml")), text: aircraft_xml(model, Some(sockets)) },
        AircraftFile { relative_path: dir.join("Engines").join(format!("{ENGINE_FILE}.xml")), text: engine_xml(model) },
        AircraftFile { relative_path: dir.join("Engines").join(format!("{THRUSTER_FILE}.xml")), text: thruster_xml(model) },
        AircraftFile { relative_path: dir.join(format!("{CRUISE_IC}.xml")), text: cruise_xml(model) },
        AircraftFile { relative_path: dir.join(format!("{name}-set.xml")), text: flightgear_set_xml(model, sockets) },
    ]
}

/// The electric power (W) whose direct thruster gives `thrust_n` at full throttle.
pub fn engine_power_w(thrust_n: f64) -> f64 {
    thrust_n / units::N_PER_LBF / JSBSIM_LBF_PER_HP_DIRECT * JSBSIM_W_PER_HP
}

/// A minimal XML writer: indentation, escaping, nothing else.
struct Xml {
    text: String,
    depth: usize,
}

impl Xml {
    fn new(model: &AircraftModel) -> Self {
        // The header comes first, with no XML declaration before it (optional, and a comment
        // may not precede one), so that the first thing anyone sees is not to edit the file.
        let mut x = Xml { text: String::new(), depth: 0 };
        x.comment(&format!(
            "Generated by `flexsim gen-aircraft` from aircraft/{}/flex-model.toml: do not edit. Change the data \
             file (or the generator, src/jsbsim_xml.rs) and run `flexsim gen-aircraft`; a test fails when this \
             file is stale. Frames, signs, units and property names: docs/conventions.md.",
            model.name
        ));
        x
    }

    fn line(&mut self, s: &str) {
        for _ in 0..self.depth {
            self.text.push_str("  ");
        }
        self.text.push_str(s);
        self.text.push('\n');
    }

    fn comment(&mut self, s: &str) {
        // "--" may not appear inside an XML comment.
        self.line(&format!("<!-- {} -->", s.replace("--", "- -")));
    }

    fn open(&mut self, tag: &str, attrs: &[(&str, &str)]) {
        self.line(&format!("<{tag}{}>", attributes(attrs)));
        self.depth += 1;
    }

    fn close(&mut self, tag: &str) {
        self.depth = self.depth.saturating_sub(1);
        self.line(&format!("</{tag}>"));
    }

    fn leaf(&mut self, tag: &str, attrs: &[(&str, &str)], text: &str) {
        self.line(&format!("<{tag}{}>{}</{tag}>", attributes(attrs), escape(text)));
    }

    fn empty(&mut self, tag: &str, attrs: &[(&str, &str)]) {
        self.line(&format!("<{tag}{}/>", attributes(attrs)));
    }

    fn num(&mut self, tag: &str, unit: Option<&str>, v: f64) {
        match unit {
            Some(u) => self.leaf(tag, &[("unit", u)], &num(v)),
            None => self.leaf(tag, &[], &num(v)),
        }
    }

    fn triplet(&mut self, tag: &str, attrs: &[(&str, &str)], v: [f64; 3]) {
        self.open(tag, attrs);
        for (axis, value) in ["x", "y", "z"].iter().zip(v) {
            self.num(axis, None, value);
        }
        self.close(tag);
    }
}

fn attributes(attrs: &[(&str, &str)]) -> String {
    attrs.iter().map(|(k, v)| format!(" {k}=\"{}\"", escape(v))).collect()
}

fn escape(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;").replace('"', "&quot;")
}

/// Shortest text that reads back as the same f64, so the files carry the data exactly.
fn num(v: f64) -> String {
    if v == 0.0 { "0".to_string() } else { format!("{v}") }
}

/// The aircraft; with `sockets`, the real-time variant, identical but for its name, the
/// description and the exchange at the end.
fn aircraft_xml(m: &AircraftModel, sockets: Option<&NativeSockets>) -> String {
    let mut x = Xml::new(m);
    let name = match sockets {
        Some(_) => native_name(m),
        None => m.name.clone(),
    };
    x.open("fdm_config", &[("name", &name), ("version", "2.0"), ("release", "PRODUCTION")]);
    fileheader(&mut x, m, sockets.is_some());
    planet(&mut x, m);
    metrics(&mut x, m);
    mass_balance(&mut x, m);
    // JSBSim requires the section; the paper's aircraft only flies (no gear, no contact points).
    x.open("ground_reactions", &[]);
    x.comment("None: the paper models the aircraft in flight only.");
    x.close("ground_reactions");
    propulsion(&mut x, m);
    external_reactions(&mut x, m);
    flight_control(&mut x, m);
    aerodynamics(&mut x, m);
    if let Some(s) = sockets {
        native_exchange(&mut x, m, s);
    }
    x.close("fdm_config");
    x.text
}

/// JSBSim's own sockets in place of the lockstep bridge: the state out every frame, the five
/// loads (and eta, for display) in every frame.
fn native_exchange(x: &mut Xml, m: &AircraftModel, s: &NativeSockets) {
    x.comment(&format!(
        "The real-time exchange with the flexsim listener (`flexsim serve` in its JSBSim-native mode, docs/protocol.md): \
         each frame JSBSim sends \
         its state to {host}:{state} and reads the loads the listener sends to port {loads}. {echo} carries back the \
         host time of the state each applied reply answers; {conf} names the configuration.",
        host = s.listener_host, state = s.state_port, loads = s.loads_port, echo = native::LOADS_TIME, conf = native::CONF_NUMBER
    ));
    x.open("system", &[("name", "flexsim native exchange")]);
    x.leaf("property", &[("value", "-1")], native::LOADS_TIME);
    let number = native::conf_number(&m.name).unwrap_or(0).to_string();
    x.leaf("property", &[("value", &number)], native::CONF_NUMBER);
    for i in 1..=m.n_modes() {
        x.leaf("property", &[("value", "0")], &native::eta_property(i));
    }
    x.close("system");
    let rate = native::SOCKET_RATE_HZ.to_string();
    let (state_port, loads_port, precision) = (s.state_port.to_string(), s.loads_port.to_string(), native::STATE_PRECISION.to_string());
    x.comment("Captions are the property names: JSBSim's own labels keep only the last part of a name.");
    x.open("output", &[("type", "SOCKET"), ("protocol", "UDP"), ("name", &s.listener_host), ("port", &state_port), ("rate", &rate), ("precision", &precision)]);
    for p in native::state_properties() {
        x.leaf("property", &[("caption", p)], p);
    }
    x.close("output");
    x.comment("JSBSim's UDP input (FGUDPInputSocket): one `stamp,value,...` datagram a frame, older stamps dropped.");
    x.open("input", &[("type", "QTJSBSIM"), ("port", &loads_port), ("rate", &rate)]);
    for p in native::loads_properties(m.n_modes()) {
        x.leaf("property", &[], &p);
    }
    x.close("input");
}

/// A minimal FlightGear aircraft: the flight model is JSBSim's, from `confN-rt.xml` beside it.
/// No 3D model or panel: FlightGear shows the property browser and HUD.
fn flightgear_set_xml(m: &AircraftModel, s: &NativeSockets) -> String {
    let mut x = Xml::new(m);
    let name = native_name(m);
    x.open("PropertyList", &[]);
    x.open("sim", &[]);
    x.leaf("description", &[], &format!(
        "{}: the flexible aircraft of da Silva, Paglione and Yoneyama; run `flexsim serve --jsbsim-native --conf {}` \
         (state lines to {}:{}, loads to port {})",
        name, m.name, s.listener_host, s.state_port, s.loads_port
    ));
    x.leaf("author", &[], "flexsim gen-aircraft");
    x.leaf("flight-model", &[], "jsb");
    x.leaf("aero", &[], &name);
    x.close("sim");
    x.close("PropertyList");
    x.text
}

fn fileheader(x: &mut Xml, m: &AircraftModel, native: bool) {
    x.open("fileheader", &[]);
    x.leaf("author", &[], "flexsim gen-aircraft");
    let how = if native {
        "set every frame through JSBSim's own sockets by `flexsim serve --jsbsim-native` (the real-time variant)"
    } else {
        "set every frame by the flexsim bridge"
    };
    x.leaf("description", &[], &format!(
        "{}: the rigid part of the conceptual flexible medium civil jet of da Silva, Paglione and Yoneyama \
         (rigid aerodynamics of Eq 65, Tables 1, 4, 5, 6, 8; thrust as derived in DESIGN.md). The flexible \
         increments dL, dY, dRoll, dM, dN enter through external_reactions, {how}.",
        m.name
    ));
    x.empty("reference", &[
        ("refID", "daSilva"),
        ("author", "A. L. da Silva, P. Paglione, T. Yoneyama"),
        ("title", "Conceptual Flexible Aircraft Model for Modeling, Analysis and Control Studies (AIAA)"),
        ("date", "2010"),
    ]);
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
        num(k.ixx_kg_m2), num(k.iyy_kg_m2), num(k.izz_kg_m2), num(k.ixz_kg_m2)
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

fn propulsion(x: &mut Xml, m: &AircraftModel) {
    let p = &m.propulsion;
    x.open("propulsion", &[]);
    x.comment(&format!(
        "Not from the paper (DESIGN.md): T = throttle * {} N * (rho / {} kg/m^3)^{} along body x, on the thrust \
         line z = {} m. The electric engine and direct thruster give power-proportional thrust, exactly linear in \
         the throttle position; the Throttle channel below sets that position to throttle-cmd times the density lapse.",
        num(p.max_thrust_n), num(p.rho_ref_kg_m3), num(p.density_exponent), num(p.thrust_line_z_m)
    ));
    x.open("engine", &[("file", ENGINE_FILE)]);
    x.open("thruster", &[("file", THRUSTER_FILE)]);
    x.triplet("location", &[("unit", "M")], [m.mass.xcg_m, 0.0, p.thrust_line_z_m]);
    x.open("orient", &[("unit", "DEG")]);
    for angle in ["roll", "pitch", "yaw"] {
        x.num(angle, None, 0.0);
    }
    x.close("orient");
    x.close("thruster");
    x.close("engine");
    x.close("propulsion");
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

fn flight_control(x: &mut Xml, m: &AircraftModel) {
    x.open("flight_control", &[("name", &format!("{} surfaces", m.name))]);
    x.comment(
        "Every surface s of Table 5 is fcs/s-rad (radians, the paper's sign) = pilot contribution + fcs/s-cmd-rad \
         (a direct, additive command, default 0, for flexible-mode control studies). No actuator dynamics and no \
         clipping of the sum: the paper models none.",
    );
    for s in SURFACES {
        x.leaf("property", &[("value", "0")], &property::surface_cmd_rad(s));
    }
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
    x.close("flight_control");
}

fn surface_sum(x: &mut Xml, surface: &str, pilot: Option<&str>) {
    x.open("summer", &[("name", &property::surface_rad(surface))]);
    if let Some(p) = pilot {
        x.leaf("input", &[], p);
    }
    x.leaf("input", &[], &property::surface_cmd_rad(surface));
    x.close("summer");
}

fn throttle_channel(x: &mut Xml, m: &AircraftModel) {
    let p = &m.propulsion;
    x.open("channel", &[("name", "Throttle")]);
    x.comment(&format!(
        "Thrust lapse (rho / rho_ref)^{} with rho_ref = {} kg/m^3 in slug/ft^3; the engine's throttle position is \
         the command times the lapse, so thrust-lbs = throttle-cmd * Tmax * lapse and JSBSim's trim still moves \
         fcs/throttle-cmd-norm.",
        num(p.density_exponent), num(p.rho_ref_kg_m3)
    ));
    x.open("fcs_function", &[("name", property::THRUST_LAPSE)]);
    x.open("function", &[]);
    x.open("pow", &[]);
    x.open("quotient", &[]);
    x.leaf("property", &[], "atmosphere/rho-slugs_ft3");
    x.num("value", None, p.rho_ref_kg_m3 / units::KG_M3_PER_SLUG_FT3);
    x.close("quotient");
    x.num("value", None, p.density_exponent);
    x.close("pow");
    x.close("function");
    x.close("fcs_function");
    x.open("fcs_function", &[("name", "fcs/throttle-lapsed-norm")]);
    x.open("function", &[]);
    x.open("product", &[]);
    x.leaf("property", &[], "fcs/throttle-cmd-norm[0]");
    x.leaf("property", &[], property::THRUST_LAPSE);
    x.close("product");
    x.close("function");
    x.leaf("output", &[], "fcs/throttle-pos-norm[0]");
    x.close("fcs_function");
    x.close("channel");
}

/// What multiplies a Table 4/5 derivative in Eq 65, as JSBSim properties.
fn variable(column: &str) -> Vec<String> {
    let v: &[&str] = match column {
        "0" => &[],
        "alpha" => &["aero/alpha-rad"],
        "alpha_dot" => &["aero/ci2vel", "aero/alphadot-rad_sec"],
        "beta" => &["aero/beta-rad"],
        "beta_dot" => &["aero/bi2vel", "aero/betadot-rad_sec"],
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
    for (axis, row, length, coef) in AXES {
        x.open("axis", &[("name", axis)]);
        for (j, column) in RIGID_COLUMNS.iter().enumerate() {
            let value = m.rigid[(row as usize, j)];
            if value == 0.0 {
                continue;
            }
            let name = if *column == "0" { format!("aero/coefficient/{coef}0") } else { format!("aero/coefficient/{coef}_{column}") };
            x.open("function", &[("name", &name)]);
            x.leaf("description", &[], &format!("{coef} {column} = {} (Table {})", num(value), if j < 8 { 4 } else { 5 }));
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

fn engine_xml(m: &AircraftModel) -> String {
    let mut x = Xml::new(m);
    let p = &m.propulsion;
    x.comment(&format!(
        "Full-throttle thrust {} N ({} lbf): power = thrust_lbf / 550 * 745.7 W, JSBSim's direct-thruster conversion.",
        num(p.max_thrust_n), num(p.max_thrust_n / units::N_PER_LBF)
    ));
    x.open("electric_engine", &[("name", "flexsim-thrust")]);
    x.num("power", Some("WATTS"), engine_power_w(p.max_thrust_n));
    x.close("electric_engine");
    x.text
}

fn thruster_xml(m: &AircraftModel) -> String {
    let mut x = Xml::new(m);
    x.comment("A direct thruster: thrust (lbf) is the engine's power (ft lbf/s) as a number.");
    x.empty("direct", &[("name", "flexsim-direct")]);
    x.text
}

/// The paper's Earth: flat, not rotating, gravity g0 = 9.80665 m/s^2. JSBSim's default (WGS84,
/// rotating) moves the trim alpha by up to 0.04 deg with latitude and heading (gravity 0.3 % to
/// 0.6 % weaker, Coriolis 2 Omega V = 0.033 m/s^2), more than the paper's tables allow.
fn planet(x: &mut Xml, m: &AircraftModel) {
    let h_m = crate::atmosphere::geometric_from_geopotential_m(m.flight.altitude_m);
    let r_ft = PLANET_RADIUS_M / units::M_PER_FT;
    let g_ft_s2 = crate::atmosphere::G0_M_S2 / units::M_PER_FT;
    let gm = g_ft_s2 * ((PLANET_RADIUS_M + h_m) / units::M_PER_FT).powi(2);
    x.comment(&format!("The paper's Earth: flat (a sphere of {PLANET_RADIUS_M:e} m radius), not rotating, gravity 9.80665 m/s^2 at the cruise altitude."));
    x.open("planet", &[("name", "flexsim flat Earth")]);
    x.num("semimajor_axis", Some("FT"), r_ft);
    x.num("semiminor_axis", Some("FT"), r_ft);
    x.num("rotation_rate", Some("RAD/SEC"), 0.0);
    x.num("GM", Some("FT3/SEC2"), gm);
    x.num("J2", None, 0.0);
    x.close("planet");
}

fn cruise_xml(m: &AircraftModel) -> String {
    let mut x = Xml::new(m);
    let f = &m.flight;
    let h_m = crate::atmosphere::geometric_from_geopotential_m(f.altitude_m);
    x.comment(&format!(
        "The paper's flight condition: V = {} m/s at geopotential altitude {} m, i.e. {} m geometric in JSBSim's \
         atmosphere; straight and level, heading north, full trim requested (the bridge makes it the coupled \
         trim). On the aircraft's flat, non-rotating planet the place does not matter.",
        num(f.speed_m_s), num(f.altitude_m), num(h_m)
    ));
    x.open("initialize", &[("name", CRUISE_IC)]);
    x.num("latitude", Some("DEG"), 0.0);
    x.num("longitude", Some("DEG"), 0.0);
    x.num("altitudeMSL", Some("FT"), h_m / units::M_PER_FT);
    x.num("vt", Some("FT/SEC"), f.speed_m_s / units::M_PER_FT);
    x.num("gamma", Some("DEG"), 0.0);
    x.num("psi", Some("DEG"), 0.0);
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

    #[test]
    fn the_engine_power_gives_the_full_throttle_thrust_back() {
        let lbf = engine_power_w(70_000.0) / JSBSIM_W_PER_HP * JSBSIM_LBF_PER_HP_DIRECT;
        assert!((lbf * units::N_PER_LBF - 70_000.0).abs() < 1e-9);
    }

    #[test]
    fn numbers_read_back_exactly_and_text_is_escaped() {
        for v in [6.29, -0.0465, 1.06e5, 0.3490658503988659, 78181.58782339013] {
            assert_eq!(num(v).parse::<f64>().unwrap(), v);
        }
        assert_eq!(num(-0.0), "0");
        assert_eq!(escape("a < b & \"c\""), "a &lt; b &amp; &quot;c&quot;");
        let mut x = Xml { text: String::new(), depth: 0 };
        x.comment("no -- inside");
        assert_eq!(x.text, "<!-- no - - inside -->\n");
    }
}
