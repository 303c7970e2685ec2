//! The few operations where Python and NumPy do not compute what the obvious Rust does.
//!
//! - `x ** 2` on a Python float or a NumPy float64 calls the C library's `pow(x, 2.0)`, which
//!   differs from `x * x` in the last bit for about 1 argument in 1,300 (151 of 200,000 random
//!   arguments on this machine). LLVM rewrites a literal `pow(x, 2.0)` into `x * x`, so the
//!   exponent is hidden from it with `black_box`.
//! - `x ** 2` on a NumPy float32 scalar calls `powf(x, 2.0f)` ([`square_f32`]).
//! - `a % b` on floats is Python's remainder: C's `fmod`, moved into the divisor's sign.
//! - `np.cos` and `np.sin` of a float32 run NumPy's own vectorised float32 algorithm on
//!   machines with FMA (Cody-Waite reduction by pi/2, then minimax polynomials, all fused
//!   multiply-adds; documented maximum error 1.49 ulp), not the C library's `cosf`: on 200,000
//!   arguments in (-0.1, 0.1) it differed from `cosf`/`sinf` 1,062 times and from the rounded
//!   double result 203 times. [`numpy_cos_f32`] and [`numpy_sin_f32`] compute it the same way.

unsafe extern "C" {
    fn pow(x: f64, y: f64) -> f64;
    fn powf(x: f32, y: f32) -> f32;
}

/// Python's `x ** 2` for a float: the C library's `pow(x, 2.0)`.
#[inline]
pub fn square(x: f64) -> f64 {
    // SAFETY: `pow` from the platform's C math library is a pure function of two doubles.
    unsafe { pow(x, std::hint::black_box(2.0)) }
}

/// NumPy's `x ** 2` for a float32 scalar: the C library's `powf(x, 2.0f)`, which differs from
/// `x * x` in the last bit for about 1 argument in 1,000 (20 of 20,000 in (-2, 2) on this
/// machine).
#[inline]
pub fn square_f32(x: f32) -> f32 {
    // SAFETY: `powf` from the platform's C math library is a pure function of two floats.
    unsafe { powf(x, std::hint::black_box(2.0)) }
}

/// Python's `min(max(x, lo), hi)` (Gymnasium's `bound`), which is also NumPy's `np.clip` of a
/// scalar: a NaN stays NaN, where Rust's `f64::max` and `min` would drop it.
#[inline]
pub fn clip(x: f64, lo: f64, hi: f64) -> f64 {
    let lower = if lo > x { lo } else { x };
    if hi < lower { hi } else { lower }
}

/// Python's (and NumPy's) float `a % b`: the remainder with the sign of `b`.
#[inline]
pub fn remainder(a: f64, b: f64) -> f64 {
    let m = a % b;
    if m != 0.0 {
        if (b < 0.0) != (m < 0.0) { m + b } else { m }
    } else {
        0.0f64.copysign(b)
    }
}

const TWO_OVER_PI: f32 = f32::from_bits(0x3f22f983); // 0x1.45f306p-1
const PIO2_HIGH: f32 = f32::from_bits(0xbfc90fd8); // -0x1.921fb0p+0
const PIO2_MED: f32 = f32::from_bits(0xb4a8885a); // -0x1.5110b4p-22
const PIO2_LOW: f32 = f32::from_bits(0xa7c234c4); // -0x1.846988p-48
const RINT_MAGIC: f32 = f32::from_bits(0x4b400000); // 0x1.8p+23
const COS_POLY: [f32; 5] = [
    f32::from_bits(0x37cc730b), // x^8: 0x1.98e616p-16
    f32::from_bits(0xbab6036e), // x^6: -0x1.6c06dcp-10
    f32::from_bits(0x3d2aaa9e), // x^4: 0x1.55553cp-5
    f32::from_bits(0xbf000000), // x^2: -0.5
    1.0,
];
const SIN_POLY: [f32; 4] = [
    f32::from_bits(0x363e9dde), // x^9: 0x1.7d3bbcp-19
    f32::from_bits(0xb95035dd), // x^7: -0x1.a06bbap-13
    f32::from_bits(0x3c0888cd), // x^5: 0x1.11119ap-7
    f32::from_bits(0xbe2aaaab), // x^3: -0x1.555556p-3
];
/// Beyond these magnitudes NumPy calls the C library instead (NumPy's literals).
#[allow(clippy::excessive_precision)]
const MAX_SIN: f32 = 117435.992;
#[allow(clippy::excessive_precision)]
const MAX_COS: f32 = 71476.0625;

/// NumPy's float32 sine or cosine (`cosine` picks which) for one value.
fn numpy_sincos_f32(x: f32, cosine: bool) -> f32 {
    if x.is_nan() {
        return f32::NAN;
    }
    if x.abs() > if cosine { MAX_COS } else { MAX_SIN } {
        return if cosine { x.cos() } else { x.sin() };
    }
    let quadrant = (x * TWO_OVER_PI + RINT_MAGIC) - RINT_MAGIC;
    let mut r = quadrant.mul_add(PIO2_HIGH, x);
    r = quadrant.mul_add(PIO2_MED, r);
    r = quadrant.mul_add(PIO2_LOW, r);
    let r2 = r * r;
    let cos = COS_POLY[1..]
        .iter()
        .fold(COS_POLY[0], |acc, &c| acc.mul_add(r2, c));
    let sin = SIN_POLY[1..]
        .iter()
        .fold(SIN_POLY[0], |acc, &c| acc.mul_add(r2, c))
        .mul_add(r2, 0.0)
        .mul_add(r, r);
    let k = quadrant as i32 + i32::from(cosine);
    let v = if k & 1 == 0 { sin } else { cos };
    if k & 2 == 2 { 0.0 - v } else { v }
}

/// `np.cos` of a float32 scalar or array element.
pub fn numpy_cos_f32(x: f32) -> f32 {
    numpy_sincos_f32(x, true)
}

/// `np.sin` of a float32 scalar or array element.
pub fn numpy_sin_f32(x: f32) -> f32 {
    numpy_sincos_f32(x, false)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn square_is_pow_not_a_product() {
        // Python 3.11 on this machine kind: 3.7847988741673575 ** 2 == 14.324702517898496,
        // while 3.7847988741673575 * 3.7847988741673575 == 14.324702517898498.
        let x = 3.7847988741673575f64;
        assert_eq!(square(x), 14.324702517898496);
        assert_ne!(square(x), x * x);
        for x in [0.0, 1.0, -3.0, 0.5] {
            assert_eq!(square(x), x * x);
        }
    }

    #[test]
    fn clip_bounds_both_ways_and_keeps_nan() {
        assert_eq!(clip(20.0, -4.0, 4.0), 4.0);
        assert_eq!(clip(-20.0, -4.0, 4.0), -4.0);
        assert_eq!(clip(1.5, -4.0, 4.0), 1.5);
        assert!(clip(f64::NAN, -4.0, 4.0).is_nan(), "np.clip(nan) is nan");
    }

    #[test]
    fn remainder_takes_the_divisor_sign_like_python() {
        // Python: 5.5 % 2 = 1.5, -5.5 % 2 = 0.5, 5.5 % -2 = -0.5, -4.0 % 2 = 0.0
        assert_eq!(remainder(5.5, 2.0), 1.5);
        assert_eq!(remainder(-5.5, 2.0), 0.5);
        assert_eq!(remainder(5.5, -2.0), -0.5);
        assert_eq!(remainder(-4.0, 2.0).to_bits(), 0.0f64.to_bits());
        assert_eq!(remainder(4.0, -2.0).to_bits(), (-0.0f64).to_bits());
    }
}
