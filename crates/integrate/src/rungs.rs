//! Power-of-two time-step rungs (Quinn, Katz, Stadel & Lake 1997; as in
//! PKDGRAV and GASOLINE).
//!
//! A particle on rung `r` steps with `dt_max / 2^r`, `0 <= r <= max_rung`.
//! A base step of length `dt_max` is divided into `2^max_rung` ticks of the
//! finest rung; rung `r`'s steps start at the ticks that are multiples of
//! `2^(max_rung - r)`.
//!
//! # Invariants
//!
//! - The rung of a particle is the smallest `r` with `dt_max / 2^r <= dt`
//!   for its criterion step `dt`, clamped to `[floor, max_rung]`
//!   ([`rung_for_dt`]).
//! - A rung may change only at the start of the particle's step, and it may
//!   move to a larger step (a smaller rung) only where that larger step
//!   starts too: when rung `r`'s steps start at some time but rung `r - 1`'s
//!   do not, the floor is `r` ([`crate::leapfrog`] applies this by
//!   adjusting, at the start of each level-`r` interval, only particles on
//!   rungs `>= r`, with floor `r`).
//!
//! Time itself is kept as an integer tick within the base step
//! ([`TICKS_PER_STEP`] ticks, whatever `max_rung`), so substep times are
//! exact and do not accumulate round-off.

use benzine_particles::Rung;

/// The deepest rung the integer tick clock supports.
pub const MAX_RUNG_LIMIT: u8 = 30;

/// Ticks in one base step: `2^MAX_RUNG_LIMIT`. A rung-`r` step is
/// `TICKS_PER_STEP >> r` ticks.
pub const TICKS_PER_STEP: u64 = 1 << MAX_RUNG_LIMIT;

/// The ticks of one step on rung `r`.
pub fn ticks_of_rung(r: u8) -> u64 {
    TICKS_PER_STEP >> r
}

/// The rung for criterion step `dt` (code time; `None`: no limit) given
/// the base step `dt_max`: the smallest `r` with `dt_max / 2^r <= dt`,
/// clamped to `[floor, max_rung]`.
pub fn rung_for_dt(dt: Option<f64>, dt_max: f64, floor: u8, max_rung: u8) -> u8 {
    let mut r = floor.min(max_rung);
    let Some(dt) = dt else {
        return r;
    };
    // Halving is exact in binary floating point, so the comparison sees the
    // true rung step (a NaN criterion compares false and takes the deepest).
    let mut step = dt_max / f64::from(1u32 << r.min(31));
    if dt.is_nan() {
        return max_rung;
    }
    while r < max_rung && step > dt {
        r += 1;
        step *= 0.5;
    }
    r
}

/// `mask[i]` = whether particle `i`'s rung is `>= r`.
pub fn at_or_above(rungs: &[Rung], r: u8) -> Vec<bool> {
    rungs.iter().map(|x| x.0 >= r).collect()
}

/// `mask[i]` = whether particle `i`'s rung is exactly `r`.
pub fn exactly(rungs: &[Rung], r: u8) -> Vec<bool> {
    rungs.iter().map(|x| x.0 == r).collect()
}

/// Particles per rung, `0..=max_rung` (rungs beyond are counted at `max_rung`).
pub fn counts(rungs: &[Rung], max_rung: u8) -> Vec<u64> {
    let mut c = vec![0u64; usize::from(max_rung) + 1];
    for r in rungs {
        c[usize::from(r.0.min(max_rung))] += 1;
    }
    c
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rung_is_the_first_step_not_above_the_criterion() {
        // dt_max 1: rung steps 1, 0.5, 0.25, 0.125, ...
        assert_eq!(rung_for_dt(Some(1.0), 1.0, 0, 8), 0);
        assert_eq!(rung_for_dt(Some(0.99), 1.0, 0, 8), 1);
        assert_eq!(rung_for_dt(Some(0.5), 1.0, 0, 8), 1);
        assert_eq!(rung_for_dt(Some(0.3), 1.0, 0, 8), 2);
        assert_eq!(rung_for_dt(Some(0.125), 1.0, 0, 8), 3);
        assert_eq!(rung_for_dt(Some(1e-9), 1.0, 0, 8), 8);
        assert_eq!(rung_for_dt(Some(10.0), 1.0, 0, 8), 0);
        // The floor (synchronisation) wins over a larger allowed step.
        assert_eq!(rung_for_dt(Some(10.0), 1.0, 3, 8), 3);
        assert_eq!(rung_for_dt(None, 1.0, 2, 8), 2);
        assert_eq!(rung_for_dt(Some(f64::NAN), 1.0, 0, 5), 5);
        for r in 0..=8u8 {
            let dt = 1.0 / f64::from(1u32 << r);
            assert_eq!(rung_for_dt(Some(dt), 1.0, 0, 8), r);
            assert_eq!(ticks_of_rung(r) << r, TICKS_PER_STEP);
        }
    }

    #[test]
    fn masks_and_counts() {
        let rungs = [Rung(0), Rung(2), Rung(1), Rung(2)];
        assert_eq!(at_or_above(&rungs, 1), vec![false, true, true, true]);
        assert_eq!(exactly(&rungs, 2), vec![false, true, false, true]);
        assert_eq!(counts(&rungs, 3), vec![1, 1, 2, 0]);
    }
}
