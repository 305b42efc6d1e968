//! The UAV camera's renderer (SPEC §7): shaders validate, geometry is exact, effects keep the
//! markers, frames are deterministic, and one fixed scene matches its golden image.
//!
//! These tests need an adapter; on a machine without a GPU that is Mesa's lavapipe
//! (`apt-get install mesa-vulkan-drivers libvulkan1`) or llvmpipe through EGL. No adapter is a
//! failure, not a skip. `SHOAL_BLESS=1` rewrites the golden image.

use std::path::{Path, PathBuf};

use nalgebra::{Vector2, Vector3};
use shoal::scenario::{CameraConfig, PoolBounds};
use shoal::sensing::render::{
    clip_from_world, distort_pixel, marker_rgb, BodyKind, Renderer, Scene, SceneBody, OBSTACLE_RGB,
};
use shoal::sensing::CameraModel;

const POOL: PoolBounds = PoolBounds {
    length_m: 3.3,
    width_m: 2.2,
    depth_m: 1.0,
};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// The marker of the test robots: the cap of the dome within 35° of the top.
const MARKER_HALF_ANGLE_DEG: f64 = 35.0;

fn renderer(config: &CameraConfig, seed: u64) -> Renderer {
    Renderer::new(config, seed).unwrap_or_else(|e| panic!("no renderer: {e}"))
}

/// `body` alone in the pool at t = 0, frame 0.
fn render_one(r: &mut Renderer, body: &SceneBody, camera: &CameraModel) -> image::RgbImage {
    r.render(
        &Scene {
            pool: Some(POOL),
            bodies: std::slice::from_ref(body),
            t_s: 0.0,
            frame_index: 0,
        },
        camera,
    )
    .unwrap_or_else(|e| panic!("{e}"))
}

fn robot(index: usize, x: f64, y: f64, z: f64, yaw: f64) -> SceneBody {
    SceneBody {
        kind: BodyKind::Robot,
        position_m: Vector3::new(x, y, z),
        yaw_rad: yaw,
        radius_m: 0.15,
        height_m: None,
        marker_rgb: marker_rgb(index),
        marker_radius_m: 0.15 * MARKER_HALF_ANGLE_DEG.to_radians().sin(),
    }
}

fn obstacle(x: f64, y: f64, z: f64, radius: f64, height: Option<f64>) -> SceneBody {
    SceneBody {
        kind: BodyKind::Obstacle,
        position_m: Vector3::new(x, y, z),
        yaw_rad: 0.0,
        radius_m: radius,
        height_m: height,
        marker_rgb: OBSTACLE_RGB,
        marker_radius_m: 0.0,
    }
}

/// The paper's Fig 17 pool run, mid-way: two robots (yellow, red), one obstacle, plus a
/// cylinder post.
fn pool_bodies() -> Vec<SceneBody> {
    vec![
        robot(0, 1.10, 1.62, -0.30, 0.1),
        robot(1, 1.20, 0.70, -0.55, -0.3),
        obstacle(1.75, 1.17, -0.40, 0.15, None),
        obstacle(2.60, 0.45, -0.50, 0.08, Some(0.6)),
    ]
}

/// The centre of a robot's painted marker disc (its rim circle's centre).
fn marker_centre(body: &SceneBody) -> Vector3<f64> {
    body.position_m
        + Vector3::new(
            0.0,
            0.0,
            (body.radius_m.powi(2) - body.marker_radius_m.powi(2)).sqrt(),
        )
}

/// Pixels (centres) within `window_px` of `around` whose colour passes `keep`.
fn pixels_where(
    img: &image::RgbImage,
    around: Vector2<f64>,
    window_px: f64,
    keep: impl Fn([u8; 3]) -> bool,
) -> Vec<Vector2<f64>> {
    let mut out = Vec::new();
    for (x, y, p) in img.enumerate_pixels() {
        let c = Vector2::new(f64::from(x) + 0.5, f64::from(y) + 0.5);
        if (c - around).norm() <= window_px && keep(p.0) {
            out.push(c);
        }
    }
    out
}

fn centroid(points: &[Vector2<f64>]) -> Vector2<f64> {
    points.iter().sum::<Vector2<f64>>() / points.len() as f64
}

/// A red marker under plain light: red well above green and blue.
fn is_red(p: [u8; 3]) -> bool {
    let [r, g, b] = p.map(i32::from);
    r > 110 && r > 2 * g + 20 && r > 2 * b + 20
}

/// A warm marker (yellow or red) in the cool pool: blue well below the brighter of red, green.
fn is_warm(p: [u8; 3]) -> bool {
    let [r, g, b] = p.map(i32::from);
    let top = r.max(g);
    top > 100 && 2 * b < top && r > b + 60
}

#[test]
fn every_shader_parses_and_validates_with_naga() {
    let mut seen = 0;
    for entry in std::fs::read_dir(root().join("shaders")).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().and_then(|e| e.to_str()) != Some("wgsl") {
            continue;
        }
        let source = std::fs::read_to_string(&path).unwrap();
        let module = naga::front::wgsl::parse_str(&source).unwrap_or_else(|e| {
            panic!(
                "{}",
                e.emit_to_string_with_path(&source, &path.display().to_string())
            )
        });
        naga::valid::Validator::new(
            naga::valid::ValidationFlags::all(),
            naga::valid::Capabilities::default(),
        )
        .validate(&module)
        .unwrap_or_else(|e| panic!("{}: {e:?}", path.display()));
        seen += 1;
    }
    assert!(seen >= 1, "no shaders found");
    let camera = std::fs::read_to_string(root().join("shaders/camera.wgsl")).unwrap();
    let module = naga::front::wgsl::parse_str(&camera).unwrap();
    let entry_points: Vec<&str> = module
        .entry_points
        .iter()
        .map(|e| e.name.as_str())
        .collect();
    for name in [
        "vs_scene",
        "fs_bake",
        "fs_static",
        "vs_water",
        "fs_water",
        "fs_scene",
        "vs_impostor",
        "fs_impostor",
        "vs_fullscreen",
        "fs_post",
    ] {
        assert!(entry_points.contains(&name), "camera.wgsl lacks {name}");
    }
}

#[test]
fn the_clip_matrix_agrees_with_pixel_from_world_in_f32() {
    // The matrix is the pinhole part (the vertex shader bends submerged points itself).
    let nominal = CameraModel {
        refractive_index: 1.0,
        ..CameraModel::nominal(&CameraConfig::default(), Some(&POOL))
    };
    let tilted = nominal.perturbed(
        Vector3::new(0.04, -0.03, 0.1),
        Vector3::new(0.02, -0.01, 0.3),
    );
    for cam in [nominal, tilted] {
        let m = clip_from_world(&cam).cast::<f32>();
        for i in 0..=10 {
            for j in 0..=10 {
                for z in [-1.0, -0.5, 0.0, 0.1] {
                    let p = Vector3::new(3.3 * f64::from(i) / 10.0, 2.2 * f64::from(j) / 10.0, z);
                    let want = cam.pixel_from_world(&p).unwrap();
                    let c = m * nalgebra::Vector4::new(p.x as f32, p.y as f32, p.z as f32, 1.0);
                    let got = Vector2::new(
                        f64::from((c.x / c.w + 1.0) / 2.0) * f64::from(cam.width_px),
                        f64::from((1.0 - c.y / c.w) / 2.0) * f64::from(cam.height_px),
                    );
                    assert!((got - want).norm() < 0.05, "{p}: {got} vs {want}");
                }
            }
        }
    }
}

#[test]
fn a_marker_disc_covers_its_analytic_area() {
    // With straight rays and through the refracting surface.
    for n in [1.0, 1.333] {
        let config = CameraConfig {
            refractive_index: n,
            ..CameraConfig::default().without_effects()
        };
        let mut r = renderer(&config, 1);
        for (depth_m, radius_m) in [(-0.3, 0.15), (-0.8, 0.3)] {
            let mut body = robot(1, 1.65, 1.1, depth_m, 0.4);
            body.radius_m = radius_m;
            body.marker_radius_m = radius_m * MARKER_HALF_ANGLE_DEG.to_radians().sin();
            let camera = CameraModel::nominal(&config, Some(&POOL));
            let img = render_one(&mut r, &body, &camera);
            // The marker's rim is a horizontal circle of radius ρ at depth d: under a nadir camera
            // at height h it projects to a circle of radius f tan θ about the projection of its
            // centre, where the bent ray reaches it: h tan θ + d tan θ_w = ρ, sin θ = n sin θ_w.
            let centre = marker_centre(&body);
            let (rho, h, d, n) = (
                body.marker_radius_m,
                config.altitude_m,
                -centre.z,
                config.refractive_index,
            );
            let reach = |t: f64| h * t.tan() + d * (t.sin() / n).asin().tan() - rho;
            let (mut lo, mut hi) = (0.0, 1.0);
            for _ in 0..100 {
                let mid = 0.5 * (lo + hi);
                if reach(mid) > 0.0 {
                    hi = mid;
                } else {
                    lo = mid;
                }
            }
            let radius_px = camera.focal_px * lo.tan();
            let want = std::f64::consts::PI * radius_px * radius_px;
            let at = camera.pixel_from_world(&centre).unwrap();
            let got = pixels_where(&img, at, 2.0 * radius_px, is_red).len() as f64;
            // Straight rays: within 1 %. Bent rays: the vertex shader bends each vertex exactly
            // but the rasterizer interpolates between them; measured −1.0 % (−0.4 % straight).
            let tolerance = if n == 1.0 { 0.01 } else { 0.015 };
            assert!(
                (got / want - 1.0).abs() < tolerance,
                "n {n} depth {depth_m}: {got} px against {want:.1} px (radius {radius_px:.2} px)"
            );
        }
    }
}

#[test]
fn markers_appear_where_the_camera_model_projects_them() {
    let config = CameraConfig {
        width_px: 640,
        height_px: 480,
        ..CameraConfig::default()
    }
    .without_effects();
    let mut r = renderer(&config, 2);
    let nominal = CameraModel::nominal(&config, Some(&POOL));
    let tilted = nominal.perturbed(
        Vector3::new(0.05, -0.04, 0.1),
        Vector3::new(0.03, -0.02, 0.4),
    );
    for camera in [nominal, tilted] {
        for (x, y, z) in [
            (0.5, 0.5, -0.2),
            (2.8, 1.8, -0.7),
            (1.65, 1.1, -0.4),
            (2.9, 0.4, -0.3),
        ] {
            let body = robot(1, x, y, z, 1.0);
            let img = render_one(&mut r, &body, &camera);
            let want = camera.pixel_from_world(&marker_centre(&body)).unwrap();
            let found = pixels_where(&img, want, 40.0, is_red);
            assert!(
                found.len() > 50,
                "marker at ({x}, {y}) seen in {} px",
                found.len()
            );
            let got = centroid(&found);
            assert!(
                (got - want).norm() < 0.5,
                "({x}, {y}, {z}): centroid {got} vs model {want}"
            );
        }
    }
}

#[test]
fn lens_distortion_moves_markers_where_distort_pixel_says() {
    let config = CameraConfig {
        width_px: 640,
        height_px: 480,
        ..CameraConfig::default()
    }
    .without_effects();
    let (k1, k2) = (-0.3, 0.05);
    let distorted = CameraConfig {
        lens_k1: k1,
        lens_k2: k2,
        ..config.clone()
    };
    let mut r = renderer(&distorted, 3);
    let camera = CameraModel::nominal(&config, Some(&POOL));
    let body = robot(1, 3.1, 2.05, -0.2, 0.0);
    let img = render_one(&mut r, &body, &camera);
    let pinhole = camera.pixel_from_world(&marker_centre(&body)).unwrap();
    let want = distort_pixel(&camera, k1, k2, &pinhole);
    assert!(
        (want - pinhole).norm() > 8.0,
        "the lens should move this corner marker"
    );
    let got = centroid(&pixels_where(&img, want, 40.0, is_red));
    assert!(
        (got - want).norm() < 1.0,
        "centroid {got} vs distorted {want} (pinhole {pinhole})"
    );
}

#[test]
fn water_effects_leave_the_markers_detectable() {
    let config = CameraConfig {
        width_px: 512,
        height_px: 512,
        jitter_position_m: 0.02,
        jitter_angle_deg: 0.5,
        ..CameraConfig::default()
    };
    let mut r = renderer(&config, 4);
    let bodies = pool_bodies();
    let nominal = CameraModel::nominal(&config, Some(&POOL));
    for frame in [0u64, 5, 17] {
        let camera = r.camera_for_frame(&nominal, frame);
        let img = r
            .render(
                &Scene {
                    pool: Some(POOL),
                    bodies: &bodies,
                    t_s: frame as f64 / config.rate_hz,
                    frame_index: frame,
                },
                &camera,
            )
            .unwrap();
        for body in bodies.iter().filter(|b| b.kind == BodyKind::Robot) {
            let centre = marker_centre(body);
            let want = camera.pixel_from_world(&centre).unwrap();
            let radius_px = camera.focal_px * body.marker_radius_m
                / (camera.world_from_camera.translation.z - centre.z);
            let found = pixels_where(&img, want, 2.0 * radius_px, is_warm);
            let area = std::f64::consts::PI * radius_px * radius_px;
            assert!(
                found.len() as f64 > 0.7 * area,
                "frame {frame}: marker {:?} kept {} of {area:.0} px",
                body.marker_rgb,
                found.len()
            );
            let got = centroid(&found);
            assert!(
                (got - want).norm() < 1.0,
                "frame {frame}: centroid {got} vs {want}"
            );
        }
        // Nothing else in the pool passes for a marker.
        let all = pixels_where(&img, Vector2::new(256.0, 256.0), 1e9, is_warm).len() as f64;
        let markers: f64 = bodies
            .iter()
            .filter(|b| b.kind == BodyKind::Robot)
            .map(|b| {
                let c = marker_centre(b);
                let rp = camera.focal_px * b.marker_radius_m
                    / (camera.world_from_camera.translation.z - c.z);
                std::f64::consts::PI * rp * rp
            })
            .sum();
        assert!(
            all < 1.2 * markers,
            "frame {frame}: {all} warm px for {markers:.0} px of markers"
        );
    }
}

#[test]
fn the_same_seed_gives_byte_identical_frames() {
    let config = CameraConfig {
        width_px: 256,
        height_px: 192,
        jitter_position_m: 0.02,
        jitter_angle_deg: 0.5,
        ..CameraConfig::default()
    };
    let bodies = pool_bodies();
    let frames = |seed: u64| -> Vec<image::RgbImage> {
        let mut r = renderer(&config, seed);
        let nominal = CameraModel::nominal(&config, Some(&POOL));
        (0..3u64)
            .map(|f| {
                let camera = r.camera_for_frame(&nominal, f);
                let scene = Scene {
                    pool: Some(POOL),
                    bodies: &bodies,
                    t_s: 0.1 * f as f64,
                    frame_index: f,
                };
                r.render(&scene, &camera).unwrap()
            })
            .collect()
    };
    let (a, b, c) = (frames(11), frames(11), frames(12));
    for (f, (x, y)) in a.iter().zip(&b).enumerate() {
        assert!(
            x.as_raw() == y.as_raw(),
            "frame {f} differs between two runs of seed 11"
        );
    }
    assert!(
        a[0].as_raw() != a[1].as_raw(),
        "consecutive frames should differ (noise, caustics)"
    );
    assert!(
        a[0].as_raw() != c[0].as_raw(),
        "another seed should give other noise"
    );
}

#[test]
fn open_water_renders_the_bodies_against_the_deep() {
    let config = CameraConfig {
        width_px: 256,
        height_px: 256,
        ..CameraConfig::default()
    };
    let mut r = renderer(&config, 5);
    let bodies = [robot(0, 0.3, -0.2, -1.0, 0.0)];
    let camera = CameraModel::nominal(&config, None);
    let img = r
        .render(
            &Scene {
                pool: None,
                bodies: &bodies,
                t_s: 0.0,
                frame_index: 0,
            },
            &camera,
        )
        .unwrap();
    // A corner pixel sees only deep water: close to the water's veiling colour (blue-green).
    let p = img.get_pixel(4, 4).0.map(i32::from);
    assert!(
        p[2] > p[0] + 40 && p[1] > p[0] + 30,
        "deep water looks {p:?}"
    );
    let want = camera.pixel_from_world(&marker_centre(&bodies[0])).unwrap();
    assert!(
        !pixels_where(&img, want, 10.0, is_warm).is_empty(),
        "the robot's marker is lost"
    );
}

/// Mean absolute error per channel, 0…255.
fn mean_abs_error(a: &image::RgbImage, b: &image::RgbImage) -> [f64; 3] {
    let mut sum = [0.0; 3];
    for (p, q) in a.pixels().zip(b.pixels()) {
        for c in 0..3 {
            sum[c] += (f64::from(p[c]) - f64::from(q[c])).abs();
        }
    }
    sum.map(|s| s / f64::from(a.width() * a.height()))
}

#[test]
fn a_fixed_pool_scene_matches_its_golden_image() {
    let golden: &Path = &root().join("tests/golden/pool_scene.png");
    let config = CameraConfig {
        width_px: 320,
        height_px: 240,
        ..CameraConfig::default()
    };
    let mut r = renderer(&config, 42);
    let bodies = pool_bodies();
    let camera = CameraModel::nominal(&config, Some(&POOL));
    let img = r
        .render(
            &Scene {
                pool: Some(POOL),
                bodies: &bodies,
                t_s: 0.7,
                frame_index: 7,
            },
            &camera,
        )
        .unwrap();
    if std::env::var("SHOAL_BLESS").is_ok_and(|v| v == "1") {
        img.save(golden).unwrap();
        eprintln!("blessed {} on {}", golden.display(), r.adapter_info());
        return;
    }
    let want = image::open(golden)
        .unwrap_or_else(|e| panic!("{}: {e} (SHOAL_BLESS=1 writes it)", golden.display()))
        .to_rgb8();
    assert_eq!(want.dimensions(), img.dimensions());
    let mae = mean_abs_error(&img, &want);
    eprintln!(
        "golden image: mean abs error {mae:?} on {}",
        r.adapter_info()
    );
    // Adapters differ in rounding and texture filtering, not in the picture.
    assert!(
        mae.iter().all(|&e| e < 2.0),
        "mean abs error per channel {mae:?} on {} (SHOAL_BLESS=1 to accept)",
        r.adapter_info()
    );
}
