//! Sensing: the Appendix A filter on synthetic tracks, the vision tracker on CPU-drawn frames
//! (recall, localisation error, identities through a crossing), `noisy` mode's statistics and
//! latency, and determinism.

use nalgebra::{Vector2, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use shoal::scenario::{load_scenario_str, FilterConfig, Scenario};
use shoal::sensing::synthetic::{draw_frame, SceneBody, SceneBodyKind, SceneStyle};
use shoal::sensing::{
    CameraSensing, Estimates, FilterParams, ObservationStatus, Sensing, TrackFilter, UpdateOutcome,
};
use shoal::Model;

/// `scenario`, compiled.
fn compile(scenario: &Scenario) -> Model {
    Model::from_scenario(scenario.clone(), "test.toml").unwrap_or_else(|e| panic!("{e}"))
}
use shoal::world::BodyState;

// ---------------------------------------------------------------------------------------------
// The Appendix A filter.

/// Noisy fixes of a constant-velocity track at 10 Hz.
fn cv_fixes(seed: u64, v: Vector2<f64>, sigma_m: f64, n: usize) -> Vec<(f64, Vector2<f64>)> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let p0 = Vector2::new(1.0, 0.8);
    (0..n)
        .map(|k| {
            let t = k as f64 * 0.1;
            let nx: f64 = StandardNormal.sample(&mut rng);
            let ny: f64 = StandardNormal.sample(&mut rng);
            (t, p0 + v * t + Vector2::new(nx, ny) * sigma_m)
        })
        .collect()
}

fn obstacle_filter(t_s: f64, at: Vector2<f64>) -> TrackFilter {
    TrackFilter::new(
        t_s,
        at,
        0.05,
        FilterParams::obstacle(&FilterConfig::default()),
    )
}

#[test]
fn kalman_velocity_converges_within_1_cm_per_s_after_2_s() {
    let mut worst: f64 = 0.0;
    for seed in 0..8u64 {
        for heading in [0.3f64, 1.9, -2.6, 3.1] {
            let speed = 0.06 + 0.02 * seed as f64; // the paper's 6…16 cm/s
            let v = Vector2::new(heading.cos(), heading.sin()) * speed;
            let fixes = cv_fixes(seed, v, 0.005, 80);
            let mut f = obstacle_filter(0.0, Vector2::new(1.0, 0.8));
            for (t, z) in &fixes {
                assert!(f.update_position(*t, *z).accepted(), "seed {seed} t {t}");
                if *t >= 2.0 - 1e-9 {
                    let e = (f.velocity_mps() - v).norm();
                    worst = worst.max(e);
                    assert!(
                        e < 0.01,
                        "seed {seed} heading {heading} t {t}: error {e} m/s"
                    );
                }
            }
        }
    }
    println!("worst velocity error after 2 s: {:.2} mm/s", worst * 1e3);
}

#[test]
fn missed_frames_are_predictions_and_do_not_break_the_track() {
    let v = Vector2::new(-0.1, 0.05);
    let fixes = cv_fixes(11, v, 0.005, 80);
    let mut f = obstacle_filter(0.0, Vector2::new(1.0, 0.8));
    for (k, (t, z)) in fixes.iter().enumerate() {
        if (30..40).contains(&k) {
            // A second of missed frames: the prediction stays on the line.
            let truth = Vector2::new(1.0, 0.8) + v * *t;
            assert!((f.position_at(*t) - truth).norm() < 0.01, "k {k}");
            continue;
        }
        assert!(f.update_position(*t, *z).accepted(), "k {k}");
    }
    assert!((f.velocity_mps() - v).norm() < 0.01);
}

#[test]
fn outliers_are_gated_out() {
    let v = Vector2::new(0.08, 0.0);
    let fixes = cv_fixes(12, v, 0.005, 60);
    let mut f = obstacle_filter(0.0, Vector2::new(1.0, 0.8));
    let mut rejected = 0;
    for (k, (t, z)) in fixes.iter().enumerate() {
        let z = if k % 10 == 5 && k > 20 {
            // A wrong blob 10 cm away.
            z + Vector2::new(0.0, 0.1)
        } else {
            *z
        };
        let before = f.position_at(*t);
        match f.update_position(*t, z) {
            UpdateOutcome::Rejected { nis } => {
                assert!(k % 10 == 5 && k > 20, "good fix {k} rejected (nis {nis})");
                assert!(nis > 13.8);
                // A rejected fix leaves the filter alone.
                assert_eq!(f.position_at(*t), before);
                rejected += 1;
            }
            UpdateOutcome::Accepted { .. } => assert!(!(k % 10 == 5 && k > 20), "outlier {k}"),
        }
    }
    assert_eq!(rejected, 4);
    assert!((f.velocity_mps() - v).norm() < 0.01);
}

// ---------------------------------------------------------------------------------------------
// The tracker on CPU-drawn frames.

/// Position and velocity at a time.
type Motion = Box<dyn Fn(f64) -> (Vector3<f64>, Vector3<f64>)>;

/// A moving body of the test: its looks and its motion.
struct Mover {
    robot: Option<[u8; 3]>,
    radius_m: f64,
    motion: Motion,
}

impl Mover {
    fn state(&self, t: f64) -> BodyState {
        let (p, v) = (self.motion)(t);
        BodyState {
            position_m: p,
            velocity_mps: v,
            yaw_rad: v.y.atan2(v.x),
            yaw_rate_radps: 0.0,
        }
    }

    fn scene(&self, t: f64) -> SceneBody {
        let s = self.state(t);
        SceneBody {
            position_m: s.position_m,
            kind: match self.robot {
                Some(rgb) => SceneBodyKind::Robot {
                    marker_rgb: rgb,
                    shell_radius_m: 0.15,
                    // What the tracker looks for: the painted marker of the scenario.
                    marker_radius_m: shoal::scenario::TrackerConfig::default().marker_radius_m,
                    marker_height_m: shoal::scenario::TrackerConfig::default().marker_height_m,
                    yaw_rad: s.yaw_rad,
                },
                None => SceneBodyKind::Ball {
                    radius_m: self.radius_m,
                    rgb: [30, 30, 35],
                },
            },
        }
    }
}

/// A robot starting at rest at `p0`, speeding up to `v` while weaving across it.
fn weaving(p0: [f64; 3], v: [f64; 2], weave_mps: f64, omega: f64) -> Mover {
    let p0 = Vector3::from(p0);
    let v = Vector2::from(v);
    Mover {
        robot: None,
        radius_m: 0.15,
        motion: Box::new(move |t| {
            let ramp = t - (1.0 - (-t).exp());
            let dramp = 1.0 - (-t).exp();
            let n = Vector2::new(-v.y, v.x).normalize();
            let w = weave_mps / omega * (1.0 - (omega * t).cos());
            let dw = weave_mps * (omega * t).sin();
            let xy = v * ramp + n * w;
            let dxy = v * dramp + n * dw;
            (
                p0 + Vector3::new(xy.x, xy.y, 0.0),
                Vector3::new(dxy.x, dxy.y, 0.0),
            )
        }),
    }
}

fn line(p0: [f64; 3], p1: [f64; 3], speed: f64, radius_m: f64) -> Mover {
    let p0 = Vector3::from(p0);
    let dir = (Vector3::from(p1) - p0).normalize();
    Mover {
        robot: None,
        radius_m,
        motion: Box::new(move |t| (p0 + dir * speed * t, dir * speed)),
    }
}

fn scenario_toml(robots: &[[f64; 3]], obstacles: &[([f64; 3], [f64; 3])]) -> String {
    let mut s = String::from(
        "name = \"vision\"\nduration_s = 12.0\nseed = 7\n[sensing]\nmode = \"camera\"\n",
    );
    for r in robots {
        s += &format!(
            "[[robots]]\nstart_m = [{:?}, {:?}, {:?}]\n",
            r[0], r[1], r[2]
        );
    }
    for (a, b) in obstacles {
        s += &format!(
            "[[obstacles]]\nradius_m = 0.1\npath = {{ start_m = [{:?}, {:?}, {:?}], end_m = [{:?}, {:?}, {:?}], speed_mps = 0.1 }}\n",
            a[0], a[1], a[2], b[0], b[1], b[2]
        );
    }
    s
}

/// What a run of the camera loop gave.
#[derive(Default)]
struct LoopStats {
    frames: usize,
    detected: usize,
    expected: usize,
    squared_error_m2: f64,
    fixes: usize,
    /// Fixes nearer another body's truth than their own.
    switches: usize,
    /// Largest plan-velocity error of the obstacles' estimates over the last seconds, m/s.
    obstacle_velocity_error_mps: f64,
    /// Largest plan-position error of any estimate at the end, m.
    final_position_error_m: f64,
    /// Largest plan-position error of any estimate after the first second, m.
    max_position_error_m: f64,
    estimates: Vec<Estimates>,
    tracker_s: f64,
}

fn run_loop(
    scenario: &Scenario,
    movers: &[Mover],
    duration_s: f64,
    style: &SceneStyle,
) -> LoopStats {
    let model = compile(scenario);
    let cam = *model.camera();
    let mut sensing = CameraSensing::new(&model);
    let nr = scenario.robots.len();
    let mut st = LoopStats::default();
    let steps = (duration_s / scenario.control_period_s).round() as usize;
    // Frames at whole multiples of the camera period, as the simulation's clock takes them.
    let frame_period_s = 1.0 / scenario.sensing.camera.rate_hz;
    let mut next_frame_s = 0.0;
    for k in 0..=steps {
        let t = k as f64 * scenario.control_period_s;
        let truth: Vec<BodyState> = movers.iter().map(|m| m.state(t)).collect();
        if t + 1e-9 >= next_frame_s {
            next_frame_s = ((t / frame_period_s + 1e-9).floor() + 1.0) * frame_period_s;
            let scene: Vec<SceneBody> = movers.iter().map(|m| m.scene(t)).collect();
            let img = draw_frame(&cam, &scene, style, k as u64);
            let z: Vec<f64> = truth[..nr].iter().map(|s| s.position_m.z).collect();
            let start = std::time::Instant::now();
            let report = sensing.observe_frame(t, &img, &cam, &z);
            st.tracker_s += start.elapsed().as_secs_f64();
            st.frames += 1;
            for (i, obs) in report.robots.iter().chain(&report.obstacles).enumerate() {
                if std::env::var_os("SHOAL_SENSING_DEBUG").is_some() {
                    eprintln!(
                        "t {t:.1} body {i} {:?} err {:?} px {:.1?} area {:.0} score {:.3} merged {}",
                        obs.status,
                        obs.fix_m.map(|f| (f.xy() - truth[i].position_m.xy()).norm() * 1e3),
                        obs.detection.pixel_px,
                        obs.detection.area_px,
                        obs.detection.template_score,
                        obs.detection.merged
                    );
                }
                st.expected += 1;
                if obs.status == ObservationStatus::Accepted {
                    st.detected += 1;
                }
                if let Some(fix) = obs.fix_m {
                    let own = (fix.xy() - truth[i].position_m.xy()).norm();
                    st.squared_error_m2 += own * own;
                    st.fixes += 1;
                    let same_kind = |j: usize| (j < nr) == (i < nr);
                    if (0..truth.len()).any(|j| {
                        j != i && same_kind(j) && (fix.xy() - truth[j].position_m.xy()).norm() < own
                    }) {
                        st.switches += 1;
                    }
                }
            }
        }
        let est = sensing.estimates(t, &truth[..nr], &truth[nr..]);
        if std::env::var_os("SHOAL_SENSING_DEBUG").is_some() {
            for (i, r) in est.robots.iter().enumerate() {
                eprintln!(
                    "t {t:.1} robot {i} est v {:.3?} true v {:.3?} pos err {:.1} mm",
                    r.velocity_mps.xy(),
                    truth[i].velocity_mps.xy(),
                    (r.position_m.xy() - truth[i].position_m.xy()).norm() * 1e3
                );
            }
            for (j, o) in est.obstacles.iter().enumerate() {
                eprintln!(
                    "t {t:.1} obstacle {j} est v {:.3?} true v {:.3?} pos err {:.1} mm",
                    o.velocity_mps.xy(),
                    truth[nr + j].velocity_mps.xy(),
                    (o.position_m.xy() - truth[nr + j].position_m.xy()).norm() * 1e3
                );
            }
        }
        if t > duration_s - 3.0 {
            for (j, o) in est.obstacles.iter().enumerate() {
                let e = (o.velocity_mps.xy() - truth[nr + j].velocity_mps.xy()).norm();
                st.obstacle_velocity_error_mps = st.obstacle_velocity_error_mps.max(e);
            }
        }
        // Largest plan-position error of any estimate now.
        let worst_m = est
            .robots
            .iter()
            .map(|r| r.position_m)
            .chain(est.obstacles.iter().map(|o| o.position_m))
            .zip(&truth)
            .map(|(p, s)| (p.xy() - s.position_m.xy()).norm())
            .fold(0.0, f64::max);
        if t >= 1.0 {
            st.max_position_error_m = st.max_position_error_m.max(worst_m);
        }
        if k == steps {
            st.final_position_error_m = st.final_position_error_m.max(worst_m);
        }
        st.estimates.push(est);
    }
    st
}

fn two_robots_one_obstacle() -> (Scenario, Vec<Mover>) {
    let robots = [[0.6, 0.6, -0.4], [0.6, 1.6, -0.6]];
    // Paths keep the bodies apart in the image (an occluded body is a miss by design).
    let obstacle = ([2.8, 1.9, -0.5], [1.0, 0.2, -0.5]);
    let scenario = load_scenario_str(&scenario_toml(&robots, &[obstacle]), "vision.toml", &[])
        .expect("test scenario");
    let mut a = weaving(robots[0], [0.18, 0.0], 0.06, 0.5);
    a.robot = Some([255, 220, 0]);
    let mut b = weaving(robots[1], [0.14, -0.03], 0.05, 0.3);
    b.robot = Some([230, 30, 30]);
    let o = line(obstacle.0, obstacle.1, 0.12, 0.1);
    (scenario, vec![a, b, o])
}

#[test]
fn tracker_on_drawn_frames_meets_recall_accuracy_and_identity() {
    let (scenario, movers) = two_robots_one_obstacle();
    let st = run_loop(&scenario, &movers, 10.0, &SceneStyle::default());
    let recall = st.detected as f64 / st.expected as f64;
    let rmse = (st.squared_error_m2 / st.fixes as f64).sqrt();
    println!(
        "frames {} recall {:.4} RMSE {:.2} mm, obstacle velocity error ≤ {:.1} mm/s, final error {:.1} mm, largest error {:.1} mm, tracker {:.2} ms/frame (test profile)",
        st.frames,
        recall,
        rmse * 1e3,
        st.obstacle_velocity_error_mps * 1e3,
        st.final_position_error_m * 1e3,
        st.max_position_error_m * 1e3,
        st.tracker_s / st.frames as f64 * 1e3
    );
    assert_eq!(st.frames, 101);
    assert!(recall >= 0.99, "recall {recall}");
    assert!(rmse <= 0.01, "RMSE {rmse} m");
    assert_eq!(st.switches, 0);
    assert!(st.obstacle_velocity_error_mps < 0.02);
    assert!(st.final_position_error_m < 0.02);
    assert!(
        st.max_position_error_m < 0.02,
        "{}",
        st.max_position_error_m
    );
}

#[test]
fn crossing_bodies_keep_their_identities() {
    // Two identical dark balls cross (at different depths: no collision, but the nearer one
    // hides the other), and so do the yellow and red robots.
    let robots = [[0.5, 0.5, -0.3], [0.5, 1.7, -0.7]];
    let obstacles = [
        ([1.0, 0.6, -0.3], [2.8, 1.6, -0.3]),
        ([1.0, 1.6, -0.75], [2.8, 0.6, -0.75]),
    ];
    let scenario = load_scenario_str(&scenario_toml(&robots, &obstacles), "cross.toml", &[])
        .expect("test scenario");
    let speed = 0.15;
    let mut a = line(robots[0], [1.7, 1.7, -0.3], 0.12, 0.15);
    a.robot = Some([255, 220, 0]);
    let mut b = line(robots[1], [1.7, 0.5, -0.7], 0.12, 0.15);
    b.robot = Some([230, 30, 30]);
    let movers = vec![
        a,
        b,
        line(obstacles[0].0, obstacles[0].1, speed, 0.1),
        line(obstacles[1].0, obstacles[1].1, speed, 0.1),
    ];
    let st = run_loop(&scenario, &movers, 12.0, &SceneStyle::default());
    println!(
        "crossing: recall {:.3}, switches {}, final error {:.1} mm, largest error {:.1} mm",
        st.detected as f64 / st.expected as f64,
        st.switches,
        st.final_position_error_m * 1e3,
        st.max_position_error_m * 1e3
    );
    assert_eq!(st.switches, 0);
    assert!(
        st.final_position_error_m < 0.01,
        "{}",
        st.final_position_error_m
    );
    // Hidden bodies are predicted through the crossing (the red marker is hidden by the
    // yellow robot's shell for 2 s).
    assert!(
        st.max_position_error_m < 0.05,
        "{}",
        st.max_position_error_m
    );
}

#[test]
fn camera_loop_is_deterministic() {
    let (scenario, movers) = two_robots_one_obstacle();
    let style = SceneStyle::default();
    let a = run_loop(&scenario, &movers, 1.0, &style);
    let b = run_loop(&scenario, &movers, 1.0, &style);
    let flat = |s: &LoopStats| -> Vec<f64> {
        s.estimates
            .iter()
            .flat_map(|e| {
                e.robots
                    .iter()
                    .flat_map(|r| [r.position_m, r.velocity_mps])
                    .chain(
                        e.obstacles
                            .iter()
                            .flat_map(|o| [o.position_m, o.velocity_mps]),
                    )
                    .flat_map(|v| [v.x, v.y, v.z])
                    .collect::<Vec<_>>()
            })
            .collect()
    };
    assert_eq!(flat(&a), flat(&b));
}

// ---------------------------------------------------------------------------------------------
// `noisy` mode.

const NOISY: &str = r#"
name = "noisy"
duration_s = 10.0
seed = 3
[[robots]]
start_m = [1.0, 1.0, -0.5]
[[obstacles]]
radius_m = 0.1
path = { start_m = [2.0, 1.0, -0.5], end_m = [3.0, 1.0, -0.5], speed_mps = 0.1 }
[sensing]
mode = "noisy"
[sensing.noise]
position_sigma_m = 0.02
velocity_sigma_mps = 0.03
depth_sigma_m = 0.004
yaw_sigma_rad = 0.05
yaw_rate_sigma_radps = 0.02
latency_s = 0.25
"#;

fn robot_truth(t: f64) -> BodyState {
    BodyState {
        position_m: Vector3::new(1.0 + 0.1 * t, 1.0 + 0.05 * t, -0.5 - 0.01 * t),
        velocity_mps: Vector3::new(0.1, 0.05, -0.01),
        yaw_rad: 0.2 * t,
        yaw_rate_radps: 0.2,
    }
}

fn obstacle_truth(t: f64) -> BodyState {
    BodyState {
        position_m: Vector3::new(2.0 + 0.1 * t, 1.0, -0.5),
        velocity_mps: Vector3::new(0.1, 0.0, 0.0),
        yaw_rad: 0.0,
        yaw_rate_radps: 0.0,
    }
}

fn run_noisy(scenario: &Scenario, steps: usize) -> Vec<(f64, Estimates)> {
    let mut s = Sensing::new(&compile(scenario));
    (0..steps)
        .map(|k| {
            let t = k as f64 * scenario.control_period_s;
            (t, s.sense(t, &[robot_truth(t)], &[obstacle_truth(t)]))
        })
        .collect()
}

fn mean_std(x: &[f64]) -> (f64, f64) {
    let n = x.len() as f64;
    let m = x.iter().sum::<f64>() / n;
    let v = x.iter().map(|a| (a - m).powi(2)).sum::<f64>() / (n - 1.0);
    (m, v.sqrt())
}

#[test]
fn noisy_mode_has_the_configured_noise_and_latency() {
    let scenario = load_scenario_str(NOISY, "noisy.toml", &[]).unwrap();
    let cfg = &scenario.sensing.noise;
    let out = run_noisy(&scenario, 4000);
    let lat = cfg.latency_s;
    let mut e: [Vec<f64>; 6] = Default::default();
    for (t, est) in out.iter().filter(|(t, _)| *t >= lat) {
        let truth = robot_truth(t - lat);
        let r = &est.robots[0];
        e[0].push(r.position_m.x - truth.position_m.x);
        e[1].push(r.position_m.z - truth.position_m.z);
        e[2].push(r.velocity_mps.y - truth.velocity_mps.y);
        e[3].push(shoal::sensing::wrap_angle(r.yaw_rad - truth.yaw_rad));
        e[4].push(r.yaw_rate_radps - truth.yaw_rate_radps);
        let o = &est.obstacles[0];
        e[5].push(o.position_m.x - obstacle_truth(t - lat).position_m.x);
    }
    let sigmas = [
        cfg.position_sigma_m,
        cfg.depth_sigma_m,
        cfg.velocity_sigma_mps,
        cfg.yaw_sigma_rad,
        cfg.yaw_rate_sigma_radps,
        cfg.position_sigma_m,
    ];
    for (k, (x, s)) in e.iter().zip(sigmas).enumerate() {
        let (m, sd) = mean_std(x);
        // ~4000 samples: the sample sd is within 5 % and the mean within 4 standard errors.
        assert!((sd / s - 1.0).abs() < 0.05, "channel {k}: sd {sd} vs {s}");
        assert!(
            m.abs() < 4.0 * s / (x.len() as f64).sqrt(),
            "channel {k}: mean {m}"
        );
    }
    // Independent draws: consecutive position errors are uncorrelated.
    let x = &e[0];
    let c: f64 = x.windows(2).map(|w| w[0] * w[1]).sum::<f64>() / (x.len() - 1) as f64;
    assert!(
        c.abs() / cfg.position_sigma_m.powi(2) < 0.08,
        "lag-1 correlation {c}"
    );
}

#[test]
fn noisy_mode_latency_is_exact_without_noise() {
    let mut scenario = load_scenario_str(NOISY, "noisy.toml", &[]).unwrap();
    let n = &mut scenario.sensing.noise;
    n.position_sigma_m = 0.0;
    n.velocity_sigma_mps = 0.0;
    n.depth_sigma_m = 0.0;
    n.yaw_sigma_rad = 0.0;
    n.yaw_rate_sigma_radps = 0.0;
    for latency in [0.0, 0.1, 0.25, 0.3] {
        scenario.sensing.noise.latency_s = latency;
        for (t, est) in run_noisy(&scenario, 50) {
            // Held at the first state until the delay has passed.
            let want = robot_truth((t - latency).max(0.0));
            let got = est.robots[0].position_m;
            assert!(
                (got - want.position_m).norm() < 1e-12,
                "latency {latency} t {t}"
            );
        }
    }
}

#[test]
fn noisy_mode_is_deterministic_per_seed() {
    let scenario = load_scenario_str(NOISY, "noisy.toml", &[]).unwrap();
    let xs = |s: &Scenario| -> Vec<f64> {
        run_noisy(s, 100)
            .iter()
            .map(|(_, e)| e.robots[0].position_m.x + e.obstacles[0].velocity_mps.y)
            .collect()
    };
    assert_eq!(xs(&scenario), xs(&scenario));
    let mut other = scenario.clone();
    other.seed = 4;
    assert_ne!(xs(&scenario), xs(&other));
}

#[test]
fn truth_mode_passes_truth_through() {
    let mut scenario = load_scenario_str(NOISY, "noisy.toml", &[]).unwrap();
    scenario.sensing.mode = shoal::scenario::SensingMode::Truth;
    for (t, est) in run_noisy(&scenario, 5) {
        assert_eq!(est.robots[0].position_m, robot_truth(t).position_m);
        assert_eq!(
            est.obstacles[0].velocity_mps,
            obstacle_truth(t).velocity_mps
        );
    }
}

/// Issue 16: `noisy` runs log what the controllers acted on (no filter, so no variances);
/// `truth` runs, where the estimate is the truth, write no `estimates.csv`.
#[test]
fn noisy_run_logs_its_estimates_and_a_truth_run_writes_none() {
    let path =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/pool_formation.toml");
    let noisy = Model::load(&path, &[("duration_s", "2"), ("sensing.mode", "noisy")]).unwrap();
    let tmp = tempfile::tempdir().unwrap();
    shoal::run_model(&noisy, tmp.path(), shoal::run::RunOptions::default()).unwrap();
    let est = shoal::output::read_estimates(&tmp.path().join("estimates.csv")).unwrap();
    let robots = est
        .iter()
        .filter(|e| e.kind == shoal::output::RowKind::Robot)
        .collect::<Vec<_>>();
    assert_eq!(robots.len() as u64, 2 * noisy.control_steps());
    assert!(est.iter().all(|e| e.variance.is_none()));
    let sigma = noisy.sensing().noise.position_sigma_m;
    let rms = (robots
        .iter()
        .skip(robots.len() / 2)
        .map(|e| (e.est_position_m - e.position_m).norm_squared())
        .sum::<f64>()
        / (robots.len() - robots.len() / 2) as f64)
        .sqrt();
    // Noise of σ per axis and a latency: the error is of the order of the noise, not zero.
    assert!(
        rms > 0.3 * sigma && rms < 10.0 * sigma,
        "rms {rms} m, σ {sigma} m"
    );

    let truth = Model::load(&path, &[("duration_s", "1"), ("sensing.mode", "truth")]).unwrap();
    let tmp = tempfile::tempdir().unwrap();
    shoal::run_model(&truth, tmp.path(), shoal::run::RunOptions::default()).unwrap();
    assert!(!tmp.path().join("estimates.csv").exists());
}
