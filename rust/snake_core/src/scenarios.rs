//! The scenario families of SnakeAvoid-v0 and their random draws (documented, with their ranges,
//! in the Python module `snake_avoid.scenarios`).
//!
//! A draw takes numpy's raw draws ([`RawDraws`]) and turns them into values exactly as numpy's
//! `Generator` does: `uniform(lo, hi)` = lo + (hi - lo) * next_double, `integers(0, k)` by
//! Lemire's rejection on 32-bit draws. So a scenario is the same bit for bit whether its raw draws
//! come from a numpy bit generator (the binding reads them through numpy's C interface) or from
//! [`Pcg64`], numpy's default bit generator written here, which a batch of environments carries
//! to draw its next episodes inside the parallel step.

use crate::error::{SimError, SimResult};
use crate::geometry::{Obstacle, Scenario, Shape};
use std::f64::consts::PI;

/// Obstacle centre y of `open` and `corridor`, m.
pub const OBSTACLE_Y: (f64, f64) = (6.0, 9.0);
/// Obstacle centre x in an open field, m.
pub const OBSTACLE_X: (f64, f64) = (-1.4, 1.4);
/// Probability that an obstacle is a rectangle (else a circle).
pub const RECT_PROBABILITY: f64 = 0.6;
/// Rectangle width (across the course) and depth (along it), m.
pub const RECT_WIDTH: (f64, f64) = (0.3, 1.0);
pub const RECT_DEPTH: (f64, f64) = (0.3, 1.2);
pub const CIRCLE_RADIUS: (f64, f64) = (0.15, 0.5);
/// Corridor width W (walls at x = +-W/2), m.
pub const CORRIDOR_WIDTH: (f64, f64) = (3.4, 4.2);
/// Obstacles of a slalom, the first one's y and the spacing along y, m.
pub const SLALOM_COUNT: usize = 3;
pub const SLALOM_FIRST_Y: (f64, f64) = (6.0, 8.0);
pub const SLALOM_SPACING: (f64, f64) = (4.5, 6.5);

/// The named ranges above, for the binding (Python reads them from here).
pub const RANGES: [(&str, (f64, f64)); 8] = [
    ("obstacle_y", OBSTACLE_Y),
    ("obstacle_x", OBSTACLE_X),
    ("rect_width", RECT_WIDTH),
    ("rect_depth", RECT_DEPTH),
    ("circle_radius", CIRCLE_RADIUS),
    ("corridor_width", CORRIDOR_WIDTH),
    ("slalom_first_y", SLALOM_FIRST_Y),
    ("slalom_spacing", SLALOM_SPACING),
];

/// A scenario family.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Family {
    /// One obstacle in an open field.
    Open,
    /// Walls and one obstacle between them.
    Corridor,
    /// Three obstacles one after another.
    Slalom,
    /// One of the three above, chosen uniformly.
    Mixed,
}

impl Family {
    pub const ALL: [Family; 4] = [Family::Open, Family::Corridor, Family::Slalom, Family::Mixed];

    pub fn name(self) -> &'static str {
        match self {
            Family::Open => "open",
            Family::Corridor => "corridor",
            Family::Slalom => "slalom",
            Family::Mixed => "mixed",
        }
    }

    pub fn from_name(name: &str) -> SimResult<Self> {
        Self::ALL.into_iter().find(|f| f.name() == name).ok_or_else(|| SimError::InvalidParam {
            name: "scenario_family",
            value: format!("{name:?}"),
            allowed: "'open', 'corridor', 'slalom' or 'mixed'".into(),
        })
    }
}

/// The raw draws of a numpy bit generator that `Generator.uniform` and `Generator.integers`
/// are made of.
pub trait RawDraws {
    /// A double in [0, 1) (numpy's `next_double`).
    fn next_double(&mut self) -> f64;
    /// 32 random bits (numpy's `next_uint32`).
    fn next_u32(&mut self) -> u32;

    /// `Generator.uniform(lo, hi)`.
    fn uniform(&mut self, (lo, hi): (f64, f64)) -> f64 {
        lo + (hi - lo) * self.next_double()
    }

    /// `Generator.integers(0, k)` for 2 <= k <= 2^32 - 1: Lemire's rejection on 32-bit draws,
    /// as numpy draws it.
    fn integer_below(&mut self, k: u32) -> u32 {
        assert!(k >= 2, "numpy takes another path for k < 2");
        let k64 = u64::from(k);
        let mut m = u64::from(self.next_u32()) * k64;
        if (m as u32) < k {
            let threshold = (u32::MAX - (k - 1)) % k;
            while (m as u32) < threshold {
                m = u64::from(self.next_u32()) * k64;
            }
        }
        (m >> 32) as u32
    }
}

/// numpy's `PCG64` bit generator (PCG XSL-RR 128/64), with its state as numpy holds it, so
/// draws continue a numpy generator's stream exactly.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Pcg64 {
    state: u128,
    increment: u128,
    /// The upper half of the last 64-bit draw is kept for the next 32-bit draw; numpy keeps
    /// `uinteger` when it uses it up and only clears `has_uint32`, and so does this.
    has_uint32: bool,
    uinteger: u32,
}

/// The LCG multiplier of numpy's PCG64.
const PCG64_MULTIPLIER: u128 = 0x2360_ED05_1FC6_5DA4_4385_DF64_9FCC_F645;

impl Pcg64 {
    /// From numpy's `PCG64.state`: `state["state"]`, `state["inc"]`, `has_uint32`, `uinteger`.
    pub fn from_numpy_state(state: u128, increment: u128, has_uint32: bool, uinteger: u32) -> Self {
        Self { state, increment, has_uint32, uinteger }
    }

    /// The state in numpy's terms (see `from_numpy_state`).
    pub fn numpy_state(&self) -> (u128, u128, bool, u32) {
        (self.state, self.increment, self.has_uint32, self.uinteger)
    }

    pub fn next_u64(&mut self) -> u64 {
        self.state = self.state.wrapping_mul(PCG64_MULTIPLIER).wrapping_add(self.increment);
        let s = self.state;
        (((s >> 64) as u64) ^ (s as u64)).rotate_right((s >> 122) as u32)
    }
}

impl RawDraws for Pcg64 {
    fn next_double(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / 9_007_199_254_740_992.0)
    }

    fn next_u32(&mut self) -> u32 {
        if self.has_uint32 {
            self.has_uint32 = false;
            return self.uinteger;
        }
        let next = self.next_u64();
        (self.has_uint32, self.uinteger) = (true, (next >> 32) as u32);
        next as u32
    }
}

/// A drawn scenario, as `snake_avoid.scenarios.Scenario` has it: the family it was drawn from
/// (for `mixed`, the one chosen), the gait phase at the head, the corridor width W and the
/// obstacles in the order drawn.
#[derive(Debug, Clone, PartialEq)]
pub struct DrawnScenario {
    pub family: Family,
    pub phase: f64,
    pub corridor_width: Option<f64>,
    pub obstacles: Vec<Obstacle>,
}

impl DrawnScenario {
    /// The geometry the environment steps in.
    pub fn scenario(&self) -> Scenario {
        let scenario = Scenario::new(self.corridor_half_width(), self.obstacles.clone());
        scenario.expect("drawn scenarios lie within the valid ranges")
    }

    /// W/2, as `Scenario` has it.
    pub fn corridor_half_width(&self) -> Option<f64> {
        self.corridor_width.map(|w| 0.5 * w)
    }
}

impl Default for DrawnScenario {
    /// An open field without obstacles: storage for `sample_into`.
    fn default() -> Self {
        Self { family: Family::Open, phase: 0.0, corridor_width: None, obstacles: Vec::new() }
    }
}

/// Draw a scenario of `family`.
pub fn sample(family: Family, draws: &mut impl RawDraws) -> DrawnScenario {
    let mut out = DrawnScenario::default();
    sample_into(family, draws, &mut out);
    out
}

/// `sample` into `out`, in its storage: no allocation once it has held as many obstacles.
pub fn sample_into(family: Family, draws: &mut impl RawDraws, out: &mut DrawnScenario) {
    let family = match family {
        Family::Mixed => [Family::Open, Family::Corridor, Family::Slalom][draws.integer_below(3) as usize],
        f => f,
    };
    out.family = family;
    out.phase = draws.uniform((0.0, 2.0 * PI));
    out.obstacles.clear();
    match family {
        Family::Open => {
            out.corridor_width = None;
            let y = draws.uniform(OBSTACLE_Y);
            out.obstacles.push(obstacle(draws, y, None));
        }
        Family::Corridor => {
            let width = draws.uniform(CORRIDOR_WIDTH);
            out.corridor_width = Some(width);
            let y = draws.uniform(OBSTACLE_Y);
            out.obstacles.push(obstacle(draws, y, Some(0.5 * width)));
        }
        _ => {
            out.corridor_width = None;
            let mut y = draws.uniform(SLALOM_FIRST_Y);
            for _ in 0..SLALOM_COUNT {
                out.obstacles.push(obstacle(draws, y, None));
                y += draws.uniform(SLALOM_SPACING);
            }
        }
    }
}

/// One obstacle centred at height y; with `inside` = W/2 it lies wholly within the corridor.
fn obstacle(draws: &mut impl RawDraws, y: f64, inside: Option<f64>) -> Obstacle {
    let is_rect = draws.next_double() < RECT_PROBABILITY;
    let (shape, half) = if is_rect {
        let (width, depth) = (draws.uniform(RECT_WIDTH), draws.uniform(RECT_DEPTH));
        (Shape::Rect { width, depth }, 0.5 * width)
    } else {
        let radius = draws.uniform(CIRCLE_RADIUS);
        (Shape::Circle { radius }, radius)
    };
    let x = draws.uniform(inside.map_or(OBSTACLE_X, |inside| (-inside + half, inside - half)));
    Obstacle { center: [x, y], shape }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `numpy.random.PCG64(0)`: its state, its first raw draws, and a Generator's `random()`,
    /// `integers(0, 3)` and buffered 32-bit half after them (numpy 2.3).
    #[test]
    fn pcg64_continues_numpy_streams() {
        let seeded = || {
            Pcg64::from_numpy_state(
                0x1aa1_b534_5996_452d_0958_5eb7_a695_61e3,
                0x418d_dadb_3af7_1a82_5881_33bc_4478_73a9,
                false,
                0,
            )
        };
        let mut raw = seeded();
        assert_eq!(
            [raw.next_u64(), raw.next_u64(), raw.next_u64()],
            [0xa30febcfd9c2825f, 0x4510bdf882d9d721, 0xa7d3da94ecde8b8]
        );
        let mut rng = seeded();
        assert_eq!(rng.next_double(), 0.6369616873214543);
        assert_eq!(rng.integer_below(3), 1);
        assert!(rng.numpy_state().2);
        assert_eq!(rng.numpy_state().3, 1158725112);
        assert_eq!(rng.next_u32(), 1158725112);
        assert!(!rng.numpy_state().2);
        assert_eq!(rng.numpy_state().3, 1158725112, "kept, as numpy keeps it");
    }

    struct Fixed(Vec<f64>, Vec<u32>);
    impl RawDraws for Fixed {
        fn next_double(&mut self) -> f64 {
            self.0.remove(0)
        }
        fn next_u32(&mut self) -> u32 {
            self.1.remove(0)
        }
    }

    /// Lemire's method: k = 3 maps the 32-bit draw u to floor(3 u / 2^32), rejecting the low
    /// products below 2^32 mod 3 = 1.
    #[test]
    fn integer_below_is_lemires_rejection() {
        let mut d = Fixed(vec![], vec![0, u32::MAX, 0x5555_5556, 0xAAAA_AAAB]);
        // u = 0: product 0 < threshold 1, rejected; u = 2^32 - 1 -> 2.
        assert_eq!(d.integer_below(3), 2);
        assert_eq!(d.integer_below(3), 1);
        assert_eq!(d.integer_below(3), 2);
    }

    /// A corridor's obstacle lies inside its walls, whatever the draws.
    #[test]
    fn corridor_obstacles_lie_between_the_walls() {
        for (u, v) in [(0.0, 0.0), (0.999_999, 0.999_999), (0.3, 0.7)] {
            let doubles = vec![0.5, v, 0.5, u, v, v, u];
            let s = sample(Family::Corridor, &mut Fixed(doubles, vec![]));
            let half = 0.5 * s.corridor_width.expect("corridor");
            let o = s.obstacles[0];
            assert!(o.center[0].abs() + o.half_extents()[0] <= half + 1e-12, "{s:?}");
            s.scenario();
        }
    }
}
