//! A small AC3D writer (format `AC3Db`): materials, objects nested through `kids`, polygons.
//!
//! Axes. AC3D is y-up, and FlightGear turns every `.ac` file it loads into its model frame
//! (x aft, y right, z up) by the rotation AC `(x, y, z)` -> model `(x, -z, y)`: simgear's
//! `ACProcessPolicy` (simgear/scene/model/ModelRegistry.cxx, release/2020.3, the same in next)
//! puts a static `MatrixTransform` with rows `(1 0 0) (0 0 1) (0 -1 0)` above the loaded file,
//! and OSG's row-vector convention (`p' = p M`) makes that `(x, -z, y)`; the optimizer's
//! `FLATTEN_STATIC_TRANSFORMS` then bakes it into the vertices, so animation centres and axes are
//! read in the model frame. The writer therefore writes a model-frame point `(x, y, z)` as the AC
//! vertex `(x, z, -y)`. The installed c172p agrees: its `leftaileron` has AC z from +2.6 to
//! +5.5 m and its rotate animation's axis model y from -5.46 to -2.62 m. The rotation is proper
//! (determinant 1), so a face's winding seen from outside is the same in both frames.
//!
//! What OSG's AC loader (osgPlugins/ac/ac3d.cpp, also simgear's ReaderWriterAC3D.cxx) does with
//! what is written here: `name` may be quoted and then holds spaces; every object becomes an
//! `osg::Group` of that name whose `kids` are its children (so an animation of an object moves
//! its kids); surfaces are single-sided with back faces culled, front faces counter-clockwise
//! seen from outside; `SURF 0x10` is a smooth-shaded polygon whose normals are averaged across
//! edges sharper than the object's `crease` angle only; texture coordinates are read and unused
//! here. The world object's name is dropped (the loader renames the root "World"), which is why
//! the generated-file notice goes there: AC3D has no comments.

use nalgebra::Vector3;

/// A point in the model frame (x aft, y right, z up; metres).
pub type P3 = Vector3<f64>;

/// A material: diffuse colour; the rest is fixed (a little specular, opaque).
#[derive(Debug, Clone, PartialEq)]
pub struct Material {
    pub name: &'static str,
    pub rgb: [f64; 3],
}

/// Polygons over a vertex list; each face lists vertex indices counter-clockwise seen from
/// outside.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Mesh {
    pub vertices: Vec<P3>,
    pub faces: Vec<Vec<usize>>,
}

impl Mesh {
    pub fn vertex(&mut self, p: P3) -> usize {
        self.vertices.push(p);
        self.vertices.len() - 1
    }

    /// Adds a face, dropping consecutive repeats of a vertex (a quad with two equal corners is a
    /// triangle).
    pub fn face(&mut self, refs: &[usize]) {
        let mut f: Vec<usize> = Vec::with_capacity(refs.len());
        for &r in refs {
            if f.last() != Some(&r) {
                f.push(r);
            }
        }
        while f.len() > 1 && f.first() == f.last() {
            f.pop();
        }
        if f.len() >= 3 {
            self.faces.push(f);
        }
    }

    /// Adds another mesh's vertices and faces (a second closed shell of the same object).
    pub fn append(&mut self, other: Mesh) {
        let base = self.vertices.len();
        self.vertices.extend(other.vertices);
        self.faces.extend(other.faces.into_iter().map(|f| f.into_iter().map(|r| r + base).collect()));
    }

    /// The mirror image in the symmetry plane y = 0, faces reversed so that they still face out.
    pub fn mirrored_y(&self) -> Mesh {
        Mesh {
            vertices: self.vertices.iter().map(|p| P3::new(p.x, -p.y, p.z)).collect(),
            faces: self.faces.iter().map(|f| f.iter().rev().copied().collect()).collect(),
        }
    }

    /// Triangles once every polygon is fanned.
    pub fn triangles(&self) -> usize {
        self.faces.iter().map(|f| f.len() - 2).sum()
    }
}

/// An object: a named mesh of one material and the objects attached to it.
#[derive(Debug, Clone, PartialEq)]
pub struct Object {
    pub name: String,
    pub material: usize,
    pub mesh: Mesh,
    pub kids: Vec<Object>,
}

impl Object {
    pub fn new(name: impl Into<String>, material: usize, mesh: Mesh) -> Self {
        Object { name: name.into(), material, mesh, kids: Vec::new() }
    }

    /// This object and all below it, depth first.
    pub fn walk(&self) -> Vec<&Object> {
        let mut all = vec![self];
        for k in &self.kids {
            all.extend(k.walk());
        }
        all
    }

    /// The object named `name`, here or below.
    pub fn find_mut(&mut self, name: &str) -> Option<&mut Object> {
        if self.name == name {
            return Some(self);
        }
        self.kids.iter_mut().find_map(|k| k.find_mut(name))
    }

    /// The mirror image in y = 0 with `from` replaced by `to` in every name.
    pub fn mirrored_y(&self, from: &str, to: &str) -> Object {
        Object {
            name: self.name.replace(from, to),
            material: self.material,
            mesh: self.mesh.mirrored_y(),
            kids: self.kids.iter().map(|k| k.mirrored_y(from, to)).collect(),
        }
    }
}

/// The crease angle (degrees) of every object: the profiles' leading edges, with the chordwise
/// spacing of [`super::airfoil`], turn by up to about 70 degrees from face to face and stay
/// smooth; trailing edges, end caps, hinge faces and the fuselage's tail cap are sharper.
pub const CREASE_DEG: f64 = 75.0;

/// The whole file: `header` is the world object's name (no `"` in it), then `objects` as its kids.
pub fn write(header: &str, materials: &[Material], objects: &[Object]) -> String {
    let mut out = String::from("AC3Db\n");
    for m in materials {
        let [r, g, b] = m.rgb;
        out.push_str(&format!(
            "MATERIAL \"{}\" rgb {} {} {}  amb 0.2 0.2 0.2  emis 0 0 0  spec 0.3 0.3 0.3  shi 32  trans 0\n",
            m.name,
            num(r),
            num(g),
            num(b)
        ));
    }
    out.push_str("OBJECT world\n");
    out.push_str(&format!("name \"{}\"\n", header.replace('"', "'")));
    out.push_str(&format!("kids {}\n", objects.len()));
    for o in objects {
        object(&mut out, o);
    }
    out
}

fn object(out: &mut String, o: &Object) {
    out.push_str("OBJECT poly\n");
    out.push_str(&format!("name \"{}\"\n", o.name.replace('"', "'")));
    out.push_str(&format!("crease {}\n", num(CREASE_DEG)));
    out.push_str(&format!("numvert {}\n", o.mesh.vertices.len()));
    for p in &o.mesh.vertices {
        let [x, y, z] = to_ac(p);
        out.push_str(&format!("{} {} {}\n", num(x), num(y), num(z)));
    }
    out.push_str(&format!("numsurf {}\n", o.mesh.faces.len()));
    for f in &o.mesh.faces {
        out.push_str(&format!("SURF 0x10\nmat {}\nrefs {}\n", o.material, f.len()));
        for r in f {
            out.push_str(&format!("{r} 0 0\n"));
        }
    }
    out.push_str(&format!("kids {}\n", o.kids.len()));
    for k in &o.kids {
        object(out, k);
    }
}

/// A model-frame point as the AC3D vertex FlightGear reads back as it (module doc).
pub fn to_ac(p: &P3) -> [f64; 3] {
    [p.x, p.z, -p.y]
}

/// An AC3D vertex as the model-frame point FlightGear makes of it.
pub fn from_ac(v: [f64; 3]) -> P3 {
    P3::new(v[0], -v[2], v[1])
}

/// Micrometres, trailing zeros dropped, no "-0".
fn num(v: f64) -> String {
    let s = format!("{v:.6}");
    let s = if s.contains('.') { s.trim_end_matches('0').trim_end_matches('.') } else { &s };
    if s == "-0" { "0".to_string() } else { s.to_string() }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn points_are_written_as_flightgear_reads_them_back() {
        // Model (x aft 1, y right 2, z up 3) -> AC (1, 3, -2) -> FlightGear's (x, -z, y).
        let p = P3::new(1.0, 2.0, 3.0);
        assert_eq!(to_ac(&p), [1.0, 3.0, -2.0]);
        assert_eq!(from_ac(to_ac(&p)), p);
        let mut m = Mesh::default();
        for q in [P3::new(0.0, 0.0, 0.0), P3::new(1.0, 0.0, 0.0), P3::new(0.0, 1.5, -0.0000001)] {
            m.vertex(q);
        }
        m.face(&[0, 1, 2]);
        let text = write("a \"notice\"", &[Material { name: "grey", rgb: [0.5, 0.5, 0.5] }], &[Object::new("t", 0, m)]);
        assert!(text.starts_with("AC3Db\nMATERIAL \"grey\" rgb 0.5 0.5 0.5 "), "{text}");
        assert!(text.contains("OBJECT world\nname \"a 'notice'\"\nkids 1\nOBJECT poly\nname \"t\"\n"), "{text}");
        assert!(text.contains(
            "numvert 3\n0 0 0\n1 0 0\n0 0 -1.5\nnumsurf 1\nSURF 0x10\nmat 0\nrefs 3\n0 0 0\n1 0 0\n2 0 0\nkids 0\n"
        ));
    }

    #[test]
    fn faces_drop_repeated_corners_and_mirrors_keep_facing_out() {
        let mut m = Mesh::default();
        m.face(&[0, 1, 1, 2, 0]);
        m.face(&[3, 3, 4]);
        assert_eq!(m.faces, vec![vec![0, 1, 2]]);
        m.vertices = vec![P3::zeros(), P3::new(1.0, 1.0, 0.0), P3::new(0.0, 1.0, 0.0)];
        let n = |m: &Mesh| {
            let f = &m.faces[0];
            let (a, b, c) = (m.vertices[f[0]], m.vertices[f[1]], m.vertices[f[2]]);
            (b - a).cross(&(c - a))
        };
        assert!(n(&m).z > 0.0 && n(&m.mirrored_y()).z > 0.0);
    }
}
