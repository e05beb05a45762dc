//! Beetle Swarm Antennae Search (Table 2's settings) on a cost of your own: the 4-D Rastrigin
//! function from (3, 3, 3, 3), with scipy's meaning of success (the iteration budget alone is not
//! one).
//!
//! ```text
//! cargo run --release --example bsas_minimize
//! ```

use beetlecal::optim::{self, Bsas, BsasSettings, FnObjective, SearchSpace};
use std::f64::consts::PI;

/// Rastrigin's function: many local minima, the global one 0 at the origin.
fn rastrigin(x: &[f64]) -> f64 {
    10.0 * x.len() as f64
        + x.iter()
            .map(|v| v * v - 10.0 * (2.0 * PI * v).cos())
            .sum::<f64>()
}

fn main() -> beetlecal::Result<()> {
    let bsas = Bsas::new(BsasSettings::default())?;
    let space = SearchSpace::new(&[3.0; 4])?;
    let mut objective = FnObjective(rastrigin);
    let found = optim::minimize(&bsas, &space, &mut objective, &mut (), None, 42)?;
    println!("x = {:.4?}, f(x) = {:.3e}", found.x, found.fun);
    println!(
        "{} iterations, {} evaluations, success {}: {}",
        found.nit,
        found.nfev,
        found.termination.success(),
        found.termination.message()
    );
    Ok(())
}
