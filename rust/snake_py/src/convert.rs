//! Conversions between Python values and the core's: point arrays, rule and mode strings, scenarios and configs.

use numpy::ndarray::Array2;
use numpy::{IntoPyArray, PyArray2};
use pyo3::exceptions::PyOverflowError;
use pyo3::prelude::*;
use pyo3::sync::PyOnceLock;
use pyo3::types::{PyBool, PyDict, PyFloat, PyList, PyString, PyTuple};
use snake_core::args::{env_arg, ArgField, ENV_ARGS};
use snake_core::env::{observation_layout, EnvConfig, OBSTACLE_SLOTS};
use snake_core::error::check_count;
use snake_core::geometry::{Obstacle, Scenario, Shape};
use snake_core::scenarios::{self, DrawnScenario, Family};
use snake_core::{Infeasible, SwitchRule};

use crate::errors::{clip, invalid, invalid_type, to_py};

/// Whether `value` is a real number other than a bool: an int, a float, a numpy integer or
/// floating scalar, a `numbers.Real` (a Fraction); not a bool, numpy bool, string or complex.
fn is_real(value: &Bound<'_, PyAny>) -> PyResult<bool> {
    static REAL: PyOnceLock<Py<PyAny>> = PyOnceLock::new();
    if value.is_instance_of::<PyBool>() {
        return Ok(false);
    }
    let real =
        REAL.get_or_try_init(value.py(), || Ok::<_, PyErr>(value.py().import("numbers")?.getattr("Real")?.unbind()))?;
    value.is_instance(real.bind(value.py()))
}

/// `value` as a real number for the parameter `name`: ints (of any size: one beyond a float's
/// range reads as +-inf, which the range checks refuse) and numpy scalars welcome; a bool, a
/// string, a complex number or anything else is an InvalidParameterTypeError (also a TypeError).
pub(crate) fn real(name: &str, value: &Bound<'_, PyAny>) -> PyResult<f64> {
    if let Ok(x) = value.cast_exact::<PyFloat>() {
        return Ok(x.value());
    }
    if !is_real(value)? {
        return Err(invalid_type(name, value, "a real number"));
    }
    match value.extract::<f64>() {
        Ok(x) => Ok(x),
        Err(e) if e.is_instance_of::<PyOverflowError>(value.py()) => {
            Ok(if value.gt(0)? { f64::INFINITY } else { f64::NEG_INFINITY })
        }
        Err(_) => Err(invalid_type(name, value, "a real number")),
    }
}

/// `value` as None or a real number (see `real`).
pub(crate) fn optional_real(name: &str, value: &Bound<'_, PyAny>) -> PyResult<Option<f64>> {
    if value.is_none() {
        Ok(None)
    } else {
        real(name, value).map(Some)
    }
}

/// `value` as a whole number for the parameter `name`, allowed in `allowed` (shown if it does
/// not fit an i64): a Python or numpy integer, not a bool, a float or anything else (an
/// InvalidParameterTypeError, also a TypeError).
pub(crate) fn count(name: &str, value: &Bound<'_, PyAny>, allowed: &str) -> PyResult<i64> {
    if value.is_instance_of::<PyBool>() || !is_real(value)? || value.is_instance_of::<PyFloat>() {
        return Err(invalid_type(name, value, &format!("an integer in {allowed}")));
    }
    match value.extract::<i64>() {
        Ok(n) => Ok(n),
        Err(e) if e.is_instance_of::<PyOverflowError>(value.py()) => Err(invalid(name, value, allowed)),
        Err(_) => Err(invalid_type(name, value, &format!("an integer in {allowed}"))),
    }
}

/// `value` as a bool for the parameter `name`: a Python or numpy bool, nothing else.
pub(crate) fn flag(name: &str, value: &Bound<'_, PyAny>) -> PyResult<bool> {
    let numpy_bool = || -> PyResult<bool> {
        let ty = value.get_type();
        Ok(ty.module()? == "numpy" && matches!(ty.name()?.to_str()?, "bool" | "bool_"))
    };
    if value.is_instance_of::<PyBool>() || numpy_bool()? {
        value.is_truthy()
    } else {
        Err(invalid_type(name, value, "a bool"))
    }
}

/// `value` as a string for the parameter `name`.
pub(crate) fn text(name: &str, value: &Bound<'_, PyAny>) -> PyResult<String> {
    value.cast::<PyString>().map(|s| s.to_string()).map_err(|_| invalid_type(name, value, "a string"))
}

pub(crate) fn points_array<'py>(py: Python<'py>, pts: &[[f64; 2]]) -> Bound<'py, PyArray2<f64>> {
    let flat: Vec<f64> = pts.iter().flatten().copied().collect();
    Array2::from_shape_vec((pts.len(), 2), flat).expect("n x 2").into_pyarray(py)
}

pub(crate) fn parse_rule(rule: &str) -> PyResult<SwitchRule> {
    match rule {
        "continuous" => Ok(SwitchRule::Continuous),
        "slope_reversed" => Ok(SwitchRule::SlopeReversed),
        "naive" => Ok(SwitchRule::Naive),
        _ => Err(invalid("rule", rule, "'continuous', 'slope_reversed' or 'naive'")),
    }
}

pub(crate) fn parse_infeasible(mode: &str) -> PyResult<Infeasible> {
    match mode {
        "defer" => Ok(Infeasible::Defer),
        "raise" => Ok(Infeasible::Reject),
        _ => Err(invalid("infeasible", mode, "'defer' or 'raise'")),
    }
}

/// An obstacle as Python passes it: (kind, x, y, a, b), see `scenario_from`.
pub(crate) type ObstacleTuple = (String, f64, f64, f64, f64);

/// Build a core scenario from (corridor_width or None, [(kind, x, y, a, b)]): kind "rect" with
/// a = width, b = depth, or "circle" with a = radius.
pub(crate) fn scenario_from(
    corridor_width: Option<f64>,
    obstacles: Vec<(String, f64, f64, f64, f64)>,
) -> PyResult<Scenario> {
    let obstacles = obstacles
        .into_iter()
        .map(|(kind, x, y, a, b)| {
            let shape = match kind.as_str() {
                "rect" => Ok(Shape::Rect { width: a, depth: b }),
                "circle" => Ok(Shape::Circle { radius: a }),
                other => Err(invalid("obstacle.kind", other, "'rect' or 'circle'")),
            }?;
            Ok(Obstacle { center: [x, y], shape })
        })
        .collect::<PyResult<Vec<_>>>()?;
    Scenario::with_corridor_width(corridor_width, obstacles).map_err(to_py)
}

/// A drawn scenario as Python builds `Scenario` from it: (family, phase, corridor_width or
/// None, [(kind, x, y, a, b)] in the order drawn), the obstacle tuples as `scenario_from` takes.
pub(crate) type DrawnTuple = (&'static str, f64, Option<f64>, Vec<ObstacleTuple>);

pub(crate) fn drawn_tuple(d: &DrawnScenario) -> DrawnTuple {
    let obstacles = d
        .obstacles
        .iter()
        .map(|o| match o.shape {
            Shape::Rect { width, depth } => ("rect".to_string(), o.center[0], o.center[1], width, depth),
            Shape::Circle { radius } => ("circle".to_string(), o.center[0], o.center[1], radius, 0.0),
        })
        .collect();
    (d.family.name(), d.phase, d.corridor_width, obstacles)
}

/// The family `name` with the parameters of `kwargs` ({name: number or [lo, hi]}; only the
/// dense family takes any), checked by the core.
pub(crate) fn family_from(name: &str, kwargs: Option<&Bound<'_, PyDict>>) -> PyResult<Family> {
    let mut params: Vec<(String, Vec<f64>)> = Vec::new();
    for (key, value) in kwargs.into_iter().flat_map(|d| d.iter()) {
        let key = text("scenario_kwargs key", &key)?;
        let values = if is_real(&value)? {
            vec![real(&key, &value)?]
        } else if value.is_instance_of::<PyList>() || value.is_instance_of::<PyTuple>() {
            let items: Vec<Bound<'_, PyAny>> = value.try_iter()?.collect::<PyResult<_>>()?;
            if items.len() > 2 {
                return Err(invalid(&key, &value, "a number or a [lo, hi] pair of numbers"));
            }
            items.iter().map(|x| real(&key, x)).collect::<PyResult<_>>()?
        } else {
            return Err(invalid_type(&key, &value, "a number or a [lo, hi] pair of numbers"));
        };
        params.push((key, values));
    }
    let borrowed: Vec<(&str, &[f64])> = params.iter().map(|(k, v)| (k.as_str(), v.as_slice())).collect();
    Family::with_params(name, &borrowed).map_err(to_py)
}

/// Every family's name, and the dense family's parameters: {name: (default values, low, high,
/// is a range)}.
#[pyfunction]
pub(crate) fn scenario_families(py: Python<'_>) -> PyResult<(Vec<&'static str>, Bound<'_, PyDict>)> {
    let dense = scenarios::DenseParams::default();
    let d = PyDict::new(py);
    for (name, lo, hi, is_range) in scenarios::DenseParams::KEYS {
        d.set_item(name, (dense.get(name).expect("every key has values"), lo, hi, is_range))?;
    }
    Ok((Family::NAMES.to_vec(), d))
}

/// Check a scenario as the env would take it (corridor width or None, obstacle tuples, start
/// phase): None, or InvalidParameterError naming what is wrong.
#[pyfunction]
pub(crate) fn check_scenario(corridor_width: Option<f64>, obstacles: Vec<ObstacleTuple>, phase: f64) -> PyResult<()> {
    scenario_from(corridor_width, obstacles)?;
    snake_core::sim::check_phase(phase).map_err(to_py)
}

/// The ranges the scenario families draw from: {name: (low, high)}, with `rect_probability`,
/// `slalom_count` and `max_obstacles` (the most obstacles a scenario can have).
#[pyfunction]
pub(crate) fn scenario_ranges(py: Python<'_>) -> PyResult<Bound<'_, PyDict>> {
    let d = PyDict::new(py);
    for (name, range) in scenarios::RANGES {
        d.set_item(name, range)?;
    }
    d.set_item("rect_probability", scenarios::RECT_PROBABILITY)?;
    d.set_item("slalom_count", scenarios::SLALOM_COUNT)?;
    d.set_item("max_obstacles", Scenario::MAX_OBSTACLES)?;
    Ok(d)
}

/// numpy's `PCG64.state` as (state, inc, has_uint32, uinteger).
pub(crate) type Pcg64State = (u128, u128, bool, u32);

/// Read an EnvConfig from a dict of the arguments of `snake_core::args::ENV_ARGS`; unknown keys
/// are an error, and so are values outside the ranges of the core's validation.
pub(crate) fn config_from(cfg: &Bound<'_, PyDict>) -> PyResult<EnvConfig> {
    let mut c = EnvConfig::default();
    for (key, value) in cfg.iter() {
        let key = text("config key", &key)?;
        let Some(arg) = env_arg(&key) else {
            return Err(invalid("config key", clip(&key), "a documented SnakeAvoid-v0 argument"));
        };
        match arg.field {
            ArgField::Real(field) => *field(&mut c) = real(&key, &value)?,
            ArgField::OptionalReal(field) => *field(&mut c) = optional_real(&key, &value)?,
            ArgField::Count { range: [lo, hi], .. } => {
                let count = count(&key, &value, &format!("[{lo}, {hi}]"))?;
                arg.set_count(&mut c, count).map_err(to_py)?;
            }
            ArgField::Flag(field) => *field(&mut c) = flag(&key, &value)?,
        }
    }
    c.validate().map_err(to_py)?;
    Ok(c)
}

/// Every SnakeAvoid-v0 argument with its default (EnvConfig::default(), the one source).
#[pyfunction]
pub(crate) fn env_defaults(py: Python<'_>) -> PyResult<Bound<'_, PyDict>> {
    let mut c = EnvConfig::default();
    let d = PyDict::new(py);
    // In the order of `snake_core::args::ENV_ARGS`.
    for arg in &ENV_ARGS {
        let name = arg.name;
        match arg.field {
            ArgField::Real(field) => d.set_item(name, *field(&mut c))?,
            ArgField::OptionalReal(field) => d.set_item(name, *field(&mut c))?,
            ArgField::Count { get, .. } => d.set_item(name, get(&c))?,
            ArgField::Flag(field) => d.set_item(name, *field(&mut c))?,
        }
    }
    Ok(d)
}

fn arg_obstacle_slots(v: &Bound<'_, PyAny>) -> PyResult<i64> {
    let [lo, hi] = EnvConfig::OBSTACLE_SLOTS;
    count("obstacle_slots", v, &format!("[{lo}, {hi}]"))
}

/// (name, low, high, unit) of every entry of an observation with `obstacle_slots` slots.
#[pyfunction]
#[pyo3(signature = (obstacle_slots = OBSTACLE_SLOTS as i64))]
pub(crate) fn observation_fields(
    py: Python<'_>,
    #[pyo3(from_py_with = arg_obstacle_slots)] obstacle_slots: i64,
) -> PyResult<Bound<'_, PyList>> {
    let obstacle_slots = check_count("obstacle_slots", obstacle_slots, EnvConfig::OBSTACLE_SLOTS).map_err(to_py)?;
    let cfg = EnvConfig { obstacle_slots, ..EnvConfig::default() };
    cfg.validate().map_err(to_py)?;
    let list = PyList::empty(py);
    for (name, lo, hi, unit) in observation_layout(cfg.obstacle_slots) {
        list.append(PyTuple::new(
            py,
            [
                name.into_pyobject(py)?.into_any(),
                lo.into_pyobject(py)?.into_any(),
                hi.into_pyobject(py)?.into_any(),
                unit.into_pyobject(py)?.into_any(),
            ],
        )?)?;
    }
    Ok(list)
}
