//! Composite Gauss–Legendre quadrature on fixed panels.
//!
//! The nodes are found by Newton's method on the Legendre recurrence
//! (Golub & Welsch's alternative, as in Press et al., Numerical Recipes,
//! sec. 4.6), to round-off.

/// Nodes and weights of the `n`-point Gauss–Legendre rule on [-1, 1].
pub(crate) fn gauss_legendre(n: usize) -> Vec<(f64, f64)> {
    let mut out = Vec::with_capacity(n);
    for i in 0..n {
        let mut x = (std::f64::consts::PI * (i as f64 + 0.75) / (n as f64 + 0.5)).cos();
        let mut dp = 1.0;
        for _ in 0..100 {
            let (mut p0, mut p1) = (1.0, x);
            for j in 2..=n {
                let p2 = ((2 * j - 1) as f64 * x * p1 - (j - 1) as f64 * p0) / j as f64;
                p0 = p1;
                p1 = p2;
            }
            if n == 1 {
                p0 = 1.0;
            }
            dp = n as f64 * (x * p1 - p0) / (x * x - 1.0);
            let dx = p1 / dp;
            x -= dx;
            if dx.abs() < 1e-16 {
                break;
            }
        }
        out.push((x, 2.0 / ((1.0 - x * x) * dp * dp)));
    }
    out
}

/// The integral of `f` over `[a, b]` by `panels` equal panels of the
/// `rule` (from [`gauss_legendre`]).
pub(crate) fn integrate(
    f: impl Fn(f64) -> f64,
    a: f64,
    b: f64,
    panels: usize,
    rule: &[(f64, f64)],
) -> f64 {
    let h = (b - a) / panels as f64;
    let mut s = 0.0;
    for p in 0..panels {
        let mid = a + (p as f64 + 0.5) * h;
        for &(x, w) in rule {
            s += w * f(mid + 0.5 * h * x);
        }
    }
    0.5 * h * s
}

#[cfg(test)]
mod tests {
    #[test]
    fn integrates_polynomials_and_exp() {
        let r = super::gauss_legendre(8);
        // Exact for degree 15.
        let v = super::integrate(|x| x.powi(15) + 3.0 * x.powi(4), 0.0, 2.0, 1, &r);
        let exact = 2f64.powi(16) / 16.0 + 3.0 * 32.0 / 5.0;
        assert!((v - exact).abs() < 1e-12 * exact);
        let e = super::integrate(f64::exp, 0.0, 1.0, 4, &r);
        // 32 terms summed: a few ulps of round-off; the rule's own error
        // (8 points on panels of 1/4) is ~1e-30.
        assert!((e - (1f64.exp() - 1.0)).abs() < 1e-14, "{e}");
    }
}
