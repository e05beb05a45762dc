//! Four f64 lanes: the few operations the lane inverse ([`super::sensor`]) is written in,
//! once for any processor ([`Portable`]) and once in AVX2 registers ([`Avx2`]). Every operation
//! is one IEEE-754 operation per lane (no fused multiply-add), so both give the scalar code's
//! bits. A value is made only from an [`Lanes4::Isa`] token, which for [`Avx2`] only
//! [`Avx2Isa::detect`] gives, on a processor that has AVX2: safe code cannot run an AVX2
//! instruction where there is none.

/// Four f64 values and the lane-wise operations on them.
pub(crate) trait Lanes4: Copy {
    /// Proof that the processor runs this type's instructions: what every constructor takes.
    type Isa: Copy;
    /// Four lane-wise booleans.
    type Mask: Copy;

    fn splat(isa: Self::Isa, value: f64) -> Self;
    fn load(isa: Self::Isa, values: [f64; 4]) -> Self;
    fn to_array(self) -> [f64; 4];
    /// Four raw rows (x, y, z, x, y, z, ...: twelve values) as their x, y and z lanes.
    fn load_rows(isa: Self::Isa, raw: &[f64]) -> [Self; 3];

    fn add(self, other: Self) -> Self;
    fn sub(self, other: Self) -> Self;
    fn mul(self, other: Self) -> Self;
    fn sqrt(self) -> Self;
    fn abs(self) -> Self;
    /// (l0 + l2) + (l1 + l3).
    fn sum(self) -> f64;

    /// Every lane true.
    fn all_lanes(isa: Self::Isa) -> Self::Mask;
    fn le(self, other: Self) -> Self::Mask;
    fn eq(self, other: Self) -> Self::Mask;
    /// Lanes below +inf and not NaN (for values known >= 0: finite).
    fn below_infinity(self) -> Self::Mask;
    fn and(a: Self::Mask, b: Self::Mask) -> Self::Mask;
    fn or(a: Self::Mask, b: Self::Mask) -> Self::Mask;
    /// a and not b.
    fn except(a: Self::Mask, b: Self::Mask) -> Self::Mask;
    /// `a` where `mask`, else `b`.
    fn select(mask: Self::Mask, a: Self, b: Self) -> Self;
    fn all(mask: Self::Mask) -> bool;
    fn none(mask: Self::Mask) -> bool;
    fn mask_array(mask: Self::Mask) -> [bool; 4];
}

/// Plain arrays, for any processor; the compiler vectorises what it can.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Portable([f64; 4]);

impl Portable {
    #[inline(always)]
    fn map2(self, other: Self, f: impl Fn(f64, f64) -> f64) -> Self {
        let (a, b) = (self.0, other.0);
        Portable([f(a[0], b[0]), f(a[1], b[1]), f(a[2], b[2]), f(a[3], b[3])])
    }

    #[inline(always)]
    fn test(self, other: Self, f: impl Fn(f64, f64) -> bool) -> [bool; 4] {
        let (a, b) = (self.0, other.0);
        [f(a[0], b[0]), f(a[1], b[1]), f(a[2], b[2]), f(a[3], b[3])]
    }
}

impl Lanes4 for Portable {
    type Isa = ();
    type Mask = [bool; 4];

    #[inline(always)]
    fn splat(_: (), value: f64) -> Self {
        Portable([value; 4])
    }
    #[inline(always)]
    fn load(_: (), values: [f64; 4]) -> Self {
        Portable(values)
    }
    #[inline(always)]
    fn to_array(self) -> [f64; 4] {
        self.0
    }
    #[inline(always)]
    fn load_rows(_: (), raw: &[f64]) -> [Self; 3] {
        let raw = &raw[..12];
        let lanes = |c: usize| Portable([raw[c], raw[3 + c], raw[6 + c], raw[9 + c]]);
        [lanes(0), lanes(1), lanes(2)]
    }
    #[inline(always)]
    fn add(self, other: Self) -> Self {
        self.map2(other, |a, b| a + b)
    }
    #[inline(always)]
    fn sub(self, other: Self) -> Self {
        self.map2(other, |a, b| a - b)
    }
    #[inline(always)]
    fn mul(self, other: Self) -> Self {
        self.map2(other, |a, b| a * b)
    }
    #[inline(always)]
    fn sqrt(self) -> Self {
        let a = self.0;
        Portable([a[0].sqrt(), a[1].sqrt(), a[2].sqrt(), a[3].sqrt()])
    }
    #[inline(always)]
    fn abs(self) -> Self {
        let a = self.0;
        Portable([a[0].abs(), a[1].abs(), a[2].abs(), a[3].abs()])
    }
    #[inline(always)]
    fn sum(self) -> f64 {
        let a = self.0;
        (a[0] + a[2]) + (a[1] + a[3])
    }
    #[inline(always)]
    fn all_lanes(_: ()) -> [bool; 4] {
        [true; 4]
    }
    #[inline(always)]
    fn le(self, other: Self) -> [bool; 4] {
        self.test(other, |a, b| a <= b)
    }
    #[inline(always)]
    fn eq(self, other: Self) -> [bool; 4] {
        self.test(other, |a, b| a == b)
    }
    #[inline(always)]
    fn below_infinity(self) -> [bool; 4] {
        self.0.map(|v| v < f64::INFINITY)
    }
    #[inline(always)]
    fn and(a: [bool; 4], b: [bool; 4]) -> [bool; 4] {
        [a[0] & b[0], a[1] & b[1], a[2] & b[2], a[3] & b[3]]
    }
    #[inline(always)]
    fn or(a: [bool; 4], b: [bool; 4]) -> [bool; 4] {
        [a[0] | b[0], a[1] | b[1], a[2] | b[2], a[3] | b[3]]
    }
    #[inline(always)]
    fn except(a: [bool; 4], b: [bool; 4]) -> [bool; 4] {
        [a[0] & !b[0], a[1] & !b[1], a[2] & !b[2], a[3] & !b[3]]
    }
    #[inline(always)]
    fn select(mask: [bool; 4], a: Self, b: Self) -> Self {
        let pick = |l: usize| if mask[l] { a.0[l] } else { b.0[l] };
        Portable([pick(0), pick(1), pick(2), pick(3)])
    }
    #[inline(always)]
    fn all(mask: [bool; 4]) -> bool {
        mask[0] & mask[1] & mask[2] & mask[3]
    }
    #[inline(always)]
    fn none(mask: [bool; 4]) -> bool {
        !(mask[0] | mask[1] | mask[2] | mask[3])
    }
    #[inline(always)]
    fn mask_array(mask: [bool; 4]) -> [bool; 4] {
        mask
    }
}

#[cfg(target_arch = "x86_64")]
pub(crate) use avx2::{Avx2, Avx2Isa};

#[cfg(target_arch = "x86_64")]
mod avx2 {
    use super::Lanes4;
    use std::arch::x86_64::*;

    /// The processor runs AVX2: the only way to make an [`Avx2`] value.
    #[derive(Clone, Copy, Debug)]
    pub(crate) struct Avx2Isa(());

    impl Avx2Isa {
        #[inline]
        pub(crate) fn detect() -> Option<Self> {
            is_x86_feature_detected!("avx2").then_some(Avx2Isa(()))
        }
    }

    /// One AVX2 register, its operations the AVX2 instructions themselves (fast where they are
    /// compiled with AVX2 enabled, as in `cost_avx2`, and correct anywhere).
    #[derive(Clone, Copy, Debug)]
    pub(crate) struct Avx2(__m256d);

    /// Four lane-wise booleans in an AVX2 register (all bits set or clear per lane).
    #[derive(Clone, Copy, Debug)]
    pub(crate) struct Avx2Mask(__m256d);

    // SAFETY (every block below): AVX2 instructions run only on values made from an `Avx2Isa`,
    // which exists only on a processor that has AVX2 (the fields are private to this module);
    // the loads read within slices whose length was checked.
    impl Lanes4 for Avx2 {
        type Isa = Avx2Isa;
        type Mask = Avx2Mask;

        #[inline(always)]
        fn splat(_: Avx2Isa, value: f64) -> Self {
            Avx2(unsafe { _mm256_set1_pd(value) })
        }
        #[inline(always)]
        fn load(_: Avx2Isa, values: [f64; 4]) -> Self {
            Avx2(unsafe { _mm256_loadu_pd(values.as_ptr()) })
        }
        #[inline(always)]
        fn to_array(self) -> [f64; 4] {
            let mut out = [0.0; 4];
            unsafe { _mm256_storeu_pd(out.as_mut_ptr(), self.0) };
            out
        }
        #[inline(always)]
        fn load_rows(_: Avx2Isa, raw: &[f64]) -> [Self; 3] {
            let raw = &raw[..12];
            unsafe {
                // Halves: r0 = x0 y0 | z0 x1, r1 = y1 z1 | x2 y2, r2 = z2 x3 | y3 z3.
                let r0 = _mm256_loadu_pd(raw.as_ptr());
                let r1 = _mm256_loadu_pd(raw.as_ptr().add(4));
                let r2 = _mm256_loadu_pd(raw.as_ptr().add(8));
                let outer = _mm256_permute2f128_pd::<0x30>(r0, r2); // x0 y0 | y3 z3
                let inner = _mm256_permute2f128_pd::<0x21>(r0, r2); // z0 x1 | z2 x3
                let x = _mm256_blend_pd::<0b0100>(_mm256_blend_pd::<0b1010>(outer, inner), r1);
                let y = _mm256_blend_pd::<0b1100>(
                    _mm256_shuffle_pd::<0b0001>(outer, r1), // y0 y1 | . .
                    _mm256_shuffle_pd::<0b0100>(r1, outer), // . . | y2 y3
                );
                let z = _mm256_blend_pd::<0b1000>(_mm256_blend_pd::<0b0010>(inner, r1), outer);
                [Avx2(x), Avx2(y), Avx2(z)]
            }
        }
        #[inline(always)]
        fn add(self, other: Self) -> Self {
            Avx2(unsafe { _mm256_add_pd(self.0, other.0) })
        }
        #[inline(always)]
        fn sub(self, other: Self) -> Self {
            Avx2(unsafe { _mm256_sub_pd(self.0, other.0) })
        }
        #[inline(always)]
        fn mul(self, other: Self) -> Self {
            Avx2(unsafe { _mm256_mul_pd(self.0, other.0) })
        }
        #[inline(always)]
        fn sqrt(self) -> Self {
            Avx2(unsafe { _mm256_sqrt_pd(self.0) })
        }
        #[inline(always)]
        fn abs(self) -> Self {
            Avx2(unsafe { _mm256_andnot_pd(_mm256_set1_pd(-0.0), self.0) })
        }
        #[inline(always)]
        fn sum(self) -> f64 {
            unsafe {
                // (l0 + l2, l1 + l3), then their sum.
                let halves = _mm_add_pd(
                    _mm256_castpd256_pd128(self.0),
                    _mm256_extractf128_pd::<1>(self.0),
                );
                _mm_cvtsd_f64(_mm_add_sd(halves, _mm_unpackhi_pd(halves, halves)))
            }
        }
        #[inline(always)]
        fn all_lanes(_: Avx2Isa) -> Avx2Mask {
            Avx2Mask(unsafe { _mm256_castsi256_pd(_mm256_set1_epi64x(-1)) })
        }
        #[inline(always)]
        fn le(self, other: Self) -> Avx2Mask {
            Avx2Mask(unsafe { _mm256_cmp_pd::<_CMP_LE_OQ>(self.0, other.0) })
        }
        #[inline(always)]
        fn eq(self, other: Self) -> Avx2Mask {
            Avx2Mask(unsafe { _mm256_cmp_pd::<_CMP_EQ_OQ>(self.0, other.0) })
        }
        #[inline(always)]
        fn below_infinity(self) -> Avx2Mask {
            Avx2Mask(unsafe { _mm256_cmp_pd::<_CMP_LT_OQ>(self.0, _mm256_set1_pd(f64::INFINITY)) })
        }
        #[inline(always)]
        fn and(a: Avx2Mask, b: Avx2Mask) -> Avx2Mask {
            Avx2Mask(unsafe { _mm256_and_pd(a.0, b.0) })
        }
        #[inline(always)]
        fn or(a: Avx2Mask, b: Avx2Mask) -> Avx2Mask {
            Avx2Mask(unsafe { _mm256_or_pd(a.0, b.0) })
        }
        #[inline(always)]
        fn except(a: Avx2Mask, b: Avx2Mask) -> Avx2Mask {
            Avx2Mask(unsafe { _mm256_andnot_pd(b.0, a.0) })
        }
        #[inline(always)]
        fn select(mask: Avx2Mask, a: Self, b: Self) -> Self {
            Avx2(unsafe { _mm256_blendv_pd(b.0, a.0, mask.0) })
        }
        #[inline(always)]
        fn none(mask: Avx2Mask) -> bool {
            unsafe { _mm256_movemask_pd(mask.0) == 0 }
        }
        #[inline(always)]
        fn all(mask: Avx2Mask) -> bool {
            unsafe { _mm256_movemask_pd(mask.0) == 0b1111 }
        }
        #[inline(always)]
        fn mask_array(mask: Avx2Mask) -> [bool; 4] {
            let bits = unsafe { _mm256_movemask_pd(mask.0) };
            [bits & 1 != 0, bits & 2 != 0, bits & 4 != 0, bits & 8 != 0]
        }
    }
}

#[cfg(all(test, target_arch = "x86_64"))]
mod tests {
    use super::*;
    use crate::optim::Rng;
    use rand::{RngExt, SeedableRng};

    /// The same bits, NaN matching any NaN.
    fn same(a: [f64; 4], b: [f64; 4]) -> bool {
        a.iter()
            .zip(&b)
            .all(|(x, y)| x.to_bits() == y.to_bits() || (x.is_nan() && y.is_nan()))
    }

    #[test]
    fn avx2_and_portable_lanes_agree_on_every_operation() {
        let Some(isa) = Avx2Isa::detect() else {
            eprintln!("no AVX2 on this processor: nothing to compare");
            return;
        };
        let specials = [
            0.0,
            -0.0,
            f64::NAN,
            f64::INFINITY,
            f64::NEG_INFINITY,
            1.0,
            -1.0,
            2f64.powi(53),
            1e-320,
            f64::MAX,
        ];
        let mut rng = Rng::seed_from_u64(99);
        let pick = |rng: &mut Rng| match rng.random_range(0..2) {
            0 => specials[rng.random_range(0..specials.len())],
            _ => rng.random_range(-10.0..10.0),
        };
        for _ in 0..20_000 {
            let raw: [f64; 12] = std::array::from_fn(|_| pick(&mut rng));
            let rows = Avx2::load_rows(isa, &raw).map(Avx2::to_array);
            assert!((0..3).all(|c| same(rows[c], Portable::load_rows((), &raw)[c].0)));
            let values: [[f64; 4]; 3] =
                std::array::from_fn(|_| std::array::from_fn(|_| pick(&mut rng)));
            let a = values.map(|v| Avx2::load(isa, v));
            let p = values.map(|v| Portable::load((), v));
            let (ax, ay, pz) = (a[0], a[1], p[2]);
            let (px, py) = (p[0], p[1]);
            for (x, y) in [
                (ax.add(ay), px.add(py)),
                (ax.sub(ay), px.sub(py)),
                (ax.mul(ay), px.mul(py)),
                (ax.sqrt(), px.sqrt()),
                (ax.abs(), px.abs()),
            ] {
                assert!(same(x.to_array(), y.0), "{values:?}");
            }
            assert!(same([ax.sum(); 4], [px.sum(); 4]), "{values:?}");
            let masks = [
                (ax.le(ay), px.le(py)),
                (ax.eq(ay), px.eq(py)),
                (a[2].le(ax), pz.le(px)),
                (ax.below_infinity(), px.below_infinity()),
                (Avx2::all_lanes(isa), Portable::all_lanes(())),
            ];
            for &(m, n) in &masks {
                assert_eq!(Avx2::mask_array(m), n, "{values:?}");
                assert_eq!(
                    (Avx2::all(m), Avx2::none(m)),
                    (Portable::all(n), Portable::none(n))
                );
                for &(k, o) in &masks {
                    assert_eq!(Avx2::mask_array(Avx2::and(m, k)), Portable::and(n, o));
                    assert_eq!(Avx2::mask_array(Avx2::or(m, k)), Portable::or(n, o));
                    assert_eq!(Avx2::mask_array(Avx2::except(m, k)), Portable::except(n, o));
                    let chosen = Avx2::select(m, ax, a[2]).to_array();
                    assert!(same(chosen, Portable::select(n, px, pz).0));
                }
            }
        }
    }
}
