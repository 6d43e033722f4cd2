//! The listener's record (`--record FILE.csv`): one [`Row`] per frame, as it saw and answered it.

use super::*;

/// One frame as the listener saw and answered it (`--record`).
#[derive(Debug, Clone)]
pub struct Row {
    pub wall_s: f64,
    pub flight: u64,
    pub event: Event,
    pub replied: bool,
    pub frame: HostFrame,
    pub out: FrameOutput,
    /// The control law's commands in the reply (zero without a law).
    pub commands: [f64; 8],
}

/// The record's header; units in the names, rates air-relative.
pub fn record_header(n_modes: usize) -> String {
    let mut h = String::from(
        "wall_s,flight,time_s,event,replied,loads_time_s,V_m_s,rho_kg_m3,alpha_rad,beta_rad,p_aero_rad_s,q_aero_rad_s,\
         r_aero_rad_s,alpha_dot_rad_s,beta_dot_rad_s",
    );
    for s in crate::model::SURFACES {
        let _ = write!(h, ",{s}_rad");
    }
    // host_*: what the host applied in this frame; then the loads at this frame's time; next_*:
    // what the reply sends, the loads predicted for the next frame, which the host applies there.
    for name in [
        "host_dL_N",
        "host_dY_N",
        "host_dRoll_N_m",
        "host_dM_N_m",
        "host_dN_N_m",
        "dL_N",
        "dY_N",
        "dRoll_N_m",
        "dM_N_m",
        "dN_N_m",
        "next_dL_N",
        "next_dY_N",
        "next_dRoll_N_m",
        "next_dM_N_m",
        "next_dN_N_m",
    ] {
        let _ = write!(h, ",{name}");
    }
    for i in 1..=n_modes {
        let _ = write!(h, ",eta{i}");
    }
    for i in 1..=n_modes {
        let _ = write!(h, ",eta_dot{i}_1_s");
    }
    // The control law's command of each surface (`--control`; zero without one).
    for s in crate::model::SURFACES {
        let _ = write!(h, ",{s}_cmd_rad");
    }
    h
}

impl Row {
    pub fn csv(&self) -> String {
        let f = &self.frame;
        let event = match self.event {
            Event::Started(Start::NewFlight) => "start",
            Event::Started(Start::NewHost) => "new-host",
            Event::Started(Start::TimeWentBack) => "time-back",
            Event::Started(Start::Gap) => "gap",
            _ => "step",
        };
        let opt = |v: Option<f64>| v.map_or_else(|| "nan".to_string(), number);
        let mut t = format!(
            "{},{},{},{event},{},{}",
            self.wall_s,
            self.flight,
            f.time_s,
            u8::from(self.replied),
            opt(f.loads_time_s)
        );
        let i = &f.inputs;
        let [p, q, r] = i.rates_rad_s();
        for v in [f.flow.speed_m_s(), f.flow.density_kg_m3(), i.alpha_rad(), i.beta_rad(), p, q, r] {
            let _ = write!(t, ",{}", number(v));
        }
        let _ = write!(t, ",{},{}", opt(f.alpha_dot_rad_s), opt(f.beta_dot_rad_s));
        for v in i.surfaces().to_array() {
            let _ = write!(t, ",{}", number(v));
        }
        for k in 0..5 {
            let _ = write!(t, ",{}", opt(f.applied_loads.map(|a| a[k])));
        }
        for v in self
            .out
            .loads
            .to_array()
            .iter()
            .chain(&self.out.loads_next.to_array())
            .chain(&self.out.eta)
            .chain(&self.out.eta_dot)
            .chain(&self.commands)
        {
            let _ = write!(t, ",{}", number(*v));
        }
        t
    }
}

/// The shortest text that reads back exactly; in exponent form when plain digits would run long.
fn number(v: f64) -> String {
    if v == 0.0 || (1e-4..1e15).contains(&v.abs()) { v.to_string() } else { format!("{v:e}") }
}
