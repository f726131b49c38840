//! The geometry of a 4-star pattern, shared by the index builder and the solver (one implementation).
//!
//! # Algorithm
//!
//! The six pairwise chord lengths `|v_i - v_j|` of four unit vectors are computed and sorted; the key is the five
//! smaller ones divided by the largest (the *edge ratios*, in `(0, 1]`). Chords rather than angles: the chord is
//! `2 sin(angle / 2)`, a monotonic function of the angle, so the ratios are as distinctive and as independent of
//! the focal length to first order, and they cost a square root instead of an `atan2` (the index builder and the
//! solver use this one function, so the two sides agree exactly). The largest edge is also returned as an angle,
//! `2 asin(chord / 2)`, for the focal-length estimate. The stars are
//! put in a canonical order, by increasing distance from the pattern's mean direction (ties by the sum of their
//! three edges), so that the i-th star of an image pattern corresponds to the i-th star of the matching catalog
//! pattern.
//!
//! # Caveats
//!
//! Two stars at (nearly) the same distance from the centre can swap order between the image and the catalog; the
//! 4-star attitude fit then fails its residual test and the solver moves on to another pattern.

use nalgebra::Vector3;

/// The pairs `(i, j)` of the six edges of a 4-star pattern, in a fixed order.
pub const EDGES: [(usize, usize); 6] = [(0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3)];

/// The canonical geometry of one 4-star pattern.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PatternGeometry {
    /// `order[k]` is the position (in the input) of the pattern's k-th star in canonical order.
    pub order: [usize; 4],
    /// The five smaller edges (chords) divided by the largest, increasing.
    pub ratios: [f64; 5],
    /// The largest edge, radians.
    pub largest_edge_rad: f64,
    /// The smallest edge, radians.
    pub smallest_edge_rad: f64,
}

/// The geometry of the pattern formed by four directions (any non-zero length), or `None` if two of them
/// coincide (an edge of zero length) or a value is not finite.
pub fn pattern_geometry(v: &[Vector3<f64>; 4]) -> Option<PatternGeometry> {
    let u = [v[0].normalize(), v[1].normalize(), v[2].normalize(), v[3].normalize()];
    let mut edges = [0.0f64; 6];
    let mut star_sum = [0.0f64; 4];
    for (k, &(i, j)) in EDGES.iter().enumerate() {
        let a = (u[i] - u[j]).norm();
        edges[k] = a;
        star_sum[i] += a;
        star_sum[j] += a;
    }
    let mut sorted = edges;
    sorted.sort_unstable_by(f64::total_cmp);
    let largest = sorted[5];
    let smallest = sorted[0];
    if !(smallest > 0.0 && largest.is_finite()) {
        return None;
    }
    let mut ratios = [0.0; 5];
    for k in 0..5 {
        ratios[k] = sorted[k] / largest;
    }
    let mean = (u[0] + u[1] + u[2] + u[3]).normalize();
    let mut dist = [0.0f64; 4];
    for (d, ui) in dist.iter_mut().zip(&u) {
        *d = (ui - mean).norm_squared();
    }
    if !dist.iter().all(|d| d.is_finite()) {
        return None;
    }
    let mut order = [0usize, 1, 2, 3];
    order.sort_unstable_by(|&a, &b| dist[a].total_cmp(&dist[b]).then(star_sum[a].total_cmp(&star_sum[b])));
    let angle = |chord: f64| 2.0 * (0.5 * chord).min(1.0).asin();
    Some(PatternGeometry { order, ratios, largest_edge_rad: angle(largest), smallest_edge_rad: angle(smallest) })
}

/// The hash-table bin of each ratio for `bins` bins over `[0, 1]`.
#[inline]
pub fn ratio_bins(ratios: &[f64; 5], bins: u32) -> [u32; 5] {
    let mut out = [0u32; 5];
    for (o, r) in out.iter_mut().zip(ratios) {
        *o = bin_of(*r, bins);
    }
    out
}

/// The bin of one ratio (clamped to `0..bins`).
#[inline]
pub fn bin_of(r: f64, bins: u32) -> u32 {
    let b = (r * f64::from(bins)).floor();
    if b <= 0.0 { 0 } else { (b as u32).min(bins - 1) }
}

/// The hash of a key (five bins), reduced to `mask + 1` buckets (a power of two). A key with bins outside
/// `0..bins` hashes to some bucket too (wrapping arithmetic, never an overflow panic).
#[inline]
pub fn bucket_of(bins_key: &[u32; 5], bins: u32, mask: u64) -> usize {
    let mut key: u64 = 0;
    for &b in bins_key.iter().rev() {
        key = key.wrapping_mul(u64::from(bins)).wrapping_add(u64::from(b));
    }
    // Fibonacci hashing, then fold the high bits down.
    let h = key.wrapping_mul(0x9E37_79B9_7F4A_7C15);
    ((h ^ (h >> 29)) & mask) as usize
}

/// A ratio stored in 16 bits: `round(r * 65535)`.
#[inline]
pub fn ratio_to_u16(r: f64) -> u16 {
    (r.clamp(0.0, 1.0) * 65535.0).round() as u16
}

/// The ratio a 16-bit value stands for.
#[inline]
pub fn ratio_from_u16(q: u16) -> f64 {
    f64::from(q) / 65535.0
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use crate::attitude::pointing::unit_vector_from_ra_dec;
    use crate::units::DEG;

    /// Found by the `index_file` fuzz target (`PatternIndex::bucket` with a key of `u32::MAX` bins): the key
    /// arithmetic overflowed (a panic with overflow checks). Any key now gives a bucket; keys in range are
    /// unchanged.
    #[test]
    fn any_key_hashes_to_a_bucket() {
        let mask = (1u64 << 10) - 1;
        for key in [[u32::MAX; 5], [0, u32::MAX, 7, u32::MAX, 1], [1000; 5]] {
            for bins in [4, 50, 1000, u32::MAX] {
                assert!(bucket_of(&key, bins, mask) as u64 <= mask);
            }
        }
        let (key, bins) = ([3u32, 1, 4, 1, 5], 50u32);
        let expect = key.iter().rev().fold(0u64, |k, &b| k * u64::from(bins) + u64::from(b));
        let h = expect.wrapping_mul(0x9E37_79B9_7F4A_7C15);
        assert_eq!(bucket_of(&key, bins, mask), ((h ^ (h >> 29)) & mask) as usize);
    }

    fn stars() -> [Vector3<f64>; 4] {
        [
            unit_vector_from_ra_dec(10.0 * DEG, 20.0 * DEG),
            unit_vector_from_ra_dec(12.0 * DEG, 21.0 * DEG),
            unit_vector_from_ra_dec(11.0 * DEG, 24.0 * DEG),
            unit_vector_from_ra_dec(8.5 * DEG, 22.5 * DEG),
        ]
    }

    #[test]
    fn invariant_to_input_order_and_rotation() {
        let v = stars();
        let g = pattern_geometry(&v).unwrap();
        let perm = [v[2], v[0], v[3], v[1]];
        let gp = pattern_geometry(&perm).unwrap();
        for k in 0..5 {
            assert!((g.ratios[k] - gp.ratios[k]).abs() < 1e-15);
        }
        // The same stars in canonical order.
        let map = [2usize, 0, 3, 1]; // perm[i] = v[map[i]]
        for k in 0..4 {
            assert_eq!(map[gp.order[k]], g.order[k]);
        }
        let rot = nalgebra::UnitQuaternion::from_euler_angles(0.3, -1.0, 2.0);
        let vr = [rot * v[0], rot * v[1], rot * v[2], rot * v[3]];
        let gr = pattern_geometry(&vr).unwrap();
        assert_eq!(gr.order, g.order);
        assert!((gr.largest_edge_rad - g.largest_edge_rad).abs() < 1e-14);
        assert!(g.ratios.windows(2).all(|w| w[0] <= w[1]) && g.ratios[4] <= 1.0);
    }

    #[test]
    fn coincident_stars_have_no_geometry() {
        let mut v = stars();
        v[3] = v[1];
        assert!(pattern_geometry(&v).is_none());
        v[3] = Vector3::new(f64::NAN, 0.0, 1.0);
        assert!(pattern_geometry(&v).is_none());
    }

    #[test]
    fn bins_clamp() {
        assert_eq!(bin_of(1.0, 50), 49);
        assert_eq!(bin_of(-0.1, 50), 0);
        assert_eq!(bin_of(0.0199, 50), 0);
        assert_eq!(bin_of(0.02, 50), 1);
        assert_eq!(ratio_from_u16(ratio_to_u16(0.5)), 32768.0 / 65535.0);
    }
}
