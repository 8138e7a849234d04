//! The steady-gait initial condition: the body shape of a snake that has followed its serpenoid
//! for ever. The passive chain is purely kinematic given the head's path (docs/model.md §2),
//! so the shape is found by following the head along the trace in arc length (RK4) from far
//! behind until the start-up transient has died out.
//!
//! The shape is periodic in the head's phase, so [`SteadyGait`] follows the lead-in once and
//! keeps the shapes at sample phases over one cycle; the shape at any phase is then the sample
//! behind it followed less than one sample spacing. An episode's restart costs a few RK4 steps in
//! arc length instead of a lead-in of several body lengths.

use std::f64::consts::TAU;

use crate::error::SimResult;
use crate::params::{Gait, RobotParams};
use crate::trace::Serpenoid;

/// Body shapes of the steady gait on one serpenoid, sampled over one cycle.
#[derive(Debug, Clone, PartialEq)]
pub struct SteadyGait {
    robot: RobotParams,
    gait: Gait,
    /// Arc length between samples, m.
    spacing: f64,
    /// Sample j (n link angles each) is the shape with the head at phase k * j * spacing.
    shapes: Vec<f64>,
}

impl SteadyGait {
    pub fn new(robot: RobotParams, gait: Gait) -> SimResult<Self> {
        robot.validate()?;
        let gait = Gait::new(gait.w, gait.quarter_length)?;
        let serp = Serpenoid::new(gait, 0.0);
        // Each link trails the previous one like a trailer: the transient of the straight start
        // dies out over some tens of link lengths of travel, whatever the cycle length (measured
        // at n = 10: 1e-7 rad after 20 links, round-off after 30).
        let lead_in = (4.0 * robot.body_length()).max(80.0 * robot.l);
        // At most half a link (l) between samples: a restart follows at most 40 RK4 steps.
        let samples = (serp.cycle_length() / robot.l).ceil().clamp(1.0, 4096.0) as usize;
        let spacing = serp.cycle_length() / samples as f64;
        let n = robot.n;
        let mut theta = vec![serp.angle(-lead_in); n];
        let mut scratch = FollowScratch::new(n);
        follow(&robot, &serp, -lead_in, 0.0, &mut theta, &mut scratch);
        let mut shapes = Vec::with_capacity(samples * n);
        for j in 0..samples {
            if j > 0 {
                let s = j as f64 * spacing;
                follow(&robot, &serp, s - spacing, s, &mut theta, &mut scratch);
            }
            shapes.extend_from_slice(&theta);
        }
        Ok(Self { robot, gait, spacing, shapes })
    }

    pub fn robot(&self) -> &RobotParams {
        &self.robot
    }
    pub fn gait(&self) -> Gait {
        self.gait
    }

    /// Link angles (n) of the steady body with the head at phase `psi` (theta_d = w sin(psi)),
    /// with `scratch` made for this robot's n (no allocation; a smaller one panics).
    pub fn body_angles(&self, psi: f64, theta: &mut [f64], scratch: &mut FollowScratch) {
        let n = self.robot.n;
        let serp = Serpenoid::new(self.gait, 0.0);
        // The head at phase psi is at arc length psi / k of the phase-0 serpenoid.
        let s = psi.rem_euclid(TAU) / serp.k;
        let j = ((s / self.spacing) as usize).min(self.shapes.len() / n - 1);
        theta.copy_from_slice(&self.shapes[j * n..(j + 1) * n]);
        follow(&self.robot, &serp, j as f64 * self.spacing, s, theta, scratch);
        theta[0] = Serpenoid::new(self.gait, psi).angle(0.0);
    }
}

/// Buffers of a follow along the trace: RK4's four stage rates and a stage's angles, n each.
#[derive(Debug, Clone)]
pub struct FollowScratch(Vec<f64>);

impl FollowScratch {
    /// Buffers for a robot of `n` links.
    pub fn new(n: usize) -> Self {
        Self(vec![0.0; 5 * n])
    }
}

/// Follow the head along `gait` from arc length `from` to `to` (RK4 in arc length, steps of at
/// most l / 40: RK4's error in the shape is then below 1e-7 rad), carrying the link angles
/// `theta` with it; theta[0] is the trace's angle.
fn follow(robot: &RobotParams, gait: &Serpenoid, from: f64, to: f64, theta: &mut [f64], scratch: &mut FollowScratch) {
    follow_in_steps(robot, gait, from, to, 0.025 * robot.l, theta, scratch)
}

fn follow_in_steps(
    robot: &RobotParams,
    gait: &Serpenoid,
    from: f64,
    to: f64,
    max_ds: f64,
    theta: &mut [f64],
    scratch: &mut FollowScratch,
) {
    let n = robot.n;
    let l = robot.l;
    let steps = ((to - from) / max_ds).ceil() as usize;
    if steps == 0 {
        theta[0] = gait.angle(to);
        return;
    }
    let ds = (to - from) / steps as f64;
    // d theta_{i+1} / d s with the head at unit speed (docs/model.md §2 recursion).
    let rates = |s: f64, th: &[f64], out: &mut [f64]| {
        let (_, dth1, _) = gait.angle_derivs(s);
        let (mut v, mut w) = (1.0, dth1);
        out[0] = 0.0;
        for i in 0..n - 1 {
            let phi = th[i] - th[i + 1];
            let (sp, cp) = phi.sin_cos();
            let (v_next, w_next) = (v * cp + l * w * sp, v * sp / l - w * cp);
            out[i + 1] = w_next;
            (v, w) = (v_next, w_next);
        }
    };
    let mut s = from;
    theta[0] = gait.angle(s);
    let (k1, rest) = scratch.0.split_at_mut(n);
    let (k2, rest) = rest.split_at_mut(n);
    let (k3, rest) = rest.split_at_mut(n);
    let (k4, tmp) = rest.split_at_mut(n);
    let tmp = &mut tmp[..n];
    for _ in 0..steps {
        let stage = |th: &[f64], k: &[f64], h: f64, sh: f64, out: &mut [f64]| {
            for i in 0..n {
                out[i] = th[i] + h * k[i];
            }
            out[0] = gait.angle(sh);
        };
        rates(s, theta, k1);
        stage(theta, k1, 0.5 * ds, s + 0.5 * ds, tmp);
        rates(s + 0.5 * ds, tmp, k2);
        stage(theta, k2, 0.5 * ds, s + 0.5 * ds, tmp);
        rates(s + 0.5 * ds, tmp, k3);
        stage(theta, k3, ds, s + ds, tmp);
        rates(s + ds, tmp, k4);
        for i in 1..n {
            theta[i] += ds / 6.0 * (k1[i] + 2.0 * (k2[i] + k3[i]) + k4[i]);
        }
        s += ds;
        theta[0] = gait.angle(s);
    }
    theta[0] = gait.angle(to);
}

#[cfg(test)]
mod tests {
    use super::*;

    fn worst_gap(a: &[f64], b: &[f64]) -> f64 {
        a.iter().zip(b).fold(0.0f64, |m, (x, y)| m.max((x - y).abs()))
    }

    /// The lead-in suffices for short and long cycles, and the sampled shapes lose nothing: the
    /// shape at any phase equals the one found by following the trace eight body lengths from a
    /// straight body, directly at that phase in eight times finer steps, to RK4's own error in
    /// arc length (at steps of l / 10 it was up to 1e-5 rad).
    #[test]
    fn steady_shape_at_any_phase_matches_a_long_direct_follow() {
        for (n, quarter_length) in [(10, 1.0), (10, 2.5), (10, 40.0), (10, 1000.0), (3, 1.0), (40, 2.5)] {
            let robot = RobotParams { n, ..RobotParams::default() };
            let gait = Gait { w: 0.6, quarter_length };
            let steady = SteadyGait::new(robot, gait).unwrap();
            for psi in [0.0, 0.7, 3.0, -2.2, std::f64::consts::TAU - 1e-4, 1e5] {
                let (mut sampled, mut direct) = (vec![0.0; n], vec![0.0; n]);
                steady.body_angles(psi, &mut sampled, &mut FollowScratch::new(n));
                let serp = Serpenoid::new(gait, psi);
                let lead_in = 8.0 * robot.body_length();
                direct.fill(serp.angle(-lead_in));
                follow_in_steps(
                    &robot,
                    &serp,
                    -lead_in,
                    0.0,
                    0.003125 * robot.l,
                    &mut direct,
                    &mut FollowScratch::new(n),
                );
                let worst = worst_gap(&sampled, &direct);
                assert!(worst < 1e-7, "n = {n}, L = {quarter_length}, psi = {psi}: {worst:e}");
                assert_eq!(sampled[0], serp.angle(0.0));
            }
        }
    }

    /// Phases a whole cycle apart give the same body, and the body is that of the sample when
    /// the phase is one.
    #[test]
    fn steady_shape_is_periodic_in_phase() {
        let robot = RobotParams::default();
        let steady = SteadyGait::new(robot, Gait::default()).unwrap();
        let (mut a, mut b) = (vec![0.0; robot.n], vec![0.0; robot.n]);
        let scratch = &mut FollowScratch::new(robot.n);
        steady.body_angles(0.0, &mut a, scratch);
        assert_eq!(a[1..], steady.shapes[1..robot.n]);
        steady.body_angles(1.3, &mut a, scratch);
        steady.body_angles(1.3 + TAU, &mut b, scratch);
        assert!(worst_gap(&a, &b) < 1e-12);
    }
}
