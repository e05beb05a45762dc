use super::*;
use crate::optim::Rng;
use rand::SeedableRng;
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
