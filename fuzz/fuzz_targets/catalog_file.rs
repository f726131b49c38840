//! The catalog file reader on corrupted bytes. Input: one mode byte, then the file. Mode bit 0 rewrites the
//! header's star count and checksum to agree with the records (so the record checks behind the checksum are
//! reached); the seeds are real catalog files cut from the packaged one, truncated and mutated. A catalog that
//! parses is queried (stars, HIP look-up, cones, a camera field) and, when small, indexed with mode bit 1; the
//! index must survive its own serialisation. Must never panic; every refusal is `Error::CatalogFile`.
#![no_main]

use libfuzzer_sys::fuzz_target;
use nalgebra::{UnitQuaternion, Vector3};
use startrack::Error;
use startrack::catalog::Catalog;
use startrack::identify::PatternIndex;
use startrack::units::DEG;
use startrack_fuzz::scene::{field, pinhole};
use startrack_fuzz::sky::{fix_catalog_header, small_index_params};

/// Largest catalog indexed per input (building is linear in the stars but not cheap).
const MAX_INDEXED_STARS: usize = 400;

fn exercise(cat: &Catalog, mode: u8) {
    let n = cat.len();
    for i in [0, n / 2, n.saturating_sub(1), n, n + 1] {
        if let Some(s) = cat.star(i) {
            assert_eq!(cat.find_hip(s.hip), Some(i), "HIP {} not found at {i}", s.hip);
        } else {
            assert!(i >= n);
        }
    }
    let mut out = Vec::new();
    let centre = cat.v_icrs().first().copied().unwrap_or_else(Vector3::z);
    for radius in [0.0, 1e-9, 5.0 * DEG, 90.0 * DEG, 180.0 * DEG, 4.0, f64::NAN, -1.0] {
        if cat.stars_in_cone(&centre, radius, &mut out).is_ok() {
            assert!(out.iter().all(|&i| i < n));
        }
    }
    if let Some(cam) = pinhole(640, 480, 20.0 * DEG) {
        let q = UnitQuaternion::rotation_between(&centre, &Vector3::z()).unwrap_or_else(UnitQuaternion::identity);
        assert!(field(cat, &cam, &q, 99.0).iter().all(|s| s.catalog_index < n));
    }
    if mode & 2 != 0 && n <= MAX_INDEXED_STARS {
        if let Ok(idx) = PatternIndex::build(cat, &small_index_params()) {
            let bytes = idx.to_bytes();
            match PatternIndex::from_bytes(&bytes, cat) {
                Ok(back) => assert_eq!(back.to_bytes(), bytes, "index round trip changed the bytes"),
                Err(e) => panic!("an index refused its own serialisation: {e}"),
            }
        }
    }
}

fuzz_target!(|data: &[u8]| {
    let Some((&mode, file)) = data.split_first() else { return };
    let mut bytes = file.to_vec();
    if mode & 1 != 0 {
        fix_catalog_header(&mut bytes);
    }
    match Catalog::from_bytes(&bytes) {
        Ok(cat) => exercise(&cat, mode),
        Err(e) => assert!(matches!(e, Error::CatalogFile { .. }), "untyped refusal {e:?}"),
    }
});
