//! Per-step log records of a run and the loggers that print them.
//!
//! [`LogRecord`] is data: the driver returns one per base step (and one for
//! the initial state), whatever is printed. A [`Logger`] prints them on rank
//! 0: [`PlainLogger`] one line per record (for files, pipes and CI),
//! [`ProgressLogger`] an indicatif progress bar for a terminal;
//! [`auto_logger`] picks one by whether stdout is a terminal.
//!
//! # Energies
//!
//! Physical runs: `kinetic = 1/2 sum m v^2`, `potential = 1/2 sum m phi`,
//! `thermal = sum m u`, `total = kinetic + potential + thermal`.
//!
//! Comoving runs, as GASOLINE's `msrCalcEandL` defines them, from the
//! Hamiltonian `H = T_c / a^2 + U_c / a` with `T_c = 1/2 sum m p^2`
//! (canonical momenta) and `U_c = 1/2 sum m phi` (comoving potential):
//! `d(T_c + a U_c)/dt = (da/dt) U_c`, so with the Layzer–Irvine integral
//! `cosmic = int U_c da` (trapezoidal, one panel per base step)
//! `total = T_c + a U_c + a^2 E_th - cosmic` is conserved. The fields hold
//! `kinetic = T_c`, `potential = a U_c`, `thermal = a^2 E_th`.
//!
//! With gas a second total, `total_from_work`, puts in place of the
//! thermal energy the start's plus the work the pressure and viscous pair
//! forces did through the peculiar velocities (`a^2 sum m du_work/dt`
//! over each kick of `u`, `benzine_sph::SphResult::du_dt_work`): exactly
//! the energy those forces take from `T_c`. The first total also counts
//! the heat that does not come from the kinetic energy, which the
//! Hamiltonian above leaves out: the Hubble flow's share of the viscous
//! heating (`Pi_ij / 2 H r^2` of the pair velocity), the difference
//! between GASOLINE's kernel-sum Hubble cooling and the `-3 (gamma - 1) H
//! u` that the factor `a^2` absorbs, and radiative cooling. Thermal
//! diffusion moves heat between particles and sums to zero. So the second
//! total is conserved up to the time integration's error alone
//! (docs/analysis.md, "The Layzer-Irvine check with gas").
//!
//! Momentum `sum m p` and angular momentum `sum m x cross p` use the
//! stored velocities (canonical momenta in comoving runs) about the origin.

use std::io::{IsTerminal, Write};
use std::time::Duration;

/// Wall-clock time of each phase of a step, seconds (the maximum over ranks).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct PhaseTimes {
    /// Kicks.
    pub kick: f64,
    /// Drifts.
    pub drift: f64,
    /// Domain decomposition.
    pub domain: f64,
    /// Tree build and gravity walk.
    pub gravity: f64,
    /// SPH hooks.
    pub hydro: f64,
    /// Rung assignment.
    pub timestep: f64,
    /// Snapshots, checkpoints and the energy sums.
    pub output: f64,
    /// The whole step.
    pub total: f64,
}

impl PhaseTimes {
    /// The phases as (name, seconds).
    pub fn named(&self) -> [(&'static str, f64); 8] {
        [
            ("kick", self.kick),
            ("drift", self.drift),
            ("domain", self.domain),
            ("gravity", self.gravity),
            ("hydro", self.hydro),
            ("timestep", self.timestep),
            ("output", self.output),
            ("total", self.total),
        ]
    }
}

/// The state of the run after one base step (or at the start).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct LogRecord {
    /// Base steps completed.
    pub step: u64,
    /// Time, code units (cosmic time since the big bang in comoving runs).
    pub time: f64,
    /// Expansion factor (1 in physical runs).
    pub a: f64,
    /// Redshift `1/a - 1` in comoving runs, `None` otherwise.
    pub redshift: Option<f64>,
    /// Particles on each rung `0..=max_rung` at the end of the step.
    pub rung_counts: Vec<u64>,
    /// Particle force evaluations during the step (active particles summed
    /// over force calculations).
    pub force_evaluations: u64,
    /// Force calculations (substeps) during the step.
    pub force_calculations: u64,
    /// Remote reads of the step's force calculations, summed over ranks
    /// (zero on one rank): requests, hits, lines fetched, bytes moved.
    /// Communication statistics, not physics: they depend on how rayon
    /// schedules buckets (each worker keeps its own memo of remote cells).
    pub cache: benzine_mdl::CacheStats,
    /// Kinetic energy, code units (see the module docs for comoving runs).
    pub kinetic: f64,
    /// Potential energy.
    pub potential: f64,
    /// Thermal energy.
    pub thermal: f64,
    /// The Layzer–Irvine integral `int U_c da` (0 in physical runs).
    pub cosmic: f64,
    /// The conserved total.
    pub total: f64,
    /// The thermal energy (as `thermal`) that the gas would have if only
    /// the pressure and viscous forces heated it through the peculiar
    /// velocities: the start's plus their work since (see the module
    /// docs); 0 without gas.
    pub thermal_from_work: f64,
    /// The conserved total with `thermal_from_work` in place of `thermal`.
    pub total_from_work: f64,
    /// Total momentum, code units.
    pub momentum: [f64; 3],
    /// Total angular momentum about the origin, code units.
    pub angular_momentum: [f64; 3],
    /// Wall-clock times of the phases of the step.
    pub wall: PhaseTimes,
}

impl LogRecord {
    /// One line of text: step, time, a or z, energies, momenta, rungs, wall.
    pub fn line(&self) -> String {
        let mut s = format!("step {:6} t {:.6e}", self.step, self.time);
        if let Some(z) = self.redshift {
            s += &format!(" a {:.6} z {:.4}", self.a, z);
        }
        s += &format!(
            " E {:.9e} K {:.6e} W {:.6e} Eth {:.3e}",
            self.total, self.kinetic, self.potential, self.thermal
        );
        if self.redshift.is_some() {
            s += &format!(" Ecosmo {:.6e}", self.cosmic);
        }
        if self.thermal != 0.0 || self.thermal_from_work != 0.0 {
            s += &format!(" Ew {:.9e}", self.total_from_work);
        }
        let p = self.momentum;
        let l = self.angular_momentum;
        s += &format!(
            " P [{:.3e} {:.3e} {:.3e}] L [{:.3e} {:.3e} {:.3e}]",
            p[0], p[1], p[2], l[0], l[1], l[2]
        );
        let deepest = self.rung_counts.iter().rposition(|&c| c > 0).unwrap_or(0);
        let rungs: Vec<String> = self
            .rung_counts
            .iter()
            .take(deepest + 1)
            .map(u64::to_string)
            .collect();
        s += &format!(
            " rungs [{}] evals {} wall {:.3}s (gravity {:.3}s domain {:.3}s)",
            rungs.join(" "),
            self.force_evaluations,
            self.wall.total,
            self.wall.gravity,
            self.wall.domain
        );
        if self.cache.requests > 0 {
            s += &format!(
                " cache {} reads, hit rate {:.4}, {:.3} MB",
                self.cache.requests,
                self.cache.hit_rate(),
                self.cache.bytes as f64 / 1e6
            );
        }
        s
    }
}

/// Something that prints log records (called on rank 0 only).
pub trait Logger {
    /// Show one record.
    fn log(&mut self, record: &LogRecord);
    /// Show a message (a snapshot written, the run interrupted, ...).
    fn message(&mut self, text: &str);
    /// The run has ended.
    fn finish(&mut self) {}
}

/// Prints nothing.
#[derive(Clone, Copy, Debug, Default)]
pub struct NullLogger;

impl Logger for NullLogger {
    fn log(&mut self, _: &LogRecord) {}
    fn message(&mut self, _: &str) {}
}

/// One plain line per record, to any writer (stdout by default).
pub struct PlainLogger<W: Write> {
    out: W,
}

impl<W: Write> PlainLogger<W> {
    /// A logger writing to `out`.
    pub fn new(out: W) -> PlainLogger<W> {
        PlainLogger { out }
    }

    /// The writer back.
    pub fn into_inner(self) -> W {
        self.out
    }
}

impl<W: Write> Logger for PlainLogger<W> {
    fn log(&mut self, record: &LogRecord) {
        // A log line that cannot be written (closed pipe) must not stop the
        // run; the records are returned as data anyway.
        let _ = writeln!(self.out, "{}", record.line());
    }
    fn message(&mut self, text: &str) {
        let _ = writeln!(self.out, "# {text}");
    }
    fn finish(&mut self) {
        let _ = self.out.flush();
    }
}

/// An indicatif progress bar over the base steps, with the latest energy
/// error and rung depth in its message.
pub struct ProgressLogger {
    bar: indicatif::ProgressBar,
    e0: Option<f64>,
}

impl ProgressLogger {
    /// A bar for a run of `n_steps` base steps.
    pub fn new(n_steps: u64) -> ProgressLogger {
        let bar = indicatif::ProgressBar::new(n_steps);
        if let Ok(style) = indicatif::ProgressStyle::with_template(
            "{elapsed_precise} [{bar:30}] step {pos}/{len} ({eta} left) {msg}",
        ) {
            bar.set_style(style.progress_chars("=> "));
        }
        bar.enable_steady_tick(Duration::from_millis(250));
        ProgressLogger { bar, e0: None }
    }
}

impl Logger for ProgressLogger {
    fn log(&mut self, r: &LogRecord) {
        let e0 = *self.e0.get_or_insert(r.total);
        let de = if e0 != 0.0 {
            (r.total - e0) / e0.abs()
        } else {
            r.total - e0
        };
        let deepest = r.rung_counts.iter().rposition(|&c| c > 0).unwrap_or(0);
        let z = r.redshift.map(|z| format!("z {z:.3} ")).unwrap_or_default();
        self.bar.set_position(r.step);
        self.bar
            .set_message(format!("{z}dE/E {de:+.2e} max rung {deepest}"));
    }
    fn message(&mut self, text: &str) {
        self.bar.println(text);
    }
    fn finish(&mut self) {
        self.bar.finish();
    }
}

/// A [`ProgressLogger`] when stdout is a terminal, else a [`PlainLogger`]
/// on stdout.
pub fn auto_logger(n_steps: u64) -> Box<dyn Logger> {
    if std::io::stdout().is_terminal() {
        Box::new(ProgressLogger::new(n_steps))
    } else {
        Box::new(PlainLogger::new(std::io::stdout()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn plain_lines_carry_the_record() {
        let r = LogRecord {
            step: 3,
            time: 0.5,
            a: 0.5,
            redshift: Some(1.0),
            rung_counts: vec![10, 2, 0, 0],
            total: -0.25,
            ..LogRecord::default()
        };
        let mut l = PlainLogger::new(Vec::new());
        l.log(&r);
        l.message("snapshot x written");
        let text = String::from_utf8(l.into_inner()).unwrap();
        assert!(text.contains("step      3") && text.contains("z 1.0000"));
        assert!(text.contains("rungs [10 2]") && text.contains("E -2.5"));
        assert!(text.contains("# snapshot x written"));
        // The progress bar takes the same records (hidden when stderr is
        // not a terminal, as under the test harness).
        let mut bar = ProgressLogger::new(5);
        bar.log(&r);
        bar.log(&LogRecord {
            step: 4,
            total: -0.2,
            ..r.clone()
        });
        assert_eq!(bar.bar.position(), 4);
        bar.message("done");
        bar.finish();
    }
}
