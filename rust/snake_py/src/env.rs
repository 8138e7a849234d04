//! The `Env` class: one SnakeAvoid environment, stepped with the GIL released.

use numpy::ndarray::Array3;
use numpy::{IntoPyArray, PyArray1, PyArray2, PyArray3, PyArrayMethods};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use snake_core::batch::BatchEnv as CoreBatch;
use snake_core::env::Env as CoreEnv;
use snake_core::error::check_range;
use snake_core::geometry::Target;
use snake_core::render::render_rgb;
use snake_core::scenarios::Pcg64;
use snake_core::Gait;

use crate::batch::BatchEnv;
use crate::convert::{config_from, optional_real, points_array, real, scenario_from, ObstacleTuple, Pcg64State};
use crate::errors::{invalid, to_py};
use crate::info::{info_dict, stats_dict};
use crate::simulator::bounds_dict;

/// What `Env.step` returns: (observation, reward, terminated, info).
type EnvStep<'py> = (Bound<'py, PyArray1<f32>>, f64, bool, Bound<'py, PyDict>);

/// One SnakeAvoid environment in Rust (the Gymnasium class wraps it).
#[pyclass(module = "snake_avoid._core")]
pub(crate) struct Env {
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
        let obs = PyArray1::<f32>::zeros(py, self.env.config().obs_dim(), false);
        // SAFETY: the array is new and C-contiguous, and nothing else holds it yet.
        self.env.observe(unsafe { obs.as_slice_mut() }.expect("a new array is contiguous"));
        obs
    }

    /// The obstacle (its index, by y) or wall ("left_wall", "right_wall") nearest to the body,
    /// and the link nearest to it (0: the head link); (None, None) in a scenario with neither.
    fn nearest_contact<'py>(&self, py: Python<'py>) -> PyResult<(Bound<'py, PyAny>, Option<usize>)> {
        Ok(match self.env.nearest_contact() {
            None => (py.None().into_bound(py), None),
            Some((target, link, _)) => {
                let target = match target {
                    Target::Obstacle(i) => i.into_pyobject(py)?.into_any(),
                    Target::LeftWall => "left_wall".into_pyobject(py)?.into_any(),
                    Target::RightWall => "right_wall".into_pyobject(py)?.into_any(),
                };
                (target, Some(link))
            }
        })
    }

    /// Draw the observation noise from this PCG64 state (numpy's `(state, inc, has_uint32,
    /// uinteger)`) from the next reset or step on.
    fn seed_noise(&mut self, state: Pcg64State) {
        let (s, inc, has_uint32, uinteger) = state;
        self.env.seed_noise(Pcg64::from_numpy_state(s, inc, has_uint32, uinteger));
    }

    /// The PCG64 state of the observation noise's generator (as `seed_noise` takes it).
    #[getter]
    fn noise_state(&self) -> Pcg64State {
        self.env.noise_rng().numpy_state()
    }

    /// (r_min, r_max): every step's reward lies in this range (docs/model.md §9).
    #[getter]
    fn reward_range(&self) -> (f64, f64) {
        let [lo, hi] = self.env.config().reward_range();
        (lo, hi)
    }

    /// The divergence bounds of the env's robot (see `Simulator.bounds`; lateral: 1e4 m).
    #[getter]
    fn bounds<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        bounds_dict(py, self.env.sim().bounds())
    }

    /// Entries of the observation.
    #[getter]
    fn obs_dim(&self) -> usize {
        self.env.config().obs_dim()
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
    /// y of the rearmost body point, m.
    #[getter]
    fn tail_y(&self) -> f64 {
        self.env.tail_y()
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
    /// Finite numbers only (a gait outside the action's range gives an action outside [-1, 1]).
    #[allow(non_snake_case)]
    #[pyo3(signature = (w, L, at=None))]
    fn encode_action(
        &self,
        #[pyo3(from_py_with = arg_w)] w: f64,
        #[pyo3(from_py_with = arg_l)] L: f64,
        #[pyo3(from_py_with = arg_at)] at: Option<f64>,
    ) -> PyResult<(f64, f64, f64)> {
        for (name, x) in [("w", w), ("L", L), ("at", at.unwrap_or(0.0))] {
            check_range(name, x, -1e12, 1e12).map_err(to_py)?;
        }
        let a = self.env.config().encode_action(Gait { w, quarter_length: L }, at);
        Ok((a[0], a[1], a[2]))
    }
    /// The (w, L, switch fraction or None) an action means.
    fn decode_action(&self, action: (f64, f64, f64)) -> (f64, f64, Option<f64>) {
        let (g, at) = self.env.config().decode_action([action.0, action.1, action.2]);
        (g.w, g.quarter_length, at)
    }
}

fn arg_w(v: &Bound<'_, PyAny>) -> PyResult<f64> {
    real("w", v)
}
fn arg_l(v: &Bound<'_, PyAny>) -> PyResult<f64> {
    real("L", v)
}
fn arg_at(v: &Bound<'_, PyAny>) -> PyResult<Option<f64>> {
    optional_real("at", v)
}

/// An RGB frame of `env` (height x width x 3, uint8), drawn with the GIL released.
pub(crate) fn frame<'py>(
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
