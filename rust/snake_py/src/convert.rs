//! Conversions between Python values and the core's: point arrays, rule and mode strings, scenarios and configs.

use numpy::ndarray::Array2;
use numpy::{IntoPyArray, PyArray2};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList, PyTuple};
use snake_core::env::{observation_layout, EnvConfig};
use snake_core::geometry::{Obstacle, Scenario, Shape};
use snake_core::scenarios::{self, DrawnScenario, Family};
use snake_core::{Infeasible, SwitchRule};

use crate::errors::{invalid, to_py};

pub(crate) fn points_array<'py>(py: Python<'py>, pts: &[[f64; 2]]) -> Bound<'py, PyArray2<f64>> {
    let flat: Vec<f64> = pts.iter().flatten().copied().collect();
    Array2::from_shape_vec((pts.len(), 2), flat).expect("n x 2").into_pyarray(py)
}

pub(crate) fn parse_rule(rule: &str) -> PyResult<SwitchRule> {
    match rule {
        "continuous" => Ok(SwitchRule::Continuous),
        "naive" => Ok(SwitchRule::Naive),
        _ => Err(invalid("rule", rule, "'continuous' or 'naive'")),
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
    if let Some(w) = corridor_width {
        if !(w.is_finite() && w > 0.0) {
            return Err(invalid("corridor_width", w, "[0.2, 1000]"));
        }
    }
    Scenario::new(corridor_width.map(|w| 0.5 * w), obstacles).map_err(to_py)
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

pub(crate) fn family_from(name: &str) -> PyResult<Family> {
    Family::from_name(name).map_err(to_py)
}

/// The ranges the scenario families draw from: {name: (low, high)}, with `rect_probability`
/// and `slalom_count`.
#[pyfunction]
pub(crate) fn scenario_ranges(py: Python<'_>) -> PyResult<Bound<'_, PyDict>> {
    let d = PyDict::new(py);
    for (name, range) in scenarios::RANGES {
        d.set_item(name, range)?;
    }
    d.set_item("rect_probability", scenarios::RECT_PROBABILITY)?;
    d.set_item("slalom_count", scenarios::SLALOM_COUNT)?;
    Ok(d)
}

/// numpy's `PCG64.state` as (state, inc, has_uint32, uinteger).
pub(crate) type Pcg64State = (u128, u128, bool, u32);

/// A real-valued SnakeAvoid-v0 argument: its name and where it lives in EnvConfig.
type RealField = (&'static str, fn(&mut EnvConfig) -> &mut f64);

/// Every real-valued argument, once: parsed by `config_from`, listed by `env_defaults`.
const REAL_FIELDS: [RealField; 27] = [
    ("l", |c| &mut c.robot.l),
    ("m", |c| &mut c.robot.m),
    ("c_t", |c| &mut c.robot.c_t),
    ("c_r", |c| &mut c.robot.c_r),
    ("half_width", |c| &mut c.robot.half_width),
    ("alpha", |c| &mut c.ctrl.alpha),
    ("beta", |c| &mut c.ctrl.beta),
    ("vartheta", |c| &mut c.ctrl.vartheta),
    ("xi", |c| &mut c.ctrl.xi),
    ("speed", |c| &mut c.ctrl.speed),
    ("min_singular_value", |c| &mut c.ctrl.min_singular_value),
    ("dt", |c| &mut c.integ.dt),
    ("nominal_w", |c| &mut c.nominal.w),
    ("nominal_L", |c| &mut c.nominal.quarter_length),
    ("w_min", |c| &mut c.w_range[0]),
    ("w_max", |c| &mut c.w_range[1]),
    ("L_min", |c| &mut c.l_range[0]),
    ("L_max", |c| &mut c.l_range[1]),
    ("reward_progress_weight", |c| &mut c.weights.progress),
    ("reward_contact_weight", |c| &mut c.weights.contact),
    ("reward_axis_weight", |c| &mut c.weights.axis),
    ("reward_path_weight", |c| &mut c.weights.path),
    ("reward_energy_weight", |c| &mut c.weights.energy),
    ("reward_success_weight", |c| &mut c.weights.success),
    ("reward_clearance_weight", |c| &mut c.weights.clearance),
    ("clearance_margin", |c| &mut c.weights.clearance_margin),
    ("reward_axis_peak_weight", |c| &mut c.weights.axis_peak),
];

/// Read an EnvConfig from a dict of known keys; unknown keys are an error.
pub(crate) fn config_from(cfg: &Bound<'_, PyDict>) -> PyResult<EnvConfig> {
    let mut c = EnvConfig::default();
    for (key, value) in cfg.iter() {
        let key: String = key.extract()?;
        let f =
            || -> PyResult<f64> { value.extract::<f64>().map_err(|_| invalid(&key, value.to_string(), "a number")) };
        if let Some((_, field)) = REAL_FIELDS.iter().find(|(name, _)| *name == key) {
            *field(&mut c) = f()?;
            continue;
        }
        match key.as_str() {
            "n" => {
                let n: i64 = value.extract().map_err(|_| invalid("n", value.to_string(), "an integer in [3, 256]"))?;
                if !(3..=256).contains(&n) {
                    return Err(invalid("n", n, "[3, 256]"));
                }
                c.robot.n = n as usize;
            }
            "torque_limit" => c.ctrl.torque_limit = if value.is_none() { None } else { Some(f()?) },
            "decision_steps" => {
                let s: i64 = value.extract().map_err(|_| invalid("decision_steps", value.to_string(), "an integer"))?;
                if !(1..=100_000).contains(&s) {
                    return Err(invalid("decision_steps", s, "[1, 100000]"));
                }
                c.decision_steps = s as u32;
            }
            "terminate_on_contact" => {
                c.terminate_on_contact =
                    value.extract().map_err(|_| invalid("terminate_on_contact", value.to_string(), "a bool"))?
            }
            other => return Err(invalid("config key", other, "a documented SnakeAvoid-v0 argument")),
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
    d.set_item("n", c.robot.n)?;
    d.set_item("torque_limit", c.ctrl.torque_limit)?;
    d.set_item("decision_steps", c.decision_steps)?;
    d.set_item("terminate_on_contact", c.terminate_on_contact)?;
    for (name, field) in REAL_FIELDS {
        d.set_item(name, *field(&mut c))?;
    }
    Ok(d)
}

/// (name, low, high, unit) of every observation entry.
#[pyfunction]
pub(crate) fn observation_fields(py: Python<'_>) -> PyResult<Bound<'_, PyList>> {
    let list = PyList::empty(py);
    for (name, lo, hi, unit) in observation_layout() {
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
