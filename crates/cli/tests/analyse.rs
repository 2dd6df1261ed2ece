//! `benzine analyse` end to end: on a Tipsy file of dark-matter clumps and
//! uniform gas it writes a halo catalogue equal to the library's groups, a
//! power spectrum table and a PNG with a gas and a dark-matter panel; bad
//! options end with an error naming the option.

use benzine_analysis::fof::{FofOptions, fof};
use benzine_io::tipsy::{TipsyReadOptions, read_tipsy, write_tipsy};
use benzine_particles::{Kind, Particles};
use rand::{Rng, SeedableRng};
use std::process::Command;

/// A fresh, empty scratch folder for test `name`.
fn scratch(name: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("benzine-analyse-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn snapshot(dir: &std::path::Path) -> std::path::PathBuf {
    let mut rng = rand_pcg::Pcg64::seed_from_u64(9);
    let mut p = Particles::new();
    let mut id = 0;
    // Five clumps of dark matter (one across the face x = 0) and a
    // uniform background, in the box [-0.5, 0.5)^3 as GASOLINE keeps it.
    for c in 0..5 {
        let centre = [-0.5 + 0.2 * c as f64, 0.1 * c as f64 - 0.2, 0.0];
        for _ in 0..(40 + 20 * c) {
            let mut x = [0.0; 3];
            for k in 0..3 {
                x[k] = centre[k] + 0.01 * rng.random_range(-1.0..1.0);
            }
            p.push(Kind::Dark, id, x, [0.1 * c as f64, 0.0, 0.0], 1.0, 0.001);
            id += 1;
        }
    }
    for _ in 0..2000 {
        let x = [
            rng.random_range(-0.5..0.5),
            rng.random_range(-0.5..0.5),
            rng.random_range(-0.5..0.5),
        ];
        p.push(Kind::Dark, id, x, [0.0; 3], 1.0, 0.001);
        id += 1;
    }
    for _ in 0..1000 {
        let x = [
            rng.random_range(-0.5..0.5),
            rng.random_range(-0.5..0.5),
            rng.random_range(-0.5..0.5),
        ];
        p.push(Kind::Gas, id, x, [0.0; 3], 0.2, 0.001);
        id += 1;
    }
    let file = dir.join("box.std");
    write_tipsy(&file, 1.0, &p, &Default::default()).unwrap();
    file
}

#[test]
fn analyse_writes_halos_power_and_an_image() {
    let dir = scratch("outputs");
    let file = snapshot(&dir);
    let out = dir.join("out");
    let run = Command::new(env!("CARGO_BIN_EXE_benzine"))
        .arg("analyse")
        .arg(&file)
        .arg("-o")
        .arg(&out)
        .args([
            "--box",
            "1",
            "--min-members",
            "20",
            "--pk-grid",
            "16",
            "--image-pixels",
            "32",
        ])
        .output()
        .unwrap();
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let halos = std::fs::read_to_string(out.join("box.std.halos.csv")).unwrap();
    let lines: Vec<&str> = halos.lines().collect();
    assert!(
        lines[0].starts_with("# ") && lines[0].contains("code length"),
        "{}",
        lines[0]
    );
    assert_eq!(lines[1], "id,n,mass,x,y,z,vx,vy,vz");
    // The library on the dark matter as the file holds it (Tipsy's f32).
    let p = read_tipsy(&file, &TipsyReadOptions::default())
        .unwrap()
        .particles;
    let dark: Vec<usize> = (0..p.len()).filter(|&i| p.kind[i] == Kind::Dark).collect();
    let pos: Vec<[f64; 3]> = dark.iter().map(|&i| p.pos[i]).collect();
    let r = fof(
        &pos,
        &vec![1.0; pos.len()],
        None,
        &FofOptions {
            periodic: Some(1.0),
            ..FofOptions::default()
        },
    )
    .unwrap();
    assert_eq!(lines.len() - 2, r.halos.len());
    assert!(r.halos.len() >= 5, "{} halos", r.halos.len());
    for (line, h) in lines[2..].iter().zip(&r.halos) {
        let v: Vec<f64> = line.split(',').map(|x| x.parse().unwrap()).collect();
        assert_eq!(v[0] as usize, h.id);
        assert_eq!(v[1] as usize, h.n);
        assert_eq!(&v[3..6], &h.com[..]);
        // Centres wrapped into [0, 1).
        assert!(v[3..6].iter().all(|&x| (0.0..1.0).contains(&x)));
    }
    let pk = std::fs::read_to_string(out.join("box.std.pk.csv")).unwrap();
    let pk: Vec<&str> = pk.lines().collect();
    assert_eq!(pk[1], "k,P,n_modes,shot_noise");
    assert_eq!(pk.len() - 2, 8); // bins 1..=n/2 of a 16^3 grid
    for row in &pk[2..] {
        let v: Vec<f64> = row.split(',').map(|x| x.parse().unwrap()).collect();
        assert!(v[0] > 0.0 && v[1].is_finite() && v[1] > 0.0 && v[2] >= 6.0 && v[3] > 0.0);
    }
    let decoder = png::Decoder::new(std::io::BufReader::new(
        std::fs::File::open(out.join("box.std.png")).unwrap(),
    ));
    let info = decoder.read_info().unwrap();
    // Gas and dark matter side by side.
    assert_eq!((info.info().width, info.info().height), (64, 32));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn analyse_interlaces_the_power_spectrum_unless_told_not_to() {
    use benzine_analysis::power::{power_spectrum, power_spectrum_interlaced};
    let dir = scratch("interlace");
    let file = snapshot(&dir);
    let p = read_tipsy(&file, &TipsyReadOptions::default())
        .unwrap()
        .particles;
    let table = |extra: &[&str]| -> (String, Vec<[f64; 2]>) {
        let out = dir.join(format!("out{}", extra.len()));
        let run = Command::new(env!("CARGO_BIN_EXE_benzine"))
            .arg("analyse")
            .arg(&file)
            .arg("-o")
            .arg(&out)
            .args(["--box", "1", "--pk-grid", "16", "--image-pixels", "0"])
            .args(extra)
            .output()
            .unwrap();
        assert!(
            run.status.success(),
            "{extra:?}: {}",
            String::from_utf8_lossy(&run.stderr)
        );
        let text = std::fs::read_to_string(out.join("box.std.pk.csv")).unwrap();
        let rows = text
            .lines()
            .skip(2)
            .map(|row| {
                let v: Vec<f64> = row.split(',').map(|x| x.parse().unwrap()).collect();
                [v[0], v[1]]
            })
            .collect();
        (text.lines().next().unwrap().to_string(), rows)
    };
    // The library's spectra of the particles as the file holds them; the
    // table's values are the shortest round-trip form, so equal bits.
    let lib = |ps: benzine_analysis::power::PowerSpectrum| -> Vec<[f64; 2]> {
        ps.k.iter().zip(&ps.p).map(|(&k, &q)| [k, q]).collect()
    };
    let inter = lib(power_spectrum_interlaced(&p.pos, &p.mass, 1.0, 16).unwrap());
    let plain = lib(power_spectrum(&p.pos, &p.mass, 1.0, 16).unwrap());
    assert_ne!(inter, plain);
    for (extra, want, word) in [
        (&[][..], &inter, true),
        (&["--interlace"][..], &inter, true),
        (&["--interlace", "true"][..], &inter, true),
        (&["--interlace", "false"][..], &plain, false),
    ] {
        let (head, rows) = table(extra);
        assert_eq!(&rows, want, "{extra:?}");
        assert_eq!(head.contains("interlaced"), word, "{extra:?}: {head}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn analyse_rejects_bad_options_naming_them() {
    let dir = scratch("bad");
    let file = snapshot(&dir);
    for (args, word) in [
        (&["--box", "1", "--fof-b", "0"][..], "fof b"),
        (&["--box", "1", "--pk-grid", "0"][..], "n_grid"),
        (&["--box=-2"][..], "--box"),
        (&[][..], "--box"),
        (&["--box", "1", "--min-members", "0"][..], "min_members"),
    ] {
        let run = Command::new(env!("CARGO_BIN_EXE_benzine"))
            .arg("analyse")
            .arg(&file)
            .arg("-o")
            .arg(dir.join("out"))
            .args(args)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&run.stderr);
        assert!(
            !run.status.success() && err.contains(word),
            "{args:?}: {err}"
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}
