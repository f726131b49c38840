//! Quaternion <-> rotation matrix conversions with validation, for callers (and bindings) that hand in raw numbers.
//!
//! Inside the crate an attitude is a nalgebra [`UnitQuaternion`] (Hamilton algebra, stored `(x, y, z, w)`), which is
//! a rotation by construction. At the edges a quaternion arrives as four floats `(x, y, z, w)` and a matrix as nine;
//! these functions check that they really describe a rotation before converting.
//!
//! Tolerances (both stated in [`ROTATION_TOLERANCE`]): a quaternion must have norm `1 +- 1e-6` (it is then
//! normalised); a matrix must satisfy `max |M^T M - I| <= 1e-6` and `det M > 0` (a reflection is not a rotation).
//! The slack accepts numbers that went through `float32` or a text file with 7 significant digits; anything further
//! off is a mistake (a transposed or scaled matrix, Euler angles passed as a quaternion) and is refused.
//!
//! Algorithm: matrix -> quaternion by the branch-on-largest-diagonal method (Shepperd 1978, as nalgebra's
//! `from_rotation_matrix`), then normalised; the result is within `~1e-6` of the nearest rotation when the input is
//! at the tolerance, exact to rounding for an orthonormal input. Output quaternions are canonicalised to `w >= 0`.

use nalgebra::{Matrix3, Quaternion, Rotation3, UnitQuaternion};

use super::pointing::canonical;
use crate::error::{Error, Result};

/// How far from a rotation an input may be: `| |q| - 1 |` for a quaternion, `max |M^T M - I|` for a matrix.
pub const ROTATION_TOLERANCE: f64 = 1e-6;

/// The unit quaternion from scalar-last components `(x, y, z, w)` (Hamilton), canonicalised to `w >= 0`.
///
/// Errors: a non-finite component -> [`Error::InvalidParameter`] naming `q_xyzw[i]`; a norm further than
/// [`ROTATION_TOLERANCE`] from 1 -> [`Error::NotARotation`].
pub fn quaternion_from_xyzw(q_xyzw: [f64; 4]) -> Result<UnitQuaternion<f64>> {
    for (i, c) in q_xyzw.iter().enumerate() {
        if !c.is_finite() {
            return Err(Error::invalid(format!("q_xyzw[{i}]"), c, "finite"));
        }
    }
    let [x, y, z, w] = q_xyzw;
    let q = Quaternion::new(w, x, y, z);
    let n = q.norm();
    if (n - 1.0).abs() > ROTATION_TOLERANCE {
        return Err(Error::NotARotation(format!(
            "quaternion (x, y, z, w) = ({x}, {y}, {z}, {w}) has norm {n}, must be 1 within {ROTATION_TOLERANCE:e}"
        )));
    }
    Ok(canonical(UnitQuaternion::new_normalize(q)))
}

/// Scalar-last components `(x, y, z, w)` of a unit quaternion, canonicalised to `w >= 0`.
pub fn xyzw_from_quaternion(q: &UnitQuaternion<f64>) -> [f64; 4] {
    let c = canonical(*q);
    [c.i, c.j, c.k, c.w]
}

/// The rotation matrix of a unit quaternion (Hamilton: `R v` = `q v q*`).
pub fn rotation_matrix_from_quaternion(q: &UnitQuaternion<f64>) -> Matrix3<f64> {
    q.to_rotation_matrix().into_inner()
}

/// The unit quaternion (canonical, `w >= 0`) of a rotation matrix, after checking that it is one.
///
/// Errors: a non-finite entry -> [`Error::InvalidParameter`] naming `matrix[r][c]`; `max |M^T M - I|` above
/// [`ROTATION_TOLERANCE`] or `det M <= 0` -> [`Error::NotARotation`] with the measured defect.
pub fn quaternion_from_rotation_matrix(m: &Matrix3<f64>) -> Result<UnitQuaternion<f64>> {
    for r in 0..3 {
        for c in 0..3 {
            if !m[(r, c)].is_finite() {
                return Err(Error::invalid(format!("matrix[{r}][{c}]"), m[(r, c)], "finite"));
            }
        }
    }
    let defect = (m.transpose() * m - Matrix3::identity()).amax();
    if defect > ROTATION_TOLERANCE {
        return Err(Error::NotARotation(format!(
            "max |M^T M - I| = {defect:.3e}, must be <= {ROTATION_TOLERANCE:e} (the matrix is not orthonormal)"
        )));
    }
    let det = m.determinant();
    if det <= 0.0 {
        return Err(Error::NotARotation(format!("det M = {det}, must be +1 (the matrix is a reflection)")));
    }
    let q = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(*m));
    Ok(canonical(UnitQuaternion::new_normalize(q.into_inner())))
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::panic)]
mod tests {
    use super::*;
    use nalgebra::Vector3;
    use proptest::prelude::*;

    fn arb_quaternion() -> impl Strategy<Value = UnitQuaternion<f64>> {
        (-1.0f64..1.0, -1.0f64..1.0, -1.0f64..1.0, -1.0f64..1.0)
            .prop_filter("non-degenerate", |(x, y, z, w)| x * x + y * y + z * z + w * w > 1e-3)
            .prop_map(|(x, y, z, w)| UnitQuaternion::new_normalize(Quaternion::new(w, x, y, z)))
    }

    #[test]
    fn xyzw_order_is_scalar_last_and_hamilton() {
        // 90 deg about +Z: (x, y, z, w) = (0, 0, sin 45, cos 45) maps +X to +Y (Hamilton, active).
        let h = std::f64::consts::FRAC_1_SQRT_2;
        let q = quaternion_from_xyzw([0.0, 0.0, h, h]).unwrap();
        assert!((q * Vector3::x() - Vector3::y()).norm() < 1e-15);
        let m = rotation_matrix_from_quaternion(&q);
        assert!((m * Vector3::x() - Vector3::y()).norm() < 1e-15);
        assert_eq!(xyzw_from_quaternion(&q), [0.0, 0.0, h, h]);
    }

    #[test]
    fn canonicalises_to_non_negative_w() {
        let q = quaternion_from_xyzw([0.0, 0.6, 0.0, -0.8]).unwrap();
        assert_eq!(xyzw_from_quaternion(&q), [-0.0, -0.6, -0.0, 0.8]);
    }

    #[test]
    fn bad_quaternions_are_refused() {
        assert!(matches!(quaternion_from_xyzw([0.0, f64::NAN, 0.0, 1.0]),
            Err(Error::InvalidParameter { field, .. }) if field == "q_xyzw[1]"));
        assert!(matches!(quaternion_from_xyzw([0.0, 0.0, 0.0, 0.0]), Err(Error::NotARotation(_))));
        assert!(matches!(quaternion_from_xyzw([0.0, 0.0, 0.0, 1.001]), Err(Error::NotARotation(_))));
        // Within the tolerance: accepted and normalised.
        let q = quaternion_from_xyzw([0.0, 0.0, 0.0, 1.0 + 5e-7]).unwrap();
        assert!((q.norm() - 1.0).abs() < 1e-15);
    }

    #[test]
    fn bad_matrices_are_refused() {
        let mut m = Matrix3::identity();
        m[(1, 2)] = f64::INFINITY;
        assert!(matches!(quaternion_from_rotation_matrix(&m),
            Err(Error::InvalidParameter { field, .. }) if field == "matrix[1][2]"));
        assert!(matches!(quaternion_from_rotation_matrix(&(2.0 * Matrix3::identity())), Err(Error::NotARotation(_))));
        let reflection = Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, -1.0));
        assert!(
            matches!(quaternion_from_rotation_matrix(&reflection), Err(Error::NotARotation(m)) if m.contains("det"))
        );
        let sheared = Matrix3::new(1.0, 1e-5, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0);
        assert!(matches!(quaternion_from_rotation_matrix(&sheared), Err(Error::NotARotation(_))));
    }

    proptest! {
        #[test]
        fn quaternion_matrix_round_trip(q in arb_quaternion()) {
            let m = rotation_matrix_from_quaternion(&q);
            let back = quaternion_from_rotation_matrix(&m).unwrap();
            prop_assert!(back.w >= 0.0);
            prop_assert!(back.angle_to(&q) < 1e-14);
            let xyzw = xyzw_from_quaternion(&q);
            let again = quaternion_from_xyzw(xyzw).unwrap();
            prop_assert!((again.coords - back.coords).norm() < 1e-14);
        }
    }
}
