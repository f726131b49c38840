//! Motion smear: where a star moves on the focal plane while the camera rotates during the exposure.
//!
//! # Algorithm
//!
//! For a camera turning at the constant body rate `omega_cam_rad_s` (expressed in the camera frame), a fixed
//! inertial direction seen from the camera obeys `dv_cam/dt = -omega x v_cam`, so
//! `v_cam(t) = Rot(-omega t) v_cam(0)`. The start and end positions are the camera model's projections
//! ([`startrack::camera::Camera::ray_to_pixel`]) of `v_cam` at the start and the end of the exposure; the
//! renderer draws a straight path between them. The helpers take the attitude at mid-exposure, so the smear
//! is centred on the star's mid-exposure position.
//!
//! # Caveats
//!
//! The true image path is a conic, not a straight line; the difference (the sagitta) is about
//! `F (omega T)^2 tan(theta) / 8` px for a field angle `theta`, negligible for star-tracker rates.

use nalgebra::{UnitQuaternion, Vector3};
use startrack::camera::Camera;

use crate::error::{Result, SimError, require_positive};

fn check_rate(omega_cam_rad_s: &Vector3<f64>, exposure_s: f64) -> Result<()> {
    require_positive("exposure_s", exposure_s)?;
    for (name, v) in [
        ("omega_cam_rad_s.x", omega_cam_rad_s.x),
        ("omega_cam_rad_s.y", omega_cam_rad_s.y),
        ("omega_cam_rad_s.z", omega_cam_rad_s.z),
    ] {
        if !v.is_finite() {
            return Err(SimError::invalid(name, v, "finite"));
        }
    }
    Ok(())
}

/// Start and end pixel positions of a star imaged at `mid_px` at mid-exposure, for a camera turning at
/// `omega_cam_rad_s` (rad/s, camera frame) during `exposure_s`.
pub fn smear_path_px(
    camera: &Camera,
    mid_px: [f64; 2],
    omega_cam_rad_s: &Vector3<f64>,
    exposure_s: f64,
) -> Result<([f64; 2], [f64; 2])> {
    check_rate(omega_cam_rad_s, exposure_s)?;
    let v_mid = camera.pixel_to_ray(mid_px)?;
    path_from_v_mid(camera, &v_mid, omega_cam_rad_s, exposure_s)
}

/// Start and end pixel positions of the star of ICRS direction `v_icrs`, for the attitude `cam_from_icrs` at
/// mid-exposure and the body rate `omega_cam_rad_s` (rad/s, camera frame) during `exposure_s`.
pub fn smear_path_icrs(
    camera: &Camera,
    cam_from_icrs: &UnitQuaternion<f64>,
    v_icrs: &Vector3<f64>,
    omega_cam_rad_s: &Vector3<f64>,
    exposure_s: f64,
) -> Result<([f64; 2], [f64; 2])> {
    check_rate(omega_cam_rad_s, exposure_s)?;
    let v_mid = cam_from_icrs * v_icrs;
    path_from_v_mid(camera, &v_mid, omega_cam_rad_s, exposure_s)
}

fn path_from_v_mid(
    camera: &Camera,
    v_mid: &Vector3<f64>,
    omega: &Vector3<f64>,
    exposure_s: f64,
) -> Result<([f64; 2], [f64; 2])> {
    let half = 0.5 * exposure_s;
    let start = UnitQuaternion::from_scaled_axis(omega * half) * v_mid;
    let end = UnitQuaternion::from_scaled_axis(-omega * half) * v_mid;
    Ok((camera.ray_to_pixel(&start)?, camera.ray_to_pixel(&end)?))
}

#[cfg(test)]
#[allow(clippy::expect_used, clippy::unwrap_used)]
mod tests {
    use super::*;
    use startrack::camera::CameraParams;

    #[test]
    fn cross_boresight_rate_moves_a_centre_star_by_f_tan_omega_t() {
        let cam = Camera::new(CameraParams::pinhole(1024, 1024, 2000.0)).expect("camera");
        let omega = Vector3::new(0.0, 0.01, 0.0); // about +Y: the scene moves along X
        let (s, e) = smear_path_px(&cam, [512.0, 512.0], &omega, 0.5).expect("path");
        let expect = 2.0 * 2000.0 * (0.01f64 * 0.25).tan();
        assert!(((e[0] - s[0]).abs() - expect).abs() < 1e-9, "{s:?} {e:?}");
        assert!((e[1] - s[1]).abs() < 1e-9);
        assert!((0.5 * (s[0] + e[0]) - 512.0).abs() < 1e-9);
        // Rotating the camera about +Y moves +X toward +Z: stars drift toward -X.
        assert!(e[0] < s[0]);
    }

    #[test]
    fn icrs_and_pixel_forms_agree() {
        let cam = Camera::new(CameraParams::pinhole(640, 480, 900.0)).expect("camera");
        let q = UnitQuaternion::from_euler_angles(0.3, -0.2, 1.1);
        let v_cam = cam.pixel_to_ray([100.0, 400.0]).expect("ray");
        let v_icrs = q.inverse() * v_cam;
        let omega = Vector3::new(0.002, -0.003, 0.01);
        let a = smear_path_px(&cam, [100.0, 400.0], &omega, 0.2).expect("px");
        let b = smear_path_icrs(&cam, &q, &v_icrs, &omega, 0.2).expect("icrs");
        for k in 0..2 {
            assert!((a.0[k] - b.0[k]).abs() < 1e-9 && (a.1[k] - b.1[k]).abs() < 1e-9);
        }
        assert!(smear_path_px(&cam, [1.0, 1.0], &omega, 0.0).is_err());
    }
}
