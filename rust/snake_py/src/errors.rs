//! The exceptions of `snake_avoid._core` and the one mapping of the core's errors to them.

use pyo3::create_exception;
use pyo3::exceptions::{PyArithmeticError, PyValueError};
use pyo3::prelude::*;
use snake_core::SimError;

create_exception!(
    snake_avoid._core,
    InvalidParameterError,
    PyValueError,
    "A parameter or input outside its allowed range."
);
create_exception!(
    snake_avoid._core,
    InfeasibleSwitchError,
    InvalidParameterError,
    "A continuous switch to an amplitude below the current desired angle."
);
create_exception!(
    snake_avoid._core,
    NumericalError,
    PyArithmeticError,
    "The simulation failed numerically (near-singular B or a non-finite state)."
);

/// The one mapping of core errors to Python exceptions.
pub(crate) fn to_py(err: SimError) -> PyErr {
    let msg = err.to_string();
    match err {
        SimError::InvalidParam { .. } => InvalidParameterError::new_err(msg),
        SimError::InfeasibleSwitch { .. } => InfeasibleSwitchError::new_err(msg),
        SimError::SingularInput { .. } | SimError::NonFinite { .. } => NumericalError::new_err(msg),
    }
}

pub(crate) fn invalid(name: &str, value: impl std::fmt::Display, allowed: &str) -> PyErr {
    InvalidParameterError::new_err(format!("invalid {name} = {value}: allowed {allowed}"))
}
