//! The one integration-test binary of shoal; each file is a topic.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// `p` inside the repository.
pub fn repo(p: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(p)
}

/// The `shoal` binary under test: this build's, or the one `SHOAL_TEST_BIN` names (to show
/// that a regression test fails on an older build).
pub fn shoal() -> Command {
    match std::env::var_os("SHOAL_TEST_BIN") {
        Some(bin) => Command::new(bin),
        None => Command::new(env!("CARGO_BIN_EXE_shoal")),
    }
}

/// A summary without its wall-clock fields (which differ between any two runs), as JSON.
pub fn deterministic_summary(s: &shoal::Summary) -> serde_json::Value {
    let mut s = s.clone();
    s.wall_time_s = 0.0;
    s.real_time_factor = 0.0;
    for r in &mut s.robots {
        r.qp.p50_us = None;
        r.qp.p99_us = None;
    }
    serde_json::to_value(&s).unwrap()
}

/// Runs `cmd` and asserts that it succeeded (its stderr in the message); returns its output.
pub fn run_ok(cmd: &mut Command) -> Output {
    let out = cmd
        .output()
        .unwrap_or_else(|e| panic!("cannot start {cmd:?}: {e}"));
    assert!(
        out.status.success(),
        "{cmd:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

mod api;
mod camera;
mod check;
mod cli;
mod control;
mod currents;
mod fuzz;
mod hardening;
mod mcap;
mod paper;
mod physics;
mod plot;
mod render;
mod report;
mod scenario;
mod sensing;
mod slurm;
mod swarm;
mod sweep;
