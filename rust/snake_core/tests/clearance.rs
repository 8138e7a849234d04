//! The pruned clearance search against the searches it replaces, over random bodies among random
//! obstacles: exactly the same minimum and contact flags, bit for bit.

use proptest::prelude::*;
use snake_core::geometry::{clearance, Clearance, Obstacle, Scenario, Shape};

/// The clearance search as it was before links were pruned one by one (obstacles pruned by the
/// body's bounding box only): the results must not change.
fn clearance_pruned_by_body_box(points: &[[f64; 2]], r: f64, scenario: &Scenario, horizon: f64) -> Clearance {
    let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
    for p in points {
        for k in 0..2 {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
    }
    let mut out = Clearance { min: horizon, obstacle_contact: false, wall_contact: false };
    if let Some(half) = scenario.corridor_half_width {
        let gap = (half - hi[0]).min(half + lo[0]) - r;
        out.wall_contact = gap <= 0.0;
        out.min = out.min.min(gap);
    }
    for o in &scenario.obstacles {
        let h = o.half_extents();
        let gx = ((o.center[0] - h[0]) - hi[0]).max(lo[0] - (o.center[0] + h[0])).max(0.0);
        let gy = ((o.center[1] - h[1]) - hi[1]).max(lo[1] - (o.center[1] + h[1])).max(0.0);
        let bound = (gx * gx + gy * gy).sqrt() - r;
        if bound > 0.0 && bound >= out.min {
            continue;
        }
        for pair in points.windows(2) {
            let gap = o.segment_distance(pair[0], pair[1]) - r;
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

/// Every link against every obstacle and wall, nothing pruned.
fn clearance_exhaustive(points: &[[f64; 2]], r: f64, scenario: &Scenario, horizon: f64) -> Clearance {
    let wall = scenario
        .corridor_half_width
        .map(|half| points.iter().map(|p| (half - p[0]).min(half + p[0]) - r).fold(f64::INFINITY, f64::min));
    let obstacle = scenario
        .obstacles
        .iter()
        .flat_map(|o| points.windows(2).map(move |p| o.segment_distance(p[0], p[1]) - r))
        .fold(f64::INFINITY, f64::min);
    let wall = wall.unwrap_or(f64::INFINITY);
    Clearance { min: horizon.min(wall).min(obstacle), obstacle_contact: obstacle <= 0.0, wall_contact: wall <= 0.0 }
}

/// A chain of 3..=20 links of length 2l with any heading and relative angles up to 1.5 rad, its
/// head at `origin` + up to 3 m.
fn body(origin: f64) -> impl Strategy<Value = Vec<[f64; 2]>> {
    (3usize..=20, 0.1f64..1.0, -3.0f64..3.0, -3.0f64..3.0, -3.2f64..3.2).prop_flat_map(move |(n, l, x, y, heading)| {
        prop::collection::vec(-1.5f64..1.5, n).prop_map(move |turns| {
            let mut p = [origin + x, origin + y];
            let mut theta = heading;
            let mut points = vec![p];
            for turn in turns {
                theta += turn;
                p = [p[0] - 2.0 * l * theta.sin(), p[1] - 2.0 * l * theta.cos()];
                points.push(p);
            }
            points
        })
    })
}

/// Rectangles and circles of 0.01..2 m around `origin` (within the body's reach, so that many
/// touch it or nearly do).
fn obstacles(origin: f64) -> impl Strategy<Value = Vec<Obstacle>> {
    let one =
        (-8.0f64..8.0, -8.0f64..8.0, 0.01f64..2.0, 0.01f64..2.0, any::<bool>()).prop_map(move |(x, y, a, b, round)| {
            let center = [origin + x, origin + y];
            let shape = if round { Shape::Circle { radius: 0.5 * a } } else { Shape::Rect { width: a, depth: b } };
            Obstacle { center, shape }
        });
    prop::collection::vec(one, 0..16)
}

/// Where the walls are: none, anywhere, or within 5 cm of the body's surface (grazing it or
/// just touching it, so that wall contacts meet obstacle contacts).
#[derive(Debug, Clone, Copy)]
enum Walls {
    Open,
    Corridor(f64),
    Grazing(f64),
}

fn walls() -> impl Strategy<Value = Walls> {
    prop_oneof![Just(Walls::Open), (0.5f64..6.0).prop_map(Walls::Corridor), (-0.05f64..0.05).prop_map(Walls::Grazing)]
}

/// A body among obstacles, in the open or in a corridor, near the origin or far from it.
fn case() -> impl Strategy<Value = (Vec<[f64; 2]>, f64, Scenario, f64)> {
    prop_oneof![Just(0.0), Just(-2.5e3), Just(9.0e3)].prop_flat_map(|origin| {
        (
            body(origin),
            prop_oneof![Just(0.0), 0.0f64..0.5],
            walls(),
            obstacles(origin),
            prop_oneof![Just(5.0), 0.1f64..20.0],
        )
            .prop_map(move |(mut points, r, walls, mut obstacles, horizon)| {
                if !matches!(walls, Walls::Open) {
                    // Corridors are centred on the course line x = 0: move everything onto it.
                    points.iter_mut().for_each(|p| p[0] -= origin);
                    obstacles.iter_mut().for_each(|o| o.center[0] -= origin);
                }
                let corridor = match walls {
                    Walls::Open => None,
                    Walls::Corridor(half) => Some(half),
                    Walls::Grazing(gap) => {
                        let reach = points.iter().map(|p| p[0].abs()).fold(0.0, f64::max) + r;
                        Some((reach + gap).max(0.1))
                    }
                };
                let scenario = Scenario::new(corridor, obstacles).expect("valid scenario");
                (points, r, scenario, horizon)
            })
    })
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 4000, ..ProptestConfig::default() })]

    #[test]
    fn pruned_links_change_nothing((points, r, scenario, horizon) in case()) {
        let fast = clearance(&points, r, &scenario, horizon);
        let before = clearance_pruned_by_body_box(&points, r, &scenario, horizon);
        prop_assert_eq!(fast.min.to_bits(), before.min.to_bits());
        prop_assert_eq!(fast, before);
        // The flags too, beside a wall contact as well (an obstacle touching the body while a
        // wall already holds a deeper contact is still looked at).
        let all = clearance_exhaustive(&points, r, &scenario, horizon);
        prop_assert_eq!(fast.min.to_bits(), all.min.to_bits());
        prop_assert_eq!(fast, all);
    }
}
