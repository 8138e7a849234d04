//! The `BatchEnv` class: N environments stepped together on worker threads with the GIL released.

use numpy::ndarray::Array2;
use numpy::{
    IntoPyArray, PyArray1, PyArray2, PyArray3, PyArrayDyn, PyArrayMethods, PyReadonlyArray2, PyReadonlyArrayDyn,
};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use snake_core::batch::{Autoreset, BatchEnv as CoreBatch, Command, Outcome, ScenarioSource};
use snake_core::env::{Env as CoreEnv, EpisodeTotals, StepInfo};
use snake_core::scenarios::Pcg64;

use crate::convert::{config_from, drawn_tuple, family_from, scenario_from, DrawnTuple, ObstacleTuple, Pcg64State};
use crate::env::frame;
use crate::errors::{invalid, to_py};
use crate::info::{column, info_columns, stats_dict};
use crate::sb3::{sb3_step, Sb3Step};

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

/// N environments stepped together in Rust on `num_threads` threads (GIL released).
#[pyclass(module = "snake_avoid._core")]
pub(crate) struct BatchEnv {
    batch: CoreBatch,
    /// Where the autoreset steps that return no final observations write them (N x D).
    final_scratch: Vec<f32>,
}

impl BatchEnv {
    pub(crate) fn from_core(batch: CoreBatch) -> Self {
        let final_scratch = vec![0.0; batch.len() * batch.obs_dim()];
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
        let obs = PyArray2::<f32>::zeros(py, [n, self.batch.obs_dim()], false);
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
        let dim = self.batch.obs_dim();
        let mut obs = vec![0.0f32; if observed { n * dim } else { 0 }];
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
        let obs = observed.then(|| Array2::from_shape_vec((n, dim), obs).expect("n x D").into_pyarray(py));
        Ok((obs, column(py, infos.iter().map(StepInfo::reward)), column(py, infos.iter().map(|i| i.terminated)), info))
    }

    /// Env `i` draws its next episodes' scenarios from `family` (with the parameters `kwargs`)
    /// with numpy's PCG64 in `state` ((state, inc, has_uint32, uinteger) of `PCG64.state`),
    /// continuing that stream.
    #[pyo3(signature = (i, family, state, kwargs = None))]
    fn set_source(
        &mut self,
        i: usize,
        family: &str,
        state: Pcg64State,
        kwargs: Option<&Bound<'_, PyDict>>,
    ) -> PyResult<()> {
        self.env(i)?;
        let family = family_from(family, kwargs)?;
        let (s, inc, has_uint32, uinteger) = state;
        self.batch.set_source(i, ScenarioSource { family, rng: Pcg64::from_numpy_state(s, inc, has_uint32, uinteger) });
        Ok(())
    }

    /// Env i draws its observation noise from this PCG64 state (as `set_source` takes it) from
    /// its next reset or step on.
    fn seed_noise(&mut self, i: usize, state: Pcg64State) -> PyResult<()> {
        self.env(i)?;
        let (s, inc, has_uint32, uinteger) = state;
        self.batch.env_mut(i).seed_noise(Pcg64::from_numpy_state(s, inc, has_uint32, uinteger));
        Ok(())
    }

    /// The PCG64 state of env i's observation noise generator (as `seed_noise` takes it).
    fn noise_state(&self, i: usize) -> PyResult<Pcg64State> {
        Ok(self.env(i)?.noise_rng().numpy_state())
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
        let final_obs =
            (mode == Autoreset::SameStep).then(|| PyArray2::<f32>::zeros(py, [n, self.batch.obs_dim()], false));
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
        let (obs, outcomes) = self.run_autoreset(py, actions, Autoreset::SameStep, max_episode_steps, None)?;
        sb3_step(py, obs, &outcomes, &self.final_scratch)
    }

    /// Simulated seconds per env step (the same for every env of the batch).
    #[getter]
    fn dt(&self) -> f64 {
        self.batch.envs()[0].config().step_duration()
    }

    /// y of every env's rearmost body point (N,).
    fn tail_y<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        self.batch.envs().iter().map(CoreEnv::tail_y).collect::<Vec<_>>().into_pyarray(py)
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
