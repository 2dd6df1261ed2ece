//! Tables as CSV files that pandas and numpy read: one comment line
//! starting with `#` (what the table is and its units), then a header line
//! of column names, then one row per entry, values in Rust's shortest
//! round-trip form (`f64` read back bit for bit).
//!
//! ```text
//! pandas: pd.read_csv(path, comment="#")
//! numpy:  np.genfromtxt(path, delimiter=",", names=True, skip_header=1)
//! ```
//!
//! Files are written under a temporary name and renamed.

use crate::error::AnalysisError;
use crate::fof::Halo;
use crate::power::PowerSpectrum;
use std::fmt::Write as _;
use std::path::Path;

/// The halo catalogue: `id,n,mass,x,y,z,vx,vy,vz`, one halo per row in id
/// order; `units` (e.g. "mass in code units, positions in Mpc/h") goes
/// into the comment line.
#[must_use]
pub fn halos_csv(halos: &[Halo], units: &str) -> String {
    let mut s = format!("# benzine friends-of-friends halos; {units}\nid,n,mass,x,y,z,vx,vy,vz\n");
    for h in halos {
        let _ = writeln!(
            s,
            "{},{},{:?},{:?},{:?},{:?},{:?},{:?},{:?}",
            h.id, h.n, h.mass, h.com[0], h.com[1], h.com[2], h.vel[0], h.vel[1], h.vel[2]
        );
    }
    s
}

/// The power spectrum: `k,P,n_modes,shot_noise`, one bin per row; the
/// shot noise (the same on every row) is not subtracted from `P`.
#[must_use]
pub fn power_csv(ps: &PowerSpectrum, units: &str) -> String {
    let mut s = format!(
        "# benzine matter power spectrum, CIC on {}^3{}, window deconvolved, shot noise not \
         subtracted; box {:?}; {units}\nk,P,n_modes,shot_noise\n",
        ps.n_grid,
        if ps.interlaced { " interlaced" } else { "" },
        ps.box_size
    );
    for i in 0..ps.k.len() {
        let _ = writeln!(
            s,
            "{:?},{:?},{},{:?}",
            ps.k[i], ps.p[i], ps.n_modes[i], ps.shot_noise
        );
    }
    s
}

/// Write `text` to `path` atomically.
pub fn write_text(path: &Path, text: &str) -> Result<(), AnalysisError> {
    Ok(benzine_io::write_file_atomically(path, text.as_bytes())?)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rows_read_back_bit_for_bit() {
        let h = Halo {
            id: 0,
            n: 3,
            mass: 0.1 + 0.2,
            com: [1.0 / 3.0, 2.0, 1e-300],
            vel: [-0.5, 0.0, 7.25],
            first: 4,
        };
        let s = halos_csv(&[h], "code units");
        let lines: Vec<&str> = s.lines().collect();
        assert!(lines[0].starts_with('#'));
        assert_eq!(lines[1], "id,n,mass,x,y,z,vx,vy,vz");
        let v: Vec<f64> = lines[2].split(',').map(|x| x.parse().unwrap()).collect();
        assert_eq!(
            v,
            vec![0.0, 3.0, 0.1 + 0.2, 1.0 / 3.0, 2.0, 1e-300, -0.5, 0.0, 7.25]
        );
    }
}
