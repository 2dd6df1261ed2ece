//! The exact inputs of the defects the fuzzer found, each read under the
//! same oracles as a fuzz case (panic, allocation bound) and a time limit,
//! so that the defect cannot come back unnoticed.

use std::sync::mpsc;
use std::time::Duration;

use crate::{Outcome, check, readers, scratch};

/// Reads `bytes` with the reader called `name` on a thread of its own;
/// fails on a panic, an allocation beyond the bound, or no answer within
/// `limit`.
fn survives(name: &'static str, tag: &str, bytes: Vec<u8>, limit: Duration) {
    let all = readers::all();
    let reader = all
        .iter()
        .find(|r| r.name == name)
        .unwrap_or_else(|| panic!("no reader {name}"));
    let (read, ext) = (reader.read, reader.ext);
    let dir = scratch(&format!("regression-{tag}"));
    let file = dir.join(format!("case.{ext}"));
    let (tx, rx) = mpsc::channel();
    let path = file.clone();
    std::thread::spawn(move || {
        let _ = tx.send(check(name, 0, read, &path, &bytes));
    });
    let outcome = rx
        .recv_timeout(limit)
        .unwrap_or_else(|_| panic!("{name}: no answer within {limit:?}"));
    let _ = std::fs::remove_dir_all(&dir);
    assert!(
        matches!(outcome, Outcome::Survived { .. }),
        "{name}: {outcome:?}"
    );
}

const LIMIT: Duration = Duration::from_secs(10);

/// tipsy-array case 404: the count line claims 1048577 particles in an
/// 8-byte file; the reader reserved room for min(count, 2^20) values
/// (8 MiB) before reading any.
#[test]
fn array_count_does_not_size_the_allocation() {
    survives("tipsy-array", "array-count", b"1048577\n".to_vec(), LIMIT);
}

/// toml case 434 grown: an unknown key of 4 MiB. Looking for the closest
/// valid key to suggest ran the full edit distance against every
/// parameter name twice, linear in the key's length with a large factor
/// (case 434's 100 kB key took 1.8 s; this one ran past the 10 s limit,
/// and takes 0.3 s with the length bound).
#[test]
fn huge_unknown_toml_key_is_refused_quickly() {
    let mut text = b"[run]\n".to_vec();
    text.extend(std::iter::repeat_n(b'k', 4 << 20));
    text.extend_from_slice(b" = 1\n");
    survives("toml", "huge-key", text, LIMIT);
}

/// A checkpoint whose parameter-text length is so close to 2^64 that the
/// header's length plus the text, rounded up to a multiple of 8, no longer
/// fits in a u64: the check of the lengths against the file's overflowed
/// (a panic with overflow checks, a wrapped length without). The checksum
/// is correct, so the length check is what must refuse it.
#[test]
fn checkpoint_text_length_near_2_64_is_refused() {
    let seed = &crate::seeds::checkpoints()[1];
    let mut b = seed.bytes.clone();
    // The header's layout (crates/integrate/src/checkpoint.rs, version 5):
    // the rank count at 88, the text length at 104, 112 bytes in all.
    let n_ranks = u64::from_ne_bytes(b[88..96].try_into().unwrap());
    let text_len = u64::MAX - 112 - 8 * n_ranks - 3;
    b[104..112].copy_from_slice(&text_len.to_ne_bytes());
    let body = b.len() - 8;
    let sum = benzine_integrate::checkpoint::checksum(&b[..body]);
    b[body..].copy_from_slice(&sum.to_ne_bytes());
    survives("checkpoint", "text-length", b, LIMIT);
}

/// hdf5 case 716 (and the other hangs and crashes of docs/fuzz.md): a
/// global heap collection (the `/Parameters` strings) whose free-space
/// object claims 0 bytes. libhdf5 1.10.8 walks the collection's objects
/// without end when a string attribute is read (seen with gdb in
/// `H5HG_read`, under `H5Aread`); the reader now checks the collection
/// before the library opens the file. Made here from a seed by setting
/// that size to 0.
#[test]
fn hdf5_global_heap_that_does_not_advance_is_refused() {
    if !benzine_io::gadget_hdf5::ENABLED {
        return;
    }
    let dir = scratch("regression-gheap");
    let mut b = crate::seeds::hdf5(&dir)[0].bytes.clone();
    let at = b
        .windows(4)
        .position(|w| w == b"GCOL")
        .expect("a global heap in the seed");
    let word = |b: &[u8], p: usize| u64::from_le_bytes(b[p..p + 8].try_into().unwrap());
    let size = word(&b, at + 8) as usize;
    let mut p = at + 16;
    while u16::from_le_bytes([b[p], b[p + 1]]) != 0 {
        p += 16 + (word(&b, p + 8) as usize).next_multiple_of(8);
        assert!(
            p + 16 <= at + size,
            "no free-space object in the seed's heap"
        );
    }
    b[p + 8..p + 16].fill(0);
    let file = dir.join("case.hdf5");
    std::fs::write(&file, &b).unwrap();
    let read = readers::all()
        .into_iter()
        .find(|r| r.name == "hdf5")
        .expect("the hdf5 reader")
        .read;
    let (tx, rx) = mpsc::channel();
    let path = file.clone();
    std::thread::spawn(move || {
        let _ = tx.send(read(&path, &[]));
    });
    let result = rx
        .recv_timeout(LIMIT)
        .unwrap_or_else(|_| panic!("no answer within {LIMIT:?}: the hang is back"));
    let _ = std::fs::remove_dir_all(&dir);
    let e = result.expect_err("a heap that does not advance must be refused");
    assert!(
        e.contains("global heap") && e.contains("claims 0 bytes"),
        "{e}"
    );
}
