//! Step infos as Python sees them: one env's info dict, a batch's info columns, episode stats.

use numpy::{PyArray1, PyArrayMethods};
use pyo3::intern;
use pyo3::prelude::*;
use pyo3::sync::PyOnceLock;
use pyo3::types::{PyDict, PyString};
use snake_core::env::{Env as CoreEnv, EpisodeTotals, StepInfo};

/// The info of a step of `env`: the step's entries, then the episode totals.
pub(crate) fn info_dict<'py>(py: Python<'py>, i: &StepInfo, env: &CoreEnv) -> PyResult<Bound<'py, PyDict>> {
    let keys = info_keys(py);
    let d = keys.new_info(py)?;
    for (k, v) in keys.fields.iter().zip(info_fields(i)) {
        d.set_item(k.bind(py), v)?;
    }
    for (k, v) in keys.flags.iter().zip(info_flags(i)) {
        d.set_item(k.bind(py), v)?;
    }
    d.set_item(intern!(py, "clearance"), i.min_clearance)?;
    let totals = env.totals();
    d.set_item(intern!(py, "switches"), totals.switches)?;
    for (k, v) in keys.totals.iter().zip(episode_totals(&totals)) {
        d.set_item(k.bind(py), v)?;
    }
    Ok(d)
}

/// The info's float entries: their keys, and `info_fields` their values in the same order.
const FIELD_KEYS: [&str; 10] = [
    "reward_progress",
    "reward_contact",
    "reward_axis",
    "reward_path",
    "reward_energy",
    "reward_success",
    "reward_clearance",
    "reward_axis_peak",
    "reward_failure",
    "min_clearance",
];

fn info_fields(i: &StepInfo) -> [f64; 10] {
    [
        i.reward_progress,
        i.reward_contact,
        i.reward_axis,
        i.reward_path,
        i.reward_energy,
        i.reward_success,
        i.reward_clearance,
        i.reward_axis_peak,
        i.reward_failure,
        i.min_clearance,
    ]
}

/// The info's bool entries: their keys, and `info_flags` their values in the same order.
const FLAG_KEYS: [&str; 9] = [
    "contact",
    "obstacle_contact",
    "wall_contact",
    "switch_requested",
    "switch_deferred",
    "is_success",
    "numerical_failure",
    "terminated",
    "torque_saturated",
];

fn info_flags(i: &StepInfo) -> [bool; 9] {
    [
        i.contact,
        i.obstacle_contact,
        i.wall_contact,
        i.switch_requested,
        i.switch_deferred,
        i.is_success,
        i.numerical_failure,
        i.terminated,
        i.torque_saturated,
    ]
}

/// Episode totals that every step's info carries (besides `switches`): their keys, and
/// `episode_totals` their values in the same order.
const TOTAL_KEYS: [&str; 5] = ["energy", "episode_min_clearance", "axis_offset", "extra_path", "torque_saturation"];

fn episode_totals(t: &EpisodeTotals) -> [f64; 5] {
    [t.energy, t.min_clearance, t.axis_offset, t.extra_path, t.torque_saturation]
}

/// The info keys as Python strings, made once (a step's info dicts then make no strings).
struct InfoKeys {
    fields: [Py<PyString>; 10],
    flags: [Py<PyString>; 9],
    totals: [Py<PyString>; 5],
    /// Every info key, in the info's order, to None: a step's info starts as a copy, so that it
    /// never grows (a dict grows at its 6th, 11th and 22nd entry).
    template: Py<PyDict>,
}

impl InfoKeys {
    fn new_info<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        self.template.bind(py).copy()
    }
}

fn info_keys(py: Python<'_>) -> &InfoKeys {
    static KEYS: PyOnceLock<InfoKeys> = PyOnceLock::new();
    KEYS.get_or_try_init(py, || {
        let intern = |k: &str| PyString::intern(py, k).unbind();
        let (fields, flags, totals) = (FIELD_KEYS.map(intern), FLAG_KEYS.map(intern), TOTAL_KEYS.map(intern));
        let template = PyDict::new(py);
        for k in fields.iter().chain(&flags) {
            template.set_item(k.bind(py), py.None())?;
        }
        template.set_item(intern!(py, "clearance"), py.None())?;
        template.set_item(intern!(py, "switches"), py.None())?;
        for k in &totals {
            template.set_item(k.bind(py), py.None())?;
        }
        Ok::<_, PyErr>(InfoKeys { fields, flags, totals, template: template.unbind() })
    })
    .expect("a dict of 26 strings")
}

/// A batch step's info: a dict of arrays (one entry per env) with the keys of `info_dict`.
pub(crate) fn info_columns<'py>(
    py: Python<'py>,
    infos: &[StepInfo],
    totals: &[EpisodeTotals],
) -> PyResult<Bound<'py, PyDict>> {
    let keys = info_keys(py);
    let info = keys.new_info(py)?;
    set_columns(py, &info, &keys.fields, infos.iter().map(info_fields))?;
    set_columns(py, &info, &keys.flags, infos.iter().map(info_flags))?;
    info.set_item(intern!(py, "clearance"), info.get_item(intern!(py, "min_clearance"))?)?;
    info.set_item(intern!(py, "switches"), column(py, totals.iter().map(|t| t.switches)))?;
    set_columns(py, &info, &keys.totals, totals.iter().map(episode_totals))?;
    Ok(info)
}

/// Set `info[keys[k]]` to the array of every env's k-th value.
fn set_columns<'py, T: numpy::Element + Copy, const K: usize>(
    py: Python<'py>,
    info: &Bound<'py, PyDict>,
    keys: &[Py<PyString>; K],
    rows: impl ExactSizeIterator<Item = [T; K]>,
) -> PyResult<()> {
    for (key, column) in keys.iter().zip(columns(py, rows)) {
        info.set_item(key.bind(py), column)?;
    }
    Ok(())
}

/// K new 1-D arrays, array k holding every row's k-th value, written straight into them in one
/// pass over the rows.
fn columns<'py, T: numpy::Element + Copy, const K: usize>(
    py: Python<'py>,
    rows: impl ExactSizeIterator<Item = [T; K]>,
) -> [Bound<'py, PyArray1<T>>; K] {
    let n = rows.len();
    // SAFETY: every element is written below, before the arrays reach Python.
    let arrays: [Bound<'py, PyArray1<T>>; K] = std::array::from_fn(|_| unsafe { PyArray1::new(py, n, false) });
    let data = arrays.each_ref().map(|a| a.data());
    for (j, row) in rows.enumerate() {
        for (value, &column) in row.into_iter().zip(&data) {
            // SAFETY: j < n, the length of these new, C-contiguous arrays that nothing else holds
            // (written through the pointer: no reference to uninitialised memory).
            unsafe { column.add(j).write(value) };
        }
    }
    arrays
}

/// A new 1-D array of `values`.
pub(crate) fn column<'py, T: numpy::Element + Copy>(
    py: Python<'py>,
    values: impl ExactSizeIterator<Item = T>,
) -> Bound<'py, PyArray1<T>> {
    let [array] = columns(py, values.map(|v| [v]));
    array
}

/// The totals of `env`'s episode so far, with its time and axis offset.
pub(crate) fn stats_dict<'py>(py: Python<'py>, env: &CoreEnv) -> PyResult<Bound<'py, PyDict>> {
    let s = env.stats();
    let d = PyDict::new(py);
    d.set_item("steps", s.steps)?;
    d.set_item("switches", s.switches)?;
    d.set_item("contact_steps", s.contact_steps)?;
    d.set_item("min_clearance", s.min_clearance)?;
    d.set_item("energy", s.energy)?;
    d.set_item("max_axis_offset", s.max_axis_offset)?;
    d.set_item("axis_offset_integral", s.axis_offset_integral)?;
    d.set_item("extra_path", s.extra_path)?;
    d.set_item("progress", s.progress)?;
    d.set_item("success", s.success)?;
    d.set_item("numerical_failure", s.numerical_failure)?;
    d.set_item("error", s.error.as_ref().map(|e| e.to_string()))?;
    d.set_item("time", env.sim().time())?;
    d.set_item("axis_offset", env.axis_offset())?;
    d.set_item("integration_steps", s.integration_steps)?;
    d.set_item("saturated_steps", s.saturated_steps)?;
    d.set_item("torque_saturation", s.torque_saturation())?;
    Ok(d)
}
