//! Random variates and the precomputed sampling tables that make per-pixel noise cheap.
//!
//! # Algorithm
//!
//! - **Generator.** ChaCha8 (`rand_chacha`), one independent stream per job (see `render.rs`), so that
//!   changing one part of a scene (adding a star, turning on hits) does not change the noise of the others.
//! - **Poisson, general** ([`poisson`]): exact inversion for `lambda < 10`; Hörmann's PTRS transformed
//!   rejection (exact) for `10 <= lambda < normal_above`; above that the normal approximation
//!   `round(lambda + sqrt(lambda) z)` (skewness error `1 / sqrt(lambda)`, i.e. <= 3 % at the default 1000 e-).
//! - **Poisson, background** ([`PoissonLevels`]): the background mean of a pixel is fixed by the sensor (sky,
//!   dark current, DSNU, PRNU), so its range is known once. It is cut into levels `q_j = lo + j * step`; a
//!   pixel's count is `Poisson(q_j) + Poisson(r)` with `r = lambda - q_j` in `[0, step)` (a sum of independent
//!   Poisson variates is Poisson: this is exact). `Poisson(q_j)` is one table inversion from a 32-bit uniform
//!   (guide table + cumulative thresholds, ~1-2 comparisons); `Poisson(r)` is 0 with probability `exp(-r)`,
//!   checked first.
//! - **Read noise + ADC** ([`ReadoutTables`]): for an integer charge `n`, the digital number
//!   `DN = clamp(floor(bias + (n + sigma g) / gain + 1/2), 0, dn_max)` with `g ~ N(0, 1)` has a known discrete
//!   distribution; one table inversion from a 32-bit uniform `u` draws it. The same `u` gives the analogue value
//!   `n + sigma * Phi^-1(u)` when the electron image is kept, and when `n` is outside the tables, so the DN image
//!   does not depend on whether the electron image is kept (up to float ties at bin edges, ~1e-9 per pixel).
//!
//! # Caveats
//!
//! Probabilities in the tables are quantised to 2^-32. Tails beyond 12 sigma of the Poisson tables and beyond
//! 8.5 sigma of the readout tables are cut (probability below 1e-16).

use rand::Rng;
use rand_distr::{Distribution, StandardNormal};

/// 2^-32.
const U32_SCALE: f64 = 1.0 / 4_294_967_296.0;

/// A uniform in the open interval (0, 1) from 32 random bits.
#[inline]
pub(crate) fn unit_from_u32(u: u32) -> f64 {
    (f64::from(u) + 0.5) * U32_SCALE
}

/// A uniform in (0, 1) with 53 random bits.
#[inline]
pub(crate) fn unit_f64<R: Rng + ?Sized>(rng: &mut R) -> f64 {
    ((rng.next_u64() >> 11) as f64 + 0.5) * (1.0 / 9_007_199_254_740_992.0)
}

/// A standard normal variate (ziggurat, `rand_distr::StandardNormal`).
#[inline]
pub(crate) fn standard_normal<R: Rng + ?Sized>(rng: &mut R) -> f64 {
    StandardNormal.sample(rng)
}

/// Inverse of the standard normal CDF, `Phi^-1(p)` for `p` in (0, 1) (Acklam's rational approximation, relative
/// error below 1.2e-9). Returns +-inf at 0 and 1.
pub fn inverse_normal_cdf(p: f64) -> f64 {
    const A: [f64; 6] = [
        -3.969683028665376e+01,
        2.209460984245205e+02,
        -2.759285104469687e+02,
        1.383_577_518_672_69e2,
        -3.066479806614716e+01,
        2.506628277459239e+00,
    ];
    const B: [f64; 5] = [
        -5.447609879822406e+01,
        1.615858368580409e+02,
        -1.556989798598866e+02,
        6.680131188771972e+01,
        -1.328068155288572e+01,
    ];
    const C: [f64; 6] = [
        -7.784894002430293e-03,
        -3.223964580411365e-01,
        -2.400758277161838e+00,
        -2.549732539343734e+00,
        4.374664141464968e+00,
        2.938163982698783e+00,
    ];
    const D: [f64; 4] = [7.784695709041462e-03, 3.224671290700398e-01, 2.445134137142996e+00, 3.754408661907416e+00];
    const P_LOW: f64 = 0.02425;
    if p <= 0.0 {
        return f64::NEG_INFINITY;
    }
    if p >= 1.0 {
        return f64::INFINITY;
    }
    if p < P_LOW {
        let q = (-2.0 * p.ln()).sqrt();
        (((((C[0] * q + C[1]) * q + C[2]) * q + C[3]) * q + C[4]) * q + C[5])
            / ((((D[0] * q + D[1]) * q + D[2]) * q + D[3]) * q + 1.0)
    } else if p <= 1.0 - P_LOW {
        let q = p - 0.5;
        let r = q * q;
        (((((A[0] * r + A[1]) * r + A[2]) * r + A[3]) * r + A[4]) * r + A[5]) * q
            / (((((B[0] * r + B[1]) * r + B[2]) * r + B[3]) * r + B[4]) * r + 1.0)
    } else {
        let q = (-2.0 * (1.0 - p).ln()).sqrt();
        -(((((C[0] * q + C[1]) * q + C[2]) * q + C[3]) * q + C[4]) * q + C[5])
            / ((((D[0] * q + D[1]) * q + D[2]) * q + D[3]) * q + 1.0)
    }
}

/// Standard normal CDF `Phi(x)`, accurate in both tails (the core's one implementation).
pub use startrack::detect::psf::normal_cdf;

/// `ln(k!)`.
fn ln_factorial(k: f64) -> f64 {
    libm::lgamma(k + 1.0)
}

/// Exact Poisson inversion by sequential search from 0 for a uniform `u` in (0, 1); for small means.
#[inline]
fn poisson_inversion(lambda: f64, u: f64) -> f64 {
    let mut p = (-lambda).exp();
    let mut f = p;
    let mut k = 0.0;
    // The cap is far in the tail for lambda < 10 (P < 1e-40); it only guards against a pathological u.
    while u >= f && k < 200.0 {
        k += 1.0;
        p *= lambda / k;
        f += p;
    }
    k
}

/// `exp(-r)` for `0 <= r < 0.25` (Taylor series to r^8, error < 1e-10).
#[inline]
fn exp_neg_small(r: f64) -> f64 {
    let mut t = 1.0 / 40320.0;
    for c in [-1.0 / 5040.0, 1.0 / 720.0, -1.0 / 120.0, 1.0 / 24.0, -1.0 / 6.0, 0.5, -1.0, 1.0] {
        t = t * r + c;
    }
    t
}

/// Poisson inversion continued past `k = 0`, given `p0 = exp(-lambda)` and `u >= p0`.
#[inline]
fn poisson_inversion_from(lambda: f64, u: f64, p0: f64) -> f64 {
    let mut p = p0;
    let mut f = p0;
    let mut k = 0.0;
    while u >= f && k < 200.0 {
        k += 1.0;
        p *= lambda / k;
        f += p;
    }
    k
}

/// Hörmann's PTRS (transformed rejection with squeeze), exact for `lambda >= 10`.
fn poisson_ptrs<R: Rng + ?Sized>(rng: &mut R, lambda: f64) -> f64 {
    let slam = lambda.sqrt();
    let loglam = lambda.ln();
    let b = 0.931 + 2.53 * slam;
    let a = -0.059 + 0.02483 * b;
    let invalpha = 1.1239 + 1.1328 / (b - 3.4);
    let vr = 0.9277 - 3.6224 / (b - 2.0);
    loop {
        let u = unit_f64(rng) - 0.5;
        let v = unit_f64(rng);
        let us = 0.5 - u.abs();
        let k = ((2.0 * a / us + b) * u + lambda + 0.43).floor();
        if us >= 0.07 && v <= vr {
            return k;
        }
        if k < 0.0 || (us < 0.013 && v > us) {
            continue;
        }
        if v.ln() + invalpha.ln() - (a / (us * us) + b).ln() <= -lambda + k * loglam - ln_factorial(k) {
            return k;
        }
    }
}

/// A Poisson variate of mean `lambda` electrons (0 for `lambda <= 0` or NaN), as `f64`.
///
/// Exact below `normal_above` (inversion below 10, PTRS above), the rounded normal approximation at and above.
pub fn poisson<R: Rng + ?Sized>(rng: &mut R, lambda: f64, normal_above: f64) -> f64 {
    if !(lambda > 0.0) {
        0.0
    } else if lambda < 10.0 {
        poisson_inversion(lambda, unit_f64(rng))
    } else if lambda < normal_above {
        poisson_ptrs(rng, lambda)
    } else {
        (lambda + lambda.sqrt() * standard_normal(rng)).round().max(0.0)
    }
}

/// A set of inversion tables of discrete distributions, each on `offset, offset + 1, ...` and driven by a
/// 32-bit uniform, stored flat (one allocation) so that a lookup is two dependent loads.
#[derive(Debug, Clone, Default)]
pub(crate) struct TableSet {
    headers: Vec<TableHeader>,
    /// Guide entries and thresholds of all tables.
    data: Vec<u32>,
}

#[derive(Debug, Clone, Copy)]
struct TableHeader {
    /// First value of the support.
    offset: u32,
    /// Index in `data` of the `GUIDE` guide entries (`guide[b]`: smallest `k` whose threshold exceeds
    /// `b << GUIDE_SHIFT`), followed by the thresholds `round(P(X <= offset + k) * 2^32)`, the last saturated.
    start: u32,
    /// Index of the last threshold (number of thresholds - 1).
    last: u32,
}

const GUIDE_BITS: u32 = 8;
const GUIDE: usize = 1 << GUIDE_BITS;
const GUIDE_SHIFT: u32 = 32 - GUIDE_BITS;

impl TableSet {
    /// Appends the table of cumulative probabilities `cdf[k] = P(X <= offset + k)` (non-decreasing).
    fn push(&mut self, offset: u32, cdf: &[f64]) {
        let mut thresholds: Vec<u32> =
            cdf.iter().map(|&c| (c * 4_294_967_296.0).round().clamp(0.0, f64::from(u32::MAX)) as u32).collect();
        if let Some(last) = thresholds.last_mut() {
            *last = u32::MAX;
        } else {
            thresholds.push(u32::MAX);
        }
        let start = self.data.len() as u32;
        let mut k = 0usize;
        for b in 0..GUIDE as u64 {
            let lo = (b << GUIDE_SHIFT) as u32;
            while k + 1 < thresholds.len() && lo >= thresholds[k] {
                k += 1;
            }
            self.data.push(k as u32);
        }
        let last = thresholds.len() as u32 - 1;
        self.data.extend_from_slice(&thresholds);
        self.headers.push(TableHeader { offset, start, last });
    }

    /// From table `j` (if it exists): the smallest `offset + k` with `u < threshold[k]`.
    #[inline]
    pub(crate) fn sample(&self, j: usize, u: u32) -> Option<u32> {
        let h = *self.headers.get(j)?;
        let g = h.start as usize;
        let thr = &self.data[g + GUIDE..g + GUIDE + h.last as usize + 1];
        let mut k = self.data[g + (u >> GUIDE_SHIFT) as usize] as usize;
        let last = h.last as usize;
        while k < last && u >= thr[k] {
            k += 1;
        }
        Some(h.offset + k as u32)
    }
}

/// Cumulative Poisson probabilities `P(X <= k)`, `k = 0..=kmax`, computed in log space (no underflow).
fn poisson_cdf(lambda: f64, kmax: u32) -> Vec<f64> {
    let mut out = Vec::with_capacity(kmax as usize + 1);
    let mut acc = 0.0;
    for k in 0..=kmax {
        let kf = f64::from(k);
        let lp = if lambda > 0.0 {
            -lambda + kf * lambda.ln() - ln_factorial(kf)
        } else if k == 0 {
            0.0
        } else {
            f64::NEG_INFINITY
        };
        acc += lp.exp();
        out.push(acc.min(1.0));
    }
    out
}

/// Budget of table entries per sensor (about 16 MB); beyond it the general samplers are used.
const MAX_TABLE_ENTRIES: usize = 4 << 20;

/// Exact Poisson sampling of background means in `[lo, lo + n_levels * step)`; see the module docs.
#[derive(Debug, Clone)]
pub(crate) struct PoissonLevels {
    lo: f64,
    step: f64,
    inv_step: f64,
    tables: TableSet,
}

impl PoissonLevels {
    /// Tables for means in `[lo, hi]`, or `None` when they would be too large (then use [`poisson`]).
    pub(crate) fn new(lo: f64, hi: f64) -> Option<Self> {
        if !(lo.is_finite() && hi.is_finite() && lo >= 0.0 && hi >= lo) || hi > 1.0e5 {
            return None;
        }
        // Residuals below 0.02 e- are zero with probability > 98 %; cap the number of levels at 1024.
        let span = hi - lo;
        let step = (span / 1024.0).max(0.02);
        let n_levels = (span / step).floor() as usize + 1;
        let mut tables = TableSet::default();
        for j in 0..n_levels {
            let q = lo + j as f64 * step;
            let kmax = (q + 12.0 * q.sqrt() + 12.0).ceil() as u32;
            tables.push(0, &poisson_cdf(q, kmax));
            if tables.data.len() > MAX_TABLE_ENTRIES {
                return None;
            }
        }
        Some(PoissonLevels { lo, step, inv_step: 1.0 / step, tables })
    }

    /// Number of levels.
    pub(crate) fn n_levels(&self) -> usize {
        self.tables.headers.len()
    }

    /// Mean of level `j`, electrons.
    pub(crate) fn level_mean(&self, j: usize) -> f64 {
        self.lo + j as f64 * self.step
    }

    /// The level `j` below `lambda` and the residual `lambda - q_j`, if `lambda` is in range.
    #[inline]
    pub(crate) fn level(&self, lambda: f64) -> Option<(usize, f64)> {
        let t = (lambda - self.lo) * self.inv_step;
        if !(t >= 0.0) || t >= self.tables.headers.len() as f64 {
            return None;
        }
        let j = t as usize;
        Some((j, lambda - (self.lo + j as f64 * self.step)))
    }

    /// A draw of `Poisson(q_j)` (the level part only) from a 32-bit uniform.
    #[inline]
    pub(crate) fn sample_level(&self, j: usize, u: u32) -> f64 {
        self.tables.sample(j, u).map_or(0.0, f64::from)
    }

    /// A Poisson(`lambda`) count if `lambda` is inside the tables' range, from a 32-bit uniform `u` for the level
    /// part and, when the residual is non-zero, one more 32-bit draw from `rng`.
    #[inline]
    pub(crate) fn sample<R: Rng + ?Sized>(&self, lambda: f64, u: u32, rng: &mut R) -> Option<f64> {
        let t = (lambda - self.lo) * self.inv_step;
        if !(t >= 0.0) {
            return None;
        }
        let j = t as usize;
        let base = f64::from(self.tables.sample(j, u)?);
        let r = lambda - (self.lo + j as f64 * self.step);
        if r <= 0.0 {
            return Some(base);
        }
        // Poisson(r) is 0 with probability exp(-r); test that first without calling exp.
        let (zero, extra) = residual_is_zero(r, rng.next_u32());
        Some(if zero { base } else { base + extra })
    }
}

/// For a residual mean `r > 0` and a 32-bit uniform: `(true, 0)` if `Poisson(r)` is 0 (probability
/// `exp(-r)`, tested without calling `exp` for small `r`), else `(false, count >= 1)`.
#[inline]
pub(crate) fn residual_is_zero(r: f64, u: u32) -> (bool, f64) {
    let u2 = unit_from_u32(u);
    let p0 = if r < 0.25 { exp_neg_small(r) } else { (-r).exp() };
    if u2 < p0 { (true, 0.0) } else { (false, poisson_inversion_from(r, u2, p0)) }
}

/// Read noise + ADC tables: the DN distribution for each integer charge `n = 0..=n_max`.
#[derive(Debug, Clone)]
pub(crate) struct ReadoutTables {
    tables: TableSet,
}

impl ReadoutTables {
    /// Tables for charges `0..=n_max` electrons, or `None` if too large or `read_noise_e == 0` (then the
    /// explicit path is as fast); also each charge's DN distribution `(first DN, cumulative probabilities)`,
    /// for [`BackgroundDnTables`].
    #[allow(clippy::type_complexity)]
    pub(crate) fn with_cdfs(
        n_max: u32,
        read_noise_e: f64,
        gain_e_per_dn: f64,
        bias_dn: f64,
        dn_max: f64,
    ) -> Option<(Self, Vec<(u32, Vec<f64>)>)> {
        if !(read_noise_e > 0.0) {
            return None;
        }
        let half = 8.5 * read_noise_e / gain_e_per_dn + 2.0;
        if (n_max as usize + 1) * (2.0 * half + 256.0) as usize > MAX_TABLE_ENTRIES {
            return None;
        }
        let mut tables = TableSet::default();
        let mut cdfs = Vec::with_capacity(n_max as usize + 1);
        for n in 0..=n_max {
            let mut cdf = Vec::new();
            let centre = bias_dn + f64::from(n) / gain_e_per_dn;
            let d_lo = (centre - half).floor().clamp(0.0, dn_max);
            let d_hi = (centre + half).ceil().clamp(0.0, dn_max);
            let mut d = d_lo;
            while d <= d_hi {
                // P(DN <= d) = P(n + sigma g < (d + 1/2 - bias) gain) for d < dn_max; 1 at dn_max.
                let c = if d >= dn_max {
                    1.0
                } else {
                    normal_cdf(((d + 0.5 - bias_dn) * gain_e_per_dn - f64::from(n)) / read_noise_e)
                };
                cdf.push(c);
                d += 1.0;
            }
            tables.push(d_lo as u32, &cdf);
            cdfs.push((d_lo as u32, cdf));
        }
        Some((ReadoutTables { tables }, cdfs))
    }

    /// The DN for integer charge `n` from the uniform `u`, if `n` is in the tables.
    #[inline]
    pub(crate) fn sample(&self, n: f64, u: u32) -> Option<u16> {
        // `as` saturates: negative or NaN -> 0, checked by the round trip.
        let k = n as u32;
        if f64::from(k) != n {
            return None;
        }
        self.tables.sample(k as usize, u).map(|d| d as u16)
    }
}

/// The DN distribution of a background-only pixel at each Poisson level: `Poisson(q_j)` charge, then read
/// noise and the ADC, in one table (one 32-bit uniform and one lookup per pixel).
#[derive(Debug, Clone)]
pub(crate) struct BackgroundDnTables {
    tables: AliasSet,
}

/// Walker/Vose alias tables of discrete distributions on values below 2^16 (DN), stored flat: a draw from a
/// 32-bit uniform `u` is branch-free: `x = u * n`, bucket `b = x >> 32`, whose packed entry holds
/// `threshold << 32 | own << 16 | alias`; the value is `own` if `x mod 2^32 < threshold`, else `alias`.
#[derive(Debug, Clone, Default)]
pub(crate) struct AliasSet {
    /// `(start, n)` of each table: entries `start..start + n`.
    headers: Vec<(u32, u32)>,
    entries: Vec<u64>,
}

impl AliasSet {
    /// Appends the distribution with probabilities `p[k]` on `offset + k` (normalised here); values must fit
    /// in 16 bits (callers clamp DN to the ADC range).
    fn push(&mut self, offset: u32, p: &[f64]) {
        let n = p.len().max(1);
        let total: f64 = p.iter().sum();
        let mut scaled: Vec<f64> =
            if total > 0.0 { p.iter().map(|&x| x / total * n as f64).collect() } else { vec![1.0; n] };
        let mut thr = vec![u32::MAX; n];
        let mut alias: Vec<usize> = (0..n).collect();
        let (mut small, mut large): (Vec<usize>, Vec<usize>) = (0..n).partition(|&i| scaled[i] < 1.0);
        while let (Some(s), Some(&l)) = (small.pop(), large.last()) {
            thr[s] = (scaled[s] * 4_294_967_296.0).round().min(f64::from(u32::MAX)) as u32;
            alias[s] = l;
            scaled[l] -= 1.0 - scaled[s];
            if scaled[l] < 1.0 {
                large.pop();
                small.push(l);
            }
        }
        // Leftovers (rounding) keep their own bucket: threshold stays u32::MAX.
        let start = self.entries.len() as u32;
        let value = |k: usize| u64::from((offset + k as u32).min(u32::from(u16::MAX)));
        self.entries.extend((0..n).map(|k| u64::from(thr[k]) << 32 | value(k) << 16 | value(alias[k])));
        self.headers.push((start, n as u32));
    }

    /// A draw from table `j`.
    #[inline]
    fn sample(&self, j: usize, u: u32) -> u16 {
        let (start, n) = self.headers[j];
        let x = u64::from(u) * u64::from(n);
        let e = self.entries[start as usize + (x >> 32) as usize];
        // Branch-free: the keep/alias decision is unpredictable.
        let keep = u64::from((x as u32 as u64) < (e >> 32));
        ((e >> (16 * keep)) & 0xFFFF) as u16
    }

    fn len(&self) -> usize {
        self.entries.len()
    }
}

impl BackgroundDnTables {
    /// From the Poisson levels and the readout CDFs of [`ReadoutTables::with_cdfs`]; `None` if some level's
    /// charges reach past the readout tables or the full well (then the two-step path is used).
    pub(crate) fn new(levels: &PoissonLevels, readout_cdfs: &[(u32, Vec<f64>)], full_well_e: f64) -> Option<Self> {
        let mut tables = AliasSet::default();
        let mut pmf = Vec::new();
        let mut cdf = Vec::new();
        let mut prob = Vec::new();
        for j in 0..levels.n_levels() {
            let q = levels.level_mean(j);
            let kmax = (q + 12.0 * q.sqrt() + 12.0).ceil() as usize;
            if kmax >= readout_cdfs.len() || kmax as f64 > full_well_e {
                return None;
            }
            let kmin = (q - 12.0 * q.sqrt() - 12.0).floor().max(0.0) as usize;
            pmf.clear();
            pmf.extend((kmin..=kmax).map(|k| {
                let kf = k as f64;
                if q > 0.0 {
                    (-q + kf * q.ln() - ln_factorial(kf)).exp()
                } else if k == 0 {
                    1.0
                } else {
                    0.0
                }
            }));
            let d_lo = readout_cdfs[kmin].0;
            let (last_lo, last) = &readout_cdfs[kmax];
            let d_hi = *last_lo as usize + last.len() - 1;
            cdf.clear();
            for d in d_lo as usize..=d_hi {
                let mut c = 0.0;
                for (k, &pk) in (kmin..=kmax).zip(&pmf) {
                    let (lo_k, f) = &readout_cdfs[k];
                    let fk = if d < *lo_k as usize { 0.0 } else { f.get(d - *lo_k as usize).copied().unwrap_or(1.0) };
                    c += pk * fk;
                }
                cdf.push(c);
            }
            prob.clear();
            let mut prev = 0.0;
            for (k, &c) in cdf.iter().enumerate() {
                let c = if k + 1 == cdf.len() { 1.0 } else { c.clamp(prev, 1.0) };
                prob.push(c - prev);
                prev = c;
            }
            tables.push(d_lo, &prob);
            if tables.len() > MAX_TABLE_ENTRIES {
                return None;
            }
        }
        Some(BackgroundDnTables { tables })
    }

    /// The DN of a background-only pixel at level `j` from a 32-bit uniform.
    #[inline]
    pub(crate) fn sample(&self, j: usize, u: u32) -> u16 {
        self.tables.sample(j, u)
    }
}

#[cfg(test)]
#[allow(clippy::expect_used, clippy::unwrap_used)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    fn mean_var(xs: &[f64]) -> (f64, f64) {
        let n = xs.len() as f64;
        let m = xs.iter().sum::<f64>() / n;
        (m, xs.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1.0))
    }

    #[test]
    fn inverse_normal_cdf_inverts_cdf() {
        for &x in &[-6.0, -3.0, -1.0, -0.1, 0.0, 0.3, 2.0, 5.0] {
            assert!((inverse_normal_cdf(normal_cdf(x)) - x).abs() < 1e-7, "x = {x}");
        }
    }

    #[test]
    fn general_poisson_has_poisson_moments() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        for &lam in &[0.3, 4.0, 25.0, 400.0, 5000.0] {
            let xs: Vec<f64> = (0..200_000).map(|_| poisson(&mut rng, lam, 1000.0)).collect();
            let (m, v) = mean_var(&xs);
            let se = (lam / 200_000.0).sqrt();
            assert!((m - lam).abs() < 5.0 * se, "lambda {lam}: mean {m}");
            assert!((v / lam - 1.0).abs() < 0.02, "lambda {lam}: var {v}");
        }
    }

    #[test]
    fn level_tables_give_exact_poisson_probabilities() {
        let levels = PoissonLevels::new(2.0, 9.0).expect("small tables");
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let lam = 5.37;
        let n = 400_000;
        let mut counts = [0usize; 40];
        for _ in 0..n {
            let u = rng.next_u32();
            let k = levels.sample(lam, u, &mut rng).expect("in range") as usize;
            counts[k.min(39)] += 1;
        }
        for (k, &c) in counts.iter().enumerate().take(14) {
            let p = (-lam + k as f64 * f64::ln(lam) - ln_factorial(k as f64)).exp();
            let expect = p * n as f64;
            assert!((c as f64 - expect).abs() < 5.0 * expect.sqrt() + 5.0, "k {k}: {c} vs {expect}");
        }
    }

    #[test]
    fn background_dn_table_has_the_two_step_distribution() {
        let (sigma, gain, bias, dn_max) = (3.0, 1.3, 50.0, 4095.0);
        let levels = PoissonLevels::new(4.0, 6.0).expect("levels");
        let (readout, cdfs) = ReadoutTables::with_cdfs(80, sigma, gain, bias, dn_max).expect("readout");
        let combined = BackgroundDnTables::new(&levels, &cdfs, 1e6).expect("combined");
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let (j, _) = levels.level(5.0).expect("in range");
        let n = 300_000;
        let (mut a, mut b) = (vec![0usize; 200], vec![0usize; 200]);
        for _ in 0..n {
            a[combined.sample(j, rng.next_u32()) as usize] += 1;
            let k = levels.sample_level(j, rng.next_u32());
            b[readout.sample(k, rng.next_u32()).expect("in table") as usize] += 1;
        }
        for d in 0..200 {
            let (x, y) = (a[d] as f64, b[d] as f64);
            assert!((x - y).abs() < 5.0 * (x + y + 1.0).sqrt(), "DN {d}: {x} vs {y}");
        }
    }

    #[test]
    fn readout_table_matches_explicit_digitisation() {
        let (sigma, gain, bias, dn_max) = (7.3, 1.7, 100.0, 4095.0);
        let (t, _) = ReadoutTables::with_cdfs(50, sigma, gain, bias, dn_max).expect("tables");
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let mut mismatches = 0;
        for i in 0..200_000u32 {
            let n = f64::from(i % 51);
            let u = rng.next_u32();
            let e = n + sigma * inverse_normal_cdf(unit_from_u32(u));
            let explicit = (bias + e / gain + 0.5).floor().clamp(0.0, dn_max) as u16;
            if t.sample(n, u) != Some(explicit) {
                mismatches += 1;
            }
        }
        assert!(mismatches <= 2, "{mismatches} mismatches");
    }
}
