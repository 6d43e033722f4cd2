//! The socket exchange between a real-time JSBSim host and the native listener, as both ends
//! see it (docs/protocol.md, "The native JSBSim exchange"): the ports, the rate and precision of
//! the sockets, the properties of the state line and of the reply, in order. The real-time
//! aircraft ([`super::realtime`]) declares them; the listener (`serve::native`) reads them.

use super::property;

/// Where the host's `<output>` sends its state lines: the listener's port (`--listen`).
pub const DEFAULT_STATE_PORT: u16 = 5491;
/// Where the host's `<input>` reads the loads: the listener's `--reply` port.
pub const DEFAULT_LOADS_PORT: u16 = 5492;
/// Both sockets run at this rate. JSBSim turns a rate into "every n frames", rounded, so at its
/// default 120 Hz (FlightGear's too) this is every frame, and at higher frame rates every frame
/// or two.
pub const SOCKET_RATE_HZ: u32 = 120;
/// Significant digits of the state lines. JSBSim's default of 7 leaves a time stamp of 1000 s
/// with 1 ms of resolution and 10000 s with 10 ms: frames would share stamps. (FlightGear's older
/// JSBSim ignores the attribute and prints 7: the listener then puts each stamp on the host's
/// frame grid, [`FRAME_DT`].)
pub const STATE_PRECISION: u32 = 12;
/// The host's frame time, sent in the state line so that the listener can put a coarsely printed
/// time stamp (7 digits) back on the grid of whole frames that JSBSim's clock runs on.
pub const FRAME_DT: &str = "simulation/dt";
/// JSBSim reads at most this many bytes of one input datagram (`char buf[1024]` in FGfdmSocket).
pub const MAX_REPLY_BYTES: usize = 1024;

/// Set by each reply to the host time of the state it answers; the state lines carry it back,
/// so the listener knows which reply the host last applied. -1 until the first one.
pub const LOADS_TIME: &str = "flexsim/loads-time-sec";
/// The configuration number of the aircraft (N of confN), so that a listener serving another
/// configuration refuses the host instead of flying it with the wrong modes.
pub const CONF_NUMBER: &str = "flexsim/conf-number";

/// The modal coordinate i (from 1) as the host shows it, for display (FlightGear's property
/// browser): set by each reply, not used by JSBSim.
pub fn eta_property(mode: usize) -> String {
    format!("flexsim/eta-{mode}")
}

/// The state the flexible model needs, in the order the generated aircraft sends it (after
/// the time stamp). Air-relative rates, as the lockstep bridge reads them.
pub const REQUIRED_STATE: [&str; 15] = [
    "velocities/vt-fps",
    "atmosphere/rho-slugs_ft3",
    "aero/alpha-rad",
    "aero/beta-rad",
    "velocities/p-aero-rad_sec",
    "velocities/q-aero-rad_sec",
    "velocities/r-aero-rad_sec",
    "fcs/dei-rad",
    "fcs/deo-rad",
    "fcs/dasi-rad",
    "fcs/daso-rad",
    "fcs/daai-rad",
    "fcs/daao-rad",
    "fcs/drl-rad",
    "fcs/dru-rad",
];

/// Sent after the required state and used when present: alpha_dot and beta_dot (recorded),
/// the reply the host last applied (the hold-back), the configuration (checked), the five
/// loads the host is applying (recorded) and the host's frame time (the stamps' grid).
pub const OPTIONAL_STATE: [&str; 10] = [
    property::ALPHA_DOT_RAD_SEC,
    property::BETA_DOT_RAD_SEC,
    LOADS_TIME,
    CONF_NUMBER,
    property::FLEX_LIFT_LBF,
    property::FLEX_SIDE_LBF,
    property::FLEX_ROLL_LBFFT,
    property::FLEX_PITCH_LBFFT,
    property::FLEX_YAW_LBFFT,
    FRAME_DT,
];
pub(crate) const ALPHA_DOT: usize = 0;
pub(crate) const BETA_DOT: usize = 1;
pub(crate) const ECHO: usize = 2;
pub(crate) const CONF: usize = 3;
pub(crate) const APPLIED: usize = 4;
pub(crate) const DT: usize = 9;

/// Every state property of the generated aircraft's `<output>`, in order.
pub fn state_properties() -> Vec<&'static str> {
    REQUIRED_STATE.iter().chain(OPTIONAL_STATE.iter()).copied().collect()
}

/// The properties of the generated aircraft's `<input>`, in the order of a reply's values
/// (after its stamp): the host time answered, the five loads (lbf, lbf ft), eta_1..eta_n, and
/// the control law's eight surface commands (rad, fcs/<s>-cmd-rad; zero without a law).
pub fn loads_properties(n_modes: usize) -> Vec<String> {
    let loads = [
        property::FLEX_LIFT_LBF,
        property::FLEX_SIDE_LBF,
        property::FLEX_ROLL_LBFFT,
        property::FLEX_PITCH_LBFFT,
        property::FLEX_YAW_LBFFT,
    ];
    std::iter::once(LOADS_TIME.to_string())
        .chain(loads.iter().map(|s| s.to_string()))
        .chain((1..=n_modes).map(eta_property))
        .chain(crate::model::SURFACES.iter().map(|s| property::surface_cmd_rad(s)))
        .collect()
}

/// N of a configuration named confN.
pub fn conf_number(name: &str) -> Option<u32> {
    name.strip_prefix("conf")?.parse().ok()
}
