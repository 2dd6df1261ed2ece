//! A flat, `Pod` copy of one particle with every field, used to move
//! particles between ranks (all-to-all-v) and in checkpoints.

use crate::{Kind, Particles, Rung};
use bytemuck::{Pod, Zeroable};

/// Every field of one particle, flat and `Pod`. Gas fields are zero for
/// non-gas particles.
#[derive(Clone, Copy, Debug, PartialEq, Pod, Zeroable)]
#[repr(C)]
pub struct ParticleRecord {
    /// Position.
    pub pos: [f64; 3],
    /// Velocity.
    pub vel: [f64; 3],
    /// Acceleration.
    pub acc: [f64; 3],
    /// Predicted velocity (gas).
    pub vel_pred: [f64; 3],
    /// Potential.
    pub pot: f64,
    /// Mass.
    pub mass: f64,
    /// Softening.
    pub eps: f64,
    /// ORB work weight.
    pub work: f64,
    /// Internal energy (gas).
    pub u: f64,
    /// Density (gas).
    pub rho: f64,
    /// Smoothing length (gas).
    pub h: f64,
    /// Pressure (gas).
    pub pressure: f64,
    /// Sound speed (gas).
    pub sound_speed: f64,
    /// du/dt (gas).
    pub du_dt: f64,
    /// The work's part of du/dt (gas).
    pub du_dt_work: f64,
    /// Metallicity (gas).
    pub metals: f64,
    /// dZ/dt from metal diffusion (gas).
    pub dmetals_dt: f64,
    /// Predicted internal energy (gas).
    pub u_pred: f64,
    /// Gas time step of the last force calculation (gas; infinite for none).
    pub dt_gas: f64,
    /// Non-equilibrium ionisation fractions (gas; zero: not set).
    pub ions: [f64; 5],
    /// Id.
    pub id: u64,
    /// Kind code (see [`Kind::from_code`]).
    pub kind: u8,
    /// Rung.
    pub rung: u8,
    /// Padding to a multiple of 8 bytes.
    pub pad: [u8; 6],
}

impl ParticleRecord {
    pub(crate) fn from_store(p: &Particles, i: usize) -> ParticleRecord {
        let mut r = ParticleRecord {
            pos: p.pos[i],
            vel: p.vel[i],
            acc: p.acc[i],
            pot: p.pot[i],
            mass: p.mass[i],
            eps: p.eps[i],
            work: p.work[i],
            id: p.id[i],
            kind: p.kind[i] as u8,
            rung: p.rung[i].0,
            ..ParticleRecord::zeroed()
        };
        if let Some(g) = &p.gas {
            r.vel_pred = g.vel_pred[i];
            r.u = g.u[i];
            r.rho = g.rho[i];
            r.h = g.h[i];
            r.pressure = g.pressure[i];
            r.sound_speed = g.sound_speed[i];
            r.du_dt = g.du_dt[i];
            r.du_dt_work = g.du_dt_work[i];
            r.metals = g.metals[i];
            r.dmetals_dt = g.dmetals_dt[i];
            r.u_pred = g.u_pred[i];
            r.dt_gas = g.dt[i];
            r.ions = g.ions[i];
        }
        r
    }

    pub(crate) fn push_into(&self, p: &mut Particles) {
        let kind = Kind::from_code(self.kind).unwrap_or_default();
        p.push(kind, self.id, self.pos, self.vel, self.mass, self.eps);
        let i = p.len() - 1;
        p.acc[i] = self.acc;
        p.pot[i] = self.pot;
        p.work[i] = self.work;
        p.rung[i] = Rung(self.rung);
        if let Some(g) = p.gas.as_mut() {
            g.vel_pred[i] = self.vel_pred;
            g.u[i] = self.u;
            g.rho[i] = self.rho;
            g.h[i] = self.h;
            g.pressure[i] = self.pressure;
            g.sound_speed[i] = self.sound_speed;
            g.du_dt[i] = self.du_dt;
            g.du_dt_work[i] = self.du_dt_work;
            g.metals[i] = self.metals;
            g.dmetals_dt[i] = self.dmetals_dt;
            g.u_pred[i] = self.u_pred;
            // A non-gas particle's gas step is infinite, as `push` makes
            // it, also when its record came from a store without gas
            // (whose records hold zero there).
            g.dt[i] = if kind == Kind::Gas {
                self.dt_gas
            } else {
                f64::INFINITY
            };
            g.ions[i] = self.ions;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A record round trip gives what `push` gives, whether or not the
    /// record's store had gas.
    #[test]
    fn round_trip_keeps_the_gas_step_of_non_gas_particles_infinite() {
        let mut dm = Particles::default();
        dm.push(Kind::Dark, 1, [0.0; 3], [0.0; 3], 1.0, 0.1);
        let mut mixed = Particles::default();
        mixed.push(Kind::Gas, 2, [1.0; 3], [0.0; 3], 1.0, 0.1);
        mixed.gas.as_mut().unwrap().dt[0] = 0.25;
        mixed.push_record(&dm.record(0));
        mixed.push(Kind::Dark, 3, [2.0; 3], [0.0; 3], 1.0, 0.1);
        let again = Particles::from_records(&mixed.to_records());
        let g = again.gas.as_ref().unwrap();
        assert_eq!(g.dt, vec![0.25, f64::INFINITY, f64::INFINITY]);
        assert_eq!(again, mixed);
    }
}
