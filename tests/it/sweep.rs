//! `shoal sweep` and `shoal merge`: the statistics do not depend on jobs or shards, an
//! interrupted sweep resumes only its missing cases, bad input exits 2, and `shoal check
//! --shard` splits a check into disjoint parts.

use std::collections::BTreeSet;
use std::path::Path;
use std::process::Output;

use shoal::sweep::report::{read_csv, SweepReport};
use shoal::sweep::{read_cases, CaseLine};

use crate::{repo, run_ok, shoal};

/// A small sweep: Fig 10 (two variants) cut to 4 s with noisy sensing, 2 grid values × 3 seeds
/// × 2 variants = 12 cases.
pub(crate) fn small_sweep_args() -> Vec<String> {
    [
        repo("scenarios/paper/fig10_single_obstacle.toml")
            .display()
            .to_string(),
        "--seeds".into(),
        "0..3".into(),
        "--grid".into(),
        "controller.vo_threshold_m=0.8,1.2".into(),
        "--set".into(),
        "duration_s=4".into(),
        "--set".into(),
        "sensing.mode=noisy".into(),
    ]
    .into()
}

fn sweep(args: &[String], extra: &[&str], out: &Path) -> Output {
    shoal()
        .arg("sweep")
        .args(args)
        .args(extra)
        .arg("--out")
        .arg(out)
        .output()
        .unwrap()
}

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).to_string()
}

fn read(p: &Path) -> String {
    std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

#[test]
fn sweep_statistics_are_byte_identical_for_any_jobs_and_sharded_then_merged() {
    let dir = tempfile::tempdir().unwrap();
    let args = small_sweep_args();
    let whole = dir.path().join("whole");
    let out = sweep(&args, &["--jobs", "2"], &whole);
    assert_eq!(out.status.code(), Some(0), "{}", text(&out.stderr));
    let table = text(&out.stdout);
    assert!(table.contains("12 of 12 cases"), "{table}");
    assert!(
        table.contains("fig10_single_obstacle-rs-ampc · controller.vo_threshold_m=1.2"),
        "{table}"
    );

    let serial = dir.path().join("serial");
    let out = sweep(&args, &["--jobs", "1", "--no-plots"], &serial);
    assert_eq!(out.status.code(), Some(0), "{}", text(&out.stderr));
    let mut shards = Vec::new();
    for i in 0..3 {
        let d = dir.path().join(format!("shard{i}"));
        let shard = format!("{i}/3");
        let out = sweep(&args, &["--jobs", "1", "--no-plots", "--shard", &shard], &d);
        assert_eq!(out.status.code(), Some(0), "{}", text(&out.stderr));
        // Round robin: shard i holds the cases with index % 3 == i.
        let indices: Vec<u64> = read_cases(&d).unwrap().iter().map(|c| c.index).collect();
        assert_eq!(indices.len(), 4, "{indices:?}");
        assert!(indices.iter().all(|k| k % 3 == i), "{indices:?}");
        shards.push(d);
    }
    let merged = dir.path().join("merged");
    let out = shoal()
        .arg("merge")
        .args(&shards)
        .arg("--out")
        .arg(&merged)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(0), "{}", text(&out.stderr));
    assert!(text(&out.stdout).contains("12 of 12 cases (0 found twice)"));
    for f in ["sweep.json", "sweep.csv"] {
        let a = read(&whole.join(f));
        assert_eq!(a, read(&serial.join(f)), "{f}: --jobs 2 against --jobs 1");
        assert_eq!(a, read(&merged.join(f)), "{f}: unsharded against merged");
    }
    // The wall-clock numbers are apart.
    let json = read(&whole.join("sweep.json"));
    for clock in ["wall_time", "real_time_factor", "p99_us", "p50_us"] {
        assert!(!json.contains(clock), "{clock} in sweep.json");
    }
    assert!(read(&whole.join("timing.json")).contains("qp_p99_us"));

    // The statistics are what the cases say: the mean and the worst of the tracking RMSE of
    // one group, from cases.jsonl by hand.
    let report: SweepReport = serde_json::from_str(&json).unwrap();
    assert_eq!(
        (report.cases, report.done, report.groups.len()),
        (12, 12, 4)
    );
    let g = &report.groups[1];
    assert_eq!(g.id.variant.as_deref(), Some("rs-ampc"));
    assert_eq!(g.id.grid[0].value, "0.8");
    let lines: Vec<CaseLine> = read_cases(&whole).unwrap();
    let mut rmse: Vec<(u64, f64)> = lines
        .iter()
        .filter(|l| l.group == g.id)
        .map(|l| (l.index, l.summary.robots[0].tracking_rmse_m))
        .collect();
    rmse.sort_by_key(|r| r.0);
    assert_eq!(rmse.len(), 3);
    let m = g.metric("tracking_rmse_m").unwrap();
    let mean = rmse.iter().map(|r| r.1).sum::<f64>() / 3.0;
    approx::assert_relative_eq!(m.mean.unwrap(), mean, max_relative = 1e-12);
    let worst = rmse
        .iter()
        .copied()
        .reduce(|a, b| if b.1 > a.1 { b } else { a })
        .unwrap();
    let w = m.worst.as_ref().unwrap();
    assert_eq!((w.index, w.value), (worst.0, Some(worst.1)));
    let [lo, hi] = m.ci95.unwrap();
    assert!(lo <= mean && mean <= hi && m.sd.unwrap() >= 0.0);
    let rate = g.rate("collision_free").unwrap();
    let [rlo, rhi] = rate.ci95.unwrap();
    assert!(rate.trials == 3 && rlo <= rate.value.unwrap() && rate.value.unwrap() <= rhi);
    // Cases are numbered file × grid point × seed × variant.
    let keys: Vec<&str> = {
        let mut l: Vec<&CaseLine> = lines.iter().collect();
        l.sort_by_key(|c| c.index);
        l.into_iter()
            .take(3)
            .map(|c| c.key.as_str())
            .collect::<Vec<_>>()
    }
    .into_iter()
    .collect();
    assert_eq!(
        keys,
        [
            "fig10_single_obstacle-moac-ampc-g0-seed0",
            "fig10_single_obstacle-rs-ampc-g0-seed0",
            "fig10_single_obstacle-moac-ampc-g0-seed1"
        ]
    );

    // The CSV reads back through its type; the worst cases are ready to replay.
    let rows = read_csv(&whole.join("sweep.csv")).unwrap();
    assert!(rows
        .iter()
        .any(|r| r.kind == "rate" && r.name == "assert_pass"));
    assert!(rows
        .iter()
        .any(|r| r.name == "min_clearance_m" && r.ci95_low.is_some()));
    let replay = w.replay.as_ref().unwrap();
    let script = whole.join(replay.trim_start_matches("sh "));
    assert!(
        read(&script).contains(&format!("--seed {}", w.seed)),
        "{replay}"
    );
    let scenario = shoal::Model::load(script.with_file_name("scenario.toml"), &[]).unwrap();
    assert!(scenario.variants().is_empty() && scenario.name().ends_with("rs-ampc"));
    assert_eq!(scenario.scenario().controller.vo_threshold_m, 0.8);
    // The report is one self-contained page.
    let html = read(&whole.join("report.html"));
    assert!(html.contains("data:image/png;base64,") && !html.contains("src=\"plots/"));
    assert!(
        whole.join("plots/rates.svg").is_file()
            && whole.join("plots/box_tracking_rmse_m.png").is_file()
    );
    assert!(!serial.join("report.html").exists(), "--no-plots");
    assert!(
        !whole.join("runs").exists(),
        "no run folders without --keep"
    );
}

#[test]
fn an_interrupted_sweep_resumes_only_its_missing_cases() {
    let dir = tempfile::tempdir().unwrap();
    let args = small_sweep_args();
    let d = dir.path().join("sw");
    let out = sweep(&args, &["--jobs", "2", "--no-plots", "--shard", "0/2"], &d);
    assert_eq!(out.status.code(), Some(0), "{}", text(&out.stderr));
    let full = read(&d.join("sweep.json"));
    // What a killed sweep leaves: some lines, the last one cut off mid-write.
    let log = read(&d.join("cases.jsonl"));
    let lines: Vec<&str> = log.lines().collect();
    assert_eq!(lines.len(), 6);
    let cut = format!("{}\n{}\n{}", lines[0], lines[3], &lines[4][..40]);
    std::fs::write(d.join("cases.jsonl"), cut).unwrap();

    // Without --resume the folder is refused, as is another sweep with it.
    let again = sweep(&args, &["--no-plots", "--shard", "0/2"], &d);
    assert_eq!(again.status.code(), Some(2));
    assert!(
        text(&again.stderr).contains("--resume"),
        "{}",
        text(&again.stderr)
    );
    let other = sweep(&args, &["--no-plots", "--shard", "1/2", "--resume"], &d);
    assert_eq!(other.status.code(), Some(2));
    assert!(
        text(&other.stderr).contains("another sweep"),
        "{}",
        text(&other.stderr)
    );

    let resumed = sweep(&args, &["--no-plots", "--shard", "0/2", "--resume"], &d);
    assert_eq!(resumed.status.code(), Some(0), "{}", text(&resumed.stderr));
    assert!(
        text(&resumed.stdout).contains("ran 4 cases")
            && text(&resumed.stdout).contains("(2 already there)"),
        "{}",
        text(&resumed.stdout)
    );
    let after: Vec<u64> = read_cases(&d).unwrap().iter().map(|c| c.index).collect();
    let unique: BTreeSet<u64> = after.iter().copied().collect();
    assert_eq!((after.len(), unique.len()), (6, 6), "{after:?}");
    assert_eq!(read(&d.join("sweep.json")), full);
    // --resume of a folder that has nothing yet starts it (a Slurm task's first try).
    let fresh = dir.path().join("fresh");
    let out = sweep(&args, &["--no-plots", "--shard", "1/4", "--resume"], &fresh);
    assert_eq!(out.status.code(), Some(0), "{}", text(&out.stderr));
    assert_eq!(read_cases(&fresh).unwrap().len(), 3);
    // A merge of an incomplete set says what is missing and exits 1.
    let merged = dir.path().join("merged");
    let out = shoal()
        .arg("merge")
        .args([&d, &fresh])
        .arg("--out")
        .arg(&merged)
        .arg("--no-plots")
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1), "{}", text(&out.stderr));
    assert!(
        text(&out.stderr).contains("3 cases missing"),
        "{}",
        text(&out.stderr)
    );
    let report: SweepReport = serde_json::from_str(&read(&merged.join("sweep.json"))).unwrap();
    assert_eq!(report.missing, vec![3, 7, 11]);
}

#[test]
fn bad_sweeps_exit_2_with_the_reason() {
    let dir = tempfile::tempdir().unwrap();
    let file = repo("scenarios/single_line.toml").display().to_string();
    for (args, says) in [
        (vec!["--grid", "seed=1,2"], "--seeds"),
        (vec!["--grid", "duration_s=-1,2"], "duration_s"),
        (vec!["--grid", "no_such_field=1"], "no_such_field"),
        (vec!["--seeds", "3..3"], "empty range"),
        (vec!["--shard", "2/2"], "I/N"),
    ] {
        let mut all = vec![file.clone()];
        all.extend(args.iter().map(|s| s.to_string()));
        let out = sweep(&all, &[], &dir.path().join("x"));
        assert_eq!(
            out.status.code(),
            Some(2),
            "{args:?}: {}",
            text(&out.stderr)
        );
        assert!(
            text(&out.stderr).contains(says),
            "{args:?}: {}",
            text(&out.stderr)
        );
        assert!(!text(&out.stderr).contains("panicked"));
    }
}

#[test]
fn check_shards_run_every_case_exactly_once() {
    let dir = tempfile::tempdir().unwrap();
    let file = repo("scenarios/paper/fig10_single_obstacle.toml");
    let cases = |shard: Option<&str>| -> Vec<String> {
        let mut cmd = shoal();
        cmd.arg("check")
            .arg(&file)
            .args([
                "--seeds",
                "0..3",
                "--set",
                "duration_s=2",
                "--jobs",
                "2",
                "--repro",
            ])
            .arg(dir.path().join("repro"));
        if let Some(s) = shard {
            cmd.args(["--shard", s]);
        }
        let out = cmd.output().unwrap();
        assert!(
            out.status.code().is_some_and(|c| c <= 1),
            "{}",
            text(&out.stderr)
        );
        let mut names: Vec<String> = text(&out.stdout)
            .lines()
            .filter_map(|l| l.split_whitespace().next())
            .filter(|w| w.contains("-seed"))
            .map(str::to_string)
            .collect();
        names.dedup();
        names
    };
    let all = cases(None);
    assert_eq!(all.len(), 6, "{all:?}");
    let parts: Vec<Vec<String>> = (0..4).map(|i| cases(Some(&format!("{i}/4")))).collect();
    assert_eq!(parts[0], [all[0].clone(), all[4].clone()]);
    let mut union: Vec<String> = parts.concat();
    union.sort();
    let mut sorted = all.clone();
    sorted.sort();
    assert_eq!(union, sorted);
}

#[test]
fn the_slurm_scripts_run_the_shards_and_merge_after_them() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("sw");
    let scripts = dir.path().join("slurm");
    let args = small_sweep_args();
    let run = run_ok(
        shoal()
            .arg("sweep")
            .args(&args)
            .arg("--out")
            .arg(&out)
            .arg("--slurm")
            .arg(&scripts)
            .args(["--shards", "5", "--partition", "debug", "--time", "0:30:00"])
            .args(["--cpus-per-task", "2", "--sbatch-arg=--mem=2G"]),
    );
    assert!(
        text(&run.stdout).contains("12 cases in 5 shards"),
        "{}",
        text(&run.stdout)
    );
    assert!(!out.exists(), "--slurm runs nothing");
    let array = read(&scripts.join("sweep.sbatch"));
    for want in [
        "#SBATCH --array=0-4",
        "#SBATCH --partition=debug",
        "#SBATCH --time=0:30:00",
        "#SBATCH --cpus-per-task=2",
        "#SBATCH --mem=2G",
        "--shard \"$SLURM_ARRAY_TASK_ID/5\"",
        "--grid controller.vo_threshold_m=0.8,1.2 ",
        "--seeds 0..3",
    ] {
        assert!(array.contains(want), "{want}:\n{array}");
    }
    let merge = read(&scripts.join("merge.sbatch"));
    assert!(merge.contains("/shards/4 --out"), "{merge}");
    assert!(read(&scripts.join("submit.sh")).contains("afterok"));
}

#[test]
fn a_case_run_in_memory_has_the_summary_of_its_run_folder() {
    // `shoal check` and `shoal sweep` run cases without files unless asked to keep them.
    let path = repo("scenarios/paper/fig10_single_obstacle.toml");
    let base =
        shoal::Model::load(&path, &[("duration_s", "3"), ("sensing.mode", "noisy")]).unwrap();
    let model = base.variant(&base.variants()[1]).unwrap();
    let case = shoal::check::Case {
        key: "k".into(),
        file: path,
        scenario_name: base.name().into(),
        variant: Some("rs-ampc".into()),
        seed: model.seed(),
        limits: model.scenario().assert.resolve(Some("rs-ampc")),
        model,
    };
    let dir = tempfile::tempdir().unwrap();
    let strip = crate::deterministic_summary;
    let memory = shoal::check::run_case(&case, None, None);
    let folder = shoal::check::run_case(&case, Some(dir.path()), None);
    assert!(dir.path().join("summary.json").is_file());
    assert_eq!(
        strip(memory.summary.as_ref().unwrap()),
        strip(folder.summary.as_ref().unwrap())
    );
    assert_eq!(memory.assertions, folder.assertions);
}

#[test]
fn regression_a_second_sweep_into_a_folder_in_use_is_refused() {
    // The sweep folder used to take no lock: two sweeps (or a sweep and `--resume`) could
    // append to the same cases.jsonl at once.
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("s");
    std::fs::create_dir(&out).unwrap();
    let held = shoal::output::RunFolder::open(&out, false).unwrap();
    let r = sweep(&small_sweep_args(), &["--no-plots"], &out);
    assert!(!r.status.success());
    let err = text(&r.stderr);
    assert!(err.contains("in use by process"), "{err}");
    assert!(!err.contains("panicked"), "{err}");
    assert!(!out.join("cases.jsonl").exists());
    drop(held);
    let r = sweep(&small_sweep_args(), &["--no-plots"], &out);
    assert!(r.status.success(), "{}", text(&r.stderr));
}
