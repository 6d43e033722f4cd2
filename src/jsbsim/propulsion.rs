//! The thrust law of docs/thrust.md in JSBSim: an electric engine and a direct thruster, whose
//! thrust is exactly linear in the throttle position, the `<propulsion>` section that mounts them
//! on the thrust line, and the Throttle channel that applies the density lapse. Not from the
//! paper, which gives no engine model.

use super::property;
use super::xml::{Xml, num};
use crate::model::AircraftModel;
use crate::units;

/// JSBSim's electric engine delivers `power * throttle` with 745.7 W per hp, and its direct
/// thruster turns 1 hp into 550 lbf (FGElectric.cpp, FGThruster.h): thrust is exactly linear.
const JSBSIM_W_PER_HP: f64 = 745.7;
const JSBSIM_LBF_PER_HP_DIRECT: f64 = 550.0;

pub(super) const ENGINE_FILE: &str = "flexsim_electric";
pub(super) const THRUSTER_FILE: &str = "flexsim_direct";

/// The electric power (W) whose direct thruster gives `thrust_n` at full throttle.
fn engine_power_w(thrust_n: f64) -> f64 {
    thrust_n / units::N_PER_LBF / JSBSIM_LBF_PER_HP_DIRECT * JSBSIM_W_PER_HP
}

pub(super) fn propulsion(x: &mut Xml, m: &AircraftModel) {
    let p = &m.propulsion;
    x.open("propulsion", &[]);
    x.comment(&format!(
        "Not from the paper (docs/thrust.md): T = throttle * {} N * (rho / {} kg/m^3)^{} along body x, on the thrust \
         line z = {} m. The electric engine and direct thruster give power-proportional thrust, exactly linear in \
         the throttle position; the Throttle channel below sets that position to throttle-cmd times the density lapse.",
        num(p.max_thrust_n),
        num(p.rho_ref_kg_m3),
        num(p.density_exponent),
        num(p.thrust_line_z_m)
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

pub(super) fn throttle_channel(x: &mut Xml, m: &AircraftModel) {
    let p = &m.propulsion;
    x.open("channel", &[("name", "Throttle")]);
    x.comment(&format!(
        "Thrust lapse (rho / rho_ref)^{} with rho_ref = {} kg/m^3 in slug/ft^3; the engine's throttle position is \
         the command times the lapse, so thrust-lbs = throttle-cmd * Tmax * lapse and JSBSim's trim still moves \
         fcs/throttle-cmd-norm.",
        num(p.density_exponent),
        num(p.rho_ref_kg_m3)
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

pub(super) fn engine_xml(m: &AircraftModel) -> String {
    let mut x = Xml::new(m);
    let p = &m.propulsion;
    x.comment(&format!(
        "Full-throttle thrust {} N ({} lbf): power = thrust_lbf / 550 * 745.7 W, JSBSim's direct-thruster conversion.",
        num(p.max_thrust_n),
        num(p.max_thrust_n / units::N_PER_LBF)
    ));
    x.open("electric_engine", &[("name", "flexsim-thrust")]);
    x.num("power", Some("WATTS"), engine_power_w(p.max_thrust_n));
    x.close("electric_engine");
    x.text
}

pub(super) fn thruster_xml(m: &AircraftModel) -> String {
    let mut x = Xml::new(m);
    x.comment("A direct thruster: thrust (lbf) is the engine's power (ft lbf/s) as a number.");
    x.empty("direct", &[("name", "flexsim-direct")]);
    x.text
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_engine_power_gives_the_full_throttle_thrust_back() {
        let lbf = engine_power_w(70_000.0) / JSBSIM_W_PER_HP * JSBSIM_LBF_PER_HP_DIRECT;
        assert!((lbf * units::N_PER_LBF - 70_000.0).abs() < 1e-9);
    }
}
