//! Unit tests of the calib module.

use super::*;
use crate::model::{positions, simulate_static, Sensor, SimulationSettings, NAMES};
use crate::optim::{BasSettings, Progress};
use nalgebra::Matrix3;

const G: f64 = 9.80665;

/// Table 1 of Sensors 2020, 20, 947 (the simulation's "real values").
const PAPER: [f64; N_PARAMS] = crate::model::PAPER_TABLE_1;

/// A sensor unlike the paper's: other magnitudes and signs of K, larger biases and misalignment.
const OTHER: [f64; N_PARAMS] = [
    12.5, -3.2, 480.0, 0.21, -0.37, 0.05, 0.004, -0.006, 0.003, 0.007, -0.002, -0.005, 1e-4, -2e-5,
    0.03,
];

use crate::test_support::{expected, field};

/// The 12 rotation invariants: upper triangle of M M^T (xx, yy, zz, xy, xz, yz) with
/// M = diag(K) Ta, then K*b0, then K2.
fn invariants(t: &[f64; N_PARAMS]) -> [f64; 12] {
    let p = Params(*t);
    let m = Matrix3::from_diagonal(&nalgebra::Vector3::from(p.scale())) * p.misalignment();
    let mmt = m * m.transpose();
    [
        mmt[(0, 0)],
        mmt[(1, 1)],
        mmt[(2, 2)],
        mmt[(0, 1)],
        mmt[(0, 2)],
        mmt[(1, 2)],
        t[0] * t[3],
        t[1] * t[4],
        t[2] * t[5],
        t[12],
        t[13],
        t[14],
    ]
}

fn simulate(theta: &[f64; N_PARAMS], dirs: &[f64], noise: f64, seed: u64) -> Vec<f64> {
    let sensor = Sensor::new(Params(*theta)).unwrap();
    let settings = SimulationSettings {
        g: G,
        noise,
        samples: 1,
        seed,
    };
    simulate_static(&sensor, dirs, &settings).unwrap()
}

/// BSAS with a shorter budget than Table 2's: enough for a start, the polish does the rest
/// (and the tests run unoptimised).
fn quick_optimizer() -> Bsas {
    Bsas::new(BsasSettings {
        base: BasSettings {
            max_iter: 60,
            ..BasSettings::default()
        },
        ..BsasSettings::default()
    })
    .unwrap()
}

fn settings<'a>(optimizer: &'a dyn Algorithm) -> Settings<'a> {
    Settings {
        g: G,
        preset: None,
        loss: Loss::L2,
        procedure: Procedure::Joint,
        gauge: Gauge::Preset,
        fixed: [false; N_PARAMS],
        optimizer,
        rounds: None,
        polish: true,
        robust: None,
        seed: 1,
    }
}

fn mask(names: &[&str]) -> [bool; N_PARAMS] {
    fixed_mask(&names.iter().map(|s| s.to_string()).collect::<Vec<_>>()).unwrap()
}

// ---------------------------------------------------------------------------------------------
// Basis
// ---------------------------------------------------------------------------------------------

#[test]
fn basis_column_counts_for_each_gauge() {
    let none = [false; N_PARAMS];
    let k2 = mask(&["K2_ax", "K2_ay", "K2_az"]);
    for (gauge, full) in [
        (Gauge::Preset, 12),
        (Gauge::Triangular, 12),
        (Gauge::Free, 15),
    ] {
        assert_eq!(Basis::new(gauge, &none).len(), full, "{gauge:?}");
        assert_eq!(
            Basis::new(gauge, &k2).len(),
            full - 3,
            "{gauge:?} without K2"
        );
        assert_eq!(
            Basis::new(gauge, &mask(&["b_y0"])).len(),
            full - 1,
            "{gauge:?}"
        );
    }
    // the preset gauge loses a symmetric pair when either member is held
    assert_eq!(Basis::new(Gauge::Preset, &mask(&["S_axz"])).len(), 11);
    assert_eq!(
        Basis::new(Gauge::Preset, &mask(&["S_ayz", "S_axz"])).len(),
        11
    );
    // the triangular gauge holds S_axz already; S_ayz is one of its free terms
    assert_eq!(Basis::new(Gauge::Triangular, &mask(&["S_axz"])).len(), 12);
    assert_eq!(Basis::new(Gauge::Triangular, &mask(&["S_ayz"])).len(), 11);
    assert_eq!(Basis::new(Gauge::Free, &mask(&["S_axz"])).len(), 14);
    let all = [true; N_PARAMS];
    assert!(Basis::new(Gauge::Free, &all).is_empty());
}

#[test]
fn basis_groups_and_columns() {
    let basis = Basis::new(Gauge::Preset, &[false; N_PARAMS]);
    assert_eq!(basis.group_columns(Group::Scale), vec![0, 1, 2]);
    assert_eq!(basis.group_columns(Group::Bias), vec![3, 4, 5]);
    assert_eq!(basis.group_columns(Group::Misalignment), vec![6, 7, 8]);
    assert_eq!(basis.group_columns(Group::Nonlinear), vec![9, 10, 11]);
    // each misalignment column moves a symmetric pair by half each
    for (c, (a, b)) in SYMMETRIC_PAIRS.iter().enumerate() {
        assert_eq!(basis.columns()[6 + c].entries, vec![(*a, 0.5), (*b, 0.5)]);
    }
    // which parameters some column moves, read off the dense B (15 x p)
    let moved = |b: &Basis| -> Vec<bool> {
        let dense = b.dense();
        (0..N_PARAMS)
            .map(|i| {
                dense[i * b.len()..(i + 1) * b.len()]
                    .iter()
                    .any(|&v| v != 0.0)
            })
            .collect()
    };
    assert!(moved(&basis).iter().all(|&m| m));
    let tri = Basis::new(Gauge::Triangular, &[false; N_PARAMS]);
    let moved = moved(&tri);
    for i in 0..N_PARAMS {
        assert_eq!(moved[i], !TRIANGULAR_HELD.contains(&i), "{}", NAMES[i]);
    }
    let names: Vec<&str> = Group::STAGES.iter().map(|g| g.name()).collect();
    assert_eq!(names, ["scale", "bias", "misalignment", "nonlinear"]);
}

#[test]
fn basis_apply_equals_dense() {
    for gauge in [Gauge::Preset, Gauge::Triangular, Gauge::Free] {
        let basis = Basis::new(gauge, &mask(&["K_ay", "K2_az"]));
        let p = basis.len();
        let z: Vec<f64> = (0..p).map(|c| 0.1 * (c as f64 + 1.0)).collect();
        let mut theta = [0.0; N_PARAMS];
        basis.apply(&PAPER, &z, &mut theta);
        let b = basis.dense();
        assert_eq!(b.len(), N_PARAMS * p);
        for i in 0..N_PARAMS {
            let want = PAPER[i] + (0..p).map(|c| b[i * p + c] * z[c]).sum::<f64>();
            assert!((theta[i] - want).abs() <= 1e-15 * want.abs().max(1.0));
        }
        assert_eq!(theta[1], PAPER[1]);
        assert_eq!(theta[14], PAPER[14]);
    }
}

#[test]
fn fixed_mask_and_parsers() {
    let m = mask(&["K_ax", "S_azx"]);
    assert!(m[0] && m[11] && m.iter().filter(|&&b| b).count() == 2);
    let err = fixed_mask(&["K_q".to_string()]).unwrap_err();
    assert_eq!(field(&err), "fix");
    assert_eq!(Gauge::parse("preset").unwrap(), Gauge::Preset);
    assert_eq!(Gauge::parse("triangular").unwrap(), Gauge::Triangular);
    assert_eq!(Gauge::parse("free").unwrap(), Gauge::Free);
    assert_eq!(field(&Gauge::parse("rotation").unwrap_err()), "gauge");
    assert_eq!(Procedure::parse("joint").unwrap(), Procedure::Joint);
    assert_eq!(Procedure::parse("staged").unwrap(), Procedure::Staged);
    assert_eq!(field(&Procedure::parse("stages").unwrap_err()), "procedure");
}

// ---------------------------------------------------------------------------------------------
// crude_preset
// ---------------------------------------------------------------------------------------------

#[test]
fn crude_preset_is_the_axis_aligned_ellipsoid() {
    let dirs = positions(45.0).unwrap();
    for theta in [PAPER, OTHER] {
        let raw = simulate(&theta, &dirs, 0.0, 1);
        let p = crude_preset(&raw, G).unwrap().0;
        for j in 0..3 {
            // |K| to the misalignment's second order and K2's effect, ~1e-4 relative
            assert!(p[j] > 0.0);
            assert!(
                (p[j] / theta[j].abs() - 1.0).abs() <= 1e-3,
                "K {j}: {} vs {}",
                p[j],
                theta[j]
            );
            // b carries the sign of K: K b is what the data fix; K2 g^2 / K offsets it
            let kb = p[j] * p[3 + j];
            let want = theta[j] * theta[3 + j] + theta[12 + j] * G * G;
            assert!(
                (kb - want).abs() <= 2e-3 * theta[j].abs(),
                "Kb {j}: {kb} vs {want}"
            );
        }
        assert!(p[6..].iter().all(|&v| v == 0.0));
        // and the definition, exactly
        for j in 0..3 {
            let col: Vec<f64> = raw.chunks_exact(3).map(|r| r[j]).collect();
            let hi = col.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
            let lo = col.iter().cloned().fold(f64::INFINITY, f64::min);
            assert_eq!(p[j], (hi - lo) / (2.0 * G));
            assert_eq!(p[3 + j], (hi + lo) / (2.0 * p[j]));
        }
    }
}

#[test]
fn crude_preset_refuses_a_constant_axis() {
    let mut raw = simulate(&PAPER, &positions(45.0).unwrap(), 1e-5, 1);
    for row in raw.chunks_exact_mut(3) {
        row[1] = 5.0;
    }
    let err = crude_preset(&raw, G).unwrap_err();
    assert_eq!(field(&err), "raw");
    assert!(crude_preset(&[1.0, 2.0], G).is_err());
    assert!(crude_preset(&[1.0, 2.0, f64::NAN], G).is_err());
}

// ---------------------------------------------------------------------------------------------
// calibrate
// ---------------------------------------------------------------------------------------------

fn assert_invariants_close(got: &[f64; N_PARAMS], truth: &[f64; N_PARAMS], tol: &[f64; 12]) {
    let (a, b) = (invariants(got), invariants(truth));
    for k in 0..12 {
        assert!(
            (a[k] - b[k]).abs() <= tol[k],
            "invariant {k}: {} vs {} (tol {})",
            a[k],
            b[k],
            tol[k]
        );
    }
}

#[test]
fn calibrate_recovers_the_invariants_from_noise_free_data() {
    let dirs = positions(45.0).unwrap();
    let optimizer = quick_optimizer();
    for theta in [PAPER, OTHER] {
        let raw = simulate(&theta, &dirs, 0.0, 1);
        // the preset holds the true antisymmetric part of S (the gauge); K, b, K2 start off
        let mut preset = theta;
        for j in 0..3 {
            preset[j] *= 1.004;
            preset[3 + j] += 0.01;
            preset[12 + j] *= 1.5;
        }
        for (a, b) in SYMMETRIC_PAIRS {
            preset[a] += 1e-3;
            preset[b] += 1e-3;
        }
        let s = Settings {
            preset: Some(Params(preset)),
            ..settings(&optimizer)
        };
        let cal = calibrate(&raw, &s, &mut ()).unwrap();
        assert!(cal.cost <= 1e-20, "cost {}", cal.cost);
        let inv = invariants(&theta);
        let tol: Vec<f64> = inv
            .iter()
            .enumerate()
            .map(|(k, v)| match k {
                0..=5 => 1e-9 * inv[0].abs().max(inv[1].abs()).max(inv[2].abs()),
                6..=8 => 1e-9 * theta[k - 6].abs(),
                _ => 1e-9 * theta[k - 9].abs() + 1e-12 * v.abs(),
            })
            .collect();
        assert_invariants_close(&cal.theta, &theta, &tol.try_into().unwrap());
    }
}

#[test]
fn calibrate_recovers_the_paper_sensor_within_its_cramer_rao_bound() {
    // The Cramer-Rao std of the invariants of the paper's sensor, 24 positions, 10 micro-g:
    // MMt ~4.3-5.4, K*b ~0.08 pulses, K2 ~1.06e-3 (beetlecal.reference.crlb). 5 std allowed.
    let std = [
        4.6, 4.6, 4.3, 5.5, 5.3, 5.3, 0.081, 0.081, 0.079, 1.06e-3, 1.07e-3, 1.03e-3,
    ];
    let tol: [f64; 12] = std.map(|s| 5.0 * s);
    let dirs = positions(45.0).unwrap();
    let optimizer = quick_optimizer();
    for seed in 0..3 {
        let raw = simulate(&PAPER, &dirs, 10e-6, 100 + seed);
        for procedure in [Procedure::Joint, Procedure::Staged] {
            let s = Settings {
                procedure,
                rounds: Some(1),
                seed,
                ..settings(&optimizer)
            };
            let cal = calibrate(&raw, &s, &mut ()).unwrap();
            // the crude preset has positive K: the estimate is the mirror image, same invariants
            assert!(cal.theta[..3].iter().all(|&k| k > 0.0));
            assert_invariants_close(&cal.theta, &PAPER, &tol);
            assert_eq!(cal.residuals.len(), 24);
            // scipy's least_squares cost: half the sum of squares.
            let l2: f64 = 0.5 * cal.residuals.iter().map(|e| e * e).sum::<f64>();
            assert!((cal.cost - l2).abs() <= 1e-12 * l2);
        }
    }
}

#[test]
fn calibrate_stages_fixed_and_triangular() {
    let dirs = positions(45.0).unwrap();
    let raw = simulate(&PAPER, &dirs, 10e-6, 5);
    let optimizer = quick_optimizer();
    let s = Settings {
        procedure: Procedure::Staged,
        loss: Loss::L1,
        rounds: Some(2),
        preset: Some(Params(PAPER)),
        fixed: mask(&["K2_ax", "K2_ay", "K2_az"]),
        gauge: Gauge::Triangular,
        ..settings(&optimizer)
    };
    let cal = calibrate(&raw, &s, &mut ()).unwrap();
    let names: Vec<&str> = cal.stages.iter().map(|st| st.name.as_str()).collect();
    assert_eq!(
        names,
        [
            "scale/1",
            "bias/1",
            "misalignment/1",
            "nonlinear/1",
            "scale/2",
            "bias/2",
            "misalignment/2",
            "nonlinear/2"
        ]
        .iter()
        .copied()
        .filter(|n| !n.starts_with("nonlinear"))
        .collect::<Vec<_>>()
    );
    assert_eq!(&cal.theta[12..], &PAPER[12..]);
    for i in TRIANGULAR_HELD {
        assert_eq!(cal.theta[i], 0.0);
        assert_eq!(cal.preset[i], 0.0);
    }
    assert_eq!(cal.basis.len(), 9);
    let l1: f64 = cal.residuals.iter().map(|e| e.abs()).sum();
    assert!((cal.cost - l1).abs() <= 1e-12 * l1, "{} {}", cal.cost, l1);
    // each stage's history starts where the previous one ended and never goes up
    let mut last = cal.stages[0].history[0];
    for st in &cal.stages {
        assert_eq!(st.history[0], last, "{}", st.name);
        assert!(st.history.windows(2).all(|w| w[1] <= w[0]));
        last = *st.history.last().unwrap();
    }
    assert!(cal.cost <= last);
    assert_eq!(
        cal.nit,
        cal.stages
            .iter()
            .map(|st| st.history.len() - 1)
            .sum::<usize>()
    );
}

#[test]
fn calibrate_is_deterministic_for_a_seed() {
    let raw = simulate(&OTHER, &positions(45.0).unwrap(), 1e-4, 6);
    let optimizer = quick_optimizer();
    let a = calibrate(&raw, &settings(&optimizer), &mut ()).unwrap();
    let b = calibrate(&raw, &settings(&optimizer), &mut ()).unwrap();
    assert_eq!(a.theta, b.theta);
    assert_eq!(a.stages[0].history, b.stages[0].history);
    let c = calibrate(
        &raw,
        &Settings {
            seed: 2,
            ..settings(&optimizer)
        },
        &mut (),
    )
    .unwrap();
    assert_ne!(a.stages[0].history, c.stages[0].history);
}

struct StopAfter {
    calls: usize,
    stages: Vec<String>,
}

impl StageObserver for StopAfter {
    fn observe(&mut self, stage: &str, _: &Progress) -> Result<Control> {
        self.stages.push(stage.to_string());
        Ok(if self.stages.len() >= self.calls {
            Control::Stop
        } else {
            Control::Continue
        })
    }
}

#[test]
fn an_observer_can_stop_the_run() {
    let raw = simulate(&PAPER, &positions(45.0).unwrap(), 10e-6, 8);
    let optimizer = quick_optimizer();
    let mut stop = StopAfter {
        calls: 4,
        stages: Vec::new(),
    };
    let s = Settings {
        procedure: Procedure::Staged,
        rounds: Some(3),
        ..settings(&optimizer)
    };
    let cal = calibrate(&raw, &s, &mut stop).unwrap();
    assert!(cal.stopped);
    assert_eq!(stop.stages, ["scale/1"; 4]);
    assert_eq!(cal.stages.len(), 1);
    assert_eq!(cal.nit, 4);
    assert!(cal.message.contains("stopped"));
}

#[test]
fn calibrate_refuses_too_few_positions() {
    let dirs = positions(45.0).unwrap();
    let raw = simulate(&PAPER, &dirs, 10e-6, 9);
    let optimizer = quick_optimizer();
    for (fixed, needed) in [(vec![], 12usize), (vec!["K2_ax", "K2_ay", "K2_az"], 9)] {
        let s = Settings {
            preset: Some(Params(PAPER)),
            fixed: mask(&fixed),
            ..settings(&optimizer)
        };
        let few = &raw[..3 * (needed - 1)];
        let err = calibrate(few, &s, &mut ()).unwrap_err();
        assert_eq!(field(&err), "raw");
        assert!(
            expected(&err).contains(&format!("at least {needed} positions")),
            "{err}"
        );
    }
    // the free gauge needs 15
    let s = Settings {
        preset: Some(Params(PAPER)),
        gauge: Gauge::Free,
        ..settings(&optimizer)
    };
    let err = calibrate(&raw[..3 * 14], &s, &mut ()).unwrap_err();
    assert!(expected(&err).contains("at least 15 positions"), "{err}");
}

#[test]
fn calibrate_refuses_bad_settings() {
    let raw = simulate(&PAPER, &positions(45.0).unwrap(), 10e-6, 10);
    let optimizer = quick_optimizer();
    let err = calibrate(
        &raw,
        &Settings {
            g: 0.0,
            ..settings(&optimizer)
        },
        &mut (),
    )
    .unwrap_err();
    assert_eq!(field(&err), "g");
    let err = calibrate(
        &raw,
        &Settings {
            g: f64::NAN,
            ..settings(&optimizer)
        },
        &mut (),
    )
    .unwrap_err();
    assert_eq!(field(&err), "g");
    let mut zero = PAPER;
    zero[2] = 0.0;
    let s = Settings {
        preset: Some(Params(zero)),
        ..settings(&optimizer)
    };
    assert_eq!(field(&calibrate(&raw, &s, &mut ()).unwrap_err()), "K_az");
    let s = Settings {
        fixed: [true; N_PARAMS],
        ..settings(&optimizer)
    };
    assert_eq!(field(&calibrate(&raw, &s, &mut ()).unwrap_err()), "fix");
    let mut bad = raw.clone();
    bad[7] = f64::INFINITY;
    assert_eq!(
        field(&calibrate(&bad, &settings(&optimizer), &mut ()).unwrap_err()),
        "raw[7]"
    );
    assert_eq!(
        field(&calibrate(&raw[..71], &settings(&optimizer), &mut ()).unwrap_err()),
        "raw"
    );
}

#[test]
fn default_optimizer_is_table_2() {
    let d = default_optimizer();
    let s = d.settings();
    assert_eq!(s.beetles, 10);
    assert_eq!((s.p_pos, s.p_st, s.n_st), (0.8, 0.8, 2));
    assert_eq!(
        (s.base.step, s.base.antenna, s.base.max_iter),
        (0.98, 2.0, 300)
    );
    assert_eq!((s.base.step_decay, s.base.antenna_decay), (0.9, 0.9));
}

#[test]
fn calibrate_many_gives_each_data_set_its_own_calibration_and_stops_when_cancelled() {
    let dirs = positions(45.0).unwrap();
    let mut raw = Vec::new();
    for seed in 0..3 {
        raw.extend(simulate(&PAPER, &dirs, 1e-5, seed));
    }
    let rows = dirs.len() / 3;
    let optimizer = quick_optimizer();
    let base = settings(&optimizer);
    let seeds = [7, 8, 9];
    let go = AtomicBool::new(false);
    let many = calibrate_many(&raw, rows, &base, &seeds, Some(2), &go).unwrap();
    for (k, got) in many.iter().enumerate() {
        let alone = calibrate(
            &raw[3 * rows * k..3 * rows * (k + 1)],
            &Settings {
                seed: seeds[k],
                ..base
            },
            &mut (),
        )
        .unwrap();
        let got = got.as_ref().unwrap();
        assert_eq!(got.theta, alone.theta, "data set {k}");
        assert_eq!(got.nfev, alone.nfev, "data set {k}");
    }
    let stop = AtomicBool::new(true);
    let cancelled = calibrate_many(&raw, rows, &base, &seeds, None, &stop);
    assert!(matches!(cancelled, Err(Error::Cancelled)), "{cancelled:?}");
    let wrong = calibrate_many(&raw, rows, &base, &seeds[..2], None, &go).unwrap_err();
    assert_eq!(field(&wrong), "seeds");
}

#[test]
fn unit_covariance_is_the_inverse_normal_matrix_in_parameter_terms() {
    // A full-rank design: B (B^T J^T J B)^+ B^T is B (J_z^T J_z)^-1 B^T, whatever the scaling
    // of the columns inside; held parameters get zero rows and columns.
    let raw = simulate(&PAPER, &positions(45.0).unwrap(), 1e-5, 2);
    for fixed in [
        [false; N_PARAMS],
        mask(&["K2_ax", "K2_ay", "K2_az", "b_y0"]),
    ] {
        let basis = Basis::new(Gauge::Preset, &fixed);
        let fit = Fit {
            raw: &raw,
            g: G,
            theta0: PAPER,
            basis: &basis,
            cancel: crate::error::never_cancelled(),
        };
        let z = vec![0.0; basis.len()];
        let (_, jz) = fit.linearize(&z).unwrap();
        let got = fit.unit_covariance(&jz).unwrap();
        let inverse = (jz.transpose() * &jz).try_inverse().unwrap();
        let b = nalgebra::DMatrix::from_row_slice(N_PARAMS, basis.len(), &basis.dense());
        let want = &b * inverse * b.transpose();
        let scale = want.amax();
        for i in 0..N_PARAMS {
            for j in 0..N_PARAMS {
                let (g, w) = (got[i * N_PARAMS + j], want[(i, j)]);
                assert!((g - w).abs() <= 1e-9 * scale, "({i}, {j}): {g} vs {w}");
                if fixed[i] || fixed[j] {
                    assert_eq!(g, 0.0);
                }
            }
        }
    }
}

proptest::proptest! {
    /// The pool never has more threads than data sets, whatever workers or RAYON_NUM_THREADS
    /// ask (2000 threads for 2 sets took 9.6 s to start), and always at least one.
    #[test]
    fn the_batch_pool_is_capped_at_the_work(workers in proptest::option::of(0usize..5000), sets in 0usize..5000) {
        let threads = batch_threads(workers, sets);
        proptest::prop_assert!(threads >= 1 && threads <= sets.max(1));
        if let Some(w) = workers {
            proptest::prop_assert_eq!(threads, w.min(sets).max(1));
        }
    }
}

#[test]
fn a_cancelled_calibration_stops_with_cancelled() {
    let raw = simulate(&PAPER, &positions(45.0).unwrap(), 1e-5, 3);
    let optimizer = quick_optimizer();
    let stop = AtomicBool::new(true);
    for procedure in [Procedure::Joint, Procedure::Staged] {
        let s = Settings {
            procedure,
            ..settings(&optimizer)
        };
        let got = calibrate_cancellable(&raw, &s, &mut (), &stop);
        assert!(
            matches!(got, Err(Error::Cancelled)),
            "{procedure:?}: {got:?}"
        );
    }
}

#[test]
fn reducing_a_tall_matrix_keeps_its_singular_values_and_can_be_cancelled() {
    // 10 000 x 12 rows of a calibration's Jacobian (stacked designs): R from blocks of rows has
    // the singular values of the whole, to round-off.
    let raw: Vec<f64> = (0..417)
        .flat_map(|seed| simulate(&PAPER, &positions(45.0).unwrap(), 1e-5, seed))
        .collect();
    let basis = Basis::new(Gauge::Preset, &[false; N_PARAMS]);
    let fit = Fit {
        raw: &raw,
        g: G,
        theta0: PAPER,
        basis: &basis,
        cancel: crate::error::never_cancelled(),
    };
    let (_, jz) = fit.linearize(&vec![0.0; basis.len()]).unwrap();
    assert!(jz.nrows() > 2 * fit::REDUCED_ROWS_FOR_TESTS);
    let full = jz.clone().singular_values();
    let r = fit::reduce_rows(jz.clone(), crate::error::never_cancelled()).unwrap();
    assert_eq!((r.nrows(), r.ncols()), (basis.len(), basis.len()));
    let reduced = r.singular_values();
    let mut a: Vec<f64> = full.iter().copied().collect();
    let mut b: Vec<f64> = reduced.iter().copied().collect();
    a.sort_by(f64::total_cmp);
    b.sort_by(f64::total_cmp);
    for (x, y) in a.iter().zip(&b) {
        assert!((x - y).abs() <= 1e-10 * a[a.len() - 1], "{x} vs {y}");
    }
    let stop = AtomicBool::new(true);
    assert!(matches!(fit::reduce_rows(jz, &stop), Err(Error::Cancelled)));
}

/// r(z) = 1 / (1 + z): every Gauss-Newton step about doubles 1 + z and lowers the cost by some
/// three quarters, so Levenberg-Marquardt never meets its convergence test and ends on its cap.
struct Receding;

impl LeastSquares for Receding {
    fn cost(&self, z: &[f64]) -> Result<f64> {
        Ok((1.0 / (1.0 + z[0])).powi(2))
    }

    fn normal_equations(
        &self,
        z: &[f64],
        jtj: &mut nalgebra::DMatrix<f64>,
        jtr: &mut nalgebra::DVector<f64>,
    ) -> Result<f64> {
        let (r, j) = (1.0 / (1.0 + z[0]), -1.0 / (1.0 + z[0]).powi(2));
        (jtj[(0, 0)], jtr[0]) = (j * j, j * r);
        Ok(r * r)
    }
}

#[test]
fn levenberg_marquardt_says_when_it_ended_on_its_step_cap() {
    let (mut z, mut nfev) = (vec![0.0], 0);
    let (_, converged) = minimize_squares(&Receding, &mut z, &mut nfev).unwrap();
    assert!(!converged, "the cap ended the run at z = {}", z[0]);
    assert!(nfev > MAX_LM_STEPS, "{nfev} evaluations");
    // A problem with a finite minimum converges well before the cap.
    let optimizer = quick_optimizer();
    let fit_settings = settings(&optimizer);
    let raw = simulate(&PAPER, &positions(45.0).unwrap(), 1e-5, 3);
    let cal = calibrate(&raw, &fit_settings, &mut ()).unwrap();
    assert!(cal.success, "{}", cal.message);
}

#[test]
fn an_unpolished_search_that_used_its_budget_is_not_a_success() {
    let optimizer = quick_optimizer();
    let unpolished = Settings {
        polish: false,
        ..settings(&optimizer)
    };
    let raw = simulate(&PAPER, &positions(45.0).unwrap(), 1e-5, 3);
    let cal = calibrate(&raw, &unpolished, &mut ()).unwrap();
    assert!(!cal.success);
    assert!(cal.message.contains("max_iter"), "{}", cal.message);
}
