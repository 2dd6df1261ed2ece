//! Time the `n_smooth`-nearest-neighbour search and density of a Plummer
//! sphere: `cargo run --release -p benzine-tree --example neighbours [N]
//! [n_smooth] [n_bucket] [threads] [nolists] [ranks=P]` (defaults 10^6, 32,
//! 24, 2 threads, lists kept, one rank). With `ranks=P` the particles are
//! split over P ranks of `ThreadsMdl` by x slabs (sharing the rayon pool).

use benzine_mdl::Mdl;
use benzine_mdl::threads::ThreadsMdl;
use benzine_particles::plummer::plummer;
use benzine_tree::kdtree::Tree;
use benzine_tree::neighbours::{NeighbourOptions, neighbours, neighbours_collective};
use std::time::Instant;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let num = |i: usize, d: usize| {
        args.get(i)
            .and_then(|s| s.parse::<f64>().ok())
            .map_or(d, |x| x as usize)
    };
    let n = num(1, 1_000_000);
    let n_smooth = num(2, 32);
    let n_bucket = num(3, 24);
    let threads = num(4, 2);
    let lists = !args.iter().any(|a| a == "nolists");
    let ranks: usize = args
        .iter()
        .find_map(|a| a.strip_prefix("ranks=").and_then(|s| s.parse().ok()))
        .unwrap_or(1);
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build_global()
        .expect("one global pool");
    let p = plummer(n, 1.0, 1.0, 0.0, 7);
    let opts = NeighbourOptions {
        n_smooth,
        n_bucket,
        lists,
        ..NeighbourOptions::default()
    };
    // The tree build alone (with its multipole moments, which the search
    // does not need).
    let t = Instant::now();
    let tree = Tree::build(&p.pos, &p.mass, &vec![0.0; n], n_bucket);
    let build = t.elapsed().as_secs_f64();
    drop(tree);
    let mut best = f64::INFINITY;
    let mut rho0 = 0.0;
    let mut cache = Default::default();
    for _ in 0..3 {
        let t = Instant::now();
        let (r0, c0) = if ranks == 1 {
            let r = neighbours(&p.pos, &p.mass, &opts).expect("valid input");
            (r.rho[0], r.cache)
        } else {
            let mut idx: Vec<usize> = (0..n).collect();
            idx.sort_by(|&a, &b| p.pos[a][0].total_cmp(&p.pos[b][0]));
            let out = ThreadsMdl::run(ranks, |mdl| {
                let r = mdl.rank().0;
                let mine = &idx[r * n / ranks..(r + 1) * n / ranks];
                let pos: Vec<[f64; 3]> = mine.iter().map(|&i| p.pos[i]).collect();
                let mass: Vec<f64> = mine.iter().map(|&i| p.mass[i]).collect();
                let res = neighbours_collective(mdl, &pos, &mass, &opts).expect("valid input");
                (res.rho.first().copied().unwrap_or(0.0), res.cache)
            });
            let mut c = out[0].1;
            for o in &out[1..] {
                c.merge(&o.1);
            }
            (out[0].0, c)
        };
        best = best.min(t.elapsed().as_secs_f64());
        rho0 = r0;
        cache = c0;
    }
    let total = best;
    println!(
        "N {n} n_smooth {n_smooth} n_bucket {n_bucket} threads {threads} ranks {ranks} \
         lists {lists}: total {total:.3} s (tree build with moments {build:.3} s), \
         {:.0} ns per particle; rho[0] {rho0:.6e}; cache requests {} hit rate {:.3}",
        total * 1e9 / n as f64,
        cache.requests,
        cache.hit_rate()
    );
}
