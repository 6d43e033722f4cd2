//! The paper's rigid-body reference model: the equations of motion in wind-axis form (Eqs
//! 22-27), the kinematics (Eqs 31-34; x0 and y0 do not feed back and are left out), the rigid
//! aerodynamics of Eq 65 with its alpha_dot and beta_dot terms, and the thrust model of
//! docs/thrust.md (the paper gives none).

use crate::atmosphere::G0_M_S2;
use crate::flex::{Loads, Surfaces};
use crate::model::{AircraftModel, Coef, RIGID_COLUMNS};

/// The rigid states, SI, in the order of [`RigidState::NAMES`].
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct RigidState {
    pub v_m_s: f64,
    pub alpha_rad: f64,
    pub beta_rad: f64,
    pub p_rad_s: f64,
    pub q_rad_s: f64,
    pub r_rad_s: f64,
    pub phi_rad: f64,
    pub theta_rad: f64,
    pub psi_rad: f64,
    pub h_m: f64,
}

impl RigidState {
    pub const LEN: usize = 10;
    /// Names with units, as used in linear models and CSV headers.
    pub const NAMES: [(&'static str, &'static str); 10] = [
        ("V", "m/s"),
        ("alpha", "rad"),
        ("beta", "rad"),
        ("p", "rad/s"),
        ("q", "rad/s"),
        ("r", "rad/s"),
        ("phi", "rad"),
        ("theta", "rad"),
        ("psi", "rad"),
        ("h", "m"),
    ];

    pub fn to_array(self) -> [f64; 10] {
        [
            self.v_m_s,
            self.alpha_rad,
            self.beta_rad,
            self.p_rad_s,
            self.q_rad_s,
            self.r_rad_s,
            self.phi_rad,
            self.theta_rad,
            self.psi_rad,
            self.h_m,
        ]
    }

    pub fn from_slice(x: &[f64]) -> Self {
        RigidState {
            v_m_s: x[0],
            alpha_rad: x[1],
            beta_rad: x[2],
            p_rad_s: x[3],
            q_rad_s: x[4],
            r_rad_s: x[5],
            phi_rad: x[6],
            theta_rad: x[7],
            psi_rad: x[8],
            h_m: x[9],
        }
    }
}

/// Pilot and effector inputs: the eight surfaces (rad) and the throttle (0..1 nominally).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Controls {
    pub surfaces: Surfaces,
    pub throttle: f64,
}

impl Controls {
    pub const LEN: usize = 9;
    pub const NAMES: [(&'static str, &'static str); 9] = [
        ("dei", "rad"),
        ("deo", "rad"),
        ("dasi", "rad"),
        ("daso", "rad"),
        ("daai", "rad"),
        ("daao", "rad"),
        ("drl", "rad"),
        ("dru", "rad"),
        ("throttle", "1"),
    ];

    pub fn to_array(self) -> [f64; 9] {
        let s = self.surfaces.to_array();
        [s[0], s[1], s[2], s[3], s[4], s[5], s[6], s[7], self.throttle]
    }

    pub fn from_slice(u: &[f64]) -> Self {
        let mut s = [0.0; 8];
        s.copy_from_slice(&u[..8]);
        Controls { surfaces: Surfaces::from_array(s), throttle: u[8] }
    }
}

/// Aerodynamic forces along the wind axes (lift up, drag back, side force right) and moments
/// about the body axes through the cg.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct AeroForces {
    pub lift_n: f64,
    pub drag_n: f64,
    pub side_n: f64,
    pub roll_n_m: f64,
    pub pitch_n_m: f64,
    pub yaw_n_m: f64,
}

impl AeroForces {
    /// Eq 36: rigid plus the flexible increments (the DLM gives no drag increment).
    pub fn plus(self, d: &Loads) -> Self {
        AeroForces {
            lift_n: self.lift_n + d.lift_n,
            drag_n: self.drag_n,
            side_n: self.side_n + d.side_n,
            roll_n_m: self.roll_n_m + d.roll_n_m,
            pitch_n_m: self.pitch_n_m + d.pitch_n_m,
            yaw_n_m: self.yaw_n_m + d.yaw_n_m,
        }
    }
}

impl AeroForces {
    /// The aerodynamic force in body axes (x forward, y right, z down): the wind-axis force
    /// (-D, Y, -L) rotated by alpha and beta, as in Stevens and Lewis.
    pub fn body_force_n(&self, alpha_rad: f64, beta_rad: f64) -> [f64; 3] {
        let (sa, ca) = alpha_rad.sin_cos();
        let (sb, cb) = beta_rad.sin_cos();
        let (d, y, l) = (self.drag_n, self.side_n, self.lift_n);
        [-d * ca * cb - y * ca * sb + l * sa, -d * sb + y * cb, -d * sa * cb - y * sa * sb - l * ca]
    }
}

/// The rigid aerodynamics of Eq 65 at dynamic pressure `qd_pa`.
pub fn rigid_aero(
    model: &AircraftModel,
    s: &RigidState,
    alpha_dot: f64,
    beta_dot: f64,
    surfaces: &Surfaces,
    qd_pa: f64,
) -> AeroForces {
    let g = &model.geometry;
    let (lon, lat) = (g.cw_m / (2.0 * s.v_m_s), g.bw_m / (2.0 * s.v_m_s));
    let d = surfaces.to_array();
    // Non-dimensional variables in the order of RIGID_COLUMNS.
    let x: [f64; 16] = [
        1.0,
        s.alpha_rad,
        lon * alpha_dot,
        s.beta_rad,
        lat * beta_dot,
        lat * s.p_rad_s,
        lon * s.q_rad_s,
        lat * s.r_rad_s,
        d[0],
        d[1],
        d[2],
        d[3],
        d[4],
        d[5],
        d[6],
        d[7],
    ];
    debug_assert_eq!(x.len(), RIGID_COLUMNS.len());
    let coef = |row: Coef| (0..16).map(|j| model.rigid[(row as usize, j)] * x[j]).sum::<f64>();
    let f = qd_pa * g.sw_m2;
    AeroForces {
        lift_n: f * coef(Coef::CL),
        drag_n: f * coef(Coef::CD),
        side_n: f * coef(Coef::CY),
        roll_n_m: f * g.bw_m * coef(Coef::Cl),
        pitch_n_m: f * g.cw_m * coef(Coef::Cm),
        yaw_n_m: f * g.bw_m * coef(Coef::Cn),
    }
}

/// Thrust along body x and its pitching moment about the cg (docs/thrust.md, not the paper):
/// `T = throttle * T_max * (rho / rho_ref)^n` on a line below the cg.
pub fn thrust(model: &AircraftModel, throttle: f64, density_kg_m3: f64) -> (f64, f64) {
    let p = &model.propulsion;
    let t = throttle * p.max_thrust_n * (density_kg_m3 / p.rho_ref_kg_m3).powf(p.density_exponent);
    // Table 6 frame has z up: a thrust line below the cg pitches the nose up.
    (t, t * (model.mass.zcg_m - p.thrust_line_z_m))
}

/// Where thrust enters the translational equations.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ThrustCoupling {
    /// The paper's Eqs 22-24: Eq 23 (alpha) carries no thrust term. Used against its tables.
    #[default]
    Paper,
    /// Thrust along body x projected into every wind-axis equation, as a 6-DOF code such as
    /// JSBSim has it: Eq 23 gains -T sin(alpha) / (m V cos(beta)).
    BodyAxis,
}

/// Eqs 22-27 and 31-34: the rigid state derivative under the given total forces.
pub fn derivatives(
    model: &AircraftModel,
    s: &RigidState,
    aero: &AeroForces,
    thrust_n: f64,
    thrust_pitch_n_m: f64,
    coupling: ThrustCoupling,
) -> RigidState {
    let m = &model.mass;
    let (mass, g) = (m.mass_kg, G0_M_S2);
    let (ixx, iyy, izz, ixz) = (m.ixx_kg_m2, m.iyy_kg_m2, m.izz_kg_m2, m.ixz_kg_m2);
    let (v, p, q, r) = (s.v_m_s, s.p_rad_s, s.q_rad_s, s.r_rad_s);
    let (sa, ca) = s.alpha_rad.sin_cos();
    let (sb, cb) = s.beta_rad.sin_cos();
    let (sf, cf) = s.phi_rad.sin_cos();
    let (st, ct) = s.theta_rad.sin_cos();
    let (t, a) = (thrust_n, aero);

    let v_dot = t / mass * ca * cb - a.drag_n / mass + g * (sf * ct * sb + cf * ct * sa * cb - ca * cb * st);
    let thrust_lift = match coupling {
        ThrustCoupling::Paper => 0.0,
        ThrustCoupling::BodyAxis => t * sa,
    };
    let alpha_dot = q - p * ca * sb / cb - r * sa * sb / cb - (a.lift_n + thrust_lift) / (mass * v * cb)
        + g / (v * cb) * (cf * ct * ca + sa * st);
    let beta_dot = p * sa - r * ca + a.side_n / (mass * v) - t / (mass * v) * sb * ca
        + g / v * (sf * ct * cb + sb * (st * ca - cf * ct * sa));

    let gamma = ixx * izz - ixz * ixz;
    let (l, mm, n) = (a.roll_n_m, a.pitch_n_m + thrust_pitch_n_m, a.yaw_n_m);
    let p_dot =
        ((iyy * izz - izz * izz - ixz * ixz) * q * r + (ixz * izz - ixz * iyy + ixx * ixz) * p * q + izz * l + ixz * n)
            / gamma;
    let q_dot = (ixz * r * r + (izz - ixx) * p * r - ixz * p * p + mm) / iyy;
    let r_dot =
        ((ixz * iyy - ixz * izz - ixx * ixz) * q * r + (ixz * ixz + ixx * ixx - ixx * iyy) * p * q + ixz * l + ixx * n)
            / gamma;

    RigidState {
        v_m_s: v_dot,
        alpha_rad: alpha_dot,
        beta_rad: beta_dot,
        p_rad_s: p_dot,
        q_rad_s: q_dot,
        r_rad_s: r_dot,
        phi_rad: p + (q * sf + r * cf) * st / ct,
        theta_rad: q * cf - r * sf,
        psi_rad: (q * sf + r * cf) / ct,
        h_m: v * (ca * cb * st - sb * sf * ct - sa * cb * cf * ct),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

    fn conf1() -> AircraftModel {
        AircraftModel::load_named(&Path::new(env!("CARGO_MANIFEST_DIR")).join("aircraft"), "conf1").unwrap()
    }

    #[test]
    fn a_pure_yawing_moment_couples_into_roll_through_ixz() {
        let m = conf1();
        let s = RigidState { v_m_s: 224.6, ..Default::default() };
        let n = 1.0e5;
        let d = derivatives(&m, &s, &AeroForces { yaw_n_m: n, ..Default::default() }, 0.0, 0.0, ThrustCoupling::Paper);
        let (ixx, izz, ixz) = (m.mass.ixx_kg_m2, m.mass.izz_kg_m2, m.mass.ixz_kg_m2);
        let gamma = ixx * izz - ixz * ixz;
        assert!((d.p_rad_s - ixz * n / gamma).abs() < 1e-12);
        assert!((d.r_rad_s - ixx * n / gamma).abs() < 1e-12);
    }

    #[test]
    fn level_flight_balances_when_lift_equals_weight() {
        let m = conf1();
        let s = RigidState { v_m_s: 224.6, ..Default::default() };
        let w = m.mass.mass_kg * G0_M_S2;
        let d = derivatives(
            &m,
            &s,
            &AeroForces { lift_n: w, drag_n: 1000.0, ..Default::default() },
            1000.0,
            0.0,
            ThrustCoupling::Paper,
        );
        assert!(d.alpha_rad.abs() < 1e-12 && d.v_m_s.abs() < 1e-12 && d.h_m.abs() < 1e-12);
    }

    #[test]
    fn lift_is_up_and_drag_aft_in_body_axes_at_alpha() {
        let f = AeroForces { lift_n: 1000.0, drag_n: 100.0, side_n: 10.0, ..Default::default() };
        let [x, y, z] = f.body_force_n(0.1, 0.0);
        assert!((x - (1000.0 * 0.1f64.sin() - 100.0 * 0.1f64.cos())).abs() < 1e-9 && (y - 10.0).abs() < 1e-12);
        assert!((z + 1000.0 * 0.1f64.cos() + 100.0 * 0.1f64.sin()).abs() < 1e-9);
        // A pure side force at sideslip stays perpendicular to the airspeed.
        let s = AeroForces { side_n: 1.0, ..Default::default() }.body_force_n(0.05, 0.2);
        let v = [0.05f64.cos() * 0.2f64.cos(), 0.2f64.sin(), 0.05f64.sin() * 0.2f64.cos()];
        assert!((s[0] * v[0] + s[1] * v[1] + s[2] * v[2]).abs() < 1e-12);
    }

    #[test]
    fn thrust_below_the_cg_pitches_nose_up() {
        let m = conf1();
        let (t, mt) = thrust(&m, 0.5, 0.41271);
        assert!((t - 35_000.0).abs() < 1e-9);
        assert!((mt - t * 1.42).abs() < 1e-6, "{mt}");
    }
}
