//! A cosmological box: particles on a lattice displaced by Zel'dovich or
//! 2LPT from a Gaussian random field, in physical units (comoving Mpc/h,
//! peculiar km/s, Msun/h) and in benzine's code units for comoving runs.
//!
//! # Particles
//!
//! Dark matter sits on the lattice `q = (i, j, k) L / n`; with `gas`, a
//! second lattice offset by half a cell along each axis, `q + L / (2n)`,
//! carries gas of mass fraction `Omega_b / Omega_m`, the dark matter the
//! rest (without gas the dark matter carries all of `Omega_m`). Both are
//! displaced by the same total-matter field (the EH98 total transfer
//! function), sampled at each lattice's points exactly by a Fourier phase
//! shift; baryons and dark matter thus start with the same displacement
//! and velocity, which neglects their relative velocity after decoupling
//! (as single-fluid ICs do). Gas starts at the temperature of gas
//! thermally coupled to the CMB down to `z = 150` and adiabatic after,
//! `T = T_cmb (1 + z)` above and `T_cmb 151 ((1 + z) / 151)^2` below (a
//! textbook approximation of recombination's aftermath), mean molecular
//! weight 1.22 (neutral hydrogen and helium).
//!
//! Positions `x = q + D1 psi1 + D2 psi2` (see [`crate::lpt`]), wrapped into
//! `[0, L)`; peculiar velocities `v = a H(a) (f1 D1 psi1 + f2 D2 psi2)`,
//! `H(a) = 100 E(a)` km/s per Mpc/h, with `D1, f1` exact ([`Background`])
//! and `D2, f2` Bouchet et al.'s fits. `lpt = 1` drops the `psi2` terms.
//!
//! # Code units (GASOLINE's box units, those of `benzine run` comoving)
//!
//! Length unit the comoving box side, G = 1, critical density 1, so
//! `H0 = sqrt(8 pi / 3)` and the box holds mass `Omega_m`; `length_unit_kpc
//! = 1000 L / h` and `mass_unit_msun = 3 H0^2 L^3 / (8 pi G)` with
//! GASOLINE's constants ([`benzine_io::units`]). Positions are `x / L -
//! 1/2`, in `[-1/2, 1/2)` (the frame of benzine's periodic tests), and
//! velocities are the coordinate velocity `dx/dt` in code units, what Tipsy
//! files of comoving runs hold (`crates/io/src/tipsy.rs`, "Conventions"):
//! `dx/dt = v_pec / a`, divided by the code velocity unit.

use crate::error::IcError;
use crate::field::gaussian_modes;
use crate::growth::Background;
use crate::linear::{EisensteinHu, LinearPower, TableColumn, TransferSource, TransferTable};
use crate::lpt;
use benzine_fft::Fft3;
use benzine_io::units::{
    GASOLINE_GCGS, GASOLINE_KBOLTZ, GASOLINE_MHYDR, GASOLINE_MSOLG, MPC_CM, Units,
};
use benzine_particles::{GasFields, Kind, Particles};
use num_complex::Complex;
use std::path::PathBuf;

/// `H0` in GASOLINE's box units, `sqrt(8 pi / 3)` (= 2.894405018233...;
/// the same as `benzine_integrate::cosmology::BOX_UNITS_HUBBLE0`, which
/// this crate does not depend on).
pub const BOX_HUBBLE0: f64 = 2.894_405_018_233_070_5;

/// Mean molecular weight of the starting gas (neutral H and He, Y = 0.24).
pub const MEAN_MOLECULAR_WEIGHT: f64 = 1.22;

/// Where the transfer function comes from.
#[derive(Clone, Debug, PartialEq)]
pub enum Transfer {
    /// Eisenstein & Hu (1998) with baryons.
    EisensteinHu,
    /// A CAMB/CLASS table (see [`TransferTable::read`]).
    Table {
        /// The file.
        path: PathBuf,
        /// The 0-based column of the values.
        column: usize,
        /// What that column holds.
        kind: TableColumn,
    },
}

/// What to make: a periodic cosmological box.
#[derive(Clone, Debug, PartialEq)]
pub struct CosmologicalIc {
    /// Particles per side of each lattice (even, >= 4).
    pub n_grid: usize,
    /// Comoving box side, Mpc/h.
    pub box_mpc_h: f64,
    /// Start redshift.
    pub z_start: f64,
    /// Seed of the white noise (same field for the same seed at any grid
    /// size and thread count, on shared modes).
    pub seed: u64,
    /// rms linear density contrast today in 8 Mpc/h top hats.
    pub sigma8: f64,
    /// Primordial spectral index.
    pub n_s: f64,
    /// Matter density parameter today.
    pub omega_m: f64,
    /// Cosmological-constant density parameter today.
    pub omega_lambda: f64,
    /// Baryon density parameter today (in the transfer function, and the
    /// gas mass with `gas`).
    pub omega_b: f64,
    /// H0 / (100 km/s/Mpc).
    pub h: f64,
    /// CMB temperature today, K (EH98's transfer function, gas
    /// temperature).
    pub t_cmb: f64,
    /// Lagrangian perturbation theory order: 1 (Zel'dovich) or 2.
    pub lpt: u8,
    /// Add gas on a lattice offset by half a cell.
    pub gas: bool,
    /// Softening of every particle as a fraction of the mean lattice
    /// spacing (comoving).
    pub eps_fraction: f64,
    /// Transfer function.
    pub transfer: Transfer,
}

impl Default for CosmologicalIc {
    /// A 32^3, 100 Mpc/h box from z = 49 with Planck-like parameters.
    fn default() -> Self {
        CosmologicalIc {
            n_grid: 32,
            box_mpc_h: 100.0,
            z_start: 49.0,
            seed: 1,
            sigma8: 0.81,
            n_s: 0.965,
            omega_m: 0.31,
            omega_lambda: 0.69,
            omega_b: 0.049,
            h: 0.68,
            t_cmb: 2.7255,
            lpt: 2,
            gas: false,
            eps_fraction: 1.0 / 30.0,
            transfer: Transfer::EisensteinHu,
        }
    }
}

/// A generated box in physical units.
#[derive(Clone, Debug, PartialEq)]
pub struct CosmoBox {
    /// Comoving box side, Mpc/h.
    pub box_mpc_h: f64,
    /// Expansion factor at the start.
    pub a_start: f64,
    /// The parameters that made it.
    pub ic: CosmologicalIc,
    /// Gas first (with `gas`), then dark matter, each in lattice order
    /// `(i n + j) n + k`.
    pub kind: Vec<Kind>,
    /// Comoving positions, Mpc/h, in `[0, box)`.
    pub pos: Vec<[f64; 3]>,
    /// Peculiar velocities `a dx/dt`, km/s.
    pub vel: Vec<[f64; 3]>,
    /// Masses, Msun/h.
    pub mass: Vec<f64>,
    /// Specific internal energy of gas particles, (km/s)^2 (0 for dark
    /// matter).
    pub u: Vec<f64>,
    /// Comoving softening, Mpc/h.
    pub eps_mpc_h: f64,
}

/// The code unit system of a box (GASOLINE's box units).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CodeUnits {
    /// `run.length_unit_kpc`: the comoving box side in kpc.
    pub length_unit_kpc: f64,
    /// `run.mass_unit_msun`: the mass of a critical-density box, Msun.
    pub mass_unit_msun: f64,
    /// `cosmology.hubble0` in code units, `sqrt(8 pi / 3)`.
    pub hubble0: f64,
    /// The code velocity unit, km/s.
    pub velocity_km_s: f64,
    /// `gas.gas_const`: `k_B / m_H` in code units per kelvin.
    pub gas_const: f64,
}

impl CodeUnits {
    /// The units of a box of side `box_mpc_h` for Hubble parameter `h`.
    pub fn new(box_mpc_h: f64, h: f64) -> CodeUnits {
        let l_cm = box_mpc_h / h * MPC_CM;
        let h0 = 100.0 * h * 1e5 / MPC_CM;
        let m_g = 3.0 * h0 * h0 * l_cm.powi(3) / (8.0 * std::f64::consts::PI * GASOLINE_GCGS);
        let length_unit_kpc = box_mpc_h / h * 1000.0;
        let mass_unit_msun = m_g / GASOLINE_MSOLG;
        let u = Units::gasoline(mass_unit_msun, length_unit_kpc);
        let v = u.velocity_cm_s();
        CodeUnits {
            length_unit_kpc,
            mass_unit_msun,
            hubble0: h0 * u.time_s,
            velocity_km_s: v / 1e5,
            gas_const: GASOLINE_KBOLTZ / GASOLINE_MHYDR / (v * v),
        }
    }
}

/// The gas temperature at redshift `z`, K (see the module doc).
pub fn gas_temperature(z: f64, t_cmb: f64) -> f64 {
    let z_t = 150.0;
    if z >= z_t {
        t_cmb * (1.0 + z)
    } else {
        t_cmb * (1.0 + z_t) * ((1.0 + z) / (1.0 + z_t)).powi(2)
    }
}

impl CosmologicalIc {
    /// Check every parameter, naming the first bad one.
    pub fn validate(&self) -> Result<(), IcError> {
        if self.n_grid < 4 || !self.n_grid.is_multiple_of(2) || self.n_grid > 2048 {
            return Err(IcError::param(
                "n_grid",
                self.n_grid,
                "must be even and between 4 and 2048",
            ));
        }
        let pos = |name: &'static str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(IcError::param(name, v, "must be a positive number"))
            }
        };
        pos("box", self.box_mpc_h)?;
        pos("h", self.h)?;
        pos("t_cmb", self.t_cmb)?;
        pos("eps_fraction", self.eps_fraction)?;
        if !(self.z_start.is_finite() && self.z_start >= 0.0) {
            return Err(IcError::param(
                "z_start",
                self.z_start,
                "must be a redshift >= 0",
            ));
        }
        if !(self.omega_b.is_finite() && self.omega_b > 0.0 && self.omega_b < self.omega_m) {
            return Err(IcError::param(
                "omega_b",
                self.omega_b,
                format!("must be positive and below omega_m = {}", self.omega_m),
            ));
        }
        if !(self.lpt == 1 || self.lpt == 2) {
            return Err(IcError::param(
                "lpt",
                self.lpt,
                "must be 1 (Zel'dovich) or 2",
            ));
        }
        self.background()?;
        Ok(())
    }

    /// The background expansion.
    pub fn background(&self) -> Result<Background, IcError> {
        Background::new(self.omega_m, self.omega_lambda)
    }

    /// The normalised linear power spectrum.
    pub fn linear_power(&self) -> Result<LinearPower, IcError> {
        let source = match &self.transfer {
            Transfer::EisensteinHu => TransferSource::EisensteinHu(EisensteinHu::new(
                self.omega_m,
                self.omega_b,
                self.h,
                self.t_cmb,
            )?),
            Transfer::Table { path, column, kind } => {
                TransferSource::Table(TransferTable::read(path, *column, *kind)?)
            }
        };
        LinearPower::new(source, self.n_s, self.sigma8, self.background()?)
    }

    /// The expansion factor at the start.
    pub fn a_start(&self) -> f64 {
        1.0 / (1.0 + self.z_start)
    }

    /// The linear density modes today (`D = 1`), half-complex layout of
    /// [`benzine_fft`], for the box's grid.
    pub fn delta_modes(&self, power: &LinearPower) -> Result<Vec<Complex<f64>>, IcError> {
        self.validate()?;
        let n = self.n_grid;
        let k_top = 2.0 * std::f64::consts::PI / self.box_mpc_h * (3.0f64).sqrt() * (n / 2) as f64;
        if k_top > power.k_max() {
            let file = match power.source() {
                TransferSource::Table(t) => t.path.display().to_string(),
                TransferSource::EisensteinHu(_) => String::new(),
            };
            return Err(IcError::Table {
                path: file.into(),
                line: None,
                message: format!(
                    "the table ends at k = {} h/Mpc but the grid's modes reach {k_top:.4} h/Mpc \
                     (n_grid {n}, box {} Mpc/h)",
                    power.k_max(),
                    self.box_mpc_h
                ),
            });
        }
        Ok(gaussian_modes(n, self.box_mpc_h, self.seed, |k| {
            power.power(k, 0.0)
        }))
    }

    /// Make the box.
    pub fn generate(&self) -> Result<CosmoBox, IcError> {
        self.validate()?;
        let power = self.linear_power()?;
        let bg = self.background()?;
        let delta = self.delta_modes(&power)?;
        let n = self.n_grid;
        let l = self.box_mpc_h;
        let fft = Fft3::new(n);
        let a = self.a_start();
        let (d1, f1) = (bg.growth(a), bg.growth_rate(a));
        let (d2, f2) = (bg.growth2(a), bg.growth_rate2(a));
        let hubble = 100.0 * bg.e(a); // km/s per Mpc/h
        let psi1 = lpt::first_order(&delta, n, l);
        let psi2 = (self.lpt == 2).then(|| lpt::second_order(&fft, &delta, l));
        let combine = |c1: f64, c2: f64, a_: usize| -> Vec<Complex<f64>> {
            match &psi2 {
                Some(p2) => psi1[a_]
                    .iter()
                    .zip(&p2[a_])
                    .map(|(x, y)| x * c1 + y * c2)
                    .collect(),
                None => psi1[a_].iter().map(|x| x * c1).collect(),
            }
        };
        let disp: [Vec<Complex<f64>>; 3] = std::array::from_fn(|k| combine(d1, d2, k));
        let velo: [Vec<Complex<f64>>; 3] =
            std::array::from_fn(|k| combine(a * hubble * f1 * d1, a * hubble * f2 * d2, k));

        let cell = l / n as f64;
        let n3 = n * n * n;
        let rho_crit_h = 3.0 * (1e7 / MPC_CM).powi(2)
            / (8.0 * std::f64::consts::PI * GASOLINE_GCGS)
            * MPC_CM.powi(3)
            / GASOLINE_MSOLG; // (Msun/h) / (Mpc/h)^3
        let m_total = self.omega_m * rho_crit_h * l.powi(3);
        let f_b = self.omega_b / self.omega_m;
        let mut out = CosmoBox {
            box_mpc_h: l,
            a_start: a,
            ic: self.clone(),
            kind: Vec::new(),
            pos: Vec::new(),
            vel: Vec::new(),
            mass: Vec::new(),
            u: Vec::new(),
            eps_mpc_h: self.eps_fraction * cell,
        };
        let mut lattice = |offset: f64, kind: Kind, mass: f64, u: f64| {
            let shift = [offset * cell; 3];
            let field = |m: &Vec<Complex<f64>>| {
                if offset == 0.0 {
                    fft.inverse(m)
                } else {
                    fft.inverse(&lpt::shifted(m, n, l, shift))
                }
            };
            let dx: Vec<Vec<f64>> = disp.iter().map(field).collect();
            let dv: Vec<Vec<f64>> = velo.iter().map(field).collect();
            for idx in 0..n3 {
                let q = [idx / (n * n), (idx / n) % n, idx % n];
                let mut p = [0.0; 3];
                for ax in 0..3 {
                    let x = (q[ax] as f64 + offset) * cell + dx[ax][idx];
                    let w = x.rem_euclid(l);
                    // rem_euclid can round to exactly l.
                    p[ax] = if w >= l { 0.0 } else { w };
                }
                out.kind.push(kind);
                out.pos.push(p);
                out.vel.push([dv[0][idx], dv[1][idx], dv[2][idx]]);
                out.mass.push(mass);
                out.u.push(u);
            }
        };
        if self.gas {
            let t = gas_temperature(self.z_start, self.t_cmb);
            let u = 1.5 * GASOLINE_KBOLTZ * t / (MEAN_MOLECULAR_WEIGHT * GASOLINE_MHYDR) / 1e10;
            lattice(0.5, Kind::Gas, f_b * m_total / n3 as f64, u);
            lattice(0.0, Kind::Dark, (1.0 - f_b) * m_total / n3 as f64, 0.0);
        } else {
            lattice(0.0, Kind::Dark, m_total / n3 as f64, 0.0);
        }
        Ok(out)
    }
}

impl CosmoBox {
    /// The code unit system of the box.
    pub fn code_units(&self) -> CodeUnits {
        CodeUnits::new(self.box_mpc_h, self.ic.h)
    }

    /// The critical-density mass of the box, Msun/h.
    fn box_mass(&self) -> f64 {
        self.code_units().mass_unit_msun * self.ic.h
    }

    /// The particles in code units for a comoving run (see the module
    /// doc): positions in `[-1/2, 1/2)`, velocities `dx/dt`, masses summing
    /// to `Omega_m`, ids in order, gas `u` in code units.
    pub fn to_code_units(&self) -> Particles {
        let cu = self.code_units();
        let (l, a) = (self.box_mpc_h, self.a_start);
        let mbox = self.box_mass();
        let eps = self.eps_mpc_h / l;
        let mut p = Particles::with_capacity(self.pos.len());
        for i in 0..self.pos.len() {
            let mut x = [0.0; 3];
            let mut v = [0.0; 3];
            for k in 0..3 {
                x[k] = self.pos[i][k] / l - 0.5;
                v[k] = self.vel[i][k] / (a * cu.velocity_km_s);
            }
            p.push(self.kind[i], i as u64, x, v, self.mass[i] / mbox, eps);
        }
        if let Some(g) = p.gas.as_mut() {
            let uu = cu.velocity_km_s * cu.velocity_km_s;
            set_gas(g, &self.u, uu, &p.vel, eps);
        }
        p
    }

    /// The parameter file (TOML) for `benzine run` from this box, written
    /// as the Tipsy file `input` (its header time is `a_start`).
    pub fn params_toml(&self, input: &str, output: &str) -> String {
        let cu = self.code_units();
        let mut s = format!(
            "# benzine run parameters for the cosmological box of `benzine ic cosmo`:\n\
             # {n}^3 {what}, box {l} Mpc/h, z = {z} to 0, seed {seed}.\n\
             [run]\ninput = {input:?}\noutput = {output:?}\nn_steps = 128\n\
             mass_unit_msun = {m:e}\nlength_unit_kpc = {lk:e}\n\n\
             [gravity]\nperiodic = 1.0\n\n\
             [cosmology]\ncomoving = true\nhubble0 = {h0:?}\nomega_matter = {om:?}\n\
             omega_lambda = {ol:?}\nredshift_final = 0.0\n",
            n = self.ic.n_grid,
            what = if self.ic.gas {
                "dark matter + gas"
            } else {
                "dark matter"
            },
            l = self.box_mpc_h,
            z = self.ic.z_start,
            seed = self.ic.seed,
            m = cu.mass_unit_msun,
            lk = cu.length_unit_kpc,
            h0 = cu.hubble0,
            om = self.ic.omega_m,
            ol = self.ic.omega_lambda,
        );
        if self.ic.gas {
            s.push_str(&format!(
                "\n[gas]\nenabled = true\ngas_const = {:e}\nmean_molecular_weight = {MEAN_MOLECULAR_WEIGHT}\n",
                cu.gas_const
            ));
        }
        s
    }
}

fn set_gas(g: &mut GasFields, u_km2: &[f64], uu: f64, vel: &[[f64; 3]], eps: f64) {
    for (i, &u) in u_km2.iter().enumerate() {
        if u > 0.0 {
            g.u[i] = u / uu;
            g.u_pred[i] = u / uu;
            g.vel_pred[i] = vel[i];
            // A starting guess for the density pass, which recomputes it.
            g.h[i] = eps;
        }
    }
}
