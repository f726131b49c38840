//! Camera model: focal-plane pixel `(x, y)` <-> unit ray in the camera frame.
//!
//! # Conventions
//!
//! Axes: +Z along the boresight (out of the lens toward the sky), +X toward increasing column, +Y toward
//! increasing row (right-handed). Pixels: `(x, y)` = (column, row), origin at the outer corner of the top-left
//! pixel, so its centre is `(0.5, 0.5)`. `F` is the focal length in pixels, `(x0, y0)` the principal point (where
//! the optical axis meets the focal plane), in pixels. `docs/camera.md` has a figure.
//!
//! # Algorithm (the forward model, [`Camera::ray_to_pixel`])
//!
//! A direction `v = (X, Y, Z)`, `Z > 0`, goes to a pixel in three closed-form steps:
//!
//! 1. Normalised coordinates `a = X / Z`, `b = Y / Z`, `r^2 = a^2 + b^2`.
//! 2. Brown-Conrady distortion (OpenCV's convention and coefficient names):
//!    `a' = a (1 + k1 r^2 + k2 r^4 + k3 r^6) + 2 p1 a b + p2 (r^2 + 2 a^2)`,
//!    `b' = b (1 + k1 r^2 + k2 r^4 + k3 r^6) + p1 (r^2 + 2 b^2) + 2 p2 a b`.
//! 3. Focal-plane tilt. The sensor plane passes through `P0 = (0, 0, F)` (the principal point) and is rotated
//!    about it by `R = Rx(tau_x) Ry(tau_y)` (active right-handed rotations about camera X, then Y), so its
//!    in-plane axes are `e1 = R ex`, `e2 = R ey` and its normal `n = R ez`. The (post-lens) ray `t d`,
//!    `d = (a', b', 1)`, meets it at `t = F n_z / (n . d)`; the in-plane offsets from the principal point are
//!    `u = e1 . (t d - P0)`, `w = e2 . (t d - P0)` (pixel units), and the pixel is `(x0 + u, y0 + w)`.
//!    The z component of `t d - P0` is computed as `-F (n_x a' + n_y b') / (n . d)`, so that the principal
//!    point is exact.
//!
//! With no tilt this is `(x0 + F a', y0 + F b')`; with no distortion either it is the pinhole
//! `(x0 + F X/Z, y0 + F Y/Z)`, which is computed by a separate exact fast path. This model is OpenCV's
//! `calibrateCamera` model with `fx = fy = F`, `cx = x0 - 0.5`, `cy = y0 - 0.5` (OpenCV puts the centre of the
//! top-left pixel at `(0, 0)`), distortion vector `(k1, k2, p1, p2, k3, 0, 0, 0, 0, 0, 0, 0, tau_x, tau_y)`:
//! OpenCV's tilt matrix `R(tau_x, tau_y)` is our `R^T`.
//!
//! # The inverse ([`Camera::pixel_to_ray`])
//!
//! The tilt is inverted in closed form: `q = P0 + u e1 + w e2`, `(a', b') = (q_x, q_y) / q_z`. The distortion is
//! inverted by Newton's method on `D(a, b) = (a', b')` from the start `(a', b')`, with the analytic Jacobian
//! (which is symmetric):
//! `dD/da = [s + 2 a^2 s' + 2 p1 b + 6 p2 a, 2 a b s' + 2 p1 a + 2 p2 b]`,
//! `dD/db = [2 a b s' + 2 p1 a + 2 p2 b, s + 2 b^2 s' + 6 p1 b + 2 p2 a]`,
//! `s = 1 + k1 r^2 + k2 r^4 + k3 r^6`, `s' = ds/d(r^2) = k1 + 2 k2 r^2 + 3 k3 r^4`. It stops when the residual is
//! below `1e-11` px (or the rounding floor of the arithmetic, a few `eps` in normalised units), at most
//! [`NEWTON_MAX_ITER`] iterations; a pixel that does not converge, or where the Jacobian is singular, is an
//! [`Error::NotImaged`]. The ray is `(a, b, 1) / norm`.
//!
//! # The model's domain, and distortions that fold over
//!
//! A polynomial distortion is one-to-one only near the axis: barrel distortion (`k1 < 0`) folds back where
//! `d r'/d r = 1 + 3 k1 r^2 + 5 k2 r^4 + 7 k3 r^6` reaches zero, and the tangential terms make the Jacobian
//! singular far enough out. At construction, a camera with distortion finds its *domain*: the largest disc
//! `r <= r_dom` of normalised radius on which the Jacobian determinant is positive (scanned on a polar grid of
//! 256 radii x 64 angles out to 4x the distorted radius of the farthest sensor corner; the distortion of a real
//! lens is fitted over its field and means nothing far outside it). Then every point of the sensor's border
//! (32 per edge) must invert into that disc, or [`Camera::new`] fails with [`Error::InvalidParameter`] on
//! `distortion`, saying at which radius and field angle it folds. [`Camera::ray_to_pixel`] rejects rays outside
//! the domain ([`Error::NotImaged`]), so that the forward model is one-to-one and the two directions agree.
//!
//! # Erratum: the paper's eq. (1)
//!
//! The paper prints `i = cos(atan2(x - x0, y - y0)) cos(pi/2 - atan(rho / F))`,
//! `j = sin(atan2(x - x0, y - y0)) cos(pi/2 - atan(rho / F))`, `k = sin(pi/2 - atan(rho / F))`,
//! `rho = sqrt((x - x0)^2 + (y - y0)^2)`. With the usual `atan2(y, x)` (the angle of the point `(x, y)`),
//! `atan2(dx, dy)` is the angle of `(dy, dx)`, so `cos(atan2(dx, dy)) = dy / rho` and `i` is proportional to
//! `dy`: the axes are swapped (and the frame is left-handed) relative to +X = increasing column. With the
//! arguments in the order `atan2(y - y0, x - x0)`: `cos(atan2) = dx / rho`, `sin(atan2) = dy / rho`,
//! `cos(pi/2 - atan(rho/F)) = sin(atan(rho/F)) = rho / sqrt(rho^2 + F^2)` and
//! `sin(pi/2 - atan(rho/F)) = cos(atan(rho/F)) = F / sqrt(rho^2 + F^2)`, so
//! `(i, j, k) = (dx, dy, F) / sqrt(dx^2 + dy^2 + F^2)`: exactly the pinhole used here. A test evaluates the
//! corrected trigonometric form against [`Camera::pixel_to_ray`].
//!
//! # Caveats
//!
//! - `F` is the same in x and y (square pixels, no skew).
//! - The domain scan is a sampled check: a fold narrower than its grid could slip through (polynomials of the
//!   magnitudes real lenses have do not do this).
//! - [`Camera::max_field_angle_rad`] is exact for the pinhole, tilt and radial distortion (the farthest field
//!   point is a corner); with tangential distortion it is the maximum over the border samples.

// `!(x > 0.0)` is deliberate throughout: it is also true for NaN.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use nalgebra::Vector3;

use crate::error::{Error, Result, require_finite, require_positive};
use crate::units::{DEG, angle_between};

/// Maximum Newton iterations when inverting the distortion.
pub const NEWTON_MAX_ITER: usize = 50;
/// Target residual of the distortion inversion, pixels.
pub const NEWTON_TOL_PX: f64 = 1e-11;
/// Radii of the polar grid on which the distortion's domain is scanned.
const DOMAIN_SCAN_RADII: usize = 256;
/// Angles of the polar grid on which the distortion's domain is scanned.
const DOMAIN_SCAN_ANGLES: usize = 64;
/// The domain scan reaches this multiple of the sensor's largest distorted normalised radius.
const DOMAIN_SCAN_REACH: f64 = 4.0;
/// Border samples per sensor edge (segments) checked at construction.
const BORDER_SEGMENTS: usize = 32;

/// Brown-Conrady lens distortion, acting on normalised image coordinates `(X/Z, Y/Z)` (dimensionless).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct BrownConrady {
    /// Radial coefficient of r^2.
    pub k1: f64,
    /// Radial coefficient of r^4.
    pub k2: f64,
    /// Radial coefficient of r^6.
    pub k3: f64,
    /// Tangential (decentering) coefficient p1.
    pub p1: f64,
    /// Tangential (decentering) coefficient p2.
    pub p2: f64,
}

impl BrownConrady {
    /// Whether every coefficient is zero (no distortion).
    pub fn is_zero(&self) -> bool {
        self.k1 == 0.0 && self.k2 == 0.0 && self.k3 == 0.0 && self.p1 == 0.0 && self.p2 == 0.0
    }

    /// Distorts undistorted normalised coordinates `(a, b)` to `(a', b')` (module docs, step 2).
    pub fn distort(&self, ab: [f64; 2]) -> [f64; 2] {
        self.distort_with_jacobian(ab).0
    }

    /// The distorted point and the Jacobian `d(a', b') / d(a, b)`, which is symmetric: returned as
    /// `[j_aa, j_ab, j_bb]`.
    pub fn distort_with_jacobian(&self, ab: [f64; 2]) -> ([f64; 2], [f64; 3]) {
        let [a, b] = ab;
        let BrownConrady { k1, k2, k3, p1, p2 } = *self;
        let r2 = a * a + b * b;
        let s = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3));
        let ds = k1 + r2 * (2.0 * k2 + 3.0 * r2 * k3);
        let ab2 = 2.0 * a * b;
        let out = [a * s + p1 * ab2 + p2 * (r2 + 2.0 * a * a), b * s + p1 * (r2 + 2.0 * b * b) + p2 * ab2];
        let j_ab = ab2 * ds + 2.0 * (p1 * a + p2 * b);
        let j_aa = s + 2.0 * a * a * ds + 2.0 * p1 * b + 6.0 * p2 * a;
        let j_bb = s + 2.0 * b * b * ds + 6.0 * p1 * b + 2.0 * p2 * a;
        (out, [j_aa, j_ab, j_bb])
    }
}

/// Tilt of the focal plane away from perpendicular to the optical axis, about the principal point.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct FocalPlaneTilt {
    /// Rotation of the focal plane about the camera X axis, radians.
    pub about_x_rad: f64,
    /// Rotation of the focal plane about the camera Y axis, radians.
    pub about_y_rad: f64,
}

impl FocalPlaneTilt {
    /// Whether both angles are zero.
    pub fn is_zero(&self) -> bool {
        self.about_x_rad == 0.0 && self.about_y_rad == 0.0
    }

    /// The rotation `R = Rx(about_x) Ry(about_y)` of the focal plane, as its columns `[e1, e2, n]` (the
    /// in-plane x and y axes and the normal, in the camera frame).
    pub fn plane_axes(&self) -> [[f64; 3]; 3] {
        let (sx, cx) = self.about_x_rad.sin_cos();
        let (sy, cy) = self.about_y_rad.sin_cos();
        // Rx = [[1,0,0],[0,cx,-sx],[0,sx,cx]], Ry = [[cy,0,sy],[0,1,0],[-sy,0,cy]].
        // R = Rx Ry = [[cy, 0, sy], [sx sy, cx, -sx cy], [-cx sy, sx, cx cy]].
        [[cy, sx * sy, -cx * sy], [0.0, cx, sx], [sy, -sx * cy, cx * cy]]
    }
}

/// Everything that defines a camera's geometry. Validate with [`Camera::new`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CameraParams {
    /// Sensor width, pixels (columns).
    pub width_px: u32,
    /// Sensor height, pixels (rows).
    pub height_px: u32,
    /// Focal length in pixel units (focal length / pixel pitch).
    pub focal_length_px: f64,
    /// Principal point `(x0, y0)`, pixels, in the project's pixel convention.
    pub principal_point_px: [f64; 2],
    /// Lens distortion.
    pub distortion: BrownConrady,
    /// Focal-plane tilt.
    pub tilt: FocalPlaneTilt,
}

impl CameraParams {
    /// A distortion-free, untilted camera with the principal point at the sensor centre.
    pub fn pinhole(width_px: u32, height_px: u32, focal_length_px: f64) -> Self {
        CameraParams {
            width_px,
            height_px,
            focal_length_px,
            principal_point_px: [f64::from(width_px) / 2.0, f64::from(height_px) / 2.0],
            distortion: BrownConrady::default(),
            tilt: FocalPlaneTilt::default(),
        }
    }
}

/// A validated camera model.
#[derive(Debug, Clone, PartialEq)]
pub struct Camera {
    params: CameraParams,
    /// No distortion and no tilt: the exact pinhole fast path.
    pinhole: bool,
    /// Focal-plane axes `[e1, e2, n]` in the camera frame.
    axes: [[f64; 3]; 3],
    /// Square of the largest undistorted normalised radius the model accepts (infinite without distortion).
    domain_r2: f64,
    /// Cached [`Camera::max_field_angle_rad`].
    max_field_angle_rad: f64,
}

impl Camera {
    /// Validates the parameters and prepares the model.
    ///
    /// Errors ([`Error::InvalidParameter`], naming the field): zero pixel counts; a focal length that is not
    /// finite and > 0; a non-finite principal point, distortion coefficient or tilt; a tilt of `pi/2` or more, or
    /// one that leaves a sensor corner not imaged; a distortion that is not one-to-one over the sensor (module
    /// docs).
    pub fn new(params: CameraParams) -> Result<Self> {
        if params.width_px == 0 {
            return Err(Error::invalid("width_px", params.width_px, "> 0"));
        }
        if params.height_px == 0 {
            return Err(Error::invalid("height_px", params.height_px, "> 0"));
        }
        require_positive("focal_length_px", params.focal_length_px)?;
        require_finite("principal_point_px.x", params.principal_point_px[0])?;
        require_finite("principal_point_px.y", params.principal_point_px[1])?;
        let d = params.distortion;
        for (name, v) in [("k1", d.k1), ("k2", d.k2), ("k3", d.k3), ("p1", d.p1), ("p2", d.p2)] {
            require_finite(name, v)?;
        }
        let half_pi = std::f64::consts::FRAC_PI_2;
        for (name, v) in [("tilt.about_x_rad", params.tilt.about_x_rad), ("tilt.about_y_rad", params.tilt.about_y_rad)]
        {
            if !(v.is_finite() && v.abs() < half_pi) {
                return Err(Error::invalid(name, v, "finite and of magnitude < pi/2"));
            }
        }
        let mut cam = Camera {
            params,
            pinhole: params.distortion.is_zero() && params.tilt.is_zero(),
            axes: params.tilt.plane_axes(),
            domain_r2: f64::INFINITY,
            max_field_angle_rad: 0.0,
        };
        if cam.pinhole {
            cam.max_field_angle_rad = cam.max_angle_over(&cam.corners())?;
            return Ok(cam);
        }
        // Every corner must meet the tilted plane in front of the lens.
        let mut r_sensor: f64 = 0.0;
        for c in cam.corners() {
            let ab = cam.plane_to_normalised(c).map_err(|_| {
                Error::invalid(
                    "tilt",
                    format!("({}, {}) rad", params.tilt.about_x_rad, params.tilt.about_y_rad),
                    format!("small enough that the sensor corner ({}, {}) px is imaged", c[0], c[1]),
                )
            })?;
            r_sensor = r_sensor.max(ab[0].hypot(ab[1]));
        }
        if !params.distortion.is_zero() {
            let r_dom = cam.scan_domain(r_sensor);
            cam.domain_r2 = r_dom * r_dom;
            let border = cam.border();
            for p in &border {
                if cam.pixel_to_ray(*p).is_err() {
                    let d = params.distortion;
                    return Err(Error::invalid(
                        "distortion",
                        format!("(k1={}, k2={}, k3={}, p1={}, p2={})", d.k1, d.k2, d.k3, d.p1, d.p2),
                        format!(
                            "one-to-one over the sensor; it folds over (Jacobian singular) at normalised radius \
                             {r_dom:.6} (field angle {:.4} deg), and the sensor point ({:.3}, {:.3}) px lies beyond",
                            r_dom.atan() / DEG,
                            p[0],
                            p[1]
                        ),
                    ));
                }
            }
            cam.max_field_angle_rad = cam.max_angle_over(&border)?;
        } else {
            cam.max_field_angle_rad = cam.max_angle_over(&cam.corners())?;
        }
        Ok(cam)
    }

    /// The parameters this camera was built from.
    pub fn params(&self) -> &CameraParams {
        &self.params
    }

    /// Sensor width, pixels.
    pub fn width_px(&self) -> u32 {
        self.params.width_px
    }

    /// Sensor height, pixels.
    pub fn height_px(&self) -> u32 {
        self.params.height_px
    }

    /// Whether the camera is a plain pinhole (no distortion, no tilt).
    pub fn is_pinhole(&self) -> bool {
        self.pinhole
    }

    /// The largest undistorted normalised radius `sqrt((X/Z)^2 + (Y/Z)^2)` the model accepts (module docs);
    /// infinite without distortion.
    pub fn domain_radius(&self) -> f64 {
        self.domain_r2.sqrt()
    }

    /// Whether a pixel position lies on the sensor: `0 <= x < width`, `0 <= y < height`.
    pub fn is_on_sensor(&self, p: [f64; 2]) -> bool {
        p[0] >= 0.0 && p[1] >= 0.0 && p[0] < f64::from(self.params.width_px) && p[1] < f64::from(self.params.height_px)
    }

    /// Projects a camera-frame direction (any positive length) to a pixel position (module docs, forward model).
    ///
    /// Errors with [`Error::NotImaged`] if the ray is not finite, does not point in front of the camera
    /// (`z <= 0`), lies outside the distortion's domain, or does not meet the tilted focal plane.
    pub fn ray_to_pixel(&self, v_cam: &Vector3<f64>) -> Result<[f64; 2]> {
        let px = self.project(v_cam)?;
        if px.iter().all(|c| c.is_finite()) {
            Ok(px)
        } else {
            // A ray a hair in front of the lens plane lands beyond any sensor (the position overflows).
            Err(Error::NotImaged(format!("direction {:?} is too far from the boresight to image", v_cam.as_slice())))
        }
    }

    /// [`Camera::ray_to_pixel`] before the check that the position is finite.
    fn project(&self, v_cam: &Vector3<f64>) -> Result<[f64; 2]> {
        if !(v_cam.z > 0.0) || !v_cam.iter().all(|c| c.is_finite()) {
            return Err(Error::NotImaged(format!("direction {:?} is not in front of the camera", v_cam.as_slice())));
        }
        let p = &self.params;
        let f = p.focal_length_px;
        let ab = [v_cam.x / v_cam.z, v_cam.y / v_cam.z];
        if self.pinhole {
            return Ok([p.principal_point_px[0] + f * ab[0], p.principal_point_px[1] + f * ab[1]]);
        }
        let r2 = ab[0] * ab[0] + ab[1] * ab[1];
        if !(r2 <= self.domain_r2) {
            return Err(Error::NotImaged(format!(
                "direction {:?} is at normalised radius {:.6}, outside the lens model's domain (<= {:.6})",
                v_cam.as_slice(),
                r2.sqrt(),
                self.domain_radius()
            )));
        }
        let abd = self.params.distortion.distort(ab);
        let [u, w] = self.normalised_to_plane(abd)?;
        Ok([p.principal_point_px[0] + u, p.principal_point_px[1] + w])
    }

    /// Back-projects a pixel position to the unit ray in the camera frame (module docs, inverse).
    ///
    /// Errors with [`Error::InvalidParameter`] for non-finite coordinates and with [`Error::NotImaged`] for a
    /// pixel the model cannot invert (behind the tilted plane's horizon, or outside the distortion's domain).
    /// Every point of the sensor inverts (checked at construction).
    pub fn pixel_to_ray(&self, p_px: [f64; 2]) -> Result<Vector3<f64>> {
        require_finite("x_px", p_px[0])?;
        require_finite("y_px", p_px[1])?;
        let v = if self.pinhole {
            let p = &self.params;
            let du = p_px[0] - p.principal_point_px[0];
            let dw = p_px[1] - p.principal_point_px[1];
            Vector3::new(du, dw, p.focal_length_px)
        } else {
            let abd = self.plane_to_normalised(p_px)?;
            let ab = self.undistort(abd, p_px)?;
            Vector3::new(ab[0], ab[1], 1.0)
        };
        unit_ray(v).ok_or_else(|| {
            Error::NotImaged(format!("pixel ({}, {}) is too far from the principal point to invert", p_px[0], p_px[1]))
        })
    }

    /// Batch [`Camera::pixel_to_ray`]: clears `out` and pushes one unit ray per pixel. A pixel that gives an error
    /// gets a `[NaN, NaN, NaN]` row instead. Returns the number of such rows.
    pub fn pixels_to_rays(&self, p_px: &[[f64; 2]], out: &mut Vec<Vector3<f64>>) -> usize {
        out.clear();
        out.reserve(p_px.len());
        let mut failed = 0;
        for &p in p_px {
            out.push(self.pixel_to_ray(p).unwrap_or_else(|_| {
                failed += 1;
                Vector3::repeat(f64::NAN)
            }));
        }
        failed
    }

    /// Batch [`Camera::ray_to_pixel`]: clears `out` and pushes one pixel per ray. A ray that gives an error (not
    /// imaged) gets a `[NaN, NaN]` row instead. Returns the number of such rows.
    pub fn rays_to_pixels(&self, v_cam: &[Vector3<f64>], out: &mut Vec<[f64; 2]>) -> usize {
        out.clear();
        out.reserve(v_cam.len());
        let mut failed = 0;
        for v in v_cam {
            out.push(self.ray_to_pixel(v).unwrap_or_else(|_| {
                failed += 1;
                [f64::NAN; 2]
            }));
        }
        failed
    }

    /// The largest angle from the boresight (+Z) of any point of the sensor's border, radians: the half-angle of
    /// the smallest cone about the boresight that holds the whole field (computed at construction; module
    /// docs, Caveats).
    pub fn max_field_angle_rad(&self) -> f64 {
        self.max_field_angle_rad
    }

    /// Full field of view across the sensor's width, radians: the angle between the rays of the left and right
    /// edges' midpoints `(0, H/2)` and `(W, H/2)`. For a centred pinhole, `2 atan(W / (2 F))`.
    pub fn fov_x_rad(&self) -> f64 {
        let h2 = f64::from(self.params.height_px) / 2.0;
        self.angle_between_pixels([0.0, h2], [f64::from(self.params.width_px), h2])
    }

    /// Full field of view across the sensor's height, radians: the angle between the rays of `(W/2, 0)` and
    /// `(W/2, H)`. For a centred pinhole, `2 atan(H / (2 F))`.
    pub fn fov_y_rad(&self) -> f64 {
        let w2 = f64::from(self.params.width_px) / 2.0;
        self.angle_between_pixels([w2, 0.0], [w2, f64::from(self.params.height_px)])
    }

    fn angle_between_pixels(&self, p: [f64; 2], q: [f64; 2]) -> f64 {
        match (self.pixel_to_ray(p), self.pixel_to_ray(q)) {
            (Ok(a), Ok(b)) => angle_between(&a, &b),
            // Unreachable: border points are checked at construction.
            _ => f64::NAN,
        }
    }

    fn corners(&self) -> [[f64; 2]; 4] {
        let w = f64::from(self.params.width_px);
        let h = f64::from(self.params.height_px);
        [[0.0, 0.0], [w, 0.0], [0.0, h], [w, h]]
    }

    /// Points along the sensor's border, `BORDER_SEGMENTS` segments per edge (corners and midpoints included).
    fn border(&self) -> Vec<[f64; 2]> {
        let w = f64::from(self.params.width_px);
        let h = f64::from(self.params.height_px);
        let n = BORDER_SEGMENTS;
        let mut out = Vec::with_capacity(4 * n);
        for i in 0..n {
            let t = i as f64 / n as f64;
            out.push([t * w, 0.0]);
            out.push([w, t * h]);
            out.push([w - t * w, h]);
            out.push([0.0, h - t * h]);
        }
        out
    }

    fn max_angle_over(&self, pts: &[[f64; 2]]) -> Result<f64> {
        let mut m: f64 = 0.0;
        for &p in pts {
            m = m.max(angle_between(&self.pixel_to_ray(p)?, &Vector3::z()));
        }
        Ok(m)
    }

    /// Largest radius (up to `DOMAIN_SCAN_REACH * r_sensor`) of a disc on which the distortion's Jacobian
    /// determinant is positive at every grid point.
    fn scan_domain(&self, r_sensor: f64) -> f64 {
        let reach = DOMAIN_SCAN_REACH * r_sensor.max(1e-6);
        let d = self.params.distortion;
        let mut last_good = 0.0;
        for i in 1..=DOMAIN_SCAN_RADII {
            let r = reach * i as f64 / DOMAIN_SCAN_RADII as f64;
            for j in 0..DOMAIN_SCAN_ANGLES {
                let (s, c) = (std::f64::consts::TAU * j as f64 / DOMAIN_SCAN_ANGLES as f64).sin_cos();
                let (_, [jaa, jab, jbb]) = d.distort_with_jacobian([r * c, r * s]);
                let det = jaa * jbb - jab * jab;
                if !(det > 0.0 && jaa > 0.0) {
                    return last_good;
                }
            }
            last_good = r;
        }
        reach
    }

    /// Inverse tilt: pixel -> distorted normalised coordinates `(a', b')`.
    fn plane_to_normalised(&self, p_px: [f64; 2]) -> Result<[f64; 2]> {
        let p = &self.params;
        let f = p.focal_length_px;
        let u = p_px[0] - p.principal_point_px[0];
        let w = p_px[1] - p.principal_point_px[1];
        if p.tilt.is_zero() {
            return Ok([u / f, w / f]);
        }
        let [e1, e2, _] = self.axes;
        let qz = f + (u * e1[2] + w * e2[2]);
        if !(qz > 0.0) {
            return Err(Error::NotImaged(format!(
                "pixel ({}, {}) is beyond the horizon of the tilted focal plane",
                p_px[0], p_px[1]
            )));
        }
        Ok([(u * e1[0] + w * e2[0]) / qz, (u * e1[1] + w * e2[1]) / qz])
    }

    /// Forward tilt: distorted normalised coordinates `(a', b')` -> in-plane offsets `(u, w)`, pixels.
    fn normalised_to_plane(&self, abd: [f64; 2]) -> Result<[f64; 2]> {
        let f = self.params.focal_length_px;
        if self.params.tilt.is_zero() {
            return Ok([f * abd[0], f * abd[1]]);
        }
        let [e1, e2, n] = self.axes;
        let off = n[0] * abd[0] + n[1] * abd[1];
        let den = off + n[2];
        if !(den > 0.0) {
            return Err(Error::NotImaged(format!(
                "normalised point ({}, {}) does not meet the tilted focal plane",
                abd[0], abd[1]
            )));
        }
        let t = f * n[2] / den;
        let q = [t * abd[0], t * abd[1], -f * off / den];
        Ok([e1[0] * q[0] + e1[1] * q[1] + e1[2] * q[2], e2[0] * q[0] + e2[1] * q[1] + e2[2] * q[2]])
    }

    /// Inverts the distortion by Newton's method (module docs). `p_px` is only for messages.
    fn undistort(&self, target: [f64; 2], p_px: [f64; 2]) -> Result<[f64; 2]> {
        let d = self.params.distortion;
        if d.is_zero() {
            return Ok(target);
        }
        let [ta, tb] = target;
        let tol = (NEWTON_TOL_PX / self.params.focal_length_px).max(8.0 * f64::EPSILON * (1.0 + ta.abs() + tb.abs()));
        let not_imaged = |why: &str| {
            Error::NotImaged(format!(
                "pixel ({}, {}): the lens distortion cannot be inverted there ({why})",
                p_px[0], p_px[1]
            ))
        };
        let (mut a, mut b) = (ta, tb);
        for _ in 0..NEWTON_MAX_ITER {
            let ([fa, fb], [jaa, jab, jbb]) = d.distort_with_jacobian([a, b]);
            let (ra, rb) = (fa - ta, fb - tb);
            if !(ra.is_finite() && rb.is_finite()) {
                return Err(not_imaged("the iteration diverged"));
            }
            if ra.hypot(rb) <= tol {
                return Ok([a, b]);
            }
            let det = jaa * jbb - jab * jab;
            if !(det > 0.0 && jaa > 0.0) {
                return Err(not_imaged("the Jacobian is singular"));
            }
            a -= (jbb * ra - jab * rb) / det;
            b -= (jaa * rb - jab * ra) / det;
            // Stay inside the domain: pull an iterate that left it back onto its edge.
            let r2 = a * a + b * b;
            if r2 > self.domain_r2 {
                let s = (self.domain_r2 / r2).sqrt();
                a *= s;
                b *= s;
            }
        }
        Err(not_imaged("Newton's method did not converge"))
    }
}

/// `v / |v|` computed without overflow (scaled by the largest component first, so a finite vector with
/// components near `f64::MAX` still gives a unit vector); `None` for a non-finite or zero vector.
fn unit_ray(v: Vector3<f64>) -> Option<Vector3<f64>> {
    if !v.iter().all(|c| c.is_finite()) {
        return None;
    }
    let m = v.amax();
    if m > 0.0 { Some((v / m).normalize()) } else { None }
}

/// Focal length in pixels that gives a full field of view `fov_rad` across `extent_px` pixels (pinhole).
pub fn focal_length_px_from_fov(fov_rad: f64, extent_px: f64) -> Result<f64> {
    require_positive("extent_px", extent_px)?;
    if !(fov_rad.is_finite() && fov_rad > 0.0 && fov_rad < std::f64::consts::PI) {
        return Err(Error::invalid("fov_rad", fov_rad, "finite, > 0 and < pi"));
    }
    Ok(extent_px / 2.0 / (fov_rad / 2.0).tan())
}

/// Full field of view, radians, across `extent_px` pixels for a focal length in pixels (pinhole).
pub fn fov_from_focal_length_px(focal_length_px: f64, extent_px: f64) -> Result<f64> {
    require_positive("focal_length_px", focal_length_px)?;
    require_positive("extent_px", extent_px)?;
    Ok(2.0 * (extent_px / 2.0 / focal_length_px).atan())
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::panic)]
mod tests {
    use super::*;
    use crate::units::ARCSEC;

    /// Found by the `attitude_camera` fuzz target: a finite pixel near `-f64::MAX` gave the ray
    /// `[NaN, 0, 0]` (the norm overflowed), and a ray a hair in front of the lens plane the pixel `[-inf, inf]`.
    #[test]
    fn extreme_pixels_and_rays_are_finite_or_errors() {
        let pinhole = Camera::new(CameraParams::pinhole(1024, 768, 3000.0)).unwrap();
        let mut distorted = CameraParams::pinhole(1024, 768, 3000.0);
        distorted.distortion.k1 = 0.05;
        let distorted = Camera::new(distorted).unwrap();
        let mut tilted = CameraParams::pinhole(1024, 768, 3000.0);
        tilted.tilt.about_x_rad = 0.01;
        tilted.principal_point_px = [600.0, 400.0];
        let tilted = Camera::new(tilted).unwrap();
        for cam in [&pinhole, &distorted, &tilted] {
            for p in
                [[-f64::MAX, 591.8], [f64::MAX, f64::MAX], [-f64::MAX, -f64::MAX], [1e300, -1e300], [0.5, -f64::MAX]]
            {
                if let Ok(v) = cam.pixel_to_ray(p) {
                    assert!(v.iter().all(|c| c.is_finite()) && (v.norm() - 1.0).abs() < 1e-12, "{p:?} -> {v:?}");
                }
            }
            let v = pinhole.pixel_to_ray([-f64::MAX, 591.8]).unwrap();
            assert!((v.x + 1.0).abs() < 1e-12 && v.z > 0.0, "{v:?}");
            for v in [Vector3::new(-0.000390625, 0.1, 1.22e-321), Vector3::new(1.0, 1.0, 1e-310)] {
                match cam.ray_to_pixel(&v) {
                    Ok(p) => assert!(p.iter().all(|c| c.is_finite()), "{v:?} -> {p:?}"),
                    Err(e) => assert!(matches!(e, Error::NotImaged(_)), "{e:?}"),
                }
            }
        }
        assert!(matches!(pinhole.ray_to_pixel(&Vector3::new(1.0, 1.0, 1e-310)), Err(Error::NotImaged(_))));
    }

    fn pinhole(w: u32, h: u32, f: f64) -> Camera {
        Camera::new(CameraParams::pinhole(w, h, f)).unwrap()
    }

    fn distorted_tilted() -> CameraParams {
        let f = focal_length_px_from_fov(20.0 * DEG, 1024.0).unwrap();
        CameraParams {
            principal_point_px: [515.3, 508.9],
            distortion: BrownConrady { k1: -0.15, k2: 0.3, k3: -0.5, p1: 4e-4, p2: -7e-4 },
            tilt: FocalPlaneTilt { about_x_rad: 0.8 * DEG, about_y_rad: -0.6 * DEG },
            ..CameraParams::pinhole(1024, 768, f)
        }
    }

    fn field_of(err: Error) -> String {
        match err {
            Error::InvalidParameter { field, .. } => field,
            other => panic!("expected InvalidParameter, got {other:?}"),
        }
    }

    #[test]
    fn principal_point_maps_to_boresight_exactly() {
        let base = distorted_tilted();
        let variants = [
            CameraParams { distortion: BrownConrady::default(), tilt: FocalPlaneTilt::default(), ..base },
            CameraParams { tilt: FocalPlaneTilt::default(), ..base },
            CameraParams { distortion: BrownConrady::default(), ..base },
            base,
        ];
        for params in variants {
            let cam = Camera::new(params).unwrap();
            let pp = params.principal_point_px;
            assert_eq!(cam.pixel_to_ray(pp).unwrap(), Vector3::new(0.0, 0.0, 1.0), "{params:?}");
            assert_eq!(cam.ray_to_pixel(&Vector3::new(0.0, 0.0, 2.5)).unwrap(), pp, "{params:?}");
        }
    }

    #[test]
    fn pinhole_equals_corrected_eq1() {
        // Eq. (1) of the paper with atan2(y - y0, x - x0) (module docs, Erratum).
        let (x0, y0, f) = (512.0, 384.0, 1800.0);
        let cam =
            Camera::new(CameraParams { principal_point_px: [x0, y0], ..CameraParams::pinhole(1024, 768, f) }).unwrap();
        for &(x, y) in &[(0.5, 0.5), (1000.25, 3.0), (100.0, 700.0), (900.0, 600.0), (512.0, 10.0), (3.0, 384.0)] {
            let (dx, dy): (f64, f64) = (x - x0, y - y0);
            let phi = dy.atan2(dx);
            let elev = std::f64::consts::FRAC_PI_2 - ((dx / f).powi(2) + (dy / f).powi(2)).sqrt().atan();
            let eq1 = Vector3::new(phi.cos() * elev.cos(), phi.sin() * elev.cos(), elev.sin());
            let v = cam.pixel_to_ray([x, y]).unwrap();
            assert!((v - eq1).norm() < 1e-15, "{x} {y}: {v:?} vs {eq1:?}");
            // The printed argument order swaps the axes: its i follows dy.
            let printed_phi = dx.atan2(dy);
            assert!((printed_phi.cos() * elev.cos() - dy / (dx * dx + dy * dy + f * f).sqrt()).abs() < 1e-15);
        }
    }

    #[test]
    fn star_at_field_angle_lands_at_f_tan_theta() {
        let f = 3_636.363_636;
        let cam = pinhole(1024, 1024, f);
        for theta_deg in [0.0, 0.1, 1.0, 5.0, 7.9] {
            let theta: f64 = theta_deg * DEG;
            for az_deg in [0.0, 90.0, 180.0, 270.0, 33.0] {
                let az: f64 = az_deg * DEG;
                let v = Vector3::new(theta.sin() * az.cos(), theta.sin() * az.sin(), theta.cos());
                let p = cam.ray_to_pixel(&v).unwrap();
                let r = (p[0] - 512.0).hypot(p[1] - 512.0);
                assert!((r - f * theta.tan()).abs() < 1e-9, "theta {theta_deg} az {az_deg}: r = {r}");
                if theta_deg > 0.0 {
                    let got_az = (p[1] - 512.0).atan2(p[0] - 512.0).rem_euclid(std::f64::consts::TAU);
                    let d = (got_az - az).abs();
                    assert!(d.min(std::f64::consts::TAU - d) < 1e-12, "azimuth {az_deg}");
                }
            }
        }
        // +X is increasing column, +Y increasing row.
        let p = cam.ray_to_pixel(&Vector3::new(0.01, 0.0, 1.0)).unwrap();
        assert!(p[0] > 512.0 && p[1] == 512.0);
        let p = cam.ray_to_pixel(&Vector3::new(0.0, 0.01, 1.0)).unwrap();
        assert!(p[1] > 512.0 && p[0] == 512.0);
    }

    #[test]
    fn fov_focal_length_round_trip() {
        for fov_deg in [0.5, 8.0, 15.96, 20.0, 60.0, 120.0, 179.0] {
            let f = focal_length_px_from_fov(fov_deg * DEG, 1024.0).unwrap();
            let back = fov_from_focal_length_px(f, 1024.0).unwrap();
            assert!((back - fov_deg * DEG).abs() < 1e-14, "{fov_deg}");
            let cam = pinhole(1024, 512, f);
            assert!((cam.fov_x_rad() - fov_deg * DEG).abs() < 1e-12, "{fov_deg}: {}", cam.fov_x_rad());
            let fov_y = fov_from_focal_length_px(f, 512.0).unwrap();
            assert!((cam.fov_y_rad() - fov_y).abs() < 1e-12);
        }
        // Default camera: 1024 px of 5.5 um behind a 20 mm lens.
        let fov = fov_from_focal_length_px(20.0e-3 / 5.5e-6, 1024.0).unwrap();
        assert!((fov / DEG - 16.029_121_886_6).abs() < 1e-9, "{}", fov / DEG);
        assert!(focal_length_px_from_fov(0.0, 10.0).is_err());
        assert!(focal_length_px_from_fov(std::f64::consts::PI, 10.0).is_err());
        assert!(focal_length_px_from_fov(f64::NAN, 10.0).is_err());
        assert!(fov_from_focal_length_px(-1.0, 10.0).is_err());
        assert!(fov_from_focal_length_px(1.0, 0.0).is_err());
    }

    #[test]
    fn max_field_angle_is_the_corner() {
        let f = 2000.0;
        let cam = pinhole(1000, 600, f);
        let expect = (500.0f64.hypot(300.0) / f).atan();
        assert!((cam.max_field_angle_rad() - expect).abs() < 1e-15);
        // With distortion and tilt it still bounds every sensor point.
        let cam = Camera::new(distorted_tilted()).unwrap();
        for i in 0..=40 {
            for j in 0..=30 {
                let p = [1024.0 * f64::from(i) / 40.0, 768.0 * f64::from(j) / 30.0];
                let a = angle_between(&cam.pixel_to_ray(p).unwrap(), &Vector3::z());
                assert!(a <= cam.max_field_angle_rad() + 1e-3 * ARCSEC, "{p:?}");
            }
        }
    }

    #[test]
    fn jacobian_matches_finite_differences() {
        let d = distorted_tilted().distortion;
        for &ab in &[[0.1, -0.05], [-0.12, 0.09], [0.0, 0.15], [0.02, 0.0]] {
            let (_, [jaa, jab, jbb]) = d.distort_with_jacobian(ab);
            let h = 1e-6;
            let fd = |i: usize, k: usize| {
                let mut p = ab;
                let mut m = ab;
                p[k] += h;
                m[k] -= h;
                (d.distort(p)[i] - d.distort(m)[i]) / (2.0 * h)
            };
            assert!((jaa - fd(0, 0)).abs() < 1e-9);
            assert!((jab - fd(0, 1)).abs() < 1e-9);
            assert!((jab - fd(1, 0)).abs() < 1e-9);
            assert!((jbb - fd(1, 1)).abs() < 1e-9);
        }
    }

    #[test]
    fn tilt_about_y_known_value() {
        // Plane tilted about Y by tau: the pixel u along the row through the principal point sits at
        // (u cos tau, 0, F - u sin tau) in the camera frame.
        let tau = 1.0 * DEG;
        let f = 2000.0;
        let cam = Camera::new(CameraParams {
            tilt: FocalPlaneTilt { about_x_rad: 0.0, about_y_rad: tau },
            ..CameraParams::pinhole(1000, 1000, f)
        })
        .unwrap();
        for u in [-500.0, -123.4, 250.0, 500.0] {
            let v = cam.pixel_to_ray([500.0 + u, 500.0]).unwrap();
            let expect = Vector3::new(u * tau.cos(), 0.0, f - u * tau.sin()).normalize();
            assert!((v - expect).norm() < 1e-15);
        }
        // And about X by tau: (0, w cos tau, F + w sin tau).
        let cam = Camera::new(CameraParams {
            tilt: FocalPlaneTilt { about_x_rad: tau, about_y_rad: 0.0 },
            ..CameraParams::pinhole(1000, 1000, f)
        })
        .unwrap();
        for w in [-500.0, 77.0, 500.0] {
            let v = cam.pixel_to_ray([500.0, 500.0 + w]).unwrap();
            let expect = Vector3::new(0.0, w * tau.cos(), f + w * tau.sin()).normalize();
            assert!((v - expect).norm() < 1e-15);
        }
    }

    #[test]
    fn forward_model_equals_opencv_formula() {
        // OpenCV's projectPoints with the tilted-sensor model, written out as in its documentation.
        let params = distorted_tilted();
        let cam = Camera::new(params).unwrap();
        let BrownConrady { k1, k2, k3, p1, p2 } = params.distortion;
        let (tx, ty) = (params.tilt.about_x_rad, params.tilt.about_y_rad);
        let ry = nalgebra::Matrix3::new(ty.cos(), 0.0, -ty.sin(), 0.0, 1.0, 0.0, ty.sin(), 0.0, ty.cos());
        let rx = nalgebra::Matrix3::new(1.0, 0.0, 0.0, 0.0, tx.cos(), tx.sin(), 0.0, -tx.sin(), tx.cos());
        let r = ry * rx;
        let m = nalgebra::Matrix3::new(r[(2, 2)], 0.0, -r[(0, 2)], 0.0, r[(2, 2)], -r[(1, 2)], 0.0, 0.0, 1.0) * r;
        let (fx, cx, cy) =
            (params.focal_length_px, params.principal_point_px[0] - 0.5, params.principal_point_px[1] - 0.5);
        for v in [Vector3::new(0.05, -0.1, 1.0), Vector3::new(-0.15, 0.12, 1.0), Vector3::new(0.0, 0.0, 1.0)] {
            let (x, y) = (v.x / v.z, v.y / v.z);
            let r2 = x * x + y * y;
            let s = 1.0 + k1 * r2 + k2 * r2 * r2 + k3 * r2 * r2 * r2;
            let xd = x * s + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x);
            let yd = y * s + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y;
            let q = m * Vector3::new(xd, yd, 1.0);
            let (u_cv, v_cv) = (fx * q.x / q.z + cx, fx * q.y / q.z + cy);
            let p = cam.ray_to_pixel(&v).unwrap();
            assert!((p[0] - (u_cv + 0.5)).abs() < 1e-9 && (p[1] - (v_cv + 0.5)).abs() < 1e-9, "{p:?} {u_cv} {v_cv}");
        }
    }

    #[test]
    fn bad_parameters_name_the_field() {
        let ok = distorted_tilted();
        let cases: Vec<(CameraParams, &str)> = vec![
            (CameraParams { width_px: 0, ..ok }, "width_px"),
            (CameraParams { height_px: 0, ..ok }, "height_px"),
            (CameraParams { focal_length_px: 0.0, ..ok }, "focal_length_px"),
            (CameraParams { focal_length_px: -5.0, ..ok }, "focal_length_px"),
            (CameraParams { focal_length_px: f64::NAN, ..ok }, "focal_length_px"),
            (CameraParams { focal_length_px: f64::INFINITY, ..ok }, "focal_length_px"),
            (CameraParams { principal_point_px: [f64::NAN, 1.0], ..ok }, "principal_point_px.x"),
            (CameraParams { principal_point_px: [1.0, f64::NEG_INFINITY], ..ok }, "principal_point_px.y"),
            (CameraParams { distortion: BrownConrady { k1: f64::NAN, ..ok.distortion }, ..ok }, "k1"),
            (CameraParams { distortion: BrownConrady { k2: f64::INFINITY, ..ok.distortion }, ..ok }, "k2"),
            (CameraParams { distortion: BrownConrady { k3: f64::NAN, ..ok.distortion }, ..ok }, "k3"),
            (CameraParams { distortion: BrownConrady { p1: f64::NAN, ..ok.distortion }, ..ok }, "p1"),
            (CameraParams { distortion: BrownConrady { p2: f64::NAN, ..ok.distortion }, ..ok }, "p2"),
            (
                CameraParams { tilt: FocalPlaneTilt { about_x_rad: f64::NAN, about_y_rad: 0.0 }, ..ok },
                "tilt.about_x_rad",
            ),
            (CameraParams { tilt: FocalPlaneTilt { about_x_rad: 0.0, about_y_rad: 2.0 }, ..ok }, "tilt.about_y_rad"),
            // A tilt so large that a corner of a wide sensor does not meet the plane in front of the lens.
            (
                CameraParams {
                    tilt: FocalPlaneTilt { about_x_rad: 0.0, about_y_rad: 1.4 },
                    ..CameraParams::pinhole(1000, 1000, 100.0)
                },
                "tilt",
            ),
        ];
        for (params, field) in cases {
            assert_eq!(field_of(Camera::new(params).unwrap_err()), field, "{params:?}");
        }
    }

    #[test]
    fn distortion_that_folds_inside_the_field_is_rejected() {
        // 60 deg FOV: the corner is at normalised radius 0.82; k1 = -0.5 folds at r = 0.82 (distorted 0.54).
        let f = focal_length_px_from_fov(60.0 * DEG, 1024.0).unwrap();
        let params = CameraParams {
            distortion: BrownConrady { k1: -0.5, ..Default::default() },
            ..CameraParams::pinhole(1024, 1024, f)
        };
        let err = Camera::new(params).unwrap_err();
        let msg = err.to_string();
        assert!(msg.contains("distortion") && msg.contains("folds over"), "{msg}");
        // The same lens on a sensor that stays inside the fold is fine, and its domain stops at the fold.
        let small = CameraParams { width_px: 512, height_px: 512, principal_point_px: [256.0, 256.0], ..params };
        let cam = Camera::new(small).unwrap();
        let r_fold = (1.0f64 / 1.5).sqrt();
        assert!(cam.domain_radius() <= r_fold && cam.domain_radius() > 0.97 * r_fold, "{}", cam.domain_radius());
        // A ray beyond the fold is not imaged, rather than landing on a pixel another ray also reaches.
        let v = Vector3::new(0.9, 0.0, 1.0);
        assert!(matches!(cam.ray_to_pixel(&v), Err(Error::NotImaged(_))));
    }

    #[test]
    fn rays_not_imaged_and_bad_pixels() {
        let cam = Camera::new(distorted_tilted()).unwrap();
        for v in [Vector3::new(0.0, 0.0, -1.0), Vector3::new(1.0, 0.0, 0.0), Vector3::new(f64::NAN, 0.0, 1.0)] {
            assert!(matches!(cam.ray_to_pixel(&v), Err(Error::NotImaged(_))));
            assert!(matches!(pinhole(10, 10, 5.0).ray_to_pixel(&v), Err(Error::NotImaged(_))));
        }
        assert_eq!(field_of(cam.pixel_to_ray([f64::NAN, 0.0]).unwrap_err()), "x_px");
        assert_eq!(field_of(cam.pixel_to_ray([0.0, f64::INFINITY]).unwrap_err()), "y_px");
        // Far outside the sensor, the distortion cannot be inverted within its domain.
        assert!(matches!(cam.pixel_to_ray([1e6, 0.0]), Err(Error::NotImaged(_))));
    }

    #[test]
    fn batch_helpers_match_and_mark_failures() {
        let cam = Camera::new(distorted_tilted()).unwrap();
        let px = [[0.5, 0.5], [f64::NAN, 3.0], [1000.0, 700.0]];
        let mut rays = Vec::new();
        assert_eq!(cam.pixels_to_rays(&px, &mut rays), 1);
        assert_eq!(rays.len(), 3);
        assert_eq!(rays[0], cam.pixel_to_ray(px[0]).unwrap());
        assert!(rays[1].iter().all(|c| c.is_nan()));
        let mut back = vec![[1.0, 1.0]; 7];
        rays[1] = Vector3::new(0.0, 0.0, -1.0);
        assert_eq!(cam.rays_to_pixels(&rays, &mut back), 1);
        assert_eq!(back.len(), 3);
        assert!((back[2][0] - 1000.0).abs() < 1e-9 && (back[2][1] - 700.0).abs() < 1e-9);
        assert!(back[1][0].is_nan() && back[1][1].is_nan());
    }
}
