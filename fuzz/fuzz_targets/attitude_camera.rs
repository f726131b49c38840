//! The attitude and camera entry points the bindings expose: QUEST and the SVD oracle on arbitrary vectors
//! and sigmas (any length, zero, parallel, NaN/inf), quaternion and matrix conversions, pointings, and the
//! camera model (any parameters; pixel <-> ray on any point, FOV <-> focal length). Must never panic; a
//! successful estimate must be a finite rotation.
#![no_main]

use arbitrary::{Result, Unstructured};
use libfuzzer_sys::fuzz_target;
use nalgebra::{Matrix3, Vector3};
use startrack::attitude::pointing::{Pointing, cam_from_icrs_from_pointing, pointing_from_cam_from_icrs};
use startrack::attitude::rotation::{quaternion_from_rotation_matrix, quaternion_from_xyzw};
use startrack::attitude::{quest, svd_attitude};
use startrack::camera::{Camera, CameraParams, focal_length_px_from_fov, fov_from_focal_length_px};
use startrack::units::DEG;
use startrack_fuzz::pick::{f64_in, f64_near};
use startrack_fuzz::scene::{attitude, camera_params_near};

fn unitish(u: &mut Unstructured<'_>) -> Result<Vector3<f64>> {
    Ok(Vector3::new(f64_near(u, 0.1)?, f64_near(u, -0.05)?, f64_near(u, 1.0)?))
}

fn attitude_part(u: &mut Unstructured<'_>) -> Result<()> {
    let truth = attitude(u)?;
    let n = u.int_in_range(0..=12)?;
    let mut v_icrs = Vec::with_capacity(n);
    let mut v_cam = Vec::with_capacity(n);
    for _ in 0..n {
        let r = unitish(u)?;
        v_icrs.push(r);
        v_cam.push(if u.ratio(3u8, 4)? { truth * r } else { unitish(u)? });
    }
    if u.ratio(1u8, 8)? {
        v_cam.truncate(u.int_in_range(0..=n)?);
    }
    let m = if u.ratio(1u8, 8)? { u.int_in_range(0..=n + 1)? } else { n };
    let sigma: Vec<f64> = (0..m).map(|_| f64_near(u, 1e-5)).collect::<Result<_>>()?;
    for sol in [quest(&v_cam, &v_icrs, &sigma), svd_attitude(&v_cam, &v_icrs, &sigma)].into_iter().flatten() {
        assert!(sol.cam_from_icrs.coords.iter().all(|c| c.is_finite()), "non-finite attitude {sol:?}");
        let _ = sol.pointing();
    }
    let q = [f64_near(u, 0.1)?, f64_near(u, 0.2)?, f64_near(u, 0.3)?, f64_near(u, 0.9)?];
    if let Ok(q) = quaternion_from_xyzw(q) {
        let _ = pointing_from_cam_from_icrs(&q);
    }
    let mut mat = Matrix3::identity();
    for k in 0..u.int_in_range(0..=9)? {
        mat[k % 9] = f64_near(u, mat[k % 9])?;
    }
    let _ = quaternion_from_rotation_matrix(&mat);
    let p = Pointing { ra_rad: f64_near(u, 1.0)?, dec_rad: f64_near(u, 0.5)?, roll_rad: f64_near(u, 0.2)? };
    let _ = cam_from_icrs_from_pointing(&p);
    Ok(())
}

fn camera_part(u: &mut Unstructured<'_>) -> Result<()> {
    let base = CameraParams::pinhole(1024, 768, 3000.0);
    let params = camera_params_near(u, &base)?;
    let _ = focal_length_px_from_fov(f64_near(u, 15.0 * DEG)?, f64_near(u, 1024.0)?);
    let _ = fov_from_focal_length_px(f64_near(u, 3000.0)?, f64_near(u, 1024.0)?);
    let Ok(cam) = Camera::new(params) else { return Ok(()) };
    let (w, h) = (f64::from(cam.width_px()), f64::from(cam.height_px()));
    let mut pts = Vec::new();
    for _ in 0..u.int_in_range(0..=16)? {
        pts.push([f64_in(u, -0.5 * w, 1.5 * w)?, f64_in(u, -0.5 * h, 1.5 * h)?]);
    }
    for p in &pts {
        if let Ok(v) = cam.pixel_to_ray(*p) {
            assert!(v.iter().all(|c| c.is_finite()), "non-finite ray {v:?} for {p:?}");
            if let Ok(q) = cam.ray_to_pixel(&v) {
                assert!(q.iter().all(|c| c.is_finite()), "non-finite pixel {q:?} for ray {v:?}");
            }
        }
    }
    let mut rays = Vec::new();
    cam.pixels_to_rays(&pts, &mut rays);
    let mut back = Vec::new();
    cam.rays_to_pixels(&rays, &mut back);
    let _ = (cam.fov_x_rad(), cam.fov_y_rad(), cam.max_field_angle_rad());
    let v = Vector3::new(f64_near(u, 0.1)?, f64_near(u, 0.1)?, f64_near(u, 1.0)?);
    if let Ok(q) = cam.ray_to_pixel(&v) {
        assert!(q.iter().all(|c| c.is_finite()), "non-finite pixel {q:?} for ray {v:?}");
    }
    Ok(())
}

fn run(u: &mut Unstructured<'_>) -> Result<()> {
    if u.arbitrary()? { attitude_part(u) } else { camera_part(u) }
}

fuzz_target!(|data: &[u8]| {
    let _ = run(&mut Unstructured::new(data));
});
