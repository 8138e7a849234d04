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
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Family {
    /// One obstacle in an open field.
    Open,
    /// Walls and one obstacle between them.
    Corridor,
    /// Three obstacles one after another.
    Slalom,
    /// One of the three above, chosen uniformly.
    Mixed,
    /// The scenes users build: 1 to 8 obstacles, with or without corridor walls, with the
    /// ranges of its parameters (validated when it is made, see [`DenseParams`]).
    Dense(DenseParams),
}

impl Family {
    /// Every family's name, in the order `from_name` knows them.
    pub const NAMES: [&'static str; 5] = ["open", "corridor", "slalom", "mixed", "dense"];

    pub fn name(self) -> &'static str {
        match self {
            Family::Open => "open",
            Family::Corridor => "corridor",
            Family::Slalom => "slalom",
            Family::Mixed => "mixed",
            Family::Dense(_) => "dense",
        }
    }

    /// The family of this name, with its default parameters.
    pub fn from_name(name: &str) -> SimResult<Self> {
        match name {
            "open" => Ok(Family::Open),
            "corridor" => Ok(Family::Corridor),
            "slalom" => Ok(Family::Slalom),
            "mixed" => Ok(Family::Mixed),
            "dense" => Ok(Family::Dense(DenseParams::default())),
            _ => Err(SimError::InvalidParam {
                name: "scenario_family",
                value: format!("{name:?}"),
                allowed: format!("one of {:?}", Self::NAMES),
            }),
        }
    }

    /// The family of this name with parameters `params` (name, values), each checked; only
    /// `dense` takes parameters.
    pub fn with_params(name: &str, params: &[(&str, &[f64])]) -> SimResult<Self> {
        match Self::from_name(name)? {
            Family::Dense(mut dense) => {
                for (key, values) in params {
                    dense.set(key, values)?;
                }
                dense.validate()?;
                Ok(Family::Dense(dense))
            }
            family if params.is_empty() => Ok(family),
            family => Err(SimError::InvalidParam {
                name: "scenario_kwargs",
                value: format!("{:?}", params.iter().map(|p| p.0).collect::<Vec<_>>()),
                allowed: format!("none for the family {:?} (only 'dense' takes parameters)", family.name()),
            }),
        }
    }
}

/// The parameters of the `dense` family; every range is [lo, hi], m unless stated, drawn
/// uniformly.
///
/// Each scene has `count` obstacles (an integer), the first at y in `first_y`, then spaced
/// `spacing` apart along the course (centre to centre). With probability
/// `corridor_probability` it has walls at x = +-W/2, W in `corridor_width`. Each obstacle is a
/// rectangle with probability `rect_probability` (width across the course in `rect_width`,
/// depth in `rect_depth`) or else a circle (radius in `circle_radius`). In an open field its
/// centre x lies in `lateral`. In a corridor it lies inside the walls, and with probability
/// `wall_probability` it touches one of them (left or right alike); its size is capped so that
/// a gap of at least `min_gap` stays open beside it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DenseParams {
    pub count: [f64; 2],
    pub first_y: [f64; 2],
    pub spacing: [f64; 2],
    pub corridor_probability: f64,
    pub corridor_width: [f64; 2],
    pub rect_probability: f64,
    pub rect_width: [f64; 2],
    pub rect_depth: [f64; 2],
    pub circle_radius: [f64; 2],
    pub lateral: [f64; 2],
    pub wall_probability: f64,
    pub min_gap: f64,
}

impl Default for DenseParams {
    fn default() -> Self {
        Self {
            count: [1.0, 8.0],
            first_y: [6.0, 8.0],
            spacing: [3.0, 6.5],
            corridor_probability: 0.5,
            corridor_width: [2.8, 5.0],
            rect_probability: 0.6,
            rect_width: [0.3, 1.6],
            rect_depth: [0.3, 1.2],
            circle_radius: [0.15, 0.8],
            lateral: [-1.4, 1.4],
            wall_probability: 0.25,
            min_gap: 1.0,
        }
    }
}

/// How many values a parameter of `DenseParams` takes: 2 (a range) or 1.
const DENSE_RANGE: usize = 2;

impl DenseParams {
    /// The parameters' names, each with (smallest, largest) allowed value and whether it is a
    /// range (two values) or one value.
    pub const KEYS: [(&'static str, f64, f64, bool); 12] = [
        ("count", 1.0, 64.0, true),
        ("first_y", 1.0, 1e3, true),
        ("spacing", 0.5, 100.0, true),
        ("corridor_probability", 0.0, 1.0, false),
        ("corridor_width", 1.0, 100.0, true),
        ("rect_probability", 0.0, 1.0, false),
        ("rect_width", 0.01, 20.0, true),
        ("rect_depth", 0.01, 20.0, true),
        ("circle_radius", 0.01, 10.0, true),
        ("lateral", -50.0, 50.0, true),
        ("wall_probability", 0.0, 1.0, false),
        ("min_gap", 0.0, 10.0, false),
    ];

    /// The values of parameter `key` (as `set` takes them).
    pub fn get(&self, key: &str) -> Option<Vec<f64>> {
        let pair = |r: [f64; 2]| Some(r.to_vec());
        match key {
            "count" => pair(self.count),
            "first_y" => pair(self.first_y),
            "spacing" => pair(self.spacing),
            "corridor_probability" => Some(vec![self.corridor_probability]),
            "corridor_width" => pair(self.corridor_width),
            "rect_probability" => Some(vec![self.rect_probability]),
            "rect_width" => pair(self.rect_width),
            "rect_depth" => pair(self.rect_depth),
            "circle_radius" => pair(self.circle_radius),
            "lateral" => pair(self.lateral),
            "wall_probability" => Some(vec![self.wall_probability]),
            "min_gap" => Some(vec![self.min_gap]),
            _ => None,
        }
    }

    /// Set parameter `key` to `values` (a range [lo, hi] or one value), each value checked
    /// against the parameter's bounds; the whole set is checked by `validate`.
    pub fn set(&mut self, key: &str, values: &[f64]) -> SimResult<()> {
        let Some(&(name, lo, hi, is_range)) = Self::KEYS.iter().find(|k| k.0 == key) else {
            return Err(SimError::InvalidParam {
                name: "scenario_kwargs",
                value: format!("{key:?}"),
                allowed: format!("the dense family's parameters {:?}", Self::KEYS.map(|k| k.0)),
            });
        };
        let expected = if is_range { DENSE_RANGE } else { 1 };
        let in_bounds = values.iter().all(|v| v.is_finite() && (lo..=hi).contains(v));
        let ordered = !is_range || values.len() != DENSE_RANGE || values[0] <= values[1];
        if values.len() != expected || !in_bounds || !ordered {
            let shape =
                if is_range { format!("[lo, hi] with {lo} <= lo <= hi <= {hi}") } else { format!("[{lo}, {hi}]") };
            return Err(SimError::InvalidParam { name, value: format!("{values:?}"), allowed: shape });
        }
        let pair = [values[0], values[values.len() - 1]];
        match key {
            "count" => self.count = pair,
            "first_y" => self.first_y = pair,
            "spacing" => self.spacing = pair,
            "corridor_probability" => self.corridor_probability = values[0],
            "corridor_width" => self.corridor_width = pair,
            "rect_probability" => self.rect_probability = values[0],
            "rect_width" => self.rect_width = pair,
            "rect_depth" => self.rect_depth = pair,
            "circle_radius" => self.circle_radius = pair,
            "lateral" => self.lateral = pair,
            "wall_probability" => self.wall_probability = values[0],
            _ => self.min_gap = values[0],
        }
        Ok(())
    }

    /// Check every parameter, and that the scenes drawn are valid scenarios: whole counts, and a
    /// corridor wide enough for the gap `min_gap` beside the smallest obstacle.
    pub fn validate(&self) -> SimResult<()> {
        for (key, ..) in Self::KEYS {
            let values = self.get(key).expect("every key has values");
            let mut copy = *self;
            copy.set(key, &values)?;
        }
        if self.count.iter().any(|c| c.fract() != 0.0) {
            return Err(SimError::InvalidParam {
                name: "count",
                value: format!("{:?}", self.count),
                allowed: "whole numbers of obstacles in [1, 64]".into(),
            });
        }
        let smallest = self.rect_width[0].min(2.0 * self.circle_radius[0]);
        if self.corridor_probability > 0.0 && self.corridor_width[0] < smallest + self.min_gap {
            return Err(SimError::InvalidParam {
                name: "corridor_width",
                value: format!("{:?}", self.corridor_width),
                allowed: format!("at least the smallest obstacle plus min_gap = {}", smallest + self.min_gap),
            });
        }
        Ok(())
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
    if let Family::Dense(params) = family {
        return sample_dense(&params, draws, out);
    }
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

/// A scene of the `dense` family (see [`DenseParams`] for the draws).
fn sample_dense(p: &DenseParams, draws: &mut impl RawDraws, out: &mut DrawnScenario) {
    out.family = Family::Dense(*p);
    out.phase = draws.uniform((0.0, 2.0 * PI));
    out.obstacles.clear();
    let range = |r: [f64; 2]| (r[0], r[1]);
    let count = p.count[0] as u32 + integers_up_to(draws, (p.count[1] - p.count[0]) as u32);
    out.corridor_width = (draws.next_double() < p.corridor_probability).then(|| draws.uniform(range(p.corridor_width)));
    let mut y = draws.uniform(range(p.first_y));
    for _ in 0..count {
        let is_rect = draws.next_double() < p.rect_probability;
        let mut shape = if is_rect {
            Shape::Rect { width: draws.uniform(range(p.rect_width)), depth: draws.uniform(range(p.rect_depth)) }
        } else {
            Shape::Circle { radius: draws.uniform(range(p.circle_radius)) }
        };
        let x = match out.corridor_width {
            None => draws.uniform(range(p.lateral)),
            Some(width) => {
                // Capped so that a gap of min_gap stays open beside it (validate: it can).
                let largest_half = 0.5 * (width - p.min_gap);
                shape = match shape {
                    Shape::Rect { width, depth } => Shape::Rect { width: width.min(2.0 * largest_half), depth },
                    Shape::Circle { radius } => Shape::Circle { radius: radius.min(largest_half) },
                };
                let half = match shape {
                    Shape::Rect { width, .. } => 0.5 * width,
                    Shape::Circle { radius } => radius,
                };
                let touches_wall = draws.next_double() < p.wall_probability;
                let side = if draws.next_double() < 0.5 { -1.0 } else { 1.0 };
                let inside = 0.5 * width - half;
                if touches_wall {
                    side * inside
                } else {
                    // Inside the walls, and the gap on the far side from `side` at least min_gap.
                    let (lo, hi) = (-inside, inside - p.min_gap);
                    side * draws.uniform((lo, hi.max(lo)))
                }
            }
        };
        out.obstacles.push(Obstacle { center: [x, y], shape });
        y += draws.uniform(range(p.spacing));
    }
}

/// `Generator.integers(0, k + 1)`: a whole number in [0, k].
fn integers_up_to(draws: &mut impl RawDraws, k: u32) -> u32 {
    if k == 0 {
        0
    } else {
        draws.integer_below(k + 1)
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

    /// Every dense scene is a valid scenario within the documented ranges: 1-8 obstacles spaced
    /// 3-6.5 m apart, inside the walls with a gap of min_gap beside each, some touching a wall.
    #[test]
    fn dense_scenes_keep_their_ranges() {
        let p = DenseParams::default();
        let mut rng = Pcg64::from_numpy_state(12345, 2 * 12345 + 1, false, 0);
        let (mut counts, mut corridors, mut touching) = ([0usize; 9], 0, 0);
        for _ in 0..4000 {
            let s = sample(Family::Dense(p), &mut rng);
            s.scenario();
            counts[s.obstacles.len()] += 1;
            for pair in s.obstacles.windows(2) {
                let gap = pair[1].center[1] - pair[0].center[1];
                assert!((3.0..=6.5).contains(&gap), "{s:?}");
            }
            for o in &s.obstacles {
                let [hw, hd] = o.half_extents();
                assert!(hw <= 0.8 + 1e-12 && hd <= 0.8 + 1e-12, "widths up to 1.6 m: {o:?}");
                if let Some(w) = s.corridor_width {
                    let (left, right) = (o.center[0] - hw + 0.5 * w, 0.5 * w - o.center[0] - hw);
                    assert!(left >= -1e-12 && right >= -1e-12, "inside the walls: {s:?}");
                    assert!(left.max(right) >= p.min_gap - 1e-12, "a gap of min_gap beside it: {s:?}");
                    touching += (left.min(right) < 1e-12) as usize;
                } else {
                    assert!(o.center[0].abs() <= 1.4, "{o:?}");
                }
            }
            corridors += s.corridor_width.is_some() as usize;
            assert!(!s.corridor_width.is_some_and(|w| !(2.8..=5.0).contains(&w)));
        }
        assert_eq!(counts[0], 0);
        assert!(counts[1..].iter().all(|&c| c > 350), "each count 1-8 drawn about 500 times: {counts:?}");
        assert!((1800..2200).contains(&corridors), "{corridors}");
        assert!(touching > 1000, "{touching} obstacles touching a wall");
    }

    /// The dense family's parameters are checked by name, with their allowed values.
    #[test]
    fn dense_parameters_are_checked_by_name() {
        let err = |name: &str, params: &[(&str, &[f64])]| match Family::with_params(name, params) {
            Err(SimError::InvalidParam { name, allowed, .. }) => format!("{name}: {allowed}"),
            other => panic!("{other:?}"),
        };
        assert!(err("dense", &[("spacing", &[4.0, 3.0])]).starts_with("spacing: [lo, hi]"));
        assert!(err("dense", &[("count", &[0.0, 3.0])]).starts_with("count:"));
        assert!(err("dense", &[("count", &[1.5, 3.0])]).starts_with("count: whole"));
        assert!(err("dense", &[("wall_probability", &[0.2, 0.3])]).starts_with("wall_probability: [0, 1]"));
        assert!(err("dense", &[("colour", &[1.0])]).starts_with("scenario_kwargs"));
        assert!(err("dense", &[("corridor_width", &[1.0, 1.2])]).starts_with("corridor_width: at least"));
        assert!(err("mixed", &[("count", &[1.0, 2.0])]).starts_with("scenario_kwargs"));
        assert!(err("dens", &[]).starts_with("scenario_family"));
        let four = Family::with_params("dense", &[("count", &[4.0, 4.0]), ("corridor_probability", &[0.0])]);
        let Ok(Family::Dense(p)) = four else { panic!("{four:?}") };
        assert_eq!((p.count, p.corridor_probability, p.spacing), ([4.0, 4.0], 0.0, [3.0, 6.5]));
        let mut rng = Pcg64::from_numpy_state(1, 3, false, 0);
        assert!((0..50).all(|_| sample(Family::Dense(p), &mut rng).obstacles.len() == 4));
    }
}
