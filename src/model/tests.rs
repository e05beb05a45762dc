//! Unit tests of the model module.

use super::*;
use crate::error::Error;
use crate::optim::Rng;
use nalgebra::Vector3;
use rand::{RngExt, SeedableRng};
use rand_distr::{Distribution, StandardNormal};
use std::sync::atomic::AtomicBool;

const G: f64 = 9.80665;

/// Table 1 of Sensors 2020, 20, 947 (the simulation's "real values").
const PAPER: [f64; N_PARAMS] = PAPER_TABLE_1;

fn uniform(rng: &mut Rng, lo: f64, hi: f64) -> f64 {
    lo + (hi - lo) * rng.random::<f64>()
}

/// A sensor unlike the paper's: |K| log-uniform in [0.5, 5000] with random signs, |b| <= 0.5,
/// |S| <= 1e-2, |K2| <= 1e-4 |K| (|2 K2 A / K| <= 0.12 at 60 g).
fn random_theta(rng: &mut Rng) -> [f64; N_PARAMS] {
    let mut t = [0.0; N_PARAMS];
    for j in 0..3 {
        let sign = if rng.random::<bool>() { 1.0 } else { -1.0 };
        t[j] = sign * 10f64.powf(uniform(rng, 0.5f64.log10(), 5000f64.log10()));
        t[3 + j] = uniform(rng, -0.5, 0.5);
        t[12 + j] = t[j] * uniform(rng, -1e-4, 1e-4);
    }
    for s in &mut t[6..12] {
        *s = uniform(rng, -1e-2, 1e-2);
    }
    t
}

fn sensors() -> Vec<Sensor> {
    let mut rng = Rng::seed_from_u64(11);
    let mut out = vec![Sensor::new(Params(PAPER)).unwrap()];
    out.extend((0..12).map(|_| Sensor::new(Params(random_theta(&mut rng))).unwrap()));
    out
}

fn random_unit(rng: &mut Rng) -> Vector3<f64> {
    let v: Vector3<f64> = Vector3::from_fn(|_, _| StandardNormal.sample(rng));
    v / v.norm()
}

use crate::test_support::{expected, field};

// ---------------------------------------------------------------------------------------------
// forward and inverse
// ---------------------------------------------------------------------------------------------

#[test]
fn forward_is_eq_10_written_out() {
    let t = PAPER;
    let sensor = Sensor::new(Params(t)).unwrap();
    let a = Vector3::new(1.5, -7.0, 3.25);
    let ta = [[1.0, t[6], t[7]], [t[8], 1.0, t[9]], [t[10], t[11], 1.0]];
    let n = sensor.forward(&a);
    for i in 0..3 {
        let ta_a: f64 = (0..3).map(|j| ta[i][j] * a[j]).sum();
        let want = t[i] * (ta_a + t[3 + i]) + t[12 + i] * a[i] * a[i];
        assert!(
            (n[i] - want).abs() <= 1e-12 * want.abs(),
            "{i}: {} vs {want}",
            n[i]
        );
    }
}

#[test]
fn inverse_of_forward_is_identity_within_60_g() {
    let mut rng = Rng::seed_from_u64(1);
    for sensor in sensors() {
        for _ in 0..300 {
            let a = Vector3::from_fn(|_, _| uniform(&mut rng, -60.0 * G, 60.0 * G));
            let back = sensor.inverse(&sensor.forward(&a)).expect("invertible");
            assert!((back - a).norm() <= 1e-12 * a.norm(), "{a:?} -> {back:?}");
        }
    }
}

#[test]
fn inverse_converges_by_newton_when_the_fixed_point_is_slow() {
    // |2 K2 A / K| up to 0.4 at 60 g: 8 fixed-point sweeps do not reach 1e-14, Newton finishes.
    let mut t = PAPER;
    for j in 0..3 {
        t[12 + j] = 0.4 * t[j].abs() / (2.0 * 60.0 * G);
    }
    let sensor = Sensor::new(Params(t)).unwrap();
    let mut rng = Rng::seed_from_u64(2);
    for _ in 0..200 {
        let a = Vector3::from_fn(|_, _| uniform(&mut rng, -60.0 * G, 60.0 * G));
        let back = sensor.inverse(&sensor.forward(&a)).expect("invertible");
        assert!((back - a).norm() <= 1e-12 * a.norm());
    }
}

#[test]
fn no_real_preimage_gives_none_nan_and_inf() {
    // N = A + A^2 per axis has no real solution for N = -10.
    let t = [
        1.0, 1.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 1.0, 1.0,
    ];
    let sensor = Sensor::new(Params(t)).unwrap();
    let raw = [-10.0, -10.0, -10.0, 2.0, 6.0, 12.0];
    assert!(sensor.inverse(&Vector3::new(-10.0, -10.0, -10.0)).is_none());
    // the hot path marks the row NaN; the checked residuals name it
    let mut e = [0.0; 2];
    cost::residuals_into(&sensor, &raw, G, &mut e);
    assert!(e[0].is_nan());
    // the second row is A = (1, 2, 3)
    assert!((e[1] - (14f64.sqrt() - G)).abs() <= 1e-12);
    assert!(
        matches!(residuals(&sensor, &raw, G), Err(Error::InvalidArgument { field, .. }) if field == "raw[0]")
    );
    assert_eq!(cost(&sensor, &raw, G, Loss::L1), f64::INFINITY);
    assert!(matches!(
        jacobian(&sensor, &raw, G),
        Err(Error::InvalidArgument { field, .. }) if field == "raw[0]"
    ));
}

// ---------------------------------------------------------------------------------------------
// residuals, cost and their gradient
// ---------------------------------------------------------------------------------------------

fn noisy_raw(sensor: &Sensor, seed: u64) -> Vec<f64> {
    let mut rng = Rng::seed_from_u64(seed);
    let dirs: Vec<f64> = (0..30)
        .flat_map(|_| random_unit(&mut rng).iter().copied().collect::<Vec<_>>())
        .collect();
    let settings = SimulationSettings {
        g: G,
        noise: 1e-3,
        samples: 1,
        seed,
    };
    simulate_static(sensor, &dirs, &settings).unwrap()
}

#[test]
fn residual_gradient_matches_central_differences() {
    for (k, sensor) in sensors().iter().enumerate() {
        let t = sensor.params().0;
        let raw = noisy_raw(sensor, 3 + k as u64);
        let (jac, res) = jacobian(sensor, &raw, G).unwrap();
        assert_eq!(res, residuals(sensor, &raw, G).unwrap());
        let n = res.len();
        let kmax = t[..3].iter().fold(0.0f64, |m, v| m.max(v.abs()));
        for p in 0..N_PARAMS {
            // steps that move A by ~1e-6 relative
            let h = match p {
                0..=2 => 1e-6 * t[p].abs().max(1e-3 * kmax),
                3..=5 => 1e-6 * G,
                6..=11 => 1e-6,
                _ => 1e-6 * t[p - 12].abs() / G,
            };
            let (mut up, mut down) = (t, t);
            up[p] += h;
            down[p] -= h;
            let e_up = residuals(&Sensor::new(Params(up)).unwrap(), &raw, G).unwrap();
            let e_down = residuals(&Sensor::new(Params(down)).unwrap(), &raw, G).unwrap();
            let fd: Vec<f64> = (0..n)
                .map(|i| (e_up[i] - e_down[i]) / (up[p] - down[p]))
                .collect();
            let norm = fd.iter().map(|v| v * v).sum::<f64>().sqrt();
            assert!(norm > 0.0, "column {p} is zero");
            for i in 0..n {
                let analytic = jac[i * N_PARAMS + p];
                assert!(
                    (analytic - fd[i]).abs() <= 1e-6 * norm,
                    "sensor {k}, {}: row {i}: {analytic} vs {}",
                    NAMES[p],
                    fd[i]
                );
            }
        }
    }
}

#[test]
fn cost_sums_the_residuals() {
    for (k, sensor) in sensors().iter().enumerate() {
        let raw = noisy_raw(sensor, 40 + k as u64);
        let e = residuals(sensor, &raw, G).unwrap();
        let l1: f64 = e.iter().map(|v| v.abs()).sum();
        // scipy's least_squares reports cost = 1/2 sum e^2: so does Loss::L2.
        let l2: f64 = 0.5 * e.iter().map(|v| v * v).sum::<f64>();
        assert!((cost(sensor, &raw, G, Loss::L1) - l1).abs() <= 1e-12 * l1);
        assert!((cost(sensor, &raw, G, Loss::L2) - l2).abs() <= 1e-12 * l2);
        assert!(l1 > 0.0);
    }
}

#[test]
fn loss_parse() {
    assert_eq!(Loss::parse("l1").unwrap(), Loss::L1);
    assert_eq!(Loss::parse("l2").unwrap(), Loss::L2);
    assert_eq!(field(&Loss::parse("L2").unwrap_err()), "loss");
    assert_eq!(Loss::L1.term(-2.0), 2.0);
    assert_eq!(Loss::L2.term(-2.0), 2.0);
}

#[test]
fn bad_rows_and_g_are_refused() {
    let sensor = Sensor::new(Params(PAPER)).unwrap();
    assert_eq!(
        field(&residuals(&sensor, &[1.0, 2.0], G).unwrap_err()),
        "raw"
    );
    assert_eq!(
        field(&residuals(&sensor, &[1.0, 2.0, f64::NAN], G).unwrap_err()),
        "raw[2]"
    );
    for g in [0.0, -9.8, f64::NAN, f64::INFINITY] {
        assert_eq!(
            field(&residuals(&sensor, &[1.0, 2.0, 3.0], g).unwrap_err()),
            "g"
        );
        assert_eq!(
            field(&jacobian(&sensor, &[1.0, 2.0, 3.0], g).unwrap_err()),
            "g"
        );
        assert_eq!(field(&check_g(g).unwrap_err()), "g");
    }
}

// ---------------------------------------------------------------------------------------------
// positions and the simulator
// ---------------------------------------------------------------------------------------------

#[test]
fn positions_counts_and_layout() {
    for (step, rows) in [(45.0, 24), (30.0, 36), (90.0, 12), (15.0, 72), (120.0, 9)] {
        let p = positions(step).unwrap();
        assert_eq!(p.len(), 3 * rows, "step {step}");
        for row in p.chunks_exact(3) {
            let norm = (row[0] * row[0] + row[1] * row[1] + row[2] * row[2]).sqrt();
            assert!((norm - 1.0).abs() <= 1e-15);
        }
        // three groups, each about one axis held horizontal (that axis's component zero)
        let per = rows / 3;
        for (group, axis) in [(0, 0), (1, 1), (2, 2)] {
            for r in group * per..(group + 1) * per {
                assert_eq!(p[3 * r + axis], 0.0);
            }
        }
    }
    // the paper's first positions: z up, then tilted 45 degrees about x
    let p = positions(45.0).unwrap();
    assert_eq!(&p[..3], &[0.0, 1.0, 0.0]);
    let h = std::f64::consts::FRAC_1_SQRT_2;
    assert!((p[4] - h).abs() < 1e-15 && (p[5] - h).abs() < 1e-15);
}

#[test]
fn positions_refuse_bad_steps() {
    for step in [0.0, -45.0, f64::NAN, f64::INFINITY, 7.0, 200.0, 360.0] {
        let err = positions(step).unwrap_err();
        assert_eq!(field(&err), "step_deg", "{step}");
    }
}

#[test]
fn simulate_static_is_seeded_and_noise_free_is_exact() {
    let sensor = Sensor::new(Params(PAPER)).unwrap();
    let dirs = positions(45.0).unwrap();
    let settings = SimulationSettings {
        g: G,
        noise: 1e-5,
        samples: 3,
        seed: 7,
    };
    let a = simulate_static(&sensor, &dirs, &settings).unwrap();
    assert_eq!(a, simulate_static(&sensor, &dirs, &settings).unwrap());
    let other = SimulationSettings {
        seed: 8,
        ..settings
    };
    assert_ne!(a, simulate_static(&sensor, &dirs, &other).unwrap());
    let clean = SimulationSettings {
        noise: 0.0,
        ..settings
    };
    let raw = simulate_static(&sensor, &dirs, &clean).unwrap();
    for (i, e) in residuals(&sensor, &raw, G).unwrap().iter().enumerate() {
        assert!(e.abs() <= 1e-12 * G, "row {i}: {e}");
    }
    for (i, row) in raw.chunks_exact(3).enumerate() {
        let u = Vector3::new(dirs[3 * i], dirs[3 * i + 1], dirs[3 * i + 2]);
        let n = sensor.forward(&(u * G));
        assert!((Vector3::new(row[0], row[1], row[2]) - n).norm() <= 1e-12 * n.norm());
    }
}

#[test]
fn simulate_static_noise_is_noise_times_g_over_sqrt_samples() {
    let sensor = Sensor::new(Params(PAPER)).unwrap();
    let mut rng = Rng::seed_from_u64(5);
    let n = 8000;
    let dirs: Vec<f64> = (0..n)
        .flat_map(|_| random_unit(&mut rng).iter().copied().collect::<Vec<_>>())
        .collect();
    for samples in [1usize, 4] {
        let settings = SimulationSettings {
            g: G,
            noise: 1e-3,
            samples,
            seed: 9,
        };
        let raw = simulate_static(&sensor, &dirs, &settings).unwrap();
        let e = residuals(&sensor, &raw, G).unwrap();
        let mean = e.iter().sum::<f64>() / n as f64;
        let sd = (e.iter().map(|v| (v - mean) * (v - mean)).sum::<f64>() / (n - 1) as f64).sqrt();
        let sigma = 1e-3 * G / (samples as f64).sqrt();
        // relative standard error of a standard deviation: 1/sqrt(2n) = 0.8 %
        assert!(
            (sd / sigma - 1.0).abs() <= 5.0 / (2.0 * n as f64).sqrt(),
            "{samples}: {sd} vs {sigma}"
        );
        assert!(mean.abs() <= 5.0 * sigma / (n as f64).sqrt());
    }
}

#[test]
fn simulate_static_refuses_bad_settings() {
    let sensor = Sensor::new(Params(PAPER)).unwrap();
    let dirs = positions(45.0).unwrap();
    let ok = SimulationSettings {
        g: G,
        noise: 1e-5,
        samples: 1,
        seed: 1,
    };
    let bad = |s: SimulationSettings| {
        field(&simulate_static(&sensor, &dirs, &s).unwrap_err()).to_string()
    };
    assert_eq!(bad(SimulationSettings { noise: -1.0, ..ok }), "noise");
    assert_eq!(
        bad(SimulationSettings {
            noise: f64::NAN,
            ..ok
        }),
        "noise"
    );
    assert_eq!(bad(SimulationSettings { samples: 0, ..ok }), "samples");
    assert_eq!(bad(SimulationSettings { g: 0.0, ..ok }), "g");
    let err = simulate_static(&sensor, &[1.0, 0.0, 0.0, 0.0, 0.0, 0.0], &ok).unwrap_err();
    assert_eq!(field(&err), "directions[1]");
    assert_eq!(
        field(&simulate_static(&sensor, &[1.0, 0.0], &ok).unwrap_err()),
        "directions"
    );
}

// ---------------------------------------------------------------------------------------------
// Params
// ---------------------------------------------------------------------------------------------

#[test]
fn params_accessors_follow_table_1() {
    let p = Params::from_slice(&PAPER).unwrap();
    assert_eq!(p.scale(), [PAPER[0], PAPER[1], PAPER[2]]);
    assert_eq!(p.bias(), [PAPER[3], PAPER[4], PAPER[5]]);
    assert_eq!(p.nonlinear(), [PAPER[12], PAPER[13], PAPER[14]]);
    let ta = p.misalignment();
    assert_eq!(ta[(0, 1)], PAPER[6]); // S_axz
    assert_eq!(ta[(0, 2)], PAPER[7]); // S_axy
    assert_eq!(ta[(1, 0)], PAPER[8]); // S_ayz
    assert_eq!(ta[(1, 2)], PAPER[9]); // S_ayx
    assert_eq!(ta[(2, 0)], PAPER[10]); // S_azy
    assert_eq!(ta[(2, 1)], PAPER[11]); // S_azx
    assert!((0..3).all(|i| ta[(i, i)] == 1.0));
    assert_eq!(NAMES[0], "K_ax");
    assert_eq!(NAMES[6], "S_axz");
    assert_eq!(NAMES[14], "K2_az");
}

#[test]
fn params_validation_names_what_is_wrong() {
    assert_eq!(
        field(&Params::from_slice(&PAPER[..14]).unwrap_err()),
        "params"
    );
    for j in 0..3 {
        let mut t = PAPER;
        t[j] = 0.0;
        assert_eq!(field(&Params::from_slice(&t).unwrap_err()), NAMES[j]);
        assert!(Sensor::new(Params(t)).is_err());
    }
    let mut t = PAPER;
    t[4] = f64::NAN;
    assert_eq!(field(&Params::from_slice(&t).unwrap_err()), "params[4]");
    t[4] = f64::NEG_INFINITY;
    assert_eq!(field(&Params::from_slice(&t).unwrap_err()), "params[4]");
    // rows x and y of Ta equal: singular
    let mut t = PAPER;
    t[6] = 1.0;
    t[8] = 1.0;
    t[7] = 0.0;
    t[9] = 0.0;
    let err = Params::from_slice(&t).unwrap_err();
    assert_eq!(field(&err), "misalignment");
    assert!(expected(&err).contains("invertible"));
    assert_eq!(field(&Sensor::new(Params(t)).unwrap_err()), "misalignment");
}

#[test]
fn sign_flip_leaves_residuals_unchanged() {
    // K_j, b_j -> -K_j, -b_j with the S terms of row and column j flipped maps M to M P.
    let cells = [(0, 1), (0, 2), (1, 0), (1, 2), (2, 0), (2, 1)];
    let sensor = Sensor::new(Params(PAPER)).unwrap();
    let raw = noisy_raw(&sensor, 77);
    let e = residuals(&sensor, &raw, G).unwrap();
    for j in 0..3 {
        let mut t = PAPER;
        t[j] = -t[j];
        t[3 + j] = -t[3 + j];
        for (m, &(r, c)) in cells.iter().enumerate() {
            if r == j || c == j {
                t[6 + m] = -t[6 + m];
            }
        }
        let flipped = residuals(&Sensor::new(Params(t)).unwrap(), &raw, G).unwrap();
        for (a, b) in e.iter().zip(&flipped) {
            assert!((a - b).abs() <= 1e-12 * G);
        }
    }
}

#[test]
fn cost_is_the_sum_of_the_residuals_to_the_bit() {
    // The cost may run a vectorised build (AVX2) and the residuals the portable one: they must
    // still agree exactly, loss by loss, on every sensor, for row counts that use batches of
    // six groups, single groups and the per-row tail (54 = 2 x 24 + 4 + 2).
    for (k, sensor) in sensors().iter().enumerate() {
        let once = noisy_raw(sensor, 11 + k as u64);
        let raw: Vec<f64> = once.iter().chain(&once).chain(&once).copied().collect();
        for rows in [24, 23, 54, 4, 3] {
            let raw = &raw[..3 * rows];
            let res = residuals(sensor, raw, G).unwrap();
            for loss in [Loss::L1, Loss::L2] {
                let total = total_cost(&res, loss);
                assert_eq!(cost(sensor, raw, G, loss), total, "sensor {k}, {rows} rows");
                // Only the order of the additions differs from a plain sum.
                let plain: f64 = res.iter().map(|&e| loss.term(e)).sum();
                assert!((total - plain).abs() <= 1e-15 * rows as f64 * plain);
            }
        }
    }
}

#[test]
fn the_cost_in_blocks_has_the_bits_of_one_pass() {
    // Row counts across the block boundary (49 152 rows a block), with batches, groups and a tail.
    let sensor = &sensors()[1];
    let once = noisy_raw(sensor, 5);
    let rows_once = once.len() / 3;
    let raw: Vec<f64> = once
        .iter()
        .cycle()
        .take(3 * (2 * 49_152 + 30))
        .copied()
        .collect();
    for rows in [rows_once, 49_151, 49_152, 49_153, 2 * 49_152 + 30] {
        let raw = &raw[..3 * rows];
        for loss in [Loss::L1, Loss::L2] {
            let blocked = checked_cost_cancellable(sensor, raw, G, loss, &AtomicBool::new(false));
            assert_eq!(
                blocked.unwrap().to_bits(),
                cost(sensor, raw, G, loss).to_bits(),
                "{rows} rows"
            );
        }
    }
    let cancelled = checked_cost_cancellable(sensor, &raw, G, Loss::L2, &AtomicBool::new(true));
    assert!(matches!(cancelled, Err(Error::Cancelled)));
}

#[test]
fn total_cost_sums_in_lanes_and_is_infinite_for_a_nan_residual() {
    // Lane l sums rows l, l + 4, ...; then (s0 + s2) + (s1 + s3), plus the tail summed in turn.
    let e = [1.0, 2.0, 4.0, 8.0, 16.0, 32.0, 64.0, 128.0, 0.5, 0.25];
    let lanes = [1.0 + 16.0, 2.0 + 32.0, 4.0 + 64.0, 8.0 + 128.0];
    let want = (lanes[0] + lanes[2]) + (lanes[1] + lanes[3]) + (0.5 + 0.25);
    assert_eq!(total_cost(&e, Loss::L1), want);
    let negated: Vec<f64> = e.iter().map(|v| -v).collect();
    assert_eq!(total_cost(&negated, Loss::L1), want);
    // The lanes' order, not the rows': in turn, 1 + 1 + 2^53 is exact; in lanes the 1 of
    // lane 0 is lost against 2^53 (a tie, rounded to even).
    let big = 2f64.powi(53);
    let order = [1.0, 1.0, 0.0, 0.0, big, 0.0, 0.0, 0.0];
    assert_eq!(order.iter().sum::<f64>(), big + 2.0);
    assert_eq!(total_cost(&order, Loss::L1), big);
    let mut bad = e;
    bad[5] = f64::NAN;
    assert_eq!(total_cost(&bad, Loss::L2), f64::INFINITY);
    assert_eq!(total_cost(&[], Loss::L2), 0.0);
}

// ---------------------------------------------------------------------------------------------
// the four-lane inverse, the matrix cache and the 3x3 inverse
// ---------------------------------------------------------------------------------------------

/// Table 1 with K2 set so that |2 K2 A / K| is about `q` at 1 g (q = 0: the linear model).
fn table_1_with_contraction(q: f64) -> Sensor {
    let mut t = PAPER;
    for j in 0..3 {
        t[12 + j] = q * t[j].abs() / (2.0 * G) * [1.0, -0.7, 0.8][j];
    }
    Sensor::new(Params(t)).unwrap()
}

#[test]
fn lanes_give_the_scalar_inverse_to_the_bit() {
    // From the linear model (no sweep) through 3, 4-8 sweeps to Newton (q = 0.3 at 1 g): the
    // lane path and the per-row inverse must give the same |A| exactly.
    let mut cases: Vec<Sensor> = [0.0, 1e-4, 1e-3, 1e-2, 0.05, 0.3]
        .iter()
        .map(|&q| table_1_with_contraction(q))
        .collect();
    cases.extend(sensors());
    for (k, sensor) in cases.iter().enumerate() {
        let raw = noisy_raw(sensor, 40 + k as u64);
        let res = residuals(sensor, &raw, G).unwrap();
        let inverse = inverse_rows(sensor, &raw).unwrap();
        for (i, e) in res.iter().enumerate() {
            let a = Vector3::new(inverse[3 * i], inverse[3 * i + 1], inverse[3 * i + 2]);
            assert_eq!(e.to_bits(), (a.norm() - G).to_bits(), "sensor {k}, row {i}");
        }
        // And the cost's lanes (AVX2 where the processor has it) through the same exits.
        assert_eq!(cost(sensor, &raw, G, Loss::L1), total_cost(&res, Loss::L1));
    }
}

#[test]
fn linear_model_inverse_is_one_solve() {
    let sensor = table_1_with_contraction(0.0);
    let a = Vector3::new(3.0, -7.5, 5.25);
    let back = sensor.inverse(&sensor.forward(&a)).unwrap();
    assert!((back - a).norm() <= 1e-14 * a.norm());
}

#[test]
fn matrix_cache_gives_prepare_to_the_bit_and_is_keyed_by_k_and_s() {
    let bits = |s: &Sensor, raw: &[f64]| cost(s, raw, G, Loss::L1).to_bits();
    let raw = noisy_raw(&Sensor::new(Params(PAPER)).unwrap(), 3);
    let mut cache = MatrixCache::default();
    let mut t = PAPER;
    // b0 and K2 move: the cached inverse is reused and the result is prepare's.
    for step in 0..4 {
        t[3] += 1e-3 * step as f64;
        t[14] += 1e-4 * step as f64;
        let cached = Sensor::prepare_cached(Params(t), &mut cache).unwrap();
        assert_eq!(
            bits(&cached, &raw),
            bits(&Sensor::prepare(Params(t)).unwrap(), &raw)
        );
    }
    // K moves: a stale inverse would give a wrong cost.
    t[0] *= 1.01;
    let cached = Sensor::prepare_cached(Params(t), &mut cache).unwrap();
    assert_eq!(
        bits(&cached, &raw),
        bits(&Sensor::prepare(Params(t)).unwrap(), &raw)
    );
    // An S term moves from 0.0 to -0.0: the key is the bits, so the cache is not used.
    let (mut plus, mut minus) = (t, t);
    plus[9] = 0.0;
    minus[9] = -0.0;
    Sensor::prepare_cached(Params(plus), &mut cache).unwrap();
    let cached = Sensor::prepare_cached(Params(minus), &mut cache).unwrap();
    assert_eq!(
        bits(&cached, &raw),
        bits(&Sensor::prepare(Params(minus)).unwrap(), &raw)
    );
    // A refused point leaves the cache usable.
    let mut singular = t;
    singular[0] = 0.0;
    assert!(Sensor::prepare_cached(Params(singular), &mut cache).is_err());
    let again = Sensor::prepare_cached(Params(minus), &mut cache).unwrap();
    assert_eq!(bits(&again, &raw), bits(&cached, &raw));
}

#[test]
fn model_matrix_inverse_agrees_with_nalgebra() {
    let mut rng = Rng::seed_from_u64(5);
    for _ in 0..200 {
        let t = random_theta(&mut rng);
        let m = nalgebra::Matrix3::from_diagonal(&Vector3::new(t[0], t[1], t[2]))
            * Params(t).misalignment();
        let reference = m.try_inverse().unwrap();
        // Through the inverse model: A = M^-1 (N - K b0) exactly when K2 = 0.
        let mut linear = t;
        linear[12..15].fill(0.0);
        let s = Sensor::new(Params(linear)).unwrap();
        let n = Vector3::new(100.0, -250.0, 75.0);
        let want = reference * (n - s.forward(&Vector3::zeros()));
        let got = s.inverse(&n).unwrap();
        assert!(
            (got - want).norm() <= 1e-13 * want.norm(),
            "{got:?} vs {want:?}"
        );
    }
}

#[test]
fn lanes_agree_with_the_scalar_inverse_when_a_change_underflows() {
    // A move of about 1e-163 squares to a change of 0 without being a fixed point: both paths
    // must go on sweeping (found by review; the lanes used to return a later sweep's A).
    let t = [
        1.0, 1.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 5e147, 5e147, 5e147,
    ];
    let sensor = Sensor::new(Params(t)).unwrap();
    let mut raw = vec![
        1.717418238322827e-155,
        1.620657074237328e-155,
        6.502263553006756e-156,
    ];
    for _ in 0..3 {
        raw.extend([1e-152, 2e-152, 3e-152]);
    }
    let g = 2e-155;
    let res = residuals(&sensor, &raw, g).unwrap();
    let inverse = inverse_rows(&sensor, &raw).unwrap();
    for (i, e) in res.iter().enumerate() {
        let a = Vector3::new(inverse[3 * i], inverse[3 * i + 1], inverse[3 * i + 2]);
        assert_eq!(e.to_bits(), (a.norm() - g).to_bits(), "row {i}");
    }
}

#[test]
fn a_first_guess_that_overflows_is_no_fixed_point() {
    // M^-1 all negative and N = -1e308: A0 = M^-1 (N - K b0) overflows to (+inf)^3 and the
    // first sweep gives (+inf)^3 again. inf == inf, but that is no solution: the row cannot be
    // inverted, whether it goes through the lanes (4 rows) or the per-row tail (3 rows).
    // (Found by review: the per-row inverse returned |A| = inf, the lanes NaN.)
    let t = [
        -0.5, -0.5, -0.5, 0.0, 0.0, 0.0, -0.1, -0.1, -0.1, -0.1, -0.1, -0.1, 1e-3, 1e-3, 1e-3,
    ];
    let sensor = Sensor::new(Params(t)).unwrap();
    let row = Vector3::new(-1e308, -1e308, -1e308);
    assert_eq!(sensor.inverse(&row), None);
    let raw: Vec<f64> = row.iter().cycle().take(12).copied().collect();
    for rows in [3, 4] {
        let raw = &raw[..3 * rows];
        assert!(residuals(&sensor, raw, G).is_err(), "{rows} rows");
        assert!(inverse_rows(&sensor, raw).is_err(), "{rows} rows");
        assert_eq!(
            cost(&sensor, raw, G, Loss::L1),
            f64::INFINITY,
            "{rows} rows"
        );
    }
}

#[test]
fn a_model_matrix_whose_determinant_overflows_is_refused() {
    // det(M) = 1e309 is +inf: 1/det = 0 would give M^-1 = 0 and A = 0 for every row.
    let mut t = PAPER;
    t[0..3].fill(1e103);
    assert!(Sensor::new(Params(t)).is_err());
}

// ------------------------------------------------------------------------------------ cancellation

proptest::proptest! {
    #![proptest_config(proptest::prelude::ProptestConfig::with_cases(24))]
    /// A set cancel flag ends every long row loop with Error::Cancelled, whatever the size; an
    /// unset one changes nothing.
    #[test]
    fn a_set_cancel_flag_ends_the_row_loops(rows in 1usize..3000, samples in 1usize..3000) {
        use std::sync::atomic::AtomicBool;
        let sensor = &sensors()[0];
        let dirs: Vec<f64> = (0..rows).flat_map(|i| [1.0, i as f64 * 1e-3, -0.5]).collect();
        let settings = SimulationSettings { g: G, noise: 1e-5, samples, seed: 1 };
        let stop = AtomicBool::new(true);
        let go = AtomicBool::new(false);
        let cancelled = |r: crate::Result<Vec<f64>>| matches!(r, Err(Error::Cancelled));
        proptest::prop_assert!(cancelled(simulate_static_cancellable(sensor, &dirs, &settings, &stop)));
        proptest::prop_assert!(cancelled(forward_rows_cancellable(sensor, &dirs, &stop)));
        proptest::prop_assert!(cancelled(inverse_rows_cancellable(sensor, &dirs, &stop)));
        let forward = forward_rows_cancellable(sensor, &dirs, &go).unwrap();
        proptest::prop_assert_eq!(&forward, &forward_rows(sensor, &dirs).unwrap());
        proptest::prop_assert_eq!(
            inverse_rows_cancellable(sensor, &forward, &go).unwrap(),
            inverse_rows(sensor, &forward).unwrap()
        );
    }
}

#[test]
fn samples_beyond_the_limit_are_refused_naming_it() {
    let settings = SimulationSettings {
        g: G,
        noise: 0.0,
        samples: MAX_SAMPLES + 1,
        seed: 1,
    };
    let err = simulate_static(&sensors()[0], &[0.0, 0.0, 1.0], &settings).unwrap_err();
    assert_eq!(field(&err), "samples");
    assert!(err.to_string().contains(&MAX_SAMPLES.to_string()), "{err}");
}
