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
        if name == "moac-ampc" {
            // Calm water: within 1 cm of the goal from 5 s after the stop.
            assert_holds_station(&s, 0.01, name);
        }
    }
}

#[test]
fn fig12_formation_avoids_obstacles_and_each_other_and_fig12f_does_not_avoid_members() {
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
    // Fig 12(f): with the VO on the other robots switched off, robot-2 does not bend away
    // from robot-1 at the start, and the two run into each other; the obstacles are still
    // avoided.
    let without = run(&load("scenarios/paper/fig12f_no_member_avoidance.toml"));
    let pair = |s: &RunSummary| {
        s.pairs
            .iter()
            .find(|p| p.a == "robot-1" && p.b == "robot-2")
            .map(|p| p.min_distance_m)
            .unwrap()
    };
    assert!(
        pair(&without) < pair(&s) - 0.2,
        "{} vs {}",
        pair(&without),
        pair(&s)
    );
    assert!(without.contacts > 0);
    assert_obstacles_kept_beyond(&without, 0.6, "fig12f");
}

#[test]
fn fig07_ampc_beats_only_the_settled_weight_mpc() {
    // Table 1, fairly: AMPC against MPC at the weight AMPC settles to, at its base weight and
    // at the weight tuned for the task. AMPC is its base-weight MPC but for the last few mm.
    let base = load("scenarios/paper/fig07_ampc_vs_mpc.toml");
    let mse = |name: &str| {
        let s = run(&variant(&base, name));
        assert_no_qp_trouble(&s);
        s.robots[0].tracking_mse_m2.y
    };
    let (ampc, settled, base_q, tuned) = (
        mse("ampc"),
        mse("mpc-settled"),
        mse("mpc-base"),
        mse("mpc-tuned"),
    );
    assert!(ampc < 0.5 * settled, "AMPC {ampc} vs settled MPC {settled}");
    assert!(
        (ampc - base_q).abs() < 0.02 * base_q,
        "AMPC {ampc} vs base MPC {base_q}"
    );
    assert!(tuned <= ampc, "tuned MPC {tuned} vs AMPC {ampc}");
}

/// Every robot of `s` came within `tol_m` of its end point within 5 s of the reference's stop
/// and stayed there to the end (`hold_error_m`, which exists for every robot here).
fn assert_holds_station(s: &RunSummary, tol_m: f64, what: &str) {
    for r in &s.robots {
        let hold = r
            .hold_error_m
            .expect("the reference stops 5 s before the end");
        assert!(
            hold <= tol_m,
            "{what}: {} drifts {hold} m from its goal",
            r.id
        );
    }
}

#[test]
fn pool_runs_avoid_the_obstacle_and_hold_station_within_3_cm() {
    let main_job = "scenarios/pool_formation.toml";
    for file in [
        "scenarios/paper/fig14_pool_single.toml",
        "scenarios/paper/fig17_pool_formation.toml",
        main_job,
    ] {
        let mut model = load(file);
        if file == main_job {
            model = Model::load(
                Path::new(env!("CARGO_MANIFEST_DIR")).join(file),
                &[("sensing.mode", "truth")],
            )
            .unwrap();
        }
        let s = run(&model);
        assert_eq!(s.contacts, 0, "{file}");
        assert_obstacles_kept_beyond(&s, 0.45, file);
        assert_no_qp_trouble(&s);
        // Robots that orbited their goals once the reference stopped (up to 12 cm away).
        assert_holds_station(&s, 0.03, file);
    }
}

/// `file` run on `seed` with `overrides`.
fn run_seed(file: &str, seed: u64, overrides: &[(&str, &str)]) -> RunSummary {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join(file);
    let seed = seed.to_string();
    let mut all = vec![("seed", seed.as_str())];
    all.extend_from_slice(overrides);
    run(&Model::load(path, &all).unwrap())
}

#[test]
fn regression_x_jets_robots_drifted_in_depth_with_the_current_they_could_not_push_against() {
    // Fig 14 on seed 10: the Gauss-Markov current's vertical part carried the robot 5 cm down
    // while the planar X drive dropped the depth command. Tilting the jets holds the depth.
    let file = "scenarios/paper/fig14_pool_single.toml";
    let tilted = run_seed(file, 10, &[]);
    let flat = run_seed(file, 10, &[("robots[0].actuation.jet_tilt_max_deg", "0.0")]);
    let (t, f) = (&tilted.robots[0], &flat.robots[0]);
    assert!(
        f.hold_error_m.unwrap() > 0.03,
        "flat jets: {:?}",
        f.hold_error_m
    );
    assert!(
        t.hold_error_m.unwrap() < 0.01,
        "tilted jets: {:?}",
        t.hold_error_m
    );
    assert_eq!(tilted.contacts, 0);
}

#[test]
fn regression_a_dodge_of_the_returning_obstacle_was_counted_as_failed_station_keeping() {
    // Fig 17's obstacle bounces at the end of its track near robot-2's end point; on these
    // seeds robot-2 dodges it in the last seconds. That is avoidance, not station keeping:
    // `hold_error_clear_m` leaves each dodge (and the 5 s after it) out.
    for seed in [10, 13, 19] {
        let s = run_seed("scenarios/paper/fig17_pool_formation.toml", seed, &[]);
        assert_eq!(s.contacts, 0, "seed {seed}");
        let r2 = &s.robots[1];
        assert!(r2.hold_error_m.unwrap() > 0.03, "seed {seed}: {r2:?}");
        assert!(r2.hold_dodge_s > 0.0, "seed {seed}: {r2:?}");
        for r in &s.robots {
            let clear = r.hold_error_clear_m.unwrap();
            assert!(clear < 0.01, "seed {seed}: {} {clear}", r.id);
        }
    }
}

#[test]
fn noisy_sensing_moves_the_command_at_most_twice_as_much_as_truth() {
    // The controllers act on the observer's filtered estimates: the sensor noise must not turn
    // into bang-bang chatter of the forces.
    let file = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/paper/fig14_pool_single.toml");
    let truth = run(&Model::load(&file, &[]).unwrap());
    let noisy = run(&Model::load(&file, &[("sensing.mode", "noisy")]).unwrap());
    for (t, n) in truth.robots.iter().zip(&noisy.robots) {
        assert!(
            n.rms_dtau_n <= 2.0 * t.rms_dtau_n,
            "{}: RMS Δτ {} N noisy vs {} N truth",
            t.id,
            n.rms_dtau_n,
            t.rms_dtau_n
        );
    }
    assert_eq!(noisy.contacts, 0);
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
