//! The disturbance-current field (SPEC §3): circulation walls and divergence, Gauss–Markov
//! statistics, wake reflection delay and attenuation, determinism and scaling.

use nalgebra::Vector3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use shoal::currents::{CurrentField, WakeSource};
use shoal::scenario::{
    CirculationConfig, CurrentsConfig, GaussMarkovConfig, GustsConfig, PoolBounds, SteadyConfig,
    WakesConfig,
};

const POOL: PoolBounds = PoolBounds {
    length_m: 3.3,
    width_m: 2.2,
    depth_m: 1.0,
};

fn circulation_only(amplitude_mps: f64, max_mode: u32) -> CurrentsConfig {
    CurrentsConfig {
        circulation: Some(CirculationConfig {
            amplitude_mps,
            max_mode,
            period_s: 20.0,
            ..Default::default()
        }),
        ..Default::default()
    }
}

#[test]
fn circulation_has_no_flow_through_the_walls() {
    let mut field = CurrentField::new(&circulation_only(0.05, 5), Some(POOL), 42);
    let (l, w) = (POOL.length_m, POOL.width_m);
    let mut tangential_peak: f64 = 0.0;
    for step in 0..8 {
        field.advance(step as f64 * 3.7, 3.7, &[]);
        let now = (step + 1) as f64 * 3.7;
        for i in 0..=200 {
            let s = i as f64 / 200.0;
            for z in [-0.9, -0.5, -0.1] {
                // walls x = 0 and x = L: the normal is x
                for x in [0.0, l] {
                    let v = field.sample(&Vector3::new(x, s * w, z), now, None);
                    assert!(v.x.abs() < 1e-9, "u = {} at x = {x}, y = {}", v.x, s * w);
                    tangential_peak = tangential_peak.max(v.y.abs());
                }
                // walls y = 0 and y = W: the normal is y
                for y in [0.0, w] {
                    let v = field.sample(&Vector3::new(s * l, y, z), now, None);
                    assert!(v.y.abs() < 1e-9, "v = {} at x = {}, y = {y}", v.y, s * l);
                    tangential_peak = tangential_peak.max(v.x.abs());
                }
                assert_eq!(
                    field.sample(&Vector3::new(s * l, s * w, z), now, None).z,
                    0.0
                );
            }
        }
    }
    // the walls do see a (free-slip) tangential flow, so the check above is not vacuous
    assert!(tangential_peak > 1e-3, "tangential peak {tangential_peak}");
}

#[test]
fn circulation_is_divergence_free() {
    let (amplitude_mps, max_mode) = (0.05, 5);
    let mut field = CurrentField::new(&circulation_only(amplitude_mps, max_mode), Some(POOL), 9);
    let (l, w) = (POOL.length_m, POOL.width_m);
    // Central differences of step h err by h²/6 · (∂³u/∂x³ + ∂³v/∂y³) + O(h⁴). Every mode
    // satisfies |∂³u/∂x³| ≤ |a_nm| k_y k_x³ ≤ |a_nm| k_nm k_max³, with k_max = max_mode·π/min(L, W),
    // and the modes are normalised to an RMS speed of amplitude/√2, so that by Cauchy–Schwarz
    // Σ |a_nm| k_nm ≤ 2·max_mode·amplitude (module docs). Hence the truncation error is at most
    // h²/6 · 2 k_max³ · 2·max_mode·amplitude. Rounding adds about 2δ/h with δ ≈ 1e−15 m/s (a sum of
    // 25 modes of size ≤ 0.5 m/s evaluated at arguments up to ~25 rad): 2e−11 at h = 1e−4.
    let h = 1e-4;
    let k_max = max_mode as f64 * std::f64::consts::PI / l.min(w);
    let speed_bound = 2.0 * max_mode as f64 * amplitude_mps;
    let tol = h * h / 6.0 * 2.0 * k_max.powi(3) * speed_bound + 2.0 * 1e-15 / h;
    assert!(tol < 1e-6, "tolerance {tol}");
    let mut rng = ChaCha8Rng::seed_from_u64(123);
    let mut strain_peak: f64 = 0.0;
    for step in 0..5 {
        field.advance(step as f64 * 5.0, 5.0, &[]);
        let now = (step + 1) as f64 * 5.0;
        for _ in 0..400 {
            let p = Vector3::new(
                rng.random_range(0.01..l - 0.01),
                rng.random_range(0.01..w - 0.01),
                rng.random_range(-1.0..0.0),
            );
            let dx = Vector3::new(h, 0.0, 0.0);
            let dy = Vector3::new(0.0, h, 0.0);
            let du_dx = (field.sample(&(p + dx), now, None).x
                - field.sample(&(p - dx), now, None).x)
                / (2.0 * h);
            let dv_dy = (field.sample(&(p + dy), now, None).y
                - field.sample(&(p - dy), now, None).y)
                / (2.0 * h);
            assert!(
                (du_dx + dv_dy).abs() < tol,
                "div = {} at {p:?} (du/dx = {du_dx}, tol {tol})",
                du_dx + dv_dy
            );
            strain_peak = strain_peak.max(du_dx.abs());
        }
    }
    // each derivative alone is ~10⁵ × the tolerance: the cancellation is real
    assert!(
        strain_peak > 1e4 * tol,
        "strain peak {strain_peak}, tol {tol}"
    );
}

#[test]
fn gauss_markov_matches_its_configured_mean_and_sigma() {
    let mean = [0.05, -0.03, 0.01];
    let sigma = [0.02, 0.01, 0.005];
    let tau_s = 2.0;
    let cfg = CurrentsConfig {
        gauss_markov: Some(GaussMarkovConfig {
            mean_mps: mean,
            sigma_mps: sigma,
            tau_s,
            ..Default::default()
        }),
        ..Default::default()
    };
    let mut field = CurrentField::new(&cfg, None, 2024);
    // 20 000 s = 10 000 τ: about T/2τ = 5000 independent samples, so the standard error of the
    // mean is σ/70 (≤ 0.3 % of each mean here) and that of σ about 1 %, against 5 % allowed.
    let dt_s = 0.05;
    let n = 400_000;
    let lag = (tau_s / dt_s) as usize;
    let p = Vector3::new(1.0, 1.0, -0.5);
    let mut xs = Vec::with_capacity(n);
    for k in 0..n {
        field.advance(k as f64 * dt_s, dt_s, &[]);
        let now = (k + 1) as f64 * dt_s;
        let v = field.sample(&p, now, None);
        // spatially uniform
        assert_eq!(v, field.sample(&Vector3::new(-40.0, 7.0, -2.0), now, None));
        xs.push(v);
    }
    for axis in 0..3 {
        let m = xs.iter().map(|v| v[axis]).sum::<f64>() / n as f64;
        let var = xs.iter().map(|v| (v[axis] - m).powi(2)).sum::<f64>() / (n - 1) as f64;
        let sd = var.sqrt();
        assert!(
            (m - mean[axis]).abs() < 0.05 * mean[axis].abs(),
            "axis {axis}: mean {m} vs {}",
            mean[axis]
        );
        assert!(
            (sd - sigma[axis]).abs() < 0.05 * sigma[axis],
            "axis {axis}: sd {sd} vs {}",
            sigma[axis]
        );
        // first-order process: autocorrelation e^{-1} at lag τ
        let cov = (0..n - lag)
            .map(|k| (xs[k][axis] - m) * (xs[k + lag][axis] - m))
            .sum::<f64>()
            / (n - lag) as f64;
        let rho = cov / var;
        assert!(
            (rho - (-1.0f64).exp()).abs() < 0.06,
            "axis {axis}: rho(τ) = {rho}"
        );
    }
}

#[test]
fn gauss_markov_respects_its_clamp() {
    let cfg = CurrentsConfig {
        gauss_markov: Some(GaussMarkovConfig {
            mean_mps: [0.0, 0.02, 0.0],
            sigma_mps: [0.05, 0.05, 0.05],
            tau_s: 1.0,
            clamp_mps: Some([0.03, 0.04, 0.01]),
            ..Default::default()
        }),
        ..Default::default()
    };
    let mut field = CurrentField::new(&cfg, None, 5);
    let mut hit = [false; 3];
    for k in 0..20_000 {
        field.advance(k as f64 * 0.01, 0.01, &[]);
        let now = (k + 1) as f64 * 0.01;
        let v = field.sample(&Vector3::zeros(), now, None);
        for (i, c) in [0.03, 0.04, 0.01].iter().enumerate() {
            assert!(v[i].abs() <= *c, "axis {i}: {}", v[i]);
            hit[i] |= v[i].abs() == *c;
        }
    }
    assert_eq!(hit, [true; 3]);
}

/// One robot moving towards the wall x = 0 of a large pool (other walls far outside the kernel).
#[test]
fn wake_reflection_arrives_with_the_configured_delay_and_attenuation() {
    let pool = PoolBounds {
        length_m: 20.0,
        width_m: 20.0,
        depth_m: 2.0,
    };
    let (gain, radius_m, wave_speed_mps, attenuation) = (0.5, 0.5, 0.2, 0.6);
    let cfg = CurrentsConfig {
        wakes: Some(WakesConfig {
            gain,
            radius_m,
            wave_speed_mps,
            attenuation,
            ..Default::default()
        }),
        ..Default::default()
    };
    let mut field = CurrentField::new(&cfg, Some(pool), 1);
    let (x0, speed, t_emit) = (0.4, 0.05, 1.0);
    let robot_at = |t: f64| {
        let moving = t >= t_emit;
        WakeSource {
            position_m: Vector3::new(x0 - speed * (t - t_emit).max(0.0), 10.0, -1.0),
            velocity_mps: Vector3::new(if moving { -speed } else { 0.0 }, 0.0, 0.0),
        }
    };
    let probe = Vector3::new(0.2, 10.0, -1.0);
    // the wall image of the robot at emission sits at x = −x0: path x0 + probe.x
    let path_m = x0 + probe.x;
    let arrival_s = t_emit + path_m / wave_speed_mps;
    assert!((arrival_s - 4.0).abs() < 1e-12);
    let kernel = |d: f64| (-(d * d) / (radius_m * radius_m)).exp();
    let first = attenuation * gain * speed * kernel(path_m);
    let dt = 0.01;
    let mut seen_before = 0;
    let mut seen_after = 0;
    for k in 0..500 {
        let t = k as f64 / 100.0;
        let robot = robot_at(t);
        field.advance(t, dt, &[robot]);
        let now = t + dt;
        let reflected = field.sample(&probe, now, Some(0));
        let total = field.sample(&probe, now, None);
        // excluding the robot drops exactly its direct wake
        let direct = gain * kernel((probe - robot.position_m).norm()) * robot.velocity_mps;
        assert!((total - reflected - direct).norm() < 1e-15);
        if now < arrival_s - 0.5 * dt {
            assert_eq!(reflected, Vector3::zeros(), "early reflection at t = {now}");
            seen_before += 1;
        } else if now > arrival_s + 0.5 * dt {
            // normal component reversed: the image moves away from the wall, +x
            assert!(reflected.y == 0.0 && reflected.z == 0.0);
            // the retarded emission time: now − t_e = (probe.x + x_robot(t_e))/c
            let s = (now - arrival_s) / (1.0 - speed / wave_speed_mps);
            let d = path_m - speed * s;
            let expected = attenuation * gain * speed * kernel(d);
            assert!(
                (reflected.x - expected).abs() < 0.01 * expected,
                "t = {now}: {} vs {expected}",
                reflected.x
            );
            if seen_after == 0 {
                // the first arrival: the attenuated image of the wake at emission
                assert!(
                    (reflected.x / first - 1.0).abs() < 0.01,
                    "{}",
                    reflected.x / first
                );
            }
            seen_after += 1;
        }
    }
    assert!(seen_before > 300 && seen_after > 50);
}

#[test]
fn second_order_images_are_attenuated_twice() {
    // a robot in a narrow channel sees the image across y = 0 (order 1) and, through the far
    // wall y = W, the double reflection at y − 2W (order 2)
    let pool = PoolBounds {
        length_m: 20.0,
        width_m: 0.6,
        depth_m: 2.0,
    };
    let make = |second_order| CurrentsConfig {
        wakes: Some(WakesConfig {
            gain: 1.0,
            radius_m: 0.4,
            wave_speed_mps: 100.0,
            attenuation: 0.5,
            second_order,
            ..Default::default()
        }),
        ..Default::default()
    };
    let robot = WakeSource {
        position_m: Vector3::new(10.0, 0.3, -1.0),
        velocity_mps: Vector3::new(0.0, 0.1, 0.0),
    };
    let probe = Vector3::new(10.0, 0.2, -1.0);
    let mut fields = [
        CurrentField::new(&make(false), Some(pool), 0),
        CurrentField::new(&make(true), Some(pool), 0),
    ];
    for f in &mut fields {
        for k in 0..200 {
            f.advance(k as f64 * 0.01, 0.01, &[robot]);
        }
    }
    let now = 2.0;
    let first = fields[0].sample(&probe, now, Some(0));
    let both = fields[1].sample(&probe, now, Some(0));
    let k = |d: f64| (-(d * d) / 0.16).exp();
    // order 1: images at y = −0.3 and y = 0.9, both moving at −0.1 in y
    let expected_first = 0.5 * -0.1 * (k(0.5) + k(0.7));
    // order 2: y ± 2W = 1.5 and −0.9, moving at +0.1 (two reversals)
    let expected_second = 0.25 * 0.1 * (k(1.3) + k(1.1));
    assert!((first.y - expected_first).abs() < 1e-12, "{first:?}");
    assert!(
        (both.y - first.y - expected_second).abs() < 1e-12,
        "{both:?}"
    );
}

fn full_config() -> CurrentsConfig {
    CurrentsConfig {
        scale: 1.0,
        steady: Some(SteadyConfig {
            velocity_mps: [0.01, 0.0, 0.0],
            scale: 1.0,
        }),
        gauss_markov: Some(GaussMarkovConfig::default()),
        circulation: Some(CirculationConfig::default()),
        wakes: Some(WakesConfig::default()),
        gusts: Some(GustsConfig {
            rate_hz: 0.5,
            duration_s: 1.0,
            radius_m: Some(1.0),
            ..Default::default()
        }),
    }
}

fn run(cfg: &CurrentsConfig, pool: Option<PoolBounds>, seed: u64) -> Vec<Vector3<f64>> {
    let mut field = CurrentField::new(cfg, pool, seed);
    let probes = [
        Vector3::new(0.3, 0.3, -0.5),
        Vector3::new(1.6, 1.1, -0.2),
        Vector3::new(3.0, 2.0, -0.8),
    ];
    let mut out = Vec::new();
    let dt = 0.01;
    for k in 0..3000 {
        let t = k as f64 * dt;
        // three robots on circles, one of them passing close to the south-west corner
        let sources: Vec<WakeSource> = (0..3)
            .map(|i| {
                let phase = t * 0.3 + i as f64 * 2.0;
                let c = Vector3::new(0.8 + i as f64 * 0.8, 0.8 + 0.2 * i as f64, -0.5);
                WakeSource {
                    position_m: c + 0.6 * Vector3::new(phase.cos(), phase.sin(), 0.0),
                    velocity_mps: 0.18 * Vector3::new(-phase.sin(), phase.cos(), 0.0),
                }
            })
            .collect();
        field.advance(t, dt, &sources);
        let now = t + dt;
        for p in &probes {
            out.push(field.sample(p, now, None));
        }
        for (i, s) in sources.iter().enumerate() {
            out.push(field.sample(&s.position_m, now, Some(i)));
        }
    }
    out
}

#[test]
fn same_seed_same_field_other_seed_other_field() {
    let cfg = full_config();
    let a = run(&cfg, Some(POOL), 77);
    let b = run(&cfg, Some(POOL), 77);
    let c = run(&cfg, Some(POOL), 78);
    assert_eq!(a, b);
    let max_diff = a
        .iter()
        .zip(&c)
        .map(|(x, y)| (x - y).norm())
        .fold(0.0, f64::max);
    assert!(
        max_diff > 1e-3,
        "seeds 77 and 78 differ by at most {max_diff}"
    );
    assert!(a.iter().all(|v| v.iter().all(|x| x.is_finite())));
    // open water: the field exists too
    let open = run(&cfg, None, 77);
    assert!(open.iter().any(|v| v.norm() > 1e-3));
}

#[test]
fn zero_scales_give_zero_fields() {
    let mut cfg = full_config();
    assert!(run(&cfg, Some(POOL), 3).iter().any(|v| v.norm() > 1e-3));
    cfg.scale = 0.0;
    assert!(run(&cfg, Some(POOL), 3)
        .iter()
        .all(|v| *v == Vector3::zeros()));
    assert!(!CurrentField::new(&cfg, Some(POOL), 3).is_active());

    // every term's own scale at 0 is a zero field as well
    let mut cfg = full_config();
    if let Some(s) = &mut cfg.steady {
        s.scale = 0.0;
    }
    if let Some(s) = &mut cfg.gauss_markov {
        s.scale = 0.0;
    }
    if let Some(s) = &mut cfg.circulation {
        s.scale = 0.0;
    }
    if let Some(s) = &mut cfg.wakes {
        s.scale = 0.0;
    }
    if let Some(s) = &mut cfg.gusts {
        s.scale = 0.0;
    }
    assert!(run(&cfg, Some(POOL), 3).iter().all(|v| v.norm() == 0.0));
}

#[test]
fn term_scale_multiplies_only_its_term() {
    let base = full_config();
    let mut doubled = full_config();
    if let Some(c) = &mut doubled.circulation {
        c.scale = 2.0;
    }
    let mut a = CurrentField::new(&base, Some(POOL), 8);
    let mut b = CurrentField::new(&doubled, Some(POOL), 8);
    let p = Vector3::new(1.0, 0.7, -0.4);
    for k in 0..100 {
        a.advance(k as f64 * 0.1, 0.1, &[]);
        b.advance(k as f64 * 0.1, 0.1, &[]);
        let now = (k + 1) as f64 * 0.1;
        let (ta, tb) = (a.sample_terms(&p, now, None), b.sample_terms(&p, now, None));
        assert_eq!(tb.circulation, 2.0 * ta.circulation);
        assert_eq!(
            (tb.gauss_markov, tb.gusts, tb.steady),
            (ta.gauss_markov, ta.gusts, ta.steady)
        );
        assert!(
            (b.sample(&p, now, None) - a.sample(&p, now, None) - ta.circulation).norm() < 1e-15
        );
    }
}

#[test]
fn currents_table_parses_and_validates() {
    let cfg: CurrentsConfig = toml::from_str(
        "scale = 0.5\n[gauss_markov]\ntau_s = -1.0\n[wakes]\nradius_m = 0.2\nsecond_order = true\n",
    )
    .unwrap();
    let mut issues = Vec::new();
    cfg.validate(&mut issues);
    assert_eq!(issues.len(), 1);
    assert_eq!(issues[0].path, "currents.gauss_markov.tau_s");
    assert_eq!(issues[0].message, "must be positive, found -1");
    // an invalid config still builds a finite field (validation is the caller's gate)
    let mut f = CurrentField::new(&cfg, Some(POOL), 1);
    f.advance(0.0, 0.01, &[]);
    assert!(f
        .sample(&Vector3::new(1.0, 1.0, -0.5), 0.01, None)
        .iter()
        .all(|x| x.is_finite()));
}
