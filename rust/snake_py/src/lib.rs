//! Python binding of `snake_core` (module `snake_avoid._core`). It only converts types, maps the
//! core's errors to Python exceptions and releases the GIL around simulation work; no physics
//! lives here.
//!
//! - [`errors`]: the exception types and the one mapping of the core's errors to them.
//! - [`convert`]: Python values to the core's and back (points, strings, scenarios, configs).
//! - [`bitgen`]: scenarios drawn from a numpy bit generator.
//! - [`info`]: step infos, info columns and episode stats as Python dicts.
//! - [`simulator`], [`env`], [`batch`]: the classes `Simulator`, `Env` and `BatchEnv`.
//! - [`sb3`]: the Stable-Baselines3 step of `BatchEnv`.

mod batch;
mod bitgen;
mod convert;
mod env;
mod errors;
mod info;
mod sb3;
mod simulator;

use pyo3::prelude::*;
use snake_core::env::OBS_DIM;

use crate::errors::{InfeasibleSwitchError, InvalidParameterError, NumericalError};

#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<simulator::Simulator>()?;
    m.add_class::<env::Env>()?;
    m.add_class::<batch::BatchEnv>()?;
    m.add_function(wrap_pyfunction!(convert::observation_fields, m)?)?;
    m.add_function(wrap_pyfunction!(convert::env_defaults, m)?)?;
    m.add_function(wrap_pyfunction!(bitgen::sample_scenario, m)?)?;
    m.add_function(wrap_pyfunction!(convert::scenario_ranges, m)?)?;
    m.add_function(wrap_pyfunction!(convert::scenario_families, m)?)?;
    m.add_function(wrap_pyfunction!(convert::check_scenario, m)?)?;
    m.add("InvalidParameterError", m.py().get_type::<InvalidParameterError>())?;
    m.add("InfeasibleSwitchError", m.py().get_type::<InfeasibleSwitchError>())?;
    m.add("NumericalError", m.py().get_type::<NumericalError>())?;
    m.add("InvalidParameterTypeError", errors::invalid_type_class(m.py())?)?;
    m.add("OBS_DIM", OBS_DIM)?;
    Ok(())
}
