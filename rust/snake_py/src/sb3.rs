//! The Stable-Baselines3 step of `BatchEnv`: the autoreset step's outcomes as `VecEnv.step_wait` returns them.

use numpy::{PyArray1, PyArray2};
use pyo3::intern;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};
use snake_core::batch::Outcome;

use crate::info::column;

/// What `BatchEnv.step_sb3` returns: (obs, rewards, dones, infos).
pub(crate) type Sb3Step<'py> =
    (Bound<'py, PyArray2<f32>>, Bound<'py, PyArray1<f32>>, Bound<'py, PyArray1<bool>>, Bound<'py, PyList>);

/// The SB3 step of an autoreset step in "same_step" mode (see `BatchEnv.step_sb3`): its
/// observations `obs`, its `outcomes` and the final observations of the envs that ended
/// (`final_obs`, N x D).
pub(crate) fn sb3_step<'py>(
    py: Python<'py>,
    obs: Bound<'py, PyArray2<f32>>,
    outcomes: &[Outcome],
    final_obs: &[f32],
) -> PyResult<Sb3Step<'py>> {
    let n = outcomes.len();
    let mut infos = Vec::with_capacity(n);
    for (i, o) in outcomes.iter().enumerate() {
        let d = PyDict::new(py);
        d.set_item(intern!(py, "is_success"), o.info.is_success)?;
        d.set_item(intern!(py, "contact"), o.info.contact)?;
        d.set_item(intern!(py, "min_clearance"), o.info.min_clearance)?;
        if o.restarted {
            d.set_item(intern!(py, "switches"), o.totals.switches)?;
            d.set_item(intern!(py, "energy"), o.totals.energy)?;
            d.set_item(intern!(py, "numerical_failure"), o.info.numerical_failure)?;
            let dim = final_obs.len() / n;
            let last = PyArray1::from_slice(py, &final_obs[i * dim..(i + 1) * dim]);
            d.set_item(intern!(py, "terminal_observation"), last)?;
            d.set_item(intern!(py, "TimeLimit.truncated"), o.truncated)?;
            let episode = PyDict::new(py);
            episode.set_item(intern!(py, "r"), o.totals.reward)?;
            episode.set_item(intern!(py, "l"), o.totals.steps)?;
            d.set_item(intern!(py, "episode"), episode)?;
        }
        infos.push(d);
    }
    let infos = PyList::new(py, infos)?;
    Ok((
        obs,
        column(py, outcomes.iter().map(|o| o.info.reward() as f32)),
        column(py, outcomes.iter().map(|o| o.info.terminated || o.truncated)),
        infos,
    ))
}
