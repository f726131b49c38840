//! The outlier gate of step 6 (solver module docs): every match whose leverage-corrected (deleted) pixel
//! residual is improbable against its own sigma times the robust scale of all of them leaves the fit, at every
//! round of the refinement and once more at the final attitude.
//!
//! May touch: `Solver::match_of` (drops matches), `gate_rows`, `gate_z`, `z` (scratch). Reads `Solver::field` and
//! `Solver::k1`.

use super::SolveParams;
use super::Solver;
use super::model::model_rows;

/// Largest leverage (eigenvalue of a star's 2 x 2 hat-matrix block) the outlier gate corrects for: a star that
/// alone determines a parameter (leverage 1) has no residual to test, and its deleted residual would be infinite.
pub const MAX_GATE_LEVERAGE: f64 = 0.9;

/// Without per-star sigmas, the smallest centroid scatter the outlier gate assumes, pixels (a systematics floor:
/// centroids of real stars are not better than this; see `Solver::gate`).
pub const MIN_GATE_SIGMA_PX: f64 = 0.05;

/// One match as the outlier gate sees it.
#[derive(Debug, Clone, Copy)]
pub(super) struct GateRow {
    pub(super) c: usize,
    pub(super) rows: [nalgebra::Vector5<f64>; 2],
    pub(super) e: [f64; 2],
    pub(super) sigma: f64,
}

/// `sqrt(e^T (I - H)^-1 e) / sigma` for the star's 2 x 2 hat-matrix block `H = w A inv A^T` (`A` its two Jacobian
/// rows, `w = 1 / sigma^2`), the eigenvalues of `H` capped at [`MAX_GATE_LEVERAGE`]; `|e| / sigma` without `inv`.
/// Closed-form 2 x 2 eigen-decomposition (no iteration).
fn deleted_residual(g: &GateRow, inv: Option<&nalgebra::Matrix5<f64>>) -> f64 {
    let [ex, ey] = g.e;
    let Some(inv) = inv else { return ex.hypot(ey) / g.sigma };
    let [ra, rb] = &g.rows;
    let (ia, ib) = (inv * ra, inv * rb);
    let w = 1.0 / (g.sigma * g.sigma);
    let (a, b, c) = (ra.dot(&ia) * w, ra.dot(&ib) * w, rb.dot(&ib) * w);
    let m = 0.5 * (a + c);
    let r = (0.25 * (a - c) * (a - c) + b * b).sqrt();
    let q = if m + r <= MAX_GATE_LEVERAGE {
        // Both eigenvalues below the cap: the plain inverse of I - H.
        let det = (1.0 - a) * (1.0 - c) - b * b;
        ((1.0 - c) * ex * ex + 2.0 * b * ex * ey + (1.0 - a) * ey * ey) / det
    } else {
        // The larger eigenvector (b, l1 - a) (or an axis when H is diagonal), the other orthogonal to it.
        let l1 = m + r;
        let (vx, vy) = if b.abs() > 1e-300 {
            (b, l1 - a)
        } else if a >= c {
            (1.0, 0.0)
        } else {
            (0.0, 1.0)
        };
        let n = vx.hypot(vy);
        let (vx, vy) = (vx / n, vy / n);
        let p1 = vx * ex + vy * ey;
        let p2 = -vy * ex + vx * ey;
        p1 * p1 / (1.0 - l1.clamp(0.0, MAX_GATE_LEVERAGE)) + p2 * p2 / (1.0 - (m - r).clamp(0.0, MAX_GATE_LEVERAGE))
    };
    q.max(0.0).sqrt() / g.sigma
}

/// What the refinement fits at the gate's round: the focal length `f` (pixels) and principal point `center`
/// (pixels) of the model, and whether `f` is fitted (FOV mode).
#[derive(Debug, Clone, Copy)]
pub(super) struct GateFit {
    pub(super) f: f64,
    pub(super) center: [f64; 2],
    pub(super) fit_f: bool,
}

impl Solver {
    /// Drops from `self.match_of` every match whose pixel residual at the current projection (`self.field`),
    /// corrected for its leverage (the deleted residual of `deleted_residual`: what it would be in a fit without
    /// the star), is improbable: above `outlier_gate_sigma` times its own sigma (the caller's, else the default) times the robust
    /// scale of all the normalised residuals (their median over 1.1774, the median of a 2-D Gaussian's radius in
    /// sigmas). With the caller's sigmas the scale is at least 1, so honest sigmas gate at `outlier_gate_sigma`;
    /// without them the default sigma is only a placeholder and the scale goes both ways, down to
    /// [`MIN_GATE_SIGMA_PX`] (a false match at the frame's edge 1.7 px from its star, pulling the fitted focal
    /// length, stayed inside a 2.5 px gate of stars measured to 0.3 px). Recomputed at every round of the
    /// refinement, so a star dropped while the attitude was still rough comes back once it fits. A hot pixel or a
    /// false source on a catalog star whose own image is missing fits badly at its small sigma and leaves the fit.
    pub(super) fn gate(&mut self, xy: &[[f64; 2]], sigma_px: Option<&[f64]>, params: &SolveParams, fit: GateFit) {
        let sigma_of = |c: usize| sigma_px.map_or(params.default_sigma_px, |v| v[c]);
        // The hat matrix of the weighted fit in (w, F, k1) (the columns the solve fits; the others pinned).
        let with_k1 = fit.fit_f && self.k1 != 0.0;
        let mut jtj = nalgebra::Matrix5::<f64>::zeros();
        self.gate_rows.clear();
        for (c, &s) in self.match_of.iter().enumerate() {
            if s == usize::MAX {
                continue;
            }
            let (mut rows, _) = model_rows(&self.field[s].v_cam, xy[c], fit.center, fit.f, self.k1, with_k1);
            if !fit.fit_f {
                for r in &mut rows {
                    r[3] = 0.0;
                }
            }
            let sigma = sigma_of(c);
            let w = 1.0 / (sigma * sigma);
            for row in &rows {
                jtj += row * row.transpose() * w;
            }
            let p = self.field[s].pixel;
            self.gate_rows.push(GateRow { c, rows, e: [xy[c][0] - p[0], xy[c][1] - p[1]], sigma });
        }
        if !fit.fit_f {
            jtj[(3, 3)] = 1.0;
        }
        if !with_k1 {
            jtj[(4, 4)] = 1.0;
        }
        let n_par = 3 + usize::from(fit.fit_f) + usize::from(with_k1);
        let inv = (2 * self.gate_rows.len() > n_par + 1).then(|| jtj.try_inverse()).flatten();
        // Normalised deleted residual (`deleted_residual`): the residual the star would have in a fit without
        // it. A false match that alone pulls a parameter (one star on the far side of a cluster, dragging the
        // focal length) hides its misfit in the fit; left out, it shows.
        self.gate_z.clear();
        self.z.clear();
        for g in &self.gate_rows {
            let z = deleted_residual(g, inv.as_ref());
            self.gate_z.push(z);
            self.z.push(z);
        }
        if self.z.len() < 2 {
            return;
        }
        let mid = self.z.len() / 2;
        self.z.select_nth_unstable_by(mid, f64::total_cmp);
        let floor = if sigma_px.is_some() { 1.0 } else { MIN_GATE_SIGMA_PX / params.default_sigma_px };
        let limit = params.outlier_gate_sigma * (self.z[mid] / 1.1774).max(floor);
        for (g, &z) in self.gate_rows.iter().zip(&self.gate_z) {
            if !(z <= limit) {
                self.match_of[g.c] = usize::MAX;
            }
        }
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    /// The closed-form deleted residual equals `sqrt(sum_k (v_k . e)^2 / (1 - min(l_k, cap))) / sigma` from an
    /// iterative eigen-decomposition of the hat-matrix block, below and above the leverage cap.
    #[test]
    fn deleted_residual_matches_the_eigen_decomposition() {
        let mut seed = 12345u64;
        let mut next = || {
            seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            ((seed >> 11) as f64) / ((1u64 << 53) as f64) - 0.5
        };
        for trial in 0..200 {
            let m = nalgebra::Matrix5::from_fn(|_, _| next());
            let scale = if trial % 2 == 0 { 0.3 } else { 3.0 }; // small and large leverages
            let inv = m * m.transpose() * scale + nalgebra::Matrix5::identity() * 1e-3;
            let rows = [nalgebra::Vector5::from_fn(|_, _| next()), nalgebra::Vector5::from_fn(|_, _| next())];
            let g = GateRow { c: 0, rows, e: [next(), next()], sigma: 0.7 + next() };
            let w = 1.0 / (g.sigma * g.sigma);
            let h = nalgebra::Matrix2::new(
                rows[0].dot(&(inv * rows[0])),
                rows[0].dot(&(inv * rows[1])),
                rows[1].dot(&(inv * rows[0])),
                rows[1].dot(&(inv * rows[1])),
            ) * w;
            let eig = h.symmetric_eigen();
            let e = nalgebra::Vector2::new(g.e[0], g.e[1]);
            let q: f64 = (0..2)
                .map(|k| {
                    eig.eigenvectors.column(k).dot(&e).powi(2)
                        / (1.0 - eig.eigenvalues[k].clamp(0.0, MAX_GATE_LEVERAGE))
                })
                .sum();
            let want = q.sqrt() / g.sigma;
            let got = deleted_residual(&g, Some(&inv));
            assert!((got - want).abs() <= 1e-9 * want.max(1.0), "trial {trial}: {got} vs {want}");
        }
        let g = GateRow { c: 0, rows: [nalgebra::Vector5::zeros(); 2], e: [3.0, 4.0], sigma: 2.0 };
        assert_eq!(deleted_residual(&g, None), 2.5);
    }
}
