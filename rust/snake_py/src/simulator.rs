//! The `Simulator` class: the controlled robot without Gymnasium, its state and diagnostics as numpy arrays.

use numpy::{IntoPyArray, PyArray1, PyArray2};
use std::time::{Duration, Instant};

use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList, PyTuple};
use snake_core::{Bounds, ControllerParams, Gait, IntegrationParams, RobotParams, Simulator as CoreSim};

use crate::convert::{count, optional_real, parse_infeasible, parse_rule, points_array, real, text};
use crate::errors::{invalid, invalid_type, to_py};

/// The controlled snake robot, without Gymnasium: set the gait, request switches, advance, and
/// read diagnostics as numpy arrays. Units: m, kg, s, rad.
#[pyclass(module = "snake_avoid._core")]
pub(crate) struct Simulator {
    sim: CoreSim,
}

/// The constructor's real-number arguments and their defaults (besides them: `n`,
/// `torque_limit` and `head`; all keyword-only): the text signature below lists the same.
const ARGS: [(&str, f64); 15] = [
    ("l", 0.5),
    ("m", 1.0),
    ("c_t", 0.1),
    ("c_r", 0.01),
    ("half_width", 0.1),
    ("alpha", 4.0),
    ("beta", 4.0),
    ("vartheta", 2.0),
    ("xi", 1.0),
    ("speed", 0.5),
    ("min_singular_value", 1e-3),
    ("dt", 5e-3),
    ("w", std::f64::consts::FRAC_PI_4),
    ("L", 2.5),
    ("phase", 0.0),
];
/// The constructor's other arguments.
const OTHER_ARGS: [&str; 3] = ["n", "torque_limit", "head"];

/// The constructor's keyword arguments: each checked for its type (`convert::real`,
/// `convert::count`) and named in every refusal; an unknown one is refused too.
struct Kwargs<'a, 'py>(Option<&'a Bound<'py, PyDict>>);

impl Kwargs<'_, '_> {
    fn get(&self, name: &str) -> PyResult<Option<Bound<'_, PyAny>>> {
        self.0.map_or(Ok(None), |d| d.get_item(name))
    }
    fn real(&self, name: &str) -> PyResult<f64> {
        let default = ARGS.iter().find(|a| a.0 == name).expect("a listed argument").1;
        self.get(name)?.map_or(Ok(default), |v| real(name, &v))
    }
}

/// Real-number arguments of the methods below, each converted by `convert::real` under its name.
macro_rules! real_args {
    ($($f:ident = $name:literal),* $(,)?) => {
        $(fn $f(v: &Bound<'_, PyAny>) -> PyResult<f64> { real($name, v) })*
    };
}
real_args!(
    arg_w = "w",
    arg_l = "L",
    arg_duration = "duration",
    arg_eta = "eta",
    arg_eta_from = "eta_from",
    arg_eta_to = "eta_to",
    arg_ds = "ds"
);

fn arg_at_eta(v: &Bound<'_, PyAny>) -> PyResult<Option<f64>> {
    optional_real("at_eta", v)
}
fn arg_rule(v: &Bound<'_, PyAny>) -> PyResult<String> {
    text("rule", v)
}
fn arg_infeasible(v: &Bound<'_, PyAny>) -> PyResult<String> {
    text("infeasible", v)
}
/// The most RK4 steps one `step` call takes.
const MAX_STEPS: i64 = 1_000_000_000;
fn arg_steps(v: &Bound<'_, PyAny>) -> PyResult<i64> {
    count("steps", v, "[0, 1e9]")
}

/// How long `run_interruptibly` runs with the GIL released before it takes it back to check for
/// signals (Python's handlers, KeyboardInterrupt, run only then).
const SLICE: Duration = Duration::from_millis(50);
/// Steps between looks at the clock within a slice.
const STEPS_PER_LOOK: u64 = 64;

/// Take `steps` RK4 steps of `sim`, the GIL released in slices of `SLICE` and taken back after
/// each to run Python's signal handlers: an exception they raise (KeyboardInterrupt) stops the
/// run on a whole step. A numerical error stops it at the last good step.
fn run_interruptibly(py: Python<'_>, sim: &mut CoreSim, steps: u64) -> PyResult<()> {
    let mut left = steps;
    while left > 0 {
        let done = py.detach(|| {
            let start = Instant::now();
            let mut done = 0;
            while done < left && start.elapsed() < SLICE {
                let k = (left - done).min(STEPS_PER_LOOK);
                sim.run_steps(k)?;
                done += k;
            }
            Ok(done)
        });
        left -= done.map_err(to_py)?;
        py.check_signals()?;
    }
    Ok(())
}

#[pymethods]
impl Simulator {
    #[new]
    #[pyo3(signature = (**kwargs), text_signature = "(*, n=10, l=0.5, m=1.0, c_t=0.1, c_r=0.01, half_width=0.1, \
        alpha=4.0, beta=4.0, vartheta=2.0, xi=1.0, speed=0.5, torque_limit=None, min_singular_value=0.001, \
        dt=0.005, w=0.7853981633974483, L=2.5, phase=0.0, head=(0.0, 0.0))")]
    fn new(kwargs: Option<&Bound<'_, PyDict>>) -> PyResult<Self> {
        for key in kwargs.into_iter().flat_map(|d| d.keys()) {
            let name = text("Simulator argument", &key)?;
            if !OTHER_ARGS.contains(&name.as_str()) && !ARGS.iter().any(|a| a.0 == name) {
                // Python's own error for an unexpected keyword is a TypeError.
                let known: Vec<&str> = OTHER_ARGS.iter().copied().chain(ARGS.iter().map(|a| a.0)).collect();
                return Err(invalid_type("Simulator argument", &key, &known.join(", ")));
            }
        }
        let a = Kwargs(kwargs);
        let range = RobotParams::N_RANGE;
        let n = a.get("n")?.map_or(Ok(10), |v| count("n", &v, &format!("[{}, {}]", range[0], range[1])))?;
        let head = match a.get("head")? {
            None => [0.0, 0.0],
            Some(v) => {
                let items: Vec<Bound<'_, PyAny>> = v
                    .cast::<PyTuple>()
                    .map(|t| t.iter().collect())
                    .or_else(|_| v.cast::<PyList>().map(|l| l.iter().collect()))
                    .map_err(|_| invalid_type("head", &v, "an (x, y) pair of numbers"))?;
                if items.len() != 2 {
                    return Err(invalid("head", v, "an (x, y) pair of numbers"));
                }
                [real("head", &items[0])?, real("head", &items[1])?]
            }
        };
        let torque_limit = a.get("torque_limit")?.map_or(Ok(None), |v| optional_real("torque_limit", &v))?;
        let robot = RobotParams {
            n: RobotParams::links(n).map_err(to_py)?,
            l: a.real("l")?,
            m: a.real("m")?,
            c_t: a.real("c_t")?,
            c_r: a.real("c_r")?,
            half_width: a.real("half_width")?,
        };
        let ctrl = ControllerParams {
            alpha: a.real("alpha")?,
            beta: a.real("beta")?,
            vartheta: a.real("vartheta")?,
            xi: a.real("xi")?,
            speed: a.real("speed")?,
            torque_limit,
            min_singular_value: a.real("min_singular_value")?,
        };
        let gait = Gait::new(a.real("w")?, a.real("L")?).map_err(to_py)?;
        let integ = IntegrationParams { dt: a.real("dt")? };
        let sim = CoreSim::new(robot, ctrl, integ, gait, a.real("phase")?, head).map_err(to_py)?;
        Ok(Self { sim })
    }

    /// Switch to gait (w, L) when eta_1 reaches `at_eta` (default: now). `rule` is "continuous"
    /// (paper eq. 12, corrected: theta_d and the sign of its slope kept, Case 2 of Fig. 8),
    /// "slope_reversed" (theta_d kept, its slope's sign flipped: Fig. 8's Case 1) or "naive"
    /// (psi = 0, Fig. 7); `infeasible` is "defer" (to the first point where |theta_d| <= w) or
    /// "raise", for the two rules that keep theta_d. Returns the arc length at which the switch
    /// fires.
    #[pyo3(signature = (w, L, at_eta=None, rule="continuous".to_string(), infeasible="defer".to_string()),
        text_signature = "(self, w, L, at_eta=None, rule='continuous', infeasible='defer')")]
    #[allow(non_snake_case)]
    fn switch(
        &mut self,
        #[pyo3(from_py_with = arg_w)] w: f64,
        #[pyo3(from_py_with = arg_l)] L: f64,
        #[pyo3(from_py_with = arg_at_eta)] at_eta: Option<f64>,
        #[pyo3(from_py_with = arg_rule)] rule: String,
        #[pyo3(from_py_with = arg_infeasible)] infeasible: String,
    ) -> PyResult<f64> {
        let (rule, infeasible) = (parse_rule(&rule)?, parse_infeasible(&infeasible)?);
        let gait = Gait::new(w, L).map_err(to_py)?;
        let at = at_eta.unwrap_or(self.sim.eta());
        Ok(self.sim.request_switch(gait, at, rule, infeasible).map_err(to_py)?.eta)
    }

    /// Drop a pending switch.
    fn cancel_switch(&mut self) {
        self.sim.cancel_switch();
    }

    /// Advance `steps` RK4 steps (GIL released; Ctrl-C interrupts it, see `run`). On
    /// NumericalError the state is the last good one.
    #[pyo3(signature = (steps=1))]
    fn step(&mut self, py: Python<'_>, #[pyo3(from_py_with = arg_steps)] steps: i64) -> PyResult<()> {
        if !(0..=MAX_STEPS).contains(&steps) {
            return Err(invalid("steps", steps, "[0, 1e9]"));
        }
        run_interruptibly(py, &mut self.sim, steps as u64)
    }

    /// Advance by `duration` seconds, rounded to whole steps (GIL released). A signal (Ctrl-C:
    /// KeyboardInterrupt) stops it within `SLICE` on a whole step: the state is that of the
    /// steps taken, and a later `run` or `step` continues from it as an uninterrupted run would.
    fn run(&mut self, py: Python<'_>, #[pyo3(from_py_with = arg_duration)] duration: f64) -> PyResult<()> {
        let steps = self.sim.steps_for(duration).map_err(to_py)?;
        run_interruptibly(py, &mut self.sim, steps)
    }

    #[getter]
    fn n(&self) -> usize {
        self.sim.robot().n
    }
    /// The divergence bounds the integration checks (docs/model.md §9): a dict of speed (m/s),
    /// rate (rad/s), kinetic_energy (J), power (W) and lateral (m, inf: none).
    #[getter]
    fn bounds<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        bounds_dict(py, self.sim.bounds())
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
    fn theta_d(&self, #[pyo3(from_py_with = arg_eta)] eta: f64) -> PyResult<(f64, f64, f64)> {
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
        #[pyo3(from_py_with = arg_eta_from)] eta_from: f64,
        #[pyo3(from_py_with = arg_eta_to)] eta_to: f64,
        #[pyo3(from_py_with = arg_ds)] ds: f64,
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

/// The divergence bounds as Python sees them (see `Simulator.bounds`).
pub(crate) fn bounds_dict<'py>(py: Python<'py>, b: &Bounds) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("speed", b.speed)?;
    d.set_item("rate", b.rate)?;
    d.set_item("kinetic_energy", b.kinetic_energy)?;
    d.set_item("power", b.power)?;
    d.set_item("lateral", b.lateral)?;
    Ok(d)
}
