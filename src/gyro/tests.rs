use super::*;
use crate::calib::Linearize;
use std::sync::atomic::AtomicBool;

/// A sensor with misalignment, unequal scales (deg/s counts) and a bias.
fn truth() -> [f64; N_GYRO] {
    let mut theta = [0.0; N_GYRO];
    theta[..6].copy_from_slice(&[0.002, -0.003, 0.004, 0.001, -0.002, 0.003]);
    let k = std::f64::consts::PI / 180.0 / 16.4; // an MPU's 16.4 counts per deg/s
    theta[K_AT..B_AT].copy_from_slice(&[k * 1.01, k * 0.99, k * 1.003]);
    theta[B_AT..G_AT].copy_from_slice(&[12.0, -7.0, 3.0]);
    theta
}

/// Rodrigues: R(axis, angle) v.
fn rotate(axis: &[f64; 3], angle: f64, v: &[f64; 3]) -> [f64; 3] {
    let (s, c) = angle.sin_cos();
    let x = closure::cross(axis, v);
    let d = closure::dot(axis, v) * (1.0 - c);
    [0, 1, 2].map(|i| v[i] * c + x[i] * s + axis[i] * d)
}

/// Raw samples of turns of `angle` about each body axis in `axes` (1.5 s each, raised cosine,
/// sampled at irregular steps around 10 ms), 5 still samples between; the motions with their
/// exact gravity directions.
fn simulate(
    theta: &[f64; N_GYRO],
    axes: &[[f64; 3]],
    mean_angle: f64,
) -> (Vec<f64>, Vec<f64>, Vec<Motion>) {
    let m = scale_matrix(theta);
    let inv = nalgebra::Matrix3::from_fn(|i, j| m[i][j])
        .try_inverse()
        .unwrap();
    let (mut t, mut raw, mut motions) = (vec![], vec![], vec![]);
    let mut g = [0.0, 0.0, 1.0];
    let mut now = 0.0;
    let push = |t: &mut Vec<f64>, raw: &mut Vec<f64>, w: [f64; 3], now: f64| {
        let r = inv * nalgebra::Vector3::from(w);
        t.push(now);
        raw.extend((0..3).map(|i| r[i] + theta[B_AT + i]));
    };
    for (k, axis) in axes.iter().enumerate() {
        // Turns of unequal angles, as by hand (equal ones alias the scale: 2 pi n / angle).
        let angle = mean_angle * (0.6 + 0.8 * ((k * 7) % 5) as f64 / 4.0);
        for _ in 0..5 {
            push(&mut t, &mut raw, [0.0; 3], now);
            now += 0.01;
        }
        let start = t.len() - 1;
        let duration = 1.5;
        let mut tau = 0.0;
        while tau < duration {
            tau += 0.008 + 0.004 * ((k + t.len()) % 3) as f64 / 2.0;
            let tau_c = tau.min(duration);
            let rate = angle * std::f64::consts::PI / (2.0 * duration)
                * (std::f64::consts::PI * tau_c / duration).sin();
            push(&mut t, &mut raw, axis.map(|a| a * rate), now + tau_c);
        }
        now += duration + 0.01;
        let to = rotate(axis, -angle, &g);
        motions.push(Motion {
            start,
            stop: t.len() - 1,
            from: g,
            to,
            weight: 1.0,
        });
        g = to;
    }
    push(&mut t, &mut raw, [0.0; 3], now);
    (t, raw, motions)
}

fn axes() -> Vec<[f64; 3]> {
    let s = 0.5f64.sqrt();
    vec![
        [1.0, 0.0, 0.0],
        [0.0, 1.0, 0.0],
        [0.0, 0.0, 1.0],
        [s, s, 0.0],
        [0.0, s, s],
        [s, 0.0, s],
        [-1.0, 0.0, 0.0],
        [0.0, -s, s],
        [s, -s, 0.0],
        [0.0, 0.0, -1.0],
        [-s, 0.0, s],
        [0.0, 1.0, 0.0],
    ]
}

#[test]
fn the_jacobian_is_the_derivative_of_the_residuals() {
    let theta = truth();
    let (t, raw, motions) = simulate(&theta, &axes(), 1.4);
    let force: Vec<f64> = (0..t.len())
        .flat_map(|i| [0.1 * i as f64 % 3.0, 9.0, -1.0])
        .collect();
    let series = Series {
        t: &t,
        raw: &raw,
        force: Some(&force),
    };
    let free = free_parameters(21, true).unwrap();
    let mut start = theta;
    start[G_AT..].copy_from_slice(&[1e-3; 9]);
    start[0] += 0.01;
    let problem = Closure {
        series,
        motions: &motions,
        theta0: start,
        free: &free,
        stride: 1,
    };
    let (r, j) = problem.linearize(&vec![0.0; free.len()]).unwrap();
    for (c, &k) in free.iter().enumerate() {
        let h = 1e-6 * start[k].abs().max(if k >= G_AT { 1e-3 } else { 1e-4 });
        let mut z = vec![0.0; free.len()];
        z[c] = h;
        let (up, _) = problem.linearize(&z).unwrap();
        z[c] = -h;
        let (down, _) = problem.linearize(&z).unwrap();
        for i in 0..r.len() {
            let numeric = (up[i] - down[i]) / (2.0 * h);
            let scale = j.column(c).amax().max(1e-12);
            assert!(
                (numeric - j[(i, c)]).abs() < 1e-5 * scale,
                "{} row {i}: {numeric} vs {}",
                GYRO_NAMES[k],
                j[(i, c)]
            );
        }
    }
}

#[test]
fn noiseless_turns_give_back_the_truth_from_no_preset() {
    let theta = truth();
    let (t, raw, motions) = simulate(&theta, &axes(), 1.6);
    let series = Series {
        t: &t,
        raw: &raw,
        force: None,
    };
    let settings = GyroSettings {
        model: 12,
        fit_bias: false,
        preset: None,
        bias: [12.0, -7.0, 3.0],
        robust: false,
        global: GlobalStage::Search,
    };
    let noise = vec![MotionNoise::default(); motions.len()];
    let fit = calibrate_gyro(
        &series,
        &motions,
        &noise,
        &settings,
        &AtomicBool::new(false),
    )
    .unwrap();
    let k = fit.searched_scale.unwrap();
    assert!((k / theta[K_AT] - 1.0).abs() < 0.05, "searched scale {k}");
    // The rates are sampled from a smooth turn and integrated as linear between samples: an
    // O(dt^2) error of about 1e-4 in each turn's angle, which the scale absorbs.
    for i in 0..B_AT {
        let tolerance = if i < K_AT { 2e-5 } else { 5e-4 * theta[i] };
        assert!(
            (fit.theta[i] - theta[i]).abs() < tolerance,
            "{}: {} vs {}",
            GYRO_NAMES[i],
            fit.theta[i],
            theta[i]
        );
    }
    assert!(fit.nit <= 12, "{} iterations", fit.nit);
    assert!(fit.angles.iter().all(|a| *a < 1e-4), "{:?}", fit.angles);
}

#[test]
fn turns_about_two_axes_only_leave_the_third_scale_unobservable() {
    let theta = truth();
    let s = 0.5f64.sqrt();
    let flat = [
        [1.0, 0.0, 0.0],
        [0.0, 1.0, 0.0],
        [s, s, 0.0],
        [-1.0, 0.0, 0.0],
        [s, -s, 0.0],
        [0.0, -1.0, 0.0],
        [1.0, 0.0, 0.0],
    ];
    let (t, raw, motions) = simulate(&theta, &flat, 1.2);
    let series = Series {
        t: &t,
        raw: &raw,
        force: None,
    };
    let settings = GyroSettings {
        model: 12,
        fit_bias: false,
        preset: Some(theta),
        bias: [12.0, -7.0, 3.0],
        robust: false,
        global: GlobalStage::Search,
    };
    let noise = vec![MotionNoise::default(); motions.len()];
    let err = calibrate_gyro(
        &series,
        &motions,
        &noise,
        &settings,
        &AtomicBool::new(false),
    )
    .unwrap_err();
    let text = err.to_string();
    assert!(
        text.starts_with("motions: got motions that leave") && text.contains("K_gz"),
        "{text}"
    );
}

#[test]
fn too_few_motions_and_a_cancel_are_refused() {
    let theta = truth();
    let (t, raw, motions) = simulate(&theta, &axes()[..6], 1.6);
    let series = Series {
        t: &t,
        raw: &raw,
        force: None,
    };
    let settings = GyroSettings {
        model: 12,
        fit_bias: true,
        preset: None,
        bias: [0.0; 3],
        robust: false,
        global: GlobalStage::Search,
    };
    let noise = vec![MotionNoise::default(); motions.len()];
    let err = calibrate_gyro(
        &series,
        &motions,
        &noise,
        &settings,
        &AtomicBool::new(false),
    )
    .unwrap_err();
    assert_eq!(
        err.to_string(),
        "motions: got 6, expected at least 8 motions between static intervals for this model"
    );
    let (t, raw, motions) = simulate(&theta, &axes(), 1.6);
    let series = Series {
        t: &t,
        raw: &raw,
        force: None,
    };
    let noise = vec![MotionNoise::default(); motions.len()];
    let err =
        calibrate_gyro(&series, &motions, &noise, &settings, &AtomicBool::new(true)).unwrap_err();
    assert_eq!(err.to_string(), "cancelled");
}

#[test]
fn a_batch_gives_each_job_its_own_fit_and_stops_when_cancelled() {
    let theta = truth();
    let (t, raw, motions) = simulate(&theta, &axes(), 1.6);
    let series = Series {
        t: &t,
        raw: &raw,
        force: None,
    };
    let noise = vec![MotionNoise::default(); motions.len()];
    let settings = |robust| GyroSettings {
        model: 12,
        fit_bias: false,
        preset: None,
        bias: [12.0, -7.0, 3.0],
        robust,
        global: GlobalStage::Search,
    };
    let jobs: Vec<GyroJob> = [false, true, false]
        .iter()
        .map(|&robust| GyroJob {
            series,
            motions: &motions,
            noise: &noise,
            settings: settings(robust),
        })
        .collect();
    let go = AtomicBool::new(false);
    let fits = calibrate_gyro_many(&jobs, Some(2), &go).unwrap();
    for (fit, job) in fits.iter().zip(&jobs) {
        let alone = calibrate_gyro(&series, &motions, &noise, &job.settings, &go).unwrap();
        assert_eq!(fit.as_ref().unwrap().theta, alone.theta);
    }
    let stop = AtomicBool::new(true);
    assert!(matches!(
        calibrate_gyro_many(&jobs, None, &stop),
        Err(Error::Cancelled)
    ));
}

#[test]
fn a_remembered_linearization_is_a_fresh_one_under_new_weights() {
    let theta = truth();
    let (t, raw, mut motions) = simulate(&theta, &axes(), 1.4);
    let series = Series {
        t: &t,
        raw: &raw,
        force: None,
    };
    let free = free_parameters(12, true).unwrap();
    let z = vec![1e-3; free.len()];
    let last = std::cell::RefCell::new(None);
    fn reweighted<'a>(
        closure: Closure<'a>,
        last: &'a std::cell::RefCell<Option<robust::Linearization>>,
    ) -> robust::Reweighted<'a> {
        robust::Reweighted {
            closure,
            gain: robust::LOOSE_GAIN,
            last,
            stale: false,
        }
    }
    reweighted(closure(&series, &motions, theta, &free), &last)
        .linearize(&z)
        .unwrap();
    for (k, mo) in motions.iter_mut().enumerate() {
        mo.weight = 0.5 + k as f64;
    }
    let (r, j) = reweighted(closure(&series, &motions, theta, &free), &last)
        .linearize(&z)
        .unwrap();
    let (fresh_r, fresh_j) = closure(&series, &motions, theta, &free)
        .linearize(&z)
        .unwrap();
    assert!((&r - &fresh_r).amax() <= 1e-12 * fresh_r.amax());
    assert!((&j - &fresh_j).amax() <= 1e-12 * fresh_j.amax());
    // Elsewhere it integrates again: the last linearization is not served for another z.
    let moved = vec![2e-3; free.len()];
    let (r_moved, _) = reweighted(closure(&series, &motions, theta, &free), &last)
        .linearize(&moved)
        .unwrap();
    let fresh_moved = closure(&series, &motions, theta, &free)
        .linearize(&moved)
        .unwrap()
        .0;
    assert_eq!(r_moved, fresh_moved);
}

#[test]
fn a_stale_round_keeps_the_jacobian_and_takes_fresh_residuals() {
    let theta = truth();
    let (t, raw, motions) = simulate(&theta, &axes(), 1.4);
    let series = Series {
        t: &t,
        raw: &raw,
        force: None,
    };
    let free = free_parameters(12, true).unwrap();
    let last = std::cell::RefCell::new(None);
    let problem = |stale| robust::Reweighted {
        closure: closure(&series, &motions, theta, &free),
        gain: robust::LOOSE_GAIN,
        last: &last,
        stale,
    };
    let (_, j) = problem(false).linearize(&vec![0.0; free.len()]).unwrap();
    let moved = vec![2e-3; free.len()];
    let (r, j_stale) = problem(true).linearize(&moved).unwrap();
    let (fresh_r, fresh_j) = closure(&series, &motions, theta, &free)
        .linearize(&moved)
        .unwrap();
    assert_eq!(r, fresh_r);
    assert_eq!(j_stale, j);
    assert!((&fresh_j - &j).amax() > 0.0);
    // The closure angles from those residuals are the integrated ones.
    let problem = closure(&series, &motions, theta, &free);
    let at = problem.theta(&moved);
    let (from_residuals, integrated) = (problem.angles_from(&r, &at), problem.angles(&at));
    assert!(integrated.iter().any(|a| a.abs() > 1e-4));
    for (a, b) in from_residuals.iter().zip(&integrated) {
        assert!((a - b).abs() <= 1e-12 * b.abs().max(1e-6), "{a} vs {b}");
    }
}
