//! Lost-in-space acquisition: the tracker's [`Acquirer`] backed by full-frame detection and the pattern-index
//! solver of [`crate::identify`].
//!
//! Algorithm: detect the whole frame ([`Detector::detect_any_into`]); hand the brightest centroids, with their
//! per-star sigma, to [`Solver::solve`] with the tracker's calibrated camera ([`Optics::Camera`]); a
//! [`SolveOutcome::Solved`] becomes an [`Acquisition`] carrying the solver's verified attitude and QUEST
//! covariance. The tracker's hint is ignored: this acquirer needs no prior, which is what makes reacquisition
//! after a lost lock autonomous. Every answer has passed the solver's verification against the whole catalog
//! (false-match probability below `SolveParams::false_match_threshold`), so a wrong attitude is never returned
//! as acquired.
//!
//! Caveats: the solve time is bounded by `SolveParams::max_candidates` (the tracker must stay deterministic, so
//! no clock is read here). A frame whose detection status is unusable, or with fewer than four stars, fails
//! without a solve.

use std::sync::Arc;

use crate::attitude::AttitudeEstimate;
use crate::catalog::Catalog;
use crate::detect::image::AnyFrame;
use crate::detect::{DetectConfig, Detections, Detector};
use crate::error::Result;
use crate::identify::{Optics, PatternIndex, SolveOutcome, SolveParams, Solver};

use super::acquire::{AcquireContext, AcquireFailure, AcquireOutcome, Acquirer, Acquisition};

/// Fewest centroids the lost-in-space solver can use (one 4-star pattern).
const MIN_CENTROIDS: usize = 4;

/// Lost-in-space acquisition (module docs).
#[derive(Debug)]
pub struct LostInSpaceAcquirer {
    detector: Detector,
    detections: Detections,
    solver: Solver,
    index: Arc<PatternIndex>,
    params: SolveParams,
    xy_px: Vec<[f64; 2]>,
    sigma_px: Vec<f64>,
}

impl LostInSpaceAcquirer {
    /// An acquirer detecting with `detect` and solving with `params` against `index` (which must have been built
    /// from the tracker's catalog: checked at [`LostInSpaceAcquirer::check_catalog`] and by every solve).
    pub fn new(detect: DetectConfig, index: Arc<PatternIndex>, params: SolveParams) -> Result<Self> {
        params.validate()?;
        Ok(LostInSpaceAcquirer {
            detector: Detector::new(detect)?,
            detections: Detections::default(),
            solver: Solver::new(),
            index,
            params,
            xy_px: Vec::new(),
            sigma_px: Vec::new(),
        })
    }

    /// Errors with [`crate::Error::InvalidParameter`] (field `index`) unless the index was built from `catalog`.
    pub fn check_catalog(&self, catalog: &Catalog) -> Result<()> {
        if self.index.catalog_checksum() == catalog.params().payload_checksum {
            Ok(())
        } else {
            Err(crate::Error::invalid(
                "index",
                "built from another catalog",
                "an index built from the tracker's catalog",
            ))
        }
    }

    /// The last frame's full-frame detections.
    pub fn detections(&self) -> &Detections {
        &self.detections
    }
}

impl Acquirer for LostInSpaceAcquirer {
    fn acquire(&mut self, frame: &AnyFrame<'_>, ctx: &AcquireContext<'_>) -> AcquireOutcome {
        self.detector.detect_any_into(frame, &mut self.detections);
        let status = self.detections.status;
        if !status.is_usable() {
            return AcquireOutcome::Failed(AcquireFailure::Unusable(status));
        }
        self.xy_px.clear();
        self.sigma_px.clear();
        for s in &self.detections.stars {
            self.xy_px.push([s.x_px, s.y_px]);
            self.sigma_px.push(s.sigma_px);
        }
        if self.xy_px.len() < MIN_CENTROIDS {
            return AcquireOutcome::Failed(AcquireFailure::TooFewStars { found: self.xy_px.len() });
        }
        let outcome = self.solver.solve(
            ctx.catalog,
            &self.index,
            &self.xy_px,
            Some(&self.sigma_px),
            Optics::Camera(ctx.camera),
            &self.params,
            &mut |_| false,
        );
        match outcome {
            Ok(SolveOutcome::Solved(sol)) => AcquireOutcome::Acquired(Acquisition {
                estimate: AttitudeEstimate {
                    cam_from_icrs: sol.cam_from_icrs,
                    covariance_cam_rad2: sol.covariance_cam_rad2,
                    loss: f64::NAN,
                    lambda_max: f64::NAN,
                    n_stars: sol.matches.len(),
                },
                rms_residual_rad: sol.rms_residual_rad,
            }),
            Ok(SolveOutcome::TooFewStars { got }) => AcquireOutcome::Failed(AcquireFailure::TooFewStars { found: got }),
            // No match, budget spent, or input the solver refuses (e.g. a non-finite centroid): no attitude.
            Ok(SolveOutcome::NoMatch { .. } | SolveOutcome::Timeout { .. }) | Err(_) => {
                AcquireOutcome::Failed(AcquireFailure::NoMatch)
            }
        }
    }
}

/// The acquirers a tracker can be built with at run time (the Python binding chooses by argument).
#[derive(Debug)]
pub enum AnyAcquirer {
    /// The prior-based stand-in ([`super::PriorAcquirer`]).
    Prior(Box<super::PriorAcquirer>),
    /// Lost-in-space ([`LostInSpaceAcquirer`]).
    LostInSpace(Box<LostInSpaceAcquirer>),
}

impl Acquirer for AnyAcquirer {
    fn acquire(&mut self, frame: &AnyFrame<'_>, ctx: &AcquireContext<'_>) -> AcquireOutcome {
        match self {
            AnyAcquirer::Prior(a) => a.acquire(frame, ctx),
            AnyAcquirer::LostInSpace(a) => a.acquire(frame, ctx),
        }
    }
}
