//! QUEST (Shuster & Oh 1981): the optimal attitude from matched vector pairs, with its covariance.
//!
//! # Problem
//!
//! Given camera-frame unit vectors `b_i` (`v_cam`), their catalog directions `r_i` (`v_icrs`) and measurement
//! errors `sigma_i` (radians, 1-sigma per axis), find the rotation `R = cam_from_icrs` minimising Wahba's loss
//!
//! ```text
//! L(R) = 1/2 sum_i sigma_i^-2 |b_i - R r_i|^2
//! ```
//!
//! Inputs are normalised here (any non-zero length is accepted). Weights `a_i = sigma_i^-2 / W`, `W = sum sigma_j^-2`,
//! are normalised to sum to 1 so that every quantity below is O(1).
//!
//! # Algorithm (in Shuster's notation, then converted to our Hamilton convention)
//!
//! `B = sum a_i b_i r_i^T`, `S = B + B^T`, `sigma = tr B`, `Z = sum a_i b_i x r_i`. The optimal attitude is the
//! eigenvector of Davenport's `K = [[S - sigma I, Z], [Z^T, sigma]]` for its largest eigenvalue `lambda_max`, whose
//! characteristic equation is
//!
//! ```text
//! lambda^4 - (a + b) lambda^2 - c lambda + (a b + c sigma - d) = 0
//! a = sigma^2 - kappa, b = sigma^2 + Z^T Z, c = Delta + Z^T S Z, d = Z^T S^2 Z, kappa = tr adj S, Delta = det S
//! ```
//!
//! solved by Newton's method from `lambda_0 = sum a_i = 1` (it converges monotonically from above). The Gibbs
//! vector is `Y = ((lambda + sigma) I - S)^-1 Z`; QUEST evaluates it without a division as
//! `X = (alpha I + beta S + S^2) Z`, `gamma = (lambda + sigma) alpha - Delta` with `alpha = lambda^2 - sigma^2 + kappa`,
//! `beta = lambda - sigma`, so that `q_shuster = (X, gamma) / |(X, gamma)|` (vector first, scalar last).
//!
//! Two refinements keep it exact to rounding where plain QUEST is not:
//!
//! - **Method of sequential rotations** (Shuster & Oh). `X` and `gamma` both vanish for a 180 deg rotation. `gamma`
//!   is the principal minor of `lambda I - K` for the scalar component, and the four principal minors are
//!   `f'(lambda) q_j^2` (they are the diagonal of `adj(lambda I - K)`). So `gamma / f'(lambda) = q_4^2`; when it is
//!   below 0.1 (rotation angle above ~143 deg) the reference vectors are rotated by 180 deg about the ICRS axis `k`
//!   with the largest minor (largest `|q_k|`): `r' = T_k r`, `B' = B T_k`, solved there, and the rotation composed
//!   back, `R = R' T_k`.
//! - **One Rayleigh-quotient step.** The quartic's root is found to `~1e-16 / f'(lambda)`, and `f'(lambda)` is about
//!   `8 x` (gap to the second eigenvalue) for a narrow field, so the Gibbs vector would carry an error of order
//!   `1e-16 / gap^2` (1e-7 rad for two stars 0.5 deg apart). Re-evaluating `lambda = q^T K q` at the first solution
//!   (accurate to ~1e-16) and recomputing `X, gamma` brings the error down to the problem's own conditioning.
//!
//! # Convention: Shuster vs Hamilton
//!
//! Shuster's attitude matrix of the four numbers `(q1, q2, q3, q4)` is
//! `A(q) = (q4^2 - |q|^2) I + 2 q q^T - 2 q4 [q x]`, which is the **transpose** of the Hamilton rotation matrix of the
//! same numbers read as `(x, y, z, w)`. QUEST's `q_shuster` satisfies `A(q_shuster) = R`, so the Hamilton quaternion
//! of `R` is its conjugate: `(x, y, z, w) = (-X, gamma) / |(X, gamma)|`. Tests pin this by recovering known
//! rotations, and from Python against `scipy.spatial.transform.Rotation`.
//!
//! # Errors (never a panic, never a meaningless attitude)
//!
//! Fewer than two pairs -> [`Error::TooFewVectors`]; lengths differ -> [`Error::Shape`]; a non-finite or zero vector,
//! a zero, negative or non-finite sigma -> [`Error::InvalidParameter`] naming `v_cam[i]`, `v_icrs[i]` or
//! `sigma_rad[i]`; (nearly) parallel vectors (see [`super::covariance::MIN_GEOMETRY`]) or a largest eigenvalue of
//! `K` not separated from the second by [`MIN_EIGEN_GAP`] -> [`Error::Degenerate`].
//!
//! # Cost
//!
//! One pass over the stars (normalise, accumulate `B` and the information matrix), then a fixed amount of 3x3 work;
//! [`quest_estimate`] allocates nothing, [`quest`] allocates only the residual vector it returns.

use nalgebra::{Matrix3, Quaternion, UnitQuaternion, Vector3};

use super::covariance::{add_information, covariance_from_information};
use super::pointing::canonical;
use super::{AttitudeEstimate, AttitudeSolution};
use crate::error::{Error, Result};
use crate::units::angle_between;

/// Smallest accepted gap between the two largest eigenvalues of Davenport's `K` (normalised weights, so the
/// eigenvalues lie in `[-1, 1]`). The gap is bounded below by `f'(lambda_max) / 4`, which is what is tested.
/// For consistent observations the gap is about `2 x` the geometry measure of [`super::covariance`], so this limit
/// only trips on its own for observations that fit no rotation (e.g. a mirrored star pattern).
pub const MIN_EIGEN_GAP: f64 = 1e-10;

/// Sums over the observations shared by QUEST and the SVD oracle (so both see the same validated data).
#[derive(Debug, Clone, Copy)]
pub(crate) struct WahbaSums {
    /// `B = sum a_i b_i r_i^T` with normalised weights `a_i = sigma_i^-2 / W`.
    pub b: Matrix3<f64>,
    /// Fisher information of the camera-frame rotation error, `sum sigma_i^-2 (I - b_i b_i^T)`, rad^-2.
    pub information: Matrix3<f64>,
    /// `W = sum sigma_i^-2`, rad^-2.
    pub weight_sum: f64,
}

/// `v / |v|`, or the error naming `field[i]`.
#[inline]
fn unit(field: &str, i: usize, v: &Vector3<f64>) -> Result<Vector3<f64>> {
    if !(v.x.is_finite() && v.y.is_finite() && v.z.is_finite()) {
        return Err(Error::invalid(format!("{field}[{i}]"), format!("({}, {}, {})", v.x, v.y, v.z), "finite"));
    }
    let n = v.norm();
    if !(n > 0.0 && n.is_finite()) {
        return Err(Error::invalid(
            format!("{field}[{i}]"),
            format!("({}, {}, {})", v.x, v.y, v.z),
            "a non-zero vector with a finite norm",
        ));
    }
    Ok(v / n)
}

/// The weight `sigma^-2`, or the error naming `sigma_rad[i]`.
#[inline]
fn weight(i: usize, sigma_rad: f64) -> Result<f64> {
    let w = 1.0 / (sigma_rad * sigma_rad);
    if sigma_rad.is_finite() && sigma_rad > 0.0 && w.is_finite() && w > 0.0 {
        Ok(w)
    } else {
        Err(Error::invalid(format!("sigma_rad[{i}]"), sigma_rad, "finite and > 0 (with 1/sigma^2 finite and > 0)"))
    }
}

/// Checks the shapes, counts and values of the inputs; returns the normalised `(b, r, w)` of star `i`.
#[inline]
pub(crate) fn observation(
    v_cam: &[Vector3<f64>],
    v_icrs: &[Vector3<f64>],
    sigma_rad: &[f64],
    i: usize,
) -> Result<(Vector3<f64>, Vector3<f64>, f64)> {
    Ok((unit("v_cam", i, &v_cam[i])?, unit("v_icrs", i, &v_icrs[i])?, weight(i, sigma_rad[i])?))
}

/// Validates the inputs and accumulates [`WahbaSums`] in one pass.
pub(crate) fn accumulate(v_cam: &[Vector3<f64>], v_icrs: &[Vector3<f64>], sigma_rad: &[f64]) -> Result<WahbaSums> {
    let n = v_cam.len();
    if v_icrs.len() != n || sigma_rad.len() != n {
        return Err(Error::Shape(format!(
            "v_cam has {n} vectors, v_icrs {} and sigma_rad {}: all three must have the same length",
            v_icrs.len(),
            sigma_rad.len()
        )));
    }
    if n < 2 {
        return Err(Error::TooFewVectors { got: n, need: 2 });
    }
    let mut b = Matrix3::zeros();
    let mut information = Matrix3::zeros();
    let mut weight_sum = 0.0;
    for i in 0..n {
        let (bi, ri, w) = observation(v_cam, v_icrs, sigma_rad, i)?;
        b += (w * bi) * ri.transpose();
        add_information(&mut information, w, &bi);
        weight_sum += w;
    }
    if !weight_sum.is_finite() {
        return Err(Error::invalid("sigma_rad", "too small", "such that sum sigma^-2 is finite"));
    }
    Ok(WahbaSums { b: b / weight_sum, information, weight_sum })
}

/// Wahba's loss `1/2 sum sigma_i^-2 |b_i - R r_i|^2` (dimensionless) of the attitude `r`, optionally writing the
/// per-star residual angles (radians) into `residuals_rad`.
pub(crate) fn loss_and_residuals(
    r: &UnitQuaternion<f64>,
    v_cam: &[Vector3<f64>],
    v_icrs: &[Vector3<f64>],
    sigma_rad: &[f64],
    mut residuals_rad: Option<&mut [f64]>,
) -> Result<f64> {
    let rot = r.to_rotation_matrix();
    let mut loss = 0.0;
    for i in 0..v_cam.len() {
        let (bi, ri, w) = observation(v_cam, v_icrs, sigma_rad, i)?;
        let predicted = rot * ri;
        loss += 0.5 * w * (bi - predicted).norm_squared();
        if let Some(out) = residuals_rad.as_deref_mut() {
            out[i] = angle_between(&bi, &predicted);
        }
    }
    Ok(loss)
}

/// Shuster's sub-results for one reference frame at one `lambda`.
struct Frame {
    s: Matrix3<f64>,
    sigma: f64,
    z: Vector3<f64>,
    kappa: f64,
    delta: f64,
}

impl Frame {
    fn new(b: &Matrix3<f64>) -> Self {
        let s = b + b.transpose();
        let z = Vector3::new(b[(1, 2)] - b[(2, 1)], b[(2, 0)] - b[(0, 2)], b[(0, 1)] - b[(1, 0)]);
        let kappa = s[(1, 1)] * s[(2, 2)] - s[(1, 2)] * s[(2, 1)] + s[(0, 0)] * s[(2, 2)] - s[(0, 2)] * s[(2, 0)]
            + s[(0, 0)] * s[(1, 1)]
            - s[(0, 1)] * s[(1, 0)];
        Frame { s, sigma: b.trace(), z, kappa, delta: s.determinant() }
    }

    /// `gamma = det((lambda + sigma) I - S)`: the principal minor of `lambda I - K` for the scalar component.
    fn gamma(&self, lambda: f64) -> f64 {
        let alpha = lambda * lambda - self.sigma * self.sigma + self.kappa;
        (lambda + self.sigma) * alpha - self.delta
    }

    /// Shuster's (unnormalised) optimal quaternion `(X, gamma)` at `lambda`, scalar last.
    fn x_gamma(&self, lambda: f64) -> (Vector3<f64>, f64) {
        let alpha = lambda * lambda - self.sigma * self.sigma + self.kappa;
        let beta = lambda - self.sigma;
        let sz = self.s * self.z;
        let x = alpha * self.z + beta * sz + self.s * sz;
        (x, self.gamma(lambda))
    }

    /// The Rayleigh quotient `q^T K q` of a unit Shuster quaternion `(v, w)`.
    fn rayleigh(&self, v: &Vector3<f64>, w: f64) -> f64 {
        v.dot(&(self.s * v)) - self.sigma * v.norm_squared() + 2.0 * w * self.z.dot(v) + self.sigma * w * w
    }
}

/// Coefficients of the characteristic polynomial `lambda^4 + p2 lambda^2 + p1 lambda + p0` of `K`.
fn characteristic(f: &Frame) -> (f64, f64, f64) {
    let a = f.sigma * f.sigma - f.kappa;
    let b = f.sigma * f.sigma + f.z.norm_squared();
    let sz = f.s * f.z;
    let c = f.delta + f.z.dot(&sz);
    let d = sz.norm_squared();
    (-(a + b), -c, a * b + c * f.sigma - d)
}

/// The Hamilton quaternion of `R' = A(q_shuster)` for a unit Shuster quaternion `(v, w)`: its conjugate.
fn hamilton_from_shuster(v: &Vector3<f64>, w: f64) -> UnitQuaternion<f64> {
    UnitQuaternion::new_unchecked(Quaternion::new(w, -v.x, -v.y, -v.z))
}

/// Solves Wahba's problem on validated sums: the attitude and `lambda_max`.
pub(crate) fn solve_quest(sums: &WahbaSums) -> Result<(UnitQuaternion<f64>, f64)> {
    let f0 = Frame::new(&sums.b);
    let (p2, p1, p0) = characteristic(&f0);
    let poly = |l: f64| ((l * l + p2) * l + p1) * l + p0;
    let dpoly = |l: f64| (4.0 * l * l + 2.0 * p2) * l + p1;

    // Newton from lambda_0 = sum a_i = 1: f is increasing and convex above lambda_max, so the iterates decrease
    // monotonically onto it. The cap only matters for (nearly) repeated roots, which are refused below anyway.
    let mut lambda = 1.0;
    for _ in 0..100 {
        let d = dpoly(lambda);
        if d.is_nan() || d <= 0.0 {
            break;
        }
        let step = poly(lambda) / d;
        lambda -= step;
        if step.abs() <= 1e-13 {
            break;
        }
    }
    let fp = dpoly(lambda);
    if !(fp.is_finite() && fp / 4.0 >= MIN_EIGEN_GAP) {
        return Err(Error::Degenerate(format!(
            "the largest eigenvalue of Davenport's K is not separated from the next (gap >= {:.3e} not shown, \
             must be >= {MIN_EIGEN_GAP:e}): the observations do not determine a unique attitude",
            fp / 4.0
        )));
    }

    // Method of sequential rotations: pick the reference frame whose scalar component is large.
    let mut frame = f0;
    let mut axis: Option<usize> = None;
    let q4_squared = frame.gamma(lambda) / fp;
    if q4_squared.is_nan() || q4_squared < 0.1 {
        let mut best = f64::NEG_INFINITY;
        for k in 0..3 {
            let mut bk = sums.b;
            for c in 0..3 {
                if c != k {
                    bk.column_mut(c).neg_mut();
                }
            }
            let fk = Frame::new(&bk);
            let g = fk.gamma(lambda);
            if g > best {
                best = g;
                frame = fk;
                axis = Some(k);
            }
        }
    }

    let shuster_unit = |lambda: f64| -> Option<(Vector3<f64>, f64)> {
        let (x, g) = frame.x_gamma(lambda);
        let n = (x.norm_squared() + g * g).sqrt();
        (n > 0.0 && n.is_finite()).then(|| (x / n, g / n))
    };
    let not_found = || Error::Degenerate("QUEST found no attitude (X and gamma both vanish)".to_string());
    let (v, w) = shuster_unit(lambda).ok_or_else(not_found)?;
    let lambda = frame.rayleigh(&v, w);
    let (v, w) = shuster_unit(lambda).ok_or_else(not_found)?;

    let mut q = hamilton_from_shuster(&v, w);
    if let Some(k) = axis {
        // R = R' T_k; T_k, the 180 deg rotation about ICRS axis k, is the Hamilton quaternion (e_k, 0).
        let mut e = [0.0; 3];
        e[k] = 1.0;
        q *= UnitQuaternion::new_unchecked(Quaternion::new(0.0, e[0], e[1], e[2]));
    }
    // Renormalise (rounding only) and canonicalise.
    Ok((canonical(UnitQuaternion::new_normalize(q.into_inner())), lambda))
}

/// QUEST without allocation: the attitude `cam_from_icrs`, its covariance and the loss.
///
/// `v_cam[i]` (camera frame) and `v_icrs[i]` (ICRS) are the same star; they need not be unit length (they are
/// normalised). `sigma_rad[i]` is the 1-sigma error of `v_cam[i]` per axis, radians (catalog and camera errors
/// may be folded in by the caller). See the module docs for the algorithm and the errors.
pub fn quest_estimate(v_cam: &[Vector3<f64>], v_icrs: &[Vector3<f64>], sigma_rad: &[f64]) -> Result<AttitudeEstimate> {
    let sums = accumulate(v_cam, v_icrs, sigma_rad)?;
    let covariance_cam_rad2 = covariance_from_information(&sums.information, sums.weight_sum)?;
    let (cam_from_icrs, lambda_max) = solve_quest(&sums)?;
    let loss = loss_and_residuals(&cam_from_icrs, v_cam, v_icrs, sigma_rad, None)?;
    Ok(AttitudeEstimate { cam_from_icrs, covariance_cam_rad2, loss, lambda_max, n_stars: v_cam.len() })
}

/// QUEST: the attitude `cam_from_icrs` (`v_cam = R v_icrs`), its covariance, the loss and the per-star residuals.
///
/// Same inputs and errors as [`quest_estimate`]; additionally fills [`AttitudeSolution::residuals_rad`].
///
/// ```
/// use nalgebra::{UnitQuaternion, Vector3};
/// use startrack::attitude::quest;
/// use startrack::units::ARCSEC;
/// let truth = UnitQuaternion::from_euler_angles(0.1, -0.2, 0.3);
/// let v_icrs = [Vector3::new(0.0, 0.05, 1.0), Vector3::new(0.04, -0.02, 1.0), Vector3::new(-0.03, 0.0, 1.0)];
/// let v_cam: Vec<_> = v_icrs.iter().map(|r| truth * r).collect();
/// let sol = quest(&v_cam, &v_icrs, &[ARCSEC; 3]).unwrap();
/// assert!(sol.cam_from_icrs.angle_to(&truth) < 1e-12);
/// ```
pub fn quest(v_cam: &[Vector3<f64>], v_icrs: &[Vector3<f64>], sigma_rad: &[f64]) -> Result<AttitudeSolution> {
    let estimate = quest_estimate(v_cam, v_icrs, sigma_rad)?;
    AttitudeSolution::from_estimate(estimate, v_cam, v_icrs, sigma_rad)
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::panic)]
mod tests {
    use super::*;
    use crate::attitude::svd_attitude;
    use crate::units::{ARCSEC, DEG};
    use nalgebra::Unit;

    /// Stars in a small field around `boresight_icrs`-ish directions (fixed, deterministic).
    fn field() -> Vec<Vector3<f64>> {
        [(0.0, 0.0), (3.0, 1.0), (-2.0, 4.0), (1.5, -3.5), (-4.0, -1.0)]
            .iter()
            .map(|&(x, y): &(f64, f64)| Vector3::new((x * DEG).tan(), (y * DEG).tan(), 1.0).normalize())
            .map(|v| UnitQuaternion::from_euler_angles(0.3, -1.1, 2.0) * v)
            .collect()
    }

    fn observe(q: &UnitQuaternion<f64>, v_icrs: &[Vector3<f64>]) -> Vec<Vector3<f64>> {
        v_icrs.iter().map(|r| q * r).collect()
    }

    #[test]
    fn recovers_a_known_rotation_in_the_hamilton_convention() {
        // 90 deg about ICRS +Z: (x, y, z, w) = (0, 0, sin 45, cos 45); +X_icrs -> +Y_cam.
        let h = std::f64::consts::FRAC_1_SQRT_2;
        let truth = UnitQuaternion::new_unchecked(Quaternion::new(h, 0.0, 0.0, h));
        let v_icrs = [Vector3::x(), Vector3::z(), Vector3::new(1.0, 1.0, 1.0)];
        let v_cam = observe(&truth, &v_icrs);
        assert!((v_cam[0] - Vector3::y()).norm() < 1e-15);
        let sol = quest(&v_cam, &v_icrs, &[1.0, 1.0, 1.0]).unwrap();
        assert!((sol.cam_from_icrs.coords - truth.coords).norm() < 1e-14, "{:?}", sol.cam_from_icrs);
        assert!((sol.rotation_matrix() * Vector3::x() - Vector3::y()).norm() < 1e-14);
    }

    #[test]
    fn shuster_matrix_is_the_transpose_of_hamilton() {
        // A(q) = (q4^2 - |q|^2) I + 2 q q^T - 2 q4 [q x] vs the Hamilton matrix of the same four numbers.
        let (v, w): (Vector3<f64>, f64) = (Vector3::new(0.1, -0.5, 0.3), 0.7);
        let n = (v.norm_squared() + w * w).sqrt();
        let (v, w) = (v / n, w / n);
        let shuster =
            (w * w - v.norm_squared()) * Matrix3::identity() + 2.0 * v * v.transpose() - 2.0 * w * v.cross_matrix();
        let hamilton = UnitQuaternion::new_unchecked(Quaternion::new(w, v.x, v.y, v.z)).to_rotation_matrix();
        assert!((shuster - hamilton.matrix().transpose()).amax() < 1e-15);
        assert!((hamilton_from_shuster(&v, w).to_rotation_matrix().matrix() - shuster).amax() < 1e-15);
    }

    #[test]
    fn noise_free_recovery_including_half_turns() {
        let v_icrs = field();
        let sigma = [ARCSEC; 5];
        let axes =
            [Vector3::x(), Vector3::y(), Vector3::z(), Vector3::new(1.0, -2.0, 0.5), Vector3::new(0.0, 1.0, 1.0)];
        for axis in axes {
            for angle in [0.0, 1e-9, 0.5, 2.0, 179.0 * DEG, 180.0 * DEG - 1e-9, 180.0 * DEG] {
                let truth = UnitQuaternion::from_axis_angle(&Unit::new_normalize(axis), angle);
                let sol = quest(&observe(&truth, &v_icrs), &v_icrs, &sigma).unwrap();
                let err = sol.cam_from_icrs.angle_to(&truth);
                assert!(err < 1e-12, "axis {axis:?} angle {angle}: error {err:e} rad");
                assert!(sol.cam_from_icrs.w >= 0.0);
                assert!(sol.rms_residual_rad < 1e-12);
                assert!(sol.loss < 1e-6, "loss {}", sol.loss);
            }
        }
    }

    #[test]
    fn two_close_stars_keep_full_precision() {
        // Two stars 0.5 deg apart: the narrowest gap that the Rayleigh step is there for.
        let v_icrs = [Vector3::new(0.0, 0.0, 1.0), Vector3::new((0.5 * DEG).tan(), 0.0, 1.0)];
        for angle in [0.3, 1.7, 3.0] {
            let truth = UnitQuaternion::from_axis_angle(&Unit::new_normalize(Vector3::new(0.3, 1.0, -0.2)), angle);
            let v_cam = observe(&truth, &v_icrs);
            let q = quest(&v_cam, &v_icrs, &[ARCSEC; 2]).unwrap().cam_from_icrs;
            let s = svd_attitude(&v_cam, &v_icrs, &[ARCSEC; 2]).unwrap().cam_from_icrs;
            assert!(q.angle_to(&truth) < 1e-11, "quest {:e}", q.angle_to(&truth));
            assert!(s.angle_to(&truth) < 1e-11, "svd {:e}", s.angle_to(&truth));
        }
    }

    #[test]
    fn loss_and_residuals_are_what_they_say() {
        let v_icrs = field();
        let truth = UnitQuaternion::from_euler_angles(0.2, 0.1, -0.4);
        let mut v_cam = observe(&truth, &v_icrs);
        // Displace star 2 by 10 arcsec: it carries most of the residual.
        let d = 10.0 * ARCSEC;
        let perp = v_cam[2].cross(&Vector3::z()).normalize();
        v_cam[2] = UnitQuaternion::from_axis_angle(&Unit::new_normalize(perp), d) * v_cam[2];
        let sigma = [ARCSEC; 5];
        let sol = quest(&v_cam, &v_icrs, &sigma).unwrap();
        assert_eq!(sol.residuals_rad.len(), 5);
        let max = sol.residuals_rad.iter().cloned().fold(0.0, f64::max);
        assert_eq!(sol.residuals_rad.iter().position(|&r| r == max), Some(2));
        assert!(max > 0.5 * d && max < d);
        let rms = (sol.residuals_rad.iter().map(|r| r * r).sum::<f64>() / 5.0).sqrt();
        assert!((sol.rms_residual_rad - rms).abs() < 1e-18);
        // loss = 1/2 sum (residual / sigma)^2 (chord = angle to 1e-10 relative here), and lambda = 1 - loss / W.
        let loss: f64 = sol.residuals_rad.iter().map(|r| 0.5 * (r / ARCSEC).powi(2)).sum();
        assert!((sol.loss / loss - 1.0).abs() < 1e-8);
        let w = 5.0 / (ARCSEC * ARCSEC);
        assert!(((1.0 - sol.lambda_max) * w / sol.loss - 1.0).abs() < 1e-3);
    }

    #[test]
    fn unnormalised_inputs_are_normalised() {
        let v_icrs = field();
        let truth = UnitQuaternion::from_euler_angles(1.0, 0.5, -2.0);
        let v_cam: Vec<_> =
            observe(&truth, &v_icrs).iter().enumerate().map(|(i, v)| v * (1.0 + i as f64 * 7.0)).collect();
        let v_icrs_scaled: Vec<_> = v_icrs.iter().map(|v| v * 1e3).collect();
        let sol = quest(&v_cam, &v_icrs_scaled, &[ARCSEC; 5]).unwrap();
        assert!(sol.cam_from_icrs.angle_to(&truth) < 1e-12);
    }

    #[test]
    fn bad_inputs_are_errors_naming_the_field() {
        let v_icrs = field();
        let v_cam = observe(&UnitQuaternion::identity(), &v_icrs);
        let sigma = [ARCSEC; 5];
        let field_of = |e: Result<AttitudeSolution>| match e {
            Err(Error::InvalidParameter { field, .. }) => field,
            other => panic!("expected InvalidParameter, got {other:?}"),
        };
        assert!(matches!(quest(&v_cam[..1], &v_icrs[..1], &sigma[..1]), Err(Error::TooFewVectors { got: 1, need: 2 })));
        assert!(matches!(quest(&[], &[], &[]), Err(Error::TooFewVectors { got: 0, .. })));
        assert!(matches!(quest(&v_cam, &v_icrs[..4], &sigma), Err(Error::Shape(_))));
        assert!(matches!(quest(&v_cam, &v_icrs, &sigma[..3]), Err(Error::Shape(_))));
        for (k, bad) in [(0, 0.0), (1, -1.0), (2, f64::NAN), (3, f64::INFINITY), (4, 1e-200)] {
            let mut s = sigma;
            s[k] = bad;
            assert_eq!(field_of(quest(&v_cam, &v_icrs, &s)), format!("sigma_rad[{k}]"));
        }
        let mut c = v_cam.clone();
        c[3] = Vector3::new(f64::NAN, 0.0, 1.0);
        assert_eq!(field_of(quest(&c, &v_icrs, &sigma)), "v_cam[3]");
        c[3] = Vector3::zeros();
        assert_eq!(field_of(quest(&c, &v_icrs, &sigma)), "v_cam[3]");
        let mut r = v_icrs.clone();
        r[1] = Vector3::new(0.0, f64::INFINITY, 1.0);
        assert_eq!(field_of(quest(&v_cam, &r, &sigma)), "v_icrs[1]");
        // All vectors parallel (and antiparallel): no attitude.
        let b = Vector3::new(0.2, 0.1, 1.0);
        assert!(matches!(quest(&[b, b, b], &[b, b, b], &[ARCSEC; 3]), Err(Error::Degenerate(_))));
        assert!(matches!(quest(&[b, -b], &[b, -b], &[ARCSEC; 2]), Err(Error::Degenerate(_))));
        assert!(matches!(quest_estimate(&[b, b], &[b, b], &[ARCSEC; 2]), Err(Error::Degenerate(_))));
    }

    #[test]
    fn observations_that_fit_no_rotation_are_degenerate() {
        // A mirror image: the camera sees the reflection of the catalog pattern through the x-z plane, with a
        // symmetric pattern such that two rotations fit equally well (B has two equal singular values, det < 0).
        let v_icrs = [Vector3::new(1.0, 0.0, 0.0), Vector3::new(0.0, 1.0, 0.0)];
        let v_cam = [Vector3::new(1.0, 0.0, 0.0), Vector3::new(0.0, -1.0, 0.0)];
        let _ = quest(&v_cam, &v_icrs, &[1.0, 1.0]); // must not panic; two orthogonal vectors do fit a rotation
        let v_icrs = [Vector3::x(), Vector3::y(), Vector3::z()];
        let v_cam = [Vector3::x(), Vector3::y(), -Vector3::z()];
        assert!(matches!(quest(&v_cam, &v_icrs, &[1.0; 3]), Err(Error::Degenerate(_))));
        assert!(matches!(svd_attitude(&v_cam, &v_icrs, &[1.0; 3]), Err(Error::Degenerate(_))));
    }
}
