//! The host's state line: [`Layout`] maps a `<LABELS>` line (or the generated aircraft's
//! column count) to the inputs, parses and checks each line into a [`HostFrame`] in SI, and
//! [`reply_text`] writes the reply FGUDPInputSocket reads.

use super::*;

pub(super) const LABELS_ORIGIN: &str = "the host's <LABELS> line";

/// Where each input sits in a state line (column 0 is the time stamp).
#[derive(Debug, Clone, PartialEq)]
pub struct Layout {
    pub(super) labels: Vec<String>,
    pub(super) required: [usize; REQUIRED_STATE.len()],
    pub(super) optional: [Option<usize>; OPTIONAL_STATE.len()],
    pub(super) origin: &'static str,
}

impl Layout {
    /// From a `<LABELS>` line: JSBSim writes `<LABELS> ,Time,label,...` (its first value is
    /// appended after a separator), the labels being the captions of the generated aircraft.
    pub fn from_labels(line: &str) -> Result<Layout, NativeError> {
        let body = line.trim().strip_prefix("<LABELS>").unwrap_or(line);
        let mut labels: Vec<String> = body.split(',').map(|s| s.trim().to_string()).collect();
        while labels.first().is_some_and(|s| s.is_empty()) {
            labels.remove(0);
        }
        match labels.first() {
            Some(first) if first == "Time" => {}
            other => return Err(NativeError::NoTimeLabel(other.cloned().unwrap_or_default())),
        }
        let find = |name: &str| labels.iter().position(|l| l == name);
        let missing: Vec<String> = REQUIRED_STATE.iter().filter(|p| find(p).is_none()).map(|p| p.to_string()).collect();
        if !missing.is_empty() {
            return Err(NativeError::MissingLabels(missing));
        }
        let mut required = [0; REQUIRED_STATE.len()];
        for (slot, name) in required.iter_mut().zip(REQUIRED_STATE) {
            *slot = find(name).unwrap_or_default();
        }
        let optional = OPTIONAL_STATE.map(find);
        Ok(Layout { labels, required, optional, origin: LABELS_ORIGIN })
    }

    /// The layout the generated real-time aircraft sends, for a listener that starts after the
    /// host and so never sees its `<LABELS>` line.
    pub fn generated() -> Layout {
        let labels: Vec<String> = std::iter::once("Time").chain(state_properties()).map(String::from).collect();
        let mut required = [0; REQUIRED_STATE.len()];
        for (i, slot) in required.iter_mut().enumerate() {
            *slot = 1 + i;
        }
        let mut optional = [None; OPTIONAL_STATE.len()];
        for (i, slot) in optional.iter_mut().enumerate() {
            *slot = Some(1 + REQUIRED_STATE.len() + i);
        }
        Layout { labels, required, optional, origin: "the generated real-time aircraft (no <LABELS> line seen)" }
    }

    pub fn columns(&self) -> usize {
        self.labels.len()
    }

    pub fn has(&self, optional_property: &str) -> bool {
        OPTIONAL_STATE.iter().position(|p| *p == optional_property).is_some_and(|i| self.optional[i].is_some())
    }

    /// One state line, converted to SI and checked.
    pub fn parse(&self, line: &str) -> Result<HostFrame, NativeError> {
        let fields: Vec<&str> = line.trim().split(',').collect();
        if fields.len() != self.columns() {
            return Err(NativeError::ColumnCount { got: fields.len(), expected: self.columns(), origin: self.origin });
        }
        let mut values = Vec::with_capacity(fields.len());
        for (index, text) in fields.iter().enumerate() {
            let v: f64 = text.trim().parse().map_err(|_| NativeError::NotANumber {
                index,
                label: self.labels[index].clone(),
                text: text.trim().chars().take(40).collect(),
            })?;
            values.push(v);
        }
        let req = |i: usize| values[self.required[i]];
        let opt = |i: usize| self.optional[i].map(|c| values[c]);
        let printed_s = values[0];
        if !(printed_s.is_finite() && printed_s >= 0.0) {
            return Err(NativeError::BadValue {
                label: "Time",
                value: printed_s,
                problem: "s must be finite and >= 0",
            });
        }
        // In SI, by the core's constructors, so that both daemons refuse the same states; named
        // by the host's label, with the number it sent where its unit is not SI.
        let named = |e: InputOutOfRange| {
            let i = e.input.index();
            let sent = match e.input {
                Input::Speed => Some((req(i), "ft/s")),
                Input::Density => Some((req(i), "slug/ft^3")),
                _ => None,
            };
            NativeError::OutOfRange { range: e.named(REQUIRED_STATE[i]), sent }
        };
        let flow = FlowCondition::new(req(0) * units::M_PER_FT, req(1) * units::KG_M3_PER_SLUG_FT3).map_err(named)?;
        let surfaces = Surfaces::from_array(std::array::from_fn(|k| req(7 + k)));
        let inputs = RigidInputs::new(req(2), req(3), [req(4), req(5), req(6)], surfaces).map_err(named)?;
        for (i, label) in OPTIONAL_STATE.into_iter().enumerate() {
            match opt(i) {
                Some(v) if i == ALPHA_DOT || i == BETA_DOT => in_range(label, v, ranges::FLOW_ANGLE_RATE_RAD_S, None)?,
                Some(v) => finite(label, v)?,
                None => {}
            }
        }
        // JSBSim's clock is a whole number of frames (each Run adds dt; a trim adds none): a
        // stamp printed with fewer digits than that needs goes back onto the grid, and so does
        // the echo of a reply's time, so that the hold-back compares exact values.
        // dt is 0 while JSBSim suspends its integration (its initial-condition line): no grid then.
        let grid_dt = match opt(DT) {
            Some(dt) if dt != 0.0 => Some(dt),
            _ => None,
        };
        if let Some(dt) = grid_dt {
            in_range(FRAME_DT, dt, ranges::DT_S, None)?;
        }
        let on_grid = |t: f64| grid_dt.map_or(t, |dt| (t / dt).round() * dt);
        let time_s = on_grid(printed_s);
        let applied = match (opt(APPLIED), opt(APPLIED + 1), opt(APPLIED + 2), opt(APPLIED + 3), opt(APPLIED + 4)) {
            (Some(l), Some(y), Some(roll), Some(m), Some(n)) => Some([
                l * units::N_PER_LBF,
                y * units::N_PER_LBF,
                roll * units::N_M_PER_LBF_FT,
                m * units::N_M_PER_LBF_FT,
                n * units::N_M_PER_LBF_FT,
            ]),
            _ => None,
        };
        Ok(HostFrame {
            time_s,
            flow,
            inputs,
            alpha_dot_rad_s: opt(ALPHA_DOT),
            beta_dot_rad_s: opt(BETA_DOT),
            loads_time_s: opt(ECHO).map(|echo| if echo < 0.0 { echo } else { on_grid(echo) }),
            conf_number: opt(CONF),
            applied_loads: applied,
        })
    }
}

fn finite(label: &'static str, v: f64) -> Result<(), NativeError> {
    if v.is_finite() { Ok(()) } else { Err(NativeError::BadValue { label, value: v, problem: "must be finite" }) }
}

fn in_range(label: &'static str, si: f64, range: Range, sent: Option<(f64, &'static str)>) -> Result<(), NativeError> {
    range.check(label, si).map_err(|range| NativeError::OutOfRange { range, sent })
}

/// One state line of the host, in SI units.
#[derive(Debug, Clone, PartialEq)]
pub struct HostFrame {
    pub time_s: f64,
    pub flow: FlowCondition,
    pub inputs: RigidInputs,
    pub alpha_dot_rad_s: Option<f64>,
    pub beta_dot_rad_s: Option<f64>,
    /// The host time answered by the reply the host last applied.
    pub loads_time_s: Option<f64>,
    pub conf_number: Option<f64>,
    /// The loads the host is applying, SI, in the order of [`crate::flex::Loads::to_array`].
    pub applied_loads: Option<[f64; 5]>,
}

/// The reply datagram for FGUDPInputSocket:
/// `stamp,time,dL,dY,dRoll,dM,dN,eta_1,...,eta_n,cmd_dei,...,cmd_dru` (the loads to apply in the
/// host's next frame, the modal state at this one, the control law's surface commands in rad) and
/// a newline, loads in lbf and lbf ft. Every value is written so that JSBSim's number check
/// (`[+-]?digits[.digits][e[+-]digits]`) accepts it and it reads back exactly.
pub fn reply_text(stamp_s: f64, time_s: f64, out: &FrameOutput, commands: &[f64; 8]) -> Result<Vec<u8>, NativeError> {
    let l = out.loads_next;
    let loads = [
        l.lift_n / units::N_PER_LBF,
        l.side_n / units::N_PER_LBF,
        l.roll_n_m / units::N_M_PER_LBF_FT,
        l.pitch_n_m / units::N_M_PER_LBF_FT,
        l.yaw_n_m / units::N_M_PER_LBF_FT,
    ];
    let values = || loads.iter().chain(out.eta.iter()).chain(commands.iter());
    if let Some(bad) = values().chain([stamp_s, time_s].iter()).find(|v| !v.is_finite()) {
        return Err(NativeError::NotFinite(*bad));
    }
    let mut text = format!("{stamp_s},{time_s}");
    for v in values() {
        let _ = write!(text, ",{v:e}");
    }
    text.push('\n');
    if text.len() > MAX_REPLY_BYTES {
        return Err(NativeError::ReplyTooLong(text.len()));
    }
    Ok(text.into_bytes())
}

/// The layout of the generated real-time aircraft, when the line's column count fits it.
pub(super) fn generated_for(text: &str) -> Result<Layout, NativeError> {
    let generated = Layout::generated();
    let got = text.split(',').count();
    if got != generated.columns() {
        return Err(NativeError::ColumnCount {
            got,
            expected: generated.columns(),
            origin: "the generated real-time aircraft, and no <LABELS> line came: restart the host, or start the \
                listener before it",
        });
    }
    Ok(generated)
}
