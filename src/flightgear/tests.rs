//! The generated files read back as FlightGear reads them: the AC3D text parsed (a small parser
//! of its own, strict about counts and references), the animations parsed from the XML and
//! applied to the parsed vertices through the object hierarchy.

use std::collections::{BTreeMap, BTreeSet, HashMap};
use std::path::Path;

use nalgebra::{Rotation3, Unit};

use super::ac3d::{P3, from_ac};
use super::airframe::{self, Airframe};
use super::animation::{self, Rotate, jsbsim};
use super::model_files;
use crate::jsbsim::property;
use crate::model::{AircraftModel, Coef, RIGID_COLUMNS, SURFACES};

const CONFS: [&str; 3] = ["conf1", "conf2", "conf3"];

fn conf(name: &str) -> AircraftModel {
    AircraftModel::load_named(&Path::new(env!("CARGO_MANIFEST_DIR")).join("aircraft"), name).unwrap()
}

/// One parsed AC3D object, vertices in the model frame.
#[derive(Debug, Clone)]
struct Obj {
    name: String,
    vertices: Vec<P3>,
    faces: Vec<Vec<usize>>,
    kids: Vec<Obj>,
}

impl Obj {
    fn walk<'a>(&'a self, parent: Option<&'a str>, out: &mut Vec<(&'a Obj, Option<&'a str>)>) {
        out.push((self, parent));
        for k in &self.kids {
            k.walk(Some(&self.name), out);
        }
    }
}

/// The parsed file: material count, the world's name, its objects.
struct Ac {
    world: String,
    objects: Vec<Obj>,
}

impl Ac {
    fn all(&self) -> Vec<(&Obj, Option<&str>)> {
        let mut out = Vec::new();
        for o in &self.objects {
            o.walk(None, &mut out);
        }
        out
    }

    fn get(&self, name: &str) -> &Obj {
        self.all().into_iter().map(|(o, _)| o).find(|o| o.name == name).unwrap_or_else(|| panic!("no object {name}"))
    }
}

struct Lines<'a> {
    it: std::iter::Enumerate<std::str::Lines<'a>>,
}

impl<'a> Lines<'a> {
    fn next(&mut self) -> Result<(usize, &'a str), String> {
        self.it.next().map(|(i, l)| (i + 1, l)).ok_or_else(|| "unexpected end of file".to_string())
    }

    /// The line `KEY value`, its value.
    fn value(&mut self, key: &str) -> Result<&'a str, String> {
        let (n, l) = self.next()?;
        l.strip_prefix(key)
            .and_then(|v| v.strip_prefix(' '))
            .ok_or_else(|| format!("line {n}: expected {key}, got {l:?}"))
    }

    fn count(&mut self, key: &str) -> Result<usize, String> {
        let v = self.value(key)?;
        v.parse().map_err(|_| format!("{key} {v:?} is not a count"))
    }

    fn quoted(&mut self, key: &str) -> Result<String, String> {
        let v = self.value(key)?;
        v.strip_prefix('"')
            .and_then(|v| v.strip_suffix('"'))
            .map(String::from)
            .ok_or_else(|| format!("{key} {v:?} not quoted"))
    }
}

fn numbers(l: &str, n: usize) -> Result<Vec<f64>, String> {
    let v: Vec<f64> =
        l.split_whitespace().map(|t| t.parse::<f64>()).collect::<Result<_, _>>().map_err(|e| format!("{l:?}: {e}"))?;
    if v.len() == n { Ok(v) } else { Err(format!("{l:?}: {} numbers, expected {n}", v.len())) }
}

fn parse_ac(text: &str) -> Result<Ac, String> {
    let mut lines = Lines { it: text.lines().enumerate() };
    if lines.next()?.1 != "AC3Db" {
        return Err("no AC3Db header".into());
    }
    let mut materials = 0;
    let mut line = lines.next()?;
    while let Some(rest) = line.1.strip_prefix("MATERIAL ") {
        let t: Vec<&str> = rest.split_whitespace().collect();
        let at = |k: &str| t.iter().position(|x| *x == k).ok_or(format!("material {rest:?}: no {k}"));
        for (key, n) in [("rgb", 3), ("amb", 3), ("emis", 3), ("spec", 3), ("shi", 1), ("trans", 1)] {
            let i = at(key)?;
            numbers(&t.get(i + 1..i + 1 + n).ok_or("short material")?.join(" "), n)?;
        }
        materials += 1;
        line = lines.next()?;
    }
    if line.1 != "OBJECT world" {
        return Err(format!("line {}: expected OBJECT world", line.0));
    }
    let world = lines.quoted("name")?;
    let kids = lines.count("kids")?;
    let objects = (0..kids).map(|_| object(&mut lines, materials)).collect::<Result<Vec<_>, _>>()?;
    if let Some((n, l)) = lines.it.next() {
        return Err(format!("line {}: {l:?} after the last object", n + 1));
    }
    Ok(Ac { world, objects })
}

fn object(lines: &mut Lines, materials: usize) -> Result<Obj, String> {
    let (n, l) = lines.next()?;
    if l != "OBJECT poly" {
        return Err(format!("line {n}: expected OBJECT poly, got {l:?}"));
    }
    let name = lines.quoted("name")?;
    numbers(lines.value("crease")?, 1)?;
    let nv = lines.count("numvert")?;
    let vertices = (0..nv)
        .map(|_| {
            let v = numbers(lines.next()?.1, 3)?;
            Ok(from_ac([v[0], v[1], v[2]]))
        })
        .collect::<Result<Vec<_>, String>>()?;
    let ns = lines.count("numsurf")?;
    let mut faces = Vec::new();
    for _ in 0..ns {
        if lines.value("SURF")? != "0x10" {
            return Err(format!("{name}: not a shaded polygon"));
        }
        if lines.count("mat")? >= materials {
            return Err(format!("{name}: no such material"));
        }
        let nr = lines.count("refs")?;
        let refs = (0..nr)
            .map(|_| {
                let l = lines.next()?.1;
                let t: Vec<&str> = l.split_whitespace().collect();
                let i: usize = t.first().and_then(|v| v.parse().ok()).ok_or(format!("{name}: ref {l:?}"))?;
                if t.len() != 3 || i >= nv {
                    return Err(format!("{name}: ref {l:?} of {nv} vertices"));
                }
                Ok(i)
            })
            .collect::<Result<Vec<_>, String>>()?;
        if nr < 3 {
            return Err(format!("{name}: a surface of {nr} refs"));
        }
        faces.push(refs);
    }
    let nk = lines.count("kids")?;
    let kids = (0..nk).map(|_| object(lines, materials)).collect::<Result<Vec<_>, _>>()?;
    Ok(Obj { name, vertices, faces, kids })
}

fn parse_xml(text: &str) -> (String, Vec<Rotate>) {
    let doc = roxmltree::Document::parse(text).unwrap();
    let root = doc.root_element();
    assert_eq!(root.tag_name().name(), "PropertyList");
    let child = |n: roxmltree::Node, tag: &str| -> String {
        n.children()
            .find(|c| c.has_tag_name(tag))
            .and_then(|c| c.text())
            .unwrap_or_else(|| panic!("no {tag}"))
            .to_string()
    };
    let num = |n: roxmltree::Node, tag: &str| -> f64 { child(n, tag).parse().unwrap() };
    let path = child(root, "path");
    let rotations = root
        .children()
        .filter(|c| c.has_tag_name("animation"))
        .map(|a| {
            assert_eq!(child(a, "type"), "rotate");
            let c = a.children().find(|c| c.has_tag_name("center")).unwrap();
            let x = a.children().find(|c| c.has_tag_name("axis")).unwrap();
            Rotate {
                object: child(a, "object-name"),
                property: child(a, "property"),
                factor: num(a, "factor"),
                center: P3::new(num(c, "x-m"), num(c, "y-m"), num(c, "z-m")),
                axis: P3::new(num(x, "x"), num(x, "y"), num(x, "z")),
            }
        })
        .collect();
    (path, rotations)
}

/// A configuration's generated files, parsed, with the airframe they came from.
struct Model {
    model: AircraftModel,
    frame: Airframe,
    ac: Ac,
    path: String,
    rotations: Vec<Rotate>,
    texts: Vec<String>,
}

fn generated(name: &str) -> Model {
    let model = conf(name);
    let files = model_files(&model, &format!("{name}-rt"));
    let ac = parse_ac(&files[0].text).unwrap_or_else(|e| panic!("{name}: {e}"));
    let (path, rotations) = parse_xml(&files[1].text);
    Model {
        frame: airframe::build(&model),
        model,
        ac,
        path,
        rotations,
        texts: files.into_iter().map(|f| f.text).collect(),
    }
}

impl Model {
    /// Where FlightGear draws vertex `p` of `object` with these property values: the object's own
    /// rotations (the last listed innermost), then its parent's, up to the world.
    fn moved(&self, object: &str, p: P3, props: &HashMap<String, f64>) -> P3 {
        let parents: HashMap<&str, Option<&str>> =
            self.ac.all().into_iter().map(|(o, p)| (o.name.as_str(), p)).collect();
        let mut q = p;
        let mut at = Some(object);
        while let Some(name) = at {
            for r in self.rotations.iter().filter(|r| r.object == name).rev() {
                let deg = r.factor * props.get(&r.property).copied().unwrap_or(0.0);
                let rot = Rotation3::from_axis_angle(&Unit::new_normalize(r.axis), deg.to_radians());
                q = rot * (q - r.center) + r.center;
            }
            at = parents[name];
        }
        q
    }

    /// Every vertex of the objects whose names start with one of `prefixes` and hold `side`.
    fn vertices(&self, prefixes: &[&str], side: &str) -> Vec<P3> {
        self.ac
            .all()
            .into_iter()
            .filter(|(o, _)| prefixes.iter().any(|p| o.name.starts_with(p)) && o.name.contains(side))
            .flat_map(|(o, _)| o.vertices.clone())
            .collect()
    }
}

/// A trapezoid recomputed from a panel's vertices: its chord at the two ends (leading edge the
/// foremost vertex, trailing edge the rearmost; their distance, so an incidence does not shorten
/// it), extended linearly to the reference root `root`.
struct Recomputed {
    area: f64,
    span: f64,
    mac: f64,
    mac_le_x: f64,
}

fn recompute(vertices: &[P3], station: impl Fn(&P3) -> f64, root: f64, panels: f64) -> Recomputed {
    let lo = vertices.iter().map(&station).fold(f64::INFINITY, f64::min);
    let hi = vertices.iter().map(&station).fold(f64::NEG_INFINITY, f64::max);
    let ends = |at: f64| {
        let sec: Vec<&P3> = vertices.iter().filter(|p| (station(p) - at).abs() < 1e-5).collect();
        let le = **sec.iter().min_by(|a, b| a.x.total_cmp(&b.x)).unwrap();
        let te = **sec.iter().max_by(|a, b| a.x.total_cmp(&b.x)).unwrap();
        ((te - le).norm(), le.x)
    };
    let ((c_lo, le_lo), (c_hi, le_hi)) = (ends(lo), ends(hi));
    let along = |a: f64, b: f64, at: f64| a + (b - a) * (at - lo) / (hi - lo);
    let (c0, ct) = (along(c_lo, c_hi, root), c_hi);
    let span = hi - root;
    let taper = ct / c0;
    let mac = 2.0 / 3.0 * (c0 * c0 + c0 * ct + ct * ct) / (c0 + ct);
    let mac_station = root + span / 3.0 * (1.0 + 2.0 * taper) / (1.0 + taper);
    Recomputed {
        area: panels * span * (c0 + ct) / 2.0,
        span: panels * span,
        mac,
        mac_le_x: along(le_lo, le_hi, mac_station),
    }
}

fn close(what: &str, got: f64, want: f64, rel: f64) {
    assert!((got - want).abs() <= rel * want.abs(), "{what}: {got} for {want} (tolerance {} %)", rel * 100.0);
}

#[test]
fn planforms_match_table_1() {
    for name in CONFS {
        let m = generated(name);
        let g = &m.model.geometry;
        let wing = recompute(&m.vertices(&["wing-", "aileron-"], "-right"), |p| p.y, 0.0, 2.0);
        let ht = recompute(&m.vertices(&["htail-", "elevator-"], "-right"), |p| p.y, 0.0, 2.0);
        let vt = recompute(&m.vertices(&["vtail", "rudder-"], ""), |p| p.z, g.fuselage_radius_m, 1.0);
        for (what, r, area, span, mac) in [
            ("wing", &wing, g.sw_m2, g.bw_m, g.cw_m),
            ("horizontal tail", &ht, g.sh_m2, g.bh_m, g.ch_m),
            ("vertical tail", &vt, g.sv_m2, g.bv_m, g.cv_m),
        ] {
            close(&format!("{name} {what} area"), r.area, area, 0.01);
            close(&format!("{name} {what} span"), r.span, span, 0.01);
            // Table 1's conf1 horizontal-tail MAC, 2.43 m, is 1.7 % above that of the trapezoid
            // of its own area, span and taper (2.39 m); every other MAC agrees within 0.4 %.
            let tolerance = if (name, what) == ("conf1", "horizontal tail") { 0.02 } else { 0.01 };
            close(&format!("{name} {what} MAC"), r.mac, mac, tolerance);
        }
        // The tails' aerodynamic centres (quarter MAC) at their arms behind the cg.
        close(&format!("{name} ht arm"), ht.mac_le_x + 0.25 * ht.mac - m.model.mass.xcg_m, g.ht_arm_m, 0.01);
        close(&format!("{name} vt arm"), vt.mac_le_x + 0.25 * vt.mac - m.model.mass.xcg_m, g.vt_arm_m, 0.01);
    }
}

#[test]
fn the_cg_is_at_15_percent_of_the_wing_mac() {
    for name in CONFS {
        let m = generated(name);
        let wing = recompute(&m.vertices(&["wing-", "aileron-"], "-right"), |p| p.y, 0.0, 2.0);
        let at = (m.model.mass.xcg_m - wing.mac_le_x) / wing.mac;
        assert!((at - 0.15).abs() < 0.001, "{name}: the cg at {at} of the MAC");
        // And the left wing is the right one's mirror image.
        let left = recompute(&m.vertices(&["wing-", "aileron-"], "-left"), |p| -p.y, 0.0, 2.0);
        assert!((left.mac_le_x - wing.mac_le_x).abs() < 1e-9 && (left.area - wing.area).abs() < 1e-9);
    }
}

#[test]
fn the_ac3d_text_parses_back() {
    for name in CONFS {
        let m = generated(name);
        assert!(m.ac.world.contains("do not edit") && m.ac.world.contains(&format!("aircraft/{name}/flex-model.toml")));
        // The same tree as the airframe's, vertex for vertex (to the micrometre written).
        let ours: Vec<&super::ac3d::Object> = m.frame.objects.iter().flat_map(|o| o.walk()).collect();
        let read = m.ac.all();
        assert_eq!(ours.len(), read.len());
        for (o, (r, _)) in ours.iter().zip(&read) {
            assert_eq!((&o.name, o.mesh.faces.len(), o.kids.len()), (&r.name, r.faces.len(), r.kids.len()));
            assert_eq!(o.mesh.faces, r.faces, "{}", o.name);
            assert!(o.mesh.vertices.iter().zip(&r.vertices).all(|(a, b)| (a - b).amax() <= 5.1e-7), "{}", o.name);
        }
        let names: BTreeSet<&str> = read.iter().map(|(o, _)| o.name.as_str()).collect();
        assert_eq!(names.len(), read.len(), "{name}: object names are not unique");
        let triangles: usize = ours.iter().map(|o| o.mesh.triangles()).sum();
        assert!((1000..5000).contains(&triangles), "{name}: {triangles} triangles");
        // The nesting the animations rely on: each wing segment carries the next, the ailerons and
        // the engine ride on segments, the surfaces on their tails.
        let parent: HashMap<&str, Option<&str>> = read.iter().map(|(o, p)| (o.name.as_str(), *p)).collect();
        for side in ["right", "left"] {
            for k in 2..=airframe::WING_SEGMENTS {
                assert_eq!(
                    parent[format!("wing-{side}-{k}").as_str()],
                    Some(format!("wing-{side}-{}", k - 1).as_str())
                );
            }
            assert_eq!(parent[format!("wing-{side}-1").as_str()], None);
            assert_eq!(parent[format!("aileron-inboard-{side}").as_str()], Some(format!("wing-{side}-5").as_str()));
            assert_eq!(parent[format!("aileron-outboard-{side}").as_str()], Some(format!("wing-{side}-6").as_str()));
            assert_eq!(parent[format!("elevator-outboard-{side}").as_str()], Some(format!("htail-{side}").as_str()));
            assert!(parent[format!("nacelle-{side}").as_str()].unwrap().starts_with(&format!("wing-{side}-")));
        }
        assert_eq!(parent["rudder-upper"], Some("vtail"));
    }
    // And the parser refuses what it should.
    let good = model_files(&conf("conf1"), "conf1-rt").remove(0).text;
    for (from, to) in
        [("numvert 8\n", "numvert 9\n"), ("refs 4\n0 0 0\n", "refs 4\n999 0 0\n"), ("kids 0\n", "kids 1\n")]
    {
        assert!(good.contains(from), "{from:?}");
        assert!(parse_ac(&good.replacen(from, to, 1)).is_err(), "{from:?} -> {to:?}");
    }
}

#[test]
fn every_mesh_is_closed_flat_faced_and_faces_out() {
    for name in CONFS {
        let m = generated(name);
        for (o, _) in m.ac.all() {
            let mut edges: BTreeMap<(usize, usize), usize> = BTreeMap::new();
            let mut volume = 0.0;
            for f in &o.faces {
                let p: Vec<P3> = f.iter().map(|&i| o.vertices[i]).collect();
                // Newell's normal: its length is twice the area.
                let mut n = P3::zeros();
                for i in 0..p.len() {
                    let (a, b) = (p[i], p[(i + 1) % p.len()]);
                    n += a.cross(&b);
                    *edges.entry((f[i], f[(i + 1) % f.len()])).or_default() += 1;
                }
                assert!(n.norm() > 1e-9, "{name} {}: a degenerate face {f:?}", o.name);
                let u = n.normalize();
                let flat = p.iter().map(|q| (q - p[0]).dot(&u).abs()).fold(0.0, f64::max);
                assert!(flat < 1e-5, "{name} {}: face {f:?} off its plane by {flat} m", o.name);
                volume += p[0].dot(&n) / 6.0;
            }
            for (&(a, b), &k) in &edges {
                assert_eq!(k, 1, "{name} {}: edge {a}-{b} used {k} times the same way", o.name);
                assert_eq!(edges.get(&(b, a)), Some(&1), "{name} {}: edge {a}-{b} is open", o.name);
            }
            assert!(volume > 0.0, "{name} {}: faces point in (volume {volume})", o.name);
        }
    }
}

#[test]
fn roots_are_inside_the_fuselage_and_the_engines_below_the_wing() {
    for name in CONFS {
        let m = generated(name);
        let f = &m.frame.fuselage;
        for (prefix, side) in [("wing-", "-right"), ("htail-", "-right"), ("wing-", "-left"), ("htail-", "-left")] {
            let v = m.vertices(&[prefix], side);
            let root = v.iter().map(|p| p.y.abs()).fold(f64::INFINITY, f64::min);
            for p in v.iter().filter(|p| (p.y.abs() - root).abs() < 1e-6) {
                assert!(p.y.abs() < f.half_width(p.x, p.z), "{name} {prefix}{side}: root rib vertex {p:?} outside");
            }
        }
        let fin = m.vertices(&["vtail"], "");
        let foot = fin.iter().map(|p| p.z).fold(f64::INFINITY, f64::min);
        assert!(foot < f.radius);
        for p in fin.iter().filter(|p| (p.z - foot).abs() < 1e-6) {
            assert!(p.z < f.top(p.x, p.y), "{name}: fin root vertex {p:?} outside");
        }
        let nacelle_top = m.vertices(&["nacelle-"], "-right").iter().map(|p| p.z).fold(f64::NEG_INFINITY, f64::max);
        let wing_bottom = m.vertices(&["wing-"], "-right").iter().map(|p| p.z).fold(f64::INFINITY, f64::min);
        assert!(nacelle_top < wing_bottom, "{name}: nacelle top {nacelle_top}, wing bottom {wing_bottom}");
    }
}

#[test]
fn table_2_spans_need_no_clamping() {
    for name in CONFS {
        let m = generated(name);
        let (g, cs) = (&m.model.geometry, &m.model.control_surfaces);
        let hinge = |object: &str| m.frame.surfaces.iter().find(|s| s.object == object).unwrap().hinge;
        let semi = g.bw_m / 2.0;
        let (ai, ao) = (hinge("aileron-inboard-right"), hinge("aileron-outboard-right"));
        let a_len = cs.aileron_span_ratio * semi;
        for (got, want) in [
            (ao.1.y, semi - cs.aileron_tip_gap_m),
            (ai.0.y, semi - cs.aileron_tip_gap_m - a_len),
            (ai.1.y, semi - cs.aileron_tip_gap_m - a_len + cs.inboard_aileron_ratio * a_len),
            (ao.0.y, ai.1.y),
        ] {
            assert!((got - want).abs() < 1e-9, "{name}: aileron edge {got} for {want}");
        }
        let (ei, eo) = (hinge("elevator-inboard-right"), hinge("elevator-outboard-right"));
        let exposed = g.bh_m / 2.0 - ei.0.y;
        assert!(
            (eo.1.y - g.bh_m / 2.0).abs() < 1e-9
                && (ei.1.y - ei.0.y - cs.inboard_elevator_ratio * exposed).abs() < 1e-9
        );
        let (rl, ru) = (hinge("rudder-lower"), hinge("rudder-upper"));
        let r = g.fuselage_radius_m;
        for (got, want) in [(rl.0.z, r), (rl.1.z, r + cs.lower_rudder_ratio * g.bv_m), (ru.1.z, r + g.bv_m)] {
            assert!((got - want).abs() < 1e-9, "{name}: rudder edge {got} for {want}");
        }
        assert!(m.frame.bending.windows(2).all(|w| w[0] < w[1]), "{:?}", m.frame.bending);
        assert_eq!(m.frame.bending.len(), airframe::WING_SEGMENTS + 1);
    }
}

fn props(pairs: &[(String, f64)]) -> HashMap<String, f64> {
    pairs.iter().cloned().collect()
}

/// A right or left wing's hinge points (the bending rotations' centres, in segment order) and
/// its tip's quarter-chord point, with the junction and tip stations.
fn wing_line(m: &Model, side: &str) -> (Vec<P3>, P3, f64, f64) {
    let centres: Vec<P3> = (1..=airframe::WING_SEGMENTS)
        .map(|k| m.rotations.iter().find(|r| r.object == format!("wing{side}-{k}")).unwrap().center)
        .collect();
    let tip_y = m.vertices(&["wing-"], side).iter().map(|p| p.y.abs()).fold(0.0, f64::max);
    let (first, last) = (centres[0], centres[centres.len() - 1]);
    let tip = first + (last - first) * (tip_y - first.y.abs()) / (last.y.abs() - first.y.abs());
    (centres.clone(), tip, first.y.abs(), tip_y)
}

/// The largest relative error of the hinges' and the tip's rise against tip s^2 at `tip` metres
/// on `side`, and how far inboard the tip moves (m).
fn bending_error(m: &Model, side: &str, tip_m: f64) -> (f64, f64) {
    let tip_property =
        jsbsim(if side == airframe::RIGHT { property::WING_TIP_UP_RIGHT_M } else { property::WING_TIP_UP_LEFT_M });
    let p = props(&[(tip_property, tip_m)]);
    let (centres, tip, y0, y_tip) = wing_line(m, side);
    let mut worst: f64 = 0.0;
    // Hinge k (the centre of segment k + 1's rotation) is on segment k's outboard edge.
    let mut points: Vec<(String, P3)> = (1..centres.len()).map(|k| (format!("wing{side}-{k}"), centres[k])).collect();
    points.push((format!("wing{side}-{}", centres.len()), tip));
    let mut inboard = 0.0;
    for (object, q) in points {
        let s = (q.y.abs() - y0) / (y_tip - y0);
        let moved = m.moved(&object, q, &p);
        let want = tip_m * s * s;
        worst = worst.max(((moved.z - q.z) - want).abs() / want.abs());
        inboard = q.y.abs() - moved.y.abs();
    }
    // The hinge at the junction does not move.
    let j = m.moved(&format!("wing{side}-1"), centres[0], &p);
    assert!((j - centres[0]).norm() < 1e-12);
    (worst, inboard)
}

#[test]
fn bending_puts_the_hinges_on_the_parabola() {
    for name in CONFS {
        let m = generated(name);
        for side in [airframe::RIGHT, airframe::LEFT] {
            let (worst, _) = bending_error(&m, side, 1.0);
            assert!(worst < 0.05, "{name} {side}: {worst}");
            // What rides on the wing goes with it: the outboard aileron's tip trailing edge rises
            // with the tip, the nacelle somewhat.
            let tip_property = jsbsim(if side == airframe::RIGHT {
                property::WING_TIP_UP_RIGHT_M
            } else {
                property::WING_TIP_UP_LEFT_M
            });
            let p = props(&[(tip_property.clone(), 1.0)]);
            let aileron = m.ac.get(&format!("aileron-outboard{side}"));
            let te = *aileron.vertices.iter().max_by(|a, b| (a.y.abs() + a.x).total_cmp(&(b.y.abs() + b.x))).unwrap();
            let rise = m.moved(&aileron.name, te, &p).z - te.z;
            assert!((rise - 1.0).abs() < 0.05, "{name} {side}: aileron tip rises {rise}");
            let nacelle = m.ac.get(&format!("nacelle{side}"));
            let rise = m.moved(&nacelle.name, nacelle.vertices[0], &p).z - nacelle.vertices[0].z;
            assert!(rise > 0.0 && rise < 0.3, "{name} {side}: nacelle rises {rise}");
            // The other side's property leaves this side alone.
            let other =
                if side == airframe::RIGHT { property::WING_TIP_UP_LEFT_M } else { property::WING_TIP_UP_RIGHT_M };
            assert!((m.moved(&aileron.name, te, &props(&[(jsbsim(other), 1.0)])) - te).norm() < 1e-12);
        }
    }
}

#[test]
fn small_angle_error_at_conf3s_trim_deflection() {
    // conf3's first mode at the Table 10 trim: |eta_1| = 3.74 m of tip deflection (the modes'
    // coordinates are their largest deflection in metres). docs/flightgear-model.md quotes these.
    let m = generated("conf3");
    let tip = m.model.paper.trim.eta[0].abs();
    let (worst, inboard) = bending_error(&m, airframe::RIGHT, tip);
    assert!((tip - 3.74).abs() < 1e-12);
    assert!(worst > 0.015 && worst < 0.02, "worst rise error {worst}");
    assert!(inboard > 0.55 && inboard < 0.62, "the tip moves inboard by {inboard} m");
    let c1 = generated("conf1");
    let (worst1, inboard1) = bending_error(&c1, airframe::RIGHT, c1.model.paper.trim.eta[0].abs());
    assert!(worst1 < 0.002 && inboard1 < 0.04, "conf1: {worst1}, {inboard1} m");
}

fn derivative(m: &AircraftModel, row: Coef, column: &str) -> f64 {
    m.rigid[(row as usize, RIGID_COLUMNS.iter().position(|c| *c == column).unwrap())]
}

#[test]
fn surfaces_deflect_by_the_papers_signs() {
    for name in CONFS {
        let m = generated(name);
        let d = |row, col| derivative(&m.model, row, col);
        let surface = |s: &str| jsbsim(&property::surface_rad(s));
        // The trailing edge (rearmost vertex) of an object, and how it moves.
        let te_move = |object: &str, p: &HashMap<String, f64>| {
            let o = m.ac.get(object);
            let te = *o.vertices.iter().max_by(|a, b| a.x.total_cmp(&b.x)).unwrap();
            (m.moved(object, te, p) - te, te)
        };
        let check_angle = |object: &str, delta: P3, te: P3| {
            let r = m.rotations.iter().find(|r| r.object == object).unwrap();
            let arm = (te - r.center).cross(&r.axis).norm();
            close(&format!("{name} {object} turn"), delta.norm(), 2.0 * arm * (0.05_f64).sin(), 1e-6);
        };
        // Symmetric deflections: trailing edges down on both sides when they add lift.
        for (s, object) in [
            ("dei", "elevator-inboard"),
            ("deo", "elevator-outboard"),
            ("dasi", "aileron-inboard"),
            ("daso", "aileron-outboard"),
        ] {
            assert!(d(Coef::CL, s) > 0.0, "{name}: CL_{s}");
            let p = props(&[(surface(s), 0.1)]);
            for side in [airframe::RIGHT, airframe::LEFT] {
                let object = format!("{object}{side}");
                let (delta, te) = te_move(&object, &p);
                assert!(delta.z < 0.0, "{name} {object}: +0.1 rad {s} moves the trailing edge by {delta:?}");
                check_angle(&object, delta, te);
            }
        }
        // Anti-symmetric: positive rolls left (Cl < 0), the right trailing edge down.
        for (s, object) in [("daai", "aileron-inboard"), ("daao", "aileron-outboard")] {
            assert!(d(Coef::Cl, s) < 0.0, "{name}: Cl_{s}");
            let p = props(&[(surface(s), 0.1)]);
            let (right, _) = te_move(&format!("{object}-right"), &p);
            let (left, _) = te_move(&format!("{object}-left"), &p);
            assert!(right.z < 0.0 && left.z > 0.0, "{name} {s}: right {right:?}, left {left:?}");
        }
        // Rudders: a side force to the left (CY < 0) yawing the nose right (Cn > 0) behind the
        // cg is the trailing edge moved right.
        for (s, object) in [("drl", "rudder-lower"), ("dru", "rudder-upper")] {
            assert!(d(Coef::CY, s) < 0.0 && d(Coef::Cn, s) > 0.0, "{name}: CY_{s}, Cn_{s}");
            let (delta, te) = te_move(object, &props(&[(surface(s), 0.1)]));
            assert!(delta.y > 0.0 && delta.y > 10.0 * delta.z.abs(), "{name} {object}: {delta:?}");
            check_angle(object, delta, te);
        }
        // Each surface answers to its own deflections only.
        for s in SURFACES {
            let p = props(&[(surface(s), 0.1)]);
            let moved: BTreeSet<&str> =
                m.ac.all()
                    .into_iter()
                    .filter(|(o, _)| o.vertices.iter().any(|v| (m.moved(&o.name, *v, &p) - v).norm() > 1e-9))
                    .map(|(o, _)| o.name.as_str())
                    .collect();
            let want: BTreeSet<&str> = m
                .frame
                .surfaces
                .iter()
                .filter(|c| c.symmetric == s || c.antisymmetric == Some(s))
                .flat_map(|c| std::iter::once(c.object.as_str()).chain(c.left.as_deref()))
                .collect();
            assert_eq!(moved, want, "{name}: {s}");
        }
    }
}

#[test]
fn animations_read_only_the_real_time_aircrafts_properties() {
    let actuators =
        crate::control::actuator::Actuators::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("aircraft")).unwrap();
    for name in CONFS {
        let m = generated(name);
        assert_eq!(m.path, format!("{name}-rt.ac"));
        let mut allowed: BTreeSet<String> = SURFACES.iter().map(|s| jsbsim(&property::surface_rad(s))).collect();
        allowed.insert(jsbsim(property::WING_TIP_UP_RIGHT_M));
        allowed.insert(jsbsim(property::WING_TIP_UP_LEFT_M));
        let read: BTreeSet<String> = m.rotations.iter().map(|r| r.property.clone()).collect();
        assert_eq!(read, allowed, "{name}");
        // The surfaces' properties are the real-time aircraft's own (its flight controls write them).
        let rt = crate::jsbsim::realtime::generate_native(&m.model, &actuators, &Default::default());
        for s in SURFACES {
            let defined = format!("name=\"{}\"", property::surface_rad(s));
            assert!(rt[0].text.contains(&defined), "{name}: the real-time aircraft has no {defined}");
        }
        // Every animated object is in the AC3D file, every axis a unit vector.
        let names: BTreeSet<String> = m.ac.all().into_iter().map(|(o, _)| o.name.clone()).collect();
        for r in &m.rotations {
            assert!(names.contains(&r.object), "{name}: {} animated but not drawn", r.object);
            assert!((r.axis.norm() - 1.0).abs() < 1e-12);
        }
        assert_eq!(animation::animations(&m.frame), m.rotations, "{name}: the XML carries the animations exactly");
    }
}

#[test]
fn the_files_are_where_the_set_file_looks() {
    let model = conf("conf2");
    let files = model_files(&model, "conf2-rt");
    let paths: Vec<String> = files.iter().map(|f| f.relative_path.display().to_string()).collect();
    assert_eq!(paths, ["aircraft/conf2-rt/Models/conf2-rt.ac", "aircraft/conf2-rt/Models/conf2-rt.xml"]);
    assert_eq!(super::model_path("conf2-rt"), "Aircraft/conf2-rt/Models/conf2-rt.xml");
    assert!(
        files[1]
            .text
            .starts_with("<!-- Generated by `flexsim gen-aircraft` from aircraft/conf2/flex-model.toml: do not edit.")
    );
    assert_eq!(model_files(&model, "conf2-rt"), files, "deterministic");
    let m = generated("conf2");
    assert_eq!(m.texts.len(), 2);
}
