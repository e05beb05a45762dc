//! The free coordinates z of a calibration: theta = theta_preset + B z, with the gauge held.

use crate::error::{Error, Result};
use crate::model::{NAMES, N_PARAMS};

/// How the three misalignment combinations that |A| cannot see (a rotation of the sensor frame,
/// Ta -> Ta R) are held.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Gauge {
    /// The antisymmetric differences (S_axz-S_ayz, S_axy-S_azy, S_ayx-S_azx) stay at the preset's
    /// values; the three observable symmetric sums are estimated.
    Preset,
    /// S_axz = S_axy = S_ayx = 0 (imu_tk's convention: the frame is fixed to the sensor axes);
    /// S_ayz, S_azy, S_azx are estimated.
    Triangular,
    /// All six S terms are estimated, as the paper does; three of them are not observable.
    Free,
}

impl Gauge {
    /// The gauge whose free coordinates are all observable: the preset gauge stands in for
    /// "free".
    pub fn observable(self) -> Gauge {
        match self {
            Gauge::Free => Gauge::Preset,
            other => other,
        }
    }

    /// Every gauge, in the order their names are listed (`_core.GAUGES`).
    pub const ALL: [Gauge; 3] = [Gauge::Preset, Gauge::Triangular, Gauge::Free];

    /// The gauge's name: "preset", "triangular" or "free".
    pub fn name(self) -> &'static str {
        match self {
            Gauge::Preset => "preset",
            Gauge::Triangular => "triangular",
            Gauge::Free => "free",
        }
    }

    pub fn parse(name: &str) -> Result<Self> {
        crate::error::parse_choice("gauge", name, &Self::ALL, Self::name)
    }
}

/// The four parameter classes of Sec. 3.4, in the paper's optimisation order.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Group {
    Scale,
    Bias,
    Misalignment,
    Nonlinear,
    /// A parameter of the reference rather than of the sensor (the magnetometer's dip angle).
    Reference,
}

impl Group {
    /// Sec. 3.4's order: scale factors, biases, installation angles, second-order terms.
    pub const STAGES: [Group; 4] = [
        Group::Scale,
        Group::Bias,
        Group::Misalignment,
        Group::Nonlinear,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Group::Scale => "scale",
            Group::Bias => "bias",
            Group::Misalignment => "misalignment",
            Group::Nonlinear => "nonlinear",
            Group::Reference => "reference",
        }
    }
}

/// One free coordinate: the parameters it moves, with their coefficients.
#[derive(Debug, Clone, PartialEq)]
pub struct Column {
    pub group: Group,
    pub entries: Vec<(usize, f64)>,
}

/// The pairs whose sums are observable: (S_axz, S_ayz), (S_axy, S_azy), (S_ayx, S_azx).
pub const SYMMETRIC_PAIRS: [(usize, usize); 3] = [(6, 8), (7, 10), (9, 11)];
/// The terms the triangular gauge sets to zero: S_axz, S_axy, S_ayx.
pub const TRIANGULAR_HELD: [usize; 3] = [6, 7, 9];

/// The linear map B from free coordinates to parameters: the accelerometer's (15 parameters,
/// [`Basis::new`]) or any other model's ([`Basis::from_columns`], the magnetometer's 13).
#[derive(Debug, Clone, PartialEq)]
pub struct Basis {
    /// Length of the parameter vector theta.
    params: usize,
    columns: Vec<Column>,
    /// Every (parameter, column, coefficient) of the columns in one flat list: the hot path's
    /// form of B.
    entries: Vec<(usize, usize, f64)>,
}

impl Basis {
    /// The basis for `gauge` with the parameters of `fixed` held at the preset.
    pub fn new(gauge: Gauge, fixed: &[bool; N_PARAMS]) -> Self {
        let unit = |group, i: usize| Column {
            group,
            entries: vec![(i, 1.0)],
        };
        let mut columns = Vec::new();
        let add_units = |columns: &mut Vec<Column>, group, range: std::ops::Range<usize>| {
            columns.extend(range.filter(|&i| !fixed[i]).map(|i| unit(group, i)));
        };
        add_units(&mut columns, Group::Scale, 0..3);
        add_units(&mut columns, Group::Bias, 3..6);
        match gauge {
            Gauge::Preset => {
                for (a, b) in SYMMETRIC_PAIRS {
                    if !fixed[a] && !fixed[b] {
                        columns.push(Column {
                            group: Group::Misalignment,
                            entries: vec![(a, 0.5), (b, 0.5)],
                        });
                    }
                }
            }
            Gauge::Triangular => {
                let free = (6..12).filter(|i| !TRIANGULAR_HELD.contains(i) && !fixed[*i]);
                columns.extend(free.map(|i| unit(Group::Misalignment, i)));
            }
            Gauge::Free => add_units(&mut columns, Group::Misalignment, 6..12),
        }
        add_units(&mut columns, Group::Nonlinear, 12..15);
        Basis::from_columns(N_PARAMS, columns)
    }

    /// The basis of a model with `params` parameters whose free coordinates are `columns`
    /// (every entry's index below `params`).
    pub fn from_columns(params: usize, columns: Vec<Column>) -> Self {
        debug_assert!(columns
            .iter()
            .flat_map(|c| &c.entries)
            .all(|&(i, _)| i < params));
        let entries = columns
            .iter()
            .enumerate()
            .flat_map(|(c, column)| column.entries.iter().map(move |&(i, coef)| (i, c, coef)))
            .collect();
        Basis {
            params,
            columns,
            entries,
        }
    }

    /// Length of the parameter vector theta.
    pub fn params(&self) -> usize {
        self.params
    }

    /// Every (parameter, column, coefficient) of B: the hot path's form, d e/d z_c being the
    /// sum of coefficient times d e/d theta_i over the entries of column c.
    pub fn entries(&self) -> &[(usize, usize, f64)] {
        &self.entries
    }

    /// The free coordinates, in order.
    pub fn columns(&self) -> &[Column] {
        &self.columns
    }

    /// Number of free coordinates p.
    pub fn len(&self) -> usize {
        self.columns.len()
    }

    pub fn is_empty(&self) -> bool {
        self.columns.is_empty()
    }

    /// theta = theta0 + B z, written into `theta` (all three of the basis's lengths).
    #[inline]
    pub fn apply(&self, theta0: &[f64], z: &[f64], theta: &mut [f64]) {
        theta.copy_from_slice(theta0);
        for &(i, c, coef) in &self.entries {
            theta[i] += coef * z[c];
        }
    }

    /// B as a dense row-major (parameters) x p matrix.
    pub fn dense(&self) -> Vec<f64> {
        let p = self.len();
        let mut b = vec![0.0; self.params * p];
        for (c, column) in self.columns.iter().enumerate() {
            for &(i, coef) in &column.entries {
                b[i * p + c] = coef;
            }
        }
        b
    }

    /// Indices of the columns of one group.
    pub fn group_columns(&self, group: Group) -> Vec<usize> {
        (0..self.len())
            .filter(|&c| self.columns[c].group == group)
            .collect()
    }
}

/// Parses parameter names into a mask of held parameters.
pub fn fixed_mask(names: &[String]) -> Result<[bool; N_PARAMS]> {
    let mut mask = [false; N_PARAMS];
    for name in names {
        let i = NAMES.iter().position(|n| n == name).ok_or_else(|| {
            Error::invalid(
                "fix",
                format!("{name:?}"),
                format!("parameter names among {NAMES:?}"),
            )
        })?;
        mask[i] = true;
    }
    Ok(mask)
}
