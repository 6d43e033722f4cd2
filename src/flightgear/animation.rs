//! The model's animations and the FlightGear model XML that carries them.
//!
//! How FlightGear runs a `rotate` animation (simgear/scene/model/animation.cxx and
//! SGRotateTransform.cxx, release/2020.3): the angle in degrees is `factor * property + offset`;
//! the rotation is about the axis through `center` (metres, model frame) along `axis`
//! (normalized), positive by the right-hand rule about the axis (`set_rotation`, with OSG's
//! row-vector matrices). Each animation puts a transform above the named object, the object's
//! whole subtree (its AC3D kids) below it; a second animation of the same object puts its
//! transform between the first and the object, so the two compose (about one hinge line, their
//! angles add). Centres and axes are those of the undeformed model, in the frame of the object's
//! parent: a kid's rotation happens inside its parent's, which is what chains the wing's
//! bending segments.
//!
//! - Bending (visual; the paper gives no mode shapes): each half wing bends as z(s) = tip s^2,
//!   s from 0 at the junction with the fuselage to 1 at the tip, tip being
//!   [`property::WING_TIP_UP_RIGHT_M`] (resp. left) in metres, up. The six segments are rigid,
//!   each hinged at its inboard edge about the x axis through the quarter-chord line, so that
//!   their hinges lie on the parabola: segment k's slope is the chord of the parabola over it,
//!   tip (s_k + s_{k-1}) / L (L the exposed semispan), and its rotation, relative to the segment
//!   inside it, the change of slope (small angles: an angle is its slope). A positive tip lifts
//!   both tips: the right wing turns about +x, the left about -x.
//! - Control surfaces (the paper's section III.A): elevators and ailerons positive by the
//!   right-hand rule about their hinge line pointing to the right semispan, i.e. trailing edge
//!   down on both sides (CL_dei > 0); rudders about their hinge line pointing to the fin's tip,
//!   i.e. trailing edge to the right (CY_drl < 0, Cn_drl > 0). The angle in degrees is
//!   (180/pi) `fcs/<s>-rad`. The right ailerons turn by dasi + daai (daso + daao), the left by
//!   dasi - daai (daso - daao): two animations each. Positive daai lowers the right trailing edge
//!   and raises the left, a roll to the left (Cl_daai < 0).

use super::ac3d::P3;
use super::airframe::{Airframe, LEFT, RIGHT, wing_segment};
use crate::jsbsim::property;
use crate::jsbsim::xml::{Xml, num};

/// JSBSim's properties as FlightGear sees them.
pub fn jsbsim(name: &str) -> String {
    format!("/fdm/jsbsim/{name}")
}

/// One `rotate` animation.
#[derive(Debug, Clone, PartialEq)]
pub struct Rotate {
    pub object: String,
    pub property: String,
    /// Degrees per unit of the property.
    pub factor: f64,
    pub center: P3,
    /// A unit vector.
    pub axis: P3,
}

/// For a unit tip deflection (1 m), each bending segment's rotation relative to the segment
/// inside it (rad): `stations` are the junction, the segments' outboard edges and the tip.
pub fn bending_rad_per_m(stations: &[f64]) -> Vec<f64> {
    let (first, last) = match (stations.first(), stations.last()) {
        (Some(&a), Some(&b)) if b > a => (a, b),
        _ => return Vec::new(),
    };
    let exposed = last - first;
    let s: Vec<f64> = stations.iter().map(|y| (y - first) / exposed).collect();
    let slopes: Vec<f64> = s.windows(2).map(|w| (w[0] + w[1]) / exposed).collect();
    slopes.iter().enumerate().map(|(k, slope)| slope - if k == 0 { 0.0 } else { slopes[k - 1] }).collect()
}

fn mirror(p: P3) -> P3 {
    P3::new(p.x, -p.y, p.z)
}

fn unit(v: P3) -> P3 {
    let n = v.norm();
    if n > 0.0 { v / n } else { P3::x() }
}

/// Every animation of the model.
pub fn animations(af: &Airframe) -> Vec<Rotate> {
    let deg = 1.0_f64.to_degrees();
    let mut out = Vec::new();
    for (k, rad_per_m) in bending_rad_per_m(&af.bending).into_iter().enumerate() {
        let hinge = af.wing.c4(af.bending[k]);
        for (side, tip, center, axis) in [
            (RIGHT, property::WING_TIP_UP_RIGHT_M, hinge, P3::x()),
            (LEFT, property::WING_TIP_UP_LEFT_M, mirror(hinge), -P3::x()),
        ] {
            out.push(Rotate {
                object: wing_segment(k + 1, side),
                property: jsbsim(tip),
                factor: deg * rad_per_m,
                center,
                axis,
            });
        }
    }
    for s in &af.surfaces {
        let (inner, outer) = s.hinge;
        let mut sides = vec![(s.object.clone(), (inner + outer) / 2.0, unit(outer - inner), 1.0)];
        if let Some(left) = &s.left {
            // Pointing to the right semispan: from the left tip inboard.
            let (inner, outer) = (mirror(inner), mirror(outer));
            sides.push((left.clone(), (inner + outer) / 2.0, unit(inner - outer), -1.0));
        }
        for (object, center, axis, anti_sign) in sides {
            out.push(Rotate {
                object: object.clone(),
                property: jsbsim(&property::surface_rad(s.symmetric)),
                factor: deg,
                center,
                axis,
            });
            if let Some(anti) = s.antisymmetric {
                out.push(Rotate {
                    object,
                    property: jsbsim(&property::surface_rad(anti)),
                    factor: anti_sign * deg,
                    center,
                    axis,
                });
            }
        }
    }
    out
}

/// The model XML: `header` first (a comment), the AC3D file `ac_file` (beside it), the
/// animations.
pub fn model_xml(header: &str, ac_file: &str, animations: &[Rotate]) -> String {
    let mut x = Xml::with_header(header);
    x.open("PropertyList", &[]);
    x.leaf("path", &[], ac_file);
    x.comment(
        "Rotations (simgear's rotate animation): degrees = factor * property, right-handed about the axis through \
         the centre (model frame: x aft, y right, z up; metres). The wing's six segments per side are nested \
         (each carries the ones outboard of it), so their rotations chain; the bending is a visual approximation, \
         z = tip * s^2 (docs/flightgear-model.md).",
    );
    for a in animations {
        x.open("animation", &[]);
        x.leaf("type", &[], "rotate");
        x.leaf("object-name", &[], &a.object);
        x.leaf("property", &[], &a.property);
        x.leaf("factor", &[], &num(a.factor));
        x.open("center", &[]);
        for (tag, v) in [("x-m", a.center.x), ("y-m", a.center.y), ("z-m", a.center.z)] {
            x.leaf(tag, &[], &num(v));
        }
        x.close("center");
        x.triplet("axis", &[], [a.axis.x, a.axis.y, a.axis.z]);
        x.close("animation");
    }
    x.close("PropertyList");
    x.text
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bending_rotations_are_the_parabolas_slope_changes() {
        // Equal segments of a 6 m exposed span: slopes (2k - 1) / 36 per metre of tip.
        let r = bending_rad_per_m(&[1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0]);
        assert_eq!(r.len(), 6);
        assert!((r[0] - 1.0 / 36.0).abs() < 1e-15);
        for v in &r[1..] {
            assert!((v - 2.0 / 36.0).abs() < 1e-15, "{r:?}");
        }
        // The slopes add up to the last segment's, 11 / 36.
        assert!((r.iter().sum::<f64>() - 11.0 / 36.0).abs() < 1e-15);
        assert!(bending_rad_per_m(&[1.0]).is_empty() && bending_rad_per_m(&[2.0, 1.0]).is_empty());
    }
}
