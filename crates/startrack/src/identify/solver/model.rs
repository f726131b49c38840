//! The lens model of FOV mode (focal length unknown): a pinhole centred on the frame, with at most the radial
//! distortion `k1` (`x = c + F u (1 + k1 |u|^2)`, `u` normalised). Its rays, the Jacobian rows of a star's pixel
//! residual in `(w, F, k1)` (`w` a small camera-frame rotation), and the Gauss-Newton normal equations the
//! refinement, the outlier gate and the covariances are built from.
//!
//! Pure functions, except [`Solver::normal_equations`], which only reads the current matches (`Solver::match_of`
//! into `Solver::field`).

use nalgebra::{Matrix3, Vector3};

use super::Solver;

/// The ray of a pixel for a pinhole with principal point `c` and focal length `f` (pixels).
pub(super) fn pinhole_ray(p: [f64; 2], c: [f64; 2], f: f64) -> Vector3<f64> {
    Vector3::new(p[0] - c[0], p[1] - c[1], f).normalize()
}

/// Undistorts normalised coordinates of the radial model `u' = u (1 + k1 |u|^2)` by fixed-point iteration (the
/// model's `|k1| |u|^2` is below a few percent over the fields solved here, so a few rounds reach 1e-12).
#[inline]
pub(super) fn undistort_k1(ud: [f64; 2], k1: f64) -> [f64; 2] {
    if k1 == 0.0 {
        return ud;
    }
    let mut u = ud;
    for _ in 0..8 {
        let s = 1.0 + k1 * (u[0] * u[0] + u[1] * u[1]);
        u = [ud[0] / s, ud[1] / s];
    }
    u
}

/// The ray of a pixel for a centred radial-distortion pinhole (`k1 = 0`: [`pinhole_ray`]).
#[inline]
pub(super) fn radial_ray(p: [f64; 2], c: [f64; 2], f: f64, k1: f64) -> Vector3<f64> {
    let u = undistort_k1([(p[0] - c[0]) / f, (p[1] - c[1]) / f], k1);
    Vector3::new(u[0], u[1], 1.0).normalize()
}

/// The two Jacobian rows (x and y pixel) of the FOV-mode model `x = c + F s u`, `u = (vx / vz, vy / vz)`,
/// `s = 1 + k1 |u|^2`, `v -> v + w x v`, in `(w, F, k1)` for a star at `v_cam` (camera frame, unit vector), and the
/// pixel residual of the centroid `xy` (`center` the principal point, pixels). The `k1` column is zero unless
/// `with_k1`.
pub(super) fn model_rows(
    v: &Vector3<f64>,
    xy: [f64; 2],
    center: [f64; 2],
    f: f64,
    k1: f64,
    with_k1: bool,
) -> ([nalgebra::Vector5<f64>; 2], [f64; 2]) {
    let (iz, ux, uy) = (1.0 / v.z, v.x / v.z, v.y / v.z);
    let rho2 = ux * ux + uy * uy;
    let sc = 1.0 + k1 * rho2;
    // d(pi)/dv = [[1/z, 0, -x/z^2], [0, 1/z, -y/z^2]]; d(w x v)/dw = -[v]x;
    // d(s u)/du = s I + 2 k1 u u^T.
    let d = Matrix3::new(iz, 0.0, -ux * iz, 0.0, iz, -uy * iz, 0.0, 0.0, 0.0);
    let dd = Matrix3::new(
        sc + 2.0 * k1 * ux * ux,
        2.0 * k1 * ux * uy,
        0.0,
        2.0 * k1 * ux * uy,
        sc + 2.0 * k1 * uy * uy,
        0.0,
        0.0,
        0.0,
        0.0,
    );
    let jw = -(dd * d * v.cross_matrix()) * f;
    let (jk_x, jk_y) = if with_k1 { (f * rho2 * ux, f * rho2 * uy) } else { (0.0, 0.0) };
    let rows = [
        nalgebra::Vector5::new(jw[(0, 0)], jw[(0, 1)], jw[(0, 2)], sc * ux, jk_x),
        nalgebra::Vector5::new(jw[(1, 0)], jw[(1, 1)], jw[(1, 2)], sc * uy, jk_y),
    ];
    (rows, [xy[0] - center[0] - f * sc * ux, xy[1] - center[1] - f * sc * uy])
}

impl Solver {
    /// Gauss-Newton normal equations `(J^T W J, J^T W r, r^T W r)` of the FOV-mode model (pixel residuals of the
    /// matched centroids, `self.match_of` into `self.field`) in `(w, F, k1)` at `(f, k1)`, with the weight
    /// `weight(c)` of centroid `c` (1 / sigma^2, px^-2; 1 for the unweighted fit); the `k1` column is zero unless
    /// `with_k1`.
    pub(super) fn normal_equations(
        &self,
        xy: &[[f64; 2]],
        center: [f64; 2],
        f: f64,
        k1: f64,
        with_k1: bool,
        weight: impl Fn(usize) -> f64,
    ) -> (nalgebra::Matrix5<f64>, nalgebra::Vector5<f64>, f64) {
        let mut jtj = nalgebra::Matrix5::<f64>::zeros();
        let mut jtr = nalgebra::Vector5::<f64>::zeros();
        let mut chi2 = 0.0;
        for (c, &s) in self.match_of.iter().enumerate() {
            if s == usize::MAX {
                continue;
            }
            let (rows, res) = model_rows(&self.field[s].v_cam, xy[c], center, f, k1, with_k1);
            let wc = weight(c);
            for (row, r) in rows.iter().zip(res) {
                jtj += row * row.transpose() * wc;
                jtr += row * (r * wc);
                chi2 += r * r * wc;
            }
        }
        (jtj, jtr, chi2)
    }
}
