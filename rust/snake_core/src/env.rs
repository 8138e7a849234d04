//! The step of SnakeAvoid-v0: one decision of the agent followed by many RK4 steps of the
//! controlled robot, with contact checked twice per integration step.
//!
//! The agent never outputs torques. Each decision picks the post-switch gait (w, L) and whether
//! and where within the next interval to switch; the switch always keeps theta_d continuous
//! (paper eq. 12, corrected), and one that is infeasible where asked (|theta_sw| > w_b) is
//! deferred to the first feasible point. The observation layout, ranges and reward terms are
//! documented once here and re-exported to Python (`obs_names`, `OBS_*`).

use std::sync::Arc;

use crate::bounds::Bounds;
use crate::error::{check_count, check_range, SimError, SimResult};
use crate::geometry::{clearance, nearest, Clearance, Obstacle, Scenario, Shape, Target};
use crate::lanes;
use crate::params::{ControllerParams, Gait, IntegrationParams, ModelError, RobotParams};
use crate::scenarios::{Pcg64, RawDraws};
use crate::sim::{Infeasible, Simulator};
use crate::steady::SteadyGait;
use crate::trace::{SeriesGait, SwitchRule};

/// Clearances beyond this are reported as this, m.
pub const CLEARANCE_HORIZON: f64 = 5.0;
/// Relative positions are clipped to +-this, m.
pub const RANGE: f64 = 20.0;
/// Lateral offsets are clipped to +-this, m.
pub const LATERAL: f64 = 10.0;
/// Obstacles described in SnakeAvoid-v0's observation (the default `obstacle_slots`). Three: the
/// body (10 links of 2l = 1 m) spans ~8.6 m along the course, so in a slalom (obstacles 4.5-6.5 m
/// apart) the tail is still beside the first obstacle when the head needs to see the third.
pub const OBSTACLE_SLOTS: usize = 3;
/// The most obstacle slots an observation can have.
pub const MAX_OBSTACLE_SLOTS: usize = 8;
/// Entries per obstacle slot.
pub const SLOT_LEN: usize = 10;
/// Entries before the obstacle slots.
pub const BASE_LEN: usize = 11;
/// Length of SnakeAvoid-v0's observation vector (the default config's).
pub const OBS_DIM: usize = BASE_LEN + OBSTACLE_SLOTS * SLOT_LEN;
/// The longest observation vector.
const MAX_OBS_DIM: usize = BASE_LEN + MAX_OBSTACLE_SLOTS * SLOT_LEN;

/// One observation entry: (name, low, high, unit).
type Field = (&'static str, f64, f64, &'static str);

/// The entries before the obstacle slots.
const BASE_FIELDS: [Field; BASE_LEN] = [
    ("sin_phase", -1.0, 1.0, "1"),
    ("cos_phase", -1.0, 1.0, "1"),
    ("w", 0.0, Gait::W_MAX, "rad"),
    ("L", 0.0, 50.0, "m"),
    ("axis_offset", -LATERAL, LATERAL, "m"),
    ("nominal_axis_offset", -LATERAL, LATERAL, "m"),
    ("head_x", -LATERAL, LATERAL, "m"),
    ("clearance", -1.0, CLEARANCE_HORIZON, "m"),
    ("left_wall_gap", -1.0, CLEARANCE_HORIZON, "m"),
    ("right_wall_gap", -1.0, CLEARANCE_HORIZON, "m"),
    ("switch_pending", 0.0, 1.0, "1"),
];

/// The entries of one obstacle slot.
const SLOT_FIELDS: [Field; SLOT_LEN] = [
    ("present", 0.0, 1.0, "1"),
    ("dx_head", -RANGE, RANGE, "m"),
    ("dy_head", -RANGE, RANGE, "m"),
    ("dy_tail", -RANGE, RANGE, "m"),
    ("half_width", 0.0, 5.0, "m"),
    ("half_depth", 0.0, 5.0, "m"),
    ("is_circle", 0.0, 1.0, "1"),
    ("trace_dx_near", -LATERAL, LATERAL, "m"),
    ("trace_dx_mid", -LATERAL, LATERAL, "m"),
    ("trace_dx_far", -LATERAL, LATERAL, "m"),
];

/// The base entries that `observation_noise` perturbs (docs/model.md §3, "Model error"): the
/// measured lengths (axis offsets, head x, clearance, wall gaps); sin and cos of the phase through
/// an error of the head's arc length eta_1. The gait in force (w, L) is the controller's own
/// setting and the pending flag a fact: both exact.
const NOISY_BASE: [bool; BASE_LEN] = [true, true, false, false, true, true, true, true, true, true, false];
/// The entries of a present slot that `observation_noise` perturbs: its lengths (relative
/// position, size, where the trace passes it), not the flags (present, is_circle).
const NOISY_SLOT: [bool; SLOT_LEN] = [false, true, true, true, true, true, false, true, true, true];

/// The noise generator of an env that was never seeded (`Env::seed_noise`): numpy's
/// `PCG64(SeedSequence(0, spawn_key=(NOISE_SPAWN_KEY,)))`, the stream that Python's envs derive
/// from seed 0 (`snake_avoid.env.noise_state`).
pub const DEFAULT_NOISE_STATE: (u128, u128) =
    (0xd395_70aa_3857_ba54_2d5b_d1e1_8a45_c9e6, 0xcc05_9b14_fd05_a11b_714a_952b_e0f7_2f8d);
/// The spawn key that sets the noise generator's stream apart from the scenarios' (b"noise").
pub const NOISE_SPAWN_KEY: u64 = 0x6E_6F69_7365;

fn field(i: usize) -> &'static Field {
    if i < BASE_LEN {
        &BASE_FIELDS[i]
    } else {
        &SLOT_FIELDS[(i - BASE_LEN) % SLOT_LEN]
    }
}

/// (name, low, high, unit) of every entry of an observation with `slots` obstacle slots, in order.
pub fn observation_layout(slots: usize) -> Vec<(String, f64, f64, &'static str)> {
    (0..BASE_LEN + slots * SLOT_LEN)
        .map(|i| {
            let (name, lo, hi, unit) = *field(i);
            let name = if i < BASE_LEN {
                name.to_string()
            } else {
                format!("obstacle{}_{}", (i - BASE_LEN) / SLOT_LEN + 1, name)
            };
            (name, lo, hi, unit)
        })
        .collect()
}

/// Weights of the reward terms (all >= 0; each term's sign is fixed).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RewardWeights {
    /// Per metre of the head's progress along +y. Default 1.
    pub progress: f64,
    /// Per env step with any contact of a link with an obstacle or wall. Default 10.
    pub contact: f64,
    /// Per metre of trace travelled, per metre of the trace axis' offset from the course line.
    /// Default 0.2.
    pub axis: f64,
    /// Per metre of extra path beyond the nominal gait's for the same progress. Default 2.
    pub path: f64,
    /// Per joule of joint work |u . phidot| dt. Default 0.
    pub energy: f64,
    /// Once, when the whole body has passed the last obstacle. Default 10.
    pub success: f64,
    /// Per env step, per metre by which the step's smallest clearance falls short of
    /// `clearance_margin` (a near-miss penalty, shaping for training). Default 0.
    pub clearance: f64,
    /// Clearance below which `clearance` applies, m. Default 0.3.
    pub clearance_margin: f64,
    /// Per metre by which the episode's largest |axis offset| grows (the peak detour, charged
    /// when it happens). Default 0.
    pub axis_peak: f64,
    /// Once, in the step that ends the episode with a numerical failure. Default 10.
    pub failure: f64,
}

impl Default for RewardWeights {
    fn default() -> Self {
        Self {
            progress: 1.0,
            contact: 10.0,
            axis: 0.2,
            path: 2.0,
            energy: 0.0,
            success: 10.0,
            clearance: 0.0,
            clearance_margin: 0.3,
            axis_peak: 0.0,
            failure: 10.0,
        }
    }
}

/// Everything fixed for the life of an environment.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EnvConfig {
    pub robot: RobotParams,
    pub ctrl: ControllerParams,
    pub integ: IntegrationParams,
    /// The gait the robot starts in and returns to. Default w = pi/4, L = 2.5 m (paper Fig. 6b).
    pub nominal: Gait,
    /// RK4 steps per env step. Default 10 (0.5 s at the env's dt = 50 ms).
    pub decision_steps: u32,
    /// Range of the post-switch amplitude w, rad. Default [0.35, 1.1].
    pub w_range: [f64; 2],
    /// Range of the post-switch quarter-cycle length L, m. Default [1.0, 4.0].
    pub l_range: [f64; 2],
    pub weights: RewardWeights,
    /// End the episode at the first contact. Default true.
    pub terminate_on_contact: bool,
    /// Obstacles the observation describes (its slots), in [1, MAX_OBSTACLE_SLOTS]. Default 3
    /// (SnakeAvoid-v0); SnakeAvoid-v1 has 6.
    pub obstacle_slots: usize,
    /// How far ahead of the head an obstacle's near edge may lie to be shown, m; None: no limit
    /// (SnakeAvoid-v0). Default None; SnakeAvoid-v1 has 6 m.
    pub look_ahead: Option<f64>,
    /// The controller's model of the plant (`controller_mass_scale`,
    /// `controller_friction_scale`). Default exact.
    pub model_error: ModelError,
    /// Standard deviation of the zero-mean Gaussian noise on the observation's measured entries
    /// (see `NOISY_BASE`, `NOISY_SLOT`), m, in [0, 1]: every length gets its own draw, the phase
    /// k times an arc-length error; drawn anew at every reset and step from the env's noise
    /// generator. Default 0 (no noise, no draws).
    pub observation_noise: f64,
}

impl Default for EnvConfig {
    fn default() -> Self {
        Self {
            robot: RobotParams::default(),
            ctrl: ControllerParams { speed: 1.0, torque_limit: Some(10.0), ..ControllerParams::default() },
            // The gait is smooth: through switches, RK4 bodies at 50 ms agree with fine steps to
            // ~1e-6 m (1e-5 m in a sharp switch's transient). Contact is checked twice per step,
            // every 2.5 cm of travel, which can miss only a graze shallower than h^2 / (8 R) ~ 1 mm
            // past a capsule end (R = half_width).
            integ: IntegrationParams { dt: 5e-2 },
            nominal: Gait::default(),
            decision_steps: 10,
            w_range: [0.35, 1.1],
            l_range: [1.0, 4.0],
            weights: RewardWeights::default(),
            terminate_on_contact: true,
            obstacle_slots: OBSTACLE_SLOTS,
            look_ahead: None,
            model_error: ModelError::EXACT,
            observation_noise: 0.0,
        }
    }
}

impl EnvConfig {
    /// Allowed RK4 steps per env step, `decision_steps`.
    pub const DECISION_STEPS: [u32; 2] = [1, 100_000];
    /// Allowed `obstacle_slots`.
    pub const OBSTACLE_SLOTS: [usize; 2] = [1, MAX_OBSTACLE_SLOTS];
    /// Allowed `look_ahead`, m.
    pub const LOOK_AHEAD: [f64; 2] = [0.0, 1e3];
    /// Allowed `observation_noise`, m.
    pub const OBSERVATION_NOISE: [f64; 2] = [0.0, 1.0];

    /// Length of the observation vector.
    pub fn obs_dim(&self) -> usize {
        BASE_LEN + self.obstacle_slots * SLOT_LEN
    }

    pub fn validate(&self) -> SimResult<()> {
        self.robot.validate()?;
        self.ctrl.validate()?;
        self.integ.validate()?;
        check_range("nominal_w", self.nominal.w, 1e-3, Gait::W_MAX)?;
        check_range("nominal_L", self.nominal.quarter_length, Gait::L_MIN, Gait::L_MAX)?;
        check_count("decision_steps", self.decision_steps, Self::DECISION_STEPS)?;
        check_count("obstacle_slots", self.obstacle_slots, Self::OBSTACLE_SLOTS)?;
        if let Some(ahead) = self.look_ahead {
            check_range("look_ahead", ahead, Self::LOOK_AHEAD[0], Self::LOOK_AHEAD[1])?;
        }
        check_range("w_min", self.w_range[0], 0.05, Gait::W_MAX)?;
        check_range("w_max", self.w_range[1], self.w_range[0], Gait::W_MAX)?;
        check_range("L_min", self.l_range[0], Gait::L_MIN, 50.0)?;
        check_range("L_max", self.l_range[1], self.l_range[0], 50.0)?;
        let w = &self.weights;
        for (name, v) in [
            ("reward_progress_weight", w.progress),
            ("reward_contact_weight", w.contact),
            ("reward_axis_weight", w.axis),
            ("reward_path_weight", w.path),
            ("reward_energy_weight", w.energy),
            ("reward_success_weight", w.success),
            ("reward_clearance_weight", w.clearance),
            ("reward_axis_peak_weight", w.axis_peak),
            ("reward_failure_weight", w.failure),
        ] {
            check_range(name, v, 0.0, 1e6)?;
        }
        check_range("clearance_margin", w.clearance_margin, 0.0, CLEARANCE_HORIZON)?;
        self.model_error.validate()?;
        let [lo, hi] = Self::OBSERVATION_NOISE;
        check_range("observation_noise", self.observation_noise, lo, hi)?;
        Ok(())
    }

    /// Simulated seconds per env step.
    pub fn step_duration(&self) -> f64 {
        self.decision_steps as f64 * self.integ.dt
    }

    /// [r_min, r_max], the range of every step's reward (docs/model.md §9), from the divergence
    /// bounds of the robot and controller: the head speed S, the joint power P, the lateral
    /// bound X = [`Bounds::LATERAL`], over a step of T = `step_duration` s. A step moves the head
    /// and eta_1 at most S T, and no body point lies deeper than
    /// D = X + S dt + (2n + 1) l + half_width inside a wall or an obstacle, so with the weights w:
    ///
    /// r_max = (w_progress + w_axis X + w_path) S T + w_success, and
    /// r_min = -(w_progress + w_axis X + w_path) S T - w_contact - w_energy P T
    ///         - w_clearance (clearance_margin + D) - w_axis_peak X - w_failure,
    ///
    /// each widened by 1e-9 of itself for round-off. Finite for every valid config.
    pub fn reward_range(&self) -> [f64; 2] {
        let b = Bounds::with_model_error(&self.robot, &self.ctrl, &self.model_error);
        let (x, travel) = (Bounds::LATERAL, b.speed * self.step_duration());
        let w = &self.weights;
        let r = &self.robot;
        let depth = x + b.speed * self.integ.dt + (2 * r.n + 1) as f64 * r.l + r.half_width;
        let moving = (w.progress + w.axis * x + w.path) * travel;
        let r_max = moving + w.success;
        let r_min = -moving
            - w.contact
            - w.energy * b.power * self.step_duration()
            - w.clearance * (w.clearance_margin + depth)
            - w.axis_peak * x
            - w.failure;
        [r_min * (1.0 + 1e-9), r_max * (1.0 + 1e-9)]
    }

    /// Map a normalised action in [-1, 1]^3 (clipped) to (gait, switch fraction or None).
    pub fn decode_action(&self, action: [f64; 3]) -> (Gait, Option<f64>) {
        let a = action.map(|x| x.clamp(-1.0, 1.0));
        let lerp = |r: [f64; 2], x: f64| r[0] + 0.5 * (x + 1.0) * (r[1] - r[0]);
        let gait = Gait { w: lerp(self.w_range, a[0]), quarter_length: lerp(self.l_range, a[1]) };
        (gait, (a[2] > 0.0).then_some(a[2]))
    }

    /// The action that switches to `gait` at fraction `at` of the interval (None: no switch).
    pub fn encode_action(&self, gait: Gait, at: Option<f64>) -> [f64; 3] {
        let inv = |r: [f64; 2], x: f64| if r[1] > r[0] { 2.0 * (x - r[0]) / (r[1] - r[0]) - 1.0 } else { 0.0 };
        [inv(self.w_range, gait.w), inv(self.l_range, gait.quarter_length), at.map_or(-1.0, |f| f.max(1e-6))]
    }
}

/// Reward terms and events of one env step.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct StepInfo {
    pub reward_progress: f64,
    pub reward_contact: f64,
    pub reward_axis: f64,
    pub reward_path: f64,
    pub reward_energy: f64,
    pub reward_success: f64,
    pub reward_clearance: f64,
    pub reward_axis_peak: f64,
    pub reward_failure: f64,
    /// Any contact during the step; split by kind.
    pub contact: bool,
    pub obstacle_contact: bool,
    pub wall_contact: bool,
    /// Smallest clearance during the step, m.
    pub min_clearance: f64,
    /// A switch was requested this step / was deferred to a feasible point.
    pub switch_requested: bool,
    pub switch_deferred: bool,
    pub is_success: bool,
    pub numerical_failure: bool,
    pub terminated: bool,
    /// A joint torque was clipped to the torque limit in some RK4 step of this step.
    pub torque_saturated: bool,
}

impl StepInfo {
    pub fn reward(&self) -> f64 {
        self.reward_progress
            + self.reward_contact
            + self.reward_axis
            + self.reward_path
            + self.reward_energy
            + self.reward_success
            + self.reward_clearance
            + self.reward_axis_peak
            + self.reward_failure
    }
}

/// Totals of the episode so far.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct EpisodeStats {
    pub steps: u64,
    /// The episode's return: the sum of its steps' rewards, in step order.
    pub reward: f64,
    pub switches: u64,
    pub contact_steps: u64,
    /// Smallest clearance of the episode, m.
    pub min_clearance: f64,
    /// Joint work sum |u phidot| dt, J.
    pub energy: f64,
    /// Largest |axis offset| of the trace, m.
    pub max_axis_offset: f64,
    /// Integral of |axis offset| over trace length, m^2.
    pub axis_offset_integral: f64,
    /// Extra path beyond the nominal gait's, m.
    pub extra_path: f64,
    /// Head progress along +y, m.
    pub progress: f64,
    pub success: bool,
    pub numerical_failure: bool,
    pub error: Option<SimError>,
    /// RK4 steps integrated, and those in which a joint torque was clipped to the torque limit
    /// (at any of their stages).
    pub integration_steps: u64,
    pub saturated_steps: u64,
}

impl EpisodeStats {
    /// The fraction of the episode's RK4 steps in which a joint torque was at the torque limit
    /// (0 before the first).
    pub fn torque_saturation(&self) -> f64 {
        if self.integration_steps == 0 {
            0.0
        } else {
            self.saturated_steps as f64 / self.integration_steps as f64
        }
    }
}

/// The episode totals a step reports, read when the step ends (before any restart).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct EpisodeTotals {
    pub steps: u64,
    /// The episode's return so far.
    pub reward: f64,
    pub switches: u64,
    pub energy: f64,
    pub min_clearance: f64,
    pub axis_offset: f64,
    pub extra_path: f64,
    /// [`EpisodeStats::torque_saturation`].
    pub torque_saturation: f64,
}

/// One environment: a scenario and the robot in it.
#[derive(Debug, Clone)]
pub struct Env {
    cfg: EnvConfig,
    scenario: Scenario,
    sim: Simulator,
    /// Steady shapes of the nominal gait, from which every episode starts; shared with the
    /// env's copies and siblings (`Env::sibling`).
    steady: Arc<SteadyGait>,
    points: Vec<[f64; 2]>,
    /// The nominal gait with its Bessel series (J_0(w0): forward progress per metre of trace).
    nominal: SeriesGait,
    /// Extra path per metre of trace for the gait in force: max(0, 1 - J0(w)/J0(w0)).
    path_rate: f64,
    last_clearance: Clearance,
    stats: EpisodeStats,
    done: bool,
    /// The observation's obstacles, updated at the end of every step and reset.
    upcoming: Upcoming,
    /// The observation noise's generator (`Env::seed_noise`), continued across episodes.
    noise_rng: Pcg64,
    /// The noise of the current observation, drawn at every reset and step when
    /// `observation_noise` > 0 (so that observing twice shows the same observation).
    noise: [f64; MAX_OBS_DIM],
}

/// The obstacles of the observation's slots, and where the trace passes them. The trace's
/// positions (nine Newton solves, most of an observation's cost) are kept while the trace and
/// the slot's obstacle stay the same.
#[derive(Debug, Clone, Copy, Default)]
struct Upcoming {
    /// Indices into the scenario's obstacles of the first `count` slots.
    obstacles: [usize; MAX_OBSTACLE_SLOTS],
    count: usize,
    /// Per slot, the trace's x minus the obstacle's at the obstacle's near edge, centre and far
    /// edge in y.
    trace_dx: [[f64; 3]; MAX_OBSTACLE_SLOTS],
    /// Revision of the trace that `trace_dx` is of (None: none yet in this episode).
    revision: Option<u64>,
}

impl Env {
    /// A new environment in `scenario`, with the head at y = 0 on the course line's trace axis and
    /// gait phase `phase` at the head.
    pub fn new(cfg: EnvConfig, scenario: Scenario, phase: f64) -> SimResult<Self> {
        cfg.validate()?;
        Self::with_steady(cfg, Arc::new(SteadyGait::new(cfg.robot, cfg.nominal)?), scenario, phase)
    }

    /// A new environment with this one's configuration, as `Env::new` would build it, that shares
    /// this one's steady shapes (their lead-in is most of `Env::new`'s cost: ~1.5 ms at n = 10).
    pub fn sibling(&self, scenario: Scenario, phase: f64) -> SimResult<Self> {
        Self::with_steady(self.cfg, Arc::clone(&self.steady), scenario, phase)
    }

    /// `steady` is that of `cfg.robot` and `cfg.nominal`, and `cfg` is valid.
    fn with_steady(cfg: EnvConfig, steady: Arc<SteadyGait>, scenario: Scenario, phase: f64) -> SimResult<Self> {
        debug_assert!(*steady.robot() == cfg.robot && steady.gait() == cfg.nominal);
        let sim = start(&steady, &cfg, phase)?;
        let mut env = Self {
            steady,
            points: vec![[0.0; 2]; cfg.robot.n + 1],
            nominal: SeriesGait::new(cfg.nominal),
            path_rate: 0.0,
            cfg,
            scenario,
            sim,
            last_clearance: Clearance { min: CLEARANCE_HORIZON, obstacle_contact: false, wall_contact: false },
            stats: EpisodeStats::default(),
            done: false,
            upcoming: Upcoming::default(),
            noise_rng: Pcg64::from_numpy_state(DEFAULT_NOISE_STATE.0, DEFAULT_NOISE_STATE.1, false, 0),
            noise: [0.0; MAX_OBS_DIM],
        };
        env.begin_episode();
        Ok(env)
    }

    /// Start a new episode (optionally in a new scenario). On error nothing changes.
    pub fn reset(&mut self, scenario: Option<Scenario>, phase: f64) -> SimResult<()> {
        self.restart_robot(phase)?;
        if let Some(s) = scenario {
            self.scenario = s;
        }
        self.begin_episode();
        Ok(())
    }

    /// `reset` in the scenario `Scenario::new(corridor_half_width, obstacles)`, built in this
    /// env's storage (no allocation once it has held as many obstacles). On error nothing changes.
    pub fn reset_into(
        &mut self,
        corridor_half_width: Option<f64>,
        obstacles: &[Obstacle],
        phase: f64,
    ) -> SimResult<()> {
        Scenario::check(corridor_half_width, obstacles)?;
        self.restart_robot(phase)?;
        self.scenario.assign_checked(corridor_half_width, obstacles);
        self.begin_episode();
        Ok(())
    }

    /// The robot at the start of an episode with gait phase `phase`. On error nothing changes.
    fn restart_robot(&mut self, phase: f64) -> SimResult<()> {
        self.sim.restart(&self.steady, self.cfg.ctrl, self.cfg.integ, phase, [0.0, 0.0])?;
        center_on_course(&mut self.sim);
        Ok(())
    }

    /// Zero the episode's state for the robot just placed at its start.
    fn begin_episode(&mut self) {
        self.path_rate = 0.0;
        self.done = false;
        self.sim.body_points_into(&mut self.points);
        self.last_clearance = self.measure(CLEARANCE_HORIZON);
        self.stats = EpisodeStats { min_clearance: self.last_clearance.min, ..EpisodeStats::default() };
        // The scenario may be new: its obstacles' indices say nothing of the last episode's.
        self.upcoming = Upcoming::default();
        self.update_upcoming();
        self.draw_noise();
    }

    /// The observation noise's generator, as it stands.
    pub fn noise_rng(&self) -> &Pcg64 {
        &self.noise_rng
    }

    /// Draw the observation noise from `rng` from now on (the current observation keeps its
    /// noise; the next reset or step draws from `rng`).
    pub fn seed_noise(&mut self, rng: Pcg64) {
        self.noise_rng = rng;
    }

    /// The next observation's noise: `observation_noise` times standard normal draws, one per
    /// entry (used or not), by Marsaglia's polar method. Nothing is drawn without noise.
    fn draw_noise(&mut self) {
        let sigma = self.cfg.observation_noise;
        if sigma == 0.0 {
            return;
        }
        let rng = &mut self.noise_rng;
        for pair in self.noise[..self.cfg.obs_dim()].chunks_mut(2) {
            let (x, y, s) = loop {
                let (x, y) = (2.0 * rng.next_double() - 1.0, 2.0 * rng.next_double() - 1.0);
                let s = x * x + y * y;
                if s < 1.0 && s > 0.0 {
                    break (x, y, s);
                }
            };
            let f = sigma * (-2.0 * s.ln() / s).sqrt();
            pair[0] = f * x;
            if let Some(second) = pair.get_mut(1) {
                *second = f * y;
            }
        }
    }

    /// Bring `upcoming` up to date with the body at `self.points` and the trace: the first
    /// `obstacle_slots` obstacles (in the scenario's order, by y) whose far side the tail has not
    /// passed and whose near side lies at most `look_ahead` ahead of the head. Those beyond the
    /// slots, the farthest along the course, are left out until slots free up.
    fn update_upcoming(&mut self) {
        let r = self.cfg.robot.half_width;
        let tail_y = self.tail_y();
        let trace = self.sim.trace();
        let old = self.upcoming;
        let same_trace = old.revision == Some(trace.revision());
        // The slot of the old ones that held obstacle i, if its positions still hold.
        let kept = |i: usize| old.obstacles[..old.count].iter().position(|&j| j == i).filter(|_| same_trace);
        let mut new = Upcoming { revision: Some(trace.revision()), ..Upcoming::default() };
        let horizon = self.cfg.look_ahead.map_or(f64::INFINITY, |ahead| self.sim.head()[1] + ahead);
        let upcoming = self.scenario.obstacles.iter().enumerate().filter(|(_, ob)| ob.far_y() + r >= tail_y);
        let in_sight = upcoming.filter(|(_, ob)| ob.center[1] - ob.half_extents()[1] <= horizon);
        for (slot, (i, ob)) in in_sight.take(self.cfg.obstacle_slots).enumerate() {
            new.obstacles[slot] = i;
            new.trace_dx[slot] = match kept(i) {
                Some(k) => old.trace_dx[k],
                None => {
                    let hd = ob.half_extents()[1];
                    [ob.center[1] - hd, ob.center[1], ob.center[1] + hd].map(|y| trace.x_at_y(y) - ob.center[0])
                }
            };
            new.count = slot + 1;
        }
        self.upcoming = new;
    }

    pub fn config(&self) -> &EnvConfig {
        &self.cfg
    }
    pub fn scenario(&self) -> &Scenario {
        &self.scenario
    }
    pub fn sim(&self) -> &Simulator {
        &self.sim
    }
    pub fn stats(&self) -> &EpisodeStats {
        &self.stats
    }
    pub fn body_points(&self) -> &[[f64; 2]] {
        &self.points
    }
    pub fn clearance(&self) -> Clearance {
        self.last_clearance
    }
    pub fn is_done(&self) -> bool {
        self.done
    }

    /// The clearance of the body at `self.points`, exact up to `horizon` (at most
    /// `CLEARANCE_HORIZON`): min(horizon, clearance) and the contact flags.
    #[inline(always)] // into the step's AVX2 build
    fn measure(&self, horizon: f64) -> Clearance {
        clearance(&self.points, self.cfg.robot.half_width, &self.scenario, horizon)
    }

    /// The y the tail must pass for success: the far edge of the last obstacle.
    pub fn finish_line(&self) -> f64 {
        self.scenario.obstacles.iter().map(Obstacle::far_y).fold(f64::NEG_INFINITY, f64::max)
            + self.cfg.robot.half_width
    }

    /// y of the rearmost body point, m.
    /// The obstacle or wall nearest to the body, the link nearest to it (0: the head link) and
    /// their gap (see [`crate::geometry::nearest`]): where a failed episode ran into something.
    pub fn nearest_contact(&self) -> Option<(Target, usize, f64)> {
        nearest(&self.points, self.cfg.robot.half_width, &self.scenario)
    }

    pub fn tail_y(&self) -> f64 {
        self.points.iter().map(|p| p[1]).fold(f64::INFINITY, f64::min)
    }

    /// The totals a step's info reports (see [`EpisodeTotals`]).
    pub fn totals(&self) -> EpisodeTotals {
        let s = &self.stats;
        EpisodeTotals {
            steps: s.steps,
            reward: s.reward,
            switches: s.switches,
            energy: s.energy,
            min_clearance: s.min_clearance,
            axis_offset: self.axis_offset(),
            extra_path: s.extra_path,
            torque_saturation: s.torque_saturation(),
        }
    }

    /// Offset of the current trace's axis from the course line x = 0, m.
    pub fn axis_offset(&self) -> f64 {
        self.sim.trace().last().axis_x
    }

    /// One decision: apply `action`, then integrate `decision_steps` RK4 steps.
    ///
    /// On CPUs with AVX2 and FMA it runs compiled for them, with the contact checks inlined:
    /// wider vectors, bit for bit the same results (Rust never fuses a * b + c on its own; the
    /// integrator's own fused build is chosen inside `Simulator::step` either way).
    pub fn step(&mut self, action: [f64; 3]) -> SimResult<StepInfo> {
        #[cfg(target_arch = "x86_64")]
        {
            if lanes::has_avx2_fma() {
                // SAFETY: the CPU supports AVX2 and FMA, checked just above.
                return unsafe { self.step_avx2_fma(action) };
            }
        }
        self.step_body(action)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn step_avx2_fma(&mut self, action: [f64; 3]) -> SimResult<StepInfo> {
        self.step_body(action)
    }

    /// The step's body: the action checked, then applied, integrated and scored.
    #[inline(always)]
    fn step_body(&mut self, action: [f64; 3]) -> SimResult<StepInfo> {
        if action.iter().any(|a| !a.is_finite()) {
            return Err(SimError::InvalidParam {
                name: "action",
                value: format!("{action:?}"),
                allowed: "finite values (clipped to [-1, 1])".into(),
            });
        }
        let mut info = StepInfo { min_clearance: self.last_clearance.min, ..StepInfo::default() };
        if self.done {
            info.terminated = true;
            return Ok(info);
        }
        // A valid action never fails the call: a switch the diverging state cannot take (or any
        // other failure of the state) ends the episode as a numerical failure, as in integrate.
        let applied = self.apply_action(action, &mut info);
        let start = (self.sim.head()[1], self.sim.work()[1], self.stats.max_axis_offset);
        match applied {
            Ok(()) => self.integrate(&mut info),
            Err(e) => self.fail(e, &mut info),
        }
        // The observation's clearance, in full, of the body where the step ended.
        self.last_clearance = self.measure(CLEARANCE_HORIZON);
        self.update_upcoming();
        self.score(start, &mut info);
        self.draw_noise();
        Ok(info)
    }

    /// The step's action: decode it and, if it asks for a switch to a gait other than the one in
    /// force, request that switch (continuous, deferred to a feasible point if need be).
    #[inline(always)] // into the step's AVX2 build
    fn apply_action(&mut self, action: [f64; 3], info: &mut StepInfo) -> SimResult<()> {
        let (gait, at) = self.cfg.decode_action(action);
        if let Some(fraction) = at {
            let current = self.sim.gait().gait();
            let same = (current.w - gait.w).abs() < 1e-9 && (current.quarter_length - gait.quarter_length).abs() < 1e-9;
            if !same {
                let at_eta = self.sim.eta() + fraction * self.cfg.ctrl.speed * self.cfg.step_duration();
                let scheduled = self.sim.request_switch(gait, at_eta, SwitchRule::Continuous, Infeasible::Defer)?;
                info.switch_requested = true;
                info.switch_deferred = scheduled.eta > at_eta + 1e-12;
            }
        }
        Ok(())
    }

    /// The step's `decision_steps` RK4 steps, each with its trace accounting (axis offset, extra
    /// path, switches) and its two contact samples; stops early at a numerical failure or, if
    /// the episode ends at contact, at a contact.
    #[inline(always)] // into the step's AVX2 build
    fn integrate(&mut self, info: &mut StepInfo) {
        let w = self.cfg.weights;
        let mut segments = self.sim.trace().segments().len();
        for _ in 0..self.cfg.decision_steps {
            let eta0 = self.sim.eta();
            if let Err(e) = self.sim.step() {
                self.fail(e, info);
                break;
            }
            self.stats.integration_steps += 1;
            if self.sim.saturated() {
                self.stats.saturated_steps += 1;
                info.torque_saturated = true;
            }
            let d_eta = self.sim.eta() - eta0;
            let offset = self.axis_offset().abs();
            self.stats.axis_offset_integral += offset * d_eta;
            self.stats.max_axis_offset = self.stats.max_axis_offset.max(offset);
            info.reward_axis -= w.axis * offset * d_eta;
            let extra = self.path_rate * d_eta;
            self.stats.extra_path += extra;
            info.reward_path -= w.path * extra;
            if self.sim.trace().segments().len() != segments {
                segments = self.sim.trace().segments().len();
                self.stats.switches += 1;
                let j0 = self.sim.trace().last().bessel_j0();
                self.path_rate = (1.0 - j0 / self.nominal.j0()).max(0.0);
            }
            // Contact is sampled twice per RK4 step: halfway (dense output) and at its end. An
            // episode that ends at a contact counts no sample after the first one in contact. A
            // sample matters only where it falls below the step's smallest clearance so far, so
            // it is measured up to that (the bounds in `clearance` then skip more links).
            self.sim.midstep_body_points_into(&mut self.points);
            let halfway = self.measure(info.min_clearance);
            self.sim.body_points_into(&mut self.points);
            let end = self.measure(info.min_clearance.min(halfway.min));
            let stop = self.cfg.terminate_on_contact;
            let samples = if stop && halfway.contact() { &[halfway][..] } else { &[halfway, end][..] };
            for c in samples {
                info.min_clearance = info.min_clearance.min(c.min);
                info.obstacle_contact |= c.obstacle_contact;
                info.wall_contact |= c.wall_contact;
            }
            if stop && (halfway.contact() || end.contact()) {
                break;
            }
        }
    }

    /// End the episode at the numerical failure `e`: the state is the last good one (a failed
    /// simulator step or switch changes nothing), and `score` charges the failure penalty.
    #[cold]
    fn fail(&mut self, e: SimError, info: &mut StepInfo) {
        info.numerical_failure = true;
        self.stats.numerical_failure = true;
        self.stats.error = Some(e);
    }

    /// The step's rewards, success and termination, and the episode's totals, from where the
    /// step started (`start`: the head's y, the joint work and the episode's largest axis offset
    /// then) and what the integration recorded in `info`.
    #[inline(always)] // into the step's AVX2 build
    fn score(&mut self, start: (f64, f64, f64), info: &mut StepInfo) {
        let (y0, work0, peak0) = start;
        let w = self.cfg.weights;
        info.contact = info.obstacle_contact || info.wall_contact;
        let progress = self.sim.head()[1] - y0;
        let work = self.sim.work()[1] - work0;
        info.reward_progress = w.progress * progress;
        info.reward_energy = -w.energy * work;
        info.reward_clearance = -w.clearance * (w.clearance_margin - info.min_clearance).max(0.0);
        info.reward_axis_peak = -w.axis_peak * (self.stats.max_axis_offset - peak0);
        if info.contact {
            info.reward_contact = -w.contact;
            self.stats.contact_steps += 1;
        }
        if info.numerical_failure {
            info.reward_failure = -w.failure;
        }
        info.is_success = !info.contact && !info.numerical_failure && self.tail_y() > self.finish_line();
        if info.is_success {
            info.reward_success = w.success;
        }
        info.terminated = info.is_success || info.numerical_failure || (info.contact && self.cfg.terminate_on_contact);
        let s = &mut self.stats;
        s.steps += 1;
        s.reward += info.reward();
        s.progress += progress;
        s.energy += work;
        s.min_clearance = s.min_clearance.min(info.min_clearance);
        s.success |= info.is_success;
        self.done = info.terminated;
    }

    /// Write the observation (see [`observation_layout`]) into `out` (`obs_dim` entries),
    /// clipped to its bounds.
    pub fn observe(&self, out: &mut [f32]) {
        debug_assert_eq!(out.len(), self.cfg.obs_dim());
        let mut o = [0.0f64; MAX_OBS_DIM];
        let sim = &self.sim;
        let gait = sim.gait();
        let eta = sim.eta();
        let head = sim.head();
        let sigma = self.cfg.observation_noise;
        let phase = gait.k * eta + gait.psi;
        // An arc-length error of noise[0] m moves the phase by k times it.
        let phase = if sigma > 0.0 { phase + gait.k * self.noise[0] } else { phase };
        o[0] = phase.sin();
        o[1] = phase.cos();
        o[2] = gait.w;
        o[3] = gait.gait().quarter_length;
        o[4] = self.axis_offset();
        o[5] = self.nominal_axis_if_resumed();
        o[6] = head[0];
        o[7] = self.last_clearance.min;
        let r = self.cfg.robot.half_width;
        let (lo, hi) =
            self.points.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), p| (lo.min(p[0]), hi.max(p[0])));
        let (left, right) = match self.scenario.corridor_half_width {
            Some(half) => (lo + half - r, half - hi - r),
            None => (CLEARANCE_HORIZON, CLEARANCE_HORIZON),
        };
        o[8] = left;
        o[9] = right;
        o[10] = sim.pending_switch().is_some() as u8 as f64;
        let tail_y = self.tail_y();
        let upcoming = &self.upcoming;
        for (slot, (&i, trace_dx)) in upcoming.obstacles.iter().zip(&upcoming.trace_dx).take(upcoming.count).enumerate()
        {
            let ob = &self.scenario.obstacles[i];
            let base = BASE_LEN + slot * SLOT_LEN;
            let [hw, hd] = ob.half_extents();
            o[base] = 1.0;
            o[base + 1] = ob.center[0] - head[0];
            o[base + 2] = ob.center[1] - head[1];
            o[base + 3] = ob.center[1] - tail_y;
            o[base + 4] = hw;
            o[base + 5] = hd;
            o[base + 6] = matches!(ob.shape, Shape::Circle { .. }) as u8 as f64;
            o[base + 7..base + 10].copy_from_slice(trace_dx);
        }
        if sigma > 0.0 {
            let present = BASE_LEN + upcoming.count * SLOT_LEN;
            let noisy = |i: usize| if i < BASE_LEN { NOISY_BASE[i] } else { NOISY_SLOT[(i - BASE_LEN) % SLOT_LEN] };
            // (Entry 1's draw is unused: the phase's error is entry 0's, in both sin and cos.)
            for (i, (value, noise)) in o[..present].iter_mut().zip(&self.noise).enumerate().skip(2) {
                if noisy(i) {
                    *value += noise;
                }
            }
        }
        for (i, (value, out)) in o.iter().zip(out.iter_mut()).enumerate() {
            let (_, lo, hi, _) = *field(i);
            *out = if value.is_finite() { value.clamp(lo, hi) as f32 } else { 0.0 };
        }
    }

    /// Where the axis would lie if the nominal gait were resumed now (continuity-preserving,
    /// deferred to the first feasible point if needed), relative to the course line.
    pub fn nominal_axis_if_resumed(&self) -> f64 {
        let eta = self.sim.gait().next_feasible_point(self.sim.eta(), self.cfg.nominal.w);
        self.sim.trace().axis_if_switched(eta, &self.nominal).unwrap_or_else(|_| self.axis_offset())
    }
}

/// The robot at the start of an episode: head at (x, 0) with x chosen so the trace axis lies on
/// the course line x = 0.
fn start(steady: &SteadyGait, cfg: &EnvConfig, phase: f64) -> SimResult<Simulator> {
    let mut sim = Simulator::in_steady_gait(steady, cfg.ctrl, cfg.integ, phase, [0.0, 0.0])?;
    sim.set_model_error(cfg.model_error)?;
    // The trace position's bound (docs/model.md §9), kept through the episodes' restarts.
    sim.set_lateral_bound(Bounds::LATERAL);
    center_on_course(&mut sim);
    Ok(sim)
}

/// Shift the robot started with its head at x = 0 so that its trace's axis lies on x = 0.
fn center_on_course(sim: &mut Simulator) {
    sim.shift_x(-sim.trace().last().axis_x);
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::Obstacle;

    /// SnakeAvoid-v1's observation (6 slots, 6 m look-ahead) in a scene with more obstacles than
    /// slots: it shows exactly the obstacles the body has not passed whose near edge lies within
    /// the look-ahead, nearest first, the farthest beyond the sixth dropped; an obstacle enters
    /// when the head comes within 6 m of it.
    #[test]
    fn the_slots_show_the_obstacles_in_sight_nearest_first() {
        let cfg = EnvConfig { obstacle_slots: 6, look_ahead: Some(6.0), ..EnvConfig::default() };
        let obstacles: Vec<Obstacle> = (0..12)
            .map(|i| Obstacle { center: [3.5, 2.0 + 1.2 * i as f64], shape: Shape::Circle { radius: 0.2 } })
            .collect();
        let mut env = Env::new(cfg, Scenario::new(None, obstacles).unwrap(), 0.0).unwrap();
        let mut obs = vec![0.0f32; cfg.obs_dim()];
        assert_eq!(cfg.obs_dim(), 71);
        let (mut entered, mut full) = (false, false);
        for step in 0..60 {
            env.observe(&mut obs);
            let (r, tail_y, head_y) = (cfg.robot.half_width, env.tail_y(), env.sim().head()[1]);
            let expected: Vec<usize> = (0..12)
                .filter(|&i| {
                    let o = &env.scenario().obstacles[i];
                    o.far_y() + r >= tail_y && o.center[1] - o.half_extents()[1] <= head_y + 6.0
                })
                .take(6)
                .collect();
            for slot in 0..6 {
                let base = BASE_LEN + slot * SLOT_LEN;
                match expected.get(slot) {
                    Some(&i) => {
                        let o = &env.scenario().obstacles[i];
                        assert_eq!(obs[base], 1.0, "step {step}, slot {slot}");
                        assert_eq!(obs[base + 2], (o.center[1] - head_y) as f32, "step {step}: slot {slot} holds {i}");
                    }
                    None => assert!(obs[base..base + SLOT_LEN].iter().all(|&x| x == 0.0), "step {step}: {slot} empty"),
                }
            }
            full |= expected.len() == 6;
            entered |= expected.len() < 6 && expected.last().is_some_and(|&i| i < 11);
            if env.step([0.0, 0.0, -1.0]).unwrap().terminated {
                break;
            }
        }
        assert!(full && entered, "the scene must fill the slots and leave obstacles out of sight");
        // v0's layout (3 slots, no look-ahead) is the first 41 entries of the names.
        let v1 = observation_layout(6);
        assert_eq!(v1.len(), 71);
        assert_eq!(observation_layout(OBSTACLE_SLOTS)[..], v1[..OBS_DIM]);
        assert_eq!(v1[70].0, "obstacle6_trace_dx_far");
    }

    /// Observation noise perturbs only the observation: an env with noise moves exactly as one
    /// without (same actions, same states, same rewards), and their observations differ by
    /// zero-mean Gaussian draws of the configured standard deviation on the measured lengths
    /// only (flags, the gait in force and empty slots exact); the phase by k times an arc-length
    /// error. Two envs seeded alike draw the same noise, bit for bit, another seed other noise.
    #[test]
    fn observation_noise_perturbs_only_the_measured_entries() {
        let sigma = 0.05;
        let clean_cfg =
            EnvConfig { obstacle_slots: 6, look_ahead: Some(6.0), terminate_on_contact: false, ..EnvConfig::default() };
        let noisy_cfg = EnvConfig { observation_noise: sigma, ..clean_cfg };
        let obstacles = (0..4)
            .map(|i| Obstacle {
                center: [if i % 2 == 0 { 1.5 } else { -1.5 }, 5.0 + 4.0 * i as f64],
                shape: Shape::Circle { radius: 0.3 },
            })
            .collect::<Vec<_>>();
        let scenario = Scenario::new(Some(4.0), obstacles).unwrap();
        let mut clean = Env::new(clean_cfg, scenario.clone(), 0.3).unwrap();
        let mut noisy = Env::new(noisy_cfg, scenario.clone(), 0.3).unwrap();
        let mut twin = noisy.clone();
        // Well-mixed states (a tiny state and increment start PCG64 with visibly poor draws).
        let rng = |k: u128| {
            let (state, inc) = DEFAULT_NOISE_STATE;
            Pcg64::from_numpy_state(state ^ k.wrapping_mul(0x9e37_79b9_7f4a_7c15_f39c_c060_5ced_c834), inc, false, 0)
        };
        noisy.seed_noise(rng(7));
        twin.seed_noise(rng(7));
        let mut other = noisy.clone();
        other.seed_noise(rng(8));
        for env in [&mut noisy, &mut twin, &mut other] {
            env.reset(None, 0.3).unwrap();
        }
        let dim = clean_cfg.obs_dim();
        let (mut a, mut b, mut c, mut d) = (vec![0f32; dim], vec![0f32; dim], vec![0f32; dim], vec![0f32; dim]);
        let (mut diffs, mut phase_errors, mut differs_from_other, mut steps) = (Vec::new(), Vec::new(), 0, 0);
        for k in 0..120 {
            // Until the episode ends (a step after the end draws nothing: the last observation).
            if noisy.is_done() {
                break;
            }
            steps += 1;
            let action = if k % 6 == 1 { [0.3, -0.2, 0.5] } else { [0.0, 0.0, -1.0] };
            let (x, y) = (clean.step(action).unwrap(), noisy.step(action).unwrap());
            twin.step(action).unwrap();
            other.step(action).unwrap();
            assert_eq!(format!("{x:?}"), format!("{y:?}"), "step {k}: the noise changes no dynamics");
            clean.observe(&mut a);
            noisy.observe(&mut b);
            twin.observe(&mut c);
            other.observe(&mut d);
            assert_eq!(
                b.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
                c.iter().map(|v| v.to_bits()).collect::<Vec<_>>()
            );
            differs_from_other += usize::from(b != d);
            let mut again = vec![0f32; dim];
            noisy.observe(&mut again);
            assert_eq!(again, b, "observing twice shows the same observation");
            let present = BASE_LEN + noisy.upcoming.count * SLOT_LEN;
            for i in 0..dim {
                let (lo, hi) = (field(i).1 as f32, field(i).2 as f32);
                let measured =
                    if i < BASE_LEN { NOISY_BASE[i] } else { i < present && NOISY_SLOT[(i - BASE_LEN) % SLOT_LEN] };
                if i < 2 {
                    continue;
                } else if !measured {
                    assert_eq!(a[i], b[i], "step {k}: entry {i} ({}) is exact", field(i).0);
                } else if a[i] > lo + 0.5 && a[i] < hi - 0.5 {
                    diffs.push(f64::from(b[i] - a[i]));
                }
            }
            // The phase's error, recovered from sin and cos, over k (an arc-length error in m).
            let k_gait = noisy.sim.gait().k;
            let err = (f64::from(b[0]).atan2(f64::from(b[1])) - f64::from(a[0]).atan2(f64::from(a[1]))).sin().asin();
            phase_errors.push(err / k_gait);
        }
        assert!(steps > 30 && differs_from_other == steps, "another seed, other noise ({steps} steps)");
        for (what, xs) in [("lengths", &diffs), ("phase", &phase_errors)] {
            let n = xs.len() as f64;
            let mean = xs.iter().sum::<f64>() / n;
            let std = (xs.iter().map(|x| (x - mean) * (x - mean)).sum::<f64>() / n).sqrt();
            eprintln!("{what}: {n} draws, mean {mean:.2e}, std {std:.4} (sigma {sigma})");
            assert!(n >= 50.0 && mean.abs() < 4.0 * sigma / n.sqrt(), "{what}: mean {mean}");
            assert!((std / sigma - 1.0).abs() < 0.2, "{what}: std {std}");
        }
        // A noise-free env draws nothing: its generator stays where it was.
        assert_eq!(clean.noise_rng(), &Pcg64::from_numpy_state(DEFAULT_NOISE_STATE.0, DEFAULT_NOISE_STATE.1, false, 0));
    }

    /// The episode's torque-saturation counters: every RK4 step counted, those with a clipped
    /// torque among them (the step's flag set when any of its RK4 steps clipped), zero without
    /// clipping, and zeroed by a reset.
    #[test]
    fn torque_saturation_is_counted_per_rk4_step() {
        let scenario =
            Scenario::new(None, vec![Obstacle { center: [0.0, 40.0], shape: Shape::Circle { radius: 0.3 } }]).unwrap();
        let tight = EnvConfig {
            ctrl: ControllerParams { torque_limit: Some(1.0), ..EnvConfig::default().ctrl },
            model_error: ModelError { mass_scale: 2.0, friction_scale: 0.5 },
            ..EnvConfig::default()
        };
        let loose = EnvConfig { ctrl: ControllerParams { torque_limit: None, ..tight.ctrl }, ..tight };
        for (cfg, clips) in [(tight, true), (loose, false)] {
            let mut env = Env::new(cfg, scenario.clone(), 0.0).unwrap();
            let mut flagged = 0;
            for k in 0..12 {
                let action = if k % 4 == 1 { [0.8, -0.8, 0.3] } else { [0.0, 0.0, -1.0] };
                let info = env.step(action).unwrap();
                flagged += u64::from(info.torque_saturated);
                assert!(!info.terminated);
            }
            let s = env.stats();
            assert_eq!(s.integration_steps, 12 * u64::from(cfg.decision_steps));
            assert!(s.saturated_steps <= s.integration_steps && flagged <= s.saturated_steps);
            assert_eq!((s.saturated_steps > 0, flagged > 0), (clips, clips), "{s:?}");
            let fraction = env.totals().torque_saturation;
            assert_eq!(fraction, s.saturated_steps as f64 / s.integration_steps as f64);
            assert!(!clips || (fraction > 0.0 && fraction < 1.0), "{fraction}");
            env.reset(None, 0.0).unwrap();
            assert_eq!((env.stats().integration_steps, env.totals().torque_saturation), (0, 0.0));
        }
    }

    /// `nearest_contact` names the obstacle or wall nearest to the body and the link nearest to it.
    #[test]
    fn nearest_contact_names_the_obstacle_and_link() {
        let obstacles = vec![
            Obstacle { center: [0.0, 30.0], shape: Shape::Circle { radius: 0.3 } },
            Obstacle { center: [0.0, 1.2], shape: Shape::Rect { width: 0.4, depth: 0.4 } },
        ];
        let env = Env::new(EnvConfig::default(), Scenario::new(Some(20.0), obstacles).unwrap(), 0.0).unwrap();
        // Sorted by y: the rectangle ahead of the head is obstacle 0, and the head link nearest to it.
        let (target, link, gap) = env.nearest_contact().unwrap();
        assert_eq!((target, link), (Target::Obstacle(0), 0));
        let head = env.body_points()[0];
        assert!(gap < (1.0 - head[1]).abs() + 0.5, "{gap}");
        let walls = Env::new(EnvConfig::default(), Scenario::new(Some(2.0), vec![]).unwrap(), 0.0).unwrap();
        let (target, _, gap) = walls.nearest_contact().unwrap();
        assert!(matches!(target, Target::LeftWall | Target::RightWall) && gap < 1.0, "{target:?} {gap}");
        let empty = Env::new(EnvConfig::default(), Scenario::new(None, vec![]).unwrap(), 0.0).unwrap();
        assert_eq!(empty.nearest_contact(), None);
    }

    /// A sibling is the env that `Env::new` builds, bit for bit through an episode with switches,
    /// and it shares the steady shapes rather than building them again.
    #[test]
    fn a_sibling_is_a_new_env_that_shares_the_steady_shapes() {
        let cfg = EnvConfig::default();
        let scenario = |x: f64| {
            let obstacles = vec![Obstacle { center: [x, 7.0], shape: Shape::Circle { radius: 0.5 } }];
            Scenario::new(Some(4.0), obstacles).unwrap()
        };
        let first = Env::new(cfg, scenario(0.4), 0.2).unwrap();
        let mut new = Env::new(cfg, scenario(-0.6), 1.9).unwrap();
        let mut sibling = first.sibling(scenario(-0.6), 1.9).unwrap();
        assert!(Arc::ptr_eq(&first.steady, &sibling.steady));
        let bits = |e: &Env| e.sim().state().iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        let mut switches = 0;
        for k in 0..30 {
            let action = if k % 7 == 2 { [0.5, -0.3, 0.4] } else { [0.0, 0.0, -1.0] };
            let (a, b) = (new.step(action), sibling.step(action));
            assert_eq!(format!("{a:?}"), format!("{b:?}"), "step {k}");
            assert_eq!(bits(&new), bits(&sibling), "state after step {k}");
            switches += a.is_ok_and(|info| info.switch_requested) as usize;
            let (mut obs_new, mut obs_sibling) = ([0.0f32; OBS_DIM], [0.0f32; OBS_DIM]);
            new.observe(&mut obs_new);
            sibling.observe(&mut obs_sibling);
            assert_eq!(obs_new.map(f32::to_bits), obs_sibling.map(f32::to_bits), "observation after step {k}");
            if new.is_done() {
                break;
            }
        }
        assert!(switches > 0, "the episode must switch");
        // A restart starts from the shared steady shapes.
        new.reset(Some(scenario(0.9)), 4.1).unwrap();
        sibling.reset(Some(scenario(0.9)), 4.1).unwrap();
        assert_eq!(bits(&new), bits(&sibling), "state after a reset");
    }

    /// The observation's obstacles and trace positions, kept across steps, are those found afresh
    /// at every step, bit for bit, through switches (which move the trace ahead of the head, so
    /// kept positions must change) and restarts in a new scenario; and the observation shows
    /// them, within f32 rounding of the trace's x found from the head's position instead.
    #[test]
    fn kept_trace_positions_are_the_fresh_ones() {
        let slalom = |x: f64| {
            let obstacles = (0..8)
                .map(|i| Obstacle {
                    center: [if i % 2 == 0 { x } else { -x }, 4.0 + 3.5 * i as f64],
                    shape: Shape::Circle { radius: 0.3 },
                })
                .collect();
            Scenario::new(Some(4.0), obstacles).unwrap()
        };
        let edges = |o: &Obstacle| [o.center[1] - o.half_extents()[1], o.center[1], o.far_y()];
        // The first OBSTACLE_SLOTS obstacles whose far side the tail has not passed, and where the
        // trace passes their near edge, centre and far edge.
        let fresh = |env: &Env| -> Vec<(usize, [u64; 3])> {
            let (r, tail_y) = (env.cfg.robot.half_width, env.tail_y());
            let trace = env.sim.trace();
            let ahead = env.scenario.obstacles.iter().enumerate().filter(|(_, o)| o.far_y() + r >= tail_y);
            ahead
                .take(OBSTACLE_SLOTS)
                .map(|(i, o)| (i, edges(o).map(|y| (trace.x_at_y(y) - o.center[0]).to_bits())))
                .collect()
        };
        let kept = |env: &Env| -> Vec<(usize, [u64; 3])> {
            let u = &env.upcoming;
            (0..u.count).map(|s| (u.obstacles[s], u.trace_dx[s].map(f64::to_bits))).collect()
        };
        // The observation's slots against the trace's x found by Newton from the head's progress.
        let check_observation = |env: &Env, step: usize| {
            let mut obs = [0.0f32; OBS_DIM];
            env.observe(&mut obs);
            let (sim, slots) = (&env.sim, fresh(env));
            let from_head = |y: f64| {
                let guess = sim.eta() + (y - sim.head()[1]) / sim.trace().last().bessel_j0();
                sim.trace().position(sim.trace().eta_at_y(y, guess))[0]
            };
            for slot in 0..OBSTACLE_SLOTS {
                let base = BASE_LEN + slot * SLOT_LEN;
                let Some(&(i, _)) = slots.get(slot) else {
                    assert_eq!(obs[base], 0.0, "step {step}: slot {slot} is empty");
                    continue;
                };
                let o = &env.scenario.obstacles[i];
                assert_eq!(obs[base + 2], (o.center[1] - sim.head()[1]) as f32, "step {step}: slot {slot}'s obstacle");
                for (k, y) in edges(o).into_iter().enumerate() {
                    let expected = (from_head(y) - o.center[0]) as f32;
                    assert!((obs[base + 7 + k] - expected).abs() <= 1e-6, "step {step}, slot {slot}, edge {k}");
                }
            }
        };
        let mut env = Env::new(EnvConfig::default(), slalom(0.8), 0.3).unwrap();
        assert_eq!(kept(&env), fresh(&env));
        check_observation(&env, 0);
        let (mut moved_by_a_switch, mut restarts) = (0, 0);
        for k in 0..150 {
            let (before, segments) = (kept(&env), env.sim.trace().segments().len());
            let action = if k % 5 == 1 { [0.5 - 0.3 * (k % 3) as f64, -0.4, 0.2] } else { [0.0, 0.0, -1.0] };
            env.step(action).unwrap();
            let now = kept(&env);
            assert_eq!(now, fresh(&env), "step {k}");
            check_observation(&env, k);
            if env.sim.trace().segments().len() != segments {
                moved_by_a_switch +=
                    now.iter().filter(|(i, dx)| before.iter().any(|(j, old)| i == j && dx != old)).count();
            }
            if env.is_done() {
                env.reset(Some(slalom(0.6 + 0.1 * (restarts % 3) as f64)), 0.2 * k as f64).unwrap();
                restarts += 1;
                assert_eq!(kept(&env), fresh(&env), "reset after step {k}");
                check_observation(&env, k);
            }
        }
        assert!(moved_by_a_switch > 0 && restarts > 0, "{moved_by_a_switch} {restarts}");
    }

    /// A diverging env (n = 23, m = 4.6, speed = 1.91, dt = 0.1, from issue 22) fails in
    /// its first steps as a numerical failure, never as an error of the call: the step's reward
    /// lies in the config's range and includes the failure penalty, the observation is finite,
    /// the episode is over (later steps report it ended), and the error is a divergence. A switch
    /// requested in every step, also the failing one, changes none of that.
    #[test]
    fn a_divergence_ends_the_episode_with_a_bounded_reward() {
        // Issue 22's robot: a long, heavy body at a fast speed and a long step.
        let defaults = EnvConfig::default();
        let robot = RobotParams { n: 23, m: 4.6, ..defaults.robot };
        let ctrl = ControllerParams { speed: 1.91, ..defaults.ctrl };
        let cfg = EnvConfig { robot, ctrl, integ: IntegrationParams { dt: 0.1 }, ..defaults };
        let [lo, hi] = cfg.reward_range();
        assert!(lo.is_finite() && hi.is_finite() && lo < 0.0 && hi > 0.0);
        let obstacles = vec![Obstacle { center: [0.5, 9.0], shape: Shape::Circle { radius: 0.3 } }];
        let mut env = Env::new(cfg, Scenario::new(None, obstacles).unwrap(), 0.3).unwrap();
        let mut obs = vec![0.0f32; cfg.obs_dim()];
        for step in 0..5 {
            let info = env.step([0.4, -0.2, 0.5]).expect("a valid action never fails");
            assert!((lo..=hi).contains(&info.reward()), "step {step}: {info:?}");
            env.observe(&mut obs);
            assert!(obs.iter().all(|x| x.is_finite()));
            if info.numerical_failure {
                assert!(info.terminated && info.reward_failure == -cfg.weights.failure);
                assert!(matches!(env.stats().error, Some(SimError::Diverged { .. })), "{:?}", env.stats().error);
                let after = env.step([0.4, -0.2, 0.5]).unwrap();
                assert!(after.terminated && after.reward() == 0.0);
                return;
            }
        }
        panic!("the env must diverge");
    }

    /// The AVX2 build of the step gives the portable build's results bit for bit, through
    /// switches, a corridor wall and a contact (without termination, so the episode goes on).
    #[test]
    #[cfg(target_arch = "x86_64")]
    fn avx2_step_is_bit_identical_to_the_portable_step() {
        if !lanes::has_avx2_fma() {
            return;
        }
        let cfg = EnvConfig { terminate_on_contact: false, ..EnvConfig::default() };
        let obstacles = vec![
            Obstacle { center: [0.3, 6.0], shape: Shape::Rect { width: 0.6, depth: 0.8 } },
            Obstacle { center: [-0.5, 11.0], shape: Shape::Circle { radius: 0.4 } },
        ];
        let scenario = Scenario::new(Some(3.4), obstacles).unwrap();
        let mut portable = Env::new(cfg, scenario, 0.7).unwrap();
        let mut fast = portable.clone();
        let (mut contacts, mut switches) = (0, 0);
        for k in 0..60 {
            // Alternate a flattened, a widened and the nominal gait every few steps.
            let action = match k % 9 {
                0 => [-0.6, 0.3, 0.5],
                3 => [0.8, -0.4, 0.2],
                6 => [0.0, 0.0, 0.9],
                _ => [0.0, 0.0, -1.0],
            };
            let a = portable.step_body(action).unwrap();
            // SAFETY: the CPU supports AVX2 and FMA, checked above.
            let b = unsafe { fast.step_avx2_fma(action) }.unwrap();
            assert_eq!(format!("{a:?}"), format!("{b:?}"), "step {k}");
            let bits = |e: &Env| e.sim().state().iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(&portable), bits(&fast), "state after step {k}");
            contacts += a.contact as usize;
            switches += a.switch_requested as usize;
        }
        assert!(
            contacts > 0 && switches > 0,
            "the course must exercise contacts ({contacts}) and switches ({switches})"
        );
    }
}
