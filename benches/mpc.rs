//! One robot's MPC step (model build + QP assembly + clarabel solve), Np = 20, 2-D, with 0
//! and 3 active VO constraints, condensed vs sparse, solver kept vs rebuilt, and the three
//! cones' rows on every step or, past the control horizon, on every 2nd / 4th / 20th
//! (`vo_row_stride`).
//!
//! `first` says whether the exact unconstrained shortcut ran before clarabel
//! (`qp_unconstrained_first`, the default) or every QP went to clarabel; `method` whether
//! clarabel (`clarabel`, the default) or the dense dual active-set method (`active-set`,
//! `qp_solver = "dual-active-set"`, condensed only) solved the QPs.
//!
//! `cargo bench --bench mpc` prints a p50/p99 table of per-step latency over a replayed
//! closed-loop run first, then criterion's own estimates. `-- --quick` shortens criterion.

use std::hint::black_box;
use std::time::Instant;

use criterion::Criterion;
use nalgebra::Vector3;
use shoal::control::{
    BodyEstimate, ControlInput, Controller, MpcController, MpcVariant, QpForm, ReferenceHorizon,
    RobotEstimate,
};
use shoal::scenario::{ControllerConfig, ControllerKind, QpSolverKind};

const T_S: f64 = 0.1;

/// One recorded control step: the robot estimate and its neighbours.
struct Frame {
    robot: RobotEstimate,
    neighbours: Vec<BodyEstimate>,
    reference: ReferenceHorizon,
    last_force_n: Vector3<f64>,
}

/// A closed-loop run of a robot following a sine reference (eq 34 shape) with `n_vo`
/// neighbours kept inside the VO threshold around it; recorded so that every configuration
/// replays the same inputs.
fn record(n_vo: usize, steps: usize) -> Vec<Frame> {
    let cfg = ControllerConfig {
        kind: ControllerKind::MoacAmpc,
        ..ControllerConfig::default()
    };
    let mut ctl = MpcController::new(&cfg, MpcVariant::MoacAmpc, 1);
    let offsets = [
        (Vector3::new(0.9, 0.35, 0.0), Vector3::new(-0.05, 0.0, 0.0)),
        (Vector3::new(0.5, -0.8, 0.0), Vector3::new(0.0, 0.04, 0.0)),
        (
            Vector3::new(-0.85, 0.6, 0.0),
            Vector3::new(0.06, -0.02, 0.0),
        ),
    ];
    let mut p = Vector3::new(0.0, 3.3, 0.0);
    let mut v = Vector3::zeros();
    let mut tau = Vector3::zeros();
    let mut frames = Vec::with_capacity(steps);
    for k in 0..steps {
        let t = k as f64 * T_S;
        let mut reference = ReferenceHorizon::default();
        for j in 0..=cfg.np {
            let tj = t + j as f64 * T_S;
            reference
                .position_m
                .push(Vector3::new(0.1 * tj, 3.0 + (0.1 * tj).sin(), 0.0));
            reference
                .velocity_mps
                .push(Vector3::new(0.1, 0.1 * (0.1 * tj).cos(), 0.0));
        }
        let neighbours: Vec<BodyEstimate> = offsets
            .iter()
            .take(n_vo)
            .map(|(dp, dv)| BodyEstimate {
                position_m: p + dp,
                velocity_mps: v + dv,
                avoidance_radius_m: 0.1,
                is_robot: false,
            })
            .collect();
        let robot = RobotEstimate {
            position_m: p,
            velocity_mps: v,
            yaw_rad: 0.0,
            yaw_rate_radps: 0.0,
        };
        let out = ctl.step(&ControlInput {
            t_s: t,
            period_s: T_S,
            robot: &robot,
            avoidance_radius_m: 0.3,
            reference: &reference,
            neighbours: &neighbours,
            last_force_n: tau,
        });
        frames.push(Frame {
            robot,
            neighbours,
            reference,
            last_force_n: tau,
        });
        tau = out.command.force_n;
        for _ in 0..10 {
            let drag = Vector3::new(2.0, 2.0, 3.0).component_mul(&v)
                + Vector3::new(18.0, 18.0, 30.0)
                    .component_mul(&v.abs())
                    .component_mul(&v);
            p += 0.01 * v;
            v += 0.01 * (tau - drag) / 10.0;
        }
    }
    frames
}

fn controller(
    form: QpForm,
    reuse: bool,
    n_vo: usize,
    nc: usize,
    vo_row_stride: usize,
    unconstrained_first: bool,
    solver: QpSolverKind,
) -> MpcController {
    let kind = if n_vo == 0 {
        ControllerKind::Mpc
    } else {
        ControllerKind::MoacAmpc
    };
    let cfg = ControllerConfig {
        kind,
        qp_form: form,
        solver_reuse: reuse,
        nc,
        vo_row_stride,
        qp_unconstrained_first: unconstrained_first,
        qp_solver: solver,
        ..ControllerConfig::default()
    };
    let variant = if n_vo == 0 {
        MpcVariant::Mpc
    } else {
        MpcVariant::MoacAmpc
    };
    MpcController::new(&cfg, variant, 1)
}

fn step(ctl: &mut MpcController, f: &Frame) -> f64 {
    step_out(ctl, f).command.force_n.x
}

fn step_out(ctl: &mut MpcController, f: &Frame) -> shoal::control::ControlOutput {
    ctl.step(&ControlInput {
        t_s: 0.0,
        period_s: T_S,
        robot: &f.robot,
        avoidance_radius_m: 0.3,
        reference: &f.reference,
        neighbours: &f.neighbours,
        last_force_n: f.last_force_n,
    })
}

fn percentile(sorted: &[f64], q: f64) -> f64 {
    let i = ((sorted.len() as f64 - 1.0) * q).round() as usize;
    sorted[i]
}

fn percentiles(frames: &[Vec<Frame>]) {
    println!("per-step latency over replayed runs (model build + QP + solve), µs");
    println!(
        "{:<3} {:<10} {:<6} {:<6} {:<10} {:>4} {:>6} {:>9} {:>9} {:>9} {:>9} {:>6} {:>6} {:>9}",
        "Nc",
        "form",
        "reuse",
        "first",
        "method",
        "VO",
        "stride",
        "p50",
        "p90",
        "p99",
        "max",
        "rows",
        "iters",
        "solver"
    );
    for nc in [5usize, 10] {
        for (n_vo, run) in [(0usize, &frames[0]), (3usize, &frames[1])] {
            println!(
                "    (Nc {nc}, {n_vo} VO: `auto` picks {:?})",
                QpForm::Auto.resolve(2, nc, n_vo * 20)
            );
            // (form, solver kept, vo_row_stride, unconstrained shortcut first, method): the
            // cones' rows also thinned, solver kept.
            let clarabel = QpSolverKind::Clarabel;
            let active_set = QpSolverKind::DualActiveSet;
            let mut cases = Vec::new();
            for form in [QpForm::Condensed, QpForm::Sparse] {
                cases.extend([
                    (form, true, 1, true, clarabel),
                    (form, true, 1, false, clarabel),
                    (form, false, 1, true, clarabel),
                ]);
            }
            cases.push((QpForm::Condensed, true, 1, true, active_set));
            if n_vo > 0 {
                for k in [2usize, 4, 20] {
                    cases.extend([
                        (QpForm::Condensed, true, k, true, clarabel),
                        (QpForm::Sparse, true, k, true, clarabel),
                        (QpForm::Condensed, true, k, true, active_set),
                    ]);
                }
            }
            for (form, reuse, stride, first, method) in cases {
                let mut ctl = controller(form, reuse, n_vo, nc, stride, first, method);
                // Warm-up pass, then three timed passes.
                for f in run.iter() {
                    black_box(step(&mut ctl, f));
                }
                let mut t = Vec::with_capacity(run.len() * 3);
                let mut iters = 0u64;
                let mut solver_us = 0.0;
                for _ in 0..3 {
                    for f in run.iter() {
                        let s = Instant::now();
                        let out = black_box(step_out(&mut ctl, f));
                        t.push(s.elapsed().as_secs_f64() * 1e6);
                        solver_us += out.solve_us.unwrap_or(0.0);
                        iters += ctl.last_step().map_or(0, |i| i.iterations as u64);
                    }
                }
                t.sort_by(f64::total_cmp);
                let stats = ctl.stats();
                let rows = ctl.last_qp().map_or(0, |d| d.b.len());
                println!(
                    "{:<3} {:<10} {:<6} {:<6} {:<10} {:>4} {:>6} {:>9.1} {:>9.1} {:>9.1} {:>9.1} {:>6} {:>6.1} {:>9.1}",
                    nc,
                    format!("{form:?}"),
                    reuse,
                    first,
                    if method == active_set { "active-set" } else { "clarabel" },
                    n_vo,
                    stride,
                    percentile(&t, 0.5),
                    percentile(&t, 0.9),
                    percentile(&t, 0.99),
                    percentile(&t, 1.0),
                    rows,
                    iters as f64 / t.len() as f64,
                    solver_us / t.len() as f64
                );
                assert_eq!(stats.fallbacks, 0, "{form:?} {n_vo}: fallbacks {stats:?}");
            }
        }
    }
}

fn main() {
    let frames = vec![record(0, 300), record(3, 300)];
    percentiles(&frames);
    if std::env::args().any(|a| a == "--table-only") {
        return;
    }

    let mut c = Criterion::default().configure_from_args();
    for (n_vo, run) in [(0usize, &frames[0]), (3usize, &frames[1])] {
        let mut g = c.benchmark_group(format!("mpc_step_np20_nc5_2d_vo{n_vo}"));
        let strides: &[usize] = if n_vo > 0 { &[1, 4, 20] } else { &[1] };
        for form in [QpForm::Condensed, QpForm::Sparse] {
            let active_set =
                (form == QpForm::Condensed).then_some((true, 1, true, QpSolverKind::DualActiveSet));
            for (reuse, stride, first, method) in [
                (true, 1, true, QpSolverKind::Clarabel),
                (true, 1, false, QpSolverKind::Clarabel),
                (false, 1, true, QpSolverKind::Clarabel),
            ]
            .into_iter()
            .chain(
                strides[1..]
                    .iter()
                    .map(|&k| (true, k, true, QpSolverKind::Clarabel)),
            )
            .chain(active_set)
            {
                let mut ctl = controller(form, reuse, n_vo, 5, stride, first, method);
                let mut i = 0usize;
                let name = format!(
                    "{form:?}{}{}{}{}",
                    if reuse { "" } else { "-rebuild" },
                    if first { "" } else { "-clarabel-only" },
                    if method == QpSolverKind::DualActiveSet {
                        "-dual-active-set"
                    } else {
                        ""
                    },
                    if stride > 1 {
                        format!("-stride{stride}")
                    } else {
                        String::new()
                    }
                );
                g.bench_function(name, |b| {
                    b.iter(|| {
                        let f = &run[i % run.len()];
                        i += 1;
                        black_box(step(&mut ctl, f))
                    })
                });
            }
        }
        g.finish();
    }
    c.final_summary();
}
