//! Model error (docs/model.md §3, "Model error"): the controller computes its torques (paper
//! eq. 11) with its own masses and frictions, the plant integrates with the true ones. The
//! physics must stay honest: no slip, the energy identity with the torques actually applied
//! (clipped), the torque limit never exceeded; and the tracking error is nonzero but bounded.

use snake_core::{
    ControllerParams, Gait, Infeasible, IntegrationParams, ModelError, RobotParams, Simulator, SwitchRule,
};

fn gait(w: f64, quarter_length: f64) -> Gait {
    Gait::new(w, quarter_length).expect("valid gait")
}

/// The env's controller (V = 1 m/s) with the given torque limit, 5 ms steps.
fn simulator(robot: RobotParams, limit: Option<f64>, error: ModelError) -> Simulator {
    simulator_with_step(robot, limit, error, IntegrationParams::default().dt)
}

fn simulator_with_step(robot: RobotParams, limit: Option<f64>, error: ModelError, dt: f64) -> Simulator {
    let ctrl = ControllerParams { speed: 1.0, torque_limit: limit, ..ControllerParams::default() };
    let integ = IntegrationParams { dt };
    let mut sim = Simulator::new(robot, ctrl, integ, Gait::default(), 0.4, [0.0, 0.0]).unwrap();
    sim.set_model_error(error).unwrap();
    sim
}

/// Continuous switches of amplitude and cycle length (one deferred), as the physics tests'.
const SWITCHES: [(f64, f64, f64); 4] = [(0.6, 1.8, 4.0), (0.9, 3.0, 9.0), (0.3, 2.2, 17.0), (0.785, 2.5, 24.0)];

/// What a controlled run measured.
#[derive(Debug, Default)]
struct Run {
    /// Largest |F1| (m) and |F2| (m) after the first 2 s.
    f1: f64,
    f2: f64,
    slip: f64,
    /// Largest |KE(t) - KE(0) - (W_in - W_diss)| relative to KE(0) + |W| + W_diss.
    energy: f64,
    /// Largest |u_i| seen, N m, and the steps in which the simulator reported a clipped torque.
    torque: f64,
    saturated_steps: usize,
    steps: usize,
}

/// Run `sim` for `seconds`, through [`SWITCHES`] if `switched`.
fn run(sim: &mut Simulator, seconds: f64, switched: bool) -> Run {
    let ke0 = sim.diagnostics().unwrap().kinetic_energy;
    let mut queue = SWITCHES[..if switched { SWITCHES.len() } else { 0 }].iter();
    let mut r = Run::default();
    let steps = (seconds / sim.dt()).round() as usize;
    for _ in 0..steps {
        if sim.pending_switch().is_none() {
            if let Some(&(w, l, at)) = queue.next() {
                sim.request_switch(gait(w, l), at, SwitchRule::Continuous, Infeasible::Defer).unwrap();
            }
        }
        sim.step().expect("step");
        r.steps += 1;
        r.saturated_steps += usize::from(sim.saturated());
        let d = sim.diagnostics().unwrap();
        let [w_in, w_abs, w_diss] = sim.work();
        r.energy = r.energy.max((d.kinetic_energy - ke0 - (w_in - w_diss)).abs() / (ke0 + w_abs + w_diss));
        r.slip = r.slip.max(d.slip_residual);
        r.torque = d.torque.iter().fold(r.torque, |m, u| m.max(u.abs()));
        if sim.time() > 2.0 {
            r.f1 = r.f1.max(d.control.f1.abs());
            r.f2 = r.f2.max(d.control.f2.abs());
        }
    }
    assert!(queue.next().is_none() && sim.pending_switch().is_none(), "every switch fired");
    r
}

/// M and h are linear in (m, J) and D in (c_t, c_r), so a controller that believes the masses
/// twice and the frictions half the plant's computes, bit for bit (scaling by powers of two is
/// exact), the torques of the exact controller of a robot that has them; a plant of the true
/// robot then moves differently from that robot.
#[test]
fn the_controller_computes_with_its_own_masses_and_frictions() {
    let plant = RobotParams::default();
    let believed = RobotParams { m: 2.0 * plant.m, c_t: 0.5 * plant.c_t, c_r: 0.5 * plant.c_r, ..plant };
    let error = ModelError { mass_scale: 2.0, friction_scale: 0.5 };
    let mut wrong = simulator(plant, None, error);
    let mut exact = simulator(believed, None, ModelError::EXACT);
    let (a, b) = (wrong.diagnostics().unwrap(), exact.diagnostics().unwrap());
    assert!(a.torque.iter().any(|u| u.abs() > 1e-3), "{:?}", a.torque);
    assert_eq!(
        a.torque.iter().map(|u| u.to_bits()).collect::<Vec<_>>(),
        b.torque.iter().map(|u| u.to_bits()).collect::<Vec<_>>()
    );
    // The same torques on the lighter plant accelerate it more: the accelerations differ.
    assert!((a.nudot[1] - b.nudot[1]).abs() > 1e-3 * b.nudot[1].abs(), "{:?} {:?}", a.nudot, b.nudot);
    // The exact controller's accelerations are the desired ones, the mistaken one's are not.
    let off = |d: &snake_core::Diagnostics| (d.nudot[1] - d.control.nudot_desired[1]).abs();
    assert!(off(&b) < 1e-9 && off(&a) > 1e-3, "{} {}", off(&b), off(&a));
    // Scales of 1 are the exact model, bit for bit, through a switched run.
    let mut default = simulator(plant, Some(5.0), ModelError::EXACT);
    let mut explicit = simulator(plant, Some(5.0), ModelError::default());
    explicit.set_model_error(ModelError { mass_scale: 1.0, friction_scale: 1.0 }).unwrap();
    run(&mut default, 30.0, true);
    run(&mut explicit, 30.0, true);
    let bits = |s: &Simulator| s.state().iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    assert_eq!(bits(&default), bits(&explicit));
    // A scale outside [0.5, 2] is refused by name, and changes nothing.
    for (bad, name) in [
        (ModelError { mass_scale: 2.5, friction_scale: 1.0 }, "controller_mass_scale"),
        (ModelError { mass_scale: 1.0, friction_scale: 0.25 }, "controller_friction_scale"),
        (ModelError { mass_scale: f64::NAN, friction_scale: 1.0 }, "controller_mass_scale"),
    ] {
        let e = wrong.set_model_error(bad).unwrap_err();
        assert!(e.to_string().contains(name) && e.to_string().contains("[0.5, 2]"), "{e}");
        assert_eq!(*wrong.model().model_error(), error);
    }
}

/// With masses and frictions off by x0.5-2 (no torque limit) the head leaves its trace in the
/// steady gait (which the exact controller holds to round-off), by a bounded amount, also
/// through switches (whose slope jump gives the exact controller a transient too); the wheels
/// still do not slip, and the energy identity holds with the torques the plant received.
#[test]
fn a_mistaken_controller_tracks_with_a_bounded_error_and_the_physics_holds() {
    let plant = RobotParams::default();
    let exact = run(&mut simulator(plant, None, ModelError::EXACT), 20.0, false);
    let exact_switched = run(&mut simulator(plant, None, ModelError::EXACT), 40.0, true);
    eprintln!("exact: {exact:?}\n  switched: {exact_switched:?}");
    assert!(exact.f1 < 1e-9 && exact.f2 < 1e-9, "{exact:?}");
    for (mass_scale, friction_scale) in [(2.0, 0.5), (0.5, 2.0), (2.0, 2.0), (0.5, 0.5)] {
        let error = ModelError { mass_scale, friction_scale };
        let steady = run(&mut simulator(plant, None, error), 20.0, false);
        // Through switches at 2.5 ms (at 5 ms the energy residual is 5e-9: RK4's error, which
        // falls 16-fold per halving of the step as the torque limit's test shows).
        let switched = run(&mut simulator_with_step(plant, None, error, 2.5e-3), 40.0, true);
        eprintln!("{error:?}: {steady:?}\n  switched: {switched:?}");
        assert!(steady.f1.max(steady.f2) > 1e-3, "the error must show: {steady:?}");
        for r in [&steady, &switched] {
            assert!(r.f1 < 0.1 && r.f2 < 0.5, "bounded tracking error: {r:?}");
            assert!(r.slip < 1e-12, "slip residual {}", r.slip);
            assert!(r.energy < 1e-9, "energy residual {}", r.energy);
            assert_eq!(r.saturated_steps, 0, "no limit, nothing clipped");
        }
    }
}

/// Under the torque limit of 5 N m (links of 3 kg, believed twice as heavy: the largest
/// torques) the limit clips (the simulator reports it) but is never exceeded, the energy identity
/// holds with the clipped torques, and the head stays near its trace.
#[test]
fn the_torque_limit_clips_but_is_never_exceeded() {
    let limit = 5.0;
    let error = ModelError { mass_scale: 2.0, friction_scale: 0.5 };
    let robot = RobotParams { m: 3.0, ..RobotParams::default() };
    let r = run(&mut simulator(robot, Some(limit), error), 40.0, true);
    let fine = run(&mut simulator_with_step(robot, Some(limit), error, 2.5e-3), 40.0, true);
    eprintln!("limited: {r:?}\n  at 2.5 ms: {fine:?}");
    assert!(r.saturated_steps > 0 && r.saturated_steps < r.steps, "{r:?}");
    assert!(r.torque <= limit, "{r:?}");
    assert_eq!(r.torque, limit, "the limit was reached at a step's end too: {r:?}");
    assert!(r.slip < 1e-12 && r.f1 < 0.1 && r.f2 < 0.1, "{r:?}");
    // The identity holds to the integrator's accuracy: 7.6e-9 at 5 ms, 16 times less at 2.5 ms
    // (RK4's fourth order, which the clipping's kinks do not spoil here).
    assert!(fine.torque <= limit && fine.saturated_steps > 0, "{fine:?}");
    assert!(fine.energy < 1e-9 && r.energy > 8.0 * fine.energy, "{r:?} {fine:?}");
}
