//! The real-time variant `aircraft/confN-rt/`: the aircraft of [`super::aircraft`] with JSBSim's
//! own sockets at its end (the exchange of [`super::exchange`], served by `flexsim serve-native`).
//! Pure: a model in, files out.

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
/// condition and integrator system (the same as confN's). FlightGear's files beside them come
/// from `crate::flightgear`.
pub fn generate_native(model: &AircraftModel, actuators: &Actuators, sockets: &NativeSockets) -> Vec<AircraftFile> {
    let name = native_name(model);
    let dir = PathBuf::from("aircraft").join(&name);
    let main = AircraftFile {
        relative_path: dir.join(format!("{name}.xml")),
        text: aircraft_xml(model, actuators, Some((&name, &|x: &mut Xml| native_exchange(x, model, sockets)))),
    };
    std::iter::once(main).chain(beside_the_aircraft(model, &dir)).collect()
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

/// The wing tips' upward deflections for FlightGear's model: the paper normalizes every mode so
/// that eta_i = 1 is a largest displacement of 1 m (its Table 10 eta_1 is the first mode's
/// "maximum deflection" it quotes), and its trim's eta_1 < 0 lifts the wing, so the right tip
/// rises by -(eta_S + eta_A) and the left by -(eta_S - eta_A), S and A the first bending modes
/// (the anti-symmetric sign is a convention: the paper gives no mode shapes).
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
