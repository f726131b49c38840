//! Star scenes from the fuzzer's bytes: an attitude, a camera near a plausible one, and the catalog stars it
//! sees, as centroids (for the solver) or as pixels (for the tracker).

use arbitrary::{Result, Unstructured};
use nalgebra::UnitQuaternion;
use startrack::attitude::pointing::{Pointing, cam_from_icrs_from_pointing};
use startrack::camera::{BrownConrady, Camera, CameraParams, FocalPlaneTilt};
use startrack::catalog::Catalog;
use startrack::field::{FieldStar, stars_in_field};
use startrack::units::DEG;

use crate::pick::{f64_in, f64_near};

/// An attitude anywhere on the sky (a valid one: the angles are drawn finite).
pub fn attitude(u: &mut Unstructured<'_>) -> Result<UnitQuaternion<f64>> {
    let t = |u: &mut Unstructured<'_>| -> Result<f64> { Ok(f64::from(u.arbitrary::<u16>()?) / 65535.0) };
    let p = Pointing {
        ra_rad: t(u)? * 360.0 * DEG,
        dec_rad: (t(u)? * 180.0 - 90.0) * DEG,
        roll_rad: (t(u)? * 360.0 - 180.0) * DEG,
    };
    Ok(cam_from_icrs_from_pointing(&p).unwrap_or_else(|_| UnitQuaternion::identity()))
}

/// Camera parameters near `base`: each field kept, nudged, or replaced by anything (incl. NaN and zero).
pub fn camera_params_near(u: &mut Unstructured<'_>, base: &CameraParams) -> Result<CameraParams> {
    let side = |u: &mut Unstructured<'_>, v: u32| -> Result<u32> {
        Ok(match u.int_in_range(0u8..=7)? {
            0..=5 => v,
            6 => u.int_in_range(0..=4096)?,
            _ => u.arbitrary()?,
        })
    };
    let small = |u: &mut Unstructured<'_>, range: f64| -> Result<f64> {
        Ok(match u.int_in_range(0u8..=3)? {
            0 | 1 => 0.0,
            2 => f64_in(u, -range, range)?,
            _ => f64_near(u, range)?,
        })
    };
    Ok(CameraParams {
        width_px: side(u, base.width_px)?,
        height_px: side(u, base.height_px)?,
        focal_length_px: f64_near(u, base.focal_length_px)?,
        principal_point_px: [f64_near(u, base.principal_point_px[0])?, f64_near(u, base.principal_point_px[1])?],
        distortion: BrownConrady {
            k1: small(u, 0.2)?,
            k2: small(u, 0.05)?,
            k3: small(u, 0.01)?,
            p1: small(u, 0.001)?,
            p2: small(u, 0.001)?,
        },
        tilt: FocalPlaneTilt { about_x_rad: small(u, 0.05)?, about_y_rad: small(u, 0.05)? },
    })
}

/// A centred pinhole camera of `width_px` x `height_px` with `fov_x_rad` across the width.
pub fn pinhole(width_px: u32, height_px: u32, fov_x_rad: f64) -> Option<Camera> {
    let f = startrack::camera::focal_length_px_from_fov(fov_x_rad, f64::from(width_px)).ok()?;
    Camera::new(CameraParams::pinhole(width_px, height_px, f)).ok()
}

/// The catalog stars `camera` sees at `q` (brightest first), V <= `mag_limit_v`; empty if the query fails.
pub fn field(catalog: &Catalog, camera: &Camera, q: &UnitQuaternion<f64>, mag_limit_v: f64) -> Vec<FieldStar> {
    stars_in_field(catalog, camera, q, Some(mag_limit_v)).unwrap_or_default()
}
