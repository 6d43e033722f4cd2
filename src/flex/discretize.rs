//! Exact zero-order-hold discretization of a linear system. The lag roots of the flexible model
//! reach about 700 rad/s, which explicit integrators cannot follow at 30-120 Hz; the matrix
//! exponential has no such limit, so every frame rate from 30 Hz to 1 kHz is stable and exact
//! for inputs held over the frame.

use nalgebra::DMatrix;

/// `x_{k+1} = ad x_k + bd u_k` for `x_dot = A x + B u` with `u` held over the step.
#[derive(Debug, Clone)]
pub struct Discrete {
    pub ad: DMatrix<f64>,
    pub bd: DMatrix<f64>,
}

/// Ad = exp(A dt), and Bd = integral of exp(A s) B over the step = A^-1 (Ad - I) B when A is
/// invertible: an exponential of the n x n matrix only, against the (n + m) square one of Van
/// Loan's form (for the flexible model 36 against 50: under half the work). The flexible model's
/// A is invertible away from static divergence, where its state-space cannot be built anyway; its
/// eigenvalues (at least 5 rad/s) keep (e^(lambda dt) - 1) / lambda accurate (tested against Van
/// Loan below). A singular A takes Van Loan's form.
pub fn zoh(a: &DMatrix<f64>, b: &DMatrix<f64>, dt_s: f64) -> Discrete {
    let ad = (a * dt_s).exp();
    let n = a.nrows();
    match a.clone().lu().solve(&((&ad - DMatrix::<f64>::identity(n, n)) * b)) {
        Some(bd) if bd.iter().all(|v| v.is_finite()) => Discrete { ad, bd },
        _ => van_loan(a, b, dt_s),
    }
}

/// exp([[A, B], [0, 0]] dt) = [[Ad, Bd], [0, I]] (Van Loan), for any A.
pub fn van_loan(a: &DMatrix<f64>, b: &DMatrix<f64>, dt_s: f64) -> Discrete {
    let (n, m) = (a.nrows(), b.ncols());
    let mut aug = DMatrix::zeros(n + m, n + m);
    aug.view_mut((0, 0), (n, n)).copy_from(&(a * dt_s));
    aug.view_mut((0, n), (n, m)).copy_from(&(b * dt_s));
    let e = aug.exp();
    Discrete { ad: e.view((0, 0), (n, n)).into_owned(), bd: e.view((0, n), (n, m)).into_owned() }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// One mode, x = [eta, eta_dot]: eta_ddot + 2 zeta w eta_dot + w^2 eta = f.
    fn oscillator(w: f64, zeta: f64) -> (DMatrix<f64>, DMatrix<f64>) {
        let a = DMatrix::from_row_slice(2, 2, &[0.0, 1.0, -w * w, -2.0 * zeta * w]);
        let b = DMatrix::from_row_slice(2, 1, &[0.0, 1.0]);
        (a, b)
    }

    /// Free response from eta(0) = 1, eta_dot(0) = 0 of the under-damped oscillator.
    fn free_response(w: f64, zeta: f64, t: f64) -> f64 {
        let wd = w * (1.0 - zeta * zeta).sqrt();
        (-zeta * w * t).exp() * ((wd * t).cos() + zeta * w / wd * (wd * t).sin())
    }

    fn simulate(a: &DMatrix<f64>, b: &DMatrix<f64>, dt: f64, t_end: f64, x0: [f64; 2], f: impl Fn(f64) -> f64) -> f64 {
        let d = zoh(a, b, dt);
        let mut x = nalgebra::DVector::from_row_slice(&x0);
        let steps = (t_end / dt).round() as usize;
        for k in 0..steps {
            x = &d.ad * &x + &d.bd * nalgebra::DVector::from_element(1, f(k as f64 * dt));
        }
        x[0]
    }

    #[test]
    fn the_free_response_is_exact_at_every_frame_rate() {
        let (w, zeta) = (10.45, 0.02);
        let (a, b) = oscillator(w, zeta);
        for hz in [30.0, 120.0, 1000.0] {
            let eta = simulate(&a, &b, 1.0 / hz, 2.0, [1.0, 0.0], |_| 0.0);
            assert!((eta - free_response(w, zeta, 2.0)).abs() < 1e-9, "{hz} Hz: {eta}");
        }
    }

    #[test]
    fn a_held_step_input_is_exact() {
        let (w, zeta) = (18.0, 0.1);
        let (a, b) = oscillator(w, zeta);
        // Step f = w^2: eta -> 1 - free response.
        for hz in [30.0, 120.0, 1000.0] {
            let eta = simulate(&a, &b, 1.0 / hz, 1.0, [0.0, 0.0], |_| w * w);
            assert!((eta - (1.0 - free_response(w, zeta, 1.0))).abs() < 1e-9, "{hz} Hz");
        }
    }

    #[test]
    fn the_flexible_models_discretize_as_van_loan_has_it() {
        use crate::flex::{FlexStateSpace, FlowCondition};
        let dir = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("aircraft");
        for conf in ["conf1", "conf2", "conf3"] {
            let m = crate::model::AircraftModel::load_named(&dir, conf).unwrap();
            for speed_m_s in [150.0, 224.6, 300.0] {
                let s = FlexStateSpace::new(&m, &m.damping_stable, FlowCondition { speed_m_s, density_kg_m3: 0.41271 })
                    .unwrap();
                for hz in [30.0, 120.0, 1000.0] {
                    let (fast, reference) = (zoh(&s.a, &s.b, 1.0 / hz), van_loan(&s.a, &s.b, 1.0 / hz));
                    let close = |x: &DMatrix<f64>, r: &DMatrix<f64>| (x - r).amax() <= 1e-12 * r.amax();
                    assert!(
                        close(&fast.ad, &reference.ad) && close(&fast.bd, &reference.bd),
                        "{conf} at {speed_m_s} m/s, {hz} Hz"
                    );
                }
            }
        }
    }

    #[test]
    fn a_singular_system_takes_van_loans_form() {
        // A double integrator: A is singular, Bd = [dt^2 / 2, dt].
        let a = DMatrix::from_row_slice(2, 2, &[0.0, 1.0, 0.0, 0.0]);
        let b = DMatrix::from_row_slice(2, 1, &[0.0, 1.0]);
        let d = zoh(&a, &b, 0.1);
        assert!((d.bd[(0, 0)] - 0.005).abs() < 1e-15 && (d.bd[(1, 0)] - 0.1).abs() < 1e-15, "{}", d.bd);
    }

    #[test]
    fn a_stiff_lag_is_stable_at_30_hz() {
        // The fastest lag root of conf3: (V/b) beta_2 = 224.6 / 1.545 * 5 = 727 rad/s.
        let a = DMatrix::from_element(1, 1, -727.0);
        let b = DMatrix::from_element(1, 1, 727.0);
        let d = zoh(&a, &b, 1.0 / 30.0);
        assert!(d.ad[(0, 0)].abs() < 1e-9 && (d.bd[(0, 0)] - 1.0).abs() < 1e-9);
    }

    #[test]
    fn a_sampled_sine_converges_as_dt_halves() {
        let (w, zeta) = (10.45, 0.1);
        let (a, b) = oscillator(w, zeta);
        let force = |t: f64| (3.0 * t).sin();
        let reference = simulate(&a, &b, 1.0 / 16000.0, 2.0, [0.0, 0.0], force);
        let errors: Vec<f64> = [30.0, 60.0, 120.0, 240.0]
            .iter()
            .map(|hz| (simulate(&a, &b, 1.0 / hz, 2.0, [0.0, 0.0], force) - reference).abs())
            .collect();
        for pair in errors.windows(2) {
            // Holding the input over a frame is first order: the error halves with dt.
            let ratio = pair[0] / pair[1];
            assert!((1.7..2.3).contains(&ratio), "errors {errors:?}");
        }
    }
}
