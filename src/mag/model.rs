//! The magnetometer model h = W (m - b) and its four variants, as free coordinates of the
//! 13-parameter vector theta = (b, W row-major, cos_dip) through the calibration's [`Basis`].

use crate::calib::{Basis, Column, Group};
use crate::error::{Error, Result};

/// Length of theta: the hard-iron bias b (3), the soft-iron matrix W (9, row-major) and the
/// cosine of the angle between the accelerometer's "up" and the field (1, the dip tie).
pub const N_PARAMS: usize = 13;
/// Names of theta, in order. cos_dip = up . h / |h|, so the dip angle is asin(-cos_dip).
pub const NAMES: [&str; N_PARAMS] = [
    "b_x", "b_y", "b_z", "W_xx", "W_xy", "W_xz", "W_yx", "W_yy", "W_yz", "W_zx", "W_zy", "W_zz",
    "cos_dip",
];
/// Index of b_x in theta.
pub const B: usize = 0;
/// Index of W_xx in theta.
pub const W: usize = 3;
/// Index of cos_dip in theta.
pub const COS_DIP: usize = 12;

/// What the calibration estimates of W.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Model {
    /// Hard iron only: W = I (field known: h in the sensor's units) or W = w I (field unknown).
    Hard,
    /// Hard iron and one scale per axis.
    Diagonal,
    /// Hard iron and a symmetric soft-iron matrix (9 parameters): the frame's rotation, which
    /// |h| cannot see, is fixed by the symmetry.
    Ellipsoid,
    /// Hard iron and a general W (12 parameters): only with the accelerometer's tie, whose dip
    /// residual sees the rotation.
    Full,
}

impl Model {
    pub const ALL: [Model; 4] = [Model::Hard, Model::Diagonal, Model::Ellipsoid, Model::Full];

    pub fn parse(name: &str) -> Result<Self> {
        Model::ALL
            .into_iter()
            .find(|m| m.name() == name)
            .ok_or_else(|| {
                Error::invalid(
                    "model",
                    format!("{name:?}"),
                    "\"hard\", \"diagonal\", \"ellipsoid\" or \"full\"",
                )
            })
    }

    pub fn name(self) -> &'static str {
        match self {
            Model::Hard => "hard",
            Model::Diagonal => "diagonal",
            Model::Ellipsoid => "ellipsoid",
            Model::Full => "full",
        }
    }

    /// The next simpler model, the one a degenerate motion is reduced to.
    pub fn reduced(self) -> Option<Model> {
        match self {
            Model::Full => Some(Model::Ellipsoid),
            Model::Ellipsoid => Some(Model::Diagonal),
            Model::Diagonal => Some(Model::Hard),
            Model::Hard => None,
        }
    }

    /// What the reduction from this model to [`Model::reduced`] holds, for the warning.
    pub fn held_by_reduction(self) -> &'static str {
        match self {
            Model::Full => {
                "the frame rotation between magnetometer and accelerometer (W held symmetric)"
            }
            Model::Ellipsoid => "the soft-iron cross terms (W_xy, W_xz, W_yz held at 0)",
            Model::Diagonal => "the per-axis scales (held equal)",
            Model::Hard => "nothing further",
        }
    }

    /// The gauge sentence every result carries.
    pub fn gauge(self, tied: bool) -> &'static str {
        match (self, tied) {
            (Model::Full, _) => "frame tied to the accelerometer through the dip angle",
            (Model::Ellipsoid, _) => "symmetric soft iron: frame rotation unobservable",
            (_, _) => "axis-aligned W: frame rotation unobservable (held at the sensor axes)",
        }
    }

    /// The free coordinates of this model: b always; W as the model says (with the field
    /// unknown, the hard model's isotropic scale); cos_dip when tied to the accelerometer.
    pub fn basis(self, field_known: bool, tied: bool) -> Basis {
        let unit = |group, i: usize| Column {
            group,
            entries: vec![(i, 1.0)],
        };
        let mut columns: Vec<Column> = (0..3).map(|k| unit(Group::Bias, B + k)).collect();
        let diagonal = [W, W + 4, W + 8];
        match self {
            Model::Hard if !field_known => columns.push(Column {
                group: Group::Scale,
                entries: diagonal.iter().map(|&i| (i, 1.0)).collect(),
            }),
            Model::Hard => {}
            Model::Diagonal => columns.extend(diagonal.iter().map(|&i| unit(Group::Scale, i))),
            Model::Ellipsoid => {
                columns.extend(diagonal.iter().map(|&i| unit(Group::Scale, i)));
                for (j, k) in [(0, 1), (0, 2), (1, 2)] {
                    columns.push(Column {
                        group: Group::Misalignment,
                        entries: vec![(W + 3 * j + k, 1.0), (W + 3 * k + j, 1.0)],
                    });
                }
            }
            Model::Full => columns.extend((0..9).map(|k| {
                let group = if k % 4 == 0 {
                    Group::Scale
                } else {
                    Group::Misalignment
                };
                unit(group, W + k)
            })),
        }
        if tied {
            columns.push(unit(Group::Reference, COS_DIP));
        }
        Basis::from_columns(N_PARAMS, columns)
    }

    /// theta with W projected onto this model (a start from a richer fit): the diagonal's
    /// off-diagonal terms zeroed, the hard model's W made isotropic (its mean scale) or I.
    pub fn project(self, theta: &mut [f64; N_PARAMS], field_known: bool) {
        let mean_scale = (theta[W] + theta[W + 4] + theta[W + 8]) / 3.0;
        for j in 0..3 {
            for k in 0..3 {
                let (jk, kj) = (W + 3 * j + k, W + 3 * k + j);
                match self {
                    Model::Hard | Model::Diagonal if j != k => theta[jk] = 0.0,
                    Model::Hard if field_known => theta[jk] = 1.0,
                    Model::Hard => theta[jk] = mean_scale,
                    Model::Ellipsoid if j < k => {
                        let mean = 0.5 * (theta[jk] + theta[kj]);
                        (theta[jk], theta[kj]) = (mean, mean);
                    }
                    _ => {}
                }
            }
        }
    }
}

/// d = m - b, h = W d and |h| of one sample.
#[inline(always)]
pub fn field_of(theta: &[f64; N_PARAMS], m: &[f64]) -> ([f64; 3], [f64; 3], f64) {
    let (d, h, squared) = field_parts(theta, m);
    (d, h, squared.sqrt())
}

/// One sample's residuals without their gradients: r = |h| - F and, with `up`, the dip
/// residual s = up . h/|h| - cos_dip (0 without).
#[inline(always)]
pub fn sample_values(
    theta: &[f64; N_PARAMS],
    field: f64,
    m: &[f64],
    up: Option<&[f64]>,
) -> (f64, f64) {
    let (_, h, norm) = field_of(theta, m);
    let s = up.map_or(0.0, |up| {
        (up[0] * h[0] + up[1] * h[1] + up[2] * h[2]) / norm - theta[COS_DIP]
    });
    (norm - field, s)
}

/// One sample's field residual r = |W (m - b)| - F and its gradient d r / d theta (into
/// `grad`, cos_dip's entry 0); with `up` (the accelerometer's unit "up"), also the dip
/// residual s = up . h/|h| - cos_dip and its gradient (into `dip_grad`). Returns (r, s, |h|).
#[inline(always)]
pub fn sample_residuals(
    theta: &[f64; N_PARAMS],
    field: f64,
    m: &[f64],
    up: Option<&[f64]>,
    grad: &mut [f64; N_PARAMS],
    dip_grad: &mut [f64; N_PARAMS],
) -> (f64, f64, f64) {
    let (d, h, norm) = field_of(theta, m);
    residuals_of(theta, field, (&d, &h, norm, 1.0 / norm), up, grad, dip_grad)
}

/// [`sample_residuals`] from d = m - b, h = W d, |h| and 1/|h| (a caller that forms several
/// samples' square roots and inverses together, in one vector instruction each).
#[inline(always)]
pub fn residuals_of(
    theta: &[f64; N_PARAMS],
    field: f64,
    (d, h, norm, inverse): (&[f64; 3], &[f64; 3], f64, f64),
    up: Option<&[f64]>,
    grad: &mut [f64; N_PARAMS],
    dip_grad: &mut [f64; N_PARAMS],
) -> (f64, f64, f64) {
    let u = h.map(|v| v * inverse);
    gradient_through(theta, &u, d, grad);
    let Some(up) = up else {
        return (norm - field, 0.0, norm);
    };
    // d(up . h/|h|)/dh = (up - q u)/|h|.
    let q = up[0] * u[0] + up[1] * u[1] + up[2] * u[2];
    let v: [f64; 3] = std::array::from_fn(|j| (up[j] - q * u[j]) * inverse);
    gradient_through(theta, &v, d, dip_grad);
    dip_grad[COS_DIP] = -1.0;
    (norm - field, q - theta[COS_DIP], norm)
}

/// d = m - b and h = W d of one sample, and |h|^2.
#[inline(always)]
pub fn field_parts(theta: &[f64; N_PARAMS], m: &[f64]) -> ([f64; 3], [f64; 3], f64) {
    let d = [m[0] - theta[B], m[1] - theta[B + 1], m[2] - theta[B + 2]];
    let w = |j: usize, k: usize| theta[W + 3 * j + k];
    let h: [f64; 3] = std::array::from_fn(|j| w(j, 0) * d[0] + w(j, 1) * d[1] + w(j, 2) * d[2]);
    (d, h, h[0] * h[0] + h[1] * h[1] + h[2] * h[2])
}

/// The gradient in theta of a function of h whose gradient in h is `g`: -W^T g for b,
/// g_j d_k for W_jk, 0 for cos_dip.
#[inline(always)]
fn gradient_through(
    theta: &[f64; N_PARAMS],
    g: &[f64; 3],
    d: &[f64; 3],
    out: &mut [f64; N_PARAMS],
) {
    for k in 0..3 {
        out[B + k] = -(theta[W + k] * g[0] + theta[W + 3 + k] * g[1] + theta[W + 6 + k] * g[2]);
        for j in 0..3 {
            out[W + 3 * j + k] = g[j] * d[k];
        }
    }
    out[COS_DIP] = 0.0;
}

/// h = W (m - b) for each row of `mag` (n x 3).
pub fn apply(theta: &[f64; N_PARAMS], mag: &[f64]) -> Vec<f64> {
    mag.chunks_exact(3)
        .flat_map(|m| field_of(theta, m).1)
        .collect()
}
