//! Beetle Swarm Antennae Search (Table 2's settings) on a cost of your own: a 4-D bowl whose axes
//! have different curvatures, from the origin, with scipy's meaning of success (the iteration
//! budget alone is not one).
//!
//! ```text
//! cargo run --release --example bsas_minimize
//! ```

use beetlecal::optim::{self, Bsas, BsasSettings, FnObjective, SearchSpace};
/// sum_k (k + 1) (x_k - 1)^2: its minimum 0 at (1, 1, 1, 1).
fn bowl(x: &[f64]) -> f64 {
    x.iter()
        .enumerate()
        .map(|(k, v)| (k + 1) as f64 * (v - 1.0).powi(2))
        .sum()
}

fn main() -> beetlecal::Result<()> {
    let bsas = Bsas::new(BsasSettings::default())?;
    let space = SearchSpace::new(&[0.0; 4])?;
    let mut objective = FnObjective(bowl);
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
