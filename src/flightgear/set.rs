//! FlightGear's own files of the real-time aircraft: `confN-rt-set.xml`, which names the flight
//! model (JSBSim's `confN-rt.xml` beside it), the 3D model and the views, and an empty sound file.

use std::path::PathBuf;

use crate::jsbsim::aircraft::AircraftFile;
use crate::jsbsim::realtime::{NativeSockets, native_name};
use crate::jsbsim::xml::Xml;
use crate::model::AircraftModel;

/// `aircraft/confN-rt/confN-rt-set.xml` and the silence it names.
pub fn set_files(model: &AircraftModel, sockets: &NativeSockets) -> Vec<AircraftFile> {
    let name = native_name(model);
    let dir = PathBuf::from("aircraft").join(&name);
    vec![
        AircraftFile { relative_path: dir.join(format!("{name}-set.xml")), text: set_xml(model, sockets) },
        AircraftFile { relative_path: dir.join(SILENCE), text: silence_xml(model) },
    ]
}

/// The FlightGear aircraft: the flight model is JSBSim's, from `confN-rt.xml` beside it, the 3D
/// model `Models/confN-rt.xml` (src/flightgear/), no sound (FlightGear asks for a path, an empty
/// file silences it), the eye in the cockpit.
fn set_xml(m: &AircraftModel, s: &NativeSockets) -> String {
    let name = native_name(m);
    let mut x = Xml::with_header(&super::xml_header(m, &name));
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
    x.leaf("path", &[], &super::model_path(&name));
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
    x.comment("The outside views (helicopter, chase) look at the cg, from a distance that shows the whole span.");
    let cg = m.mass.xcg_m.to_string();
    for n in ["1", "2"] {
        x.open("view", &[("n", n)]);
        x.open("config", &[]);
        x.leaf("target-z-offset-m", &[("archive", "y"), ("type", "double")], &cg);
        x.close("config");
        x.close("view");
    }
    x.leaf("chase-distance-m", &[("archive", "y"), ("type", "double")], &format!("{}", -3.0 * m.geometry.length_m));
    x.close("sim");
    x.close("PropertyList");
    x.text
}

/// The oldest FlightGear the real-time aircraft is known to fly in.
pub const MINIMUM_FG_VERSION: &str = "2020.3";
/// The empty sound configuration, beside the set file.
const SILENCE: &str = "silence.xml";

fn silence_xml(m: &AircraftModel) -> String {
    let mut x = Xml::with_header(&super::xml_header(m, &native_name(m)));
    x.comment("No sound: the paper's aircraft has no engine noise model, and FlightGear wants a path.");
    x.open("PropertyList", &[]);
    x.close("PropertyList");
    x.text
}
