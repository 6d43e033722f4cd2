//! The real-time variant `aircraft/confN-rt/`: the aircraft of [`super::aircraft`] with JSBSim's
//! own sockets at its end (the exchange of [`super::exchange`], served by `flexsim serve-native`),
//! and a FlightGear `-set.xml`. Pure: a model in, files out.

use std::path::PathBuf;

use super::aircraft::{AircraftFile, aircraft_xml, beside_the_aircraft};
use super::exchange;
use super::property;
use super::xml::Xml;
use crate::control::actuator::Actuators;
use crate::model::AircraftModel;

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
        NativeSockets {
            listener_host: "localhost".into(),
            state_port: exchange::DEFAULT_STATE_PORT,
            loads_port: exchange::DEFAULT_LOADS_PORT,
        }
    }
}

/// The real-time variant's name, `confN-rt`: JSBSim and FlightGear load it by this name.
pub fn native_name(model: &AircraftModel) -> String {
    format!("{}-rt", model.name)
}

/// The real-time variant `aircraft/confN-rt/`: the aircraft with its sockets, its engine, initial
/// condition and integrator system (the same as confN's), and `confN-rt-set.xml` for FlightGear.
pub fn generate_native(model: &AircraftModel, actuators: &Actuators, sockets: &NativeSockets) -> Vec<AircraftFile> {
    let name = native_name(model);
    let dir = PathBuf::from("aircraft").join(&name);
    let main = AircraftFile {
        relative_path: dir.join(format!("{name}.xml")),
        text: aircraft_xml(model, actuators, Some((&name, &|x: &mut Xml| native_exchange(x, model, sockets)))),
    };
    let set =
        AircraftFile { relative_path: dir.join(format!("{name}-set.xml")), text: flightgear_set_xml(model, sockets) };
    let silence = AircraftFile { relative_path: dir.join(SILENCE), text: silence_xml(model) };
    std::iter::once(main).chain(beside_the_aircraft(model, &dir)).chain([set, silence]).collect()
}

/// JSBSim's own sockets in place of the lockstep bridge: the state out every frame, the five
/// loads (and eta, for display) in every frame.
fn native_exchange(x: &mut Xml, m: &AircraftModel, s: &NativeSockets) {
    x.comment(&format!(
        "The real-time exchange with the flexsim listener (`flexsim serve-native`, docs/protocol.md): \
         each frame JSBSim sends \
         its state to {host}:{state} and reads the loads the listener sends to port {loads}. {echo} carries back the \
         host time of the state each applied reply answers; {conf} names the configuration.",
        host = s.listener_host,
        state = s.state_port,
        loads = s.loads_port,
        echo = exchange::LOADS_TIME,
        conf = exchange::CONF_NUMBER
    ));
    x.open("system", &[("name", "flexsim native exchange")]);
    x.leaf("property", &[("value", "-1")], exchange::LOADS_TIME);
    let number = exchange::conf_number(&m.name).unwrap_or(0).to_string();
    x.leaf("property", &[("value", &number)], exchange::CONF_NUMBER);
    for i in 1..=m.n_modes() {
        x.leaf("property", &[("value", "0")], &exchange::eta_property(i));
    }
    wing_tips(x, m);
    x.close("system");
    let rate = exchange::SOCKET_RATE_HZ.to_string();
    let (state_port, loads_port, precision) =
        (s.state_port.to_string(), s.loads_port.to_string(), exchange::STATE_PRECISION.to_string());
    x.comment("Captions are the property names: JSBSim's own labels keep only the last part of a name.");
    x.open(
        "output",
        &[
            ("type", "SOCKET"),
            ("protocol", "UDP"),
            ("name", &s.listener_host),
            ("port", &state_port),
            ("rate", &rate),
            ("precision", &precision),
        ],
    );
    for p in exchange::state_properties() {
        x.leaf("property", &[("caption", p)], p);
    }
    x.close("output");
    x.comment("JSBSim's UDP input (FGUDPInputSocket): one `stamp,value,...` datagram a frame, older stamps dropped.");
    x.open("input", &[("type", "QTJSBSIM"), ("port", &loads_port), ("rate", &rate)]);
    for p in exchange::loads_properties(m.n_modes()) {
        x.leaf("property", &[], &p);
    }
    x.close("input");
}

/// The first symmetric and the first anti-symmetric mode (from 1): the wing's first bending
/// modes, which FlightGear's model shows (docs/flightgear-model.md).
pub fn bending_modes(m: &AircraftModel) -> (usize, usize) {
    let first = |symmetric: bool| m.modes.iter().position(|mode| mode.symmetric == symmetric).map_or(0, |i| i + 1);
    (first(true), first(false))
}

/// The wing tips' upward deflections for FlightGear's model: the paper's modal coordinates are
/// each mode's largest deflection in metres (its Table 10 eta_1 is the first mode's "maximum
/// deflection" it quotes), and its trim's eta_1 < 0 lifts the wing, so the right tip rises by
/// -(eta_S + eta_A) and the left by -(eta_S - eta_A), S and A the first bending modes.
fn wing_tips(x: &mut Xml, m: &AircraftModel) {
    let (s, a) = bending_modes(m);
    x.comment(&format!(
        "For display (FlightGear's wing bending, docs/flightgear-model.md): the tips' upward deflections in metres, \
         from the first symmetric mode (eta-{s}) and the first anti-symmetric one (eta-{a})."
    ));
    x.open("channel", &[("name", "Wing tips for display")]);
    for (name, sign) in [(property::WING_TIP_UP_RIGHT_M, "-1"), (property::WING_TIP_UP_LEFT_M, "1")] {
        x.open("fcs_function", &[("name", name)]);
        x.open("function", &[]);
        x.open("difference", &[]);
        x.open("product", &[]);
        x.leaf("value", &[], sign);
        x.leaf("property", &[], &exchange::eta_property(a));
        x.close("product");
        x.leaf("property", &[], &exchange::eta_property(s));
        x.close("difference");
        x.close("function");
        x.close("fcs_function");
    }
    x.close("channel");
}

/// The FlightGear aircraft: the flight model is JSBSim's, from `confN-rt.xml` beside it, the 3D
/// model `Models/confN-rt.xml` (src/flightgear/), no sound (FlightGear asks for a path, an empty
/// file silences it), the eye in the cockpit.
fn flightgear_set_xml(m: &AircraftModel, s: &NativeSockets) -> String {
    let mut x = Xml::new(m);
    let name = native_name(m);
    x.open("PropertyList", &[]);
    x.open("sim", &[]);
    x.leaf(
        "description",
        &[],
        &format!(
            "{}: the flexible aircraft of da Silva, Paglione and Yoneyama; run `flexsim flightgear --conf {}`, or \
             `flexsim serve-native --conf {}` (state lines to {}:{}, loads to port {}) and FlightGear",
            name, m.name, m.name, s.listener_host, s.state_port, s.loads_port
        ),
    );
    x.leaf("author", &[], "flexsim gen-aircraft");
    x.comment("The FlightGear this aircraft was made for and flown in (Debian's 2020.3.16).");
    x.leaf("minimum-fg-version", &[], MINIMUM_FG_VERSION);
    x.leaf("flight-model", &[], "jsb");
    x.leaf("aero", &[], &name);
    x.open("model", &[]);
    x.leaf("path", &[], &format!("Aircraft/{name}/Models/{name}.xml"));
    x.close("model");
    x.open("sound", &[]);
    x.leaf("path", &[], &format!("Aircraft/{name}/{SILENCE}"));
    x.close("sound");
    x.comment("The pilot's eye: FlightGear's view offsets are x right, y up, z aft of the model's origin (the nose).");
    x.open("view", &[("n", "0")]);
    x.leaf("internal", &[("archive", "y")], "true");
    x.open("config", &[]);
    x.leaf("x-offset-m", &[("archive", "y")], "0");
    x.leaf("y-offset-m", &[("archive", "y")], &format!("{}", 0.5 * m.geometry.fuselage_radius_m));
    x.leaf("z-offset-m", &[("archive", "y")], &format!("{}", 2.0 * m.geometry.fuselage_radius_m));
    x.leaf("pitch-offset-deg", &[], "-5");
    x.close("config");
    x.close("view");
    x.close("sim");
    x.close("PropertyList");
    x.text
}

/// The oldest FlightGear the real-time aircraft is known to fly in.
pub const MINIMUM_FG_VERSION: &str = "2020.3";
/// The empty sound configuration, beside the set file.
const SILENCE: &str = "silence.xml";

fn silence_xml(m: &AircraftModel) -> String {
    let mut x = Xml::new(m);
    x.comment("No sound: the paper's aircraft has no engine noise model, and FlightGear wants a path.");
    x.open("PropertyList", &[]);
    x.close("PropertyList");
    x.text
}
