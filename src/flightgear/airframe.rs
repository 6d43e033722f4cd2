//! The airframe as closed meshes in the model frame: the paper's structural frame (Table 6:
//! origin at the nose, x aft, y right, z up; metres), which is also FlightGear's model frame.
//!
//! From the data file: the fuselage's length and radius, the three trapezoids (Table 1: area,
//! span, taper, quarter-chord sweep, dihedral, incidence, root quarter-chord height, the tails'
//! arms from the cg), their NACA profiles (Table 3), the cg (Table 6), the control surfaces'
//! spans (Table 2) and the thrust line. Visual choices, not from the paper (the constants below):
//! the nose and tail cones, the chord fractions of the control surfaces, the engines' size and
//! spanwise station, the polygon counts.
//!
//! Placement:
//! - wing: the cg is at 15 % of the mean aerodynamic chord (section III.B), so the MAC's leading
//!   edge is at `xcg - 0.15 MAC`, the MAC at its spanwise station `(b/6)(1 + 2 lambda)/(1 + lambda)`
//!   on the quarter-chord line swept by the quarter-chord sweep; the root quarter chord at
//!   `wing_root_c4_z_m`; sections rotated by the incidence about their quarter chord, nose up.
//! - tails: each aerodynamic centre (the quarter point of its MAC) `ht_arm_m` / `vt_arm_m` aft of
//!   the cg; the horizontal tail's root quarter chord at `ht_root_c4_z_m`; the vertical tail's
//!   root on the fuselage's top line, z = radius, which the flat-topped tail cone keeps level.
//! - The trapezoids are the reference ones of Table 1 (the wing's and the horizontal tail's reach
//!   the plane of symmetry); what is drawn starts a little inside the fuselage (the root rib, all
//!   of whose points are inside it), so no gap shows. The exposed span, the one the elevators'
//!   ratio and the wing's bending refer to, starts at the junction: where the quarter-chord line
//!   enters the fuselage.
//! - Every piece between two spanwise stations is a ruled (straight-line) surface, which the
//!   trapezoids are; sections stay streamwise (parallel to x-z for the wing and horizontal tail,
//!   x-y for the fin).

use super::ac3d::{Material, Mesh, Object, P3};
use super::airfoil::{self, Section};
use crate::model::{AircraftModel, Geometry, Naca4};

/// Sides of the fuselage's cross-section polygon.
pub const FUSELAGE_SIDES: usize = 24;
/// Nose cone length (an ellipse of revolution), in fuselage radii (at most a fifth of the length).
pub const NOSE_LENGTH_RADII: f64 = 2.5;
/// Rings of the nose cone.
pub const NOSE_RINGS: usize = 6;
/// Tail cone length, in fuselage radii (at most 40 % of the length).
pub const TAIL_CONE_LENGTH_RADII: f64 = 7.0;
/// Radius of the tail cone's end, as a fraction of the fuselage radius.
pub const TAIL_END_RADIUS_FRACTION: f64 = 0.25;
/// Rings of the tail cone.
pub const TAIL_RINGS: usize = 8;
/// Aileron chord, a fraction of the local wing chord (not in the paper).
pub const AILERON_CHORD_FRACTION: f64 = 0.25;
/// Elevator chord, a fraction of the local horizontal-tail chord (not in the paper).
pub const ELEVATOR_CHORD_FRACTION: f64 = 0.30;
/// Rudder chord, a fraction of the local vertical-tail chord (not in the paper).
pub const RUDDER_CHORD_FRACTION: f64 = 0.30;
/// The engines' spanwise station, a fraction of the semispan (the paper: "two jet engines under
/// the wing", nothing more).
pub const ENGINE_SEMISPAN_FRACTION: f64 = 0.35;
/// Nacelle radius and length, in fuselage radii.
pub const NACELLE_RADIUS_RADII: f64 = 0.45;
pub const NACELLE_LENGTH_RADII: f64 = 2.6;
/// Sides of the nacelles' cross-section polygon.
pub const NACELLE_SIDES: usize = 16;
/// The wing's bending segments per side: four inboard of the ailerons, one per aileron. The
/// paper's structure has six ribs per half wing; the stations here are the ailerons' edges so
/// that no aileron spans a bending hinge.
pub const WING_SEGMENTS: usize = 6;
/// How far inside the fuselage a root rib stays: a fraction of the local half width.
const INSIDE: f64 = 0.97;

/// Material indices.
pub const FUSELAGE: usize = 0;
pub const SKIN: usize = 1;
pub const SURFACE: usize = 2;
pub const NACELLE: usize = 3;

/// The materials, in index order: fuselage white, wings and tails grey, control surfaces orange,
/// nacelles dark grey.
pub fn materials() -> Vec<Material> {
    vec![
        Material { name: "fuselage", rgb: [0.92, 0.92, 0.92] },
        Material { name: "skin", rgb: [0.62, 0.64, 0.68] },
        Material { name: "control-surface", rgb: [0.95, 0.5, 0.1] },
        Material { name: "nacelle", rgb: [0.3, 0.31, 0.33] },
    ]
}

/// The fuselage: a body of revolution about the x axis with a nose cone, the cylinder of Table 1,
/// and a tail cone whose top stays on the cylinder's top line while it narrows (so its axis
/// rises, as airliners' tail cones do).
#[derive(Debug, Clone, PartialEq)]
pub struct Fuselage {
    pub length: f64,
    pub radius: f64,
    pub nose: f64,
    pub tail_start: f64,
    pub end_radius: f64,
}

impl Fuselage {
    pub fn new(g: &Geometry) -> Self {
        let (l, r) = (g.length_m, g.fuselage_radius_m);
        Fuselage {
            length: l,
            radius: r,
            nose: (NOSE_LENGTH_RADII * r).min(0.2 * l),
            tail_start: l - (TAIL_CONE_LENGTH_RADII * r).min(0.4 * l),
            end_radius: TAIL_END_RADIUS_FRACTION * r,
        }
    }

    /// The cross-section at x: its centre's height and its radius.
    pub fn section(&self, x: f64) -> (f64, f64) {
        let r = self.radius;
        if x <= 0.0 {
            (0.0, 0.0)
        } else if x < self.nose {
            let u = 1.0 - x / self.nose;
            (0.0, r * (1.0 - u * u).max(0.0).sqrt())
        } else if x <= self.tail_start {
            (0.0, r)
        } else {
            let t = ((x - self.tail_start) / (self.length - self.tail_start)).min(1.0);
            let rad = r - (r - self.end_radius) * t.powf(1.5);
            (r - rad, rad)
        }
    }

    /// The radius of the circle inscribed in the cross-section's polygon: the mesh is outside it.
    fn inner(&self, x: f64) -> (f64, f64) {
        let (zc, r) = self.section(x);
        (zc, r * (std::f64::consts::PI / FUSELAGE_SIDES as f64).cos())
    }

    /// Half the width of the fuselage at height z (0 above or below it); the mesh is at least as
    /// wide.
    pub fn half_width(&self, x: f64, z: f64) -> f64 {
        let (zc, r) = self.inner(x);
        (r * r - (z - zc) * (z - zc)).max(0.0).sqrt()
    }

    /// The height of the fuselage's upper surface at y (its centre's height beyond its side); the
    /// mesh is at least as high.
    pub fn top(&self, x: f64, y: f64) -> f64 {
        let (zc, r) = self.inner(x);
        zc + (r * r - y * y).max(0.0).sqrt()
    }

    pub fn mesh(&self) -> Mesh {
        let mut xs: Vec<f64> = (1..=NOSE_RINGS)
            .map(|k| self.nose * (1.0 - (std::f64::consts::FRAC_PI_2 * k as f64 / NOSE_RINGS as f64).cos()))
            .collect();
        xs.push(self.tail_start);
        xs.extend(
            (1..=TAIL_RINGS).map(|k| self.tail_start + (self.length - self.tail_start) * k as f64 / TAIL_RINGS as f64),
        );
        let rings: Vec<(f64, f64, f64)> = xs
            .iter()
            .map(|&x| {
                let (zc, r) = self.section(x);
                (x, zc, r)
            })
            .collect();
        revolution(&rings, 0.0, FUSELAGE_SIDES, Some(P3::zeros()))
    }
}

/// A body of revolution: rings `(x, z of the axis, radius)` about axes parallel to x at `y`,
/// closed at the front by `tip` (a cone to that point) or a flat cap, at the back by a flat cap.
/// Ring vertex j is at angle 2 pi j / sides from the top, towards +y.
fn revolution(rings: &[(f64, f64, f64)], y: f64, sides: usize, tip: Option<P3>) -> Mesh {
    let mut m = Mesh::default();
    let ids: Vec<Vec<usize>> = rings
        .iter()
        .map(|&(x, zc, r)| {
            (0..sides)
                .map(|j| {
                    let (s, c) = (std::f64::consts::TAU * j as f64 / sides as f64).sin_cos();
                    m.vertex(P3::new(x, y + r * s, zc + r * c))
                })
                .collect()
        })
        .collect();
    let next = |j: usize| (j + 1) % sides;
    match tip {
        Some(p) => {
            let t = m.vertex(p);
            for j in 0..sides {
                m.face(&[t, ids[0][j], ids[0][next(j)]]);
            }
        }
        None => m.face(&ids[0]),
    }
    for w in ids.windows(2) {
        for j in 0..sides {
            m.face(&[w[0][j], w[1][j], w[1][next(j)], w[0][next(j)]]);
        }
    }
    if let Some(last) = ids.last() {
        m.face(&last.iter().rev().copied().collect::<Vec<_>>());
    }
    m
}

/// Which way a planform's span runs: along +y (the wing's and the horizontal tail's right half)
/// or along +z (the fin).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SpanAxis {
    Lateral,
    Vertical,
}

/// A trapezoidal panel: the right half of the wing or the horizontal tail (the left is its mirror
/// image), or the fin. Stations `eta` run from the reference root (the plane of symmetry, or the
/// fuselage's top for the fin) to `span` at the tip.
#[derive(Debug, Clone, PartialEq)]
pub struct Planform {
    pub axis: SpanAxis,
    pub root_chord: f64,
    pub taper: f64,
    /// Semispan, or the fin's height.
    pub span: f64,
    pub tan_sweep_c4: f64,
    pub tan_dihedral: f64,
    /// Incidence, nose up (rad).
    pub incidence: f64,
    /// The root's quarter-chord point.
    pub root_c4: P3,
    pub profile: Naca4,
}

impl Planform {
    /// The right half of a trapezoid of area `area` and span `span` (tip to tip; the fin's
    /// height for the fin), its root quarter chord at `root_c4`.
    #[allow(clippy::too_many_arguments)]
    fn trapezoid(
        axis: SpanAxis,
        area: f64,
        span: f64,
        taper: f64,
        sweep_deg: f64,
        dihedral_deg: f64,
        incidence_deg: f64,
        root_c4: P3,
        profile: Naca4,
    ) -> Self {
        // Tip-to-tip span and root chord of a trapezoid with this area: S = b c_r (1 + lambda) / 2,
        // with b the fin's height for the fin (one panel) and the tip-to-tip span otherwise.
        let root_chord = 2.0 * area / (span * (1.0 + taper));
        Planform {
            axis,
            root_chord,
            taper,
            span: if axis == SpanAxis::Lateral { span / 2.0 } else { span },
            tan_sweep_c4: sweep_deg.to_radians().tan(),
            tan_dihedral: dihedral_deg.to_radians().tan(),
            incidence: incidence_deg.to_radians(),
            root_c4,
            profile,
        }
    }

    pub fn chord(&self, eta: f64) -> f64 {
        self.root_chord * (1.0 - (1.0 - self.taper) * eta / self.span)
    }

    /// The mean aerodynamic chord, (2/3) c_r (1 + lambda + lambda^2) / (1 + lambda).
    pub fn mac(&self) -> f64 {
        let l = self.taper;
        2.0 / 3.0 * self.root_chord * (1.0 + l + l * l) / (1.0 + l)
    }

    /// The MAC's station, (span / 3)(1 + 2 lambda) / (1 + lambda): (b/6)(...) for a half wing.
    pub fn mac_station(&self) -> f64 {
        self.span / 3.0 * (1.0 + 2.0 * self.taper) / (1.0 + self.taper)
    }

    /// The quarter-chord point at station eta.
    pub fn c4(&self, eta: f64) -> P3 {
        let sweep = eta * self.tan_sweep_c4;
        match self.axis {
            SpanAxis::Lateral => self.root_c4 + P3::new(sweep, eta, eta * self.tan_dihedral),
            SpanAxis::Vertical => self.root_c4 + P3::new(sweep, 0.0, eta),
        }
    }

    /// The point of station eta's section at (x/c, z/c) of its profile: z/c up (the fin's to its
    /// left, -y), the section turned by the incidence about its quarter chord.
    pub fn point(&self, eta: f64, xc: f64, zc: f64) -> P3 {
        let c = self.chord(eta);
        let (dx, dz) = ((xc - 0.25) * c, zc * c);
        match self.axis {
            SpanAxis::Lateral => {
                let (s, co) = self.incidence.sin_cos();
                self.c4(eta) + P3::new(dx * co + dz * s, 0.0, -dx * s + dz * co)
            }
            SpanAxis::Vertical => self.c4(eta) + P3::new(dx, -dz, 0.0),
        }
    }

    /// The point on the camber line at x/c of station eta (a hinge line's point).
    pub fn camber_point(&self, eta: f64, xc: f64) -> P3 {
        self.point(eta, xc, airfoil::camber(&self.profile, xc).0)
    }
}

/// A closed shell of `pl` from station `ea` to `eb` (ea < eb) over chord stations `i0..=i1` of
/// `sec`: skin, the flat faces at i0 and i1 where they are not the leading or trailing edge, and
/// flat end caps at both stations. Faces point out.
fn shell(pl: &Planform, sec: &Section, ea: f64, eb: f64, i0: usize, i1: usize) -> Mesh {
    let last = sec.upper.len() - 1;
    // The section's outline: the upper surface aft, then the lower surface forward; the leading
    // and trailing edges are one point each.
    let on_edge = |i: usize| (i == 0 && i0 == 0) || (i == last && i1 == last);
    let mut outline: Vec<(bool, usize)> = (i0..=i1).map(|i| (true, i)).collect();
    outline.extend((i0..=i1).rev().filter(|&i| !on_edge(i)).map(|i| (false, i)));
    let mut m = Mesh::default();
    let ring = |eta: f64, m: &mut Mesh| -> Vec<usize> {
        outline
            .iter()
            .map(|&(up, i)| {
                let [x, z] = if up { sec.upper[i] } else { sec.lower[i] };
                m.vertex(pl.point(eta, x, z))
            })
            .collect()
    };
    let (a, b) = (ring(ea, &mut m), ring(eb, &mut m));
    let n = outline.len();
    for j in 0..n {
        let k = (j + 1) % n;
        m.face(&[a[j], a[k], b[k], b[j]]);
    }
    // End caps as strips between the upper and the lower surface (the outline need not be
    // convex): at eb as the outline runs, at ea reversed.
    let index = |up: bool, i: usize| -> usize {
        let up = up || on_edge(i);
        outline.iter().position(|&(u, j)| u == up && j == i).unwrap_or(0)
    };
    for i in i0..i1 {
        let q = [index(true, i), index(true, i + 1), index(false, i + 1), index(false, i)];
        m.face(&q.map(|j| b[j]));
        m.face(&[a[q[3]], a[q[2]], a[q[1]], a[q[0]]]);
    }
    m
}

/// The skin of `pl` from `ea` to `eb`: full chord, but only forward of the hinge (chord station
/// `hinge`) where one of `cuts` (spans of control surfaces) is. One closed shell per span.
fn skin(pl: &Planform, sec: &Section, hinge: usize, ea: f64, eb: f64, cuts: &[(f64, f64)]) -> Mesh {
    let mut at: Vec<f64> = vec![ea, eb];
    at.extend(cuts.iter().flat_map(|&(p, q)| [p, q]).filter(|&e| e > ea && e < eb));
    at.sort_by(f64::total_cmp);
    at.dedup_by(|p, q| (*p - *q).abs() < 1e-9);
    let last = sec.upper.len() - 1;
    let mut m = Mesh::default();
    for w in at.windows(2) {
        let mid = 0.5 * (w[0] + w[1]);
        let cut = cuts.iter().any(|&(p, q)| p < mid && mid < q);
        m.append(shell(pl, sec, w[0], w[1], 0, if cut { hinge } else { last }));
    }
    m
}

/// Where a lateral panel's quarter-chord line enters the fuselage.
fn junction(pl: &Planform, fus: &Fuselage) -> f64 {
    let mut eta = 0.0;
    for _ in 0..20 {
        let p = pl.c4(eta);
        eta = fus.half_width(p.x, p.z);
    }
    eta
}

/// A lateral panel's root rib: a station no further out than `junction` whose whole section is
/// inside the fuselage.
fn lateral_rib(pl: &Planform, sec: &Section, fus: &Fuselage, junction: f64) -> f64 {
    let mut eta = junction;
    for _ in 0..8 {
        let inside = sec
            .upper
            .iter()
            .chain(&sec.lower)
            .map(|&[x, z]| {
                let p = pl.point(eta, x, z);
                INSIDE * fus.half_width(p.x, p.z)
            })
            .fold(junction, f64::min);
        eta = inside;
    }
    eta
}

/// The fin's root rib: a station below its root (the fuselage's top line) whose whole section is
/// inside the fuselage.
fn fin_rib(pl: &Planform, sec: &Section, fus: &Fuselage) -> f64 {
    let margin = (1.0 - INSIDE) * fus.radius;
    let mut eta = 0.0;
    for _ in 0..8 {
        eta = sec
            .upper
            .iter()
            .chain(&sec.lower)
            .map(|&[x, z]| {
                let p = pl.point(eta, x, z);
                fus.top(p.x, p.y) - pl.root_c4.z - margin
            })
            .fold(0.0, f64::min);
    }
    eta
}

/// Which Table 5 surfaces move a control surface: the symmetric deflection, and the
/// anti-symmetric one (ailerons), which the left side's surface takes negated.
#[derive(Debug, Clone, PartialEq)]
pub struct ControlSurface {
    /// The right side's object (the fin's for a rudder).
    pub object: String,
    /// The left side's object, if the surface has a mirror image.
    pub left: Option<String>,
    pub symmetric: &'static str,
    pub antisymmetric: Option<&'static str>,
    /// The hinge line on the right side (the fin's): its inboard (lower) and outboard (upper)
    /// ends, on the camber line at the surface's leading edge.
    pub hinge: (P3, P3),
}

/// The airframe: the world's objects, and what the animations need.
#[derive(Debug, Clone)]
pub struct Airframe {
    pub objects: Vec<Object>,
    pub fuselage: Fuselage,
    pub wing: Planform,
    pub ht: Planform,
    pub vt: Planform,
    /// The right wing's bending stations (y): the junction, the segments' outboard edges, the tip.
    /// Segment k (1-based) runs from station k-1 to station k and is `wing-right-k`.
    pub bending: Vec<f64>,
    pub surfaces: Vec<ControlSurface>,
}

pub const RIGHT: &str = "-right";
pub const LEFT: &str = "-left";

/// The name of the wing's bending segment `k` (1-based) on a side ([`RIGHT`] or [`LEFT`]).
pub fn wing_segment(k: usize, side: &str) -> String {
    format!("wing{side}-{k}")
}

pub fn build(model: &AircraftModel) -> Airframe {
    let g = &model.geometry;
    let cs = &model.control_surfaces;
    let fus = Fuselage::new(g);

    // The wing, placed so that the cg is at 15 % of its MAC.
    let mut wing = Planform::trapezoid(
        SpanAxis::Lateral,
        g.sw_m2,
        g.bw_m,
        g.wing_taper_ratio,
        g.wing_sweep_c4_deg,
        g.wing_dihedral_deg,
        g.wing_incidence_deg,
        P3::zeros(),
        model.profiles.wing,
    );
    let (mac, y_mac) = (wing.mac(), wing.mac_station());
    let mac_le_x = model.mass.xcg_m - 0.15 * mac;
    wing.root_c4 = P3::new(mac_le_x + 0.25 * mac - y_mac * wing.tan_sweep_c4, 0.0, g.wing_root_c4_z_m);

    let mut ht = Planform::trapezoid(
        SpanAxis::Lateral,
        g.sh_m2,
        g.bh_m,
        g.ht_taper_ratio,
        g.ht_sweep_c4_deg,
        g.ht_dihedral_deg,
        g.ht_incidence_deg,
        P3::zeros(),
        model.profiles.ht,
    );
    let ht_ac_x = model.mass.xcg_m + g.ht_arm_m;
    ht.root_c4 = P3::new(ht_ac_x - ht.mac_station() * ht.tan_sweep_c4, 0.0, g.ht_root_c4_z_m);

    let mut vt = Planform::trapezoid(
        SpanAxis::Vertical,
        g.sv_m2,
        g.bv_m,
        g.vt_taper_ratio,
        g.vt_sweep_c4_deg,
        0.0,
        0.0,
        P3::zeros(),
        model.profiles.vt,
    );
    let vt_ac_x = model.mass.xcg_m + g.vt_arm_m;
    vt.root_c4 = P3::new(vt_ac_x - vt.mac_station() * vt.tan_sweep_c4, 0.0, fus.radius);

    let mut surfaces = Vec::new();

    // The right wing: six bending segments, nested, each carrying what is outboard of it.
    let (xs, hinge) = airfoil::stations(1.0 - AILERON_CHORD_FRACTION);
    let sec = airfoil::section(&wing.profile, &xs);
    let last = xs.len() - 1;
    let tip = wing.span;
    let y_j = junction(&wing, &fus);
    let rib = lateral_rib(&wing, &sec, &fus, y_j);
    let exposed = tip - y_j;
    let a_out = (tip - cs.aileron_tip_gap_m).clamp(y_j + 0.2 * exposed, tip);
    let a_in = (a_out - cs.aileron_span_ratio * tip).max(y_j + 0.1 * exposed);
    let a_split = a_in + cs.inboard_aileron_ratio * (a_out - a_in);
    let mut bending: Vec<f64> = (0..=4).map(|k| y_j + (a_in - y_j) * k as f64 / 4.0).collect();
    bending.extend([a_split, tip]);
    let cuts = [(a_in, a_split), (a_split, a_out)];
    let mut segments: Vec<Object> = (1..=WING_SEGMENTS)
        .map(|k| {
            let from = if k == 1 { rib } else { bending[k - 1] };
            Object::new(wing_segment(k, RIGHT), SKIN, skin(&wing, &sec, hinge, from, bending[k], &cuts))
        })
        .collect();
    let segment_of = |y: f64| (1..=WING_SEGMENTS).find(|&k| y < bending[k]).unwrap_or(WING_SEGMENTS) - 1;
    for (name, (p, q), sym, anti) in
        [("aileron-inboard", (a_in, a_split), "dasi", "daai"), ("aileron-outboard", (a_split, a_out), "daso", "daao")]
    {
        let object = format!("{name}{RIGHT}");
        segments[segment_of(0.5 * (p + q))].kids.push(Object::new(
            &object,
            SURFACE,
            shell(&wing, &sec, p, q, hinge, last),
        ));
        surfaces.push(ControlSurface {
            object,
            left: Some(format!("{name}{LEFT}")),
            symmetric: sym,
            antisymmetric: Some(anti),
            hinge: (wing.camber_point(p, xs[hinge]), wing.camber_point(q, xs[hinge])),
        });
    }
    let y_engine = ENGINE_SEMISPAN_FRACTION * tip;
    let (nacelle, pylon) = engine(&wing, y_engine, model.propulsion.thrust_line_z_m, fus.radius);
    let k = segment_of(y_engine);
    segments[k].kids.push(Object::new(format!("nacelle{RIGHT}"), NACELLE, nacelle));
    segments[k].kids.push(Object::new(format!("pylon{RIGHT}"), SKIN, pylon));
    let mut wing_right: Option<Object> = None;
    for mut segment in segments.into_iter().rev() {
        segment.kids.extend(wing_right.take());
        wing_right = Some(segment);
    }

    // The right horizontal tail and its elevators.
    let (xs, hinge) = airfoil::stations(1.0 - ELEVATOR_CHORD_FRACTION);
    let sec = airfoil::section(&ht.profile, &xs);
    let tip = ht.span;
    let y_j = junction(&ht, &fus);
    let rib = lateral_rib(&ht, &sec, &fus, y_j);
    let e_out = (tip - cs.elevator_tip_gap_m).clamp(y_j + 0.2 * (tip - y_j), tip);
    let e_in = (e_out - cs.elevator_span_ratio * (tip - y_j)).max(y_j);
    let e_split = e_in + cs.inboard_elevator_ratio * (e_out - e_in);
    let mut ht_right = Object::new(format!("htail{RIGHT}"), SKIN, skin(&ht, &sec, hinge, rib, tip, &[(e_in, e_out)]));
    for (name, (p, q), sym) in
        [("elevator-inboard", (e_in, e_split), "dei"), ("elevator-outboard", (e_split, e_out), "deo")]
    {
        let object = format!("{name}{RIGHT}");
        ht_right.kids.push(Object::new(&object, SURFACE, shell(&ht, &sec, p, q, hinge, xs.len() - 1)));
        surfaces.push(ControlSurface {
            object,
            left: Some(format!("{name}{LEFT}")),
            symmetric: sym,
            antisymmetric: None,
            hinge: (ht.camber_point(p, xs[hinge]), ht.camber_point(q, xs[hinge])),
        });
    }

    // The fin and its rudders.
    let (xs, hinge) = airfoil::stations(1.0 - RUDDER_CHORD_FRACTION);
    let sec = airfoil::section(&vt.profile, &xs);
    let tip = vt.span;
    let rib = fin_rib(&vt, &sec, &fus);
    let r_out = (tip - cs.rudder_tip_gap_m).clamp(0.2 * tip, tip);
    let r_in = (r_out - cs.rudder_span_ratio * tip).max(0.0);
    let r_split = r_in + cs.lower_rudder_ratio * (r_out - r_in);
    let mut fin = Object::new("vtail", SKIN, skin(&vt, &sec, hinge, rib, tip, &[(r_in, r_out)]));
    for (name, (p, q), sym) in [("rudder-lower", (r_in, r_split), "drl"), ("rudder-upper", (r_split, r_out), "dru")] {
        fin.kids.push(Object::new(name, SURFACE, shell(&vt, &sec, p, q, hinge, xs.len() - 1)));
        surfaces.push(ControlSurface {
            object: name.to_string(),
            left: None,
            symmetric: sym,
            antisymmetric: None,
            hinge: (vt.camber_point(p, xs[hinge]), vt.camber_point(q, xs[hinge])),
        });
    }

    let mut objects = vec![Object::new("fuselage", FUSELAGE, fus.mesh())];
    for right in wing_right.into_iter().chain([ht_right]) {
        let left = right.mirrored_y(RIGHT, LEFT);
        objects.push(right);
        objects.push(left);
    }
    objects.push(fin);
    Airframe { objects, fuselage: fus, wing, ht, vt, bending, surfaces }
}

/// The right engine: a nacelle on the thrust line at station `y` and the pylon that holds it
/// under the wing. Sizes are visual, in fuselage radii; the nacelle's exit is under the wing's
/// leading edge plus a tenth of the chord.
fn engine(wing: &Planform, y: f64, z: f64, radius: f64) -> (Mesh, Mesh) {
    let (r, len) = (NACELLE_RADIUS_RADII * radius, NACELLE_LENGTH_RADII * radius);
    let c = wing.chord(y);
    let le = wing.point(y, 0.0, 0.0).x;
    let rear = le + 0.1 * c;
    let front = rear - len;
    let rings: Vec<(f64, f64, f64)> =
        [(0.0, 0.85), (0.25, 1.0), (0.6, 1.0), (1.0, 0.7)].iter().map(|&(f, k)| (front + f * len, z, k * r)).collect();
    let nacelle = revolution(&rings, y, NACELLE_SIDES, None);
    // The pylon, a box of trapezoidal side: its foot inside the nacelle's top, its head inside the
    // wing on the camber line between 5 % and 50 % of the chord.
    let w = 0.15 * r;
    let foot = z + 0.7 * r;
    let (head_f, head_r) = (wing.camber_point(y, 0.05), wing.camber_point(y, 0.5));
    let side = [(front + 0.3 * len, foot), (rear - 0.1 * len, foot), (head_r.x, head_r.z), (head_f.x, head_f.z)];
    let mut pylon = Mesh::default();
    let ids: Vec<usize> = [-w, w]
        .iter()
        .flat_map(|&dy| side.map(|(x, zz)| (x, zz, dy)))
        .map(|(x, zz, dy)| pylon.vertex(P3::new(x, y + dy, zz)))
        .collect();
    pylon.face(&[ids[0], ids[1], ids[2], ids[3]]);
    pylon.face(&[ids[7], ids[6], ids[5], ids[4]]);
    for a in 0..4 {
        let b = (a + 1) % 4;
        pylon.face(&[ids[b], ids[a], ids[a + 4], ids[b + 4]]);
    }
    (nacelle, pylon)
}
