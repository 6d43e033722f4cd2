//! The turbulence response predicted from the linear model: the RMS of nz, eta, q and alpha that
//! JSBSim's Milspec or Tustin turbulence (FGWinds) should produce at the paper's flight condition,
//! as the stationary frequency-domain integral of the gust spectra through the linearized
//! coupled model, and as the covariance of a finite run from trim. Derivation: docs/turbulence.md.
//! Pure: a model in, numbers out.

use nalgebra::{Complex, DMatrix, DVector, Matrix3, Vector3};

use crate::atmosphere::{G0_M_S2, geometric_from_geopotential_m};
use crate::flex::{FlexError, FlexStateSpace, Level, Loads};
use crate::model::AircraftModel;
use crate::reference::coupled::CoupledModel;
use crate::reference::rigid::{self, AeroForces, Controls, RigidState};
use crate::reference::trim::{Trim, TrimError, trim_level};
use crate::units::M_PER_FT;

/// JSBSim's two MIL-F-8785C turbulence forms (`atmosphere/turb-type` 3 and 4).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TurbulenceForm {
    /// turb-type 3: first-order discrete filters for every component (v and w at twice the
    /// corner frequency of u, not the textbook second-order Dryden form).
    Milspec,
    /// turb-type 4: bilinear (Tustin) discretizations of the Dryden filters (v and w second order).
    Tustin,
}

/// JSBSim's turbulence settings, as a script sets them, and its frame time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Dryden {
    pub form: TurbulenceForm,
    /// `atmosphere/turbulence/milspec/windspeed_at_20ft_AGL-fps` (only matters below 2000 ft).
    pub windspeed_at_20ft_fps: f64,
    /// `atmosphere/turbulence/milspec/severity`: the probability-of-exceedance row, 1 to 7.
    pub severity: u32,
    /// JSBSim's frame time (FGWinds runs every frame).
    pub dt_s: f64,
    /// FGWinds' wind azimuth psiw (`atmosphere/psiw-rad`), which turns u and v, and p and q,
    /// about the vertical: it follows the steady wind's direction, so with a zero wind it is
    /// whatever the round-off left in JSBSim's initial wind (0 or pi in the generated runs, see
    /// docs/turbulence.md). At pi the pitch gust q_g enters with the opposite sign to w_g's.
    pub psiw_rad: f64,
}

#[derive(Debug, thiserror::Error)]
pub enum TurbulenceError {
    #[error("turbulence severity {0}: JSBSim's probability-of-exceedance table has rows 1 to 7 (0 switches it off)")]
    Severity(u32),
    #[error("frame time {0} s must be finite, > 0 and below the gust filters' time constants")]
    TimeStep(f64),
    #[error("wind speed at 20 ft {0} ft/s must be finite and >= 0")]
    Windspeed(f64),
    #[error("wind azimuth {0} rad must be finite")]
    Azimuth(f64),
    #[error("the run window {from_s} s to {to_s} s must satisfy 0 <= from < to")]
    Window { from_s: f64, to_s: f64 },
    #[error("the frequency integral did not converge: relative error {error:.2e} after {intervals} intervals")]
    Quadrature { error: f64, intervals: usize },
    #[error("the Schur decomposition of the {0}x{0} gust-driven state matrix did not converge")]
    Eigenvalues(usize),
    #[error("the linear model has a pole at {re:.3e} {im:+.3e}i rad/s on the imaginary axis: no stationary variance")]
    MarginalPole { re: f64, im: f64 },
    #[error(transparent)]
    Model(#[from] FlexError),
    #[error(transparent)]
    Trim(#[from] TrimError),
}

/// What FGWinds computes from the settings at the flight condition, in its units (ft, s).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct GustParameters {
    pub altitude_ft: f64,
    pub airspeed_fps: f64,
    pub wingspan_ft: f64,
    pub sigma_u_fps: f64,
    /// The lateral intensity: JSBSim drives v with sigma_u.
    pub sigma_v_fps: f64,
    pub sigma_w_fps: f64,
    pub l_u_ft: f64,
    pub l_w_ft: f64,
    pub l_p_ft: f64,
    pub sigma_p_rad_s: f64,
}

/// The gust inputs, in the order of [`GUST_INPUTS`]: JSBSim's turbulence velocity in the local
/// NED frame and its rotational turbulence before the rotation into body axes.
pub const GUST_INPUTS: [(&str, &str); 6] =
    [("u_g", "m/s"), ("v_g", "m/s"), ("w_g", "m/s"), ("p_g", "rad/s"), ("q_g", "rad/s"), ("r_g", "rad/s")];

/// The independent white-noise sources of both forms: u, v, w and p each have their own; q is
/// made from w and r from v.
pub const SOURCES: [&str; 4] = ["u", "v", "w", "p"];

/// RMS values of the outputs the runs record.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Rms {
    /// nz about its trim value, g.
    pub nz_g: f64,
    /// eta_i about the static equilibrium (all zero at the rigid level).
    pub eta: Vec<f64>,
    /// The body pitch rate.
    pub q_rad_s: f64,
    /// The air-relative angle of attack (JSBSim's aero/alpha-rad, the turbulence included).
    pub alpha_rad: f64,
}

/// The stationary prediction: the frequency-domain integral of the continuous-time spectra.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct TurbulencePrediction {
    pub nz_rms_g: f64,
    pub eta_rms: Vec<f64>,
    pub q_rms_rad_s: f64,
    pub alpha_rms_rad: f64,
    /// The nz variance (g^2) each source of [`SOURCES`] contributes (they are independent).
    pub nz_variance_by_source: [f64; 4],
    pub gust: GustParameters,
    /// The trim the model was linearized at.
    pub trim_nz_g: f64,
}

/// JSBSim's probability-of-exceedance table of turbulence intensity (ft/s) over altitude (ft),
/// rows severity 1 to 7 (MIL-F-8785C, Fig. 7), as FGWinds tabulates it.
const POE_ALTITUDES_FT: [f64; 12] =
    [500.0, 1750.0, 3750.0, 7500.0, 15000.0, 25000.0, 35000.0, 45000.0, 55000.0, 65000.0, 75000.0, 80000.0];
const POE_SIGMA_FPS: [[f64; 12]; 7] = [
    [3.2, 2.2, 1.5, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    [4.2, 3.6, 3.3, 1.6, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    [6.6, 6.9, 7.4, 6.7, 4.6, 2.7, 0.4, 0.0, 0.0, 0.0, 0.0, 0.0],
    [8.6, 9.6, 10.6, 10.1, 8.0, 6.6, 5.0, 4.2, 2.7, 0.0, 0.0, 0.0],
    [11.8, 13.0, 16.0, 15.1, 11.6, 9.7, 8.1, 8.2, 7.9, 4.9, 3.2, 2.1],
    [15.6, 17.6, 23.0, 23.6, 22.1, 20.0, 16.0, 15.1, 12.1, 7.9, 6.2, 5.1],
    [18.7, 21.5, 28.4, 30.2, 30.7, 31.0, 25.2, 23.1, 17.5, 10.7, 8.4, 7.2],
];

/// The table's value: linear in altitude, held beyond its ends (as JSBSim's tables are).
fn poe_sigma_fps(severity: u32, h_ft: f64) -> f64 {
    let row = &POE_SIGMA_FPS[severity as usize - 1];
    let hs = &POE_ALTITUDES_FT;
    if h_ft <= hs[0] {
        return row[0];
    }
    match hs.iter().position(|&x| x >= h_ft) {
        None => row[hs.len() - 1],
        Some(i) => row[i - 1] + (h_ft - hs[i - 1]) / (hs[i] - hs[i - 1]) * (row[i] - row[i - 1]),
    }
}

impl Dryden {
    fn check(&self) -> Result<(), TurbulenceError> {
        if !(1..=7).contains(&self.severity) {
            return Err(TurbulenceError::Severity(self.severity));
        }
        if !(self.windspeed_at_20ft_fps.is_finite() && self.windspeed_at_20ft_fps >= 0.0) {
            return Err(TurbulenceError::Windspeed(self.windspeed_at_20ft_fps));
        }
        if !self.psiw_rad.is_finite() {
            return Err(TurbulenceError::Azimuth(self.psiw_rad));
        }
        Ok(())
    }

    /// FGWinds' intensities and scale lengths at altitude `h_ft` and airspeed `v_fps` for a
    /// wingspan `b_ft`: the low-altitude forms below 1000 ft, a blend to 2000 ft, above it the
    /// table at the severity and L = 1750 ft.
    pub fn parameters(&self, h_ft: f64, v_fps: f64, b_ft: f64) -> Result<GustParameters, TurbulenceError> {
        self.check()?;
        let h = h_ft.max(10.0);
        let w20 = self.windspeed_at_20ft_fps;
        let (l_u, l_w, sig_u, sig_w) = if h <= 1000.0 {
            let f = 0.177 + 0.000823 * h;
            (h / f.powf(1.2), h, 0.1 * w20 / f.powf(0.4), 0.1 * w20)
        } else if h <= 2000.0 {
            let l = 1000.0 + (h - 1000.0) / 1000.0 * 750.0;
            let s = 0.1 * w20 + (h - 1000.0) / 1000.0 * (poe_sigma_fps(self.severity, h) - 0.1 * w20);
            (l, l, s, s)
        } else {
            let s = poe_sigma_fps(self.severity, h);
            (1750.0, 1750.0, s, s)
        };
        Ok(GustParameters {
            altitude_ft: h_ft,
            airspeed_fps: v_fps,
            wingspan_ft: b_ft,
            sigma_u_fps: sig_u,
            sigma_v_fps: sig_u,
            sigma_w_fps: sig_w,
            l_u_ft: l_u,
            l_w_ft: l_w,
            l_p_ft: (l_w * b_ft).sqrt() / 2.6,
            sigma_p_rad_s: 1.9 / (l_w * b_ft).sqrt() * sig_w,
        })
    }
}

/// A linear gust filter `z_dot = F z + G nu`, `g = H z` (continuous, unit white noise), or
/// `z_k = F z_(k-1) + G nu_k`, `g_k = H z_k` (discrete, unit-variance normal numbers). The gust
/// is in SI, in the order of [`GUST_INPUTS`]; the noise in the order of [`SOURCES`].
#[derive(Debug, Clone)]
pub struct GustFilter {
    pub f: DMatrix<f64>,
    pub g: DMatrix<f64>,
    pub h: DMatrix<f64>,
}

/// Time constants (s) and the q and r gains (1/ft) of both forms.
struct Taus {
    u: f64,
    w: f64,
    p: f64,
    q: f64,
    r: f64,
}

fn taus(g: &GustParameters) -> Taus {
    let (v, b) = (g.airspeed_fps, g.wingspan_ft);
    let pi = std::f64::consts::PI;
    Taus { u: g.l_u_ft / v, w: g.l_w_ft / v, p: g.l_p_ft / v, q: 4.0 * b / (pi * v), r: 3.0 * b / (pi * v) }
}

/// The continuous limit of either form (T -> 0): the spectra the discrete filters approach.
/// Milspec: first order in u and p at 1/tau, in v and w at 2/tau; Tustin: the same u and p, and
/// v and w the second-order Dryden filter at 1/tau. Both: q = (s/V) / (1 + tau_q s) w and
/// r = (s/V) / (1 + tau_r s) v.
pub fn continuous_filter(form: TurbulenceForm, g: &GustParameters) -> GustFilter {
    let t = taus(g);
    let (v_fps, ft) = (g.airspeed_fps, M_PER_FT);
    let first_order = |tau: f64, sigma: f64| (-1.0 / tau, sigma * (2.0 / tau).sqrt());
    match form {
        TurbulenceForm::Milspec => {
            // z = [u, v, w, p, q, r] in ft/s and rad/s.
            let mut f = DMatrix::zeros(6, 6);
            let mut gm = DMatrix::zeros(6, 4);
            for (i, src, tau, sigma) in [
                (0, 0, t.u, g.sigma_u_fps),
                (1, 1, t.u / 2.0, g.sigma_v_fps),
                (2, 2, t.w / 2.0, g.sigma_w_fps),
                (3, 3, t.p, g.sigma_p_rad_s),
            ] {
                let (a, b) = first_order(tau, sigma);
                f[(i, i)] = a;
                gm[(i, src)] = b;
            }
            // q_dot = -q / tau_q + (pi / 4b) w_dot; r_dot = -r / tau_r + (pi / 3b) v_dot.
            let kq = 1.0 / (v_fps * t.q);
            let kr = 1.0 / (v_fps * t.r);
            for (row, tau, k, from) in [(4, t.q, kq, 2), (5, t.r, kr, 1)] {
                f[(row, row)] = -1.0 / tau;
                for j in 0..6 {
                    f[(row, j)] += k * f[(from, j)];
                }
                for j in 0..4 {
                    gm[(row, j)] += k * gm[(from, j)];
                }
            }
            let h = DMatrix::from_diagonal(&DVector::from_row_slice(&[ft, ft, ft, 1.0, 1.0, 1.0]));
            GustFilter { f, g: gm, h }
        }
        TurbulenceForm::Tustin => {
            // z = [u, v, v1, w, w1, p, q, r]: sigma sqrt(3 omega) (s + omega / sqrt3) / (s + omega)^2
            // as x1_dot = -omega x1 + nu, x2_dot = -omega x2 + x1, g = sigma sqrt(3 omega) (x1 +
            // (omega / sqrt3 - omega) x2).
            let mut f = DMatrix::zeros(8, 8);
            let mut gm = DMatrix::zeros(8, 4);
            let mut h = DMatrix::zeros(6, 8);
            let (a, b) = first_order(t.u, g.sigma_u_fps);
            f[(0, 0)] = a;
            gm[(0, 0)] = b;
            h[(0, 0)] = ft;
            let (a, b) = first_order(t.p, g.sigma_p_rad_s);
            f[(5, 5)] = a;
            gm[(5, 3)] = b;
            h[(3, 5)] = 1.0;
            // The outputs v and w as rows over z (ft/s), to build q and r from their rates.
            let mut out = DMatrix::<f64>::zeros(2, 8);
            for (k, (x1, src, omega, sigma)) in
                [(1, 1, 1.0 / t.u, g.sigma_v_fps), (3, 2, 1.0 / t.w, g.sigma_w_fps)].into_iter().enumerate()
            {
                f[(x1, x1)] = -omega;
                f[(x1 + 1, x1 + 1)] = -omega;
                f[(x1 + 1, x1)] = 1.0;
                gm[(x1, src)] = 1.0;
                let c = sigma * (3.0 * omega).sqrt();
                out[(k, x1)] = c;
                out[(k, x1 + 1)] = c * (omega / 3f64.sqrt() - omega);
            }
            for (k, gust_row) in [(0, 1), (1, 2)] {
                for j in 0..8 {
                    h[(gust_row, j)] = ft * out[(k, j)];
                }
            }
            // q_dot = -q / tau_q + w_dot / (V tau_q), r likewise from v (w_dot = out F z + out G nu).
            let (of, og) = (&out * &f, &out * &gm);
            for (row, tau, k) in [(6, t.q, 1), (7, t.r, 0)] {
                f[(row, row)] = -1.0 / tau;
                let gain = 1.0 / (v_fps * tau);
                for j in 0..8 {
                    f[(row, j)] += gain * of[(k, j)];
                }
                for j in 0..4 {
                    gm[(row, j)] += gain * og[(k, j)];
                }
            }
            h[(4, 6)] = 1.0;
            h[(5, 7)] = 1.0;
            GustFilter { f, g: gm, h }
        }
    }
}

/// FGWinds' own recursions at frame time `dt_s`, sample for sample.
pub fn discrete_filter(form: TurbulenceForm, g: &GustParameters, dt_s: f64) -> Result<GustFilter, TurbulenceError> {
    let t = taus(g);
    // Milspec's v and w factors (1 - 2T/tau) must stay a contraction.
    if !(dt_s.is_finite() && dt_s > 0.0 && dt_s < t.u.min(t.w).min(t.p).min(t.q).min(t.r) / 2.0) {
        return Err(TurbulenceError::TimeStep(dt_s));
    }
    let (v_fps, b, ft, tv) = (g.airspeed_fps, g.wingspan_ft, M_PER_FT, dt_s);
    let pi = std::f64::consts::PI;
    match form {
        TurbulenceForm::Milspec => {
            // z = [u, v, w, p, q, r] of this frame.
            let mut f = DMatrix::zeros(6, 6);
            let mut gm = DMatrix::zeros(6, 4);
            for (i, k, tau, sigma) in [
                (0, 1.0, t.u, g.sigma_u_fps),
                (1, 2.0, t.u, g.sigma_v_fps),
                (2, 2.0, t.w, g.sigma_w_fps),
                (3, 1.0, t.p, g.sigma_p_rad_s),
            ] {
                f[(i, i)] = 1.0 - k * tv / tau;
                gm[(i, i)] = sigma * (2.0 * k * tv / tau).sqrt();
            }
            // q_k = (1 - T/tau_q) q + pi/(4b) (w_k - w_(k-1)), w_k from the row above.
            for (row, tau, k, from) in [(4, t.q, pi / (4.0 * b), 2), (5, t.r, pi / (3.0 * b), 1)] {
                f[(row, row)] = 1.0 - tv / tau;
                f[(row, from)] = k * (f[(from, from)] - 1.0);
                gm[(row, from)] = k * gm[(from, from)];
            }
            let h = DMatrix::from_diagonal(&DVector::from_row_slice(&[ft, ft, ft, 1.0, 1.0, 1.0]));
            Ok(GustFilter { f, g: gm, h })
        }
        TurbulenceForm::Tustin => {
            // z = [u, nu_u, v, v1, nu_v, nu_v1, w, w1, nu_w, nu_w1, p, nu_p, q, r]: each value of
            // this frame with the history its recursion reads at the next.
            let n = 14;
            let (mut f, mut gm) = (DMatrix::zeros(n, n), DMatrix::zeros(n, 4));
            let cbl = |tau: f64| 1.0 / tau / (tv / 2.0 / tau).tan();
            let c_bl = cbl(t.u);
            // u and p: x_k = -(1 - C tau)/(1 + C tau) x + sigma sqrt(2 tau / T)/(1 + C tau) (nu_k + nu).
            for (x, nu, src, tau, c, sigma) in
                [(0, 1, 0, t.u, c_bl, g.sigma_u_fps), (10, 11, 3, t.p, cbl(t.p), g.sigma_p_rad_s)]
            {
                let k = sigma * (2.0 * tau / tv).sqrt() / (1.0 + c * tau);
                f[(x, x)] = -(1.0 - c * tau) / (1.0 + c * tau);
                f[(x, nu)] = k;
                gm[(x, src)] = k;
                gm[(nu, src)] = 1.0;
            }
            // v and w: both at JSBSim's C_BL of tau_u, omega_v = V/L_u, omega_w = V/L_w.
            for (x, src, omega, sigma) in [(2, 1, 1.0 / t.u, g.sigma_v_fps), (6, 2, 1.0 / t.w, g.sigma_w_fps)] {
                let (x1, nu, nu1) = (x + 1, x + 2, x + 3);
                let d = (omega + c_bl).powi(2);
                let k = sigma * (3.0 * omega / tv).sqrt() / d;
                let s3 = 3f64.sqrt();
                f[(x, x)] = -2.0 * (omega * omega - c_bl * c_bl) / d;
                f[(x, x1)] = -(omega - c_bl).powi(2) / d;
                f[(x, nu)] = k * 2.0 / s3 * omega;
                f[(x, nu1)] = k * (omega / s3 - c_bl);
                gm[(x, src)] = k * (c_bl + omega / s3);
                f[(x1, x)] = 1.0;
                gm[(nu, src)] = 1.0;
                f[(nu1, nu)] = 1.0;
            }
            // q from w (rows 6, 7), r from v (rows 2, 3).
            for (row, bb, from) in [(12, 4.0 * b / pi, 6), (13, 3.0 * b / pi, 2)] {
                let c = cbl(bb / v_fps);
                let den = 1.0 + bb * c / v_fps;
                let k = c / v_fps / den;
                f[(row, row)] = -(1.0 - bb * c / v_fps) / den;
                // k (x_k - x_(k-1)) with x_k = F[from] z + G[from] nu.
                for j in 0..n {
                    f[(row, j)] += k * f[(from, j)];
                }
                f[(row, from)] -= k;
                for j in 0..4 {
                    gm[(row, j)] += k * gm[(from, j)];
                }
            }
            let mut h = DMatrix::zeros(6, n);
            for (i, j, s) in [(0, 0, ft), (1, 2, ft), (2, 6, ft), (3, 10, 1.0), (4, 12, 1.0), (5, 13, 1.0)] {
                h[(i, j)] = s;
            }
            Ok(GustFilter { f, g: gm, h })
        }
    }
}

/// The filter with its gust turned by FGWinds' wind azimuth: north = c u + s v, east = -s u + c
/// v, and p, q likewise (down and r stay).
fn turned(mut filter: GustFilter, psiw_rad: f64) -> GustFilter {
    let (s, c) = psiw_rad.sin_cos();
    let mut rot = DMatrix::<f64>::identity(6, 6);
    for (a, b) in [(0, 1), (3, 4)] {
        rot[(a, a)] = c;
        rot[(a, b)] = s;
        rot[(b, a)] = -s;
        rot[(b, b)] = c;
    }
    filter.h = rot * filter.h;
    filter
}

/// The 3-2-1 direction cosines from the local NED frame to body axes (JSBSim's Tl2b).
fn local_to_body(phi: f64, theta: f64, psi: f64) -> Matrix3<f64> {
    let (sf, cf) = phi.sin_cos();
    let (st, ct) = theta.sin_cos();
    let (sp, cp) = psi.sin_cos();
    Matrix3::new(
        ct * cp,
        ct * sp,
        -st,
        sf * st * cp - cf * sp,
        sf * st * sp + cf * cp,
        sf * ct,
        cf * st * cp + sf * sp,
        cf * st * sp - sf * cp,
        cf * ct,
    )
}

/// What one evaluation in a gust gives: the state derivative and the recorded outputs.
#[derive(Debug, Clone)]
pub struct GustEvaluation {
    pub x_dot: DVector<f64>,
    pub nz: f64,
    pub eta: DVector<f64>,
    /// The air-relative angle of attack.
    pub alpha_air_rad: f64,
}

/// `f(x, u, g)`: the coupled model with the air moving at `gust` ([`GUST_INPUTS`]) as JSBSim's
/// turbulence moves it. The state's V, alpha and beta are the inertial velocity (what JSBSim
/// integrates); the aerodynamics and the flexible subsystem see the air-relative V, alpha, beta
/// and rates; the forces act on the inertial motion; alpha_dot and beta_dot in the aerodynamics
/// are the inertial ones, as JSBSim's formula (the accelerations of the inertial velocity) makes
/// them. At zero gust this is [`CoupledModel::evaluate`].
pub fn evaluate_in_gust(
    coupled: &CoupledModel,
    x: &DVector<f64>,
    controls: &Controls,
    gust: &[f64; 6],
) -> Result<GustEvaluation, FlexError> {
    let model = coupled.model;
    let s = RigidState::from_slice(x.as_slice());
    let (sa, ca) = s.alpha_rad.sin_cos();
    let (sb, cb) = s.beta_rad.sin_cos();
    let tl2b = local_to_body(s.phi_rad, s.theta_rad, s.psi_rad);
    let inertial = Vector3::new(ca * cb, sb, sa * cb) * s.v_m_s;
    let air = inertial - tl2b * Vector3::new(gust[0], gust[1], gust[2]);
    let turb_rates = tl2b * Vector3::new(gust[3], gust[4], gust[5]);
    let seen = RigidState {
        v_m_s: air.norm(),
        alpha_rad: air[2].atan2(air[0]),
        beta_rad: air[1].atan2(air[0].hypot(air[2])),
        p_rad_s: s.p_rad_s - turb_rates[0],
        q_rad_s: s.q_rad_s - turb_rates[1],
        r_rad_s: s.r_rad_s - turb_rates[2],
        ..s
    };
    let flow = coupled.flow(&seen)?;
    let u = CoupledModel::flex_inputs(&seen, controls)?.to_vector();
    let nm = model.n_modes();
    let (loads, eta, flex_dot) = match coupled.level {
        Level::Rigid => (Loads::default(), DVector::zeros(nm), DVector::zeros(0)),
        Level::QuasiStatic => {
            let space = FlexStateSpace::new(model, &coupled.zeta, flow)?;
            let y = &space.static_loads * &u;
            (Loads::from_slice(y.as_slice()), &space.static_gain * &u, DVector::zeros(0))
        }
        Level::Dynamic => {
            let space = FlexStateSpace::new(model, &coupled.zeta, flow)?;
            let xf = x.rows(RigidState::LEN, 4 * nm).into_owned();
            let y = &space.c * &xf + &space.d * &u;
            (Loads::from_slice(y.as_slice()), xf.rows(0, nm).into_owned(), &space.a * &xf + &space.b * &u)
        }
    };
    let (t, mt) = rigid::thrust(model, controls.throttle, flow.density_kg_m3());
    let qd = flow.dynamic_pressure_pa();
    // The columns of the wind-to-body rotation at the inertial alpha and beta, to write the body
    // force along the axes the equations of motion use.
    let unit = |a: AeroForces| Vector3::from(a.body_force_n(s.alpha_rad, s.beta_rad));
    let to_body = nalgebra::Matrix3::from_columns(&[
        unit(AeroForces { drag_n: -1.0, ..Default::default() }),
        unit(AeroForces { side_n: 1.0, ..Default::default() }),
        unit(AeroForces { lift_n: -1.0, ..Default::default() }),
    ]);
    let forces = |ad: f64, bd: f64| {
        let aero = rigid::rigid_aero(model, &seen, ad, bd, &controls.surfaces, qd).plus(&loads);
        let body = Vector3::from(aero.body_force_n(seen.alpha_rad, seen.beta_rad));
        let w = to_body.transpose() * body;
        let inertial_axes = AeroForces { drag_n: -w[0], side_n: w[1], lift_n: -w[2], ..aero };
        (inertial_axes, body)
    };
    let rigid_dot = |ad: f64, bd: f64| rigid::derivatives(model, &s, &forces(ad, bd).0, t, mt, coupled.thrust);
    // Affine in (alpha_dot, beta_dot), as in CoupledModel::evaluate.
    let (f0, fa, fb) = (rigid_dot(0.0, 0.0), rigid_dot(1.0, 0.0), rigid_dot(0.0, 1.0));
    let m = nalgebra::Matrix2::new(
        1.0 - (fa.alpha_rad - f0.alpha_rad),
        -(fb.alpha_rad - f0.alpha_rad),
        -(fa.beta_rad - f0.beta_rad),
        1.0 - (fb.beta_rad - f0.beta_rad),
    );
    let sol =
        m.lu().solve(&nalgebra::Vector2::new(f0.alpha_rad, f0.beta_rad)).ok_or(FlexError::SingularFlowAngleRates {
            speed_m_s: flow.speed_m_s(),
            density_kg_m3: flow.density_kg_m3(),
        })?;
    let (inertial_axes, body) = forces(sol[0], sol[1]);
    let rd = rigid::derivatives(model, &s, &inertial_axes, t, mt, coupled.thrust);
    let mut x_dot = DVector::zeros(coupled.n_states());
    x_dot.rows_mut(0, RigidState::LEN).copy_from_slice(&rd.to_array());
    if coupled.level == Level::Dynamic {
        x_dot.rows_mut(RigidState::LEN, flex_dot.len()).copy_from(&flex_dot);
    }
    // Thrust is along body x: body z holds aerodynamics only.
    let nz = -body[2] / (model.mass.mass_kg * G0_M_S2);
    Ok(GustEvaluation { x_dot, nz, eta, alpha_air_rad: seen.alpha_rad })
}

/// The linear model in gusts about a trim, psi left out (it feeds nothing back): `x_dot = A x +
/// B g`, `y = C x + D g` with `g` as [`GUST_INPUTS`] and `y = [nz, eta_1..n, q, alpha_air]`.
#[derive(Debug, Clone)]
pub struct GustModel {
    pub a: DMatrix<f64>,
    pub b: DMatrix<f64>,
    pub c: DMatrix<f64>,
    pub d: DMatrix<f64>,
    /// The outputs at trim.
    pub y0: DVector<f64>,
}

/// The index of psi in the state, which [`linearize_gusts`] leaves out.
const PSI: usize = 8;

/// Central differences of [`evaluate_in_gust`] about `trim` (a trim of `coupled`), steps as in
/// the project's linearization.
pub fn linearize_gusts(coupled: &CoupledModel, trim: &Trim) -> Result<GustModel, FlexError> {
    let outputs = |x: &DVector<f64>, g: &[f64; 6]| -> Result<(DVector<f64>, DVector<f64>), FlexError> {
        let e = evaluate_in_gust(coupled, x, &trim.controls, g)?;
        let nm = coupled.model.n_modes();
        let mut y = DVector::zeros(nm + 3);
        y[0] = e.nz;
        y.rows_mut(1, nm).copy_from(&e.eta);
        y[nm + 1] = x[4];
        y[nm + 2] = e.alpha_air_rad;
        Ok((e.x_dot, y))
    };
    let x0 = trim.state.clone();
    let keep: Vec<usize> = (0..x0.len()).filter(|&i| i != PSI).collect();
    let (n, p) = (keep.len(), coupled.model.n_modes() + 3);
    let (_, y0) = outputs(&x0, &[0.0; 6])?;
    let (mut a, mut c) = (DMatrix::zeros(n, n), DMatrix::zeros(p, n));
    let step = |v: f64| 1e-6 * v.abs().max(1.0);
    for (jj, &j) in keep.iter().enumerate() {
        let h = step(x0[j]);
        let (mut xp, mut xm) = (x0.clone(), x0.clone());
        xp[j] += h;
        xm[j] -= h;
        let ((fp, yp), (fm, ym)) = (outputs(&xp, &[0.0; 6])?, outputs(&xm, &[0.0; 6])?);
        let col = (fp - fm) / (2.0 * h);
        a.set_column(jj, &DVector::from_iterator(n, keep.iter().map(|&i| col[i])));
        c.set_column(jj, &((yp - ym) / (2.0 * h)));
    }
    let (mut b, mut d) = (DMatrix::zeros(n, 6), DMatrix::zeros(p, 6));
    for j in 0..6 {
        // 1e-3 m/s and 1e-6 rad/s: small against the flow, large against rounding.
        let h = if j < 3 { 1e-3 } else { 1e-6 };
        let (mut gp, mut gm) = ([0.0; 6], [0.0; 6]);
        gp[j] = h;
        gm[j] = -h;
        let ((fp, yp), (fm, ym)) = (outputs(&x0, &gp)?, outputs(&x0, &gm)?);
        let col = (fp - fm) / (2.0 * h);
        b.set_column(j, &DVector::from_iterator(n, keep.iter().map(|&i| col[i])));
        d.set_column(j, &((yp - ym) / (2.0 * h)));
    }
    Ok(GustModel { a, b, c, d, y0 })
}

/// The gust model driven through a filter: `s_dot = A s + B nu`, `y = C s`, `s = [x, z]`.
fn augment(plant: &GustModel, filter: &GustFilter) -> (DMatrix<f64>, DMatrix<f64>, DMatrix<f64>) {
    let (n, nz) = (plant.a.nrows(), filter.f.nrows());
    let mut a = DMatrix::zeros(n + nz, n + nz);
    a.view_mut((0, 0), (n, n)).copy_from(&plant.a);
    a.view_mut((0, n), (n, nz)).copy_from(&(&plant.b * &filter.h));
    a.view_mut((n, n), (nz, nz)).copy_from(&filter.f);
    let mut b = DMatrix::zeros(n + nz, filter.g.ncols());
    b.view_mut((n, 0), (nz, filter.g.ncols())).copy_from(&filter.g);
    let mut c = DMatrix::zeros(plant.c.nrows(), n + nz);
    c.view_mut((0, 0), (plant.c.nrows(), n)).copy_from(&plant.c);
    c.view_mut((0, n), (plant.c.nrows(), nz)).copy_from(&(&plant.d * &filter.h));
    (a, b, c)
}

/// Seven-point Gauss and fifteen-point Kronrod nodes on [-1, 1] (the Kronrod nodes at odd
/// indices are the Gauss ones).
const GK_NODES: [f64; 8] = [
    0.991_455_371_120_812_6,
    0.949_107_912_342_758_5,
    0.864_864_423_359_769_1,
    0.741_531_185_599_394_4,
    0.586_087_235_467_691_1,
    0.405_845_151_377_397_2,
    0.207_784_955_007_898_5,
    0.0,
];
const K_WEIGHTS: [f64; 8] = [
    0.022_935_322_010_529_22,
    0.063_092_092_629_978_55,
    0.104_790_010_322_250_2,
    0.140_653_259_715_525_9,
    0.169_004_726_639_267_9,
    0.190_350_578_064_785_4,
    0.204_432_940_075_298_9,
    0.209_482_141_084_728,
];
const G_WEIGHTS: [f64; 4] =
    [0.129_484_966_168_869_7, 0.279_705_391_489_276_7, 0.381_830_050_505_118_9, 0.417_959_183_673_469_4];

/// One Gauss-Kronrod panel of a vector integrand over [lo, hi]: (Kronrod, |Kronrod - Gauss|).
fn gk15(f: &mut impl FnMut(f64) -> DVector<f64>, lo: f64, hi: f64, p: usize) -> (DVector<f64>, DVector<f64>) {
    let (mid, half) = ((lo + hi) / 2.0, (hi - lo) / 2.0);
    let (mut k, mut g) = (DVector::zeros(p), DVector::zeros(p));
    for i in 0..8 {
        let xs: &[f64] = if i == 7 { &[mid] } else { &[mid - half * GK_NODES[i], mid + half * GK_NODES[i]] };
        for &x in xs {
            let v = f(x);
            k += &v * K_WEIGHTS[i];
            if i % 2 == 1 {
                g += &v * G_WEIGHTS[i / 2];
            }
        }
    }
    let err = (&k - &g).abs() * half;
    (k * half, err)
}

/// The stationary variances of `y = C s` for `s_dot = A s + B nu`, nu unit white noise (two-sided
/// spectral density 1): `(1/pi) * integral over w > 0 of |C (jw - A)^-1 B|^2`, by columns of B
/// (one matrix of outputs by noise sources). Adaptive Gauss-Kronrod between breakpoints at the
/// poles' frequencies, the tail mapped onto a finite interval.
pub fn variance_by_frequency(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    c: &DMatrix<f64>,
) -> Result<DMatrix<f64>, TurbulenceError> {
    let n = a.nrows();
    let (p, m) = (c.nrows(), b.ncols());
    let poles = nalgebra::Schur::try_new(a.clone(), 1e-14, 10_000)
        .ok_or(TurbulenceError::Eigenvalues(n))?
        .complex_eigenvalues();
    let scale = poles.iter().map(|l| l.norm()).fold(1e-3, f64::max);
    let mut breaks = vec![0.0];
    for l in poles.iter() {
        if l.re.abs() <= 1e-12 * scale {
            return Err(TurbulenceError::MarginalPole { re: l.re, im: l.im });
        }
        let (w0, width) = (l.im.abs(), l.re.abs());
        for k in [-10.0, -3.0, -1.0, 0.0, 1.0, 3.0, 10.0] {
            breaks.push((w0 + k * width).max(0.0));
        }
    }
    let top = 10.0 * scale;
    breaks.retain(|w| *w <= top);
    breaks.push(top);
    breaks.sort_by(f64::total_cmp);
    breaks.dedup_by(|x, y| (*x - *y).abs() <= 1e-9 * top);

    let bc = b.map(|v| Complex::new(v, 0.0));
    let cc = c.map(|v| Complex::new(v, 0.0));
    let ac = a.map(|v| Complex::new(v, 0.0));
    let pm = p * m;
    // The integrand at w, all output-source pairs (column-major p x m).
    let response = |w: f64| -> DVector<f64> {
        let mut sys = -&ac;
        for i in 0..n {
            sys[(i, i)] += Complex::new(0.0, w);
        }
        match sys.lu().solve(&bc) {
            Some(x) => DVector::from_iterator(pm, (&cc * x).iter().map(|z| z.norm_sqr())),
            None => DVector::from_element(pm, f64::NAN),
        }
    };
    // On [top, inf): w = top / t, dw = top / t^2 dt, t in (0, 1].
    let mut integrand = |x: f64| -> DVector<f64> {
        if x <= 1.0 {
            if x <= 0.0 { DVector::zeros(pm) } else { response(top / x) * (top / (x * x)) }
        } else {
            response(x - 1.0)
        }
    };
    // Segments in one coordinate: [0, 1] the mapped tail, [1, 1 + top] the finite range.
    let mut edges = vec![0.0];
    edges.extend(breaks.iter().map(|w| 1.0 + w));
    let mut first: Vec<(f64, f64, DVector<f64>, DVector<f64>)> = Vec::new();
    for pair in edges.windows(2) {
        let (k, e) = gk15(&mut integrand, pair[0], pair[1], pm);
        first.push((pair[0], pair[1], k, e));
    }
    let (mut total, mut err) = (DVector::<f64>::zeros(pm), DVector::<f64>::zeros(pm));
    for q in &first {
        total += &q.2;
        err += &q.3;
    }
    // Each output-source pair's error counts against its output's total over the sources (a
    // source may contribute nothing); the first pass's totals rank the panels.
    let out_totals = |t: &DVector<f64>| -> Vec<f64> { (0..p).map(|i| (0..m).map(|j| t[j * p + i]).sum()).collect() };
    let weights: Vec<f64> = out_totals(&total).iter().map(|t| if *t > 0.0 { 1.0 / t } else { 0.0 }).collect();
    let score = |e: &DVector<f64>| (0..pm).map(|k| e[k] * weights[k % p]).fold(0.0, f64::max);
    let mut heap: std::collections::BinaryHeap<Panel> =
        first.into_iter().map(|(lo, hi, k, e)| Panel { score: score(&e), lo, hi, value: k, error: e }).collect();
    const RTOL: f64 = 1e-7;
    const MAX_PANELS: usize = 20_000;
    loop {
        let totals = out_totals(&total);
        let worst = (0..pm).map(|k| if totals[k % p] > 0.0 { err[k] / totals[k % p] } else { 0.0 }).fold(0.0, f64::max);
        if !worst.is_finite() || !total.iter().all(|v| v.is_finite()) || heap.len() >= MAX_PANELS {
            return Err(TurbulenceError::Quadrature { error: worst, intervals: heap.len() });
        }
        if worst <= RTOL {
            let v = total / std::f64::consts::PI;
            return Ok(DMatrix::from_column_slice(p, m, v.as_slice()));
        }
        let worst_panel = heap.pop().expect("at least one panel");
        total -= &worst_panel.value;
        err -= &worst_panel.error;
        let mid = (worst_panel.lo + worst_panel.hi) / 2.0;
        for (lo, hi) in [(worst_panel.lo, mid), (mid, worst_panel.hi)] {
            let (k, e) = gk15(&mut integrand, lo, hi, pm);
            total += &k;
            err += &e;
            heap.push(Panel { score: score(&e), lo, hi, value: k, error: e });
        }
    }
}

/// A quadrature panel, ordered by its weighted error estimate.
struct Panel {
    score: f64,
    lo: f64,
    hi: f64,
    value: DVector<f64>,
    error: DVector<f64>,
}

impl PartialEq for Panel {
    fn eq(&self, other: &Self) -> bool {
        self.score.total_cmp(&other.score).is_eq()
    }
}

impl Eq for Panel {}

impl PartialOrd for Panel {
    fn partial_cmp(&self, other: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(other))
    }
}

impl Ord for Panel {
    fn cmp(&self, other: &Self) -> std::cmp::Ordering {
        self.score.total_cmp(&other.score)
    }
}

/// The coupled model as JSBSim flies it, trimmed where the generated scripts start: the paper's
/// speed at its geopotential altitude, i.e. JSBSim's geometric height of it.
fn jsbsim_trim<'a>(
    model: &'a AircraftModel,
    zeta: Vec<f64>,
    level: Level,
) -> Result<(CoupledModel<'a>, Trim), TurbulenceError> {
    let coupled = CoupledModel::as_jsbsim_flies(model, zeta, level)?;
    let fc = &model.flight;
    let trim = trim_level(&coupled, fc.speed_m_s, geometric_from_geopotential_m(fc.altitude_m))?;
    Ok((coupled, trim))
}

fn gust_parameters(model: &AircraftModel, trim: &Trim, turbulence: &Dryden) -> Result<GustParameters, TurbulenceError> {
    turbulence.parameters(trim.rigid.h_m / M_PER_FT, trim.rigid.v_m_s / M_PER_FT, model.geometry.bw_m / M_PER_FT)
}

fn rms_from_variances(v: &DVector<f64>, nm: usize) -> Rms {
    Rms {
        nz_g: v[0].sqrt(),
        eta: (1..=nm).map(|i| v[i].sqrt()).collect(),
        q_rad_s: v[nm + 1].sqrt(),
        alpha_rad: v[nm + 2].sqrt(),
    }
}

/// The stationary RMS response to JSBSim's turbulence at the paper's condition: the linear
/// model (in gusts) about the trim JSBSim starts from, driven by the continuous limit of the
/// chosen form's filters, integrated over frequency. `turbulence.dt_s` is checked against the
/// filters' time constants (the continuous limit needs it small) but not otherwise used.
pub fn predict(
    model: &AircraftModel,
    zeta: Vec<f64>,
    level: Level,
    turbulence: &Dryden,
) -> Result<TurbulencePrediction, TurbulenceError> {
    let (coupled, trim) = jsbsim_trim(model, zeta, level)?;
    let gust = gust_parameters(model, &trim, turbulence)?;
    discrete_filter(turbulence.form, &gust, turbulence.dt_s)?;
    let plant = linearize_gusts(&coupled, &trim)?;
    let (a, b, c) = augment(&plant, &turned(continuous_filter(turbulence.form, &gust), turbulence.psiw_rad));
    let by_source = variance_by_frequency(&a, &b, &c)?;
    let total = by_source.column_sum();
    let rms = rms_from_variances(&total, model.n_modes());
    let nz_by = by_source.row(0);
    Ok(TurbulencePrediction {
        nz_rms_g: rms.nz_g,
        eta_rms: rms.eta,
        q_rms_rad_s: rms.q_rad_s,
        alpha_rms_rad: rms.alpha_rad,
        nz_variance_by_source: [nz_by[0], nz_by[1], nz_by[2], nz_by[3]],
        gust,
        trim_nz_g: plant.y0[0],
    })
}

/// The RMS about trim over the frames from `from_s` to `to_s` of a run that starts at trim with
/// FGWinds' filters at rest, averaged over the ensemble: the covariance of the linear model
/// sampled at the frame time (held gusts over a frame), driven by FGWinds' own recursions,
/// propagated frame by frame. Unlike [`predict`] it holds for a finite run of an aircraft whose
/// slow modes (phugoid, spiral) never reach a stationary state.
pub fn predict_run(
    model: &AircraftModel,
    zeta: Vec<f64>,
    level: Level,
    turbulence: &Dryden,
    from_s: f64,
    to_s: f64,
) -> Result<Rms, TurbulenceError> {
    if !(from_s.is_finite() && to_s.is_finite() && 0.0 <= from_s && from_s < to_s) {
        return Err(TurbulenceError::Window { from_s, to_s });
    }
    let (coupled, trim) = jsbsim_trim(model, zeta, level)?;
    let gust = gust_parameters(model, &trim, turbulence)?;
    let filter = turned(discrete_filter(turbulence.form, &gust, turbulence.dt_s)?, turbulence.psiw_rad);
    let plant = linearize_gusts(&coupled, &trim)?;
    let v = windowed_variances(&plant, &filter, turbulence.dt_s, from_s, to_s);
    Ok(rms_from_variances(&v, model.n_modes()))
}

/// The mean over frames `from_s..=to_s` of the output variances, from rest at frame 0.
fn windowed_variances(plant: &GustModel, filter: &GustFilter, dt_s: f64, from_s: f64, to_s: f64) -> DVector<f64> {
    let (n, nz) = (plant.a.nrows(), filter.f.nrows());
    // x_(k+1) = Ad x_k + Bd g_k with g_k = H z_k held over the frame; z_k = F z_(k-1) + G nu_k.
    let held = crate::flex::discretize::van_loan(&plant.a, &(&plant.b * &filter.h), dt_s);
    let mut phi = DMatrix::zeros(n + nz, n + nz);
    phi.view_mut((0, 0), (n, n)).copy_from(&held.ad);
    phi.view_mut((0, n), (n, nz)).copy_from(&held.bd);
    phi.view_mut((n, n), (nz, nz)).copy_from(&filter.f);
    let mut g = DMatrix::zeros(n + nz, filter.g.ncols());
    g.view_mut((n, 0), (nz, filter.g.ncols())).copy_from(&filter.g);
    let q = &g * g.transpose();
    let mut c = DMatrix::zeros(plant.c.nrows(), n + nz);
    c.view_mut((0, 0), (plant.c.nrows(), n)).copy_from(&plant.c);
    c.view_mut((0, n), (plant.c.nrows(), nz)).copy_from(&(&plant.d * &filter.h));
    // Frame 0 already holds one draw of the filters from their zero history.
    let mut cov = q.clone();
    let (first, last) = ((from_s / dt_s).round() as usize, (to_s / dt_s).round() as usize);
    let mut sum = DVector::zeros(c.nrows());
    for k in 0..=last {
        if k >= first {
            let cp = &c * &cov;
            for i in 0..c.nrows() {
                sum[i] += cp.row(i).dot(&c.row(i));
            }
        }
        cov = &phi * &cov * phi.transpose() + &q;
    }
    sum / (last + 1 - first) as f64
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

    fn conf(name: &str) -> AircraftModel {
        AircraftModel::load_named(&Path::new(env!("CARGO_MANIFEST_DIR")).join("aircraft"), name).unwrap()
    }

    fn milspec(severity: u32) -> Dryden {
        Dryden {
            form: TurbulenceForm::Milspec,
            windspeed_at_20ft_fps: 50.0,
            severity,
            dt_s: 1.0 / 120.0,
            psiw_rad: 0.0,
        }
    }

    /// Solves A P + P A^T + B B^T = 0 by the Kronecker form (small systems only).
    fn lyapunov(a: &DMatrix<f64>, b: &DMatrix<f64>) -> DMatrix<f64> {
        let n = a.nrows();
        let eye = DMatrix::<f64>::identity(n, n);
        let k = a.kronecker(&eye) + eye.kronecker(a);
        let q = b * b.transpose();
        let rhs = -DVector::from_column_slice(q.as_slice());
        let p = k.lu().solve(&rhs).unwrap();
        DMatrix::from_column_slice(n, n, p.as_slice())
    }

    #[test]
    fn the_frequency_integral_equals_the_lyapunov_covariance() {
        // A stable, non-normal 4-state system with a lightly damped pair and two real poles,
        // driven by two sources.
        let a = DMatrix::from_row_slice(
            4,
            4,
            &[0.0, 1.0, 0.0, 0.0, -100.0, -0.4, 2.0, 0.0, 0.0, 0.0, -3.0, 1.0, 0.5, 0.0, 0.0, -0.05],
        );
        let b = DMatrix::from_row_slice(4, 2, &[0.0, 0.0, 1.0, 0.0, 0.5, 2.0, 0.0, 1.0]);
        let c = DMatrix::from_row_slice(2, 4, &[1.0, 0.0, 0.0, 0.0, 0.3, 0.0, 1.0, -2.0]);
        let by_source = variance_by_frequency(&a, &b, &c).unwrap();
        let p = lyapunov(&a, &b);
        let expected = (&c * &p * c.transpose()).diagonal();
        for i in 0..2 {
            let got = by_source.row(i).sum();
            assert!((got - expected[i]).abs() < 1e-6 * expected[i], "output {i}: {got} against {}", expected[i]);
        }
        // Each source alone is its own Lyapunov problem.
        let p0 = lyapunov(&a, &b.columns(0, 1).into_owned());
        let e0 = (&c * &p0 * c.transpose()).diagonal();
        assert!((by_source[(1, 0)] - e0[1]).abs() < 1e-6 * e0[1]);
    }

    #[test]
    fn an_oscillator_driven_by_white_noise_has_the_textbook_variance() {
        // x_ddot + 2 zeta w x_dot + w^2 x = nu: var x = 1 / (4 zeta w^3).
        let (w, zeta) = (30.0, 0.01);
        let a = DMatrix::from_row_slice(2, 2, &[0.0, 1.0, -w * w, -2.0 * zeta * w]);
        let b = DMatrix::from_row_slice(2, 1, &[0.0, 1.0]);
        let c = DMatrix::from_row_slice(1, 2, &[1.0, 0.0]);
        let v = variance_by_frequency(&a, &b, &c).unwrap()[(0, 0)];
        let expected = 1.0 / (4.0 * zeta * w.powi(3));
        assert!((v - expected).abs() < 1e-6 * expected, "{v} against {expected}");
    }

    #[test]
    fn a_pole_on_the_imaginary_axis_has_no_stationary_variance() {
        let a = DMatrix::from_row_slice(2, 2, &[0.0, 1.0, -4.0, 0.0]);
        let b = DMatrix::from_row_slice(2, 1, &[0.0, 1.0]);
        let c = DMatrix::from_row_slice(1, 2, &[1.0, 0.0]);
        assert!(matches!(variance_by_frequency(&a, &b, &c), Err(TurbulenceError::MarginalPole { .. })));
    }

    #[test]
    fn the_intensity_at_the_papers_altitude_is_read_from_the_exceedance_table() {
        // Severity 4 between 25000 ft (6.6 ft/s) and 35000 ft (5.0 ft/s).
        let d = milspec(4);
        let g = d.parameters(32_860.0, 736.9, 93.18).unwrap();
        let expected = 6.6 + (32_860.0 - 25_000.0) / 10_000.0 * (5.0 - 6.6);
        assert!((g.sigma_w_fps - expected).abs() < 1e-12 && g.sigma_u_fps == g.sigma_w_fps);
        assert!(g.l_u_ft == 1750.0 && g.l_w_ft == 1750.0);
        assert!((g.sigma_p_rad_s - 1.9 / (1750.0f64 * 93.18).sqrt() * expected).abs() < 1e-15);
        // Low altitude: sigma_w is a tenth of the wind at 20 ft, L_w the height.
        let low = d.parameters(500.0, 300.0, 93.18).unwrap();
        assert!((low.sigma_w_fps - 5.0).abs() < 1e-12 && low.l_w_ft == 500.0 && low.sigma_u_fps > 5.0);
        assert!(matches!(milspec(0).parameters(1.0, 1.0, 1.0), Err(TurbulenceError::Severity(0))));
        assert!(matches!(milspec(8).parameters(1.0, 1.0, 1.0), Err(TurbulenceError::Severity(8))));
    }

    fn params() -> GustParameters {
        milspec(4).parameters(32_860.0, 736.9, 93.18).unwrap()
    }

    /// The discrete filter's stationary covariance, by iterating the recursion to convergence.
    fn discrete_variances(f: &GustFilter) -> DVector<f64> {
        let q = &f.g * f.g.transpose();
        let mut p = q.clone();
        for _ in 0..200_000 {
            let next = &f.f * &p * f.f.transpose() + &q;
            if (&next - &p).amax() < 1e-15 * next.amax() {
                p = next;
                break;
            }
            p = next;
        }
        (&f.h * p * f.h.transpose()).diagonal()
    }

    #[test]
    fn both_forms_give_each_velocity_the_intensity_in_the_continuous_limit() {
        let g = params();
        let ft = M_PER_FT;
        for form in [TurbulenceForm::Milspec, TurbulenceForm::Tustin] {
            let f = continuous_filter(form, &g);
            let v = variance_by_frequency(&f.f, &f.g, &f.h).unwrap().column_sum();
            for (i, sigma) in
                [(0, g.sigma_u_fps * ft), (1, g.sigma_v_fps * ft), (2, g.sigma_w_fps * ft), (3, g.sigma_p_rad_s)]
            {
                assert!(
                    (v[i].sqrt() / sigma - 1.0).abs() < 1e-6,
                    "{form:?} component {i}: {} against {sigma}",
                    v[i].sqrt()
                );
            }
        }
    }

    #[test]
    fn the_discrete_recursions_approach_their_continuous_limits_at_jsbsims_frame_rate() {
        let g = params();
        let t = taus(&g);
        for form in [TurbulenceForm::Milspec, TurbulenceForm::Tustin] {
            let cont = continuous_filter(form, &g);
            let vc = variance_by_frequency(&cont.f, &cont.g, &cont.h).unwrap().column_sum();
            let vd = discrete_variances(&discrete_filter(form, &g, 1.0 / 120.0).unwrap());
            for i in 0..6 {
                let r = vd[i] / vc[i];
                // The u, v, w variances within 1 %, the rotational ones (time constants of 0.1 to
                // 0.2 s) within 10 %.
                let tol = if i < 3 { 0.01 } else { 0.1 };
                assert!((r - 1.0).abs() < tol, "{form:?} component {i}: discrete / continuous variance {r}");
            }
        }
        // Milspec's exact discrete u variance: sigma^2 / (1 - T / (2 tau_u)).
        let vd = discrete_variances(&discrete_filter(TurbulenceForm::Milspec, &g, 1.0 / 120.0).unwrap());
        let expected = (g.sigma_u_fps * M_PER_FT).powi(2) / (1.0 - 1.0 / 120.0 / (2.0 * t.u));
        assert!((vd[0] / expected - 1.0).abs() < 1e-9, "{} against {expected}", vd[0]);
        assert!(matches!(discrete_filter(TurbulenceForm::Milspec, &g, 0.5), Err(TurbulenceError::TimeStep(_))));
    }

    #[test]
    fn without_gust_the_model_is_the_coupled_model_and_linearizes_to_the_same_a() {
        let m = conf("conf1");
        for level in [Level::Rigid, Level::QuasiStatic, Level::Dynamic] {
            let (coupled, trim) = jsbsim_trim(&m, m.damping_stable.clone(), level).unwrap();
            let mut x = trim.state.clone();
            x[1] += 0.01;
            x[4] += 0.02;
            x[3] -= 0.01;
            let e = coupled.evaluate(&x, &trim.controls).unwrap();
            let g = evaluate_in_gust(&coupled, &x, &trim.controls, &[0.0; 6]).unwrap();
            assert!((&e.x_dot - &g.x_dot).amax() < 1e-12 * e.x_dot.amax(), "{level:?}");
            assert!((e.nz - g.nz).abs() < 1e-12 && (&e.eta - &g.eta).amax() < 1e-12);
            let lin = crate::reference::linear::linearize(&coupled, &trim).unwrap().without_states(&["psi"]);
            let gm = linearize_gusts(&coupled, &trim).unwrap();
            assert!((&lin.a - &gm.a).amax() < 1e-9 * lin.a.amax(), "{level:?}");
        }
    }

    /// A vertical gust is an angle-of-attack change: the body-axis air velocity shifts by the
    /// gust rotated through theta, and with the alpha_dot and beta_dot derivatives removed (the
    /// gust leaves the inertial alpha_dot alone, a state change does not) the forces are those
    /// of the state at that air-relative speed and alpha.
    #[test]
    fn a_vertical_gust_is_an_angle_of_attack_change() {
        let mut m = conf("conf1");
        for row in 0..m.rigid.nrows() {
            m.rigid[(row, 2)] = 0.0;
            m.rigid[(row, 4)] = 0.0;
        }
        let (coupled, trim) = jsbsim_trim(&m, m.damping_stable.clone(), Level::Rigid).unwrap();
        let w = 0.5;
        let g = evaluate_in_gust(&coupled, &trim.state, &trim.controls, &[0.0, 0.0, w, 0.0, 0.0, 0.0]).unwrap();
        let th = trim.rigid.theta_rad;
        let (a, v) = (trim.rigid.alpha_rad, trim.rigid.v_m_s);
        let (u_a, w_a) = (v * a.cos() + w * th.sin(), v * a.sin() - w * th.cos());
        assert!((g.alpha_air_rad - w_a.atan2(u_a)).abs() < 1e-14);
        let mut x = trim.state.clone();
        x[0] = u_a.hypot(w_a);
        x[1] = w_a.atan2(u_a);
        let e = coupled.evaluate(&x, &trim.controls).unwrap();
        assert!((e.nz - g.nz).abs() < 1e-12, "{} against {}", e.nz, g.nz);
        // A gust from above (positive down) lowers alpha and nz.
        assert!(g.nz < th.cos() - 1e-3, "{}", g.nz);
    }

    #[test]
    fn the_variance_scales_as_the_intensity_squared_and_lateral_gusts_do_not_reach_nz() {
        let m = conf("conf1");
        let p4 = predict(&m, m.damping_stable.clone(), Level::QuasiStatic, &milspec(4)).unwrap();
        let p6 = predict(&m, m.damping_stable.clone(), Level::QuasiStatic, &milspec(6)).unwrap();
        let ratio = p6.gust.sigma_w_fps / p4.gust.sigma_w_fps;
        assert!(ratio > 2.0, "{ratio}");
        assert!((p6.nz_rms_g / p4.nz_rms_g / ratio - 1.0).abs() < 1e-6, "{} {}", p6.nz_rms_g, p4.nz_rms_g);
        assert!((p6.eta_rms[0] / p4.eta_rms[0] / ratio - 1.0).abs() < 1e-6);
        // Symmetric flight: v and p (and r, made from v) excite the antisymmetric motion only.
        let [u, v, w, p] = p4.nz_variance_by_source;
        assert!(v.abs() + p.abs() < 1e-9 * (u + w), "{:?}", p4.nz_variance_by_source);
        assert!(w > u, "the vertical gust dominates nz: {:?}", p4.nz_variance_by_source);
        assert!((p4.nz_rms_g.powi(2) - (u + v + w + p)).abs() < 1e-12);
    }

    #[test]
    fn the_rigid_aircraft_has_no_modal_response() {
        let m = conf("conf3");
        let p = predict(&m, m.damping_stable.clone(), Level::Rigid, &milspec(4)).unwrap();
        assert!(p.eta_rms.iter().all(|e| *e == 0.0) && p.eta_rms.len() == m.n_modes());
        assert!(p.nz_rms_g > 0.01 && p.alpha_rms_rad > 0.0 && p.q_rms_rad_s > 0.0);
        let d = predict(&m, m.damping_stable.clone(), Level::Dynamic, &milspec(4)).unwrap();
        assert!(d.eta_rms[0] > 0.0);
    }

    #[test]
    fn a_run_prediction_rejects_a_bad_window() {
        let m = conf("conf1");
        let r = predict_run(&m, m.damping_stable.clone(), Level::Rigid, &milspec(4), 10.0, 5.0);
        assert!(matches!(r, Err(TurbulenceError::Window { .. })));
    }

    /// psiw = pi turns q_g against w_g, which changes nz (their pitching moments add or cancel);
    /// a quarter turn swaps the longitudinal u with the lateral v, which leaves nz's w and q parts.
    #[test]
    fn the_wind_azimuth_turns_the_pitch_gust_against_the_vertical_one() {
        let m = conf("conf1");
        let at = |psiw_rad: f64| {
            predict(&m, m.damping_stable.clone(), Level::Rigid, &Dryden { psiw_rad, ..milspec(4) }).unwrap()
        };
        let (zero, pi) = (at(0.0), at(std::f64::consts::PI));
        assert!(pi.nz_rms_g < 0.97 * zero.nz_rms_g && pi.q_rms_rad_s < 0.9 * zero.q_rms_rad_s, "{zero:?} {pi:?}");
        // Two full turns are none.
        let turns = at(4.0 * std::f64::consts::PI);
        assert!((turns.nz_rms_g / zero.nz_rms_g - 1.0).abs() < 1e-9);
        assert!(matches!(
            predict(&m, m.damping_stable.clone(), Level::Rigid, &Dryden { psiw_rad: f64::NAN, ..milspec(4) }),
            Err(TurbulenceError::Azimuth(_))
        ));
    }
}
