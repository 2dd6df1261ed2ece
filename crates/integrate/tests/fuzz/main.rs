//! A deterministic fuzz harness for every file reader of benzine, on
//! stable Rust, run by `cargo test` (issue 12: "every reader survives
//! mutated input").
//!
//! Each reader ([`readers::all`]) gets valid seed files made by benzine's
//! own writers ([`seeds`]), and each case mutates one seed
//! ([`mutate`]: cuts at structural boundaries, bit flips, extreme words,
//! splices, inserted and deleted chunks, and for text formats token-level
//! changes) and reads the result through every public entry point of the
//! format. A case fails when the reader
//!
//! - panics (caught with `catch_unwind`),
//! - makes one allocation larger than `64 * input length + 256 KiB`
//!   ([`alloc`], a counting global allocator: what an allocation sized by
//!   an unchecked count in the file looks like), or
//! - runs longer than `BENZINE_FUZZ_CASE_SECS` (default 10 s; a watchdog
//!   thread ends the process naming the case, since a hung thread cannot
//!   be stopped).
//!
//! An `Err` is the expected outcome; `Ok` is fine for harmless mutations.
//!
//! Environment:
//!
//! - `BENZINE_FUZZ_CASES`: cases over all readers, split evenly (default
//!   100000, the 10^5: measured at 26 s to 64 s of wall time for
//!   this binary on the 2-core machine shared with two other builds; see
//!   `docs/fuzz.md`).
//! - `BENZINE_FUZZ_SEED`: the base seed (default fixed, so CI runs the
//!   same cases every time; set it to explore others).
//! - `BENZINE_FUZZ_REPLAY=reader:case`: run that one case, print its
//!   mutation and result, and keep its input file. A failure message gives
//!   the value to use.
//! - `BENZINE_FUZZ_VERBOSE=1`: print every case before it runs (to find
//!   the case behind a crash that leaves no message, such as a stack
//!   overflow).

mod alloc;
mod mutate;
mod readers;
mod regressions;
mod seeds;

use std::io::Write;
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::{Duration, Instant};

use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64;

use mutate::Seed;
use readers::Reader;

#[global_allocator]
static ALLOC: alloc::PeakAlloc = alloc::PeakAlloc;

/// The default total number of cases (issue 12: 10^5 across the readers).
const DEFAULT_CASES: u64 = 100_000;
/// The default base seed.
const DEFAULT_SEED: u64 = 0x6265_6e7a_696e_6531;

fn env_u64(name: &str, default: u64) -> u64 {
    match std::env::var(name) {
        Ok(v) => v
            .trim()
            .parse()
            .unwrap_or_else(|_| panic!("{name}={v:?} is not a non-negative integer")),
        Err(_) => default,
    }
}

/// The largest single allocation a reader may make for `len` bytes of
/// input: a small multiple of what it reads, plus room for fixed buffers
/// (a 64 KiB read buffer, a parsed default parameter set).
fn allocation_bound(len: usize) -> usize {
    64 * len + (256 << 10)
}

/// FNV-1a: a stable hash of the reader's name, so that adding a reader
/// leaves the cases of the others unchanged.
fn name_hash(name: &str) -> u64 {
    name.bytes().fold(0xcbf2_9ce4_8422_2325, |h, b| {
        (h ^ u64::from(b)).wrapping_mul(0x0000_0100_0000_01b3)
    })
}

/// One case's input: which seed, what was done to it, the bytes.
struct Case {
    seed: String,
    mutation: String,
    bytes: Vec<u8>,
}

/// Case `k` of `reader` (deterministic in the base seed, the reader's name
/// and `k`).
fn make_case(reader: &Reader, own: &[Seed], pool: &[Seed], base: u64, k: u64) -> Case {
    let mut rng =
        Pcg64::seed_from_u64(base ^ name_hash(reader.name) ^ k.wrapping_mul(0x9E37_79B9_7F4A_7C15));
    let seed = &own[rng.random_range(0..own.len())];
    let (mut bytes, mut mutation) = mutate::mutate_bytes(&mut rng, seed, pool, reader.text);
    if let Some(fix) = reader.fixup
        && rng.random_bool(0.5)
    {
        fix(&mut bytes);
        mutation.push_str("; integrity check repaired");
    }
    Case {
        seed: seed.name.clone(),
        mutation,
        bytes,
    }
}

/// What one case did.
#[derive(Debug)]
enum Outcome {
    /// The reader accepted or refused the input; the largest allocation.
    Survived { ok: bool, peak: usize },
    /// The reader panicked or allocated beyond the bound.
    Failed(String),
}

/// Writes `bytes` to `file` and reads it with `reader`, under the panic
/// and allocation oracles.
fn check(
    reader: &'static str,
    case: u64,
    read: fn(&Path, &[u8]) -> Result<(), String>,
    file: &Path,
    bytes: &[u8],
) -> Outcome {
    std::fs::write(file, bytes).unwrap_or_else(|e| panic!("{}: {e}", file.display()));
    alloc::arm(reader, case);
    let result = catch_unwind(AssertUnwindSafe(|| read(file, bytes)));
    let peak = alloc::disarm();
    let bound = allocation_bound(bytes.len());
    match result {
        Err(payload) => {
            let msg = payload
                .downcast_ref::<String>()
                .cloned()
                .or_else(|| payload.downcast_ref::<&str>().map(|s| s.to_string()))
                .unwrap_or_else(|| "(no message)".to_string());
            Outcome::Failed(format!("panicked: {msg}"))
        }
        Ok(_) if peak > bound => Outcome::Failed(format!(
            "one allocation of {peak} bytes for {} bytes of input (bound {bound})",
            bytes.len()
        )),
        Ok(r) => Outcome::Survived {
            ok: r.is_ok(),
            peak,
        },
    }
}

/// The watchdog's view of the case in progress.
struct Progress {
    /// Milliseconds since `epoch` when the case started; 0 between cases.
    started_ms: AtomicU64,
    case: AtomicU64,
    done: AtomicBool,
}

/// Ends the process when a case of `name` runs longer than `limit`.
fn watchdog(name: &'static str, progress: Arc<Progress>, epoch: Instant, limit: Duration) {
    std::thread::spawn(move || {
        while !progress.done.load(Ordering::Relaxed) {
            std::thread::sleep(Duration::from_millis(50));
            let started = progress.started_ms.load(Ordering::Relaxed);
            let now = epoch.elapsed().as_millis() as u64;
            if started != 0 && now.saturating_sub(started) > limit.as_millis() as u64 {
                let case = progress.case.load(Ordering::Relaxed);
                // Past the test harness's capture, which exit() discards.
                let _ = writeln!(
                    std::io::stderr(),
                    "fuzz: {name} case {case} still running after {limit:?}: a hang. \
                     Replay with BENZINE_FUZZ_REPLAY={name}:{case}"
                );
                std::process::exit(3);
            }
        }
    });
}

fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("benzine-fuzz-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap_or_else(|e| panic!("{}: {e}", d.display()));
    d
}

/// Every reader's seeds, for splices.
fn seed_pool(dir: &Path) -> Vec<Seed> {
    readers::all().iter().flat_map(|r| (r.seeds)(dir)).collect()
}

/// Fuzzes the reader called `name` with its share of the cases.
fn fuzz(name: &'static str) {
    let all = readers::all();
    let reader = all
        .iter()
        .find(|r| r.name == name)
        .unwrap_or_else(|| panic!("no reader {name}"));
    let dir = scratch(name);
    let own = (reader.seeds)(&dir);
    let mut pool = own.clone();
    pool.extend(seed_pool(&dir));
    let base = env_u64("BENZINE_FUZZ_SEED", DEFAULT_SEED);
    let file = dir.join(format!("case.{}", reader.ext));

    if let Ok(spec) = std::env::var("BENZINE_FUZZ_REPLAY") {
        let Some((r, k)) = spec.split_once(':') else {
            panic!("BENZINE_FUZZ_REPLAY={spec:?}: expected reader:case");
        };
        if r != name {
            let _ = std::fs::remove_dir_all(&dir);
            return;
        }
        let k: u64 = k
            .parse()
            .unwrap_or_else(|_| panic!("bad case number in {spec:?}"));
        let case = make_case(reader, &own, &pool, base, k);
        let keep =
            std::env::temp_dir().join(format!("benzine-fuzz-replay-{name}-{k}.{}", reader.ext));
        eprintln!(
            "fuzz: {name} case {k}: seed {}, {} -> {} bytes, kept as {}",
            case.seed,
            case.mutation,
            case.bytes.len(),
            keep.display()
        );
        let outcome = check(name, k, reader.read, &keep, &case.bytes);
        eprintln!(
            "fuzz: {name} case {k}: {outcome:?}; reader says {:?}",
            (reader.read)(&keep, &case.bytes)
        );
        let _ = std::fs::remove_dir_all(&dir);
        assert!(matches!(outcome, Outcome::Survived { .. }), "{outcome:?}");
        return;
    }

    // A child of the `hdf5` test runs the range it is given and announces
    // each case on stdout, for its parent to time (see `hdf5`).
    let child = std::env::var(CHILD_RANGE).ok().map(|spec| {
        let (a, b) = spec
            .split_once(':')
            .and_then(|(a, b)| Some((a.parse::<u64>().ok()?, b.parse::<u64>().ok()?)))
            .unwrap_or_else(|| panic!("{CHILD_RANGE}={spec:?}: expected start:end"));
        a..b
    });
    let range = match child.clone() {
        Some(r) => r,
        None => {
            let total = env_u64("BENZINE_FUZZ_CASES", DEFAULT_CASES);
            // Split over the pure-Rust readers; `hdf5` has its own count
            // (it runs in child processes).
            let in_process = all.iter().filter(|r| r.name != "hdf5").count().max(1);
            0..total.div_ceil(in_process as u64)
        }
    };
    let limit = Duration::from_secs(env_u64("BENZINE_FUZZ_CASE_SECS", 10));
    let verbose = std::env::var_os("BENZINE_FUZZ_VERBOSE").is_some();
    let epoch = Instant::now();
    let progress = Arc::new(Progress {
        started_ms: AtomicU64::new(0),
        case: AtomicU64::new(0),
        done: AtomicBool::new(false),
    });
    if child.is_none() {
        watchdog(name, Arc::clone(&progress), epoch, limit);
    }

    let mut failures = Vec::new();
    let mut run = 0u64;
    let (mut accepted, mut slowest, mut worst_ratio) = (0u64, (Duration::ZERO, 0u64), 0.0f64);
    for k in range {
        run += 1;
        let case = make_case(reader, &own, &pool, base, k);
        if child.is_some() {
            // One line, flushed at its newline: the parent's clock.
            println!("{CASE_MARK}{k}");
            if std::env::var(TEST_HANG).is_ok_and(|v| v == k.to_string()) {
                loop {
                    std::thread::sleep(Duration::from_secs(1));
                }
            }
            if std::env::var(TEST_ABORT).is_ok_and(|v| v == k.to_string()) {
                std::process::abort();
            }
        }
        if verbose {
            eprintln!(
                "fuzz: {name} case {k}: seed {}, {}",
                case.seed, case.mutation
            );
        }
        progress.case.store(k, Ordering::Relaxed);
        progress
            .started_ms
            .store(epoch.elapsed().as_millis() as u64 + 1, Ordering::Relaxed);
        let t = Instant::now();
        let outcome = check(name, k, reader.read, &file, &case.bytes);
        // A fresh file every case: truncating and rewriting one file makes
        // ext4 (auto_da_alloc) start writeback each time, which made the
        // run wait on the disk for most of its wall time.
        let _ = std::fs::remove_file(&file);
        let dt = t.elapsed();
        progress.started_ms.store(0, Ordering::Relaxed);
        if dt > slowest.0 {
            slowest = (dt, k);
        }
        match outcome {
            Outcome::Survived { ok, peak } => {
                accepted += u64::from(ok);
                worst_ratio =
                    worst_ratio.max(peak as f64 / allocation_bound(case.bytes.len()) as f64);
            }
            Outcome::Failed(why) => {
                let line = format!(
                    "{name} case {k} (BENZINE_FUZZ_REPLAY={name}:{k}): {why}; seed {}, {}",
                    case.seed, case.mutation
                );
                if child.is_some() {
                    println!("{FAILED_MARK}{line}");
                }
                failures.push(line);
                if failures.len() >= 20 {
                    break;
                }
            }
        }
    }
    if child.is_some() {
        println!("{DONE_MARK}");
    }
    progress.done.store(true, Ordering::Relaxed);
    let _ = std::fs::remove_dir_all(&dir);
    eprintln!(
        "fuzz: {name}: {run} cases in {:.1} s, {accepted} read without error, slowest case \
         {k} ({:.1} ms), largest allocation {worst_ratio:.2} of its bound",
        epoch.elapsed().as_secs_f64(),
        slowest.0.as_secs_f64() * 1e3,
        k = slowest.1,
    );
    assert!(
        failures.is_empty(),
        "{} failing case(s) (base seed {base:#x}):\n{}",
        failures.len(),
        failures.join("\n")
    );
}

#[test]
fn tipsy() {
    fuzz("tipsy");
}

#[test]
fn tipsy_array() {
    fuzz("tipsy-array");
}

#[test]
fn checkpoint() {
    fuzz("checkpoint");
}

/// The environment variable that makes this binary a child of the `hdf5`
/// test: the range of cases `start:end` to run.
const CHILD_RANGE: &str = "BENZINE_FUZZ_HDF5_CHILD";
/// A child's line before each case: the mark, then the case number.
const CASE_MARK: &str = "fuzz-case ";
/// A child's line for a case that failed an oracle.
const FAILED_MARK: &str = "fuzz-failed ";
/// A child's line when its range is done.
const DONE_MARK: &str = "fuzz-range-done";

/// The default number of `hdf5` cases (`BENZINE_FUZZ_HDF5_CASES`), chosen
/// for a few seconds of CI time: docs/fuzz.md has the measured cost.
const DEFAULT_HDF5_CASES: u64 = 500;

/// The default time an `hdf5` case may take before it counts as a hang
/// (`BENZINE_FUZZ_HDF5_CASE_SECS`): the slowest case that returns took 80 ms
/// in 10^4 (docs/fuzz.md), and every known hang costs this much CI time.
const DEFAULT_HDF5_CASE_SECS: u64 = 3;

/// The time a case not in [`KNOWN_HDF5_LIMITS`] gets, alone in a child of
/// its own, before its hang counts (so that a machine under load does not
/// make a slow case a failure).
const CONFIRM_SECS: u64 = 60;

/// Cases of the default seed, among the first 10^4, that libhdf5 1.10.8
/// (Debian's) does not come back from in 3 s, below anything benzine's
/// reader checks (docs/fuzz.md, measured 2026-12-23): case 9420 clears a
/// huge buffer in `H5T__conv_vlen` (a variable-length string attribute
/// whose stored length is corrupted), seen with gdb. A case that hangs or
/// crashes and is not listed fails the test.
const KNOWN_HDF5_LIMITS: &[u64] = &[9420];

/// Makes a child hang at this case (`BENZINE_FUZZ_HDF5_TEST_HANG`) or abort
/// at that one (`..._TEST_ABORT`): the harness's own test.
const TEST_HANG: &str = "BENZINE_FUZZ_HDF5_TEST_HANG";
const TEST_ABORT: &str = "BENZINE_FUZZ_HDF5_TEST_ABORT";

/// What the children of [`run_children`] reported.
#[derive(Debug, Default)]
struct ChildRun {
    /// Cases that failed an oracle (panic, allocation), as reported.
    failures: Vec<String>,
    /// Cases that hung or ended their process: (case, what happened).
    lost: Vec<(u64, String)>,
    /// Child processes started.
    children: u32,
}

/// Runs the `hdf5` cases `range` in child processes (this binary again, as
/// `hdf5_child`), each case allowed `limit` from its announcement, with
/// `extra_env` set in the children; a child that hangs is killed and one
/// that dies is recorded, and a new child goes on from the next case.
fn run_children(
    range: std::ops::Range<u64>,
    limit: Duration,
    extra_env: &[(&str, String)],
) -> ChildRun {
    use std::io::BufRead;
    use std::process::{Command, Stdio};
    use std::sync::mpsc::{RecvTimeoutError, channel};
    let exe = std::env::current_exe().expect("the test binary's path");
    let mut out = ChildRun::default();
    let mut next = range.start;
    while next < range.end {
        out.children += 1;
        let mut child = Command::new(&exe)
            .args(["hdf5_child", "--exact", "--ignored", "--nocapture"])
            .args(["--test-threads", "1"])
            .env(CHILD_RANGE, format!("{next}:{}", range.end))
            .env_remove("BENZINE_FUZZ_VERBOSE")
            .envs(extra_env.iter().map(|(k, v)| (*k, v.as_str())))
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap_or_else(|e| panic!("cannot run {}: {e}", exe.display()));
        let (tx, rx) = channel();
        let stdout = child.stdout.take().expect("piped stdout");
        std::thread::spawn(move || {
            for line in std::io::BufReader::new(stdout).lines() {
                let Ok(line) = line else { break };
                if tx.send(line).is_err() {
                    break;
                }
            }
        });
        let stderr = child.stderr.take().expect("piped stderr");
        let stderr = std::thread::spawn(move || {
            let mut s = String::new();
            let _ = std::io::Read::read_to_string(&mut std::io::BufReader::new(stderr), &mut s);
            s
        });
        let (mut current, mut done, mut hung) = (None, false, false);
        loop {
            match rx.recv_timeout(limit) {
                Ok(line) => {
                    if let Some(k) = line.strip_prefix(CASE_MARK) {
                        current = k.trim().parse::<u64>().ok();
                    } else if let Some(f) = line.strip_prefix(FAILED_MARK) {
                        out.failures.push(f.to_string());
                    } else if line == DONE_MARK {
                        done = true;
                    }
                }
                Err(RecvTimeoutError::Timeout) => {
                    hung = true;
                    let _ = child.kill();
                    break;
                }
                Err(RecvTimeoutError::Disconnected) => break,
            }
        }
        let status = child.wait().expect("waiting for the child");
        let stderr = stderr.join().unwrap_or_default();
        if done && !hung {
            // The child's summary line, for the record.
            for line in stderr.lines().filter(|l| l.starts_with("fuzz: hdf5:")) {
                eprintln!("{line} (child {})", out.children);
            }
            break;
        }
        let k = current.unwrap_or(next);
        let what = if hung {
            format!("no answer within {limit:?} (a hang; the child was killed)")
        } else {
            let tail: Vec<&str> = stderr.lines().rev().take(3).collect();
            format!("the child ended ({status}): {}", tail.join(" | "))
        };
        eprintln!(
            "fuzz: hdf5 case {k} (BENZINE_FUZZ_REPLAY=hdf5:{k}): {what}; going on from case {}",
            k + 1
        );
        out.lost.push((k, what));
        next = k + 1;
    }
    out
}

/// HDF5 snapshots and GADGET initial conditions, when the build has HDF5.
///
/// The HDF5 library can hang or crash on a mutated file, where no Rust
/// reader can bound it; so the cases run in child processes
/// ([`run_children`]), each case announced before it is read. A case
/// silent for `BENZINE_FUZZ_HDF5_CASE_SECS` (3 s) is a hang, a child that
/// dies (a signal, an abort in the library) a crash. Panics and oversized
/// allocations fail the test as for the other readers; a hang or crash
/// fails it unless listed in [`KNOWN_HDF5_LIMITS`] (for the default seed),
/// a hang only once it is confirmed alone with [`CONFIRM_SECS`].
#[test]
fn hdf5() {
    if !benzine_io::gadget_hdf5::ENABLED {
        assert!(
            std::env::var_os("CI").is_none(),
            "CI builds with the hdf5 feature (scripts/test.sh); this build has none"
        );
        eprintln!("fuzz: hdf5: not fuzzed, this build has no HDF5 (feature benzine-io/hdf5)");
        return;
    }
    if std::env::var_os("BENZINE_FUZZ_REPLAY").is_some() {
        fuzz("hdf5");
        return;
    }
    let cases = env_u64("BENZINE_FUZZ_HDF5_CASES", DEFAULT_HDF5_CASES);
    let limit = Duration::from_secs(env_u64(
        "BENZINE_FUZZ_HDF5_CASE_SECS",
        DEFAULT_HDF5_CASE_SECS,
    ));
    let base = env_u64("BENZINE_FUZZ_SEED", DEFAULT_SEED);
    let known = if base == DEFAULT_SEED {
        KNOWN_HDF5_LIMITS
    } else {
        &[]
    };
    let t0 = Instant::now();
    let run = run_children(0..cases, limit, &[]);
    let mut failures = run.failures;
    let mut unknown = Vec::new();
    for (k, what) in &run.lost {
        if known.contains(k) {
            continue;
        }
        // Not known: alone, with time to spare, before it counts.
        let again = run_children(*k..k + 1, Duration::from_secs(CONFIRM_SECS), &[]);
        failures.extend(again.failures);
        match again.lost.first() {
            Some((_, why)) => unknown.push(format!(
                "hdf5 case {k} (BENZINE_FUZZ_REPLAY=hdf5:{k}): {what}; alone: {why}"
            )),
            None => eprintln!("fuzz: hdf5 case {k}: slow, not hung (it returned alone)"),
        }
    }
    eprintln!(
        "fuzz: hdf5: {cases} cases in {:.1} s over {} child process(es); known limits met: {:?}",
        t0.elapsed().as_secs_f64(),
        run.children,
        run.lost
            .iter()
            .map(|l| l.0)
            .filter(|k| known.contains(k))
            .collect::<Vec<_>>()
    );
    assert!(
        failures.is_empty() && unknown.is_empty(),
        "{} failing case(s), {} unlisted hang(s) or crash(es) (base seed {base:#x}; one inside \
         libhdf5 that the reader cannot foresee goes in KNOWN_HDF5_LIMITS with a note in \
         docs/fuzz.md):\n{}",
        failures.len(),
        unknown.len(),
        failures
            .iter()
            .chain(&unknown)
            .cloned()
            .collect::<Vec<_>>()
            .join("\n")
    );
}

/// The child processes of [`hdf5`] report a hang and a crash as the
/// cases' outcomes and go on with the next case: a child made to hang at
/// case 2 and to abort at case 4 of 0..7.
#[test]
fn hdf5_children_survive_a_hang_and_a_crash() {
    if !benzine_io::gadget_hdf5::ENABLED {
        return;
    }
    let env = [(TEST_HANG, "2".to_string()), (TEST_ABORT, "4".to_string())];
    let run = run_children(0..7, Duration::from_secs(1), &env);
    let lost: Vec<u64> = run.lost.iter().map(|l| l.0).collect();
    assert_eq!(lost, [2, 4], "{:?}", run.lost);
    assert!(run.lost[0].1.contains("a hang"), "{:?}", run.lost);
    assert!(run.lost[1].1.contains("child ended"), "{:?}", run.lost);
    assert_eq!(run.children, 3);
    assert!(run.failures.is_empty(), "{:?}", run.failures);
}

/// The child side of [`hdf5`]: runs the cases `BENZINE_FUZZ_HDF5_CHILD`
/// names; nothing without it.
#[test]
#[ignore = "run by the hdf5 test, in a child process"]
fn hdf5_child() {
    if std::env::var_os(CHILD_RANGE).is_some() {
        fuzz("hdf5");
    }
}

#[test]
fn toml() {
    fuzz("toml");
}

#[test]
fn param() {
    fuzz("param");
}

/// Every seed reads without error before it is mutated: otherwise the
/// cases would only exercise the first check of each reader.
#[test]
fn seeds_are_valid() {
    let dir = scratch("seeds");
    for reader in readers::all() {
        let file = dir.join(format!("seed.{}", reader.ext));
        for seed in (reader.seeds)(&dir) {
            std::fs::write(&file, &seed.bytes).unwrap();
            if let Err(e) = (reader.read)(&file, &seed.bytes) {
                panic!("{}: seed {} does not read: {e}", reader.name, seed.name);
            }
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// The oracles catch what they are for: a panic, and an allocation sized
/// by a count in the input rather than by its length.
#[test]
fn oracles_catch_panics_and_count_driven_allocations() {
    let dir = scratch("oracles");
    let file = dir.join("case.bin");
    let panics: fn(&Path, &[u8]) -> Result<(), String> = |_, b| {
        let i = b.len() + 1;
        Err(format!("{}", b[i]))
    };
    assert!(matches!(
        check("oracle test", 0, panics, &file, b"abc"),
        Outcome::Failed(m) if m.contains("panicked")
    ));
    let trusts_count: fn(&Path, &[u8]) -> Result<(), String> = |_, b| {
        let n = u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as usize;
        let v: Vec<f64> = Vec::with_capacity(n);
        Err(format!("{}", v.capacity()))
    };
    let claim = (1u32 << 24).to_le_bytes();
    assert!(matches!(
        check("oracle test", 0, trusts_count, &file, &claim),
        Outcome::Failed(m) if m.contains("allocation")
    ));
    let small = 16u32.to_le_bytes();
    assert!(matches!(
        check("oracle test", 0, trusts_count, &file, &small),
        Outcome::Survived { ok: false, .. }
    ));
    let _ = std::fs::remove_dir_all(&dir);
}
