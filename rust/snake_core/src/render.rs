//! Frames of an environment drawn with tiny-skia: walls, obstacles, the course line, the
//! designed trace, the body (links in contact in red) and its wheels. The camera follows the
//! body's middle; 1 pixel = `scale` metres.

use crate::env::Env;
use crate::geometry::{link_contacts, Shape};
use tiny_skia::{Color, FillRule, Paint, PathBuilder, Pixmap, Rect, Stroke, Transform};

fn paint(r: u8, g: u8, b: u8) -> Paint<'static> {
    let mut p = Paint::default();
    p.set_color(Color::from_rgba8(r, g, b, 255));
    p.anti_alias = true;
    p
}

/// An RGB frame (height x width x 3, row-major) showing `env` over `view` metres vertically.
pub fn render_rgb(env: &Env, width: u32, height: u32, view: f64) -> Vec<u8> {
    let mut pm = Pixmap::new(width.max(16), height.max(16)).expect("frame size is positive");
    let (w, h) = (pm.width() as f64, pm.height() as f64);
    pm.fill(Color::from_rgba8(246, 244, 238, 255));
    let points = env.body_points();
    let mid_y = points.iter().map(|p| p[1]).sum::<f64>() / points.len() as f64;
    let px_per_m = h / view;
    // World (x right, y up) to pixels (y down), centred on the body's middle.
    let to_px = |p: [f64; 2]| -> (f32, f32) {
        ((w / 2.0 + p[0] * px_per_m) as f32, (h / 2.0 - (p[1] - mid_y) * px_per_m) as f32)
    };
    let id = Transform::identity();
    let scenario = env.scenario();
    if let Some(half) = scenario.corridor_half_width {
        let wall = paint(90, 90, 100);
        let (left, _) = to_px([-half, 0.0]);
        let (right, _) = to_px([half, 0.0]);
        if let Some(r) = Rect::from_ltrb(0.0, 0.0, left.max(1.0), h as f32) {
            pm.fill_rect(r, &wall, id, None);
        }
        if let Some(r) = Rect::from_ltrb(right.min(w as f32 - 1.0), 0.0, w as f32, h as f32) {
            pm.fill_rect(r, &wall, id, None);
        }
    }
    // Course line.
    let mut course = PathBuilder::new();
    let (cx, _) = to_px([0.0, 0.0]);
    course.move_to(cx, 0.0);
    course.line_to(cx, h as f32);
    if let Some(path) = course.finish() {
        pm.stroke_path(&path, &paint(200, 200, 200), &Stroke { width: 1.0, ..Stroke::default() }, id, None);
    }
    let contacts = link_contacts(points, env.config().robot.half_width, scenario);
    let r = env.config().robot.half_width;
    for ob in &scenario.obstacles {
        let touched = contacts.iter().any(|&c| c) && points.windows(2).any(|p| ob.segment_distance(p[0], p[1]) <= r);
        let fill = if touched { paint(200, 60, 50) } else { paint(120, 110, 100) };
        let (x, y) = to_px(ob.center);
        let path = match ob.shape {
            Shape::Rect { width, depth } => {
                let (hw, hd) = ((0.5 * width * px_per_m) as f32, (0.5 * depth * px_per_m) as f32);
                Rect::from_ltrb(x - hw, y - hd, x + hw, y + hd).map(PathBuilder::from_rect)
            }
            Shape::Circle { radius } => PathBuilder::from_circle(x, y, (radius * px_per_m) as f32),
        };
        if let Some(path) = path {
            pm.fill_path(&path, &fill, FillRule::Winding, id, None);
        }
    }
    // Designed trace from behind the tail to ahead of the head.
    let sim = env.sim();
    let eta = sim.eta();
    let trace_pts = sim.trace().curve(eta - env.config().robot.body_length() - 2.0, eta + 0.6 * view, 0.05);
    let mut pb = PathBuilder::new();
    for (i, p) in trace_pts.iter().enumerate() {
        let (x, y) = to_px(*p);
        if i == 0 {
            pb.move_to(x, y)
        } else {
            pb.line_to(x, y)
        }
    }
    if let Some(path) = pb.finish() {
        let stroke = Stroke { width: 1.5, dash: tiny_skia::StrokeDash::new(vec![6.0, 4.0], 0.0), ..Stroke::default() };
        pm.stroke_path(&path, &paint(230, 160, 30), &stroke, id, None);
    }
    // Body: one round-capped stroke per link, as wide as the body.
    let body_stroke = Stroke {
        width: ((2.0 * r * px_per_m) as f32).max(2.0),
        line_cap: tiny_skia::LineCap::Round,
        ..Stroke::default()
    };
    for (i, pair) in points.windows(2).enumerate() {
        let mut pb = PathBuilder::new();
        let (x0, y0) = to_px(pair[0]);
        let (x1, y1) = to_px(pair[1]);
        pb.move_to(x0, y0);
        pb.line_to(x1, y1);
        let color = if contacts[i] {
            paint(220, 30, 30)
        } else if i == 0 {
            paint(20, 90, 60)
        } else {
            paint(40, 110, 200)
        };
        if let Some(path) = pb.finish() {
            pm.stroke_path(&path, &color, &body_stroke, id, None);
        }
        let (wx, wy) = to_px([0.5 * (pair[0][0] + pair[1][0]), 0.5 * (pair[0][1] + pair[1][1])]);
        if let Some(dot) = PathBuilder::from_circle(wx, wy, (0.4 * r * px_per_m).max(1.5) as f32) {
            pm.fill_path(&dot, &paint(20, 20, 30), FillRule::Winding, id, None);
        }
    }
    pm.data().chunks_exact(4).flat_map(|px| [px[0], px[1], px[2]]).collect()
}
