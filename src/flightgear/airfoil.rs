//! NACA 4-digit sections (Table 3's profiles): the standard camber line and thickness
//! distribution, sampled at chordwise stations, in chord units.

use crate::model::Naca4;

/// Chordwise intervals of a section before the hinge stations are added: cosine spacing, fine at
/// the leading and trailing edges.
pub const CHORD_INTERVALS: usize = 12;

/// The chordwise stations x/c in [0, 1]: cosine spacing, the station closest to `hinge` moved
/// onto it (a control surface's hinge is then a station of its surface's sections). Returns the
/// stations and the hinge's index.
pub fn stations(hinge: f64) -> (Vec<f64>, usize) {
    let n = CHORD_INTERVALS;
    let mut x: Vec<f64> = (0..=n).map(|i| 0.5 * (1.0 - (std::f64::consts::PI * i as f64 / n as f64).cos())).collect();
    let h = hinge.clamp(x[1], x[n - 1]);
    // The closest interior station lies between neighbours that bracket h.
    let near = (1..n).min_by(|&a, &b| (x[a] - h).abs().total_cmp(&(x[b] - h).abs())).unwrap_or(1);
    x[near] = h;
    (x, near)
}

/// A section: the upper and lower surface point at each station, `(x/c, z/c)`, z up. Both start
/// at the leading edge (0, 0) and end at the trailing edge (1, 0): the closed-trailing-edge
/// variant of the thickness polynomial (last coefficient -0.1036 instead of -0.1015) makes the
/// trailing edge one point.
#[derive(Debug, Clone, PartialEq)]
pub struct Section {
    pub upper: Vec<[f64; 2]>,
    pub lower: Vec<[f64; 2]>,
}

/// The camber line z/c and its slope at x/c.
pub fn camber(p: &Naca4, x: f64) -> (f64, f64) {
    let (m, pos) = (p.max_camber, p.camber_position);
    if m == 0.0 || pos <= 0.0 || pos >= 1.0 {
        (0.0, 0.0)
    } else if x < pos {
        (m / (pos * pos) * (2.0 * pos * x - x * x), 2.0 * m / (pos * pos) * (pos - x))
    } else {
        let q = (1.0 - pos) * (1.0 - pos);
        (m / q * ((1.0 - 2.0 * pos) + 2.0 * pos * x - x * x), 2.0 * m / q * (pos - x))
    }
}

/// The half thickness z/c at x/c (closed trailing edge).
pub fn half_thickness(p: &Naca4, x: f64) -> f64 {
    if x <= 0.0 || x >= 1.0 {
        return 0.0;
    }
    let t =
        5.0 * p.thickness * (0.2969 * x.sqrt() - 0.1260 * x - 0.3516 * x * x + 0.2843 * x.powi(3) - 0.1036 * x.powi(4));
    t.max(0.0)
}

/// The section at `stations`: thickness laid off normal to the camber line.
pub fn section(p: &Naca4, stations: &[f64]) -> Section {
    let mut upper = Vec::with_capacity(stations.len());
    let mut lower = Vec::with_capacity(stations.len());
    for &x in stations {
        let (zc, slope) = camber(p, x);
        let t = half_thickness(p, x);
        let (s, c) = slope.atan().sin_cos();
        upper.push([x - t * s, zc + t * c]);
        lower.push([x + t * s, zc - t * c]);
    }
    Section { upper, lower }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn naca(s: &str) -> Naca4 {
        Naca4::parse(s).unwrap()
    }

    #[test]
    fn thickness_and_camber_are_the_designation() {
        let p = naca("NACA 2412");
        let fine: Vec<f64> = (0..=1000).map(|i| i as f64 / 1000.0).collect();
        let s = section(&p, &fine);
        let thick = s.upper.iter().zip(&s.lower).map(|(u, l)| u[1] - l[1]).fold(0.0, f64::max);
        assert!((thick - 0.12).abs() < 0.002, "{thick}");
        let (zc, slope) = camber(&p, 0.4);
        assert!((zc - 0.02).abs() < 1e-12 && slope.abs() < 1e-12);
        assert_eq!(s.upper[0], [0.0, 0.0]);
        assert!(s.upper[1000][1].abs() < 1e-12 && s.lower[1000][1].abs() < 1e-12);
        let sym = section(&naca("NACA 0010"), &fine);
        assert!(sym.upper.iter().zip(&sym.lower).all(|(u, l)| u[0] == l[0] && u[1] == -l[1] && u[1] >= 0.0));
    }

    #[test]
    fn hinges_are_stations() {
        for h in [0.75, 0.7, 0.66, 0.01, 0.99] {
            let (x, i) = stations(h);
            assert_eq!(x.len(), CHORD_INTERVALS + 1);
            assert!(x.windows(2).all(|w| w[0] < w[1]), "{x:?}");
            assert_eq!((x[0], x[CHORD_INTERVALS]), (0.0, 1.0));
            assert!(i > 0 && i < CHORD_INTERVALS);
            if (x[1]..=x[CHORD_INTERVALS - 1]).contains(&h) {
                assert_eq!(x[i], h);
            }
        }
    }
}
