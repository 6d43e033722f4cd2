//! The physical range of every input of the flexible model, one table for the core and both
//! daemons (docs/protocol.md, Physical ranges). [`FlowCondition::new`](super::FlowCondition::new)
//! and [`RigidInputs::new`](super::RigidInputs::new) are the only way to make the core's inputs
//! and check them here, once: a value outside its range is not a flight state of this aircraft and
//! is refused by name before any arithmetic, instead of surfacing as a divergence (V = 1e-300 m/s
//! used to be "a damping set that flutters?") or as loads of 1e303 N. What a daemon receives
//! beside them (dt, alpha_dot, beta_dot) is checked against the same table where it arrives.
//!
//! The bounds are wide on purpose: they refuse nonsense, not manoeuvres. The model is linear and
//! its data are for cruise, so values well inside these ranges can still be outside what the
//! paper's tables describe; that is the user's judgement, not the daemon's.

/// A closed interval in SI units, with its unit and how to print it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Range {
    pub lo: f64,
    pub hi: f64,
    pub unit: &'static str,
    pub text: &'static str,
}

/// Airspeed: from a walking pace to Mach 3 at sea level.
pub const SPEED_M_S: Range = Range { lo: 1.0, hi: 1000.0, unit: "m/s", text: "[1, 1000] m/s" };
/// Air density: from some 50 km up (1e-3) to twice sea level.
pub const DENSITY_KG_M3: Range = Range { lo: 1e-3, hi: 2.5, unit: "kg/m^3", text: "[0.001, 2.5] kg/m^3" };
/// Angle of attack and sideslip: +-90 deg.
pub const FLOW_ANGLE_RAD: Range = Range {
    lo: -std::f64::consts::FRAC_PI_2,
    hi: std::f64::consts::FRAC_PI_2,
    unit: "rad",
    text: "[-pi/2, pi/2] rad (+-90 deg)",
};
/// Body rates: +-20 rad/s (over 1,100 deg/s, beyond any airframe's).
pub const BODY_RATE_RAD_S: Range = Range { lo: -20.0, hi: 20.0, unit: "rad/s", text: "[-20, 20] rad/s" };
/// alpha_dot and beta_dot: +-20 rad/s.
pub const FLOW_ANGLE_RATE_RAD_S: Range = Range { lo: -20.0, hi: 20.0, unit: "rad/s", text: "[-20, 20] rad/s" };
/// Control surfaces: +-1 rad (57 deg; real stops are at 20-30 deg).
pub const SURFACE_RAD: Range = Range { lo: -1.0, hi: 1.0, unit: "rad", text: "[-1, 1] rad (+-57 deg)" };
/// The time to the next frame: up to 1 s (a host at 1 Hz); it must be > 0, checked apart.
pub const DT_S: Range = Range { lo: 0.0, hi: 1.0, unit: "s", text: "(0, 1] s" };

/// A value outside its physical range, or not a number at all.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{field} = {} {unit} is outside its physical range \
    {text}", readable(*.value), unit = .range.unit, text = .range.text)]
pub struct OutOfRange {
    pub field: String,
    pub value: f64,
    pub range: Range,
}

impl Range {
    /// Whether `value` is finite and within the range.
    pub fn holds(&self, value: f64) -> bool {
        value.is_finite() && (self.lo..=self.hi).contains(&value)
    }

    /// `Err` naming `field` unless `value` is finite and within the range.
    pub fn check(&self, field: &str, value: f64) -> Result<(), OutOfRange> {
        if self.holds(value) { Ok(()) } else { Err(OutOfRange { field: field.to_string(), value, range: *self }) }
    }
}

/// An input of the flexible model with a physical range, in the order hosts send them: V, rho,
/// alpha, beta, p, q, r and the eight surfaces of Table 5.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Input {
    Speed,
    Density,
    Alpha,
    Beta,
    P,
    Q,
    R,
    /// Index into [`SURFACES`](crate::model::SURFACES).
    Surface(usize),
}

impl Input {
    /// Its place in the order above (the surfaces from 7).
    pub fn index(self) -> usize {
        match self {
            Input::Speed => 0,
            Input::Density => 1,
            Input::Alpha => 2,
            Input::Beta => 3,
            Input::P => 4,
            Input::Q => 5,
            Input::R => 6,
            Input::Surface(k) => 7 + k,
        }
    }

    pub fn range(self) -> Range {
        match self {
            Input::Speed => SPEED_M_S,
            Input::Density => DENSITY_KG_M3,
            Input::Alpha | Input::Beta => FLOW_ANGLE_RAD,
            Input::P | Input::Q | Input::R => BODY_RATE_RAD_S,
            Input::Surface(_) => SURFACE_RAD,
        }
    }

    /// The name of the constructor's argument.
    pub fn name(self) -> String {
        match self {
            Input::Speed => "speed_m_s".into(),
            Input::Density => "density_kg_m3".into(),
            Input::Alpha => "alpha_rad".into(),
            Input::Beta => "beta_rad".into(),
            Input::P => "p_rad_s".into(),
            Input::Q => "q_rad_s".into(),
            Input::R => "r_rad_s".into(),
            Input::Surface(k) => format!("{}_rad", crate::model::SURFACES[k]),
        }
    }

    /// `Err` unless `value` is finite and within this input's range.
    pub(crate) fn check(self, value: f64) -> Result<f64, InputOutOfRange> {
        if self.range().holds(value) { Ok(value) } else { Err(InputOutOfRange { input: self, value }) }
    }
}

/// A model input outside its physical range, or not a number; a daemon names it as its host did
/// ([`Self::named`]).
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[error("{}", self.named(self.input.name()))]
pub struct InputOutOfRange {
    pub input: Input,
    pub value: f64,
}

impl InputOutOfRange {
    pub fn named(&self, field: impl Into<String>) -> OutOfRange {
        OutOfRange { field: field.into(), value: self.value, range: self.input.range() }
    }
}

/// Plain for everyday magnitudes, scientific beyond (Rust prints 1e-300 with 300 zeros).
pub fn readable(v: f64) -> String {
    if v == 0.0 || !v.is_finite() || (1e-4..1e7).contains(&v.abs()) { format!("{v}") } else { format!("{v:e}") }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn values_outside_or_not_numbers_are_refused_by_name() {
        assert!(SPEED_M_S.check("v", 224.6).is_ok());
        for v in [1e-300, 0.0, -1.0, 1e200, f64::NAN, f64::INFINITY] {
            let e = SPEED_M_S.check("state.v_m_s", v).unwrap_err();
            assert_eq!(e.field, "state.v_m_s");
            let text = e.to_string();
            assert!(text.contains("state.v_m_s") && text.contains("[1, 1000] m/s"), "{text}");
        }
        assert!(SURFACE_RAD.check("s", 1e300).unwrap_err().to_string().starts_with("s = 1e300 rad is outside"));
        assert!(SPEED_M_S.check("v", 1500.5).unwrap_err().to_string().starts_with("v = 1500.5 m/s"));
        assert!(SURFACE_RAD.check("s", -1.0).is_ok());
    }
}
