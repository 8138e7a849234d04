//! Criterion benchmarks of the hot paths: one RK4 step of the controlled robot, the same with the
//! per-step clearance check, one env step (a decision of 10 RK4 steps), a batch step (steady, and
//! with random actions and autoreset as an RL rollout drives it) and the observation.
//!
//! `cargo bench -p snake_core --bench step` runs the whole suite in about two minutes (short
//! samples: the machine is shared, so compare medians, and prefer instruction counts for small
//! changes). Throughput is in elements: links x steps for the RK4 groups, RK4 steps for an env
//! step, env steps for a batch step.
//!
//! Instruction counting: with `SNAKE_BENCH_STEPS=N` (and optionally `SNAKE_BENCH_N`, default 10)
//! the binary skips criterion and runs N plain `Simulator::step()` calls, or with
//! `SNAKE_BENCH_CONTACT=1` N steps of (b), each with its two clearance checks, so
//!
//! ```text
//! SNAKE_BENCH_STEPS=1000  valgrind --tool=callgrind target/release/deps/step-* --bench
//! SNAKE_BENCH_STEPS=11000 valgrind --tool=callgrind target/release/deps/step-* --bench
//! ```
//!
//! give the instructions per step as the difference of the two totals divided by 10000. With
//! `SNAKE_BENCH_ENV=1` the steps are env steps (no switch), each followed by its observation.

use std::hint::black_box;
use std::time::{Duration, Instant};

use criterion::measurement::WallTime;
use criterion::{BenchmarkGroup, BenchmarkId, Criterion, SamplingMode, Throughput};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use snake_core::batch::{Autoreset, BatchEnv, Command, Outcome, ScenarioSource};
use snake_core::env::{Env, EnvConfig, StepInfo, OBS_DIM};
use snake_core::geometry::{clearance, Obstacle, Scenario, Shape};
use snake_core::scenarios::{Family, Pcg64};
use snake_core::{ControllerParams, Gait, IntegrationParams, RobotParams, Simulator};

const SIZES: [usize; 4] = [5, 10, 20, 40];
/// The action that never switches.
const NO_SWITCH: [f64; 3] = [0.0, 0.0, -1.0];

fn simulator(n: usize) -> Simulator {
    let robot = RobotParams { n, ..RobotParams::default() };
    Simulator::new(robot, ControllerParams::default(), IntegrationParams::default(), Gait::default(), 0.0, [0.0, 0.0])
        .expect("steady start")
}

fn rect(x: f64, y: f64, width: f64, depth: f64) -> Obstacle {
    Obstacle { center: [x, y], shape: Shape::Rect { width, depth } }
}

fn circle(x: f64, y: f64, radius: f64) -> Obstacle {
    Obstacle { center: [x, y], shape: Shape::Circle { radius } }
}

/// A corridor 6 m wide with obstacles on both sides of the course, clear of the nominal gait
/// (whose lateral sway is about +-1.3 m), spread over the first `length` metres.
fn side_obstacles(length: f64) -> Scenario {
    let mut obstacles = Vec::new();
    let count = 8;
    for i in 0..count {
        let y = -10.0 + (length + 10.0) * i as f64 / (count - 1) as f64;
        let side = if i % 2 == 0 { 1.0 } else { -1.0 };
        obstacles.push(if i % 3 == 0 { circle(side * 2.3, y, 0.4) } else { rect(side * 2.3, y, 0.6, 0.8) });
    }
    Scenario::new(Some(3.0), obstacles).expect("valid scenario")
}

/// (a) One `Simulator::step()`: dynamics + controller at four RK4 stages.
fn rk4_step(c: &mut Criterion) {
    let mut group = c.benchmark_group("rk4_step");
    group.sample_size(30).warm_up_time(Duration::from_millis(500)).measurement_time(Duration::from_secs(2));
    for n in SIZES {
        group.throughput(Throughput::Elements(n as u64));
        group.bench_with_input(BenchmarkId::from_parameter(n), &n, |b, &n| {
            let mut sim = simulator(n);
            b.iter(|| sim.step().expect("step"));
            black_box(sim.state());
        });
    }
    group.finish();
}

/// The robot of (b) among `side_obstacles(5.0)` (on the course line, clear of them), put back at its start every `RESTART` steps
/// (5 s, 2.5 m of travel) so it stays among the obstacles.
struct AmongObstacles {
    start: Simulator,
    sim: Simulator,
    scenario: Scenario,
    points: Vec<[f64; 2]>,
    since_restart: u64,
}

impl AmongObstacles {
    const RESTART: u64 = 1000;

    fn new(n: usize) -> Self {
        // On the course line, as the env starts it: the gait sways to one side of its head.
        let mut start = simulator(n);
        start.shift_x(-start.trace().last().axis_x);
        Self {
            sim: start.clone(),
            start,
            scenario: side_obstacles(5.0),
            points: vec![[0.0; 2]; n + 1],
            since_restart: 0,
        }
    }

    /// Restart if due, then the number of steps (at most `left`) before the next restart.
    fn chunk(&mut self, left: u64) -> u64 {
        if self.since_restart == Self::RESTART {
            self.sim.clone_from(&self.start);
            self.since_restart = 0;
        }
        let chunk = left.min(Self::RESTART - self.since_restart);
        self.since_restart += chunk;
        chunk
    }

    /// One step and the two clearance checks the env does per step, halfway through it (the body
    /// from RK4's dense output) and at its end; the smaller clearance.
    fn step(&mut self) -> f64 {
        self.sim.step().expect("step");
        let r = self.sim.robot().half_width;
        self.sim.midstep_body_points_into(&mut self.points);
        let halfway = clearance(&self.points, r, &self.scenario, snake_core::env::CLEARANCE_HORIZON);
        self.sim.body_points_into(&mut self.points);
        let end = clearance(&self.points, r, &self.scenario, snake_core::env::CLEARANCE_HORIZON);
        halfway.min.min(end.min)
    }
}

/// (b) One step plus the clearance checks the env does in every step, among obstacles (the
/// restarts are outside the timing).
fn rk4_step_with_contact(c: &mut Criterion) {
    let mut group = c.benchmark_group("rk4_step_with_contact");
    group.sample_size(30).warm_up_time(Duration::from_millis(500)).measurement_time(Duration::from_secs(2));
    for n in SIZES {
        group.throughput(Throughput::Elements(n as u64));
        group.bench_with_input(BenchmarkId::from_parameter(n), &n, |b, &n| {
            let mut run = AmongObstacles::new(n);
            b.iter_custom(|iters| {
                let mut total = Duration::ZERO;
                let mut left = iters;
                while left > 0 {
                    let chunk = run.chunk(left);
                    let t0 = Instant::now();
                    for _ in 0..chunk {
                        black_box(run.step());
                    }
                    total += t0.elapsed();
                    left -= chunk;
                }
                total
            });
        });
    }
    group.finish();
}

fn env_config() -> EnvConfig {
    EnvConfig::default()
}

/// A long course whose obstacles stay clear of the nominal gait: episodes last hundreds of steps.
fn env_scenario() -> Scenario {
    side_obstacles(200.0)
}

/// (c) One `Env::step` (10 RK4 steps by default, the clearance checked halfway through and at the
/// end of each) that never switches, so the trace's positions at the observation's obstacles are
/// found again only when an obstacle enters the slots (after a switch, for all three: see (e)).
/// A finished episode is reset outside the timing.
fn env_step(c: &mut Criterion) {
    let mut group = c.benchmark_group("env_step");
    group.sample_size(20).warm_up_time(Duration::from_millis(500)).measurement_time(Duration::from_secs(3));
    let cfg = env_config();
    group.throughput(Throughput::Elements(cfg.decision_steps as u64));
    group.bench_function(BenchmarkId::from_parameter(cfg.robot.n), |b| {
        let mut env = Env::new(cfg, env_scenario(), 0.0).expect("env");
        b.iter_custom(|iters| {
            let mut total = Duration::ZERO;
            for _ in 0..iters {
                if env.is_done() {
                    env.reset(None, 0.0).expect("reset");
                }
                let t0 = Instant::now();
                let info = env.step(NO_SWITCH).expect("env step");
                total += t0.elapsed();
                assert!(!info.contact && !info.numerical_failure, "{info:?}");
                black_box(info);
            }
            total
        });
    });
    group.finish();
}

/// A group of batch steps: few, long samples (each a whole batch step).
fn batch_group<'a>(c: &'a mut Criterion, name: &str) -> BenchmarkGroup<'a, WallTime> {
    let mut group = c.benchmark_group(name);
    group
        .sample_size(10)
        .sampling_mode(SamplingMode::Flat)
        .warm_up_time(Duration::from_millis(300))
        .measurement_time(Duration::from_secs(2));
    group
}

/// `count` envs on the long course, at phases 0.1 apart, stepped on `threads` threads.
fn batch(count: usize, threads: usize) -> BatchEnv {
    let envs = (0..count).map(|i| Env::new(env_config(), env_scenario(), 0.1 * i as f64).expect("env")).collect();
    BatchEnv::new(envs, threads).expect("batch")
}

/// (d) `BatchEnv::step` of N no-switch env steps on 1 and 2 threads, the two thread counts of
/// each N one after the other (this machine's speed drifts within minutes). Finished episodes
/// are reset outside the timing.
fn batch_step(c: &mut Criterion) {
    let mut group = batch_group(c, "batch_step");
    for count in [1usize, 8, 16, 64, 256] {
        for threads in [1usize, 2] {
            group.throughput(Throughput::Elements(count as u64));
            let id = BenchmarkId::new(format!("threads{threads}"), count);
            group.bench_function(id, |b| {
                let mut batch = batch(count, threads);
                let commands = vec![Command::Step(NO_SWITCH); count];
                let mut obs = vec![0.0f32; count * OBS_DIM];
                let mut infos = vec![StepInfo::default(); count];
                b.iter_custom(|iters| {
                    let mut total = Duration::ZERO;
                    for _ in 0..iters {
                        for i in 0..count {
                            if batch.envs()[i].is_done() {
                                batch.env_mut(i).reset(None, 0.1 * i as f64).expect("reset");
                            }
                        }
                        let t0 = Instant::now();
                        batch.step(&commands, &mut obs, &mut infos).expect("batch step");
                        total += t0.elapsed();
                        black_box(&obs);
                    }
                    total
                });
            });
        }
    }
    group.finish();
}

/// (e) `BatchEnv::step_autoreset` (next-step autoreset) of N env steps on 1 and 2 threads with
/// uniformly random actions in scenarios of the "mixed" family, as `train.benchmark` and an
/// untrained policy drive it: about half the steps request a switch (3 more RK4 steps), episodes
/// end every ~30 steps and restart inside the step, so env steps differ in cost and the threads
/// finish at different times.
fn batch_step_autoreset(c: &mut Criterion) {
    let mut group = batch_group(c, "batch_step_autoreset");
    for count in [16usize, 64] {
        for threads in [1usize, 2] {
            group.throughput(Throughput::Elements(count as u64));
            let id = BenchmarkId::new(format!("threads{threads}"), count);
            group.bench_function(id, |b| {
                let mut batch = batch(count, threads);
                for i in 0..count {
                    let rng = Pcg64::from_numpy_state(i as u128 + 1, 2 * i as u128 + 1, false, 0);
                    batch.set_source(i, ScenarioSource { family: Family::Mixed, rng });
                }
                let mut rng = ChaCha8Rng::seed_from_u64(7);
                let actions: Vec<Vec<[f64; 3]>> = (0..256)
                    .map(|_| (0..count).map(|_| std::array::from_fn(|_| rng.random_range(-1.0..1.0))).collect())
                    .collect();
                let (mut obs, mut final_obs) = (vec![0.0f32; count * OBS_DIM], vec![0.0f32; count * OBS_DIM]);
                let mut outcomes = vec![Outcome::default(); count];
                let mut k = 0;
                b.iter(|| {
                    k = (k + 1) % actions.len();
                    batch
                        .step_autoreset(&actions[k], Autoreset::NextStep, None, &mut obs, &mut final_obs, &mut outcomes)
                        .expect("batch step");
                    black_box(&obs);
                });
            });
        }
    }
    group.finish();
}

/// (f) `Env::observe` with three obstacles ahead, every slot filled (as in a slalom); the trace's
/// positions at them are those the last step or reset found.
fn observe(c: &mut Criterion) {
    let mut group = c.benchmark_group("observe");
    group.sample_size(20).warm_up_time(Duration::from_millis(300)).measurement_time(Duration::from_secs(2));
    let slalom =
        Scenario::new(None, vec![rect(0.5, 6.0, 0.6, 0.8), circle(-0.6, 11.5, 0.4), rect(0.3, 17.0, 0.8, 0.5)])
            .expect("valid scenario");
    let env = Env::new(env_config(), slalom, 0.0).expect("env");
    let mut obs = vec![0.0f32; OBS_DIM];
    group.bench_function(BenchmarkId::from_parameter(OBS_DIM), |b| {
        b.iter(|| {
            env.observe(&mut obs);
            black_box(&obs);
        })
    });
    group.finish();
}

/// CPU time this thread has run, ns (Linux schedstat; None elsewhere). Unlike wall time it
/// barely depends on how busy the machine is.
fn thread_cpu_ns() -> Option<u64> {
    let text = std::fs::read_to_string("/proc/thread-self/schedstat").ok()?;
    text.split_whitespace().next()?.parse().ok()
}

/// Steps for instruction counting (see the module docs); also prints the CPU time per step.
fn count_steps(steps: u64) {
    let n = std::env::var("SNAKE_BENCH_N").ok().and_then(|s| s.parse().ok()).unwrap_or(10);
    let contact = std::env::var("SNAKE_BENCH_CONTACT").is_ok_and(|s| s == "1");
    let env_steps = std::env::var("SNAKE_BENCH_ENV").is_ok_and(|s| s == "1");
    let start = thread_cpu_ns();
    let (state, what) = if env_steps {
        let mut env = Env::new(env_config(), env_scenario(), 0.0).expect("env");
        let mut obs = vec![0.0f32; OBS_DIM];
        for _ in 0..steps {
            if env.is_done() {
                env.reset(None, 0.0).expect("reset");
            }
            env.step(NO_SWITCH).expect("env step");
            env.observe(&mut obs);
        }
        (obs.iter().map(|&o| o as f64).collect(), "env steps, each observed".to_string())
    } else if contact {
        let mut run = AmongObstacles::new(n);
        let mut min_clearance = f64::INFINITY;
        let mut left = steps;
        while left > 0 {
            let chunk = run.chunk(left);
            for _ in 0..chunk {
                min_clearance = min_clearance.min(run.step());
            }
            left -= chunk;
        }
        (run.sim.state().to_vec(), format!("steps with contact checks, min clearance {min_clearance:.17e}"))
    } else {
        let mut sim = simulator(n);
        for _ in 0..steps {
            sim.step().expect("step");
        }
        (sim.state().to_vec(), "steps".to_string())
    };
    let cpu = thread_cpu_ns().zip(start).map(|(b, a)| (b - a) as f64 / steps.max(1) as f64);
    let checksum: f64 = state.iter().sum();
    println!("n = {n}, {steps} {what}, state checksum {checksum:.17e}");
    if let Some(ns) = cpu {
        println!("thread CPU time {ns:.1} ns/step");
    }
}

fn main() {
    if let Some(steps) = std::env::var("SNAKE_BENCH_STEPS").ok().and_then(|s| s.parse().ok()) {
        count_steps(steps);
        return;
    }
    let mut c = Criterion::default().configure_from_args();
    rk4_step(&mut c);
    rk4_step_with_contact(&mut c);
    env_step(&mut c);
    batch_step(&mut c);
    batch_step_autoreset(&mut c);
    observe(&mut c);
    c.final_summary();
}
