//! The machine's arithmetic rates, the yardstick of the cost's speed: peak scalar and packed
//! SSE2 mul+add throughput, the dependent-add latency, sqrt and div throughput, and (where the
//! processor has it) the AVX2 peaks that `model::cost` runs at. Register-only asm on x86_64, so
//! the compiler cannot fold or merge the chains; portable stand-ins elsewhere.

use std::hint::black_box;

/// 6 independent `mulsd` chains and 6 independent `addsd` chains: 12 flops per loop trip, enough
/// chains to cover a 3-4 cycle latency on 2 multiply and 2 add pipes.
#[cfg(target_arch = "x86_64")]
pub fn peak_mul_add(iters: u64) -> f64 {
    use std::arch::asm;
    let (m, c) = (black_box(1.0 - 1e-12), black_box(1e-9));
    let (mut m0, mut m1, mut m2, mut m3, mut m4, mut m5) = (1.0f64, 1.1, 1.2, 1.3, 1.4, 1.5);
    let (mut a0, mut a1, mut a2, mut a3, mut a4, mut a5) = (1.0f64, 1.1, 1.2, 1.3, 1.4, 1.5);
    // SAFETY: register-only arithmetic, no memory or stack access.
    unsafe {
        asm!(
            "2:",
            "mulsd {m0}, {m}",
            "addsd {a0}, {c}",
            "mulsd {m1}, {m}",
            "addsd {a1}, {c}",
            "mulsd {m2}, {m}",
            "addsd {a2}, {c}",
            "mulsd {m3}, {m}",
            "addsd {a3}, {c}",
            "mulsd {m4}, {m}",
            "addsd {a4}, {c}",
            "mulsd {m5}, {m}",
            "addsd {a5}, {c}",
            "dec {n}",
            "jnz 2b",
            n = inout(reg) iters => _,
            m = in(xmm_reg) m,
            c = in(xmm_reg) c,
            m0 = inout(xmm_reg) m0, m1 = inout(xmm_reg) m1, m2 = inout(xmm_reg) m2,
            m3 = inout(xmm_reg) m3, m4 = inout(xmm_reg) m4, m5 = inout(xmm_reg) m5,
            a0 = inout(xmm_reg) a0, a1 = inout(xmm_reg) a1, a2 = inout(xmm_reg) a2,
            a3 = inout(xmm_reg) a3, a4 = inout(xmm_reg) a4, a5 = inout(xmm_reg) a5,
            options(nomem, nostack),
        );
    }
    m0 + m1 + m2 + m3 + m4 + m5 + a0 + a1 + a2 + a3 + a4 + a5
}

/// The same with packed SSE2 `mulpd`/`addpd` (2 flops each): what the compiler gets where it
/// pairs the x and y components of nalgebra's 3-vectors (it does, in places).
#[cfg(target_arch = "x86_64")]
pub fn peak_packed(iters: u64) -> f64 {
    use std::arch::asm;
    let (mut m0, mut m1, mut m2, mut m3, mut m4, mut m5) = (1.0f64, 1.1, 1.2, 1.3, 1.4, 1.5);
    let (mut a0, mut a1, mut a2, mut a3, mut a4, mut a5) = (1.0f64, 1.1, 1.2, 1.3, 1.4, 1.5);
    let (m, c) = (black_box(1.0 - 1e-12), black_box(1e-9));
    // SAFETY: register-only arithmetic, no memory or stack access.
    unsafe {
        asm!(
            "unpcklpd {m}, {m}",
            "unpcklpd {c}, {c}",
            "2:",
            "mulpd {m0}, {m}",
            "addpd {a0}, {c}",
            "mulpd {m1}, {m}",
            "addpd {a1}, {c}",
            "mulpd {m2}, {m}",
            "addpd {a2}, {c}",
            "mulpd {m3}, {m}",
            "addpd {a3}, {c}",
            "mulpd {m4}, {m}",
            "addpd {a4}, {c}",
            "mulpd {m5}, {m}",
            "addpd {a5}, {c}",
            "dec {n}",
            "jnz 2b",
            n = inout(reg) iters => _,
            m = inout(xmm_reg) m => _,
            c = inout(xmm_reg) c => _,
            m0 = inout(xmm_reg) m0, m1 = inout(xmm_reg) m1, m2 = inout(xmm_reg) m2,
            m3 = inout(xmm_reg) m3, m4 = inout(xmm_reg) m4, m5 = inout(xmm_reg) m5,
            a0 = inout(xmm_reg) a0, a1 = inout(xmm_reg) a1, a2 = inout(xmm_reg) a2,
            a3 = inout(xmm_reg) a3, a4 = inout(xmm_reg) a4, a5 = inout(xmm_reg) a5,
            options(nomem, nostack),
        );
    }
    m0 + m1 + m2 + m3 + m4 + m5 + a0 + a1 + a2 + a3 + a4 + a5
}

/// The AVX2 peaks, what `model::cost` runs on such a processor: 6 `vmulpd` and 6 `vaddpd`
/// chains of 4 lanes (48 flops per trip), and 8 `vsqrtpd` chains (32 square roots per trip).
/// Intrinsics rather than asm: the compiler cannot merge the chains (no reassociation of
/// floating point) and keeps them in registers.
#[cfg(target_arch = "x86_64")]
pub mod avx2 {
    use std::arch::x86_64::*;
    use std::hint::black_box;

    fn lanes_sum(v: &[__m256d]) -> f64 {
        let mut out = [0.0; 4];
        let mut total = 0.0;
        for x in v {
            // SAFETY: `out` holds four f64.
            unsafe { _mm256_storeu_pd(out.as_mut_ptr(), *x) };
            total += out.iter().sum::<f64>();
        }
        total
    }

    /// # Safety
    /// The processor must support AVX2.
    #[target_feature(enable = "avx2")]
    pub unsafe fn peak_mul_add(iters: u64) -> f64 {
        let m = _mm256_set1_pd(black_box(1.0 - 1e-12));
        let c = _mm256_set1_pd(black_box(1e-9));
        let mut x = [_mm256_set1_pd(1.0); 6];
        let mut y = [_mm256_set1_pd(1.0); 6];
        for _ in 0..iters {
            for k in 0..6 {
                x[k] = _mm256_mul_pd(x[k], m);
                y[k] = _mm256_add_pd(y[k], c);
            }
        }
        lanes_sum(&x) + lanes_sum(&y)
    }

    /// # Safety
    /// The processor must support AVX2.
    #[target_feature(enable = "avx2")]
    pub unsafe fn peak_sqrt(iters: u64) -> f64 {
        let mut x: [__m256d; 8] = std::array::from_fn(|k| _mm256_set1_pd(2.0 + k as f64));
        for _ in 0..iters {
            for v in &mut x {
                *v = _mm256_sqrt_pd(*v);
            }
        }
        lanes_sum(&x)
    }
}

/// One dependent `addsd` chain: the add latency.
#[cfg(target_arch = "x86_64")]
pub fn dependent_add(iters: u64) -> f64 {
    use std::arch::asm;
    let c = black_box(1e-9);
    let mut a = 1.0f64;
    // SAFETY: register-only arithmetic.
    unsafe {
        asm!(
            "2:",
            "addsd {a}, {c}",
            "dec {n}",
            "jnz 2b",
            n = inout(reg) iters => _,
            c = in(xmm_reg) c,
            a = inout(xmm_reg) a,
            options(nomem, nostack),
        );
    }
    a
}

/// 8 independent `sqrtsd` chains (8 square roots per trip).
#[cfg(target_arch = "x86_64")]
pub fn peak_sqrt(iters: u64) -> f64 {
    use std::arch::asm;
    let (mut x0, mut x1, mut x2, mut x3) = (2.0f64, 3.0, 4.0, 5.0);
    let (mut x4, mut x5, mut x6, mut x7) = (6.0f64, 7.0, 8.0, 9.0);
    // SAFETY: register-only arithmetic.
    unsafe {
        asm!(
            "2:",
            "sqrtsd {x0}, {x0}",
            "sqrtsd {x1}, {x1}",
            "sqrtsd {x2}, {x2}",
            "sqrtsd {x3}, {x3}",
            "sqrtsd {x4}, {x4}",
            "sqrtsd {x5}, {x5}",
            "sqrtsd {x6}, {x6}",
            "sqrtsd {x7}, {x7}",
            "dec {n}",
            "jnz 2b",
            n = inout(reg) iters => _,
            x0 = inout(xmm_reg) x0, x1 = inout(xmm_reg) x1, x2 = inout(xmm_reg) x2,
            x3 = inout(xmm_reg) x3, x4 = inout(xmm_reg) x4, x5 = inout(xmm_reg) x5,
            x6 = inout(xmm_reg) x6, x7 = inout(xmm_reg) x7,
            options(nomem, nostack),
        );
    }
    x0 + x1 + x2 + x3 + x4 + x5 + x6 + x7
}

/// 8 independent `divsd` chains (8 divisions per trip).
#[cfg(target_arch = "x86_64")]
pub fn peak_div(iters: u64) -> f64 {
    use std::arch::asm;
    let d = black_box(1.0 + 1e-12);
    let (mut x0, mut x1, mut x2, mut x3) = (2.0f64, 3.0, 4.0, 5.0);
    let (mut x4, mut x5, mut x6, mut x7) = (6.0f64, 7.0, 8.0, 9.0);
    // SAFETY: register-only arithmetic.
    unsafe {
        asm!(
            "2:",
            "divsd {x0}, {d}",
            "divsd {x1}, {d}",
            "divsd {x2}, {d}",
            "divsd {x3}, {d}",
            "divsd {x4}, {d}",
            "divsd {x5}, {d}",
            "divsd {x6}, {d}",
            "divsd {x7}, {d}",
            "dec {n}",
            "jnz 2b",
            n = inout(reg) iters => _,
            d = in(xmm_reg) d,
            x0 = inout(xmm_reg) x0, x1 = inout(xmm_reg) x1, x2 = inout(xmm_reg) x2,
            x3 = inout(xmm_reg) x3, x4 = inout(xmm_reg) x4, x5 = inout(xmm_reg) x5,
            x6 = inout(xmm_reg) x6, x7 = inout(xmm_reg) x7,
            options(nomem, nostack),
        );
    }
    x0 + x1 + x2 + x3 + x4 + x5 + x6 + x7
}

// Portable stand-ins (the compiler may vectorise them: they are an upper bound of the time).
#[cfg(not(target_arch = "x86_64"))]
pub fn peak_mul_add(iters: u64) -> f64 {
    let (m, c) = (black_box(1.0 - 1e-12), black_box(1e-9));
    let mut x = [1.0f64, 1.1, 1.2, 1.3, 1.4, 1.5];
    let mut y = x;
    for _ in 0..iters {
        for k in 0..6 {
            x[k] *= m;
            y[k] += c;
        }
        x = black_box(x);
    }
    x.iter().chain(&y).sum()
}
#[cfg(not(target_arch = "x86_64"))]
pub fn peak_packed(iters: u64) -> f64 {
    peak_mul_add(iters)
}
#[cfg(not(target_arch = "x86_64"))]
pub fn dependent_add(iters: u64) -> f64 {
    let c = black_box(1e-9);
    let mut a = 1.0;
    for _ in 0..iters {
        a = black_box(a + c);
    }
    a
}
#[cfg(not(target_arch = "x86_64"))]
pub fn peak_sqrt(iters: u64) -> f64 {
    let mut x = [2.0f64, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0];
    for _ in 0..iters {
        x.iter_mut().for_each(|v| *v = v.sqrt());
        x = black_box(x);
    }
    x.iter().sum()
}
#[cfg(not(target_arch = "x86_64"))]
pub fn peak_div(iters: u64) -> f64 {
    let d = black_box(1.0 + 1e-12);
    let mut x = [2.0f64, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0];
    for _ in 0..iters {
        x.iter_mut().for_each(|v| *v /= d);
        x = black_box(x);
    }
    x.iter().sum()
}
