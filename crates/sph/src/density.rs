//! GASOLINE's symmetric SPH density and the velocity gradients of the
//! Balsara switch (its `DensitySym` and `DenDVDX`), or ChaNGa's gather
//! density.
//!
//! For every gas particle `i`, over the pairs with `r_ij < 2 max(h_i,
//! h_j)` ([`benzine_tree::gather`]):
//!
//! ```text
//! rho_i = 1/2 sum_j m_j [W(r_ij, h_i) + W(r_ij, h_j)]
//! ```
//!
//! the self term included (GASOLINE's rule: each pair contributes with
//! both particles' kernels, half each; its `bench.den` densities are this
//! sum, see `../shared/reference/README.md`). With
//! [`DensityForm::Gather`] (ChaNGa's), `rho_i = sum_j m_j W(r_ij, h_i) -
//! eps_N m_i W(0, h_i)`, `i`'s own kernel alone, with Dehnen & Aly's
//! self-term correction `eps_N` ([`crate::Kernel::self_correction`]) for `N` the
//! particles within `2 h_i` (`n_smooth`, or more where `h` is floored).
//! The velocity gradient
//! tensor is gathered with `i`'s kernel alone, as GASOLINE's `DenDVDX`:
//! `T_ab = -(1/rho_i) sum_j m_j w_a dx_b (1/r) dW/dr (r, h_i)`, with `dx =
//! x_i - x_j` and `w = v_fac (v_i - v_j) + H dx` the pair's physical
//! velocity difference over `a`; `div v = tr T`, `curl v` its
//! antisymmetric part, and the norm `|S|` of its trace-free symmetric
//! part for the shear form of diffusion ([`crate::diffusion`]) (all
//! physical: exact for a linear velocity field on a regular lattice up to
//! the kernel's discretisation error).

use crate::balsara::balsara;
use crate::diffusion::shear_norm;
use crate::{DensityForm, Expansion, GasInput, SphError, SphOptions};
use benzine_mdl::{CacheStats, Mdl, Pod, Zeroable};
use benzine_tree::global::GlobalTree;
use benzine_tree::pairs::PairLists;

/// A neighbour's data in the density pass.
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
#[repr(C)]
struct DenData {
    vel: [f64; 3],
    mass: f64,
    h: f64,
    /// `1 / h`.
    ih: f64,
}

/// A neighbour's data when only the density is wanted.
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
#[repr(C)]
struct MassH {
    mass: f64,
    h: f64,
    /// `1 / h`.
    ih: f64,
}

/// One particle's sums.
#[derive(Clone, Copy, Debug, Default)]
struct DenSums {
    rho: f64,
    div_v: f64,
    curl_v: f64,
    shear: f64,
    pairs: u32,
}

/// The density pass's results, in the caller's order (zero for non-gas).
pub(crate) struct DensityPass {
    pub rho: Vec<f64>,
    pub pressure: Vec<f64>,
    pub sound_speed: Vec<f64>,
    /// `P / rho^2 = (gamma - 1) u / rho` (frame of `rho`).
    pub p_over_rho2: Vec<f64>,
    pub div_v: Vec<f64>,
    /// `|S|`, the norm of the trace-free symmetric velocity gradient
    /// (physical, per code time; [`crate::diffusion::shear_norm`]).
    pub shear: Vec<f64>,
    pub balsara: Vec<f64>,
    pub pairs: Vec<u32>,
    /// The factor on each particle's half of the kernel gradient in the
    /// force pass: 1, or ChaNGa's `fDivv_Corrector` ([`rt_corrector`]).
    pub corrector: Vec<f64>,
    pub cache: CacheStats,
}

/// The density of one particle (mass `m_i`, inverse smoothing length
/// `ih_i`) from its neighbours' `(r2, m_j, ih_j)`, the particle itself
/// among them, by `opts.density_form`.
#[inline]
fn rho_sum(
    opts: &SphOptions,
    m_i: f64,
    ih_i: f64,
    nb: impl Iterator<Item = (f64, f64, f64)>,
) -> f64 {
    let kernel = opts.kernel;
    match opts.density_form {
        DensityForm::Symmetric => {
            let mut rho = 0.0;
            for (r2, m_j, ih_j) in nb {
                let r = r2.sqrt();
                rho += m_j * (kernel.w_ih(r, ih_i) + kernel.w_ih(r, ih_j));
            }
            0.5 * rho
        }
        DensityForm::Gather => {
            let reach2 = 4.0 / (ih_i * ih_i);
            let mut rho = 0.0;
            let mut inside = 0usize;
            for (r2, m_j, _) in nb.filter(|&(r2, _, _)| r2 < reach2) {
                inside += 1;
                rho += m_j * kernel.w_ih(r2.sqrt(), ih_i);
            }
            // ChaNGa's count includes the n_smooth-th neighbour, at 2h
            // exactly (where W = 0), which the strict test leaves out; with
            // h floored above it, every particle of the sphere.
            let n = inside.max(opts.n_smooth);
            rho - kernel.self_correction(n) * m_i * kernel.w_ih(0.0, ih_i)
        }
    }
}

/// Densities, pressures, sound speeds, velocity divergences and Balsara
/// factors of the targets of `pairs` (marked `dense`). Collective.
pub(crate) fn density_pass<M: Mdl>(
    mdl: &M,
    tree: &GlobalTree,
    pairs: &PairLists,
    gas: &GasInput<'_>,
    dense: &[bool],
    opts: &SphOptions,
    exp: &Expansion,
) -> Result<DensityPass, SphError> {
    let n = tree.len();
    let h = &pairs.h;
    let data: Vec<DenData> = (0..n)
        .map(|i| DenData {
            vel: gas.vel[i],
            mass: gas.mass[i],
            h: h[i],
            ih: 1.0 / h[i],
        })
        .collect();
    let kernel = opts.kernel;
    let (sums, cache) = pairs.for_each(mdl, tree, &data, None, |_, me, nb| {
        let rho = rho_sum(
            opts,
            me.mass,
            me.ih,
            nb.iter().map(|(hit, d)| (hit.r2, d.mass, d.ih)),
        );
        // T_ab = sum m_j w_a dx_b (1/r) dW/dr(h_i), negated and over rho.
        let mut t = [[0.0; 3]; 3];
        for (hit, d) in nb.iter() {
            if hit.r2 == 0.0 {
                continue;
            }
            let g = d.mass * kernel.grad_r_ih(hit.r2.sqrt(), me.ih);
            let dx = hit.dx;
            let w = [0, 1, 2].map(|k| exp.v_fac * (me.vel[k] - d.vel[k]) + exp.hubble * dx[k]);
            for a in 0..3 {
                for b in 0..3 {
                    t[a][b] += w[a] * dx[b] * g;
                }
            }
        }
        let s = -1.0 / rho;
        let div_v = s * (t[0][0] + t[1][1] + t[2][2]);
        let curl = [
            s * (t[2][1] - t[1][2]),
            s * (t[0][2] - t[2][0]),
            s * (t[1][0] - t[0][1]),
        ];
        let grad = t.map(|row| row.map(|x| s * x));
        DenSums {
            rho,
            div_v,
            curl_v: (curl[0] * curl[0] + curl[1] * curl[1] + curl[2] * curl[2]).sqrt(),
            shear: shear_norm(&grad),
            pairs: nb.len() as u32,
        }
    })?;
    let g1 = opts.gamma - 1.0;
    let mut out = DensityPass {
        rho: vec![0.0; n],
        pressure: vec![0.0; n],
        sound_speed: vec![0.0; n],
        p_over_rho2: vec![0.0; n],
        div_v: vec![0.0; n],
        shear: vec![0.0; n],
        balsara: vec![0.0; n],
        pairs: vec![0; n],
        corrector: vec![1.0; n],
        cache,
    };
    for i in (0..n).filter(|&i| dense[i]) {
        let s = sums[i];
        let u = gas.u[i];
        let c = opts.gas_model.sound_speed(opts.gamma, u);
        out.rho[i] = s.rho;
        out.pressure[i] = opts.gas_model.pressure(opts.gamma, s.rho, u);
        out.sound_speed[i] = c;
        out.p_over_rho2[i] = g1 * u / s.rho;
        out.div_v[i] = s.div_v;
        out.shear[i] = s.shear;
        out.balsara[i] = if opts.balsara {
            balsara(s.div_v, s.curl_v, c, exp.a * h[i])
        } else {
            1.0
        };
        out.pairs[i] = s.pairs;
    }
    Ok(out)
}

/// The density alone (no velocities) of the targets of `pairs`, by
/// `opts.density_form`. Collective.
pub(crate) fn density_only<M: Mdl>(
    mdl: &M,
    tree: &GlobalTree,
    pairs: &PairLists,
    mass: &[f64],
    opts: &SphOptions,
) -> Result<Vec<f64>, SphError> {
    let data: Vec<MassH> = mass
        .iter()
        .zip(&pairs.h)
        .map(|(&mass, &h)| MassH {
            mass,
            h,
            ih: 1.0 / h,
        })
        .collect();
    let (rho, _) = pairs.for_each(mdl, tree, &data, None, |_, me, nb| {
        rho_sum(
            opts,
            me.mass,
            me.ih,
            nb.iter().map(|(hit, d)| (hit.r2, d.mass, d.ih)),
        )
    })?;
    Ok(rho)
}

/// A neighbour's data for the RT corrector.
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
#[repr(C)]
struct MassRho {
    mass: f64,
    rho: f64,
    /// `1 / h`.
    ih: f64,
}

/// ChaNGa's `fDivv_Corrector` of its `RTFORCE` build for the targets of
/// `pairs` (1 elsewhere): `c_i = (sum_j m_j r^2 g_i / rho_i) / (sum_j m_j
/// r^2 g_i / rho_j)` over `i`'s neighbours, `g_i = (1/r) dW/dr(r, h_i)`,
/// so that the force's `1/(rho_i rho_j)` weighting estimates the same
/// volume as `i`'s own density. Neighbours of unknown density (`rho` 0)
/// are left out of both sums; 1 where the sums vanish. Collective.
pub(crate) fn rt_corrector<M: Mdl>(
    mdl: &M,
    tree: &GlobalTree,
    pairs: &PairLists,
    mass: &[f64],
    rho: &[f64],
    kernel: crate::Kernel,
) -> Result<(Vec<f64>, CacheStats), SphError> {
    let data: Vec<MassRho> = (0..tree.len())
        .map(|i| MassRho {
            mass: mass[i],
            rho: rho[i],
            ih: 1.0 / pairs.h[i],
        })
        .collect();
    let (corr, cache) = pairs.for_each(mdl, tree, &data, None, |_, me, nb| {
        let (mut own, mut theirs) = (0.0, 0.0);
        for (hit, d) in nb.iter() {
            if hit.r2 == 0.0 || d.rho == 0.0 {
                continue;
            }
            let w = d.mass * hit.r2 * kernel.grad_r_ih(hit.r2.sqrt(), me.ih);
            own += w;
            theirs += w / d.rho;
        }
        if theirs != 0.0 && me.rho > 0.0 {
            own / me.rho / theirs
        } else {
            1.0
        }
    })?;
    let corr = corr
        .into_iter()
        .map(|c| if c.is_finite() && c != 0.0 { c } else { 1.0 })
        .collect();
    Ok((corr, cache))
}
