//! The `benzine` command-line program as a library: `main` is a thin call
//! into [`run_cli`], so the commands can be tested in-process.
//!
//! Commands:
//! - `benzine` (no arguments): the built-in default problem;
//! - `benzine forces IN.tipsy -o OUT`: tree forces of a Tipsy file, written
//!   as Tipsy ASCII arrays `OUT.acc` and `OUT.pot`.

#![warn(missing_docs)]

use anyhow::{Context, Result, bail};
use benzine_io::tipsy::{TipsyReadOptions, read_tipsy};
use benzine_io::tipsy_array::{VectorLayout, write_scalar_array, write_vector_array};
use benzine_tree::gravity::{GravityOptions, gravity};
use clap::{Parser, Subcommand, ValueEnum};
use std::path::PathBuf;
use std::time::Instant;

mod demo;

/// benzine: parallel tree gravity and SPH.
#[derive(Parser, Debug)]
#[command(name = "benzine", version, about, long_about = None)]
pub struct Cli {
    /// What to do; without a command, run the built-in default problem.
    #[command(subcommand)]
    pub command: Option<Command>,
}

/// The layout of vector arrays in Tipsy ASCII output.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum Layout {
    /// All x, then all y, then all z (the layout of GASOLINE's reference
    /// files and its older tools).
    Blocked,
    /// One line `x y z` per particle (what GASOLINE writes now).
    Interleaved,
}

/// The commands.
#[derive(Subcommand, Debug)]
pub enum Command {
    /// Tree gravity of a Tipsy file; writes OUT.acc and OUT.pot.
    Forces {
        /// Input: Tipsy binary (standard big-endian or native little-endian).
        input: PathBuf,
        /// Output base name: writes OUT.acc and OUT.pot.
        #[arg(short = 'o', long = "output")]
        output: PathBuf,
        /// Opening angle theta.
        #[arg(long, default_value_t = 0.7)]
        theta: f64,
        /// Multipole order, 1 (monopole) to 4 (hexadecapole).
        #[arg(long, default_value_t = 4)]
        order: u8,
        /// Softening for every particle (code length), replacing the file's.
        #[arg(long)]
        soft: Option<f64>,
        /// Gravitational constant.
        #[arg(long = "G", default_value_t = 1.0)]
        g: f64,
        /// Bucket size (particles per leaf).
        #[arg(long, default_value_t = 8)]
        n_bucket: usize,
        /// Layout of the acceleration array.
        #[arg(long, value_enum, default_value_t = Layout::Blocked)]
        layout: Layout,
        /// Rayon threads (default: all cores).
        #[arg(long)]
        threads: Option<usize>,
    },
    /// The built-in default problem (what `cargo run --release` runs).
    Demo {
        /// Number of particles of the Plummer sphere.
        #[arg(long, default_value_t = 200_000)]
        n: usize,
        /// Ranks (threads backend).
        #[arg(long, default_value_t = 2)]
        ranks: usize,
    },
}

/// Parse the command line and run it.
pub fn run_cli() -> Result<()> {
    run(Cli::parse())
}

/// Run a parsed command line.
pub fn run(cli: Cli) -> Result<()> {
    match cli.command {
        None => demo::run(200_000, 2),
        Some(Command::Demo { n, ranks }) => demo::run(n, ranks),
        Some(Command::Forces {
            input,
            output,
            theta,
            order,
            soft,
            g,
            n_bucket,
            layout,
            threads,
        }) => {
            let opts = GravityOptions {
                theta,
                order,
                g,
                n_bucket,
            };
            with_threads(threads, || forces(&input, &output, soft, layout, &opts))
        }
    }
}

/// Run `f` on a rayon pool of `threads` threads (the global pool if `None`).
fn with_threads<R: Send>(
    threads: Option<usize>,
    f: impl FnOnce() -> Result<R> + Send,
) -> Result<R> {
    match threads {
        None => f(),
        Some(0) => bail!("--threads must be at least 1"),
        Some(t) => rayon::ThreadPoolBuilder::new()
            .num_threads(t)
            .build()
            .context("cannot start the thread pool")?
            .install(f),
    }
}

/// `benzine forces`: read, compute, write.
pub fn forces(
    input: &std::path::Path,
    output: &std::path::Path,
    soft: Option<f64>,
    layout: Layout,
    opts: &GravityOptions,
) -> Result<()> {
    if let Some(eps) = soft
        && !(eps.is_finite() && eps >= 0.0)
    {
        bail!("--soft must be a non-negative number, got {eps}");
    }
    let snap = read_tipsy(input, &TipsyReadOptions::default())
        .with_context(|| format!("cannot read {}", input.display()))?;
    let p = snap.particles;
    let eps: Vec<f64> = match soft {
        Some(e) => vec![e; p.len()],
        None => p.eps.clone(),
    };
    let t0 = Instant::now();
    let r = gravity(&p.pos, &p.mass, &eps, opts)
        .with_context(|| format!("gravity of {}", input.display()))?;
    let dt = t0.elapsed().as_secs_f64();
    // Tipsy arrays are in file order (id order), which is the store's order
    // after reading.
    let acc_path = with_suffix(output, "acc");
    let pot_path = with_suffix(output, "pot");
    let layout = match layout {
        Layout::Blocked => VectorLayout::Blocked,
        Layout::Interleaved => VectorLayout::Interleaved,
    };
    write_vector_array(&acc_path, &r.acc, layout)
        .with_context(|| format!("cannot write {}", acc_path.display()))?;
    write_scalar_array(&pot_path, &r.pot)
        .with_context(|| format!("cannot write {}", pot_path.display()))?;
    eprintln!(
        "benzine forces: {} particles, theta {}, order {}: {:.3} s, {:.1} interactions per particle; wrote {} and {}",
        p.len(),
        opts.theta,
        opts.order,
        dt,
        (r.stats.pp + r.stats.pc) as f64 / r.stats.targets.max(1) as f64,
        acc_path.display(),
        pot_path.display()
    );
    Ok(())
}

fn with_suffix(base: &std::path::Path, ext: &str) -> PathBuf {
    let mut s = base.as_os_str().to_owned();
    s.push(".");
    s.push(ext);
    PathBuf::from(s)
}
