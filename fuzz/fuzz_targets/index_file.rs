//! The pattern-index file reader on corrupted bytes, against a small catalog (the packaged one cut to
//! V <= 2.5). Input: one mode byte, then the file. Mode bit 0 rewrites the payload checksum, bit 1 the
//! catalog checksum and star count, so the structural checks behind them are reached; the seeds are that
//! catalog's real 30-60 deg index, truncated and mutated. An index that parses must serialise back to the same
//! bytes (the reserved field aside), answer bucket look-ups, and, with mode bit 2, drive a solve of a real
//! star field. Must never panic; every refusal is `Error::CatalogFile`.
#![no_main]

use libfuzzer_sys::fuzz_target;
use startrack::Error;
use startrack::catalog::fnv1a64;
use startrack::identify::pattern_index::HEADER_SIZE;
use startrack::identify::{Optics, PatternIndex, SolveOutcome, SolveParams, Solver};
use startrack::units::DEG;
use startrack_fuzz::scene::{field, pinhole};
use startrack_fuzz::sky::small_catalog;

const CATALOG_CHECKSUM_AT: usize = 16;
const CATALOG_COUNT_AT: usize = 24;
const PAYLOAD_CHECKSUM_AT: usize = 112;
const RESERVED: std::ops::Range<usize> = 120..128;

fn patch(bytes: &mut [u8], mode: u8) {
    if bytes.len() < HEADER_SIZE {
        return;
    }
    let cat = small_catalog();
    if mode & 2 != 0 {
        bytes[CATALOG_CHECKSUM_AT..CATALOG_CHECKSUM_AT + 8]
            .copy_from_slice(&cat.params().payload_checksum.to_le_bytes());
        bytes[CATALOG_COUNT_AT..CATALOG_COUNT_AT + 4].copy_from_slice(&(cat.len() as u32).to_le_bytes());
    }
    if mode & 1 != 0 {
        let sum = fnv1a64(&bytes[HEADER_SIZE..]);
        bytes[PAYLOAD_CHECKSUM_AT..PAYLOAD_CHECKSUM_AT + 8].copy_from_slice(&sum.to_le_bytes());
    }
}

fn exercise(idx: &PatternIndex, bytes: &[u8], mode: u8) {
    let mut back = idx.to_bytes();
    back[RESERVED].copy_from_slice(&bytes[RESERVED]);
    assert!(back == bytes, "index round trip changed the bytes");
    for key in [[0u32; 5], [1, 2, 3, 4, 5], [u32::MAX; 5], [49, 49, 49, 49, 49]] {
        let (s, e) = idx.bucket_range(&key);
        assert!(s <= e && e as usize <= idx.len());
        assert_eq!(idx.bucket(&key).len(), (e - s) as usize);
    }
    if mode & 4 != 0 {
        let cat = small_catalog();
        let Some(cam) = pinhole(1024, 1024, 45.0 * DEG) else { return };
        let q = nalgebra::UnitQuaternion::from_euler_angles(0.3, -0.2, 1.1);
        let xy: Vec<[f64; 2]> = field(cat, &cam, &q, 99.0).iter().map(|s| s.pixel).collect();
        let params = SolveParams { max_candidates: 200, ..SolveParams::default() };
        let out = Solver::new().solve(cat, idx, &xy, None, Optics::Camera(&cam), &params, &mut |_| false);
        if let Ok(SolveOutcome::Solved(s)) = out {
            assert!(s.matches.iter().all(|m| m.centroid_index < xy.len() && m.catalog_index < cat.len()));
        }
    }
}

fuzz_target!(|data: &[u8]| {
    let Some((&mode, file)) = data.split_first() else { return };
    let mut bytes = file.to_vec();
    patch(&mut bytes, mode);
    match PatternIndex::from_bytes(&bytes, small_catalog()) {
        Ok(idx) => exercise(&idx, &bytes, mode),
        Err(e) => assert!(matches!(e, Error::CatalogFile { .. }), "untyped refusal {e:?}"),
    }
});
