//! The one error type of the core. Every variant carries what went wrong, so the binding can
//! turn it into a Python exception that names the parameter and its allowed range.

use std::fmt::Display;

use thiserror::Error;

/// Everything the simulator can refuse or fail at.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum SimError {
    /// A parameter or an input is outside its allowed range. Raised before any state changes.
    #[error("invalid {name} = {value}: allowed {allowed}")]
    InvalidParam { name: &'static str, value: String, allowed: String },
    /// A continuity-preserving switch asked for an amplitude smaller than the current desired
    /// angle: |theta_sw| > w_b (docs/model.md §4), and the request forbids deferring it.
    #[error("infeasible continuous switch at eta = {eta_sw}: |theta_sw| = {theta_sw_abs} > w_b = {w_b}")]
    InfeasibleSwitch { eta_sw: f64, theta_sw_abs: f64, w_b: f64 },
    /// The input matrix B is (nearly) rank deficient: the body is (nearly) straight and the
    /// torques needed to move it diverge (docs/model.md §2, "Singularity").
    #[error("near-singular input matrix B at t = {t}: smallest singular value {sigma_min:.3e} < {threshold:.3e}")]
    SingularInput { t: f64, sigma_min: f64, threshold: f64 },
    /// The state became non-finite (diverging integration or a bad input that slipped through).
    #[error("non-finite state at t = {t}: {what}")]
    NonFinite { t: f64, what: &'static str },
    /// The state left the divergence bounds derived from the robot's and the controller's
    /// parameters (docs/model.md §9, [`crate::bounds::Bounds`]): the integration diverged.
    #[error("divergence at t = {t}: {what} = {value:.3e} beyond its bound {bound:.3e}")]
    Diverged { t: f64, what: &'static str, value: f64, bound: f64 },
}

impl SimError {
    /// Whether this is a numerical failure of the simulation (as opposed to bad user input).
    pub fn is_numerical(&self) -> bool {
        matches!(self, SimError::SingularInput { .. } | SimError::NonFinite { .. } | SimError::Diverged { .. })
    }
}

/// Result alias of the core.
pub type SimResult<T> = Result<T, SimError>;

/// `x` as an error message shows it: as Rust prints it if that is short (0.1, 1000, 1e-7), else
/// in scientific notation (1e300 and 1e-300, which Rust prints with every digit).
pub fn short(x: f64) -> String {
    let plain = format!("{x}");
    if plain.len() <= 20 {
        plain
    } else {
        format!("{x:e}")
    }
}

/// Reject `value` unless `lo <= value <= hi` (and finite), naming the parameter.
pub fn check_range(name: &'static str, value: f64, lo: f64, hi: f64) -> SimResult<()> {
    if value.is_finite() && value >= lo && value <= hi {
        Ok(())
    } else {
        Err(SimError::InvalidParam { name, value: short(value), allowed: format!("[{}, {}]", short(lo), short(hi)) })
    }
}

/// Reject `value` unless it is finite and strictly positive, with an upper bound `hi`.
pub fn check_positive(name: &'static str, value: f64, hi: f64) -> SimResult<()> {
    if value.is_finite() && value > 0.0 && value <= hi {
        Ok(())
    } else {
        Err(SimError::InvalidParam { name, value: short(value), allowed: format!("(0, {}]", short(hi)) })
    }
}

/// `value` as a count of type `T`, unless it lies outside `[lo, hi]` (or outside `T`): the error
/// then names the parameter and the value as given (a negative one too, before any conversion).
pub fn check_count<T, V>(name: &'static str, value: V, [lo, hi]: [T; 2]) -> SimResult<T>
where
    T: Copy + PartialOrd + Display,
    V: Copy + Display + TryInto<T>,
{
    match value.try_into() {
        Ok(v) if lo <= v && v <= hi => Ok(v),
        _ => Err(SimError::InvalidParam { name, value: value.to_string(), allowed: format!("[{lo}, {hi}]") }),
    }
}
