//! Eigenvalues of a linear model, each labelled by the states that take part in it (modal
//! participation factors from the right and left eigenvectors), and their comparison with the
//! paper's Tables 11 and 12.

use nalgebra::{Complex, DMatrix, DVector};

use crate::model;
use crate::reference::linear::LinearModel;

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PoleError {
    #[error("the eigenvalue iteration did not converge for a {0}x{0} state matrix")]
    NoConvergence(usize),
}

/// One eigenvalue (1/s) with what it is.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Pole {
    pub re: f64,
    pub im: f64,
    pub label: String,
}

impl Pole {
    pub fn value(&self) -> Complex<f64> {
        Complex::new(self.re, self.im)
    }

    /// Natural frequency, rad/s.
    pub fn frequency_rad_s(&self) -> f64 {
        self.value().norm()
    }

    /// Damping ratio (1 for a real stable pole, negative when unstable).
    pub fn damping_ratio(&self) -> f64 {
        let w = self.frequency_rad_s();
        if w == 0.0 { 1.0 } else { -self.re / w }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Group {
    Longitudinal,
    Lateral,
    Flexible(usize),
    Lag,
    Actuator,
    /// A control law's own states (`est_*`, its estimates; `ctl_*`): a pole whose eigenvector
    /// lies mostly there is the law's filter, not a mode of the aircraft.
    Filter,
}

fn group_of(state: &str) -> Option<Group> {
    match state {
        "V" | "alpha" | "q" | "theta" | "h" => Some(Group::Longitudinal),
        "beta" | "p" | "r" | "phi" | "psi" => Some(Group::Lateral),
        s if s.starts_with("lag") => Some(Group::Lag),
        s if s.starts_with("est_") || s.starts_with("ctl_") => Some(Group::Filter),
        s if s.starts_with("act_") || s.starts_with("cmd_prev_") => Some(Group::Actuator),
        s => s
            .strip_prefix("eta_dot")
            .or_else(|| s.strip_prefix("eta"))
            .and_then(|i| i.parse().ok())
            .map(Group::Flexible),
    }
}

/// All eigenvalues of `lin.a`, labelled: short period, phugoid, height, dutch roll, roll,
/// spiral, flexible mode i, lag.
pub fn poles(lin: &LinearModel) -> Result<Vec<Pole>, PoleError> {
    let names: Vec<&str> = lin.states.iter().map(|s| s.name.as_str()).collect();
    labelled(&lin.a, &names, |v| v)
}

/// The eigenvalues of a discrete-time state matrix `a` (one step of `dt_s`) as s-plane poles,
/// s = ln(z) / dt, labelled as [`poles`] does by the states named in `names` (a name that is
/// no state of the airframe's, an actuator's `act_*` or `cmd_prev_*`, counts as an actuator).
pub fn discrete_poles(a: &DMatrix<f64>, names: &[&str], dt_s: f64) -> Result<Vec<Pole>, PoleError> {
    labelled(a, names, |z| {
        // A pole at z = 0 (a pure delay, a deadbeat state) is placed at the smallest positive
        // double's logarithm: far left, and finite.
        let z = if z.norm() == 0.0 { Complex::new(f64::MIN_POSITIVE, 0.0) } else { z };
        z.ln() / dt_s
    })
}

fn labelled(
    a: &DMatrix<f64>,
    names: &[&str],
    to_s: impl Fn(Complex<f64>) -> Complex<f64>,
) -> Result<Vec<Pole>, PoleError> {
    let n = a.nrows();
    let schur = nalgebra::Schur::try_new(a.clone(), 1e-14, 10_000).ok_or(PoleError::NoConvergence(n))?;
    let mut values: Vec<(Complex<f64>, Complex<f64>)> =
        schur.complex_eigenvalues().iter().map(|v| (*v, to_s(*v))).collect();
    values.sort_by(|(_, x), (_, y)| x.norm().total_cmp(&y.norm()).then(x.im.total_cmp(&y.im)));
    let groups: Vec<Option<Group>> = names.iter().map(|s| group_of(s)).collect();

    // One of each conjugate pair is classified; its twin takes the same label. Pairs are those of
    // the matrix's eigenvalues: a negative real z maps to one pole at the Nyquist frequency.
    let upper: Vec<(Complex<f64>, Complex<f64>, Group)> =
        values.iter().filter(|(e, _)| e.im >= 0.0).map(|(e, v)| (*e, *v, dominant_group(a, *e, &groups))).collect();
    let classified: Vec<(Complex<f64>, Group)> = upper.iter().map(|(_, v, g)| (*v, *g)).collect();
    let labels = name_rigid_modes(&classified, names.contains(&"h"));
    let mut out = Vec::with_capacity(n);
    for ((e, v, _), label) in upper.iter().zip(labels) {
        out.push(Pole { re: v.re, im: v.im, label: label.clone() });
        if e.im > 0.0 {
            out.push(Pole { re: v.re, im: -v.im, label });
        }
    }
    Ok(out)
}

fn name_rigid_modes(upper: &[(Complex<f64>, Group)], has_height: bool) -> Vec<String> {
    let oscillatory = |g: Group| -> Vec<usize> {
        let mut idx: Vec<usize> = (0..upper.len()).filter(|i| upper[*i].1 == g && upper[*i].0.im > 0.0).collect();
        idx.sort_by(|i, j| upper[*j].0.norm().total_cmp(&upper[*i].0.norm()));
        idx
    };
    let real = |g: Group| -> Vec<usize> {
        let mut idx: Vec<usize> = (0..upper.len()).filter(|i| upper[*i].1 == g && upper[*i].0.im == 0.0).collect();
        idx.sort_by(|i, j| upper[*i].0.re.total_cmp(&upper[*j].0.re));
        idx
    };
    let mut labels: Vec<String> = upper
        .iter()
        .map(|(_, g)| match g {
            Group::Longitudinal => "longitudinal".to_string(),
            Group::Lateral => "lateral".to_string(),
            Group::Flexible(i) => format!("flexible mode {i}"),
            Group::Lag => "lag".to_string(),
            Group::Actuator => "actuator".to_string(),
            Group::Filter => "filter".to_string(),
        })
        .collect();
    for (i, name) in oscillatory(Group::Longitudinal).into_iter().zip(["short period", "phugoid"]) {
        labels[i] = name.into();
    }
    if let Some(i) = real(Group::Longitudinal).into_iter().last().filter(|_| has_height) {
        labels[i] = "height".into();
    }
    if let Some(i) = oscillatory(Group::Lateral).into_iter().next() {
        labels[i] = "dutch roll".into();
    }
    let lateral_real = real(Group::Lateral);
    if let (Some(first), Some(last)) = (lateral_real.first(), lateral_real.last()) {
        if first != last {
            labels[*first] = "roll".into();
        }
        labels[*last] = "spiral".into();
    }
    labels
}

/// The state group with the largest participation in the mode of eigenvalue `lambda`; the
/// [`Group::Filter`] when most of the mode's right eigenvector lies in a law's states.
fn dominant_group(a: &DMatrix<f64>, lambda: Complex<f64>, groups: &[Option<Group>]) -> Group {
    let right = inverse_iteration(a, lambda);
    let in_filter: f64 =
        groups.iter().zip(right.iter()).filter(|(g, _)| **g == Some(Group::Filter)).map(|(_, v)| v.norm_sqr()).sum();
    if in_filter > 0.5 * right.norm_squared() {
        return Group::Filter;
    }
    let left = inverse_iteration(&a.transpose(), lambda);
    let mut best: Vec<(Group, f64)> = Vec::new();
    for (k, g) in groups.iter().enumerate() {
        let Some(g) = g.filter(|g| *g != Group::Filter) else { continue };
        let p = (right[k] * left[k]).norm();
        match best.iter_mut().find(|(bg, _)| *bg == g) {
            Some((_, s)) => *s += p,
            None => best.push((g, p)),
        }
    }
    best.into_iter().max_by(|x, y| x.1.total_cmp(&y.1)).map(|(g, _)| g).unwrap_or(Group::Lag)
}

/// An eigenvector of `a` for `lambda` by inverse iteration with a slightly shifted pole.
fn inverse_iteration(a: &DMatrix<f64>, lambda: Complex<f64>) -> DVector<Complex<f64>> {
    let n = a.nrows();
    let shift = lambda + Complex::new(1e-9 * lambda.norm().max(1e-6), 0.0);
    let m = DMatrix::from_fn(n, n, |i, j| {
        Complex::new(a[(i, j)], 0.0) - if i == j { shift } else { Complex::new(0.0, 0.0) }
    });
    let lu = m.lu();
    let mut v = DVector::from_fn(n, |i, _| Complex::new(1.0 + 0.1 * i as f64, 0.3));
    for _ in 0..3 {
        match lu.solve(&v) {
            Some(w) => {
                let norm = w.norm();
                if norm == 0.0 || !norm.is_finite() {
                    break;
                }
                v = w.unscale(norm);
            }
            None => break,
        }
    }
    v
}

/// A paper pole beside the computed pole matched to it.
#[derive(Debug, Clone)]
pub struct PoleMatch {
    pub label: String,
    pub paper: Complex<f64>,
    pub computed: Option<Complex<f64>>,
    /// |computed - paper| / |paper|.
    pub relative_error: f64,
}

/// Matches each paper pole (upper half-plane) with a computed one: rigid modes by label,
/// flexible modes by proximity among the computed flexible poles.
pub fn compare(computed: &[Pole], paper: &[model::Pole]) -> Vec<PoleMatch> {
    let upper: Vec<&Pole> = computed.iter().filter(|p| p.im >= 0.0).collect();
    let mut used = vec![false; upper.len()];
    let mut out: Vec<Option<PoleMatch>> = vec![None; paper.len()];
    // A flexible row takes the computed pole's label, which names the mode.
    let make = |p: &model::Pole, c: Option<&Pole>| {
        let pv = Complex::new(p.re, p.im);
        let cv = c.map(|c| c.value());
        let label = c.filter(|_| p.label == "flexible").map_or_else(|| p.label.clone(), |c| c.label.clone());
        PoleMatch {
            label,
            paper: pv,
            computed: cv,
            relative_error: cv.map_or(f64::INFINITY, |c| (c - pv).norm() / pv.norm()),
        }
    };
    for (i, p) in paper.iter().enumerate().filter(|(_, p)| p.label != "flexible") {
        let found = upper.iter().position(|c| c.label == p.label);
        if let Some(j) = found {
            used[j] = true;
        }
        out[i] = Some(make(p, found.map(|j| upper[j])));
    }
    // Flexible poles: repeatedly take the closest remaining (paper, computed) pair.
    let mut pending: Vec<usize> = (0..paper.len()).filter(|i| paper[*i].label == "flexible").collect();
    while !pending.is_empty() {
        let mut best: Option<(usize, usize, f64)> = None;
        for (pi, &i) in pending.iter().enumerate() {
            let pv = Complex::new(paper[i].re, paper[i].im);
            for (j, c) in upper.iter().enumerate() {
                if used[j] || !c.label.starts_with("flexible") {
                    continue;
                }
                let d = (c.value() - pv).norm();
                if best.is_none_or(|b| d < b.2) {
                    best = Some((pi, j, d));
                }
            }
        }
        match best {
            Some((pi, j, _)) => {
                let i = pending.remove(pi);
                used[j] = true;
                out[i] = Some(make(&paper[i], Some(upper[j])));
            }
            None => {
                for i in pending.drain(..) {
                    out[i] = Some(make(&paper[i], None));
                }
            }
        }
    }
    out.into_iter().flatten().collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::reference::linear::Signal;

    fn one_mode(w: f64, zeta: f64) -> LinearModel {
        let a = DMatrix::from_row_slice(2, 2, &[0.0, 1.0, -w * w, -2.0 * zeta * w]);
        let sig = |n: &str| Signal { name: n.into(), unit: "1".into() };
        LinearModel {
            states: vec![sig("eta1"), sig("eta_dot1")],
            inputs: vec![],
            outputs: vec![],
            a,
            b: DMatrix::zeros(2, 0),
            c: DMatrix::zeros(0, 2),
            d: DMatrix::zeros(0, 0),
            x0: vec![0.0; 2],
            u0: vec![],
            y0: vec![],
        }
    }

    #[test]
    fn a_mass_spring_damper_has_its_analytic_poles() {
        let (w, zeta) = (10.45, 0.1);
        let p = poles(&one_mode(w, zeta)).unwrap();
        assert_eq!(p.len(), 2);
        let wd = w * (1.0 - zeta * zeta).sqrt();
        for pole in &p {
            assert!((pole.re + zeta * w).abs() < 1e-10 && (pole.im.abs() - wd).abs() < 1e-10);
            assert!((pole.damping_ratio() - zeta).abs() < 1e-10);
            assert_eq!(pole.label, "flexible mode 1");
        }
    }

    #[test]
    fn comparison_pairs_flexible_poles_by_proximity() {
        let computed = vec![
            Pole { re: -1.0, im: 20.0, label: "flexible mode 2".into() },
            Pole { re: -0.1, im: 10.0, label: "flexible mode 1".into() },
        ];
        let paper = vec![
            model::Pole { label: "flexible".into(), re: -0.1, im: 10.1 },
            model::Pole { label: "flexible".into(), re: -1.0, im: 20.2 },
        ];
        let m = compare(&computed, &paper);
        assert!((m[0].relative_error - 0.1 / (0.01f64 + 102.01).sqrt()).abs() < 1e-12);
        assert_eq!(m[1].computed, Some(Complex::new(-1.0, 20.0)));
    }
}
