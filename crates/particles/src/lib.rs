//! The particle store shared by every physics crate of benzine.
//!
//! [`Particles`] holds one rank's particles as structure-of-arrays: every
//! field is a `Vec` of length `len()`, indexed alike. Dark matter, gas and
//! stars share the store and are told apart by [`Kind`]; the gas fields
//! ([`GasFields`]) exist for every particle (zero for non-gas) once any gas
//! is present, so that reordering (tree build, domain decomposition) is one
//! permutation of every array.
//!
//! Units are code units throughout (G is a parameter of the force
//! calculation, 1 by default). Positions are comoving in cosmological runs
//! and physical otherwise; velocities are the coordinate velocity dx/dt as
//! Tipsy stores them.
//!
//! # Invariants
//!
//! [`Particles::validate`] checks what every loader must check: finite
//! positions, velocities and fields, positive masses, non-negative
//! softening, unique ids. Errors name the particle (index and id) and the
//! field.
//!
//! ```
//! use benzine_particles::{Particles, Kind};
//! let mut p = Particles::new();
//! p.push(Kind::Dark, 7, [0.0, 0.0, 0.0], [0.0; 3], 1.0, 0.01);
//! p.push(Kind::Dark, 8, [f64::NAN, 0.0, 0.0], [0.0; 3], 1.0, 0.01);
//! let err = p.validate().unwrap_err();
//! assert!(err.to_string().contains("id 8"));
//! ```

#![warn(missing_docs)]

use bytemuck::{Pod, Zeroable};

pub mod plummer;
mod record;

pub use record::ParticleRecord;

/// A particle's type, in Tipsy's order.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Default)]
#[repr(u8)]
pub enum Kind {
    /// Collisionless dark matter.
    #[default]
    Dark = 0,
    /// SPH gas.
    Gas = 1,
    /// Collisionless stars.
    Star = 2,
}

impl Kind {
    /// The kind coded as `code` (0 dark, 1 gas, 2 star).
    pub fn from_code(code: u8) -> Option<Kind> {
        match code {
            0 => Some(Kind::Dark),
            1 => Some(Kind::Gas),
            2 => Some(Kind::Star),
            _ => None,
        }
    }
}

impl std::fmt::Display for Kind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Kind::Dark => "dark",
            Kind::Gas => "gas",
            Kind::Star => "star",
        })
    }
}

/// A time-step rung: a particle on rung `r` steps with `dt_max / 2^r`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Default, Pod, Zeroable)]
#[repr(transparent)]
pub struct Rung(pub u8);

/// Gas fields, one entry per particle of the store (zero for non-gas).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct GasFields {
    /// Specific internal energy u, code units (velocity^2).
    pub u: Vec<f64>,
    /// Density, code units (mass / length^3), comoving in cosmological runs.
    pub rho: Vec<f64>,
    /// Smoothing length h (kernel support 2h), code length.
    pub h: Vec<f64>,
    /// Pressure, code units.
    pub pressure: Vec<f64>,
    /// Sound speed, code velocity.
    pub sound_speed: Vec<f64>,
    /// du/dt, code units.
    pub du_dt: Vec<f64>,
    /// The part of du/dt from the particle's last force calculation that
    /// is the work of the pressure and viscous forces through the peculiar
    /// velocities (code units; `benzine_sph::SphResult::du_dt_work`): what
    /// the energy check counts as heat taken from the kinetic energy.
    pub du_dt_work: Vec<f64>,
    /// Metal mass fraction (dimensionless).
    pub metals: Vec<f64>,
    /// dZ/dt of the metal mass fraction from metal diffusion, from the
    /// particle's last force calculation (per code time; zero without
    /// diffusion).
    pub dmetals_dt: Vec<f64>,
    /// Predicted velocity (for inactive neighbours in SPH), code velocity.
    pub vel_pred: Vec<[f64; 3]>,
    /// Predicted specific internal energy.
    pub u_pred: Vec<f64>,
    /// The gas time step (Courant and limiter) from the particle's last
    /// force calculation, code time; infinite where none limits it.
    pub dt: Vec<f64>,
    /// Ionisation fractions carried out of equilibrium (`gas.cooling_ionisation
    /// = "non_equilibrium"`): n_HI / n_H, n_HII / n_H, n_HeI / n_He,
    /// n_HeII / n_He, n_HeIII / n_He. All zero: not yet set (the first
    /// cooling kick starts them from the equilibrium at the particle's
    /// density and u); unused in equilibrium runs.
    pub ions: Vec<[f64; 5]>,
}

impl GasFields {
    /// Gas fields for `n` particles: zero, with no time step (infinite).
    pub fn with_len(n: usize) -> GasFields {
        GasFields {
            u: vec![0.0; n],
            rho: vec![0.0; n],
            h: vec![0.0; n],
            pressure: vec![0.0; n],
            sound_speed: vec![0.0; n],
            du_dt: vec![0.0; n],
            du_dt_work: vec![0.0; n],
            metals: vec![0.0; n],
            dmetals_dt: vec![0.0; n],
            ions: vec![[0.0; 5]; n],
            vel_pred: vec![[0.0; 3]; n],
            u_pred: vec![0.0; n],
            dt: vec![f64::INFINITY; n],
        }
    }
}

/// One rank's particles, structure-of-arrays.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Particles {
    /// Particle type.
    pub kind: Vec<Kind>,
    /// Unique 64-bit id (Tipsy order index when read from Tipsy).
    pub id: Vec<u64>,
    /// Position, code length (comoving in cosmological runs).
    pub pos: Vec<[f64; 3]>,
    /// Velocity dx/dt, code velocity.
    pub vel: Vec<[f64; 3]>,
    /// Gravitational acceleration, code units (filled by gravity).
    pub acc: Vec<[f64; 3]>,
    /// Gravitational potential per unit mass, code units.
    pub pot: Vec<f64>,
    /// Mass, code mass; must be positive.
    pub mass: Vec<f64>,
    /// Plummer-equivalent softening eps, code length; kernel support 2 eps.
    pub eps: Vec<f64>,
    /// Time-step rung.
    pub rung: Vec<Rung>,
    /// Work of the last force calculation (interactions), the ORB weight.
    pub work: Vec<f64>,
    /// Gas fields, present once any gas particle is.
    pub gas: Option<GasFields>,
}

/// Errors of the particle store.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum ParticleError {
    /// A field holds NaN or an infinity.
    #[error("particle {index} (id {id}): {field} is not finite ({value})")]
    NonFinite {
        /// Position in the store.
        index: usize,
        /// The particle's id.
        id: u64,
        /// The field's name.
        field: &'static str,
        /// The offending value.
        value: f64,
    },
    /// Mass is zero or negative.
    #[error("particle {index} (id {id}): mass must be positive, got {value}")]
    NonPositiveMass {
        /// Position in the store.
        index: usize,
        /// The particle's id.
        id: u64,
        /// The offending value.
        value: f64,
    },
    /// A field that must not be negative is.
    #[error("particle {index} (id {id}): {field} must not be negative, got {value}")]
    Negative {
        /// Position in the store.
        index: usize,
        /// The particle's id.
        id: u64,
        /// The field's name.
        field: &'static str,
        /// The offending value.
        value: f64,
    },
    /// Two particles share an id.
    #[error("particles {first} and {second} share id {id}")]
    DuplicateId {
        /// The shared id.
        id: u64,
        /// Position of the first particle with it.
        first: usize,
        /// Position of the second.
        second: usize,
    },
    /// Arrays of different lengths were given for one set of particles.
    #[error("{field} has {found} entries, expected {expected}")]
    LengthMismatch {
        /// The field's name.
        field: &'static str,
        /// The length of the first array.
        expected: usize,
        /// The length of this one.
        found: usize,
    },
}

impl Particles {
    /// An empty store.
    pub fn new() -> Particles {
        Particles::default()
    }

    /// Dark-matter particles from plain arrays (ids 0..n, rung 0); checked.
    pub fn from_arrays(
        pos: &[[f64; 3]],
        vel: &[[f64; 3]],
        mass: &[f64],
        eps: &[f64],
    ) -> Result<Particles, ParticleError> {
        let n = pos.len();
        for (field, len) in [("vel", vel.len()), ("mass", mass.len()), ("eps", eps.len())] {
            if len != n {
                return Err(ParticleError::LengthMismatch {
                    field,
                    expected: n,
                    found: len,
                });
            }
        }
        let mut p = Particles::with_capacity(n);
        for i in 0..n {
            p.push(Kind::Dark, i as u64, pos[i], vel[i], mass[i], eps[i]);
        }
        p.validate()?;
        Ok(p)
    }

    /// An empty store with room for `n` particles.
    pub fn with_capacity(n: usize) -> Particles {
        Particles {
            kind: Vec::with_capacity(n),
            id: Vec::with_capacity(n),
            pos: Vec::with_capacity(n),
            vel: Vec::with_capacity(n),
            acc: Vec::with_capacity(n),
            pot: Vec::with_capacity(n),
            mass: Vec::with_capacity(n),
            eps: Vec::with_capacity(n),
            rung: Vec::with_capacity(n),
            work: Vec::with_capacity(n),
            gas: None,
        }
    }

    /// The number of particles.
    pub fn len(&self) -> usize {
        self.pos.len()
    }

    /// Whether the store is empty.
    pub fn is_empty(&self) -> bool {
        self.pos.is_empty()
    }

    /// The number of particles of `kind`.
    pub fn count(&self, kind: Kind) -> usize {
        self.kind.iter().filter(|&&k| k == kind).count()
    }

    /// Append a particle (acceleration, potential zero; rung 0; work 1).
    /// Gas fields are created, zero, when the first gas particle arrives.
    pub fn push(&mut self, kind: Kind, id: u64, pos: [f64; 3], vel: [f64; 3], mass: f64, eps: f64) {
        self.kind.push(kind);
        self.id.push(id);
        self.pos.push(pos);
        self.vel.push(vel);
        self.acc.push([0.0; 3]);
        self.pot.push(0.0);
        self.mass.push(mass);
        self.eps.push(eps);
        self.rung.push(Rung(0));
        self.work.push(1.0);
        if kind == Kind::Gas && self.gas.is_none() {
            self.gas = Some(GasFields::with_len(self.len() - 1));
        }
        if let Some(g) = self.gas.as_mut() {
            g.u.push(0.0);
            g.rho.push(0.0);
            g.h.push(0.0);
            g.pressure.push(0.0);
            g.sound_speed.push(0.0);
            g.du_dt.push(0.0);
            g.du_dt_work.push(0.0);
            g.metals.push(0.0);
            g.dmetals_dt.push(0.0);
            g.ions.push([0.0; 5]);
            g.vel_pred.push([0.0; 3]);
            g.u_pred.push(0.0);
            g.dt.push(f64::INFINITY);
        }
    }

    /// Check the store: finite values, positive masses, non-negative
    /// softening (and, for gas, non-negative u, h and metals), unique ids.
    pub fn validate(&self) -> Result<(), ParticleError> {
        let n = self.len();
        for (field, len) in [
            ("kind", self.kind.len()),
            ("id", self.id.len()),
            ("vel", self.vel.len()),
            ("acc", self.acc.len()),
            ("pot", self.pot.len()),
            ("mass", self.mass.len()),
            ("eps", self.eps.len()),
            ("rung", self.rung.len()),
            ("work", self.work.len()),
        ] {
            if len != n {
                return Err(ParticleError::LengthMismatch {
                    field,
                    expected: n,
                    found: len,
                });
            }
        }
        let finite = |index: usize, field: &'static str, value: f64| {
            if value.is_finite() {
                Ok(())
            } else {
                Err(ParticleError::NonFinite {
                    index,
                    id: self.id[index],
                    field,
                    value,
                })
            }
        };
        let non_negative = |index: usize, field: &'static str, value: f64| {
            if value >= 0.0 {
                Ok(())
            } else {
                Err(ParticleError::Negative {
                    index,
                    id: self.id[index],
                    field,
                    value,
                })
            }
        };
        const POS: [&str; 3] = ["position x", "position y", "position z"];
        const VEL: [&str; 3] = ["velocity x", "velocity y", "velocity z"];
        for i in 0..n {
            for d in 0..3 {
                finite(i, POS[d], self.pos[i][d])?;
                finite(i, VEL[d], self.vel[i][d])?;
            }
            finite(i, "mass", self.mass[i])?;
            if self.mass[i] <= 0.0 {
                return Err(ParticleError::NonPositiveMass {
                    index: i,
                    id: self.id[i],
                    value: self.mass[i],
                });
            }
            finite(i, "softening", self.eps[i])?;
            finite(i, "potential", self.pot[i])?;
            for d in 0..3 {
                finite(i, "acceleration", self.acc[i][d])?;
            }
            non_negative(i, "softening", self.eps[i])?;
        }
        if let Some(g) = &self.gas {
            for (field, len) in [
                ("internal energy", g.u.len()),
                ("density", g.rho.len()),
                ("smoothing length", g.h.len()),
                ("pressure", g.pressure.len()),
                ("sound speed", g.sound_speed.len()),
                ("du/dt", g.du_dt.len()),
                ("du/dt of the work", g.du_dt_work.len()),
                ("metallicity", g.metals.len()),
                ("dZ/dt", g.dmetals_dt.len()),
                ("ionisation fractions", g.ions.len()),
                ("predicted velocity", g.vel_pred.len()),
                ("predicted internal energy", g.u_pred.len()),
                ("gas time step", g.dt.len()),
            ] {
                if len != n {
                    return Err(ParticleError::LengthMismatch {
                        field,
                        expected: n,
                        found: len,
                    });
                }
            }
            for i in 0..n {
                finite(i, "internal energy", g.u[i])?;
                non_negative(i, "internal energy", g.u[i])?;
                finite(i, "smoothing length", g.h[i])?;
                non_negative(i, "smoothing length", g.h[i])?;
                finite(i, "metallicity", g.metals[i])?;
                non_negative(i, "metallicity", g.metals[i])?;
                finite(i, "dZ/dt", g.dmetals_dt[i])?;
                finite(i, "du/dt of the work", g.du_dt_work[i])?;
                for x in g.ions[i] {
                    finite(i, "ionisation fraction", x)?;
                    non_negative(i, "ionisation fraction", x)?;
                }
                finite(i, "density", g.rho[i])?;
            }
        }
        // Sort indices by id rather than hashing: deterministic, and the
        // error names the first duplicate in id order.
        let mut order: Vec<usize> = (0..n).collect();
        order.sort_unstable_by_key(|&i| (self.id[i], i));
        for w in order.windows(2) {
            if self.id[w[0]] == self.id[w[1]] {
                return Err(ParticleError::DuplicateId {
                    id: self.id[w[0]],
                    first: w[0],
                    second: w[1],
                });
            }
        }
        Ok(())
    }

    /// Reorder every array so that new position `k` holds old particle
    /// `order[k]`. `order` must be a permutation of `0..len()`.
    pub fn permute(&mut self, order: &[usize]) {
        assert_eq!(
            order.len(),
            self.len(),
            "permute: order has the wrong length"
        );
        fn apply<T: Clone>(v: &mut Vec<T>, order: &[usize]) {
            let new: Vec<T> = order.iter().map(|&i| v[i].clone()).collect();
            *v = new;
        }
        apply(&mut self.kind, order);
        apply(&mut self.id, order);
        apply(&mut self.pos, order);
        apply(&mut self.vel, order);
        apply(&mut self.acc, order);
        apply(&mut self.pot, order);
        apply(&mut self.mass, order);
        apply(&mut self.eps, order);
        apply(&mut self.rung, order);
        apply(&mut self.work, order);
        if let Some(g) = self.gas.as_mut() {
            apply(&mut g.u, order);
            apply(&mut g.rho, order);
            apply(&mut g.h, order);
            apply(&mut g.pressure, order);
            apply(&mut g.sound_speed, order);
            apply(&mut g.du_dt, order);
            apply(&mut g.du_dt_work, order);
            apply(&mut g.metals, order);
            apply(&mut g.dmetals_dt, order);
            apply(&mut g.ions, order);
            apply(&mut g.vel_pred, order);
            apply(&mut g.u_pred, order);
            apply(&mut g.dt, order);
        }
    }

    /// Particle `i` as a flat record (for moving it between ranks).
    pub fn record(&self, i: usize) -> ParticleRecord {
        ParticleRecord::from_store(self, i)
    }

    /// Append a particle from a flat record.
    pub fn push_record(&mut self, r: &ParticleRecord) {
        r.push_into(self);
    }

    /// All particles as flat records, in store order.
    pub fn to_records(&self) -> Vec<ParticleRecord> {
        (0..self.len()).map(|i| self.record(i)).collect()
    }

    /// A store built from flat records, in their order.
    pub fn from_records(records: &[ParticleRecord]) -> Particles {
        let mut p = Particles::with_capacity(records.len());
        for r in records {
            p.push_record(r);
        }
        p
    }

    /// Total mass.
    pub fn total_mass(&self) -> f64 {
        self.mass.iter().sum()
    }
}
