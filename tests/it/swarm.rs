//! The swarm family (`scenarios/scale/`): the 10-robot files pass their `[assert]` (no
//! contact); a swarm's summary lists its near pairs, not all n²; the robots' control steps on
//! rayon's threads give the bytes of a sequential run. The whole family over seeds 0..9 is a
//! README command (`shoal check scenarios/scale --seeds 0..9`), too slow for the suite.

use shoal::world::{ALL_PAIRS_MAX, PAIR_RANGE_M};
use shoal::{run_model, Model, RunOptions, Summary};

use crate::{deterministic_summary, repo};

fn load(file: &str, set: &[(&str, &str)]) -> Model {
    Model::load(repo(file), set).unwrap()
}

fn run(model: &Model) -> (Summary, tempfile::TempDir) {
    let tmp = tempfile::tempdir().unwrap();
    let summary = run_model(model, tmp.path(), RunOptions::default()).unwrap();
    assert!(summary.complete, "{} did not complete", model.name());
    (summary, tmp)
}

fn assert_collision_free(file: &str) {
    let (s, _tmp) = run(&load(file, &[]));
    assert_eq!(s.contacts, 0, "{file}: contacts");
    assert_eq!(s.wall_contacts, 0, "{file}: wall contacts");
    for r in &s.robots {
        assert_eq!(r.qp.failures, 0, "{file}: {} had QP failures", r.id);
    }
}

#[test]
fn scale_crossing_10_is_collision_free() {
    assert_collision_free("scenarios/scale/crossing_10.toml");
}

#[test]
fn scale_circle_10_is_collision_free() {
    assert_collision_free("scenarios/scale/circle_10.toml");
}

#[test]
fn scale_gap_10_is_collision_free() {
    assert_collision_free("scenarios/scale/gap_10.toml");
}

#[test]
fn scale_formations_10_is_collision_free() {
    assert_collision_free("scenarios/scale/formations_10.toml");
}

/// The regression: 500 robots wrote 124 750 pairs (64 MB) into summary.json.
#[test]
fn a_swarm_summary_lists_its_near_and_worst_pairs_not_all_of_them() {
    let model = load("scenarios/scale/crossing_30.toml", &[("duration_s", "8")]);
    let (s, _tmp) = run(&model);
    let all = 30 * 29 / 2 + 30 * 6;
    assert!(all > ALL_PAIRS_MAX);
    assert!(
        s.pairs.len() < all / 2,
        "{} of {all} pairs listed",
        s.pairs.len()
    );
    assert!(s.pairs.len() >= shoal::metrics::WORST_PAIRS);
    // The grid's neighbours, 1 m apart (clearance 0.4 m), are all there.
    let near = s
        .pairs
        .iter()
        .filter(|p| p.min_clearance_m <= PAIR_RANGE_M)
        .count();
    assert!(near >= 2 * (5 * 2 + 4 * 3), "{near} near pairs");
    let min = s
        .pairs
        .iter()
        .map(|p| p.min_clearance_m)
        .fold(f64::INFINITY, f64::min);
    assert_eq!(s.min_clearance_m, Some(min));
}

#[test]
fn robots_stepped_on_rayon_threads_give_the_bytes_of_one_thread() {
    let model = load("scenarios/scale/crossing_10.toml", &[("duration_s", "12")]);
    let on = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        let (s, tmp) = pool.install(|| run(&model));
        let csv = std::fs::read(tmp.path().join("trajectory.csv")).unwrap();
        (deterministic_summary(&s), csv)
    };
    let (one_json, one_csv) = on(1);
    let (four_json, four_csv) = on(4);
    assert_eq!(one_json, four_json);
    assert!(one_csv == four_csv, "trajectory.csv differs");
}
