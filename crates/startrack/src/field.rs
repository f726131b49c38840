//! The catalog stars inside a camera's field for a given attitude.
//!
//! # Algorithm
//!
//! 1. The boresight in ICRS is `b = R^T (0, 0, 1)` for the attitude `R = cam_from_icrs`.
//! 2. The sky index returns the stars within `Camera::max_field_angle_rad()` (plus a small margin) of `b`: the
//!    smallest cone about the boresight that holds the whole sensor.
//! 3. Each candidate is rotated into the camera frame, `v_cam = R v_icrs`, projected with
//!    `Camera::ray_to_pixel`, and kept when `Camera::is_on_sensor` holds (and, optionally, `V <= mag_limit_v`).
//! 4. Rows are sorted brightest first (ties by catalog index), so the order is deterministic.
//!
//! # Caveats
//!
//! Directions are the catalog's barycentric ICRS directions at its epoch: no aberration or parallax is
//! applied here. A ray the camera model does not image (behind the camera) is skipped, not an error.

use nalgebra::{UnitQuaternion, Vector3};

use crate::camera::Camera;
use crate::catalog::Catalog;
use crate::error::{Error, Result};

/// Extra radius added to the field cone, radians, so stars exactly at a sensor corner are not lost to rounding.
pub const FIELD_CONE_MARGIN_RAD: f64 = 1e-6;

/// One catalog star imaged on the sensor.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FieldStar {
    /// Index of the star in the catalog.
    pub catalog_index: usize,
    /// HIP number.
    pub hip: u32,
    /// Pixel position `(x, y)` = (column, row), pixels.
    pub pixel: [f64; 2],
    /// Unit direction of the star in the camera frame.
    pub v_cam: Vector3<f64>,
    /// V magnitude.
    pub mag_v: f32,
}

/// Reusable buffers for [`stars_in_field_into`], so repeated queries do not allocate.
#[derive(Debug, Clone, Default)]
pub struct FieldScratch {
    candidates: Vec<usize>,
}

/// Writes into `out` (cleared first) the catalog stars that `camera` images on its sensor at attitude
/// `cam_from_icrs`, brightest first; with `mag_limit_v`, only stars with `V <= mag_limit_v`.
///
/// Errors: [`Error::InvalidParameter`] for a NaN magnitude limit or a non-finite quaternion.
pub fn stars_in_field_into(
    catalog: &Catalog,
    camera: &Camera,
    cam_from_icrs: &UnitQuaternion<f64>,
    mag_limit_v: Option<f64>,
    scratch: &mut FieldScratch,
    out: &mut Vec<FieldStar>,
) -> Result<()> {
    out.clear();
    if let Some(m) = mag_limit_v {
        if m.is_nan() {
            return Err(Error::invalid("mag_limit_v", m, "a number (or no limit)"));
        }
    }
    if !cam_from_icrs.coords.iter().all(|c| c.is_finite()) {
        return Err(Error::invalid("cam_from_icrs", format!("{:?}", cam_from_icrs.coords), "finite"));
    }
    let boresight_icrs = cam_from_icrs.inverse_transform_vector(&Vector3::z());
    let radius_rad = camera.max_field_angle_rad() + FIELD_CONE_MARGIN_RAD;
    scratch.candidates.clear();
    catalog.stars_in_cone(&boresight_icrs, radius_rad, &mut scratch.candidates)?;
    let rot = cam_from_icrs.to_rotation_matrix();
    let limit = mag_limit_v.unwrap_or(f64::INFINITY);
    for &i in &scratch.candidates {
        let mag_v = catalog.mag_v()[i];
        if f64::from(mag_v) > limit {
            continue;
        }
        let v_cam = rot * catalog.v_icrs()[i];
        let Ok(pixel) = camera.ray_to_pixel(&v_cam) else { continue };
        if camera.is_on_sensor(pixel) {
            out.push(FieldStar { catalog_index: i, hip: catalog.hip()[i], pixel, v_cam, mag_v });
        }
    }
    out.sort_unstable_by(|a, b| a.mag_v.total_cmp(&b.mag_v).then(a.catalog_index.cmp(&b.catalog_index)));
    Ok(())
}

/// Allocating convenience form of [`stars_in_field_into`].
pub fn stars_in_field(
    catalog: &Catalog,
    camera: &Camera,
    cam_from_icrs: &UnitQuaternion<f64>,
    mag_limit_v: Option<f64>,
) -> Result<Vec<FieldStar>> {
    let mut out = Vec::new();
    stars_in_field_into(catalog, camera, cam_from_icrs, mag_limit_v, &mut FieldScratch::default(), &mut out)?;
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::attitude::pointing::{Pointing, cam_from_icrs_from_pointing, unit_vector_from_ra_dec};
    use crate::camera::{CameraParams, focal_length_px_from_fov};
    use crate::catalog::tests::encode;
    use crate::units::DEG;
    use proptest::prelude::*;

    /// A dense synthetic catalog: stars on a Fibonacci sphere with magnitudes cycling 0..8.
    fn dense_catalog() -> Catalog {
        let n = 20_000usize;
        let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
        let stars: Vec<_> = (0..n)
            .map(|i| {
                let z = 1.0 - 2.0 * (i as f64 + 0.5) / n as f64;
                let r = (1.0 - z * z).sqrt();
                let phi = golden * i as f64;
                let v = Vector3::new(r * phi.cos(), r * phi.sin(), z);
                (i as u32 + 1, v, (i % 80) as f32 * 0.1, 0.0, 0.0, 0.0)
            })
            .collect();
        Catalog::from_bytes(&encode(&stars, 8.0, 2027.0)).unwrap()
    }

    fn camera() -> Camera {
        let f = focal_length_px_from_fov(20.0 * DEG, 1024.0).unwrap();
        Camera::new(CameraParams::pinhole(1024, 768, f)).unwrap()
    }

    #[test]
    fn field_equals_projection_of_every_star() {
        let cat = dense_catalog();
        let cam = camera();
        for &(ra, dec, roll) in &[(10.0, 20.0, 30.0), (0.0, 90.0, 0.0), (359.0, -89.0, 170.0), (180.0, 0.0, -45.0)] {
            let q =
                cam_from_icrs_from_pointing(&Pointing { ra_rad: ra * DEG, dec_rad: dec * DEG, roll_rad: roll * DEG })
                    .unwrap();
            let got = stars_in_field(&cat, &cam, &q, Some(6.0)).unwrap();
            // Oracle: project every star.
            let mut want: Vec<usize> = (0..cat.len())
                .filter(|&i| f64::from(cat.mag_v()[i]) <= 6.0)
                .filter(|&i| cam.ray_to_pixel(&(q * cat.v_icrs()[i])).is_ok_and(|p| cam.is_on_sensor(p)))
                .collect();
            want.sort_unstable();
            let mut got_idx: Vec<usize> = got.iter().map(|s| s.catalog_index).collect();
            got_idx.sort_unstable();
            assert_eq!(got_idx, want, "pointing {ra} {dec} {roll}");
            assert!(got.len() > 50);
            for w in got.windows(2) {
                assert!(w[0].mag_v <= w[1].mag_v);
            }
            for s in &got {
                let back = cam.pixel_to_ray(s.pixel).unwrap();
                assert!((back - s.v_cam).norm() < 1e-12);
                assert_eq!(s.hip, cat.hip()[s.catalog_index]);
            }
        }
    }

    #[test]
    fn nan_limit_is_an_error() {
        let cat = dense_catalog();
        let q = UnitQuaternion::identity();
        assert!(stars_in_field(&cat, &camera(), &q, Some(f64::NAN)).is_err());
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(40))]
        #[test]
        fn every_field_star_is_on_the_sensor(ra in 0.0f64..360.0, dec in -90.0f64..90.0, roll in -180.0f64..180.0) {
            let cat = dense_catalog();
            let cam = camera();
            let q = cam_from_icrs_from_pointing(&Pointing { ra_rad: ra * DEG, dec_rad: dec * DEG, roll_rad: roll * DEG })
                .unwrap();
            let got = stars_in_field(&cat, &cam, &q, None).unwrap();
            let b = unit_vector_from_ra_dec(ra * DEG, dec * DEG);
            for s in &got {
                prop_assert!(cam.is_on_sensor(s.pixel));
                prop_assert!(crate::units::angle_between(&b, &cat.v_icrs()[s.catalog_index]) <= cam.max_field_angle_rad() + 1e-9);
            }
            // A 20 x 15 deg field on ~0.5 stars per square degree.
            prop_assert!(got.len() > 100);
        }
    }
}
