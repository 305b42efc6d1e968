//! A top-down picture of one moment of a run (the repro of a failing check): the pool outline,
//! every body at that time with its avoidance radius (ring) and collider (disc), the trails so
//! far, and the pair in violation in red; a title with the scenario, the seed, the pair and the
//! time, every body's id beside it, and a labelled 1 m scale bar in the lower left corner.

use std::path::Path;
use std::sync::atomic::AtomicBool;

use nalgebra::Vector3;
use plotters::prelude::*;

use crate::driver::{drive, Flow, Observer};
use crate::model::Model;
use crate::output::OutputError;
use crate::sim::{SimError, Simulation};

/// Longest side of the picture, px.
const MAX_SIDE_PX: f64 = 900.0;
/// Blank border around the drawn area, px.
const BORDER_PX: f64 = 24.0;
/// Height of the title band above the picture, px.
const TITLE_PX: f64 = 34.0;
/// Margin around the bodies in open water, m.
const OPEN_MARGIN_M: f64 = 0.5;

/// The figures' robot palette without its red, which marks the violation here.
const ROBOT_COLOURS: [RGBColor; 7] = {
    let c = crate::plot::ROBOT_COLORS;
    [c[0], c[2], c[3], c[4], c[5], c[6], c[7]]
};
const OBSTACLE_COLOUR: RGBColor = RGBColor(90, 90, 90);
const VIOLATION_COLOUR: RGBColor = RGBColor(214, 39, 40);
const WATER_COLOUR: RGBColor = RGBColor(225, 240, 250);
const WALL_COLOUR: RGBColor = RGBColor(20, 40, 80);

/// Why the picture could not be made.
#[derive(Debug, thiserror::Error)]
pub enum PictureError {
    /// The scenario's world could not be built for the replay.
    #[error("cannot replay the run: {0}")]
    World(#[from] SimError),
    /// Drawing or encoding the PNG failed.
    #[error("cannot draw {path}: {message}")]
    Draw {
        /// The PNG.
        path: String,
        /// What the backend said.
        message: String,
    },
}

/// The bodies to mark as the violation, by id, with their exact positions at that time, m.
#[derive(Debug, Clone, PartialEq)]
pub struct Highlight {
    /// First body id (a robot).
    pub a: String,
    /// Second body id, for a pair.
    pub b: Option<String>,
    /// Exact position of `a`, m (else interpolated from the replay).
    pub a_position_m: Option<[f64; 3]>,
    /// Exact position of `b`, m.
    pub b_position_m: Option<[f64; 3]>,
}

/// One body's trail (control-step samples up to the moment) and its position at the moment.
struct Body {
    id: String,
    trail_m: Vec<Vector3<f64>>,
    now_m: Vector3<f64>,
    avoidance_radius_m: f64,
    collider_radius_m: f64,
    colour: RGBColor,
    highlighted: bool,
}

/// Replay `model` up to `t_s` (None: its end) and draw that moment into the PNG at `path`;
/// a raised `interrupt` stops the replay early (the picture shows where it got to).
pub fn draw_moment(
    model: &Model,
    t_s: Option<f64>,
    highlight: Option<&Highlight>,
    path: &Path,
    interrupt: Option<&AtomicBool>,
) -> Result<(), PictureError> {
    let t_s = t_s.unwrap_or(model.duration_s());
    let bodies = replay(model, t_s, highlight, interrupt)?;
    let what = match highlight {
        Some(Highlight { a, b: Some(b), .. }) => format!("{a} – {b}"),
        Some(Highlight { a, b: None, .. }) => a.clone(),
        None => "the end of the run".to_string(),
    };
    let title = format!(
        "{} (seed {}): {what} at t = {t_s:.2} s",
        model.name(),
        model.seed()
    );
    draw(model, &bodies, &title, path).map_err(|message| PictureError::Draw {
        path: path.display().to_string(),
        message,
    })
}

/// Records every body's position at each control step until a step starts after `until_s`.
struct Trail {
    until_s: f64,
    times: Vec<f64>,
    /// Robots, then obstacles.
    samples: Vec<Vec<Vector3<f64>>>,
}

impl Observer for Trail {
    fn step(&mut self, sim: &Simulation) -> Result<Flow, OutputError> {
        let Some(r) = sim.last_step() else {
            return Ok(Flow::Continue);
        };
        self.times.push(r.t_s);
        for (k, s) in r.robots.iter().chain(&r.obstacles).enumerate() {
            if let Some(trail) = self.samples.get_mut(k) {
                trail.push(s.position_m);
            }
        }
        // Step until a record starts after t (or the run ends): the records bracket t.
        Ok(if r.t_s > self.until_s {
            Flow::Stop
        } else {
            Flow::Continue
        })
    }
}

/// Control-step states up to `t_s`, and every body at `t_s` (interpolated between control steps,
/// exact for the highlighted pair).
fn replay(
    model: &Model,
    t_s: f64,
    highlight: Option<&Highlight>,
    interrupt: Option<&AtomicBool>,
) -> Result<Vec<Body>, SimError> {
    let n = model.robots().len();
    let m = model.obstacles().len();
    let mut trail = Trail {
        until_s: t_s,
        times: Vec::new(),
        samples: vec![Vec::new(); n + m],
    };
    let mut sim = Simulation::new(model)?;
    let _ = drive(&mut sim, &mut [&mut trail], interrupt);
    let Trail { times, samples, .. } = trail;
    let ids: Vec<&String> = model
        .robots()
        .iter()
        .map(|r| &r.id)
        .chain(model.obstacles().iter().map(|o| &o.id))
        .collect();
    let mut bodies = Vec::with_capacity(n + m);
    for (k, s) in samples.into_iter().enumerate() {
        let before = times.iter().take_while(|t| **t <= t_s).count();
        let mut now = match (before, s.get(before)) {
            (0, _) => s.first().copied().unwrap_or_else(Vector3::zeros),
            (b, Some(next)) => {
                let (t0, t1) = (times[b - 1], times[b]);
                let w = if t1 > t0 { (t_s - t0) / (t1 - t0) } else { 0.0 };
                s[b - 1] + (next - s[b - 1]) * w
            }
            (b, None) => s[b - 1],
        };
        let id = ids[k];
        let mut highlighted = false;
        if let Some(h) = highlight {
            if &h.a == id {
                highlighted = true;
                now = h.a_position_m.map_or(now, Vector3::from);
            } else if h.b.as_ref() == Some(id) {
                highlighted = true;
                now = h.b_position_m.map_or(now, Vector3::from);
            }
        }
        let mut trail: Vec<Vector3<f64>> = s.into_iter().take(before.max(1)).collect();
        trail.push(now);
        let (avoidance_radius_m, collider_radius_m, colour) = if k < n {
            let p = &model.robots()[k].plant;
            (
                p.avoidance_radius_m,
                p.collision_radius_m,
                ROBOT_COLOURS[k % ROBOT_COLOURS.len()],
            )
        } else {
            let o = &model.obstacles()[k - n];
            (o.avoidance_radius_m, o.geometry.radius_m(), OBSTACLE_COLOUR)
        };
        bodies.push(Body {
            id: id.clone(),
            trail_m: trail,
            now_m: now,
            avoidance_radius_m,
            collider_radius_m,
            colour,
            highlighted,
        });
    }
    Ok(bodies)
}

/// World rectangle to draw: the pool, or the bodies and trails with a margin.
fn extent(model: &Model, bodies: &[Body]) -> (f64, f64, f64, f64) {
    if let Some(pool) = model.pool() {
        return (0.0, 0.0, pool.length_m, pool.width_m);
    }
    let mut lo = (f64::INFINITY, f64::INFINITY);
    let mut hi = (f64::NEG_INFINITY, f64::NEG_INFINITY);
    for b in bodies {
        let r = b.avoidance_radius_m.max(b.collider_radius_m);
        for p in b.trail_m.iter().chain(std::iter::once(&b.now_m)) {
            lo = (lo.0.min(p.x - r), lo.1.min(p.y - r));
            hi = (hi.0.max(p.x + r), hi.1.max(p.y + r));
        }
    }
    if !(lo.0.is_finite() && lo.1.is_finite() && hi.0.is_finite() && hi.1.is_finite()) {
        return (-1.0, -1.0, 1.0, 1.0);
    }
    (
        lo.0 - OPEN_MARGIN_M,
        lo.1 - OPEN_MARGIN_M,
        hi.0 + OPEN_MARGIN_M,
        hi.1 + OPEN_MARGIN_M,
    )
}

fn draw(model: &Model, bodies: &[Body], title: &str, path: &Path) -> Result<(), String> {
    crate::plot::ensure_font().map_err(|e| e.to_string())?;
    let (x0, y0, x1, y1) = extent(model, bodies);
    let (dx, dy) = ((x1 - x0).max(1e-3), (y1 - y0).max(1e-3));
    let scale = (MAX_SIDE_PX - 2.0 * BORDER_PX) / dx.max(dy);
    let w = (dx * scale + 2.0 * BORDER_PX).round() as u32;
    let h = (dy * scale + 2.0 * BORDER_PX + TITLE_PX).round() as u32;
    // World (x, y) to pixels, y up.
    let px = |p: &Vector3<f64>| -> (i32, i32) {
        (
            (BORDER_PX + (p.x - x0) * scale).round() as i32,
            (h as f64 - BORDER_PX - (p.y - y0) * scale).round() as i32,
        )
    };
    let radius_px = |r: f64| ((r * scale).round() as i32).max(1);

    let root = BitMapBackend::new(path, (w, h)).into_drawing_area();
    let e = |e: DrawingAreaErrorKind<_>| e.to_string();
    root.fill(&WHITE).map_err(e)?;
    let font = |size: f64| (crate::plot::FONT, size).into_font();
    root.draw(&Text::new(
        title.to_string(),
        (BORDER_PX as i32, (TITLE_PX / 2.0 - 8.0).max(0.0) as i32),
        font(18.0).color(&BLACK),
    ))
    .map_err(e)?;
    let corner_lo = px(&Vector3::new(x0, y0, 0.0));
    let corner_hi = px(&Vector3::new(x1, y1, 0.0));
    root.draw(&Rectangle::new(
        [corner_lo, corner_hi],
        WATER_COLOUR.filled(),
    ))
    .map_err(e)?;
    if model.pool().is_some() {
        root.draw(&Rectangle::new(
            [corner_lo, corner_hi],
            WALL_COLOUR.stroke_width(3),
        ))
        .map_err(e)?;
    }
    for b in bodies {
        let points: Vec<(i32, i32)> = b.trail_m.iter().map(&px).collect();
        root.draw(&PathElement::new(points, b.colour.stroke_width(2)))
            .map_err(e)?;
    }
    for b in bodies {
        let c = px(&b.now_m);
        root.draw(&Circle::new(
            c,
            radius_px(b.collider_radius_m),
            b.colour.mix(0.6).filled(),
        ))
        .map_err(e)?;
        let ring = if b.highlighted {
            VIOLATION_COLOUR.stroke_width(3)
        } else {
            b.colour.stroke_width(2)
        };
        root.draw(&Circle::new(c, radius_px(b.avoidance_radius_m), ring))
            .map_err(e)?;
    }
    // Each body's id, beside its avoidance ring (the highlighted pair in red).
    for b in bodies {
        let (cx, cy) = px(&b.now_m);
        let r = radius_px(b.avoidance_radius_m.max(b.collider_radius_m));
        let colour = if b.highlighted {
            VIOLATION_COLOUR
        } else {
            BLACK
        };
        root.draw(&Text::new(
            b.id.clone(),
            (cx + r + 3, cy - r - 3),
            font(14.0).color(&colour),
        ))
        .map_err(e)?;
    }
    // The violation: a line between the two bodies' centres.
    let marked: Vec<(i32, i32)> = bodies
        .iter()
        .filter(|b| b.highlighted)
        .map(|b| px(&b.now_m))
        .collect();
    if marked.len() == 2 {
        root.draw(&PathElement::new(marked, VIOLATION_COLOUR.stroke_width(2)))
            .map_err(e)?;
    }
    // Scale bar: 1 m, with end ticks.
    let (bx, by) = (BORDER_PX as i32, h as i32 - (BORDER_PX as i32) / 2);
    let len = (scale.round() as i32).max(1);
    let bar = BLACK.stroke_width(2);
    root.draw(&PathElement::new(vec![(bx, by), (bx + len, by)], bar))
        .map_err(e)?;
    for x in [bx, bx + len] {
        root.draw(&PathElement::new(vec![(x, by - 4), (x, by + 4)], bar))
            .map_err(e)?;
    }
    root.draw(&Text::new(
        "1 m".to_string(),
        (bx + len + 6, by - 7),
        font(13.0).color(&BLACK),
    ))
    .map_err(e)?;
    root.present().map_err(e)?;
    Ok(())
}
