//! Modes identified from a response: the matrix pencil method fits a sum of damped complex
//! exponentials to uniformly sampled free-response data, and gives their poles. `compare` uses
//! it to put the short-period and first flexible mode seen in a JSBSim run beside the linear
//! model's poles.

use nalgebra::{Complex, DMatrix};

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum IdentifyError {
    #[error("{samples} samples are too few to identify {order} poles (need at least {needed})")]
    TooFewSamples { samples: usize, order: usize, needed: usize },
    #[error("the sample interval {0} s must be finite and > 0")]
    BadInterval(f64),
    #[error("the signal is not finite at sample {0}")]
    NotFinite(usize),
    #[error("the signal does not move: nothing to identify")]
    Flat,
    #[error("the singular value decomposition did not converge")]
    NoConvergence,
}

/// The `order` continuous-time poles (1/s) of the exponentials that best fit `y` sampled every
/// `dt_s`. A constant offset and slow drifts take poles of their own, so ask for a few more
/// than the modes of interest.
pub fn matrix_pencil(y: &[f64], dt_s: f64, order: usize) -> Result<Vec<Complex<f64>>, IdentifyError> {
    if !(dt_s.is_finite() && dt_s > 0.0) {
        return Err(IdentifyError::BadInterval(dt_s));
    }
    if let Some(i) = y.iter().position(|v| !v.is_finite()) {
        return Err(IdentifyError::NotFinite(i));
    }
    let n = y.len();
    let needed = 3 * order + 2;
    if n < needed {
        return Err(IdentifyError::TooFewSamples { samples: n, order, needed });
    }
    let scale = y.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    if scale == 0.0 {
        return Err(IdentifyError::Flat);
    }
    // The pencil parameter between n/3 and n/2 is what keeps the method robust to noise.
    let l = n / 2;
    let hankel = DMatrix::from_fn(n - l, l + 1, |i, j| y[i + j] / scale);
    let svd = hankel.try_svd(false, true, 1e-14, 10_000).ok_or(IdentifyError::NoConvergence)?;
    let v_t = svd.v_t.ok_or(IdentifyError::NoConvergence)?;
    // Singular values come sorted, largest first: the signal subspace is the first `order` rows.
    let v = v_t.rows(0, order).transpose();
    let v1 = v.rows(0, l).into_owned();
    let v2 = v.rows(1, l).into_owned();
    let pencil = v1.pseudo_inverse(1e-12).map_err(|_| IdentifyError::NoConvergence)? * v2;
    let z = pencil.complex_eigenvalues();
    Ok(z.iter().map(|z| z.ln() / dt_s).collect())
}

/// Of `poles`, the one of positive frequency closest to `near`.
pub fn closest(poles: &[Complex<f64>], near: Complex<f64>) -> Option<Complex<f64>> {
    let near = Complex::new(near.re, near.im.abs());
    poles.iter().filter(|p| p.im > 0.0).min_by(|a, b| (*a - near).norm().total_cmp(&(*b - near).norm())).copied()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn two_damped_modes_and_an_offset_are_recovered() {
        let dt = 0.02;
        let (p1, p2) = (Complex::new(-0.7, 2.2), Complex::new(-0.1, 10.8));
        let y: Vec<f64> = (0..600)
            .map(|k| {
                let t = k as f64 * dt;
                0.3 + 2.0 * (p1 * t).exp().re + 0.5 * ((p2 * t).exp() * Complex::new(0.0, 1.0)).re
            })
            .collect();
        let poles = matrix_pencil(&y, dt, 5).unwrap();
        for p in [p1, p2] {
            let found = closest(&poles, p).unwrap();
            assert!((found - p).norm() < 1e-6 * p.norm(), "{found} vs {p}: {poles:?}");
        }
    }

    #[test]
    fn bad_signals_are_errors() {
        assert_eq!(
            matrix_pencil(&[1.0; 5], 0.1, 4),
            Err(IdentifyError::TooFewSamples { samples: 5, order: 4, needed: 14 })
        );
        assert_eq!(matrix_pencil(&[0.0; 50], 0.1, 4), Err(IdentifyError::Flat));
        assert_eq!(matrix_pencil(&[f64::NAN; 50], 0.1, 4), Err(IdentifyError::NotFinite(0)));
        assert_eq!(matrix_pencil(&[1.0; 50], 0.0, 4), Err(IdentifyError::BadInterval(0.0)));
    }
}
