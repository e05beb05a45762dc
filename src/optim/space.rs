//! The space a beetle searches: the start x0, an optional box, and a per-coordinate scale.

use crate::error::{ensure_finite, Error, Result, Shown};

/// The search space of [`super::minimize`].
///
/// With `scale` the search runs on u with x = x0 + scale * u, so a step s moves coordinate j by
/// s * scale_j: parameters of very different magnitudes (Sec. 3.4's concern) share one step size.
/// With bounds, every antenna and position is clipped into [lower, upper] coordinate-wise.
#[derive(Debug, Clone)]
pub struct SearchSpace {
    x0: Vec<f64>,
    scale: Vec<f64>,
    bounds: Option<(Vec<f64>, Vec<f64>)>,
}

impl SearchSpace {
    /// A space around `x0` with unit scale and no bounds; `x0` must be non-empty and finite.
    pub fn new(x0: &[f64]) -> Result<Self> {
        if x0.is_empty() {
            return Err(Error::invalid(
                "x0",
                "an empty array",
                "at least one coordinate",
            ));
        }
        ensure_finite("x0", x0)?;
        Ok(SearchSpace {
            x0: x0.to_vec(),
            scale: vec![1.0; x0.len()],
            bounds: None,
        })
    }

    /// Sets the per-coordinate scale: finite and positive, one per coordinate.
    pub fn with_scale(mut self, scale: &[f64]) -> Result<Self> {
        self.check_len("scale", scale.len())?;
        if let Some(i) = scale.iter().position(|s| !(s.is_finite() && *s > 0.0)) {
            return Err(Error::invalid(
                format!("scale[{i}]"),
                scale[i],
                "a finite number > 0",
            ));
        }
        self.scale = scale.to_vec();
        Ok(self)
    }

    /// Sets the box [lower, upper]; lower <= upper everywhere; x0 is clipped into it.
    pub fn with_bounds(mut self, lower: &[f64], upper: &[f64]) -> Result<Self> {
        self.check_len("bounds lower", lower.len())?;
        self.check_len("bounds upper", upper.len())?;
        if let Some(i) = (0..lower.len()).find(|&i| lower[i].is_nan() || upper[i].is_nan()) {
            return Err(Error::invalid(
                format!("bounds[{i}]"),
                "NaN",
                "numbers (+-inf allowed)",
            ));
        }
        if let Some(i) = (0..lower.len()).find(|&i| lower[i] > upper[i]) {
            return Err(Error::invalid(
                format!("bounds[{i}]"),
                format!("lower {} > upper {}", lower[i].shown(), upper[i].shown()),
                "lower <= upper",
            ));
        }
        for (j, x) in self.x0.iter_mut().enumerate() {
            *x = x.clamp(lower[j], upper[j]);
        }
        self.bounds = Some((lower.to_vec(), upper.to_vec()));
        Ok(self)
    }

    /// The start point (clipped into the bounds).
    pub fn x0(&self) -> &[f64] {
        &self.x0
    }

    /// out = clip(from + t * scale * dir).
    pub(super) fn offset_into(&self, from: &[f64], dir: &[f64], t: f64, out: &mut [f64]) {
        for j in 0..from.len() {
            out[j] = from[j] + t * self.scale[j] * dir[j];
        }
        if let Some((lower, upper)) = &self.bounds {
            for j in 0..out.len() {
                out[j] = out[j].clamp(lower[j], upper[j]);
            }
        }
    }

    fn check_len(&self, field: &str, len: usize) -> Result<()> {
        if len == self.x0.len() {
            Ok(())
        } else {
            Err(Error::invalid(
                field,
                format!("{len} values"),
                format!("{} values, one per coordinate of x0", self.x0.len()),
            ))
        }
    }
}
