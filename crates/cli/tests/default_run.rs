//! The default run (`benzine demo cosmo`, what `benzine` without arguments
//! runs) at reduced size: 2 x 8^3 dark matter and gas from z = 49 to 9 in a
//! few base steps. The outputs exist and are sane: the snapshot reads back
//! with both kinds at the final a, the halo catalogue and P(k) tables
//! parse with positive finite power, the PNG has the signature and the size
//! of two panels, the log has a line per step and the summary's numbers
//! are finite. Also `benzine run` of a parameter file with `[analysis]`
//! writes the same three files beside each snapshot.

// Only `scratch` of the shared helpers is used here.
#[allow(dead_code)]
mod common;

use benzine_io::tipsy::{TipsyReadOptions, read_tipsy};
use benzine_particles::Kind;
use std::path::Path;
use std::process::Command;

fn benzine(args: &[&str], dir: &Path) -> String {
    let out = Command::new(env!("CARGO_BIN_EXE_benzine"))
        .args(args)
        .current_dir(dir)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "benzine {args:?}: {}\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// The rows of a CSV written by benzine-analysis: a `# ` comment line, the
/// header `header`, then numbers.
fn csv_rows(path: &Path, header: &str) -> Vec<Vec<f64>> {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let lines: Vec<&str> = text.lines().collect();
    assert!(lines[0].starts_with("# "), "{}", path.display());
    assert!(
        lines[0].contains("Mpc/h"),
        "{}: {}",
        path.display(),
        lines[0]
    );
    assert_eq!(lines[1], header, "{}", path.display());
    lines[2..]
        .iter()
        .map(|l| l.split(',').map(|x| x.parse().unwrap()).collect())
        .collect()
}

/// The PNG's signature and size.
fn png_size(path: &Path) -> (u32, u32) {
    let bytes = std::fs::read(path).unwrap();
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "{}", path.display());
    let info = png::Decoder::new(std::io::Cursor::new(bytes))
        .read_info()
        .unwrap();
    (info.info().width, info.info().height)
}

/// The analysis files beside `snapshot`: halos parse, P(k) positive and
/// finite, the image `2 pixels x pixels` (gas and dark matter panels).
fn check_analysis(snapshot: &Path, pk_bins: usize, pixels: u32) {
    let with = |ext: &str| {
        let mut s = snapshot.as_os_str().to_owned();
        s.push(ext);
        std::path::PathBuf::from(s)
    };
    let halos = csv_rows(&with(".halos.csv"), "id,n,mass,x,y,z,vx,vy,vz");
    for h in &halos {
        assert!(h.len() == 9 && h.iter().all(|x| x.is_finite()) && h[1] >= 20.0 && h[2] > 0.0);
    }
    let pk = csv_rows(&with(".pk.csv"), "k,P,n_modes,shot_noise");
    assert_eq!(pk.len(), pk_bins, "{}", snapshot.display());
    for row in &pk {
        assert!(
            row[0] > 0.0 && row[1].is_finite() && row[1] > 0.0 && row[2] >= 6.0 && row[3] > 0.0,
            "{row:?}"
        );
    }
    assert_eq!(png_size(&with(".png")), (2 * pixels, pixels));
}

#[test]
fn the_default_run_at_reduced_size_writes_sane_outputs() {
    let dir = common::scratch("default-run", "small");
    let stdout = benzine(
        &[
            "demo",
            "cosmo",
            "--n-grid",
            "8",
            "--z-final",
            "9",
            "--steps",
            "4",
            "--outputs",
            "2",
            "--out",
            "out",
        ],
        &dir,
    );
    let out = dir.join("out");
    // Snapshots at steps 2 and 4, each analysed.
    for step in [2, 4] {
        let snap = out.join(format!("cosmo.{step:06}"));
        let s = read_tipsy(&snap, &TipsyReadOptions::default()).unwrap();
        let p = &s.particles;
        assert_eq!(p.len(), 2 * 512);
        assert_eq!(p.kind.iter().filter(|&&k| k == Kind::Gas).count(), 512);
        assert!(p.pos.iter().flatten().all(|x| x.is_finite()));
        if step == 4 {
            // The header time is a at z = 9: the base step is (t(a_final)
            // - t_start) / n_steps, and a(t) is inverted numerically
            // (measured 0.10000000000000003; bound 1e-9, far above the
            // rounding of both and far below a step's change of a, 0.016).
            assert!((s.time - 0.1).abs() < 1e-9, "a = {}", s.time);
        }
        // 64^3 is the default P(k) grid: bins 1..=32; 512-pixel panels.
        check_analysis(&snap, 32, 512);
    }
    // The log: a line for the start and each of the 4 steps.
    let log = std::fs::read_to_string(out.join("cosmo.log")).unwrap();
    assert_eq!(
        log.lines().filter(|l| !l.starts_with('#')).count(),
        5,
        "{log}"
    );
    assert!(out.join("cosmo.ic").exists() && out.join("cosmo.toml").exists());
    // The summary's numbers are there and finite.
    let line = |key: &str| {
        stdout
            .lines()
            .find(|l| l.contains(key))
            .unwrap_or_else(|| panic!("no {key:?} in\n{stdout}"))
            .to_string()
    };
    let numbers = |l: &str| -> Vec<f64> {
        l.split(|c: char| !(c.is_ascii_digit() || "+-.e".contains(c)))
            .filter_map(|w| w.parse().ok())
            .collect()
    };
    let energy = numbers(&line("Layzer-Irvine"));
    assert!(
        !energy.is_empty() && energy.iter().all(|x| x.is_finite()),
        "{stdout}"
    );
    let growth = numbers(&line("P(k) growth"));
    assert!(
        growth.len() >= 4 && growth.iter().all(|x| x.is_finite()),
        "{stdout}"
    );
    line("halos (friends-of-friends");

    // `benzine run` of the written parameter file with the analysis on
    // (cosmo.toml has it): the same three files beside its snapshot.
    let toml = std::fs::read_to_string(out.join("cosmo.toml")).unwrap();
    let toml = toml
        .replace("output = \"cosmo\"", "output = \"again\"")
        .replace("pk_grid = 64", "pk_grid = 16")
        .replace("image_pixels = 512", "image_pixels = 32")
        .replace("n_steps = 4", "n_steps = 1")
        .replace("output_interval = 2", "output_interval = 1");
    std::fs::write(out.join("again.toml"), toml).unwrap();
    benzine(&["run", "out/again.toml"], &dir);
    check_analysis(&out.join("again.000001"), 8, 32);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_default_run_rejects_bad_options_naming_them() {
    let dir = common::scratch("default-run", "bad");
    for (args, want) in [
        (&["--n-grid", "7"][..], "--n-grid"),
        (&["--z-final", "60"][..], "--z-final"),
        (&["--outputs", "0"][..], "--outputs"),
        (&["--eta", "0"][..], "--eta"),
        (&["--eta", "NaN"][..], "--eta"),
    ] {
        let out = Command::new(env!("CARGO_BIN_EXE_benzine"))
            .args(["demo", "cosmo", "--out", "x"])
            .args(args)
            .current_dir(&dir)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(
            !out.status.success() && err.contains(want),
            "{args:?}: {err}"
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// From a run's log (`cosmo.log`): `(Eth, E_w, W)` of its last line (the
/// thermal energy, the total with the gas's heat as the work of its
/// forces, and the potential energy), and `E_w` of its first.
fn last_log_energies(out: &Path) -> ((f64, f64, f64), f64) {
    let log = std::fs::read_to_string(out.join("cosmo.log")).unwrap();
    let field = |l: &str, key: &str| -> f64 {
        let mut w = l.split_whitespace();
        w.find(|&x| x == key)
            .unwrap_or_else(|| panic!("no {key} in {l}"));
        w.next().unwrap().parse().unwrap()
    };
    let steps: Vec<&str> = log.lines().filter(|l| l.starts_with("step")).collect();
    let (first, last) = (steps[0], steps[steps.len() - 1]);
    (
        (field(last, "Eth"), field(last, "Ew"), field(last, "W")),
        field(first, "Ew"),
    )
}

/// The default run's time-step accuracy (`--eta 0.2`, twice GASOLINE's
/// 0.1, GADGET-4's default in this form) against four times finer steps,
/// at 2 x 16^3 to z = 0: the power spectrum, the largest halo, the gas's
/// heat and the energy check. Measured 2026-12-24 (docs/analysis.md,
/// "The default run's time steps"): |dP/P| at most 0.50 % for k < 1 h/Mpc
/// and 0.93 % for 1 to 2 h/Mpc (eta 0.1: 0.15 % and 0.43 %); the largest
/// halo 90 against 88 particles; Eth +2.8 % (eta 0.1: +2.6 %); the energy
/// check with the work 1.43e-3 of |W| at 0.2, 1.8e-5 at 0.05. Bounds:
/// twice those, and eta 0.05's check under 1e-4, so that the reference is
/// converged. Ignored: about 2.5 minutes on 2 cores.
#[test]
#[ignore]
fn the_default_runs_time_steps_agree_with_four_times_finer_ones() {
    let dir = common::scratch("default-run", "eta");
    let run = |eta: &str, out: &str| {
        let args = [
            "demo", "cosmo", "--n-grid", "16", "--eta", eta, "--out", out,
        ];
        benzine(&args, &dir);
        dir.join(out)
    };
    let (coarse, fine) = (run("0.2", "coarse"), run("0.05", "fine"));
    let last = "cosmo.000128";
    let pk = |d: &Path| csv_rows(&d.join(format!("{last}.pk.csv")), "k,P,n_modes,shot_noise");
    for (c, f) in pk(&coarse).iter().zip(&pk(&fine)) {
        assert_eq!(c[0], f[0]);
        let dev = (c[1] / f[1] - 1.0).abs();
        let bound = if c[0] < 1.0 { 0.01 } else { 0.02 };
        if c[0] < 2.0 {
            assert!(dev < bound, "k {}: P {} against {}", c[0], c[1], f[1]);
        }
    }
    let largest = |d: &Path| {
        csv_rows(
            &d.join(format!("{last}.halos.csv")),
            "id,n,mass,x,y,z,vx,vy,vz",
        )[0][1]
    };
    let (nc, nf) = (largest(&coarse), largest(&fine));
    assert!(
        (nc / nf - 1.0).abs() < 0.05,
        "largest halo {nc} against {nf}"
    );
    let ((eth_c, ew_c, w_c), ew0_c) = last_log_energies(&coarse);
    let ((eth_f, ew_f, w_f), ew0_f) = last_log_energies(&fine);
    assert!(
        (eth_c / eth_f - 1.0).abs() < 0.056,
        "Eth {eth_c} against {eth_f}"
    );
    let (check_c, check_f) = ((ew_c - ew0_c) / w_c.abs(), (ew_f - ew0_f) / w_f.abs());
    assert!(check_f.abs() < 1e-4, "eta 0.05: {check_f}");
    assert!(check_c.abs() < 2.9e-3, "eta 0.2: {check_c}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// Issue 13: "a dark-matter box of 32^3 run to z = 0: large-scale P(k)
/// grows as D(a)^2 within 5 percent". The box is 256 Mpc/h, so that its
/// largest modes (k = 0.025-0.08 h/Mpc, Delta^2 < 0.03 at z = 0) are still
/// linear; in the default run's 64 Mpc/h box the fundamental is mildly
/// non-linear at z = 0 (Delta^2 = 0.4): measured 0.81 x D(a)^2 there, of
/// the sign and order of the one-loop damping by the small scales'
/// displacements (about -11 %; docs/analysis.md, "The default run"). The
/// summary compares the same modes at the start and the end, so cosmic
/// variance cancels. Ignored: about 4 minutes on 2 cores.
#[test]
#[ignore]
fn large_scale_power_grows_as_the_linear_growth_factor_squared() {
    let dir = common::scratch("default-run", "growth");
    let stdout = benzine(
        &[
            "demo",
            "cosmo",
            "--dark-only",
            // The step accuracy these figures were measured at (GASOLINE's;
            // the default run's own is 0.2).
            "--eta",
            "0.1",
            "--n-grid",
            "32",
            "--box",
            "256",
            "--steps",
            "64",
            "--outputs",
            "1",
            "--out",
            "out",
        ],
        &dir,
    );
    let ratios: Vec<f64> = stdout
        .lines()
        .filter(|l| l.contains("P(k) growth at k"))
        .map(|l| {
            let r = l.split("P_end / P_start = ").nth(1).expect("ratio");
            r.split(' ').next().unwrap().parse().unwrap()
        })
        .collect();
    assert_eq!(ratios.len(), 3, "{stdout}");
    // Measured 0.977, 0.980 and 0.996 x D(a)^2 at k = 0.031, 0.055 and
    // 0.077 h/Mpc (18, 62 and 98 modes; theta 0.7 alone, 2026-12-23); the
    // one-loop damping by small-scale displacements, (61/105) k^2
    // sigma_d^2 with sigma_d ~ 6 Mpc/h, predicts -2 % at the fundamental.
    // Bound: 3.5 % (1.5x the largest measured shortfall); the is 5 %.
    for r in &ratios {
        assert!(
            (r - 1.0).abs() < 0.035,
            "P_end / P_start / D^2 = {r}\n{stdout}"
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// The friends-of-friends halo masses (Msun/h) in the last snapshot of a
/// dark-matter run in `out/` of `n_grid^3` particles in a box of `box_mpc_h`
/// Mpc/h: particle counts times the particle mass `Omega_m rho_crit
/// (L / n)^3` (`rho_crit` = 2.775e11 h^2 Msun / Mpc^3), with Warren et
/// al.'s (2006) correction `1 - n^-0.6` when `warren`.
fn halo_masses(out: &Path, n_grid: usize, box_mpc_h: f64, warren: bool) -> Vec<f64> {
    use benzine_analysis::mass_function::warren_factor;
    let mut halos: Vec<_> = std::fs::read_dir(out)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.to_string_lossy().ends_with(".halos.csv"))
        .collect();
    halos.sort();
    let last = halos.last().expect("a halo catalogue");
    // rho_crit,0 = 3 H0^2 / (8 pi G) = 2.77536627e11 h^2 Msun / Mpc^3;
    // Omega_m = 0.31, the IC default.
    let m_p = 0.31 * 2.775_366_27e11 * (box_mpc_h / n_grid as f64).powi(3);
    csv_rows(last, "id,n,mass,x,y,z,vx,vy,vz")
        .iter()
        .map(|h| {
            let n = h[1] as usize;
            n as f64 * m_p * if warren { warren_factor(n) } else { 1.0 }
        })
        .collect()
}

/// The issue's "a dark-matter box of 32^3 run to z = 0: the FoF mass
/// function against Tinker et al. (2008) or Sheth & Tormen (1999), stated
/// with its scatter": 32^3 in 100 Mpc/h (the box where a 32^3 run has the
/// most halos of >= 20 particles while its fundamental mode stays nearly
/// linear), seeds `BENZINE_MF_SEEDS` (comma-separated, default `1`),
/// pooled (or the runs in `BENZINE_MF_RUN_DIRS`, not run again), against
/// colossus's Sheth & Tormen (FoF) mass function for the
/// same cosmology and linear spectrum, masses with Warren et al.'s
/// correction; bins of a factor 2 in mass from 20 particles. Ignored:
/// about 540 CPU-s per seed (docs/analysis.md, "The mass function").
#[test]
#[ignore]
fn the_fof_mass_function_matches_sheth_tormen() {
    let seeds: Vec<String> = std::env::var("BENZINE_MF_SEEDS")
        .unwrap_or_else(|_| "1".into())
        .split(',')
        .map(|s| s.trim().to_string())
        .collect();
    let (n_grid, box_mpc_h) = (32usize, 100.0);
    let dir = common::scratch("default-run", "mass-function");
    let (mut corrected, mut raw) = (Vec::new(), Vec::new());
    // BENZINE_MF_RUN_DIRS: output folders of runs already made with the
    // options below (comma-separated), analysed instead of running.
    if let Ok(dirs) = std::env::var("BENZINE_MF_RUN_DIRS") {
        let dirs: Vec<&str> = dirs.split(',').map(str::trim).collect();
        for d in &dirs {
            corrected.extend(halo_masses(Path::new(d), n_grid, box_mpc_h, true));
            raw.extend(halo_masses(Path::new(d), n_grid, box_mpc_h, false));
        }
        check_mass_function(&corrected, &raw, dirs.len(), n_grid, box_mpc_h);
        return;
    }
    for seed in &seeds {
        let out = format!("out-{seed}");
        let stdout = benzine(
            &[
                "demo",
                "cosmo",
                "--dark-only",
                // As measured (docs/analysis.md, "The mass function").
                "--eta",
                "0.1",
                "--n-grid",
                "32",
                "--box",
                "100",
                "--seed",
                seed,
                "--out",
                &out,
            ],
            &dir,
        );
        eprintln!("{stdout}");
        // The particle mass used here and the code's agree (same units,
        // same Omega_m): the summary's largest halo in Msun/h over its
        // particle count, printed to 4 digits (bound 1e-3).
        let largest = stdout
            .lines()
            .find_map(|l| l.split("; largest ").nth(1))
            .expect("the summary's largest halo");
        let words: Vec<&str> = largest.split(' ').collect();
        let (n, m): (f64, f64) = (words[0].parse().unwrap(), words[2].parse().unwrap());
        let m_p = 0.31 * 2.775_366_27e11 * (box_mpc_h / n_grid as f64).powi(3);
        assert!((m / (n * m_p) - 1.0).abs() < 1e-3, "{largest}");
        corrected.extend(halo_masses(&dir.join(&out), n_grid, box_mpc_h, true));
        raw.extend(halo_masses(&dir.join(&out), n_grid, box_mpc_h, false));
    }
    check_mass_function(&corrected, &raw, seeds.len(), n_grid, box_mpc_h);
}

/// The comparison of [`the_fof_mass_function_matches_sheth_tormen`] for
/// `runs` boxes' halo masses (Warren-corrected and not).
fn check_mass_function(corrected: &[f64], raw: &[f64], runs: usize, n_grid: usize, box_mpc_h: f64) {
    use benzine_analysis::mass_function::{ReferenceMassFunction, compare, warren_factor};
    let volume = runs as f64 * box_mpc_h.powi(3);
    let m_p = 0.31 * 2.775_366_27e11 * (box_mpc_h / n_grid as f64).powi(3);
    // Edges at 20, 40, 80, 160 particles and open above, in corrected
    // mass (the correction rises with n, so every halo of >= 20 particles
    // falls in; uncorrected masses with uncorrected edges).
    let edges = |w: bool| -> Vec<f64> {
        [20usize, 40, 80, 160]
            .iter()
            .map(|&n| n as f64 * m_p * if w { warren_factor(n) } else { 1.0 })
            .chain([f64::INFINITY])
            .collect()
    };
    let st = ReferenceMassFunction::z0("sheth99").unwrap();
    let c = compare(corrected, volume, &edges(true), &st).unwrap();
    let u = compare(raw, volume, &edges(false), &st).unwrap();
    for (name, c) in [("Warren-corrected", &c), ("uncorrected", &u)] {
        eprintln!(
            "{name}, {runs} run(s): chi^2 = {:.2} for {} bins",
            c.chi2, c.dof
        );
        for b in &c.bins {
            eprintln!(
                "  M in [{:.3e}, {:.3e}): {} halos, expected {:.1}, ratio {:.3} +- {:.3}",
                b.m_lo,
                b.m_hi,
                b.observed,
                b.expected,
                b.ratio(),
                b.ratio_sigma()
            );
        }
    }
    assert_eq!(c.outside, 0);
    // Measured (release build, 2026-12-24), seed 1: 93 halos; ratios to
    // Sheth & Tormen 0.97 +- 0.14, 1.40 +- 0.22, 0.84 +- 0.37, 2.49 +-
    // 0.64 from 20 particles up, chi^2 = 8.9 for 4 bins (p = 0.06;
    // uncorrected 17.9); seed 2: 83 halos, chi^2 6.4; both pooled 14.6
    // (p = 0.006: the excess above 1e14 Msun/h is in both seeds,
    // docs/analysis.md). Bound: the 99.9th percentile of chi^2 with 4
    // degrees of freedom, 18.47 (scipy's chi2.ppf), Poisson errors only.
    assert_eq!(c.dof, 4);
    assert!(c.chi2 < 18.47, "chi^2 = {} for 4 bins", c.chi2);
}
