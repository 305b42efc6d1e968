//! The vision tracker at 1024² (the default camera: 4 m up, 60° field of view, a 3.3 × 2.2 m
//! pool): two robots and one obstacle, on frames drawn by the CPU caster beforehand.
//!
//! `cargo bench --bench vision` prints a p50/p99 table of `Tracker::detect` per frame for
//! tracked bodies (windows around the predictions) and for lost ones (coarse full-frame scan),
//! (wall clock, and CPU time per frame: on a shared machine the wall clock is not meaningful),
//! then criterion's own estimates. `-- --quick` shortens criterion; `-- --table-only` stops
//! after the table.

use std::hint::black_box;
use std::time::Instant;

use criterion::Criterion;
use nalgebra::{Vector2, Vector3};
use shoal::scenario::{CameraConfig, PoolBounds, TrackerConfig};
use shoal::sensing::synthetic::{draw_frame, SceneBody, SceneBodyKind, SceneStyle};
use shoal::sensing::{Appearance, CameraModel, Target, Tracker};

mod common;
use common::cpu_s;

struct Frame {
    image: image::RgbImage,
    bodies: Vec<(Appearance, Vector3<f64>, f64)>,
}

fn frames(camera: &CameraModel, n: usize) -> Vec<Frame> {
    (0..n)
        .map(|k| {
            let t = k as f64 * 0.1;
            let a = Vector3::new(0.6 + 0.18 * t, 0.6 + 0.02 * t, -0.4);
            let b = Vector3::new(0.6 + 0.14 * t, 1.6 - 0.03 * t, -0.6);
            let o = Vector3::new(2.8 - 0.1 * t, 1.9 - 0.09 * t, -0.5);
            let robot = |rgb| SceneBodyKind::Robot {
                marker_rgb: rgb,
                shell_radius_m: 0.15,
                marker_radius_m: 0.05,
                marker_height_m: 0.15,
                yaw_rad: 0.0,
            };
            let scene = [
                SceneBody {
                    position_m: a,
                    kind: robot([255, 220, 0]),
                },
                SceneBody {
                    position_m: b,
                    kind: robot([230, 30, 30]),
                },
                SceneBody {
                    position_m: o,
                    kind: SceneBodyKind::Ball {
                        radius_m: 0.1,
                        rgb: [30, 30, 35],
                    },
                },
            ];
            Frame {
                image: draw_frame(camera, &scene, &SceneStyle::default(), k as u64),
                bodies: vec![
                    (Appearance::Marker(0), a + Vector3::z() * 0.15, 0.05),
                    (Appearance::Marker(1), b + Vector3::z() * 0.15, 0.05),
                    (Appearance::Dark, o, 0.1),
                ],
            }
        })
        .collect()
}

fn targets(f: &Frame, lost: bool) -> Vec<Target> {
    f.bodies
        .iter()
        .map(|(app, p, r)| Target {
            appearance: *app,
            plane_z_m: p.z,
            radius_m: *r,
            // A prediction 1 cm off, searched within 3 cm (+ the tracker's margin).
            predicted_m: Vector2::new(p.x + 0.01, p.y),
            search_radius_m: 0.03,
            lost,
            outline_radius_m: *r,
            top_z_m: p.z,
        })
        .collect()
}

/// Passes over the frames in the table (enough CPU time for `/proc`'s 10 ms ticks).
const REPEATS: usize = 25;

fn table(tracker: &mut Tracker, camera: &CameraModel, frames: &[Frame]) {
    println!(
        "\nTracker::detect at 1024², 3 bodies ({} frames)",
        frames.len()
    );
    println!(
        "{:<10} {:>9} {:>9} {:>9} {:>13}",
        "mode", "p50 ms", "p99 ms", "max ms", "CPU ms/frame"
    );
    for (name, lost) in [("tracked", false), ("lost", true)] {
        let mut ms: Vec<f64> = Vec::new();
        let c0 = cpu_s();
        for _ in 0..REPEATS {
            for f in frames {
                let t = targets(f, lost);
                let start = Instant::now();
                black_box(tracker.detect(&f.image, camera, &t));
                ms.push(start.elapsed().as_secs_f64() * 1e3);
            }
        }
        let cpu_ms = (cpu_s() - c0) * 1e3 / ms.len() as f64;
        ms.sort_by(|a, b| a.total_cmp(b));
        let q = |p: f64| ms[((ms.len() - 1) as f64 * p).round() as usize];
        println!(
            "{:<10} {:>9.3} {:>9.3} {:>9.3} {:>13.3}",
            name,
            q(0.5),
            q(0.99),
            ms[ms.len() - 1],
            cpu_ms
        );
    }
    println!();
}

fn main() {
    let pool = PoolBounds {
        length_m: 3.3,
        width_m: 2.2,
        depth_m: 1.0,
    };
    let camera = CameraModel::nominal(&CameraConfig::default(), Some(&pool));
    let frames = frames(&camera, 40);
    let mut tracker = Tracker::new(&TrackerConfig::default());
    table(&mut tracker, &camera, &frames);
    if std::env::args().any(|a| a == "--table-only") {
        return;
    }

    let mut c = Criterion::default().configure_from_args();
    for (name, lost) in [("detect_tracked_1024", false), ("detect_lost_1024", true)] {
        let mut k = 0usize;
        c.bench_function(name, |b| {
            b.iter(|| {
                let f = &frames[k % frames.len()];
                k += 1;
                black_box(tracker.detect(&f.image, &camera, &targets(f, lost)))
            })
        });
    }
    c.final_summary();
}
