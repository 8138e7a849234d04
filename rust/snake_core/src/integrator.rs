//! The simulator's integrator: fixed-step classical RK4 of the model's ODE, its stage buffers
//! reused across steps, the build for AVX2 and FMA, and the dense output between a step's ends.
//!
//! RK4 at dt = 5 ms is accurate to ~1e-9 here; it was chosen over adaptive schemes because a
//! fixed step makes runs bit-reproducible and cheap to batch.

use crate::dynamics::Scratch;
use crate::error::{SimError, SimResult};
use crate::fastmath::{self, NearRef};
use crate::lanes::{MulAdd, Separate};
use crate::sim::{phase_arg, Model, THETA};
use crate::trace::Serpenoid;

/// RK4 stage buffers, reused across steps.
#[derive(Debug, Clone)]
pub(crate) struct Rk4 {
    k: [Vec<f64>; 4],
    stage: Vec<f64>,
    /// sin and cos of the angles of the later stages. Those of the first stage stay in the
    /// scratch, and the later stages, whose angles differ from the first's by milliradians, get
    /// theirs from them by the angle sum (`fastmath::sin_cos_near_into_and`).
    trig: [Vec<f64>; 2],
    /// A joint torque was clipped to the torque limit at some stage of the last step.
    pub(crate) saturated: bool,
}

/// `out = y + h k`, element by element.
#[inline(always)]
fn axpy<M: MulAdd>(out: &mut [f64], y: &[f64], h: f64, k: &[f64]) {
    for ((o, &y), &k) in out.iter_mut().zip(y).zip(k) {
        *o = M::mul_add(h, k, y);
    }
}

impl Rk4 {
    /// The state at t + theta h of the last step from (t, y) with step h, 0 <= theta <= 1, by
    /// RK4's continuous extension of order 3 (Hairer, Norsett & Wanner, Solving ODEs I, II.6):
    /// y + h (b1 k1 + b2 (k2 + k3) + b4 k4), exact at theta = 0 and 1.
    #[inline(always)] // into the env step's AVX2 build
    pub(crate) fn dense_into(&self, y: &[f64], h: f64, theta: f64, out: &mut [f64]) {
        let (t2, t3) = (theta * theta, theta * theta * theta);
        let b1 = theta - 1.5 * t2 + t3 * (2.0 / 3.0);
        let b23 = t2 - t3 * (2.0 / 3.0);
        let b4 = t3 * (2.0 / 3.0) - 0.5 * t2;
        let [k1, k2, k3, k4] = &self.k;
        for (i, o) in out.iter_mut().enumerate() {
            *o = y[i] + h * (b1 * k1[i] + b23 * (k2[i] + k3[i]) + b4 * k4[i]);
        }
    }

    pub(crate) fn new(len: usize) -> Self {
        let links = len - THETA;
        Self {
            k: std::array::from_fn(|_| vec![0.0; len]),
            stage: vec![0.0; len],
            trig: std::array::from_fn(|_| vec![0.0; links]),
            saturated: false,
        }
    }

    /// Zero every buffer, as `new` leaves them.
    pub(crate) fn clear(&mut self) {
        for buffer in self.k.iter_mut().chain([&mut self.stage]).chain(self.trig.iter_mut()) {
            buffer.fill(0.0);
        }
        self.saturated = false;
    }

    /// One classical RK4 step of size h from (t, y) into `out`.
    ///
    /// On x86_64 CPUs with AVX2 and FMA the same code runs compiled for them: three-operand and
    /// wider vector instructions, and fused multiply-adds in the hot loops (rounded once, so the
    /// last bits differ from the portable build's; every run on a given machine is still
    /// reproducible bit for bit).
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn step(
        &mut self,
        model: &Model,
        gait: &Serpenoid,
        s: &mut Scratch,
        t: f64,
        y: &[f64],
        h: f64,
        out: &mut [f64],
    ) -> SimResult<()> {
        #[cfg(target_arch = "x86_64")]
        {
            if crate::lanes::has_avx2_fma() {
                // SAFETY: the CPU supports AVX2 and FMA, checked just above.
                return unsafe { self.step_avx2_fma(model, gait, s, t, y, h, out) };
            }
        }
        self.step_portable(model, gait, s, t, y, h, out)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    #[allow(clippy::too_many_arguments)]
    pub(crate) unsafe fn step_avx2_fma(
        &mut self,
        model: &Model,
        gait: &Serpenoid,
        s: &mut Scratch,
        t: f64,
        y: &[f64],
        h: f64,
        out: &mut [f64],
    ) -> SimResult<()> {
        self.step_body::<crate::lanes::Fused>(model, gait, s, t, y, h, out)
    }

    #[inline(never)]
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn step_portable(
        &mut self,
        model: &Model,
        gait: &Serpenoid,
        s: &mut Scratch,
        t: f64,
        y: &[f64],
        h: f64,
        out: &mut [f64],
    ) -> SimResult<()> {
        self.step_body::<Separate>(model, gait, s, t, y, h, out)
    }

    /// The four stages as a loop, so that the inlined right-hand side appears once.
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    fn step_body<M: MulAdd>(
        &mut self,
        model: &Model,
        gait: &Serpenoid,
        s: &mut Scratch,
        t: f64,
        y: &[f64],
        h: f64,
        out: &mut [f64],
    ) -> SimResult<()> {
        /// Stage offsets: k1 at t, k2 and k3 at t + h/2, k4 at t + h.
        const C: [f64; 4] = [0.0, 0.5, 0.5, 1.0];
        let len = y.len();
        let n = len - THETA;
        // Every buffer as a slice of its final length, once.
        let (y, out, stage) = (&y[..len], &mut out[..len], &mut self.stage[..len]);
        let [k1, k2, k3, k4] = &mut self.k;
        let mut ks = [&mut k1[..len], &mut k2[..len], &mut k3[..len], &mut k4[..len]];
        let mut links = s.links(n);
        let [sin_b, cos_b] = &mut self.trig;
        let (mut sin_b, mut cos_b) = (&mut sin_b[..n], &mut cos_b[..n]);
        let (theta0, arg0) = (&y[THETA..], phase_arg(gait, y));
        let mut phase0 = (0.0, 1.0);
        let mut saturated = false;
        for (st, &c) in C.iter().enumerate() {
            let (done, rest) = ks.split_at_mut(st);
            let k_out = &mut *rest[0];
            if st == 0 {
                phase0 = fastmath::sin_cos_into_and(theta0, arg0, links.sin, links.cos);
                saturated |= model.rhs_filled::<M>(t, y, gait, phase0, &mut links, k_out)?.0.saturated;
                // From now on the scratch keeps the first stage's sines and cosines and the
                // stages write theirs to the other buffers.
                std::mem::swap(&mut links.sin, &mut sin_b);
                std::mem::swap(&mut links.cos, &mut cos_b);
            } else {
                axpy::<M>(stage, y, c * h, done[st - 1]);
                let (theta, arg) = (&stage[THETA..], phase_arg(gait, stage));
                let r = NearRef { x: theta0, sin: sin_b, cos: cos_b, extra: arg0, extra_sin_cos: phase0 };
                let phase = match fastmath::sin_cos_near_into_and_with::<M>(theta, arg, r, links.sin, links.cos) {
                    Some(phase) => phase,
                    None => fastmath::sin_cos_into_and(theta, arg, links.sin, links.cos),
                };
                saturated |= model.rhs_filled::<M>(t + c * h, stage, gait, phase, &mut links, k_out)?.0.saturated;
            }
        }
        let [k1, k2, k3, k4] = ks;
        let (k1, k2, k3, k4) = (&*k1, &*k2, &*k3, &*k4);
        let h6 = h / 6.0;
        let mut finite = true;
        for ((((o, &y), &k1), &k2), (&k3, &k4)) in out.iter_mut().zip(y).zip(k1).zip(k2).zip(k3.iter().zip(k4)) {
            *o = M::mul_add(h6, M::mul_add(2.0, k2 + k3, k1) + k4, y);
            finite &= o.is_finite();
        }
        self.saturated = saturated;
        if finite {
            Ok(())
        } else {
            Err(SimError::NonFinite { t: t + h, what: "state after an RK4 step" })
        }
    }
}
