//! Recording the parameter sets that the paper's staged BSAS evaluates, so that the replay
//! benchmark costs the real mix of easy and hard inverses.

use crate::fixtures::{library_cost, paper_bsas, staged_settings, G};
use beetlecal::calib::{self, CostObjective, Fit, Gauge, Group};
use beetlecal::model::{Loss, N_PARAMS};
use beetlecal::optim::{self, Objective, SearchSpace};

struct Recording<'a, 'b> {
    inner: CostObjective<'a>,
    thetas: &'b mut Vec<[f64; N_PARAMS]>,
}

impl Objective for Recording<'_, '_> {
    fn evaluate(
        &mut self,
        points: &[f64],
        dim: usize,
        values: &mut [f64],
    ) -> beetlecal::Result<()> {
        let mut z = self.inner.z.clone();
        for p in points.chunks_exact(dim) {
            for (&c, &x) in self.inner.active.iter().zip(p) {
                z[c] = x;
            }
            self.thetas.push(self.inner.fit.theta(&z));
        }
        self.inner.evaluate(points, dim, values)
    }
}

/// The seed of optimizer run `index` of a calibration seeded by `seed`: a copy of the private
/// `stage_seed` of src/calib/mod.rs (SplitMix64's finaliser), so that the recorded run is the
/// very run that `calib::calibrate` does (checked: the recorded final cost equals its cost).
fn stage_seed(seed: u64, index: u64) -> u64 {
    let mut x = seed.wrapping_add(index.wrapping_mul(0x9E37_79B9_7F4A_7C15));
    x = (x ^ (x >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    x = (x ^ (x >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    x ^ (x >> 31)
}

/// The parameter sets that one run of the paper's staged procedure (rounds 1, L1, Table 2 BSAS,
/// preset gauge) evaluates, in order, as `calib::calibrate` runs it, and where each stage begins.
pub fn record_staged(
    raw: &[f64],
    preset: &[f64; N_PARAMS],
    seed: u64,
) -> (Vec<[f64; N_PARAMS]>, Vec<usize>) {
    let basis = calib::Basis::new(Gauge::Preset, &[false; N_PARAMS]);
    let fit = Fit {
        raw,
        g: G,
        theta0: *preset,
        basis: &basis,
        cancel: beetlecal::error::never_cancelled(),
    };
    let bsas = paper_bsas();
    let mut z = vec![0.0; basis.len()];
    let mut thetas = Vec::new();
    let mut starts = Vec::new();
    for (stage, group) in Group::STAGES.iter().enumerate() {
        starts.push(thetas.len());
        let active = basis.group_columns(*group);
        let x0: Vec<f64> = active.iter().map(|&c| z[c]).collect();
        let space = SearchSpace::new(&x0).expect("finite start");
        let mut objective = Recording {
            inner: CostObjective {
                fit: fit.clone(),
                loss: Loss::L1,
                active: active.clone(),
                z: z.clone(),
                cache: Default::default(),
                cancel: beetlecal::error::never_cancelled(),
            },
            thetas: &mut thetas,
        };
        let found = optim::minimize(
            &bsas,
            &space,
            &mut objective,
            &mut (),
            None,
            stage_seed(seed, stage as u64),
        )
        .expect("the staged search runs");
        for (&c, &x) in active.iter().zip(&found.x) {
            z[c] = x;
        }
    }
    let ours = library_cost(&fit.theta(&z), raw);
    let settings = staged_settings(&bsas, preset, seed);
    let theirs = calib::calibrate(raw, &settings, &mut ()).map_or(f64::NAN, |c| c.cost);
    if ours.to_bits() != theirs.to_bits() {
        println!(
            "WARNING: the recorded run ends at cost {ours:e}, calib::calibrate at {theirs:e}: \
             src/calib changed, update record_staged"
        );
    }
    (thetas, starts)
}
