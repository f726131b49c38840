//! Shared pieces of the startrack fuzz targets (`fuzz_targets/*.rs`, `docs/fuzzing.md`).
//!
//! - [`pick`]: values drawn from the fuzzer's bytes that are mostly near a valid setting and sometimes anything
//!   (NaN, infinities, zero, huge), so a target gets past the input checks often enough to reach the code
//!   behind them, and still throws every bit pattern at those checks.
//! - [`sky`]: the packaged onboard catalog, a pattern index built once per process, small catalogs cut from it,
//!   and re-encoding a catalog file with a consistent header (count and checksum).
//! - [`render`]: Gaussian spots drawn into a frame, for targets that need stars in their pixels.

pub mod configs;
pub mod pick;
pub mod render;
pub mod scene;
pub mod sky;
