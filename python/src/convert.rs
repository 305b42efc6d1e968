//! Conversions between shoal's values and Python's: numpy arrays and dicts out, `--set`
//! overrides and force vectors in.

use nalgebra::Vector3;
use numpy::{PyArray1, PyArrayDyn, PyArrayMethods, PyUntypedArrayMethods};
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyDict, PyFloat, PyInt, PyList, PyMapping, PyString, PyTuple};

use shoal::control::ControlInput;
use shoal::{BodyState, Model, TrueState};

/// A 3-vector as a `(3,)` float64 array.
pub fn vec3<'py>(py: Python<'py>, v: &Vector3<f64>) -> Bound<'py, PyArray1<f64>> {
    PyArray1::from_slice(py, v.as_slice())
}

/// Rows of 3-vectors as an `(n, 3)` float64 array.
pub fn rows3<'py>(
    py: Python<'py>,
    rows: impl ExactSizeIterator<Item = Vector3<f64>>,
) -> PyResult<Bound<'py, PyAny>> {
    let n = rows.len();
    let flat: Vec<f64> = rows.flat_map(|v| [v.x, v.y, v.z]).collect();
    Ok(PyArray1::from_vec(py, flat).reshape([n, 3])?.into_any())
}

/// A force (or any 3-vector) given from Python: anything `numpy.asarray` makes a `(3,)` array
/// of numbers from. `what` names it in the error.
pub fn extract_vec3(py: Python<'_>, obj: &Bound<'_, PyAny>, what: &str) -> PyResult<Vector3<f64>> {
    let array = py
        .import("numpy")?
        .call_method1("asarray", (obj, "float64"))
        .map_err(|e| PyValueError::new_err(format!("{what} must be 3 numbers (x, y, z): {e}")))?;
    let array = array.cast_into::<PyArrayDyn<f64>>()?;
    let array = array.readonly();
    if array.shape() != [3] {
        return Err(PyValueError::new_err(format!(
            "{what} must have shape (3,), got {:?}",
            array.shape()
        )));
    }
    let v = array.as_array();
    Ok(Vector3::new(v[0], v[1], v[2]))
}

/// `sim.state()`: every body's true state, robots then obstacles, as numpy arrays.
pub fn state_dict<'py>(
    py: Python<'py>,
    model: &Model,
    state: &TrueState,
) -> PyResult<Bound<'py, PyDict>> {
    let bodies: Vec<&BodyState> = state.robots.iter().chain(&state.obstacles).collect();
    let ids: Vec<&str> = model
        .robots()
        .iter()
        .map(|r| r.id.as_str())
        .chain(model.obstacles().iter().map(|o| o.id.as_str()))
        .collect();
    let is_robot: Vec<bool> = (0..bodies.len()).map(|k| k < state.robots.len()).collect();
    let d = PyDict::new(py);
    d.set_item("t_s", state.t_s)?;
    d.set_item("ids", PyList::new(py, ids)?)?;
    d.set_item("is_robot", PyArray1::from_vec(py, is_robot))?;
    d.set_item(
        "position_m",
        rows3(py, bodies.iter().map(|b| b.position_m))?,
    )?;
    d.set_item(
        "velocity_mps",
        rows3(py, bodies.iter().map(|b| b.velocity_mps))?,
    )?;
    d.set_item(
        "yaw_rad",
        PyArray1::from_iter(py, bodies.iter().map(|b| b.yaw_rad)),
    )?;
    d.set_item(
        "yaw_rate_radps",
        PyArray1::from_iter(py, bodies.iter().map(|b| b.yaw_rate_radps)),
    )?;
    Ok(d)
}

/// The ids of robot `i`'s neighbours in the order its controller sees them: the obstacles,
/// then the other robots.
pub fn neighbour_ids(model: &Model, i: usize) -> Vec<String> {
    model
        .obstacles()
        .iter()
        .map(|o| o.id.clone())
        .chain(
            model
                .robots()
                .iter()
                .enumerate()
                .filter(|(j, _)| *j != i)
                .map(|(_, r)| r.id.clone()),
        )
        .collect()
}

/// What a controller sees (`sim.observation(id)`, and the argument of a Python controller).
pub fn observation_dict<'py>(
    py: Python<'py>,
    input: &ControlInput<'_>,
    neighbour_ids: &Bound<'py, PyTuple>,
) -> PyResult<Bound<'py, PyDict>> {
    let robot = PyDict::new(py);
    robot.set_item("position_m", vec3(py, &input.robot.position_m))?;
    robot.set_item("velocity_mps", vec3(py, &input.robot.velocity_mps))?;
    robot.set_item("yaw_rad", input.robot.yaw_rad)?;
    robot.set_item("yaw_rate_radps", input.robot.yaw_rate_radps)?;
    let reference = PyDict::new(py);
    let r = input.reference;
    reference.set_item("position_m", rows3(py, r.position_m.iter().copied())?)?;
    reference.set_item("velocity_mps", rows3(py, r.velocity_mps.iter().copied())?)?;
    reference.set_item("yaw_rad", r.yaw_rad)?;
    let n = input.neighbours;
    let neighbours = PyDict::new(py);
    neighbours.set_item("ids", neighbour_ids)?;
    neighbours.set_item("position_m", rows3(py, n.iter().map(|b| b.position_m))?)?;
    neighbours.set_item("velocity_mps", rows3(py, n.iter().map(|b| b.velocity_mps))?)?;
    neighbours.set_item(
        "avoidance_radius_m",
        PyArray1::from_iter(py, n.iter().map(|b| b.avoidance_radius_m)),
    )?;
    neighbours.set_item(
        "is_robot",
        PyArray1::from_iter(py, n.iter().map(|b| b.is_robot)),
    )?;
    let d = PyDict::new(py);
    d.set_item("t_s", input.t_s)?;
    d.set_item("period_s", input.period_s)?;
    d.set_item("robot", robot)?;
    d.set_item("avoidance_radius_m", input.avoidance_radius_m)?;
    d.set_item("reference", reference)?;
    d.set_item("neighbours", neighbours)?;
    d.set_item("last_force_n", vec3(py, &input.last_force_n))?;
    Ok(d)
}

/// `overrides` (a mapping of `--set` paths to values) and `seed` as `--set` pairs. A string
/// value is taken as the command line takes it (TOML, or a bare word); numbers, booleans and
/// sequences (lists, tuples, numpy arrays) are written as TOML.
pub fn override_pairs(
    overrides: Option<&Bound<'_, PyAny>>,
    seed: Option<u64>,
) -> PyResult<Vec<(String, String)>> {
    let mut pairs = Vec::new();
    if let Some(obj) = overrides.filter(|o| !o.is_none()) {
        let mapping = obj.cast::<PyMapping>().map_err(|_| {
            PyTypeError::new_err(format!(
                "overrides must be a dict of `--set` paths to values, got {}",
                type_name(obj)
            ))
        })?;
        for item in mapping.items()?.iter() {
            let (key, value): (Bound<'_, PyAny>, Bound<'_, PyAny>) = item.extract()?;
            let path: String = key.extract().map_err(|_| {
                PyTypeError::new_err(format!(
                    "an override's path must be a string such as \"sensing.mode\", got {}",
                    type_name(&key)
                ))
            })?;
            let text = match value.cast::<PyString>() {
                Ok(s) => s.extract::<String>()?,
                Err(_) => toml_text(&value).map_err(|e| {
                    PyTypeError::new_err(format!("override {path}: {}", e.value(key.py())))
                })?,
            };
            pairs.push((path, text));
        }
    }
    if let Some(seed) = seed {
        pairs.push(("seed".to_string(), seed.to_string()));
    }
    Ok(pairs)
}

/// A Python value as TOML text.
fn toml_text(value: &Bound<'_, PyAny>) -> PyResult<String> {
    // numpy arrays and scalars become plain Python values first.
    let value = if value.hasattr("tolist")? {
        value.call_method0("tolist")?
    } else {
        value.clone()
    };
    if value.is_instance_of::<PyBool>() {
        return Ok(if value.extract::<bool>()? {
            "true"
        } else {
            "false"
        }
        .to_string());
    }
    if value.is_instance_of::<PyInt>() {
        return value.str()?.extract::<String>();
    }
    if value.is_instance_of::<PyFloat>() {
        let v: f64 = value.extract()?;
        return Ok(if v.is_nan() {
            "nan".to_string()
        } else if v.is_infinite() {
            if v > 0.0 { "inf" } else { "-inf" }.to_string()
        } else {
            format!("{v:?}")
        });
    }
    if let Ok(s) = value.cast::<PyString>() {
        let s: String = s.extract()?;
        let mut quoted = String::with_capacity(s.len() + 2);
        quoted.push('"');
        for c in s.chars() {
            match c {
                '"' => quoted.push_str("\\\""),
                '\\' => quoted.push_str("\\\\"),
                c if c.is_control() => quoted.push_str(&format!("\\u{:04X}", c as u32)),
                c => quoted.push(c),
            }
        }
        quoted.push('"');
        return Ok(quoted);
    }
    if let Ok(mapping) = value.cast::<PyMapping>() {
        let mut fields = Vec::new();
        for item in mapping.items()?.iter() {
            let (k, v): (String, Bound<'_, PyAny>) = item.extract()?;
            fields.push(format!("{k} = {}", toml_text(&v)?));
        }
        return Ok(format!("{{ {} }}", fields.join(", ")));
    }
    if value.is_instance_of::<PyList>() || value.is_instance_of::<PyTuple>() {
        let items = value
            .try_iter()?
            .map(|v| toml_text(&v?))
            .collect::<PyResult<Vec<_>>>()?;
        return Ok(format!("[{}]", items.join(", ")));
    }
    Err(PyTypeError::new_err(format!(
        "a value must be a string, number, boolean, sequence or dict, got {}",
        type_name(&value)
    )))
}

/// The name of `obj`'s type, for messages.
pub fn type_name(obj: &Bound<'_, PyAny>) -> String {
    obj.get_type()
        .name()
        .map(|n| n.to_string())
        .unwrap_or_else(|_| "?".to_string())
}
