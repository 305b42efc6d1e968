//! The camera loop end to end on the wgpu renderer (software rasterizer in CI): the tracker on
//! rendered frames of the paper's pool run, the closed loop, frame datasets, determinism.

use std::path::PathBuf;

use shoal::frames::{label_bodies, LabelBody};
use shoal::scenario::{Override, SensingMode};
use shoal::sensing::{CameraSensing, ObservationStatus};
use shoal::{CameraModel, Model, Simulation};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn set(path: &str, value: &str) -> Override {
    Override {
        path: path.to_string(),
        value: value.to_string(),
    }
}

/// fig17 (the paper's two-robot pool run) with these overrides.
fn fig17(overrides: &[Override]) -> Model {
    Model::load_with(
        &root().join("scenarios/paper/fig17_pool_formation.toml"),
        overrides,
    )
    .unwrap_or_else(|e| panic!("{e}"))
}

/// A camera frame with the bodies it shows.
struct CapturedFrame {
    index: u64,
    t_s: f64,
    image: image::RgbImage,
    camera: CameraModel,
    bodies: Vec<LabelBody>,
}

/// Every frame of `model`'s camera until `until_s`, with ground truth.
fn frames_of(model: &Model, until_s: f64) -> Vec<CapturedFrame> {
    let mut sim = Simulation::new(model).unwrap_or_else(|e| panic!("{e}"));
    sim.film(1).unwrap_or_else(|e| panic!("{e}"));
    let mut frames = Vec::new();
    while !sim.finished() && sim.time_s() < until_s {
        sim.step().unwrap_or_else(|e| panic!("{e}"));
        for f in sim.frames() {
            frames.push(CapturedFrame {
                index: f.index,
                t_s: f.t_s,
                image: f.image.as_deref().cloned().expect("a filmed frame"),
                camera: f.camera,
                bodies: label_bodies(model, &f.robots, &f.obstacles),
            });
        }
    }
    frames
}

#[derive(Debug, Default)]
struct Score {
    sightings: u64,
    accepted: u64,
    sq_err_m2: f64,
    max_err_m: f64,
    switches: u64,
    /// Per body: (accepted, missed, rejected, outlier).
    per_body: Vec<[u64; 4]>,
}

/// Runs a fresh camera loop over `frames` and scores it against their ground truth.
fn track(model: &Model, frames: &[CapturedFrame]) -> Score {
    let mut sensing = CameraSensing::new(model);
    let robots = model.robots().len();
    let mut score = Score {
        per_body: vec![[0; 4]; robots + model.obstacles().len()],
        ..Score::default()
    };
    for f in frames {
        let z: Vec<f64> = f.bodies[..robots].iter().map(|b| b.position_m.z).collect();
        let report = sensing.observe_frame(f.t_s, &f.image, model.camera(), &z);
        for (k, obs) in report.robots.iter().chain(&report.obstacles).enumerate() {
            score.sightings += 1;
            let slot = match obs.status {
                ObservationStatus::Accepted | ObservationStatus::Restarted => 0,
                ObservationStatus::Missed => 1,
                ObservationStatus::Rejected(_) => 2,
                ObservationStatus::Outlier { .. } => 3,
            };
            score.per_body[k][slot] += 1;
            if slot != 0 && std::env::var("SHOAL_DEBUG_TRACK").is_ok() {
                let d_min = f
                    .bodies
                    .iter()
                    .enumerate()
                    .filter(|(n, _)| *n != k)
                    .map(|(_, b)| (b.position_m - f.bodies[k].position_m).xy().norm())
                    .fold(f64::INFINITY, f64::min);
                eprintln!(
                    "frame {} body {k}: {:?} fix {:?} truth {:?} nearest other {:.3} m",
                    f.index,
                    obs.status,
                    obs.fix_m.map(|p| p.xy()),
                    f.bodies[k].position_m.xy(),
                    d_min
                );
            }
            if let (0, Some(fix)) = (slot, obs.fix_m) {
                score.accepted += 1;
                let e = (fix - f.bodies[k].position_m).xy().norm();
                score.sq_err_m2 += e * e;
                score.max_err_m = score.max_err_m.max(e);
                let nearest = f
                    .bodies
                    .iter()
                    .enumerate()
                    .min_by(|a, b| {
                        (fix - a.1.position_m)
                            .xy()
                            .norm()
                            .total_cmp(&(fix - b.1.position_m).xy().norm())
                    })
                    .map(|(n, _)| n);
                if nearest != Some(k) {
                    score.switches += 1;
                }
            }
        }
    }
    score
}

/// [`track`] with `scenario` switched to camera mode; with its recall and RMSE, m.
fn track_in_camera_mode(model: &Model, frames: &[CapturedFrame]) -> (Score, f64, f64) {
    let tracked = model
        .edited(|s| s.sensing.mode = SensingMode::Camera)
        .unwrap();
    let s = track(&tracked, frames);
    let recall = s.accepted as f64 / s.sightings as f64;
    let rmse_m = (s.sq_err_m2 / s.accepted.max(1) as f64).sqrt();
    (s, recall, rmse_m)
}

#[test]
fn tracker_on_rendered_fig17_frames_meets_recall_accuracy_and_identity() {
    // The bodies fly the truth-driven run; the camera renders it at 1024² with the default
    // water effects; a separate camera-mode tracker and filters look at the frames.
    let scenario = fig17(&[
        set("sensing.camera.width_px", "1024"),
        set("sensing.camera.height_px", "1024"),
        set("sensing.camera.renderer", "\"wgpu\""),
    ]);
    let frames = frames_of(&scenario, 40.0);
    let (s, recall, rmse_m) = track_in_camera_mode(&scenario, &frames);
    println!(
        "{} frames: recall {:.4}, RMSE {:.2} mm, worst {:.2} mm, {} switches; per body [accepted, missed, rejected, outlier] {:?}",
        frames.len(),
        recall,
        rmse_m * 1e3,
        s.max_err_m * 1e3,
        s.switches,
        s.per_body
    );
    assert!(frames.len() >= 400, "{} frames", frames.len());
    assert!(recall >= 0.99, "recall {recall}");
    assert!(rmse_m <= 0.01, "RMSE {rmse_m} m");
    assert_eq!(s.switches, 0);
}

use crate::shoal;

/// `shoal frames` on fig17 at 320² into a fresh folder; returns it.
fn frames_cli(extra: &[&str]) -> (tempfile::TempDir, std::process::Output) {
    frames_cli_env(&[], extra)
}

/// [`frames_cli`] with these environment variables.
fn frames_cli_env(
    env: &[(&str, &str)],
    extra: &[&str],
) -> (tempfile::TempDir, std::process::Output) {
    let dir = tempfile::tempdir().unwrap();
    let out = shoal()
        .envs(env.iter().copied())
        .arg("frames")
        .arg(root().join("scenarios/paper/fig17_pool_formation.toml"))
        .arg("--out")
        .arg(dir.path())
        .args(["--set", "sensing.camera.width_px=320"])
        .args(["--set", "sensing.camera.height_px=320"])
        .args(extra)
        .output()
        .unwrap();
    (dir, out)
}

fn json(path: &std::path::Path) -> serde_json::Value {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// Regression, named after what broke: without a Vulkan driver wgpu falls to GL (llvmpipe), and
/// there the renderer did not build: GLSL has no texel fetch of a depth texture, and GL cannot
/// render the lens map's `Rg32Float` (the CPU computes it there). With lens distortion, GL's
/// frame matches Vulkan's (both software rasterizers) and the labels are the same bytes.
#[test]
fn gl_renders_a_lens_distorted_frame_like_vulkan() {
    let lens = [
        "--count",
        "1",
        "--set",
        "sensing.camera.renderer=\"wgpu\"",
        "--set",
        "sensing.camera.lens_k1=-0.12",
        "--set",
        "sensing.camera.lens_k2=0.02",
    ];
    let mut frames = Vec::new();
    for (backend, named) in [("gl", "(Gl, "), ("vulkan", "(Vulkan, ")] {
        let (dir, out) = frames_cli_env(&[("SHOAL_WGPU_BACKEND", backend)], &lens);
        assert!(
            out.status.success(),
            "{backend}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        // The run names the adapter it drew with.
        let said = String::from_utf8_lossy(&out.stdout);
        assert!(said.contains(named), "{backend}: {said}");
        let img = image::open(dir.path().join("images/000000.png"))
            .unwrap()
            .to_rgb8();
        let labels = std::fs::read_to_string(dir.path().join("labels/000000.txt")).unwrap();
        frames.push((img, labels));
    }
    let ((gl, gl_labels), (vk, vk_labels)) = (&frames[0], &frames[1]);
    assert_eq!(gl_labels, vk_labels);
    assert_eq!(gl.dimensions(), vk.dimensions());
    let diff: f64 = gl
        .as_raw()
        .iter()
        .zip(vk.as_raw())
        .map(|(a, b)| f64::from(a.abs_diff(*b)))
        .sum::<f64>()
        / gl.as_raw().len() as f64;
    println!("GL vs Vulkan: mean |difference| {diff:.3} of 255");
    assert!(diff < 2.0, "GL vs Vulkan: mean |difference| {diff:.3}");
}

#[test]
fn frames_command_writes_images_with_coco_yolo_and_ground_truth() {
    let (dir, out) = frames_cli(&["--count", "3", "--every", "5"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let d = dir.path();
    for stem in ["000000", "000005", "000010"] {
        let img = image::open(d.join(format!("images/{stem}.png")))
            .unwrap()
            .to_rgb8();
        assert_eq!(img.dimensions(), (320, 320));
        // YOLO: class, centre and size normalised, one line per visible body.
        let yolo = std::fs::read_to_string(d.join(format!("labels/{stem}.txt"))).unwrap();
        let rows: Vec<Vec<f64>> = yolo
            .lines()
            .map(|l| l.split_whitespace().map(|x| x.parse().unwrap()).collect())
            .collect();
        assert_eq!(rows.len(), 3, "{yolo}");
        assert_eq!(
            rows.iter().map(|r| r[0] as u32).collect::<Vec<_>>(),
            [0, 0, 1]
        );
        for r in &rows {
            assert!(r[1..].iter().all(|x| (0.0..=1.0).contains(x)), "{r:?}");
        }
        // Ground truth: the camera and every body's pose.
        let gt = json(&d.join(format!("gt/{stem}.json")));
        assert_eq!(gt["camera"]["width_px"], 320);
        assert_eq!(gt["bodies"].as_array().map(Vec::len), Some(3), "{gt}");
        // The labels agree with the picture: each robot's centre pixel shows its marker.
        let palette = shoal::scenario::MARKER_PALETTE_RGB;
        for (k, r) in rows.iter().take(2).enumerate() {
            let (x, y) = ((r[1] * 320.0) as u32, (r[2] * 320.0) as u32);
            let p = img.get_pixel(x, y).0;
            let d2: i32 = (0..3)
                .map(|c| (i32::from(p[c]) - i32::from(palette[k][c])).pow(2))
                .sum();
            assert!(d2 < 90 * 90, "{stem} robot {k}: pixel {p:?} at ({x}, {y})");
            // The box holds the whole robot as drawn (shell and jet pods): its grey, unsaturated
            // pixels are inside; a band 2–5 px outside holds only the odd grey pixel of the
            // floor (a box 2 px too small would leave a whole ring of shell out there).
            let (bx0, by0) = ((r[1] - r[3] / 2.0) * 320.0, (r[2] - r[4] / 2.0) * 320.0);
            let (bx1, by1) = ((r[1] + r[3] / 2.0) * 320.0, (r[2] + r[4] / 2.0) * 320.0);
            let greyish = |p: [u8; 3]| {
                let (mx, mn) = (p.iter().max().unwrap(), p.iter().min().unwrap());
                f64::from(mx - mn) < 0.12 * f64::from(*mx)
            };
            let (mut inside, mut outside) = (0, 0);
            for y in (by0 - 5.0).max(0.0) as u32..((by1 + 5.0) as u32).min(320) {
                for x in (bx0 - 5.0).max(0.0) as u32..((bx1 + 5.0) as u32).min(320) {
                    let (fx, fy) = (f64::from(x) + 0.5, f64::from(y) + 0.5);
                    let gap = (bx0 - fx).max(fx - bx1).max(by0 - fy).max(fy - by1);
                    if greyish(img.get_pixel(x, y).0) {
                        if gap <= 0.0 {
                            inside += 1;
                        } else if gap >= 2.0 {
                            outside += 1;
                        }
                    }
                }
            }
            assert!(
                inside > 50,
                "{stem} robot {k}: {inside} grey pixels in its box"
            );
            assert!(
                outside * 8 < inside,
                "{stem} robot {k}: {outside} grey pixels outside its box, {inside} inside"
            );
        }
    }
    let coco = json(&d.join("coco.json"));
    assert_eq!(coco["images"].as_array().map(Vec::len), Some(3));
    let anns = coco["annotations"].as_array().unwrap();
    assert_eq!(anns.len(), 9);
    for a in anns {
        for key in ["bbox", "category_id", "track_id", "image_id"] {
            assert!(!a[key].is_null(), "annotation lacks {key}: {a}");
        }
    }
    let cats: Vec<&str> = coco["categories"]
        .as_array()
        .unwrap()
        .iter()
        .filter_map(|c| c["name"].as_str())
        .collect();
    assert_eq!(cats, ["robot", "obstacle"]);
}

#[test]
fn the_same_seed_gives_byte_identical_frame_datasets() {
    let (a, out_a) = frames_cli(&["--count", "4", "--every", "3"]);
    let (b, out_b) = frames_cli(&["--count", "4", "--every", "3"]);
    assert!(out_a.status.success() && out_b.status.success());
    let mut files = Vec::new();
    for sub in ["images", "labels", "gt"] {
        for e in std::fs::read_dir(a.path().join(sub)).unwrap() {
            files.push(PathBuf::from(sub).join(e.unwrap().file_name()));
        }
    }
    files.push(PathBuf::from("coco.json"));
    files.sort();
    assert_eq!(files.len(), 13);
    for f in &files {
        let (x, y) = (
            std::fs::read(a.path().join(f)).unwrap(),
            std::fs::read(b.path().join(f)).unwrap(),
        );
        assert!(x == y, "{} differs between two runs", f.display());
    }
    // Another seed draws other noise.
    let (c, _) = frames_cli(&["--count", "1", "--seed", "99"]);
    assert_ne!(
        std::fs::read(a.path().join("images/000000.png")).unwrap(),
        std::fs::read(c.path().join("images/000000.png")).unwrap()
    );
}

#[test]
fn run_frames_every_saves_frames_beside_the_run() {
    let dir = tempfile::tempdir().unwrap();
    crate::run_ok(
        shoal()
            .arg("run")
            .arg(root().join("scenarios/paper/fig17_pool_formation.toml"))
            .arg("--out")
            .arg(dir.path())
            .args([
                "--no-plots",
                "--frames-every",
                "10",
                "--set",
                "duration_s=2",
            ])
            .args([
                "--set",
                "sensing.camera.width_px=256",
                "--set",
                "sensing.camera.height_px=256",
            ]),
    );
    // 21 frames at 10 Hz over 2 s (both ends): every 10th is 0, 10 and 20.
    let coco = json(&dir.path().join("frames/coco.json"));
    assert_eq!(coco["images"].as_array().map(Vec::len), Some(3));
    let summary = json(&dir.path().join("summary.json"));
    assert_eq!(summary["frames_written"], 3);
    assert!(summary["camera_renderer"]
        .as_str()
        .is_some_and(|r| r.starts_with("wgpu")));
    // Truth sensing: the camera only films, so there is no tracker report.
    assert!(summary["tracker"].is_null());
}

#[test]
fn no_adapter_is_a_clear_error_with_wgpu_and_a_fallback_with_auto() {
    // No Metal on Linux: the backend override leaves no adapter.
    let metal = [("SHOAL_WGPU_BACKEND", "metal")];
    let (_dir, out) = frames_cli_env(
        &metal,
        &["--count", "1", "--set", "sensing.camera.renderer=\"wgpu\""],
    );
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(stderr.contains("no GPU adapter"), "{stderr}");
    assert!(
        stderr.contains("apt-get install mesa-vulkan-drivers"),
        "{stderr}"
    );
    assert!(!stderr.contains("panicked"), "{stderr}");

    let (dir, out) = frames_cli_env(&metal, &["--count", "1"]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    assert!(stderr.contains("CPU ray caster"), "{stderr}");
    assert!(String::from_utf8_lossy(&out.stdout).contains("raycast"));
    assert!(dir.path().join("images/000000.png").is_file());
}

#[test]
fn with_lens_distortion_labels_and_tracker_follow_the_lens() {
    // Barrel distortion moves the pool's corners by ~15 px at 512²: labels and fixes that
    // ignored it would be off by centimetres near the edges.
    let scenario = fig17(&[
        set("sensing.camera.width_px", "512"),
        set("sensing.camera.height_px", "512"),
        set("sensing.camera.renderer", "\"wgpu\""),
        set("sensing.camera.lens_k1", "-0.12"),
        set("sensing.camera.lens_k2", "0.02"),
    ]);
    let frames = frames_of(&scenario, 12.0);
    // Labels: each robot's centre pixel shows its marker on the distorted image.
    let palette = shoal::scenario::MARKER_PALETTE_RGB;
    for f in frames.iter().step_by(20) {
        let labels = shoal::frames::labels_for(&f.camera, &f.bodies);
        for (k, l) in labels.iter().take(2).enumerate() {
            let p = f
                .image
                .get_pixel(l.centre_px[0] as u32, l.centre_px[1] as u32)
                .0;
            let d2: i32 = (0..3)
                .map(|c| (i32::from(p[c]) - i32::from(palette[k][c])).pow(2))
                .sum();
            assert!(d2 < 90 * 90, "frame {} robot {k}: {p:?}", f.index);
        }
    }
    let (s, recall, rmse_m) = track_in_camera_mode(&scenario, &frames);
    println!(
        "lens: recall {recall:.4}, RMSE {:.2} mm, {:?}",
        rmse_m * 1e3,
        s.per_body
    );
    assert!(recall >= 0.98, "recall {recall}");
    assert!(rmse_m <= 0.01, "RMSE {rmse_m} m");
    assert_eq!(s.switches, 0);
}

/// Issue 16: a run whose camera did not see a robot printed only a low recall. The summary and
/// the terminal now say which body was outside the view, for how long and from when, and the
/// recall per body.
#[test]
fn a_body_outside_the_camera_view_is_named_with_its_time_and_recall() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("run");
    let file =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/pool_formation.toml");
    let run = crate::run_ok(
        crate::shoal()
            .args(["run", "--no-plots", "--set", "duration_s=1"])
            // The camera over the far end of the pool: the robots start outside its view.
            .args(["--set", "sensing.camera.position_xy_m=[3.0, 1.2]", "--out"])
            .arg(&out)
            .arg(&file),
    );
    let stdout = String::from_utf8_lossy(&run.stdout);
    let s: shoal::Summary =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    let by_id = |id: &str| s.tracker_bodies.iter().find(|b| b.id == id).unwrap();
    let (robot, obstacle) = (by_id("robot-1"), by_id("obstacle-1"));
    let frames = s.tracker.unwrap().frames;
    assert_eq!(robot.frames_out_of_view, frames);
    approx::assert_relative_eq!(robot.out_of_view_s, frames as f64 / 10.0);
    assert_eq!(robot.recall, 0.0);
    assert_eq!(obstacle.frames_out_of_view, 0);
    assert!(obstacle.recall > 0.9);
    assert!(
        stdout.contains("warning: robot-1 was outside the camera's view for"),
        "{stdout}"
    );
    assert!(!stdout.contains("obstacle-1 was outside"), "{stdout}");

    // The main job's camera sees everything: no body is reported out of view.
    let out = tmp.path().join("seen");
    crate::run_ok(
        crate::shoal()
            .args([
                "run",
                "--quiet",
                "--no-plots",
                "--set",
                "duration_s=1",
                "--out",
            ])
            .arg(&out)
            .arg(&file),
    );
    let s: shoal::Summary =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(s.tracker_bodies.len(), 3);
    assert!(s.tracker_bodies.iter().all(|b| b.frames_out_of_view == 0));
}
