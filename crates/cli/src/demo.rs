//! The built-in default problem (`cargo run --release`), in two parts:
//!
//! 1. a Plummer sphere split over ranks by ORB, its trees built and its
//!    forces computed, checked against direct summation on a sample;
//! 2. a Plummer sphere evolved with the KDK leapfrog on power-of-two rungs
//!    for about one crossing time, with the energy and momentum log.
//!
//! It shows, on one screen, what the parallel structure and the integrator
//! do. Runs on the threads backend, or under `mpirun` with the `mpi`
//! feature.

use anyhow::{Result, bail};
use benzine_integrate::Simulation;
use benzine_integrate::logger::{Logger, NullLogger, PlainLogger};
use benzine_integrate::params::Params;
use benzine_mdl::{Mdl, MdlExt, Rank};
use benzine_particles::plummer::plummer;
use benzine_particles::{ParticleRecord, Particles};
use benzine_tree::direct::direct_gravity_rows;
use benzine_tree::domain::{OrbOptions, decompose};
use benzine_tree::gravity::{GravityOptions, gravity_collective};
use std::time::Instant;

/// Run the default problem with `n` particles (force check) on `ranks`
/// ranks.
pub fn run(n: usize, ranks: usize) -> Result<()> {
    if n < 100 {
        bail!("the default problem needs at least 100 particles, got {n}");
    }
    if !(1..=64).contains(&ranks) {
        bail!("ranks must be between 1 and 64, got {ranks}");
    }
    crate::on_ranks(ranks, |mdl| {
        forces_part(mdl, n)?;
        evolution_part(mdl)
    })
}

/// This rank's round-robin share of a seeded Plummer sphere (every rank
/// generates the same one, so no rank needs another's memory).
fn my_share<M: Mdl>(mdl: &M, all: &Particles) -> Particles {
    let mut mine = Particles::new();
    for i in (mdl.rank().0..all.len()).step_by(mdl.size()) {
        mine.push_record(&all.record(i));
    }
    mine
}

fn forces_part<M: Mdl>(mdl: &M, n: usize) -> Result<()> {
    let rank0 = mdl.rank() == Rank(0);
    let eps = 0.005;
    if rank0 {
        println!(
            "benzine default problem, part 1: forces of a Plummer sphere, N = {n}, G = M = a = 1, eps = {eps}, {} ranks",
            mdl.size()
        );
    }
    let all = plummer(n, 1.0, 1.0, eps, 42);
    let mut mine = my_share(mdl, &all);
    let t0 = Instant::now();
    decompose(mdl, &mut mine, &OrbOptions::default())?;
    let orb_seconds = mdl.max_f64(t0.elapsed().as_secs_f64());
    let opts = GravityOptions::default();
    let t1 = Instant::now();
    let r = gravity_collective(mdl, &mine.pos, &mine.mass, &mine.eps, None, &opts)?;
    let gravity_seconds = mdl.max_f64(t1.elapsed().as_secs_f64());
    mine.acc = r.acc;
    let work: f64 = r.interactions.iter().sum();
    let line = format!(
        "  rank {}: {:>7} particles, work {:>11.0}, tree {:.0} B/particle, remote reads {} (hit rate {:.3}, {:.1} MB)",
        mdl.rank().0,
        mine.len(),
        work,
        r.tree_bytes_per_particle,
        r.cache.requests,
        r.cache.hit_rate(),
        r.cache.bytes as f64 / 1e6
    );
    let lines = mdl.all_gather(line.as_bytes());
    let total_work = mdl.sum_f64(work);
    let records = mdl.all_gather(&mine.to_records());
    if !rank0 {
        return Ok(());
    }
    for l in lines {
        println!("{}", String::from_utf8_lossy(&l));
    }
    println!(
        "  ORB {orb_seconds:.3} s, tree + gravity {gravity_seconds:.3} s; {:.1} interactions per particle",
        total_work / n as f64
    );
    let mut merged: Vec<ParticleRecord> = records.into_iter().flatten().collect();
    merged.sort_by_key(|r| r.id);
    let merged = Particles::from_records(&merged);
    let sample: Vec<usize> = (0..merged.len())
        .step_by((merged.len() / 2000).max(1))
        .collect();
    let t2 = Instant::now();
    let (acc_d, _) = direct_gravity_rows(&sample, &merged.pos, &merged.mass, &merged.eps, 1.0);
    let dt = t2.elapsed().as_secs_f64();
    let mut sum2 = 0.0;
    let mut max: f64 = 0.0;
    for (k, &i) in sample.iter().enumerate() {
        let (d, e) = (merged.acc[i], acc_d[k]);
        let err = ((d[0] - e[0]).powi(2) + (d[1] - e[1]).powi(2) + (d[2] - e[2]).powi(2)).sqrt()
            / (e[0] * e[0] + e[1] * e[1] + e[2] * e[2]).sqrt();
        sum2 += err * err;
        max = max.max(err);
    }
    println!(
        "  force error against direct summation on {} particles ({dt:.2} s): RMS {:.2e}, max {:.2e} (theta {}, order {})",
        sample.len(),
        (sum2 / sample.len() as f64).sqrt(),
        max,
        opts.theta,
        opts.order
    );
    Ok(())
}

fn evolution_part<M: Mdl>(mdl: &M) -> Result<()> {
    let rank0 = mdl.rank() == Rank(0);
    let n = 20_000;
    let mut params = Params::default();
    params.run.n_steps = 24;
    params.run.dt = 1.0 / 8.0;
    params.run.max_rung = 6;
    params.run.eta = 0.2;
    params.run.eps_acc_step = true;
    params.run.log_interval = 2;
    params.run.output_interval = 0;
    params.gravity.softening = Some(0.02);
    if rank0 {
        println!(
            "\nbenzine default problem, part 2: a Plummer sphere of {n} particles evolved for t = {} (about one crossing time) \
             with KDK on up to {} rungs (base step {}, eta {}, eps {})",
            params.run.n_steps as f64 * params.run.dt,
            params.run.max_rung + 1,
            params.run.dt,
            params.run.eta,
            0.02
        );
    }
    // No snapshots: the demo writes nothing but its log.
    params.run.output = std::env::temp_dir().join(format!("benzine-demo-{}", std::process::id()));
    let all = plummer(n, 1.0, 1.0, 0.02, 7);
    let mine = my_share(mdl, &all);
    let mut sim = Simulation::new(params, mine)?;
    let mut logger: Box<dyn Logger> = if rank0 {
        Box::new(PlainLogger::new(std::io::stdout()))
    } else {
        Box::new(NullLogger)
    };
    let t0 = Instant::now();
    let out = sim.run(mdl, logger.as_mut(), None)?;
    logger.finish();
    for s in &out.snapshots {
        let _ = std::fs::remove_file(s);
    }
    if rank0 {
        let (first, last) = (
            &out.records[0],
            out.records.last().expect("at least the start record"),
        );
        let e0 = first.total;
        println!(
            "  {} base steps in {:.1} s: relative energy change {:.2e}",
            out.records.len() - 1,
            t0.elapsed().as_secs_f64(),
            (last.total - e0) / e0.abs()
        );
    }
    Ok(())
}
