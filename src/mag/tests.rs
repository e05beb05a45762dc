// Index loops over parameter numbers read as the formulas do.
#![allow(clippy::needless_range_loop)]

use super::coverage::cell;
use super::*;
use crate::optim::Rng;
use rand::{RngExt, SeedableRng};
use rand_distr::{Distribution, StandardNormal};

/// A soft iron (symmetric, within 15 % of I) and hard iron, in uT-like units.
fn truth(model: Model) -> [f64; N_PARAMS] {
    let mut theta = [0.0; N_PARAMS];
    theta[B..B + 3].copy_from_slice(&[12.0, -30.0, 7.5]);
    let w = [1.08, 0.04, -0.03, 0.04, 0.93, 0.02, -0.03, 0.02, 1.01];
    theta[W..W + 9].copy_from_slice(&w);
    model.project(&mut theta, true);
    theta
}

/// Raw samples m = W^-1 F u + b + noise for directions u uniform on the sphere.
fn simulate(theta: &[f64; N_PARAMS], field: f64, noise: f64, n: usize, seed: u64) -> Vec<f64> {
    let mut rng = Rng::seed_from_u64(seed);
    let w = nalgebra::Matrix3::from_row_slice(&theta[W..W + 9]);
    let inv = w.try_inverse().unwrap();
    let mut out = Vec::with_capacity(3 * n);
    for _ in 0..n {
        let g: nalgebra::Vector3<f64> =
            nalgebra::Vector3::from_fn(|_, _| StandardNormal.sample(&mut rng));
        let m = inv * (g.normalize() * field);
        for k in 0..3 {
            let e: f64 = StandardNormal.sample(&mut rng);
            out.push(m[k] + theta[B + k] + noise * e);
        }
    }
    out
}

fn settings(model: Model, field: Option<f64>) -> Settings<'static> {
    Settings {
        model,
        field,
        loss: "l2",
        balance: false,
        exclude: None,
        tie: None,
        cancel: None,
    }
}

#[test]
fn recovers_each_model_within_its_error_bars() {
    for model in [Model::Hard, Model::Diagonal, Model::Ellipsoid] {
        let theta = truth(model);
        let mag = simulate(&theta, 50.0, 0.2, 4000, 7);
        let cal = calibrate(&mag, &settings(model, Some(50.0))).unwrap();
        assert_eq!(cal.model, model);
        for i in 0..12 {
            if !cal.free[i] {
                assert_eq!(cal.theta[i], theta[i], "{model:?} {}", NAMES[i]);
                continue;
            }
            let std = (cal.sigma.powi(2) * cal.unit_covariance[i * N_PARAMS + i]).sqrt();
            assert!(
                (cal.theta[i] - theta[i]).abs() < 5.0 * std,
                "{model:?} {}: {} vs {} +- {std}",
                NAMES[i],
                cal.theta[i],
                theta[i]
            );
        }
        assert!((cal.sigma - 0.2).abs() < 0.02, "{}", cal.sigma);
    }
}

#[test]
fn refuses_planar_motion_naming_the_axis() {
    let mut rng = Rng::seed_from_u64(1);
    let mag: Vec<f64> = (0..2000)
        .flat_map(|i| {
            let a = i as f64 * 0.01;
            let e: f64 = StandardNormal.sample(&mut rng);
            [40.0 * a.cos() + 5.0, 40.0 * a.sin(), 20.0 + 0.1 * e]
        })
        .collect();
    let err = calibrate(&mag, &settings(Model::Ellipsoid, Some(45.0))).unwrap_err();
    assert_eq!(crate::test_support::field(&err), "mag");
    assert!(err.to_string().contains("plane"), "{err}");
}

/// Small turns about two axes fill a patch of the sphere, as thin as a plane seen from its middle
/// but not a ring: refused for what they are, with the same remedy of large turns.
#[test]
fn refuses_a_patch_of_small_turns_as_small_angles_not_a_plane() {
    let mut rng = Rng::seed_from_u64(4);
    for half_angle in [5.0f64, 10.0, 15.0] {
        let cos = half_angle.to_radians().cos();
        let mag: Vec<f64> = (0..3000)
            .flat_map(|_| {
                let z = cos + (1.0 - cos) * rng.random::<f64>();
                let phi = std::f64::consts::TAU * rng.random::<f64>();
                let (s, e): (f64, f64) = ((1.0 - z * z).sqrt(), StandardNormal.sample(&mut rng));
                [
                    45.0 * s * phi.cos() + 5.0,
                    45.0 * s * phi.sin() - 3.0,
                    45.0 * z + 0.2 * e,
                ]
            })
            .collect();
        let err = calibrate(&mag, &settings(Model::Ellipsoid, Some(45.0))).unwrap_err();
        assert!(
            err.to_string().contains("small angles"),
            "{half_angle}: {err}"
        );
    }
}

#[test]
fn refuses_too_few_samples_and_a_single_orientation() {
    let theta = truth(Model::Ellipsoid);
    let mag = simulate(&theta, 50.0, 0.2, 50, 3);
    let err = calibrate(&mag, &settings(Model::Ellipsoid, None)).unwrap_err();
    assert!(err.to_string().contains("50 samples"), "{err}");
    let one: Vec<f64> = simulate(&theta, 0.0, 0.2, 500, 3);
    let err = calibrate(&one, &settings(Model::Ellipsoid, None)).unwrap_err();
    assert!(err.to_string().contains("single orientation"), "{err}");
}

/// Offset-binary counts (about 32768 at zero field): the same start, refusal and estimate as about
/// 0, the hard iron shifted; the single-orientation check must not read the offset as a field.
#[test]
fn an_adc_offset_changes_only_the_hard_iron() {
    let theta = truth(Model::Ellipsoid);
    let shifted = |mag: &[f64]| -> Vec<f64> { mag.iter().map(|v| v + 32768.0).collect() };
    let waved = simulate(&theta, 50.0, 0.2, 3000, 8);
    let (plain, offset) = (
        calibrate(&waved, &settings(Model::Ellipsoid, Some(50.0))).unwrap(),
        calibrate(&shifted(&waved), &settings(Model::Ellipsoid, Some(50.0))).unwrap(),
    );
    for i in 0..12 {
        let moved = if i < 3 { 32768.0 } else { 0.0 };
        assert!(
            (offset.theta[i] - moved - plain.theta[i]).abs() < 1e-9 * 32768.0,
            "{}",
            NAMES[i]
        );
    }
    let one = simulate(&theta, 0.0, 0.2, 500, 3);
    let (a, b) = (
        calibrate(&one, &settings(Model::Ellipsoid, None)).unwrap_err(),
        calibrate(&shifted(&one), &settings(Model::Ellipsoid, None)).unwrap_err(),
    );
    assert_eq!(a.to_string(), b.to_string());
}

#[test]
fn refuses_a_saturated_axis() {
    let theta = truth(Model::Ellipsoid);
    let mut mag = simulate(&theta, 50.0, 0.2, 3000, 4);
    for m in mag.chunks_exact_mut(3) {
        m[1] = m[1].min(-5.0);
    }
    let err = calibrate(&mag, &settings(Model::Ellipsoid, None)).unwrap_err();
    assert_eq!(crate::test_support::field(&err), "mag[:, 1]");
}

#[test]
fn refuses_an_implausible_field_for_the_hard_model() {
    let theta = truth(Model::Hard);
    let mag = simulate(&theta, 50.0, 0.2, 2000, 5);
    let err = calibrate(&mag, &settings(Model::Hard, Some(50_000.0))).unwrap_err();
    assert_eq!(crate::test_support::field(&err), "field");
}

#[test]
fn parallel_sums_equal_serial_ones() {
    let theta = truth(Model::Ellipsoid);
    let mag = simulate(&theta, 50.0, 0.2, 3 * PARALLEL_MIN / 2, 6);
    let basis = Model::Ellipsoid.basis(true, false);
    let problem = Problem {
        mag: &mag,
        up: None,
        field: 50.0,
        theta0: theta,
        basis: &basis,
        weights: None,
        loss: RobustLoss::Squares,
        dip_scale: 1.0,
        cancel: None,
    };
    let parallel = problem.sums(&theta, Pass::Normal);
    let serial = problem.block_sums_for_test(&theta);
    assert!((parallel.cost - serial.cost).abs() < 1e-9 * serial.cost);
    for (a, b) in parallel.jtj.iter().zip(&serial.jtj) {
        assert!((a - b).abs() < 1e-9 * (1.0 + b.abs()));
    }
}

/// Random rotations (body from world) by normalised Gaussian quaternions.
fn rotations(n: usize, rng: &mut Rng) -> Vec<nalgebra::Rotation3<f64>> {
    (0..n)
        .map(|_| {
            let q: [f64; 4] = std::array::from_fn(|_| StandardNormal.sample(rng));
            let q = nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
                q[0], q[1], q[2], q[3],
            ));
            q.to_rotation_matrix()
        })
        .collect()
}

/// Magnetometer and accelerometer samples of one rigid motion: W a general matrix (a rotation
/// of 3 degrees between the frames), dip 60 degrees, the accelerometer ideal (theta: K = 1).
fn tied_samples(n: usize, seed: u64) -> ([f64; N_PARAMS], Vec<f64>, Vec<f64>, [f64; 15]) {
    let mut rng = Rng::seed_from_u64(seed);
    let mut theta = truth(Model::Ellipsoid);
    let q = nalgebra::Rotation3::from_euler_angles(0.03, -0.05, 0.04);
    let w = q * nalgebra::Matrix3::from_row_slice(&theta[W..W + 9]);
    theta[W..W + 9].copy_from_slice(w.transpose().as_slice());
    let dip = 60f64.to_radians();
    theta[COS_DIP] = -dip.sin();
    let field = nalgebra::Vector3::new(50.0 * dip.cos(), 0.0, -50.0 * dip.sin());
    let inv = w.try_inverse().unwrap();
    let (mut mag, mut acc) = (Vec::new(), Vec::new());
    for r in rotations(n, &mut rng) {
        let m = inv * (r.inverse() * field);
        let a = r.inverse() * nalgebra::Vector3::new(0.0, 0.0, 9.81);
        for k in 0..3 {
            let (e1, e2): (f64, f64) = (
                StandardNormal.sample(&mut rng),
                StandardNormal.sample(&mut rng),
            );
            mag.push(m[k] + theta[B + k] + 0.2 * e1);
            acc.push(a[k] + 0.02 * e2);
        }
    }
    let mut accel = [0.0; 15];
    accel[..3].fill(1.0);
    (theta, mag, acc, accel)
}

#[test]
fn the_tie_recovers_the_full_matrix_and_the_dip() {
    let (theta, mag, acc, accel) = tied_samples(4000, 11);
    let tie = Tie { accel, acc: &acc };
    let cal = calibrate(
        &mag,
        &Settings {
            tie: Some(tie),
            ..settings(Model::Full, Some(50.0))
        },
    )
    .unwrap();
    assert_eq!(cal.model, Model::Full);
    assert_eq!(
        cal.gauge,
        "frame tied to the accelerometer through the dip angle"
    );
    for i in 0..N_PARAMS {
        let std = (cal.sigma.powi(2) * cal.unit_covariance[i * N_PARAMS + i]).sqrt();
        assert!(
            (cal.theta[i] - theta[i]).abs() < 5.0 * std,
            "{}: {} vs {} +- {std}",
            NAMES[i],
            cal.theta[i],
            theta[i]
        );
    }
    // Without the tie the ellipsoid cannot see the 3-degree rotation: W_xy - W_yx stays 0.
    let sym = calibrate(&mag, &settings(Model::Ellipsoid, Some(50.0))).unwrap();
    assert_eq!(sym.theta[W + 1], sym.theta[W + 3]);
    let err = calibrate(&mag, &settings(Model::Full, Some(50.0))).unwrap_err();
    assert_eq!(crate::test_support::field(&err), "model");
}

#[test]
fn a_robust_loss_is_not_dragged_by_a_disturbed_segment() {
    let theta = truth(Model::Ellipsoid);
    let mut mag = simulate(&theta, 50.0, 0.2, 4000, 12);
    // A local disturbance: 5 % of the samples, in one run, offset by 15 units.
    for m in mag[3 * 1000..3 * 1200].chunks_exact_mut(3) {
        m[0] += 15.0;
    }
    let l2 = calibrate(&mag, &settings(Model::Ellipsoid, Some(50.0))).unwrap();
    let huber = calibrate(
        &mag,
        &Settings {
            loss: "huber",
            ..settings(Model::Ellipsoid, Some(50.0))
        },
    )
    .unwrap();
    let cauchy = calibrate(
        &mag,
        &Settings {
            loss: "cauchy",
            ..settings(Model::Ellipsoid, Some(50.0))
        },
    )
    .unwrap();
    let error = |c: &Calibration| {
        (0..3)
            .map(|k| (c.theta[k] - theta[k]).powi(2))
            .sum::<f64>()
            .sqrt()
    };
    assert!(error(&l2) > 0.3, "{}", error(&l2));
    assert!(
        error(&huber) < error(&l2) / 3.0,
        "{} {}",
        error(&huber),
        error(&l2)
    );
    assert!(error(&cauchy) < 0.1, "{}", error(&cauchy));
    let flagged = cauchy.flagged.iter().filter(|&&f| f).count();
    assert!(flagged > 150 && flagged < 260, "{flagged}");
    assert!(cauchy.flagged[1000..1200].iter().filter(|&&f| f).count() > 150);
}

#[test]
fn excluded_samples_do_not_count() {
    let theta = truth(Model::Diagonal);
    let mut mag = simulate(&theta, 50.0, 0.2, 3000, 13);
    mag[3 * 10..3 * 300].iter_mut().for_each(|v| *v += 20.0);
    let exclude: Vec<bool> = (0..3000).map(|i| (10..300).contains(&i)).collect();
    let cal = calibrate(
        &mag,
        &Settings {
            exclude: Some(&exclude),
            ..settings(Model::Diagonal, Some(50.0))
        },
    )
    .unwrap();
    let kept: Vec<f64> = [&mag[..3 * 10], &mag[3 * 300..]].concat();
    let clean = calibrate(&kept, &settings(Model::Diagonal, Some(50.0))).unwrap();
    for i in 0..12 {
        assert!(
            (cal.theta[i] - clean.theta[i]).abs() < 1e-9 * (1.0 + clean.theta[i].abs()),
            "{}: {} {}",
            NAMES[i],
            cal.theta[i],
            clean.theta[i]
        );
    }
}

#[test]
fn cancelling_stops_the_fit() {
    let theta = truth(Model::Ellipsoid);
    let mag = simulate(&theta, 50.0, 0.2, 2000, 14);
    let cancel = AtomicBool::new(true);
    let err = calibrate(
        &mag,
        &Settings {
            cancel: Some(&cancel),
            ..settings(Model::Ellipsoid, None)
        },
    )
    .unwrap_err();
    assert!(err.to_string().contains("cancelled"), "{err}");
}

#[test]
fn balanced_weights_give_each_occupied_cell_the_same_weight() {
    let theta = truth(Model::Ellipsoid);
    let mag = simulate(&theta, 50.0, 0.2, 5000, 15);
    let centre = [theta[B], theta[B + 1], theta[B + 2]];
    let w = balance_weights(&mag, &centre, None);
    let cells = cells(&mag, &centre, None);
    let mut totals = vec![0.0; CELLS + 1];
    cells.iter().zip(&w).for_each(|(&c, &x)| totals[c] += x);
    let occupied: Vec<f64> = totals.into_iter().filter(|&t| t > 0.0).collect();
    let expected = 5000.0 / occupied.len() as f64;
    assert!(occupied
        .iter()
        .all(|t| (t - expected).abs() < 1e-9 * expected));
}

/// Samples whose field directions (in the calibrated frame) lie within `degrees` of +x.
fn cap(theta: &[f64; N_PARAMS], degrees: f64, n: usize, seed: u64) -> Vec<f64> {
    let all = simulate(theta, 50.0, 0.2, 12 * n, seed);
    let h = apply(theta, &all);
    let keep = h.chunks_exact(3).map(|h| {
        h[0] / (h[0] * h[0] + h[1] * h[1] + h[2] * h[2]).sqrt() > degrees.to_radians().cos()
    });
    all.chunks_exact(3)
        .zip(keep)
        .filter(|(_, k)| *k)
        .flat_map(|(m, _)| m.to_vec())
        .take(3 * n)
        .collect()
}

#[test]
fn narrow_motion_reduces_the_model_with_a_warning_or_refuses_it() {
    // No soft iron: the reduced hard model fits as well, and is given with a warning.
    let mut theta = truth(Model::Hard);
    let mag = cap(&theta, 40.0, 2000, 21);
    let cal = calibrate(&mag, &settings(Model::Ellipsoid, Some(50.0))).unwrap();
    assert_eq!(cal.model, Model::Hard);
    assert!(
        cal.warnings[0].contains("soft-iron cross terms (W_xy, W_xz, W_yz held at 0)"),
        "{:?}",
        cal.warnings
    );
    for k in 0..3 {
        let std = (cal.sigma.powi(2) * cal.unit_covariance[k * N_PARAMS + k]).sqrt();
        assert!((cal.theta[k] - theta[k]).abs() < 5.0 * std, "{k}");
    }
    // With soft iron the reduced model misfits: refused, naming what was held.
    theta = truth(Model::Ellipsoid);
    let mag = cap(&theta, 40.0, 2000, 22);
    let err = calibrate(&mag, &settings(Model::Ellipsoid, Some(50.0))).unwrap_err();
    assert_eq!(crate::test_support::field(&err), "mag");
    assert!(err.to_string().contains("what it held matters"), "{err}");
}

#[test]
fn cells_by_comparisons_equal_the_atan2_formula() {
    let mut rng = Rng::seed_from_u64(21);
    let atan2_cell = |u: &[f64; 3]| {
        let band = (((u[2] + 1.0) * 0.5 * BANDS as f64) as usize).min(BANDS - 1);
        let longitude = (u[1].atan2(u[0]) + std::f64::consts::PI) / std::f64::consts::TAU;
        band * SECTORS + ((longitude * SECTORS as f64) as usize).min(SECTORS - 1)
    };
    // Not (-1, 0, 0): on that seam atan2 gives sector 15 or 0 by the sign of the zero.
    let axes = [
        [1.0, 0.0, 0.0],
        [0.0, 1.0, 0.0],
        [0.0, -1.0, 0.0],
        [0.0, 0.0, 1.0],
    ];
    for u in axes {
        assert_eq!(cell(&u), atan2_cell(&u), "{u:?}");
    }
    for _ in 0..200_000 {
        let g: [f64; 3] = std::array::from_fn(|_| StandardNormal.sample(&mut rng));
        let norm = (g[0] * g[0] + g[1] * g[1] + g[2] * g[2]).sqrt();
        let u = g.map(|v| v / norm);
        assert_eq!(cell(&u), atan2_cell(&u), "{u:?}");
    }
}

#[test]
fn saturation_is_found_at_either_end_of_any_axis_in_one_pass() {
    let theta = truth(Model::Ellipsoid);
    let clean = simulate(&theta, 50.0, 0.2, 2000, 22);
    assert!(coverage::check_saturation(&clean, None).is_ok());
    for axis in 0..3 {
        for high in [false, true] {
            let mut mag = clean.clone();
            let column: Vec<f64> = mag.iter().skip(axis).step_by(3).copied().collect();
            let mut sorted = column.clone();
            sorted.sort_by(f64::total_cmp);
            // Clip the outer 5 % of one end.
            let limit = if high { sorted[1900] } else { sorted[100] };
            mag.iter_mut().skip(axis).step_by(3).for_each(|v| {
                *v = if high { v.min(limit) } else { v.max(limit) };
            });
            let err = coverage::check_saturation(&mag, None)
                .unwrap_err()
                .to_string();
            assert!(err.starts_with(&format!("mag[:, {axis}]: got")), "{err}");
            assert!(err.contains(&format!("pinned at {limit}")), "{err}");
        }
    }
    let mid = coverage::check_saturation(&clean, None).unwrap();
    let column = |k: usize| clean.iter().skip(k).step_by(3).copied();
    for k in 0..3 {
        let (lo, hi) = (
            column(k).fold(f64::INFINITY, f64::min),
            column(k).fold(f64::NEG_INFINITY, f64::max),
        );
        assert_eq!(mid[k], 0.5 * (lo + hi));
    }
}
