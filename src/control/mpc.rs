//! The MPC family (§3): MPC, AMPC (eq 19–22), MOAC-AMPC (eq 23–33) and RS-AMPC.
//!
//! Every step: update the offset-free estimate of the robot's state and of the disturbance
//! force on it ([`super::observer`]); linearise the controller's model about the estimated
//! velocity, with that force, and condense it over the horizon ([`Prediction`], eq 9–12, 15);
//! choose the tracking weights (fixed, or adaptive from the free response's mean error,
//! eq 20–22, never below `ampc_weight_floor_pm2`); build the VO half-planes of the active
//! neighbours ([`super::vo`], eq 23–32); assemble and solve the QP ([`super::qp`], eq 13–18,
//! 33); send τ_k = τ_{k−1} + Δτ_k. In `planar` mode the QP plans x and y, and depth
//! is held by the PD of [`crate::scenario::ControllerConfig`] (`kp_npm[2]`, `kd_nspm[2]`); yaw
//! is always held by that PD.
//!
//! A clarabel status other than Solved/AlmostSolved, a non-finite solution or unusable input
//! gives a fallback: the next force of the last solved plan (the plan shifted by one), or,
//! once it is spent, a rate-limited brake towards −m v / 1 s; the step reports
//! [`ControlStatus::Fallback`] and is counted in [`MpcStats`].

use std::time::Instant;

use clarabel::solver::SolverStatus;
use nalgebra::Vector3;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use super::model::{ModelParams, Prediction};
use super::observer::{DisturbanceObserver, NeighbourFilter, ObserverNoise};
use super::qp::{
    ActiveSetStatus, QpBounds, QpDump, QpForm, QpProblem, QpSolution, QpSolver, QpSpec, QpWeights,
    SolverOptions, VoRow,
};
use super::vo::{self, ActiveVo, HalfPlane, VoGeometry};
use super::{Command, ControlInput, ControlOutput, ControlStatus, Controller};
use crate::math::{self, wrap_angle};
use crate::model::TRUTH_OBSERVER_SIGMA;
use crate::scenario::{AmpcWeightAxes, ControllerConfig, OffsetFree, QpSolverKind};

/// Which member of the family.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MpcVariant {
    /// Fixed weights, no obstacle constraints.
    Mpc,
    /// Adaptive weights (eq 19–22), no obstacle constraints.
    Ampc,
    /// Adaptive weights and nearest-boundary VO constraints (eq 23–33).
    MoacAmpc,
    /// Adaptive weights and VO constraints towards a randomly drawn escape velocity.
    RsAmpc,
}

impl MpcVariant {
    /// True for the adaptive-weight variants.
    pub fn is_adaptive(self) -> bool {
        !matches!(self, MpcVariant::Mpc)
    }
    /// True for the variants with obstacle constraints.
    pub fn avoids(self) -> bool {
        matches!(self, MpcVariant::MoacAmpc | MpcVariant::RsAmpc)
    }
}

/// Counters over a controller's life.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct MpcStats {
    /// Control steps.
    pub steps: u64,
    /// QPs posed (solved by clarabel, the dual active-set method or the unconstrained shortcut).
    pub solves: u64,
    /// QPs whose unconstrained optimum satisfied every row, so no solver was called
    /// (`controller.qp_unconstrained_first`).
    pub unconstrained: u64,
    /// QPs the dual active-set method solved (`controller.qp_solver = "dual-active-set"`).
    pub active_set: u64,
    /// QPs the dual active-set method did not end Solved, handed to clarabel.
    pub active_set_failures: u64,
    /// Steps that ended in a fallback command.
    pub fallbacks: u64,
    /// Steps whose slack ε was above the tolerance.
    pub slack_active_steps: u64,
    /// clarabel solvers built from scratch.
    pub solver_setups: u64,
    /// Steps that only updated the kept solver's data.
    pub solver_updates: u64,
}

/// What the last step computed (for tests, plots and debugging).
#[derive(Debug, Clone, PartialEq)]
pub struct MpcStepInfo {
    /// Position weight used per world axis, 1/m² (unplanned axes zero).
    pub weights_pm2: Vector3<f64>,
    /// Mean predicted free-response tracking error per world axis (eq 20), m.
    pub mean_error_m: Vector3<f64>,
    /// The observer's position estimate the QP started from, m.
    pub estimated_position_m: Vector3<f64>,
    /// The observer's velocity estimate, m/s.
    pub estimated_velocity_mps: Vector3<f64>,
    /// The disturbance force in the prediction model (offset-free tracking), N.
    pub disturbance_n: Vector3<f64>,
    /// τ_{k−1} as the QP saw it (clamped into the τ bounds), N.
    pub last_force_n: Vector3<f64>,
    /// Neighbours whose VO was active.
    pub active_neighbours: Vec<usize>,
    /// The soft VO rows posed.
    pub vo_rows: Vec<VoRow>,
    /// RS-AMPC's escape velocity, when one was used, m/s.
    pub escape_velocity_mps: Option<Vector3<f64>>,
    /// True when the QP's answer was used.
    pub solved: bool,
    /// Δτ plan (empty on fallback), N.
    pub dtau_n: Vec<Vector3<f64>>,
    /// τ plan (empty on fallback), N.
    pub tau_n: Vec<Vector3<f64>>,
    /// Predicted positions k+1..=k+Np of the plan through the linear model (empty on fallback), m.
    pub predicted_position_m: Vec<Vector3<f64>>,
    /// Predicted velocities of the plan (empty on fallback), m/s.
    pub predicted_velocity_mps: Vec<Vector3<f64>>,
    /// The slack ε, m/s.
    pub slack_mps: f64,
    /// The solver's iterations: clarabel's, or the dual active-set method's changes (0 when
    /// neither ran).
    pub iterations: u32,
}

/// What a row of the condensed QP bounds, so that the active rows of one step can be found
/// again in the next one's problem (where cones come and go and rows shift).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum RowKey {
    /// A Δτ or τ bound row (same index every step).
    Bound(usize),
    /// The VO row of neighbour `neighbour`'s cone on horizon step `step` (0-based).
    Vo { neighbour: usize, step: usize },
    /// ε ≥ 0.
    Slack,
}

impl RowKey {
    /// The key of row `row` of the condensed `qp` built from `vo_rows`, one per neighbour of
    /// `cones_of`.
    fn of(row: usize, qp: &QpProblem, vo_rows: &[VoRow], cones_of: &[usize]) -> Option<Self> {
        let bounds = 4 * qp.dims * qp.nc;
        if row < bounds {
            return Some(RowKey::Bound(row));
        }
        let mut r = bounds;
        for (row_set, &neighbour) in vo_rows.iter().zip(cones_of) {
            if let Some(&step) = row_set.steps.get(row - r) {
                return Some(RowKey::Vo { neighbour, step });
            }
            r += row_set.steps.len();
        }
        (row == r).then_some(RowKey::Slack)
    }

    /// This key's row in the condensed `qp` built from `vo_rows` (`None`: no such row now).
    fn row(&self, qp: &QpProblem, vo_rows: &[VoRow], cones_of: &[usize]) -> Option<usize> {
        let bounds = 4 * qp.dims * qp.nc;
        match *self {
            RowKey::Bound(i) => (i < bounds).then_some(i),
            RowKey::Slack => Some(bounds + qp.vo_rows),
            RowKey::Vo { neighbour, step } => {
                let mut r = bounds;
                for (row_set, &nb) in vo_rows.iter().zip(cones_of) {
                    if nb == neighbour {
                        return row_set.steps.binary_search(&step).ok().map(|s| r + s);
                    }
                    r += row_set.steps.len();
                }
                None
            }
        }
    }
}

/// The least share of its slack weight a row keeps however deep (`vo_slack_depth_m`): it
/// still gives way, so the QP stays feasible.
const DEPTH_SLACK_FLOOR: f64 = 0.05;

/// An MPC-family controller of one robot.
#[derive(Debug, Clone)]
pub struct MpcController {
    variant: MpcVariant,
    cfg: ControllerConfig,
    params: ModelParams,
    bounds: QpBounds,
    observer: DisturbanceObserver,
    noise: ObserverNoise,
    neighbours: NeighbourFilter,
    /// The neighbours as the VO sees them this step (a buffer reused between steps).
    neighbour_estimates: Vec<super::BodyEstimate>,
    solver: QpSolver,
    qp: QpProblem,
    last_outcome: Option<Result<QpSolution, String>>,
    /// The rows the last dual active-set solve ended with, by what they bound: tried first by
    /// the next one.
    active_set_hint: Vec<RowKey>,
    plan_tau_n: Vec<Vector3<f64>>,
    plan_cursor: usize,
    rng: ChaCha8Rng,
    rs_escape_mps: Option<Vector3<f64>>,
    stats: MpcStats,
    info: Option<MpcStepInfo>,
}

/// The seed of RS-AMPC's draws: `seed` xor the stream spread by γ, through SplitMix64's
/// finaliser.
fn mix_seed(seed: u64, stream: u64) -> u64 {
    math::splitmix64_mix(seed ^ stream.wrapping_mul(math::GOLDEN_GAMMA))
}

impl MpcController {
    /// A controller of `variant` with the parameters of `config` (validated: 1 ≤ Nc ≤ Np);
    /// `seed` drives RS-AMPC's draws (mixed with `config.rs_seed_stream`).
    pub fn new(config: &ControllerConfig, variant: MpcVariant, seed: u64) -> Self {
        let noise = ObserverNoise {
            position_sigma_m: config
                .observer_position_sigma_m
                .unwrap_or(TRUTH_OBSERVER_SIGMA),
            velocity_sigma_mps: config
                .observer_velocity_sigma_mps
                .unwrap_or(TRUTH_OBSERVER_SIGMA),
            accel_sigma_mps2: config.observer_accel_sigma_mps2,
            disturbance_sigma_n_per_sqrt_s: config.observer_disturbance_sigma_n_per_sqrt_s,
        };
        Self {
            variant,
            cfg: config.clone(),
            params: ModelParams::of(config),
            bounds: QpBounds {
                dtau_min_n: config.dtau_min_n,
                dtau_max_n: config.dtau_max_n,
                tau_min_n: config.tau_min_n,
                tau_max_n: config.tau_max_n,
            },
            observer: DisturbanceObserver::new(
                config.offset_free,
                noise,
                config.integral_gain_npms,
                std::array::from_fn(|a| config.tau_min_n[a].abs().max(config.tau_max_n[a].abs())),
                config.observer_latency_steps.unwrap_or(0),
            ),
            noise,
            neighbours: NeighbourFilter::default(),
            neighbour_estimates: Vec::new(),
            solver: QpSolver::new(SolverOptions {
                max_iter: config.solver_max_iter,
                reuse: config.solver_reuse,
            }),
            qp: QpProblem::default(),
            last_outcome: None,
            active_set_hint: Vec::new(),
            plan_tau_n: Vec::new(),
            plan_cursor: 0,
            rng: ChaCha8Rng::seed_from_u64(mix_seed(seed, config.rs_seed_stream)),
            rs_escape_mps: None,
            stats: MpcStats::default(),
            info: None,
        }
    }

    /// Counters so far.
    pub fn stats(&self) -> MpcStats {
        MpcStats {
            solver_setups: self.solver.setups,
            solver_updates: self.solver.updates,
            ..self.stats
        }
    }

    /// What the last step computed.
    pub fn last_step(&self) -> Option<&MpcStepInfo> {
        self.info.as_ref()
    }

    fn dims(&self) -> usize {
        if self.cfg.planar {
            2
        } else {
            3
        }
    }

    fn np(&self) -> usize {
        self.cfg.np
    }

    fn nc(&self) -> usize {
        self.cfg.nc
    }

    fn clamp_tau(&self, a: usize, tau: f64) -> f64 {
        tau.max(self.bounds.tau_min_n[a])
            .min(self.bounds.tau_max_n[a])
    }

    /// AMPC weight (eq 20–22): Q_base / (1 + e^(−K_ada |Err| + offset)).
    pub fn adaptive_weight(&self, q_base: f64, mean_error_m: f64) -> f64 {
        let q_ada = self.cfg.k_ada_pm * mean_error_m.abs();
        q_base / (1.0 + (-q_ada + self.cfg.ampc_offset).exp())
    }

    /// The position weight of axis `a` (1/m²) for the mean predicted errors `mean_error_m`:
    /// Q_base for MPC; for AMPC eq 22 on the axis's error (or, `shared_y`, on the y error for
    /// x and y), never below the floor.
    fn position_weight(&self, a: usize, mean_error_m: &Vector3<f64>) -> f64 {
        let q_base = self.cfg.q_base_pm2[a];
        if !self.variant.is_adaptive() {
            return q_base;
        }
        let err = match self.cfg.ampc_weight_axes {
            AmpcWeightAxes::SharedY if a < 2 => mean_error_m.y,
            _ => mean_error_m[a],
        };
        self.adaptive_weight(q_base, err)
            .max(self.cfg.ampc_weight_floor_pm2[a])
    }

    /// How much of its slack weight a row of a neighbour at `geometry` keeps
    /// (`controller.vo_slack_depth_m`): 1 outside the combined radius, then less the deeper
    /// inside, down to [`DEPTH_SLACK_FLOOR`].
    fn depth_slack_factor(&self, geometry: &VoGeometry) -> f64 {
        match geometry {
            VoGeometry::Inside {
                distance_m,
                radius_m,
                ..
            } if self.cfg.vo_slack_depth_m > 0.0 => {
                (1.0 - (radius_m - distance_m) / self.cfg.vo_slack_depth_m).max(DEPTH_SLACK_FLOOR)
            }
            _ => 1.0,
        }
    }

    /// The τ of the planned axes when the QP's answer cannot be used.
    fn fallback_force(&mut self, input: &ControlInput<'_>, last: &Vector3<f64>) -> Vector3<f64> {
        let dims = self.dims();
        let target = if self.plan_cursor < self.plan_tau_n.len() {
            let t = self.plan_tau_n[self.plan_cursor];
            self.plan_cursor += 1;
            t
        } else {
            let v = input.robot.velocity_mps;
            let mut t = Vector3::zeros();
            for a in 0..dims {
                // Brake: −m v over one second, zero if the estimate is unusable.
                let b = -self.params.mass_kg[a] * v[a];
                t[a] = if b.is_finite() { b } else { 0.0 };
            }
            t
        };
        let mut out = Vector3::zeros();
        for a in 0..dims {
            let step = (target[a] - last[a])
                .max(self.bounds.dtau_min_n[a])
                .min(self.bounds.dtau_max_n[a]);
            let tau = self.clamp_tau(a, last[a] + step);
            out[a] = if tau.is_finite() { tau } else { 0.0 };
        }
        out
    }

    /// Depth hold (planar) and yaw hold: the PD of the configuration, on the observer's
    /// depth estimate `depth` = (z, v_z) when there is one.
    fn pd_terms(&self, input: &ControlInput<'_>, depth: Option<(f64, f64)>) -> (f64, f64) {
        let r = input.reference;
        let (z, vz) = depth.unwrap_or((input.robot.position_m.z, input.robot.velocity_mps.z));
        let z_ref = r.position_m.first().map_or(z, |p| p.z);
        let vz_ref = r.velocity_mps.first().map_or(0.0, |v| v.z);
        let mut fz = self.cfg.kp_npm[2] * (z_ref - z) + self.cfg.kd_nspm[2] * (vz_ref - vz);
        if self.cfg.feedforward {
            fz += self.params.linear_damping_nspm[2] * vz_ref
                + self.params.quadratic_damping_ns2pm2[2] * vz_ref.abs() * vz_ref;
        }
        let fz = self.clamp_tau(2, fz);
        let e_yaw = wrap_angle(r.yaw_rad - input.robot.yaw_rad);
        let tz =
            self.cfg.yaw_kp_nmprad * e_yaw - self.cfg.yaw_kd_nmsprad * input.robot.yaw_rate_radps;
        (
            if fz.is_finite() { fz } else { 0.0 },
            if tz.is_finite() { tz } else { 0.0 },
        )
    }

    fn finish(
        &mut self,
        input: &ControlInput<'_>,
        planned: Vector3<f64>,
        status: ControlStatus,
        slack_active: bool,
        solve_us: Option<f64>,
        qp_failed: bool,
    ) -> ControlOutput {
        let depth = self
            .info
            .as_ref()
            .map(|i| (i.estimated_position_m.z, i.estimated_velocity_mps.z));
        let (fz, tz) = self.pd_terms(input, depth);
        let mut force = planned;
        if self.cfg.planar {
            force.z = fz;
        }
        if matches!(status, ControlStatus::Fallback(_)) {
            self.stats.fallbacks += 1;
        }
        if slack_active {
            self.stats.slack_active_steps += 1;
        }
        super::sanitize(ControlOutput {
            command: Command {
                force_n: force,
                torque_z_nm: tz,
            },
            status,
            slack_active,
            solve_us,
            qp_failed,
            avoiding: false,
        })
    }

    /// The VO half-planes of this step (MOAC: nearest boundaries; RS: a drawn escape for the
    /// cones the current velocity violates, nearest boundaries for the others).
    fn half_planes(
        &mut self,
        v_now: &Vector3<f64>,
        active: &[ActiveVo],
    ) -> (Vec<HalfPlane>, Option<Vector3<f64>>) {
        let esc = self.cfg.vo_inside_escape_mps;
        let ramp_s = self.cfg.vo_inside_escape_ramp_s;
        let bias = self.cfg.vo_starboard_bias;
        let nearest = |a: &ActiveVo| {
            let mut v_rel = v_now - a.velocity_mps;
            if let (VoGeometry::Cone(c), true) = (&a.geometry, bias > 0.0) {
                // Pass on the right: a relative velocity inside the cone and within
                // bias · α of its axis on the port side escapes to starboard, so that two
                // robots meeting head-on pick opposite legs instead of mirroring each other.
                let s = vo::starboard(&c.axis);
                let (along, across) = (v_rel.dot(&c.axis), v_rel.dot(&s));
                if c.contains(&v_rel)
                    && across < 0.0
                    && (-across).atan2(along) < bias * c.half_angle_rad
                {
                    v_rel -= 2.0 * across * s;
                }
            }
            a.geometry.nearest_half_plane(
                &v_rel,
                &a.velocity_mps,
                a.geometry.inside_escape_mps(esc, ramp_s),
            )
        };
        if self.variant != MpcVariant::RsAmpc {
            return (active.iter().map(nearest).collect(), None);
        }
        let violated: Vec<bool> = active
            .iter()
            .map(|a| a.geometry.is_violated_by(&(v_now - a.velocity_mps), esc))
            .collect();
        if active.is_empty() {
            self.rs_escape_mps = None;
            return (Vec::new(), None);
        }
        // While any cone is active, steer to a randomly drawn escape velocity outside every active
        // VO (the paper's RS-AMPC); keep the draw while it stays outside them, else draw anew.
        let keep = self
            .rs_escape_mps
            .filter(|v| vo::outside_all(v, active, esc) && (v - v_now).norm() > 1e-9);
        let escape = keep.or_else(|| {
            vo::draw_escape(
                &mut self.rng,
                v_now,
                active,
                self.cfg.rs_sample_radius_mps,
                self.cfg.rs_max_draws,
                esc,
                self.cfg.planar,
            )
            .filter(|v| (v - v_now).norm() > 1e-9)
        });
        self.rs_escape_mps = escape;
        let Some(v_esc) = escape else {
            // No draw outside every cone: behave as MOAC this step.
            return (active.iter().map(nearest).collect(), None);
        };
        let n = (v_esc - v_now).normalize();
        let mut planes = vec![HalfPlane {
            normal: n,
            bound_mps: n.dot(&v_esc),
        }];
        // Cones the robot is not inside keep their nearest-boundary rows, so it does not enter them.
        for (a, bad) in active.iter().zip(&violated) {
            if !bad {
                planes.push(nearest(a));
            }
        }
        (planes, Some(v_esc))
    }

    /// Assemble and solve the step's QP: first the exact unconstrained shortcut (when
    /// enabled; `control::qp`'s `unconstrained_optimum`), then clarabel in the configured form.
    fn solve_qp(&mut self, spec: &QpSpec<'_>, cones_of: &[usize]) -> Result<QpSolution, String> {
        let vo_rows: usize = spec.vo_rows.iter().map(|r| r.steps.len()).sum();
        let active_set = self.cfg.qp_solver == QpSolverKind::DualActiveSet;
        // Validation keeps `dual-active-set` off the sparse form.
        let form = if active_set {
            QpForm::Condensed
        } else {
            self.cfg.qp_form.resolve(self.dims(), self.nc(), vo_rows)
        };
        let mut assembled = None;
        let mut tried_us = 0.0;
        // The dual active-set method starts from the unconstrained minimiser itself (one change,
        // ε ≥ 0, when no other row binds): no separate try.
        if self.cfg.qp_unconstrained_first && !active_set {
            self.qp.assemble(QpForm::Condensed, spec);
            assembled = Some(QpForm::Condensed);
            // Timed as clarabel's solves are: without the assembly.
            let started = Instant::now();
            let x = self.qp.unconstrained_optimum();
            tried_us = started.elapsed().as_secs_f64() * 1e6;
            if let Some(x) = x {
                self.stats.unconstrained += 1;
                return Ok(QpSolution {
                    status: SolverStatus::Solved,
                    x,
                    iterations: 0,
                    solve_us: tried_us,
                    reused: false,
                    unconstrained: true,
                    active_set: false,
                });
            }
        }
        if !active_set && assembled != Some(form) {
            self.qp.assemble(form, spec);
        }
        if active_set {
            // The active-set method reads the rows' structure: A is written only if clarabel
            // is needed after all.
            self.qp.assemble_rows_only(spec);
            let started = Instant::now();
            // A safety net only: the active set changes a few times per bound or cone.
            let max_changes = 10 * (self.qp.b.len() + self.qp.q.len()) as u32;
            let hint: Vec<usize> = self
                .active_set_hint
                .iter()
                .filter_map(|k| k.row(&self.qp, spec.vo_rows, cones_of))
                .collect();
            let solved = self.qp.solve_dual_active_set(max_changes, &hint);
            tried_us += started.elapsed().as_secs_f64() * 1e6;
            match solved {
                Some(s) if s.status == ActiveSetStatus::Solved => {
                    self.stats.active_set += 1;
                    self.active_set_hint = s
                        .active_rows
                        .iter()
                        .filter_map(|&r| RowKey::of(r, &self.qp, spec.vo_rows, cones_of))
                        .collect();
                    return Ok(QpSolution {
                        status: SolverStatus::Solved,
                        x: s.x,
                        iterations: s.iterations,
                        solve_us: tried_us,
                        reused: false,
                        unconstrained: false,
                        active_set: true,
                    });
                }
                _ => self.stats.active_set_failures += 1,
            }
        }
        self.qp.ensure_a();
        // The QP's time includes the tries before clarabel.
        self.solver.solve(&self.qp).map(|mut s| {
            s.solve_us += tried_us;
            s
        })
    }

    fn invalid_input(&self, input: &ControlInput<'_>) -> Option<String> {
        let r = input.robot;
        if !(input.period_s.is_finite() && input.period_s > 0.0) {
            return Some(format!("invalid control period {}", input.period_s));
        }
        if !(r.position_m.iter().all(|v| v.is_finite())
            && r.velocity_mps.iter().all(|v| v.is_finite()))
        {
            return Some("non-finite robot estimate".to_string());
        }
        if input.reference.position_m.is_empty() {
            return Some("empty reference".to_string());
        }
        if !input
            .reference
            .position_m
            .iter()
            .chain(&input.reference.velocity_mps)
            .all(|p| p.iter().all(|v| v.is_finite()))
        {
            return Some("non-finite reference".to_string());
        }
        None
    }
}

impl Controller for MpcController {
    fn horizon(&self) -> usize {
        self.np()
    }

    fn step(&mut self, input: &ControlInput<'_>) -> ControlOutput {
        self.stats.steps += 1;
        let dims = self.dims();
        let (np, nc) = (self.np(), self.nc());
        let mut last = Vector3::zeros();
        for a in 0..3 {
            let l = input.last_force_n[a];
            last[a] = if l.is_finite() {
                self.clamp_tau(a, l)
            } else {
                0.0
            };
        }
        if let Some(reason) = self.invalid_input(input) {
            // No QP this step: nothing to dump.
            self.last_outcome = None;
            self.info = None;
            let f = self.fallback_force(input, &last);
            return self.finish(
                input,
                f,
                ControlStatus::Fallback(reason),
                false,
                None,
                false,
            );
        }
        let robot = input.robot;
        let reference = input.reference;
        let estimate = self.observer.update(
            &self.params,
            dims,
            &robot.position_m,
            &robot.velocity_mps,
            &last,
            reference.position_m.first().unwrap_or(&robot.position_m),
            input.period_s,
        );
        let pred = Prediction::new(
            &self.params,
            dims,
            &estimate.position_m,
            &estimate.velocity_mps,
            &last,
            &estimate.disturbance_n,
            input.period_s,
            np,
            nc,
        );

        // Reference at k+1..=k+Np (sample 0 is now), a short one padded with its last sample.
        let sample = |v: &[Vector3<f64>], j: usize| -> Vector3<f64> {
            v.get(j)
                .or(v.last())
                .copied()
                .unwrap_or_else(Vector3::zeros)
        };
        let lead_m = self.cfg.reference_lead_max_m;
        let ref_p: Vec<Vector3<f64>> = (1..=np)
            .map(|j| {
                let r = sample(&reference.position_m, j);
                // A reference that ran ahead of a held-up robot: no farther than lead_m.
                let ahead = r - estimate.position_m;
                let flat = vo::flatten(ahead, self.cfg.planar);
                let lead = flat.norm();
                if lead_m > 0.0 && lead > lead_m {
                    // Pull the planned components in to lead_m; depth (when planar) stays.
                    estimate.position_m + flat * (lead_m / lead) + (ahead - flat)
                } else {
                    r
                }
            })
            .collect();
        let ref_v: Vec<Vector3<f64>> = (1..=np)
            .map(|j| sample(&reference.velocity_mps, j))
            .collect();

        // Weights: MPC fixed; AMPC from the free response's mean error (eq 20–22).
        let mut mean_error = Vector3::zeros();
        for (a, ax) in pred.axes.iter().enumerate() {
            mean_error[a] = ax
                .free_position_m
                .iter()
                .zip(&ref_p)
                .map(|(p, r)| p - r[a])
                .sum::<f64>()
                / np as f64;
        }
        let mut q = [0.0; 3];
        for (a, w) in q.iter_mut().enumerate().take(dims) {
            *w = self.position_weight(a, &mean_error);
        }
        let weights = QpWeights {
            q_position_pm2: q,
            q_velocity_s2pm2: self.cfg.q_velocity_s2pm2,
            r_dtau_pn2: self.cfg.r_dtau_pn2,
            slack_quadratic_s2pm2: self.cfg.slack_quadratic_s2pm2,
            slack_linear_spm: self.cfg.slack_linear_spm,
        };

        // VO rows (eq 23–32).
        let (active, vo_rows, escape, avoiding) = if self.variant.avoids() {
            // Filled over the last step's buffer, handed back below.
            let mut neighbours = std::mem::take(&mut self.neighbour_estimates);
            if self.cfg.offset_free == OffsetFree::Observer {
                self.neighbours.update_into(
                    input.neighbours,
                    &self.noise,
                    self.cfg.observer_neighbour_accel_sigma_mps2,
                    input.period_s,
                    // Planar: the VO flattens every neighbour onto the plane (`vo::flatten`).
                    if self.cfg.planar { 2 } else { 3 },
                    &mut neighbours,
                );
            } else {
                neighbours.clear();
                neighbours.extend_from_slice(input.neighbours);
            }
            let active = vo::active_vos(
                &estimate.position_m,
                input.avoidance_radius_m,
                &neighbours,
                &vo::Selection {
                    threshold_m: self.cfg.vo_threshold_m,
                    measure: self.cfg.vo_threshold_measure,
                    margin_m: self.cfg.vo_margin_m,
                    planar: self.cfg.planar,
                    robots: self.cfg.vo_avoid_robots,
                    time_horizon_s: (self.cfg.vo_time_horizon_s > 0.0)
                        .then_some(self.cfg.vo_time_horizon_s),
                    max_neighbours: self.cfg.vo_max_neighbours,
                    reach: (self.cfg.vo_reach_s > 0.0).then(|| {
                        (
                            vo::flatten(estimate.velocity_mps, self.cfg.planar),
                            self.cfg.vo_reach_s,
                        )
                    }),
                },
            );
            // Dodging: staying on the reference velocity would enter an obstacle's cone.
            let v_ref = vo::flatten(sample(&reference.velocity_mps, 0), self.cfg.planar);
            let avoiding = active.iter().any(|a| {
                neighbours.get(a.neighbour).is_some_and(|n| !n.is_robot)
                    && a.geometry
                        .is_violated_by(&(v_ref - a.velocity_mps), self.cfg.vo_inside_escape_mps)
            });
            let v_now = vo::flatten(estimate.velocity_mps, self.cfg.planar);
            let (mut planes, escape) = self.half_planes(&v_now, &active);
            let share = self.cfg.vo_robot_share;
            if self.variant == MpcVariant::MoacAmpc && share < 1.0 {
                // Reciprocity: a robot neighbour runs the same rule and takes the rest.
                for (p, a) in planes.iter_mut().zip(&active) {
                    if neighbours.get(a.neighbour).is_some_and(|n| n.is_robot) {
                        let now = p.normal.dot(&v_now);
                        p.bound_mps = now + share * (p.bound_mps - now);
                    }
                }
            }
            // The last step's rows lend their buffers (its info is replaced below).
            let mut rows: Vec<VoRow> = self.info.take().map(|i| i.vo_rows).unwrap_or_default();
            vo::to_rows_into(
                &planes,
                &pred,
                &self.bounds,
                self.cfg.vo_escape_authority,
                self.cfg.vo_form,
                self.cfg.vo_row_stride,
                &mut rows,
            );
            // Obstacles do not dodge: their rows give way to the slack last.
            for (row, a) in rows.iter_mut().zip(&active) {
                if neighbours.get(a.neighbour).is_some_and(|n| !n.is_robot) {
                    row.slack_weight = self.cfg.vo_obstacle_slack_weight;
                }
                row.slack_weight *= self.depth_slack_factor(&a.geometry);
            }
            self.neighbour_estimates = neighbours;
            (active, rows, escape, avoiding)
        } else {
            (Vec::new(), Vec::new(), None, false)
        };

        let bounds = self.bounds;
        let spec = QpSpec {
            prediction: &pred,
            reference_position_m: &ref_p,
            reference_velocity_mps: &ref_v,
            weights: &weights,
            bounds: &bounds,
            vo_rows: &vo_rows,
        };
        self.stats.solves += 1;
        let cones_of: Vec<usize> = active.iter().map(|a| a.neighbour).collect();
        let outcome = self.solve_qp(&spec, &cones_of);
        let solve_us = outcome.as_ref().ok().map(|s| s.solve_us);
        let mut info = MpcStepInfo {
            weights_pm2: Vector3::new(q[0], q[1], q[2]),
            mean_error_m: mean_error,
            estimated_position_m: estimate.position_m,
            estimated_velocity_mps: estimate.velocity_mps,
            disturbance_n: estimate.disturbance_n,
            last_force_n: last,
            active_neighbours: active.iter().map(|a| a.neighbour).collect(),
            vo_rows,
            escape_velocity_mps: escape,
            solved: false,
            dtau_n: Vec::new(),
            tau_n: Vec::new(),
            predicted_position_m: Vec::new(),
            predicted_velocity_mps: Vec::new(),
            slack_mps: 0.0,
            iterations: outcome.as_ref().map_or(0, |s| s.iterations),
        };
        let usable = match &outcome {
            Ok(sol) if sol.is_usable() => Some(self.qp.plan(&sol.x)),
            _ => None,
        };
        let reason = match &outcome {
            Ok(sol) if usable.is_none() => {
                if sol.x.iter().all(|v| v.is_finite()) {
                    format!("solver status {}", sol.status)
                } else {
                    "non-finite solution".to_string()
                }
            }
            Ok(_) => String::new(),
            Err(e) => e.clone(),
        };
        self.last_outcome = Some(outcome);
        let Some(plan) = usable else {
            self.info = Some(info);
            let f = self.fallback_force(input, &last);
            let out = self.finish(
                input,
                f,
                ControlStatus::Fallback(reason),
                false,
                solve_us,
                true,
            );
            return ControlOutput { avoiding, ..out };
        };

        // τ plan; clamp away the solver's tolerance-sized bound violations.
        let mut tau = last;
        let mut taus = Vec::with_capacity(nc);
        let mut dtaus = Vec::with_capacity(nc);
        for d in &plan.dtau_n {
            let mut next = tau;
            for a in 0..dims {
                let step = d[a]
                    .max(self.bounds.dtau_min_n[a])
                    .min(self.bounds.dtau_max_n[a]);
                next[a] = self.clamp_tau(a, tau[a] + step);
            }
            dtaus.push(next - tau);
            taus.push(next);
            tau = next;
        }
        let mut pos = vec![Vector3::zeros(); np];
        let mut vel = vec![Vector3::zeros(); np];
        for (a, ax) in pred.axes.iter().enumerate() {
            let du: Vec<f64> = dtaus.iter().map(|d| d[a]).collect();
            let (p, v) = ax.predict(&du);
            for j in 0..np {
                pos[j][a] = p[j];
                vel[j][a] = v[j];
            }
        }
        let slack = plan.slack_mps.max(0.0);
        let slack_active = slack > self.cfg.slack_tolerance_mps;
        let command = taus.first().copied().unwrap_or(last);
        self.plan_tau_n = taus.clone();
        self.plan_cursor = 1;
        info.solved = true;
        info.dtau_n = dtaus;
        info.tau_n = taus;
        info.predicted_position_m = pos;
        info.predicted_velocity_mps = vel;
        info.slack_mps = slack;
        self.info = Some(info);
        let out = self.finish(
            input,
            command,
            ControlStatus::Ok,
            slack_active,
            solve_us,
            false,
        );
        ControlOutput { avoiding, ..out }
    }

    fn parallel_safe(&self) -> bool {
        true
    }

    fn last_qp(&self) -> Option<QpDump> {
        let outcome = self.last_outcome.as_ref()?;
        if self.qp.q.is_empty() {
            return None;
        }
        if self.qp.a_is_written() {
            Some(self.solver.dump(&self.qp, outcome))
        } else {
            let mut qp = self.qp.clone();
            qp.ensure_a();
            Some(self.solver.dump(&qp, outcome))
        }
    }
}
