//! JSBSim property names, with their units, that the bridge and users read and write.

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
/// alpha_dot (rad/s) of Eq 65's alpha_dot terms: FGAuxiliary's formula at this frame's body
/// velocities with the body accelerations extrapolated from the two frames before,
/// 2 a(k-1) - a(k-2). JSBSim's own `aero/alphadot-rad_sec` takes the previous frame's
/// accelerations as they are (its accelerations are computed last in a frame, its alpha_dot
/// before the aerodynamics): one frame stale, which makes a whole run first order in the frame
/// rate.
pub const ALPHA_DOT_RAD_SEC: &str = "aero/flexsim/alphadot-rad_sec";
/// beta_dot (rad/s) of Eq 65's beta_dot terms, extrapolated as [`ALPHA_DOT_RAD_SEC`] is.
pub const BETA_DOT_RAD_SEC: &str = "aero/flexsim/betadot-rad_sec";

/// The body acceleration `accelerations/<axis>dot-ft_sec2` (ft/s^2, axis u, v or w) of
/// `frames_back` frames ago (1 or 2), kept by the aircraft's `Acceleration history` channel.
pub fn body_accel_history_ft_s2(axis: &str, frames_back: u8) -> String {
    format!("flexsim/{axis}dot-km{frames_back}-ft_sec2")
}

/// The body acceleration (ft/s^2) extrapolated to this frame, 2 a(k-1) - a(k-2).
pub fn body_accel_extrapolated_ft_s2(axis: &str) -> String {
    format!("aero/flexsim/{axis}dot-ex-ft_sec2")
}

/// The airspeed rate (ft/s^2) from the extrapolated accelerations, for beta_dot.
pub const VT_DOT_FT_S2: &str = "aero/flexsim/vtdot-ft_sec2";

/// The deflection of a surface of Table 5 (rad, the paper's sign): pilot plus the actuator's
/// output.
pub fn surface_rad(surface: &str) -> String {
    format!("fcs/{surface}-rad")
}

/// The direct, additive command of a surface (rad, the paper's sign, default 0).
pub fn surface_cmd_rad(surface: &str) -> String {
    format!("fcs/{surface}-cmd-rad")
}

/// The output of a surface's control-law actuator (rad): [`surface_cmd_rad`] lagged, rate- and
/// position-limited (aircraft/actuators.toml).
pub fn surface_act_rad(surface: &str) -> String {
    format!("fcs/{surface}-act-rad")
}

/// The right wing tip's upward deflection (m) that FlightGear's 3D model bends the wing by: the
/// real-time aircraft computes it from the modal coordinates (a visual approximation,
/// docs/flightgear-model.md).
pub const WING_TIP_UP_RIGHT_M: &str = "flexsim/wing-tip-up-right-m";
/// The left wing tip's upward deflection (m), as [`WING_TIP_UP_RIGHT_M`].
pub const WING_TIP_UP_LEFT_M: &str = "flexsim/wing-tip-up-left-m";
