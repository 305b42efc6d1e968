//! The `[controller]` block.

use serde::{Deserialize, Serialize};

use super::FieldIssue;

/// Which QP formulation the MPC controllers hand to clarabel.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum QpForm {
    /// Condensed while its dense part is small, dims·Nc·(VO rows + Nc) ≤ 700 entries, else
    /// sparse: the faster of the two on either side in `benches/mpc.rs` (the default).
    #[default]
    Auto,
    /// Variables Δτ over Nc (and ε): dense Hessian Θᵀ Q Θ + R (eq 14).
    Condensed,
    /// Variables positions, velocities and forces over the horizon (and ε) tied by the model
    /// as equality constraints: larger but sparse.
    Sparse,
}

/// Which method solves the MPC controllers' QPs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum QpSolverKind {
    /// clarabel's interior point, in the form `qp_form` names (the default).
    #[default]
    Clarabel,
    /// A dense dual active-set method (Goldfarb–Idnani) on the condensed form, exact, with
    /// clarabel (condensed) when it does not end Solved; see `control::qp`'s `active_set`.
    DualActiveSet,
}

/// What the VO threshold (`vo_threshold_m`) is compared with.
///
/// The paper's pool runs start avoiding "when the distance between the robot and the obstacle
/// is 0.7 m", while its Fig 11 sets a 1.2 m threshold for a 1.2 m radius sum, which only a
/// threshold on the clearance can honour: we default to the clearance and keep the other.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum VoThresholdMeasure {
    /// Centre distance minus both avoidance radii (default).
    #[default]
    Clearance,
    /// Centre distance.
    Centre,
}

/// How the MPC family removes the steady offset a current (or any unmodelled force) leaves
/// (see `control::observer`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum OffsetFree {
    /// A Kalman filter on position, velocity and a disturbance force in the prediction model
    /// (default): rejects steady currents, filters noisy estimates, does not wind up in dodges.
    #[default]
    Observer,
    /// Integral action: the disturbance force integrates the position error.
    Integral,
    /// None: the paper's model as it is.
    Off,
}

/// Which tracking errors set AMPC's adaptive weights (eq 20–22).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum AmpcWeightAxes {
    /// Each axis from its own mean error (default).
    #[default]
    PerAxis,
    /// One weight for x and y, from the y error: §3.1's "the weights in the X direction and the
    /// Y direction are equal … adjusts the weight matrix according to the errors in the Y
    /// direction" (z, when planned, keeps its own).
    SharedY,
}

/// How MOAC's velocity constraint is posed over the horizon (eq 23–32).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum VoForm {
    /// On every predicted velocity: n·(v_{k+j} − v_obs) ≥ 0, each row capped at what the
    /// bounds can reach (default; see `control::vo`).
    #[default]
    Absolute,
    /// The paper's incremental form (eq 23, 28–32): the first predicted velocity gains the
    /// escape increment over the current one, n·v_{k+1} ≥ n·(v_k + u), and every later one
    /// keeps what the previous had, n·v_{k+j} ≥ n·v_{k+j−1}.
    Incremental,
}

/// Which controller every robot runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum ControllerKind {
    /// PD tracker of the reference with damping feed-forward (a baseline).
    #[default]
    Pd,
    /// MPC with fixed tracking weights (eq 9–18), no obstacle constraints.
    Mpc,
    /// MPC with adaptive weights (AMPC, eq 19–22), no obstacle constraints.
    Ampc,
    /// AMPC plus the moving-obstacle-avoidance constraint (MOAC, eq 23–33).
    MoacAmpc,
    /// AMPC plus VO constraints whose escape velocity is drawn at random (the paper's RS-AMPC).
    RsAmpc,
}

impl ControllerKind {
    /// The kind as a scenario file spells it (`moac-ampc`, …).
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Pd => "pd",
            Self::Mpc => "mpc",
            Self::Ampc => "ampc",
            Self::MoacAmpc => "moac-ampc",
            Self::RsAmpc => "rs-ampc",
        }
    }
}

/// Controller parameters.
///
/// The MPC family (`mpc`, `ampc`, `moac-ampc`, `rs-ampc`) uses its own *model* of the robot
/// (`model_*`: by default the paper's mass without added mass, SPEC §2/§6), not the plant's.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ControllerConfig {
    /// `pd` (default), `mpc`, `ampc`, `moac-ampc` or `rs-ampc`.
    pub kind: ControllerKind,
    /// PD: proportional gain per world axis, N/m (4, 4, 6). Also the MPC's depth hold when `planar`.
    pub kp_npm: [f64; 3],
    /// PD: derivative gain per world axis, N s/m (6, 6, 8). Also the MPC's depth hold when `planar`.
    pub kd_nspm: [f64; 3],
    /// PD: yaw proportional gain, N m/rad (0.2). The MPC family holds yaw with the same PD.
    pub yaw_kp_nmprad: f64,
    /// PD: yaw derivative gain, N m s/rad (0.1).
    pub yaw_kd_nmsprad: f64,
    /// PD: add the model's damping at the reference velocity as feed-forward (true).
    pub feedforward: bool,

    /// MPC: prediction horizon Np, steps (20).
    pub np: usize,
    /// MPC family: farthest a reference sample the QP tracks may lead the robot's estimated
    /// position, m (0, the default: no limit). A robot held up in a crowd then sees its
    /// reference at most this far ahead, so its tracking cost stays bounded and cannot outbid
    /// the VO rows' slack penalty (see "Swarms" in the README).
    pub reference_lead_max_m: f64,
    /// MPC: control horizon Nc ≤ Np, steps (5); inputs are held after Nc.
    pub nc: usize,
    /// MPC: base position-tracking weight Q per world axis, 1/m² (10, 10, 10) (eq 14).
    pub q_base_pm2: [f64; 3],
    /// MPC: velocity-tracking weight per world axis, s²/m² (15, 15, 15). The paper tracks
    /// position only (0); without this damping the model's missing added mass (SPEC §2) makes
    /// every stop overshoot and ring (see `control::mpc`).
    pub q_velocity_s2pm2: [f64; 3],
    /// MPC: weight R of the force increments Δτ per world axis, 1/N² (1, 1, 1) (eq 14).
    pub r_dtau_pn2: [f64; 3],
    /// MPC: quadratic penalty Λ of the slack ε, s²/m² (1e4) (eq 13–14).
    pub slack_quadratic_s2pm2: f64,
    /// MPC: linear penalty of the slack ε, s/m (1e3): makes the soft constraint exact when feasible.
    pub slack_linear_spm: f64,
    /// MPC: slack above which a step counts as slack-active, m/s (1e-5).
    pub slack_tolerance_mps: f64,
    /// MPC: lower bound of Δτ per world axis, N (−0.3 each) (eq 16–18).
    pub dtau_min_n: [f64; 3],
    /// MPC: upper bound of Δτ per world axis, N (0.3 each).
    pub dtau_max_n: [f64; 3],
    /// MPC: lower bound of τ per world axis, N (−1.5 each).
    pub tau_min_n: [f64; 3],
    /// MPC: upper bound of τ per world axis, N (1.5 each).
    pub tau_max_n: [f64; 3],
    /// AMPC: gain K_ada from the mean predicted error to Q_ada, 1/m (1000: the paper's
    /// K_ada = 10 per centimetre, its errors being in cm) (eq 21).
    pub k_ada_pm: f64,
    /// AMPC: offset of the logistic weight 1/(1 + e^(−Q_ada + offset)), dimensionless (2.5) (eq 22).
    pub ampc_offset: f64,
    /// AMPC: the lowest position weight per world axis, 1/m² (0, 0, 0: eq 22 alone); the
    /// adaptive weight is max(floor, Q_base / (1 + e^(−Q_ada + offset))).
    pub ampc_weight_floor_pm2: [f64; 3],
    /// AMPC: `per_axis` (default: each axis from its own error) or `shared_y` (§3.1: one x/y
    /// weight from the y error).
    pub ampc_weight_axes: AmpcWeightAxes,
    /// MPC: offset-free tracking: `observer` (default: a disturbance force estimated by a Kalman
    /// filter that also filters the estimates), `integral` or `off` (see `control::observer`).
    pub offset_free: OffsetFree,
    /// Observer: measured-position noise it assumes, m (default: the sensing's: `truth` 1e-4,
    /// `noisy` its `position_sigma_m`, `camera` the filter's `position_sigma_m`).
    pub observer_position_sigma_m: Option<f64>,
    /// Observer: measured-velocity noise it assumes, m/s (default: the sensing's: `truth` 1e-4,
    /// `noisy` its `velocity_sigma_mps`, `camera` 0.01).
    pub observer_velocity_sigma_mps: Option<f64>,
    /// Observer: control periods by which the measurements lag the present; the observer
    /// predicts them forward through the forces sent since (default: the sensing's: `noisy`
    /// its `latency_s` in whole control periods, else 0).
    pub observer_latency_steps: Option<usize>,
    /// Observer: model error as an acceleration, m/s² (0.01).
    pub observer_accel_sigma_mps2: f64,
    /// Observer: random walk of the disturbance force, N/√s (0.05): its bandwidth.
    pub observer_disturbance_sigma_n_per_sqrt_s: f64,
    /// Observer: random acceleration of the neighbours, whose estimates it also filters for
    /// the VO, m/s² (0.01).
    pub observer_neighbour_accel_sigma_mps2: f64,
    /// Integral action: gain from the position error to the disturbance force, N/(m s) (1.0).
    pub integral_gain_npms: f64,
    /// MPC: plan in the horizontal plane (x, y) and hold depth with the PD (true); false: 3-D.
    pub planar: bool,
    /// MOAC: distance (see `vo_threshold_measure`) under which a neighbour's VO cone is active, m (1.2).
    pub vo_threshold_m: f64,
    /// MOAC: what `vo_threshold_m` is compared with: `clearance` (default: centre distance minus
    /// both avoidance radii) or `centre` (centre distance).
    pub vo_threshold_measure: VoThresholdMeasure,
    /// MOAC: margin added to r_rob + r_obs in the cone's radius, m (0.05).
    pub vo_margin_m: f64,
    /// MOAC: avoid the other robots too (member avoidance, true); false: obstacles only (Fig 12(f)).
    pub vo_avoid_robots: bool,
    /// MOAC: `absolute` (default) or `incremental` (the paper's eq 28–32) VO rows.
    pub vo_form: VoForm,
    /// MOAC: only collisions within this time make a VO: the cones are truncated at this
    /// horizon, s (10); 0 gives the paper's infinite cones, which forbid any approach to a
    /// neighbour at rest however slow (two robots whose goals lie inside each other's
    /// threshold then stop short of them).
    pub vo_time_horizon_s: f64,
    /// MOAC: relative speed away from a neighbour demanded when already within r, m/s (0.05).
    pub vo_inside_escape_mps: f64,
    /// MOAC: with a value > 0, the escape demanded from within r grows with the depth, as
    /// (r − d)/`vo_inside_escape_ramp_s`, up to `vo_inside_escape_mps`, s (0, the default: the
    /// full escape at once).
    pub vo_inside_escape_ramp_s: f64,
    /// MOAC: fraction of the velocity change the Δτ/τ bounds allow by each predicted step that
    /// the VO rows may demand, dimensionless in (0, 1] (0.8); keeps the rows reachable so that the
    /// one slack ε is not spent on the first steps (see `control::mpc`).
    pub vo_escape_authority: f64,
    /// MOAC: share of the velocity change to a robot neighbour's cone boundary this robot takes
    /// on, in (0, 1] (1, the paper: all of it; 0.5: ORCA's reciprocal half, the neighbour
    /// taking the other half). The half-plane n·v ≥ β becomes n·v ≥ n·v_now + share·(β − n·v_now).
    /// Obstacles do not reciprocate: their cones always take the whole change.
    pub vo_robot_share: f64,
    /// MOAC: how much of the shared slack ε an obstacle's VO row gives way by, in (0, 1] (1, the
    /// paper's eq 13: every row n·v ≥ β − ε; w: n·v ≥ β − w·ε). Robot rows always give the whole
    /// ε. Below 1 a robot squeezed between neighbours and an obstacle buys its slack from the
    /// robots, which dodge too, before the obstacle, which does not: loosening an obstacle row by
    /// δ costs (δ/w)² in Λε².
    pub vo_obstacle_slack_weight: f64,
    /// MOAC: with a value > 0, a row of a neighbour already within the combined radius r gives
    /// way to the slack the less the deeper it is: its weight is multiplied by
    /// max(0.05, 1 − (r − d)/`vo_slack_depth_m`), so in a jam the slack is bought from the
    /// neighbours with room to spare, not from the one about to touch, m (0, the default: every
    /// robot row gives all of ε).
    pub vo_slack_depth_m: f64,
    /// MOAC: pass on the right. A relative velocity inside a cone and within this fraction of
    /// the cone's half-angle α of its axis on the port side escapes by the starboard leg
    /// instead of the nearest one, in [0, 1] (0, the paper: always the nearest leg).
    pub vo_starboard_bias: f64,
    /// MOAC / RS: most neighbours whose VO rows one QP gets: of those within `vo_threshold_m`,
    /// the nearest by the threshold's measure (ties by index), count (0, the default: all).
    pub vo_max_neighbours: usize,
    /// MOAC / RS: of the neighbours within `vo_threshold_m`, keep only those that can reach the
    /// robot within this time at their present closing speed (clearance ≤ `vo_margin_m` +
    /// closing speed × this), s (0, the default: all of them).
    pub vo_reach_s: f64,
    /// MOAC / RS: past the control horizon, pose each VO half-plane on every
    /// `vo_row_stride`-th predicted step only: every step up to v_{k+Nc}, then
    /// v_{k+Nc+stride}, v_{k+Nc+2·stride}, … and always v_{k+Np} (see `control::qp::vo_steps`),
    /// count (1, the default: every step, Np rows per cone). Each row costs the QP's
    /// factorisation; with Np 20 and Nc 5, 4 poses 9 of the 20 steps.
    pub vo_row_stride: usize,
    /// RS-AMPC: radius of the ball around the current velocity the escape velocity is drawn from, m/s (0.2).
    pub rs_sample_radius_mps: f64,
    /// RS-AMPC: draws before falling back to the nearest-boundary escape, count (64).
    pub rs_max_draws: u32,
    /// RS-AMPC: constant mixed into the controller's seed for its random stream (0x5253_4d50_4300).
    pub rs_seed_stream: u64,
    /// MPC model: mass per world axis, kg (6.5 each: the paper's M, no added mass).
    pub model_mass_kg: [f64; 3],
    /// MPC model: linear damping D_l per world axis, N s/m (2, 2, 3).
    pub model_linear_damping_nspm: [f64; 3],
    /// MPC model: quadratic damping D_nl per world axis, N s²/m² (18, 18, 30).
    pub model_quadratic_damping_ns2pm2: [f64; 3],
    /// MPC: QP form: `auto` (default: `condensed` while its dense part is small, else `sparse`;
    /// see `control::qp::QpForm`), `condensed` or `sparse`.
    pub qp_form: QpForm,
    /// MPC: before clarabel, try the QP's cost minimiser with ε = 0 and no inequality row; when
    /// it satisfies every row it is the exact optimum and clarabel is not called (true; see
    /// `control::qp`'s `unconstrained_optimum`). false hands every QP to clarabel.
    pub qp_unconstrained_first: bool,
    /// MPC: the QP's solver: `clarabel` (default) or `dual-active-set` (exact, condensed form
    /// only, clarabel when it fails; several times faster on a crowd's many-row QPs). The
    /// latter starts from the unconstrained minimiser, so `qp_unconstrained_first` is moot.
    pub qp_solver: QpSolverKind,
    /// MPC: clarabel's iteration limit, count (200); 1 forces a fallback (for tests).
    pub solver_max_iter: u32,
    /// MPC: keep clarabel's solver between steps and update its data when the sparsity is
    /// unchanged (true); false rebuilds it every step.
    pub solver_reuse: bool,
}

impl Default for ControllerConfig {
    fn default() -> Self {
        Self {
            kind: ControllerKind::Pd,
            kp_npm: [4.0, 4.0, 6.0],
            kd_nspm: [6.0, 6.0, 8.0],
            yaw_kp_nmprad: 0.2,
            yaw_kd_nmsprad: 0.1,
            feedforward: true,
            np: 20,
            reference_lead_max_m: 0.0,
            nc: 5,
            q_base_pm2: [10.0, 10.0, 10.0],
            q_velocity_s2pm2: [15.0, 15.0, 15.0],
            r_dtau_pn2: [1.0, 1.0, 1.0],
            slack_quadratic_s2pm2: 1e4,
            slack_linear_spm: 1e3,
            slack_tolerance_mps: 1e-5,
            dtau_min_n: [-0.3; 3],
            dtau_max_n: [0.3; 3],
            tau_min_n: [-1.5; 3],
            tau_max_n: [1.5; 3],
            k_ada_pm: 1000.0,
            ampc_offset: 2.5,
            ampc_weight_floor_pm2: [0.0; 3],
            ampc_weight_axes: AmpcWeightAxes::PerAxis,
            offset_free: OffsetFree::Observer,
            observer_position_sigma_m: None,
            observer_velocity_sigma_mps: None,
            observer_latency_steps: None,
            observer_accel_sigma_mps2: 0.01,
            observer_disturbance_sigma_n_per_sqrt_s: 0.05,
            observer_neighbour_accel_sigma_mps2: 0.01,
            integral_gain_npms: 1.0,
            planar: true,
            vo_threshold_m: 1.2,
            vo_threshold_measure: VoThresholdMeasure::Clearance,
            vo_margin_m: 0.05,
            vo_avoid_robots: true,
            vo_form: VoForm::Absolute,
            vo_time_horizon_s: 10.0,
            vo_inside_escape_mps: 0.05,
            vo_inside_escape_ramp_s: 0.0,
            vo_escape_authority: 0.8,
            vo_robot_share: 1.0,
            vo_obstacle_slack_weight: 1.0,
            vo_slack_depth_m: 0.0,
            vo_starboard_bias: 0.0,
            vo_max_neighbours: 0,
            vo_reach_s: 0.0,
            vo_row_stride: 1,
            rs_sample_radius_mps: 0.2,
            rs_max_draws: 64,
            rs_seed_stream: 0x5253_4d50_4300,
            model_mass_kg: [6.5; 3],
            model_linear_damping_nspm: [2.0, 2.0, 3.0],
            model_quadratic_damping_ns2pm2: [18.0, 18.0, 30.0],
            qp_form: QpForm::Auto,
            qp_unconstrained_first: true,
            qp_solver: QpSolverKind::Clarabel,
            solver_max_iter: 200,
            solver_reuse: true,
        }
    }
}

impl ControllerConfig {
    /// Push every semantic problem of this block onto `out`, with paths like `controller.np`.
    pub fn validate(&self, out: &mut Vec<FieldIssue>) {
        let mut push = |field: &str, message: String| {
            out.push(FieldIssue {
                path: format!("controller.{field}"),
                message,
            });
        };
        fn finite3(v: &[f64; 3]) -> bool {
            v.iter().all(|x| x.is_finite())
        }
        for (name, v) in [
            ("kp_npm", &self.kp_npm),
            ("kd_nspm", &self.kd_nspm),
            ("q_base_pm2", &self.q_base_pm2),
            ("q_velocity_s2pm2", &self.q_velocity_s2pm2),
            ("ampc_weight_floor_pm2", &self.ampc_weight_floor_pm2),
            ("model_linear_damping_nspm", &self.model_linear_damping_nspm),
            (
                "model_quadratic_damping_ns2pm2",
                &self.model_quadratic_damping_ns2pm2,
            ),
        ] {
            if !finite3(v) || v.iter().any(|x| *x < 0.0) {
                push(name, format!("expected three finite values ≥ 0, got {v:?}"));
            }
        }
        for (name, v) in [
            ("r_dtau_pn2", &self.r_dtau_pn2),
            ("model_mass_kg", &self.model_mass_kg),
        ] {
            if !finite3(v) || v.iter().any(|x| *x <= 0.0) {
                push(name, format!("expected three finite values > 0, got {v:?}"));
            }
        }
        for (name, v) in [
            ("yaw_kp_nmprad", self.yaw_kp_nmprad),
            ("yaw_kd_nmsprad", self.yaw_kd_nmsprad),
            ("k_ada_pm", self.k_ada_pm),
            ("reference_lead_max_m", self.reference_lead_max_m),
            ("vo_reach_s", self.vo_reach_s),
            ("vo_margin_m", self.vo_margin_m),
            ("vo_time_horizon_s", self.vo_time_horizon_s),
            ("vo_inside_escape_mps", self.vo_inside_escape_mps),
            ("vo_inside_escape_ramp_s", self.vo_inside_escape_ramp_s),
            ("vo_slack_depth_m", self.vo_slack_depth_m),
            ("observer_accel_sigma_mps2", self.observer_accel_sigma_mps2),
            (
                "observer_disturbance_sigma_n_per_sqrt_s",
                self.observer_disturbance_sigma_n_per_sqrt_s,
            ),
            ("integral_gain_npms", self.integral_gain_npms),
            (
                "observer_neighbour_accel_sigma_mps2",
                self.observer_neighbour_accel_sigma_mps2,
            ),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                push(name, format!("expected a finite value ≥ 0, got {v}"));
            }
        }
        for (name, v) in [
            ("slack_quadratic_s2pm2", self.slack_quadratic_s2pm2),
            ("slack_linear_spm", self.slack_linear_spm),
            ("slack_tolerance_mps", self.slack_tolerance_mps),
            ("vo_threshold_m", self.vo_threshold_m),
            ("rs_sample_radius_mps", self.rs_sample_radius_mps),
        ] {
            if !(v.is_finite() && v > 0.0) {
                push(name, format!("expected a finite value > 0, got {v}"));
            }
        }
        for (name, v) in [
            ("observer_position_sigma_m", self.observer_position_sigma_m),
            (
                "observer_velocity_sigma_mps",
                self.observer_velocity_sigma_mps,
            ),
        ] {
            if let Some(v) = v.filter(|v| !(v.is_finite() && *v > 0.0)) {
                push(name, format!("expected a finite value > 0, got {v}"));
            }
        }
        if !self.ampc_offset.is_finite() {
            push(
                "ampc_offset",
                format!("expected a finite value, got {}", self.ampc_offset),
            );
        }
        if self.np == 0 || self.np > 500 {
            push("np", format!("expected 1 ≤ np ≤ 500, got {}", self.np));
        }
        if self.vo_row_stride == 0 || self.vo_row_stride > self.np {
            push(
                "vo_row_stride",
                format!(
                    "expected 1 ≤ vo_row_stride ≤ np = {}, got {}",
                    self.np, self.vo_row_stride
                ),
            );
        }
        if self.nc == 0 || self.nc > self.np {
            push(
                "nc",
                format!("expected 1 ≤ nc ≤ np = {}, got {}", self.np, self.nc),
            );
        }
        if self.qp_solver == QpSolverKind::DualActiveSet && self.qp_form == QpForm::Sparse {
            push(
                "qp_solver",
                "the dual active-set solver takes the condensed form: set qp_form to \"auto\" or \"condensed\", or qp_solver to \"clarabel\"".to_string(),
            );
        }
        if !(0.0..=1.0).contains(&self.vo_starboard_bias) {
            push(
                "vo_starboard_bias",
                format!(
                    "expected 0 ≤ vo_starboard_bias ≤ 1, got {}",
                    self.vo_starboard_bias
                ),
            );
        }
        if !(self.vo_robot_share > 0.0 && self.vo_robot_share <= 1.0) {
            push(
                "vo_robot_share",
                format!(
                    "expected 0 < vo_robot_share ≤ 1, got {}",
                    self.vo_robot_share
                ),
            );
        }
        if !(self.vo_obstacle_slack_weight > 0.0 && self.vo_obstacle_slack_weight <= 1.0) {
            push(
                "vo_obstacle_slack_weight",
                format!(
                    "expected 0 < vo_obstacle_slack_weight ≤ 1, got {}",
                    self.vo_obstacle_slack_weight
                ),
            );
        }
        if !(self.vo_escape_authority > 0.0 && self.vo_escape_authority <= 1.0) {
            push(
                "vo_escape_authority",
                format!(
                    "expected a value in (0, 1], got {}",
                    self.vo_escape_authority
                ),
            );
        }
        if let Some(n) = self.observer_latency_steps.filter(|n| *n > 100) {
            push(
                "observer_latency_steps",
                format!("expected at most 100 control periods, got {n}"),
            );
        }
        if self.rs_max_draws == 0 {
            push("rs_max_draws", "expected at least 1".to_string());
        }
        if self.solver_max_iter == 0 {
            push("solver_max_iter", "expected at least 1".to_string());
        }
        for (lo_name, lo, hi_name, hi, zero_inside) in [
            (
                "dtau_min_n",
                &self.dtau_min_n,
                "dtau_max_n",
                &self.dtau_max_n,
                true,
            ),
            (
                "tau_min_n",
                &self.tau_min_n,
                "tau_max_n",
                &self.tau_max_n,
                false,
            ),
        ] {
            if !finite3(lo) {
                push(lo_name, format!("expected three finite values, got {lo:?}"));
            }
            if !finite3(hi) {
                push(hi_name, format!("expected three finite values, got {hi:?}"));
            }
            for axis in 0..3 {
                if lo[axis] >= hi[axis] {
                    push(
                        &format!("{hi_name}[{axis}]"),
                        format!(
                            "expected above {lo_name}[{axis}] = {}, got {}",
                            lo[axis], hi[axis]
                        ),
                    );
                }
                // Δτ = 0 must be allowed, or holding a force would be infeasible.
                if zero_inside && (lo[axis] > 0.0 || hi[axis] < 0.0) {
                    push(
                        &format!("{lo_name}[{axis}]"),
                        format!(
                            "expected {lo_name}[{axis}] ≤ 0 ≤ {hi_name}[{axis}], got {} … {}",
                            lo[axis], hi[axis]
                        ),
                    );
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_validate_clean() {
        let mut out = Vec::new();
        ControllerConfig::default().validate(&mut out);
        assert!(out.is_empty(), "{out:?}");
    }

    #[test]
    fn bad_fields_are_named() {
        let cfg = ControllerConfig {
            np: 5,
            nc: 6,
            tau_min_n: [2.0, -1.0, -1.0],
            model_mass_kg: [6.5, 0.0, 6.5],
            vo_escape_authority: 1.5,
            vo_row_stride: 0,
            vo_robot_share: 0.0,
            vo_obstacle_slack_weight: 0.0,
            vo_starboard_bias: f64::NAN,
            qp_solver: QpSolverKind::DualActiveSet,
            qp_form: QpForm::Sparse,
            ..ControllerConfig::default()
        };
        let mut out = Vec::new();
        cfg.validate(&mut out);
        let paths: Vec<&str> = out.iter().map(|i| i.path.as_str()).collect();
        for p in [
            "controller.nc",
            "controller.tau_max_n[0]",
            "controller.model_mass_kg",
            "controller.vo_escape_authority",
            "controller.vo_row_stride",
            "controller.vo_robot_share",
            "controller.vo_obstacle_slack_weight",
            "controller.vo_starboard_bias",
            "controller.qp_solver",
        ] {
            assert!(paths.contains(&p), "{p} missing from {paths:?}");
        }
        assert_eq!(out.len(), 9, "{out:?}");
    }

    #[test]
    fn kinds_parse_kebab_case() {
        let cfg: ControllerConfig =
            toml::from_str("kind = \"moac-ampc\"\nqp_form = \"condensed\"\nnp = 15").unwrap();
        assert_eq!(cfg.kind, ControllerKind::MoacAmpc);
        assert_eq!(cfg.qp_form, QpForm::Condensed);
        assert_eq!(cfg.np, 15);
        assert_eq!(cfg.nc, 5);
        let cfg: ControllerConfig = toml::from_str("kind = \"rs-ampc\"").unwrap();
        assert_eq!(cfg.kind, ControllerKind::RsAmpc);
        assert_eq!(cfg.qp_solver, QpSolverKind::Clarabel);
        let cfg: ControllerConfig = toml::from_str("qp_solver = \"dual-active-set\"").unwrap();
        assert_eq!(cfg.qp_solver, QpSolverKind::DualActiveSet);
    }
}
