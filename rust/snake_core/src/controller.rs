//! The zeroing controller (paper eqs. 5-11, as intended: DESIGN.md sections 3 and 5).
//!
//! Constraints F1 = l (theta_1 - theta_d(eta_1)) and F2 = eta_1 - gamma(t), gamma = V t, are
//! driven to zero by imposing linear error dynamics on them; the desired accelerations are
//! mapped to joint torques with the minimum-norm solution u = B^T (B B^T)^-1 K (eq. 11).

use crate::dynamics::{solve2, Scratch, Terms, Vec2};
use crate::error::{SimError, SimResult};
use crate::params::ControllerParams;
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
}

/// Compute the torques for state (theta_1, eta_1, nu) at time t following `gait`.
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
    let [v, omega] = nu;
    let (theta_d, dtheta_d, ddtheta_d) = gait.angle_derivs(eta_1);
    let f1 = l * (theta_1 - theta_d); // paper eq. 5
    let f1_rate = l * (omega - dtheta_d * v); // paper eq. 7, first line
    let gamma = ctrl.speed * t;
    let (f2, f2_rate) = (eta_1 - gamma, v - ctrl.speed);
    // Tracking form of paper eq. 6 (DESIGN.md section 5, misprint 1); gammaddot = 0.
    let vdot_d = -ctrl.vartheta * f2_rate - ctrl.xi * f2;
    // F1ddot + alpha F1dot + beta F1 = 0 solved for omegadot (eqs. 7-10, misprints 2-3).
    let omegadot_d = dtheta_d * vdot_d + ddtheta_d * v * v - (ctrl.alpha * f1_rate + ctrl.beta * f1) / l;
    let nudot_desired = [vdot_d, omegadot_d];

    let sigma_min = terms.sigma_min();
    if !(sigma_min >= ctrl.min_singular_value) {
        return Err(SimError::SingularInput { t, sigma_min, threshold: ctrl.min_singular_value });
    }
    // K = M nudot_d + h + D nu (eq. 11, misprint 4), then u = B^T (B B^T)^-1 K.
    let mm = &terms.mass;
    let dd = &terms.damping;
    let k = [
        mm[0][0] * vdot_d + mm[0][1] * omegadot_d + terms.bias[0] + dd[0][0] * v + dd[0][1] * omega,
        mm[1][0] * vdot_d + mm[1][1] * omegadot_d + terms.bias[1] + dd[1][0] * v + dd[1][1] * omega,
    ];
    let y = solve2(&terms.gram, k);
    let limit = ctrl.torque_limit.unwrap_or(f64::INFINITY);
    for i in 0..s.torque.len() {
        let col = s.b_column(i);
        s.torque[i] = (col[0] * y[0] + col[1] * y[1]).clamp(-limit, limit);
    }
    Ok(ControlOutput { nudot_desired, f1, f1_rate, f2, f2_rate, sigma_min })
}
