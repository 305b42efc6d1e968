//! The disturbance-current field v_current(p, t) (SPEC §3, "pool-wall disturbance currents").
//!
//! The paper's pool runs were disturbed by "the reflection of the water flow fluctuation through
//! the wall caused by the robot movement" and by "large random flows"; its simulations had none.
//! The plant uses the current through the relative velocity v_r = v − v_current (SPEC §2, eq 4/6/9).
//! The field is `scale × Σ term_scale × term`, each term off unless its `[currents.*]` table is
//! present ([`CurrentsConfig`]), every random draw from a ChaCha8Rng seeded from the scenario seed
//! with a stream constant of its own, so terms stay reproducible when others are switched on or off.
//!
//! 1. **Steady** (SPEC §3.1): a constant uniform velocity.
//! 2. **Gauss–Markov** (SPEC §3.2, Fossen's first-order model v̇ = −(v − μ)/τ + w per world axis):
//!    spatially uniform, advanced with the exact discretisation
//!    v' = μ + e^{−Δt/τ}(v − μ) + σ √(1 − e^{−2Δt/τ}) N(0, 1), then clamped to |v| ≤ clamp; σ is the
//!    stationary standard deviation, and the initial state is drawn from the stationary law, so the
//!    process is stationary from t = 0 whatever Δt the caller uses.
//! 3. **Circulation** (SPEC §3.3): a stream function ψ = Σ a_nm(t) sin(nπx/L) sin(mπy/W),
//!    n, m = 1…max_mode, with u = ∂ψ/∂y, v = −∂ψ/∂x, w = 0. Each mode has a random amplitude
//!    ∝ U(0.5, 1)/(n² + m²) (larger scales carry more energy), a random phase and a random period
//!    within ±30 % of `period_s`: a_nm(t) = A_nm cos(2πt/T_nm + φ_nm). The A_nm are normalised so
//!    that the RMS horizontal speed over the pool and over time is `amplitude_mps`/√2, as for a
//!    sinusoid of that amplitude: the modes are orthogonal over the rectangle, so
//!    ⟨|u|²⟩ = Σ A_nm² k_nm² / 8 with k_nm = π√((n/L)² + (m/W)²). By Cauchy–Schwarz the speed is
//!    then bounded everywhere by Σ A_nm k_nm ≤ 2·max_mode·`amplitude_mps`. The field is divergence-free by construction (∂²ψ/∂x∂y − ∂²ψ/∂y∂x = 0), and
//!    the normal flow vanishes on the walls because u ∝ sin(nπx/L) = 0 at x ∈ {0, L} and
//!    v ∝ sin(mπy/W) = 0 at y ∈ {0, W}. It is uniform in depth and zero outside the pool in plan.
//!    Open water uses the same modes on the square tile [0, domain_m]²; the series continues
//!    smoothly (by odd reflection) outside it, so the field exists everywhere.
//! 4. **Wakes and wall reflections** (SPEC §3.4): robot i at p_i moving at v_i induces
//!    gain · v_i · exp(−|p − p_i|²/r²) (truncated at 4 r, where it is below 1.2e−7 of its peak).
//!    In a pool each side wall mirrors it by the method of images: the image of a source at (x, y)
//!    across x = 0 sits at (−x, y) with v_x reversed, and likewise across x = L, y = 0, y = W
//!    (second order optionally: the four corner images and the four double reflections across
//!    opposite walls). An image of order k is multiplied by attenuation^k and is seen at probe p
//!    with the retarded state: the latest recorded state (t_e, p_e, v_e) of the source whose image
//!    has had time to reach p, i.e. (t − t_e) · wave_speed ≥ |p − image(p_e)| (zero-order hold
//!    between records, so nothing arrives early). The records are a per-robot history covering
//!    5 r / wave_speed plus one older record: an image that arrives later is outside the kernel's
//!    support anyway (4 r, plus a margin of one radius for the robot's motion in one step). A
//!    robot's own direct wake is left out when the field is sampled at that robot (its images are
//!    not). Floor and surface are not mirrored.
//! 5. **Gusts** (SPEC §3.5): onsets form a Poisson process of rate `rate_hz`; each gust has a random
//!    horizontal direction, a peak drawn in [0.5, 1] × `magnitude_mps`, a raised-cosine profile
//!    sin²(π(t − t_0)/duration) (smooth at both ends), and is either spatially uniform or a
//!    horizontal Gaussian exp(−ρ²/R²) about a centre drawn uniformly in the pool (open water: in
//!    [0, domain_m]²).
//!
//! Sampling is cheap: the time-only parts (mode amplitudes, Gauss–Markov state, gust profiles) are
//! computed in [`CurrentField::advance`], so [`CurrentField::sample`] evaluates 4·max_mode sines and
//! cosines, the active gusts, and for each robot one kernel plus a binary search per image.

use std::collections::VecDeque;
use std::f64::consts::PI;

use nalgebra::Vector3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

use crate::scenario::{
    CirculationConfig, CurrentsConfig, GaussMarkovConfig, GustsConfig, PoolBounds, WakesConfig,
};

/// ChaCha stream of the Gauss–Markov term.
const STREAM_GAUSS_MARKOV: u64 = 0x6375_7272_0000_0002;
/// ChaCha stream of the circulation modes.
const STREAM_CIRCULATION: u64 = 0x6375_7272_0000_0003;
/// ChaCha stream of the gusts.
const STREAM_GUSTS: u64 = 0x6375_7272_0000_0005;

/// Wake kernels are cut at this many radii (exp(−16) ≈ 1.1e−7 of the peak).
pub const WAKE_CUTOFF_RADII: f64 = 4.0;

fn stream_rng(seed: u64, stream: u64) -> ChaCha8Rng {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(stream);
    rng
}

/// A robot as a source of wake: its position and velocity in the world frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WakeSource {
    /// Position, world frame, m.
    pub position_m: Vector3<f64>,
    /// Velocity, world frame, m/s.
    pub velocity_mps: Vector3<f64>,
}

/// The field at one point split by term, each already multiplied by its own and the global scale.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct CurrentTerms {
    /// Steady uniform current, m/s.
    pub steady: Vector3<f64>,
    /// Gauss–Markov current, m/s.
    pub gauss_markov: Vector3<f64>,
    /// Pool circulation, m/s.
    pub circulation: Vector3<f64>,
    /// Direct robot wakes, m/s.
    pub wakes_direct: Vector3<f64>,
    /// Wall images of the robot wakes, m/s.
    pub wakes_reflected: Vector3<f64>,
    /// Gusts, m/s.
    pub gusts: Vector3<f64>,
}

impl CurrentTerms {
    /// The sum of all terms, m/s.
    pub fn total(&self) -> Vector3<f64> {
        self.steady
            + self.gauss_markov
            + self.circulation
            + self.wakes_direct
            + self.wakes_reflected
            + self.gusts
    }
}

/// The disturbance-current field of a run (SPEC §3): stateful terms advance with the simulation.
#[derive(Debug, Clone)]
pub struct CurrentField {
    scale: f64,
    steady: Option<(f64, Vector3<f64>)>,
    gauss_markov: Option<GaussMarkov>,
    circulation: Option<Circulation>,
    wakes: Option<Wakes>,
    gusts: Option<Gusts>,
}

impl CurrentField {
    /// Build the field at t = 0 from a (validated) config, the pool (None: open water) and the seed.
    pub fn new(config: &CurrentsConfig, pool: Option<PoolBounds>, seed: u64) -> Self {
        Self {
            scale: config.scale,
            steady: config.steady.as_ref().map(|s| {
                let v = s.velocity_mps;
                (s.scale, Vector3::new(v[0], v[1], v[2]))
            }),
            gauss_markov: config
                .gauss_markov
                .as_ref()
                .map(|g| GaussMarkov::new(g, seed)),
            circulation: config
                .circulation
                .as_ref()
                .map(|c| Circulation::new(c, pool, seed)),
            wakes: config.wakes.as_ref().map(|w| Wakes::new(w, pool)),
            gusts: config.gusts.as_ref().map(|g| Gusts::new(g, pool, seed)),
        }
    }

    /// Advance the stateful terms (Gauss–Markov, mode amplitudes, gusts, wake history) from
    /// t_s to t_s + dt_s (the run's clock); sources are the robots in scenario order, at time
    /// t_s. The field keeps no clock of its own: [`Self::sample`] is told the time.
    pub fn advance(&mut self, t_s: f64, dt_s: f64, sources: &[WakeSource]) {
        let new_time_s = t_s + dt_s;
        if let Some(g) = &mut self.gauss_markov {
            g.advance(dt_s);
        }
        if let Some(c) = &mut self.circulation {
            c.set_time(new_time_s);
        }
        if let Some(w) = &mut self.wakes {
            w.record(t_s, new_time_s, sources);
        }
        if let Some(g) = &mut self.gusts {
            g.advance_to(new_time_s);
        }
    }

    /// The current at p at `t_s`, the time of the last advance, m/s; `exclude_source = Some(i)`
    /// drops robot i's direct wake (its wall reflections stay).
    pub fn sample(
        &self,
        p_world_m: &Vector3<f64>,
        t_s: f64,
        exclude_source: Option<usize>,
    ) -> Vector3<f64> {
        if self.scale == 0.0 {
            return Vector3::zeros();
        }
        self.sample_terms(p_world_m, t_s, exclude_source).total()
    }

    /// Like [`Self::sample`], split by term (for plots and diagnostics).
    pub fn sample_terms(
        &self,
        p: &Vector3<f64>,
        t_s: f64,
        exclude_source: Option<usize>,
    ) -> CurrentTerms {
        let s = self.scale;
        let mut out = CurrentTerms::default();
        if let Some((k, v)) = &self.steady {
            out.steady = s * k * v;
        }
        if let Some(g) = &self.gauss_markov {
            out.gauss_markov = s * g.scale * g.state_mps;
        }
        if let Some(c) = &self.circulation {
            out.circulation = s * c.scale * c.velocity(p);
        }
        if let Some(w) = &self.wakes {
            let (direct, reflected) = w.velocity(p, t_s, exclude_source);
            out.wakes_direct = s * w.scale * direct;
            out.wakes_reflected = s * w.scale * reflected;
        }
        if let Some(g) = &self.gusts {
            out.gusts = s * g.scale * g.velocity(p);
        }
        out
    }

    /// Whether any term is on with a non-zero scale (callers may skip sampling otherwise).
    pub fn is_active(&self) -> bool {
        self.scale != 0.0
            && (self.steady.as_ref().is_some_and(|(k, _)| *k != 0.0)
                || self.gauss_markov.as_ref().is_some_and(|g| g.scale != 0.0)
                || self.circulation.as_ref().is_some_and(|c| c.scale != 0.0)
                || self.wakes.as_ref().is_some_and(|w| w.scale != 0.0)
                || self.gusts.as_ref().is_some_and(|g| g.scale != 0.0))
    }
}

/// First-order Gauss–Markov process per axis (Fossen), exact discretisation.
#[derive(Debug, Clone)]
struct GaussMarkov {
    scale: f64,
    mean_mps: Vector3<f64>,
    sigma_mps: Vector3<f64>,
    tau_s: f64,
    clamp_mps: Vector3<f64>,
    state_mps: Vector3<f64>,
    rng: ChaCha8Rng,
}

impl GaussMarkov {
    fn new(cfg: &GaussMarkovConfig, seed: u64) -> Self {
        let m = cfg.mean_mps;
        let s = cfg.sigma_mps;
        let c = cfg.effective_clamp_mps();
        let mut g = Self {
            scale: cfg.scale,
            mean_mps: Vector3::new(m[0], m[1], m[2]),
            sigma_mps: Vector3::new(s[0], s[1], s[2]).map(|x| x.max(0.0)),
            // a non-positive τ would blow up e^{−Δt/τ}; validation rejects it, this keeps it finite
            tau_s: cfg.tau_s.max(1e-9),
            clamp_mps: Vector3::new(c[0], c[1], c[2]).map(|x| x.abs()),
            state_mps: Vector3::zeros(),
            rng: stream_rng(seed, STREAM_GAUSS_MARKOV),
        };
        // start from the stationary law so the statistics do not depend on a transient
        for i in 0..3 {
            let n: f64 = g.rng.sample(StandardNormal);
            g.state_mps[i] = g.clamp(i, g.mean_mps[i] + g.sigma_mps[i] * n);
        }
        g
    }

    fn clamp(&self, i: usize, v: f64) -> f64 {
        v.clamp(-self.clamp_mps[i], self.clamp_mps[i])
    }

    fn advance(&mut self, dt_s: f64) {
        if dt_s <= 0.0 {
            return;
        }
        let phi = (-dt_s / self.tau_s).exp();
        // √(1 − e^{−2Δt/τ}) via expm1: exact for small Δt/τ
        let q = (-(-2.0 * dt_s / self.tau_s).exp_m1()).sqrt();
        for i in 0..3 {
            let n: f64 = self.rng.sample(StandardNormal);
            let m = self.mean_mps[i];
            let v = m + phi * (self.state_mps[i] - m) + self.sigma_mps[i] * q * n;
            self.state_mps[i] = self.clamp(i, v);
        }
    }
}

/// Stream-function circulation modes.
#[derive(Debug, Clone)]
struct Circulation {
    scale: f64,
    length_m: f64,
    width_m: f64,
    /// Zero outside [0, L] × [0, W] (a pool); open water extends the series everywhere.
    bounded: bool,
    /// nπ/L, n = 1…N, 1/m.
    kx: Vec<f64>,
    /// mπ/W, m = 1…M, 1/m.
    ky: Vec<f64>,
    /// Peak stream-function amplitude A_nm, m²/s, index (n−1)·M + (m−1).
    amp: Vec<f64>,
    /// Angular frequency of each mode, rad/s.
    omega: Vec<f64>,
    /// Phase of each mode, rad.
    phase: Vec<f64>,
    /// a_nm at the present time, m²/s.
    coef_now: Vec<f64>,
}

impl Circulation {
    fn new(cfg: &CirculationConfig, pool: Option<PoolBounds>, seed: u64) -> Self {
        let (length_m, width_m, bounded) = match pool {
            Some(b) => (b.length_m, b.width_m, true),
            None => (cfg.domain_m, cfg.domain_m, false),
        };
        let modes = cfg.max_mode as usize;
        let kx: Vec<f64> = (1..=modes).map(|n| n as f64 * PI / length_m).collect();
        let ky: Vec<f64> = (1..=modes).map(|m| m as f64 * PI / width_m).collect();
        let period_s = cfg.period_s;
        let mut rng = stream_rng(seed, STREAM_CIRCULATION);
        let count = modes * modes;
        let (mut amp, mut omega, mut phase) = (
            Vec::with_capacity(count),
            Vec::with_capacity(count),
            Vec::with_capacity(count),
        );
        let mut mean_square = 0.0;
        for n in 1..=modes {
            for m in 1..=modes {
                let a = rng.random_range(0.5..1.0) / ((n * n + m * m) as f64);
                let k = (kx[n - 1].powi(2) + ky[m - 1].powi(2)).sqrt();
                // ⟨|u|²⟩ over the rectangle and over time of one mode: A² k² / 8
                mean_square += a * a * k * k / 8.0;
                amp.push(a);
                omega.push(2.0 * PI / (period_s * rng.random_range(0.7..1.3)));
                phase.push(rng.random_range(0.0..2.0 * PI));
            }
        }
        // the modes are orthogonal over the rectangle, so mean squares add; scale them to an RMS
        // speed of amplitude/√2, as for a sinusoid of that amplitude
        let norm = if mean_square > 0.0 {
            cfg.amplitude_mps / (2.0 * mean_square).sqrt()
        } else {
            0.0
        };
        for a in &mut amp {
            *a *= norm;
        }
        let mut c = Self {
            scale: cfg.scale,
            length_m,
            width_m,
            bounded,
            kx,
            ky,
            amp,
            omega,
            phase,
            coef_now: vec![0.0; count],
        };
        c.set_time(0.0);
        c
    }

    fn set_time(&mut self, t_s: f64) {
        for (i, c) in self.coef_now.iter_mut().enumerate() {
            *c = self.amp[i] * (self.omega[i] * t_s + self.phase[i]).cos();
        }
    }

    fn velocity(&self, p: &Vector3<f64>) -> Vector3<f64> {
        let (x, y) = (p.x, p.y);
        if self.bounded
            && !((0.0..=self.length_m).contains(&x) && (0.0..=self.width_m).contains(&y))
        {
            return Vector3::zeros();
        }
        let m_count = self.ky.len();
        let (mut u, mut v) = (0.0, 0.0);
        for (ni, kx) in self.kx.iter().enumerate() {
            let (sx, cx) = (kx * x).sin_cos();
            let row = &self.coef_now[ni * m_count..(ni + 1) * m_count];
            // Σ_m a_nm k_y sin·cos and Σ_m a_nm sin(k_y y), per n
            let (mut su, mut sv) = (0.0, 0.0);
            for (a, ky) in row.iter().zip(&self.ky) {
                let (sy, cy) = (ky * y).sin_cos();
                su += a * ky * cy;
                sv += a * sy;
            }
            u += sx * su;
            v -= kx * cx * sv;
        }
        Vector3::new(u, v, 0.0)
    }
}

/// One recorded state of a wake source.
#[derive(Debug, Clone, Copy)]
struct WakeRecord {
    t_s: f64,
    p: Vector3<f64>,
    v: Vector3<f64>,
}

/// A wall image: x' = sx·x + ox, y' = sy·y + oy (velocities by sx, sy), amplitude `factor`.
#[derive(Debug, Clone, Copy)]
struct Image {
    sx: f64,
    ox: f64,
    sy: f64,
    oy: f64,
    factor: f64,
}

impl Image {
    fn position(&self, p: &Vector3<f64>) -> Vector3<f64> {
        Vector3::new(self.sx * p.x + self.ox, self.sy * p.y + self.oy, p.z)
    }
    fn velocity(&self, v: &Vector3<f64>) -> Vector3<f64> {
        Vector3::new(self.sx * v.x, self.sy * v.y, v.z)
    }
    /// Squared distance from p to the image of the box (lo, hi) (an axis-aligned box again).
    fn box_distance2(&self, (lo, hi): &(Vector3<f64>, Vector3<f64>), p: &Vector3<f64>) -> f64 {
        let (a, b) = (self.position(lo), self.position(hi));
        let gap = |q: f64, u: f64, v: f64| {
            let (lo, hi) = if u <= v { (u, v) } else { (v, u) };
            (lo - q).max(q - hi).max(0.0)
        };
        gap(p.x, a.x, b.x).powi(2) + gap(p.y, a.y, b.y).powi(2) + gap(p.z, a.z, b.z).powi(2)
    }
}

/// Robot wakes with delayed, attenuated wall images.
#[derive(Debug, Clone)]
struct Wakes {
    scale: f64,
    gain: f64,
    inv_radius2: f64,
    cutoff2_m2: f64,
    wave_speed_mps: f64,
    /// How long records are kept, s.
    history_s: f64,
    images: Vec<Image>,
    /// Per source, oldest first.
    histories: Vec<VecDeque<WakeRecord>>,
    /// Per source, the (min, max) corners of its recorded positions, m.
    boxes: Vec<(Vector3<f64>, Vector3<f64>)>,
}

impl Wakes {
    fn new(cfg: &WakesConfig, pool: Option<PoolBounds>) -> Self {
        let radius_m = cfg.radius_m;
        let cutoff_m = WAKE_CUTOFF_RADII * radius_m;
        let wave_speed_mps = cfg.wave_speed_mps;
        let att = cfg.attenuation;
        let mut images = Vec::new();
        if let Some(b) = pool {
            let (l2, w2) = (2.0 * b.length_m, 2.0 * b.width_m);
            let single = |sx: f64, ox: f64, sy: f64, oy: f64, factor: f64| Image {
                sx,
                ox,
                sy,
                oy,
                factor,
            };
            // first order: walls x = 0, x = L, y = 0, y = W
            images.push(single(-1.0, 0.0, 1.0, 0.0, att));
            images.push(single(-1.0, l2, 1.0, 0.0, att));
            images.push(single(1.0, 0.0, -1.0, 0.0, att));
            images.push(single(1.0, 0.0, -1.0, w2, att));
            if cfg.second_order {
                let a2 = att * att;
                for ox in [0.0, l2] {
                    for oy in [0.0, w2] {
                        images.push(single(-1.0, ox, -1.0, oy, a2));
                    }
                }
                // across both x walls (x → x ± 2L) and both y walls (y → y ± 2W)
                images.push(single(1.0, l2, 1.0, 0.0, a2));
                images.push(single(1.0, -l2, 1.0, 0.0, a2));
                images.push(single(1.0, 0.0, 1.0, w2, a2));
                images.push(single(1.0, 0.0, 1.0, -w2, a2));
            }
        }
        // The latest arrived record k matters only if its image is within the cutoff; the record
        // after it has not arrived, so it is younger than (its distance)/c ≤ (cutoff + the step's
        // motion)/c. Keeping (1.25 cutoff)/c plus one older record covers any step that moves a
        // robot less than one kernel radius.
        let history_s = if images.is_empty() {
            0.0
        } else {
            1.25 * cutoff_m / wave_speed_mps
        };
        Self {
            scale: cfg.scale,
            gain: cfg.gain,
            inv_radius2: 1.0 / (radius_m * radius_m),
            cutoff2_m2: cutoff_m * cutoff_m,
            wave_speed_mps,
            history_s,
            images,
            histories: Vec::new(),
            boxes: Vec::new(),
        }
    }

    fn record(&mut self, t_s: f64, new_time_s: f64, sources: &[WakeSource]) {
        if self.histories.len() < sources.len() {
            self.histories.resize_with(sources.len(), VecDeque::new);
            self.boxes
                .resize(sources.len(), (Vector3::zeros(), Vector3::zeros()));
        }
        for (h, s) in self.histories.iter_mut().zip(sources) {
            h.push_back(WakeRecord {
                t_s,
                p: s.position_m,
                v: s.velocity_mps,
            });
            // keep one record older than the horizon: it may be the latest one that has arrived
            while h.len() > 2
                && h.get(1)
                    .is_some_and(|r| new_time_s - r.t_s > self.history_s)
            {
                h.pop_front();
            }
        }
        if self.images.is_empty() {
            return;
        }
        for (h, b) in self.histories.iter().zip(self.boxes.iter_mut()) {
            let Some(first) = h.front() else { continue };
            let mut bb = (first.p, first.p);
            for r in h {
                bb.0 = bb.0.inf(&r.p);
                bb.1 = bb.1.sup(&r.p);
            }
            *b = bb;
        }
    }

    /// The kernel gain·v·exp(−d²/r²), zero beyond the cutoff.
    fn kernel(
        &self,
        probe: &Vector3<f64>,
        centre: &Vector3<f64>,
        v: &Vector3<f64>,
    ) -> Vector3<f64> {
        let d2 = (probe - centre).norm_squared();
        if d2 >= self.cutoff2_m2 {
            return Vector3::zeros();
        }
        self.gain * (-d2 * self.inv_radius2).exp() * v
    }

    /// (direct, reflected) wake velocity at p at time t_s.
    fn velocity(
        &self,
        p: &Vector3<f64>,
        t_s: f64,
        exclude: Option<usize>,
    ) -> (Vector3<f64>, Vector3<f64>) {
        let mut direct = Vector3::zeros();
        let mut reflected = Vector3::zeros();
        for (i, h) in self.histories.iter().enumerate() {
            if exclude != Some(i) {
                if let Some(r) = h.back() {
                    direct += self.kernel(p, &r.p, &r.v);
                }
            }
            let bb = self.boxes.get(i).copied();
            for img in &self.images {
                // skip an image whose every recorded position is beyond the kernel's reach
                if let Some(bb) = bb {
                    if img.box_distance2(&bb, p) >= self.cutoff2_m2 {
                        continue;
                    }
                }
                // records are oldest first and "has arrived" holds for a prefix of them as long
                // as the source moves slower than the wave
                let arrived = h.partition_point(|r| {
                    (t_s - r.t_s) * self.wave_speed_mps >= (p - img.position(&r.p)).norm()
                });
                if arrived == 0 {
                    continue;
                }
                if let Some(r) = h.get(arrived - 1) {
                    reflected +=
                        img.factor * self.kernel(p, &img.position(&r.p), &img.velocity(&r.v));
                }
            }
        }
        (direct, reflected)
    }
}

/// One gust.
#[derive(Debug, Clone)]
struct Gust {
    onset_s: f64,
    peak_mps: Vector3<f64>,
    centre_m: Option<(f64, f64)>,
    profile_now: f64,
}

/// Poisson-timed gusts.
#[derive(Debug, Clone)]
struct Gusts {
    scale: f64,
    rate_hz: f64,
    duration_s: f64,
    magnitude_mps: f64,
    inv_radius2: Option<f64>,
    /// Where centres are drawn: [0, x] × [0, y], m.
    region_m: (f64, f64),
    next_onset_s: f64,
    active: Vec<Gust>,
    rng: ChaCha8Rng,
}

impl Gusts {
    fn new(cfg: &GustsConfig, pool: Option<PoolBounds>, seed: u64) -> Self {
        let region_m = match pool {
            Some(b) => (b.length_m, b.width_m),
            None => (cfg.domain_m, cfg.domain_m),
        };
        let mut g = Self {
            scale: cfg.scale,
            rate_hz: cfg.rate_hz,
            duration_s: cfg.duration_s,
            magnitude_mps: cfg.magnitude_mps,
            inv_radius2: cfg.radius_m.map(|r| 1.0 / (r * r)),
            region_m,
            next_onset_s: f64::INFINITY,
            active: Vec::new(),
            rng: stream_rng(seed, STREAM_GUSTS),
        };
        g.next_onset_s = g.interval_s();
        g
    }

    /// An exponential inter-arrival time, s (infinite when the rate is zero).
    fn interval_s(&mut self) -> f64 {
        if !(self.rate_hz > 0.0 && self.rate_hz.is_finite()) {
            return f64::INFINITY;
        }
        let u: f64 = self.rng.random();
        -(1.0 - u).ln() / self.rate_hz
    }

    fn advance_to(&mut self, t_s: f64) {
        while self.next_onset_s <= t_s {
            let heading = self.rng.random_range(0.0..2.0 * PI);
            let peak = self.magnitude_mps * self.rng.random_range(0.5..=1.0);
            let centre_m = self.inv_radius2.map(|_| {
                let x = self.rng.random::<f64>() * self.region_m.0;
                let y = self.rng.random::<f64>() * self.region_m.1;
                (x, y)
            });
            self.active.push(Gust {
                onset_s: self.next_onset_s,
                peak_mps: Vector3::new(peak * heading.cos(), peak * heading.sin(), 0.0),
                centre_m,
                profile_now: 0.0,
            });
            self.next_onset_s += self.interval_s();
        }
        let duration_s = self.duration_s;
        self.active.retain(|g| t_s < g.onset_s + duration_s);
        for g in &mut self.active {
            let s = (PI * (t_s - g.onset_s) / duration_s).sin();
            g.profile_now = s * s;
        }
    }

    fn velocity(&self, p: &Vector3<f64>) -> Vector3<f64> {
        let mut v = Vector3::zeros();
        for g in &self.active {
            let spatial = match (g.centre_m, self.inv_radius2) {
                (Some((cx, cy)), Some(k)) => {
                    let r2 = (p.x - cx).powi(2) + (p.y - cy).powi(2);
                    (-r2 * k).exp()
                }
                _ => 1.0,
            };
            v += g.profile_now * spatial * g.peak_mps;
        }
        v
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scenario::SteadyConfig;

    fn pool() -> PoolBounds {
        PoolBounds {
            length_m: 3.3,
            width_m: 2.2,
            depth_m: 1.0,
        }
    }

    #[test]
    fn steady_term_is_uniform_and_scaled() {
        let cfg = CurrentsConfig {
            scale: 2.0,
            steady: Some(SteadyConfig {
                velocity_mps: [0.01, -0.02, 0.0],
                scale: 0.5,
            }),
            ..Default::default()
        };
        let f = CurrentField::new(&cfg, Some(pool()), 1);
        for p in [Vector3::new(0.1, 0.2, -0.3), Vector3::new(3.0, 2.0, -0.9)] {
            assert_eq!(f.sample(&p, 0.0, None), Vector3::new(0.01, -0.02, 0.0));
        }
        assert!(f.is_active());
        assert!(!CurrentField::new(&CurrentsConfig::default(), None, 1).is_active());
    }

    #[test]
    fn circulation_rms_speed_is_amplitude_over_root_two() {
        let (amplitude_mps, max_mode) = (0.04, 4);
        let cfg = CirculationConfig {
            amplitude_mps,
            max_mode,
            period_s: 10.0,
            ..Default::default()
        };
        let mut c = Circulation::new(&cfg, Some(pool()), 7);
        let (mut sum2, mut count, mut peak) = (0.0, 0usize, 0.0f64);
        // 2000 s ≈ 200 periods; a 66 × 44 midpoint grid integrates these trig polynomials exactly
        for step in 0..1000 {
            c.set_time(step as f64 * 2.0 + 0.3);
            for i in 0..66 {
                for j in 0..44 {
                    let p = Vector3::new((i as f64 + 0.5) * 0.05, (j as f64 + 0.5) * 0.05, -0.5);
                    let s2 = c.velocity(&p).norm_squared();
                    sum2 += s2;
                    peak = peak.max(s2.sqrt());
                    count += 1;
                }
            }
        }
        let rms = (sum2 / count as f64).sqrt();
        let target = amplitude_mps / 2f64.sqrt();
        assert!((rms / target - 1.0).abs() < 0.03, "rms {rms} vs {target}");
        // the Cauchy–Schwarz bound of the module docs
        assert!(peak <= 2.0 * max_mode as f64 * amplitude_mps, "peak {peak}");
    }

    #[test]
    fn circulation_is_zero_outside_the_pool_but_not_in_open_water() {
        let cfg = CirculationConfig::default();
        let c = Circulation::new(&cfg, Some(pool()), 3);
        assert_eq!(c.velocity(&Vector3::new(-0.5, 1.0, 0.0)), Vector3::zeros());
        assert_eq!(c.velocity(&Vector3::new(1.0, 2.5, 0.0)), Vector3::zeros());
        let open = Circulation::new(&cfg, None, 3);
        assert!(open.velocity(&Vector3::new(-3.3, 12.7, 0.0)).norm() > 0.0);
    }

    #[test]
    fn gusts_follow_a_poisson_rate_and_a_raised_cosine() {
        let cfg = GustsConfig {
            rate_hz: 0.5,
            duration_s: 1.0,
            magnitude_mps: 0.1,
            ..Default::default()
        };
        let mut g = Gusts::new(&cfg, None, 11);
        let mut onsets = 0usize;
        let mut last = f64::NEG_INFINITY;
        let dt = 0.01;
        for k in 1..=400_000 {
            g.advance_to(k as f64 * dt);
            for gust in &g.active {
                if gust.onset_s > last {
                    onsets += 1;
                    last = gust.onset_s;
                }
                assert!((0.0..=1.0).contains(&gust.profile_now));
                let peak = gust.peak_mps.norm();
                assert!((0.05 - 1e-12..=0.1 + 1e-12).contains(&peak) && gust.peak_mps.z == 0.0);
            }
        }
        // 4000 s at 0.5 Hz: 2000 expected, Poisson std ≈ 45
        assert!((onsets as f64 - 2000.0).abs() < 200.0, "onsets {onsets}");
    }

    #[test]
    fn gust_profile_peaks_mid_gust() {
        let cfg = GustsConfig {
            rate_hz: 1e-9,
            duration_s: 2.0,
            magnitude_mps: 0.1,
            ..Default::default()
        };
        let mut g = Gusts::new(&cfg, None, 5);
        g.next_onset_s = 1.0;
        g.advance_to(2.0);
        assert_eq!(g.active.len(), 1);
        assert!((g.active[0].profile_now - 1.0).abs() < 1e-12);
        let v = g.velocity(&Vector3::zeros());
        assert!((v.norm() - g.active[0].peak_mps.norm()).abs() < 1e-12);
        g.advance_to(3.0 + 1e-9);
        assert!(g.active.is_empty());
    }

    #[test]
    fn trimmed_wake_history_gives_the_same_field_as_the_whole_history() {
        let cfg = WakesConfig {
            radius_m: 0.3,
            wave_speed_mps: 0.5,
            second_order: true,
            ..Default::default()
        };
        let mut trimmed = Wakes::new(&cfg, Some(pool()));
        let mut whole = trimmed.clone();
        whole.history_s = f64::INFINITY;
        let dt = 0.05;
        let mut worst: f64 = 0.0;
        let mut peak: f64 = 0.0;
        for k in 0..600 {
            let t = k as f64 * dt;
            // two robots bouncing between the walls at 0.2 m/s, close to them at the turns
            let sources: Vec<WakeSource> = (0..2)
                .map(|i| {
                    let phase = 0.2 * t / 2.9 + 0.37 * i as f64;
                    let f = phase.fract();
                    let (x, vx) = if f < 0.5 {
                        (0.2 + 5.8 * f, 0.2)
                    } else {
                        (0.2 + 5.8 * (1.0 - f), -0.2)
                    };
                    WakeSource {
                        position_m: Vector3::new(x, 0.25 + 1.7 * i as f64, -0.5),
                        velocity_mps: Vector3::new(vx, 0.0, 0.0),
                    }
                })
                .collect();
            trimmed.record(t, t + dt, &sources);
            whole.record(t, t + dt, &sources);
            for px in 0..12 {
                for py in 0..8 {
                    let p = Vector3::new(0.05 + 0.29 * px as f64, 0.05 + 0.3 * py as f64, -0.5);
                    let (da, ra) = trimmed.velocity(&p, t + dt, Some(1));
                    let (db, rb) = whole.velocity(&p, t + dt, Some(1));
                    worst = worst.max((da - db).norm()).max((ra - rb).norm());
                    peak = peak.max(ra.norm());
                }
            }
        }
        assert_eq!(worst, 0.0);
        assert!(peak > 1e-3, "reflections seen: {peak}");
        // the trimmed history stays short: 1.25 · 4 r / c = 3 s of 0.05 s records, plus one
        assert!(trimmed.histories.iter().all(|h| h.len() <= 62));
    }
}
