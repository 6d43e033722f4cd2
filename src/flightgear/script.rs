//! A real-time script's manoeuvre as FlightGear can fly it. FlightGear's JSBSim runs no scripts,
//! and FlightGear writes its own pilot controls into JSBSim every frame (`copy_to_JSBsim` in its
//! `JSBSim.cxx`: `fcs/elevator-cmd-norm` from `/controls/flight/elevator`, the aileron likewise,
//! the rudder negated). So the events of a script that move those three commands are replayed on
//! FlightGear's controls, on the JSBSim clock, with JSBSim's own transitions. Pure: the script's
//! text in, the commands at a time out; `flexsim flightgear --script` writes them.

/// A pilot control FlightGear owns.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Control {
    Elevator,
    Aileron,
    Rudder,
}

impl Control {
    pub const ALL: [Control; 3] = [Control::Elevator, Control::Aileron, Control::Rudder];

    /// The JSBSim command a script sets.
    pub fn jsbsim_property(self) -> &'static str {
        match self {
            Control::Elevator => "fcs/elevator-cmd-norm",
            Control::Aileron => "fcs/aileron-cmd-norm",
            Control::Rudder => "fcs/rudder-cmd-norm",
        }
    }

    /// FlightGear's control that FlightGear copies into it.
    pub fn flightgear_property(self) -> &'static str {
        match self {
            Control::Elevator => "/controls/flight/elevator",
            Control::Aileron => "/controls/flight/aileron",
            Control::Rudder => "/controls/flight/rudder",
        }
    }

    /// FlightGear's control for a JSBSim command: FlightGear negates the rudder on the way in.
    pub fn flightgear_value(self, jsbsim_command: f64) -> f64 {
        if self == Control::Rudder { -jsbsim_command } else { jsbsim_command }
    }

    fn from_property(name: &str) -> Option<Control> {
        Control::ALL.into_iter().find(|c| c.jsbsim_property() == name)
    }
}

/// How an event moves its command, as JSBSim's FGScript does.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Action {
    Step,
    /// Linear from the value when the event fires to the target over `tc_s`.
    Ramp {
        tc_s: f64,
    },
    /// `target + (start - target) exp(-t / tc_s)`.
    Exp {
        tc_s: f64,
    },
}

/// One command change of a script.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ControlEvent {
    pub time_s: f64,
    pub control: Control,
    pub target: f64,
    pub action: Action,
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ScriptError {
    #[error("the script is not XML: {0}")]
    Xml(String),
    #[error("the script has no <run> element")]
    NoRun,
    #[error(
        "event {event:?}: its condition {condition:?} is not `simulation/sim-time-sec ge T`, the only one flown in \
         FlightGear (its events are replayed on FlightGear's clock)"
    )]
    Condition { event: String, condition: String },
    #[error(
        "event {event:?} sets {property}: in FlightGear only the pilot's commands fcs/elevator-cmd-norm, \
         fcs/aileron-cmd-norm and fcs/rudder-cmd-norm can be replayed (FlightGear's weather owns the atmosphere and \
         writes its own controls into JSBSim every frame)"
    )]
    Unsupported { event: String, property: String },
    #[error("event {event:?}: {what} is {text:?}, not a finite number")]
    Number { event: String, what: &'static str, text: String },
    #[error("event {event:?}: action {action:?} is not FG_STEP, FG_RAMP or FG_EXP")]
    Action { event: String, action: String },
}

/// A script's control events, in time order.
#[derive(Debug, Clone, PartialEq)]
pub struct Schedule {
    pub events: Vec<ControlEvent>,
}

impl Schedule {
    /// The control events of a JSBSim script; any other event is refused, naming it.
    pub fn parse(text: &str) -> Result<Schedule, ScriptError> {
        let doc = roxmltree::Document::parse(text).map_err(|e| ScriptError::Xml(e.to_string()))?;
        let run = doc.descendants().find(|n| n.has_tag_name("run")).ok_or(ScriptError::NoRun)?;
        // The loads a real-time script presets are the command's own (its trim passes); any other
        // initial property (turbulence, a seed) would be silently lost.
        for p in run.children().filter(|n| n.has_tag_name("property")) {
            let property = p.text().unwrap_or("").trim();
            if !property.starts_with("external_reactions/flex-") {
                return Err(ScriptError::Unsupported {
                    event: "(the run's properties)".into(),
                    property: property.into(),
                });
            }
        }
        let mut events = Vec::new();
        for event in run.children().filter(|n| n.has_tag_name("event")) {
            let name = event.attribute("name").unwrap_or("").to_string();
            let condition = event.children().find(|n| n.has_tag_name("condition")).and_then(|n| n.text()).unwrap_or("");
            let time_s = fire_time(condition)
                .ok_or_else(|| ScriptError::Condition { event: name.clone(), condition: condition.trim().into() })?;
            for set in event.children().filter(|n| n.has_tag_name("set")) {
                let property = set.attribute("name").unwrap_or("");
                let control = Control::from_property(property)
                    .ok_or_else(|| ScriptError::Unsupported { event: name.clone(), property: property.into() })?;
                let number = |what: &'static str, text: &str| {
                    text.trim().parse::<f64>().ok().filter(|v| v.is_finite()).ok_or_else(|| ScriptError::Number {
                        event: name.clone(),
                        what,
                        text: text.into(),
                    })
                };
                let target = number("value", set.attribute("value").unwrap_or(""))?;
                let tc = || number("tc", set.attribute("tc").unwrap_or(""));
                let action = match set.attribute("action").unwrap_or("FG_STEP") {
                    "FG_STEP" => Action::Step,
                    "FG_RAMP" => Action::Ramp { tc_s: tc()? },
                    "FG_EXP" => Action::Exp { tc_s: tc()? },
                    other => return Err(ScriptError::Action { event: name.clone(), action: other.into() }),
                };
                events.push(ControlEvent { time_s, control, target, action });
            }
        }
        events.sort_by(|a, b| a.time_s.total_cmp(&b.time_s));
        Ok(Schedule { events })
    }

    /// The controls the script moves.
    pub fn controls(&self) -> Vec<Control> {
        Control::ALL.into_iter().filter(|c| self.events.iter().any(|e| e.control == *c)).collect()
    }

    /// A control's command at `t_s` (0 before its first event: the trim's command).
    pub fn command_at(&self, control: Control, t_s: f64) -> f64 {
        let mut current: Option<(f64, f64, &ControlEvent)> = None;
        for e in self.events.iter().filter(|e| e.control == control && e.time_s <= t_s) {
            let start = current.map_or(0.0, |(t0, v0, prev)| transition(prev, t0, v0, e.time_s));
            current = Some((e.time_s, start, e));
        }
        current.map_or(0.0, |(t0, v0, e)| transition(e, t0, v0, t_s))
    }

    /// When the last transition has (all but) ended.
    pub fn end_s(&self) -> f64 {
        self.events
            .iter()
            .map(|e| {
                e.time_s
                    + match e.action {
                        Action::Step => 0.0,
                        Action::Ramp { tc_s } => tc_s,
                        Action::Exp { tc_s } => 5.0 * tc_s,
                    }
            })
            .fold(0.0, f64::max)
    }
}

/// The command of event `e`, fired at `t0` from `v0`, at `t`.
fn transition(e: &ControlEvent, t0: f64, v0: f64, t: f64) -> f64 {
    let dt = t - t0;
    match e.action {
        Action::Step => e.target,
        Action::Ramp { tc_s } if tc_s > 0.0 && dt < tc_s => v0 + (e.target - v0) * dt / tc_s,
        Action::Ramp { .. } => e.target,
        Action::Exp { tc_s } if tc_s > 0.0 => e.target + (v0 - e.target) * (-dt / tc_s).exp(),
        Action::Exp { .. } => e.target,
    }
}

/// T of `simulation/sim-time-sec ge T` (or `gt`, `>=`, `>`).
fn fire_time(condition: &str) -> Option<f64> {
    let words: Vec<&str> = condition.split_whitespace().collect();
    match words.as_slice() {
        ["simulation/sim-time-sec", "ge" | "gt" | ">=" | ">" | "GE" | "GT", t] => {
            t.parse::<f64>().ok().filter(|v| v.is_finite())
        }
        _ => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn script(name: &str) -> String {
        std::fs::read_to_string(std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scripts").join(name)).unwrap()
    }

    #[test]
    fn the_real_time_doublet_is_three_ramps_of_the_elevator() {
        let s = Schedule::parse(&script("conf3-rt_elevator_doublet.xml")).unwrap();
        assert_eq!(s.controls(), vec![Control::Elevator]);
        assert_eq!(s.events.len(), 3);
        let e = Control::Elevator;
        assert_eq!(s.command_at(e, 0.5), 0.0);
        assert!((s.command_at(e, 0.999999 + 0.05) - -0.025).abs() < 1e-12, "half way up the first ramp");
        assert!((s.command_at(e, 1.5) - -0.05).abs() < 1e-15);
        // The second ramp starts from where the first left it.
        assert!((s.command_at(e, 1.999999 + 0.05) - 0.0).abs() < 1e-12);
        assert!((s.command_at(e, 2.5) - 0.05).abs() < 1e-15);
        assert_eq!(s.command_at(e, 10.0), 0.0);
        assert!((s.end_s() - 3.099999).abs() < 1e-12);
        assert_eq!(s.command_at(Control::Aileron, 1.5), 0.0);
    }

    #[test]
    fn every_real_time_manoeuvre_but_turbulence_flies_and_the_rudder_is_negated() {
        for conf in ["conf1", "conf2", "conf3"] {
            for (name, control) in [
                ("elevator_doublet", Control::Elevator),
                ("aileron_pulse", Control::Aileron),
                ("rudder_doublet", Control::Rudder),
            ] {
                let s = Schedule::parse(&script(&format!("{conf}-rt_{name}.xml"))).unwrap();
                assert_eq!(s.controls(), vec![control], "{conf} {name}");
            }
            assert_eq!(Schedule::parse(&script(&format!("{conf}-rt_cruise.xml"))).unwrap().events, vec![]);
            let e = Schedule::parse(&script(&format!("{conf}-rt_turbulence.xml"))).unwrap_err().to_string();
            assert!(e.contains("simulation/randomseed") && e.contains("FlightGear's weather"), "{e}");
        }
        assert_eq!(Control::Rudder.flightgear_value(0.1), -0.1);
        assert_eq!(Control::Elevator.flightgear_value(0.1), 0.1);
    }

    #[test]
    fn steps_exponentials_and_bad_events_are_read_as_jsbsim_does_or_refused_by_name() {
        let wrap = |sets: &str| {
            format!(
                "<runscript><run start=\"0\" end=\"9\" dt=\"0.01\"><event name=\"e\">\
                 <condition>simulation/sim-time-sec ge 1</condition>{sets}</event></run></runscript>"
            )
        };
        let s = Schedule::parse(&wrap(r#"<set name="fcs/aileron-cmd-norm" value="0.2"/>"#)).unwrap();
        assert_eq!((s.command_at(Control::Aileron, 0.99), s.command_at(Control::Aileron, 1.0)), (0.0, 0.2));
        let s =
            Schedule::parse(&wrap(r#"<set name="fcs/rudder-cmd-norm" value="1" action="FG_EXP" tc="0.5"/>"#)).unwrap();
        assert!((s.command_at(Control::Rudder, 1.5) - (1.0 - (-1.0f64).exp())).abs() < 1e-15);
        let bad = |sets: &str| Schedule::parse(&wrap(sets)).unwrap_err().to_string();
        assert!(bad(r#"<set name="fcs/throttle-cmd-norm" value="1"/>"#).contains("fcs/throttle-cmd-norm"));
        assert!(bad(r#"<set name="fcs/aileron-cmd-norm" value="nan"/>"#).contains("value"));
        assert!(bad(r#"<set name="fcs/aileron-cmd-norm" value="1" action="FG_RAMP"/>"#).contains("tc"));
        assert!(bad(r#"<set name="fcs/aileron-cmd-norm" value="1" action="FG_JUMP"/>"#).contains("FG_JUMP"));
        let other = "<runscript><run><event name=\"x\"><condition>velocities/vt-fps lt 700</condition>\
                     <set name=\"fcs/aileron-cmd-norm\" value=\"1\"/></event></run></runscript>";
        assert!(Schedule::parse(other).unwrap_err().to_string().contains("velocities/vt-fps lt 700"));
        assert_eq!(Schedule::parse("<runscript/>"), Err(ScriptError::NoRun));
        assert!(matches!(Schedule::parse("not xml"), Err(ScriptError::Xml(_))));
    }
}
