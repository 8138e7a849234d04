//! Python binding of `snake_core` (module `snake_avoid._core`). It only converts types, maps the
//! core's errors to Python exceptions and releases the GIL around simulation work; no physics
//! lives here.

use numpy::ndarray::{Array2, Array3};
use numpy::{
    IntoPyArray, PyArray1, PyArray2, PyArray3, PyArrayDyn, PyArrayMethods, PyReadonlyArray2, PyReadonlyArrayDyn,
};
use pyo3::create_exception;
use pyo3::exceptions::{PyArithmeticError, PyValueError};
use pyo3::intern;
use pyo3::prelude::*;
use pyo3::sync::PyOnceLock;
use pyo3::types::{PyCapsule, PyCapsuleMethods, PyDict, PyList, PyString, PyTuple};
use snake_core::batch::{Autoreset, BatchEnv as CoreBatch, Command, Outcome, ScenarioSource};
use snake_core::env::{observation_layout, Env as CoreEnv, EnvConfig, EpisodeTotals, StepInfo, OBS_DIM};
use snake_core::geometry::{Obstacle, Scenario, Shape};
use snake_core::render::render_rgb;
use snake_core::scenarios::{self, DrawnScenario, Family, Pcg64, RawDraws};
use snake_core::{
    ControllerParams, Gait, Infeasible, IntegrationParams, RobotParams, SimError, Simulator as CoreSim, SwitchRule,
};
use std::ffi::c_void;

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
fn to_py(err: SimError) -> PyErr {
    let msg = err.to_string();
    match err {
        SimError::InvalidParam { .. } => InvalidParameterError::new_err(msg),
        SimError::InfeasibleSwitch { .. } => InfeasibleSwitchError::new_err(msg),
        SimError::SingularInput { .. } | SimError::NonFinite { .. } => NumericalError::new_err(msg),
    }
}

fn invalid(name: &str, value: impl std::fmt::Display, allowed: &str) -> PyErr {
    InvalidParameterError::new_err(format!("invalid {name} = {value}: allowed {allowed}"))
}

fn points_array<'py>(py: Python<'py>, pts: &[[f64; 2]]) -> Bound<'py, PyArray2<f64>> {
    let flat: Vec<f64> = pts.iter().flatten().copied().collect();
    Array2::from_shape_vec((pts.len(), 2), flat).expect("n x 2").into_pyarray(py)
}

fn parse_rule(rule: &str) -> PyResult<SwitchRule> {
    match rule {
        "continuous" => Ok(SwitchRule::Continuous),
        "naive" => Ok(SwitchRule::Naive),
        _ => Err(invalid("rule", rule, "'continuous' or 'naive'")),
    }
}

fn parse_infeasible(mode: &str) -> PyResult<Infeasible> {
    match mode {
        "defer" => Ok(Infeasible::Defer),
        "raise" => Ok(Infeasible::Reject),
        _ => Err(invalid("infeasible", mode, "'defer' or 'raise'")),
    }
}

/// The controlled snake robot, without Gymnasium: set the gait, request switches, advance, and
/// read diagnostics as numpy arrays. Units: m, kg, s, rad.
#[pyclass(module = "snake_avoid._core")]
struct Simulator {
    sim: CoreSim,
}

#[pymethods]
impl Simulator {
    #[new]
    #[pyo3(signature = (*, n=10, l=0.5, m=1.0, c_t=0.1, c_r=0.01, half_width=0.1, alpha=4.0, beta=4.0,
        vartheta=2.0, xi=1.0, speed=0.5, torque_limit=None, min_singular_value=1e-3, dt=5e-3,
        w=std::f64::consts::FRAC_PI_4, L=2.5, phase=0.0, head=(0.0, 0.0)))]
    #[allow(non_snake_case, clippy::too_many_arguments)]
    fn new(
        n: i64,
        l: f64,
        m: f64,
        c_t: f64,
        c_r: f64,
        half_width: f64,
        alpha: f64,
        beta: f64,
        vartheta: f64,
        xi: f64,
        speed: f64,
        torque_limit: Option<f64>,
        min_singular_value: f64,
        dt: f64,
        w: f64,
        L: f64,
        phase: f64,
        head: (f64, f64),
    ) -> PyResult<Self> {
        if !(3..=256).contains(&n) {
            return Err(invalid("n", n, "[3, 256]"));
        }
        let robot = RobotParams { n: n as usize, l, m, c_t, c_r, half_width };
        let ctrl = ControllerParams { alpha, beta, vartheta, xi, speed, torque_limit, min_singular_value };
        let gait = Gait::new(w, L).map_err(to_py)?;
        let sim = CoreSim::new(robot, ctrl, IntegrationParams { dt }, gait, phase, [head.0, head.1]).map_err(to_py)?;
        Ok(Self { sim })
    }

    /// Switch to gait (w, L) when eta_1 reaches `at_eta` (default: now). `rule` is "continuous"
    /// (paper eq. 12, corrected) or "naive" (psi = 0); `infeasible` is "defer" (to the first point
    /// where |theta_d| <= w) or "raise". Returns the arc length at which the switch fires.
    #[pyo3(signature = (w, L, at_eta=None, rule="continuous", infeasible="defer"))]
    #[allow(non_snake_case)]
    fn switch(&mut self, w: f64, L: f64, at_eta: Option<f64>, rule: &str, infeasible: &str) -> PyResult<f64> {
        let (rule, infeasible) = (parse_rule(rule)?, parse_infeasible(infeasible)?);
        let gait = Gait::new(w, L).map_err(to_py)?;
        let at = at_eta.unwrap_or(self.sim.eta());
        Ok(self.sim.request_switch(gait, at, rule, infeasible).map_err(to_py)?.eta)
    }

    /// Drop a pending switch.
    fn cancel_switch(&mut self) {
        self.sim.cancel_switch();
    }

    /// Advance `steps` RK4 steps (GIL released). On NumericalError the state is the last good one.
    #[pyo3(signature = (steps=1))]
    fn step(&mut self, py: Python<'_>, steps: i64) -> PyResult<()> {
        if !(0..=1_000_000_000).contains(&steps) {
            return Err(invalid("steps", steps, "[0, 1e9]"));
        }
        let sim = &mut self.sim;
        py.detach(|| sim.run_steps(steps as u64)).map_err(to_py)
    }

    /// Advance by `duration` seconds, rounded to whole steps (GIL released).
    fn run(&mut self, py: Python<'_>, duration: f64) -> PyResult<()> {
        let sim = &mut self.sim;
        py.detach(|| sim.run_for(duration)).map_err(to_py)
    }

    #[getter]
    fn n(&self) -> usize {
        self.sim.robot().n
    }
    #[getter]
    fn dt(&self) -> f64 {
        self.sim.dt()
    }
    #[getter]
    fn time(&self) -> f64 {
        self.sim.time()
    }
    #[getter]
    fn eta(&self) -> f64 {
        self.sim.eta()
    }
    /// (v, omega): rolling speed of wheel 1 and the head link's angular rate.
    #[getter]
    fn nu<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        self.sim.nu().to_vec().into_pyarray(py)
    }
    /// Absolute link angles theta_i, clockwise from +y, head first.
    #[getter]
    fn link_angles<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        self.sim.theta().to_vec().into_pyarray(py)
    }
    /// Relative joint angles phi_i = theta_i - theta_{i+1}.
    #[getter]
    fn joint_angles<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        self.sim.theta().windows(2).map(|t| t[0] - t[1]).collect::<Vec<_>>().into_pyarray(py)
    }
    /// Wheel positions P_i (n x 2), head first.
    #[getter]
    fn wheel_positions<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        points_array(py, &self.sim.wheel_positions())
    }
    /// Joint positions ((n-1) x 2).
    #[getter]
    fn joint_positions<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        let pts = self.sim.body_points();
        points_array(py, &pts[1..pts.len() - 1])
    }
    /// Link end points ((n+1) x 2): head tip, joints, tail tip.
    #[getter]
    fn body_points<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        points_array(py, &self.sim.body_points())
    }
    /// Distance of every wheel to the designed trace (n,), m.
    #[getter]
    fn trace_gaps<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        self.sim.trace_gaps().into_pyarray(py)
    }
    /// (work in, |work| in, dissipated work) since the start, J.
    #[getter]
    fn work<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        self.sim.work().to_vec().into_pyarray(py)
    }
    /// The gait in force: (w, L, psi).
    #[getter]
    fn gait(&self) -> (f64, f64, f64) {
        let g = self.sim.gait();
        (g.w, g.gait().quarter_length, g.psi)
    }
    /// Arc length at which a pending switch fires, or None.
    #[getter]
    fn pending_switch(&self) -> Option<f64> {
        self.sim.pending_switch().map(|p| p.eta)
    }
    /// Segments of the designed trace: dicts with eta_start, w, L, psi, x, y (start), axis_x.
    #[getter]
    fn segments<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyList>> {
        let list = PyList::empty(py);
        for s in self.sim.trace().segments() {
            let d = PyDict::new(py);
            d.set_item("eta_start", s.eta_start)?;
            d.set_item("w", s.gait.w)?;
            d.set_item("L", s.gait.gait().quarter_length)?;
            d.set_item("psi", s.gait.psi)?;
            d.set_item("x", s.start_xy[0])?;
            d.set_item("y", s.start_xy[1])?;
            d.set_item("axis_x", s.axis_x)?;
            list.append(d)?;
        }
        Ok(list)
    }

    /// (theta_d, d theta_d / d eta, d^2 theta_d / d eta^2) of the designed trace at `eta`.
    fn theta_d(&self, eta: f64) -> PyResult<(f64, f64, f64)> {
        if !eta.is_finite() {
            return Err(invalid("eta", eta, "finite"));
        }
        Ok(self.sim.trace().angle_derivs(eta))
    }

    /// Points of the designed trace's world curve between two arc lengths, every `ds` m (k x 2).
    #[pyo3(signature = (eta_from, eta_to, ds=0.05))]
    fn trace_curve<'py>(
        &self,
        py: Python<'py>,
        eta_from: f64,
        eta_to: f64,
        ds: f64,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        if !(eta_from.is_finite() && eta_to.is_finite() && eta_to > eta_from) {
            return Err(invalid("eta_to", eta_to, "finite and > eta_from"));
        }
        if !(ds >= 1e-4 && (eta_to - eta_from) / ds <= 1e7) {
            return Err(invalid("ds", ds, "[1e-4, inf) with at most 1e7 points"));
        }
        Ok(points_array(py, &self.sim.trace().curve(eta_from, eta_to, ds)))
    }

    /// Every diagnostic at the current state as a dict of floats and numpy arrays: torques,
    /// input_power, dissipated_power, kinetic_energy, slip_residual, wheel_speeds, link_rates,
    /// nudot, f1, f1_rate, f2, f2_rate, sigma_min.
    fn diagnostics<'py>(&mut self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = self.sim.diagnostics().map_err(to_py)?;
        let out = PyDict::new(py);
        out.set_item("torques", d.torque.into_pyarray(py))?;
        out.set_item("input_power", d.input_power)?;
        out.set_item("dissipated_power", d.dissipated_power)?;
        out.set_item("kinetic_energy", d.kinetic_energy)?;
        out.set_item("slip_residual", d.slip_residual)?;
        out.set_item("wheel_speeds", d.wheel_speed.into_pyarray(py))?;
        out.set_item("link_rates", d.link_rate.into_pyarray(py))?;
        out.set_item("nudot", d.nudot.to_vec().into_pyarray(py))?;
        out.set_item("f1", d.control.f1)?;
        out.set_item("f1_rate", d.control.f1_rate)?;
        out.set_item("f2", d.control.f2)?;
        out.set_item("f2_rate", d.control.f2_rate)?;
        out.set_item("sigma_min", d.control.sigma_min)?;
        Ok(out)
    }
}

/// Build a core scenario from (corridor_width or None, [(kind, x, y, a, b)]): kind "rect" with
/// a = width, b = depth, or "circle" with a = radius.
fn scenario_from(corridor_width: Option<f64>, obstacles: Vec<(String, f64, f64, f64, f64)>) -> PyResult<Scenario> {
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

/// numpy's C interface to a bit generator (`bitgen_t` of numpy/random/bitgen.h), the pointer in
/// `BitGenerator.capsule`. The function pointers may be null in a bit generator that never
/// filled them in: `NumpyDraws::new` checks the two it calls.
#[repr(C)]
struct NumpyBitGen {
    state: *mut c_void,
    next_uint64: Option<unsafe extern "C" fn(*mut c_void) -> u64>,
    next_uint32: Option<unsafe extern "C" fn(*mut c_void) -> u32>,
    next_double: Option<unsafe extern "C" fn(*mut c_void) -> f64>,
    next_raw: Option<unsafe extern "C" fn(*mut c_void) -> u64>,
}

/// Raw draws from a numpy bit generator, through its C functions.
struct NumpyDraws {
    state: *mut c_void,
    next_uint32: unsafe extern "C" fn(*mut c_void) -> u32,
    next_double: unsafe extern "C" fn(*mut c_void) -> f64,
}

impl NumpyDraws {
    fn new(bitgen: &NumpyBitGen) -> Option<Self> {
        Some(Self { state: bitgen.state, next_uint32: bitgen.next_uint32?, next_double: bitgen.next_double? })
    }
}

impl RawDraws for NumpyDraws {
    fn next_double(&mut self) -> f64 {
        // SAFETY: numpy's own function on its own state; the caller holds the GIL and keeps the
        // bit generator alive (see `sample_scenario`).
        unsafe { (self.next_double)(self.state) }
    }
    fn next_u32(&mut self) -> u32 {
        // SAFETY: as in next_double.
        unsafe { (self.next_uint32)(self.state) }
    }
}

/// A drawn scenario as Python builds `Scenario` from it: (family, phase, corridor_width or
/// None, [(kind, x, y, a, b)] in the order drawn), the obstacle tuples as `scenario_from` takes.
type DrawnTuple = (&'static str, f64, Option<f64>, Vec<ObstacleTuple>);

fn drawn_tuple(d: &DrawnScenario) -> DrawnTuple {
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

fn family_from(name: &str) -> PyResult<Family> {
    Family::from_name(name).map_err(to_py)
}

/// Draw a scenario of `family` with numpy's `bit_generator`, holding its lock as numpy's own
/// draws do, as a drawn tuple (see `DrawnTuple`).
#[pyfunction]
fn sample_scenario(family: &str, bit_generator: &Bound<'_, PyAny>) -> PyResult<DrawnTuple> {
    let family = family_from(family)?;
    let py = bit_generator.py();
    let not_a_bit_generator =
        || invalid("bit_generator", bit_generator, "a numpy BitGenerator (Generator.bit_generator)");
    let capsule = bit_generator
        .getattr(intern!(py, "capsule"))
        .ok()
        .and_then(|c| c.cast_into::<PyCapsule>().ok())
        .ok_or_else(not_a_bit_generator)?;
    let lock = bit_generator.getattr(intern!(py, "lock")).map_err(|_| not_a_bit_generator())?;
    let bitgen = capsule.pointer_checked(Some(c"BitGenerator"))?;
    // SAFETY: a capsule named "BitGenerator" holds numpy's bitgen_t, valid while the bit
    // generator lives: `bit_generator` is borrowed for this call, which runs no Python code
    // while it draws.
    let bitgen = unsafe { &*bitgen.as_ptr().cast::<NumpyBitGen>() };
    let mut draws = NumpyDraws::new(bitgen)
        .ok_or_else(|| invalid("bit_generator", bit_generator, "a bit generator with its C functions set"))?;
    // Another thread may be drawing from it with the GIL released (numpy's bulk draws do), under
    // the lock; `acquire` waits for it with the GIL released.
    let held = HeldLock::acquire(lock)?;
    let drawn = scenarios::sample(family, &mut draws);
    held.release()?;
    Ok(drawn_tuple(&drawn))
}

/// A Python lock held until `release`, or until dropped (if a panic unwinds past it).
struct HeldLock<'py>(Option<Bound<'py, PyAny>>);

impl<'py> HeldLock<'py> {
    fn acquire(lock: Bound<'py, PyAny>) -> PyResult<Self> {
        lock.call_method0(intern!(lock.py(), "acquire"))?;
        Ok(Self(Some(lock)))
    }

    fn release(mut self) -> PyResult<()> {
        let lock = self.0.take().expect("held until released");
        lock.call_method0(intern!(lock.py(), "release")).map(drop)
    }
}

impl Drop for HeldLock<'_> {
    fn drop(&mut self) {
        if let Some(lock) = self.0.take() {
            // Unwinding already: a failure to release can only be reported as unraisable.
            if let Err(e) = lock.call_method0(intern!(lock.py(), "release")) {
                e.write_unraisable(lock.py(), Some(&lock));
            }
        }
    }
}

/// The ranges the scenario families draw from: {name: (low, high)}, with `rect_probability`
/// and `slalom_count`.
#[pyfunction]
fn scenario_ranges(py: Python<'_>) -> PyResult<Bound<'_, PyDict>> {
    let d = PyDict::new(py);
    for (name, range) in scenarios::RANGES {
        d.set_item(name, range)?;
    }
    d.set_item("rect_probability", scenarios::RECT_PROBABILITY)?;
    d.set_item("slalom_count", scenarios::SLALOM_COUNT)?;
    Ok(d)
}

/// numpy's `PCG64.state` as (state, inc, has_uint32, uinteger).
type Pcg64State = (u128, u128, bool, u32);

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
fn config_from(cfg: &Bound<'_, PyDict>) -> PyResult<EnvConfig> {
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
fn env_defaults(py: Python<'_>) -> PyResult<Bound<'_, PyDict>> {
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

/// The info of a step of `env`: the step's entries, then the episode totals.
fn info_dict<'py>(py: Python<'py>, i: &StepInfo, env: &CoreEnv) -> PyResult<Bound<'py, PyDict>> {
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
const FIELD_KEYS: [&str; 9] = [
    "reward_progress",
    "reward_contact",
    "reward_axis",
    "reward_path",
    "reward_energy",
    "reward_success",
    "reward_clearance",
    "reward_axis_peak",
    "min_clearance",
];

fn info_fields(i: &StepInfo) -> [f64; 9] {
    [
        i.reward_progress,
        i.reward_contact,
        i.reward_axis,
        i.reward_path,
        i.reward_energy,
        i.reward_success,
        i.reward_clearance,
        i.reward_axis_peak,
        i.min_clearance,
    ]
}

/// The info's bool entries: their keys, and `info_flags` their values in the same order.
const FLAG_KEYS: [&str; 8] = [
    "contact",
    "obstacle_contact",
    "wall_contact",
    "switch_requested",
    "switch_deferred",
    "is_success",
    "numerical_failure",
    "terminated",
];

fn info_flags(i: &StepInfo) -> [bool; 8] {
    [
        i.contact,
        i.obstacle_contact,
        i.wall_contact,
        i.switch_requested,
        i.switch_deferred,
        i.is_success,
        i.numerical_failure,
        i.terminated,
    ]
}

/// Episode totals that every step's info carries (besides `switches`): their keys, and
/// `episode_totals` their values in the same order.
const TOTAL_KEYS: [&str; 4] = ["energy", "episode_min_clearance", "axis_offset", "extra_path"];

fn episode_totals(t: &EpisodeTotals) -> [f64; 4] {
    [t.energy, t.min_clearance, t.axis_offset, t.extra_path]
}

/// The info keys as Python strings, made once (a step's info dicts then make no strings).
struct InfoKeys {
    fields: [Py<PyString>; 9],
    flags: [Py<PyString>; 8],
    totals: [Py<PyString>; 4],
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
    .expect("a dict of 23 strings")
}

/// A batch step's info: a dict of arrays (one entry per env) with the keys of `info_dict`.
fn info_columns<'py>(py: Python<'py>, infos: &[StepInfo], totals: &[EpisodeTotals]) -> PyResult<Bound<'py, PyDict>> {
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
fn column<'py, T: numpy::Element + Copy>(
    py: Python<'py>,
    values: impl ExactSizeIterator<Item = T>,
) -> Bound<'py, PyArray1<T>> {
    let [array] = columns(py, values.map(|v| [v]));
    array
}

fn stats_dict<'py>(py: Python<'py>, env: &CoreEnv) -> PyResult<Bound<'py, PyDict>> {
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
    Ok(d)
}

type ObstacleTuple = (String, f64, f64, f64, f64);
/// What `BatchEnv.step_autoreset` returns: (obs, rewards, terminated, truncated, restarted,
/// final_obs (None in "next_step" mode), info).
type AutoresetStep<'py> = (
    Bound<'py, PyArray2<f32>>,
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray1<bool>>,
    Bound<'py, PyArray1<bool>>,
    Bound<'py, PyArray1<bool>>,
    Option<Bound<'py, PyArray2<f32>>>,
    Bound<'py, PyDict>,
);
/// What `BatchEnv.step_sb3` returns: (obs, rewards, dones, infos).
type Sb3Step<'py> =
    (Bound<'py, PyArray2<f32>>, Bound<'py, PyArray1<f32>>, Bound<'py, PyArray1<bool>>, Bound<'py, PyList>);
/// What `Env.step` returns: (observation, reward, terminated, info).
type EnvStep<'py> = (Bound<'py, PyArray1<f32>>, f64, bool, Bound<'py, PyDict>);

/// One SnakeAvoid environment in Rust (the Gymnasium class wraps it).
#[pyclass(module = "snake_avoid._core")]
struct Env {
    env: CoreEnv,
}

#[pymethods]
impl Env {
    #[new]
    fn new(
        config: &Bound<'_, PyDict>,
        corridor_width: Option<f64>,
        obstacles: Vec<ObstacleTuple>,
        phase: f64,
    ) -> PyResult<Self> {
        let cfg = config_from(config)?;
        let scenario = scenario_from(corridor_width, obstacles)?;
        Ok(Self { env: CoreEnv::new(cfg, scenario, phase).map_err(to_py)? })
    }

    /// Start an episode in a new scenario; returns the observation.
    fn reset<'py>(
        &mut self,
        py: Python<'py>,
        corridor_width: Option<f64>,
        obstacles: Vec<ObstacleTuple>,
        phase: f64,
    ) -> PyResult<Bound<'py, PyArray1<f32>>> {
        let scenario = scenario_from(corridor_width, obstacles)?;
        self.env.reset(Some(scenario), phase).map_err(to_py)?;
        Ok(self.observation(py))
    }

    /// One env step (GIL released): (observation, reward, terminated, info).
    fn step<'py>(&mut self, py: Python<'py>, action: (f64, f64, f64)) -> PyResult<EnvStep<'py>> {
        let env = &mut self.env;
        let info = py.detach(|| env.step([action.0, action.1, action.2])).map_err(to_py)?;
        Ok((self.observation(py), info.reward(), info.terminated, info_dict(py, &info, &self.env)?))
    }

    fn observation<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f32>> {
        let obs = PyArray1::<f32>::zeros(py, OBS_DIM, false);
        // SAFETY: the array is new and C-contiguous, and nothing else holds it yet.
        self.env.observe(unsafe { obs.as_slice_mut() }.expect("a new array is contiguous"));
        obs
    }

    /// Totals of the episode so far.
    fn stats<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        stats_dict(py, &self.env)
    }

    /// RGB frame (height x width x 3, uint8) showing `view` metres vertically.
    #[pyo3(signature = (width=480, height=480, view=14.0))]
    fn render<'py>(&self, py: Python<'py>, width: u32, height: u32, view: f64) -> PyResult<Bound<'py, PyArray3<u8>>> {
        frame(py, &self.env, width, height, view)
    }

    /// Link end points ((n+1) x 2).
    #[getter]
    fn body_points<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        points_array(py, self.env.body_points())
    }

    /// A copy of this environment in its current state (also `copy.copy(env)`).
    fn copy(&self) -> Self {
        Self { env: self.env.clone() }
    }
    fn __copy__(&self) -> Self {
        self.copy()
    }
    /// A batch of `k` copies of this environment in its current state (for planning by
    /// simulation from here).
    fn clone_batch(&self, k: usize, num_threads: usize) -> PyResult<BatchEnv> {
        if !(1..=100_000).contains(&k) {
            return Err(invalid("k", k, "[1, 100000]"));
        }
        Ok(BatchEnv::from_core(CoreBatch::new(vec![self.env.clone(); k], num_threads).map_err(to_py)?))
    }
    #[getter]
    fn head(&self) -> (f64, f64) {
        let h = self.env.sim().head();
        (h[0], h[1])
    }
    #[getter]
    fn eta(&self) -> f64 {
        self.env.sim().eta()
    }
    #[getter]
    fn time(&self) -> f64 {
        self.env.sim().time()
    }
    #[getter]
    fn gait(&self) -> (f64, f64, f64) {
        let g = self.env.sim().gait();
        (g.w, g.gait().quarter_length, g.psi)
    }
    /// The trace's curve from `behind` m behind the head to `ahead` m ahead (k x 2).
    #[pyo3(signature = (behind=12.0, ahead=6.0, ds=0.05))]
    fn trace_curve<'py>(
        &self,
        py: Python<'py>,
        behind: f64,
        ahead: f64,
        ds: f64,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        if !(behind >= 0.0 && ahead >= 0.0 && behind + ahead > 0.0 && ds >= 1e-3 && behind + ahead < 1e5) {
            return Err(invalid("behind/ahead/ds", format!("{behind}/{ahead}/{ds}"), "behind, ahead >= 0, ds >= 1e-3"));
        }
        let eta = self.env.sim().eta();
        Ok(points_array(py, &self.env.sim().trace().curve(eta - behind, eta + ahead, ds)))
    }
    /// Simulated seconds per env step.
    #[getter]
    fn dt(&self) -> f64 {
        self.env.config().step_duration()
    }
    /// The action that switches to (w, L) at fraction `at` of the interval (None: no switch).
    #[allow(non_snake_case)]
    #[pyo3(signature = (w, L, at=None))]
    fn encode_action(&self, w: f64, L: f64, at: Option<f64>) -> (f64, f64, f64) {
        let a = self.env.config().encode_action(Gait { w, quarter_length: L }, at);
        (a[0], a[1], a[2])
    }
    /// The (w, L, switch fraction or None) an action means.
    fn decode_action(&self, action: (f64, f64, f64)) -> (f64, f64, Option<f64>) {
        let (g, at) = self.env.config().decode_action([action.0, action.1, action.2]);
        (g.w, g.quarter_length, at)
    }
}

/// N environments stepped together in Rust on `num_threads` threads (GIL released).
#[pyclass(module = "snake_avoid._core")]
struct BatchEnv {
    batch: CoreBatch,
    /// Where the autoreset steps that return no final observations write them (N x D).
    final_scratch: Vec<f32>,
}

impl BatchEnv {
    fn from_core(batch: CoreBatch) -> Self {
        let final_scratch = vec![0.0; batch.len() * OBS_DIM];
        Self { batch, final_scratch }
    }
}

type ResetSpec = (Option<f64>, Vec<ObstacleTuple>, f64);

/// An entry of `resets` in `BatchEnv.step`: a reset spec, or "draw" (a scenario drawn from the
/// env's source).
#[derive(FromPyObject)]
enum ResetArg {
    Spec(ResetSpec),
    Named(String),
}

/// The rows of the actions of an autoreset step: an N x 3 float32 array (SB3's, widened exactly
/// here rather than copied by numpy first) or float64 array; anything else is a TypeError (the
/// Python callers convert it first, `snake_avoid.vector.core_actions`). The dtype is
/// checked, not tried: a failed conversion builds a Python exception (~20 us of a 16-env step
/// under PPO when float64 was tried first).
fn action_rows(actions: &Bound<'_, PyAny>, n: usize) -> PyResult<Vec<[f64; 3]>> {
    fn rows_of<T: Copy + Into<f64>>(a: numpy::ndarray::ArrayViewD<'_, T>, n: usize) -> PyResult<Vec<[f64; 3]>> {
        if a.shape() != [n, 3] {
            return Err(invalid("actions.shape", format!("{:?}", a.shape()), &format!("[{n}, 3]")));
        }
        let a = a.into_dimensionality::<numpy::ndarray::Ix2>().expect("2-D, checked");
        Ok(a.rows().into_iter().map(|r| [r[0].into(), r[1].into(), r[2].into()]).collect())
    }
    match actions.cast::<PyArrayDyn<f32>>() {
        Ok(a) => rows_of(a.readonly().as_array(), n),
        Err(_) => rows_of(actions.extract::<PyReadonlyArrayDyn<'_, f64>>()?.as_array(), n),
    }
}

/// `observe` of `BatchEnv.step`: every row or none (a bool), or the rows flagged (N bools).
#[derive(FromPyObject)]
enum Observe {
    All(bool),
    Rows(Vec<bool>),
}

impl BatchEnv {
    fn env(&self, i: usize) -> PyResult<&CoreEnv> {
        self.batch.envs().get(i).ok_or_else(|| invalid("i", i, &format!("[0, {})", self.batch.len())))
    }

    /// The checked `BatchEnv::step_autoreset` behind `step_autoreset` and `step_sb3`, with the GIL
    /// released: the observations, written straight into a new array, and the outcomes. Final
    /// observations go to `final_obs` (N x D), or to `final_scratch` if None.
    fn run_autoreset<'py>(
        &mut self,
        py: Python<'py>,
        actions: &Bound<'py, PyAny>,
        mode: Autoreset,
        max_episode_steps: Option<u64>,
        final_obs: Option<&mut [f32]>,
    ) -> PyResult<(Bound<'py, PyArray2<f32>>, Vec<Outcome>)> {
        let n = self.batch.len();
        let actions = action_rows(actions, n)?;
        if max_episode_steps == Some(0) {
            return Err(invalid("max_episode_steps", 0, "None or >= 1"));
        }
        let obs = PyArray2::<f32>::zeros(py, [n, OBS_DIM], false);
        // SAFETY: the array is new and C-contiguous, and nothing else holds it until it is returned
        // (on error it is dropped unseen).
        let obs_rows = unsafe { obs.as_slice_mut() }.expect("a new array is contiguous");
        let final_rows = final_obs.unwrap_or_else(|| {
            // Zeros where the step writes no final observation, as in a new array.
            self.final_scratch.fill(0.0);
            &mut self.final_scratch
        });
        let mut outcomes = vec![Outcome::default(); n];
        let batch = &mut self.batch;
        py.detach(|| batch.step_autoreset(&actions, mode, max_episode_steps, obs_rows, final_rows, &mut outcomes))
            .map_err(to_py)?;
        Ok((obs, outcomes))
    }
}

#[pymethods]
impl BatchEnv {
    #[new]
    fn new(config: &Bound<'_, PyDict>, scenarios: Vec<ResetSpec>, num_threads: usize) -> PyResult<Self> {
        let cfg = config_from(config)?;
        let mut envs: Vec<CoreEnv> = Vec::with_capacity(scenarios.len());
        for (cw, obs, phase) in scenarios {
            let scenario = scenario_from(cw, obs)?;
            // The first env's steady shapes serve them all.
            let env = match envs.first() {
                None => CoreEnv::new(cfg, scenario, phase),
                Some(first) => first.sibling(scenario, phase),
            };
            envs.push(env.map_err(to_py)?);
        }
        Ok(Self::from_core(CoreBatch::new(envs, num_threads).map_err(to_py)?))
    }

    #[getter]
    fn num_envs(&self) -> usize {
        self.batch.len()
    }

    /// Step every environment: `actions` (N x 3); `resets[i]`, if not None, restarts env i
    /// instead, in that scenario (a reset spec) or in one drawn from its source ("draw");
    /// `active[i]` false leaves env i untouched (observed only). Returns (obs (N x D) float32, rewards (N,), terminated (N,), info)
    /// with info a dict of arrays; with `observe` false obs is None (planners need no observation),
    /// with `observe` a list of N bools only those rows are written (the others read 0).
    #[allow(clippy::type_complexity)]
    #[pyo3(signature = (actions, resets, active, observe=Observe::All(true)), text_signature = "(self, actions, resets, active, observe=True)")]
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        actions: PyReadonlyArray2<'py, f64>,
        resets: Vec<Option<ResetArg>>,
        active: Vec<bool>,
        observe: Observe,
    ) -> PyResult<(
        Option<Bound<'py, PyArray2<f32>>>,
        Bound<'py, PyArray1<f64>>,
        Bound<'py, PyArray1<bool>>,
        Bound<'py, PyDict>,
    )> {
        let n = self.batch.len();
        let a = actions.as_array();
        if a.shape() != [n, 3] {
            return Err(invalid("actions.shape", format!("{:?}", a.shape()), &format!("[{n}, 3]")));
        }
        if resets.len() != n || active.len() != n {
            return Err(invalid(
                "len(resets), len(active)",
                format!("{}, {}", resets.len(), active.len()),
                &n.to_string(),
            ));
        }
        let mut commands = Vec::with_capacity(n);
        for (i, r) in resets.into_iter().enumerate() {
            commands.push(match r {
                Some(ResetArg::Spec((cw, obs, phase))) => Command::Reset(scenario_from(cw, obs)?, phase),
                Some(ResetArg::Named(name)) if name == "draw" => Command::Restart,
                Some(ResetArg::Named(name)) => {
                    return Err(invalid(&format!("resets[{i}]"), name, "None, a reset spec or 'draw'"))
                }
                None if active[i] => Command::Step([a[[i, 0]], a[[i, 1]], a[[i, 2]]]),
                None => Command::Observe,
            });
        }
        if let Observe::Rows(rows) = &observe {
            if rows.len() != n {
                return Err(invalid("len(observe)", rows.len().to_string(), &n.to_string()));
            }
        }
        let observed = !matches!(observe, Observe::All(false));
        let mut obs = vec![0.0f32; if observed { n * OBS_DIM } else { 0 }];
        let mut infos = vec![StepInfo::default(); n];
        let batch = &mut self.batch;
        py.detach(|| match &observe {
            Observe::All(true) => batch.step(&commands, &mut obs, &mut infos),
            Observe::All(false) => batch.step_unobserved(&commands, &mut infos),
            Observe::Rows(rows) => batch.step_observing(&commands, rows, &mut obs, &mut infos),
        })
        .map_err(to_py)?;
        let totals: Vec<EpisodeTotals> = self.batch.envs().iter().map(CoreEnv::totals).collect();
        let info = info_columns(py, &infos, &totals)?;
        let obs = observed.then(|| Array2::from_shape_vec((n, OBS_DIM), obs).expect("n x D").into_pyarray(py));
        Ok((obs, column(py, infos.iter().map(StepInfo::reward)), column(py, infos.iter().map(|i| i.terminated)), info))
    }

    /// Env `i` draws its next episodes' scenarios from `family` with numpy's PCG64 in `state`
    /// ((state, inc, has_uint32, uinteger) of `PCG64.state`), continuing that stream.
    fn set_source(&mut self, i: usize, family: &str, state: Pcg64State) -> PyResult<()> {
        self.env(i)?;
        let family = family_from(family)?;
        let (s, inc, has_uint32, uinteger) = state;
        self.batch.set_source(i, ScenarioSource { family, rng: Pcg64::from_numpy_state(s, inc, has_uint32, uinteger) });
        Ok(())
    }

    /// The PCG64 state of env i's source (as `set_source` takes it), or None without one.
    fn source_state(&self, i: usize) -> PyResult<Option<Pcg64State>> {
        self.env(i)?;
        Ok(self.batch.source(i).map(|s| s.rng.numpy_state()))
    }

    /// The scenario of env i's current episode as a drawn tuple (family, phase, corridor_width,
    /// obstacles), or None if it was not drawn from the source.
    fn drawn_scenario(&self, i: usize) -> PyResult<Option<DrawnTuple>> {
        self.env(i)?;
        Ok(self.batch.drawn_scenario(i).map(drawn_tuple))
    }

    /// Step every env with `actions` (N x 3), restarting those whose episode ends (terminated,
    /// or truncated at `max_episode_steps`) in a scenario drawn from their source, in autoreset `mode`
    /// ("next_step" or "same_step"). Returns (obs, rewards, terminated, truncated, restarted,
    /// final_obs, info): in "same_step" mode final_obs (N x D) holds the last observation of the
    /// envs that ended and restarted (zeros elsewhere), in "next_step" mode it is None; info as in
    /// `step`, read before any restart.
    #[allow(clippy::type_complexity)]
    #[pyo3(signature = (actions, mode, max_episode_steps=None))]
    fn step_autoreset<'py>(
        &mut self,
        py: Python<'py>,
        actions: &Bound<'py, PyAny>,
        mode: &str,
        max_episode_steps: Option<u64>,
    ) -> PyResult<AutoresetStep<'py>> {
        let mode = match mode {
            "next_step" => Autoreset::NextStep,
            "same_step" => Autoreset::SameStep,
            _ => return Err(invalid("mode", mode, "'next_step' or 'same_step'")),
        };
        let n = self.batch.len();
        let final_obs = (mode == Autoreset::SameStep).then(|| PyArray2::<f32>::zeros(py, [n, OBS_DIM], false));
        // SAFETY: the array is new and C-contiguous, and nothing else holds it until it is returned
        // (on error it is dropped unseen).
        let final_rows = final_obs.as_ref().map(|a| unsafe { a.as_slice_mut() }.expect("a new array is contiguous"));
        let (obs, outcomes) = self.run_autoreset(py, actions, mode, max_episode_steps, final_rows)?;
        let infos: Vec<StepInfo> = outcomes.iter().map(|o| o.info).collect();
        let totals: Vec<EpisodeTotals> = outcomes.iter().map(|o| o.totals).collect();
        let info = info_columns(py, &infos, &totals)?;
        let flag = |f: fn(&Outcome) -> bool| column(py, outcomes.iter().map(f));
        Ok((
            obs,
            column(py, infos.iter().map(StepInfo::reward)),
            flag(|o| o.info.terminated),
            flag(|o| o.truncated),
            flag(|o| o.restarted),
            final_obs,
            info,
        ))
    }

    /// `step_autoreset` in "same_step" mode, returning what Stable-Baselines3's `VecEnv.step_wait`
    /// returns, built here rather than in Python: (obs (N x D) float32, rewards (N,) float32,
    /// dones (N,), infos). `infos[i]` is a dict of the step's is_success, contact and
    /// min_clearance; for an env whose episode ended also the episode's switches, energy and
    /// numerical_failure, and terminal_observation (D,), TimeLimit.truncated and
    /// episode = {r: return, l: length}. (Three entries a step: a fourth to sixth would double the
    /// cost of SB3's info dicts, which grow at their sixth entry.)
    #[allow(clippy::type_complexity)]
    #[pyo3(signature = (actions, max_episode_steps=None))]
    fn step_sb3<'py>(
        &mut self,
        py: Python<'py>,
        actions: &Bound<'py, PyAny>,
        max_episode_steps: Option<u64>,
    ) -> PyResult<Sb3Step<'py>> {
        let n = self.batch.len();
        let (obs, outcomes) = self.run_autoreset(py, actions, Autoreset::SameStep, max_episode_steps, None)?;
        let final_obs = &self.final_scratch;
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
                let last = PyArray1::from_slice(py, &final_obs[i * OBS_DIM..(i + 1) * OBS_DIM]);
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

    /// y of every env's rearmost body point (N,).
    fn tail_y<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        let tails: Vec<f64> = self
            .batch
            .envs()
            .iter()
            .map(|e| e.body_points().iter().map(|p| p[1]).fold(f64::INFINITY, f64::min))
            .collect();
        tails.into_pyarray(py)
    }

    /// Episode totals of env i.
    fn stats<'py>(&self, py: Python<'py>, i: usize) -> PyResult<Bound<'py, PyDict>> {
        stats_dict(py, self.env(i)?)
    }

    /// RGB frame of env i.
    #[pyo3(signature = (i, width=480, height=480, view=14.0))]
    fn render<'py>(
        &self,
        py: Python<'py>,
        i: usize,
        width: u32,
        height: u32,
        view: f64,
    ) -> PyResult<Bound<'py, PyArray3<u8>>> {
        frame(py, self.env(i)?, width, height, view)
    }
}

/// An RGB frame of `env` (height x width x 3, uint8), drawn with the GIL released.
fn frame<'py>(
    py: Python<'py>,
    env: &CoreEnv,
    width: u32,
    height: u32,
    view: f64,
) -> PyResult<Bound<'py, PyArray3<u8>>> {
    if !(16..=4096).contains(&width) || !(16..=4096).contains(&height) {
        return Err(invalid("width/height", format!("{width}x{height}"), "[16, 4096] each"));
    }
    if !(view.is_finite() && view > 0.5 && view < 1e4) {
        return Err(invalid("view", view, "(0.5, 1e4) m"));
    }
    let rgb = py.detach(|| render_rgb(env, width, height, view));
    Ok(Array3::from_shape_vec((height as usize, width as usize, 3), rgb).expect("h x w x 3").into_pyarray(py))
}

/// (name, low, high, unit) of every observation entry.
#[pyfunction]
fn observation_fields(py: Python<'_>) -> PyResult<Bound<'_, PyList>> {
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

#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<Simulator>()?;
    m.add_class::<Env>()?;
    m.add_class::<BatchEnv>()?;
    m.add_function(wrap_pyfunction!(observation_fields, m)?)?;
    m.add_function(wrap_pyfunction!(env_defaults, m)?)?;
    m.add_function(wrap_pyfunction!(sample_scenario, m)?)?;
    m.add_function(wrap_pyfunction!(scenario_ranges, m)?)?;
    m.add("InvalidParameterError", m.py().get_type::<InvalidParameterError>())?;
    m.add("InfeasibleSwitchError", m.py().get_type::<InfeasibleSwitchError>())?;
    m.add("NumericalError", m.py().get_type::<NumericalError>())?;
    m.add("OBS_DIM", OBS_DIM)?;
    Ok(())
}
