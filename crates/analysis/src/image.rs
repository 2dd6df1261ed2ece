//! Projection images: the surface density of particles projected along an
//! axis, on a logarithmic colour scale, as PNG.
//!
//! Each particle's mass is deposited onto the pixels with the 2D
//! cloud-in-cell kernel (bilinear weights over the four nearest pixel
//! centres; periodic across the box faces when the box is periodic, else
//! mass beyond the edge is lost), and divided by the pixel area: surface
//! density in mass per length squared of the input's units. The image
//! shows `log10` of it over [`DECADES`] decades below the brightest pixel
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
use std::path::Path;

/// The decades of surface density the colour scale spans below the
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
    let npi = np as i64;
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
                let (mut cu, mut cv) = (iu + du, iv + dv);
                if periodic {
                    cu = cu.rem_euclid(npi);
                    cv = cv.rem_euclid(npi);
                } else if !(0..npi).contains(&cu) || !(0..npi).contains(&cv) {
                    continue;
                }
                // Row 0 at the top: v grows upwards.
                let row = (npi - 1 - cv) as usize;
                sigma[row * np + cu as usize] += m * w_u * w_v;
            }
        }
    }
    let area = (box_size / np as f64).powi(2);
    for s in &mut sigma {
        *s /= area;
    }
    Ok(Projection { pixels, sigma })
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
    let top = if max > 0.0 { max.log10() } else { 0.0 };
    let bottom = top - DECADES;
    p.sigma
        .iter()
        .flat_map(|&s| {
            let lam = if s > 0.0 {
                (s.log10() - bottom) / DECADES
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
