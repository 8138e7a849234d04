//! Many environments stepped together, in parallel on a rayon pool. Each environment runs the
//! same code as a single one, so a batch reproduces single environments bit for bit.
//!
//! Two ways to step: [`BatchEnv::step`] runs one explicit [`Command`] per environment, and
//! [`BatchEnv::step_autoreset`] steps every environment and restarts those whose episode ended,
//! in Gymnasium's two autoreset modes, all in one parallel pass. An environment draws the
//! scenario of each new episode from its own [`ScenarioSource`] ([`BatchEnv::set_source`]),
//! inside the parallel pass.

use crate::env::{Env, EpisodeTotals, StepInfo};
use crate::error::{SimError, SimResult};
use crate::geometry::Scenario;
use crate::scenarios::{sample_into, DrawnScenario, Family, Pcg64};
use crate::sim::check_phase;
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// What to do with one environment in a batch step.
#[derive(Debug, Clone)]
pub enum Command {
    /// Apply this action.
    Step([f64; 3]),
    /// Start a new episode in this scenario with this gait phase (the action is ignored).
    Reset(Scenario, f64),
    /// Start a new episode in a scenario drawn from the env's source (the action is ignored).
    Restart,
    /// Leave the environment as it is; only observe it.
    Observe,
}

/// One environment's share of a batch step: the env, its episodes' source, its command, its
/// observation row (if observed) and its step info.
type Job<'a> = ((((&'a mut Env, &'a mut Episodes), &'a Command), Option<&'a mut [f32]>), &'a mut StepInfo);

/// Where an environment's episodes come from: its scenario family and its generator (numpy's
/// PCG64, so a batch draws what single environments seeded alike draw).
#[derive(Debug, Clone, PartialEq)]
pub struct ScenarioSource {
    pub family: Family,
    pub rng: Pcg64,
}

/// One environment's episodes: its source, the drawn scenario of its current episode, and
/// whether `Autoreset::NextStep` restarts it at the next step.
#[derive(Debug, Clone, Default)]
struct Episodes {
    source: Option<ScenarioSource>,
    /// None when the episode's scenario was given (`Command::Reset`), not drawn.
    drawn: Option<DrawnScenario>,
    restart_due: bool,
    /// Storage for the next draw, traded with `drawn`'s, so that a restart allocates nothing.
    spare: DrawnScenario,
}

impl Episodes {
    /// Start a new episode of `env` in a scenario drawn from the source.
    fn restart(&mut self, env: &mut Env) -> SimResult<()> {
        let source = self.source.as_mut().expect("checked: every restarting env has a source");
        sample_into(source.family, &mut source.rng, &mut self.spare);
        let next = &self.spare;
        env.reset_into(next.corridor_half_width(), &next.obstacles, next.phase)?;
        match &mut self.drawn {
            Some(drawn) => std::mem::swap(drawn, &mut self.spare),
            None => self.drawn = Some(std::mem::take(&mut self.spare)),
        }
        Ok(())
    }
}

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
    /// The env started a new episode, drawn from its source, during this step.
    pub restarted: bool,
    pub totals: EpisodeTotals,
}

/// A batch of environments and the pool that steps them.
pub struct BatchEnv {
    envs: Vec<Env>,
    /// The threads beside the caller's (None: one thread in all).
    pool: Option<rayon::ThreadPool>,
    /// Steps begun: tells the pool's threads waiting awake that the next one has (see
    /// `for_each_parallel`).
    step: Arc<AtomicU64>,
    episodes: Vec<Episodes>,
    /// Entries of every env's observation (they all have the same).
    obs_dim: usize,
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
        let obs_dim = envs[0].config().obs_dim();
        if let Some(other) = envs.iter().find(|e| e.config().obs_dim() != obs_dim) {
            return Err(SimError::InvalidParam {
                name: "obstacle_slots",
                value: format!("{} and {}", envs[0].config().obstacle_slots, other.config().obstacle_slots),
                allowed: "the same for every env of a batch".into(),
            });
        }
        let n = envs.len();
        Ok(Self { envs, pool, step: Arc::new(AtomicU64::new(0)), episodes: vec![Episodes::default(); n], obs_dim })
    }

    /// Entries of each env's observation (a row of the batch's observations).
    pub fn obs_dim(&self) -> usize {
        self.obs_dim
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

    /// Env `i` draws the scenarios of its next episodes from `source` (replacing any before).
    /// Set one for every env before autoreset steps or `Command::Restart`.
    pub fn set_source(&mut self, i: usize, source: ScenarioSource) {
        self.episodes[i].source = Some(source);
    }
    pub fn source(&self, i: usize) -> Option<&ScenarioSource> {
        self.episodes[i].source.as_ref()
    }
    /// The scenario of env `i`'s current episode if it was drawn from its source (None if it
    /// was given by `Command::Reset` or at construction).
    pub fn drawn_scenario(&self, i: usize) -> Option<&DrawnScenario> {
        self.episodes[i].drawn.as_ref()
    }

    /// The first env without a source among those `needs` one, as the error of a refused step.
    fn check_sources(&self, needs: impl Fn(usize) -> bool) -> SimResult<()> {
        match (0..self.envs.len()).find(|&i| needs(i) && self.episodes[i].source.is_none()) {
            None => Ok(()),
            Some(i) => Err(SimError::InvalidParam {
                name: "scenario source",
                value: format!("none for env {i}"),
                allowed: "a source set for every env that restarts (set_source)".into(),
            }),
        }
    }

    /// Run one command per environment, writing observations (len x obs_dim) and step infos.
    /// Actions are checked first: on error nothing has changed.
    pub fn step(&mut self, commands: &[Command], obs: &mut [f32], infos: &mut [StepInfo]) -> SimResult<()> {
        assert_eq!(obs.len(), self.envs.len() * self.obs_dim);
        self.run(commands, obs.chunks_mut(self.obs_dim).map(Some).collect(), infos)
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
        assert_eq!(obs.len(), self.envs.len() * self.obs_dim);
        assert_eq!(observe.len(), self.envs.len());
        let rows = obs.chunks_mut(self.obs_dim).zip(observe).map(|(row, &o)| o.then_some(row)).collect();
        self.run(commands, rows, infos)
    }

    /// `step` without the observations, for callers that only need infos and stats (planners).
    pub fn step_unobserved(&mut self, commands: &[Command], infos: &mut [StepInfo]) -> SimResult<()> {
        self.run(commands, self.envs.iter().map(|_| None).collect(), infos)
    }

    fn run(&mut self, commands: &[Command], obs: Vec<Option<&mut [f32]>>, infos: &mut [StepInfo]) -> SimResult<()> {
        assert_eq!(commands.len(), self.envs.len());
        // Everything a command can be refused for is checked here, before any env changes: a
        // step with a finite action and a restart from a source never fail (a numerical failure
        // ends that env's episode, flagged in its info).
        for c in commands {
            match c {
                Command::Step(a) => check_action(a)?,
                Command::Reset(_, phase) => check_phase(*phase)?,
                Command::Restart | Command::Observe => {}
            }
        }
        self.check_sources(|i| matches!(commands[i], Command::Restart))?;
        let work = |((((env, episodes), command), obs), info): Job| {
            episodes.restart_due &= matches!(command, Command::Observe);
            if !matches!(command, Command::Step(_)) {
                // No step taken: no rewards or events, the clearance where the env stands.
                *info = StepInfo { min_clearance: env.clearance().min, ..StepInfo::default() };
            }
            let result = match command {
                Command::Step(a) => env.step(*a).map(|i| *info = i),
                Command::Reset(scenario, phase) => env.reset(Some(scenario.clone()), *phase).map(|()| {
                    // The episode's scenario is given, not drawn (kept as storage for the next draw).
                    if let Some(drawn) = episodes.drawn.take() {
                        episodes.spare = drawn;
                    }
                }),
                Command::Restart => episodes.restart(env),
                Command::Observe => Ok(()),
            };
            if let Some(obs) = obs {
                env.observe(obs);
            }
            result
        };
        let jobs = self.envs.iter_mut().zip(self.episodes.iter_mut()).zip(commands).zip(obs).zip(infos.iter_mut());
        for_each_parallel(self.pool.as_ref(), &self.step, jobs, work)
    }

    /// Step every env with its action (N x 3); an env whose episode ends is restarted, in a
    /// scenario drawn from its source, as `mode` says. Writes observations (N x obs_dim), for
    /// the envs that ended in a `SameStep` step their final observations into the same rows of
    /// `final_obs` (the other rows are left as they are), and one outcome per env. Checked first,
    /// with nothing changed on error: finite actions, and a source for every env.
    pub fn step_autoreset(
        &mut self,
        actions: &[[f64; 3]],
        mode: Autoreset,
        max_episode_steps: Option<u64>,
        obs: &mut [f32],
        final_obs: &mut [f32],
        outcomes: &mut [Outcome],
    ) -> SimResult<()> {
        let (n, dim) = (self.envs.len(), self.obs_dim);
        assert!(actions.len() == n && outcomes.len() == n && obs.len() == n * dim && final_obs.len() == n * dim);
        for a in actions {
            check_action(a)?;
        }
        self.check_sources(|_| true)?;
        let work = |(((((env, action), episodes), row), final_row), out): AutoresetJob| -> SimResult<()> {
            if episodes.restart_due {
                // NextStep: this step only restarts the env.
                episodes.restart(env)?;
                episodes.restart_due = false;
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
                    episodes.restart(env)?;
                    out.restarted = true;
                }
                Autoreset::NextStep => episodes.restart_due = ended,
                Autoreset::SameStep => {}
            }
            env.observe(row);
            Ok(())
        };
        let jobs = self
            .envs
            .iter_mut()
            .zip(actions)
            .zip(self.episodes.iter_mut())
            .zip(obs.chunks_mut(dim))
            .zip(final_obs.chunks_mut(dim))
            .zip(outcomes.iter_mut());
        for_each_parallel(self.pool.as_ref(), &self.step, jobs, work)
    }
}

/// One environment's share of an autoreset step.
type AutoresetJob<'a> =
    (((((&'a mut Env, &'a [f64; 3]), &'a mut Episodes), &'a mut [f32]), &'a mut [f32]), &'a mut Outcome);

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
///
/// Each thread owns a block of consecutive jobs, the same every step for the calling thread and
/// (with one pool thread, as on 2 cores) for the pool's, so an environment stays on one core and
/// its state in that core's cache (taking the next job from one shared counter moved
/// half the environments between cores every step: 1.5x instead of 1.8x on 2 threads at N = 16,
/// in Rust alone). A thread done with its block takes the last jobs of the others, from their
/// back ends. A single job runs on the calling thread.
///
/// Between steps the pool's threads wait awake (see `STAY_AWAKE`) for the next one: `step` counts
/// the steps begun, and a waiting thread stops when it changes.
fn for_each_parallel<J: Send>(
    pool: Option<&rayon::ThreadPool>,
    step: &Arc<AtomicU64>,
    jobs: impl ExactSizeIterator<Item = J>,
    work: impl Fn(J) -> SimResult<()> + Sync,
) -> SimResult<()> {
    let mut jobs = jobs;
    let Some(pool) = pool.filter(|_| jobs.len() > 1) else {
        return jobs.try_for_each(work);
    };
    let jobs: Vec<_> = jobs.map(|job| Mutex::new(Some(job))).collect();
    let results: Vec<Mutex<SimResult<()>>> = jobs.iter().map(|_| Mutex::new(Ok(()))).collect();
    let threads = pool.current_num_threads() + 1;
    let blocks = Blocks::new(jobs.len(), threads);
    // Pool threads done with this step (their last act in it).
    let done = AtomicUsize::new(0);
    let run_thread = |home: usize| {
        let run = |i: usize| {
            let job = jobs[i].lock().expect("job slot").take().expect("each job is taken once");
            *results[i].lock().expect("result slot") = work(job);
        };
        while let Some(i) = blocks.take(home, End::Front) {
            run(i);
        }
        for b in (1..threads).map(|k| (home + k) % threads) {
            while let Some(i) = blocks.take(b, End::Back) {
                run(i);
            }
        }
    };
    let this_step = step.load(Ordering::Acquire) + 1;
    pool.in_place_scope(|scope| {
        for home in 1..threads {
            let (run_thread, done) = (&run_thread, &done);
            scope.spawn(move |_| {
                run_thread(home);
                // Wait awake for the next step once this one is over: queued on this thread's own
                // deque (the caller makes no call to wake it), it runs as soon as the scope's job
                // returns. The deadline counts from here, so that waits queued by one thread in
                // one step (with more pool threads, it may run two scope jobs) end together.
                let step = Arc::clone(step);
                let start = Instant::now();
                rayon::spawn(move || {
                    while step.load(Ordering::Acquire) == this_step && start.elapsed() < STAY_AWAKE {
                        std::thread::yield_now();
                    }
                });
                done.fetch_add(1, Ordering::Release);
            });
        }
        // Only now, with the jobs queued: a pool thread that stops waiting finds them at once
        // (told before the spawns, it went to sleep for ~25 us a step).
        step.store(this_step, Ordering::Release);
        run_thread(0);
        // Wait for the pool threads awake, for at most STAY_AWAKE (the scope's own wait sleeps,
        // and waking takes as long as a job).
        let start = Instant::now();
        while done.load(Ordering::Acquire) < threads - 1 && start.elapsed() < STAY_AWAKE {
            std::thread::yield_now();
        }
    });
    results.into_iter().try_for_each(|r| r.into_inner().expect("result slot"))
}

/// Which end of a block a thread takes its next job from.
#[derive(Clone, Copy)]
enum End {
    Front,
    Back,
}

/// The jobs 0..len split into one block of consecutive jobs per thread, each the range of its
/// jobs not yet taken, packed as (front << 32) | back so one atomic update takes a job.
struct Blocks(Vec<OwnLine>);

/// An atomic on a cache line (128 bytes: a pair, for the adjacent-line prefetcher) of its own, so
/// that one thread's updates do not evict another's.
#[repr(align(128))]
struct OwnLine(AtomicU64);

impl Blocks {
    fn new(len: usize, threads: usize) -> Self {
        assert!(len < u32::MAX as usize, "job indices fit in 32 bits");
        Self(
            (0..threads)
                .map(|b| OwnLine(AtomicU64::new(((b * len / threads) as u64) << 32 | ((b + 1) * len / threads) as u64)))
                .collect(),
        )
    }

    /// Take the next job of block `b` from `end`, if any is left.
    fn take(&self, b: usize, end: End) -> Option<usize> {
        let block = &self.0[b].0;
        let mut range = block.load(Ordering::Acquire);
        loop {
            let (front, back) = (range >> 32, range & u64::from(u32::MAX));
            if front >= back {
                return None;
            }
            let (taken, rest) = match end {
                End::Front => (front, range + (1 << 32)),
                End::Back => (back - 1, range - 1),
            };
            match block.compare_exchange_weak(range, rest, Ordering::AcqRel, Ordering::Acquire) {
                Ok(_) => return Some(taken as usize),
                Err(now) => range = now,
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::env::EnvConfig;
    use crate::env::OBS_DIM;
    use crate::geometry::{Obstacle, Shape};
    use crate::scenarios::sample;

    fn scenario(x: f64) -> Scenario {
        Scenario::new(None, vec![Obstacle { center: [x, 4.0], shape: Shape::Circle { radius: 0.3 } }]).expect("valid")
    }

    fn env(x: f64) -> Env {
        Env::new(EnvConfig::default(), scenario(x), 0.3).expect("env")
    }

    fn source(seed: u128) -> ScenarioSource {
        ScenarioSource { family: Family::Mixed, rng: Pcg64::from_numpy_state(seed, 2 * seed + 1, false, 0) }
    }

    /// Same-step autoreset on two threads against one env stepped and reset by hand: truncation
    /// after 3 steps, the final observation, the restart in a scenario drawn from the source.
    #[test]
    fn same_step_autoreset_matches_a_single_env_reset_by_hand() {
        let mut batch = BatchEnv::new(vec![env(1.5), env(-1.5)], 2).expect("batch");
        let mut single = env(1.5);
        let action = [0.2, -0.4, -1.0];
        let (mut obs, mut final_obs) = (vec![0.0f32; 2 * OBS_DIM], vec![0.0f32; 2 * OBS_DIM]);
        let mut outcomes = vec![Outcome::default(); 2];
        let (mut expected, mut expected_final) = (vec![0.0f32; OBS_DIM], vec![0.0f32; OBS_DIM]);
        for i in 0..2 {
            batch.set_source(i, source(7 + i as u128));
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
        let drawn = sample(Family::Mixed, &mut source(7).rng);
        single.reset(Some(drawn.scenario()), drawn.phase).expect("reset");
        single.observe(&mut expected);
        assert_eq!(&final_obs[..OBS_DIM], &expected_final[..]);
        assert_eq!(&obs[..OBS_DIM], &expected[..]);
        assert_eq!(batch.envs()[0].scenario(), &drawn.scenario());
        assert_eq!(batch.drawn_scenario(0), Some(&drawn));
        let mut rng = source(7).rng;
        sample(Family::Mixed, &mut rng);
        assert_eq!(batch.source(0).map(|s| &s.rng), Some(&rng), "one draw, from env 0's own generator");
        assert_eq!(batch.envs()[0].stats().steps, 0);
    }

    /// One env's numerical failure ends its own episode only: in a batch of an env that diverges
    /// (n = 23, m = 4.6, speed = 1.91, dt = 0.1, after issue 22) and a sound one, on two threads, every step succeeds, the
    /// first env's info flags the failure (its reward within its config's range), an autoreset
    /// restarts it, and the second env steps as it does alone. The same through `step`.
    #[test]
    fn a_numerical_failure_ends_only_its_own_env() {
        use crate::params::{ControllerParams, IntegrationParams, RobotParams};
        // Issue 22's robot: a long, heavy body at a fast speed and a long step.
        let defaults = EnvConfig::default();
        let robot = RobotParams { n: 23, m: 4.6, ..defaults.robot };
        let ctrl = ControllerParams { speed: 1.91, ..defaults.ctrl };
        let stiff = EnvConfig { robot, ctrl, integ: IntegrationParams { dt: 0.1 }, ..defaults };
        let range = stiff.reward_range();
        let diverging = || Env::new(stiff, scenario(1.5), 0.3).expect("env");
        let mut batch = BatchEnv::new(vec![diverging(), env(-1.5)], 2).expect("batch");
        let mut single = env(-1.5);
        for i in 0..2 {
            batch.set_source(i, source(11 + i as u128));
        }
        // A switch requested every step, also in the diverged state.
        let action = [0.4, -0.2, 0.5];
        let (mut obs, mut final_obs) = (vec![0.0f32; 2 * OBS_DIM], vec![0.0f32; 2 * OBS_DIM]);
        let mut outcomes = vec![Outcome::default(); 2];
        let (mut failures, mut restarts) = (0, 0);
        for step in 0..4 {
            batch
                .step_autoreset(&[action; 2], Autoreset::NextStep, None, &mut obs, &mut final_obs, &mut outcomes)
                .expect("no env fails the batch");
            let first = outcomes[0].info;
            assert!((range[0]..=range[1]).contains(&first.reward()), "step {step}: {first:?}");
            assert!(obs[..OBS_DIM].iter().all(|x| x.is_finite()));
            failures += first.numerical_failure as usize;
            restarts += outcomes[0].restarted as usize;
            assert_eq!(outcomes[1].info, single.step(action).expect("single step"), "step {step}");
            assert!(!outcomes[1].info.terminated);
        }
        assert!(failures >= 1 && restarts >= 1, "{failures} failures, {restarts} restarts");
        let mut alone = diverging();
        let mut infos = vec![StepInfo::default(); 2];
        let mut batch = BatchEnv::new(vec![diverging(), env(-1.5)], 2).expect("batch");
        let mut single = env(-1.5);
        for step in 0..3 {
            batch
                .step(&[Command::Step(action), Command::Step(action)], &mut obs, &mut infos)
                .expect("no env fails the batch");
            assert_eq!(infos[0], alone.step(action).expect("a valid action never fails"), "step {step}");
            assert_eq!(infos[1], single.step(action).expect("single step"), "step {step}");
        }
        assert!(alone.stats().numerical_failure && alone.is_done());
    }

    /// Every job is taken exactly once, by its block's owner from the front or by other threads
    /// from the back, also when all threads take at once; blocks are consecutive and balanced.
    #[test]
    fn blocks_hand_out_every_job_once() {
        for (len, threads) in [(0, 2), (1, 2), (5, 3), (16, 2), (17, 3), (64, 4)] {
            let blocks = Blocks::new(len, threads);
            let owned: Vec<Vec<usize>> =
                (0..threads).map(|b| std::iter::from_fn(|| blocks.take(b, End::Front)).collect()).collect();
            assert_eq!(owned.concat(), (0..len).collect::<Vec<_>>(), "len {len}, threads {threads}");
            assert!(owned.iter().all(|o| o.len().abs_diff(len / threads) <= 1));

            let blocks = Blocks::new(len, threads);
            let taken: Vec<Vec<usize>> = std::thread::scope(|scope| {
                let handles: Vec<_> = (0..threads)
                    .map(|home| {
                        let blocks = &blocks;
                        scope.spawn(move || {
                            let mut mine: Vec<usize> = std::iter::from_fn(|| blocks.take(home, End::Front)).collect();
                            for b in (1..threads).map(|k| (home + k) % threads) {
                                mine.extend(std::iter::from_fn(|| blocks.take(b, End::Back)));
                            }
                            mine
                        })
                    })
                    .collect();
                handles.into_iter().map(|h| h.join().expect("thread")).collect()
            });
            let mut all = taken.concat();
            all.sort_unstable();
            assert_eq!(all, (0..len).collect::<Vec<_>>(), "len {len}, threads {threads}");
        }
    }

    /// A restart needs a scenario source: without one the step is refused and nothing changes.
    #[test]
    fn autoreset_without_a_scenario_source_is_refused_unchanged() {
        let mut batch = BatchEnv::new(vec![env(1.5), env(-1.5)], 1).expect("batch");
        batch.set_source(0, source(3));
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
        assert!(matches!(result, Err(SimError::InvalidParam { name: "scenario source", .. })), "{result:?}");
        let mut infos = vec![StepInfo::default(); 2];
        let result = batch.step(&[Command::Observe, Command::Restart], &mut obs, &mut infos);
        assert!(matches!(result, Err(SimError::InvalidParam { name: "scenario source", .. })), "{result:?}");
        assert!(batch.envs().iter().all(|e| e.stats().steps == 0));
        assert_eq!(batch.source(0), Some(&source(3)), "nothing drawn");
    }

    /// The drawn scenario an env reports follows its episodes: a restart's draw; kept through a
    /// refused reset (the env keeps its episode); none after a reset in a given scenario.
    #[test]
    fn drawn_scenario_follows_restarts_and_resets() {
        let mut batch = BatchEnv::new(vec![env(1.5)], 1).expect("batch");
        batch.set_source(0, source(5));
        let (mut obs, mut infos) = (vec![0.0f32; OBS_DIM], vec![StepInfo::default()]);
        batch.step(&[Command::Restart], &mut obs, &mut infos).expect("restart");
        let drawn = sample(Family::Mixed, &mut source(5).rng);
        assert_eq!(batch.drawn_scenario(0), Some(&drawn));
        assert_eq!(batch.envs()[0].scenario(), &drawn.scenario());
        let refused = batch.step(&[Command::Reset(scenario(0.5), 1e7)], &mut obs, &mut infos);
        assert!(matches!(refused, Err(SimError::InvalidParam { name: "phase", .. })), "{refused:?}");
        assert_eq!(batch.drawn_scenario(0), Some(&drawn));
        assert_eq!(batch.envs()[0].scenario(), &drawn.scenario());
        batch.step(&[Command::Reset(scenario(0.5), 0.2)], &mut obs, &mut infos).expect("reset");
        assert_eq!(batch.drawn_scenario(0), None);
        batch.step(&[Command::Restart], &mut obs, &mut infos).expect("restart");
        let mut rng = source(5).rng;
        sample(Family::Mixed, &mut rng);
        assert_eq!(batch.drawn_scenario(0), Some(&sample(Family::Mixed, &mut rng)), "the source's next draw");
    }
}
