//! Reduced dynamics of the wheeled snake in one O(n) pass (DESIGN.md section 2).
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
        }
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
    /// Smallest singular value of B: sqrt of the smaller eigenvalue of G = B B^T.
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
pub fn evaluate(robot: &RobotParams, inertia: f64, theta: &[f64], nu: Vec2, s: &mut Scratch) -> Terms {
    let n = robot.n;
    let (l, m, j) = (robot.l, robot.m, inertia);
    debug_assert_eq!(theta.len(), n);
    for i in 0..n {
        let (sn, cs) = theta[i].sin_cos();
        s.sin_theta[i] = sn;
        s.cos_theta[i] = cs;
    }
    // Link 1: a_1 = (1, 0), b_1 = (0, 1), p_1 = r_1 = 0.
    let (mut a, mut b) = ([1.0, 0.0], [0.0, 1.0]);
    let (mut p, mut r) = (0.0, 0.0);
    let (mut v, mut thd) = (nu[0], nu[1]);
    let mut t = Terms::default();
    for i in 0..n {
        s.b[i] = b;
        s.wheel_speed[i] = v;
        s.link_rate[i] = thd;
        // Kane's equations, DESIGN.md section 2: accumulate M, h, D.
        t.mass[0][0] += m * a[0] * a[0] + j * b[0] * b[0];
        t.mass[0][1] += m * a[0] * a[1] + j * b[0] * b[1];
        t.mass[1][1] += m * a[1] * a[1] + j * b[1] * b[1];
        t.bias[0] += m * a[0] * p + j * b[0] * r;
        t.bias[1] += m * a[1] * p + j * b[1] * r;
        t.damping[0][0] += robot.c_t * a[0] * a[0] + robot.c_r * b[0] * b[0];
        t.damping[0][1] += robot.c_t * a[0] * a[1] + robot.c_r * b[0] * b[1];
        t.damping[1][1] += robot.c_t * a[1] * a[1] + robot.c_r * b[1] * b[1];
        if i + 1 == n {
            break;
        }
        // phi_i = theta_i - theta_{i+1} from the products of the absolute sines and cosines.
        let (si, ci, sj, cj) = (s.sin_theta[i], s.cos_theta[i], s.sin_theta[i + 1], s.cos_theta[i + 1]);
        let cos_phi = ci * cj + si * sj;
        let sin_phi = si * cj - ci * sj;
        let a_next = [cos_phi * a[0] + l * sin_phi * b[0], cos_phi * a[1] + l * sin_phi * b[1]];
        let b_next = [
            sin_phi / l * a[0] - cos_phi * b[0],
            sin_phi / l * a[1] - cos_phi * b[1],
        ];
        let v_next = cos_phi * v + l * sin_phi * thd;
        let thd_next = sin_phi / l * v - cos_phi * thd;
        let phid = thd - thd_next;
        let p_next = cos_phi * p + l * sin_phi * r - l * thd_next * phid;
        let r_next = sin_phi / l * p - cos_phi * r + v_next * phid / l;
        // G = B B^T with column b_i - b_{i+1}.
        let col = [b[0] - b_next[0], b[1] - b_next[1]];
        t.gram[0][0] += col[0] * col[0];
        t.gram[0][1] += col[0] * col[1];
        t.gram[1][1] += col[1] * col[1];
        (a, b, p, r, v, thd) = (a_next, b_next, p_next, r_next, v_next, thd_next);
    }
    t.mass[1][0] = t.mass[0][1];
    t.damping[1][0] = t.damping[0][1];
    t.gram[1][0] = t.gram[0][1];
    t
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
pub fn accelerations(t: &Terms, nu: Vec2, force: Vec2) -> Vec2 {
    let rhs = [
        force[0] - t.bias[0] - t.damping[0][0] * nu[0] - t.damping[0][1] * nu[1],
        force[1] - t.bias[1] - t.damping[1][0] * nu[0] - t.damping[1][1] * nu[1],
    ];
    solve2(&t.mass, rhs)
}

/// Solve the 2 x 2 system A x = rhs by Cramer's rule (A is symmetric positive definite here).
#[inline]
pub fn solve2(a: &Mat2, rhs: Vec2) -> Vec2 {
    let det = a[0][0] * a[1][1] - a[0][1] * a[1][0];
    [
        (a[1][1] * rhs[0] - a[0][1] * rhs[1]) / det,
        (a[0][0] * rhs[1] - a[1][0] * rhs[0]) / det,
    ]
}

/// Kinetic energy 1/2 nu^T M nu.
pub fn kinetic_energy(t: &Terms, nu: Vec2) -> f64 {
    0.5 * (t.mass[0][0] * nu[0] * nu[0] + 2.0 * t.mass[0][1] * nu[0] * nu[1] + t.mass[1][1] * nu[1] * nu[1])
}
