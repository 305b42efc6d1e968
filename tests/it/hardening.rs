//! Regression tests of issue 12, one per case a hostile or careless user found: nothing fed to
//! shoal crashes it, hangs it, escapes its folder or loses a run. Each drives the binary as a
//! user would (`SHOAL_TEST_BIN` points them at another build, e.g. the 140236e baseline they
//! fail on), under a generous time and memory cap so that a hang or a runaway allocation fails
//! the test instead of stalling the suite. Named after what broke.

use std::io::Read;
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use crate::repo;
use crate::shoal;

/// Generous caps: far above what the commands take, there only to turn a hang or a runaway
/// allocation into a failure.
const CAP: Duration = Duration::from_secs(120);
const MEMORY_CAP_KB: u64 = 4 * 1024 * 1024;

/// How a capped command ended.
pub(crate) struct Ended {
    /// None: killed by the cap (or a signal).
    pub code: Option<i32>,
    pub stdout: String,
    pub stderr: String,
    pub timed_out: bool,
}

impl Ended {
    pub fn assert_no_crash(&self, what: &str) {
        assert!(
            !self.timed_out,
            "{what}: hung past the cap\n{}",
            self.stderr
        );
        assert!(
            self.code.is_some(),
            "{what}: killed by a signal (abort, out of memory)\n{}",
            self.stderr
        );
        assert!(
            !self.stderr.contains("panicked") && !self.stderr.contains("memory allocation"),
            "{what}: {}",
            self.stderr
        );
    }
}

/// The shoal command `args` under `ulimit -v` (memory) with `SIGXFSZ` ignored.
fn capped_command(args: &[&str], extra_ulimit: &str) -> Command {
    capped_command_kb(args, MEMORY_CAP_KB, extra_ulimit)
}

fn capped_command_kb<S: AsRef<std::ffi::OsStr>>(
    args: &[S],
    memory_kb: u64,
    extra_ulimit: &str,
) -> Command {
    let bin = shoal().get_program().to_owned();
    let mut c = Command::new("sh");
    c.arg("-c")
        .arg(format!(
            "trap '' XFSZ; ulimit -v {memory_kb}; {extra_ulimit} exec \"$0\" \"$@\""
        ))
        .arg(bin)
        .args(args)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .env("XDG_RUNTIME_DIR", std::env::temp_dir());
    c
}

fn wait_capped(mut child: Child, cap: Duration) -> Ended {
    let started = Instant::now();
    let mut stdout = child.stdout.take().unwrap();
    let mut stderr = child.stderr.take().unwrap();
    let out_thread = std::thread::spawn(move || {
        let mut s = String::new();
        let _ = stdout.read_to_string(&mut s);
        s
    });
    let err_thread = std::thread::spawn(move || {
        let mut s = String::new();
        let _ = stderr.read_to_string(&mut s);
        s
    });
    let mut timed_out = false;
    let status = loop {
        if let Some(status) = child.try_wait().unwrap() {
            break status;
        }
        if started.elapsed() > cap {
            timed_out = true;
            let _ = child.kill();
            break child.wait().unwrap();
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    Ended {
        code: status.code(),
        stdout: out_thread.join().unwrap(),
        stderr: err_thread.join().unwrap(),
        timed_out,
    }
}

/// Run shoal with `args` under the caps.
fn capped(args: &[&str]) -> Ended {
    wait_capped(capped_command(args, "").spawn().unwrap(), CAP)
}

/// Run shoal with `args` under the time cap and `memory_kb` of address space.
pub(crate) fn capped_with(args: &[String], memory_kb: u64) -> Ended {
    wait_capped(capped_command_kb(args, memory_kb, "").spawn().unwrap(), CAP)
}

/// `shoal validate FILE --set ...` must refuse it with exit 2 and a located message naming
/// `field`, without crashing.
fn refused(file: &str, sets: &[&str], field: &str) -> Ended {
    let f = repo(file);
    let mut args = vec!["validate", f.to_str().unwrap()];
    for s in sets {
        args.push("--set");
        args.push(s);
    }
    let e = capped(&args);
    e.assert_no_crash(&format!("{sets:?}"));
    assert_eq!(e.code, Some(2), "{sets:?} accepted: {}", e.stderr);
    assert!(
        e.stderr.contains(field),
        "{sets:?}: no `{field}` in\n{}",
        e.stderr
    );
    e
}

/// `shoal run` into `out` with `args` under the caps.
fn run(out: &Path, file: &str, args: &[&str]) -> Ended {
    let f = repo(file);
    let mut all = vec![
        "run",
        "--quiet",
        "--out",
        out.to_str().unwrap(),
        f.to_str().unwrap(),
    ];
    all.extend_from_slice(args);
    capped(&all)
}

fn summary(dir: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap()
}

// --- Panics ---------------------------------------------------------------------------------

#[test]
fn open_water_robot_at_f32_overflowing_coordinates_is_refused_not_a_plot_panic() {
    refused(
        "scenarios/single_line.toml",
        &["robots[0].start_m=[0, 1e39, -0.5]"],
        "robots[0].start_m[1]",
    );
    // And as a run (which plotted it and panicked).
    let tmp = tempfile::tempdir().unwrap();
    let e = run(
        &tmp.path().join("out"),
        "scenarios/single_line.toml",
        &["--set", "robots[0].start_m=[0, 1e39, -0.5]"],
    );
    e.assert_no_crash("run");
    assert_eq!(e.code, Some(2), "{}", e.stderr);
}

#[test]
fn plot_of_a_folder_with_non_finite_or_f32_overflowing_values_is_refused_not_a_panic() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("run");
    let e = run(
        &dir,
        "scenarios/single_line.toml",
        &["--set", "duration_s=1", "--no-plots"],
    );
    assert_eq!(e.code, Some(0), "{}", e.stderr);
    let csv = std::fs::read_to_string(dir.join("trajectory.csv")).unwrap();
    for bad in ["1e39", "NaN", "inf", "1e300"] {
        // The y of the last row's position.
        let mut lines: Vec<String> = csv.lines().map(str::to_string).collect();
        let last = lines.len() - 1;
        let mut fields: Vec<String> = lines[last].split(',').map(str::to_string).collect();
        fields[4] = bad.to_string();
        lines[last] = fields.join(",");
        std::fs::write(dir.join("trajectory.csv"), lines.join("\n") + "\n").unwrap();
        let e = capped(&["plot", dir.to_str().unwrap()]);
        e.assert_no_crash(bad);
        assert_eq!(e.code, Some(2), "{bad}: {}", e.stderr);
    }
}

// --- Aborts: out of memory ------------------------------------------------------------------

#[test]
fn truth_mode_draws_no_tracker_templates_for_a_huge_far_obstacle() {
    // A 500 m obstacle far away: its disc template alone was ~40 GB, built even in truth mode.
    let tmp = tempfile::tempdir().unwrap();
    let e = run(
        &tmp.path().join("out"),
        "scenarios/single_line.toml",
        &[
            "--no-plots",
            "--set",
            "duration_s=1",
            "--set",
            "obstacles[0]={radius_m=500, path={start_m=[0,-900,-0.5], end_m=[0,-950,-0.5], speed_mps=0.1}}",
        ],
    );
    e.assert_no_crash("run");
    assert_eq!(e.code, Some(0), "{}", e.stderr);
    assert_eq!(summary(&tmp.path().join("out"))["status"], "complete");
}

#[test]
fn camera_field_of_view_too_narrow_for_the_tracker_templates_is_refused() {
    // In truth mode the camera is not used: a tiny field of view is harmless.
    let tmp = tempfile::tempdir().unwrap();
    let e = run(
        &tmp.path().join("out"),
        "scenarios/single_line.toml",
        &[
            "--no-plots",
            "--set",
            "duration_s=1",
            "--set",
            "sensing.camera.fov_deg=0.001",
        ],
    );
    e.assert_no_crash("truth");
    assert_eq!(e.code, Some(0), "{}", e.stderr);
    // In camera mode the robot's marker would be a disc wider than the image.
    refused(
        "scenarios/single_line.toml",
        &["sensing.camera.fov_deg=0.001", "sensing.mode=camera"],
        "robots[0].start_m",
    );
}

#[test]
fn gust_rate_that_grows_the_gust_list_without_bound_is_refused() {
    refused(
        "scenarios/single_line.toml",
        &["currents.gusts.rate_hz=1e38"],
        "currents.gusts.rate_hz",
    );
    refused(
        "scenarios/single_line.toml",
        &["currents.gusts={rate_hz = 100.0, duration_s = 1e6}"],
        "currents.gusts.duration_s",
    );
}

#[test]
fn check_seed_range_is_bounded_before_anything_is_allocated() {
    let f = repo("scenarios/single_line.toml");
    let e = capped(&["check", f.to_str().unwrap(), "--seeds", "0..100000000000"]);
    e.assert_no_crash("check");
    assert_eq!(e.code, Some(2), "{}", e.stderr);
    assert!(e.stderr.contains("--seeds"), "{}", e.stderr);
}

// --- Hangs ----------------------------------------------------------------------------------

#[test]
fn physics_step_too_small_to_ever_finish_is_refused() {
    refused(
        "scenarios/single_line.toml",
        &["physics_dt_s=1e-300", "control_period_s=1e-299"],
        "physics_dt_s",
    );
    // Ten million steps is the most a run may take.
    refused(
        "scenarios/single_line.toml",
        &[
            "physics_dt_s=1e-5",
            "control_period_s=1e-4",
            "duration_s=1000",
        ],
        "duration_s",
    );
}

#[test]
fn formation_centre_far_away_is_refused_not_a_hang_in_reference_length() {
    refused(
        "scenarios/paper/fig12_formation.toml",
        &[
            "formation.center.kind=line",
            "formation.center.end_m=[1e6, 0, -2]",
        ],
        "formation.center.end_m[0]",
    );
}

#[test]
fn slow_formation_centre_sets_up_in_bounded_time() {
    // A centre that moves for 1e7 s: its length was summed over 1e9 samples before the run.
    let tmp = tempfile::tempdir().unwrap();
    let e = run(
        &tmp.path().join("out"),
        "scenarios/paper/fig12_formation.toml",
        &[
            "--no-plots",
            "--set",
            "duration_s=0.5",
            "--set",
            "formation.center={kind = \"line\", start_m = [0.0, 3.0, -0.5], end_m = [1000.0, 3.0, -0.5], speed_mps = 0.0001}",
        ],
    );
    e.assert_no_crash("run");
    assert_eq!(e.code, Some(0), "{}", e.stderr);
}

#[test]
fn obstacle_speed_change_period_below_the_physics_step_is_refused() {
    refused(
        "scenarios/crossing_obstacle.toml",
        &["obstacles[0].path.speed_change_period_s=1e-308"],
        "obstacles[0].path.speed_change_period_s",
    );
}

#[test]
fn formation_offsets_of_1e308_are_refused_not_a_plot_hang() {
    refused(
        "scenarios/paper/fig12_formation.toml",
        &["formation.offsets_m=[[0,0,0],[1e308,0,0],[-1,-2,0]]"],
        "formation.offsets_m[1][0]",
    );
}

/// Start `shoal args...` (no caps on memory), wait until `ready` holds, send `signal`.
fn start_then_signal(args: &[&str], ready: impl Fn() -> bool, signal: &str) -> Ended {
    let child = capped_command(args, "").spawn().unwrap();
    let pid = child.id();
    let started = Instant::now();
    while !ready() {
        assert!(started.elapsed() < CAP, "never got ready");
        std::thread::sleep(Duration::from_millis(50));
    }
    let status = Command::new("kill")
        .args([&format!("-{signal}"), &pid.to_string()])
        .status()
        .unwrap();
    assert!(status.success());
    wait_capped(child, CAP)
}

#[test]
fn sigint_sigterm_and_sighup_end_a_run_interrupted_with_whole_rows() {
    for signal in ["INT", "TERM", "HUP"] {
        let tmp = tempfile::tempdir().unwrap();
        let out = tmp.path().join("out");
        let f = repo("scenarios/crossing_obstacle.toml");
        let args = [
            "run",
            "--quiet",
            "--out",
            out.to_str().unwrap(),
            f.to_str().unwrap(),
            "--set",
            "duration_s=3000",
        ];
        let summary_file = out.join("summary.json");
        let e = start_then_signal(&args, || summary_file.exists(), signal);
        assert!(!e.timed_out, "{signal}: the run went on");
        assert_eq!(e.code, Some(1), "{signal}: {}", e.stderr);
        let s = summary(&out);
        assert_eq!(s["status"], "interrupted", "{signal}");
        let rows = shoal::output::read_trajectory(&out.join("trajectory.csv")).unwrap();
        assert!(
            !rows.is_empty() && rows.len().is_multiple_of(2),
            "{signal}: whole steps of 2 bodies"
        );
        assert!(
            !out.join("plots").exists(),
            "{signal}: plotted after the signal"
        );
    }
}

#[test]
fn frames_is_ended_by_sigterm_as_interrupted() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("frames");
    let f = repo("scenarios/crossing_obstacle.toml");
    let args = [
        "frames",
        "--out",
        out.to_str().unwrap(),
        f.to_str().unwrap(),
        "--every",
        "1000000",
        "--set",
        "duration_s=3000",
        "--set",
        "sensing.camera.renderer=raycast",
        "--set",
        "sensing.camera.width_px=64",
        "--set",
        "sensing.camera.height_px=64",
    ];
    let coco = out.join("coco.json");
    let e = start_then_signal(&args, || coco.exists(), "TERM");
    assert!(!e.timed_out);
    assert_eq!(e.code, Some(1), "{}{}", e.stdout, e.stderr);
    assert!(e.stdout.contains("interrupted"), "{}", e.stdout);
}

#[test]
fn check_is_interrupted_by_sigint_marks_unfinished_cases_and_exits_non_zero() {
    let tmp = tempfile::tempdir().unwrap();
    let cases = tmp.path().join("cases");
    let repro = tmp.path().join("repro");
    let f = repo("scenarios/crossing_obstacle.toml");
    let args = [
        "check",
        f.to_str().unwrap(),
        "--seeds",
        "0..4",
        "--jobs",
        "1",
        "--set",
        "duration_s=3000",
        "--out",
        cases.to_str().unwrap(),
        "--repro",
        repro.to_str().unwrap(),
    ];
    let first = cases.join("crossing_obstacle-seed0").join("summary.json");
    let e = start_then_signal(&args, || first.exists(), "INT");
    assert!(!e.timed_out, "check went on after SIGINT");
    assert_eq!(e.code, Some(1), "{}{}", e.stdout, e.stderr);
    assert!(e.stdout.contains("interrupted"), "{}", e.stdout);
    assert!(!e.stdout.contains("0 failed"), "{}", e.stdout);
    assert_eq!(summary(first.parent().unwrap())["status"], "interrupted");
    // The cases that never started are not run (no folder) and marked.
    assert!(!cases.join("crossing_obstacle-seed3").exists());
    assert!(e.stdout.contains("not run"), "{}", e.stdout);
}

// --- Super-quadratic validation -------------------------------------------------------------

fn robots_at_one_point(n: usize) -> String {
    let mut text = String::from("name = \"crowd\"\nduration_s = 1.0\n[pool]\nkind = \"open\"\n");
    for _ in 0..n {
        text.push_str("[[robots]]\nstart_m = [0.0, 0.0, -0.5]\n");
    }
    text
}

#[test]
fn hundreds_of_robots_at_one_point_are_reported_in_a_bounded_list() {
    let tmp = tempfile::tempdir().unwrap();
    let file = tmp.path().join("crowd.toml");
    std::fs::write(&file, robots_at_one_point(200)).unwrap();
    let e = capped(&["validate", file.to_str().unwrap()]);
    e.assert_no_crash("200 robots");
    assert_eq!(e.code, Some(2));
    // 19 900 overlaps: the first hundred are listed, the rest counted.
    assert!(
        e.stderr.lines().count() <= 102,
        "{} lines",
        e.stderr.lines().count()
    );
    assert!(e.stderr.contains("more problems"), "{}", e.stderr);
    std::fs::write(&file, robots_at_one_point(1000)).unwrap();
    let e = capped(&["validate", file.to_str().unwrap()]);
    e.assert_no_crash("1000 robots");
    assert_eq!(e.code, Some(2));
    assert!(e.stderr.contains("at most 256"), "{}", e.stderr);
}

#[test]
fn a_10_mb_scenario_file_is_refused_before_it_is_parsed() {
    let tmp = tempfile::tempdir().unwrap();
    let file = tmp.path().join("huge.toml");
    let text = robots_at_one_point(270_000);
    assert!(text.len() > 10_000_000);
    std::fs::write(&file, text).unwrap();
    let e = capped(&["validate", file.to_str().unwrap()]);
    e.assert_no_crash("10 MB");
    assert_eq!(e.code, Some(2));
    assert!(e.stderr.contains("(file)"), "{}", e.stderr);
    // An endless file is not read to its end.
    let e = capped(&["validate", "/dev/zero"]);
    e.assert_no_crash("/dev/zero");
    assert_eq!(e.code, Some(2));
}

// --- Outputs that escape or lie -------------------------------------------------------------

#[test]
fn dump_qp_of_a_robot_id_with_path_separators_stays_inside_out() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("a").join("b").join("c").join("out");
    let e = run(
        &out,
        "scenarios/crossing_obstacle.toml",
        &[
            "--no-plots",
            "--set",
            "duration_s=1",
            "--set",
            "controller.kind=moac-ampc",
            "--set",
            "robots[0].id=x/../../../escaped",
            "--dump-qp",
            "x/../../../escaped:3",
        ],
    );
    e.assert_no_crash("run");
    assert_eq!(e.code, Some(0), "{}", e.stderr);
    let mut outside = Vec::new();
    let mut stack = vec![tmp.path().to_path_buf()];
    while let Some(d) = stack.pop() {
        for entry in std::fs::read_dir(&d).unwrap() {
            let p = entry.unwrap().path();
            if p.starts_with(&out) {
                continue;
            }
            if p.is_dir() {
                stack.push(p);
            } else {
                outside.push(p);
            }
        }
    }
    assert!(outside.is_empty(), "written outside --out: {outside:?}");
    let dumps: Vec<String> = std::fs::read_dir(&out)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().to_string())
        .filter(|n| n.starts_with("qp_"))
        .collect();
    assert_eq!(dumps.len(), 1, "{dumps:?}");
}

#[cfg(unix)]
#[test]
fn temp_files_are_not_followed_through_symlinks_planted_under_their_names() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("out");
    let e = run(
        &out,
        "scenarios/single_line.toml",
        &["--no-plots", "--set", "duration_s=1"],
    );
    assert_eq!(e.code, Some(0), "{}", e.stderr);
    let victim = tmp.path().join("victim");
    std::fs::write(&victim, "precious").unwrap();
    for name in [
        "scenario.toml.tmp",
        "summary.json.tmp",
        "trajectory.csv.partial",
        ".shoal-summary.json.tmp",
    ] {
        std::os::unix::fs::symlink(&victim, out.join(name)).unwrap();
    }
    let e = run(
        &out,
        "scenarios/single_line.toml",
        &["--no-plots", "--set", "duration_s=1"],
    );
    e.assert_no_crash("second run");
    assert_eq!(e.code, Some(0), "{}", e.stderr);
    assert_eq!(std::fs::read_to_string(&victim).unwrap(), "precious");
    assert_eq!(summary(&out)["status"], "complete");
}

#[test]
fn a_second_run_into_a_folder_in_use_is_refused_and_mixes_nothing() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("out");
    let f = repo("scenarios/crossing_obstacle.toml");
    let mut first = capped_command(
        &[
            "run",
            "--quiet",
            "--no-plots",
            "--out",
            out.to_str().unwrap(),
            f.to_str().unwrap(),
            "--seed",
            "2",
            "--set",
            "duration_s=3000",
        ],
        "",
    )
    .spawn()
    .unwrap();
    let started = Instant::now();
    while !out.join("summary.json").exists() {
        assert!(started.elapsed() < CAP);
        std::thread::sleep(Duration::from_millis(50));
    }
    let second = run(&out, "scenarios/crossing_obstacle.toml", &["--seed", "4"]);
    second.assert_no_crash("second");
    assert_ne!(second.code, Some(0), "the second run went ahead");
    assert!(second.stderr.contains("in use"), "{}", second.stderr);
    let _ = Command::new("kill")
        .args(["-INT", &first.id().to_string()])
        .status();
    let status = first.wait().unwrap();
    assert_eq!(status.code(), Some(1));
    let s = summary(&out);
    assert_eq!(s["seed"], 2);
    let toml = std::fs::read_to_string(out.join("scenario.toml")).unwrap();
    assert!(toml.contains("seed = 2"));
}

#[test]
fn a_second_run_removes_the_first_runs_frames_tracker_and_camera_topics() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("out");
    let camera = [
        "--no-plots",
        "--set",
        "duration_s=1",
        "--set",
        "sensing.mode=camera",
        "--set",
        "sensing.camera.renderer=raycast",
        "--set",
        "sensing.camera.width_px=256",
        "--set",
        "sensing.camera.height_px=256",
        "--frames-every",
        "2",
    ];
    let e = run(&out, "scenarios/crossing_obstacle.toml", &camera);
    assert_eq!(e.code, Some(0), "{}", e.stderr);
    assert!(out.join("frames").is_dir() && out.join("tracker.csv").is_file());
    let e = run(
        &out,
        "scenarios/crossing_obstacle.toml",
        &[
            "--no-plots",
            "--mcap",
            "--set",
            "duration_s=1",
            "--set",
            "sensing.mode=truth",
        ],
    );
    assert_eq!(e.code, Some(0), "{}", e.stderr);
    assert!(
        !out.join("frames").exists(),
        "the first run's frames/ stayed"
    );
    assert!(
        !out.join("tracker.csv").exists(),
        "the first run's tracker.csv stayed"
    );
    let bytes = std::fs::read(out.join("run.mcap")).unwrap();
    let summary = ::mcap::Summary::read(&bytes).unwrap().unwrap();
    for c in summary.channels.values() {
        assert!(
            !c.topic.starts_with("/camera") && !c.topic.ends_with("camera_fix"),
            "old camera topic {}",
            c.topic
        );
    }
}

#[test]
fn a_foreign_non_empty_folder_is_refused_without_force() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("mine");
    std::fs::create_dir_all(&out).unwrap();
    std::fs::write(out.join("notes.txt"), "mine").unwrap();
    let e = run(
        &out,
        "scenarios/single_line.toml",
        &["--no-plots", "--set", "duration_s=1"],
    );
    assert_eq!(e.code, Some(2), "{}", e.stderr);
    assert!(e.stderr.contains("--force"), "{}", e.stderr);
    let e = run(
        &out,
        "scenarios/single_line.toml",
        &["--no-plots", "--force", "--set", "duration_s=1"],
    );
    assert_eq!(e.code, Some(0), "{}", e.stderr);
    assert_eq!(
        std::fs::read_to_string(out.join("notes.txt")).unwrap(),
        "mine"
    );
}

#[test]
fn ids_with_commas_and_quotes_round_trip_through_the_csv_and_newlines_are_refused() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("out");
    let e = run(
        &out,
        "scenarios/crossing_obstacle.toml",
        &[
            "--set",
            "duration_s=1",
            "--set",
            "robots[0].id=\"robot,one\"",
            "--set",
            "obstacles[0].id='say \"hi\"'",
        ],
    );
    e.assert_no_crash("run");
    assert_eq!(e.code, Some(0), "{}", e.stderr);
    assert!(!e.stderr.contains("warning"), "{}", e.stderr);
    let rows = shoal::output::read_trajectory(&out.join("trajectory.csv")).unwrap();
    assert!(rows.iter().any(|r| r.id == "robot,one"));
    assert!(rows.iter().any(|r| r.id == "say \"hi\""));
    assert!(out.join("report.html").is_file());
    refused(
        "scenarios/crossing_obstacle.toml",
        &["robots[0].id=\"two\\nlines\""],
        "robots[0].id",
    );
}

#[cfg(unix)]
#[test]
fn replay_sh_does_not_run_a_line_break_in_the_scenario_path() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("x\ntouch PWNED\n");
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("must_fail.toml");
    let text = std::fs::read_to_string(repo("tests/must_fail/crossing_no_avoidance.toml")).unwrap();
    std::fs::write(&file, text).unwrap();
    let repro = tmp.path().join("repro");
    let e = capped(&[
        "check",
        file.to_str().unwrap(),
        "--repro",
        repro.to_str().unwrap(),
    ]);
    e.assert_no_crash("check");
    assert_eq!(e.code, Some(1), "{}", e.stderr);
    let script = repro.join("crossing_no_avoidance-seed1").join("replay.sh");
    let status = Command::new("sh")
        .arg(&script)
        .current_dir(tmp.path())
        .env("SHOAL", "true")
        .status()
        .unwrap();
    assert!(status.success());
    assert!(
        !tmp.path().join("PWNED").exists(),
        "replay.sh ran a line of the path"
    );
    assert!(!script.parent().unwrap().join("PWNED").exists());
}

#[cfg(unix)]
#[test]
fn a_write_error_mid_run_marks_the_run_failed_with_whole_rows() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("out");
    let f = repo("scenarios/crossing_obstacle.toml");
    // Files may grow to 256 KiB (ulimit -f counts 512-byte blocks): the trajectory outgrows it.
    let e = wait_capped(
        capped_command(
            &[
                "run",
                "--quiet",
                "--no-plots",
                "--out",
                out.to_str().unwrap(),
                f.to_str().unwrap(),
                "--set",
                "duration_s=200",
            ],
            "ulimit -f 512;",
        )
        .spawn()
        .unwrap(),
        CAP,
    );
    e.assert_no_crash("run");
    assert_eq!(e.code, Some(1), "{}", e.stderr);
    let s = summary(&out);
    assert_eq!(s["status"], "failed");
    assert!(
        s["stop_reason"]
            .as_str()
            .unwrap()
            .contains("trajectory.csv"),
        "{s}"
    );
    let rows = shoal::output::read_trajectory(&out.join("trajectory.csv")).unwrap();
    assert!(!rows.is_empty());
    let text = std::fs::read_to_string(out.join("trajectory.csv")).unwrap();
    assert!(text.ends_with('\n'), "a cut row");
}

// --- Accepted but meaningless ---------------------------------------------------------------

#[test]
fn start_yaw_of_1e308_is_refused_not_a_nan_yaw_in_every_row() {
    refused(
        "scenarios/single_line.toml",
        &["robots[0].yaw_rad=1e308"],
        "robots[0].yaw_rad",
    );
}

#[test]
fn pool_longer_than_f32_resolves_is_refused_not_spurious_wall_contacts() {
    refused(
        "scenarios/crossing_obstacle.toml",
        &["pool.length_m=1e38"],
        "pool.length_m",
    );
}

#[test]
fn tracker_fields_documented_at_least_one_or_ordered_are_refused() {
    for (set, field) in [
        ("sensing.tracker.acquire_stride_px=0", "acquire_stride_px"),
        (
            "sensing.tracker.area_ratio_range=[1.6, 0.7]",
            "area_ratio_range",
        ),
        ("sensing.filter.lost_after_frames=0", "lost_after_frames"),
        (
            "sensing.tracker.morphology_radius_px=200",
            "morphology_radius_px",
        ),
    ] {
        refused("scenarios/pool_formation.toml", &[set], field);
    }
}

#[test]
fn check_jobs_beyond_a_thread_per_job_are_refused() {
    let f = repo("scenarios/single_line.toml");
    let e = capped(&["check", f.to_str().unwrap(), "--jobs", "100000"]);
    e.assert_no_crash("jobs");
    assert_eq!(e.code, Some(2), "{}", e.stderr);
    // Refused as an argument, before any thread is started.
    assert!(e.stderr.contains("1..=256"), "{}", e.stderr);
}

// --- Interop --------------------------------------------------------------------------------

/// The ROS 2 topic name rules (design article "Topic and Service name mapping to DDS", rcl's
/// `rcl_validate_topic_name` and rmw's fully-qualified check): absolute, tokens of
/// `[A-Za-z0-9_]` not starting with a digit, no empty token (`//`), no trailing `/`, no `__`,
/// at most 255 characters.
fn ros2_topic_problem(topic: &str) -> Option<String> {
    if !topic.starts_with('/') {
        return Some("not absolute".into());
    }
    if topic.len() > 255 {
        return Some("longer than 255".into());
    }
    if topic.ends_with('/') {
        return Some("ends with /".into());
    }
    if topic.contains("__") {
        return Some("repeated underscores".into());
    }
    for token in topic[1..].split('/') {
        if token.is_empty() {
            return Some("empty token".into());
        }
        if token.starts_with(|c: char| c.is_ascii_digit()) {
            return Some(format!("token `{token}` starts with a digit"));
        }
        if let Some(c) = token
            .chars()
            .find(|c| !(c.is_ascii_alphanumeric() || *c == '_'))
        {
            return Some(format!("`{c}` is not allowed"));
        }
    }
    None
}

#[test]
fn ros2_topic_rules_check_themselves() {
    assert_eq!(ros2_topic_problem("/robot_1/odom"), None);
    for bad in [
        "/robot-1/odom",
        "robot/odom",
        "/1robot/odom",
        "/a//b",
        "/a/",
        "/a__b",
    ] {
        assert!(ros2_topic_problem(bad).is_some(), "{bad}");
    }
}

#[test]
fn mcap_topics_are_ros2_legal_and_the_id_to_name_mapping_is_in_the_metadata() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("out");
    let e = run(
        &out,
        "scenarios/crossing_obstacle.toml",
        &[
            "--no-plots",
            "--mcap",
            "--set",
            "duration_s=1",
            "--set",
            "robots[0].id=Robot-1",
            "--set",
            "obstacles[0].id=2nd obstacle",
        ],
    );
    assert_eq!(e.code, Some(0), "{}", e.stderr);
    let bytes = std::fs::read(out.join("run.mcap")).unwrap();
    let summary = ::mcap::Summary::read(&bytes).unwrap().unwrap();
    assert!(!summary.channels.is_empty());
    for c in summary.channels.values() {
        assert_eq!(ros2_topic_problem(&c.topic), None, "{}", c.topic);
    }
    let mut mapping = None;
    for record in ::mcap::read::LinearReader::new(&bytes).unwrap() {
        if let ::mcap::records::Record::Metadata(m) = record.unwrap() {
            if m.name == "shoal.ros_names" {
                mapping = Some(m.metadata);
            }
        }
    }
    let mapping = mapping.expect("no shoal.ros_names metadata");
    assert_eq!(mapping.get("Robot-1").map(String::as_str), Some("robot_1"));
    assert_eq!(
        mapping.get("2nd obstacle").map(String::as_str),
        Some("b_2nd_obstacle")
    );
}

/// Where the camera of `gt` sees world point `p`: the refracted surface point (Snell's law at
/// `water_surface_z_m`, solved by bisection from the gt's fields alone), projected by
/// `pixel_from_world` and distorted by `distortion_k`.
fn reproject(gt: &serde_json::Value, p: [f64; 3]) -> [f64; 2] {
    let cam = &gt["camera"];
    let f = |v: &serde_json::Value| v.as_f64().unwrap();
    let n = f(&cam["refractive_index"]);
    let z0 = f(&cam["water_surface_z_m"]);
    let m = &cam["world_from_camera"];
    let c = [f(&m[0][3]), f(&m[1][3]), f(&m[2][3])];
    let seen = if p[2] < z0 && n != 1.0 {
        let (h, d) = (c[2] - z0, z0 - p[2]);
        let (ax, ay) = (p[0] - c[0], p[1] - c[1]);
        let reach = (ax * ax + ay * ay).sqrt();
        let g = |x: f64| {
            x / (x * x + h * h).sqrt() - n * (reach - x) / ((reach - x).powi(2) + d * d).sqrt()
        };
        let (mut lo, mut hi) = (0.0, reach);
        for _ in 0..200 {
            let mid = 0.5 * (lo + hi);
            if g(mid) > 0.0 {
                hi = mid;
            } else {
                lo = mid;
            }
        }
        let s = if reach > 0.0 {
            0.5 * (lo + hi) / reach
        } else {
            0.0
        };
        [c[0] + ax * s, c[1] + ay * s, z0]
    } else {
        p
    };
    let pm = &cam["pixel_from_world"];
    let row = |r: usize| {
        f(&pm[r][0]) * seen[0] + f(&pm[r][1]) * seen[1] + f(&pm[r][2]) * seen[2] + f(&pm[r][3])
    };
    let (u, v, w) = (row(0), row(1), row(2));
    let (u, v) = (u / w, v / w);
    let k = &cam["intrinsics"];
    let (fx, cx, cy) = (f(&k[0][0]), f(&k[0][2]), f(&k[1][2]));
    let (k1, k2) = (f(&cam["distortion_k"][0]), f(&cam["distortion_k"][1]));
    let (x, y) = ((u - cx) / fx, (v - cy) / fx);
    let r2 = x * x + y * y;
    let s = 1.0 + k1 * r2 + k2 * r2 * r2;
    [cx + x * s * fx, cy + y * s * fx]
}

#[test]
fn frame_ground_truth_reprojects_centre_px_and_the_dataset_holds_its_scenario() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("frames");
    let f = repo("scenarios/pool_formation.toml");
    let e = capped(&[
        "frames",
        "--out",
        out.to_str().unwrap(),
        f.to_str().unwrap(),
        "--count",
        "2",
        "--every",
        "3",
        "--set",
        "sensing.camera.renderer=raycast",
        "--set",
        "sensing.camera.width_px=320",
        "--set",
        "sensing.camera.height_px=240",
        "--set",
        "sensing.camera.lens_k1=-0.05",
    ]);
    e.assert_no_crash("frames");
    assert_eq!(e.code, Some(0), "{}", e.stderr);
    let scenario = out.join("scenario.toml");
    assert!(scenario.is_file(), "no scenario.toml in the dataset");
    crate::run_ok(shoal().arg("validate").arg(&scenario));
    let mut checked = 0;
    for entry in std::fs::read_dir(out.join("gt")).unwrap() {
        let gt: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(entry.unwrap().path()).unwrap()).unwrap();
        for label in gt["labels"].as_array().unwrap() {
            let body = gt["bodies"]
                .as_array()
                .unwrap()
                .iter()
                .find(|b| b["id"] == label["id"])
                .unwrap();
            let p: Vec<f64> = body["position_m"]
                .as_array()
                .unwrap()
                .iter()
                .map(|v| v.as_f64().unwrap())
                .collect();
            let got = reproject(&gt, [p[0], p[1], p[2]]);
            let want = [
                label["centre_px"][0].as_f64().unwrap(),
                label["centre_px"][1].as_f64().unwrap(),
            ];
            assert!(
                (got[0] - want[0]).abs() < 1e-6 && (got[1] - want[1]).abs() < 1e-6,
                "{got:?} vs {want:?}"
            );
            checked += 1;
        }
    }
    assert!(checked >= 4, "{checked} labels checked");
}

#[test]
fn qp_dump_settings_hold_every_clarabel_setting_and_re_solve_the_same() {
    use clarabel::solver::{DefaultSettings, DefaultSolver, IPSolver};
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("out");
    let e = run(
        &out,
        "scenarios/crossing_obstacle.toml",
        &[
            "--no-plots",
            "--set",
            "duration_s=2",
            "--set",
            "controller.kind=moac-ampc",
            // clarabel answers every QP, so the dump's iterations are clarabel's.
            "--set",
            "controller.qp_unconstrained_first=false",
            "--dump-qp",
            "robot-1:5",
        ],
    );
    assert_eq!(e.code, Some(0), "{}", e.stderr);
    let d: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("qp_robot-1_5.json")).unwrap())
            .unwrap();
    assert_eq!(d["unconstrained"], false);
    let all = serde_json::to_value(DefaultSettings::<f64>::default()).unwrap();
    let settings = d["settings"].as_object().unwrap();
    for key in all.as_object().unwrap().keys() {
        assert!(
            settings.contains_key(key),
            "the dump lacks the setting `{key}`"
        );
    }
    let mut s = d["settings"].clone();
    s.as_object_mut().unwrap().retain(|_, v| !v.is_null());
    let settings: DefaultSettings<f64> = serde_json::from_value(s).unwrap();
    let (p, q, a, b, cones) = crate::cli::qp_problem(&d);
    let floats = |v: &serde_json::Value| -> Vec<f64> {
        v.as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().unwrap())
            .collect()
    };
    let mut solver = DefaultSolver::new(&p, &q, &a, &b, &cones, settings).unwrap();
    solver.solve();
    // The same settings: the same iterations, and the same answer to a tenth of the gap
    // tolerance (1e-6): the run's solver was warm from the step before, the re-solve starts
    // cold, so the last digits differ (2.4e-8 measured on this case).
    assert_eq!(
        solver.solution.iterations,
        d["iterations"].as_u64().unwrap() as u32
    );
    for (u, v) in solver.solution.x.iter().zip(floats(&d["solution"])) {
        assert!((u - v).abs() < 1e-7, "{u} vs {v}");
    }
}

#[test]
fn a_dual_active_set_answer_is_the_optimum_clarabel_reaches() {
    // `crossing_10` (the dual active-set solver, the family's setting) at a step where six
    // cones are posed and the method changed its active set 31 times: clarabel re-solving
    // the dumped QP reaches the same objective to its gap tolerance, never a lower one, and the
    // dumped answer satisfies every row.
    use clarabel::algebra::CscMatrix;
    use clarabel::solver::{DefaultSettings, DefaultSolver, IPSolver, SolverStatus};
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("out");
    let e = run(
        &out,
        "scenarios/scale/crossing_10.toml",
        &[
            "--no-plots",
            "--set",
            "duration_s=21",
            "--dump-qp",
            "robot-1:205",
        ],
    );
    assert_eq!(e.code, Some(0), "{}", e.stderr);
    let d: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("qp_robot-1_205.json")).unwrap())
            .unwrap();
    assert_eq!(d["active_set"], true);
    assert_eq!(d["status"], "Solved");
    assert!(d["n_vo"].as_u64().unwrap() >= 4, "{}", d["n_vo"]);
    assert!(
        d["iterations"].as_u64().unwrap() >= 10,
        "{}",
        d["iterations"]
    );
    let x: Vec<f64> = d["solution"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    let (p, q, a, b, cones) = crate::cli::qp_problem(&d);
    let objective = |p: &CscMatrix<f64>, x: &[f64]| {
        let mut v = 0.0;
        for c in 0..p.n {
            for k in p.colptr[c]..p.colptr[c + 1] {
                let r = p.rowval[k];
                let t = p.nzval[k] * x[r] * x[c];
                v += if r == c { 0.5 * t } else { t };
            }
        }
        v + q.iter().zip(x).map(|(a, b)| a * b).sum::<f64>()
    };
    let mut ax = vec![0.0; b.len()];
    for (c, xc) in x.iter().enumerate() {
        for k in a.colptr[c]..a.colptr[c + 1] {
            ax[a.rowval[k]] += a.nzval[k] * xc;
        }
    }
    for (i, (l, r)) in ax.iter().zip(&b).enumerate() {
        assert!(*l <= r + 1e-8 * (1.0 + r.abs()), "row {i}: {l} > {r}");
    }
    let settings = DefaultSettings::<f64> {
        verbose: false,
        ..DefaultSettings::default()
    };
    let mut solver = DefaultSolver::new(&p, &q, &a, &b, &cones, settings).unwrap();
    solver.solve();
    assert_eq!(solver.solution.status, SolverStatus::Solved);
    let (ours, theirs) = (objective(&p, &x), objective(&p, &solver.solution.x));
    assert!(
        ours <= theirs + 1e-9 * (1.0 + theirs.abs()),
        "{ours} > {theirs}"
    );
    assert!(
        theirs - ours <= 1e-6 * (1.0 + theirs.abs()),
        "{ours} ≪ {theirs}"
    );
}

#[test]
fn plot_of_a_missing_folder_exits_2_as_bad_input() {
    let e = capped(&["plot", "/nonexistent/shoal-run"]);
    e.assert_no_crash("plot");
    assert_eq!(e.code, Some(2), "{}", e.stderr);
}

#[test]
fn very_long_numbers_are_printed_short_in_messages() {
    let e = refused(
        "scenarios/single_line.toml",
        &["duration_s=-1e300"],
        "duration_s",
    );
    assert!(e.stderr.contains("-1e300"), "{}", e.stderr);
    assert!(!e.stderr.contains("00000000000000000000"), "{}", e.stderr);
}

#[test]
fn errors_inside_variants_set_have_a_line_and_column() {
    let tmp = tempfile::tempdir().unwrap();
    let file = tmp.path().join("variants.toml");
    std::fs::write(
        &file,
        "name = \"v\"\nduration_s = 1.0\n[pool]\nkind = \"open\"\n[[robots]]\nstart_m = [0.0, 0.0, -0.5]\n\
         [[variants]]\nname = \"ok\"\nset = { \"controller.kind\" = \"pd\" }\n\
         [[variants]]\nname = \"bad\"\nset = { \"controller.np\" = 0 }\n",
    )
    .unwrap();
    let e = capped(&["validate", file.to_str().unwrap()]);
    e.assert_no_crash("validate");
    assert_eq!(e.code, Some(2));
    let want = format!("{}:12:27: controller.np", file.display());
    assert!(e.stderr.contains(&want), "no `{want}` in\n{}", e.stderr);
}
