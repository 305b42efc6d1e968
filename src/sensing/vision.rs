//! The vision tracker (SPEC §7, the paper's §2.2): finds robots and obstacles in a top-down
//! RGB frame and turns their pixels into world positions.
//!
//! Per frame and per appearance (each marker colour, and "dark" for obstacles):
//!
//! 1. **Where to look.** Windows around each body's predicted pixel (the filter's 3σ plus a
//!    margin) — the full frame is never thresholded for bodies that are tracked. A body that is
//!    lost is searched for by a coarse scan of the whole frame (every `acquire_stride_px`-th pixel),
//!    whose blobs become windows. Overlapping windows are merged so no blob is cut in two.
//! 2. **Threshold** each window to a binary image: marker pixels by hue (nearest palette hue,
//!    within `hue_tolerance_deg`), saturation and value; obstacle pixels by a low value. Most
//!    of a window is water: exact integer gates, tabulated once from the same floating-point
//!    tests, refuse it without a division or a hue.
//! 3. **Morphological cleaning:** opening (removes grout lines, noise, thin legs) then closing
//!    (fills highlights), with a square structuring element (`mask`: what
//!    `imageproc::morphology` gives with `Norm::LInf`, without its distance transforms).
//! 4. **Connected components** (8-connected, `mask`: numbered as `imageproc::region_labelling`
//!    numbers them): area and a sub-pixel centroid weighted by each pixel's soft membership.
//! 5. **Checks:** the blob's area against the area the camera model expects at the body's depth,
//!    and the normalised cross-correlation of its soft membership with a disc **template** of the
//!    expected radius (`imageproc::template_matching`; templates are drawn once per radius).
//! 6. **Association:** gated greedy nearest assignment of blobs to bodies by distance to the
//!    prediction (tracked bodies first, then lost ones). When two bodies of one appearance share a
//!    blob (a crossing), each is located by template matching around its own prediction.
//! 7. **Pixel → world** through [`CameraModel::world_from_pixel`] on the plane of the body's
//!    marker (robots: pressure depth + `marker_height_m`) or centre (obstacles).
//!
//! Outcomes are [`DetectionStatus`] values, never panics. Pixel (i, j) covers
//! [i, i+1) × [j, j+1): its centre is at (i + ½, j + ½) in [`CameraModel`] pixel coordinates.
//! Yaw is not measured from the image (the marker is a disc): robots' yaw comes from the IMU.

use std::collections::BTreeMap;

use image::{GrayImage, Luma, RgbImage};
use imageproc::template_matching::{match_template, MatchTemplateMethod};
use nalgebra::{Vector2, Vector3};

use super::mask::Mask;
use super::CameraModel;
use crate::scenario::TrackerConfig;

/// What a body looks like from above.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Appearance {
    /// A robot wearing palette colour `k`.
    Marker(usize),
    /// A dark obstacle.
    Dark,
}

/// A body to look for in one frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Target {
    /// How it looks.
    pub appearance: Appearance,
    /// World z of the plane seen: the marker's for robots, the centre's for obstacles, m.
    pub plane_z_m: f64,
    /// Radius of the disc seen (marker or obstacle), m.
    pub radius_m: f64,
    /// Predicted plan position, m.
    pub predicted_m: Vector2<f64>,
    /// Search radius around the prediction, m.
    pub search_radius_m: f64,
    /// Search the whole frame (the body is lost).
    pub lost: bool,
    /// The body's outline from above, to judge whom it hides: radius (a robot's shell, an
    /// obstacle's radius) and world z of its top, m. A radius of 0 hides nothing.
    pub outline_radius_m: f64,
    /// World z of the body's top, m (see `outline_radius_m`).
    pub top_z_m: f64,
}

/// Why a blob near a body was not taken for it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RejectReason {
    /// Its area is outside `area_ratio_range` of the expected area.
    Area,
    /// Its template score is below `min_template_score`.
    Template,
    /// Its pixel does not meet the body's plane.
    OffPlane,
    /// Hidden by (or merged with) a nearer body of the same appearance, or partly covered by a
    /// nearer body of another.
    Occluded,
}

/// The outcome for one body in one frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DetectionStatus {
    /// Found.
    Detected,
    /// Nothing of its appearance in its search region.
    Missed,
    /// Something there, but not it.
    Rejected(RejectReason),
}

/// What the tracker saw of one body.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Detection {
    /// Outcome.
    pub status: DetectionStatus,
    /// Sub-pixel image position (valid unless `Missed`), px.
    pub pixel_px: Vector2<f64>,
    /// World position on the body's plane (valid when `Detected`), m.
    pub position_m: Vector3<f64>,
    /// Blob area, px.
    pub area_px: f64,
    /// Normalised cross-correlation with the body's template.
    pub template_score: f64,
    /// Located inside a blob shared with another body.
    pub merged: bool,
}

impl Detection {
    fn missed() -> Self {
        Self {
            status: DetectionStatus::Missed,
            pixel_px: Vector2::zeros(),
            position_m: Vector3::zeros(),
            area_px: 0.0,
            template_score: 0.0,
            merged: false,
        }
    }
}

/// A blob this many times its owner's expected area holds more than one body.
const MERGED_AREA_RATIO: f64 = 1.3;

/// A rectangle of pixels, exclusive ends.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Rect {
    x0: u32,
    y0: u32,
    x1: u32,
    y1: u32,
}

impl Rect {
    fn around(c: Vector2<f64>, half: f64, w: u32, h: u32) -> Option<Rect> {
        let x0 = (c.x - half).floor().clamp(0.0, w as f64) as u32;
        let y0 = (c.y - half).floor().clamp(0.0, h as f64) as u32;
        let x1 = (c.x + half).ceil().clamp(0.0, w as f64) as u32;
        let y1 = (c.y + half).ceil().clamp(0.0, h as f64) as u32;
        (x1 > x0 && y1 > y0).then_some(Rect { x0, y0, x1, y1 })
    }
    fn overlaps(&self, o: &Rect) -> bool {
        self.x0 < o.x1 && o.x0 < self.x1 && self.y0 < o.y1 && o.y0 < self.y1
    }
    fn union(&self, o: &Rect) -> Rect {
        Rect {
            x0: self.x0.min(o.x0),
            y0: self.y0.min(o.y0),
            x1: self.x1.max(o.x1),
            y1: self.y1.max(o.y1),
        }
    }
    fn width(&self) -> u32 {
        self.x1 - self.x0
    }
    fn height(&self) -> u32 {
        self.y1 - self.y0
    }
}

/// One connected component.
#[derive(Debug, Clone, Copy)]
struct Blob {
    centroid_px: Vector2<f64>,
    area_px: f64,
}

/// Per-target geometry in pixels.
#[derive(Debug, Clone, Copy)]
struct Projected {
    predicted_px: Option<Vector2<f64>>,
    radius_px: f64,
    gate_px: f64,
}

/// The tracker, with its drawn templates.
#[derive(Debug, Clone)]
pub struct Tracker {
    cfg: TrackerConfig,
    palette_hue_deg: Vec<f64>,
    /// Pixels whose brightest channel is above this are neither dark nor grey enough for an
    /// obstacle, even softly (1.5 × the larger of the two value thresholds).
    dark_above: u8,
    /// Disc templates by radius in quarter pixels.
    templates: BTreeMap<u32, GrayImage>,
    /// Integer gates of a marker's soft membership (see [`MarkerGate`]), per palette colour.
    marker_gates: Vec<MarkerGate>,
    /// Per brightest channel `max`: the smallest `max − min` from which on a pixel is refused
    /// as dark, even softly (256: none); tabulated from `classify_dark`, so exact.
    dark_min_spread: [u16; 256],
}

/// Exact integer tests for the pixels that cannot belong to a marker, even softly, so that
/// most of a window (the water) is refused without a division: the first checks of
/// `classify` for `Appearance::Marker`, tabulated from the same floating-point functions.
#[derive(Debug, Clone)]
struct MarkerGate {
    /// Per brightest channel `max`: the smallest `max − min` whose saturation reaches half
    /// `min_saturation` (256: none). Saturation grows with `max − min` for a fixed `max`
    /// (IEEE arithmetic is monotonic), so one bound per `max` is exact.
    min_spread: [u16; 256],
    /// Whether some hue of each sector (brightest channel r, g, b, in `hue`'s order of ties)
    /// is within 1.5 × `hue_tolerance_deg` of the marker's hue.
    sector_possible: [bool; 3],
}

impl MarkerGate {
    fn new(cfg: &TrackerConfig, hue_deg: f64) -> Self {
        let s0 = 0.5 * cfg.min_saturation;
        let v0 = 0.5 * cfg.min_value;
        let mut min_spread = [256u16; 256];
        for (max, bound) in min_spread.iter_mut().enumerate() {
            let max = max as u8;
            // The same test `classify` makes: refused where s < s0 or v < v0.
            if let Some(spread) = (0..=max).find(|&d| {
                let (s, v) = saturation_value([max, max - d, max - d]);
                !(s < s0 || v < v0)
            }) {
                *bound = u16::from(spread);
            }
        }
        // Hue ranges of the sectors (red: through 0; a grey pixel's hue is 0, red's too).
        let reach = 1.5 * cfg.hue_tolerance_deg + 1e-6;
        let near = |a: f64, b: f64| {
            (a..=b).contains(&hue_deg)
                || hue_distance_deg(hue_deg, a) <= reach
                || hue_distance_deg(hue_deg, b % 360.0) <= reach
        };
        let sector_possible = [
            near(0.0, 60.0) || near(300.0, 360.0),
            near(60.0, 180.0),
            near(180.0, 300.0),
        ];
        Self {
            min_spread,
            sector_possible,
        }
    }

    /// False where pixel `p` is certainly not the marker's, not even softly.
    fn may_be(&self, p: [u8; 3]) -> bool {
        let [r, g, b] = p;
        let max = r.max(g).max(b);
        let min = r.min(g).min(b);
        if u16::from(max - min) < self.min_spread[usize::from(max)] {
            return false;
        }
        let sector = if max == r {
            0
        } else if max == g {
            1
        } else {
            2
        };
        self.sector_possible[sector]
    }
}

/// Hue (deg, [0, 360)), saturation and value (0–1) of a pixel.
#[cfg(test)]
fn hsv(p: [u8; 3]) -> (f64, f64, f64) {
    let (s, v) = saturation_value(p);
    (hue(p), s, v)
}

/// Saturation and value (0–1) of a pixel.
fn saturation_value(p: [u8; 3]) -> (f64, f64) {
    let max = p[0].max(p[1]).max(p[2]);
    let min = p[0].min(p[1]).min(p[2]);
    let (max, min) = (f64::from(max) / 255.0, f64::from(min) / 255.0);
    let s = if max > 0.0 { (max - min) / max } else { 0.0 };
    (s, max)
}

/// Hue of a pixel, deg, [0, 360).
fn hue(p: [u8; 3]) -> f64 {
    let [r, g, b] = p.map(|c| f64::from(c) / 255.0);
    let max = r.max(g).max(b);
    let d = max - r.min(g).min(b);
    if d <= 0.0 {
        0.0
    } else if max == r {
        // (g − b) / d is within [−1, 1]: its Euclidean remainder by 6 is one addition.
        let x = (g - b) / d;
        60.0 * if x < 0.0 { x + 6.0 } else { x }
    } else if max == g {
        60.0 * ((b - r) / d + 2.0)
    } else {
        60.0 * ((r - g) / d + 4.0)
    }
}

/// Distance between hues `a` and `b` in [0, 360), deg.
fn hue_distance_deg(a: f64, b: f64) -> f64 {
    // a − b is within (−360, 360): its Euclidean remainder by 360 is one addition.
    let x = a - b;
    let d = if x < 0.0 { x + 360.0 } else { x };
    d.min(360.0 - d)
}

impl Tracker {
    /// A tracker for `config` (validated).
    pub fn new(config: &TrackerConfig) -> Self {
        let cfg = config.clone();
        let palette_hue_deg: Vec<f64> = cfg.marker_palette_rgb.iter().map(|c| hue(*c)).collect();
        // The soft membership fades to 0 at 1.5 × each threshold (`classify`): the largest
        // byte that can still count, and a margin of one for rounding.
        let fade_end = 1.5 * cfg.dark_max_value.max(cfg.grey_max_value) * 255.0;
        let dark_above = (fade_end.ceil() + 1.0).clamp(0.0, 255.0) as u8;
        let mut tracker = Self {
            cfg: cfg.clone(),
            palette_hue_deg: palette_hue_deg.clone(),
            dark_above,
            templates: BTreeMap::new(),
            marker_gates: Vec::new(),
            dark_min_spread: [256; 256],
        };
        // Per brightest channel, the smallest spread (max − min) from which on every pixel is
        // refused as dark: refusal only grows with the spread (saturation) for a fixed value.
        for max in 0..=255u8 {
            let refused = |d: u8| tracker.classify_dark([max, max - d, max - d]) == (false, 0.0);
            let mut bound = 256u16;
            for d in (0..=max).rev() {
                if !refused(d) {
                    break;
                }
                bound = u16::from(d);
            }
            tracker.dark_min_spread[usize::from(max)] = bound;
        }
        tracker.marker_gates = palette_hue_deg
            .iter()
            .map(|h| MarkerGate::new(&cfg, *h))
            .collect();
        tracker
    }

    /// The configuration in use.
    pub fn config(&self) -> &TrackerConfig {
        &self.cfg
    }

    /// Draw the templates for discs of these radii (px) now rather than on first use; radii
    /// whose template would not fit in an image whose shorter side is `image_side_px` are
    /// skipped (no such disc can ever be matched).
    pub fn prepare_templates(&mut self, radii_px: &[f64], image_side_px: u32) {
        for r in radii_px {
            if template_fits(*r, image_side_px) {
                self.template(*r);
            }
        }
    }

    fn template(&mut self, radius_px: f64) -> GrayImage {
        let key = (radius_px.max(0.5) * 4.0).round() as u32;
        self.templates
            .entry(key)
            .or_insert_with(|| disc_template(key as f64 / 4.0))
            .clone()
    }

    /// Palette index of a marker pixel, if it is one.
    #[cfg(test)]
    fn marker_of(&self, p: [u8; 3]) -> Option<usize> {
        let (h, s, v) = hsv(p);
        self.marker_of_hsv(h, s, v)
    }

    fn marker_of_hsv(&self, h: f64, s: f64, v: f64) -> Option<usize> {
        if s < self.cfg.min_saturation || v < self.cfg.min_value {
            return None;
        }
        let mut best: Option<(usize, f64)> = None;
        for (k, hk) in self.palette_hue_deg.iter().enumerate() {
            let d = hue_distance_deg(h, *hk);
            if best.is_none_or(|(_, bd)| d < bd) {
                best = Some((k, d));
            }
        }
        best.filter(|(_, d)| *d <= self.cfg.hue_tolerance_deg)
            .map(|(k, _)| k)
    }

    /// Membership of a pixel in `appearance`: binary (thresholds) and soft (0–1).
    fn classify(&self, p: [u8; 3], appearance: Appearance) -> (bool, f64) {
        match appearance {
            Appearance::Dark => {
                // Far too bright for either test (most of the water): no division needed.
                let (max, min) = (p[0].max(p[1]).max(p[2]), p[0].min(p[1]).min(p[2]));
                if max > self.dark_above
                    || u16::from(max - min) >= self.dark_min_spread[usize::from(max)]
                {
                    return (false, 0.0);
                }
                self.classify_dark(p)
            }
            Appearance::Marker(k) => {
                if self.marker_gates.get(k).is_some_and(|g| !g.may_be(p)) {
                    return (false, 0.0);
                }
                self.classify_marker(p, k)
            }
        }
    }

    /// `classify` for `Appearance::Dark`, without the integer gates.
    fn classify_dark(&self, p: [u8; 3]) -> (bool, f64) {
        let (s, v) = saturation_value(p);
        // 1 at and below a threshold, fading to 0 at 1.5× it: shading inside the
        // body must not pull the centroid, only partly covered edge pixels should.
        let fade = |x: f64, max: f64| ((1.5 * max - x) / (0.5 * max).max(1e-9)).clamp(0.0, 1.0);
        let (dmax, gmax, smax) = (
            self.cfg.dark_max_value,
            self.cfg.grey_max_value,
            self.cfg.grey_max_saturation,
        );
        // Dark of any hue, or a brighter neutral grey: a black body under the
        // surface's glare (the water and the lane lines are blue, not grey).
        let yes = v <= dmax || (v <= gmax && s <= smax);
        let soft = fade(v, dmax).max(fade(v, gmax) * fade(s, smax));
        (yes, soft)
    }

    /// `classify` for `Appearance::Marker(k)`, without the integer gates.
    fn classify_marker(&self, p: [u8; 3], k: usize) -> (bool, f64) {
        let (s, v) = saturation_value(p);
        let s0 = 0.5 * self.cfg.min_saturation;
        if s < s0 || v < 0.5 * self.cfg.min_value {
            return (false, 0.0);
        }
        let h = hue(p);
        let hk = self.palette_hue_deg.get(k).copied().unwrap_or(0.0);
        if hue_distance_deg(h, hk) > 1.5 * self.cfg.hue_tolerance_deg {
            return (false, 0.0);
        }
        let yes = self.marker_of_hsv(h, s, v) == Some(k);
        let soft = ((s - s0) / (self.cfg.min_saturation - s0).max(1e-9)).clamp(0.0, 1.0);
        (yes, soft)
    }

    /// Soft membership image of `rect`, 0–255.
    fn soft_image(&self, image: &RgbImage, rect: &Rect, appearance: Appearance) -> GrayImage {
        GrayImage::from_fn(rect.width(), rect.height(), |x, y| {
            let p = image.get_pixel(rect.x0 + x, rect.y0 + y).0;
            Luma([(self.classify(p, appearance).1 * 255.0).round() as u8])
        })
    }

    /// Blobs of `appearance` in `rect`: threshold, open, close, components, weighted centroids.
    fn blobs(&self, image: &RgbImage, rect: &Rect, appearance: Appearance) -> Vec<Blob> {
        let (w, h) = (rect.width() as usize, rect.height() as usize);
        let mut soft = vec![0.0f64; w * h];
        let mut mask = Mask::from_fn(w, h, |x, y| {
            let p = image.get_pixel(rect.x0 + x as u32, rect.y0 + y as u32).0;
            let (yes, s) = self.classify(p, appearance);
            soft[y * w + x] = s;
            yes
        });
        let k = self.cfg.morphology_radius_px;
        if k > 0 {
            mask.open(k);
            mask.close(k);
        }
        let (labels, count) = mask.components();
        // Σw, Σw·x, Σw·y, count per component.
        let mut acc = vec![[0.0f64; 4]; count];
        for (i, l) in labels.iter().enumerate() {
            let Some(l) = l else { continue };
            let (x, y) = ((i % w) as u32, (i / w) as u32);
            // Pixels the closing added carry little soft weight: give every mask pixel some.
            let wgt = soft[i].max(0.05);
            let a = &mut acc[*l as usize];
            a[0] += wgt;
            a[1] += wgt * (rect.x0 + x) as f64 + 0.5 * wgt;
            a[2] += wgt * (rect.y0 + y) as f64 + 0.5 * wgt;
            a[3] += 1.0;
        }
        acc.iter()
            .map(|a| Blob {
                centroid_px: Vector2::new(a[1] / a[0], a[2] / a[0]),
                area_px: a[3],
            })
            .collect()
    }

    /// Best template match of a disc of `radius_px` near `centre_px` (within `reach_px`):
    /// (score, sub-pixel centre), or `None` where the region does not fit in the image.
    fn match_disc(
        &mut self,
        image: &RgbImage,
        appearance: Appearance,
        centre_px: Vector2<f64>,
        radius_px: f64,
        reach_px: f64,
    ) -> Option<(f64, Vector2<f64>)> {
        // A disc whose template is larger than the image is never matched: do not draw it
        // (a body near the camera would ask for a template of any size).
        if !template_fits(radius_px, image.width().min(image.height())) {
            return None;
        }
        let tpl = self.template(radius_px);
        let side = tpl.width() as f64;
        let rect = Rect::around(
            centre_px,
            side / 2.0 + reach_px.max(1.0),
            image.width(),
            image.height(),
        )?;
        if rect.width() < tpl.width() + 2 || rect.height() < tpl.height() + 2 {
            return None;
        }
        let soft = self.soft_image(image, &rect, appearance);
        let scores = match_template(&soft, &tpl, MatchTemplateMethod::CrossCorrelationNormalized);
        let (sw, sh) = scores.dimensions();
        // The peak within reach of centre_px (top-left u ↔ centre u + side/2).
        let mut best: Option<(f32, u32, u32)> = None;
        for y in 0..sh {
            for x in 0..sw {
                let c = Vector2::new(
                    rect.x0 as f64 + x as f64 + side / 2.0,
                    rect.y0 as f64 + y as f64 + side / 2.0,
                );
                if (c - centre_px).norm() > reach_px.max(1.0) + 0.5 {
                    continue;
                }
                let s = scores.get_pixel(x, y)[0];
                if s.is_finite() && best.is_none_or(|(b, _, _)| s > b) {
                    best = Some((s, x, y));
                }
            }
        }
        let (s, x, y) = best?;
        let at = |dx: i64, dy: i64| -> Option<f64> {
            let xx = x as i64 + dx;
            let yy = y as i64 + dy;
            (xx >= 0 && yy >= 0 && xx < sw as i64 && yy < sh as i64)
                .then(|| scores.get_pixel(xx as u32, yy as u32)[0] as f64)
        };
        // Parabolic sub-pixel refinement of the peak.
        let refine = |m: Option<f64>, c: f64, p: Option<f64>| match (m, p) {
            (Some(m), Some(p)) => {
                let den = m - 2.0 * c + p;
                if den < -1e-12 {
                    (0.5 * (m - p) / den).clamp(-0.5, 0.5)
                } else {
                    0.0
                }
            }
            _ => 0.0,
        };
        let c = s as f64;
        let ox = refine(at(-1, 0), c, at(1, 0));
        let oy = refine(at(0, -1), c, at(0, 1));
        Some((
            c,
            Vector2::new(
                rect.x0 as f64 + x as f64 + ox + side / 2.0,
                rect.y0 as f64 + y as f64 + oy + side / 2.0,
            ),
        ))
    }

    /// Coarse full-frame scan for `appearance`: centres of blobs big enough for a body of
    /// `radius_px`.
    fn coarse_scan(
        &self,
        image: &RgbImage,
        appearance: Appearance,
        radius_px: f64,
    ) -> Vec<Vector2<f64>> {
        let s = self.cfg.acquire_stride_px;
        let (w, h) = (image.width() / s, image.height() / s);
        if w == 0 || h == 0 {
            return Vec::new();
        }
        let mask = Mask::from_fn(w as usize, h as usize, |x, y| {
            let p = image
                .get_pixel(x as u32 * s + s / 2, y as u32 * s + s / 2)
                .0;
            self.classify(p, appearance).0
        });
        let (labels, count) = mask.components();
        let mut acc = vec![[0.0f64; 3]; count];
        for (i, l) in labels.iter().enumerate() {
            if let Some(l) = l {
                let a = &mut acc[*l as usize];
                a[0] += 1.0;
                a[1] += (i % w as usize) as f64;
                a[2] += (i / w as usize) as f64;
            }
        }
        let expected = std::f64::consts::PI * radius_px * radius_px / (s * s) as f64;
        let min_count = (self.cfg.area_ratio_range[0] * expected).max(1.0);
        acc.iter()
            .filter(|a| a[0] >= min_count)
            .map(|a| {
                Vector2::new(
                    (a[1] / a[0] + 0.5) * s as f64,
                    (a[2] / a[0] + 0.5) * s as f64,
                )
            })
            .collect()
    }

    /// Look for every target in `image` seen by `camera`; one detection per target, in order.
    pub fn detect(
        &mut self,
        image: &RgbImage,
        camera: &CameraModel,
        targets: &[Target],
    ) -> Vec<Detection> {
        let mut out = vec![Detection::missed(); targets.len()];
        let (w, h) = image.dimensions();
        let proj: Vec<Projected> = targets
            .iter()
            .map(|t| {
                let mpp = camera.metres_per_pixel_at(t.plane_z_m);
                let ok = mpp.is_finite() && mpp > 0.0;
                let radius_px = if ok { t.radius_m / mpp } else { 0.0 };
                let gate_px = if ok {
                    (t.search_radius_m + self.cfg.search_margin_m) / mpp
                } else {
                    0.0
                };
                let predicted_px = camera.pixel_from_world(&Vector3::new(
                    t.predicted_m.x,
                    t.predicted_m.y,
                    t.plane_z_m,
                ));
                Projected {
                    predicted_px,
                    radius_px,
                    gate_px,
                }
            })
            .collect();
        let mut groups: Vec<Appearance> = targets.iter().map(|t| t.appearance).collect();
        groups.sort();
        groups.dedup();
        for g in groups {
            let members: Vec<usize> = (0..targets.len())
                .filter(|&i| targets[i].appearance == g && proj[i].radius_px > 0.0)
                .collect();
            self.detect_group(image, camera, targets, &proj, &members, g, (w, h), &mut out);
        }
        // Across looks: a body partly covered by a nearer one of other looks (a robot's
        // shell over a deeper marker or ball) has its centroid pulled off its centre; the
        // fix is not trusted, the filter predicts.
        let outlines: Vec<Option<(Vector2<f64>, f64)>> = targets
            .iter()
            .map(|t| {
                let mpp = camera.metres_per_pixel_at(t.top_z_m);
                let c = camera.pixel_from_world(&Vector3::new(
                    t.predicted_m.x,
                    t.predicted_m.y,
                    t.top_z_m,
                ))?;
                (!t.lost && t.outline_radius_m > 0.0 && mpp.is_finite() && mpp > 0.0)
                    .then(|| (c, t.outline_radius_m / mpp))
            })
            .collect();
        for i in 0..targets.len() {
            if out[i].status != DetectionStatus::Detected {
                continue;
            }
            let covered = (0..targets.len()).any(|j| {
                j != i
                    && targets[j].appearance != targets[i].appearance
                    && targets[j].top_z_m > targets[i].plane_z_m
                    && outlines[j]
                        .is_some_and(|(c, r)| (c - out[i].pixel_px).norm() < r + proj[i].radius_px)
            });
            if covered {
                out[i] = Detection {
                    status: DetectionStatus::Rejected(RejectReason::Occluded),
                    pixel_px: out[i].pixel_px,
                    ..Detection::missed()
                };
            }
        }
        out
    }

    #[allow(clippy::too_many_arguments)]
    fn detect_group(
        &mut self,
        image: &RgbImage,
        camera: &CameraModel,
        targets: &[Target],
        proj: &[Projected],
        members: &[usize],
        g: Appearance,
        (w, h): (u32, u32),
        out: &mut [Detection],
    ) {
        if members.is_empty() {
            return;
        }
        let max_r = members
            .iter()
            .map(|&i| proj[i].radius_px)
            .fold(0.0, f64::max);
        // 1. Windows.
        let mut rects: Vec<Rect> = Vec::new();
        for &i in members {
            if targets[i].lost {
                continue;
            }
            if let Some(c) = proj[i].predicted_px {
                if let Some(r) =
                    Rect::around(c, proj[i].gate_px + 2.0 * proj[i].radius_px + 3.0, w, h)
                {
                    rects.push(r);
                }
            }
        }
        if members.iter().any(|&i| targets[i].lost) {
            let min_r = members
                .iter()
                .map(|&i| proj[i].radius_px)
                .fold(f64::INFINITY, f64::min);
            for c in self.coarse_scan(image, g, min_r) {
                let half = 2.0 * max_r + 2.0 * self.cfg.acquire_stride_px as f64 + 4.0;
                if let Some(r) = Rect::around(c, half, w, h) {
                    rects.push(r);
                }
            }
        }
        let rects = merge_rects(rects);
        // 2–4. Blobs.
        let blobs: Vec<Blob> = rects.iter().flat_map(|r| self.blobs(image, r, g)).collect();
        // 5. Pairs (target, blob) within reach, with their checks.
        struct Pair {
            lost: bool,
            cost: f64,
            target: usize,
            blob: usize,
            verdict: Result<f64, RejectReason>,
        }
        let mut pairs: Vec<Pair> = Vec::new();
        for &i in members {
            let p = proj[i];
            let expected = std::f64::consts::PI * p.radius_px * p.radius_px;
            for (b, blob) in blobs.iter().enumerate() {
                let (lost, cost) = match (targets[i].lost, p.predicted_px) {
                    (false, Some(c)) => {
                        let d = (blob.centroid_px - c).norm();
                        if d > p.gate_px + p.radius_px {
                            continue;
                        }
                        (false, d / (p.gate_px + p.radius_px).max(1e-9))
                    }
                    (_, c) => (
                        true,
                        c.map(|c| (blob.centroid_px - c).norm()).unwrap_or(0.0),
                    ),
                };
                let ratio = blob.area_px / expected.max(1e-9);
                let [lo, hi] = self.cfg.area_ratio_range;
                let verdict = if ratio < lo || (ratio > hi && ratio > 0.0) {
                    // A blob too big for one may hold two: judged again when split.
                    Err(RejectReason::Area)
                } else {
                    match self.match_disc(image, g, blob.centroid_px, p.radius_px, 1.5) {
                        Some((s, _)) if s >= self.cfg.min_template_score => Ok(s),
                        _ => Err(RejectReason::Template),
                    }
                };
                pairs.push(Pair {
                    lost,
                    cost,
                    target: i,
                    blob: b,
                    verdict,
                });
            }
        }
        // 6. Greedy assignment: tracked bodies first, nearest first.
        pairs.sort_by(|a, b| {
            (a.lost, a.cost)
                .partial_cmp(&(b.lost, b.cost))
                .unwrap_or(std::cmp::Ordering::Equal)
        });
        let mut blob_owner: Vec<Option<usize>> = vec![None; blobs.len()];
        let mut assigned: BTreeMap<usize, (usize, f64)> = BTreeMap::new();
        for pr in pairs.iter() {
            let Ok(score) = pr.verdict else { continue };
            if assigned.contains_key(&pr.target) || blob_owner[pr.blob].is_some() {
                continue;
            }
            blob_owner[pr.blob] = Some(pr.target);
            assigned.insert(pr.target, (pr.blob, score));
        }
        // Crossings and merges. A blob's centroid is not trusted when the blob is too big for
        // its owner, or when another unassigned body of the same looks is predicted on it; nor
        // is "nothing" for a tracked body whose gate holds a blob owned by another or one too
        // big for anyone. Each such body is located by template matching near its own
        // prediction.
        let mut split: BTreeMap<usize, ()> = BTreeMap::new();
        for (b, blob) in blobs.iter().enumerate() {
            let Some(o) = blob_owner[b] else { continue };
            let expected = std::f64::consts::PI * proj[o].radius_px.powi(2);
            let blob_r = (blob.area_px / std::f64::consts::PI).sqrt();
            let sharers: Vec<usize> = members
                .iter()
                .copied()
                .filter(|&j| {
                    !assigned.contains_key(&j)
                        && proj[j].predicted_px.is_some_and(|c| {
                            (c - blob.centroid_px).norm() <= blob_r + proj[j].radius_px
                        })
                })
                .collect();
            if blob.area_px > MERGED_AREA_RATIO * expected || !sharers.is_empty() {
                split.insert(o, ());
                for j in sharers {
                    split.insert(j, ());
                }
            }
        }
        for &i in members {
            if assigned.contains_key(&i) || targets[i].lost {
                continue;
            }
            let expected = std::f64::consts::PI * proj[i].radius_px.powi(2);
            let too_big = |b: usize| blobs[b].area_px > self.cfg.area_ratio_range[1] * expected;
            let shared = pairs
                .iter()
                .find(|pr| pr.target == i && (blob_owner[pr.blob].is_some() || too_big(pr.blob)));
            if let Some(pr) = shared {
                split.insert(i, ());
                if let Some(other) = blob_owner[pr.blob] {
                    split.insert(other, ());
                }
            }
        }
        // Nearest the camera first: where two peaks coincide, the nearer body hides the other.
        let mut order: Vec<usize> = split.keys().copied().collect();
        order.sort_by(|a, b| {
            targets[*b]
                .plane_z_m
                .partial_cmp(&targets[*a].plane_z_m)
                .unwrap_or(std::cmp::Ordering::Equal)
        });
        let mut taken: Vec<(Vector2<f64>, f64)> = Vec::new();
        for i in order {
            assigned.remove(&i);
            let (Some(c), p) = (proj[i].predicted_px, proj[i]) else {
                continue;
            };
            let reach = p.gate_px.min(2.0 * p.radius_px).max(2.0);
            let found = self.match_disc(image, g, c, p.radius_px, reach);
            out[i] = match found {
                Some((_, px))
                    if taken
                        .iter()
                        .any(|(q, r)| (px - q).norm() < 0.5 * (r + p.radius_px)) =>
                {
                    Detection {
                        status: DetectionStatus::Rejected(RejectReason::Occluded),
                        pixel_px: px,
                        merged: true,
                        ..Detection::missed()
                    }
                }
                Some((s, px)) if s >= self.cfg.min_template_score => {
                    taken.push((px, p.radius_px));
                    self.located(camera, &targets[i], px, 0.0, s, true)
                }
                _ => Detection {
                    status: DetectionStatus::Rejected(RejectReason::Template),
                    pixel_px: c,
                    merged: true,
                    ..Detection::missed()
                },
            };
        }
        // 7. Results.
        for &i in members {
            if split.contains_key(&i) {
                continue;
            }
            if let Some(&(b, score)) = assigned.get(&i) {
                let blob = blobs[b];
                let mut d = self.located(
                    camera,
                    &targets[i],
                    blob.centroid_px,
                    blob.area_px,
                    score,
                    false,
                );
                d.area_px = blob.area_px;
                out[i] = d;
            } else if let Some(pr) = pairs.iter().find(|pr| pr.target == i) {
                let reason = match pr.verdict {
                    Err(r) => r,
                    Ok(_) => RejectReason::Template,
                };
                out[i] = Detection {
                    status: DetectionStatus::Rejected(reason),
                    pixel_px: blobs[pr.blob].centroid_px,
                    area_px: blobs[pr.blob].area_px,
                    ..Detection::missed()
                };
            }
        }
    }

    fn located(
        &self,
        camera: &CameraModel,
        target: &Target,
        px: Vector2<f64>,
        area_px: f64,
        score: f64,
        merged: bool,
    ) -> Detection {
        match camera.world_from_pixel(&px, target.plane_z_m) {
            Some(p) => Detection {
                status: DetectionStatus::Detected,
                pixel_px: px,
                position_m: p,
                area_px,
                template_score: score,
                merged,
            },
            None => Detection {
                status: DetectionStatus::Rejected(RejectReason::OffPlane),
                pixel_px: px,
                area_px,
                template_score: score,
                merged,
                ..Detection::missed()
            },
        }
    }
}

/// Merge overlapping rectangles until none overlap.
fn merge_rects(mut rects: Vec<Rect>) -> Vec<Rect> {
    let mut changed = true;
    while changed {
        changed = false;
        'outer: for i in 0..rects.len() {
            for j in (i + 1)..rects.len() {
                if rects[i].overlaps(&rects[j]) {
                    let u = rects[i].union(&rects[j]);
                    rects[i] = u;
                    rects.swap_remove(j);
                    changed = true;
                    break 'outer;
                }
            }
        }
    }
    rects
}

/// True when the template of a disc of `radius_px` fits in an image side of `side_px`.
fn template_fits(radius_px: f64, side_px: u32) -> bool {
    radius_px.is_finite() && 2.0 * (radius_px.max(0.5).ceil() + 3.0) < f64::from(side_px)
}

/// An antialiased disc of `radius_px` (255 inside) centred in a square with a 3 px empty rim.
fn disc_template(radius_px: f64) -> GrayImage {
    let side = 2 * (radius_px.ceil() as u32 + 3) + 1;
    let c = side as f64 / 2.0;
    GrayImage::from_fn(side, side, |x, y| {
        let mut inside = 0u32;
        for sy in 0..4 {
            for sx in 0..4 {
                let u = x as f64 + (sx as f64 + 0.5) / 4.0 - c;
                let v = y as f64 + (sy as f64 + 0.5) / 4.0 - c;
                if u * u + v * v <= radius_px * radius_px {
                    inside += 1;
                }
            }
        }
        Luma([(inside * 255 / 16) as u8])
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    #[test]
    fn hsv_of_markers() {
        let (h, s, v) = hsv([255, 220, 0]);
        assert!((h - 51.76).abs() < 0.1 && s > 0.99 && v > 0.99);
        let (h, _, _) = hsv([230, 30, 30]);
        assert!(h.abs() < 1e-9);
        assert!((hue_distance_deg(350.0, 10.0) - 20.0).abs() < 1e-12);
    }

    #[test]
    fn integer_gates_refuse_only_what_classify_refuses() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(4);
        for cfg in [
            TrackerConfig::default(),
            TrackerConfig {
                min_saturation: 0.0,
                min_value: 0.0,
                hue_tolerance_deg: 60.0,
                marker_palette_rgb: vec![[0, 0, 255], [0, 255, 0], [255, 0, 255]],
                ..TrackerConfig::default()
            },
        ] {
            let t = Tracker::new(&cfg);
            let grid = (0..=255u8).step_by(5).flat_map(|r| {
                (0..=255u8)
                    .step_by(5)
                    .flat_map(move |g| (0..=255u8).step_by(5).map(move |b| [r, g, b]))
            });
            let random: Vec<[u8; 3]> = (0..100_000).map(|_| rng.random()).collect();
            for p in grid.chain(random) {
                for (k, gate) in t.marker_gates.iter().enumerate() {
                    if !gate.may_be(p) {
                        assert_eq!(t.classify_marker(p, k), (false, 0.0), "{p:?} marker {k}");
                    }
                }
                assert_eq!(t.classify(p, Appearance::Dark), t.classify_dark(p), "{p:?}");
            }
        }
    }

    #[test]
    fn palette_assignment_and_dark() {
        let t = Tracker::new(&TrackerConfig::default());
        assert_eq!(t.marker_of([255, 220, 0]), Some(0));
        assert_eq!(t.marker_of([200, 40, 35]), Some(1));
        assert_eq!(t.marker_of([120, 180, 210]), None); // water blue
        assert!(t.classify([30, 30, 35], Appearance::Dark).0);
        assert!(!t.classify([150, 200, 225], Appearance::Dark).0);
    }

    #[test]
    fn merge_rects_merges_chains() {
        let r = |x0, y0, x1, y1| Rect { x0, y0, x1, y1 };
        let m = merge_rects(vec![r(0, 0, 10, 10), r(20, 0, 30, 10), r(9, 0, 21, 5)]);
        assert_eq!(m, vec![r(0, 0, 30, 10)]);
    }

    #[test]
    fn odd_inputs_give_statuses_not_panics() {
        let mut t = Tracker::new(&TrackerConfig::default());
        let cam = CameraModel::looking_down(Vector3::new(1.0, 1.0, 4.0), 1.0, 1024, 1024);
        let target = |p: Vector2<f64>, lost| Target {
            appearance: Appearance::Dark,
            plane_z_m: -0.5,
            radius_m: 0.1,
            predicted_m: p,
            search_radius_m: 0.05,
            lost,
            outline_radius_m: 0.1,
            top_z_m: -0.4,
        };
        let water = |w, h| RgbImage::from_pixel(w, h, image::Rgb([120, 180, 210]));
        for img in [water(0, 0), water(8, 8), water(1024, 1024)] {
            let d = t.detect(
                &img,
                &cam,
                &[
                    target(Vector2::new(f64::NAN, 0.0), false),
                    target(Vector2::new(50.0, -3.0), false),
                    target(Vector2::new(1.0, 1.0), true),
                ],
            );
            assert_eq!(d.len(), 3);
            assert!(d.iter().all(|d| d.status == DetectionStatus::Missed));
        }
        // A plane above the camera.
        let mut above = target(Vector2::new(1.0, 1.0), false);
        above.plane_z_m = 5.0;
        let d = t.detect(&water(64, 64), &cam, &[above]);
        assert_eq!(d[0].status, DetectionStatus::Missed);
        // All dark: one blob far too big for a ball.
        let d = t.detect(
            &RgbImage::new(1024, 1024),
            &cam,
            &[target(Vector2::new(1.0, 1.0), false)],
        );
        assert!(matches!(
            d[0].status,
            DetectionStatus::Rejected(_) | DetectionStatus::Missed
        ));
    }

    #[test]
    fn template_is_a_centred_disc() {
        let t = disc_template(5.0);
        assert_eq!(t.width(), 2 * (5 + 3) + 1);
        let sum: u64 = t.pixels().map(|p| p[0] as u64).sum();
        let area = sum as f64 / 255.0;
        assert!((area - std::f64::consts::PI * 25.0).abs() < 2.0, "{area}");
    }
}
