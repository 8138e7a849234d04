//! Property tests of the reduced dynamics, the controller, parameter validation and the
//! divergence bounds over random robots and states (docs/model.md §2, §3, §6 and §9), with named
//! proptest strategies.

use std::f64::consts::PI;

use nalgebra::{DMatrix, DVector, Matrix2};
use proptest::prelude::*;
use snake_core::controller::control;
use snake_core::dynamics::{accelerations, evaluate, generalized_force, kinetic_energy, Scratch, Terms};
use snake_core::{
    ControllerParams, Gait, Infeasible, IntegrationParams, RobotParams, Serpenoid, SimError, Simulator, SwitchRule,
};

// ------------------------------------------------------------------------------------------
// Strategies
// ------------------------------------------------------------------------------------------

/// Robots of 2..=20 links with link half-lengths, masses and friction over a wide range.
fn robot_params() -> impl Strategy<Value = RobotParams> {
    (2usize..=20, 0.1f64..1.0, 0.2f64..5.0, 0.0f64..1.0, 0.0f64..0.2).prop_map(|(n, l, m, c_t, c_r)| RobotParams {
        n,
        l,
        m,
        c_t,
        c_r,
        ..RobotParams::default()
    })
}

/// Link angles (any heading, relative angles up to `max_relative` rad) and speeds nu = (v, omega).
fn body_state(n: usize, max_relative: f64) -> impl Strategy<Value = (Vec<f64>, [f64; 2])> {
    (-PI..PI, prop::collection::vec(-max_relative..max_relative, n - 1), -2.0f64..2.0, -2.0f64..2.0).prop_map(
        |(heading, relative, v, omega)| {
            let theta = std::iter::once(heading)
                .chain(relative.iter().scan(heading, |th, phi| {
                    *th -= phi;
                    Some(*th)
                }))
                .collect();
            (theta, [v, omega])
        },
    )
}

/// Joint torques, N m.
fn torques(n: usize) -> impl Strategy<Value = Vec<f64>> {
    prop::collection::vec(-5.0f64..5.0, n - 1)
}

/// A robot in a state with torques applied.
#[derive(Debug, Clone)]
struct Case {
    robot: RobotParams,
    theta: Vec<f64>,
    nu: [f64; 2],
    torque: Vec<f64>,
}

fn case(max_relative: f64) -> impl Strategy<Value = Case> {
    robot_params().prop_flat_map(move |robot| {
        (body_state(robot.n, max_relative), torques(robot.n)).prop_map(move |((theta, nu), torque)| Case {
            robot,
            theta,
            nu,
            torque,
        })
    })
}

/// Serpenoid gaits with a phase.
fn serpenoid() -> impl Strategy<Value = Serpenoid> {
    (0.05f64..1.5, 0.5f64..10.0, -PI..PI)
        .prop_map(|(w, quarter_length, psi)| Serpenoid::new(Gait { w, quarter_length }, psi))
}

/// Controller gains and reference speed, no torque limit.
fn controller_params() -> impl Strategy<Value = ControllerParams> {
    (0.5f64..10.0, 0.5f64..10.0, 0.5f64..10.0, 0.5f64..10.0, 0.1f64..2.0).prop_map(
        |(alpha, beta, vartheta, xi, speed)| ControllerParams {
            alpha,
            beta,
            vartheta,
            xi,
            speed,
            ..ControllerParams::default()
        },
    )
}

// ------------------------------------------------------------------------------------------
// Helpers
// ------------------------------------------------------------------------------------------

/// The crate's terms at a case, with the torques loaded into the scratch.
fn terms_at(c: &Case) -> (Terms, Scratch) {
    let mut s = Scratch::new(c.robot.n);
    let terms = evaluate(&c.robot, c.robot.inertia(), &c.theta, c.nu, &mut s);
    s.torque.copy_from_slice(&c.torque);
    (terms, s)
}

fn mat(m: &[[f64; 2]; 2]) -> Matrix2<f64> {
    Matrix2::new(m[0][0], m[0][1], m[1][0], m[1][1])
}

/// B = [b_1 - b_2, ..., b_{n-1} - b_n] as a 2 x (n-1) matrix.
fn input_matrix(s: &Scratch) -> DMatrix<f64> {
    let cols = s.torque.len();
    DMatrix::from_fn(2, cols, |r, i| s.b_column(i)[r])
}

/// Input power sum u_i phidot_i and dissipated power sum c_t v_i^2 + c_r thetadot_i^2.
fn powers(c: &Case, s: &Scratch) -> (f64, f64) {
    let input = c.torque.iter().enumerate().map(|(i, u)| u * s.joint_rate(i)).sum();
    let diss =
        (0..c.robot.n).map(|i| c.robot.c_t * s.wheel_speed[i].powi(2) + c.robot.c_r * s.link_rate[i].powi(2)).sum();
    (input, diss)
}

/// Derivative at 0 of a scalar function by the 5-point central stencil.
fn stencil(h: f64, mut f: impl FnMut(f64) -> f64) -> f64 {
    (f(-2.0 * h) - 8.0 * f(-h) + 8.0 * f(h) - f(2.0 * h)) / (12.0 * h)
}

fn close(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol
}

// ------------------------------------------------------------------------------------------
// Dynamics
// ------------------------------------------------------------------------------------------

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    /// Energy rate identity (docs/model.md §2): nu^T B u = sum u_i phidot_i,
    /// nu^T D nu = sum c_t v_i^2 + c_r thetadot_i^2, KE = 1/2 nu^T M nu = sum 1/2 (m v_i^2 +
    /// J thetadot_i^2), and dKE/dt along the motion equals input minus dissipated power.
    #[test]
    fn energy_rate_identity_at_an_instant(c in case(0.9)) {
        let (terms, mut s) = terms_at(&c);
        let force = generalized_force(&s);
        let nudot = accelerations(&terms, c.nu, force);
        let (p_in, p_diss) = powers(&c, &s);
        let nu = nalgebra::Vector2::new(c.nu[0], c.nu[1]);
        let scale = p_in.abs() + p_diss + 1e-3;
        prop_assert!(close(nu.dot(&nalgebra::Vector2::new(force[0], force[1])), p_in, 1e-12 * scale));
        prop_assert!(close(nu.dot(&(mat(&terms.damping) * nu)), p_diss, 1e-12 * scale));
        let j = c.robot.inertia();
        let ke_links: f64 = (0..c.robot.n).map(|i| 0.5 * (c.robot.m * s.wheel_speed[i].powi(2) + j * s.link_rate[i].powi(2))).sum();
        let ke = kinetic_energy(&terms, c.nu);
        prop_assert!(close(ke, ke_links, 1e-12 * ke));
        // KE(theta + h thetadot, nu + h nudot): its rate at h = 0 exercises M(theta) and h.
        let rates = s.link_rate.clone();
        let fastest = rates.iter().fold(c.nu[0].abs() / c.robot.l, |m, w| m.max(w.abs())).max(1.0);
        // Step 2.5e-5 / fastest: at 1e-4 the stencil's truncation error exceeded the tolerance for
        // long bodies (n = 20, a saved regression case); round-off stays ~8x below it.
        let dke = stencil(2.5e-5 / fastest, |h| {
            let theta: Vec<f64> = c.theta.iter().zip(&rates).map(|(t, w)| t + h * w).collect();
            let nu = [c.nu[0] + h * nudot[0], c.nu[1] + h * nudot[1]];
            kinetic_energy(&evaluate(&c.robot, j, &theta, nu, &mut s), nu)
        });
        let scale = scale + ke * fastest;
        prop_assert!(close(dke, p_in - p_diss, 1e-10 * scale), "dKE/dt {} vs {} (scale {})", dke, p_in - p_diss, scale);
    }

    /// Kane's mass and damping matrices (docs/model.md §2) are symmetric, and bounded below
    /// by the head link alone: M >= diag(m, J), D >= diag(c_t, c_r).
    #[test]
    fn mass_matrix_is_symmetric_positive_definite(c in case(1.4)) {
        let (terms, _) = terms_at(&c);
        for (m, floor) in [(terms.mass, [c.robot.m, c.robot.inertia()]), (terms.damping, [c.robot.c_t, c.robot.c_r])] {
            prop_assert_eq!(m[0][1], m[1][0]);
            let shifted = mat(&m) - Matrix2::new(floor[0], 0.0, 0.0, floor[1]);
            let lowest = shifted.symmetric_eigenvalues().min();
            prop_assert!(lowest >= -1e-12 * mat(&m).norm(), "M - floor has eigenvalue {}", lowest);
        }
        prop_assert!(mat(&terms.mass).symmetric_eigenvalues().min() > 0.0);
    }

    /// Terms::sigma_min is the smallest singular value of B (docs/model.md §2), also for
    /// nearly straight bodies, and G = B B^T.
    #[test]
    fn sigma_min_matches_the_svd_of_b(c in case(0.9), straight in prop::bool::ANY, squash in 1e-6f64..1e-2) {
        let mut c = c;
        if straight {
            let heading = c.theta[0];
            c.theta.iter_mut().for_each(|t| *t = heading + squash * (*t - heading));
        }
        let (terms, s) = terms_at(&c);
        let b = input_matrix(&s);
        let gram = &b * b.transpose();
        // The second singular value of a 2 x 1 matrix (n = 2) is 0: pad B with a zero column.
        let singular = b.clone().insert_column(b.ncols(), 0.0).singular_values();
        let (smax, smin) = (singular.max(), singular.min());
        prop_assert!((mat(&terms.gram) - Matrix2::from_iterator(gram.iter().copied())).norm() <= 1e-13 * gram.norm());
        // Squares: G's smaller eigenvalue carries an absolute round-off of order eps |G|, and
        // so does the SVD's: up to 46 eps smax^2 in 20,000 cases, one of them past the old bound
        // of 1e-14 = 45 eps (at 256 cases a run, about one run in 80 failed).
        prop_assert!(close(terms.sigma_min().powi(2), smin * smin, 1e-13 * smax * smax), "{} vs {} (max {})", terms.sigma_min(), smin, smax);
    }
}

// ------------------------------------------------------------------------------------------
// Controller
// ------------------------------------------------------------------------------------------

/// A controller evaluation: state, time and gait.
fn control_case() -> impl Strategy<Value = (Case, ControllerParams, Serpenoid, f64, f64)> {
    (case(0.9), controller_params(), serpenoid(), 0.0f64..100.0, -0.5f64..0.5)
        .prop_map(|(c, ctrl, gait, t, lag)| (c, ctrl, gait, t, ctrl.speed * t + lag))
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    /// The zeroing controller (paper eqs. 5-11, docs/model.md §3): F1, F2 and their rates are
    /// as defined, the minimum-norm torques u = B^+ K lie in the row space of B and, unlimited,
    /// reproduce the desired accelerations exactly: M^-1 (B u - h - D nu) = nudot_desired; with a
    /// limit they are the unlimited ones clipped.
    #[test]
    fn unlimited_torques_reproduce_the_desired_accelerations((c, ctrl, gait, t, eta) in control_case(), limit in 0.01f64..5.0) {
        let (terms, mut s) = terms_at(&c);
        let l = c.robot.l;
        let out = control(&ctrl, l, t, c.theta[0], eta, c.nu, &gait, &terms, &mut s);
        let out = match out {
            Ok(out) => out,
            Err(SimError::SingularInput { sigma_min, threshold, .. }) => {
                prop_assert!(sigma_min < threshold);
                return Ok(());
            }
            Err(other) => return Err(TestCaseError::fail(format!("{other}"))),
        };
        let (theta_d, slope, _) = gait.angle_derivs(eta);
        prop_assert!(close(out.f1, l * (c.theta[0] - theta_d), 1e-15));
        prop_assert!(close(out.f1_rate, l * (c.nu[1] - slope * c.nu[0]), 1e-14));
        prop_assert!(close(out.f2, eta - ctrl.speed * t, 1e-12) && close(out.f2_rate, c.nu[0] - ctrl.speed, 1e-15));
        prop_assert!(close(out.sigma_min, terms.sigma_min(), 0.0));

        // Round-off scale: M^-1 K amplified by the condition number of G = B B^T.
        let nudot = accelerations(&terms, c.nu, generalized_force(&s));
        let want = out.nudot_desired;
        let (m, nu) = (mat(&terms.mass), nalgebra::Vector2::new(c.nu[0], c.nu[1]));
        let k = m * nalgebra::Vector2::new(want[0], want[1]) + nalgebra::Vector2::new(terms.bias[0], terms.bias[1]) + mat(&terms.damping) * nu;
        let gram = mat(&terms.gram).symmetric_eigenvalues();
        let scale = want[0].abs() + want[1].abs() + m.try_inverse().unwrap().norm() * k.norm() * gram.max() / gram.min();
        let err = (nudot[0] - want[0]).abs().max((nudot[1] - want[1]).abs()) / scale;
        prop_assert!(err < 1e-14, "{:?} vs {:?}", nudot, want);

        let b = input_matrix(&s);
        let u = DVector::from_column_slice(&s.torque);
        let row_space = b.transpose() * (&b * b.transpose()).try_inverse().unwrap() * (&b * &u);
        prop_assert!((&row_space - &u).norm() <= 1e-9 * u.norm(), "u is not the minimum-norm solution");

        let limited = ControllerParams { torque_limit: Some(limit), ..ctrl };
        control(&limited, l, t, c.theta[0], eta, c.nu, &gait, &terms, &mut s).unwrap();
        for (got, free) in s.torque.iter().zip(u.iter()) {
            prop_assert_eq!(*got, free.clamp(-limit, limit));
        }
    }
}

// ------------------------------------------------------------------------------------------
// Parameter validation
// ------------------------------------------------------------------------------------------

/// Everything Simulator::new takes.
#[derive(Debug, Clone, Copy, Default)]
struct Params {
    robot: RobotParams,
    ctrl: ControllerParams,
    integ: IntegrationParams,
    gait: Gait,
}

impl Params {
    fn build(&self) -> Result<Simulator, SimError> {
        Simulator::new(self.robot, self.ctrl, self.integ, self.gait, 0.0, [0.0, 0.0])
    }
}

/// A real-valued parameter: its name in errors, allowed range (lower end open or closed) and setter.
struct Field {
    name: &'static str,
    lo: f64,
    lo_open: bool,
    hi: f64,
    set: fn(&mut Params, f64),
}

/// Every real-valued field of RobotParams, ControllerParams, IntegrationParams and Gait, with the
/// ranges documented in params.rs (half_width up to the default l = 0.5).
fn fields() -> Vec<Field> {
    let f = |name, lo, lo_open, hi, set| Field { name, lo, lo_open, hi, set };
    vec![
        // (With the half-width kept within l, so that only l is in question.)
        f("l", RobotParams::L_RANGE[0], false, RobotParams::L_RANGE[1], |p, x| {
            p.robot.l = x;
            p.robot.half_width = p.robot.half_width.min(x);
        }),
        f("m", 0.0, true, 1e6, |p, x| p.robot.m = x),
        f("c_t", 0.0, false, 1e6, |p, x| p.robot.c_t = x),
        f("c_r", 0.0, false, 1e6, |p, x| p.robot.c_r = x),
        f("half_width", 0.0, false, 0.5, |p, x| p.robot.half_width = x),
        f("alpha", 0.0, true, 1e4, |p, x| p.ctrl.alpha = x),
        f("beta", 0.0, true, 1e4, |p, x| p.ctrl.beta = x),
        f("vartheta", 0.0, true, 1e4, |p, x| p.ctrl.vartheta = x),
        f("xi", 0.0, true, 1e4, |p, x| p.ctrl.xi = x),
        f("speed", ControllerParams::SPEED_RANGE[0], false, ControllerParams::SPEED_RANGE[1], |p, x| p.ctrl.speed = x),
        f("torque_limit", 0.0, true, 1e9, |p, x| p.ctrl.torque_limit = Some(x)),
        f("min_singular_value", 1e-12, false, 1.0, |p, x| p.ctrl.min_singular_value = x),
        f("dt", 1e-6, false, 0.1, |p, x| p.integ.dt = x),
        f("w", 0.0, true, Gait::W_MAX, |p, x| p.gait.w = x),
        // Gait::quarter_length is reported under the paper's symbol L.
        f("L", Gait::L_MIN, false, Gait::L_MAX, |p, x| p.gait.quarter_length = x),
    ]
}

/// Values outside [lo, hi] (or (lo, hi]): non-finite, just or far below, just or far above.
fn out_of_range(lo: f64, lo_open: bool, hi: f64) -> impl Strategy<Value = f64> {
    let unit = |x: f64| x.abs().max(1.0);
    prop_oneof![
        Just(f64::NAN),
        Just(f64::INFINITY),
        Just(f64::NEG_INFINITY),
        Just(if lo_open { lo } else { lo - 1e-9 * unit(lo) }),
        (1e-6f64..1e3).prop_map(move |d| lo - d * unit(lo)),
        (1e-9f64..1e3).prop_map(move |d| hi + d * unit(hi)),
    ]
}

/// One field set out of range, with the index of the field.
fn invalid_field() -> impl Strategy<Value = (usize, f64)> {
    (0..fields().len()).prop_flat_map(|i| {
        let f = &fields()[i];
        (Just(i), out_of_range(f.lo, f.lo_open, f.hi))
    })
}

/// The default simulator a few steps into its run (built once).
fn running_simulator() -> Simulator {
    static SIM: std::sync::OnceLock<Simulator> = std::sync::OnceLock::new();
    SIM.get_or_init(|| {
        let mut sim = Params::default().build().unwrap();
        sim.run_steps(3).unwrap();
        sim
    })
    .clone()
}

/// Asserts that `result` is InvalidParam naming `name` with `value` in its message.
fn assert_invalid<T>(result: Result<T, SimError>, name: &str) -> Result<(), TestCaseError> {
    match result {
        Err(err @ SimError::InvalidParam { name: got, .. }) => {
            prop_assert_eq!(got, name, "{}", err);
            prop_assert!(!err.is_numerical());
            prop_assert!(err.to_string().contains(name));
            Ok(())
        }
        Err(other) => Err(TestCaseError::fail(format!("{name}: expected InvalidParam, got {other}"))),
        Ok(_) => Err(TestCaseError::fail(format!("{name}: accepted"))),
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(512))]

    /// Validation (lib docs, params.rs): every out-of-range field of RobotParams,
    /// ControllerParams, IntegrationParams and Gait is refused as InvalidParam naming it, and a
    /// switch request with such a gait leaves a running simulator unchanged.
    #[test]
    fn out_of_range_parameters_are_rejected_by_name((index, value) in invalid_field()) {
        let field = &fields()[index];
        let mut params = Params::default();
        (field.set)(&mut params, value);
        assert_invalid(params.build(), field.name)?;
        if matches!(field.name, "w" | "L") {
            let mut sim = running_simulator();
            let before = (sim.state().to_vec(), sim.trace().clone(), sim.pending_switch());
            let result = sim.request_switch(params.gait, 1.0, snake_core::SwitchRule::Continuous, snake_core::Infeasible::Defer);
            assert_invalid(result, field.name)?;
            prop_assert_eq!((sim.state().to_vec(), sim.trace().clone(), sim.pending_switch()), before);
        }
    }

    /// Validation of the link count: n outside 3..=256 is refused as InvalidParam naming n.
    #[test]
    fn link_count_out_of_range_is_rejected(n in prop_oneof![0usize..3, 257usize..100_000]) {
        let params = Params { robot: RobotParams { n, ..RobotParams::default() }, ..Params::default() };
        assert_invalid(params.build(), "n")?;
    }
}

/// The boundaries themselves pass validation (closed ends and the upper ends of open ranges).
#[test]
fn range_boundaries_are_accepted() {
    for field in fields() {
        let ends = if field.lo_open { vec![field.hi] } else { vec![field.lo, field.hi] };
        for value in ends {
            let mut p = Params::default();
            (field.set)(&mut p, value);
            let valid = p.robot.validate().and(p.ctrl.validate()).and(p.integ.validate());
            assert_eq!(
                valid.and(Gait::new(p.gait.w, p.gait.quarter_length).map(|_| ())),
                Ok(()),
                "{} = {value}",
                field.name
            );
        }
    }
    for n in [3, 256] {
        assert_eq!(RobotParams { n, ..RobotParams::default() }.validate(), Ok(()), "n = {n}");
    }
}

/// Every link count that validation accepts can be simulated: the default robot with n links
/// takes a step. n = 2 has one joint, so B B^T is singular and the zeroing controller, which
/// needs rank B = 2, cannot run: validation must refuse it.
#[test]
fn every_accepted_link_count_can_take_a_step() {
    for n in [2, 3, 4] {
        let params = Params { robot: RobotParams { n, ..RobotParams::default() }, ..Params::default() };
        match params.build() {
            Ok(mut sim) => assert_eq!(sim.step(), Ok(()), "n = {n} was accepted"),
            Err(err) => assert!(matches!(err, SimError::InvalidParam { name: "n", .. }), "n = {n}: {err}"),
        }
    }
}

// ------------------------------------------------------------------------------------------
// Divergence bounds (docs/model.md §9)
// ------------------------------------------------------------------------------------------

/// The designer's robots (n 6-16, l 0.3-0.7, speed 0.5-1.5) of masses 0.2-5 kg under the env's
/// controller (torque limit 10 N m) at the env's and finer steps.
fn env_robot() -> impl Strategy<Value = (RobotParams, ControllerParams, IntegrationParams)> {
    (6usize..=16, 0.3f64..0.7, 0.2f64..5.0, 0.5f64..1.5, prop::sample::select(vec![0.005, 0.02, 0.05])).prop_map(
        |(n, l, m, speed, dt)| {
            let robot = RobotParams { n, l, m, ..RobotParams::default() };
            let ctrl = ControllerParams { speed, torque_limit: Some(10.0), ..ControllerParams::default() };
            (robot, ctrl, IntegrationParams { dt })
        },
    )
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(24))]

    /// A sound run stays far inside its divergence bounds: these robots, switched every 2 s to
    /// random gaits of the env's action ranges (w 0.35-1.1, L 1-4 m, deferred where infeasible),
    /// never fail a step over 40 s, and their largest head speed stays below 1/4 of its bound,
    /// head link rate, kinetic energy and joint power below 1e-2 of theirs (measured: 0.11,
    /// 7e-3, 5e-4 and 5e-6).
    #[test]
    fn sound_runs_stay_far_inside_the_divergence_bounds(
        (robot, ctrl, integ) in env_robot(),
        phase in 0.0f64..6.3,
        switches in prop::collection::vec((0.35f64..1.1, 1.0f64..4.0, 0.0f64..1.0), 20),
    ) {
        let mut sim = Simulator::new(robot, ctrl, integ, Gait::default(), phase, [0.0, 0.0]).unwrap();
        let b = *sim.bounds();
        let every = (2.0 / integ.dt).round() as usize;
        let mut worst = [0.0f64; 4];
        for k in 0..20 * every {
            if k % every == 0 {
                let (w, quarter_length, ahead) = switches[k / every];
                let at = sim.eta() + ahead;
                sim.request_switch(Gait { w, quarter_length }, at, SwitchRule::Continuous, Infeasible::Defer).unwrap();
            }
            let work = sim.work()[1];
            sim.step().unwrap();
            let d = sim.diagnostics().unwrap();
            let ratios = [
                sim.nu()[0].abs() / b.speed,
                sim.nu()[1].abs() / b.rate,
                d.kinetic_energy / b.kinetic_energy,
                (sim.work()[1] - work) / integ.dt / b.power,
            ];
            for (w, r) in worst.iter_mut().zip(ratios) {
                *w = w.max(r);
            }
        }
        prop_assert!(worst[0] < 0.25 && worst[1..].iter().all(|&r| r < 1e-2), "{worst:?}");
    }
}
