use super::*;
use crate::test_support::field;
use rand::{RngExt, SeedableRng};

fn settings(kind: Kind, data: DataType) -> Settings {
    Settings {
        rate_hz: 10.0,
        kind,
        data,
        alpha: 0,
        edf: EdfMethod::Greenhall,
        ci: ONE_SIGMA_CI,
    }
}

fn random_walk(n: usize, seed: u64) -> Vec<f64> {
    let mut rng = crate::optim::Rng::seed_from_u64(seed);
    let mut x = 0.0;
    (0..n)
        .map(|_| {
            x += rng.random::<f64>() - 0.5;
            x
        })
        .collect()
}

/// The deviations by their definitions (SP 1065), term by term, from phase x.
fn naive(kind: Kind, x: &[f64], m: usize, rate: f64) -> f64 {
    let n = x.len();
    let tau = m as f64 / rate;
    match kind {
        Kind::Overlapping => {
            let s: f64 = (0..n - 2 * m)
                .map(|i| (x[i + 2 * m] - 2.0 * x[i + m] + x[i]).powi(2))
                .sum();
            (s / (2.0 * tau * tau * (n - 2 * m) as f64)).sqrt()
        }
        Kind::Hadamard => {
            let s: f64 = (0..n - 3 * m)
                .map(|i| (x[i + 3 * m] - 3.0 * x[i + 2 * m] + 3.0 * x[i + m] - x[i]).powi(2))
                .sum();
            (s / (6.0 * tau * tau * (n - 3 * m) as f64)).sqrt()
        }
        Kind::Modified => {
            let s: f64 = (0..=n - 3 * m)
                .map(|j| {
                    (j..j + m)
                        .map(|i| x[i + 2 * m] - 2.0 * x[i + m] + x[i])
                        .sum::<f64>()
                        .powi(2)
                })
                .sum();
            (s / (2.0 * (m * m) as f64 * tau * tau * (n - 3 * m + 1) as f64)).sqrt()
        }
        Kind::Total => {
            let mut star = Vec::new();
            star.extend((1..n - 1).rev().map(|j| 2.0 * x[0] - x[j]));
            star.extend_from_slice(x);
            star.extend((1..n - 1).map(|j| 2.0 * x[n - 1] - x[n - 1 - j]));
            let off = n - 2;
            let s: f64 = (1..n - 1)
                .map(|c| (star[off + c - m] - 2.0 * star[off + c] + star[off + c + m]).powi(2))
                .sum();
            (s / (2.0 * tau * tau * (n - 2) as f64)).sqrt()
        }
    }
}

#[test]
fn every_kind_equals_its_definition_on_phase_data_across_blocks() {
    // Longer than a parallel task, so blocks, tasks and the reflections all take part.
    let x = random_walk(70_001, 3);
    for kind in [
        Kind::Overlapping,
        Kind::Modified,
        Kind::Hadamard,
        Kind::Total,
    ] {
        let s = settings(kind, DataType::Phase);
        let table = Table::row_major(&x, 1).unwrap();
        // 409.6, 819.2 and 3276.8 s: factors 4096, 8192, 32768, one strided walk (the last too long
        // for the third differences).
        let mut taus = vec![0.1, 0.3, 409.6, 819.2, 2000.0];
        if matches!(kind, Kind::Overlapping | Kind::Total) {
            taus.push(3276.8);
        }
        let dev = allan_deviation(&table, &TauSpec::Values(taus), &s, &AtomicBool::new(false));
        let dev = dev.unwrap();
        for (t, &m) in dev.factors.iter().enumerate() {
            if kind == Kind::Modified && m > 4096 {
                continue; // its definition costs n m: the recurrence is not tiled anyway
            }
            let want = naive(kind, &x, m, 10.0);
            assert!(
                (dev.dev[t] - want).abs() <= 1e-11 * want,
                "{kind:?} m={m}: {} vs {want}",
                dev.dev[t]
            );
        }
    }
}

#[test]
fn rate_data_integrate_to_phase_with_one_more_sample_and_columns_are_independent() {
    let y = random_walk(1000, 5);
    let table1 = Table::row_major(&y, 1).unwrap();
    let both: Vec<f64> = y.iter().flat_map(|v| [*v, 2.0 * v + 1.0]).collect();
    let table2 = Table::row_major(&both, 2).unwrap();
    let s = settings(Kind::Overlapping, DataType::Rate);
    let one = allan_deviation(&table1, &TauSpec::Octave, &s, &AtomicBool::new(false)).unwrap();
    let two = allan_deviation(&table2, &TauSpec::Octave, &s, &AtomicBool::new(false)).unwrap();
    assert_eq!(one.phase_samples, 1001);
    assert_eq!(one.factors, vec![1, 2, 4, 8, 16, 32, 64, 128, 256]);
    for t in 0..one.factors.len() {
        assert!((two.dev[2 * t] - one.dev[t]).abs() <= 1e-13 * one.dev[t]);
        assert!((two.dev[2 * t + 1] - 2.0 * one.dev[t]).abs() <= 1e-12 * one.dev[t]);
        assert!(one.ci_low[t] < one.dev[t] && one.dev[t] < one.ci_high[t]);
    }
}

#[test]
fn bad_input_is_refused_naming_it() {
    let s = settings(Kind::Overlapping, DataType::Rate);
    let no = AtomicBool::new(false);
    let mut y = random_walk(100, 1);
    let run = |y: &[f64], taus: &TauSpec| {
        allan_deviation(&Table::row_major(y, 1).unwrap(), taus, &s, &no)
    };
    assert_eq!(
        field(&run(&y, &TauSpec::Values(vec![100.0])).unwrap_err()),
        "taus"
    );
    assert_eq!(
        field(&run(&[1.0; 50], &TauSpec::Octave).unwrap_err()),
        "x[:, 0]"
    );
    assert_eq!(field(&run(&[1.0], &TauSpec::Octave).unwrap_err()), "x");
    y[7] = f64::NAN;
    assert_eq!(field(&run(&y, &TauSpec::Octave).unwrap_err()), "x[7, 0]");
    let bad_rate = Settings { rate_hz: 0.0, ..s };
    let y = random_walk(100, 1);
    let err = allan_deviation(
        &Table::row_major(&y, 1).unwrap(),
        &TauSpec::Octave,
        &bad_rate,
        &no,
    )
    .unwrap_err();
    assert_eq!(field(&err), "rate_hz");
}

#[test]
fn a_set_cancel_flag_stops_the_run() {
    let y = random_walk(100_000, 2);
    let stop = AtomicBool::new(true);
    for kind in [Kind::Overlapping, Kind::Modified] {
        let r = allan_deviation(
            &Table::row_major(&y, 1).unwrap(),
            &TauSpec::Octave,
            &settings(kind, DataType::Rate),
            &stop,
        );
        assert!(matches!(r, Err(Error::Cancelled)));
    }
}

#[test]
fn the_inverse_gamma_inverts_p_and_knows_the_chi2_quantiles() {
    for &a in &[0.05, 0.5, 1.0, 2.5, 17.0, 1e3, 1e6] {
        for &p in &[1e-6, 0.158_655, 0.5, 0.841_345, 0.999] {
            let x = inverse_regularized_gamma_p(a, p).unwrap();
            let back = regularized_gamma_p(a, x);
            // exp(a ln x - x - ln Gamma(a)) loses ~a * 1e-16 to rounding (1e-10 at a = 1e6).
            assert!(
                (back - p).abs() <= 1e-9 * p,
                "a={a} p={p}: P(a, {x}) = {back}"
            );
        }
    }
    // chi2.ppf(0.5, 2) = 2 ln 2; chi2.ppf(p, 1) = (Phi^-1((1+p)/2))^2: 0.6827 -> 1.
    assert!((chi2_ppf(0.5, 2.0).unwrap() - 2.0 * std::f64::consts::LN_2).abs() < 1e-14);
    assert!((chi2_ppf(ONE_SIGMA_CI, 1.0).unwrap() - 1.0).abs() < 1e-12);
    assert!((ln_gamma(10.0) - 362_880f64.ln()).abs() < 1e-13);
}

#[test]
fn the_fit_recovers_white_noise_and_random_walk_from_simulated_data() {
    let spec = NoiseSpec {
        white: 0.01,
        random_walk: 1e-4,
        ..NoiseSpec::default()
    };
    let rate = 100.0;
    let y = simulate_noise(400_000, 1, rate, &spec, 7).unwrap();
    let s = Settings {
        rate_hz: rate,
        ..settings(Kind::Overlapping, DataType::Rate)
    };
    let dev = allan_deviation(
        &Table::row_major(&y, 1).unwrap(),
        &TauSpec::Octave,
        &s,
        &AtomicBool::new(false),
    )
    .unwrap();
    let avar: Vec<f64> = dev.dev.iter().map(|d| d * d).collect();
    let fit = fit_noise(&dev.taus, &dev.factors, &avar, dev.phase_samples).unwrap();
    assert!((fit.value[1] / 0.01 - 1.0).abs() < 0.02, "{fit:?}");
    assert!((fit.value[3] / 1e-4 - 1.0).abs() < 0.5, "{fit:?}");
}

#[test]
fn simulated_columns_do_not_depend_on_how_many_there_are() {
    let spec = NoiseSpec {
        white: 1.0,
        bias_instability: 0.1,
        ..NoiseSpec::default()
    };
    let one = simulate_noise(100, 1, 10.0, &spec, 9).unwrap();
    let three = simulate_noise(100, 3, 10.0, &spec, 9).unwrap();
    assert!((0..100).all(|r| one[r] == three[3 * r]));
    assert!(three[1] != three[0]);
}

#[test]
fn a_recording_fed_in_chunks_gives_the_bits_of_one_call() {
    // Rows past OFFSET_ROWS, chunks of uneven sizes (one shorter than the offset's rows).
    let n = 3 * OFFSET_ROWS + 777;
    let y: Vec<f64> = random_walk(2 * n, 11).iter().map(|v| v + 9.8).collect();
    let whole = Table::row_major(&y, 2).unwrap();
    for data in [DataType::Rate, DataType::Phase] {
        for kind in [Kind::Overlapping, Kind::Modified, Kind::Total] {
            let s = settings(kind, data);
            let one =
                allan_deviation(&whole, &TauSpec::Octave, &s, &AtomicBool::new(false)).unwrap();
            let mut acc = Accumulator::new(s.rate_hz, data, 2).unwrap();
            let mut row = 0;
            for size in [1000, 5000, 1, OFFSET_ROWS, n] {
                let end = (row + size).min(n);
                acc.add(&Table::row_major(&y[2 * row..2 * end], 2).unwrap())
                    .unwrap();
                row = end;
            }
            assert_eq!(acc.rows(), n);
            let chunked = acc
                .deviation(&TauSpec::Octave, &s, &AtomicBool::new(false))
                .unwrap();
            assert_eq!(chunked, one, "{kind:?} {data:?}");
        }
    }
    // Fewer rows than fix the offset: still the same.
    let short = Table::row_major(&y[..200], 2).unwrap();
    let s = settings(Kind::Overlapping, DataType::Rate);
    let mut acc = Accumulator::new(s.rate_hz, DataType::Rate, 2).unwrap();
    acc.add(&short).unwrap();
    let no = AtomicBool::new(false);
    assert_eq!(
        acc.deviation(&TauSpec::Octave, &s, &no).unwrap(),
        allan_deviation(&short, &TauSpec::Octave, &s, &no).unwrap()
    );
    let mut bad = y[..20].to_vec();
    bad[13] = f64::INFINITY;
    assert_eq!(
        field(&acc.add(&Table::row_major(&bad, 2).unwrap()).unwrap_err()),
        "x[106, 1]"
    );
}

/// The `sizes` fuzz target's crash: 10^15 columns asked for an impossible vector (an abort).
/// Any n x columns too large is a named error or OutOfMemory, never an abort.
#[test]
fn impossible_simulation_sizes_are_errors_not_aborts() {
    let spec = NoiseSpec {
        white: 1.0,
        ..NoiseSpec::default()
    };
    for (n, columns) in [
        (7_696_581_394_432, 4_514_594_743_648_256),
        (usize::MAX, 2),
        (1, usize::MAX / 4),
        (1 << 40, 1 << 10),
    ] {
        match simulate_noise(n, columns, 10.0, &spec, 1) {
            Err(Error::InvalidArgument { ref field, .. }) => assert_eq!(field, "n"),
            Err(Error::OutOfMemory(_)) => {}
            other => panic!("{n} x {columns}: {other:?}"),
        }
    }
}
