//! Closed loop on the paper's scenarios with ground-truth sensing (SPEC §8).

use std::path::Path;

use shoal::{run_model, Model, RunOptions, Summary as RunSummary};

fn load(file: &str) -> Model {
    Model::load(Path::new(env!("CARGO_MANIFEST_DIR")).join(file), &[]).unwrap()
}

fn run(s: &Model) -> RunSummary {
    let tmp = tempfile::tempdir().unwrap();
    let summary = run_model(s, tmp.path(), RunOptions::default()).unwrap();
    assert!(summary.complete, "{} did not complete", s.name());
    summary
}

fn variant(s: &Model, name: &str) -> Model {
    let v = s.variants().iter().find(|v| v.name == name).unwrap();
    s.variant(v).unwrap()
}

/// Every robot–obstacle pair of `s` stayed more than `min_m` apart (centres).
fn assert_obstacles_kept_beyond(s: &RunSummary, min_m: f64, what: &str) {
    for p in s.pairs.iter().filter(|p| p.b.starts_with("obstacle")) {
        assert!(
            p.min_distance_m > min_m,
            "{what}: {} ~ {}: {}",
            p.a,
            p.b,
            p.min_distance_m
        );
    }
}

fn assert_no_qp_trouble(s: &RunSummary) {
    for r in &s.robots {
        assert!(r.qp.solves > 0, "{}: {} solved no QP", s.scenario, r.id);
        assert_eq!(r.qp.failures, 0, "{}: {} had QP failures", s.scenario, r.id);
    }
}

#[test]
fn fig10_moac_ampc_keeps_the_radius_sum_without_contact() {
    let base = load("scenarios/paper/fig10_single_obstacle.toml");
    for name in ["moac-ampc", "rs-ampc"] {
        let s = run(&variant(&base, name));
        assert_eq!(s.contacts, 0, "{name}");
        let p = &s.pairs[0];
        assert!(p.min_distance_m >= 0.40, "{name}: {}", p.min_distance_m);
        assert_no_qp_trouble(&s);
    }
}

#[test]
fn fig12_formation_avoids_obstacles_and_each_other() {
    let s = run(&load("scenarios/paper/fig12_formation.toml"));
    assert_eq!(s.contacts, 0);
    for p in &s.pairs {
        assert!(
            p.min_clearance_m >= 0.0,
            "{} ~ {}: {}",
            p.a,
            p.b,
            p.min_clearance_m
        );
    }
    // The robot-robot pairs are all monitored.
    assert_eq!(
        s.pairs.iter().filter(|p| p.b.starts_with("robot")).count(),
        3
    );
    assert_no_qp_trouble(&s);
}

#[test]
fn fig07_ampc_tracks_y_better_than_mpc() {
    let base = load("scenarios/paper/fig07_ampc_vs_mpc.toml");
    let ampc = run(&variant(&base, "ampc"));
    let mpc = run(&variant(&base, "mpc"));
    let (a, m) = (
        &ampc.robots[0].tracking_mse_m2,
        &mpc.robots[0].tracking_mse_m2,
    );
    assert!(a.y < m.y, "AMPC Y MSE {} vs MPC {}", a.y, m.y);
    assert_no_qp_trouble(&ampc);
    assert_no_qp_trouble(&mpc);
}

#[test]
fn pool_runs_keep_every_robot_obstacle_distance_above_045() {
    for file in [
        "scenarios/paper/fig14_pool_single.toml",
        "scenarios/paper/fig17_pool_formation.toml",
    ] {
        let s = run(&load(file));
        assert_eq!(s.contacts, 0, "{file}");
        assert_obstacles_kept_beyond(&s, 0.45, file);
        assert_no_qp_trouble(&s);
    }
}

#[test]
fn fig17_closes_the_loop_through_the_camera_tracker_and_filter() {
    let file =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/paper/fig17_pool_formation.toml");
    let s = Model::load(
        file,
        &[
            ("sensing.mode", "camera"),
            ("sensing.camera.renderer", "\"wgpu\""),
            ("sensing.camera.width_px", "512"),
            ("sensing.camera.height_px", "512"),
        ],
    )
    .unwrap();
    let tmp = tempfile::tempdir().unwrap();
    let summary = run_model(&s, tmp.path(), RunOptions::default()).unwrap();
    assert!(summary.complete);
    assert_eq!(summary.contacts, 0);
    assert_obstacles_kept_beyond(&summary, 0.45, "fig17 with the camera");
    let t = summary.tracker.expect("a camera run reports its tracker");
    assert_eq!(t.frames, 401);
    assert!(summary
        .camera_renderer
        .is_some_and(|r| r.starts_with("wgpu")));
    assert!(t.recall >= 0.99, "recall {}", t.recall);
    assert!(t.rmse_m <= 0.01, "rmse {}", t.rmse_m);
    assert_eq!(t.id_switches, 0);
    // tracker.csv: one row per body per frame; its accepted fixes give the summary's numbers.
    let csv = std::fs::read_to_string(tmp.path().join("tracker.csv")).unwrap();
    let rows: Vec<Vec<&str>> = csv
        .lines()
        .skip(1)
        .map(|l| l.split(',').collect())
        .collect();
    assert_eq!(rows.len(), 3 * 401);
    let errors: Vec<f64> = rows
        .iter()
        .filter(|r| r[3] == "accepted" || r[3] == "restarted")
        .map(|r| r[12].parse::<f64>().unwrap())
        .collect();
    let recall = errors.len() as f64 / rows.len() as f64;
    let rmse = (errors.iter().map(|e| e * e).sum::<f64>() / errors.len() as f64).sqrt();
    assert!(
        (recall - t.recall).abs() < 1e-12,
        "{recall} vs {}",
        t.recall
    );
    assert!((rmse - t.rmse_m).abs() < 1e-6, "{rmse} vs {}", t.rmse_m);
}
