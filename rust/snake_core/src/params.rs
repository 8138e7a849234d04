//! Parameters of the robot, the controller and the integrator: plain structs whose every field
//! states its unit and default, validated once at construction.

use crate::error::{check_count, check_positive, check_range, SimResult};

/// The snake robot (docs/model.md §1): `n` identical uniform links of length `2 l` and mass
/// `m`, each with a passive wheel at its middle that cannot slip sideways.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RobotParams {
    /// Number of links, 3..=256 (two links leave one torque for two constraints). Default 10
    /// (the paper's robot).
    pub n: usize,
    /// Half-length of a link, m, in [1e-3, 100]. Default 0.5 (links of 1.0 m, as in the paper).
    pub l: f64,
    /// Mass of a link, kg. Default 1.0.
    pub m: f64,
    /// Viscous friction along each wheel's rolling direction, N s/m. Default 0.1.
    pub c_t: f64,
    /// Viscous friction on each link's rotation, N m s/rad. Default 0.01.
    pub c_r: f64,
    /// Half-width of the body, m: every link is a capsule of this radius for contact. Default 0.1.
    pub half_width: f64,
}

impl Default for RobotParams {
    fn default() -> Self {
        Self { n: 10, l: 0.5, m: 1.0, c_t: 0.1, c_r: 0.01, half_width: 0.1 }
    }
}

impl RobotParams {
    /// Allowed number of links `n`.
    pub const N_RANGE: [usize; 2] = [3, 256];
    /// Allowed half-length `l`, m. The lower end was 0 (exclusive): l = 1e-300 then passed its
    /// own check and was refused as a half-width larger than l, and links so short that their
    /// inertia underflows have no dynamics to integrate.
    pub const L_RANGE: [f64; 2] = [1e-3, 100.0];

    /// A number of links given as a signed integer (as Python gives it), checked as `validate`
    /// checks `n`.
    pub fn links(n: i64) -> SimResult<usize> {
        check_count("n", n, Self::N_RANGE)
    }

    /// Moment of inertia of a uniform link about its middle, kg m^2: J = m (2l)^2 / 12.
    pub fn inertia(&self) -> f64 {
        self.m * (2.0 * self.l).powi(2) / 12.0
    }

    /// Total length of the body, m.
    pub fn body_length(&self) -> f64 {
        2.0 * self.l * self.n as f64
    }

    pub fn validate(&self) -> SimResult<()> {
        check_count("n", self.n, Self::N_RANGE)?;
        check_range("l", self.l, Self::L_RANGE[0], Self::L_RANGE[1])?;
        check_positive("m", self.m, 1e6)?;
        check_range("c_t", self.c_t, 0.0, 1e6)?;
        check_range("c_r", self.c_r, 0.0, 1e6)?;
        check_range("half_width", self.half_width, 0.0, self.l)?;
        Ok(())
    }
}

/// The zeroing controller (paper eqs. 5-11, docs/model.md §3).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ControllerParams {
    /// Damping gain of the head-angle constraint F1, 1/s. Default 4.
    pub alpha: f64,
    /// Stiffness gain of the head-angle constraint F1, 1/s^2. Default 4.
    pub beta: f64,
    /// Damping gain of the distance constraint F2 (the paper's vartheta), 1/s. Default 2.
    pub vartheta: f64,
    /// Stiffness gain of the distance constraint F2 (the paper's xi), 1/s^2. Default 1.
    pub xi: f64,
    /// Reference speed along the trace, m/s: gamma(t) = V t, in [1e-6, 100]. Default 0.5.
    pub speed: f64,
    /// Joint-torque limit, N m: each u_i is clipped to [-limit, limit]. None (default): no limit.
    pub torque_limit: Option<f64>,
    /// Smallest singular value of B, 1: below it the configuration counts as singular and the
    /// step fails. Allowed [1e-12, 1]. Default 1e-3.
    pub min_singular_value: f64,
}

impl Default for ControllerParams {
    fn default() -> Self {
        Self { alpha: 4.0, beta: 4.0, vartheta: 2.0, xi: 1.0, speed: 0.5, torque_limit: None, min_singular_value: 1e-3 }
    }
}

impl ControllerParams {
    /// Allowed reference speed `speed`, m/s. The lower end was 0 (exclusive): at speed = 1e-100
    /// the round-off of the controller's angles (~1e-16 rad) moved the robot more than its
    /// reference speed did (it rolled back behind its last switch, and a step then failed with an
    /// error about eta_sw); from 1e-20 m/s down such runs leave the divergence bounds, and 1e-6
    /// keeps ten orders of magnitude above that.
    pub const SPEED_RANGE: [f64; 2] = [1e-6, 100.0];

    pub fn validate(&self) -> SimResult<()> {
        check_positive("alpha", self.alpha, 1e4)?;
        check_positive("beta", self.beta, 1e4)?;
        check_positive("vartheta", self.vartheta, 1e4)?;
        check_positive("xi", self.xi, 1e4)?;
        check_range("speed", self.speed, Self::SPEED_RANGE[0], Self::SPEED_RANGE[1])?;
        if let Some(limit) = self.torque_limit {
            check_positive("torque_limit", limit, 1e9)?;
        }
        // A zero threshold would let a singular B through to NaN torques.
        check_range("min_singular_value", self.min_singular_value, 1e-12, 1.0)?;
        Ok(())
    }
}

/// The controller's model of the plant (docs/model.md §3, "Model error"): it computes the
/// torques of paper eq. 11 with link masses and inertias `mass_scale` times the plant's and
/// friction coefficients (c_t and c_r) `friction_scale` times the plant's, while the plant is
/// integrated with the true ones. Both in [0.5, 2]; 1 (the default, [`ModelError::EXACT`]): the
/// controller knows the plant exactly.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ModelError {
    /// The controller's m and J over the plant's, 1. Default 1.
    pub mass_scale: f64,
    /// The controller's c_t and c_r over the plant's, 1. Default 1.
    pub friction_scale: f64,
}

impl Default for ModelError {
    fn default() -> Self {
        Self::EXACT
    }
}

impl ModelError {
    /// The controller knows the plant exactly.
    pub const EXACT: Self = Self { mass_scale: 1.0, friction_scale: 1.0 };
    /// Allowed `mass_scale` and `friction_scale`.
    pub const SCALE_RANGE: [f64; 2] = [0.5, 2.0];

    pub fn validate(&self) -> SimResult<()> {
        let [lo, hi] = Self::SCALE_RANGE;
        check_range("controller_mass_scale", self.mass_scale, lo, hi)?;
        check_range("controller_friction_scale", self.friction_scale, lo, hi)
    }

    /// The largest factor by which the controller over-estimates any term of the plant, >= 1.
    pub fn largest_scale(&self) -> f64 {
        self.mass_scale.max(self.friction_scale).max(1.0)
    }
}

/// Fixed-step integration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IntegrationParams {
    /// RK4 step, s. Default 5e-3 (accurate to ~1e-9 on this problem, docs/model.md §3).
    pub dt: f64,
}

impl Default for IntegrationParams {
    fn default() -> Self {
        Self { dt: 5e-3 }
    }
}

impl IntegrationParams {
    pub fn validate(&self) -> SimResult<()> {
        check_range("dt", self.dt, 1e-6, 0.1)
    }
}

/// A serpenoid gait (paper eq. 4): amplitude `w` (rad) and quarter-cycle length `L` (m).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Gait {
    /// Amplitude w of theta_d = w sin(k eta + psi), rad. Allowed (0, 1.5].
    pub w: f64,
    /// Quarter-cycle arc length L, m: k = pi / (2 L). Allowed [0.1, 1000].
    pub quarter_length: f64,
}

impl Gait {
    pub const W_MAX: f64 = 1.5;
    pub const L_MIN: f64 = 0.1;
    pub const L_MAX: f64 = 1000.0;

    pub fn new(w: f64, quarter_length: f64) -> SimResult<Self> {
        check_positive("w", w, Self::W_MAX)?;
        check_range("L", quarter_length, Self::L_MIN, Self::L_MAX)?;
        Ok(Self { w, quarter_length })
    }

    /// Wavenumber k = pi / (2 L), rad/m (paper eq. 4).
    pub fn k(&self) -> f64 {
        std::f64::consts::FRAC_PI_2 / self.quarter_length
    }
}

impl Default for Gait {
    /// The paper's Fig. 6(b) gait: w = pi/4, 4L = 10 m.
    fn default() -> Self {
        Self { w: std::f64::consts::FRAC_PI_4, quarter_length: 2.5 }
    }
}
