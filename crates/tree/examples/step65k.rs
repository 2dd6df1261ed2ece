//! Time one all-active force calculation of the Plummer sphere
//! (65,536 particles, G = M = a = 1, eps 0.005, order 4, theta 0.7) and
//! report the interaction counts: `cargo run --release -p benzine-tree
//! --example step65k`. `PRECISION=double` or `mixed` (the default) sets
//! the particle–cell kernels' arithmetic ([`Precision`]), `N=1000000`
//! takes another particle number (the same sphere), `NB` the bucket size
//! `NG` the walk group size and `REPS` the timed repetitions (5). `WALK=fmm` takes the cell-cell
//! walk (default the particle-cell walk), `THETA` and `ORDER` change
//! those, `REL=0.005` adds GADGET's relative criterion at that tolerance
//! (the previous accelerations those of the untimed first calculation,
//! as a run's are its last step's), and `RMS=1` also prints the RMS and maximum relative
//! acceleration error against a direct sum over every source at every
//! 16th particle (every `RMS_EVERY`-th with that set).

use benzine_mdl::threads::ThreadsMdl;
use benzine_particles::plummer::plummer;
use benzine_tree::gravity::{GravityOptions, Precision, Walk, gravity, gravity_collective_from};
use benzine_tree::kdtree::Tree;
use benzine_tree::softening::{p2p, pair_eps};
use std::time::Instant;

fn main() {
    let env = |k: &str| std::env::var(k).ok();
    let n: usize = env("N").and_then(|s| s.parse().ok()).unwrap_or(65_536);
    let p = plummer(n, 1.0, 1.0, 0.005, 1);
    let precision = match env("PRECISION").as_deref() {
        None => GravityOptions::default().precision,
        Some("double") => Precision::Double,
        Some("mixed") => Precision::Mixed,
        Some(other) => panic!("PRECISION must be double or mixed, not {other:?}"),
    };
    let opts = GravityOptions {
        precision,
        theta: env_or("THETA", 0.7),
        order: env_or("ORDER", 4),
        walk: if env("WALK").is_some_and(|w| w == "fmm") {
            Walk::CellCell
        } else {
            Walk::ParticleCell
        },
        n_bucket: std::env::var("NB")
            .ok()
            .and_then(|s| s.parse().ok())
            .unwrap_or(8),
        n_group: env_or("NG", GravityOptions::default().n_group),
        rel_tol: env("REL").and_then(|s| s.parse().ok()),
        ..GravityOptions::default()
    };
    let first = gravity(&p.pos, &p.mass, &p.eps, &opts).unwrap();
    let acc_old = opts.rel_tol.map(|_| first.acc);
    let mdl = ThreadsMdl::single();
    let reps: usize = env("REPS").and_then(|s| s.parse().ok()).unwrap_or(5);
    let t = Instant::now();
    // BUILD_REPS=0 leaves the build timing out (for a profile of the
    // force calculations alone).
    let build_reps: usize = env("BUILD_REPS")
        .and_then(|s| s.parse().ok())
        .unwrap_or(reps);
    for _ in 0..build_reps {
        std::hint::black_box(Tree::build(&p.pos, &p.mass, &p.eps, opts.n_bucket));
    }
    let build = t.elapsed().as_secs_f64() / build_reps.max(1) as f64;
    let t = Instant::now();
    let cpu0 = cpu_seconds();
    let mut r = None;
    for _ in 0..reps {
        r = Some(
            gravity_collective_from(
                &mdl,
                &p.pos,
                &p.mass,
                &p.eps,
                None,
                acc_old.as_deref(),
                &opts,
            )
            .unwrap(),
        );
    }
    let total = t.elapsed().as_secs_f64() / reps as f64;
    let cpu = cpu0.zip(cpu_seconds()).map(|(a, b)| (b - a) / reps as f64);
    let r = r.unwrap();
    let targets = r.stats.targets as f64;
    // A hash of the result's bits (FNV-1a over every acceleration and
    // potential), to compare builds: the same bits for any thread count and
    // vector width (scripts/vector-width.sh).
    let mut hash: u64 = 0xcbf2_9ce4_8422_2325;
    for (a, p) in r.acc.iter().zip(&r.pot) {
        for x in [a[0], a[1], a[2], *p] {
            hash ^= x.to_bits();
            hash = hash.wrapping_mul(0x0000_0100_0000_01b3);
        }
    }
    println!(
        "N = {n}, {precision:?}, {:?} theta {} rel_tol {:?} order {}, {} threads: build {:.4} s, build + moments + walk {:.4} s (CPU {}); per particle {:.1} pp ({:.1} of them Newtonian, of accepted small cells) + {:.1} pc interactions; bits {hash:016x}",
        opts.walk,
        opts.theta,
        opts.rel_tol,
        opts.order,
        rayon::current_num_threads(),
        build,
        total,
        cpu.map_or("unknown".to_string(), |c| format!("{c:.4} s")),
        r.stats.pp as f64 / targets,
        r.stats.pp_far as f64 / targets,
        r.stats.pc as f64 / targets
    );
    if std::env::var("RMS").is_ok_and(|v| v == "1") {
        let (mut s2, mut mx) = (0.0f64, 0.0f64);
        let every: usize = env_or("RMS_EVERY", 16).max(1);
        let sample: Vec<usize> = (0..p.pos.len()).step_by(every).collect();
        for &i in &sample {
            let mut a = [0.0; 3];
            for j in 0..p.pos.len() {
                if j == i {
                    continue;
                }
                let dx = [0, 1, 2].map(|k| p.pos[i][k] - p.pos[j][k]);
                let r2 = dx[0] * dx[0] + dx[1] * dx[1] + dx[2] * dx[2];
                let (_, g) = p2p(r2, p.mass[j], pair_eps(p.eps[i], p.eps[j]));
                for k in 0..3 {
                    a[k] -= g * dx[k];
                }
            }
            let d = [0, 1, 2].map(|k| r.acc[i][k] - a[k]);
            let e = ((d[0] * d[0] + d[1] * d[1] + d[2] * d[2])
                / (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]))
                .sqrt();
            s2 += e * e;
            mx = mx.max(e);
        }
        println!(
            "against direct summation at {} particles: rms {:.3e}, max {:.3e}",
            sample.len(),
            (s2 / sample.len() as f64).sqrt(),
            mx
        );
    }
}

fn env_or<T: std::str::FromStr>(name: &str, default: T) -> T {
    std::env::var(name)
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(default)
}

/// This process's user + system CPU time so far (Linux: /proc/self/stat,
/// in clock ticks of 1/100 s), or `None` elsewhere. On a machine shared
/// with other jobs CPU time is a firmer measure than wall time.
fn cpu_seconds() -> Option<f64> {
    let stat = std::fs::read_to_string("/proc/self/stat").ok()?;
    // Fields after the parenthesised command name; utime and stime are
    // the 14th and 15th fields of the line.
    let rest = &stat[stat.rfind(')')? + 2..];
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ticks: f64 = f.get(11)?.parse::<f64>().ok()? + f.get(12)?.parse::<f64>().ok()?;
    Some(ticks / 100.0)
}
