//! Tipsy ASCII arrays: the reference direct-summation forces, round trips,
//! malformed files.

use benzine_io::IoError;
use benzine_io::tipsy::{TipsyReadOptions, read_tipsy};
use benzine_io::tipsy_array::{
    VectorLayout, read_scalar_array, read_vector_array, read_vector_array_with_layout,
    write_scalar_array, write_vector_array,
};

use crate::common::{Scratch, reference};

const ACC: &str = "gasoline-tests/forces/np/direct.acc";
const POT: &str = "gasoline-tests/forces/np/direct.pot";
const LAMBS: &str = "gasoline-tests/forces/lambs.00200_subsamp_30K";

/// The reference arrays are the unsoftened direct sums over the lambs
/// particles: recompute some by direct summation and compare, which also
/// proves the blocked layout was read right (a misread layout mixes
/// components of different particles).
#[test]
fn reference_direct_forces_match_direct_summation() {
    let (Some(acc_f), Some(pot_f), Some(lambs)) =
        (reference(ACC), reference(POT), reference(LAMBS))
    else {
        return;
    };
    let (acc, layout) = read_vector_array_with_layout(&acc_f).unwrap();
    let pot = read_scalar_array(&pot_f).unwrap();
    assert_eq!(layout, VectorLayout::Blocked);
    assert_eq!(acc.len(), 30_000);
    assert_eq!(pot.len(), 30_000);
    // Line 2 of each file, copied as text: particle 0's a_x and phi.
    assert_eq!(acc[0][0], "-8.0969999916022193".parse::<f64>().unwrap());
    assert_eq!(pot[0], "-0.73322244276404436".parse::<f64>().unwrap());

    let p = read_tipsy(&lambs, &TipsyReadOptions::default())
        .unwrap()
        .particles;
    let mut worst_a = 0.0f64;
    let mut worst_p = 0.0f64;
    for i in [0, 1, 2, 999, 12_345, 29_998, 29_999] {
        let (mut a, mut phi) = ([0.0f64; 3], 0.0f64);
        for j in 0..p.len() {
            if j == i {
                continue;
            }
            let dx = [0, 1, 2].map(|d| p.pos[i][d] - p.pos[j][d]);
            let r2 = dx[0] * dx[0] + dx[1] * dx[1] + dx[2] * dx[2];
            let r = r2.sqrt();
            phi -= p.mass[j] / r;
            for d in 0..3 {
                a[d] -= p.mass[j] * dx[d] / (r2 * r);
            }
        }
        let an = a.iter().map(|x| x * x).sum::<f64>().sqrt();
        let err = [0, 1, 2].map(|d| acc[i][d] - a[d]);
        let en = err.iter().map(|x| x * x).sum::<f64>().sqrt();
        worst_a = worst_a.max(en / an);
        worst_p = worst_p.max(((pot[i] - phi) / phi).abs());
    }
    eprintln!("direct.acc vs direct sum: worst relative {worst_a:.2e}; direct.pot {worst_p:.2e}");
    // Both sums use the same f32 positions in double precision; only the
    // summation order differs, so they agree to double roundoff (measured
    // 6e-15 for both); 1e-12 leaves room for another summation order.
    assert!(worst_a < 1e-12, "acc {worst_a}");
    assert!(worst_p < 1e-12, "pot {worst_p}");

    // Newton's third law: with equal masses the unsoftened accelerations
    // sum to zero, to double roundoff (measured 1.5e-16 of sum |a|).
    let sum = [0, 1, 2].map(|d| acc.iter().map(|a| a[d]).sum::<f64>());
    let scale: f64 = acc
        .iter()
        .map(|a| a.iter().map(|x| x.abs()).sum::<f64>())
        .sum();
    let rel = sum.iter().map(|x| x.abs()).sum::<f64>() / scale;
    eprintln!("|sum a| / sum |a| = {rel:.2e}");
    assert!(rel < 1e-13, "{rel}");
}

#[test]
fn reference_arrays_round_trip_in_both_layouts() {
    let (Some(acc_f), Some(pot_f)) = (reference(ACC), reference(POT)) else {
        return;
    };
    let acc = read_vector_array(&acc_f).unwrap();
    let pot = read_scalar_array(&pot_f).unwrap();
    let dir = Scratch::new("arrays");
    for (layout, lines, per_line) in [
        (VectorLayout::Blocked, 3 * 30_000 + 1, 1),
        (VectorLayout::Interleaved, 30_000 + 1, 3),
    ] {
        let f = dir.path("out.acc");
        write_vector_array(&f, &acc, layout).unwrap();
        let text = std::fs::read_to_string(&f).unwrap();
        assert_eq!(text.lines().count(), lines);
        assert_eq!(text.lines().next(), Some("30000"));
        assert!(
            text.lines()
                .skip(1)
                .all(|l| l.split_whitespace().count() == per_line)
        );
        let (back, found) = read_vector_array_with_layout(&f).unwrap();
        assert_eq!(found, layout);
        // Bit for bit: the printed form is the shortest that round-trips.
        assert!(
            back.iter()
                .flatten()
                .zip(acc.iter().flatten())
                .all(|(a, b)| a.to_bits() == b.to_bits())
        );
        assert_eq!(back.len(), acc.len());
    }
    let f = dir.path("out.pot");
    write_scalar_array(&f, &pot).unwrap();
    let back = read_scalar_array(&f).unwrap();
    assert!(
        back.iter()
            .zip(&pot)
            .all(|(a, b)| a.to_bits() == b.to_bits())
    );
    assert_eq!(back.len(), pot.len());
    assert_eq!(dir.listing(), ["out.acc", "out.pot"]);
}

#[test]
fn malformed_arrays_name_the_line() {
    let dir = Scratch::new("malformed");
    let f = dir.path("bad.arr");
    // (contents, scalar?, line named, words the message must hold)
    let cases: &[(&str, bool, usize, &str)] = &[
        ("3\n1.0\n2.0\n1.2.3\n", true, 4, "cannot read \"1.2.3\""),
        ("3\n1.0\n2.0\n", true, 4, "ends after 2 of the 3"),
        ("3\n1\n2\n3\n4\n", true, 5, "more values than the 3"),
        ("2\n1\n2 3\n", true, 3, "expected 1 value(s)"),
        ("2\n1\nnan\n", true, 3, "not finite"),
        ("two\n1\n2\n", true, 1, "particle count"),
        ("2 3\n1\n2\n", true, 1, "particle count alone"),
        ("", true, 1, "empty file"),
        ("2\n1\n2\n3\n4\n5\n", false, 7, "ends after 5 of the 6"),
        (
            "2\n1\n2\n3\n4\n5\n6\n7\n",
            false,
            8,
            "more values than the 6",
        ),
        ("2\n1 2 3\n4 5\n", false, 3, "expected 3 value(s)"),
        ("2\n1 2 3\n4 5 x\n", false, 3, "cannot read \"x\""),
        ("2\n1\n2 3 4\n", false, 3, "expected 1 value(s)"),
        (
            "2\n1 2\n",
            false,
            2,
            "expected 1 value (x, y, z in blocks) or 3",
        ),
        ("1\n1 2 3\n\n\n4 5 6\n", false, 5, "more values than the 3"),
    ];
    for &(text, scalar, line, words) in cases {
        std::fs::write(&f, text).unwrap();
        let err = if scalar {
            read_scalar_array(&f).unwrap_err()
        } else {
            read_vector_array(&f).unwrap_err()
        };
        let msg = err.to_string();
        assert!(
            matches!(err, IoError::Parse { line: l, .. } if l == line),
            "{text:?}: {msg}"
        );
        assert!(
            msg.contains("bad.arr") && msg.contains(&format!("line {line}:")),
            "{msg}"
        );
        assert!(msg.contains(words), "{text:?}: {msg:?} lacks {words:?}");
    }
    // Not UTF-8 on line 3.
    std::fs::write(&f, b"2\n1.0\n\xff\n").unwrap();
    let err = read_scalar_array(&f).unwrap_err();
    assert!(matches!(err, IoError::Parse { line: 3, .. }), "{err}");
    // Blank lines are skipped; CRLF line ends are fine.
    std::fs::write(&f, "2\r\n\r\n1.5\r\n-2e-3\r\n\r\n").unwrap();
    assert_eq!(read_scalar_array(&f).unwrap(), [1.5, -2e-3]);
}

#[test]
fn non_finite_values_are_not_written() {
    let dir = Scratch::new("nanwrite");
    let f = dir.path("x.acc");
    let err = write_vector_array(&f, &[[0.0; 3], [1.0, f64::NAN, 0.0]], VectorLayout::Blocked)
        .unwrap_err();
    assert!(err.to_string().contains("value 1 (y)"), "{err}");
    let err = write_scalar_array(&f, &[f64::INFINITY]).unwrap_err();
    assert!(err.to_string().contains("value 0 (scalar)"), "{err}");
    assert!(dir.listing().is_empty());
    write_scalar_array(&f, &[]).unwrap();
    assert_eq!(std::fs::read_to_string(&f).unwrap(), "0\n");
    assert!(read_scalar_array(&f).unwrap().is_empty());
    assert!(read_vector_array(&f).unwrap().is_empty());
}
