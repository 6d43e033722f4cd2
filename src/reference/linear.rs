//! Linear models of the coupled aircraft about a trim, by central differences of the nonlinear
//! `f(x, u)`: `dx_dot = A dx + B du`, `dy = C dx + D du`, with outputs the rigid states, eta and
//! the five incremental loads.

use nalgebra::{DMatrix, DVector};

use crate::flex::FlexError;
use crate::reference::coupled::CoupledModel;
use crate::reference::rigid::{Controls, RigidState};
use crate::reference::trim::Trim;

/// A named linear model (names carry units, as `("alpha", "rad")`).
#[derive(Debug, Clone, serde::Serialize)]
pub struct LinearModel {
    pub states: Vec<Signal>,
    pub inputs: Vec<Signal>,
    pub outputs: Vec<Signal>,
    #[serde(rename = "A", serialize_with = "rows")]
    pub a: DMatrix<f64>,
    #[serde(rename = "B", serialize_with = "rows")]
    pub b: DMatrix<f64>,
    #[serde(rename = "C", serialize_with = "rows")]
    pub c: DMatrix<f64>,
    #[serde(rename = "D", serialize_with = "rows")]
    pub d: DMatrix<f64>,
    /// The operating point: state, input and output values at the trim.
    pub x0: Vec<f64>,
    pub u0: Vec<f64>,
    pub y0: Vec<f64>,
}

#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Signal {
    pub name: String,
    pub unit: String,
}

/// A matrix as its rows, the layout of every matrix in flexsim's JSON (`serialize_with`).
pub fn rows<S: serde::Serializer>(m: &DMatrix<f64>, s: S) -> Result<S::Ok, S::Error> {
    use serde::ser::SerializeSeq;
    let mut seq = s.serialize_seq(Some(m.nrows()))?;
    for r in m.row_iter() {
        seq.serialize_element(&r.iter().copied().collect::<Vec<f64>>())?;
    }
    seq.end()
}

/// [`rows`]'s inverse (`deserialize_with`): rows of one length; no rows is a 0 x 0 matrix.
pub fn from_rows<'de, D: serde::Deserializer<'de>>(d: D) -> Result<DMatrix<f64>, D::Error> {
    let rows: Vec<Vec<f64>> = serde::Deserialize::deserialize(d)?;
    let ncols = rows.first().map_or(0, Vec::len);
    if let Some(i) = rows.iter().position(|r| r.len() != ncols) {
        return Err(serde::de::Error::custom(format!("row {i} has {} values, row 0 {ncols}", rows[i].len())));
    }
    Ok(DMatrix::from_fn(rows.len(), ncols, |i, j| rows[i][j]))
}

fn signals<'a>(names: impl IntoIterator<Item = (&'a str, &'a str)>) -> Vec<Signal> {
    names.into_iter().map(|(n, u)| Signal { name: n.to_string(), unit: u.to_string() }).collect()
}

/// Outputs: rigid states, eta_i, then the loads dL, dY, dRoll, dM, dN.
fn outputs(coupled: &CoupledModel, x: &DVector<f64>, u: &Controls) -> Result<(DVector<f64>, DVector<f64>), FlexError> {
    let e = coupled.evaluate(x, u)?;
    let nm = coupled.model.n_modes();
    let mut y = DVector::zeros(RigidState::LEN + nm + 5);
    y.rows_mut(0, RigidState::LEN).copy_from(&x.rows(0, RigidState::LEN));
    y.rows_mut(RigidState::LEN, nm).copy_from(&e.eta);
    y.rows_mut(RigidState::LEN + nm, 5).copy_from_slice(&e.loads.to_array());
    Ok((e.x_dot, y))
}

/// Linearizes about `trim` (a trim of the same `coupled` model).
pub fn linearize(coupled: &CoupledModel, trim: &Trim) -> Result<LinearModel, FlexError> {
    let x0 = trim.state.clone();
    let u0 = DVector::from_row_slice(&trim.controls.to_array());
    let (n, m) = (x0.len(), u0.len());
    let (_, y0) = outputs(coupled, &x0, &trim.controls)?;
    let p = y0.len();
    let (mut a, mut b) = (DMatrix::zeros(n, n), DMatrix::zeros(n, m));
    let (mut c, mut d) = (DMatrix::zeros(p, n), DMatrix::zeros(p, m));
    let step = |v: f64| 1e-6 * v.abs().max(1.0);
    for j in 0..n {
        let h = step(x0[j]);
        let (mut xp, mut xm) = (x0.clone(), x0.clone());
        xp[j] += h;
        xm[j] -= h;
        let (fp, yp) = outputs(coupled, &xp, &trim.controls)?;
        let (fm, ym) = outputs(coupled, &xm, &trim.controls)?;
        a.set_column(j, &((fp - fm) / (2.0 * h)));
        c.set_column(j, &((yp - ym) / (2.0 * h)));
    }
    for j in 0..m {
        let h = step(u0[j]);
        let (mut up, mut um) = (u0.clone(), u0.clone());
        up[j] += h;
        um[j] -= h;
        let (fp, yp) = outputs(coupled, &x0, &Controls::from_slice(up.as_slice()))?;
        let (fm, ym) = outputs(coupled, &x0, &Controls::from_slice(um.as_slice()))?;
        b.set_column(j, &((fp - fm) / (2.0 * h)));
        d.set_column(j, &((yp - ym) / (2.0 * h)));
    }
    let states: Vec<Signal> = coupled.state_names().into_iter().map(|(name, unit)| Signal { name, unit }).collect();
    let mut out = signals(RigidState::NAMES);
    out.extend((1..=coupled.model.n_modes()).map(|i| Signal { name: format!("eta{i}"), unit: "1".into() }));
    out.extend(signals([("dL", "N"), ("dY", "N"), ("dRoll", "N m"), ("dM", "N m"), ("dN", "N m")]));
    Ok(LinearModel {
        states,
        inputs: signals(Controls::NAMES),
        outputs: out,
        a,
        b,
        c,
        d,
        x0: x0.iter().copied().collect(),
        u0: u0.iter().copied().collect(),
        y0: y0.iter().copied().collect(),
    })
}

impl LinearModel {
    /// The model with some states removed (rows and columns of A, columns of C, rows of B).
    /// Used to drop psi, whose only pole is the trivial zero.
    pub fn without_states(&self, names: &[&str]) -> LinearModel {
        let keep: Vec<usize> =
            (0..self.states.len()).filter(|i| !names.contains(&self.states[*i].name.as_str())).collect();
        let pick = |m: &DMatrix<f64>, rows: bool, cols: bool| {
            let r: Vec<usize> = if rows { keep.clone() } else { (0..m.nrows()).collect() };
            let c: Vec<usize> = if cols { keep.clone() } else { (0..m.ncols()).collect() };
            DMatrix::from_fn(r.len(), c.len(), |i, j| m[(r[i], c[j])])
        };
        LinearModel {
            states: keep.iter().map(|i| self.states[*i].clone()).collect(),
            inputs: self.inputs.clone(),
            outputs: self.outputs.clone(),
            a: pick(&self.a, true, true),
            b: pick(&self.b, true, false),
            c: pick(&self.c, false, true),
            d: self.d.clone(),
            x0: keep.iter().map(|i| self.x0[*i]).collect(),
            u0: self.u0.clone(),
            y0: self.y0.clone(),
        }
    }
}
