//! Many environments stepped together, in parallel on a rayon pool. Each environment runs the
//! same code as a single one, so a batch reproduces single environments bit for bit.
//!
//! Two ways to step: [`BatchEnv::step`] runs one explicit [`Command`] per environment, and
//! [`BatchEnv::step_autoreset`] steps every environment and restarts those whose episode ended
//! in the scenario queued for them ([`BatchEnv::queue_reset`]), in Gymnasium's two autoreset
//! modes, all in one parallel pass.

use crate::env::{Env, EpisodeTotals, StepInfo, OBS_DIM};
use crate::error::{SimError, SimResult};
use crate::geometry::Scenario;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// What to do with one environment in a batch step.
#[derive(Debug, Clone)]
pub enum Command {
    /// Apply this action.
    Step([f64; 3]),
    /// Start a new episode in this scenario with this gait phase (the action is ignored).
    Reset(Scenario, f64),
    /// Leave the environment as it is; only observe it.
    Observe,
}

/// One environment's share of a batch step: the env, its command, its observation row (if
/// observed) and its step info.
type Job<'a> = (((&'a mut Env, &'a Command), Option<&'a mut [f32]>), &'a mut StepInfo);

/// When [`BatchEnv::step_autoreset`] restarts an environment whose episode ended (terminated,
/// or truncated at `max_episode_steps`): Gymnasium's `AutoresetMode`s.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Autoreset {
    /// In the next step, which ignores the env's action and reports reward 0.
    NextStep,
    /// In the step that ended it: the observation is the new episode's first, the final one is
    /// written aside.
    SameStep,
}

/// One environment's result of [`BatchEnv::step_autoreset`].
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Outcome {
    /// The step's info; for a restart of `Autoreset::NextStep`, zero rewards and no events.
    pub info: StepInfo,
    /// The episode reached `max_episode_steps` without terminating.
    pub truncated: bool,
    /// The env started a new episode in its queued scenario during this step.
    pub restarted: bool,
    pub totals: EpisodeTotals,
}

/// A batch of environments and the pool that steps them.
pub struct BatchEnv {
    envs: Vec<Env>,
    pool: Option<rayon::ThreadPool>,
    /// Raised when a step begins: tells the pool's threads to stop idling awake (see `run`).
    step_begun: Arc<AtomicBool>,
    /// Per env, the scenario and gait phase of its next episode under autoreset.
    queued: Vec<Option<(Scenario, f64)>>,
    /// Per env, its episode ended and `Autoreset::NextStep` restarts it at the next step.
    restart_due: Vec<bool>,
}

/// How long the pool's threads stay awake after a step, waiting for the next one: a sleeping
/// thread takes ~100 us to wake on a small VM, which at N = 16 was a quarter of a step, and SB3's
/// PPO leaves ~1 ms between steps (inference and bookkeeping). Awake threads yield their core to
/// any other runnable thread, so the wait takes CPU time only from an idle core.
const STAY_AWAKE: Duration = Duration::from_micros(2000);

impl BatchEnv {
    /// `threads` = 1 steps sequentially on the caller's thread.
    pub fn new(envs: Vec<Env>, threads: usize) -> SimResult<Self> {
        if envs.is_empty() || !(1..=256).contains(&threads) {
            return Err(SimError::InvalidParam {
                name: if envs.is_empty() { "num_envs" } else { "num_threads" },
                value: if envs.is_empty() { "0".into() } else { threads.to_string() },
                allowed: "[1, 256]".into(),
            });
        }
        // The calling thread is one of the `threads`.
        let pool = (threads > 1)
            .then(|| rayon::ThreadPoolBuilder::new().num_threads(threads - 1).build())
            .transpose()
            .map_err(|_| SimError::InvalidParam {
                name: "num_threads",
                value: threads.to_string(),
                allowed: "a number of threads the OS can start".into(),
            })?;
        let n = envs.len();
        Ok(Self {
            envs,
            pool,
            step_begun: Arc::new(AtomicBool::new(false)),
            queued: vec![None; n],
            restart_due: vec![false; n],
        })
    }

    pub fn len(&self) -> usize {
        self.envs.len()
    }
    pub fn is_empty(&self) -> bool {
        self.envs.is_empty()
    }
    pub fn envs(&self) -> &[Env] {
        &self.envs
    }
    pub fn env_mut(&mut self, i: usize) -> &mut Env {
        &mut self.envs[i]
    }

    /// Run one command per environment, writing observations (len x OBS_DIM) and step infos.
    /// Actions are checked first: on error nothing has changed.
    pub fn step(&mut self, commands: &[Command], obs: &mut [f32], infos: &mut [StepInfo]) -> SimResult<()> {
        assert_eq!(obs.len(), self.envs.len() * OBS_DIM);
        self.run(commands, obs.chunks_mut(OBS_DIM).map(Some).collect(), infos)
    }

    /// `step` writing the observations only of the environments with `observe[i]`; the other
    /// rows of `obs` are left as they are.
    pub fn step_observing(
        &mut self,
        commands: &[Command],
        observe: &[bool],
        obs: &mut [f32],
        infos: &mut [StepInfo],
    ) -> SimResult<()> {
        assert_eq!(obs.len(), self.envs.len() * OBS_DIM);
        assert_eq!(observe.len(), self.envs.len());
        let rows = obs.chunks_mut(OBS_DIM).zip(observe).map(|(row, &o)| o.then_some(row)).collect();
        self.run(commands, rows, infos)
    }

    /// `step` without the observations, for callers that only need infos and stats (planners).
    pub fn step_unobserved(&mut self, commands: &[Command], infos: &mut [StepInfo]) -> SimResult<()> {
        self.run(commands, self.envs.iter().map(|_| None).collect(), infos)
    }

    fn run(&mut self, commands: &[Command], obs: Vec<Option<&mut [f32]>>, infos: &mut [StepInfo]) -> SimResult<()> {
        assert_eq!(commands.len(), self.envs.len());
        for c in commands {
            if let Command::Step(a) = c {
                check_action(a)?;
            }
        }
        for (due, c) in self.restart_due.iter_mut().zip(commands) {
            *due &= matches!(c, Command::Observe);
        }
        let work = |(((env, command), obs), info): Job| {
            let result = match command {
                Command::Step(a) => env.step(*a).map(|i| *info = i),
                Command::Reset(scenario, phase) => {
                    *info = StepInfo { min_clearance: env.clearance().min, ..StepInfo::default() };
                    env.reset(Some(scenario.clone()), *phase)
                }
                Command::Observe => {
                    *info = StepInfo { min_clearance: env.clearance().min, ..StepInfo::default() };
                    Ok(())
                }
            };
            if let Some(obs) = obs {
                env.observe(obs);
            }
            result
        };
        let jobs = self.envs.iter_mut().zip(commands).zip(obs).zip(infos.iter_mut());
        for_each_parallel(self.pool.as_ref(), &self.step_begun, jobs, work)
    }

    /// The scenario and gait phase env `i` starts its next episode in when `step_autoreset`
    /// restarts it (replacing any queued before). Queue one for every env before autoreset steps.
    pub fn queue_reset(&mut self, i: usize, scenario: Scenario, phase: f64) {
        self.queued[i] = Some((scenario, phase));
    }

    /// Step every env with its action (N x 3); an env whose episode ends is restarted in its
    /// queued scenario as `mode` says. Writes observations (N x OBS_DIM), for the envs that
    /// ended in a `SameStep` step their final observations into the same rows of `final_obs`
    /// (the other rows are left as they are), and one outcome per env. Checked first, with
    /// nothing changed on error: finite actions, and a queued scenario for every env that may
    /// restart.
    pub fn step_autoreset(
        &mut self,
        actions: &[[f64; 3]],
        mode: Autoreset,
        max_episode_steps: Option<u64>,
        obs: &mut [f32],
        final_obs: &mut [f32],
        outcomes: &mut [Outcome],
    ) -> SimResult<()> {
        let n = self.envs.len();
        assert!(
            actions.len() == n && outcomes.len() == n && obs.len() == n * OBS_DIM && final_obs.len() == n * OBS_DIM
        );
        for a in actions {
            check_action(a)?;
        }
        if let Some(i) = self.queued.iter().position(Option::is_none) {
            return Err(SimError::InvalidParam {
                name: "queued scenario",
                value: format!("none for env {i}"),
                allowed: "a scenario queued for every env (queue_reset)".into(),
            });
        }
        let restart = |env: &mut Env, queued: &mut Option<(Scenario, f64)>| {
            let (scenario, phase) = queued.take().expect("checked above");
            env.reset(Some(scenario), phase)
        };
        let work = |((((((env, action), queued), due), row), final_row), out): AutoresetJob| -> SimResult<()> {
            if *due {
                // NextStep: this step only restarts the env.
                restart(env, queued)?;
                *due = false;
                env.observe(row);
                *out = Outcome {
                    info: StepInfo { min_clearance: env.clearance().min, ..StepInfo::default() },
                    truncated: false,
                    restarted: true,
                    totals: env.totals(),
                };
                return Ok(());
            }
            let info = env.step(*action)?;
            let truncated = !info.terminated && max_episode_steps.is_some_and(|m| env.stats().steps >= m);
            *out = Outcome { info, truncated, restarted: false, totals: env.totals() };
            let ended = info.terminated || truncated;
            match mode {
                Autoreset::SameStep if ended => {
                    env.observe(final_row);
                    restart(env, queued)?;
                    out.restarted = true;
                }
                Autoreset::NextStep => *due = ended,
                Autoreset::SameStep => {}
            }
            env.observe(row);
            Ok(())
        };
        let jobs = self
            .envs
            .iter_mut()
            .zip(actions)
            .zip(self.queued.iter_mut())
            .zip(self.restart_due.iter_mut())
            .zip(obs.chunks_mut(OBS_DIM))
            .zip(final_obs.chunks_mut(OBS_DIM))
            .zip(outcomes.iter_mut());
        for_each_parallel(self.pool.as_ref(), &self.step_begun, jobs, work)
    }
}

/// One environment's share of an autoreset step.
type AutoresetJob<'a> = (
    (((((&'a mut Env, &'a [f64; 3]), &'a mut Option<(Scenario, f64)>), &'a mut bool), &'a mut [f32]), &'a mut [f32]),
    &'a mut Outcome,
);

fn check_action(a: &[f64; 3]) -> SimResult<()> {
    if a.iter().all(|x| x.is_finite()) {
        return Ok(());
    }
    Err(SimError::InvalidParam {
        name: "actions",
        value: format!("{a:?}"),
        allowed: "finite values (clipped to [-1, 1])".into(),
    })
}

/// Run `work` on every job, on the calling thread and the pool's (if any), and return the first
/// error.
fn for_each_parallel<J: Send>(
    pool: Option<&rayon::ThreadPool>,
    step_begun: &Arc<AtomicBool>,
    jobs: impl Iterator<Item = J>,
    work: impl Fn(J) -> SimResult<()> + Sync,
) -> SimResult<()> {
    let mut jobs = jobs;
    let Some(pool) = pool else {
        return jobs.try_for_each(work);
    };
    // The calling thread works beside the pool's threads, taking the next environment from
    // a shared counter: one wake-up per step instead of two, and no thread idles while
    // environments remain.
    let jobs: Vec<_> = jobs.map(|job| Mutex::new(Some(job))).collect();
    let results: Vec<Mutex<SimResult<()>>> = jobs.iter().map(|_| Mutex::new(Ok(()))).collect();
    let next = AtomicUsize::new(0);
    let take_jobs = || loop {
        let i = next.fetch_add(1, Ordering::Relaxed);
        let Some(slot) = jobs.get(i) else { break };
        let job = slot.lock().expect("job slot").take().expect("each job is taken once");
        *results[i].lock().expect("result slot") = work(job);
    };
    step_begun.store(true, Ordering::Release);
    pool.in_place_scope(|scope| {
        for _ in 0..pool.current_num_threads() {
            scope.spawn(|_| take_jobs());
        }
        take_jobs();
    });
    // Keep the pool's threads awake until the next step begins or STAY_AWAKE has passed.
    step_begun.store(false, Ordering::Release);
    for _ in 0..pool.current_num_threads() {
        let step_begun = Arc::clone(step_begun);
        pool.spawn(move || {
            let start = Instant::now();
            while !step_begun.load(Ordering::Acquire) && start.elapsed() < STAY_AWAKE {
                std::thread::yield_now();
            }
        });
    }
    results.into_iter().try_for_each(|r| r.into_inner().expect("result slot"))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::env::EnvConfig;
    use crate::geometry::{Obstacle, Shape};

    fn scenario(x: f64) -> Scenario {
        Scenario::new(None, vec![Obstacle { center: [x, 4.0], shape: Shape::Circle { radius: 0.3 } }]).expect("valid")
    }

    fn env(x: f64) -> Env {
        Env::new(EnvConfig::default(), scenario(x), 0.3).expect("env")
    }

    /// Same-step autoreset on two threads against one env stepped and reset by hand: truncation
    /// after 3 steps, the final observation, the restart in the queued scenario.
    #[test]
    fn same_step_autoreset_matches_a_single_env_reset_by_hand() {
        let mut batch = BatchEnv::new(vec![env(1.5), env(-1.5)], 2).expect("batch");
        let mut single = env(1.5);
        let action = [0.2, -0.4, -1.0];
        let (mut obs, mut final_obs) = (vec![0.0f32; 2 * OBS_DIM], vec![0.0f32; 2 * OBS_DIM]);
        let mut outcomes = vec![Outcome::default(); 2];
        let (mut expected, mut expected_final) = (vec![0.0f32; OBS_DIM], vec![0.0f32; OBS_DIM]);
        for i in 0..2 {
            batch.queue_reset(i, scenario(0.7), 1.1);
        }
        for step in 1..=3u64 {
            batch
                .step_autoreset(&[action; 2], Autoreset::SameStep, Some(3), &mut obs, &mut final_obs, &mut outcomes)
                .expect("step");
            let info = single.step(action).expect("single step");
            assert_eq!(outcomes[0].info, info);
            assert_eq!(outcomes[0].totals, single.totals());
            assert_eq!((outcomes[0].truncated, outcomes[0].restarted), (step == 3, step == 3));
        }
        single.observe(&mut expected_final);
        single.reset(Some(scenario(0.7)), 1.1).expect("reset");
        single.observe(&mut expected);
        assert_eq!(&final_obs[..OBS_DIM], &expected_final[..]);
        assert_eq!(&obs[..OBS_DIM], &expected[..]);
        assert_eq!(batch.envs()[0].scenario(), &scenario(0.7));
        assert_eq!(batch.envs()[0].stats().steps, 0);
    }

    /// A restart needs a queued scenario: without one the step is refused and nothing changes.
    #[test]
    fn autoreset_without_a_queued_scenario_is_refused_unchanged() {
        let mut batch = BatchEnv::new(vec![env(1.5), env(-1.5)], 1).expect("batch");
        batch.queue_reset(0, scenario(0.7), 1.1);
        let (mut obs, mut final_obs) = (vec![0.0f32; 2 * OBS_DIM], vec![0.0f32; 2 * OBS_DIM]);
        let mut outcomes = vec![Outcome::default(); 2];
        let result = batch.step_autoreset(
            &[[0.0, 0.0, -1.0]; 2],
            Autoreset::NextStep,
            None,
            &mut obs,
            &mut final_obs,
            &mut outcomes,
        );
        assert!(matches!(result, Err(SimError::InvalidParam { name: "queued scenario", .. })), "{result:?}");
        assert!(batch.envs().iter().all(|e| e.stats().steps == 0));
    }
}
