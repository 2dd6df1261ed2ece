//! The kick-drift-kick leapfrog on power-of-two rungs.
//!
//! For one rung the step is `K(dt/2) D(dt) F K(dt/2)`: a half kick of the
//! momenta with the acceleration at the start, a drift of the positions,
//! the force calculation at the end, and a second half kick. It is
//! symplectic and time-reversible for a fixed step (Quinn, Katz, Stadel &
//! Lake 1997, sec. 3). On several rungs it is applied recursively as
//! GASOLINE's `msrTopStepKDK` does (the same paper, sec. 5): at the start
//! of a level-`r` interval of length `dt_max / 2^r`,
//!
//! 1. the particles on rungs `>= r` choose new rungs (floor `r`: see
//!    [`crate::rungs`]);
//! 2. the particles on rung exactly `r` get their opening half kick;
//! 3. if some particle is on a deeper rung, two level-`r + 1` intervals
//!    follow; otherwise every particle drifts over the interval and the
//!    particles whose step ends there (rung `>= kick_rung`, where
//!    `kick_rung` is the shallowest rung ending at that time) get forces;
//! 4. the particles on rung `r` get their closing half kick.
//!
//! Every particle thus receives kicks with its own step and is drifted
//! with everyone; only particles whose step ends get new forces. The
//! recursion is expressed against the [`Kdk`] trait, so it never sees the
//! tree (REBOUND's split of integrator and force).
//!
//! [`kick`] and [`drift`] are the per-particle updates in canonical form:
//! `p += acc * K`, `x += p * D`, with the kick factor `K = int dt / a` and
//! drift factor `D = int dt / a^2` of [`crate::cosmology::Frame`] (both
//! `dt` in physical runs, where `p` is the velocity).

use crate::error::IntegrateError;
use crate::rungs::ticks_of_rung;

/// What the hierarchical KDK recursion asks of a system. Times are integer
/// ticks from the start of the base step ([`crate::rungs::TICKS_PER_STEP`]
/// per base step).
pub trait Kdk {
    /// Give the particles on rungs `>= floor` new rungs from their
    /// criteria (clamped to `>= floor`), at tick `tick`; return the deepest
    /// rung any particle is on now (over all ranks).
    fn adjust_rungs(&mut self, floor: u8, tick: u64) -> Result<u8, IntegrateError>;
    /// Kick the particles on rung exactly `rung` from tick `t1` to `t2`.
    fn kick(&mut self, rung: u8, t1: u64, t2: u64) -> Result<(), IntegrateError>;
    /// Drift every particle from tick `t1` to `t2`.
    fn drift(&mut self, t1: u64, t2: u64) -> Result<(), IntegrateError>;
    /// New forces, at tick `tick`, for the particles on rungs `>= min_rung`.
    fn forces(&mut self, min_rung: u8, tick: u64) -> Result<(), IntegrateError>;
}

/// One base step of the hierarchical KDK leapfrog (ticks `0` to
/// `TICKS_PER_STEP`). The particles must hold forces at tick 0.
pub fn base_step<S: Kdk>(sys: &mut S) -> Result<(), IntegrateError> {
    level(sys, 0, 0, 0)
}

fn level<S: Kdk>(sys: &mut S, r: u8, kick_rung: u8, start: u64) -> Result<(), IntegrateError> {
    let len = ticks_of_rung(r);
    let mid = start + len / 2;
    let end = start + len;
    let deepest = sys.adjust_rungs(r, start)?;
    sys.kick(r, start, mid)?;
    if deepest > r {
        level(sys, r + 1, r + 1, start)?;
        level(sys, r + 1, kick_rung, mid)?;
    } else {
        sys.drift(start, end)?;
        sys.forces(kick_rung, end)?;
    }
    sys.kick(r, mid, end)
}

/// `p[i] += acc[i] * kick_factor` for the particles in `mask` (all when
/// `None`). `p` is the canonical momentum per unit mass (the velocity in
/// physical runs), `acc` the tree's acceleration.
pub fn kick(p: &mut [[f64; 3]], acc: &[[f64; 3]], mask: Option<&[bool]>, kick_factor: f64) {
    for i in 0..p.len() {
        if mask.is_none_or(|m| m[i]) {
            for k in 0..3 {
                p[i][k] += acc[i][k] * kick_factor;
            }
        }
    }
}

/// `x[i] += p[i] * drift_factor` for every particle, then, in a periodic box
/// of sides `period`, the wrap into `[-period/2, period/2)` on each axis.
pub fn drift(x: &mut [[f64; 3]], p: &[[f64; 3]], drift_factor: f64, period: Option<[f64; 3]>) {
    for i in 0..x.len() {
        for k in 0..3 {
            x[i][k] += p[i][k] * drift_factor;
        }
        if let Some(l) = period {
            for k in 0..3 {
                x[i][k] = wrap(x[i][k], l[k]);
            }
        }
    }
}

/// `x` wrapped into `[-l/2, l/2)`.
pub fn wrap(x: f64, l: f64) -> f64 {
    let half = 0.5 * l;
    if (-half..half).contains(&x) {
        return x;
    }
    let mut y = x - l * ((x + half) / l).floor();
    // Round-off can land exactly on the upper face, or just outside.
    if y >= half {
        y -= l;
    }
    if y < -half {
        y += l;
    }
    y
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rungs::{TICKS_PER_STEP, rung_for_dt};

    /// Independent 1-d harmonic oscillators (omega_i) with fixed rungs: the
    /// recursion must give each exactly the single-rung leapfrog with its
    /// own step, whatever the other particles do.
    struct Oscillators {
        x: Vec<f64>,
        v: Vec<f64>,
        a: Vec<f64>,
        w2: Vec<f64>,
        rung: Vec<u8>,
        want: Vec<u8>,
        dt: f64,
        evals: Vec<u64>,
        log: Vec<String>,
    }

    impl Kdk for Oscillators {
        fn adjust_rungs(&mut self, floor: u8, tick: u64) -> Result<u8, IntegrateError> {
            for i in 0..self.x.len() {
                if self.rung[i] >= floor {
                    self.rung[i] = self.want[i].max(floor);
                }
            }
            self.log.push(format!("adjust {floor} @{tick}"));
            Ok(*self.rung.iter().max().unwrap())
        }
        fn kick(&mut self, rung: u8, t1: u64, t2: u64) -> Result<(), IntegrateError> {
            let h = (t2 - t1) as f64 / TICKS_PER_STEP as f64 * self.dt;
            for i in 0..self.x.len() {
                if self.rung[i] == rung {
                    self.v[i] += self.a[i] * h;
                }
            }
            Ok(())
        }
        fn drift(&mut self, t1: u64, t2: u64) -> Result<(), IntegrateError> {
            let h = (t2 - t1) as f64 / TICKS_PER_STEP as f64 * self.dt;
            for i in 0..self.x.len() {
                self.x[i] += self.v[i] * h;
            }
            Ok(())
        }
        fn forces(&mut self, min_rung: u8, _tick: u64) -> Result<(), IntegrateError> {
            for i in 0..self.x.len() {
                if self.rung[i] >= min_rung {
                    self.a[i] = -self.w2[i] * self.x[i];
                    self.evals[i] += 1;
                }
            }
            Ok(())
        }
    }

    fn single_rung_leapfrog(x0: f64, w2: f64, h: f64, n: usize) -> (f64, f64) {
        let (mut x, mut v) = (x0, 0.0);
        let mut a = -w2 * x;
        for _ in 0..n {
            v += 0.5 * h * a;
            x += h * v;
            a = -w2 * x;
            v += 0.5 * h * a;
        }
        (x, v)
    }

    #[test]
    fn each_rung_gets_its_own_leapfrog() {
        let want = vec![0u8, 1, 3, 3, 2];
        let n = want.len();
        let mut s = Oscillators {
            x: vec![1.0; n],
            v: vec![0.0; n],
            a: vec![0.0; n],
            w2: vec![1.0, 2.0, 30.0, 40.0, 5.0],
            rung: vec![0; n],
            want: want.clone(),
            dt: 0.1,
            evals: vec![0; n],
            log: vec![],
        };
        for i in 0..n {
            s.a[i] = -s.w2[i] * s.x[i];
        }
        let steps = 7;
        for _ in 0..steps {
            base_step(&mut s).unwrap();
        }
        for i in 0..n {
            let sub = 1usize << want[i];
            let (x, v) = single_rung_leapfrog(1.0, s.w2[i], 0.1 / sub as f64, steps * sub);
            // The same operations in the same order: equal to round-off of
            // the step size products (1e-14).
            assert!(
                (s.x[i] - x).abs() < 1e-14 && (s.v[i] - v).abs() < 1e-14,
                "particle {i}"
            );
            assert_eq!(s.evals[i], (steps * sub) as u64, "force evaluations of {i}");
        }
        // One base step with max rung 3 visits 1 + 2 + 4 + 8 levels.
        assert_eq!(s.log.len(), steps * 15);
    }

    #[test]
    fn rungs_rise_only_at_synchronised_times() {
        // A particle that wants rung 0 while sitting on rung 2 may leave
        // only at the start of a base step; in between its floor holds it.
        struct Probe {
            rung: u8,
            seen: Vec<(u8, u64, u8)>,
        }
        impl Kdk for Probe {
            fn adjust_rungs(&mut self, floor: u8, tick: u64) -> Result<u8, IntegrateError> {
                if self.rung >= floor {
                    // Criterion: always rung 0 after the first adjust; the
                    // deep partner keeps the hierarchy at depth 2.
                    self.rung = rung_for_dt(Some(1.0), 1.0, floor, 8);
                }
                self.seen.push((floor, tick, self.rung));
                Ok(2)
            }
            fn kick(&mut self, _: u8, _: u64, _: u64) -> Result<(), IntegrateError> {
                Ok(())
            }
            fn drift(&mut self, _: u64, _: u64) -> Result<(), IntegrateError> {
                Ok(())
            }
            fn forces(&mut self, _: u8, _: u64) -> Result<(), IntegrateError> {
                Ok(())
            }
        }
        let mut p = Probe {
            rung: 2,
            seen: vec![],
        };
        base_step(&mut p).unwrap();
        // At tick 0 the level-0 adjust moves it straight to rung 0.
        assert_eq!(p.seen[0], (0, 0, 0));
        let mut q = Probe {
            rung: 2,
            seen: vec![],
        };
        // Start the level-2 interval at a tick that is not a rung-1 boundary
        // by hand: floor 2, so the particle cannot rise.
        level(&mut q, 2, 2, 3 * ticks_of_rung(2)).unwrap();
        assert_eq!(q.rung, 2);
    }

    #[test]
    fn wrap_into_the_box() {
        assert_eq!(wrap(0.25, 1.0), 0.25);
        assert_eq!(wrap(0.5, 1.0), -0.5);
        assert_eq!(wrap(-0.5, 1.0), -0.5);
        assert!((wrap(1.75, 1.0) + 0.25).abs() < 1e-15);
        assert!((wrap(-2.75, 1.0) - 0.25).abs() < 1e-15);
        let y = wrap(-1e-17, 1.0);
        assert!((-0.5..0.5).contains(&y));
    }
}
