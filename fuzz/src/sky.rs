//! The onboard catalog the package ships, indexes built once per process, and catalog-file surgery.

use std::sync::{Arc, OnceLock};

use startrack::catalog::{Catalog, HEADER_SIZE, RECORD_SIZE, fnv1a64};
use startrack::identify::{IndexParams, PatternIndex};
use startrack::units::DEG;

/// The packaged catalog file (V <= 7.5, epoch 2027.0), compiled into the target.
pub static CATALOG_FILE: &[u8] = include_bytes!("../../python/startrack/data/hip_v7.5_j2027.stcat");

/// Byte offset of `star_count` in the catalog header.
const STAR_COUNT_AT: usize = 16;
/// Byte offset of `payload_checksum` in the catalog header.
const CHECKSUM_AT: usize = 176;
/// Byte offset of `mag_v` (f32) in a star record.
const MAG_V_AT: usize = 28;

/// Rewrites the header's star count and payload checksum so they agree with the bytes after the header (the
/// record area is cut to whole records first). Lets a target reach the record checks behind the checksum.
pub fn fix_catalog_header(bytes: &mut Vec<u8>) {
    if bytes.len() < HEADER_SIZE {
        return;
    }
    let n = (bytes.len() - HEADER_SIZE) / RECORD_SIZE;
    bytes.truncate(HEADER_SIZE + n * RECORD_SIZE);
    bytes[STAR_COUNT_AT..STAR_COUNT_AT + 4].copy_from_slice(&(n as u32).to_le_bytes());
    let sum = fnv1a64(&bytes[HEADER_SIZE..]);
    bytes[CHECKSUM_AT..CHECKSUM_AT + 8].copy_from_slice(&sum.to_le_bytes());
}

/// The packaged catalog file keeping only the stars with `V <= mag_limit_v` (header made consistent).
pub fn catalog_file_brighter_than(mag_limit_v: f32) -> Vec<u8> {
    let mut out = CATALOG_FILE[..HEADER_SIZE].to_vec();
    for rec in CATALOG_FILE[HEADER_SIZE..].chunks_exact(RECORD_SIZE) {
        let mag = f32::from_le_bytes([rec[MAG_V_AT], rec[MAG_V_AT + 1], rec[MAG_V_AT + 2], rec[MAG_V_AT + 3]]);
        if mag <= mag_limit_v {
            out.extend_from_slice(rec);
        }
    }
    fix_catalog_header(&mut out);
    out
}

/// The packaged catalog, parsed once (shared, as the tracker takes it).
#[allow(clippy::expect_used)]
pub fn catalog_arc() -> &'static Arc<Catalog> {
    static C: OnceLock<Arc<Catalog>> = OnceLock::new();
    C.get_or_init(|| Arc::new(Catalog::from_bytes(CATALOG_FILE).expect("the packaged catalog parses")))
}

/// The packaged catalog, parsed once.
pub fn catalog() -> &'static Catalog {
    catalog_arc()
}

/// The 10-30 deg pattern index of [`catalog`] (the CLI's default range), built once (shared).
#[allow(clippy::expect_used)]
pub fn index_arc() -> &'static Arc<PatternIndex> {
    static I: OnceLock<Arc<PatternIndex>> = OnceLock::new();
    I.get_or_init(|| {
        let params = IndexParams::for_fov_range(10.0 * DEG, 30.0 * DEG);
        Arc::new(PatternIndex::build(catalog(), &params).expect("index builds"))
    })
}

/// The 10-30 deg pattern index of [`catalog`].
pub fn index() -> &'static PatternIndex {
    index_arc()
}

/// A small catalog: the packaged one cut to V <= 2.5 (about a hundred stars over the whole sky).
#[allow(clippy::expect_used)]
pub fn small_catalog() -> &'static Catalog {
    static C: OnceLock<Catalog> = OnceLock::new();
    C.get_or_init(|| Catalog::from_bytes(&catalog_file_brighter_than(2.5)).expect("the cut catalog parses"))
}

/// The index parameters of [`small_index`]: 30-60 deg, so the few bright stars make patterns.
pub fn small_index_params() -> IndexParams {
    IndexParams::for_fov_range(30.0 * DEG, 60.0 * DEG)
}

/// The pattern index of [`small_catalog`] (its serialisation seeds the index-file corpus).
#[allow(clippy::expect_used)]
pub fn small_index() -> &'static PatternIndex {
    static I: OnceLock<PatternIndex> = OnceLock::new();
    I.get_or_init(|| PatternIndex::build(small_catalog(), &small_index_params()).expect("small index builds"))
}
