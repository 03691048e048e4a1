//! The MPC problem file: one sample's QP as JSON, so that any QP of a closed loop can be saved
//! and re-solved outside the loop (`gmpc qp FILE.json`).
//!
//! Keys (deviation variables, `mpc.md` §1): `Ad`, `Bd`, `Cd` (row-major nested arrays), `e`,
//! `horizon`, `Wy`, `Wdu` (nested arrays), `x0` (δX₀), `u_prev` (δU₋₁), `dr`, and the bounds
//! `du_min`, `du_max`, `u_min`, `u_max`, `y_min`, `y_max`. Required: `Ad`, `Bd`, `Cd`, `horizon`,
//! `Wy`, `Wdu`; `e`, `x0`, `u_prev`, `dr` default to zero; a missing or `null` bound vector, or a
//! `null` entry, is unbounded. `soft` (optional; absent or `null` = hard output bounds) softens
//! the output bounds: `{"l1": [..ny], "quadratic": [..ny]}`, per output the exact ℓ1 and the
//! small quadratic weight on its slack (both 0 = that output stays hard; a softened output needs
//! `quadratic > 0`; see [`crate::problem::soft`]). `control_horizon` (optional; absent or `null` =
//! every move free) blocks the moves from that stage on (`MpcProblem::control_horizon`). Unknown keys are errors (a typo must not silently drop a bound).
//! Every error names the field; the assembled problem is then checked by
//! [`MpcProblem::validate`].

#![allow(non_snake_case)]

use crate::problem::SoftOutputs;
use crate::{MpcError, MpcProblem};
use faer::Mat;
use serde_json::{Map, Value, json};
use thiserror::Error;

/// Why a problem file could not be read.
#[derive(Debug, Error)]
pub enum FileError {
    /// Not JSON at all.
    #[error("not valid JSON: {0}")]
    Json(#[from] serde_json::Error),
    /// A field is missing, of the wrong type, or ragged.
    #[error("`{field}`: {reason}")]
    Field {
        /// The key (with an index where it helps, e.g. `Ad[2]`).
        field: String,
        /// What is wrong.
        reason: String,
    },
    /// The data are well-formed JSON but not a valid problem.
    #[error(transparent)]
    Problem(#[from] MpcError),
}

const KEYS: [&str; 18] = [
    "Ad",
    "Bd",
    "Cd",
    "e",
    "horizon",
    "Wy",
    "Wdu",
    "x0",
    "u_prev",
    "dr",
    "du_min",
    "du_max",
    "u_min",
    "u_max",
    "y_min",
    "y_max",
    "soft",
    "control_horizon",
];

/// The `soft` key: absent or `null` = hard; else an object with exactly `l1` and `quadratic`.
fn soft(obj: &Map<String, Value>, ny: usize) -> Result<Option<SoftOutputs>, FileError> {
    let s = match obj.get("soft") {
        None | Some(Value::Null) => return Ok(None),
        Some(Value::Object(s)) => s,
        Some(v) => {
            return Err(field_err(
                "soft",
                format!(
                    "expected an object {{\"l1\": [..], \"quadratic\": [..]}} or null, found {v}"
                ),
            ));
        }
    };
    if let Some(k) = s
        .keys()
        .find(|k| !["l1", "quadratic"].contains(&k.as_str()))
    {
        return Err(field_err(format!("soft.{k}"), "is not a known key"));
    }
    let weights = |key: &str| -> Result<Vec<f64>, FileError> {
        let name = format!("soft.{key}");
        let a = s
            .get(key)
            .ok_or_else(|| field_err(&name, "is required"))?
            .as_array()
            .ok_or_else(|| field_err(&name, "expected an array of numbers"))?;
        if a.len() != ny {
            return Err(field_err(
                &name,
                format!("has {} entries, expected ny = {ny}", a.len()),
            ));
        }
        a.iter()
            .enumerate()
            .map(|(i, v)| number(v, &format!("{name}[{i}]")))
            .collect()
    };
    Ok(Some(SoftOutputs {
        l1: weights("l1")?,
        quadratic: weights("quadratic")?,
    }))
}

fn field_err(field: impl Into<String>, reason: impl Into<String>) -> FileError {
    FileError::Field {
        field: field.into(),
        reason: reason.into(),
    }
}

fn number(v: &Value, field: &str) -> Result<f64, FileError> {
    v.as_f64()
        .ok_or_else(|| field_err(field, format!("expected a number, found {v}")))
}

fn matrix(obj: &Map<String, Value>, key: &str) -> Result<Mat<f64>, FileError> {
    let rows = obj
        .get(key)
        .ok_or_else(|| field_err(key, "is required"))?
        .as_array()
        .ok_or_else(|| field_err(key, "expected an array of rows"))?;
    let mut data: Vec<Vec<f64>> = Vec::with_capacity(rows.len());
    for (i, row) in rows.iter().enumerate() {
        let name = format!("{key}[{i}]");
        let row = row
            .as_array()
            .ok_or_else(|| field_err(&name, "expected an array (a matrix row)"))?;
        let vals = row
            .iter()
            .enumerate()
            .map(|(j, v)| number(v, &format!("{key}[{i}][{j}]")))
            .collect::<Result<Vec<_>, _>>()?;
        if let Some(first) = data.first()
            && first.len() != vals.len()
        {
            return Err(field_err(
                name,
                format!("has {} entries, row 0 has {}", vals.len(), first.len()),
            ));
        }
        data.push(vals);
    }
    let ncols = data.first().map_or(0, Vec::len);
    Ok(Mat::from_fn(data.len(), ncols, |i, j| data[i][j]))
}

fn vector(obj: &Map<String, Value>, key: &str, default_len: usize) -> Result<Vec<f64>, FileError> {
    match obj.get(key) {
        None | Some(Value::Null) => Ok(vec![0.0; default_len]),
        Some(Value::Array(a)) => a
            .iter()
            .enumerate()
            .map(|(i, v)| number(v, &format!("{key}[{i}]")))
            .collect(),
        Some(v) => Err(field_err(key, format!("expected an array, found {v}"))),
    }
}

fn bound(obj: &Map<String, Value>, key: &str, n: usize, inf: f64) -> Result<Vec<f64>, FileError> {
    match obj.get(key) {
        None | Some(Value::Null) => Ok(vec![inf; n]),
        Some(Value::Array(a)) => a
            .iter()
            .enumerate()
            .map(|(i, v)| match v {
                Value::Null => Ok(inf),
                v => number(v, &format!("{key}[{i}]")),
            })
            .collect(),
        Some(v) => Err(field_err(
            key,
            format!("expected an array or null, found {v}"),
        )),
    }
}

/// Parses and validates a problem file's text.
pub fn parse_problem(text: &str) -> Result<MpcProblem, FileError> {
    let value: Value = serde_json::from_str(text)?;
    let obj = value
        .as_object()
        .ok_or_else(|| field_err("(top level)", "expected a JSON object"))?;
    if let Some(k) = obj.keys().find(|k| !KEYS.contains(&k.as_str())) {
        return Err(field_err(k.as_str(), "is not a known key"));
    }
    let Ad = matrix(obj, "Ad")?;
    let Bd = matrix(obj, "Bd")?;
    let Cd = matrix(obj, "Cd")?;
    let horizon = obj
        .get("horizon")
        .ok_or_else(|| field_err("horizon", "is required"))?;
    let horizon = horizon.as_u64().ok_or_else(|| {
        field_err(
            "horizon",
            format!("expected a positive integer, found {horizon}"),
        )
    })? as usize;
    let (nx, nu, ny) = (Ad.nrows(), Bd.ncols(), Cd.nrows());
    let p = MpcProblem {
        e: vector(obj, "e", nx)?,
        Wy: matrix(obj, "Wy")?,
        Wdu: matrix(obj, "Wdu")?,
        x0: vector(obj, "x0", nx)?,
        u_prev: vector(obj, "u_prev", nu)?,
        dr: vector(obj, "dr", ny)?,
        du_min: bound(obj, "du_min", nu, f64::NEG_INFINITY)?,
        du_max: bound(obj, "du_max", nu, f64::INFINITY)?,
        u_min: bound(obj, "u_min", nu, f64::NEG_INFINITY)?,
        u_max: bound(obj, "u_max", nu, f64::INFINITY)?,
        y_min: bound(obj, "y_min", ny, f64::NEG_INFINITY)?,
        y_max: bound(obj, "y_max", ny, f64::INFINITY)?,
        soft: soft(obj, ny)?,
        control_horizon: control_horizon(obj)?,
        Ad,
        Bd,
        Cd,
        horizon,
    };
    p.validate()?;
    Ok(p)
}

/// The problem as a problem-file JSON value (infinite bounds as `null`), for replay.
pub fn problem_to_json(p: &MpcProblem) -> Value {
    let mat = |m: &Mat<f64>| -> Value {
        (0..m.nrows())
            .map(|i| (0..m.ncols()).map(|j| m[(i, j)]).collect::<Vec<_>>())
            .collect::<Vec<_>>()
            .into()
    };
    let bnd = |v: &[f64]| -> Value {
        v.iter()
            .map(|x| if x.is_finite() { json!(x) } else { Value::Null })
            .collect::<Vec<_>>()
            .into()
    };
    let soft = match &p.soft {
        Some(s) => json!({"l1": s.l1, "quadratic": s.quadratic}),
        None => Value::Null,
    };
    json!({
        "Ad": mat(&p.Ad), "Bd": mat(&p.Bd), "Cd": mat(&p.Cd), "e": p.e, "horizon": p.horizon,
        "Wy": mat(&p.Wy), "Wdu": mat(&p.Wdu), "x0": p.x0, "u_prev": p.u_prev, "dr": p.dr,
        "du_min": bnd(&p.du_min), "du_max": bnd(&p.du_max), "u_min": bnd(&p.u_min),
        "u_max": bnd(&p.u_max), "y_min": bnd(&p.y_min), "y_max": bnd(&p.y_max),
        "soft": soft,
        "control_horizon": p.control_horizon,
    })
}

/// The optional `control_horizon` (a positive integer or `null`: no move blocking).
fn control_horizon(obj: &Map<String, Value>) -> Result<Option<usize>, FileError> {
    match obj.get("control_horizon") {
        None | Some(Value::Null) => Ok(None),
        Some(v) => v.as_u64().map(|n| Some(n as usize)).ok_or_else(|| {
            field_err(
                "control_horizon",
                format!("expected a positive integer or null, found {v}"),
            )
        }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_problems::afti16;

    #[test]
    fn round_trip_keeps_the_problem() {
        let p = afti16(10);
        let q = parse_problem(&problem_to_json(&p).to_string()).unwrap();
        assert_eq!(p.Ad, q.Ad);
        assert_eq!(p.y_max, q.y_max);
        assert_eq!(q.du_min, vec![f64::NEG_INFINITY; 2]);
    }

    fn with(key: &str, v: Value) -> String {
        let mut j = problem_to_json(&afti16(5));
        j[key] = v;
        j.to_string()
    }

    fn err(text: &str) -> String {
        parse_problem(text).unwrap_err().to_string()
    }

    #[test]
    fn errors_name_the_field() {
        assert!(err(&with("x0", json!([0, 0, 0]))).contains("`x0`"));
        assert!(err(&with("Ad", json!([[1, 0], [0]]))).contains("`Ad[1]`"));
        assert!(err(&with("Wy", json!([[1, 2], [0, 1]]))).contains("`Wy`"));
        assert!(err(&with("u_min", json!([30, 0]))).contains("`u_min[0]`"));
        assert!(err(&with("dr", json!([0, "NaN"]))).contains("`dr[1]`"));
        assert!(err(&with("horizon", json!(-1))).contains("`horizon`"));
        assert!(err(&with("y_mx", json!(null))).contains("`y_mx`"));
        let mut j = problem_to_json(&afti16(5));
        j.as_object_mut().unwrap().remove("Bd");
        assert!(err(&j.to_string()).contains("`Bd`"));
    }

    #[test]
    fn soft_key_round_trips_and_is_checked() {
        let mut p = afti16(5);
        p.soft = Some(SoftOutputs::uniform(2, 1e3, 1e-2));
        let q = parse_problem(&problem_to_json(&p).to_string()).unwrap();
        assert_eq!(q.soft, p.soft);
        assert!(
            parse_problem(&with("soft", Value::Null))
                .unwrap()
                .soft
                .is_none()
        );
        let bad = json!({"l1": [1.0, 1.0], "quadratic": [0.0, 1.0]});
        assert!(err(&with("soft", bad)).contains("`soft.quadratic`"));
        let neg = json!({"l1": [-1.0, 1.0], "quadratic": [1.0, 1.0]});
        assert!(err(&with("soft", neg)).contains("`soft.l1`"));
        assert!(err(&with("soft", json!({"l1": [1.0]}))).contains("`soft.l1`"));
        assert!(err(&with("soft", json!({"l2": []}))).contains("`soft.l2`"));
        assert!(err(&with("soft", json!(3))).contains("`soft`"));
    }

    #[test]
    fn null_entries_are_unbounded() {
        let p = parse_problem(&with("y_min", json!([null, -3.0]))).unwrap();
        assert_eq!(p.y_min, vec![f64::NEG_INFINITY, -3.0]);
    }
}
