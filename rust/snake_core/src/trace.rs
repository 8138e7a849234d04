//! The designed trace: a serpenoid curve (paper eqs. 3-4) made of segments joined at switches
//! (paper eq. 12, corrected in docs/model.md §4).
//!
//! Each segment prescribes the head angle theta_d(eta) = w sin(k eta + psi) from its start
//! `eta_start` to the next segment's start. Its world-frame curve integrates
//! dx/deta = sin theta_d, dy/deta = cos theta_d (paper eq. 3) in closed form with the
//! Jacobi-Anger expansions sin(w sin u) = 2 sum_odd J_m(w) sin(m u) and
//! cos(w sin u) = J_0(w) + 2 sum_even J_m(w) cos(m u); for w <= 1.5 the series truncated after
//! m = [`BESSEL_TERMS`] - 1 is exact to round-off (checked against Gauss-Legendre quadrature in
//! the tests). The same series give each segment's axis (the cycle mean of x) exactly.

use crate::error::{SimError, SimResult};
use crate::params::Gait;
use std::f64::consts::{FRAC_PI_2, PI};

/// Orders 0..BESSEL_TERMS of J_m(w) kept in the series (J_17(1.5) < 1e-17).
pub const BESSEL_TERMS: usize = 18;

/// J_0(w) .. J_{BESSEL_TERMS-1}(w) by their power series (|w| <= 1.5 converges fast).
pub fn bessel_j(w: f64) -> [f64; BESSEL_TERMS] {
    let mut out = [0.0; BESSEL_TERMS];
    let half = 0.5 * w;
    let mut lead = 1.0; // (w/2)^m / m!
    for (m, out_m) in out.iter_mut().enumerate() {
        if m > 0 {
            lead *= half / m as f64;
        }
        let (mut term, mut sum) = (lead, lead);
        for j in 1..30 {
            term *= -half * half / (j as f64 * (j + m) as f64);
            sum += term;
            if term.abs() < 1e-18 * sum.abs() {
                break;
            }
        }
        *out_m = sum;
    }
    out
}

/// How the phase of the new segment is chosen at a switch.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SwitchRule {
    /// Continuity-preserving phase: theta_d continuous and its slope sign kept (paper eq. 12,
    /// Case 2, with the sign of k_b eta_sw corrected). Needs |theta_sw| <= w_b.
    Continuous,
    /// psi_b = 0 (paper Fig. 7): theta_d jumps and the head settles on an offset trace.
    Naive,
    /// theta_d continuous but the sign of its slope flipped (paper Fig. 8, Case 1): the curve
    /// has a corner, which the paper rejects for its torque peaks. Needs |theta_sw| <= w_b.
    SlopeReversed,
}

impl SwitchRule {
    /// Whether the rule keeps theta_d continuous, and so needs |theta_sw| <= w_b.
    pub fn keeps_angle(self) -> bool {
        self != SwitchRule::Naive
    }
}

/// theta_d(eta) = w sin(k eta + psi) with its first two derivatives in eta.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Serpenoid {
    pub w: f64,
    pub k: f64,
    pub psi: f64,
}

impl Serpenoid {
    pub fn new(gait: Gait, psi: f64) -> Self {
        Self { w: gait.w, k: gait.k(), psi }
    }

    #[inline]
    pub fn angle(&self, eta: f64) -> f64 {
        self.w * (self.k * eta + self.psi).sin()
    }

    /// (theta_d, d theta_d / d eta, d^2 theta_d / d eta^2).
    #[inline]
    pub fn angle_derivs(&self, eta: f64) -> (f64, f64, f64) {
        let (s, c) = (self.k * eta + self.psi).sin_cos();
        (self.w * s, self.w * self.k * c, -self.w * self.k * self.k * s)
    }

    pub fn gait(&self) -> Gait {
        Gait { w: self.w, quarter_length: FRAC_PI_2 / self.k }
    }

    /// Arc length of one full cycle, 4L, m.
    pub fn cycle_length(&self) -> f64 {
        2.0 * PI / self.k
    }

    /// Phase of the segment that continues `self` at `eta_sw` with `gait` (docs/model.md §4).
    pub fn switched_phase(&self, eta_sw: f64, gait: Gait, rule: SwitchRule) -> SimResult<f64> {
        let k_b = gait.k();
        match rule {
            SwitchRule::Naive => Ok(0.0),
            SwitchRule::Continuous | SwitchRule::SlopeReversed => {
                let (theta_sw, slope, _) = self.angle_derivs(eta_sw);
                // Tolerate round-off at a deferred switch, which fires where |theta_sw| = w_b.
                if theta_sw.abs() > gait.w * (1.0 + 1e-9) {
                    return Err(SimError::InfeasibleSwitch { eta_sw, theta_sw_abs: theta_sw.abs(), w_b: gait.w });
                }
                let a = (theta_sw / gait.w).clamp(-1.0, 1.0).asin();
                // Paper eq. 12 (corrected): keep theta_d and the sign of its slope (Case 2); Case 1
                // (Fig. 8) takes the other branch, where the slope has the opposite sign.
                let rising = (slope >= 0.0) == (rule == SwitchRule::Continuous);
                Ok(if rising { a - k_b * eta_sw } else { PI - a - k_b * eta_sw })
            }
        }
    }

    /// The first eta >= `eta` at which |theta_d| <= `w_b` with |theta_d| not growing, i.e. where
    /// a continuous switch to amplitude `w_b` becomes feasible.
    pub fn next_feasible_point(&self, eta: f64, w_b: f64) -> f64 {
        if self.angle(eta).abs() <= w_b || w_b >= self.w {
            return eta;
        }
        // |sin(phase)| > c on (asin c, pi - asin c) modulo pi: leave through the falling edge.
        let asin_c = (w_b / self.w).asin();
        let phase = self.k * eta + self.psi;
        let exit = PI * (phase / PI).floor() + PI - asin_c;
        let exit = if exit < phase { exit + PI } else { exit };
        ((exit - self.psi) / self.k).max(eta)
    }
}

/// One piece of the trace.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Segment {
    /// Arc length at which this segment starts, m.
    pub eta_start: f64,
    pub gait: Serpenoid,
    /// World position of the trace at `eta_start`, m.
    pub start_xy: [f64; 2],
    /// x of the segment's axis: the line x = const about which its curve oscillates, m.
    pub axis_x: f64,
    /// J_m(w) of the gait, for the closed-form curve.
    bessel: [f64; BESSEL_TERMS],
    /// Series coefficients 2 J_m(w) / (m k) of `position` (m >= 1).
    coef: [f64; BESSEL_TERMS],
    /// The series' terms at the start, c_m cos(m phase0) (odd m) or c_m sin(m phase0) (even m):
    /// `position` subtracts them, in the same order, without recomputing them.
    start_terms: [f64; BESSEL_TERMS],
}

impl Segment {
    fn new(eta_start: f64, gait: Serpenoid, start_xy: [f64; 2]) -> Self {
        let bessel = bessel_j(gait.w);
        let phase0 = gait.k * eta_start + gait.psi;
        let mean_dx = cycle_mean_dx(&bessel, gait.k, phase0);
        let mut coef = [0.0; BESSEL_TERMS];
        for (m, c) in coef.iter_mut().enumerate().skip(1) {
            *c = 2.0 * bessel[m] / (m as f64 * gait.k);
        }
        let mut start_terms = [0.0; BESSEL_TERMS];
        for_multiples(phase0, |m, sin_m, cos_m| start_terms[m] = coef[m] * if m % 2 == 1 { cos_m } else { sin_m });
        Self { eta_start, gait, start_xy, axis_x: start_xy[0] + mean_dx, bessel, coef, start_terms }
    }

    /// World position of the trace at `eta` (extrapolating the segment's own gait), paper eq. 3
    /// integrated in closed form.
    pub fn position(&self, eta: f64) -> [f64; 2] {
        self.position_and_angle(eta).0
    }

    /// `position(eta)` and theta_d(eta), which shares its sine of the phase.
    fn position_and_angle(&self, eta: f64) -> ([f64; 2], f64) {
        let phase = self.gait.k * eta + self.gait.psi;
        let mut dx = 0.0;
        let mut dy = self.bessel[0] * (eta - self.eta_start);
        let mut sin_phase = 0.0;
        for_multiples(phase, |m, sin_m, cos_m| {
            if m == 1 {
                sin_phase = sin_m;
            }
            if m % 2 == 1 {
                dx -= self.coef[m] * cos_m;
            } else {
                dy += self.coef[m] * sin_m;
            }
        });
        for m in 1..BESSEL_TERMS {
            if m % 2 == 1 {
                dx += self.start_terms[m];
            } else {
                dy -= self.start_terms[m];
            }
        }
        ([self.start_xy[0] + dx, self.start_xy[1] + dy], self.gait.w * sin_phase)
    }
}

impl Segment {
    /// J_0(w): forward progress per metre of this segment's trace.
    pub fn bessel_j0(&self) -> f64 {
        self.bessel[0]
    }
}

/// x's cycle mean minus x at the start of a segment with wavenumber `k` and phase `phase0` there:
/// sum_odd 2 J_m(w) cos(m phase0) / (m k), from `bessel` = J_m(w).
fn cycle_mean_dx(bessel: &[f64; BESSEL_TERMS], k: f64, phase0: f64) -> f64 {
    let mut mean_dx = 0.0;
    for_multiples(phase0, |m, _, cos_m| {
        if m % 2 == 1 {
            mean_dx += 2.0 * bessel[m] * cos_m / (m as f64 * k);
        }
    });
    mean_dx
}

/// A gait with its Bessel series J_m(w), computed once for repeated
/// [`Trace::axis_if_switched`] queries.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SeriesGait {
    pub gait: Gait,
    bessel: [f64; BESSEL_TERMS],
}

impl SeriesGait {
    pub fn new(gait: Gait) -> Self {
        Self { gait, bessel: bessel_j(gait.w) }
    }

    /// J_0(w): forward progress per metre of trace.
    pub fn j0(&self) -> f64 {
        self.bessel[0]
    }
}

/// Call f(m, sin(m u), cos(m u)) for m = 1..BESSEL_TERMS (Chebyshev recurrence from one sincos).
#[inline]
fn for_multiples(u: f64, mut f: impl FnMut(usize, f64, f64)) {
    let (s1, c1) = u.sin_cos();
    let (mut s_prev, mut c_prev) = (0.0, 1.0);
    let (mut s_m, mut c_m) = (s1, c1);
    for m in 1..BESSEL_TERMS {
        f(m, s_m, c_m);
        let (s_next, c_next) = (2.0 * c1 * s_m - s_prev, 2.0 * c1 * c_m - c_prev);
        (s_prev, c_prev, s_m, c_m) = (s_m, c_m, s_next, c_next);
    }
}

/// A trace's segment count and last segment, from which [`Trace::restore`] undoes later switches.
#[derive(Debug, Clone, Copy)]
pub(crate) struct TraceCheckpoint {
    len: usize,
    last: Segment,
}

/// The whole designed trace: segments in increasing `eta_start`. The first segment extends
/// backward without limit (the body lies on it at the start).
#[derive(Clone)]
pub struct Trace {
    segments: Vec<Segment>,
    /// Counts the changes of this trace, so that what is computed from it can be kept until it
    /// changes. Not part of the trace's value (`PartialEq`, `Debug`).
    revision: u64,
}

impl PartialEq for Trace {
    fn eq(&self, other: &Self) -> bool {
        self.segments == other.segments
    }
}

impl std::fmt::Debug for Trace {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Trace").field("segments", &self.segments).finish_non_exhaustive()
    }
}

impl Trace {
    /// A trace of one gait whose point at eta = 0 is `origin` and whose phase there is `psi`.
    pub fn new(gait: Gait, psi: f64, origin: [f64; 2]) -> Self {
        let mut trace = Self { segments: Vec::new(), revision: 0 };
        trace.restart(gait, psi, origin);
        trace
    }

    /// Make this the trace `new` gives, keeping the segments' storage.
    pub fn restart(&mut self, gait: Gait, psi: f64, origin: [f64; 2]) {
        self.segments.clear();
        self.segments.push(Segment::new(0.0, Serpenoid::new(gait, psi), origin));
        self.revision += 1;
    }

    /// Changes so far: while it stays the same, so does this trace.
    pub fn revision(&self) -> u64 {
        self.revision
    }

    /// What `restore` needs to undo the switches made after this call.
    pub(crate) fn checkpoint(&self) -> TraceCheckpoint {
        TraceCheckpoint { len: self.segments.len(), last: *self.last() }
    }

    /// Undo the switches made since `checkpoint` (that of a failed step), including one that
    /// replaced the last segment by starting where it started.
    pub(crate) fn restore(&mut self, checkpoint: TraceCheckpoint) {
        self.segments.truncate(checkpoint.len);
        *self.segments.last_mut().expect("a trace has at least one segment") = checkpoint.last;
        self.revision += 1;
    }

    pub fn segments(&self) -> &[Segment] {
        &self.segments
    }

    pub fn last(&self) -> &Segment {
        self.segments.last().expect("a trace has at least one segment")
    }

    /// Index of the segment in force at `eta`.
    pub fn segment_index(&self, eta: f64) -> usize {
        self.segments.partition_point(|s| s.eta_start <= eta).saturating_sub(1)
    }

    pub fn segment_at(&self, eta: f64) -> &Segment {
        &self.segments[self.segment_index(eta)]
    }

    /// (theta_d, theta_d', theta_d'') at `eta`, across any number of switches.
    pub fn angle_derivs(&self, eta: f64) -> (f64, f64, f64) {
        self.segment_at(eta).gait.angle_derivs(eta)
    }

    /// World position of the trace at `eta`.
    pub fn position(&self, eta: f64) -> [f64; 2] {
        self.segment_at(eta).position(eta)
    }

    /// Append a segment at `eta_sw` (at or after the last one's start) with `gait`, its phase
    /// chosen by `rule`. Returns the new segment. The trace is unchanged on error.
    pub fn switch(&mut self, eta_sw: f64, gait: Gait, rule: SwitchRule) -> SimResult<&Segment> {
        let last = *self.last();
        if eta_sw.is_nan() || eta_sw < last.eta_start {
            return Err(SimError::InvalidParam {
                name: "eta_sw",
                value: format!("{eta_sw}"),
                allowed: format!("[{}, inf)", last.eta_start),
            });
        }
        let psi = last.gait.switched_phase(eta_sw, gait, rule)?;
        let segment = Segment::new(eta_sw, Serpenoid::new(gait, psi), last.position(eta_sw));
        if segment.eta_start == last.eta_start {
            self.segments.pop();
        }
        self.segments.push(segment);
        self.revision += 1;
        Ok(self.last())
    }

    /// Axis x of the segment that a switch at `eta_sw` (at or after the last segment's start) to
    /// `target` (continuous rule) would start, without changing the trace: the `axis_x` that
    /// `switch` would give, bit for bit.
    pub fn axis_if_switched(&self, eta_sw: f64, target: &SeriesGait) -> SimResult<f64> {
        let last = self.last();
        let gait = Serpenoid::new(target.gait, last.gait.switched_phase(eta_sw, target.gait, SwitchRule::Continuous)?);
        Ok(last.position(eta_sw)[0] + cycle_mean_dx(&target.bessel, gait.k, gait.k * eta_sw + gait.psi))
    }

    /// Move the whole trace by `dx` across the course.
    pub(crate) fn shift_x(&mut self, dx: f64) {
        for s in &mut self.segments {
            s.start_xy[0] += dx;
            s.axis_x += dx;
        }
        self.revision += 1;
    }

    /// Points of the world-frame curve from `eta_from` to `eta_to`, every `ds` metres at most,
    /// with the exact end points.
    pub fn curve(&self, eta_from: f64, eta_to: f64, ds: f64) -> Vec<[f64; 2]> {
        let count = ((eta_to - eta_from) / ds).ceil().max(1.0) as usize;
        let h = (eta_to - eta_from) / count as f64;
        (0..=count).map(|i| self.position(eta_from + i as f64 * h)).collect()
    }

    /// x of the trace where it reaches height `y`. A function of the trace and `y` alone (Newton
    /// starts from the segment in which the trace reaches y, at its mean progress J_0 per metre),
    /// so it holds until the trace changes ([`Trace::revision`]).
    pub fn x_at_y(&self, y: f64) -> f64 {
        let segment = &self.segments[self.segments.partition_point(|s| s.start_xy[1] <= y).saturating_sub(1)];
        let guess = segment.eta_start + (y - segment.start_xy[1]) / segment.bessel_j0();
        self.position(self.eta_at_y(y, guess))[0]
    }

    /// eta at which the trace reaches height `y` (the curve is monotonic in y for w < pi/2):
    /// Newton steps on y(eta) - y = 0 with y' = cos theta_d (paper eq. 3), from `eta_guess`.
    pub fn eta_at_y(&self, y: f64, eta_guess: f64) -> f64 {
        let mut eta = eta_guess;
        for _ in 0..8 {
            let (position, theta) = self.segment_at(eta).position_and_angle(eta);
            let err = position[1] - y;
            eta -= err / theta.cos();
            if err.abs() < 1e-10 {
                break;
            }
        }
        eta
    }

    /// Distance from `point` to the curve between `eta_from` and `eta_to`: the nearest chord of a
    /// fine sampling, refined by Newton steps on the exact curve.
    pub fn distance(&self, point: [f64; 2], eta_from: f64, eta_to: f64) -> f64 {
        const DS: f64 = 0.02;
        let pts = self.curve(eta_from, eta_to, DS);
        let h = (eta_to - eta_from) / (pts.len() - 1) as f64;
        let (mut best, mut best_eta) = (f64::INFINITY, eta_from);
        for (i, pair) in pts.windows(2).enumerate() {
            let (d, t) = point_segment(point, pair[0], pair[1]);
            if d < best {
                best = d;
                best_eta = eta_from + (i as f64 + t) * h;
            }
        }
        // Newton on g(eta) = (X(eta) - p) . X'(eta) = 0, X' = (sin, cos), X'' = theta' (cos, -sin).
        let mut eta = best_eta;
        for _ in 0..4 {
            let x = self.position(eta);
            let (th, dth, _) = self.angle_derivs(eta);
            let (s, c) = th.sin_cos();
            let r = [x[0] - point[0], x[1] - point[1]];
            let g = r[0] * s + r[1] * c;
            let dg = 1.0 + dth * (r[0] * c - r[1] * s);
            if dg <= 0.0 {
                break;
            }
            eta = (eta - g / dg).clamp(eta_from, eta_to);
        }
        let x = self.position(eta);
        let refined = ((x[0] - point[0]).powi(2) + (x[1] - point[1]).powi(2)).sqrt();
        // The chords cut inside bends, so only the refined point is on the curve; keep the
        // chord estimate only if Newton wandered off (never seen, but cheap to guard).
        if refined <= best + 1e-3 {
            refined
        } else {
            best
        }
    }
}

/// Distance from `p` to the segment ab and the parameter t in [0, 1] of the nearest point.
pub fn point_segment(p: [f64; 2], a: [f64; 2], b: [f64; 2]) -> (f64, f64) {
    let ab = [b[0] - a[0], b[1] - a[1]];
    let ap = [p[0] - a[0], p[1] - a[1]];
    let len2 = ab[0] * ab[0] + ab[1] * ab[1];
    let t = if len2 > 0.0 { ((ap[0] * ab[0] + ap[1] * ab[1]) / len2).clamp(0.0, 1.0) } else { 0.0 };
    let d = [ap[0] - t * ab[0], ap[1] - t * ab[1]];
    ((d[0] * d[0] + d[1] * d[1]).sqrt(), t)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// int_a^b (sin theta_d, cos theta_d) by composite 8-point Gauss-Legendre quadrature.
    fn quadrature(gait: &Serpenoid, a: f64, b: f64) -> [f64; 2] {
        const NODES: [f64; 4] =
            [0.183_434_642_495_649_8, 0.525_532_409_916_329, 0.796_666_477_413_626_7, 0.960_289_856_497_536_2];
        const WEIGHTS: [f64; 4] =
            [0.362_683_783_378_362, 0.313_706_645_877_887_3, 0.222_381_034_453_374_47, 0.101_228_536_290_376_26];
        let panels = ((b - a).abs() / 0.05).ceil().max(1.0) as usize;
        let h = (b - a) / panels as f64;
        let mut sum = [0.0, 0.0];
        for p in 0..panels {
            let mid = a + (p as f64 + 0.5) * h;
            for (x, wt) in NODES.iter().zip(WEIGHTS) {
                for sign in [-1.0, 1.0] {
                    let (s, c) = gait.angle(mid + sign * 0.5 * h * x).sin_cos();
                    sum[0] += 0.5 * h * wt * s;
                    sum[1] += 0.5 * h * wt * c;
                }
            }
        }
        sum
    }

    #[test]
    fn closed_form_curve_matches_quadrature() {
        for (w, ql, psi) in [(0.2, 0.7, 0.1), (0.785, 2.5, -1.0), (1.2, 1.3, 2.0), (1.5, 4.0, 0.5)] {
            let gait = Gait::new(w, ql).unwrap();
            let trace = Trace::new(gait, psi, [0.3, -0.2]);
            for eta in [-7.3, -1.0, 0.4, 3.9, 12.5] {
                let q = quadrature(&trace.last().gait, 0.0, eta);
                let p = trace.position(eta);
                assert!((p[0] - 0.3 - q[0]).abs() < 1e-12, "x at {eta}: {} vs {}", p[0] - 0.3, q[0]);
                assert!((p[1] + 0.2 - q[1]).abs() < 1e-12, "y at {eta}");
            }
            // The axis is the cycle mean of x.
            let seg = trace.last();
            let cycle = seg.gait.cycle_length();
            let samples = 4000;
            let mean = (0..samples).map(|i| trace.position((i as f64 + 0.5) * cycle / samples as f64)[0]).sum::<f64>()
                / samples as f64;
            assert!((mean - seg.axis_x).abs() < 1e-6, "{mean} vs {}", seg.axis_x);
        }
    }

    #[test]
    fn continuous_switch_keeps_angle_and_slope_sign() {
        let mut trace = Trace::new(Gait::default(), 0.0, [0.0, 0.0]);
        for (i, eta_sw) in [0.3, 1.7, 3.1, 4.4, 6.0, 7.9].iter().enumerate() {
            let gait = Gait::new(0.8 + 0.05 * i as f64, 1.5 + 0.4 * i as f64).unwrap();
            let before = trace.last().gait.angle_derivs(*eta_sw);
            let seg = *trace.switch(*eta_sw, gait, SwitchRule::Continuous).unwrap();
            let after = seg.gait.angle_derivs(*eta_sw);
            assert!((before.0 - after.0).abs() < 1e-14, "{before:?} {after:?}");
            assert_eq!(before.1 >= 0.0, after.1 >= 0.0, "slope sign at {eta_sw}");
            // And the position of the curve is continuous.
            let p_new = seg.position(*eta_sw);
            let p_old = trace.segments()[i].position(*eta_sw);
            assert!((p_new[0] - p_old[0]).abs() < 1e-13 && (p_new[1] - p_old[1]).abs() < 1e-13);
        }
    }

    /// `x_at_y` is where the trace reaches y, behind, across and beyond switches, at amplitudes
    /// up to 1.3 rad (the env's actions reach 1.1; near W_MAX = 1.5, where the trace turns almost
    /// across the course, Newton's eight steps stop ~1e-6 m short); every change of the trace
    /// moves its revision; a checkpoint undoes the switches after it.
    #[test]
    fn x_at_y_is_on_the_trace_each_change_is_a_revision_and_checkpoints_undo_switches() {
        let mut trace = Trace::new(Gait::default(), 0.4, [0.2, 0.0]);
        let mut revision = trace.revision();
        let mut changed = |trace: &Trace, changed: bool| {
            assert_eq!(trace.revision() != revision, changed);
            revision = trace.revision();
        };
        for (i, eta_sw) in [1.3, 4.0, 4.0, 9.5].into_iter().enumerate() {
            let gait = Gait::new([1.2, 0.5, 1.3, 0.8][i], 1.0 + 0.7 * i as f64).unwrap();
            trace.switch(eta_sw, gait, SwitchRule::Naive).unwrap();
            changed(&trace, true);
        }
        trace.shift_x(0.3);
        changed(&trace, true);
        for k in 0..400 {
            let eta = -3.0 + 0.05 * k as f64;
            let point = trace.position(eta);
            let x = trace.x_at_y(point[1]);
            assert!((x - point[0]).abs() < 1e-9, "eta {eta}: x {x} against {point:?}");
        }
        // A checkpoint undoes later switches, one that replaced the last segment included.
        let (before, checkpoint) = (trace.clone(), trace.checkpoint());
        let eta_last = trace.last().eta_start;
        trace.switch(eta_last, Gait::new(0.7, 2.0).unwrap(), SwitchRule::Naive).unwrap();
        trace.switch(eta_last + 2.0, Gait::new(0.9, 1.5).unwrap(), SwitchRule::Naive).unwrap();
        assert_eq!(trace.segments().len(), before.segments().len() + 1, "the first switch replaced the last segment");
        trace.restore(checkpoint);
        changed(&trace, true);
        assert_eq!(trace, before);
        trace.restart(Gait::default(), 0.0, [0.0, 0.0]);
        changed(&trace, true);
        assert_eq!(trace, Trace::new(Gait::default(), 0.0, [0.0, 0.0]), "the revision is not part of the value");
    }

    /// Case 1 (paper Fig. 8) keeps theta_d and reverses its slope, where Case 2 keeps the slope's
    /// sign, at rising and falling switch points alike; both refuse |theta_sw| > w_b.
    #[test]
    fn slope_reversed_switch_keeps_angle_and_flips_slope_sign() {
        for (i, eta_sw) in [0.3, 1.7, 3.1, 4.4, 6.0, 7.9].iter().enumerate() {
            let gait = Gait::new(0.8 + 0.05 * i as f64, 1.5 + 0.4 * i as f64).unwrap();
            let old = Serpenoid::new(Gait::default(), 0.2);
            let before = old.angle_derivs(*eta_sw);
            for (rule, flips) in [(SwitchRule::SlopeReversed, true), (SwitchRule::Continuous, false)] {
                let new = Serpenoid::new(gait, old.switched_phase(*eta_sw, gait, rule).unwrap());
                let after = new.angle_derivs(*eta_sw);
                assert!((before.0 - after.0).abs() < 1e-14, "{rule:?} at {eta_sw}: {before:?} {after:?}");
                assert!(before.1.abs() > 1e-3 && after.1.abs() > 1e-3, "a switch point off the crests");
                assert_eq!(before.1 * after.1 < 0.0, flips, "{rule:?} at {eta_sw}: slope {} -> {}", before.1, after.1);
            }
        }
        let crest = Serpenoid::new(Gait::default(), 0.0);
        let err = crest.switched_phase(2.5, Gait::new(0.3, 2.0).unwrap(), SwitchRule::SlopeReversed);
        assert!(matches!(err, Err(SimError::InfeasibleSwitch { .. })));
        assert!(SwitchRule::SlopeReversed.keeps_angle() && !SwitchRule::Naive.keeps_angle());
    }

    #[test]
    fn naive_switch_jumps() {
        let mut trace = Trace::new(Gait::default(), 0.0, [0.0, 0.0]);
        let eta_sw = 1.0;
        let before = trace.angle_derivs(eta_sw).0;
        trace.switch(eta_sw, Gait::new(0.6, 1.0).unwrap(), SwitchRule::Naive).unwrap();
        let after = trace.angle_derivs(eta_sw).0;
        assert!((before - after).abs() > 0.1);
    }

    #[test]
    fn infeasible_switch_is_rejected_and_trace_unchanged() {
        let mut trace = Trace::new(Gait::default(), 0.0, [0.0, 0.0]);
        // At eta = L the angle is at its peak w = pi/4 > 0.3.
        let before = trace.clone();
        let err = trace.switch(2.5, Gait::new(0.3, 2.0).unwrap(), SwitchRule::Continuous);
        assert!(matches!(err, Err(SimError::InfeasibleSwitch { .. })));
        assert_eq!(trace, before);
    }

    #[test]
    fn next_feasible_point_is_where_angle_falls_to_new_amplitude() {
        let gait = Serpenoid::new(Gait::default(), 0.3);
        for eta in [0.0, 1.0, 2.2, 2.5, 3.7, 6.1, 7.5] {
            let w_b = 0.4;
            let e = gait.next_feasible_point(eta, w_b);
            assert!(e >= eta);
            let (th, dth, _) = gait.angle_derivs(e);
            assert!(th.abs() <= w_b + 1e-12, "eta {eta} -> {e}: theta {th}");
            if e > eta {
                assert!((th.abs() - w_b).abs() < 1e-12);
                assert!(th * dth <= 0.0, "|theta| must be falling");
                // No earlier feasible point in between.
                let mid = 0.5 * (eta + e);
                assert!(gait.angle(mid).abs() > w_b - 1e-12 || (e - eta) < 1e-9);
            }
        }
    }

    #[test]
    fn curve_of_zero_amplitude_limit_is_straight_and_axis_is_centred() {
        // A full cycle of a serpenoid advances y by 4L * J0(w); check against J0 series.
        let gait = Gait::default();
        let trace = Trace::new(gait, 0.0, [0.0, 0.0]);
        let p = trace.position(4.0 * gait.quarter_length);
        let w: f64 = gait.w;
        let j0 = (0..30).fold(0.0, |acc, m| {
            let fact: f64 = (1..=m).map(|i| i as f64).product();
            acc + (-1.0f64).powi(m) * (w / 2.0).powi(2 * m) / (fact * fact)
        });
        assert!((p[1] - 4.0 * gait.quarter_length * j0).abs() < 1e-12, "{p:?}");
        assert!(p[0].abs() < 1e-12);
        // With psi = 0 the curve starts on its axis' left crossing and swings to +x first.
        assert!(trace.last().axis_x > 0.0);
    }

    #[test]
    fn distance_to_curve_matches_known_offset() {
        let trace = Trace::new(Gait::default(), 0.0, [0.0, 0.0]);
        // A point 0.1 m to the left of the curve's normal at eta = 3.3.
        let eta = 3.3;
        let x = trace.position(eta);
        let th = trace.angle_derivs(eta).0;
        let normal = [th.cos(), -th.sin()];
        let p = [x[0] + 0.1 * normal[0], x[1] + 0.1 * normal[1]];
        let d = trace.distance(p, 0.0, 8.0);
        assert!((d - 0.1).abs() < 1e-9, "{d}");
    }
}
