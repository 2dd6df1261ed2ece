//! Glasses: particle sets of uniform density without a lattice's preferred
//! directions, for quiet SPH initial conditions, and their tiling.
//!
//! [`make_glass`] relaxes random points in the periodic unit box
//! [-0.5, 0.5)^3 as GASOLINE's `glass16` was made: isothermal SPH pressure
//! (P = rho, c = 1) pushes particles from dense to thin places, a damped
//! leapfrog takes the kinetic energy out, and it stops when the density
//! scatter (SPH rho rms / mean, [`density_scatter`]) has not fallen by a
//! percent in `patience` steps. Smoothing length fixed at the
//! mean density's, M4 kernel; the force uses the Thomas & Couchman (1992)
//! gradient (constant inside q = 2/3) so that close pairs repel and do not
//! pair up. Every particle sums its neighbours in a fixed order (cells by
//! index, particles by index), so the glass is the same bits on any
//! thread count. Measured scatter against GASOLINE's glass16: docs/ic.md.

use crate::IcError;
use crate::rng::Stream;
use rayon::prelude::*;

/// The M4 cubic-spline kernel of support `2h` (Monaghan & Lattanzio 1985),
/// normalised in 3-D: `(1/(pi h^3)) (1 - 3/2 q^2 + 3/4 q^3)` for `q < 1`,
/// `(1/(4 pi h^3)) (2 - q)^3` for `1 <= q < 2`, zero beyond.
pub fn m4(r: f64, h: f64) -> f64 {
    let q = r / h;
    let w = if q < 1.0 {
        1.0 - 1.5 * q * q + 0.75 * q * q * q
    } else if q < 2.0 {
        0.25 * (2.0 - q).powi(3)
    } else {
        0.0
    };
    w / (std::f64::consts::PI * h * h * h)
}

/// `-dW/dr` of [`m4`] with the Thomas & Couchman (1992) change: constant
/// (its value at q = 2/3) for q < 2/3, so it does not vanish at r = 0.
fn m4_repulsion(r: f64, h: f64) -> f64 {
    let q = r / h;
    let g = if q < 2.0 / 3.0 {
        1.0
    } else if q < 1.0 {
        3.0 * q - 2.25 * q * q
    } else if q < 2.0 {
        0.75 * (2.0 - q) * (2.0 - q)
    } else {
        0.0
    };
    g / (std::f64::consts::PI * h * h * h * h)
}

/// Smoothing length holding `n_smooth` neighbours within `2h` at number
/// density `n_per_volume`: `(4/3) pi (2h)^3 n = n_smooth`.
pub fn h_for_neighbours(n_smooth: usize, n_per_volume: f64) -> f64 {
    0.5 * (3.0 * n_smooth as f64 / (4.0 * std::f64::consts::PI * n_per_volume)).cbrt()
}

/// Options of [`make_glass`].
#[derive(Clone, Debug, PartialEq)]
pub struct GlassOptions {
    /// Number of particles in the unit box (at least 64).
    pub n: usize,
    /// Seed of the random start.
    pub seed: u64,
    /// Neighbours within 2h at the mean density (the kernel's size, 32 as
    /// GASOLINE's glass16 runs; 8 to n / 4).
    pub n_smooth: usize,
    /// Most relaxation steps.
    pub max_steps: usize,
    /// Stop when the scatter has not fallen below 0.99 of its best in
    /// this many steps.
    pub patience: usize,
}

impl Default for GlassOptions {
    fn default() -> Self {
        GlassOptions {
            n: 4096,
            seed: 1,
            n_smooth: 32,
            max_steps: 500,
            patience: 20,
        }
    }
}

/// A relaxed glass.
#[derive(Clone, Debug, PartialEq)]
pub struct Glass {
    /// Positions in the periodic unit box [-0.5, 0.5)^3.
    pub pos: Vec<[f64; 3]>,
    /// The density scatter (rms / mean of the fixed-h SPH density,
    /// [`density_scatter`]) after each step; `scatter[0]` is the random
    /// start's.
    pub scatter: Vec<f64>,
}

impl Glass {
    /// The final density scatter.
    pub fn final_scatter(&self) -> f64 {
        *self.scatter.last().unwrap_or(&f64::NAN)
    }
}

/// Periodic cell lists of the unit box: particles sorted by cell, cells of
/// side at least `reach`.
struct Cells {
    n_side: usize,
    start: Vec<usize>,
    order: Vec<usize>,
    adjacent: Vec<Vec<usize>>,
}

impl Cells {
    fn new(pos: &[[f64; 3]], reach: f64) -> Cells {
        let n_side = ((1.0 / reach).floor() as usize).clamp(1, 256);
        let n_cells = n_side * n_side * n_side;
        let cell: Vec<usize> = pos.iter().map(|x| Self::index(x, n_side)).collect();
        let mut start = vec![0usize; n_cells + 1];
        for &c in &cell {
            start[c + 1] += 1;
        }
        for c in 0..n_cells {
            start[c + 1] += start[c];
        }
        let mut fill = start.clone();
        let mut order = vec![0usize; pos.len()];
        for (i, &c) in cell.iter().enumerate() {
            order[fill[c]] = i;
            fill[c] += 1;
        }
        let adjacent = (0..n_cells).map(|c| Self::adjacent(c, n_side)).collect();
        Cells {
            n_side,
            start,
            order,
            adjacent,
        }
    }

    fn coord(v: f64, n_side: usize) -> usize {
        (((v + 0.5) * n_side as f64).floor() as isize).rem_euclid(n_side as isize) as usize
    }

    fn index(x: &[f64; 3], n_side: usize) -> usize {
        let [i, j, k] = [0, 1, 2].map(|c| Self::coord(x[c], n_side));
        (k * n_side + j) * n_side + i
    }

    /// The cells within one of `x`'s cell (periodic), each once, ascending.
    fn around(&self, x: &[f64; 3]) -> &[usize] {
        &self.adjacent[Self::index(x, self.n_side)]
    }

    /// The cells within one of cell `cell` (periodic), each once, ascending.
    fn adjacent(cell: usize, n_side: usize) -> Vec<usize> {
        let n = n_side as isize;
        let cell = cell as isize;
        let c = [cell % n, (cell / n) % n, cell / (n * n)];
        let mut out = Vec::with_capacity(27);
        for dk in -1..=1 {
            for dj in -1..=1 {
                for di in -1..=1 {
                    let [i, j, k] = [c[0] + di, c[1] + dj, c[2] + dk].map(|v| v.rem_euclid(n));
                    out.push(((k * n + j) * n + i) as usize);
                }
            }
        }
        out.sort_unstable();
        out.dedup();
        out
    }

    /// Particle indices of cell `c`.
    fn members(&self, c: usize) -> &[usize] {
        &self.order[self.start[c]..self.start[c + 1]]
    }
}

/// `x_i - x_j` to the nearest periodic image in the unit box.
fn separation(a: &[f64; 3], b: &[f64; 3]) -> [f64; 3] {
    [0, 1, 2].map(|c| {
        let d = a[c] - b[c];
        d - d.round()
    })
}

fn densities(pos: &[[f64; 3]], cells: &Cells, h: f64, m: f64) -> Vec<f64> {
    let support2 = 4.0 * h * h;
    pos.par_iter()
        .map(|x| {
            let mut rho = 0.0;
            for &c in cells.around(x) {
                for &j in cells.members(c) {
                    let d = separation(x, &pos[j]);
                    let r2 = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
                    if r2 < support2 {
                        rho += m * m4(r2.sqrt(), h);
                    }
                }
            }
            rho
        })
        .collect()
}

fn rms_over_mean(v: &[f64]) -> f64 {
    let n = v.len() as f64;
    let mean = v.iter().sum::<f64>() / n;
    let var = v.iter().map(|x| (x - mean) * (x - mean)).sum::<f64>() / n;
    var.sqrt() / mean
}

fn check_smoothing(n: usize, n_smooth: usize) -> Result<f64, IcError> {
    if n < 64 {
        return Err(IcError::param(
            "n",
            n,
            "a glass needs at least 64 particles",
        ));
    }
    // n / 4 keeps the kernel's support 2h below 0.39 of the box, inside
    // the half box where the nearest periodic image is the only one.
    if n_smooth < 8 || n_smooth > n / 4 {
        return Err(IcError::param(
            "n_smooth",
            n_smooth,
            format!("must be from 8 to n / 4 = {}", n / 4),
        ));
    }
    Ok(h_for_neighbours(n_smooth, n as f64))
}

/// The density scatter of `pos` in the periodic unit box: rms / mean of the
/// SPH density `sum_j m W(r_ij, h)` (M4, self included, equal masses) with
/// `h` fixed at [`h_for_neighbours`]`(n_smooth, n)`. Random points give
/// about `1 / sqrt(n_smooth)`; a glass, a few 1e-3.
pub fn density_scatter(pos: &[[f64; 3]], n_smooth: usize) -> Result<f64, IcError> {
    let h = check_smoothing(pos.len(), n_smooth)?;
    let cells = Cells::new(pos, 2.0 * h);
    let rho = densities(pos, &cells, h, 1.0 / pos.len() as f64);
    Ok(rms_over_mean(&rho))
}

/// Relax `opts.n` random points in the periodic unit box into a glass (see
/// the module's notes). Errors name a bad option.
pub fn make_glass(opts: &GlassOptions) -> Result<Glass, IcError> {
    let n = opts.n;
    let h = check_smoothing(n, opts.n_smooth)?;
    if opts.patience == 0 {
        return Err(IcError::param("patience", 0, "must be at least 1"));
    }
    let m = 1.0 / n as f64;
    let mut pos: Vec<[f64; 3]> = (0..n as u64)
        .into_par_iter()
        .map(|i| {
            let mut s = Stream::new(opts.seed, 0x61a55, i);
            [s.uniform() - 0.5, s.uniform() - 0.5, s.uniform() - 0.5]
        })
        .collect();
    let mut vel = vec![[0.0f64; 3]; n];
    // Step: half of h's sound crossing (c = 1); the damping takes a fifth
    // of the velocity each step, so sound waves carry the long-wavelength
    // errors away and die within a few crossings of the kernel. (Measured
    // on 4096 particles: dt 0.2 h with half the velocity kept needs 1000
    // steps to reach what this reaches in 100.)
    let dt = 0.5 * h;
    let keep = 0.8;
    let support2 = 4.0 * h * h;
    let mut scatter = Vec::new();
    let mut best = f64::INFINITY;
    let mut since_best = 0;
    for step in 0..=opts.max_steps {
        let cells = Cells::new(&pos, 2.0 * h);
        let rho = densities(&pos, &cells, h, m);
        let s = rms_over_mean(&rho);
        scatter.push(s);
        if s < 0.99 * best {
            best = s;
            since_best = 0;
        } else {
            since_best += 1;
        }
        if step == opts.max_steps || since_best >= opts.patience {
            break;
        }
        // Isothermal SPH: a_i = -sum_j m (1/rho_i + 1/rho_j) grad_i W_ij.
        let acc: Vec<[f64; 3]> = (0..n)
            .into_par_iter()
            .map(|i| {
                let x = &pos[i];
                let mut a = [0.0; 3];
                for &c in cells.around(x) {
                    for &j in cells.members(c) {
                        if j == i {
                            continue;
                        }
                        let d = separation(x, &pos[j]);
                        let r2 = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
                        if r2 < support2 && r2 > 0.0 {
                            let r = r2.sqrt();
                            let f = m * (1.0 / rho[i] + 1.0 / rho[j]) * m4_repulsion(r, h) / r;
                            for k in 0..3 {
                                a[k] += f * d[k];
                            }
                        }
                    }
                }
                a
            })
            .collect();
        for i in 0..n {
            for k in 0..3 {
                vel[i][k] = keep * vel[i][k] + acc[i][k] * dt;
                let x = pos[i][k] + vel[i][k] * dt;
                pos[i][k] = x - (x + 0.5).floor();
            }
        }
    }
    Ok(Glass { pos, scatter })
}

/// `n^3` copies of the unit-box `glass` filling the box [-L/2, L/2)^3 of
/// side `box_size` (each copy scaled to side L/n), in tile order (x
/// fastest), each position wrapped into the box.
pub fn tile_glass(glass: &[[f64; 3]], n: usize, box_size: f64) -> Vec<[f64; 3]> {
    // As tile_glass_box with the box's side exactly `box_size` (n times
    // L/n may round differently); the validation tests' Sedov blast was
    // built with this arithmetic before it moved here.
    let cell = box_size / n as f64;
    let half = 0.5 * box_size;
    let mut out = Vec::with_capacity(glass.len() * n * n * n);
    for k in 0..n {
        for j in 0..n {
            for i in 0..n {
                let o = [i, j, k].map(|t| t as f64);
                for g in glass {
                    out.push([0, 1, 2].map(|c| {
                        let x = (g[c] + 0.5 + o[c]) * cell - half;
                        x - box_size * ((x + half) / box_size).floor()
                    }));
                }
            }
        }
    }
    out
}

/// Copies of the unit-box `glass`, each scaled to side `tile`, `counts[c]`
/// along axis c, filling the box `[lo, lo + counts * tile)`; tile order (x
/// fastest), each position wrapped into the box.
pub fn tile_glass_box(
    glass: &[[f64; 3]],
    counts: [usize; 3],
    tile: f64,
    lo: [f64; 3],
) -> Vec<[f64; 3]> {
    let side = [0, 1, 2].map(|c| counts[c] as f64 * tile);
    let mut out = Vec::with_capacity(glass.len() * counts.iter().product::<usize>());
    for k in 0..counts[2] {
        for j in 0..counts[1] {
            for i in 0..counts[0] {
                let o = [i, j, k].map(|t| t as f64);
                for g in glass {
                    out.push([0, 1, 2].map(|c| {
                        let x = (g[c] + 0.5 + o[c]) * tile + lo[c];
                        // Wrap (the glass's own [-0.5, 0.5) may round to 0.5).
                        x - side[c] * ((x - lo[c]) / side[c]).floor()
                    }));
                }
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Periodic nearest-neighbour distance of every point (brute force).
    fn nearest(pos: &[[f64; 3]]) -> Vec<f64> {
        (0..pos.len())
            .into_par_iter()
            .map(|i| {
                (0..pos.len())
                    .filter(|&j| j != i)
                    .map(|j| {
                        let d = separation(&pos[i], &pos[j]);
                        d[0] * d[0] + d[1] * d[1] + d[2] * d[2]
                    })
                    .fold(f64::INFINITY, f64::min)
                    .sqrt()
            })
            .collect()
    }

    #[test]
    fn glass_4096_is_quiet_and_periodic() {
        let t = std::time::Instant::now();
        let g = make_glass(&GlassOptions::default()).unwrap();
        let s = g.final_scatter();
        eprintln!(
            "glass 4096: {} steps, scatter {:.5} -> {s:.5}, {:.2} s wall",
            g.scatter.len() - 1,
            g.scatter[0],
            t.elapsed().as_secs_f64()
        );
        assert_eq!(g.pos.len(), 4096);
        assert!(g.pos.iter().flatten().all(|v| (-0.5..0.5).contains(v)));
        // The random start: about 1 / sqrt(n_smooth) = 0.18 (measured
        // 0.272: the fixed-h kernel weights the nearest more). Relaxed:
        // measured 0.00604; bound 1.2 times that. GASOLINE's glass16 by
        // the same measure: 0.0097 (tests/validation/glass.rs).
        assert!(g.scatter[0] > 0.15);
        assert!(s < 1.2 * 0.00604, "{s}");
        assert_eq!(density_scatter(&g.pos, 32).unwrap(), s);
        // Periodic: the nearest-neighbour distances of particles within a
        // spacing (1/16) of a face look like those inside (a seam would
        // show as close pairs or gaps across the faces), and a glass, not
        // random points: the least distance a large fraction of the mean
        // (random points: ~0.1). Bounds as for glass16 in
        // tests/validation/glass.rs (2 and 20 percent).
        let d = nearest(&g.pos);
        let (mut face, mut inner) = (Vec::new(), Vec::new());
        for (x, &di) in g.pos.iter().zip(&d) {
            if x.iter().any(|v| v.abs() > 0.5 - 0.0625) {
                face.push(di)
            } else {
                inner.push(di)
            }
        }
        let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
        let min = |v: &[f64]| v.iter().cloned().fold(f64::INFINITY, f64::min);
        eprintln!(
            "nearest neighbours: near faces mean {:.4} min {:.4}, inside mean {:.4} min {:.4}",
            mean(&face),
            min(&face),
            mean(&inner),
            min(&inner)
        );
        assert!((mean(&face) / mean(&inner) - 1.0).abs() < 0.02);
        assert!(min(&face) > 0.8 * min(&inner));
        assert!(min(&inner) > 0.5 * mean(&inner));
    }

    #[test]
    fn glass_same_bits_on_any_thread_count() {
        let opts = GlassOptions {
            n: 512,
            ..GlassOptions::default()
        };
        let on = |t: usize| benzine_mdl::on_threads(t, || make_glass(&opts).unwrap());
        assert_eq!(on(1), on(2));
        assert_ne!(
            on(1).pos,
            make_glass(&GlassOptions { seed: 2, ..opts }).unwrap().pos
        );
    }

    #[test]
    fn glass_bad_options_are_named() {
        for (o, name) in [
            (
                GlassOptions {
                    n: 10,
                    ..GlassOptions::default()
                },
                "n",
            ),
            (
                GlassOptions {
                    n_smooth: 4,
                    ..GlassOptions::default()
                },
                "n_smooth",
            ),
            (
                GlassOptions {
                    n: 100,
                    ..GlassOptions::default()
                },
                "n_smooth",
            ),
            (
                GlassOptions {
                    patience: 0,
                    ..GlassOptions::default()
                },
                "patience",
            ),
        ] {
            let e = make_glass(&o).unwrap_err().to_string();
            assert!(e.starts_with(&format!("parameter {name} =")), "{e}");
        }
    }

    #[test]
    fn tiles_fill_the_box() {
        let g = [[-0.25, 0.0, 0.25], [0.4999999999999999, -0.5, 0.0]];
        let t = tile_glass_box(&g, [3, 1, 2], 2.0, [-3.0, 0.0, 1.0]);
        assert_eq!(t.len(), 12);
        // Copy (i, j, k) is the glass shifted by tile * (i, j, k).
        assert_eq!(t[0], [-2.5, 1.0, 2.5]);
        assert_eq!(t[2], [-0.5, 1.0, 2.5]);
        assert_eq!(t[6], [-2.5, 1.0, 4.5]);
        assert!(t.iter().all(|x| (-3.0..3.0).contains(&x[0])
            && (0.0..2.0).contains(&x[1])
            && (1.0..5.0).contains(&x[2])));
    }
}
