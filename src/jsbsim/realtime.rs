//! The real-time variant `aircraft/confN-rt/`: the aircraft of [`super::aircraft`] with JSBSim's
//! own sockets at its end (the exchange of [`super::exchange`], served by `flexsim serve-native`),
//! and a FlightGear `-set.xml`. Pure: a model in, files out.

use std::path::PathBuf;

use super::aircraft::{AircraftFile, aircraft_xml, beside_the_aircraft};
use super::exchange;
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
            listener_host: "127.0.0.1".into(),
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
    std::iter::once(main).chain(beside_the_aircraft(model, &dir)).chain([set]).collect()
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

/// A minimal FlightGear aircraft: the flight model is JSBSim's, from `confN-rt.xml` beside it.
/// No 3D model or panel: FlightGear shows the property browser and HUD.
fn flightgear_set_xml(m: &AircraftModel, s: &NativeSockets) -> String {
    let mut x = Xml::new(m);
    let name = native_name(m);
    x.open("PropertyList", &[]);
    x.open("sim", &[]);
    x.leaf(
        "description",
        &[],
        &format!(
            "{}: the flexible aircraft of da Silva, Paglione and Yoneyama; run `flexsim serve-native --conf {}` \
         (state lines to {}:{}, loads to port {})",
            name, m.name, s.listener_host, s.state_port, s.loads_port
        ),
    );
    x.leaf("author", &[], "flexsim gen-aircraft");
    x.leaf("flight-model", &[], "jsb");
    x.leaf("aero", &[], &name);
    x.close("sim");
    x.close("PropertyList");
    x.text
}
