//! The exceptions of `snake_avoid._core` and the one mapping of the core's errors to them.

use pyo3::create_exception;
use pyo3::exceptions::{PyArithmeticError, PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::sync::PyOnceLock;
use pyo3::types::{PyDict, PyTuple, PyType};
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
    "The simulation failed numerically (near-singular B, a non-finite state or a divergence)."
);

/// `InvalidParameterTypeError(InvalidParameterError, TypeError)`: a parameter of the wrong type
/// (a string, a bool or a complex number where a number is due). Made once, on first use (a
/// class of two bases, which `create_exception!` cannot make).
pub(crate) fn invalid_type_class(py: Python<'_>) -> PyResult<&Bound<'_, PyType>> {
    static CLASS: PyOnceLock<Py<PyType>> = PyOnceLock::new();
    let class = CLASS.get_or_try_init(py, || {
        let bases = PyTuple::new(py, [py.get_type::<InvalidParameterError>(), py.get_type::<PyTypeError>()])?;
        let namespace = PyDict::new(py);
        namespace.set_item("__module__", "snake_avoid._core")?;
        namespace
            .set_item("__doc__", "A parameter of the wrong type: both an InvalidParameterError and a TypeError.")?;
        let class = py.get_type::<PyType>().call1(("InvalidParameterTypeError", bases, namespace))?;
        Ok::<_, PyErr>(class.cast_into::<PyType>()?.unbind())
    })?;
    Ok(class.bind(py))
}

/// The longest value an error message shows, in characters: a longer one is cut, its length said.
const VALUE_CHARS: usize = 80;

/// `value` as an error message shows it: at most `VALUE_CHARS` characters.
pub(crate) fn clip(value: &str) -> String {
    match value.char_indices().nth(VALUE_CHARS) {
        None => value.to_string(),
        Some((cut, _)) => format!("{}... ({} characters)", &value[..cut], value.chars().count()),
    }
}

/// The one mapping of core errors to Python exceptions.
pub(crate) fn to_py(err: SimError) -> PyErr {
    match err {
        SimError::InvalidParam { name, value, allowed } => invalid(name, value, &allowed),
        SimError::InfeasibleSwitch { .. } => InfeasibleSwitchError::new_err(err.to_string()),
        SimError::SingularInput { .. } | SimError::NonFinite { .. } | SimError::Diverged { .. } => {
            NumericalError::new_err(err.to_string())
        }
    }
}

/// InvalidParameterError "invalid {name} = {value}: allowed {allowed}", the value clipped.
pub(crate) fn invalid(name: &str, value: impl std::fmt::Display, allowed: &str) -> PyErr {
    InvalidParameterError::new_err(format!(
        "invalid {} = {}: allowed {}",
        clip(name),
        clip(&value.to_string()),
        allowed
    ))
}

/// InvalidParameterTypeError (an InvalidParameterError and a TypeError) for `value` of the wrong
/// type where `allowed` is due.
pub(crate) fn invalid_type(name: &str, value: &Bound<'_, PyAny>, allowed: &str) -> PyErr {
    let py = value.py();
    let type_name = value.get_type().name().map(|n| n.to_string()).unwrap_or_else(|_| "?".into());
    let repr = value.repr().map(|r| r.to_string()).unwrap_or_else(|_| "?".into());
    let msg = format!("invalid {} = {} (a {type_name}): allowed {allowed}", clip(name), clip(&repr));
    match invalid_type_class(py) {
        Ok(class) => PyErr::from_type(class.clone(), msg),
        Err(e) => e,
    }
}
