//! The gyroscope model omega = T_g K_g (raw - b_g) - G a (Tedaldi, Pretto, Menegatti, ICRA 2014,
//! Eq. 9-10; imu_tk's `CalibratedTriad`), with the optional g-sensitivity G of Kalibr and imucal.

/// Number of parameters of the full model (T_g: 6, K_g: 3, b_g: 3, G: 9).
pub const N_GYRO: usize = 21;

/// The Earth's rotation rate Omega (rad/s, WGS-84), which a good gyroscope sees at rest.
pub const EARTH_RATE: f64 = 7.292_115e-5;

/// Parameter names, in order: imu_tk's six misalignment terms (misYZ, misZY, misZX, misXZ,
/// misXY, misYX), the scale factors K_g, the biases b_g, then G row by row (G_ij: rate about
/// axis i per unit specific force along axis j).
pub const GYRO_NAMES: [&str; N_GYRO] = [
    "T_yz", "T_zy", "T_zx", "T_xz", "T_xy", "T_yx", "K_gx", "K_gy", "K_gz", "b_gx", "b_gy", "b_gz",
    "G_xx", "G_xy", "G_xz", "G_yx", "G_yy", "G_yz", "G_zx", "G_zy", "G_zz",
];

/// The unit of each parameter ("raw" is the gyroscope's output unit).
pub const GYRO_UNITS: [&str; N_GYRO] = [
    "",
    "",
    "",
    "",
    "",
    "",
    "(rad/s)/raw",
    "(rad/s)/raw",
    "(rad/s)/raw",
    "raw",
    "raw",
    "raw",
    "(rad/s)/(m/s^2)",
    "(rad/s)/(m/s^2)",
    "(rad/s)/(m/s^2)",
    "(rad/s)/(m/s^2)",
    "(rad/s)/(m/s^2)",
    "(rad/s)/(m/s^2)",
    "(rad/s)/(m/s^2)",
    "(rad/s)/(m/s^2)",
    "(rad/s)/(m/s^2)",
];

/// The models: 12 parameters (T_g, K_g, b_g) or 21 (and G).
pub const GYRO_MODELS: [usize; 2] = [12, 21];

/// Where each misalignment term sits in T_g (row, column) and with which sign: imu_tk's
/// T = [[1, -yz, zy], [xz, 1, -zx], [-xy, yx, 1]].
pub const T_CELLS: [(usize, usize, f64); 6] = [
    (0, 1, -1.0),
    (0, 2, 1.0),
    (1, 2, -1.0),
    (1, 0, 1.0),
    (2, 0, -1.0),
    (2, 1, 1.0),
];

/// First index of each block.
pub const K_AT: usize = 6;
pub const B_AT: usize = 9;
pub const G_AT: usize = 12;

/// T_g of the parameters, row-major.
pub fn misalignment(theta: &[f64; N_GYRO]) -> [[f64; 3]; 3] {
    let mut t = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    for (k, &(r, c, sign)) in T_CELLS.iter().enumerate() {
        t[r][c] = sign * theta[k];
    }
    t
}

/// M = T_g K_g, row-major: omega = M (raw - b_g) - G a.
pub fn scale_matrix(theta: &[f64; N_GYRO]) -> [[f64; 3]; 3] {
    let mut m = misalignment(theta);
    for row in &mut m {
        for (c, v) in row.iter_mut().enumerate() {
            *v *= theta[K_AT + c];
        }
    }
    m
}

/// u = raw - b of one sample.
#[inline]
pub fn unbiased(theta: &[f64; N_GYRO], raw: &[f64]) -> [f64; 3] {
    [
        raw[0] - theta[B_AT],
        raw[1] - theta[B_AT + 1],
        raw[2] - theta[B_AT + 2],
    ]
}

/// The calibrated rate of one sample: omega = M u - G a, with u = raw - b (rad/s).
#[inline]
pub fn rate(m: &[[f64; 3]; 3], theta: &[f64; N_GYRO], u: &[f64; 3], a: &[f64; 3]) -> [f64; 3] {
    let mut w = [0.0; 3];
    for i in 0..3 {
        let g = &theta[G_AT + 3 * i..G_AT + 3 * i + 3];
        w[i] = m[i][0] * u[0] + m[i][1] * u[1] + m[i][2] * u[2]
            - (g[0] * a[0] + g[1] * a[1] + g[2] * a[2]);
    }
    w
}

/// What a parameter's derivative of omega is proportional to, sample by sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Source {
    /// Component c of u = raw - b.
    Unbiased(usize),
    /// Component j of the specific force a.
    Force(usize),
    /// A constant.
    One,
}

/// d omega / d theta_k = `direction` times the sample's `source`: exact, since omega is linear in
/// each parameter separately.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sensitivity {
    pub source: Source,
    pub direction: [f64; 3],
}

impl Sensitivity {
    /// Of parameter k at theta.
    pub fn of(k: usize, theta: &[f64; N_GYRO]) -> Sensitivity {
        let mut direction = [0.0; 3];
        let source = match k {
            0..=5 => {
                let (r, c, sign) = T_CELLS[k];
                direction[r] = sign * theta[K_AT + c];
                Source::Unbiased(c)
            }
            6..=8 => {
                let t = misalignment(theta);
                for (i, d) in direction.iter_mut().enumerate() {
                    *d = t[i][k - K_AT];
                }
                Source::Unbiased(k - K_AT)
            }
            9..=11 => {
                let m = scale_matrix(theta);
                for (i, d) in direction.iter_mut().enumerate() {
                    *d = -m[i][k - B_AT];
                }
                Source::One
            }
            _ => {
                direction[(k - G_AT) / 3] = -1.0;
                Source::Force((k - G_AT) % 3)
            }
        };
        Sensitivity { source, direction }
    }

    /// d omega / d theta_k at a sample with u = raw - b and specific force a.
    #[inline]
    pub fn at(&self, u: &[f64; 3], a: &[f64; 3]) -> [f64; 3] {
        let s = match self.source {
            Source::Unbiased(c) => u[c],
            Source::Force(j) => a[j],
            Source::One => 1.0,
        };
        [
            self.direction[0] * s,
            self.direction[1] * s,
            self.direction[2] * s,
        ]
    }
}
