//! Boresight RA/Dec and roll <-> the attitude quaternion `cam_from_icrs`.
//!
//! Definitions (also `docs/conventions.md`):
//! - boresight: the camera +Z axis expressed in ICRS, `b = R^T (0, 0, 1)`; RA in `[0, 2 pi)`, Dec in
//!   `[-pi/2, pi/2]`.
//! - roll: the angle of celestial north (the tangent at the boresight toward the north celestial pole) from
//!   image up (the -Y camera axis, toward decreasing row), counter-clockwise as the image is displayed (rows
//!   downward), in `(-pi, pi]`. Roll 0: north up and, the image being a sky view, east to the left. This is the
//!   convention of tetra3 and of `shared/data/sky-images/reference.tsv`.
//!
//! At the celestial poles north is undefined; there roll is measured from the ICRS +X axis's tangent direction
//! (the limit along RA = 180 deg), a documented choice that keeps the functions total.

use nalgebra::{Matrix3, Rotation3, UnitQuaternion, Vector3};

use crate::error::{Result, require_finite};

/// Boresight direction and roll of an attitude.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pointing {
    /// Right ascension of the boresight, radians, in `[0, 2 pi)`.
    pub ra_rad: f64,
    /// Declination of the boresight, radians, in `[-pi/2, pi/2]`.
    pub dec_rad: f64,
    /// Roll: celestial north from image up, counter-clockwise as displayed, radians, in `(-pi, pi]`.
    pub roll_rad: f64,
}

/// Returns `q` or `-q`, whichever has `w >= 0` (the same rotation).
pub fn canonical(q: UnitQuaternion<f64>) -> UnitQuaternion<f64> {
    if q.w < 0.0 { UnitQuaternion::new_unchecked(-q.into_inner()) } else { q }
}

/// Local north and east unit vectors (ICRS) at a direction given by RA/Dec, radians.
pub fn north_east_icrs(ra_rad: f64, dec_rad: f64) -> (Vector3<f64>, Vector3<f64>) {
    let (sr, cr) = ra_rad.sin_cos();
    let (sd, cd) = dec_rad.sin_cos();
    (Vector3::new(-sd * cr, -sd * sr, cd), Vector3::new(-sr, cr, 0.0))
}

/// The unit vector (ICRS) of a direction given by RA/Dec in radians.
pub fn unit_vector_from_ra_dec(ra_rad: f64, dec_rad: f64) -> Vector3<f64> {
    let (sr, cr) = ra_rad.sin_cos();
    let (sd, cd) = dec_rad.sin_cos();
    Vector3::new(cd * cr, cd * sr, sd)
}

/// RA in `[0, 2 pi)` and Dec in `[-pi/2, pi/2]` (radians) of a non-zero vector.
pub fn ra_dec_from_vector(v: &Vector3<f64>) -> (f64, f64) {
    let ra = v.y.atan2(v.x).rem_euclid(std::f64::consts::TAU);
    let dec = v.z.atan2(v.x.hypot(v.y));
    (ra, dec)
}

/// The attitude `cam_from_icrs` whose boresight points at `(ra, dec)` with the given roll (all radians).
///
/// Errors with [`crate::Error::InvalidParameter`] when an angle is not finite.
pub fn cam_from_icrs_from_pointing(p: &Pointing) -> Result<UnitQuaternion<f64>> {
    require_finite("ra_rad", p.ra_rad)?;
    require_finite("dec_rad", p.dec_rad)?;
    require_finite("roll_rad", p.roll_rad)?;
    let b = unit_vector_from_ra_dec(p.ra_rad, p.dec_rad);
    let (n, e) = north_east_icrs(p.ra_rad, p.dec_rad);
    let (sr, cr) = p.roll_rad.sin_cos();
    // Camera axes expressed in ICRS: image right (+X) and image down (+Y), given north at `roll` CCW from up.
    let x_cam = -sr * n - cr * e;
    let y_cam = -cr * n + sr * e;
    let m = Matrix3::from_rows(&[x_cam.transpose(), y_cam.transpose(), b.transpose()]);
    Ok(canonical(UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(m))))
}

/// Boresight RA/Dec and roll of the attitude `cam_from_icrs`.
pub fn pointing_from_cam_from_icrs(cam_from_icrs: &UnitQuaternion<f64>) -> Pointing {
    let r = cam_from_icrs.to_rotation_matrix();
    let b = r.inverse() * Vector3::z();
    let (ra_rad, dec_rad) = ra_dec_from_vector(&b);
    let north_icrs = if b.x.hypot(b.y) > 1e-12 {
        north_east_icrs(ra_rad, dec_rad).0
    } else {
        // At a pole: the limit of north along RA = 180 deg, i.e. toward +X (north pole) or -X (south pole).
        Vector3::new(b.z.signum(), 0.0, 0.0)
    };
    let n_cam = r * north_icrs;
    let roll_rad = (-n_cam.x).atan2(-n_cam.y);
    Pointing { ra_rad, dec_rad, roll_rad }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::units::{ARCSEC, DEG};
    use proptest::prelude::*;

    #[test]
    fn roll_zero_puts_north_up_and_east_left() {
        let q = cam_from_icrs_from_pointing(&Pointing { ra_rad: 0.0, dec_rad: 0.0, roll_rad: 0.0 }).unwrap();
        let north_cam = q * Vector3::z();
        let east_cam = q * Vector3::y();
        assert!((north_cam - Vector3::new(0.0, -1.0, 0.0)).norm() < 1e-15);
        assert!((east_cam - Vector3::new(-1.0, 0.0, 0.0)).norm() < 1e-15);
        assert!((q * Vector3::x() - Vector3::z()).norm() < 1e-15);
    }

    #[test]
    fn roll_ninety_puts_north_left() {
        let q = cam_from_icrs_from_pointing(&Pointing { ra_rad: 1.0, dec_rad: 0.3, roll_rad: 90.0 * DEG }).unwrap();
        let (n, _) = north_east_icrs(1.0, 0.3);
        assert!((q * n - Vector3::new(-1.0, 0.0, 0.0)).norm() < 1e-12);
    }

    #[test]
    fn non_finite_angle_is_an_error() {
        let e = cam_from_icrs_from_pointing(&Pointing { ra_rad: f64::NAN, dec_rad: 0.0, roll_rad: 0.0 });
        assert!(matches!(e, Err(crate::Error::InvalidParameter { field, .. }) if field == "ra_rad"));
    }

    proptest! {
        #[test]
        fn pointing_round_trip(ra in 0.0..std::f64::consts::TAU, dec in -1.55f64..1.55, roll in -3.1f64..3.1) {
            let q = cam_from_icrs_from_pointing(&Pointing { ra_rad: ra, dec_rad: dec, roll_rad: roll }).unwrap();
            prop_assert!(q.w >= 0.0);
            let p = pointing_from_cam_from_icrs(&q);
            let dra = (p.ra_rad - ra + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI;
            prop_assert!(dra.abs() * dec.cos() < 1e-6 * ARCSEC);
            prop_assert!((p.dec_rad - dec).abs() < 1e-6 * ARCSEC);
            prop_assert!((p.roll_rad - roll).abs() < 1e-6 * ARCSEC);
        }
    }
}
