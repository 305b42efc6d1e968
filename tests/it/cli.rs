//! The `shoal` binary as a user drives it: exit statuses, outputs, determinism, partial runs.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

use crate::repo;
use crate::shoal;

fn scenario_files(dir: &str) -> Vec<PathBuf> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(repo(dir))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .collect();
    files.sort();
    files
}

#[test]
fn validate_accepts_every_shipped_scenario() {
    let files = scenario_files("scenarios");
    assert!(files.len() >= 3, "expected the shipped scenarios");
    crate::run_ok(shoal().arg("validate").args(&files));
}

#[test]
fn every_bad_scenario_exits_2_with_a_located_message_and_no_panic() {
    let files = scenario_files("tests/bad");
    assert!(files.len() >= 12, "at least twelve bad files");
    for f in files {
        let out = shoal().arg("validate").arg(&f).output().unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{}: {stderr}", f.display());
        assert!(!stderr.contains("panicked"), "{}: {stderr}", f.display());
        let name = f.file_name().unwrap().to_string_lossy().to_string();
        // FILE:LINE:COL: FIELD: MESSAGE
        let located = stderr.lines().any(|l| {
            l.contains(&name) && {
                let rest = &l[l.find(&name).unwrap() + name.len()..];
                let mut parts = rest.split(':');
                parts.next() == Some("")
                    && parts
                        .next()
                        .is_some_and(|n| n.parse::<usize>().is_ok_and(|n| n > 0))
                    && parts
                        .next()
                        .is_some_and(|n| n.parse::<usize>().is_ok_and(|n| n > 0))
            }
        });
        assert!(located, "{}: not located: {stderr}", f.display());
        // The run command refuses it the same way.
        let out = shoal()
            .args(["run", "--quiet", "--out"])
            .arg(std::env::temp_dir().join("shoal-never-written"))
            .arg(&f)
            .output()
            .unwrap();
        assert_eq!(out.status.code(), Some(2), "run {}", f.display());
    }
}

fn run_to(dir: &Path, file: &str, extra: &[&str]) -> std::process::Output {
    let out = crate::run_ok(
        shoal()
            .args(["run", "--quiet", "--out"])
            .arg(dir)
            .arg(repo(file))
            .args(extra),
    );
    out
}

/// summary.json without its wall-clock fields.
fn deterministic_summary(dir: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(dir.join("summary.json")).unwrap();
    let mut v: serde_json::Value = serde_json::from_str(&text).unwrap();
    let o = v.as_object_mut().unwrap();
    o.remove("wall_time_s");
    o.remove("real_time_factor");
    for r in o["robots"].as_array_mut().unwrap() {
        let qp = r["qp"].as_object_mut().unwrap();
        qp.remove("p50_us");
        qp.remove("p99_us");
    }
    v
}

#[test]
fn same_seed_gives_identical_outputs_and_another_seed_differs() {
    let tmp = tempfile::tempdir().unwrap();
    let (a, b, c) = (
        tmp.path().join("a"),
        tmp.path().join("b"),
        tmp.path().join("c"),
    );
    let file = "scenarios/crossing_obstacle.toml";
    run_to(&a, file, &["--set", "duration_s=6"]);
    run_to(&b, file, &["--set", "duration_s=6"]);
    run_to(&c, file, &["--set", "duration_s=6", "--seed", "7"]);
    let ta = std::fs::read(a.join("trajectory.csv")).unwrap();
    assert!(ta.len() > 1000);
    assert_eq!(ta, std::fs::read(b.join("trajectory.csv")).unwrap());
    assert_eq!(deterministic_summary(&a), deterministic_summary(&b));
    assert_ne!(ta, std::fs::read(c.join("trajectory.csv")).unwrap());
    // The resolved scenario carries the override and validates again.
    let resolved = a.join("scenario.toml");
    let text = std::fs::read_to_string(&resolved).unwrap();
    assert!(text.contains("duration_s = 6"));
    let out = shoal().arg("validate").arg(&resolved).output().unwrap();
    assert!(out.status.success());
}

#[test]
fn summary_has_the_documented_fields() {
    let tmp = tempfile::tempdir().unwrap();
    run_to(
        tmp.path(),
        "scenarios/crossing_obstacle.toml",
        &["--set", "duration_s=3"],
    );
    let s = deterministic_summary(tmp.path());
    for key in [
        "scenario",
        "seed",
        "sim_time_s",
        "contacts",
        "min_clearance_m",
        "robots",
        "pairs",
    ] {
        assert!(s.get(key).is_some(), "summary lacks {key}");
    }
    assert_eq!(s["status"], "complete");
    let r = &s["robots"][0];
    for key in [
        "id",
        "tracking_rmse_m",
        "tracking_mse_m2",
        "path_length_m",
        "time_to_goal_s",
        "control_effort_ns",
        "max_abs_tau_n",
    ] {
        assert!(r.get(key).is_some(), "robot lacks {key}");
    }
    let p = &s["pairs"][0];
    for key in [
        "a",
        "b",
        "kind",
        "min_distance_m",
        "min_clearance_m",
        "t_min_s",
        "contacts",
    ] {
        assert!(p.get(key).is_some(), "pair lacks {key}");
    }
    assert_eq!(p["kind"], "robot-obstacle");
    let csv = std::fs::read_to_string(tmp.path().join("trajectory.csv")).unwrap();
    let header = csv.lines().next().unwrap();
    assert!(header.starts_with("t_s,id,kind,x_m,y_m,z_m"));
    // 3 s at 0.1 s: 30 control steps, one row per body each.
    assert_eq!(csv.lines().count(), 1 + 30 * 2);
}

#[test]
fn an_interrupted_run_leaves_a_readable_partial_summary_and_trajectory() {
    let scenario = shoal::Model::load(repo("scenarios/crossing_obstacle.toml"), &[]).unwrap();
    let tmp = tempfile::tempdir().unwrap();
    let flag = Arc::new(AtomicBool::new(false));
    let setter = Arc::clone(&flag);
    let summary = shoal::run_model(
        &scenario,
        tmp.path(),
        shoal::run::RunOptions {
            interrupt: Some(flag),
            progress: Some(Box::new(move |done, _| {
                if done == 10 {
                    setter.store(true, Ordering::SeqCst);
                }
            })),
            ..Default::default()
        },
    )
    .unwrap();
    assert!(!summary.complete);
    assert_eq!(summary.control_steps, 10);
    let s = deterministic_summary(tmp.path());
    assert_eq!(s["status"], "interrupted");
    assert_eq!(s["complete"], false);
    let csv = std::fs::read_to_string(tmp.path().join("trajectory.csv")).unwrap();
    assert_eq!(csv.lines().count(), 1 + 10 * 2);
    let leftovers: Vec<_> = std::fs::read_dir(tmp.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().to_string())
        .filter(|n| n.starts_with(shoal::output::TEMP_PREFIX))
        .collect();
    assert!(leftovers.is_empty(), "temporary files left: {leftovers:?}");
}

#[test]
fn a_dumped_qp_resolves_to_the_same_solution_from_its_json_alone() {
    // Every step's VO row, and (vo_row_stride 4) every step up to Nc = 5, then 9, 13, 17, 20.
    for (stride, rows_per_plane) in [("1", 20), ("4", 9)] {
        resolve_a_dumped_qp(stride, rows_per_plane);
    }
}

fn resolve_a_dumped_qp(stride: &str, rows_per_plane: u64) {
    use clarabel::solver::{DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus};
    let tmp = tempfile::tempdir().unwrap();
    let stride_set = format!("controller.vo_row_stride={stride}");
    run_to(
        tmp.path(),
        "scenarios/paper/fig10_single_obstacle.toml",
        &[
            "--set",
            "duration_s=7",
            "--set",
            "variants=[]",
            "--set",
            &stride_set,
            "--dump-qp",
            "robot-1:60",
        ],
    );
    let text = std::fs::read_to_string(tmp.path().join("qp_robot-1_60.json")).unwrap();
    let d: serde_json::Value = serde_json::from_str(&text).unwrap();
    assert_eq!(d["status"], "Solved");
    // At t = 6 s the obstacle is within the threshold: the QP carries VO rows.
    let n_vo = d["n_vo"].as_u64().unwrap();
    assert!(n_vo >= 1, "expected VO rows: {}", d["n_vo"]);
    assert_eq!(d["vo_rows"].as_u64().unwrap(), n_vo * rows_per_plane);
    let (p, q, a, b, cones) = qp_problem(&d);
    let floats = |v: &serde_json::Value| -> Vec<f64> {
        v.as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().unwrap())
            .collect()
    };
    let settings = DefaultSettingsBuilder::default()
        .verbose(false)
        .build()
        .unwrap();
    let mut solver = DefaultSolver::new(&p, &q, &a, &b, &cones, settings).unwrap();
    solver.solve();
    assert!(matches!(
        solver.solution.status,
        SolverStatus::Solved | SolverStatus::AlmostSolved
    ));
    let x_dump = floats(&d["solution"]);
    let x = &solver.solution.x;
    assert_eq!(x.len(), x_dump.len());
    // Same optimum (the dump was solved with a looser gap tolerance).
    let obj = |x: &[f64]| {
        let mut px = vec![0.0; x.len()];
        for c in 0..p.n {
            for k in p.colptr[c]..p.colptr[c + 1] {
                let r = p.rowval[k];
                px[r] += p.nzval[k] * x[c];
                if r != c {
                    px[c] += p.nzval[k] * x[r];
                }
            }
        }
        0.5 * x.iter().zip(&px).map(|(a, b)| a * b).sum::<f64>()
            + q.iter().zip(x).map(|(a, b)| a * b).sum::<f64>()
    };
    let (f_dump, f_new) = (obj(&x_dump), obj(x));
    assert!(
        (f_dump - f_new).abs() <= 1e-4 * (1.0 + f_new.abs()),
        "{f_dump} vs {f_new}"
    );
    for (u, v) in x.iter().zip(&x_dump) {
        assert!((u - v).abs() < 1e-3, "{u} vs {v}");
    }
}

/// A QP dump's problem (`qp_<robot>_<step>.json`) as clarabel takes it: P (upper triangle), q,
/// A, b and the cones.
pub(crate) type QpParts = (
    clarabel::algebra::CscMatrix<f64>,
    Vec<f64>,
    clarabel::algebra::CscMatrix<f64>,
    Vec<f64>,
    Vec<clarabel::solver::SupportedConeT<f64>>,
);

/// Read the problem of a QP dump.
pub(crate) fn qp_problem(d: &serde_json::Value) -> QpParts {
    use clarabel::algebra::CscMatrix;
    use clarabel::solver::{NonnegativeConeT, SupportedConeT, ZeroConeT};
    let csc = |m: &serde_json::Value| {
        let v = |k: &str| m[k].as_array().unwrap().clone();
        CscMatrix::new(
            m["nrows"].as_u64().unwrap() as usize,
            m["ncols"].as_u64().unwrap() as usize,
            v("colptr")
                .iter()
                .map(|x| x.as_u64().unwrap() as usize)
                .collect(),
            v("rowval")
                .iter()
                .map(|x| x.as_u64().unwrap() as usize)
                .collect(),
            v("nzval").iter().map(|x| x.as_f64().unwrap()).collect(),
        )
    };
    let floats = |v: &serde_json::Value| -> Vec<f64> {
        v.as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().unwrap())
            .collect()
    };
    let p = csc(&d["p"]);
    // P is stored as its upper triangle.
    for c in 0..p.n {
        for k in p.colptr[c]..p.colptr[c + 1] {
            assert!(p.rowval[k] <= c);
        }
    }
    let a = csc(&d["a"]);
    let (q, b) = (floats(&d["q"]), floats(&d["b"]));
    let cones: Vec<SupportedConeT<f64>> = d["cones"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| {
            let dim = c["dim"].as_u64().unwrap() as usize;
            match c["kind"].as_str().unwrap() {
                "zero" => ZeroConeT(dim),
                "nonnegative" => NonnegativeConeT(dim),
                other => panic!("unexpected cone {other}"),
            }
        })
        .collect();
    (p, q, a, b, cones)
}

/// Issue 16: `-q` with `-v` was accepted (and meant nothing clear); it is a usage error.
#[test]
fn quiet_with_verbose_is_a_usage_error() {
    let out = shoal()
        .args(["-q", "-v", "validate", "scenarios/single_line.toml"])
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("cannot be used with"), "{stderr}");
}

/// Issue 16: of a multi-problem report only the first line said `error:`; every line does.
#[test]
fn every_line_of_a_multi_problem_report_says_error() {
    let out = shoal()
        .args(["validate", "tests/bad/duplicate_ids.toml"])
        .args(["--set", "duration_s=-1", "--set", "control_period_s=0"])
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&out.stderr);
    let lines: Vec<&str> = stderr.lines().collect();
    assert!(lines.len() >= 3, "{stderr}");
    assert!(lines.iter().all(|l| l.starts_with("error: ")), "{stderr}");
}
