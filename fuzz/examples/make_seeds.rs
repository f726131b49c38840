//! Writes the seed files of the file-reader targets (`cargo +nightly run --release --example make_seeds`):
//! real catalog and index files cut from the packaged catalog, whole, truncated and with a flipped byte, each
//! behind the targets' mode byte. libFuzzer grows the corpus from these; `docs/fuzzing.md` says how to cmin it.

use std::fs;
use std::path::Path;

use startrack::catalog::{HEADER_SIZE, RECORD_SIZE};
use startrack_fuzz::sky::{CATALOG_FILE, catalog_file_brighter_than, fix_catalog_header, small_index};

fn write(dir: &Path, name: &str, mode: u8, file: &[u8]) -> std::io::Result<()> {
    let mut b = vec![mode];
    b.extend_from_slice(file);
    fs::write(dir.join(name), b)
}

fn main() -> std::io::Result<()> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("corpus");
    let cat_dir = root.join("catalog_file");
    fs::create_dir_all(&cat_dir)?;
    for k in [0usize, 1, 3, 40] {
        let mut f = CATALOG_FILE[..HEADER_SIZE + k * RECORD_SIZE].to_vec();
        fix_catalog_header(&mut f);
        write(&cat_dir, &format!("seed-first-{k}"), 1, &f)?;
        write(&cat_dir, &format!("seed-first-{k}-indexed"), 3, &f)?;
    }
    let bright = catalog_file_brighter_than(2.0);
    write(&cat_dir, "seed-v2", 3, &bright)?;
    write(&cat_dir, "seed-v2-raw", 0, &bright)?;
    write(&cat_dir, "seed-truncated-header", 0, &bright[..100])?;
    write(&cat_dir, "seed-truncated-record", 0, &bright[..HEADER_SIZE + 3 * RECORD_SIZE + 7])?;
    let mut flipped = bright.clone();
    flipped[HEADER_SIZE + 5] ^= 0x40;
    write(&cat_dir, "seed-flipped-vector", 1, &flipped)?;

    let idx_dir = root.join("index_file");
    fs::create_dir_all(&idx_dir)?;
    let idx = small_index().to_bytes();
    println!("small index: {} bytes, {} patterns", idx.len(), small_index().len());
    write(&idx_dir, "seed-index", 0, &idx)?;
    write(&idx_dir, "seed-index-solve", 4, &idx)?;
    write(&idx_dir, "seed-index-truncated", 1, &idx[..idx.len() / 2])?;
    let mut flipped = idx.clone();
    flipped[HEADER_SIZE + 3] ^= 0x10;
    write(&idx_dir, "seed-index-flipped", 5, &flipped)?;
    write(&idx_dir, "seed-index-header", 3, &idx[..HEADER_SIZE])?;
    Ok(())
}
