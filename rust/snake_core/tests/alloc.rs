//! The hot path allocates nothing: `Simulator::step` without a pending switch, `Env::step`
//! with an action that does not switch followed by its observation, an episode's restart, and a
//! single-threaded batch step that restarts envs in drawn scenarios, counted by a global
//! allocator (per thread, so that tests running in parallel do not disturb each other).

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

use snake_core::batch::{Autoreset, BatchEnv, Outcome, ScenarioSource};
use snake_core::env::{Env, EnvConfig, OBS_DIM};
use snake_core::geometry::{Obstacle, Scenario, Shape};
use snake_core::scenarios::{Family, Pcg64};
use snake_core::{ControllerParams, Gait, IntegrationParams, RobotParams, Simulator};

struct Counting;

thread_local! {
    static ALLOCATIONS: Cell<u64> = const { Cell::new(0) };
}

fn count() {
    // try_with: the thread's counter may already be gone while the thread shuts down.
    let _ = ALLOCATIONS.try_with(|c| c.set(c.get() + 1));
}

// SAFETY: every call is forwarded to the system allocator unchanged.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        count();
        unsafe { System.alloc(layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        count();
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        count();
        unsafe { System.realloc(ptr, layout, new_size) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

/// Allocations made by this thread while running `f`.
fn allocations_in(f: impl FnOnce()) -> u64 {
    let before = ALLOCATIONS.with(Cell::get);
    f();
    ALLOCATIONS.with(Cell::get) - before
}

#[test]
fn the_counter_sees_allocations() {
    assert!(allocations_in(|| drop(std::hint::black_box(vec![1u8; 16]))) >= 1);
}

#[test]
fn simulator_steps_do_not_allocate() {
    for n in [4, 5, 10, 40] {
        let robot = RobotParams { n, ..RobotParams::default() };
        let ctrl = ControllerParams { torque_limit: Some(5.0), ..ControllerParams::default() };
        let mut sim =
            Simulator::new(robot, ctrl, IntegrationParams::default(), Gait::default(), 0.4, [0.0, 0.0]).unwrap();
        assert!(sim.pending_switch().is_none());
        let count = allocations_in(|| {
            for _ in 0..1000 {
                sim.step().unwrap_or_else(|e| panic!("n = {n}: {e}"));
            }
        });
        assert_eq!(count, 0, "n = {n}: {count} allocations in 1000 steps");
    }
}

#[test]
fn env_steps_without_a_switch_do_not_allocate() {
    // A corridor with obstacles beside the course, clear of the nominal gait.
    let obstacles = (0..8)
        .map(|i| {
            let side = if i % 2 == 0 { 1.0 } else { -1.0 };
            let center = [side * 2.3, -5.0 + 10.0 * i as f64];
            let shape = if i % 3 == 0 { Shape::Circle { radius: 0.4 } } else { Shape::Rect { width: 0.6, depth: 0.8 } };
            Obstacle { center, shape }
        })
        .collect();
    let scenario = Scenario::new(Some(3.0), obstacles).unwrap();
    let mut env = Env::new(EnvConfig::default(), scenario, 0.0).unwrap();
    let no_switch = [0.0, 0.0, -1.0];
    let mut infos = Vec::with_capacity(20);
    let mut obs = vec![0.0f32; OBS_DIM];
    let count = allocations_in(|| {
        for _ in 0..20 {
            infos.push(env.step(no_switch).unwrap());
            env.observe(&mut obs);
        }
    });
    for info in &infos {
        assert!(!info.switch_requested && !info.contact && !info.numerical_failure, "{info:?}");
    }
    assert!(!infos.iter().any(|i| i.terminated), "the episode should still be running");
    assert_eq!(
        count,
        0,
        "{count} allocations in 20 observed env steps ({} RK4 steps)",
        20 * EnvConfig::default().decision_steps
    );
}

#[test]
fn episode_restarts_do_not_allocate() {
    // An episode restart reuses the env's buffers, its follow to the steady shape included.
    let obstacles = vec![Obstacle { center: [0.4, 7.0], shape: Shape::Circle { radius: 0.5 } }];
    let mut env = Env::new(EnvConfig::default(), Scenario::new(Some(4.0), obstacles).unwrap(), 0.0).unwrap();
    let count = allocations_in(|| {
        for k in 0..20 {
            env.reset(None, 0.37 * k as f64).unwrap();
        }
    });
    assert_eq!(count, 0, "{count} allocations in 20 restarts");
}

#[test]
fn batch_steps_with_drawn_restarts_do_not_allocate() {
    // One thread (a multi-threaded step allocates its job slots), episodes truncated after 3 steps:
    // every fourth step restarts each env in a newly drawn scenario, its storage reused once a
    // slalom (the most obstacles) has been drawn into each of its buffers.
    let count = 4;
    let envs = (0..count)
        .map(|i| {
            let obstacles = vec![Obstacle { center: [0.4, 7.0 + i as f64], shape: Shape::Circle { radius: 0.5 } }];
            Env::new(EnvConfig::default(), Scenario::new(None, obstacles).unwrap(), 0.0).unwrap()
        })
        .collect();
    let mut batch = BatchEnv::new(envs, 1).unwrap();
    for i in 0..count {
        let rng = Pcg64::from_numpy_state(i as u128 + 11, 2 * i as u128 + 1, false, 0);
        batch.set_source(i, ScenarioSource { family: Family::Mixed, rng });
    }
    let actions = vec![[0.0, 0.0, -1.0]; count];
    let (mut obs, mut final_obs) = (vec![0.0f32; count * OBS_DIM], vec![0.0f32; count * OBS_DIM]);
    let mut outcomes = vec![Outcome::default(); count];
    let mut restarts = 0;
    let mut run = |steps: usize, restarts: &mut usize| {
        for _ in 0..steps {
            batch
                .step_autoreset(&actions, Autoreset::NextStep, Some(3), &mut obs, &mut final_obs, &mut outcomes)
                .unwrap();
            *restarts += outcomes.iter().filter(|o| o.restarted).count();
        }
    };
    run(200, &mut restarts);
    restarts = 0;
    let allocations = allocations_in(|| run(200, &mut restarts));
    assert!(restarts >= 150, "{restarts} restarts");
    assert_eq!(allocations, 0, "{allocations} allocations in 200 batch steps with {restarts} restarts");
}
