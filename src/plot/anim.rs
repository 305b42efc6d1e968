//! `run.gif`: the top-down view animated (robots, obstacles, trails, avoidance radii).

use std::path::Path;

use image::codecs::gif::{GifEncoder, Repeat};
use image::{Delay, Frame, RgbaImage};
use plotters::prelude::*;

use super::data::RunData;
use super::figures::{
    draw_pool_wall, draw_shape, equal_aspect, plan_extent, plan_points, track_color, Ink,
};
use super::{DrawCtx, PlotError, FONT};

/// Width of the animation, px.
pub(crate) const GIF_W: u32 = 400;
/// Height of the animation, px.
pub(crate) const GIF_H: u32 = 300;
/// Frames per second.
const FPS: u32 = 10;
/// At most this many frames (the run is subsampled to fit).
const MAX_FRAMES: usize = 150;

fn circle(c: (f64, f64), r: f64) -> Vec<(f64, f64)> {
    super::figures::circle_polygon(c, r, 32)
}

fn draw_frame(data: &RunData, k: usize, buf: &mut [u8]) -> Result<(), String> {
    let root = BitMapBackend::with_buffer(buf, (GIF_W, GIF_H)).into_drawing_area();
    root.fill(&WHITE).d()?;
    let (x0, x1, y0, y1) = equal_aspect(
        plan_extent(data),
        f64::from(GIF_W - 45),
        f64::from(GIF_H - 50),
    );
    let t_s = data
        .tracks
        .first()
        .and_then(|t| t.samples.get(k))
        .map_or(0.0, |s| s.t_s);
    let mut chart = ChartBuilder::on(&root)
        .caption(
            format!("{}  t = {t_s:5.1} s", data.model.scenario().name),
            (FONT, 14),
        )
        .margin(5)
        .x_label_area_size(18)
        .y_label_area_size(28)
        .build_cartesian_2d(x0..x1, y0..y1)
        .d()?;
    chart
        .configure_mesh()
        .x_label_formatter(&crate::plot::tick)
        .y_label_formatter(&crate::plot::tick)
        .label_style((FONT, 10))
        .disable_mesh()
        .draw()
        .d()?;
    draw_pool_wall(&mut chart, data, 2)?;
    for t in &data.tracks {
        let c = track_color(t);
        let trail = plan_points(&t.samples[..=k.min(t.samples.len().saturating_sub(1))]);
        chart
            .draw_series(LineSeries::new(trail, c.mix(0.6).stroke_width(1)))
            .d()?;
        if let Some(s) = t.samples.get(k) {
            let p = (s.position_m.x, s.position_m.y);
            draw_shape(
                Ink::Fill,
                &mut chart,
                circle(p, t.radius_m),
                c.mix(0.6).filled(),
            )?;
            draw_shape(
                Ink::Stroke,
                &mut chart,
                circle(p, t.avoidance_radius_m),
                c.mix(0.6).stroke_width(1),
            )?;
        }
    }
    root.present().d()?;
    Ok(())
}

/// Write the animation of `data` to `path` (≤ 150 frames at 10 fps, 400 × 300 px).
pub(crate) fn write_gif(data: &RunData, path: &Path) -> Result<(), PlotError> {
    let n = data.steps();
    let stride = n.div_ceil(MAX_FRAMES).max(1);
    let mut frames: Vec<usize> = (0..n).step_by(stride).collect();
    if n > 0 && frames.last() != Some(&(n - 1)) {
        frames.push(n - 1);
    }
    if frames.is_empty() {
        frames.push(0);
    }
    let gif_err = |message: String| PlotError::Draw {
        what: path.display().to_string(),
        message,
    };
    let mut bytes = Vec::new();
    {
        let mut enc = GifEncoder::new_with_speed(&mut bytes, 20);
        enc.set_repeat(Repeat::Infinite)
            .map_err(|e| gif_err(e.to_string()))?;
        let mut rgb = vec![255u8; (GIF_W * GIF_H * 3) as usize];
        for &k in &frames {
            rgb.fill(255);
            if n > 0 {
                draw_frame(data, k, &mut rgb).map_err(gif_err)?;
            }
            let rgba: Vec<u8> = rgb
                .chunks_exact(3)
                .flat_map(|p| [p[0], p[1], p[2], 255])
                .collect();
            let img = RgbaImage::from_raw(GIF_W, GIF_H, rgba)
                .ok_or_else(|| gif_err("frame buffer of the wrong size".to_string()))?;
            let frame = Frame::from_parts(img, 0, 0, Delay::from_numer_denom_ms(1000 / FPS, 1));
            enc.encode_frame(frame)
                .map_err(|e| gif_err(e.to_string()))?;
        }
    }
    Ok(crate::output::write_atomic(path, &bytes)?)
}
