//! The UAV camera: render + readback of a typical pool scene (the paper's Fig 17 run: two
//! robots and an obstacle, plus a post) at 512² and 1024², with the default water and sensor
//! effects, and at 1024² with every effect off and with lens distortion on.
//!
//! `cargo bench --bench render` prints the adapter and a frames/s table (wall clock, and the
//! process's CPU time per frame, which is what a software rasterizer costs), then criterion's
//! estimates (throughput in frames/s). `-- --table-only` stops after the table.

use std::hint::black_box;
use std::time::Instant;

use criterion::{Criterion, Throughput};
use nalgebra::Vector3;
use shoal::scenario::{CameraConfig, PoolBounds};
use shoal::sensing::render::{marker_rgb, BodyKind, Renderer, Scene, SceneBody, OBSTACLE_RGB};
use shoal::sensing::CameraModel;

mod common;
use common::cpu_s;

const POOL: PoolBounds = PoolBounds {
    length_m: 3.3,
    width_m: 2.2,
    depth_m: 1.0,
};

fn bodies() -> Vec<SceneBody> {
    let body = |kind, x, y, z, r, height_m, rgb| SceneBody {
        kind,
        position_m: Vector3::new(x, y, z),
        yaw_rad: 0.2,
        radius_m: r,
        height_m,
        marker_rgb: rgb,
        marker_radius_m: 0.086,
    };
    vec![
        body(
            BodyKind::Robot,
            1.10,
            1.62,
            -0.30,
            0.15,
            None,
            marker_rgb(0),
        ),
        body(
            BodyKind::Robot,
            1.20,
            0.70,
            -0.55,
            0.15,
            None,
            marker_rgb(1),
        ),
        body(
            BodyKind::Obstacle,
            1.75,
            1.17,
            -0.40,
            0.15,
            None,
            OBSTACLE_RGB,
        ),
        body(
            BodyKind::Obstacle,
            2.60,
            0.45,
            -0.50,
            0.08,
            Some(0.6),
            OBSTACLE_RGB,
        ),
    ]
}

struct Case {
    name: &'static str,
    config: CameraConfig,
}

fn cases() -> Vec<Case> {
    let sized = |px: u32| CameraConfig {
        width_px: px,
        height_px: px,
        ..CameraConfig::default()
    };
    vec![
        Case {
            name: "pool_512",
            config: sized(512),
        },
        Case {
            name: "pool_1024",
            config: sized(1024),
        },
        Case {
            name: "pool_1024_effects_off",
            config: sized(1024).without_effects(),
        },
        Case {
            name: "pool_1024_lens",
            config: CameraConfig {
                lens_k1: -0.12,
                lens_k2: 0.02,
                ..sized(1024)
            },
        },
    ]
}

fn frame(r: &mut Renderer, nominal: &CameraModel, bodies: &[SceneBody], i: u64) -> image::RgbImage {
    let camera = r.camera_for_frame(nominal, i);
    let scene = Scene {
        pool: Some(POOL),
        bodies,
        t_s: i as f64 * 0.1,
        frame_index: i,
    };
    match r.render(&scene, &camera) {
        Ok(img) => img,
        Err(e) => panic!("render failed: {e}"),
    }
}

fn main() {
    let bodies = bodies();
    let mut renderers = Vec::new();
    for case in cases() {
        let started = Instant::now();
        let r = match Renderer::new(&case.config, 7) {
            Ok(r) => r,
            Err(e) => panic!("no renderer: {e}"),
        };
        if renderers.is_empty() {
            println!("adapter: {}", r.adapter_info());
        }
        println!(
            "{:<24} start-up incl. warm-up frame: {:.0} ms",
            case.name,
            started.elapsed().as_secs_f64() * 1e3
        );
        renderers.push((case, r));
    }

    println!(
        "\n{:<24} {:>10} {:>12} {:>14}",
        "case", "frames/s", "ms/frame", "CPU ms/frame"
    );
    for (case, r) in &mut renderers {
        let nominal = CameraModel::nominal(&case.config, Some(&POOL));
        let n = 40u64;
        let (t0, c0) = (Instant::now(), cpu_s());
        for i in 0..n {
            black_box(frame(r, &nominal, &bodies, i));
        }
        let wall = t0.elapsed().as_secs_f64() / n as f64;
        let cpu = (cpu_s() - c0) / n as f64;
        println!(
            "{:<24} {:>10.1} {:>12.2} {:>14.2}",
            case.name,
            1.0 / wall,
            wall * 1e3,
            cpu * 1e3
        );
    }
    if std::env::args().any(|a| a == "--table-only") {
        return;
    }

    let mut c = Criterion::default().configure_from_args();
    let mut g = c.benchmark_group("camera_render_readback");
    g.throughput(Throughput::Elements(1));
    for (case, r) in &mut renderers {
        let nominal = CameraModel::nominal(&case.config, Some(&POOL));
        let mut i = 0u64;
        g.bench_function(case.name, |b| {
            b.iter(|| {
                i += 1;
                black_box(frame(r, &nominal, &bodies, i))
            })
        });
    }
    g.finish();
    c.final_summary();
}
