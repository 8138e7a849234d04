//! Divergence bounds (docs/model.md §9): limits that the controlled robot's state stays far
//! inside while the integration is sound, derived from the robot's and the controller's
//! parameters. The integrator checks them at every RK4 stage and at the end of every step; a
//! state beyond them is a numerical failure ([`SimError::Diverged`]) and the step leaves the
//! state at the last good one, so no reward or observation is ever computed from a diverged state.
//!
//! The controller keeps the head on its trace at the reference speed V (F2 = 0: v = V) with the
//! head link turning at theta_d' v = w k cos(k eta + psi) v, at most W_MAX k_max V with the
//! sharpest gait the simulator allows (k_max = pi / (2 L_MIN)). The bounds are
//! [`Bounds::FACTOR`] = 10 times those speeds, the kinetic energy they give every link, and the
//! joint power that energy allows under the torque limit (or, without one, a generous one from
//! that energy, the controller's gains and the friction at those speeds): a diverging RK4 step
//! grows by orders of magnitude per step, a sound one stays far inside them (checked over random
//! robots, gaits and switches in `tests/properties.rs`).

use crate::error::{SimError, SimResult};
use crate::params::{ControllerParams, Gait, ModelError, RobotParams};

/// The divergence bounds of one robot and controller; see the module documentation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Bounds {
    /// |v|, the head wheel's rolling speed (so |eta_1| and the head's position change at most
    /// this fast), m/s: FACTOR V.
    pub speed: f64,
    /// |omega|, the head link's rate, rad/s: `speed` W_MAX k_max.
    pub rate: f64,
    /// The kinetic energy, J: n/2 (m speed^2 + J rate^2), every link moving at `speed` and
    /// turning at `rate`.
    pub kinetic_energy: f64,
    /// The joint power sum |u_i phidot_i|, W. With a torque limit tau, what the other bounds
    /// imply: 2 (n - 1) tau sqrt(2 kinetic_energy / J) (no link turns faster than
    /// sqrt(2 KE / J), so no joint faster than twice that). Without one, FACTOR^2 x
    /// `kinetic_energy` (`rate` + g), the bound energy turned over at the bound rate and at the
    /// controller's, g = alpha + sqrt(beta) + vartheta + sqrt(xi) (no error dynamics of F1 or F2
    /// is faster), plus the friction of every link at the bound speeds, n (c_t speed^2 + c_r
    /// rate^2): unlimited torques after a naive switch's jump of theta_d reach 1/40 of it.
    pub power: f64,
    /// |x| of the head wheel and of the trace's axis (the trace position across the course), m;
    /// infinite for the simulator on its own, [`Bounds::LATERAL`] in the env.
    pub lateral: f64,
}

impl Bounds {
    /// How far beyond the steady gait's speeds the bounds lie.
    pub const FACTOR: f64 = 10.0;
    /// The env's bound on the trace position across the course, m: the extent of its scenes
    /// (obstacle x within +-1e4 m).
    pub const LATERAL: f64 = 1e4;

    /// The bounds of `robot` under `ctrl`, without a lateral bound.
    pub fn new(robot: &RobotParams, ctrl: &ControllerParams) -> Self {
        Self::with_model_error(robot, ctrl, &ModelError::EXACT)
    }

    /// The bounds of `robot` under `ctrl` computing its torques with `model_error`: without a
    /// torque limit, the power bound grows by the largest scale of the controller's model (its
    /// K of paper eq. 11 is at most that many times the exact model's); otherwise as `new`.
    pub fn with_model_error(robot: &RobotParams, ctrl: &ControllerParams, model_error: &ModelError) -> Self {
        let speed = Self::FACTOR * ctrl.speed;
        let rate = speed * Gait::W_MAX * std::f64::consts::FRAC_PI_2 / Gait::L_MIN;
        let n = robot.n as f64;
        let kinetic_energy = 0.5 * n * (robot.m * speed * speed + robot.inertia() * rate * rate);
        let power = match ctrl.torque_limit {
            Some(tau) => 2.0 * (n - 1.0) * tau * (2.0 * kinetic_energy / robot.inertia()).sqrt(),
            None => {
                let gains = ctrl.alpha + ctrl.beta.sqrt() + ctrl.vartheta + ctrl.xi.sqrt();
                let friction = n * (robot.c_t * speed * speed + robot.c_r * rate * rate);
                (Self::FACTOR * Self::FACTOR * kinetic_energy * (rate + gains) + friction) * model_error.largest_scale()
            }
        };
        Self { speed, rate, kinetic_energy, power, lateral: f64::INFINITY }
    }

    /// Refuse head speeds (v, omega) beyond the bounds (NaN included).
    #[inline(always)]
    pub fn check_speeds(&self, t: f64, nu: [f64; 2]) -> SimResult<()> {
        if nu[0].abs() <= self.speed && nu[1].abs() <= self.rate {
            Ok(())
        } else {
            Err(self.speeds_error(t, nu))
        }
    }

    /// Refuse speeds, kinetic energy `ke` beyond the bounds (NaN included).
    #[inline(always)]
    pub fn check_motion(&self, t: f64, nu: [f64; 2], ke: f64) -> SimResult<()> {
        if nu[0].abs() <= self.speed && nu[1].abs() <= self.rate && ke <= self.kinetic_energy {
            Ok(())
        } else {
            Err(self.motion_error(t, nu, ke))
        }
    }

    /// Refuse a joint power beyond the bound (NaN included).
    #[inline(always)]
    pub fn check_power(&self, t: f64, power: f64) -> SimResult<()> {
        if power <= self.power {
            Ok(())
        } else {
            Err(diverged(t, "joint power sum |u phidot|", power, self.power))
        }
    }

    /// Refuse a head or trace axis position `x` across the course beyond the lateral bound.
    #[inline(always)]
    pub fn check_lateral(&self, t: f64, what: &'static str, x: f64) -> SimResult<()> {
        if x.abs() <= self.lateral {
            Ok(())
        } else {
            Err(diverged(t, what, x, self.lateral))
        }
    }

    #[cold]
    #[inline(never)]
    fn speeds_error(&self, t: f64, nu: [f64; 2]) -> SimError {
        if nu[0].abs() <= self.speed {
            diverged(t, "head link rate omega", nu[1], self.rate)
        } else {
            diverged(t, "head speed v", nu[0], self.speed)
        }
    }

    #[cold]
    #[inline(never)]
    fn motion_error(&self, t: f64, nu: [f64; 2], ke: f64) -> SimError {
        match self.check_speeds(t, nu) {
            Err(e) => e,
            Ok(()) => diverged(t, "kinetic energy", ke, self.kinetic_energy),
        }
    }
}

fn diverged(t: f64, what: &'static str, value: f64, bound: f64) -> SimError {
    SimError::Diverged { t, what, value, bound }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The default robot's bounds, by their formulas: 10 V, 10 V W_MAX pi / (2 L_MIN), the
    /// energy of every link at them, and the power.
    #[test]
    fn the_default_bounds_follow_their_formulas() {
        let (robot, ctrl) = (RobotParams::default(), ControllerParams::default());
        let b = Bounds::new(&robot, &ctrl);
        assert_eq!(b.speed, 5.0);
        assert!((b.rate - 5.0 * 1.5 * 15.707963267948966).abs() < 1e-12);
        let j = 1.0 / 12.0;
        assert!((b.kinetic_energy - 5.0 * (25.0 + j * b.rate * b.rate)).abs() < 1e-9);
        let friction = 10.0 * (0.1 * 25.0 + 0.01 * b.rate * b.rate);
        assert_eq!(b.power, 100.0 * b.kinetic_energy * (b.rate + 4.0 + 2.0 + 2.0 + 1.0) + friction);
        let limited = Bounds::new(&robot, &ControllerParams { torque_limit: Some(10.0), ..ctrl });
        assert_eq!(limited.power, 2.0 * 9.0 * 10.0 * (2.0 * b.kinetic_energy * 12.0).sqrt());
        assert_eq!(b.lateral, f64::INFINITY);
        assert!(b.check_motion(0.0, [5.0, -b.rate], b.kinetic_energy).is_ok());
        for (nu, ke) in [([5.1, 0.0], 0.0), ([0.0, b.rate * 1.01], 0.0), ([0.0, 0.0], 1e9), ([f64::NAN, 0.0], 0.0)] {
            assert!(matches!(b.check_motion(2.0, nu, ke), Err(SimError::Diverged { t: 2.0, .. })), "{nu:?} {ke}");
        }
        assert!(b.check_power(0.0, f64::NAN).is_err() && b.check_lateral(0.0, "x", f64::NAN).is_err());
    }
}
