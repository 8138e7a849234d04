//! Physics validation of the simulator (docs/model.md §2, §3, §4 and §6): an independent
//! full-coordinate formulation with Lagrange multipliers, the no-slip constraint, the energy
//! balance, the controller's linear error dynamics, switching of the control constraint, the
//! paper's Fig. 6 / 7 / 9 claims, the singular straight body and divergence.
//!
//! Every test prints the error it measured (`cargo test -- --nocapture` shows it).

use std::f64::consts::{FRAC_PI_4, PI};

use nalgebra::{DMatrix, DVector};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use snake_core::dynamics::{accelerations, evaluate, generalized_force, Scratch};
use snake_core::{ControllerParams, Gait, Infeasible, IntegrationParams, RobotParams, SimError, Simulator, SwitchRule};

// ------------------------------------------------------------------------------------------
// Simulation helpers
// ------------------------------------------------------------------------------------------

fn gait(w: f64, quarter_length: f64) -> Gait {
    Gait::new(w, quarter_length).expect("valid gait")
}

fn simulator(robot: RobotParams, ctrl: ControllerParams, gait: Gait) -> Simulator {
    Simulator::new(robot, ctrl, IntegrationParams::default(), gait, 0.0, [0.0, 0.0]).expect("valid parameters")
}

fn default_sim() -> Simulator {
    simulator(RobotParams::default(), ControllerParams::default(), Gait::default())
}

/// Number of default-size steps in `seconds`.
fn steps(seconds: f64) -> usize {
    (seconds / IntegrationParams::default().dt).round() as usize
}

/// Run for `seconds`, requesting the continuous switches `(gait, at_eta)` one after the other
/// (each once the previous has fired) and calling `each` after every step. Returns how many
/// switches were deferred.
fn drive(sim: &mut Simulator, seconds: f64, switches: &[(Gait, f64)], mut each: impl FnMut(&mut Simulator)) -> usize {
    let (mut queue, mut deferred) = (switches.iter(), 0);
    for _ in 0..steps(seconds) {
        if sim.pending_switch().is_none() {
            if let Some(&(g, at_eta)) = queue.next() {
                let pending = sim.request_switch(g, at_eta, SwitchRule::Continuous, Infeasible::Defer).unwrap();
                deferred += usize::from(pending.eta > at_eta);
            }
        }
        sim.step().expect("step");
        each(sim);
    }
    assert!(queue.next().is_none() && sim.pending_switch().is_none(), "every switch fired");
    deferred
}

/// Continuous switches of amplitude and cycle length; the third one (|theta_d| = 0.86 > 0.3 at
/// eta = 17) is deferred.
fn switch_schedule() -> Vec<(Gait, f64)> {
    vec![(gait(0.6, 1.8), 4.0), (gait(0.9, 3.0), 9.0), (gait(0.3, 2.2), 17.0), (Gait::default(), 24.0)]
}

/// Largest |a_i - b_i| relative to the largest |b_i|.
fn rel_err(a: &[f64], b: &[f64]) -> f64 {
    assert_eq!(a.len(), b.len());
    let scale = b.iter().fold(0.0f64, |m, x| m.max(x.abs()));
    a.iter().zip(b).fold(0.0f64, |m, (x, y)| m.max((x - y).abs())) / scale.max(f64::MIN_POSITIVE)
}

/// Derivative at 0 of `f`, a vector function of a scalar, by the 5-point central stencil.
fn stencil(h: f64, mut f: impl FnMut(f64) -> Vec<f64>) -> Vec<f64> {
    let (m2, m1, p1, p2) = (f(-2.0 * h), f(-h), f(h), f(2.0 * h));
    (0..m1.len()).map(|i| (m2[i] - 8.0 * m1[i] + 8.0 * p1[i] - p2[i]) / (12.0 * h)).collect()
}

// ------------------------------------------------------------------------------------------
// 1. Full coordinates with Lagrange multipliers (docs/model.md §1, §2 and §6)
// ------------------------------------------------------------------------------------------

/// A robot, a state (theta, nu) and joint torques.
struct Sample {
    robot: RobotParams,
    theta: Vec<f64>,
    nu: [f64; 2],
    torque: Vec<f64>,
}

/// Random robot (n in 2..=20), heading, moderate relative angles, speeds and torques.
fn random_sample(rng: &mut ChaCha8Rng) -> Sample {
    let n = rng.random_range(2..=20usize);
    let robot = RobotParams {
        n,
        l: rng.random_range(0.1..1.0),
        m: rng.random_range(0.2..5.0),
        c_t: rng.random_range(0.0..1.0),
        c_r: rng.random_range(0.0..0.2),
        ..RobotParams::default()
    };
    let mut theta = vec![rng.random_range(-PI..PI)];
    for i in 1..n {
        theta.push(theta[i - 1] - rng.random_range(-0.9..0.9));
    }
    let nu = [rng.random_range(-2.0..2.0), rng.random_range(-2.0..2.0)];
    let torque = (0..n - 1).map(|_| rng.random_range(-5.0..5.0)).collect();
    Sample { robot, theta, nu, torque }
}

/// Rolling direction d_i = (sin theta_i, cos theta_i).
fn forward(th: f64) -> [f64; 2] {
    [th.sin(), th.cos()]
}

/// Lateral direction n_i = (cos theta_i, -sin theta_i) = d d_i / d theta_i.
fn lateral(th: f64) -> [f64; 2] {
    [th.cos(), -th.sin()]
}

/// Jacobian A of the velocity constraints A qdot = 0 over q = (x_i, y_i, theta_i)_i: rows
/// 2i, 2i+1 are joint i (P_i - l d_i - P_{i+1} - l d_{i+1} = 0 differentiated once), rows
/// 2(n-1) + i the no-slip constraint Pdot_i . n_i = 0.
fn constraint_jacobian(l: f64, theta: &[f64]) -> DMatrix<f64> {
    let n = theta.len();
    let mut a = DMatrix::zeros(3 * n - 2, 3 * n);
    for i in 0..n - 1 {
        let (ni, nj) = (lateral(theta[i]), lateral(theta[i + 1]));
        for k in 0..2 {
            let row = 2 * i + k;
            a[(row, 3 * i + k)] = 1.0;
            a[(row, 3 * i + 2)] = -l * ni[k];
            a[(row, 3 * (i + 1) + k)] = -1.0;
            a[(row, 3 * (i + 1) + 2)] = -l * nj[k];
        }
    }
    for (i, &th) in theta.iter().enumerate() {
        let ni = lateral(th);
        a[(2 * (n - 1) + i, 3 * i)] = ni[0];
        a[(2 * (n - 1) + i, 3 * i + 1)] = ni[1];
    }
    a
}

/// Full velocities qdot from (theta, v, omega): the constraints A qdot = 0 plus
/// Pdot_1 . d_1 = v and thetadot_1 = omega, solved as one square system.
fn full_velocities(l: f64, theta: &[f64], nu: [f64; 2]) -> DVector<f64> {
    let n = theta.len();
    let mut a = constraint_jacobian(l, theta).insert_rows(3 * n - 2, 2, 0.0);
    let d1 = forward(theta[0]);
    a[(3 * n - 2, 0)] = d1[0];
    a[(3 * n - 2, 1)] = d1[1];
    a[(3 * n - 1, 2)] = 1.0;
    let mut rhs = DVector::zeros(3 * n);
    rhs[3 * n - 2] = nu[0];
    rhs[3 * n - 1] = nu[1];
    a.lu().solve(&rhs).expect("velocity constraints are regular")
}

/// Wheel velocity Pdot_i and link rate thetadot_i out of qdot.
fn wheel(qdot: &DVector<f64>, i: usize) -> ([f64; 2], f64) {
    ([qdot[3 * i], qdot[3 * i + 1]], qdot[3 * i + 2])
}

fn dot(a: [f64; 2], b: [f64; 2]) -> f64 {
    a[0] * b[0] + a[1] * b[1]
}

/// Velocity-product terms c of the differentiated constraints A qddot + c = 0:
/// l thetadot_i^2 d_i + l thetadot_{i+1}^2 d_{i+1} for joint i and
/// -thetadot_i (Pdot_i . d_i) for the no-slip constraint of wheel i.
fn constraint_bias(l: f64, theta: &[f64], qdot: &DVector<f64>) -> DVector<f64> {
    let n = theta.len();
    let mut c = DVector::zeros(3 * n - 2);
    for i in 0..n - 1 {
        let (wi, wj) = (wheel(qdot, i).1, wheel(qdot, i + 1).1);
        let (di, dj) = (forward(theta[i]), forward(theta[i + 1]));
        for k in 0..2 {
            c[2 * i + k] = l * (wi * wi * di[k] + wj * wj * dj[k]);
        }
    }
    for (i, &th) in theta.iter().enumerate() {
        let (pdot, w) = wheel(qdot, i);
        c[2 * (n - 1) + i] = -w * dot(pdot, forward(th));
    }
    c
}

/// Generalized forces: u_i on theta_i and -u_i on theta_{i+1}, rolling friction
/// -c_t (Pdot_i . d_i) d_i on each wheel and -c_r thetadot_i on each link.
fn applied_forces(s: &Sample, qdot: &DVector<f64>) -> DVector<f64> {
    let n = s.robot.n;
    let mut f = DVector::zeros(3 * n);
    for (i, u) in s.torque.iter().enumerate() {
        f[3 * i + 2] += u;
        f[3 * (i + 1) + 2] -= u;
    }
    for i in 0..n {
        let (pdot, w) = wheel(qdot, i);
        let d = forward(s.theta[i]);
        let roll = dot(pdot, d);
        f[3 * i] -= s.robot.c_t * roll * d[0];
        f[3 * i + 1] -= s.robot.c_t * roll * d[1];
        f[3 * i + 2] -= s.robot.c_r * w;
    }
    f
}

/// qdot and qddot of the full-coordinate model from the KKT system
/// [M A^T; A 0] [qddot; lambda] = [Q; -c], M = diag(m, m, J) per link.
fn lagrange_motion(s: &Sample) -> (DVector<f64>, DVector<f64>) {
    let (n, l) = (s.robot.n, s.robot.l);
    let qdot = full_velocities(l, &s.theta, s.nu);
    let a = constraint_jacobian(l, &s.theta);
    let rows = 3 * n - 2;
    let mut kkt = DMatrix::zeros(3 * n + rows, 3 * n + rows);
    for i in 0..n {
        kkt[(3 * i, 3 * i)] = s.robot.m;
        kkt[(3 * i + 1, 3 * i + 1)] = s.robot.m;
        kkt[(3 * i + 2, 3 * i + 2)] = s.robot.inertia();
    }
    kkt.view_mut((3 * n, 0), (rows, 3 * n)).copy_from(&a);
    kkt.view_mut((0, 3 * n), (3 * n, rows)).copy_from(&a.transpose());
    let mut rhs = DVector::zeros(3 * n + rows);
    rhs.rows_mut(0, 3 * n).copy_from(&applied_forces(s, &qdot));
    rhs.rows_mut(3 * n, rows).copy_from(&-constraint_bias(l, &s.theta, &qdot));
    let sol = kkt.lu().solve(&rhs).expect("KKT system is regular");
    (qdot, sol.rows(0, 3 * n).into_owned())
}

/// What the crate says at a sample: nudot, wheel speeds, link rates and link accelerations
/// (the time derivative of the crate's link rates along the motion, by a 5-point stencil).
struct Reduced {
    nudot: Vec<f64>,
    wheel_speed: Vec<f64>,
    link_rate: Vec<f64>,
    link_accel: Vec<f64>,
}

fn reduced(s: &Sample) -> Reduced {
    let mut scratch = Scratch::new(s.robot.n);
    let inertia = s.robot.inertia();
    let terms = evaluate(&s.robot, inertia, &s.theta, s.nu, &mut scratch);
    scratch.torque.copy_from_slice(&s.torque);
    let nudot = accelerations(&terms, s.nu, generalized_force(&scratch));
    let (wheel_speed, link_rate) = (scratch.wheel_speed.clone(), scratch.link_rate.clone());
    // A step small against the fastest rate in the body keeps the stencil at round-off.
    let rate = link_rate.iter().chain(&[wheel_speed[0] / s.robot.l]).fold(1.0f64, |m, x| m.max(x.abs()));
    let link_accel = stencil(1e-4 / rate, |h| {
        let theta: Vec<f64> = s.theta.iter().zip(&link_rate).map(|(t, w)| t + h * w).collect();
        let nu = [s.nu[0] + h * nudot[0], s.nu[1] + h * nudot[1]];
        evaluate(&s.robot, inertia, &theta, nu, &mut scratch);
        scratch.link_rate.clone()
    });
    Reduced { nudot: nudot.to_vec(), wheel_speed, link_rate, link_accel }
}

/// Kane's reduced equations (paper eq. 2, docs/model.md §2) agree with the full-coordinate
/// Lagrange-multiplier formulation on speeds and accelerations at random states (§6).
#[test]
fn reduced_dynamics_match_lagrange_multiplier_formulation() {
    let mut rng = ChaCha8Rng::seed_from_u64(20240601);
    let mut worst = [0.0f64; 4];
    for _ in 0..200 {
        let s = random_sample(&mut rng);
        let (qdot, qddot) = lagrange_motion(&s);
        let crate_side = reduced(&s);
        let n = s.robot.n;
        let speeds: Vec<f64> = (0..n).map(|i| dot(wheel(&qdot, i).0, forward(s.theta[i]))).collect();
        let rates: Vec<f64> = (0..n).map(|i| wheel(&qdot, i).1).collect();
        let accels: Vec<f64> = (0..n).map(|i| qddot[3 * i + 2]).collect();
        let d1 = forward(s.theta[0]);
        let nudot = [qddot[0] * d1[0] + qddot[1] * d1[1], qddot[2]];
        let errors = [
            rel_err(&crate_side.wheel_speed, &speeds),
            rel_err(&crate_side.link_rate, &rates),
            rel_err(&crate_side.nudot, &nudot),
            rel_err(&crate_side.link_accel, &accels),
        ];
        for (w, e) in worst.iter_mut().zip(errors) {
            *w = w.max(e);
        }
        // The Lagrange velocities satisfy their own constraints: no wheel slips.
        let speed_scale = speeds.iter().fold(1.0f64, |m, v| m.max(v.abs()));
        for i in 0..n {
            let slip = dot(wheel(&qdot, i).0, lateral(s.theta[i]));
            assert!(slip.abs() < 1e-13 * speed_scale, "wheel {i} slips by {slip:e}");
        }
    }
    eprintln!(
        "worst relative error: v_i {:.1e}, thetadot_i {:.1e}, nudot {:.1e}, thetaddot_i {:.1e}",
        worst[0], worst[1], worst[2], worst[3]
    );
    assert!(worst[0] < 1e-12 && worst[1] < 1e-12, "speeds: {worst:?}");
    assert!(worst[2] < 1e-10, "nudot: {worst:?}");
    assert!(worst[3] < 1e-10, "link accelerations (stencil-limited): {worst:?}");
}

// ------------------------------------------------------------------------------------------
// 2. No-slip constraint
// ------------------------------------------------------------------------------------------

/// No-slip constraint (docs/model.md §1 and §6): along a long controlled run with switches
/// no wheel moves sideways, in its velocity (slip residual) or between steps (lateral
/// displacement over step length, about the mean heading, is O(dt^2)).
#[test]
fn wheels_do_not_slip_sideways() {
    let mut sim = default_sim();
    let (mut residual, mut lateral_ratio) = (0.0f64, 0.0f64);
    let mut prev = (sim.wheel_positions(), sim.theta().to_vec());
    let deferred = drive(&mut sim, 60.0, &switch_schedule(), |sim| {
        residual = residual.max(sim.diagnostics().unwrap().slip_residual);
        let now = (sim.wheel_positions(), sim.theta().to_vec());
        for i in 0..now.0.len() {
            let step = [now.0[i][0] - prev.0[i][0], now.0[i][1] - prev.0[i][1]];
            let side = dot(step, lateral(0.5 * (now.1[i] + prev.1[i])));
            lateral_ratio = lateral_ratio.max(side.abs() / dot(step, step).sqrt());
        }
        prev = now;
    });
    assert_eq!(deferred, 1);
    let dt = sim.dt();
    eprintln!(
        "slip residual {residual:.1e} m/s; lateral/step {lateral_ratio:.1e} = {:.2} dt^2",
        lateral_ratio / (dt * dt)
    );
    assert!(residual < 1e-12, "slip residual {residual:e}");
    assert!(lateral_ratio < 0.25 * dt * dt, "lateral step ratio {lateral_ratio:e}");
}

// ------------------------------------------------------------------------------------------
// 3. Energy balance
// ------------------------------------------------------------------------------------------

/// Run `sim` with `switches` and return the largest energy-balance residual
/// |KE(t) - KE(0) - (W_in - W_diss)| relative to KE(0) + |W| + W_diss, and the largest |u_i|.
fn energy_residual(sim: &mut Simulator, seconds: f64, switches: &[(Gait, f64)]) -> (f64, f64) {
    let ke0 = sim.diagnostics().unwrap().kinetic_energy;
    let (mut worst, mut torque) = (0.0f64, 0.0f64);
    drive(sim, seconds, switches, |sim| {
        let d = sim.diagnostics().unwrap();
        let [w_in, w_abs, w_diss] = sim.work();
        worst = worst.max((d.kinetic_energy - ke0 - (w_in - w_diss)).abs() / (ke0 + w_abs + w_diss));
        torque = d.torque.iter().fold(torque, |m, u| m.max(u.abs()));
    });
    (worst, torque)
}

/// Energy identity (docs/model.md §2 and §6): KE(t) - KE(0) = int sum u_i phidot_i -
/// int sum (c_t v_i^2 + c_r thetadot_i^2), over a long run and over a switched, torque-limited one.
#[test]
fn energy_balance_holds_over_long_runs() {
    let (plain, _) = energy_residual(&mut default_sim(), 120.0, &[]);
    let limit = 0.5;
    let ctrl = ControllerParams { torque_limit: Some(limit), ..ControllerParams::default() };
    let mut limited = simulator(RobotParams::default(), ctrl, Gait::default());
    let (switched, torque) = energy_residual(&mut limited, 60.0, &switch_schedule());
    eprintln!("energy residual: plain {plain:.1e}, switched + limited {switched:.1e} (max |u| {torque})");
    assert_eq!(torque, limit, "the torque limit was active");
    assert!(plain < 1e-9, "plain run: {plain:e}");
    assert!(switched < 1e-9, "switched, torque-limited run: {switched:e}");
}

// ------------------------------------------------------------------------------------------
// 4. Linear error dynamics of F1 and F2
// ------------------------------------------------------------------------------------------

/// (x, x') at time t of x'' + a x' + b x = 0 from (x0, x0'): exp(t A) of the companion matrix
/// A = [0 1; -b -a] as e^{st} (C(t) I + S(t) (A - s I)), s = -a/2, (A - sI)^2 = (s^2 - b) I.
fn linear_decay(a: f64, b: f64, x0: f64, xd0: f64, t: f64) -> [f64; 2] {
    let s = -0.5 * a;
    let disc = s * s - b;
    let q = disc.abs().sqrt();
    let (c, sc) = match disc.partial_cmp(&0.0) {
        Some(std::cmp::Ordering::Greater) => ((q * t).cosh(), (q * t).sinh() / q),
        Some(std::cmp::Ordering::Less) => ((q * t).cos(), (q * t).sin() / q),
        _ => (1.0, t),
    };
    let e = (s * t).exp();
    [e * (c * x0 + sc * (0.5 * a * x0 + xd0)), e * (c * xd0 - sc * (b * x0 + 0.5 * a * xd0))]
}

/// The controller's constraint values (t, F1, F1', F2, F2') and largest |u_i| after each step.
struct Record {
    t: f64,
    f: [f64; 4],
    torque: f64,
}

fn record(sim: &mut Simulator, seconds: f64) -> Vec<Record> {
    let mut out = Vec::new();
    for _ in 0..=steps(seconds) {
        let d = sim.diagnostics().unwrap();
        let c = d.control;
        let torque = d.torque.iter().fold(0.0f64, |m, u| m.max(u.abs()));
        out.push(Record { t: sim.time(), f: [c.f1, c.f1_rate, c.f2, c.f2_rate], torque });
        sim.step().unwrap();
    }
    out
}

/// Largest deviation of (F1, F1') and of (F2, F2') in `records` from the solutions of
/// F1'' + alpha F1' + beta F1 = 0 and F2'' + vartheta F2' + xi F2 = 0 started at the first record.
fn error_dynamics_deviation(ctrl: &ControllerParams, records: &[Record]) -> [f64; 2] {
    let r0 = &records[0];
    records.iter().fold([0.0f64; 2], |worst, r| {
        let t = r.t - r0.t;
        let f1 = linear_decay(ctrl.alpha, ctrl.beta, r0.f[0], r0.f[1], t);
        let f2 = linear_decay(ctrl.vartheta, ctrl.xi, r0.f[2], r0.f[3], t);
        [
            worst[0].max((r.f[0] - f1[0]).abs()).max((r.f[1] - f1[1]).abs()),
            worst[1].max((r.f[2] - f2[0]).abs()).max((r.f[3] - f2[1]).abs()),
        ]
    })
}

/// Gains with critically damped, overdamped and underdamped error dynamics.
fn gain_sets() -> [ControllerParams; 3] {
    let with =
        |alpha, beta, vartheta, xi| ControllerParams { alpha, beta, vartheta, xi, ..ControllerParams::default() };
    [with(4.0, 4.0, 2.0, 1.0), with(5.0, 4.0, 3.0, 2.0), with(2.0, 10.0, 1.0, 3.0)]
}

/// Zeroing controller (docs/model.md §3 and §6): from the steady start F1 = F2 = 0 and they
/// stay zero, with their rates, along a 30 s run.
#[test]
fn constraints_stay_zero_from_the_steady_start() {
    let mut sim = default_sim();
    let worst = record(&mut sim, 30.0).iter().fold(0.0f64, |m, r| r.f.iter().fold(m, |m, x| m.max(x.abs())));
    eprintln!("largest |F1|, |F1'|, |F2|, |F2'|: {worst:.1e}");
    assert!(worst < 1e-10, "{worst:e}");
}

/// The default robot 6 s into the default gait, a naive switch to (0.6, 2 m) requested now.
fn after_naive_switch(ctrl: ControllerParams) -> Simulator {
    let mut sim = simulator(RobotParams::default(), ctrl, Gait::default());
    sim.run_for(6.0).unwrap();
    sim.request_switch(gait(0.6, 2.0), sim.eta(), SwitchRule::Naive, Infeasible::Reject).unwrap();
    sim
}

/// Zeroing controller (docs/model.md §3 and §6, paper eq. 7): after a naive switch makes F1
/// jump, F1 follows F1'' + alpha F1' + beta F1 = 0 exactly and F2 stays zero, for three gain sets.
#[test]
fn f1_follows_its_error_dynamics_after_a_naive_switch() {
    for ctrl in gain_sets() {
        let mut sim = after_naive_switch(ctrl);
        let records = record(&mut sim, 10.0);
        let [f1, f2] = error_dynamics_deviation(&ctrl, &records);
        let jump = records[0].f[0];
        eprintln!(
            "gains {:?}: F1(0) = {jump:.3}, deviation F1 {f1:.1e}, F2 {f2:.1e}",
            [ctrl.alpha, ctrl.beta, ctrl.vartheta, ctrl.xi]
        );
        assert!(jump.abs() > 0.05, "the naive switch made F1 jump: {jump}");
        assert!(f1 < 1e-8, "F1 deviation {f1:e}");
        assert!(f2 < 1e-10 && records[0].f[2].abs() < 1e-10, "F2 deviation {f2:e}");
    }
}

/// Zeroing controller (docs/model.md §3 and §6, paper eq. 6 in tracking form): a torque limit
/// saturated by a naive switch pushes F2 off zero; once no torque saturates any more, F1 and F2
/// both follow their linear error dynamics exactly.
#[test]
fn f1_and_f2_follow_their_error_dynamics_after_torque_saturation() {
    for ctrl in gain_sets() {
        let limit = 1.0;
        let ctrl = ControllerParams { torque_limit: Some(limit), ..ctrl };
        let mut sim = after_naive_switch(ctrl);
        let records = record(&mut sim, 25.0);
        let last_saturated = records.iter().rposition(|r| r.torque >= limit).expect("saturated");
        // A few steps of margin so that no RK4 stage of the compared steps saturated either.
        let free = &records[last_saturated + 5..];
        let [f1, f2] = error_dynamics_deviation(&ctrl, free);
        let (f1_0, f2_0) = (free[0].f[0].hypot(free[0].f[1]), free[0].f[2].hypot(free[0].f[3]));
        eprintln!(
            "gains {:?}: saturated until {:.2} s; |F1, F1'| = {f1_0:.1e}, |F2, F2'| = {f2_0:.1e}; deviation F1 {f1:.1e}, F2 {f2:.1e}",
            [ctrl.alpha, ctrl.beta, ctrl.vartheta, ctrl.xi],
            free[0].t
        );
        assert!(free.last().unwrap().t - free[0].t > 5.0, "long enough unsaturated window");
        assert!(f2_0 > 1e-3, "saturation moved F2 off zero: {f2_0:e}");
        assert!(f1 < 1e-8 && f2 < 1e-8, "deviation F1 {f1:e}, F2 {f2:e}");
    }
}

// ------------------------------------------------------------------------------------------
// 5. Switching the control constraint
// ------------------------------------------------------------------------------------------

/// Request a switch and run `seconds`; returns the final offset of the head (wheel 1) from the
/// designed trace at the same arc length, head - trace(eta_1): once F1 has settled the head runs
/// on a copy of the trace shifted by this constant vector.
fn head_offset_after_switch(sim: &mut Simulator, g: Gait, at_eta: f64, rule: SwitchRule, seconds: f64) -> [f64; 2] {
    sim.request_switch(g, at_eta, rule, Infeasible::Defer).unwrap();
    sim.run_for(seconds).unwrap();
    let (head, on_trace) = (sim.head(), sim.trace().position(sim.eta()));
    [head[0] - on_trace[0], head[1] - on_trace[1]]
}

fn norm(a: [f64; 2]) -> f64 {
    a[0].hypot(a[1])
}

/// Paper Figs. 7 and 9 (docs/model.md §4): a continuous switch where theta_d' also matches (same
/// amplitude, at the crest) keeps F1 = 0 and the head on the designed trace to round-off, while the
/// naive switch to the same gait sends the head onto a trace shifted by more than 0.1 m.
#[test]
fn continuous_switch_keeps_the_head_on_the_trace_and_naive_switch_strays() {
    let (new_gait, crest) = (gait(FRAC_PI_4, 1.5), Gait::default().quarter_length);
    let mut sim = default_sim();
    let continuous = norm(head_offset_after_switch(&mut sim, new_gait, crest, SwitchRule::Continuous, 30.0));
    let gap = sim.trace().distance(sim.head(), sim.eta() - 1.0, sim.eta() + 1.0);
    let naive = norm(head_offset_after_switch(&mut default_sim(), new_gait, crest, SwitchRule::Naive, 30.0));
    eprintln!("head offset after the switch: continuous {continuous:.1e} m (distance {gap:.1e} m), naive {naive:.3} m");
    assert!(continuous < 1e-9 && gap < 1e-9, "continuous: {continuous:e}, {gap:e}");
    assert!(naive > 0.1, "naive: {naive}");
}

/// docs/model.md §4 at the simulator level: a generic continuous switch keeps theta_d and the
/// sign of its slope; the jump of the slope theta_d' alone shifts the head's trace, by the
/// first-order effect int e n_d d eta of the heading error e = F1 / l, F1'' + alpha F1' + beta F1
/// = 0, F1(0) = 0, F1'(0) = -l V jump(theta_d'); the naive switch shifts it 20 times further.
#[test]
fn generic_continuous_switch_shifts_the_head_only_by_the_slope_transient() {
    let (new_gait, at_eta, seconds) = (gait(0.6, 1.5), 5.0, 30.0);
    let mut sim = default_sim();
    let continuous = head_offset_after_switch(&mut sim, new_gait, at_eta, SwitchRule::Continuous, seconds);
    let segments = sim.trace().segments();
    let (old, new) = (segments[0].gait, segments[1].gait);
    let eta_sw = segments[1].eta_start;
    let (before, after) = (old.angle_derivs(eta_sw), new.angle_derivs(eta_sw));
    assert!((eta_sw - at_eta).abs() < 1e-9, "switch point {eta_sw}");
    assert!((before.0 - after.0).abs() < 1e-12, "theta_d continuous: {before:?} {after:?}");
    assert_eq!(before.1 >= 0.0, after.1 >= 0.0, "slope sign kept");
    let ctrl = ControllerParams::default();
    let (v, h) = (ctrl.speed, 1e-3);
    let predicted = (0..(seconds / h) as usize).fold([0.0; 2], |acc, k| {
        let t = (k as f64 + 0.5) * h;
        let e = linear_decay(ctrl.alpha, ctrl.beta, 0.0, -v * (after.1 - before.1), t)[0];
        let normal = lateral(new.angle(eta_sw + v * t));
        [acc[0] + e * normal[0] * v * h, acc[1] + e * normal[1] * v * h]
    });
    let miss = norm([continuous[0] - predicted[0], continuous[1] - predicted[1]]);
    let naive = norm(head_offset_after_switch(&mut default_sim(), new_gait, at_eta, SwitchRule::Naive, seconds));
    eprintln!(
        "head shift: continuous {:.3e} m, first-order prediction {:.3e} m (miss {miss:.1e} m), naive {naive:.3} m",
        norm(continuous),
        norm(predicted)
    );
    assert!(miss < 0.01 * norm(predicted), "{continuous:?} vs {predicted:?}");
    assert!(norm(continuous) < 1e-2 && naive > 20.0 * norm(continuous), "continuous {continuous:?}, naive {naive}");
}

/// docs/model.md §4, feasibility |theta_sw| <= w_b: at the crest of the default gait a
/// continuous switch to w_b = 0.3 is infeasible. Reject fails with InfeasibleSwitch and changes
/// nothing (a pending switch stays); Defer moves it to where |theta_d,old| falls to w_b.
#[test]
fn infeasible_continuous_switch_is_rejected_or_deferred() {
    let mut sim = default_sim();
    let (small, crest) = (gait(0.3, 2.0), Gait::default().quarter_length);
    let pending = sim.request_switch(gait(0.9, 2.0), 1.0, SwitchRule::Continuous, Infeasible::Reject).unwrap();
    sim.run_for(1.0).unwrap();
    let before = (sim.state().to_vec(), sim.time(), sim.trace().clone());
    let err = sim.request_switch(small, crest, SwitchRule::Continuous, Infeasible::Reject).unwrap_err();
    match err {
        SimError::InfeasibleSwitch { eta_sw, theta_sw_abs, w_b } => {
            assert_eq!((eta_sw, w_b), (crest, 0.3));
            assert!((theta_sw_abs - FRAC_PI_4).abs() < 1e-12, "{theta_sw_abs}");
        }
        other => panic!("expected InfeasibleSwitch, got {other:?}"),
    }
    assert!(!err.is_numerical());
    assert_eq!((sim.state().to_vec(), sim.time(), sim.trace().clone()), before);
    assert_eq!(sim.pending_switch(), Some(pending));

    let mut sim = default_sim();
    let old = sim.gait();
    let deferred = sim.request_switch(small, crest, SwitchRule::Continuous, Infeasible::Defer).unwrap();
    let (theta, slope, _) = old.angle_derivs(deferred.eta);
    assert!(deferred.eta > crest && deferred.eta < crest + Gait::default().quarter_length, "{}", deferred.eta);
    assert!((theta.abs() - 0.3).abs() < 1e-12 && theta * slope < 0.0, "|theta_d| falls to w_b there");
    while sim.pending_switch().is_some() {
        sim.step().unwrap();
    }
    let fired = sim.trace().segments()[1];
    let new_angle = fired.gait.angle_derivs(fired.eta_start);
    eprintln!("deferred switch fired at {:.12} for {:.12}", fired.eta_start, deferred.eta);
    assert!((fired.eta_start - deferred.eta).abs() < 1e-9);
    assert!((new_angle.0 - old.angle(fired.eta_start)).abs() < 1e-12 && (new_angle.0.abs() - 0.3).abs() < 1e-9);
    assert!(new_angle.1.abs() < 1e-4, "the new gait starts at its crest: slope {}", new_angle.1);
}

// ------------------------------------------------------------------------------------------
// 6. The trace gap of the following links (paper Fig. 6)
// ------------------------------------------------------------------------------------------

/// Wheel positions and (if asked for) every wheel's gap to the trace at one eta_1.
struct Pose {
    wheels: Vec<[f64; 2]>,
    gaps: Vec<f64>,
}

/// Poses every 0.1 m of eta_1 over one gait cycle.
fn poses_over_a_cycle(sim: &mut Simulator, with_gaps: bool) -> Vec<Pose> {
    let d_eta = 0.1;
    let per_sample = (d_eta / (sim.model().ctrl.speed * sim.dt())).round() as u64;
    let samples = (sim.gait().cycle_length() / d_eta).round() as usize;
    (0..samples)
        .map(|_| {
            sim.run_steps(per_sample).unwrap();
            Pose { wheels: sim.wheel_positions(), gaps: if with_gaps { sim.trace_gaps() } else { Vec::new() } }
        })
        .collect()
}

/// Largest gap of every wheel over the poses.
fn max_gaps(poses: &[Pose]) -> Vec<f64> {
    poses.iter().fold(vec![0.0; poses[0].gaps.len()], |m, p| m.iter().zip(&p.gaps).map(|(a, b)| a.max(*b)).collect())
}

/// Largest |a - b| over matching entries.
fn max_diff<'a>(a: impl IntoIterator<Item = &'a f64>, b: impl IntoIterator<Item = &'a f64>) -> f64 {
    a.into_iter().zip(b).fold(0.0f64, |m, (x, y)| m.max((x - y).abs()))
}

/// Paper Fig. 6 (docs/model.md §3 and §6): at w = pi/4, n = 10, 2l = 1 m the steady gap of
/// wheel i to the trace grows toward the tail, and it is much smaller for 4L = 10 m than for 4L = 5 m.
#[test]
fn trace_gap_grows_toward_the_tail_and_shrinks_with_longer_cycles() {
    let gaps_for = |quarter| {
        let mut sim = simulator(RobotParams::default(), ControllerParams::default(), gait(FRAC_PI_4, quarter));
        max_gaps(&poses_over_a_cycle(&mut sim, true))
    };
    let (short, long) = (gaps_for(1.25), gaps_for(2.5));
    eprintln!("largest gap over a cycle, 4L = 5 m: {short:.3?}\n                        4L = 10 m: {long:.3?}");
    for g in [&short, &long] {
        let head_half = g[..g.len() / 2].iter().fold(0.0f64, |m, x| m.max(*x));
        assert!(g[0] < 1e-8, "the head traces the curve: {}", g[0]);
        assert!(g.windows(2).all(|w| w[1] > w[0]), "grows link by link: {g:?}");
        assert!(g[g.len() - 1] > 2.0 * head_half, "tail {} vs head half {head_half}", g[g.len() - 1]);
    }
    assert!(short.iter().zip(&long).skip(1).all(|(s, l)| *s > 2.5 * l), "4L = 5: {short:?}, 4L = 10: {long:?}");
}

/// Largest differences of the wheel positions and of the gaps (if asked for), eta for eta,
/// between the default robot and robots with other masses, friction, gains and reference speed.
fn kinematic_differences(with_gaps: bool) -> (f64, f64) {
    let reference = poses_over_a_cycle(&mut default_sim(), with_gaps);
    let robot = RobotParams { m: 3.0, c_t: 0.5, c_r: 0.2, ..RobotParams::default() };
    let variants = [
        (robot, ControllerParams::default()),
        (
            RobotParams::default(),
            ControllerParams { alpha: 7.0, beta: 3.0, vartheta: 1.0, xi: 4.0, ..ControllerParams::default() },
        ),
        (RobotParams::default(), ControllerParams { speed: 0.25, ..ControllerParams::default() }),
        (robot, ControllerParams { speed: 1.0, ..ControllerParams::default() }),
    ];
    let (mut pose, mut gap) = (0.0f64, 0.0f64);
    for (robot, ctrl) in variants {
        for (a, b) in poses_over_a_cycle(&mut simulator(robot, ctrl, Gait::default()), with_gaps).iter().zip(&reference)
        {
            pose = pose.max(max_diff(a.wheels.iter().flatten(), b.wheels.iter().flatten()));
            gap = gap.max(max_diff(&a.gaps, &b.gaps));
        }
    }
    eprintln!("largest difference across dynamics and speeds: wheel positions {pose:.1e} m, gaps {gap:.1e} m");
    (pose, gap)
}

/// docs/model.md §3: in steady state the body pose is kinematic: every wheel is at the same
/// place, eta for eta, with other masses, friction, gains and reference speed.
#[test]
fn steady_body_pose_is_kinematic() {
    let (pose, _) = kinematic_differences(false);
    assert!(pose < 1e-9, "wheel positions: {pose:e}");
}

/// The steady start is steady for short and long cycles: after a run, the body is where a fresh
/// steady start at the head's current phase puts it (a lead-in of half a body length: ~1 rad off).
#[test]
fn steady_start_is_the_steady_gait_for_any_cycle_length() {
    for quarter_length in [1.0, 2.5, 5.0] {
        let g = gait(0.6, quarter_length);
        let mut sim = simulator(RobotParams::default(), ControllerParams::default(), g);
        sim.run_for(8.0).unwrap();
        let serp = sim.gait();
        let phase = serp.k * sim.eta() + serp.psi;
        let fresh = Simulator::new(
            RobotParams::default(),
            ControllerParams::default(),
            IntegrationParams::default(),
            g,
            phase,
            sim.head(),
        )
        .unwrap();
        let worst = sim.theta().iter().zip(fresh.theta()).fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
        eprintln!("L = {quarter_length} m: largest link-angle difference {worst:.1e} rad");
        assert!(worst < 1e-4, "L = {quarter_length}: {worst:e}");
    }
}

/// docs/model.md §3: so is the gap to the trace (Simulator::trace_gaps).
#[test]
fn trace_gap_is_kinematic() {
    let (_, gap) = kinematic_differences(true);
    assert!(gap < 1e-6, "gaps: {gap:e}");
}

/// Distance to a curve, as trace_gaps measures it (docs/model.md §3): a point 0.1 m off the
/// designed trace along its normal, inside or outside the bend (radius >= 2 m), is 0.1 m from it.
#[test]
fn trace_distance_is_exact_on_both_sides_of_a_bend() {
    let trace = default_sim().trace().clone();
    let mut worst = [0.0f64; 2];
    for k in 0..1000 {
        let eta = 3.0 + 0.00637 * k as f64;
        let (x, (theta, slope, _)) = (trace.position(eta), trace.angle_derivs(eta));
        for offset in [-0.1, 0.1] {
            let n = lateral(theta);
            let d = trace.distance([x[0] + offset * n[0], x[1] + offset * n[1]], eta - 1.5, eta + 1.5);
            // The centre of curvature lies on the side of n where theta_d' > 0.
            let inside = usize::from(offset * slope > 0.0);
            worst[inside] = worst[inside].max((d - 0.1).abs());
        }
    }
    eprintln!("distance error: outside the bend {:.1e} m, inside {:.1e} m", worst[0], worst[1]);
    assert!(worst[0] < 1e-9 && worst[1] < 1e-9, "outside {:e}, inside {:e}", worst[0], worst[1]);
}

// ------------------------------------------------------------------------------------------
// 7. The singular straight body
// ------------------------------------------------------------------------------------------

/// Singularity (docs/model.md §2): a gait of amplitude 1e-4 leaves the body nearly straight,
/// B nearly rank 1; stepping fails with SingularInput (a numerical error) instead of producing
/// huge or NaN torques, and the failing step leaves the state unchanged.
#[test]
fn nearly_straight_body_is_a_singular_input() {
    let mut sim = simulator(RobotParams::default(), ControllerParams::default(), gait(1e-4, 2.5));
    let before = (sim.state().to_vec(), sim.time(), sim.trace().clone());
    let err = sim.step().unwrap_err();
    eprintln!("{err}");
    assert!(err.is_numerical());
    match sim.diagnostics() {
        Err(SimError::SingularInput { sigma_min, threshold, .. }) => {
            assert!(sigma_min.is_finite() && sigma_min < threshold, "{sigma_min} vs {threshold}");
        }
        other => panic!("expected SingularInput, got {other:?}"),
    }
    assert!(matches!(err, SimError::SingularInput { .. }));
    assert_eq!((sim.state().to_vec(), sim.time(), sim.trace().clone()), before);
    assert_eq!(sim.run_steps(10), Err(err));
    assert_eq!((sim.state().to_vec(), sim.time(), sim.trace().clone()), before);
}

/// Singularity (docs/model.md §2) with the threshold switched off (min_singular_value = 0 is
/// allowed): an exactly straight body (w = 1e-300) must still fail clearly, not hand out NaN
/// torques; rejecting the zero threshold as a parameter would be a fix too.
#[test]
fn straight_body_without_a_threshold_never_yields_nan_torques() {
    let ctrl = ControllerParams { min_singular_value: 0.0, ..ControllerParams::default() };
    match Simulator::new(RobotParams::default(), ctrl, IntegrationParams::default(), gait(1e-300, 2.5), 0.0, [0.0, 0.0])
    {
        Err(err) => assert!(matches!(err, SimError::InvalidParam { name: "min_singular_value", .. }), "{err}"),
        Ok(mut sim) => {
            assert!(sim.step().unwrap_err().is_numerical());
            match sim.diagnostics() {
                Ok(d) => panic!("diagnostics returned torques {:?} and nudot {:?}", &d.torque[..3], d.nudot),
                Err(err) => assert!(err.is_numerical(), "{err}"),
            }
        }
    }
}

// ------------------------------------------------------------------------------------------
// 8. Divergence (docs/model.md §9)
// ------------------------------------------------------------------------------------------

/// Steps too long for the controller's gains (alpha = beta = 100 at dt = 0.1 s, F1's error
/// dynamics beyond RK4's stability) diverge within a few steps. The integration fails with
/// Diverged in the step whose stage first leaves the bounds, never later as a non-finite state
/// or huge finite values (before the bounds: an "invalid eta_sw = -217209" four steps later). The
/// failing step changes nothing, every state before it lies within the bounds, and so does the
/// state it leaves, which fails again as it did.
#[test]
fn a_diverging_integration_fails_where_it_leaves_the_bounds() {
    let ctrl = ControllerParams { alpha: 100.0, beta: 100.0, speed: 1.0, ..ControllerParams::default() };
    let integ = IntegrationParams { dt: 0.1 };
    let mut sim = Simulator::new(RobotParams::default(), ctrl, integ, Gait::default(), 0.3, [0.0, 0.0]).unwrap();
    sim.request_switch(gait(0.5, 1.5), 0.5, SwitchRule::Continuous, Infeasible::Defer).unwrap();
    let b = *sim.bounds();
    let within = |sim: &mut Simulator| {
        let [v, omega] = sim.nu();
        let ke = sim.diagnostics().map(|d| d.kinetic_energy).unwrap_or(f64::NAN);
        v.abs() <= b.speed && omega.abs() <= b.rate && ke <= b.kinetic_energy
    };
    for k in 0..20 {
        assert!(within(&mut sim), "step {k}: the state before a step is within the bounds");
        let before = (sim.state().to_vec(), sim.time(), sim.trace().clone(), sim.pending_switch());
        match sim.step() {
            Ok(()) => continue,
            Err(err) => {
                eprintln!("step {k}: {err}");
                assert!(matches!(err, SimError::Diverged { .. }) && err.is_numerical(), "{err}");
                assert_eq!((sim.state().to_vec(), sim.time(), sim.trace().clone(), sim.pending_switch()), before);
                assert_eq!(sim.step(), Err(err));
                assert!(k >= 1, "the first steps are sound");
                return;
            }
        }
    }
    panic!("the integration must diverge");
}

/// The lateral bound (the env's trace position): a switch whose new axis would lie beyond it
/// fails as a divergence and leaves the trace as it was.
#[test]
fn a_switch_beyond_the_lateral_bound_changes_nothing() {
    let mut sim = default_sim();
    sim.set_lateral_bound(0.5);
    sim.run_steps(100).unwrap();
    let before = (sim.state().to_vec(), sim.trace().clone());
    // A wide, long gait started now puts its axis far to one side of the head.
    let err = sim.request_switch(gait(1.4, 20.0), 0.0, SwitchRule::Naive, Infeasible::Reject).unwrap_err();
    assert!(matches!(err, SimError::Diverged { what: "trace axis x", .. }), "{err}");
    assert_eq!((sim.state().to_vec(), sim.trace().clone()), before);
}
