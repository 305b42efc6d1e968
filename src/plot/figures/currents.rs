//! The current field over the pool at a few instants, re-simulated along the recorded run.

use nalgebra::Vector3;
use plotters::coord::Shift;
use plotters::prelude::*;

use super::{
    arrow, circle_pts, draw_pool_wall, draw_shape, equal_aspect, instants, plan_extent,
    robot_color, Ink, OBSTACLE_COLOR,
};
use crate::currents::{CurrentField, WakeSource};
use crate::plot::data::{RunData, Track};
use crate::plot::{DrawCtx, Figure, FONT};

/// The current field over the pool at a few instants, re-simulated from the resolved scenario
/// with the robots' recorded trajectories as wake sources.
pub(crate) struct CurrentArrows<'a> {
    data: &'a RunData,
    /// (t_s, grid points with their plan velocity) per instant.
    frames: Vec<(f64, Vec<GridArrow>)>,
    active: bool,
}

const GRID: usize = 14;

/// A grid point in plan and the plan velocity of the water there.
type GridArrow = ((f64, f64), (f64, f64));

impl<'a> CurrentArrows<'a> {
    /// Re-simulate the field along the recorded run and sample it on a grid at 4 instants.
    pub fn new(data: &'a RunData) -> Self {
        let s = data.model.scenario();
        let mut field = CurrentField::new(&s.currents, s.pool.bounds(), s.seed);
        let active = field.is_active();
        let n = data.steps();
        let wanted = instants(n, 4);
        let (x0, x1, y0, y1) = plan_extent(data);
        let robots: Vec<&Track> = data.robots().collect();
        let z = {
            let zs: Vec<f64> = robots
                .iter()
                .filter_map(|t| t.samples.first())
                .map(|s| s.position_m.z)
                .collect();
            if zs.is_empty() {
                -0.3
            } else {
                zs.iter().sum::<f64>() / zs.len() as f64
            }
        };
        let mut frames = Vec::new();
        let mut t_prev = 0.0;
        for k in 0..n {
            let t_k = robots
                .first()
                .and_then(|t| t.samples.get(k))
                .map_or(0.0, |s| s.t_s);
            let sources: Vec<WakeSource> = robots
                .iter()
                .filter_map(|t| t.samples.get(k))
                .map(|s| WakeSource {
                    position_m: s.position_m,
                    velocity_mps: s.velocity_mps,
                })
                .collect();
            // Advance in physics-sized substeps so the wake history is as dense as in the run.
            let dt = (t_k - t_prev).max(0.0);
            let sub = ((dt / s.physics_dt_s.max(1e-4)).ceil() as usize).clamp(1, 50);
            for j in 0..sub {
                field.advance(
                    t_prev + dt * j as f64 / sub as f64,
                    dt / sub as f64,
                    &sources,
                );
            }
            t_prev = t_k;
            if wanted.contains(&k) {
                let mut pts = Vec::new();
                for gx in 0..GRID {
                    for gy in 0..GRID {
                        let p = Vector3::new(
                            x0 + (x1 - x0) * (gx as f64 + 0.5) / GRID as f64,
                            y0 + (y1 - y0) * (gy as f64 + 0.5) / GRID as f64,
                            z,
                        );
                        let u = field.sample(&p, t_k, None);
                        pts.push(((p.x, p.y), (u.x, u.y)));
                    }
                }
                frames.push((t_k, pts));
            }
        }
        Self {
            data,
            frames,
            active,
        }
    }
}

impl Figure for CurrentArrows<'_> {
    fn name(&self) -> String {
        "current_field".to_string()
    }
    fn caption(&self) -> String {
        if self.active {
            "Disturbance current in the robots' plane at four instants, re-simulated from the \
             scenario with the robots' recorded motion as wake sources; arrows share one scale \
             (the longest is the largest speed over the panels); robots shown as discs."
                .to_string()
        } else {
            "Disturbance current: none in this scenario (all terms off).".to_string()
        }
    }
    fn size_px(&self) -> (u32, u32) {
        (1000, 760)
    }
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), String> {
        let data = self.data;
        let umax = self
            .frames
            .iter()
            .flat_map(|f| f.1.iter())
            .map(|(_, u)| (u.0 * u.0 + u.1 * u.1).sqrt())
            .fold(0.0, f64::max);
        let title = format!(
            "{}: current field (max {:.1} mm/s)",
            data.model.scenario().name,
            1000.0 * umax
        );
        let titled = root.titled(&title, (FONT, 22)).d()?;
        let areas = titled.split_evenly((2, 2));
        let ext = plan_extent(data);
        let (x0, x1, y0, y1) = equal_aspect(ext, 420.0, 300.0);
        let cell = ((ext.1 - ext.0) / GRID as f64).min((ext.3 - ext.2) / GRID as f64);
        let scale = if umax > 1e-12 { 0.9 * cell / umax } else { 0.0 };
        let robots: Vec<&Track> = data.robots().collect();
        for (area, (t_s, pts)) in areas.iter().zip(&self.frames) {
            let mut chart = ChartBuilder::on(area)
                .caption(format!("t = {t_s:.1} s"), (FONT, 16))
                .margin(8)
                .x_label_area_size(30)
                .y_label_area_size(45)
                .build_cartesian_2d(x0..x1, y0..y1)
                .d()?;
            chart
                .configure_mesh()
                .x_label_formatter(&crate::plot::tick)
                .y_label_formatter(&crate::plot::tick)
                .label_style((FONT, 12))
                .light_line_style(RGBColor(240, 240, 240))
                .draw()
                .d()?;
            draw_pool_wall(&mut chart, data, 2)?;
            for &(p, u) in pts {
                let speed = (u.0 * u.0 + u.1 * u.1).sqrt();
                if speed * scale < 1e-4 {
                    continue;
                }
                // Colour from light to dark blue with speed.
                let f = if umax > 0.0 { speed / umax } else { 0.0 };
                let c = RGBColor(
                    (160.0 * (1.0 - f)) as u8,
                    (160.0 * (1.0 - f) + 40.0) as u8,
                    (200.0 + 55.0 * f) as u8,
                );
                arrow(
                    &mut chart,
                    p,
                    (p.0 + scale * u.0, p.1 + scale * u.1),
                    c.stroke_width(1),
                )?;
            }
            let k = data
                .tracks
                .first()
                .and_then(|t| t.samples.iter().position(|s| s.t_s >= *t_s - 1e-9))
                .unwrap_or(0);
            let discs = robots
                .iter()
                .map(|t| (*t, robot_color(t.index).mix(0.5)))
                .chain(data.obstacles().map(|t| (t, OBSTACLE_COLOR.mix(0.4))));
            for (t, fill) in discs {
                if let Some(s) = t.samples.get(k) {
                    let c = (s.position_m.x, s.position_m.y);
                    draw_shape(
                        Ink::Fill,
                        &mut chart,
                        circle_pts(c, t.radius_m),
                        fill.filled(),
                    )?;
                }
            }
        }
        if !self.active {
            root.draw(&Text::new(
                "no currents in this scenario",
                (380, 380),
                (FONT, 24).into_font().color(&RED),
            ))
            .d()?;
        }
        Ok(())
    }
}
