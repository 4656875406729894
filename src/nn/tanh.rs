//! `tanh` of f32 in straight-line code, so that a loop over a column vectorises, with the
//! results of glibc 2.36's `tanhf` bit for bit (the function the shipped models were trained
//! with): the same operations in the same order, each branch of its `expm1f` computed in
//! every lane and the lane's own one selected.
//!
//! tanh|x| = 1 - 2 / (expm1(2|x|) + 2) for |x| ≥ 1, -expm1(-2|x|) / (expm1(-2|x|) + 2) below;
//! expm1(u) reduces u = k·ln2 + r (Cody-Waite, ln2 in a high and a low part, r's rounding
//! error kept in c) and evaluates expm1(r) with a rational approximation in r²/2
//! (Q_1..Q_5), then scales by 2^k in the exponent bits.

const LN2_HI: f32 = f32::from_bits(0x3f31_7180);
const LN2_LO: f32 = f32::from_bits(0x3717_f7d1);
const INV_LN2: f32 = f32::from_bits(0x3fb8_aa3b);
const Q: [f32; 5] = [
    f32::from_bits(0xbd08_8889),
    f32::from_bits(0x3ad0_0d01),
    f32::from_bits(0xb8a6_70cd),
    f32::from_bits(0x3686_7e54),
    f32::from_bits(0xb457_edbb),
];

/// expm1(u) for u in (-2, 0] ∪ [2, 44], the arguments `tanh` passes (finite: see `tanh`).
#[inline(always)]
fn expm1_tanh_range(u: f32) -> f32 {
    let hu = u.to_bits() & 0x7fff_ffff;
    let half = if u < 0.0 { -0.5 } else { 0.5 };
    // k: 0 for |u| ≤ ln2/2, ±1 below 1.5·ln2, else round(u/ln2)
    // SAFETY: u is finite in [-2, 44] (tanh clamps it), so INV_LN2·u + half is in (-3, 64),
    // inside i32 and not NaN: to_int_unchecked's precondition holds
    debug_assert!((-2.0..=44.0).contains(&u));
    let k_far = unsafe { (INV_LN2 * u + half).to_int_unchecked::<i32>() };
    let k_one = if u < 0.0 { -1 } else { 1 };
    let k = if hu <= 0x3eb1_7218 {
        0
    } else if hu < 0x3f85_1592 {
        k_one
    } else {
        k_far
    };
    let t = k as f32;
    let hi = u - t * LN2_HI; // exact: t·ln2_hi has few bits
    let lo = t * LN2_LO;
    let x = hi - lo;
    let c = (hi - x) - lo;
    // expm1(x) on the primary range
    let hfx = 0.5 * x;
    let hxs = x * hfx;
    let r1 = 1.0 + hxs * (Q[0] + hxs * (Q[1] + hxs * (Q[2] + hxs * (Q[3] + hxs * Q[4]))));
    let t3 = 3.0 - r1 * hfx;
    let e0 = hxs * ((r1 - t3) / (6.0 - x * t3));
    let at_k0 = x - (x * e0 - hxs);
    let e = (x * (e0 - c) - c) - hxs;
    let at_km1 = 0.5 * (x - e) - 0.5;
    let scale = |y: f32| f32::from_bits(y.to_bits().wrapping_add((k << 23) as u32));
    let at_far = scale(1.0 - (e - x)) - 1.0;
    let at_mid = scale(f32::from_bits(0x3f80_0000 - (0x0100_0000u32.wrapping_shr(k as u32))) - (e - x));
    let at_high = scale((x - (e + f32::from_bits(((0x7f - k) << 23) as u32))) + 1.0);
    let r = if k == 0 {
        at_k0
    } else if k == -1 {
        at_km1
    } else if k <= -2 || k > 56 {
        at_far
    } else if k < 23 {
        at_mid
    } else {
        at_high
    };
    if hu < 0x3300_0000 { u } else { r }
}

/// The argument `tanh` passes to expm1 for |x| = `a` (`big`: |x| ≥ 1 or NaN), finite in
/// [-2, 44] for every input.
#[inline(always)]
fn expm1_arg(a: f32, big: bool) -> f32 {
    if big { (a + a).min(44.0) } else { -2.0 * a }
}

/// tanh(x), bit for bit glibc 2.36's `tanhf`.
#[inline(always)]
pub fn tanh(x: f32) -> f32 {
    let bits = x.to_bits();
    let ix = bits & 0x7fff_ffff;
    let a = f32::from_bits(ix);
    let big = ix >= 0x3f80_0000; // |x| ≥ 1
    // |x| ≥ 22, ±∞ and NaN take other branches below: their lanes compute expm1 at 44, so
    // that every lane's argument is finite and bounded (min answers 44 for NaN)
    let e = expm1_tanh_range(expm1_arg(a, big));
    let z = if big { 1.0 - 2.0 / (e + 2.0) } else { -e / (e + 2.0) };
    let z = if ix >= 0x41b0_0000 { 1.0 } else { z }; // |x| ≥ 22 (and ±∞)
    let signed = f32::from_bits(z.to_bits() | (bits & 0x8000_0000));
    if ix < 0x2400_0000 {
        x // |x| < 2^-55: tanh x = x
    } else if ix > 0x7f80_0000 {
        x + x // NaN
    } else {
        signed
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn same(a: f32, b: f32) -> bool {
        a.to_bits() == b.to_bits() || (a.is_nan() && b.is_nan())
    }

    /// Golden values of glibc 2.36's `tanhf` (Debian 12, x86-64): its thresholds, every step of
    /// expm1's k, random inputs; a third negative.
    #[test]
    fn tanh_is_glibc_236s_on_its_golden_values() {
        let golden = include_str!("tanh_glibc.txt");
        let mut n = 0;
        for line in golden.lines().filter(|l| !l.starts_with('#')) {
            let (x, y) = line.split_once(' ').expect("two fields");
            let x = f32::from_bits(u32::from_str_radix(x, 16).expect("hex"));
            let y = f32::from_bits(u32::from_str_radix(y, 16).expect("hex"));
            assert!(same(tanh(x), y), "tanh({x:e}) = {:e}, glibc {y:e}", tanh(x));
            n += 1;
        }
        assert!(n > 2000);
    }

    /// Within 2 ulp of tanh in f64 over a sweep of every 61st f32 below 22 (glibc's own bound).
    #[test]
    fn tanh_is_within_two_ulp() {
        let mut worst = 0i64;
        for b in (0..0x41b0_0000u32).step_by(61) {
            let x = f32::from_bits(b);
            let want = (x as f64).tanh() as f32;
            let ulp = (tanh(x).to_bits() as i64 - want.to_bits() as i64).abs();
            worst = worst.max(ulp);
            assert_eq!(tanh(-x), -tanh(x));
        }
        assert!(worst <= 2, "{worst} ulp");
        assert_eq!((tanh(f32::INFINITY), tanh(f32::NEG_INFINITY)), (1.0, -1.0));
        assert!(tanh(f32::NAN).is_nan());
    }

    /// NaN, ±∞ and huge inputs are defined (the debug assertion on expm1's argument holds, and
    /// the results are the limits): run in debug builds too, where that assertion is live.
    #[test]
    fn tanh_of_nan_infinities_and_huge_inputs() {
        for (x, want) in [(1e30, 1.0), (-1e30, -1.0), (f32::MAX, 1.0), (-f32::MAX, -1.0), (1.6e9, 1.0), (22.0, 1.0)] {
            assert_eq!(tanh(x), want, "tanh({x:e})");
        }
        assert_eq!((tanh(f32::INFINITY), tanh(f32::NEG_INFINITY)), (1.0, -1.0));
        assert!(tanh(f32::NAN).is_nan() && tanh(-f32::NAN).is_nan());
        assert!(tanh(f32::from_bits(0x7fc0_0001)).is_nan());
        for x in [f32::NAN, f32::INFINITY, f32::MAX, 1e30, 1.6e9, 44.0, 22.0, 1.0, 0.5, 0.0] {
            let a = x.abs();
            let u = expm1_arg(a, a.to_bits() >= 0x3f80_0000);
            assert!((-2.0..=44.0).contains(&u), "expm1's argument for {x:e}: {u:e}");
        }
    }

    /// Every f32 against the platform's `tanhf` (about a minute): run where the shipped models
    /// are trained, `cargo test --release tanh_every_f32 -- --ignored`.
    #[test]
    #[ignore]
    fn tanh_every_f32_is_the_platforms() {
        let bad = (0..=u32::MAX).map(f32::from_bits).filter(|&x| !same(tanh(x), x.tanh())).count();
        assert_eq!(bad, 0);
    }
}
