//! Reduced dynamics of the wheeled snake in one O(n) pass (docs/model.md §2).
//!
//! The n no-slip wheel constraints leave two generalized speeds nu = (v, omega): the rolling
//! speed of wheel 1 and the head link's angular rate. Every wheel speed v_i = a_i . nu and link
//! rate thetadot_i = b_i . nu follows from a forward recursion along the body, and so do the
//! velocity-product terms p_i, r_i of their derivatives. Kane's equations then give the 2 x 2
//! system of paper eq. 2,
//!
//! ```text
//! M nudot + h + D nu = B u,   M = sum m a a^T + J b b^T,   h = sum m a p + J b r,
//!                             D = sum c_t a a^T + c_r b b^T,   B = [b_i - b_{i+1}]
//! ```
//!
//! in which the wheels' side forces and the joint reactions never appear. The pass allocates
//! nothing: it writes into a [`Scratch`] sized once for n links.

use crate::fastmath;
use crate::lanes::{MulAdd, Separate, F2};
use crate::params::RobotParams;

/// A 2-vector.
pub type Vec2 = [f64; 2];
/// A symmetric or general 2 x 2 matrix, row-major.
pub type Mat2 = [[f64; 2]; 2];

/// Per-link buffers of one evaluation, reused across steps.
#[derive(Debug, Clone)]
pub struct Scratch {
    /// sin and cos of each absolute angle theta_i.
    pub sin_theta: Vec<f64>,
    pub cos_theta: Vec<f64>,
    /// b_i: thetadot_i = b_i . nu.
    pub b: Vec<Vec2>,
    /// Rolling speed v_i of each wheel, m/s.
    pub wheel_speed: Vec<f64>,
    /// Angular rate thetadot_i of each link, rad/s.
    pub link_rate: Vec<f64>,
    /// Joint torques u_i, N m (written by the controller).
    pub torque: Vec<f64>,
    /// Per link, the lane pairs of the recursion ((a_i0, b_i0), (a_i1, b_i1), (p_i, r_i),
    /// (v_i, thetadot_i)), summed in a second pass.
    lanes: Vec<[Vec2; 4]>,
}

impl Scratch {
    pub fn new(n: usize) -> Self {
        Self {
            sin_theta: vec![0.0; n],
            cos_theta: vec![0.0; n],
            b: vec![[0.0; 2]; n],
            wheel_speed: vec![0.0; n],
            link_rate: vec![0.0; n],
            torque: vec![0.0; n - 1],
            lanes: vec![[[0.0; 2]; 4]; n],
        }
    }

    /// Zero every buffer, as `new` leaves them.
    pub fn clear(&mut self) {
        for buffer in
            [&mut self.sin_theta, &mut self.cos_theta, &mut self.wheel_speed, &mut self.link_rate, &mut self.torque]
        {
            buffer.fill(0.0);
        }
        self.b.fill([0.0; 2]);
        self.lanes.fill([[0.0; 2]; 4]);
    }

    /// Column i of B: b_i - b_{i+1}.
    #[inline]
    pub fn b_column(&self, i: usize) -> Vec2 {
        [self.b[i][0] - self.b[i + 1][0], self.b[i][1] - self.b[i + 1][1]]
    }

    /// Relative joint rate phidot_i = thetadot_i - thetadot_{i+1}.
    #[inline]
    pub fn joint_rate(&self, i: usize) -> f64 {
        self.link_rate[i] - self.link_rate[i + 1]
    }

    /// The buffers as slices for n links, their lengths checked once.
    #[inline(always)]
    pub(crate) fn links(&mut self, n: usize) -> Links<'_> {
        assert!(n >= 1, "no links");
        Links {
            sin: &mut self.sin_theta[..n],
            cos: &mut self.cos_theta[..n],
            b: &mut self.b[..n],
            v: &mut self.wheel_speed[..n],
            w: &mut self.link_rate[..n],
            torque: &mut self.torque[..n - 1],
            lanes: &mut self.lanes[..n],
        }
    }
}

/// A [`Scratch`] as slices of n links (n - 1 joints) for the hot path: taken once per step, so
/// that no length is checked again inside it.
pub(crate) struct Links<'a> {
    pub sin: &'a mut [f64],
    pub cos: &'a mut [f64],
    pub b: &'a mut [Vec2],
    pub v: &'a mut [f64],
    pub w: &'a mut [f64],
    pub torque: &'a mut [f64],
    lanes: &'a mut [[Vec2; 4]],
}

/// The 2 x 2 terms of paper eq. 2 at one state, plus G = B B^T for the controller.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Terms {
    pub mass: Mat2,
    pub bias: Vec2,
    pub damping: Mat2,
    pub gram: Mat2,
}

impl Terms {
    /// A cheap sufficient test of `sigma_min() >= threshold` (no square root or division):
    /// true only if G - (threshold^2 + margin) I is positive definite, with a margin of 1e-12
    /// trace(G) that covers the round-off of both computations. False means "not sure".
    #[inline]
    pub fn sigma_min_surely_at_least(&self, threshold: f64) -> bool {
        let [[a, b], [_, d]] = self.gram;
        let t2 = threshold * threshold + 1e-12 * (a + d);
        let (a2, d2) = (a - t2, d - t2);
        a2 > 0.0 && a2 * d2 > b * b
    }

    /// Smallest singular value of B: sqrt of the smaller eigenvalue of G = B B^T.
    #[inline]
    pub fn sigma_min(&self) -> f64 {
        let [[a, b], [_, d]] = self.gram;
        let half_trace = 0.5 * (a + d);
        let det = a * d - b * b;
        let disc = (half_trace * half_trace - det).max(0.0).sqrt();
        // Smaller root computed as det / larger root to avoid cancellation.
        let larger = half_trace + disc;
        if larger > 0.0 {
            (det / larger).max(0.0).sqrt()
        } else {
            0.0
        }
    }
}

/// Evaluate the recursion at link angles `theta` and speeds `nu`, filling `scratch` (all but
/// `torque`) and returning the terms of paper eq. 2.
///
/// O(n), allocation-free: a forward pass runs the recursion (on pairs of lanes, 1/l applied as
/// a multiplication), a second pass sums a a^T, b b^T, a p, b r and B B^T, weighted by the
/// masses and frictions once at the end.
pub fn evaluate(robot: &RobotParams, inertia: f64, theta: &[f64], nu: Vec2, s: &mut Scratch) -> Terms {
    assert!(theta.len() == robot.n, "{} angles for {} links", theta.len(), robot.n);
    let mut k = s.links(robot.n);
    fastmath::sin_cos_into(theta, k.sin, k.cos);
    evaluate_links::<Separate>(robot, inertia, nu, &mut k).0
}

/// [`evaluate`] with `k.sin` and `k.cos` already filled, always inlined (the integrator's hot
/// path); also returns the dissipated power sum c_t v_i^2 + c_r thetadot_i^2.
#[inline(always)]
pub(crate) fn evaluate_links<M: MulAdd>(
    robot: &RobotParams,
    inertia: f64,
    nu: Vec2,
    k: &mut Links<'_>,
) -> (Terms, f64) {
    let n = k.sin.len();
    let (l, m, j) = (robot.l, robot.m, inertia);
    let inv_l = 1.0 / l;
    let Links { sin: sin_theta, cos: cos_theta, b: b_out, v: wheel_speed, w: link_rate, lanes, .. } = k;
    let (sin_theta, cos_theta) = (&sin_theta[..n], &cos_theta[..n]);
    let (b_out, wheel_speed, link_rate) = (&mut b_out[..n], &mut wheel_speed[..n], &mut link_rate[..n]);
    let lanes = &mut lanes[..n];

    // Pass 1, the recursion. It maps (a_i, b_i) component by component and (p_i, r_i) by the
    // same 2 x 2 matrix R = [[cos phi, l sin phi], [sin phi / l, -cos phi]] (plus the
    // velocity-product terms), so it runs on lane pairs: u0 = (a_i0, b_i0), u1 = (a_i1, b_i1),
    // q = (p_i, r_i) and w = (v_i, thetadot_i) = u0 nu_0 + u1 nu_1, stored per link for pass 2.
    // Link 1: a_1 = (1, 0), b_1 = (0, 1), p_1 = r_1 = 0.
    let (mut u0, mut u1, mut q, mut w) = (F2::new(1.0, 0.0), F2::new(0.0, 1.0), F2::splat(0.0), F2::from_array(nu));
    let (nu0, nu1) = (F2::splat(nu[0]), F2::splat(nu[1]));
    let (scale0, scale1, scale2) = (F2::new(1.0, inv_l), F2::new(l, -1.0), F2::new(-l, inv_l));
    let (mut cs_i, mut sc_i) = (F2::new(cos_theta[0], sin_theta[0]), F2::new(sin_theta[0], -cos_theta[0]));
    let next = sin_theta[1..].iter().zip(&cos_theta[1..]);
    let mut out = lanes.iter_mut();
    for ((&sj, &cj), lane) in next.zip(out.by_ref()) {
        *lane = [u0.to_array(), u1.to_array(), q.to_array(), w.to_array()];
        // phi_i = theta_i - theta_{i+1} from the products of the absolute sines and cosines:
        // (cos phi, sin phi) = (c_i c_j + s_i s_j, s_i c_j - c_i s_j).
        let cs_phi = M::mul_add2(cs_i, F2::splat(cj), sc_i * F2::splat(sj));
        // R x = k0 x_0 + k1 x_1 with k0 = (cos phi, sin phi / l), k1 = (l sin phi, -cos phi).
        let (k0, k1) = (cs_phi * scale0, cs_phi.swap() * scale1);
        let un0 = M::mul_add2(k0, u0.dup_lo(), k1 * u0.dup_hi());
        let un1 = M::mul_add2(k0, u1.dup_lo(), k1 * u1.dup_hi());
        let wn = M::mul_add2(un0, nu0, un1 * nu1);
        // p_{i+1} = .. - l thetadot_{i+1} phidot_i, r_{i+1} = .. + v_{i+1} phidot_i / l.
        let phid = (w - wn).dup_hi();
        q = M::mul_add2(phid, wn.swap() * scale2, M::mul_add2(k1, q.dup_hi(), k0 * q.dup_lo()));
        (u0, u1, w) = (un0, un1, wn);
        (cs_i, sc_i) = (F2::new(cj, sj), F2::new(sj, -cj));
    }
    // The last link.
    if let Some(lane) = out.next() {
        *lane = [u0.to_array(), u1.to_array(), q.to_array(), w.to_array()];
    }

    // Pass 2: b_i, v_i, thetadot_i out, and the sums sq0 = (sum a0^2, sum b0^2), x01 = (sum a0 a1,
    // sum b0 b1), sq1 = (sum a1^2, sum b1^2), pr0 = (sum a0 p, sum b0 r), pr1 = (sum a1 p,
    // sum b1 r), diss = (sum c_t v^2, sum c_r thetadot^2) over the links; with the columns
    // d = b_i - b_{i+1} of B, gsq = (sum d0^2, sum d1^2) and gx = (sum d0 d1, sum d1 d0) over
    // the joints.
    let (ct, cr) = (robot.c_t, robot.c_r);
    let coef = F2::new(ct, cr);
    let zero = F2::splat(0.0);
    let (mut sq0, mut x01, mut sq1, mut pr0, mut pr1, mut diss) = (zero, zero, zero, zero, zero, zero);
    let (mut gsq, mut gx) = (zero, zero);
    let mut b_prev = F2::new(0.0, 1.0);
    let outs = b_out.iter_mut().zip(wheel_speed.iter_mut()).zip(link_rate.iter_mut());
    for (i, (lane, ((b_i, v_i), w_i))) in lanes.iter().zip(outs).enumerate() {
        let [u0, u1, q, w] = lane.map(F2::from_array);
        let bb = u0.unpack_hi(u1);
        *b_i = bb.to_array();
        (*v_i, *w_i) = (w.lo(), w.hi());
        sq0 = M::mul_add2(u0, u0, sq0);
        x01 = M::mul_add2(u0, u1, x01);
        sq1 = M::mul_add2(u1, u1, sq1);
        pr0 = M::mul_add2(u0, q, pr0);
        pr1 = M::mul_add2(u1, q, pr1);
        diss = M::mul_add2(coef * w, w, diss);
        if i > 0 {
            let d = b_prev - bb;
            gsq = M::mul_add2(d, d, gsq);
            gx = M::mul_add2(d, d.swap(), gx);
        }
        b_prev = bb;
    }
    // Kane's equations, docs/model.md §2: M, h, D from the sums.
    let mass01 = m * x01.lo() + j * x01.hi();
    let damping01 = ct * x01.lo() + cr * x01.hi();
    let terms = Terms {
        mass: [[m * sq0.lo() + j * sq0.hi(), mass01], [mass01, m * sq1.lo() + j * sq1.hi()]],
        bias: [m * pr0.lo() + j * pr0.hi(), m * pr1.lo() + j * pr1.hi()],
        damping: [[ct * sq0.lo() + cr * sq0.hi(), damping01], [damping01, ct * sq1.lo() + cr * sq1.hi()]],
        gram: [[gsq.lo(), gx.lo()], [gx.lo(), gsq.hi()]],
    };
    (terms, diss.lo() + diss.hi())
}

/// B u for the torques in `s.torque`.
pub fn generalized_force(s: &Scratch) -> Vec2 {
    let mut f = [0.0, 0.0];
    for (i, u) in s.torque.iter().enumerate() {
        let col = s.b_column(i);
        f[0] += col[0] * u;
        f[1] += col[1] * u;
    }
    f
}

/// nudot = M^-1 (B u - h - D nu) (paper eq. 2 solved for the accelerations).
#[inline]
pub fn accelerations(t: &Terms, nu: Vec2, force: Vec2) -> Vec2 {
    let rhs = [
        force[0] - t.bias[0] - t.damping[0][0] * nu[0] - t.damping[0][1] * nu[1],
        force[1] - t.bias[1] - t.damping[1][0] * nu[0] - t.damping[1][1] * nu[1],
    ];
    solve2(&t.mass, rhs)
}

/// Solve the 2 x 2 system A x = rhs by Cramer's rule (A is symmetric positive definite here).
/// The reciprocal of the determinant does not depend on `rhs`, so it is computed off the
/// critical path when A is known before `rhs` (as in the controller and the integrator).
#[inline]
pub fn solve2(a: &Mat2, rhs: Vec2) -> Vec2 {
    let inv_det = 1.0 / (a[0][0] * a[1][1] - a[0][1] * a[1][0]);
    [(a[1][1] * rhs[0] - a[0][1] * rhs[1]) * inv_det, (a[0][0] * rhs[1] - a[1][0] * rhs[0]) * inv_det]
}

/// Kinetic energy 1/2 nu^T M nu.
pub fn kinetic_energy(t: &Terms, nu: Vec2) -> f64 {
    0.5 * (t.mass[0][0] * nu[0] * nu[0] + 2.0 * t.mass[0][1] * nu[0] * nu[1] + t.mass[1][1] * nu[1] * nu[1])
}

#[cfg(test)]
mod tests {
    use super::*;

    /// sigma_min_surely_at_least never says yes when sigma_min() < threshold, and says yes
    /// except within a hair of the threshold.
    #[test]
    fn cheap_singular_value_test_is_sound() {
        let mut state = 0x1234_5678_9abc_def0u64;
        let mut unit = move || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 11) as f64 / (1u64 << 53) as f64
        };
        let (mut undecided, mut total) = (0, 0);
        for _ in 0..200_000 {
            // G = R diag(s1^2, s2^2) R^T with s1 near the threshold.
            let scale = 10f64.powf(8.0 * unit() - 4.0);
            let threshold = if unit() < 0.1 { 0.0 } else { scale * unit() };
            let s1 = threshold * (1.0 + (unit() - 0.5) * 10f64.powf(-16.0 * unit()))
                + if threshold == 0.0 { scale * unit() * unit() } else { 0.0 };
            let s2 = s1 + scale * 10.0 * unit();
            let ang = 6.3 * unit();
            let (sn, cs) = ang.sin_cos();
            let (l1, l2) = (s1 * s1, s2 * s2);
            let g = [
                [cs * cs * l1 + sn * sn * l2, cs * sn * (l1 - l2)],
                [cs * sn * (l1 - l2), sn * sn * l1 + cs * cs * l2],
            ];
            let t = Terms { gram: g, ..Terms::default() };
            let sure = t.sigma_min_surely_at_least(threshold);
            assert!(!sure || t.sigma_min() >= threshold, "{g:?} {threshold} {}", t.sigma_min());
            total += 1;
            if !sure && t.sigma_min() >= threshold * (1.0 + 1e-6) + 1e-5 * s2 {
                undecided += 1;
            }
        }
        assert!(undecided == 0, "{undecided} of {total} clear cases undecided");
    }
}
