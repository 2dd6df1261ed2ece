//! SPH test problems built on a glass ([`crate::glass`]): the Evrard
//! (1988) collapse, the Sod (1978) shock tube as GASOLINE sets it up, and
//! a Sedov-Taylor blast.
//!
//! Every set-up: gas particles (`Kind::Gas`) of equal mass, ids 0..N in
//! the order built, at rest, `u` and `u_pred` set, `rho` the intended
//! density and `h` a first guess for the density pass (which recomputes
//! both). Errors name the bad parameter.

use crate::IcError;
use crate::glass::{h_for_neighbours, m4, tile_glass, tile_glass_box};
use benzine_particles::{Kind, Particles};

fn positive(name: &'static str, v: f64) -> Result<(), IcError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(IcError::param(name, v, "must be positive and finite"))
    }
}

fn not_negative(name: &'static str, v: f64) -> Result<(), IcError> {
    if v.is_finite() && v >= 0.0 {
        Ok(())
    } else {
        Err(IcError::param(name, v, "must be finite and not negative"))
    }
}

fn check_glass(glass: &[[f64; 3]]) -> Result<(), IcError> {
    if glass.is_empty() {
        return Err(IcError::param("glass", 0, "the glass has no particles"));
    }
    if let Some(x) = glass
        .iter()
        .find(|x| !x.iter().all(|v| v.is_finite() && (-0.5..=0.5).contains(v)))
    {
        return Err(IcError::param(
            "glass",
            format!("{x:?}"),
            "a glass position lies outside the unit box [-0.5, 0.5)^3",
        ));
    }
    Ok(())
}

fn gas_particles(pos: &[[f64; 3]], m: f64, eps: f64) -> Particles {
    let mut p = Particles::with_capacity(pos.len());
    for (i, x) in pos.iter().enumerate() {
        p.push(Kind::Gas, i as u64, *x, [0.0; 3], m, eps);
    }
    p
}

/// The Evrard (1988) sphere: cold gas at rest with `rho = M / (2 pi R^2
/// r)` (so `M(r) = M (r / R)^2`) inside radius R, uniform `u`, made as
/// Evrard and GASOLINE make it: a uniform glass cut to a sphere and
/// stretched radially, `r -> R (r / R)^(3/2)`, which maps `M(r) ~ r^3`
/// onto `M(r) ~ r^2`.
#[derive(Clone, Debug, PartialEq)]
pub struct Evrard {
    /// Total mass M (default 1).
    pub mass: f64,
    /// Radius R (default 1).
    pub radius: f64,
    /// Specific internal energy u (default 0.05, with G = M = R = 1).
    pub u: f64,
    /// Gravitational softening of every particle (code length, default
    /// 0.01).
    pub eps: f64,
    /// Neighbours for the first guess of h (default 32, GASOLINE's).
    pub n_smooth: usize,
}

impl Default for Evrard {
    fn default() -> Self {
        Evrard {
            mass: 1.0,
            radius: 1.0,
            u: 0.05,
            eps: 0.01,
            n_smooth: 32,
        }
    }
}

impl Evrard {
    /// The sphere from `tiles^3` copies of the unit-box `glass` filling
    /// the cube of side 2R (about `pi / 6` of the copies' particles are
    /// kept: 2145 per 4096-particle copy).
    pub fn generate(&self, glass: &[[f64; 3]], tiles: usize) -> Result<Particles, IcError> {
        check_glass(glass)?;
        positive("mass", self.mass)?;
        positive("radius", self.radius)?;
        not_negative("u", self.u)?;
        not_negative("eps", self.eps)?;
        if tiles == 0 {
            return Err(IcError::param("tiles", 0, "must be at least 1"));
        }
        let cube = tile_glass(glass, tiles, 2.0);
        let pos: Vec<[f64; 3]> = cube
            .iter()
            .filter_map(|x| {
                let r = (x[0] * x[0] + x[1] * x[1] + x[2] * x[2]).sqrt();
                // r' = r^(3/2): each coordinate times sqrt(r).
                (r < 1.0).then(|| x.map(|c| self.radius * c * r.sqrt()))
            })
            .collect();
        if pos.is_empty() {
            return Err(IcError::param(
                "glass",
                glass.len(),
                "no particle fell inside the sphere",
            ));
        }
        let n = pos.len();
        let m = self.mass / n as f64;
        let mut p = gas_particles(&pos, m, self.eps);
        let g = p.gas.as_mut().expect("gas particles");
        for (i, x) in pos.iter().enumerate() {
            let r = (x[0] * x[0] + x[1] * x[1] + x[2] * x[2])
                .sqrt()
                .max(1e-3 * self.radius);
            let rho = self.mass / (2.0 * std::f64::consts::PI * self.radius * self.radius * r);
            g.u[i] = self.u;
            g.u_pred[i] = self.u;
            g.rho[i] = rho;
            g.h[i] = h_for_neighbours(self.n_smooth, rho / m);
        }
        Ok(p)
    }
}

/// A Sod shock tube as GASOLINE's `sod_shocktube` sets it up: a periodic
/// box `length x width x width`, x in [-length/2, length/2), dense gas in
/// x < 0, thin gas in x > 0 (so the periodic tube has the Sod problem at
/// x = 0 and its mirror image at x = +-length/2), equal particle masses,
/// each half tiled with unit-box glasses scaled to side `tile`: one of
/// `n_left` particles on the left, one of `n_right` (about
/// `n_left rho_right / rho_left`) on the right. The interfaces are sharp
/// (GASOLINE's file smooths them over about half a length unit).
#[derive(Clone, Debug, PartialEq)]
pub struct Sod {
    /// Box length along x (default 30, GASOLINE's).
    pub length: f64,
    /// Box side along y and z (default 2).
    pub width: f64,
    /// Side of one glass tile (default 1): length / 2 and width must be
    /// whole multiples of it.
    pub tile: f64,
    /// Left (x < 0) density (default 1).
    pub rho_left: f64,
    /// Left pressure (default 1).
    pub p_left: f64,
    /// Right density (default 0.25); reached to the rounding of the two
    /// glasses' sizes (checked within 1 percent; the pressure is exact).
    pub rho_right: f64,
    /// Right pressure (default 0.1795).
    pub p_right: f64,
    /// Adiabatic index (default 1.4).
    pub gamma: f64,
    /// Neighbours for the first guess of h (default 64, GASOLINE's file's).
    pub n_smooth: usize,
}

impl Default for Sod {
    fn default() -> Self {
        Sod {
            length: 30.0,
            width: 2.0,
            tile: 1.0,
            rho_left: 1.0,
            p_left: 1.0,
            rho_right: 0.25,
            p_right: 0.1795,
            gamma: 1.4,
            n_smooth: 64,
        }
    }
}

/// A set-up with its two states.
#[derive(Clone, Debug, PartialEq)]
pub struct SodSetup {
    /// The gas, left particles first (ids 0..n_left_total).
    pub particles: Particles,
    /// The periodic box's sides.
    pub box_size: [f64; 3],
    /// Particles on the left.
    pub n_left: usize,
    /// The right state's density as built (`n_right m / tile^3`).
    pub rho_right: f64,
}

impl Sod {
    /// The glass size for the right half that matches masses with a left
    /// glass of `n_left` particles: `n_left rho_right / rho_left`, rounded.
    pub fn right_glass_size(&self, n_left: usize) -> usize {
        ((n_left as f64 * self.rho_right / self.rho_left).round() as usize).max(1)
    }

    fn whole(&self, name: &'static str, v: f64) -> Result<usize, IcError> {
        let k = (v / self.tile).round();
        if k < 1.0 || ((v / self.tile) - k).abs() > 1e-9 * k {
            return Err(IcError::param(
                name,
                v,
                format!("must be a whole multiple of the tile {}", self.tile),
            ));
        }
        Ok(k as usize)
    }

    /// The tube from the unit-box glasses `left` and `right` (see
    /// [`Sod::right_glass_size`]).
    pub fn generate(&self, left: &[[f64; 3]], right: &[[f64; 3]]) -> Result<SodSetup, IcError> {
        check_glass(left)?;
        check_glass(right)?;
        for (name, v) in [
            ("length", self.length),
            ("width", self.width),
            ("tile", self.tile),
            ("rho_left", self.rho_left),
            ("p_left", self.p_left),
            ("rho_right", self.rho_right),
            ("p_right", self.p_right),
        ] {
            positive(name, v)?;
        }
        if !(self.gamma.is_finite() && self.gamma > 1.0) {
            return Err(IcError::param("gamma", self.gamma, "must be above 1"));
        }
        let nx = self.whole("length / 2", 0.5 * self.length)?;
        let ny = self.whole("width", self.width)?;
        let vol = self.tile.powi(3);
        let m = self.rho_left * vol / left.len() as f64;
        let rho_right = right.len() as f64 * m / vol;
        if (rho_right / self.rho_right - 1.0).abs() > 0.01 {
            return Err(IcError::param(
                "rho_right",
                self.rho_right,
                format!(
                    "glasses of {} and {} particles give {rho_right} at equal masses (use {} on the right)",
                    left.len(),
                    right.len(),
                    self.right_glass_size(left.len())
                ),
            ));
        }
        let half = 0.5 * self.length;
        let lo_y = -0.5 * self.width;
        let mut pos = tile_glass_box(left, [nx, ny, ny], self.tile, [-half, lo_y, lo_y]);
        let n_left = pos.len();
        pos.extend(tile_glass_box(
            right,
            [nx, ny, ny],
            self.tile,
            [0.0, lo_y, lo_y],
        ));
        let mut p = gas_particles(&pos, m, 0.0);
        let g = p.gas.as_mut().expect("gas particles");
        let states = [(self.rho_left, self.p_left), (rho_right, self.p_right)];
        for i in 0..pos.len() {
            let (rho, pr) = states[usize::from(i >= n_left)];
            let u = pr / ((self.gamma - 1.0) * rho);
            g.u[i] = u;
            g.u_pred[i] = u;
            g.rho[i] = rho;
            g.h[i] = h_for_neighbours(self.n_smooth, rho / m);
        }
        Ok(SodSetup {
            particles: p,
            box_size: [self.length, self.width, self.width],
            n_left,
            rho_right,
        })
    }
}

/// A Sedov-Taylor blast on a tiled glass in a periodic cube: uniform
/// density `rho0` and pressure `p0`, energy `energy` added to the
/// `n_heated` particles nearest the centre with weights `W(r_i, h_dep)` of
/// the M4 kernel, `h_dep` half the distance to the `n_heated`-th nearest
/// (the kernel falls to zero there, as an SPH smoothing length of
/// `n_heated` neighbours would), so the deposit is as smooth as the SPH
/// itself sees it.
#[derive(Clone, Debug, PartialEq)]
pub struct Sedov {
    /// Copies of the glass per side (default 2).
    pub tiles: usize,
    /// Side of the periodic box, centred on the origin (default 1).
    pub box_size: f64,
    /// Ambient density (default 1).
    pub rho0: f64,
    /// Ambient pressure (default 1e-5; may be 0).
    pub p0: f64,
    /// Adiabatic index (default 5/3).
    pub gamma: f64,
    /// Blast energy above the ambient thermal energy (default 1).
    pub energy: f64,
    /// Particles that share the energy (default 32).
    pub n_heated: usize,
    /// Neighbours for `h` (default 64): `h` is [`h_for_neighbours`] at
    /// the ambient density.
    pub n_smooth: usize,
}

impl Default for Sedov {
    fn default() -> Self {
        Sedov {
            tiles: 2,
            box_size: 1.0,
            rho0: 1.0,
            p0: 1e-5,
            gamma: 5.0 / 3.0,
            energy: 1.0,
            n_heated: 32,
            n_smooth: 64,
        }
    }
}

/// A Sedov-Taylor blast set up on a tiled glass.
#[derive(Clone, Debug)]
pub struct SedovSetup {
    /// The gas particles (`Kind::Gas`, ids 0..N), positions in
    /// [-L/2, L/2)^3, at rest; `u` the ambient value plus the blast's share;
    /// `h` a first guess for the density pass; `rho` the ambient density;
    /// `eps` zero.
    pub particles: Particles,
    /// Side of the periodic box (code length).
    pub box_size: f64,
    /// The blast's centre: the box centre, the origin.
    pub centre: [f64; 3],
    /// Indices of the particles that received the blast energy.
    pub heated: Vec<usize>,
    /// The energy added above the ambient thermal energy (code energy):
    /// sum over `heated` of `m (u - u_ambient)`.
    pub energy: f64,
    /// Ambient specific internal energy (code velocity^2).
    pub u_ambient: f64,
}

impl Sedov {
    /// The blast on `tiles^3` copies of the unit-box `glass`.
    pub fn generate(&self, glass: &[[f64; 3]]) -> Result<SedovSetup, IcError> {
        check_glass(glass)?;
        if self.tiles == 0 {
            return Err(IcError::param("tiles", 0, "must be at least 1"));
        }
        positive("box_size", self.box_size)?;
        positive("rho0", self.rho0)?;
        not_negative("p0", self.p0)?;
        positive("energy", self.energy)?;
        if !(self.gamma.is_finite() && self.gamma > 1.0) {
            return Err(IcError::param("gamma", self.gamma, "must be above 1"));
        }
        let pos = tile_glass(glass, self.tiles, self.box_size);
        let count = pos.len();
        if self.n_heated == 0 || self.n_heated >= count {
            return Err(IcError::param(
                "n_heated",
                self.n_heated,
                format!("must be from 1 to {} (the particles less one)", count - 1),
            ));
        }
        let m = self.rho0 * self.box_size.powi(3) / count as f64;
        let u_ambient = self.p0 / ((self.gamma - 1.0) * self.rho0);
        let h = h_for_neighbours(self.n_smooth, count as f64 / self.box_size.powi(3));
        let mut by_r: Vec<(f64, usize)> = pos
            .iter()
            .enumerate()
            .map(|(i, x)| ((x[0] * x[0] + x[1] * x[1] + x[2] * x[2]).sqrt(), i))
            .collect();
        // Ties broken by index: a deterministic choice of the heated set.
        by_r.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        let h_dep = 0.5 * by_r[self.n_heated].0;
        let heated: Vec<usize> = by_r[..self.n_heated].iter().map(|&(_, i)| i).collect();
        let w: Vec<f64> = by_r[..self.n_heated]
            .iter()
            .map(|&(r, _)| m4(r, h_dep))
            .collect();
        let w_sum: f64 = w.iter().sum();
        let mut p = gas_particles(&pos, m, 0.0);
        let g = p.gas.as_mut().expect("gas particles");
        for i in 0..count {
            g.u[i] = u_ambient;
            g.u_pred[i] = u_ambient;
            g.rho[i] = self.rho0;
            g.h[i] = h;
        }
        for (&i, &wi) in heated.iter().zip(&w) {
            let du = self.energy * wi / (m * w_sum);
            g.u[i] += du;
            g.u_pred[i] += du;
        }
        let energy = heated.iter().map(|&i| m * (g.u[i] - u_ambient)).sum();
        Ok(SedovSetup {
            particles: p,
            box_size: self.box_size,
            centre: [0.0; 3],
            heated,
            energy,
            u_ambient,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::glass::{GlassOptions, make_glass};
    use std::sync::OnceLock;

    /// A 512-particle glass shared by the tests (relaxed in well under a
    /// second in the test profile).
    fn glass() -> &'static [[f64; 3]] {
        static G: OnceLock<Vec<[f64; 3]>> = OnceLock::new();
        G.get_or_init(|| {
            make_glass(&GlassOptions {
                n: 512,
                ..GlassOptions::default()
            })
            .unwrap()
            .pos
        })
    }

    fn radius(x: &[f64; 3]) -> f64 {
        (x[0] * x[0] + x[1] * x[1] + x[2] * x[2]).sqrt()
    }

    #[test]
    fn evrard_mass_profile_is_r_squared() {
        let p = Evrard::default().generate(glass(), 4).unwrap();
        p.validate().unwrap();
        let n = p.len();
        // pi / 6 of 64 copies of 512: 17157 expected, to the glass's
        // surface noise.
        assert!((n as f64 / 17157.0 - 1.0).abs() < 0.01, "{n}");
        assert!((p.mass.iter().sum::<f64>() - 1.0).abs() < 1e-12);
        let g = p.gas.as_ref().unwrap();
        assert!(g.u.iter().all(|&u| u == 0.05) && p.vel.iter().all(|v| *v == [0.0; 3]));
        let mut r: Vec<f64> = p.pos.iter().map(radius).collect();
        r.sort_by(f64::total_cmp);
        assert!(r[n - 1] < 1.0);
        // M(<r) = r^2: the largest deviation over the sphere against the
        // KS bound of as many random points (1.63 / sqrt(N), 1 percent);
        // a stretched glass is far quieter than random.
        let dev = r
            .iter()
            .enumerate()
            .map(|(i, &ri)| ((i + 1) as f64 / n as f64 - ri * ri).abs())
            .fold(0.0, f64::max);
        // The slope of ln M against ln r by least squares over 0.1 < r < 0.9.
        let pts: Vec<(f64, f64)> = r
            .iter()
            .enumerate()
            .filter(|(_, ri)| (0.1..0.9).contains(*ri))
            .map(|(i, &ri)| (ri.ln(), ((i + 1) as f64 / n as f64).ln()))
            .collect();
        let k = pts.len() as f64;
        let (sx, sy) = pts.iter().fold((0.0, 0.0), |a, p| (a.0 + p.0, a.1 + p.1));
        let (mx, my) = (sx / k, sy / k);
        let slope = pts.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum::<f64>()
            / pts.iter().map(|p| (p.0 - mx).powi(2)).sum::<f64>();
        eprintln!(
            "Evrard {n} particles: max |M(<r) - r^2| {dev:.5} (random bound {:.5}), slope {slope:.5}",
            1.63 / (n as f64).sqrt()
        );
        assert!(dev < 1.63 / (n as f64).sqrt());
        // Slope 2: measured 1.9995 (this glass, 64 tiles); bound 0.002,
        // four times the measured offset (another glass's noise differs).
        assert!((slope - 2.0).abs() < 0.002, "{slope}");
        // Bad input names itself.
        let e = Evrard {
            mass: -1.0,
            ..Evrard::default()
        }
        .generate(glass(), 1)
        .unwrap_err();
        assert!(e.to_string().starts_with("parameter mass = -1"), "{e}");
        let e = Evrard::default().generate(glass(), 0).unwrap_err();
        assert!(e.to_string().starts_with("parameter tiles = 0"), "{e}");
    }

    #[test]
    fn sod_states_and_masses() {
        let right = make_glass(&GlassOptions {
            n: Sod::default().right_glass_size(512),
            ..GlassOptions::default()
        })
        .unwrap()
        .pos;
        let sod = Sod::default();
        let s = sod.generate(glass(), &right).unwrap();
        let p = &s.particles;
        p.validate().unwrap();
        assert_eq!(right.len(), 128);
        // 60 tiles each side: 60 * 512 + 60 * 128.
        assert_eq!(s.n_left, 60 * 512);
        assert_eq!(p.len(), 60 * 640);
        assert!(p.mass.iter().all(|&m| m == p.mass[0]));
        let g = p.gas.as_ref().unwrap();
        // Densities from particle counts per volume (15 x 2 x 2 each side)
        // and pressures (gamma - 1) rho u: GASOLINE's states exactly.
        let left: Vec<usize> = (0..p.len()).filter(|&i| p.pos[i][0] < 0.0).collect();
        assert_eq!(left.len(), s.n_left);
        let rho_l = left.len() as f64 * p.mass[0] / 60.0;
        let rho_r = (p.len() - left.len()) as f64 * p.mass[0] / 60.0;
        assert!((rho_l - 1.0).abs() < 1e-12 && (rho_r - 0.25).abs() < 1e-12);
        for i in 0..p.len() {
            let (rho, pr) = if p.pos[i][0] < 0.0 {
                (1.0, 1.0)
            } else {
                (0.25, 0.1795)
            };
            assert!(((1.4 - 1.0) * rho * g.u[i] - pr).abs() < 1e-12);
            assert!(p.pos[i][0] >= -15.0 && p.pos[i][0] < 15.0);
            assert!(p.pos[i][1].abs() <= 1.0 && p.pos[i][2].abs() <= 1.0);
        }
        assert_eq!(s.box_size, [30.0, 2.0, 2.0]);
        // Mismatched glasses and a tube that the tiles cannot fill fail,
        // naming the parameter.
        let e = sod.generate(glass(), glass()).unwrap_err().to_string();
        assert!(
            e.starts_with("parameter rho_right = 0.25") && e.contains("use 128"),
            "{e}"
        );
        let e = Sod {
            width: 2.5,
            ..Sod::default()
        }
        .generate(glass(), &right)
        .unwrap_err();
        assert!(e.to_string().starts_with("parameter width = 2.5"), "{e}");
    }

    #[test]
    fn sedov_energy_and_u() {
        let s = Sedov::default().generate(glass()).unwrap();
        let p = &s.particles;
        p.validate().unwrap();
        assert_eq!(p.len(), 8 * 512);
        let g = p.gas.as_ref().unwrap();
        // The blast's energy to the rounding of 32 terms; the ambient
        // thermal energy P0 L^3 / (gamma - 1) = 1.5e-5 on top.
        assert!((s.energy - 1.0).abs() < 1e-12);
        let thermal: f64 = (0..p.len()).map(|i| p.mass[i] * g.u[i]).sum();
        assert!((thermal - 1.0 - 1.5e-5).abs() < 1e-10, "{thermal}");
        assert!((s.u_ambient - 1.5e-5).abs() < 1e-18);
        let unheated = (0..p.len()).filter(|i| !s.heated.contains(i));
        assert!(unheated.clone().all(|i| g.u[i] == s.u_ambient));
        let r_max = s
            .heated
            .iter()
            .map(|&i| radius(&p.pos[i]))
            .fold(0.0, f64::max);
        assert!(unheated.clone().all(|i| radius(&p.pos[i]) >= r_max));
        for (bad, name) in [
            (
                Sedov {
                    energy: -1.0,
                    ..Sedov::default()
                },
                "energy",
            ),
            (
                Sedov {
                    n_heated: 0,
                    ..Sedov::default()
                },
                "n_heated",
            ),
            (
                Sedov {
                    p0: -1.0,
                    ..Sedov::default()
                },
                "p0",
            ),
            (
                Sedov {
                    tiles: 0,
                    ..Sedov::default()
                },
                "tiles",
            ),
        ] {
            let e = bad.generate(glass()).unwrap_err().to_string();
            assert!(e.starts_with(&format!("parameter {name} =")), "{e}");
        }
    }
}
