//! Fuzzing in the test suite (issue 12).
//!
//! - A property-based harness: proptest mutates the shipped scenarios (random fields of their
//!   resolved TOML set to hostile values through `--set`), then runs `shoal validate` and, when
//!   that accepts, a short `shoal run`, each under a time and memory cap. It asserts no panic,
//!   no abort, no hang past the cap, a located message for every refusal, a `summary.json` that
//!   reads back with a final status, and no non-finite number in `trajectory.csv`. The suite
//!   runs a bounded smoke of it (a fixed seed, `SHOAL_FUZZ_CASES` cases, default 12); the long
//!   run is `SHOAL_FUZZ_CASES=2000 SHOAL_FUZZ_SEED=random cargo test --release --test it
//!   fuzz:: -- --nocapture` (README, "Fuzzing"). Failing cases are kept by proptest in
//!   `tests/it/proptest-regressions/fuzz.txt` and replayed first.
//! - The corpus of the coverage-guided target (`fuzz/`, `cargo +nightly fuzz run load`):
//!   every seed and every crash it found (`fuzz/seeds/`, `fuzz/regressions/`) is replayed
//!   through the target's own body, [`shoal::fuzzing::load_and_step`].

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use proptest::prelude::*;
use proptest::test_runner::{Config, RngSeed};

use super::hardening::{capped_with, Ended};
use crate::repo;

const SCENARIOS: &[&str] = &[
    "scenarios/single_line.toml",
    "scenarios/crossing_obstacle.toml",
    "scenarios/pool_formation.toml",
    "scenarios/paper/fig07_ampc_vs_mpc.toml",
    "scenarios/paper/fig10_single_obstacle.toml",
    "scenarios/paper/fig11_3d_formation.toml",
    "scenarios/paper/fig12_formation.toml",
    "scenarios/paper/fig14_pool_single.toml",
];

/// What kind of value a field holds.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Leaf {
    Float(f64),
    Int(i64),
    Bool,
    Text,
}

/// Every leaf field of each shipped scenario's resolved TOML, as `--set` paths.
fn fields() -> &'static Vec<Vec<(String, Leaf)>> {
    static FIELDS: OnceLock<Vec<Vec<(String, Leaf)>>> = OnceLock::new();
    FIELDS.get_or_init(|| {
        fn walk(v: &toml::Value, path: &str, out: &mut Vec<(String, Leaf)>) {
            match v {
                toml::Value::Table(t) => {
                    for (k, v) in t {
                        let p = if path.is_empty() {
                            k.clone()
                        } else {
                            format!("{path}.{k}")
                        };
                        walk(v, &p, out);
                    }
                }
                toml::Value::Array(a) => {
                    for (i, v) in a.iter().enumerate() {
                        walk(v, &format!("{path}[{i}]"), out);
                    }
                }
                toml::Value::Float(f) => out.push((path.to_string(), Leaf::Float(*f))),
                toml::Value::Integer(i) => out.push((path.to_string(), Leaf::Int(*i))),
                toml::Value::Boolean(_) => out.push((path.to_string(), Leaf::Bool)),
                toml::Value::String(_) => out.push((path.to_string(), Leaf::Text)),
                toml::Value::Datetime(_) => {}
            }
        }
        SCENARIOS
            .iter()
            .map(|f| {
                let model = shoal::Model::load(repo(f), &[]).unwrap();
                let value: toml::Value = toml::from_str(model.resolved_toml()).unwrap();
                let mut out = Vec::new();
                walk(&value, "", &mut out);
                // Fields a resolved file leaves out (options at their default) are mutated too.
                for extra in [
                    ("currents.gusts.rate_hz", Leaf::Float(0.05)),
                    ("formation.center.speed_mps", Leaf::Float(0.1)),
                    ("obstacles[0].path.speed_change_period_s", Leaf::Float(2.0)),
                    ("robots[0].id", Leaf::Text),
                    ("sensing.camera.position_xy_m[0]", Leaf::Float(1.0)),
                ] {
                    out.push((extra.0.to_string(), extra.1));
                }
                out
            })
            .collect()
    })
}

/// A hostile value for a field of kind `leaf`, chosen by `pick` and `scale`.
fn hostile(leaf: Leaf, pick: usize, scale: f64) -> String {
    const FLOATS: &[&str] = &[
        "0.0",
        "-1.0",
        "1e-300",
        "-1e300",
        "1e300",
        "1e39",
        "3.5e38",
        "nan",
        "inf",
        "-inf",
        "1e-9",
        "4294967296.0",
        "-0.0",
        "1e15",
        "0.001",
        "100000.0",
    ];
    const INTS: &[&str] = &[
        "0",
        "1",
        "-1",
        "4294967295",
        "4294967296",
        "9223372036854775807",
        "65536",
        "255",
        "256",
        "1000000",
    ];
    const TEXTS: &[&str] = &[
        "\"\"",
        "\"x/../../y\"",
        "\"a,b\"",
        "'q\"uote'",
        "\"line\\nbreak\"",
        "\"robot-1\"",
        "\"..\"",
        "\"camera\"",
        "\"pd\"",
        "\"camera\"",
        "\"bounce\"",
        "\"waypoints\"",
    ];
    match leaf {
        Leaf::Float(orig) => match pick % (FLOATS.len() + 1) {
            k if k < FLOATS.len() => FLOATS[k].to_string(),
            _ => format!("{:e}", orig * scale),
        },
        Leaf::Int(orig) => match pick % (INTS.len() + 1) {
            k if k < INTS.len() => INTS[k].to_string(),
            _ => ((orig as f64 * scale).clamp(-9e18, 9e18) as i64).to_string(),
        },
        Leaf::Bool => ["true", "false", "0", "\"yes\""][pick % 4].to_string(),
        Leaf::Text => TEXTS[pick % TEXTS.len()].to_string(),
    }
}

/// Cases of the property (default 12: the bounded smoke of the test suite).
fn cases() -> u32 {
    std::env::var("SHOAL_FUZZ_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(12)
}

fn config() -> Config {
    let seed = match std::env::var("SHOAL_FUZZ_SEED").as_deref() {
        Ok("random") => RngSeed::Random,
        Ok(s) => RngSeed::Fixed(s.parse().unwrap_or(12)),
        Err(_) => RngSeed::Fixed(12),
    };
    Config {
        cases: cases(),
        rng_seed: seed,
        max_shrink_iters: 64,
        ..Config::default()
    }
}

/// Every `error:` line of a refusal is located (`FILE:LINE:COL:` or `--set ARG:`).
fn located(stderr: &str) -> bool {
    stderr
        .lines()
        .filter(|l| l.starts_with("error:"))
        .all(|l| l.contains("--set ") || l.contains(".toml:"))
}

fn check_run_folder(out: &Path, e: &Ended) -> Result<(), TestCaseError> {
    let text = std::fs::read_to_string(out.join("summary.json"))
        .map_err(|err| TestCaseError::fail(format!("no summary.json ({err}): {}", e.stderr)))?;
    let summary: shoal::summary::AnySummary = serde_json::from_str(&text)
        .map_err(|err| TestCaseError::fail(format!("summary.json does not read back: {err}")))?;
    if let shoal::summary::AnySummary::Run(s) = &summary {
        prop_assert_ne!(s.status, shoal::RunStatus::Running, "{}", e.stderr);
        prop_assert_eq!(s.status == shoal::RunStatus::Complete, e.code == Some(0));
    }
    let csv = out.join("trajectory.csv");
    if csv.exists() {
        let text = std::fs::read_to_string(&csv).unwrap();
        for bad in ["NaN", "inf"] {
            prop_assert!(!text.contains(bad), "{bad} in trajectory.csv");
        }
        prop_assert!(shoal::output::read_trajectory(&csv).is_ok());
    }
    Ok(())
}

proptest! {
    #![proptest_config(config())]

    #[test]
    fn mutated_shipped_scenarios_never_crash_hang_or_write_non_finite_numbers(
        which in 0..SCENARIOS.len(),
        mutations in proptest::collection::vec((any::<usize>(), any::<usize>(), -1e6f64..1e6), 1..4),
    ) {
        let file = repo(SCENARIOS[which]);
        let leaves = &fields()[which];
        let mut sets: Vec<String> = Vec::new();
        for (field, pick, scale) in &mutations {
            let (path, leaf) = &leaves[field % leaves.len()];
            sets.push(format!("{path}={}", hostile(*leaf, *pick, *scale)));
        }
        let mut args: Vec<String> = vec!["validate".into(), file.display().to_string()];
        for s in &sets {
            args.push("--set".into());
            args.push(s.clone());
        }
        let v = capped_with(&args, 2 << 20);
        v.assert_no_crash(&format!("validate {sets:?}"));
        prop_assert!(matches!(v.code, Some(0) | Some(2)), "validate {:?}: {:?}", sets, v.code);
        if v.code == Some(2) {
            prop_assert!(located(&v.stderr), "not located: {}", v.stderr);
            return Ok(());
        }
        let tmp = tempfile::tempdir().unwrap();
        let out = tmp.path().join("out");
        let mut args: Vec<String> = vec![
            "run".into(), "--quiet".into(), "--no-plots".into(), "--out".into(),
            out.display().to_string(), file.display().to_string(),
        ];
        // Short and CPU-only first, the mutations after (a later --set wins).
        for s in [
            "duration_s=2", "sensing.camera.renderer=raycast", "sensing.camera.width_px=96",
            "sensing.camera.height_px=96",
        ]
        .iter()
        .map(|s| s.to_string())
        .chain(sets.iter().cloned())
        {
            args.push("--set".into());
            args.push(s);
        }
        let r = capped_with(&args, 2 << 20);
        r.assert_no_crash(&format!("run {sets:?}"));
        match r.code {
            // A short duration can make a valid file invalid (a reference beyond it): refused.
            Some(2) => prop_assert!(located(&r.stderr), "not located: {}", r.stderr),
            Some(0) | Some(1) => check_run_folder(&out, &r)?,
            other => prop_assert!(false, "run {:?}: exit {:?}", sets, other),
        }
    }
}

#[test]
fn fuzz_corpus_and_found_crashes_load_and_step_without_panic() {
    let mut files: Vec<PathBuf> = Vec::new();
    for dir in ["fuzz/seeds", "fuzz/regressions"] {
        if let Ok(entries) = std::fs::read_dir(repo(dir)) {
            files.extend(entries.map(|e| e.unwrap().path()));
        }
    }
    files.sort();
    assert!(files.len() >= 40, "the corpus is missing");
    let mut loaded = 0;
    for f in &files {
        let bytes = std::fs::read(f).unwrap();
        let ok = std::panic::catch_unwind(|| shoal::fuzzing::load_and_step(&bytes));
        match ok {
            Ok(true) => loaded += 1,
            Ok(false) => {}
            Err(_) => panic!("{} panicked", f.display()),
        }
    }
    assert!(loaded >= 8, "only {loaded} inputs loaded");
}
