//! The built-in default problem: a Plummer sphere split over ranks by ORB,
//! its trees built and its forces computed, checked against direct
//! summation on a sample of particles. It shows, on one screen, what the
//! code's parallel structure does.

use anyhow::{Result, bail};
use benzine_mdl::threads::ThreadsMdl;
use benzine_mdl::{Mdl, MdlExt};
use benzine_particles::Particles;
use benzine_particles::plummer::plummer;
use benzine_tree::direct::direct_gravity_rows;
use benzine_tree::domain::{OrbOptions, decompose};
use benzine_tree::gravity::{GravityOptions, gravity_collective};
use std::time::Instant;

/// Run the default problem with `n` particles on `ranks` ranks.
pub fn run(n: usize, ranks: usize) -> Result<()> {
    if n < 100 {
        bail!("the default problem needs at least 100 particles, got {n}");
    }
    if !(1..=64).contains(&ranks) {
        bail!("ranks must be between 1 and 64, got {ranks}");
    }
    let eps = 0.005;
    println!(
        "benzine default problem: Plummer sphere, N = {n}, G = M = a = 1, eps = {eps}, {ranks} ranks (threads backend)"
    );
    let all = plummer(n, 1.0, 1.0, eps, 42);
    let opts = GravityOptions::default();
    let reports = ThreadsMdl::run(ranks, |mdl| rank_job(mdl, &all, &opts));
    let mut merged = Particles::new();
    for (r, rep) in reports.iter().enumerate() {
        let rep = rep.as_ref().map_err(|e| anyhow::anyhow!("{e}"))?;
        println!(
            "  rank {r}: {:>7} particles, work {:>11.0}, tree {:.0} B/particle, remote reads {} (hit rate {:.3}, {:.1} MB)",
            rep.particles.len(),
            rep.work,
            rep.bytes_per_particle,
            rep.cache.requests,
            rep.cache.hit_rate(),
            rep.cache.bytes as f64 / 1e6
        );
        for i in 0..rep.particles.len() {
            merged.push_record(&rep.particles.record(i));
        }
    }
    let rep0 = reports[0].as_ref().map_err(|e| anyhow::anyhow!("{e}"))?;
    println!(
        "  ORB {:.3} s, tree + gravity {:.3} s; {:.1} interactions per particle",
        rep0.orb_seconds, rep0.gravity_seconds, rep0.interactions_per_particle
    );

    // Accuracy on a sample, against direct summation over all particles.
    let sample: Vec<usize> = (0..merged.len())
        .step_by((merged.len() / 2000).max(1))
        .collect();
    let t0 = Instant::now();
    let (acc_d, _) = direct_gravity_rows(&sample, &merged.pos, &merged.mass, &merged.eps, 1.0);
    let dt = t0.elapsed().as_secs_f64();
    let mut sum2 = 0.0;
    let mut max: f64 = 0.0;
    for (k, &i) in sample.iter().enumerate() {
        let d = merged.acc[i];
        let e = acc_d[k];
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

struct Report {
    particles: Particles,
    work: f64,
    bytes_per_particle: f64,
    cache: benzine_mdl::CacheStats,
    orb_seconds: f64,
    gravity_seconds: f64,
    interactions_per_particle: f64,
}

fn rank_job(mdl: &ThreadsMdl, all: &Particles, opts: &GravityOptions) -> Result<Report, String> {
    // Start from an arbitrary (round-robin) distribution; ORB sorts it out.
    let (r, p) = (mdl.rank().0, mdl.size());
    let mut mine = Particles::new();
    for i in (r..all.len()).step_by(p) {
        mine.push_record(&all.record(i));
    }
    let t0 = Instant::now();
    decompose(mdl, &mut mine, &OrbOptions::default()).map_err(|e| e.to_string())?;
    let orb_seconds = t0.elapsed().as_secs_f64();
    let t1 = Instant::now();
    let res = gravity_collective(mdl, &mine.pos, &mine.mass, &mine.eps, None, opts)
        .map_err(|e| e.to_string())?;
    let gravity_seconds = t1.elapsed().as_secs_f64();
    mine.acc = res.acc;
    mine.pot = res.pot;
    mine.work = res.interactions;
    let work: f64 = mine.work.iter().sum();
    let total = mdl.sum_f64(work);
    Ok(Report {
        particles: mine,
        work,
        bytes_per_particle: res.tree_bytes_per_particle,
        cache: res.cache,
        orb_seconds: mdl.max_f64(orb_seconds),
        gravity_seconds: mdl.max_f64(gravity_seconds),
        interactions_per_particle: total / mdl.sum_f64(all.len() as f64 / p as f64),
    })
}
