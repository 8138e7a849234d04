//! Many environments stepped together, in parallel on a rayon pool. Each environment runs the
//! same code as a single one, so a batch reproduces single environments bit for bit.

use crate::env::{Env, StepInfo, OBS_DIM};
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

/// A batch of environments and the pool that steps them.
pub struct BatchEnv {
    envs: Vec<Env>,
    pool: Option<rayon::ThreadPool>,
    /// Raised when a step begins: tells the pool's threads to stop idling awake (see `run`).
    step_begun: Arc<AtomicBool>,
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
        Ok(Self { envs, pool, step_begun: Arc::new(AtomicBool::new(false)) })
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
                if a.iter().any(|x| !x.is_finite()) {
                    return Err(SimError::InvalidParam {
                        name: "actions",
                        value: format!("{a:?}"),
                        allowed: "finite values (clipped to [-1, 1])".into(),
                    });
                }
            }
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
        let mut jobs = self.envs.iter_mut().zip(commands).zip(obs).zip(infos.iter_mut());
        let Some(pool) = &self.pool else {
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
        self.step_begun.store(true, Ordering::Release);
        pool.in_place_scope(|scope| {
            for _ in 0..pool.current_num_threads() {
                scope.spawn(|_| take_jobs());
            }
            take_jobs();
        });
        // Keep the pool's threads awake until the next step begins or STAY_AWAKE has passed.
        self.step_begun.store(false, Ordering::Release);
        for _ in 0..pool.current_num_threads() {
            let step_begun = Arc::clone(&self.step_begun);
            pool.spawn(move || {
                let start = Instant::now();
                while !step_begun.load(Ordering::Acquire) && start.elapsed() < STAY_AWAKE {
                    std::thread::yield_now();
                }
            });
        }
        results.into_iter().try_for_each(|r| r.into_inner().expect("result slot"))
    }
}
