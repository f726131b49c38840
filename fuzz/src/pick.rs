//! Values from the fuzzer's bytes: usually near a default, sometimes extreme, sometimes any bit pattern.

use arbitrary::{Result, Unstructured};

/// Floats that break code which forgets a case.
pub const SPECIAL_F64: [f64; 12] = [
    f64::NAN,
    f64::INFINITY,
    f64::NEG_INFINITY,
    0.0,
    -0.0,
    f64::MIN_POSITIVE,
    5e-324,
    f64::MAX,
    f64::MIN,
    1e300,
    -1.0,
    1e-300,
];

/// A float: the default (half the time), the default times a factor in [2^-8, 2^8] with either sign, one of
/// [`SPECIAL_F64`], or any bit pattern.
pub fn f64_near(u: &mut Unstructured<'_>, default: f64) -> Result<f64> {
    Ok(match u.int_in_range(0u8..=7)? {
        0..=3 => default,
        4 | 5 => {
            let e = f64::from(u.int_in_range(-80i8..=80)?) / 10.0;
            let sign = if u.ratio(1u8, 8)? { -1.0 } else { 1.0 };
            sign * default * e.exp2()
        }
        6 => SPECIAL_F64[u.choose_index(SPECIAL_F64.len())?],
        _ => f64::from_bits(u.arbitrary()?),
    })
}

/// A float anywhere in `[lo, hi]` (a finite range), or now and then a special value.
pub fn f64_in(u: &mut Unstructured<'_>, lo: f64, hi: f64) -> Result<f64> {
    if u.ratio(1u8, 16)? {
        return Ok(SPECIAL_F64[u.choose_index(SPECIAL_F64.len())?]);
    }
    let t = f64::from(u.arbitrary::<u16>()?) / f64::from(u16::MAX);
    Ok(lo + t * (hi - lo))
}

/// An optional float: `None` or [`f64_near`] of `typical`.
pub fn opt_f64(u: &mut Unstructured<'_>, default: Option<f64>, typical: f64) -> Result<Option<f64>> {
    Ok(match u.int_in_range(0u8..=3)? {
        0 | 1 => default,
        2 => None,
        _ => Some(f64_near(u, typical)?),
    })
}

/// A count: the default (half the time), one in `0..=small_max`, or any `usize`.
pub fn usize_near(u: &mut Unstructured<'_>, default: usize, small_max: usize) -> Result<usize> {
    Ok(match u.int_in_range(0u8..=7)? {
        0..=3 => default,
        4..=6 => u.int_in_range(0..=small_max)?,
        _ => u.arbitrary()?,
    })
}

/// An optional count: `None` or [`usize_near`].
pub fn opt_usize(u: &mut Unstructured<'_>, default: Option<usize>, small_max: usize) -> Result<Option<usize>> {
    Ok(match u.int_in_range(0u8..=3)? {
        0 | 1 => default,
        2 => None,
        _ => Some(usize_near(u, default.unwrap_or(small_max / 2), small_max)?),
    })
}
