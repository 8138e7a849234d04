//! The zeroing controller (paper eqs. 5-11, as intended: docs/model.md §3 and §5).
//!
//! Constraints F1 = l (theta_1 - theta_d(eta_1)) and F2 = eta_1 - gamma(t), gamma = V t, are
//! driven to zero by imposing linear error dynamics on them; the desired accelerations are
//! mapped to joint torques with the minimum-norm solution u = B^T (B B^T)^-1 K (eq. 11), K built
//! from the controller's model of the plant ([`ModelError`]: exact by default).

use crate::dynamics::{solve2, Links, Mat2, Scratch, Terms, Vec2};
use crate::error::{SimError, SimResult};
use crate::fastmath;
use crate::lanes::{MulAdd, F2};
use crate::params::{ControllerParams, ModelError};
use crate::trace::Serpenoid;

/// What the controller computed at one state (the torques go to `Scratch::torque`).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ControlOutput {
    /// Desired generalized accelerations (vdot_d, omegadot_d).
    pub nudot_desired: Vec2,
    /// F1 and its rate (paper eq. 5, 7).
    pub f1: f64,
    pub f1_rate: f64,
    /// F2 = eta_1 - gamma and its rate.
    pub f2: f64,
    pub f2_rate: f64,
    /// Smallest singular value of B.
    pub sigma_min: f64,
    /// Some joint torque was clipped to the torque limit.
    pub saturated: bool,
}

/// Compute the torques for state (theta_1, eta_1, nu) at time t following `gait`, with the
/// exact model of the plant (`terms`).
#[allow(clippy::too_many_arguments)]
pub fn control(
    ctrl: &ControllerParams,
    l: f64,
    t: f64,
    theta_1: f64,
    eta_1: f64,
    nu: Vec2,
    gait: &Serpenoid,
    terms: &Terms,
    s: &mut Scratch,
) -> SimResult<ControlOutput> {
    let phase = fastmath::sin_cos(gait.k * eta_1 + gait.psi);
    let (mut out, y) = plan(ctrl, &ModelError::EXACT, l, t, theta_1, eta_1, nu, gait, phase, terms)?;
    let limit = ctrl.torque_limit.unwrap_or(f64::INFINITY);
    for i in 0..s.torque.len() {
        let raw = dot(s.b_column(i), y);
        out.saturated |= raw.abs() > limit;
        s.torque[i] = raw.clamp(-limit, limit);
    }
    Ok(out)
}

/// Sums over the joints and links that the right-hand side needs besides the torques.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct JointSums {
    /// Generalized force B u.
    pub force: Vec2,
    /// Input power sum u_i phidot_i, W.
    pub input_power: f64,
    /// Sum |u_i phidot_i|, W.
    pub abs_power: f64,
}

/// [`control`] (the same torques, bit for bit, in `s.torque`) fused with the joint loop of the
/// right-hand side: B u and the input powers, in one pass, with the controller's model of the
/// plant `model` (`terms` are the plant's). `phase` is
/// `fastmath::sin_cos(gait.k * eta_1 + gait.psi)`, computed by the caller.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
pub(crate) fn control_with_sums<M: MulAdd>(
    ctrl: &ControllerParams,
    model: &ModelError,
    l: f64,
    t: f64,
    theta_1: f64,
    eta_1: f64,
    nu: Vec2,
    gait: &Serpenoid,
    phase: (f64, f64),
    terms: &Terms,
    k: &mut Links<'_>,
) -> SimResult<(ControlOutput, JointSums)> {
    let (mut out, y) = plan(ctrl, model, l, t, theta_1, eta_1, nu, gait, phase, terms)?;
    let limit = ctrl.torque_limit.unwrap_or(f64::INFINITY);
    let n = k.b.len();
    let (b, w) = (&k.b[..n], &k.w[..n]);
    let torques = &mut k.torque[..n - 1];
    let yv = F2::from_array(y);
    let mut force = F2::splat(0.0);
    let (mut p_in, mut p_abs) = (0.0, 0.0);
    let mut saturated = false;
    let mut b_i = F2::from_array(b[0]);
    for ((b_next, ww), u_out) in b[1..].iter().zip(w.windows(2)).zip(torques.iter_mut()) {
        let b_next = F2::from_array(*b_next);
        let col = b_i - b_next;
        let dot = col * yv;
        let raw = dot.lo() + dot.hi();
        saturated |= raw.abs() > limit;
        let u = raw.clamp(-limit, limit);
        *u_out = u;
        force = M::mul_add2(col, F2::splat(u), force);
        let p = u * (ww[0] - ww[1]);
        p_in += p;
        p_abs += p.abs();
        b_i = b_next;
    }
    out.saturated = saturated;
    Ok((out, JointSums { force: force.to_array(), input_power: p_in, abs_power: p_abs }))
}

/// The exact test sigma_min >= threshold, for when the cheap one is not sure.
#[cold]
#[inline(never)]
fn check_singular_value(gram: Mat2, threshold: f64, t: f64) -> SimResult<()> {
    let sigma_min = Terms { gram, ..Terms::default() }.sigma_min();
    if sigma_min >= threshold {
        Ok(())
    } else {
        Err(SimError::SingularInput { t, sigma_min, threshold })
    }
}

/// col_i . y, y = (B B^T)^-1 K: the torque u_i before the limit clips it.
#[inline(always)]
fn dot(col: Vec2, y: Vec2) -> f64 {
    col[0] * y[0] + col[1] * y[1]
}

/// Everything but the torques: the controller's outputs and y = (B B^T)^-1 K.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn plan(
    ctrl: &ControllerParams,
    model: &ModelError,
    l: f64,
    t: f64,
    theta_1: f64,
    eta_1: f64,
    nu: Vec2,
    gait: &Serpenoid,
    (sn, cs): (f64, f64),
    terms: &Terms,
) -> SimResult<(ControlOutput, Vec2)> {
    let [v, omega] = nu;
    // gait.angle_derivs(eta_1), from (sn, cs) = sin_cos(k eta_1 + psi).
    let (theta_d, dtheta_d, ddtheta_d) = (gait.w * sn, gait.w * gait.k * cs, -gait.w * gait.k * gait.k * sn);
    let f1 = l * (theta_1 - theta_d); // paper eq. 5
    let f1_rate = l * (omega - dtheta_d * v); // paper eq. 7, first line
    let gamma = ctrl.speed * t;
    let (f2, f2_rate) = (eta_1 - gamma, v - ctrl.speed);
    // Tracking form of paper eq. 6 (docs/model.md §5, misprint 1); gammaddot = 0.
    let vdot_d = -ctrl.vartheta * f2_rate - ctrl.xi * f2;
    // F1ddot + alpha F1dot + beta F1 = 0 solved for omegadot (eqs. 7-10, misprints 2-3).
    let omegadot_d = dtheta_d * vdot_d + ddtheta_d * v * v - (ctrl.alpha * f1_rate + ctrl.beta * f1) / l;
    let nudot_desired = [vdot_d, omegadot_d];

    // The cheap test settles nearly every call; sigma_min itself is only needed for the output
    // (and is dropped by the optimizer when that is unused, as in the integrator).
    if !terms.sigma_min_surely_at_least(ctrl.min_singular_value) {
        check_singular_value(terms.gram, ctrl.min_singular_value, t)?;
    }
    let sigma_min = terms.sigma_min();
    // K = M nudot_d + h + D nu (eq. 11, misprint 4), then u = B^T (B B^T)^-1 K. The controller's
    // model: M and h are linear in (m, J), D in (c_t, c_r), so its terms are the plant's scaled
    // (term by term, so that scales of 1 give the exact model's K bit for bit).
    let mm = &terms.mass;
    let dd = &terms.damping;
    let (sm, sf) = (model.mass_scale, model.friction_scale);
    let k = [
        sm * (mm[0][0] * vdot_d)
            + sm * (mm[0][1] * omegadot_d)
            + sm * terms.bias[0]
            + sf * (dd[0][0] * v)
            + sf * (dd[0][1] * omega),
        sm * (mm[1][0] * vdot_d)
            + sm * (mm[1][1] * omegadot_d)
            + sm * terms.bias[1]
            + sf * (dd[1][0] * v)
            + sf * (dd[1][1] * omega),
    ];
    let y = solve2(&terms.gram, k);
    Ok((ControlOutput { nudot_desired, f1, f1_rate, f2, f2_rate, sigma_min, saturated: false }, y))
}
