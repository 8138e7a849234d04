//! Physics validation of the simulator (DESIGN.md sections 2, 3, 4 and 6): an independent
//! full-coordinate formulation with Lagrange multipliers, the no-slip constraint, the energy
//! balance, the controller's linear error dynamics, switching of the control constraint, the
//! paper's Fig. 6 / 7 / 9 claims and the singular straight body.
//!
//! Every test prints the error it measured (`cargo test -- --nocapture` shows it).

use std::f64::consts::{FRAC_PI_4, PI};

use nalgebra::{DMatrix, DVector};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use snake_core::dynamics::{accelerations, evaluate, generalized_force, Scratch};
use snake_core::{
    ControllerParams, Gait, Infeasible, IntegrationParams, RobotParams, SimError, Simulator,
    SwitchRule,
};

// ------------------------------------------------------------------------------------------
// Simulation helpers
// ------------------------------------------------------------------------------------------

fn gait(w: f64, quarter_length: f64) -> Gait {
    Gait::new(w, quarter_length).expect("valid gait")
}

fn simulator(robot: RobotParams, ctrl: ControllerParams, gait: Gait) -> Simulator {
    Simulator::new(robot, ctrl, IntegrationParams::default(), gait, 0.0, [0.0, 0.0])
        .expect("valid parameters")
}

fn default_sim() -> Simulator {
    simulator(RobotParams::default(), ControllerParams::default(), Gait::default())
}

/// Number of default-size steps in `seconds`.
fn steps(seconds: f64) -> usize {
    (seconds / IntegrationParams::default().dt).round() as usize
}

/// Run for `seconds`, requesting the continuous switches `(gait, at_eta)` one after the other
/// (each once the previous has fired) and calling `each` after every step.
fn drive(sim: &mut Simulator, seconds: f64, switches: &[(Gait, f64)], mut each: impl FnMut(&mut Simulator)) {
    let mut queue = switches.iter();
    for _ in 0..steps(seconds) {
        if sim.pending_switch().is_none() {
            if let Some(&(g, at_eta)) = queue.next() {
                sim.request_switch(g, at_eta, SwitchRule::Continuous, Infeasible::Defer).unwrap();
            }
        }
        sim.step().expect("step");
        each(sim);
    }
    assert!(queue.next().is_none() && sim.pending_switch().is_none(), "every switch fired");
}

/// A few continuous switches of amplitude and cycle length (some of them deferred).
fn switch_schedule() -> Vec<(Gait, f64)> {
    vec![(gait(0.6, 1.8), 4.0), (gait(0.9, 3.0), 9.0), (gait(0.5, 2.2), 14.0), (Gait::default(), 20.0)]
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
// 1. Full coordinates with Lagrange multipliers (DESIGN.md sections 1, 2 and 6)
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
    a.full_piv_lu().solve(&rhs).expect("velocity constraints are regular")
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
    let sol = kkt.full_piv_lu().solve(&rhs).expect("KKT system is regular");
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
    let link_accel = stencil(1e-3 / rate, |h| {
        let theta: Vec<f64> = s.theta.iter().zip(&link_rate).map(|(t, w)| t + h * w).collect();
        let nu = [s.nu[0] + h * nudot[0], s.nu[1] + h * nudot[1]];
        evaluate(&s.robot, inertia, &theta, nu, &mut scratch);
        scratch.link_rate.clone()
    });
    Reduced { nudot: nudot.to_vec(), wheel_speed, link_rate, link_accel }
}

/// Kane's reduced equations (paper eq. 2, DESIGN.md section 2) agree with the full-coordinate
/// Lagrange-multiplier formulation on speeds and accelerations at random states (section 6).
#[test]
fn reduced_dynamics_match_lagrange_multiplier_formulation() {
    let mut rng = ChaCha8Rng::seed_from_u64(20240601);
    let mut worst = [0.0f64; 4];
    for _ in 0..300 {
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
        // The Lagrange solution satisfies its own constraints: no wheel slips.
        for i in 0..n {
            assert!(dot(wheel(&qdot, i).0, lateral(s.theta[i])).abs() < 1e-12 * rates.len() as f64);
        }
    }
    eprintln!("worst relative error: v_i {:.1e}, thetadot_i {:.1e}, nudot {:.1e}, thetaddot_i {:.1e}", worst[0], worst[1], worst[2], worst[3]);
    assert!(worst[0] < 1e-12 && worst[1] < 1e-12, "speeds: {worst:?}");
    assert!(worst[2] < 1e-10, "nudot: {worst:?}");
    assert!(worst[3] < 1e-9, "link accelerations (stencil-limited): {worst:?}");
}
