//! A CPU ray caster of the top-down view, for testing and benchmarking the tracker without a
//! GPU: a tiled, blue-ish pool floor with caustic-like shimmer, robots as shaded hemispherical
//! shells with a coloured marker painted on top and four thin dark legs, obstacles as shaded dark
//! balls, colour attenuation along the water path, 2×2 supersampling on the bodies, a small blur
//! and per-pixel sensor noise. It uses the same [`CameraModel`] as the tracker, with pixel
//! (i, j) covering [i, i+1) × [j, j+1) (centre at i + ½).

use image::{Rgb, RgbImage};
use nalgebra::{Point3, Vector2, Vector3};
use rand::{RngCore, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::CameraModel;

/// What one body looks like.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SceneBodyKind {
    /// A robot: upper hemisphere of `shell_radius_m` about its centre with its marker painted
    /// on the cap within `marker_radius_m` of the axis (a flat disc at `marker_height_m` above
    /// the centre if that does not fit on the shell), legs along its yaw's diagonals.
    Robot {
        /// Marker colour.
        marker_rgb: [u8; 3],
        /// Shell radius, m.
        shell_radius_m: f64,
        /// Marker disc radius, m.
        marker_radius_m: f64,
        /// Height of the marker above the centre, m.
        marker_height_m: f64,
        /// Yaw, rad (turns the legs).
        yaw_rad: f64,
    },
    /// A dark ball.
    Ball {
        /// Radius, m.
        radius_m: f64,
        /// Base colour.
        rgb: [u8; 3],
    },
}

/// One body in the scene.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SceneBody {
    /// Centre, world frame, m.
    pub position_m: Vector3<f64>,
    /// Its looks.
    pub kind: SceneBodyKind,
}

/// The scene around the bodies.
#[derive(Debug, Clone, PartialEq)]
pub struct SceneStyle {
    /// Floor height (world z), m.
    pub floor_z_m: f64,
    /// Tile size, m.
    pub tile_m: f64,
    /// Grout line width, m.
    pub grout_m: f64,
    /// Standard deviation of the per-pixel sensor noise, grey levels.
    pub noise_sigma: f64,
    /// Blur the frame with a 3×3 [1 2 1]² kernel.
    pub blur: bool,
    /// Seed of the noise.
    pub seed: u64,
}

impl Default for SceneStyle {
    fn default() -> Self {
        Self {
            floor_z_m: -1.0,
            tile_m: 0.25,
            grout_m: 0.008,
            noise_sigma: 4.0,
            blur: true,
            seed: 1,
        }
    }
}

/// Per-channel attenuation of light in water, 1/m (red fades first).
const ATTENUATION_PER_M: [f64; 3] = [0.35, 0.08, 0.05];
/// The colour water fades to.
const WATER_RGB: [f64; 3] = [20.0, 90.0, 120.0];
/// Sun direction (towards the light).
const LIGHT: [f64; 3] = [0.3, 0.2, 0.93];

/// A hit of a ray: distance along the ray and the colour there before the water.
struct Hit {
    s: f64,
    rgb: [f64; 3],
}

/// The ray seen at pixel (u, v): through the lens, and bent into the water at the surface.
fn ray(camera: &CameraModel, u: f64, v: f64) -> (Vector3<f64>, Vector3<f64>) {
    let ideal = camera.undistort(&Vector2::new(u, v));
    let dir_c = Vector3::new(
        (ideal.x - camera.principal_px.x) / camera.focal_px,
        (ideal.y - camera.principal_px.y) / camera.focal_px,
        1.0,
    );
    let d = (camera.world_from_camera.rotation * dir_c).normalize();
    let o = camera.world_from_camera.translation.vector;
    let n = camera.refractive_index;
    if n == 1.0 || o.z <= 0.0 || d.z >= 0.0 {
        return (o, d);
    }
    // Everything drawn here is under water: start the ray at the surface, bent by Snell's law.
    let at_surface = o + d * (-o.z / d.z);
    let cos_i = -d.z;
    let eta = 1.0 / n;
    let k = (1.0 - eta * eta * (1.0 - cos_i * cos_i)).max(0.0);
    (
        at_surface,
        eta * d + (eta * cos_i - k.sqrt()) * Vector3::z(),
    )
}

fn shade(base: [u8; 3], n: &Vector3<f64>, ambient: f64) -> [f64; 3] {
    let l = Vector3::new(LIGHT[0], LIGHT[1], LIGHT[2]).normalize();
    let k = ambient + (1.0 - ambient) * n.dot(&l).max(0.0);
    [base[0] as f64 * k, base[1] as f64 * k, base[2] as f64 * k]
}

/// Nearest intersection with a sphere, restricted to points with z ≥ `z_min`.
fn hit_sphere(
    o: &Vector3<f64>,
    d: &Vector3<f64>,
    c: &Vector3<f64>,
    r: f64,
    z_min: f64,
) -> Option<(f64, Vector3<f64>)> {
    let oc = o - c;
    let b = oc.dot(d);
    let disc = b * b - (oc.norm_squared() - r * r);
    if disc < 0.0 {
        return None;
    }
    let sq = disc.sqrt();
    for s in [-b - sq, -b + sq] {
        if s > 0.0 {
            let p = o + d * s;
            if p.z >= z_min {
                return Some((s, p));
            }
        }
    }
    None
}

fn hit_body(o: &Vector3<f64>, d: &Vector3<f64>, body: &SceneBody) -> Option<Hit> {
    let c = body.position_m;
    match body.kind {
        SceneBodyKind::Ball { radius_m, rgb } => hit_sphere(o, d, &c, radius_m, f64::NEG_INFINITY)
            .map(|(s, p)| Hit {
                s,
                rgb: shade(rgb, &((p - c) / radius_m), 0.5),
            }),
        SceneBodyKind::Robot {
            marker_rgb,
            shell_radius_m,
            marker_radius_m,
            marker_height_m,
            yaw_rad,
        } => {
            let mut best: Option<Hit> = None;
            let mut take = |h: Hit| {
                if best.as_ref().is_none_or(|b| h.s < b.s) {
                    best = Some(h);
                }
            };
            // The shell, with the marker painted on its cap within `marker_radius_m` of the
            // axis (as the wgpu renderer paints it). A marker wider than the shell, or set
            // above its top, is a flat disc at `marker_height_m` instead.
            let painted_cap = marker_radius_m < shell_radius_m && marker_height_m <= shell_radius_m;
            if let Some((s, p)) = hit_sphere(o, d, &c, shell_radius_m, c.z) {
                let n = (p - c) / shell_radius_m;
                let on_marker =
                    painted_cap && Vector2::new(p.x - c.x, p.y - c.y).norm() <= marker_radius_m;
                take(Hit {
                    s,
                    rgb: if on_marker {
                        shade(marker_rgb, &n, 0.6)
                    } else {
                        shade([232, 232, 236], &n, 0.55)
                    },
                });
            }
            if !painted_cap && d.z.abs() > 1e-12 {
                let zm = c.z + marker_height_m;
                let s = (zm - o.z) / d.z;
                let p = o + d * s;
                if s > 0.0 && (Vector2::new(p.x - c.x, p.y - c.y)).norm() <= marker_radius_m {
                    take(Hit {
                        s,
                        rgb: shade(marker_rgb, &Vector3::z(), 0.6),
                    });
                }
            }
            // Legs: thin horizontal dark bars along the diagonals, just below the centre.
            let zl = c.z - 0.02;
            if d.z.abs() > 1e-12 {
                let s = (zl - o.z) / d.z;
                let p = o + d * s;
                let rel = Vector2::new(p.x - c.x, p.y - c.y);
                for k in 0..4 {
                    let a = yaw_rad + std::f64::consts::FRAC_PI_4 * (2 * k + 1) as f64;
                    let axis = Vector2::new(a.cos(), a.sin());
                    let along = rel.dot(&axis);
                    let across = (rel - axis * along).norm();
                    if s > 0.0
                        && along > 0.5 * shell_radius_m
                        && along < 1.35 * shell_radius_m
                        && across < 0.006
                    {
                        take(Hit {
                            s,
                            rgb: [45.0, 45.0, 50.0],
                        });
                    }
                }
            }
            best
        }
    }
}

fn floor_rgb(p: &Vector3<f64>, style: &SceneStyle) -> [f64; 3] {
    let fx = (p.x / style.tile_m).rem_euclid(1.0) * style.tile_m;
    let fy = (p.y / style.tile_m).rem_euclid(1.0) * style.tile_m;
    let g = style.grout_m;
    let grout = fx < g || fy < g;
    let base = if grout {
        [40.0, 50.0, 60.0]
    } else {
        [150.0, 200.0, 225.0]
    };
    // Caustic-like shimmer: a soft interference of two slanted waves.
    let k = 1.0 + 0.12 * ((p.x * 9.0 + p.y * 4.0).sin() * (p.y * 11.0 - p.x * 3.0).sin());
    [base[0] * k, base[1] * k, base[2] * k]
}

fn through_water(rgb: [f64; 3], o: &Vector3<f64>, d: &Vector3<f64>, s: f64) -> [f64; 3] {
    // Path length below the surface z = 0 (camera above it).
    let p = o + d * s;
    let path = if p.z < 0.0 && d.z < 0.0 {
        (-p.z / -d.z).min(s)
    } else {
        0.0
    };
    let mut out = [0.0; 3];
    for c in 0..3 {
        let t = (-ATTENUATION_PER_M[c] * path).exp();
        out[c] = rgb[c] * t + WATER_RGB[c] * (1.0 - t);
    }
    out
}

fn trace(
    camera: &CameraModel,
    u: f64,
    v: f64,
    bodies: &[SceneBody],
    style: &SceneStyle,
) -> [f64; 3] {
    let (o, d) = ray(camera, u, v);
    let mut best: Option<Hit> = None;
    for b in bodies {
        if let Some(h) = hit_body(&o, &d, b) {
            if best.as_ref().is_none_or(|x| h.s < x.s) {
                best = Some(h);
            }
        }
    }
    let hit = best.unwrap_or_else(|| {
        let s = if d.z < -1e-12 {
            (style.floor_z_m - o.z) / d.z
        } else {
            1e3
        };
        Hit {
            s,
            rgb: floor_rgb(&(o + d * s), style),
        }
    });
    through_water(hit.rgb, &o, &d, hit.s)
}

/// Pixel bounding box (x0, y0, x1, y1), exclusive ends, of a ball of radius `r` about `c`.
fn bbox(camera: &CameraModel, c: &Vector3<f64>, r: f64) -> Option<(u32, u32, u32, u32)> {
    let mut lo = Vector2::new(f64::INFINITY, f64::INFINITY);
    let mut hi = Vector2::new(f64::NEG_INFINITY, f64::NEG_INFINITY);
    for k in 0..8 {
        let corner = Point3::new(
            c.x + if k & 1 == 0 { -r } else { r },
            c.y + if k & 2 == 0 { -r } else { r },
            c.z + if k & 4 == 0 { -r } else { r },
        );
        let px = camera.pixel_from_world(&corner.coords)?;
        lo = lo.inf(&px);
        hi = hi.sup(&px);
    }
    let w = camera.width_px as f64;
    let h = camera.height_px as f64;
    let x0 = (lo.x - 2.0).floor().clamp(0.0, w) as u32;
    let y0 = (lo.y - 2.0).floor().clamp(0.0, h) as u32;
    let x1 = (hi.x + 3.0).ceil().clamp(0.0, w) as u32;
    let y1 = (hi.y + 3.0).ceil().clamp(0.0, h) as u32;
    (x0 < x1 && y0 < y1).then_some((x0, y0, x1, y1))
}

fn body_extent_m(b: &SceneBody) -> f64 {
    match b.kind {
        SceneBodyKind::Ball { radius_m, .. } => radius_m,
        SceneBodyKind::Robot { shell_radius_m, .. } => 1.4 * shell_radius_m,
    }
}

/// Draw frame number `frame` of `bodies` seen by `camera`.
pub fn draw_frame(
    camera: &CameraModel,
    bodies: &[SceneBody],
    style: &SceneStyle,
    frame: u64,
) -> RgbImage {
    let (w, h) = (camera.width_px, camera.height_px);
    let mut acc = vec![[0.0f64; 3]; (w * h) as usize];
    for y in 0..h {
        for x in 0..w {
            acc[(y * w + x) as usize] = trace(camera, x as f64 + 0.5, y as f64 + 0.5, &[], style);
        }
    }
    // Bodies: 2×2 supersampled in their boxes.
    for b in bodies {
        let Some((x0, y0, x1, y1)) = bbox(camera, &b.position_m, body_extent_m(b)) else {
            continue;
        };
        for y in y0..y1 {
            for x in x0..x1 {
                let mut sum = [0.0; 3];
                for (du, dv) in [(0.25, 0.25), (0.75, 0.25), (0.25, 0.75), (0.75, 0.75)] {
                    let c = trace(camera, x as f64 + du, y as f64 + dv, bodies, style);
                    for k in 0..3 {
                        sum[k] += c[k] / 4.0;
                    }
                }
                acc[(y * w + x) as usize] = sum;
            }
        }
    }
    if style.blur {
        acc = blur121(&acc, w as usize, h as usize);
    }
    let mut rng =
        ChaCha8Rng::seed_from_u64(style.seed ^ frame.wrapping_mul(crate::math::GOLDEN_GAMMA));
    let mut img = RgbImage::new(w, h);
    for (i, p) in img.pixels_mut().enumerate() {
        let c = acc[i];
        let mut out = [0u8; 3];
        for k in 0..3 {
            // Irwin–Hall: the sum of four uniform bytes is nearly normal (σ ≈ 147.8).
            let bits = rng.next_u32();
            let sum = (bits & 0xff) + ((bits >> 8) & 0xff) + ((bits >> 16) & 0xff) + (bits >> 24);
            let n = (sum as f64 - 510.0) / 147.8;
            out[k] = (c[k] + n * style.noise_sigma).round().clamp(0.0, 255.0) as u8;
        }
        *p = Rgb(out);
    }
    img
}

fn blur121(src: &[[f64; 3]], w: usize, h: usize) -> Vec<[f64; 3]> {
    let mut tmp = src.to_vec();
    for y in 0..h {
        for x in 1..w.saturating_sub(1) {
            let i = y * w + x;
            for k in 0..3 {
                tmp[i][k] = 0.25 * src[i - 1][k] + 0.5 * src[i][k] + 0.25 * src[i + 1][k];
            }
        }
    }
    let mut out = tmp.clone();
    for y in 1..h.saturating_sub(1) {
        for x in 0..w {
            let i = y * w + x;
            for k in 0..3 {
                out[i][k] = 0.25 * tmp[i - w][k] + 0.5 * tmp[i][k] + 0.25 * tmp[i + w][k];
            }
        }
    }
    out
}
