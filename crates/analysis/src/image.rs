//! Projection images: the surface density of particles projected along an
//! axis, on a logarithmic colour scale, as PNG.
//!
//! Each particle's mass is deposited onto the pixels either with the 2D
//! cloud-in-cell kernel ([`project`]: bilinear weights over the four
//! nearest pixel centres) or spread by the column density of the SPH
//! kernel of its smoothing length ([`project_smoothed`]; gas: its SPH
//! `h`, dark matter: [`smoothing_lengths`] from its 32 nearest
//! neighbours), periodic across the box faces when the box is periodic
//! (else mass beyond the edge is lost), and divided by the pixel area:
//! surface density in mass per length squared of the input's units. The image
//! shows `log10` of it from the faintest non-empty pixel (or [`DECADES`]
//! decades below the brightest, if that is brighter) to the brightest
//! (emptier pixels take the darkest colour), through the cubehelix colour
//! map (Green 2011, Bull. Astr. Soc. India 39, 289), computed from its
//! formula here: a helix through the colour cube from black to white
//! whose perceived brightness rises monotonically, so it reads correctly
//! in grey and to colour-blind eyes.
//!
//! Several panels (gas and dark matter) sit side by side in one image,
//! each on its own scale. The file is written under a temporary name and
//! renamed ([`benzine_io::write_file_atomically`]).

use crate::error::{AnalysisError, check_box, check_particles};
use rayon::prelude::*;
use std::path::Path;

/// The most chunks of particles [`project_smoothed`] splats into images of
/// their own in parallel (fewer when their images would take more than
/// [`IMAGE_CHUNK_BYTES`]).
const IMAGE_CHUNKS: usize = 16;

/// The memory [`project_smoothed`]'s per-chunk images may take (256 MB:
/// 16 chunks up to 1448 pixels a side).
const IMAGE_CHUNK_BYTES: usize = 256 << 20;

/// The most decades of surface density the colour scale spans below the
/// brightest pixel.
pub const DECADES: f64 = 4.0;

/// The largest image side accepted, in pixels.
pub const MAX_PIXELS: usize = 8192;

/// A surface-density map of `pixels x pixels` values, row 0 at the top
/// (largest second projected coordinate), column 0 at the left (smallest
/// first projected coordinate).
#[derive(Clone, Debug, PartialEq)]
pub struct Projection {
    /// Side in pixels.
    pub pixels: usize,
    /// Surface density per pixel (mass per length squared), row-major.
    pub sigma: Vec<f64>,
}

/// The two axes that remain when projecting along `axis` (0 = x, 1 = y,
/// 2 = z), in right-handed order.
fn plane_axes(axis: usize) -> (usize, usize) {
    match axis {
        0 => (1, 2),
        1 => (2, 0),
        _ => (0, 1),
    }
}

/// Project particles at `pos` with masses `mass` along `axis` (0, 1, 2)
/// onto `pixels^2` pixels covering `[0, L)^2` of the other two axes, `L =
/// box_size`; `periodic` wraps positions and the kernel across the faces.
/// Errors: bad particles, `axis > 2`, `pixels` 0 or above [`MAX_PIXELS`],
/// a non-positive box.
pub fn project(
    pos: &[[f64; 3]],
    mass: &[f64],
    box_size: f64,
    periodic: bool,
    axis: usize,
    pixels: usize,
) -> Result<Projection, AnalysisError> {
    check_particles(pos, Some(mass), None)?;
    check_box(box_size)?;
    if axis > 2 {
        return Err(AnalysisError::bad(
            "axis",
            axis,
            "the axis is 0 (x), 1 (y) or 2 (z)",
        ));
    }
    if !(1..=MAX_PIXELS).contains(&pixels) {
        return Err(AnalysisError::bad(
            "image pixels",
            pixels,
            "an image side is 1 to 8192 pixels",
        ));
    }
    let (a, b) = plane_axes(axis);
    let np = pixels;
    let scale = np as f64 / box_size;
    let mut sigma = vec![0.0; np * np];
    for (x, &m) in pos.iter().zip(mass) {
        // Pixel centres at (c + 1/2) / scale.
        let mut u = x[a] * scale - 0.5;
        let mut v = x[b] * scale - 0.5;
        if periodic {
            u = u.rem_euclid(np as f64);
            v = v.rem_euclid(np as f64);
        }
        let (fu, fv) = (u.floor(), v.floor());
        let (wu, wv) = (u - fu, v - fv);
        let (iu, iv) = (fu as i64, fv as i64);
        for (du, w_u) in [(0, 1.0 - wu), (1, wu)] {
            for (dv, w_v) in [(0, 1.0 - wv), (1, wv)] {
                if let Some(k) = pixel_index(iu + du, iv + dv, np, periodic) {
                    sigma[k] += m * w_u * w_v;
                }
            }
        }
    }
    let area = (box_size / np as f64).powi(2);
    for s in &mut sigma {
        *s /= area;
    }
    Ok(Projection { pixels, sigma })
}

/// Points of the tabulated column density of the kernel, over `q` in
/// `[0, 2]`.
const COLUMN_POINTS: usize = 1025;

/// The column density of the cubic-spline M4 kernel (support `2h`,
/// normalised in 3-D, as [`benzine_tree`]'s and the SPH's), in units of
/// `1 / h^2`: `F(q) = int W(sqrt(q^2 + s^2)) ds` over the line of sight,
/// `q = R / h`, tabulated on [`COLUMN_POINTS`] points of `[0, 2]` by
/// Simpson's rule on 512 panels on each side of the kernel's kink
/// (`q' = 1`), where the integrand is smooth.
fn column_table() -> &'static [f64] {
    static TABLE: std::sync::OnceLock<Vec<f64>> = std::sync::OnceLock::new();
    TABLE.get_or_init(|| {
        (0..COLUMN_POINTS)
            .map(|i| {
                let q = 2.0 * i as f64 / (COLUMN_POINTS - 1) as f64;
                kernel_column(q, 512)
            })
            .collect()
    })
}

/// The index in an `np` x `np` image (row 0 at the top: `v` grows
/// upwards) of pixel `(cu, cv)`, wrapped in a periodic box; `None` outside
/// an open one.
#[inline]
fn pixel_index(cu: i64, cv: i64, np: usize, periodic: bool) -> Option<usize> {
    let npi = np as i64;
    let (cu, cv) = if periodic {
        (cu.rem_euclid(npi), cv.rem_euclid(npi))
    } else {
        (cu, cv)
    };
    ((0..npi).contains(&cu) && (0..npi).contains(&cv))
        .then(|| (npi - 1 - cv) as usize * np + cu as usize)
}

/// The M4 kernel `W(r, h) h^3` at `x = r / h` (normalised in 3-D).
fn m4(x: f64) -> f64 {
    let w = if x < 1.0 {
        1.0 - 1.5 * x * x + 0.75 * x * x * x
    } else if x < 2.0 {
        0.25 * (2.0 - x).powi(3)
    } else {
        0.0
    };
    w / std::f64::consts::PI
}

/// `int_{-inf}^{inf} m4(sqrt(q^2 + s^2)) ds` by Simpson's rule with
/// `panels` (even) panels on each side of the kink.
fn kernel_column(q: f64, panels: usize) -> f64 {
    let simpson = |a: f64, b: f64| {
        if b <= a {
            return 0.0;
        }
        let h = (b - a) / panels as f64;
        let f = |s: f64| m4((q * q + s * s).sqrt());
        let mut sum = f(a) + f(b);
        for k in 1..panels {
            sum += if k % 2 == 1 { 4.0 } else { 2.0 } * f(a + k as f64 * h);
        }
        sum * h / 3.0
    };
    let kink = if q < 1.0 { (1.0 - q * q).sqrt() } else { 0.0 };
    let end = if q < 2.0 { (4.0 - q * q).sqrt() } else { 0.0 };
    2.0 * (simpson(0.0, kink) + simpson(kink, end))
}

/// The kernel's column density `F(q)` (units of `1 / h^2`), linear
/// between the table's points; 0 beyond `q = 2`.
fn column(q: f64) -> f64 {
    let t = column_table();
    let x = q * (COLUMN_POINTS - 1) as f64 / 2.0;
    if x.is_nan() || x >= (COLUMN_POINTS - 1) as f64 {
        return 0.0;
    }
    let i = x as usize;
    let f = x - i as f64;
    t[i] * (1.0 - f) + t[i + 1] * f
}

/// Like [`project`], with each particle's mass spread over the pixels by
/// the column density of the 3-D cubic-spline kernel of its smoothing
/// length `h` (kernel support `2h`, the length unit of `pos`): each
/// particle's weights at the pixel centres within `2h` are normalised to
/// sum to one, so the image holds exactly the particles' mass (periodic;
/// in an open box the part of the footprint beyond the edge is lost).
/// `h` is raised to at least one pixel (a footprint of about 12 pixel
/// centres, so no particle falls between them) and lowered to at most a
/// quarter of the image side (the footprint then spans half of it).
/// Errors as [`project`]'s, and a length of `h` other than the
/// particles' or an `h` that is negative or not finite, naming the
/// particle.
pub fn project_smoothed(
    pos: &[[f64; 3]],
    mass: &[f64],
    h: &[f64],
    box_size: f64,
    periodic: bool,
    axis: usize,
    pixels: usize,
) -> Result<Projection, AnalysisError> {
    // Validates everything but h (and the image is discarded).
    project(&pos[..0], &mass[..0], box_size, periodic, axis, pixels)?;
    check_particles(pos, Some(mass), None)?;
    if h.len() != pos.len() {
        return Err(AnalysisError::LengthMismatch {
            field: "smoothing length",
            expected: pos.len(),
            found: h.len(),
        });
    }
    if let Some((i, &v)) = h
        .iter()
        .enumerate()
        .find(|(_, v)| !(v.is_finite() && **v >= 0.0))
    {
        return Err(AnalysisError::NonFinite {
            index: i,
            field: "smoothing length (finite, >= 0)",
            value: v,
        });
    }
    let (a, b) = plane_axes(axis);
    let np = pixels;
    let scale = np as f64 / box_size;
    let mut sigma = vec![0.0; np * np];
    // The particles in a fixed number of chunks (set by the image size
    // alone), each splatted in order into its own image in parallel, and
    // the images summed in chunk order: the bits do not depend on the
    // thread count. (Bands of rows, each taking every particle, would
    // keep the serial loop's bits, but a void's particles span the whole
    // image and were splatted by every band: 2.8x the CPU time.)
    let n_chunks = (IMAGE_CHUNK_BYTES / (8 * np * np).max(1)).clamp(1, IMAGE_CHUNKS);
    let chunk_len = pos.len().div_ceil(n_chunks).max(1);
    let splat = |range: std::ops::Range<usize>| {
        let mut img = vec![0.0; np * np];
        let mut weights: Vec<(i64, i64, f64)> = Vec::new();
        for i in range {
            let (x, m, hi) = (&pos[i], mass[i], h[i]);
            // Pixel units: pixel c spans [c, c + 1), its centre at c + 1/2.
            let mut u = x[a] * scale;
            let mut v = x[b] * scale;
            if periodic {
                u = u.rem_euclid(np as f64);
                v = v.rem_euclid(np as f64);
            }
            let hp = (hi * scale).clamp(1.0, np as f64 / 4.0);
            let r = 2.0 * hp;
            weights.clear();
            let mut total = 0.0;
            let (c0, c1) = ((u - r - 0.5).ceil() as i64, (u + r - 0.5).floor() as i64);
            let (r0, r1) = ((v - r - 0.5).ceil() as i64, (v + r - 0.5).floor() as i64);
            for cv in r0..=r1 {
                let dv = cv as f64 + 0.5 - v;
                for cu in c0..=c1 {
                    let du = cu as f64 + 0.5 - u;
                    let w = column((du * du + dv * dv).sqrt() / hp);
                    if w > 0.0 {
                        total += w;
                        weights.push((cu, cv, w));
                    }
                }
            }
            // total > 0: the nearest pixel centre is within 0.71 pixel, q < 0.71.
            for &(cu, cv, w) in &weights {
                if let Some(k) = pixel_index(cu, cv, np, periodic) {
                    img[k] += m * w / total;
                }
            }
        }
        img
    };
    let parts: Vec<Vec<f64>> = (0..n_chunks)
        .into_par_iter()
        .map(|c| splat((c * chunk_len).min(pos.len())..((c + 1) * chunk_len).min(pos.len())))
        .collect();
    sigma.par_iter_mut().enumerate().for_each(|(k, s)| {
        for p in &parts {
            *s += p[k];
        }
    });
    let area = (box_size / np as f64).powi(2);
    for s in &mut sigma {
        *s /= area;
    }
    Ok(Projection { pixels, sigma })
}

/// Neighbours of the smoothing lengths [`smoothing_lengths`] finds for
/// the images of particles without their own (dark matter).
pub const IMAGE_N_SMOOTH: usize = 32;

/// Each particle's smoothing length for [`project_smoothed`]: half the
/// distance to its `n_smooth`-th nearest neighbour, itself counted
/// (GASOLINE's and the SPH's convention, so the kernel's support `2h`
/// reaches that neighbour), minimum-image in the periodic cube of side
/// `box_size`, by the tree's neighbour search
/// ([`benzine_tree::neighbours::neighbours`], one rank, rayon inside).
/// Errors: bad particles or box, fewer than `n_smooth` particles (or
/// fewer within half the box of one of them), naming it.
pub fn smoothing_lengths(
    pos: &[[f64; 3]],
    mass: &[f64],
    box_size: f64,
    n_smooth: usize,
) -> Result<Vec<f64>, AnalysisError> {
    check_particles(pos, Some(mass), None)?;
    check_box(box_size)?;
    let opts = benzine_tree::neighbours::NeighbourOptions {
        n_smooth,
        periodic: Some([box_size; 3]),
        lists: false,
        density: false,
        ..Default::default()
    };
    let wrapped: Vec<[f64; 3]> = pos
        .iter()
        .map(|x| x.map(|v| v.rem_euclid(box_size)))
        .collect();
    Ok(benzine_tree::neighbours::neighbours(&wrapped, mass, &opts)?.h)
}

/// The cubehelix colour of `lambda` in `[0, 1]` (black to white), with
/// Green's (2011) parameters: start colour `s = 0.5`, `r = -1.5`
/// rotations, hue `h = 1`, `gamma = 1`. Eq. (2) of the paper:
/// the grey level `lambda` plus a deviation of amplitude
/// `a = h lambda (1 - lambda) / 2` in the plane perpendicular to the grey
/// diagonal, at the angle `phi = 2 pi (s / 3 + r lambda)`.
#[must_use]
pub fn cubehelix(lambda: f64) -> [u8; 3] {
    let (s, r, h) = (0.5, -1.5, 1.0);
    let l = lambda.clamp(0.0, 1.0);
    let phi = 2.0 * std::f64::consts::PI * (s / 3.0 + r * l);
    let a = h * l * (1.0 - l) / 2.0;
    let (c, sn) = (phi.cos(), phi.sin());
    let rgb = [
        l + a * (-0.14861 * c + 1.78277 * sn),
        l + a * (-0.29227 * c - 0.90649 * sn),
        l + a * (1.97294 * c),
    ];
    rgb.map(|x| (x.clamp(0.0, 1.0) * 255.0).round() as u8)
}

/// The RGB pixels (row-major, 3 bytes each) of `p` on the log scale of
/// the module docs.
fn colour(p: &Projection) -> Vec<u8> {
    let max = p.sigma.iter().copied().fold(0.0, f64::max);
    let min = p
        .sigma
        .iter()
        .copied()
        .filter(|&s| s > 0.0)
        .fold(f64::INFINITY, f64::min);
    let top = if max > 0.0 { max.log10() } else { 0.0 };
    // The faintest non-empty pixel, at most DECADES below the brightest
    // (a smoothed projection spans one or two decades, which would
    // otherwise all fall in the brightest colours).
    let bottom = if min < max {
        min.log10().max(top - DECADES)
    } else {
        top - DECADES
    };
    let span = top - bottom;
    p.sigma
        .iter()
        .flat_map(|&s| {
            let lam = if s > 0.0 {
                (s.log10() - bottom) / span
            } else {
                0.0
            };
            cubehelix(lam)
        })
        .collect()
}

/// Write `panels` side by side (each `pixels x pixels`, all the same
/// size) as an 8-bit RGB PNG at `path`, atomically. Errors: no panels,
/// panels of different sizes, a failed write (naming the file).
pub fn write_png(path: &Path, panels: &[Projection]) -> Result<(), AnalysisError> {
    let Some(first) = panels.first() else {
        return Err(AnalysisError::bad("panels", 0, "an image needs a panel"));
    };
    let np = first.pixels;
    if panels
        .iter()
        .any(|p| p.pixels != np || p.sigma.len() != np * np)
    {
        return Err(AnalysisError::bad(
            "panels",
            panels.len(),
            "every panel must be square and of the same size",
        ));
    }
    let width = np * panels.len();
    let coloured: Vec<Vec<u8>> = panels.iter().map(colour).collect();
    let mut rgb = Vec::with_capacity(width * np * 3);
    for row in 0..np {
        for c in &coloured {
            rgb.extend_from_slice(&c[row * np * 3..(row + 1) * np * 3]);
        }
    }
    let mut bytes = Vec::new();
    {
        let mut enc = png::Encoder::new(&mut bytes, width as u32, np as u32);
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        let fail = |e: png::EncodingError| {
            AnalysisError::Io(benzine_io::IoError::CannotWrite {
                path: path.to_path_buf(),
                reason: format!("PNG encoding: {e}"),
            })
        };
        let mut w = enc.write_header().map_err(fail)?;
        w.write_image_data(&rgb).map_err(fail)?;
        w.finish().map_err(fail)?;
    }
    benzine_io::write_file_atomically(path, &bytes)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    #[test]
    fn cubehelix_runs_from_black_to_white_with_rising_brightness() {
        assert_eq!(cubehelix(0.0), [0, 0, 0]);
        assert_eq!(cubehelix(1.0), [255, 255, 255]);
        // Perceived brightness (Rec. 601 luma) rises along the map: Green's
        // design goal. Steps of 1/64 are several 8-bit levels apart.
        let luma = |c: [u8; 3]| 0.299 * c[0] as f64 + 0.587 * c[1] as f64 + 0.114 * c[2] as f64;
        let mut last = -1.0;
        for i in 0..=64 {
            let y = luma(cubehelix(i as f64 / 64.0));
            assert!(y > last, "step {i}: {y} after {last}");
            last = y;
        }
    }

    #[test]
    fn projection_conserves_mass_and_the_png_decodes() {
        let mut rng = rand_pcg::Pcg64::seed_from_u64(4);
        let n = 5000;
        // A clump in a uniform background, in a box of side 2.
        let pos: Vec<[f64; 3]> = (0..n)
            .map(|i| {
                if i % 2 == 0 {
                    [
                        rng.random::<f64>() * 2.0,
                        rng.random::<f64>() * 2.0,
                        rng.random::<f64>() * 2.0,
                    ]
                } else {
                    [0.5 + 0.1 * rng.random::<f64>(), 1.5, 1.0]
                }
            })
            .collect();
        let mass = vec![0.5; n];
        let a = project(&pos, &mass, 2.0, true, 2, 40).unwrap();
        let b = project(&pos, &mass, 2.0, true, 0, 40).unwrap();
        let pixel_area = (2.0f64 / 40.0).powi(2);
        let total: f64 = a.sigma.iter().sum::<f64>() * pixel_area;
        assert!((total - 0.5 * n as f64).abs() < 1e-9 * total, "{total}");
        // The clump (x 0.5-0.6, y 1.5) projected along z: column 10-12,
        // row 40 - 1 - 29.5 ~ 10; the brightest pixel is there.
        let (imax, _) =
            a.sigma.iter().enumerate().fold(
                (0, 0.0),
                |acc, (i, &s)| if s > acc.1 { (i, s) } else { acc },
            );
        let (row, col) = (imax / 40, imax % 40);
        assert!(
            (9..=11).contains(&row) && (9..=12).contains(&col),
            "{row} {col}"
        );

        let dir = std::env::temp_dir().join(format!("benzine-analysis-png-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let file = dir.join("two.png");
        write_png(&file, &[a, b]).unwrap();
        let decoder =
            png::Decoder::new(std::io::BufReader::new(std::fs::File::open(&file).unwrap()));
        let mut reader = decoder.read_info().unwrap();
        let mut buf = vec![0; reader.output_buffer_size()];
        let info = reader.next_frame(&mut buf).unwrap();
        assert_eq!((info.width, info.height), (80, 40));
        assert_eq!(info.color_type, png::ColorType::Rgb);
        let px = &buf[..info.buffer_size()];
        // Not constant: dark and bright pixels in both panels.
        let lum: Vec<u32> = px
            .chunks(3)
            .map(|c| c.iter().map(|&v| v as u32).sum())
            .collect();
        let (lo, hi) = (lum.iter().min().unwrap(), lum.iter().max().unwrap());
        assert!(*hi > 600 && *lo < 300, "{lo} {hi}");
        // The brightest pixel of the left panel is the clump's.
        assert_eq!(lum[row * 80 + col], 765);
        // No temporary file left behind.
        let names: Vec<_> = std::fs::read_dir(&dir)
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        assert_eq!(names.len(), 1, "{names:?}");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    /// The M4 column density `F(q)` (units of `1/h^2`) by the midpoint
    /// rule on 200,000 points of `s` in `[-2, 2]`, from the kernel's
    /// formula written again here.
    fn column_reference(q: f64) -> f64 {
        let n = 200_000;
        let ds = 4.0 / n as f64;
        (0..n)
            .map(|k| {
                let s = -2.0 + (k as f64 + 0.5) * ds;
                let x = (q * q + s * s).sqrt();
                let w = if x < 1.0 {
                    1.0 - 1.5 * x * x + 0.75 * x * x * x
                } else if x < 2.0 {
                    0.25 * (2.0 - x).powi(3)
                } else {
                    0.0
                };
                w / std::f64::consts::PI * ds
            })
            .sum()
    }

    #[test]
    fn the_kernel_column_integrates_to_one_and_matches_a_direct_sum() {
        // int F(q) 2 pi q dq = 1 (the kernel is normalised in 3-D), by
        // the trapezoid rule on 4000 panels (error ~1e-7) over the table's
        // linear interpolation (step 2e-3: (dq)^2 / 8 F'' ~ 5e-7 F'');
        // measured 8.9e-7, bound 2e-6.
        let n = 4000;
        let dq = 2.0 / n as f64;
        let total: f64 = (0..=n)
            .map(|i| {
                let q = i as f64 * dq;
                let w = if i == 0 || i == n { 0.5 } else { 1.0 };
                w * column(q) * 2.0 * std::f64::consts::PI * q * dq
            })
            .sum();
        assert!((total - 1.0).abs() < 2e-6, "{total}");
        for q in [0.0, 0.3, 0.99, 1.0, 1.37, 1.9] {
            let (got, want) = (column(q), column_reference(q));
            // The table's linear interpolation (step 2e-3: ~1e-7) and the
            // midpoint rule's error (~1e-9).
            assert!(
                (got - want).abs() < 1e-6 * column(0.0),
                "q {q}: {got} {want}"
            );
        }
        assert_eq!(column(2.0), 0.0);
    }

    #[test]
    fn a_single_particles_footprint_is_the_kernels_column_density() {
        // A box of 128 with 128 pixels: one pixel per unit length; the
        // particle at the centre of pixel (40, 60), h = 12 pixels.
        let (m, h) = (3.0, 12.0);
        let pos = [[40.5, 60.5, 7.0]];
        let p = project_smoothed(&pos, &[m], &[h], 128.0, true, 2, 128).unwrap();
        let at = |cu: usize, cv: usize| p.sigma[(127 - cv) * 128 + cu];
        let mut worst: f64 = 0.0;
        for (du, dv) in [(0i64, 0i64), (3, 0), (0, -7), (10, 9), (-17, 5), (23, 0)] {
            let r = ((du * du + dv * dv) as f64).sqrt();
            let want = m * column_reference(r / h) / (h * h);
            let got = at((40 + du) as usize, (60 + dv) as usize);
            worst = worst.max((got - want).abs() / (m / (h * h) * column_reference(0.0)));
        }
        // Normalising the weights over the pixel centres differs from the
        // kernel's own normalisation by the lattice sum's error, which for
        // this smooth kernel and h = 12 pixels is small, plus the table's
        // interpolation (~1e-6); measured 1.0e-6 of the central column
        // density, bound 1e-5.
        assert!(worst < 1e-5, "{worst}");
        // Beyond 2h nothing.
        assert_eq!(at(40 + 25, 60), 0.0);
        assert_eq!(at(40, 60 + 25), 0.0);
    }

    #[test]
    fn the_smoothed_projection_conserves_mass() {
        let mut rng = rand_pcg::Pcg64::seed_from_u64(11);
        let n = 3000;
        let pos: Vec<[f64; 3]> = (0..n)
            .map(|_| {
                [
                    rng.random::<f64>() * 2.0,
                    rng.random::<f64>() * 2.0,
                    rng.random::<f64>() * 2.0,
                ]
            })
            .collect();
        let mass: Vec<f64> = (0..n).map(|_| 0.5 + rng.random::<f64>()).collect();
        // h from 0 (raised to a pixel) to beyond a quarter of the box
        // (lowered to it), 64 pixels: 1/32 of the box each.
        let h: Vec<f64> = (0..n)
            .map(|i| match i % 3 {
                0 => 0.0,
                1 => 0.2 * rng.random::<f64>(),
                _ => 2.0 * rng.random::<f64>(),
            })
            .collect();
        let want: f64 = mass.iter().sum();
        for axis in 0..3 {
            let p = project_smoothed(&pos, &mass, &h, 2.0, true, axis, 64).unwrap();
            let area = (2.0f64 / 64.0).powi(2);
            let got: f64 = p.sigma.iter().sum::<f64>() * area;
            // Sums of 3000 particles' weights normalised to one each:
            // rounding, ~1e-15 relative per addition.
            assert!(
                (got / want - 1.0).abs() < 1e-12,
                "axis {axis}: {got} {want}"
            );
        }
        // Open box: a particle whose footprint lies inside keeps its mass,
        // one across the edge loses part of it.
        let pos = [[1.0, 1.0, 1.0], [0.01, 1.0, 1.0]];
        let p = project_smoothed(&pos[..1], &[1.0], &[0.1], 2.0, false, 2, 64).unwrap();
        let area = (2.0f64 / 64.0).powi(2);
        assert!((p.sigma.iter().sum::<f64>() * area - 1.0).abs() < 1e-12);
        let p = project_smoothed(&pos[1..], &[1.0], &[0.1], 2.0, false, 2, 64).unwrap();
        let kept = p.sigma.iter().sum::<f64>() * area;
        assert!(kept > 0.4 && kept < 0.7, "{kept}");
    }

    /// The chunks of particles are splatted in parallel: the same bits on
    /// 1, 2 and 3 threads, periodic and open, with footprints from a pixel
    /// to a quarter of the image (and across the edges).
    #[test]
    fn the_smoothed_projection_does_not_depend_on_the_thread_count() {
        let mut rng = rand_pcg::Pcg64::seed_from_u64(5);
        let n = 2000;
        let pos: Vec<[f64; 3]> = (0..n)
            .map(|_| [0, 1, 2].map(|_| rng.random::<f64>() * 2.2 - 0.1))
            .collect();
        let mass: Vec<f64> = (0..n).map(|_| 0.5 + rng.random::<f64>()).collect();
        let h: Vec<f64> = (0..n)
            .map(|i| {
                if i % 4 == 0 {
                    0.6
                } else {
                    0.05 * rng.random::<f64>()
                }
            })
            .collect();
        for periodic in [true, false] {
            let on = |threads: usize| {
                benzine_mdl::on_threads(threads, || {
                    project_smoothed(&pos, &mass, &h, 2.0, periodic, 1, 100).unwrap()
                })
            };
            let one = on(1);
            for threads in [2, 3] {
                let other = on(threads);
                assert!(
                    one.sigma
                        .iter()
                        .zip(&other.sigma)
                        .all(|(a, b)| a.to_bits() == b.to_bits()),
                    "periodic {periodic}, {threads} threads"
                );
            }
        }
    }

    #[test]
    fn bad_smoothing_lengths_are_errors_naming_the_particle() {
        let pos = [[0.1, 0.2, 0.3], [0.4, 0.5, 0.6]];
        let e = project_smoothed(&pos, &[1.0, 1.0], &[0.1], 1.0, true, 2, 8)
            .unwrap_err()
            .to_string();
        assert!(e.contains("smoothing length"), "{e}");
        for bad in [-1.0, f64::NAN, f64::INFINITY] {
            let e = project_smoothed(&pos, &[1.0, 1.0], &[0.1, bad], 1.0, true, 2, 8)
                .unwrap_err()
                .to_string();
            assert!(
                e.contains("particle 1") && e.contains("smoothing length"),
                "{e}"
            );
        }
        let e = project_smoothed(&pos, &[1.0, 1.0], &[0.1, 0.1], 1.0, true, 2, 0)
            .unwrap_err()
            .to_string();
        assert!(e.contains("pixels"), "{e}");
    }

    #[test]
    fn bad_input_is_an_error_naming_it() {
        let pos = [[0.1, 0.2, f64::NAN]];
        let e = project(&pos, &[1.0], 1.0, true, 2, 8)
            .unwrap_err()
            .to_string();
        assert!(e.contains("position z"), "{e}");
        let pos = [[0.1, 0.2, 0.3]];
        for (l, axis, px, word) in [
            (0.0, 2, 8, "box"),
            (1.0, 3, 8, "axis"),
            (1.0, 2, 0, "pixels"),
        ] {
            let e = project(&pos, &[1.0], l, true, axis, px)
                .unwrap_err()
                .to_string();
            assert!(e.contains(word), "{e}");
        }
        let e = write_png(
            Path::new("/nonexistent-dir/x.png"),
            &[project(&pos, &[1.0], 1.0, true, 2, 4).unwrap()],
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("/nonexistent-dir"), "{e}");
    }
}
