//! The controlled snake: state, fixed-step RK4 (`integrator`) with switches as state events,
//! and every diagnostic. It starts in its steady gait (`steady`).
//!
//! The integrated state is (x, y of wheel 1, eta_1, v, omega, three work integrals,
//! theta_1..theta_n). A switch fires when eta_1 reaches its switch point: the step is split
//! there (the crossing located by two secant corrections), so no RK4 stage straddles a change of
//! the desired trace.

use crate::bounds::Bounds;
use crate::controller::{control_with_sums, ControlOutput};
use crate::dynamics::{accelerations, evaluate_links, kinetic_energy, Links, Scratch, Terms};
use crate::error::{check_range, SimError, SimResult};
use crate::fastmath;
use crate::integrator::Rk4;
use crate::lanes::{MulAdd, Separate};
use crate::params::{ControllerParams, Gait, IntegrationParams, ModelError, RobotParams};
use crate::steady::{FollowScratch, SteadyGait};
use crate::trace::{Serpenoid, SwitchRule, Trace};

/// Indices into the state vector.
pub const X: usize = 0;
pub const Y: usize = 1;
pub const ETA: usize = 2;
pub const V: usize = 3;
pub const OMEGA: usize = 4;
/// Integral of the input power sum u_i phidot_i, J.
pub const WORK_IN: usize = 5;
/// Integral of sum |u_i phidot_i| (joint work regardless of sign), J.
pub const WORK_ABS: usize = 6;
/// Integral of the dissipated power sum c_t v_i^2 + c_r thetadot_i^2, J.
pub const WORK_DISS: usize = 7;
pub const THETA: usize = 8;

/// Robot and controller with the derived constants: the right-hand side of the ODE.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Model {
    /// The plant: what is integrated.
    pub robot: RobotParams,
    pub ctrl: ControllerParams,
    /// The controller's model of the plant (exact unless set: `Simulator::set_model_error`).
    model_error: ModelError,
    inertia: f64,
    /// The divergence bounds every evaluation of the right-hand side checks (docs/model.md §9).
    bounds: Bounds,
}

impl Model {
    pub fn new(robot: RobotParams, ctrl: ControllerParams) -> SimResult<Self> {
        robot.validate()?;
        ctrl.validate()?;
        let model_error = ModelError::EXACT;
        Ok(Self { robot, ctrl, model_error, inertia: robot.inertia(), bounds: Bounds::new(&robot, &ctrl) })
    }

    /// The controller's model of the plant.
    pub fn model_error(&self) -> &ModelError {
        &self.model_error
    }

    /// Set the controller's model of the plant (valid), with the bounds that follow from it (the
    /// lateral bound kept).
    fn set_model_error(&mut self, model_error: ModelError) {
        let lateral = self.bounds.lateral;
        self.model_error = model_error;
        self.bounds = Bounds::with_model_error(&self.robot, &self.ctrl, &model_error);
        self.bounds.lateral = lateral;
    }

    pub fn inertia(&self) -> f64 {
        self.inertia
    }

    /// The divergence bounds of this robot and controller.
    pub fn bounds(&self) -> &Bounds {
        &self.bounds
    }

    pub fn state_len(&self) -> usize {
        THETA + self.robot.n
    }

    /// dy/dt at (t, y) under the controller following `gait`; torques are left in `s.torque`.
    pub fn derivative(
        &self,
        t: f64,
        y: &[f64],
        gait: &Serpenoid,
        s: &mut Scratch,
        dy: &mut [f64],
    ) -> SimResult<(ControlOutput, Terms)> {
        self.rhs(t, y, gait, s, dy)
    }

    #[inline(always)]
    fn rhs(
        &self,
        t: f64,
        y: &[f64],
        gait: &Serpenoid,
        s: &mut Scratch,
        dy: &mut [f64],
    ) -> SimResult<(ControlOutput, Terms)> {
        let n = self.robot.n;
        let mut k = s.links(n);
        let theta = &y[THETA..THETA + n];
        let phase = fastmath::sin_cos_into_and(theta, phase_arg(gait, y), k.sin, k.cos);
        self.rhs_filled::<Separate>(t, y, gait, phase, &mut k, dy)
    }

    /// The right-hand side with `k.sin`, `k.cos` already filled for y's angles and `phase` =
    /// sin_cos of [`phase_arg`] (the controller's).
    #[inline(always)]
    pub(crate) fn rhs_filled<M: MulAdd>(
        &self,
        t: f64,
        y: &[f64],
        gait: &Serpenoid,
        phase: (f64, f64),
        k: &mut Links<'_>,
        dy: &mut [f64],
    ) -> SimResult<(ControlOutput, Terms)> {
        let n = k.sin.len();
        let robot = &self.robot;
        let (y, dy) = (&y[..THETA + n], &mut dy[..THETA + n]);
        let nu = [y[V], y[OMEGA]];
        let (terms, dissipated_power) = evaluate_links::<M>(robot, self.inertia, nu, k);
        // Every stage's state and power within the divergence bounds: a step's changes of the
        // head's position, eta_1 and the joint work are then within h times them.
        self.bounds.check_motion(t, nu, kinetic_energy(&terms, nu))?;
        // The plant's terms; the controller scales them to its own model of the plant.
        let (ctrl, model) = (&self.ctrl, &self.model_error);
        let (out, sums) =
            control_with_sums::<M>(ctrl, model, robot.l, t, y[THETA], y[ETA], nu, gait, phase, &terms, k)?;
        self.bounds.check_power(t, sums.abs_power)?;
        let nudot = accelerations(&terms, nu, sums.force);
        for (d, &w) in dy[THETA..].iter_mut().zip(&*k.w) {
            *d = w;
        }
        dy[X] = nu[0] * k.sin[0];
        dy[Y] = nu[0] * k.cos[0];
        dy[ETA] = nu[0];
        dy[V] = nudot[0];
        dy[OMEGA] = nudot[1];
        dy[WORK_IN] = sums.input_power;
        dy[WORK_ABS] = sums.abs_power;
        dy[WORK_DISS] = dissipated_power;
        Ok((out, terms))
    }
}

/// The argument k eta_1 + psi of the desired head angle theta_d = w sin(.) at state y.
#[inline(always)]
pub(crate) fn phase_arg(gait: &Serpenoid, y: &[f64]) -> f64 {
    gait.k * y[ETA] + gait.psi
}

/// The n + 1 link end points of `state`, head tip first (half link length `l`).
#[inline(always)] // into the env step's AVX2 build
fn body_points_of(state: &[f64], l: f64, out: &mut [[f64; 2]]) {
    /// Angles per vectorized sine-cosine call (stack buffers: no allocation).
    const CHUNK: usize = 16;
    let (x, y) = (state[X], state[Y]);
    let (mut sin, mut cos) = ([0.0; CHUNK], [0.0; CHUNK]);
    let mut tip = [0.0; 2];
    for (c, angles) in state[THETA..].chunks(CHUNK).enumerate() {
        let (sin, cos) = (&mut sin[..angles.len()], &mut cos[..angles.len()]);
        fastmath::sin_cos_into(angles, sin, cos);
        for (j, (&s, &co)) in sin.iter().zip(cos.iter()).enumerate() {
            let i = c * CHUNK + j;
            if i == 0 {
                tip = [x + l * s, y + l * co];
                out[0] = tip;
            }
            tip = [tip[0] - 2.0 * l * s, tip[1] - 2.0 * l * co];
            out[i + 1] = tip;
        }
    }
}

/// A switch waiting for eta_1 to reach its point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PendingSwitch {
    /// Arc length at which it fires, m.
    pub eta: f64,
    pub gait: Gait,
    pub rule: SwitchRule,
}

/// What to do when a switch that keeps theta_d is infeasible at the requested point (|theta_sw| > w_b).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Infeasible {
    /// Fail with [`SimError::InfeasibleSwitch`]; nothing changes.
    Reject,
    /// Move the switch forward to the first point where it is feasible: where |theta_d| falls
    /// to w_b (at most half a cycle later). The new gait then starts at its crest.
    Defer,
}

/// Diagnostics at the current state.
#[derive(Debug, Clone, PartialEq)]
pub struct Diagnostics {
    pub torque: Vec<f64>,
    /// Input power sum u_i phidot_i, W.
    pub input_power: f64,
    /// Dissipated power sum c_t v_i^2 + c_r thetadot_i^2, W.
    pub dissipated_power: f64,
    pub kinetic_energy: f64,
    /// Largest |lateral velocity| of any wheel, m/s, from velocities rebuilt link by link.
    pub slip_residual: f64,
    pub wheel_speed: Vec<f64>,
    pub link_rate: Vec<f64>,
    pub control: ControlOutput,
    pub nudot: [f64; 2],
}

/// The controlled snake robot.
#[derive(Debug, Clone)]
pub struct Simulator {
    model: Model,
    dt: f64,
    t: f64,
    state: Vec<f64>,
    next: Vec<f64>,
    /// The state before a split step, restored if its second half fails.
    saved: Vec<f64>,
    /// The state halfway through the last step (the current state before any step), unless
    /// `mid_from_dense`.
    mid: Vec<f64>,
    /// `mid` is still to be computed, on request, from the last plain step's dense output (its
    /// start state is in `next`, its stages in `rk`).
    mid_from_dense: bool,
    trace: Trace,
    pending: Option<PendingSwitch>,
    scratch: Scratch,
    rk: Rk4,
    /// For a restart's follow to the steady shape.
    follow: FollowScratch,
    /// A joint torque was clipped to the torque limit at some RK4 stage of the last step.
    saturated: bool,
}

/// Allowed gait phase at the head at the start of an episode, rad.
pub const PHASE_RANGE: [f64; 2] = [-1e6, 1e6];

/// Refuse a start phase outside [`PHASE_RANGE`].
pub fn check_phase(phase: f64) -> SimResult<()> {
    check_range("phase", phase, PHASE_RANGE[0], PHASE_RANGE[1])
}

impl Simulator {
    /// The robot in its steady gait on `gait` with phase `phase` at its head (theta_d(0) =
    /// w sin(phase)), head wheel at `head`, moving at the reference speed: F1 = F2 = 0.
    pub fn new(
        robot: RobotParams,
        ctrl: ControllerParams,
        integ: IntegrationParams,
        gait: Gait,
        phase: f64,
        head: [f64; 2],
    ) -> SimResult<Self> {
        Self::in_steady_gait(&SteadyGait::new(robot, gait)?, ctrl, integ, phase, head)
    }

    /// `new` with the steady shapes of the robot and gait already sampled (cheap restarts).
    pub fn in_steady_gait(
        steady: &SteadyGait,
        ctrl: ControllerParams,
        integ: IntegrationParams,
        phase: f64,
        head: [f64; 2],
    ) -> SimResult<Self> {
        let robot = *steady.robot();
        let model = Model::new(robot, ctrl)?;
        let len = model.state_len();
        let mut sim = Self {
            model,
            dt: integ.dt,
            t: 0.0,
            state: vec![0.0; len],
            next: vec![0.0; len],
            saved: vec![0.0; len],
            mid: vec![0.0; len],
            mid_from_dense: false,
            trace: Trace::new(steady.gait(), 0.0, [0.0, 0.0]),
            pending: None,
            scratch: Scratch::new(robot.n),
            rk: Rk4::new(len),
            follow: FollowScratch::new(robot.n),
            saturated: false,
        };
        sim.restart(steady, ctrl, integ, phase, head)?;
        Ok(sim)
    }

    /// Start again as `in_steady_gait` does, in this simulator's buffers: for the same robot no
    /// allocation (an episode restart used to build a new simulator), and the same simulator as a
    /// new one, buffers included. On error nothing changes.
    pub fn restart(
        &mut self,
        steady: &SteadyGait,
        ctrl: ControllerParams,
        integ: IntegrationParams,
        phase: f64,
        head: [f64; 2],
    ) -> SimResult<()> {
        let robot = *steady.robot();
        let mut model = Model::new(robot, ctrl)?;
        integ.validate()?;
        check_phase(phase)?;
        check_range("head", head[0], -1e9, 1e9)?;
        check_range("head", head[1], -1e9, 1e9)?;
        // The lateral bound and the model error are the simulator's own settings (see
        // `set_lateral_bound`, `set_model_error`).
        let (lateral, model_error) = (self.model.bounds.lateral, self.model.model_error);
        model.bounds.lateral = lateral;
        model.set_model_error(model_error);
        if model.state_len() != self.state.len() {
            *self = Self::in_steady_gait(steady, ctrl, integ, phase, head)?;
            self.model.bounds.lateral = lateral;
            self.model.set_model_error(model_error);
            return Ok(());
        }
        self.model = model;
        self.saturated = false;
        self.dt = integ.dt;
        self.t = 0.0;
        self.trace.restart(steady.gait(), phase, head);
        let serp = self.trace.last().gait;
        let state = &mut self.state;
        state.fill(0.0);
        state[X] = head[0];
        state[Y] = head[1];
        state[V] = ctrl.speed;
        state[OMEGA] = serp.angle_derivs(0.0).1 * ctrl.speed;
        steady.body_angles(phase, &mut state[THETA..THETA + robot.n], &mut self.follow);
        for copy in [&mut self.next, &mut self.saved, &mut self.mid] {
            copy.copy_from_slice(state);
        }
        self.mid_from_dense = false;
        self.pending = None;
        self.scratch.clear();
        self.rk.clear();
        Ok(())
    }

    pub fn model(&self) -> &Model {
        &self.model
    }
    pub fn robot(&self) -> &RobotParams {
        &self.model.robot
    }
    pub fn dt(&self) -> f64 {
        self.dt
    }
    pub fn time(&self) -> f64 {
        self.t
    }
    pub fn state(&self) -> &[f64] {
        &self.state
    }
    pub fn theta(&self) -> &[f64] {
        &self.state[THETA..]
    }
    pub fn eta(&self) -> f64 {
        self.state[ETA]
    }
    pub fn nu(&self) -> [f64; 2] {
        [self.state[V], self.state[OMEGA]]
    }
    pub fn head(&self) -> [f64; 2] {
        [self.state[X], self.state[Y]]
    }
    pub fn trace(&self) -> &Trace {
        &self.trace
    }
    pub fn pending_switch(&self) -> Option<PendingSwitch> {
        self.pending
    }
    /// The gait the head follows now.
    pub fn gait(&self) -> Serpenoid {
        self.trace.last().gait
    }
    /// (work in, |work| in, dissipated work) since the start, J.
    pub fn work(&self) -> [f64; 3] {
        [self.state[WORK_IN], self.state[WORK_ABS], self.state[WORK_DISS]]
    }

    /// Ask for a switch to `gait` when eta_1 reaches `at_eta` (now, if already past). A new
    /// request replaces a pending one. Returns the switch as scheduled; on error nothing changes.
    pub fn request_switch(
        &mut self,
        gait: Gait,
        at_eta: f64,
        rule: SwitchRule,
        infeasible: Infeasible,
    ) -> SimResult<PendingSwitch> {
        let gait = Gait::new(gait.w, gait.quarter_length)?;
        check_range("at_eta", at_eta, -1e12, 1e12)?;
        let current = self.gait();
        let mut eta = at_eta.max(self.eta());
        if rule.keeps_angle() && current.angle(eta).abs() > gait.w {
            match infeasible {
                Infeasible::Reject => {
                    return Err(SimError::InfeasibleSwitch {
                        eta_sw: eta,
                        theta_sw_abs: current.angle(eta).abs(),
                        w_b: gait.w,
                    })
                }
                Infeasible::Defer => eta = current.next_feasible_point(eta, gait.w),
            }
        }
        let pending = PendingSwitch { eta, gait, rule };
        if eta <= self.eta() {
            self.fire(pending)?;
            self.pending = None;
        } else {
            self.pending = Some(pending);
        }
        Ok(pending)
    }

    /// Move the robot and its trace by `dx` across the course.
    pub fn shift_x(&mut self, dx: f64) {
        self.state[X] += dx;
        self.mid[X] += dx;
        self.next[X] += dx; // the dense output's start state, if `mid_from_dense`
        self.trace.shift_x(dx);
    }

    /// Drop a pending switch, if any.
    pub fn cancel_switch(&mut self) {
        self.pending = None;
    }

    /// The divergence bounds this simulator checks (docs/model.md §9).
    pub fn bounds(&self) -> &Bounds {
        self.model.bounds()
    }

    /// Bound |x| of the head wheel and of the trace's axis to `lateral` m (the env's
    /// [`Bounds::LATERAL`]; infinite, the default, for none): a step or switch that would go
    /// beyond fails with [`SimError::Diverged`] and changes nothing. Kept through restarts.
    pub fn set_lateral_bound(&mut self, lateral: f64) {
        self.model.bounds.lateral = lateral;
    }

    /// Switch the trace at the current eta_1 (or, if the head has rolled back behind the last
    /// switch, where that one was: a trace switches only forward); on error (a trace axis beyond
    /// the lateral bound included) the trace is unchanged.
    fn fire(&mut self, p: PendingSwitch) -> SimResult<()> {
        let eta = self.eta().max(self.trace.last().eta_start);
        let saved = self.trace.checkpoint();
        let axis = self.trace.switch(eta, p.gait, p.rule)?.axis_x;
        self.model.bounds.check_lateral(self.t, "trace axis x", axis).inspect_err(|_| self.trace.restore(saved))
    }

    /// Refuse a step's end state `y` at time `t` beyond the bounds on the head's speeds and
    /// lateral position (its stages have been checked by the right-hand side).
    fn check_end(&self, t: f64, y: &[f64]) -> SimResult<()> {
        let bounds = &self.model.bounds;
        bounds.check_speeds(t, [y[V], y[OMEGA]])?;
        bounds.check_lateral(t, "head x", y[X])
    }

    /// The controller computes its torques with `model_error` (the plant stays as it is): kept
    /// through restarts. Refused, with nothing changed, outside its ranges.
    pub fn set_model_error(&mut self, model_error: ModelError) -> SimResult<()> {
        model_error.validate()?;
        self.model.set_model_error(model_error);
        Ok(())
    }

    /// A joint torque was clipped to the torque limit at some RK4 stage of the last step (false
    /// before the first step and after a failed one).
    pub fn saturated(&self) -> bool {
        self.saturated
    }

    /// One integration step of dt. On error the state is unchanged.
    pub fn step(&mut self) -> SimResult<()> {
        let dt = self.dt;
        let gait = self.gait();
        self.mid_from_dense = false;
        self.saturated = false;
        self.rk.step(&self.model, &gait, &mut self.scratch, self.t, &self.state, dt, &mut self.next)?;
        match self.pending {
            Some(p) if self.next[ETA] >= p.eta => self.step_through_switch(p, dt),
            _ => {
                self.check_end(self.t + dt, &self.next)?;
                std::mem::swap(&mut self.state, &mut self.next);
                self.t += dt;
                self.mid_from_dense = true;
                self.saturated = self.rk.saturated;
                Ok(())
            }
        }
    }

    /// Split a step of `h` at the switch point: integrate to eta_1 = p.eta, switch, go on.
    fn step_through_switch(&mut self, p: PendingSwitch, h: f64) -> SimResult<()> {
        let gait = self.gait();
        let (eta0, v0) = (self.state[ETA], self.state[V]);
        let mut tau = ((p.eta - eta0) / v0).clamp(0.0, h);
        for _ in 0..2 {
            self.rk.step(&self.model, &gait, &mut self.scratch, self.t, &self.state, tau, &mut self.next)?;
            let (eta, v) = (self.next[ETA], self.next[V]);
            tau = (tau + (p.eta - eta) / v).clamp(0.0, h);
        }
        self.rk.step(&self.model, &gait, &mut self.scratch, self.t, &self.state, tau, &mut self.next)?;
        let saturated_before = self.rk.saturated;
        if 2.0 * tau >= h {
            self.rk.dense_into(&self.state, tau, 0.5 * h / tau, &mut self.mid);
        }
        self.saved.copy_from_slice(&self.state);
        let saved_trace = self.trace.checkpoint();
        std::mem::swap(&mut self.state, &mut self.next);
        let t0 = self.t;
        self.t += tau;
        let result = self
            .fire(p)
            .and_then(|_| {
                let gait = self.gait();
                self.rk.step(&self.model, &gait, &mut self.scratch, self.t, &self.state, h - tau, &mut self.next)
            })
            .and_then(|_| self.check_end(t0 + h, &self.next));
        match result {
            Ok(()) => {
                if 2.0 * tau < h {
                    self.rk.dense_into(&self.state, h - tau, (0.5 * h - tau) / (h - tau), &mut self.mid);
                }
                std::mem::swap(&mut self.state, &mut self.next);
                self.t = t0 + h;
                self.pending = None;
                self.saturated = saturated_before || self.rk.saturated;
                Ok(())
            }
            Err(e) => {
                std::mem::swap(&mut self.state, &mut self.saved);
                self.t = t0;
                self.trace.restore(saved_trace);
                Err(e)
            }
        }
    }

    /// Advance `steps` integration steps; stops at the first error (state of the last good step).
    pub fn run_steps(&mut self, steps: u64) -> SimResult<()> {
        for _ in 0..steps {
            self.step()?;
        }
        Ok(())
    }

    /// Advance by `duration` seconds, rounded to whole steps.
    pub fn run_for(&mut self, duration: f64) -> SimResult<()> {
        self.run_steps(self.steps_for(duration)?)
    }

    /// The whole steps `run_for(duration)` takes: duration / dt, rounded; `duration` in [0, 1e7] s.
    pub fn steps_for(&self, duration: f64) -> SimResult<u64> {
        check_range("duration", duration, 0.0, 1e7)?;
        Ok((duration / self.dt).round() as u64)
    }

    /// The n + 1 end points of the links, head tip first: link i spans points i and i + 1.
    #[inline(always)] // into the env step's AVX2 build
    pub fn body_points_into(&self, out: &mut [[f64; 2]]) {
        body_points_of(&self.state, self.model.robot.l, out);
    }

    /// The body points halfway through the last step (RK4's dense output), for contact checks
    /// between the steps' ends.
    #[inline(always)] // into the env step's AVX2 build
    pub fn midstep_body_points_into(&mut self, out: &mut [[f64; 2]]) {
        if self.mid_from_dense {
            self.rk.dense_into(&self.next, self.dt, 0.5, &mut self.mid);
            self.mid_from_dense = false;
        }
        body_points_of(&self.mid, self.model.robot.l, out);
    }

    pub fn body_points(&self) -> Vec<[f64; 2]> {
        let mut out = vec![[0.0; 2]; self.model.robot.n + 1];
        self.body_points_into(&mut out);
        out
    }

    /// Wheel positions P_i (link middles), head first.
    pub fn wheel_positions(&self) -> Vec<[f64; 2]> {
        let pts = self.body_points();
        pts.windows(2).map(|w| [0.5 * (w[0][0] + w[1][0]), 0.5 * (w[0][1] + w[1][1])]).collect()
    }

    /// Distance of every wheel to the designed trace, m.
    pub fn trace_gaps(&self) -> Vec<f64> {
        let two_l = 2.0 * self.model.robot.l;
        let eta = self.eta();
        self.wheel_positions()
            .iter()
            .enumerate()
            .map(|(i, p)| {
                let along = eta - two_l * i as f64;
                self.trace.distance(*p, along - 1.5 * two_l, (along + 1.5 * two_l).min(eta))
            })
            .collect()
    }

    /// Torques, powers, energy, residuals and controller terms at the current state.
    pub fn diagnostics(&mut self) -> SimResult<Diagnostics> {
        let gait = self.gait();
        let mut dy = vec![0.0; self.state.len()];
        let (control, terms) = self.model.derivative(self.t, &self.state, &gait, &mut self.scratch, &mut dy)?;
        let s = &self.scratch;
        let robot = &self.model.robot;
        // Rebuild wheel velocities link by link from positions: Pdot_{i+1} = Pdot_i
        // - l thetadot_i n_i - l thetadot_{i+1} n_{i+1}, n_i = (cos, -sin); slip = Pdot_i . n_i.
        let l = robot.l;
        let mut pdot = [dy[X], dy[Y]];
        let mut slip: f64 = 0.0;
        for i in 0..robot.n {
            let normal = [s.cos_theta[i], -s.sin_theta[i]];
            if i > 0 {
                let prev = [s.cos_theta[i - 1], -s.sin_theta[i - 1]];
                let (wp, wi) = (s.link_rate[i - 1], s.link_rate[i]);
                pdot =
                    [pdot[0] - l * wp * prev[0] - l * wi * normal[0], pdot[1] - l * wp * prev[1] - l * wi * normal[1]];
            }
            slip = slip.max((pdot[0] * normal[0] + pdot[1] * normal[1]).abs());
        }
        Ok(Diagnostics {
            torque: s.torque.clone(),
            input_power: dy[WORK_IN],
            dissipated_power: dy[WORK_DISS],
            kinetic_energy: kinetic_energy(&terms, self.nu()),
            slip_residual: slip,
            wheel_speed: s.wheel_speed.clone(),
            link_rate: s.link_rate.clone(),
            control,
            nudot: [dy[V], dy[OMEGA]],
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A restart in place gives the simulator a new one is, every buffer included, after steps
    /// and switches have grown its trace; a rejected restart changes nothing.
    #[test]
    fn restart_in_place_is_a_new_simulator() {
        let robot = RobotParams::default();
        let (ctrl, integ) = (ControllerParams::default(), IntegrationParams::default());
        let steady = SteadyGait::new(robot, Gait::default()).unwrap();
        let mut sim = Simulator::in_steady_gait(&steady, ctrl, integ, 0.4, [0.0, 0.0]).unwrap();
        for k in 0..60 {
            if k % 20 == 5 {
                let gait = Gait { w: 0.9 + 0.01 * k as f64, quarter_length: 2.0 };
                sim.request_switch(gait, sim.eta() + 0.01, SwitchRule::Continuous, Infeasible::Defer).unwrap();
            }
            sim.step().unwrap();
        }
        assert!(sim.trace().segments().len() > 1);
        let before = format!("{sim:?}");
        let rejected = sim.restart(&steady, ctrl, integ, f64::NAN, [0.0, 0.0]);
        assert!(matches!(rejected, Err(SimError::InvalidParam { name: "phase", .. })), "{rejected:?}");
        assert_eq!(format!("{sim:?}"), before);
        sim.restart(&steady, ctrl, integ, 2.9, [0.5, -1.0]).unwrap();
        let fresh = Simulator::in_steady_gait(&steady, ctrl, integ, 2.9, [0.5, -1.0]).unwrap();
        assert_eq!(format!("{sim:?}"), format!("{fresh:?}"));
        sim.step().unwrap();
        let mut fresh = fresh;
        fresh.step().unwrap();
        assert_eq!(
            sim.state().iter().map(|x| x.to_bits()).collect::<Vec<_>>(),
            fresh.state().iter().map(|x| x.to_bits()).collect::<Vec<_>>()
        );
    }

    /// The AVX2/FMA build of the RK4 step and the portable one agree to round-off, and the
    /// step taken is the one the dispatch picks.
    #[test]
    fn rk4_step_is_the_same_on_every_code_path() {
        let robot = RobotParams { n: 13, ..RobotParams::default() };
        let ctrl = ControllerParams { speed: 1.0, torque_limit: Some(3.0), ..ControllerParams::default() };
        let gait = Gait { w: 1.0, quarter_length: 1.5 };
        let mut sim = Simulator::new(robot, ctrl, IntegrationParams::default(), gait, 0.3, [0.0, 0.0]).unwrap();
        sim.request_switch(Gait::default(), 1.0, SwitchRule::Naive, Infeasible::Reject).unwrap();
        let mut worst: f64 = 0.0;
        for _ in 0..400 {
            let serp = sim.gait();
            let run = |fused: bool| {
                let (mut rk, mut s, mut out) = (sim.rk.clone(), sim.scratch.clone(), vec![0.0; sim.state.len()]);
                let r = if fused {
                    #[cfg(target_arch = "x86_64")]
                    {
                        if !crate::lanes::has_avx2_fma() {
                            return None;
                        }
                        // SAFETY: AVX2 and FMA are available, checked above.
                        unsafe { rk.step_avx2_fma(&sim.model, &serp, &mut s, sim.t, &sim.state, sim.dt, &mut out) }
                    }
                    #[cfg(not(target_arch = "x86_64"))]
                    return None;
                } else {
                    rk.step_portable(&sim.model, &serp, &mut s, sim.t, &sim.state, sim.dt, &mut out)
                };
                r.unwrap();
                Some((out, s.torque.clone()))
            };
            let portable = run(false).unwrap();
            let mut next = sim.clone();
            next.step().unwrap();
            // (A step that fires the switch is split in two.)
            let plain = next.trace().segments().len() == sim.trace().segments().len();
            if let Some(fused) = run(true) {
                for (a, b) in portable.0.iter().zip(&fused.0).chain(portable.1.iter().zip(&fused.1)) {
                    worst = worst.max((a - b).abs() / a.abs().max(1.0));
                }
                assert!(!plain || fused.0 == next.state, "the dispatch takes the fused path");
            } else {
                assert!(!plain || portable.0 == next.state);
            }
            sim = next;
        }
        assert!(worst < 1e-13, "largest relative difference {worst:e}");
        assert_eq!(sim.trace().segments().len(), 2, "the switch fired");
    }

    /// The midstep body (dense output) of 50 ms steps errs about as much as the steps' ends do,
    /// against 1.25 ms steps, through a switch that splits a step before its middle and one that
    /// splits it after.
    #[test]
    fn midstep_body_is_as_accurate_as_the_step_ends() {
        const FINE: usize = 40;
        let ctrl = ControllerParams { speed: 1.0, torque_limit: Some(10.0), ..ControllerParams::default() };
        let make = |dt: f64| {
            let mut sim = Simulator::new(
                RobotParams::default(),
                ctrl,
                IntegrationParams { dt },
                Gait::default(),
                0.7,
                [0.0, 0.0],
            )
            .unwrap();
            sim.request_switch(Gait { w: 0.6, quarter_length: 3.0 }, 3.01, SwitchRule::Continuous, Infeasible::Defer)
                .unwrap();
            sim
        };
        let (mut coarse, mut fine) = (make(0.05), make(0.05 / FINE as f64));
        let n = RobotParams::default().n;
        let (mut a, mut b) = (vec![[0.0; 2]; n + 1], vec![[0.0; 2]; n + 1]);
        let gap = |a: &[[f64; 2]], b: &[[f64; 2]]| {
            a.iter().zip(b).map(|(p, q)| (p[0] - q[0]).hypot(p[1] - q[1])).fold(0.0, f64::max)
        };
        let (mut worst_mid, mut worst_end): (f64, f64) = (0.0, 0.0);
        for k in 0..200 {
            if k == 100 {
                // Placed so that this switch falls after the middle of its coarse step; the first
                // (eta 3.01, 0.2 of the way) falls before it.
                for sim in [&mut coarse, &mut fine] {
                    let at = sim.eta() + 0.0371;
                    sim.request_switch(Gait::default(), at, SwitchRule::Continuous, Infeasible::Defer).unwrap();
                }
            }
            coarse.step().unwrap();
            fine.run_steps(FINE as u64 / 2).unwrap();
            coarse.midstep_body_points_into(&mut a);
            fine.body_points_into(&mut b);
            worst_mid = worst_mid.max(gap(&a, &b));
            fine.run_steps(FINE as u64 / 2).unwrap();
            coarse.body_points_into(&mut a);
            fine.body_points_into(&mut b);
            worst_end = worst_end.max(gap(&a, &b));
        }
        assert_eq!(coarse.trace().segments().len(), 3, "both switches fired");
        // Measured: 2.0e-5 m halfway, 9.3e-6 m at the ends, both largest in the steps just after a
        // switch (its transient); 4e-8 m before the first.
        assert!(worst_mid < 1e-4 && worst_mid < 3.0 * worst_end, "midstep {worst_mid:e} m, ends {worst_end:e} m");
    }
}
