//! Obstacles, corridor walls and the body's clearance.
//!
//! Every link is a capsule: its centre segment thickened by the body half-width r. An obstacle is
//! an axis-aligned rectangle or a circle; a corridor (a pipe or duct, paper Fig. 3-4) is a pair of
//! walls at x = +-W/2. Clearance is the signed gap between the body surface and the nearest
//! obstacle or wall; contact is clearance <= 0.
//!
//! Exact capsule distances are only computed where they could matter. Bounding boxes give lower
//! bounds of the distances: an obstacle whose box is farther from the body's box than the best
//! clearance so far is skipped, and so is, within an obstacle still in question, a link whose
//! own box shows it can neither touch the obstacle nor beat the best clearance so far. Both
//! skips leave the result exactly as the exhaustive search has it (tested against it).

use crate::error::{check_range, SimError, SimResult};
use crate::trace::point_segment;

/// Shape of an obstacle, centred on its position.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Shape {
    /// Axis-aligned rectangle: `width` across the course (x), `depth` along it (y), m.
    Rect { width: f64, depth: f64 },
    /// Circle of `radius`, m.
    Circle { radius: f64 },
}

/// One obstacle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Obstacle {
    /// Centre, m.
    pub center: [f64; 2],
    pub shape: Shape,
}

impl Obstacle {
    /// Half extents of the bounding box, m.
    pub fn half_extents(&self) -> [f64; 2] {
        match self.shape {
            Shape::Rect { width, depth } => [0.5 * width, 0.5 * depth],
            Shape::Circle { radius } => [radius, radius],
        }
    }

    /// y of the obstacle's far side (its bounding box's largest y), m.
    pub fn far_y(&self) -> f64 {
        self.center[1] + self.half_extents()[1]
    }

    /// Distance from the segment ab to the obstacle (0 if they overlap), m.
    pub fn segment_distance(&self, a: [f64; 2], b: [f64; 2]) -> f64 {
        match self.shape {
            Shape::Circle { radius } => (point_segment(self.center, a, b).0 - radius).max(0.0),
            Shape::Rect { .. } => segment_box_distance(a, b, self.center, self.half_extents()),
        }
    }

    pub fn validate(&self) -> SimResult<()> {
        check_range("obstacle.x", self.center[0], -1e4, 1e4)?;
        check_range("obstacle.y", self.center[1], -1e4, 1e4)?;
        match self.shape {
            Shape::Rect { width, depth } => {
                check_range("obstacle.width", width, 1e-3, 100.0)?;
                check_range("obstacle.depth", depth, 1e-3, 100.0)
            }
            Shape::Circle { radius } => check_range("obstacle.radius", radius, 1e-3, 50.0),
        }
    }
}

/// Distance from point p to the box (centre c, half extents h); 0 inside.
fn point_box_distance(p: [f64; 2], c: [f64; 2], h: [f64; 2]) -> f64 {
    let dx = ((p[0] - c[0]).abs() - h[0]).max(0.0);
    let dy = ((p[1] - c[1]).abs() - h[1]).max(0.0);
    (dx * dx + dy * dy).sqrt()
}

/// Whether segment ab meets the box (slab clipping, Liang-Barsky).
fn segment_meets_box(a: [f64; 2], b: [f64; 2], c: [f64; 2], h: [f64; 2]) -> bool {
    let (mut t0, mut t1) = (0.0f64, 1.0f64);
    for axis in 0..2 {
        let d = b[axis] - a[axis];
        let lo = c[axis] - h[axis] - a[axis];
        let hi = c[axis] + h[axis] - a[axis];
        if d == 0.0 {
            if lo > 0.0 || hi < 0.0 {
                return false;
            }
        } else {
            let (mut ta, mut tb) = (lo / d, hi / d);
            if ta > tb {
                std::mem::swap(&mut ta, &mut tb);
            }
            t0 = t0.max(ta);
            t1 = t1.min(tb);
            if t0 > t1 {
                return false;
            }
        }
    }
    true
}

/// Exact distance between segment ab and a box: 0 if they meet, else the smallest of the end
/// points' distances to the box and the corners' distances to the segment (the nearest pair of
/// two disjoint convex polygons always includes a vertex of one of them).
pub fn segment_box_distance(a: [f64; 2], b: [f64; 2], c: [f64; 2], h: [f64; 2]) -> f64 {
    if segment_meets_box(a, b, c, h) {
        return 0.0;
    }
    let mut d = point_box_distance(a, c, h).min(point_box_distance(b, c, h));
    for (sx, sy) in [(-1.0, -1.0), (-1.0, 1.0), (1.0, -1.0), (1.0, 1.0)] {
        let corner = [c[0] + sx * h[0], c[1] + sy * h[1]];
        d = d.min(point_segment(corner, a, b).0);
    }
    d
}

/// Walls and obstacles of one scenario, in world coordinates (the course runs along +y on x = 0).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Scenario {
    /// Half-width W/2 of a corridor with walls at x = +-W/2, m; None: open field.
    pub corridor_half_width: Option<f64>,
    /// Obstacles, sorted by y on construction.
    pub obstacles: Vec<Obstacle>,
}

impl Scenario {
    /// The most obstacles a scenario can have.
    pub const MAX_OBSTACLES: usize = 64;

    pub fn new(corridor_half_width: Option<f64>, mut obstacles: Vec<Obstacle>) -> SimResult<Self> {
        Self::check(corridor_half_width, &obstacles)?;
        sort_by_y(&mut obstacles);
        Ok(Self { corridor_half_width, obstacles })
    }

    /// `new` from the corridor's full width W (walls at x = +-W/2, see [`corridor_half_width`]), as
    /// Python and the scenario draws give it.
    pub fn with_corridor_width(corridor_width: Option<f64>, obstacles: Vec<Obstacle>) -> SimResult<Self> {
        Self::new(corridor_half_width(corridor_width), obstacles)
    }

    /// The error `new` would give for these arguments, if any.
    pub fn check(corridor_half_width: Option<f64>, obstacles: &[Obstacle]) -> SimResult<()> {
        if let Some(w) = corridor_half_width {
            check_range("corridor_width", 2.0 * w, 0.2, 1e3)?;
        }
        if obstacles.len() > Self::MAX_OBSTACLES {
            return Err(SimError::InvalidParam {
                name: "obstacles",
                value: format!("{} obstacles", obstacles.len()),
                allowed: format!("at most {}", Self::MAX_OBSTACLES),
            });
        }
        obstacles.iter().try_for_each(Obstacle::validate)
    }

    /// Become the scenario `new` gives for these (checked) arguments, in this one's storage: no
    /// allocation once it has held as many obstacles.
    pub(crate) fn assign_checked(&mut self, corridor_half_width: Option<f64>, obstacles: &[Obstacle]) {
        self.corridor_half_width = corridor_half_width;
        self.obstacles.clear();
        self.obstacles.extend_from_slice(obstacles);
        sort_by_y(&mut self.obstacles);
    }
}

/// W/2 of a corridor of width W, as [`Scenario`] holds it (None: open field).
pub fn corridor_half_width(corridor_width: Option<f64>) -> Option<f64> {
    corridor_width.map(|w| 0.5 * w)
}

/// Obstacles in course order (a stable sort: equal y keep their order).
fn sort_by_y(obstacles: &mut [Obstacle]) {
    obstacles.sort_by(|a, b| a.center[1].total_cmp(&b.center[1]));
}

/// Clearance of the body at one instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Clearance {
    /// Smallest gap between body surface and any obstacle or wall, m (<= 0: contact).
    pub min: f64,
    /// Some link touches an obstacle.
    pub obstacle_contact: bool,
    /// Some link touches a wall.
    pub wall_contact: bool,
}

impl Clearance {
    pub fn contact(&self) -> bool {
        self.obstacle_contact || self.wall_contact
    }
}

/// Smallest and largest coordinates of `points`.
fn bounding_box(points: &[[f64; 2]]) -> ([f64; 2], [f64; 2]) {
    let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
    for p in points {
        for k in 0..2 {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
    }
    (lo, hi)
}

/// The larger and the smaller of two numbers that are not NaN, as one instruction each
/// (`f64::max` and `f64::min` also handle NaN).
#[inline(always)]
fn larger(a: f64, b: f64) -> f64 {
    if a > b {
        a
    } else {
        b
    }
}
#[inline(always)]
fn smaller(a: f64, b: f64) -> f64 {
    if a < b {
        a
    } else {
        b
    }
}

/// Distance between the bounding box of points a and b and the box [lo, hi] (0 if they
/// overlap): a lower bound of the distance between anything in the first box (the segment ab,
/// or the body if a and b are its box's corners) and anything in the second.
#[inline(always)]
fn box_gap(a: [f64; 2], b: [f64; 2], lo: [f64; 2], hi: [f64; 2]) -> f64 {
    let axis = |k: usize| {
        // The second box's lower edge less the first's upper one, or the first's lower edge less
        // the second's upper one (at most one is positive).
        let below = smaller(lo[k] - a[k], lo[k] - b[k]);
        let above = smaller(a[k] - hi[k], b[k] - hi[k]);
        larger(larger(below, above), 0.0)
    };
    let (gx, gy) = (axis(0), axis(1));
    (gx * gx + gy * gy).sqrt()
}

/// Relative rounding slack of a computed box gap against a computed exact distance. Both are
/// within a few ulps (~1e-16) of the coordinates involved of the true values, and the true box
/// gap never exceeds the true distance; 1e-12 of the coordinates' size covers the rounding
/// thousands of times over, so a box gap less this slack never exceeds the computed distance.
const BOX_GAP_SLACK: f64 = 1e-12;

/// Clearance of the capsule chain through `points` (link i spans points i, i+1) of radius `r`,
/// looking no farther than `horizon` metres (larger gaps are reported as `horizon`).
#[inline(always)] // into the env step's AVX2 build
pub fn clearance(points: &[[f64; 2]], r: f64, scenario: &Scenario, horizon: f64) -> Clearance {
    let (lo, hi) = bounding_box(points);
    let mut out = Clearance { min: horizon, obstacle_contact: false, wall_contact: false };
    if let Some(half) = scenario.corridor_half_width {
        let gap = (half - hi[0]).min(half + lo[0]) - r;
        out.wall_contact = gap <= 0.0;
        out.min = out.min.min(gap);
    }
    let body_size = lo[0].abs().max(lo[1].abs()).max(hi[0].abs()).max(hi[1].abs());
    for o in &scenario.obstacles {
        let h = o.half_extents();
        let (o_lo, o_hi) = ([o.center[0] - h[0], o.center[1] - h[1]], [o.center[0] + h[0], o.center[1] + h[1]]);
        // Skipped only if the obstacle can neither touch the body nor lower the minimum (a wall
        // contact may already hold a negative minimum).
        let body_bound = box_gap(lo, hi, o_lo, o_hi) - r;
        if body_bound > 0.0 && body_bound >= out.min {
            continue;
        }
        let slack = BOX_GAP_SLACK * (1.0 + body_size + o.center[0].abs().max(o.center[1].abs()) + h[0].max(h[1]));
        for pair in points.windows(2) {
            // A lower bound of the link's distance: the gap between its bounding box and the
            // obstacle's. If it shows the gap positive and no smaller than the best so far, the
            // exact gap could change neither the minimum nor the contact flag.
            let (a, b) = (pair[0], pair[1]);
            let bound = (box_gap(a, b, o_lo, o_hi) - slack) - r;
            if bound > 0.0 && bound >= out.min {
                continue;
            }
            let gap = o.segment_distance(a, b) - r;
            if gap < out.min {
                out.min = gap;
            }
            if gap <= 0.0 {
                out.obstacle_contact = true;
            }
        }
    }
    out
}

/// What a link can run into.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Target {
    /// The obstacle of this index in the scenario's order (by y).
    Obstacle(usize),
    /// The wall at x = -W/2.
    LeftWall,
    /// The wall at x = +W/2.
    RightWall,
}

/// The obstacle or wall nearest to the capsule chain through `points` (radius `r`), the link
/// nearest to it (0: the head link) and their gap (negative: overlap); None in a scenario with
/// neither. Ties go to the first obstacle, then to the wall, then to the link nearer the head.
pub fn nearest(points: &[[f64; 2]], r: f64, scenario: &Scenario) -> Option<(Target, usize, f64)> {
    let mut best: Option<(Target, usize, f64)> = None;
    let mut offer = |target: Target, link: usize, gap: f64| {
        if !best.is_some_and(|(_, _, g)| gap >= g) {
            best = Some((target, link, gap));
        }
    };
    for (link, pair) in points.windows(2).enumerate() {
        for (i, o) in scenario.obstacles.iter().enumerate() {
            offer(Target::Obstacle(i), link, o.segment_distance(pair[0], pair[1]) - r);
        }
        if let Some(half) = scenario.corridor_half_width {
            offer(Target::LeftWall, link, pair[0][0].min(pair[1][0]) + half - r);
            offer(Target::RightWall, link, half - pair[0][0].max(pair[1][0]) - r);
        }
    }
    best
}

/// Per-link contact flags (for drawing): link i touches an obstacle or a wall.
pub fn link_contacts(points: &[[f64; 2]], r: f64, scenario: &Scenario) -> Vec<bool> {
    points
        .windows(2)
        .map(|pair| {
            let wall = scenario.corridor_half_width.is_some_and(|half| pair.iter().any(|p| p[0].abs() + r >= half));
            wall || scenario.obstacles.iter().any(|o| o.segment_distance(pair[0], pair[1]) <= r)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rect(x: f64, y: f64, w: f64, d: f64) -> Obstacle {
        Obstacle { center: [x, y], shape: Shape::Rect { width: w, depth: d } }
    }

    #[test]
    fn capsule_just_touching_and_just_missing_a_box() {
        // Horizontal link from (-1, 0) to (1, 0), radius 0.1; box top face at y = -0.1 - eps.
        let link = [[-1.0, 0.0], [1.0, 0.0]];
        let scen = |gap: f64| Scenario::new(None, vec![rect(0.0, -0.1 - gap - 0.5, 4.0, 1.0)]).unwrap();
        let touching = clearance(&link, 0.1, &scen(-1e-9), 5.0);
        assert!(touching.obstacle_contact && touching.min <= 0.0);
        let missing = clearance(&link, 0.1, &scen(1e-9), 5.0);
        assert!(!missing.obstacle_contact);
        assert!((missing.min - 1e-9).abs() < 1e-12, "{}", missing.min);
    }

    #[test]
    fn capsule_against_box_corner_is_euclidean() {
        // Link end at (0, 0), box corner at (0.3, 0.4): gap 0.5 - r.
        let link = [[-2.0, 0.0], [0.0, 0.0]];
        let scen = Scenario::new(None, vec![rect(0.8, 0.9, 1.0, 1.0)]).unwrap();
        let c = clearance(&link, 0.1, &scen, 5.0);
        assert!((c.min - 0.4).abs() < 1e-12, "{}", c.min);
    }

    #[test]
    fn segment_crossing_a_box_has_zero_distance() {
        let d = segment_box_distance([-5.0, 0.2], [5.0, -0.2], [0.0, 0.0], [0.1, 0.1]);
        assert_eq!(d, 0.0);
    }

    #[test]
    fn circle_and_wall_contacts() {
        let link = [[0.0, 0.0], [0.0, 1.0]];
        let circle = |x: f64| Obstacle { center: [x, 0.5], shape: Shape::Circle { radius: 0.2 } };
        let near = Scenario::new(None, vec![circle(0.3 - 1e-9)]).unwrap();
        let far = Scenario::new(None, vec![circle(0.3 + 1e-9)]).unwrap();
        assert!(clearance(&link, 0.1, &near, 5.0).obstacle_contact);
        assert!(!clearance(&link, 0.1, &far, 5.0).obstacle_contact);
        let walls = |half: f64| Scenario::new(Some(half), vec![]).unwrap();
        let c = clearance(&[[0.45, 0.0], [0.0, 1.0]], 0.1, &walls(0.55 + 1e-9), 5.0);
        assert!(!c.wall_contact && (c.min - 1e-9).abs() < 1e-12);
        assert!(clearance(&[[0.45, 0.0], [0.0, 1.0]], 0.1, &walls(0.55 - 1e-9), 5.0).wall_contact);
        assert!(clearance(&[[-0.45, 0.0], [0.0, 1.0]], 0.1, &walls(0.55 - 1e-9), 5.0).wall_contact);
    }

    #[test]
    fn bounding_box_skip_never_changes_the_answer() {
        // Brute force against the pruned search on a zig-zag body among many boxes.
        let pts: Vec<[f64; 2]> = (0..11).map(|i| [0.4 * ((i % 2) as f64 - 0.5), i as f64 * 0.9]).collect();
        let obstacles: Vec<Obstacle> =
            (0..30).map(|i| rect((i as f64 * 0.37).sin() * 2.0, i as f64 * 0.4 - 1.0, 0.3, 0.2)).collect();
        let scen = Scenario::new(Some(3.0), obstacles.clone()).unwrap();
        let fast = clearance(&pts, 0.1, &scen, 1e9);
        let brute = obstacles
            .iter()
            .flat_map(|o| pts.windows(2).map(move |p| o.segment_distance(p[0], p[1]) - 0.1))
            .fold(f64::INFINITY, f64::min);
        let wall = pts.iter().map(|p| 3.0 - p[0].abs() - 0.1).fold(f64::INFINITY, f64::min);
        assert_eq!(fast.min, brute.min(wall));
    }

    #[test]
    fn invalid_obstacles_are_rejected() {
        let err = Scenario::new(None, vec![rect(0.0, 0.0, -1.0, 1.0)]).unwrap_err();
        assert!(matches!(err, SimError::InvalidParam { name: "obstacle.width", .. }));
        let err = Scenario::new(Some(f64::NAN), vec![]).unwrap_err();
        assert!(matches!(err, SimError::InvalidParam { name: "corridor_width", .. }));
    }
}
