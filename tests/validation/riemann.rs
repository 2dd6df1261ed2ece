//! The exact solution of the Riemann problem for an ideal gas, the oracle
//! of the shock-tube tests.
//!
//! Follows Toro, *Riemann Solvers and Numerical Methods for Fluid
//! Dynamics* (3rd ed., 2009), chapter 4: the star-region pressure `p*` is
//! the root of `f(p) = f_L(p) + f_R(p) + (u_R - u_L)` (eq. 4.5), with `f_K`
//! the shock branch (eq. 4.6, `p > p_K`) or the rarefaction branch
//! (`p <= p_K`), found by Newton's method from the primitive-variable guess
//! (eq. 4.47); `u* = (u_L + u_R)/2 + (f_R(p*) - f_L(p*))/2` (eq. 4.9). The
//! similarity solution is then sampled at `xi = x / t` (section 4.5).
//!
//! Invariants: gamma > 1, both states with positive density and pressure,
//! and no vacuum generated (the pressure positivity condition, eq. 4.40);
//! the solver panics with the states named otherwise. The solution is
//! self-similar, so everything is a function of `xi = (x - x0) / t` only.
//!
//! Units: any consistent set; `u` is the velocity along the tube.

/// A state of the one-dimensional gas: density, velocity, pressure.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Primitive {
    /// Density (mass / length^3).
    pub rho: f64,
    /// Velocity along the tube (length / time).
    pub u: f64,
    /// Pressure (mass / (length time^2)).
    pub p: f64,
}

impl Primitive {
    /// The state `(rho, u, p)`.
    pub const fn new(rho: f64, u: f64, p: f64) -> Primitive {
        Primitive { rho, u, p }
    }

    /// Sound speed `sqrt(gamma p / rho)`.
    pub fn sound_speed(&self, gamma: f64) -> f64 {
        (gamma * self.p / self.rho).sqrt()
    }

    /// Conserved densities `(rho, rho u, E)` with `E = rho u^2/2 + p/(gamma-1)`.
    pub fn conserved(&self, gamma: f64) -> [f64; 3] {
        [
            self.rho,
            self.rho * self.u,
            0.5 * self.rho * self.u * self.u + self.p / (gamma - 1.0),
        ]
    }

    /// The Euler fluxes `(rho u, rho u^2 + p, u (E + p))`.
    pub fn flux(&self, gamma: f64) -> [f64; 3] {
        let e = self.conserved(gamma)[2];
        [
            self.rho * self.u,
            self.rho * self.u * self.u + self.p,
            self.u * (e + self.p),
        ]
    }
}

/// The wave that separates a star state from the outer state on one side.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Wave {
    /// A shock moving at `speed` (length / time).
    Shock {
        /// Shock speed.
        speed: f64,
    },
    /// A rarefaction fan between the characteristic speeds `head` (the
    /// edge facing the undisturbed gas) and `tail` (facing the contact).
    Rarefaction {
        /// Speed of the head.
        head: f64,
        /// Speed of the tail.
        tail: f64,
    },
}

/// The exact solution of one Riemann problem.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Riemann {
    /// The state at `x < 0` at `t = 0`.
    pub left: Primitive,
    /// The state at `x > 0` at `t = 0`.
    pub right: Primitive,
    /// Adiabatic index.
    pub gamma: f64,
    /// Pressure of the star region between the two waves.
    pub p_star: f64,
    /// Velocity of the star region (the contact's speed).
    pub u_star: f64,
    /// Density of the star region left of the contact.
    pub rho_star_left: f64,
    /// Density of the star region right of the contact.
    pub rho_star_right: f64,
    /// Newton iterations taken.
    pub iterations: usize,
}

/// Relative pressure change at which Newton's iteration stops (Toro's
/// `TOL`, eq. 4.44, here near f64 precision because Newton converges
/// quadratically and the oracle should not be the weak link).
const PRESSURE_TOLERANCE: f64 = 1e-12;

/// One side's pressure function `f_K(p)` and its derivative (Toro eqs.
/// 4.6, 4.7 and 4.37).
fn pressure_function(p: f64, k: Primitive, gamma: f64) -> (f64, f64) {
    let c = k.sound_speed(gamma);
    if p > k.p {
        let a = 2.0 / ((gamma + 1.0) * k.rho);
        let b = (gamma - 1.0) / (gamma + 1.0) * k.p;
        let q = (a / (p + b)).sqrt();
        ((p - k.p) * q, q * (1.0 - 0.5 * (p - k.p) / (p + b)))
    } else {
        let ratio = p / k.p;
        let f = 2.0 * c / (gamma - 1.0) * (ratio.powf((gamma - 1.0) / (2.0 * gamma)) - 1.0);
        let df = ratio.powf(-(gamma + 1.0) / (2.0 * gamma)) / (k.rho * c);
        (f, df)
    }
}

impl Riemann {
    /// Solve the Riemann problem with `left` and `right` states and
    /// adiabatic index `gamma`.
    ///
    /// # Panics
    /// On a non-physical input (gamma <= 1, a non-positive density or
    /// pressure), when the states generate a vacuum, or if Newton's method
    /// fails to converge in 100 iterations (never seen; it takes < 10).
    pub fn solve(left: Primitive, right: Primitive, gamma: f64) -> Riemann {
        assert!(gamma > 1.0 && gamma.is_finite(), "gamma {gamma}");
        for s in [left, right] {
            assert!(
                s.rho > 0.0 && s.p > 0.0 && s.rho.is_finite() && s.p.is_finite() && s.u.is_finite(),
                "bad state {s:?}"
            );
        }
        let (cl, cr) = (left.sound_speed(gamma), right.sound_speed(gamma));
        let du = right.u - left.u;
        // Toro eq. 4.40: the two rarefactions' tails must not separate.
        assert!(
            2.0 * (cl + cr) / (gamma - 1.0) > du,
            "the states {left:?} | {right:?} generate a vacuum"
        );
        // Primitive-variable guess (Toro eq. 4.47), kept positive.
        let pv = 0.5 * (left.p + right.p) - 0.125 * du * (left.rho + right.rho) * (cl + cr);
        let mut p = pv.max(PRESSURE_TOLERANCE * left.p.min(right.p));
        let mut iterations = 0;
        loop {
            iterations += 1;
            assert!(iterations <= 100, "Newton failed for {left:?} | {right:?}");
            let (fl, dfl) = pressure_function(p, left, gamma);
            let (fr, dfr) = pressure_function(p, right, gamma);
            let mut next = p - (fl + fr + du) / (dfl + dfr);
            if next <= 0.0 {
                // f is monotone and concave, so halving towards zero keeps
                // the iteration bracketed (near-vacuum problems, Toro test 2).
                next = 0.5 * p;
            }
            let change = 2.0 * (next - p).abs() / (next + p);
            p = next;
            if change < PRESSURE_TOLERANCE {
                break;
            }
        }
        let (fl, _) = pressure_function(p, left, gamma);
        let (fr, _) = pressure_function(p, right, gamma);
        let u_star = 0.5 * (left.u + right.u) + 0.5 * (fr - fl);
        Riemann {
            left,
            right,
            gamma,
            p_star: p,
            u_star,
            rho_star_left: star_density(p, left, gamma),
            rho_star_right: star_density(p, right, gamma),
            iterations,
        }
    }

    /// The residual `f(p*)` of the pressure equation (Toro eq. 4.5).
    pub fn residual(&self) -> f64 {
        pressure_function(self.p_star, self.left, self.gamma).0
            + pressure_function(self.p_star, self.right, self.gamma).0
            + (self.right.u - self.left.u)
    }

    /// The left wave: a shock of speed `S_L` (Toro eq. 4.52) or a
    /// rarefaction from `u_L - c_L` to `u* - c*L` (eqs. 4.55, 4.54).
    pub fn left_wave(&self) -> Wave {
        let (g, l) = (self.gamma, self.left);
        let c = l.sound_speed(g);
        if self.p_star > l.p {
            let m = ((g + 1.0) / (2.0 * g) * self.p_star / l.p + (g - 1.0) / (2.0 * g)).sqrt();
            Wave::Shock { speed: l.u - c * m }
        } else {
            let c_star = c * (self.p_star / l.p).powf((g - 1.0) / (2.0 * g));
            Wave::Rarefaction {
                head: l.u - c,
                tail: self.u_star - c_star,
            }
        }
    }

    /// The right wave: a shock of speed `S_R` (Toro eq. 4.59) or a
    /// rarefaction from `u_R + c_R` to `u* + c*R` (eqs. 4.62, 4.63).
    pub fn right_wave(&self) -> Wave {
        let (g, r) = (self.gamma, self.right);
        let c = r.sound_speed(g);
        if self.p_star > r.p {
            let m = ((g + 1.0) / (2.0 * g) * self.p_star / r.p + (g - 1.0) / (2.0 * g)).sqrt();
            Wave::Shock { speed: r.u + c * m }
        } else {
            let c_star = c * (self.p_star / r.p).powf((g - 1.0) / (2.0 * g));
            Wave::Rarefaction {
                head: r.u + c,
                tail: self.u_star + c_star,
            }
        }
    }

    /// The solution at similarity coordinate `xi = x / t` (the initial
    /// discontinuity at `x = 0`, time `t > 0`). On a discontinuity itself
    /// the left-hand limit is returned for the contact and the outer state
    /// for a shock.
    pub fn sample(&self, xi: f64) -> Primitive {
        let g = self.gamma;
        if xi <= self.u_star {
            let l = self.left;
            let star = Primitive::new(self.rho_star_left, self.u_star, self.p_star);
            match self.left_wave() {
                Wave::Shock { speed } => {
                    if xi <= speed {
                        l
                    } else {
                        star
                    }
                }
                Wave::Rarefaction { head, tail } => {
                    if xi <= head {
                        l
                    } else if xi >= tail {
                        star
                    } else {
                        // Inside the fan (Toro eq. 4.56): the left-moving
                        // characteristic u - c = xi and the Riemann
                        // invariant u + 2c/(gamma-1) carried from the left.
                        let cl = l.sound_speed(g);
                        let c = 2.0 / (g + 1.0) * (cl + 0.5 * (g - 1.0) * (l.u - xi));
                        let u = 2.0 / (g + 1.0) * (cl + 0.5 * (g - 1.0) * l.u + xi);
                        let ratio = c / cl;
                        Primitive::new(
                            l.rho * ratio.powf(2.0 / (g - 1.0)),
                            u,
                            l.p * ratio.powf(2.0 * g / (g - 1.0)),
                        )
                    }
                }
            }
        } else {
            let r = self.right;
            let star = Primitive::new(self.rho_star_right, self.u_star, self.p_star);
            match self.right_wave() {
                Wave::Shock { speed } => {
                    if xi >= speed {
                        r
                    } else {
                        star
                    }
                }
                Wave::Rarefaction { head, tail } => {
                    if xi >= head {
                        r
                    } else if xi <= tail {
                        star
                    } else {
                        // Toro eq. 4.63: u + c = xi, invariant u - 2c/(gamma-1).
                        let cr = r.sound_speed(g);
                        let c = 2.0 / (g + 1.0) * (cr - 0.5 * (g - 1.0) * (r.u - xi));
                        let u = 2.0 / (g + 1.0) * (-cr + 0.5 * (g - 1.0) * r.u + xi);
                        let ratio = c / cr;
                        Primitive::new(
                            r.rho * ratio.powf(2.0 / (g - 1.0)),
                            u,
                            r.p * ratio.powf(2.0 * g / (g - 1.0)),
                        )
                    }
                }
            }
        }
    }

    /// The discontinuities and fan edges in increasing order of speed:
    /// where the solution is not smooth (for piecewise quadrature).
    pub fn breakpoints(&self) -> Vec<f64> {
        let mut v = Vec::new();
        match self.left_wave() {
            Wave::Shock { speed } => v.push(speed),
            Wave::Rarefaction { head, tail } => v.extend([head, tail]),
        }
        v.push(self.u_star);
        match self.right_wave() {
            Wave::Shock { speed } => v.push(speed),
            Wave::Rarefaction { head, tail } => v.extend([tail, head]),
        }
        v
    }
}

/// Density behind the wave on side `k` at star pressure `p`: the shock
/// adiabat (Toro eq. 4.50) or the isentrope (eq. 4.53).
fn star_density(p: f64, k: Primitive, gamma: f64) -> f64 {
    if p > k.p {
        let q = (gamma - 1.0) / (gamma + 1.0);
        k.rho * (p / k.p + q) / (q * p / k.p + 1.0)
    } else {
        k.rho * (p / k.p).powf(1.0 / gamma)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Toro's five tests (Table 4.1, gamma 1.4) and his exact star values
    /// (Table 4.3): p*, u*, rho*L, rho*R, printed to 6 significant digits.
    const TORO: [([f64; 3], [f64; 3], [f64; 4]); 5] = [
        (
            [1.0, 0.0, 1.0],
            [0.125, 0.0, 0.1],
            [0.30313, 0.92745, 0.42632, 0.26557],
        ),
        (
            [1.0, -2.0, 0.4],
            [1.0, 2.0, 0.4],
            [0.00189, 0.0, 0.02185, 0.02185],
        ),
        (
            [1.0, 0.0, 1000.0],
            [1.0, 0.0, 0.01],
            [460.894, 19.5975, 0.57506, 5.99924],
        ),
        (
            [1.0, 0.0, 0.01],
            [1.0, 0.0, 100.0],
            [46.0950, -6.19633, 5.99242, 0.57511],
        ),
        (
            [5.99924, 19.5975, 460.894],
            [5.99242, -6.19633, 46.0950],
            [1691.64, 8.68975, 14.2823, 31.0426],
        ),
    ];

    fn state(s: [f64; 3]) -> Primitive {
        Primitive::new(s[0], s[1], s[2])
    }

    fn solve_toro(k: usize) -> Riemann {
        let (l, r, _) = TORO[k];
        Riemann::solve(state(l), state(r), 1.4)
    }

    #[test]
    fn toro_tables_star_states() {
        for (k, (_, _, want)) in TORO.iter().enumerate() {
            let s = solve_toro(k);
            let got = [s.p_star, s.u_star, s.rho_star_left, s.rho_star_right];
            for (g, w) in got.iter().zip(want) {
                // Toro prints 5 to 6 significant digits: half a unit in the
                // last printed place, relative (absolute where the value is
                // printed as 0.00000).
                let ok = if *w == 0.0 {
                    g.abs() < 5e-6
                } else {
                    ((g - w) / w).abs() < 5e-5 || (g - w).abs() < 5e-6
                };
                assert!(ok, "Toro test {}: got {got:?}, table {want:?}", k + 1);
            }
            // Newton's root: f(p*) = 0 to rounding of the terms (size ~ |u|).
            let scale = s.left.u.abs() + s.right.u.abs() + s.left.sound_speed(1.4);
            assert!(s.residual().abs() < 1e-12 * scale, "test {}", k + 1);
            assert!(
                s.iterations < 20,
                "test {}: {} iterations",
                k + 1,
                s.iterations
            );
        }
    }

    #[test]
    fn sod_wave_pattern() {
        // Toro test 1: left rarefaction, contact, right shock. Shock speed
        // from the mass flux, S = (rho* u*) / (rho* - rho_R) with u_R = 0:
        // 0.26557 * 0.92745 / 0.14057 = 1.7522 (Toro's figure 4.7 shows
        // the shock at x = 0.85 at t = 0.25 from x0 = 0.5 -> 1.75 ± 0.05).
        let s = solve_toro(0);
        let Wave::Shock { speed } = s.right_wave() else {
            panic!("right wave of Sod is a shock")
        };
        assert!((speed - 1.7522).abs() < 1e-3, "{speed}");
        let Wave::Rarefaction { head, tail } = s.left_wave() else {
            panic!("left wave of Sod is a rarefaction")
        };
        // Head: -c_L = -sqrt(1.4) exactly.
        assert!((head + 1.4f64.sqrt()).abs() < 1e-15);
        assert!(tail > head && tail < s.u_star);
        // The outer states are returned unchanged beyond the waves.
        assert_eq!(s.sample(-10.0), s.left);
        assert_eq!(s.sample(10.0), s.right);
        let b = s.breakpoints();
        assert!(b.windows(2).all(|w| w[0] < w[1]), "{b:?}");
    }

    /// Euler fluxes seen in the frame of a wave of speed `s`: `F - s U`.
    fn flux_in_frame(q: Primitive, s: f64, gamma: f64) -> [f64; 3] {
        let (f, u) = (q.flux(gamma), q.conserved(gamma));
        [f[0] - s * u[0], f[1] - s * u[1], f[2] - s * u[2]]
    }

    #[test]
    fn rankine_hugoniot_across_every_shock() {
        // Sod has a right shock, test 3 a right shock, test 4 a left one,
        // test 5 two shocks.
        let mut shocks = 0;
        for k in 0..5 {
            let s = solve_toro(k);
            for (wave, outer_left) in [(s.left_wave(), true), (s.right_wave(), false)] {
                let Wave::Shock { speed } = wave else {
                    continue;
                };
                shocks += 1;
                // Sample just either side: the solution is constant there.
                let d = 1e-9 * (1.0 + speed.abs());
                let (a, b) = (s.sample(speed - d), s.sample(speed + d));
                let (outer, inner) = if outer_left { (a, b) } else { (b, a) };
                assert_ne!(outer, inner);
                let (fa, fb) = (
                    flux_in_frame(outer, speed, 1.4),
                    flux_in_frame(inner, speed, 1.4),
                );
                for c in 0..3 {
                    let scale = fa[c].abs().max(fb[c].abs()).max(outer.p);
                    // The jump conditions hold to rounding: 1e-10 relative
                    // leaves 4 orders of magnitude over f64 epsilon times
                    // the few dozen operations and the Newton tolerance.
                    assert!(
                        (fa[c] - fb[c]).abs() < 1e-10 * scale,
                        "test {} component {c}: {fa:?} vs {fb:?}",
                        k + 1
                    );
                }
            }
        }
        assert_eq!(shocks, 5, "tests 1, 3, 4 one shock each, test 5 two");
    }

    #[test]
    fn rarefaction_fans_are_isentropic_simple_waves() {
        // Inside a left fan: u - c = xi, u + 2c/(gamma-1) = that of the left
        // state, p / rho^gamma = that of the left state.
        for k in [0usize, 1, 2] {
            let s = solve_toro(k);
            let g = 1.4;
            let Wave::Rarefaction { head, tail } = s.left_wave() else {
                panic!("test {} has a left fan", k + 1)
            };
            let l = s.left;
            let j = l.u + 2.0 * l.sound_speed(g) / (g - 1.0);
            let entropy = l.p / l.rho.powf(g);
            for i in 1..10 {
                let xi = head + (tail - head) * i as f64 / 10.0;
                let q = s.sample(xi);
                let c = q.sound_speed(g);
                // 1e-12 relative: a handful of powf and sqrt roundings.
                assert!(
                    (q.u - c - xi).abs() < 1e-12 * (1.0 + xi.abs()),
                    "test {}",
                    k + 1
                );
                assert!((q.u + 2.0 * c / (g - 1.0) - j).abs() < 1e-12 * j.abs());
                assert!((q.p / q.rho.powf(g) - entropy).abs() < 1e-12 * entropy);
            }
            // The fan joins the star state continuously at its tail.
            let (a, b) = (s.sample(tail - 1e-12), s.sample(tail + 1e-12));
            assert!((a.rho - b.rho).abs() < 1e-9 * b.rho && (a.p - b.p).abs() < 1e-9 * b.p);
        }
    }

    /// Composite Simpson's rule with `n` (even) panels.
    fn simpson(f: impl Fn(f64) -> f64, a: f64, b: f64, n: usize) -> f64 {
        let h = (b - a) / n as f64;
        let mut s = f(a) + f(b);
        for i in 1..n {
            s += f(a + i as f64 * h) * if i % 2 == 1 { 4.0 } else { 2.0 };
        }
        s * h / 3.0
    }

    #[test]
    fn integral_conservation_of_mass_momentum_energy() {
        // On [-X, X] at time t, with the waves inside, the integral of U
        // equals X (U_L + U_R) - t (F(U_R) - F(U_L)). Integrated piecewise
        // between the breakpoints (constant or smooth in between), so
        // Simpson's rule is exact to ~1e-13 and a wrong fan formula or star
        // state shows at the 1e-3 level.
        for k in 0..5 {
            let s = solve_toro(k);
            let g = 1.4;
            let t = 1.0;
            let b = s.breakpoints();
            let x = 2.0 * b.iter().fold(0.0f64, |m, v| m.max(v.abs())) + 1.0;
            let mut edges = vec![-x];
            edges.extend(b.iter().map(|v| v * t));
            edges.push(x);
            let (ul, ur) = (s.left.conserved(g), s.right.conserved(g));
            let (fl, fr) = (s.left.flux(g), s.right.flux(g));
            for c in 0..3 {
                let got: f64 = edges
                    .windows(2)
                    .map(|w| {
                        // Sample strictly inside each piece.
                        let f = |y: f64| {
                            let y = y.clamp(w[0] + 1e-13 * x, w[1] - 1e-13 * x);
                            s.sample(y / t).conserved(g)[c]
                        };
                        simpson(f, w[0], w[1], 2000)
                    })
                    .sum();
                let want = x * (ul[c] + ur[c]) - t * (fr[c] - fl[c]);
                let scale = x * (ul[c].abs() + ur[c].abs()) + t * (fr[c].abs() + fl[c].abs());
                // 1e-10 relative: Simpson's error on the smooth fans with
                // 2000 panels, plus the 1e-13 nudges off the breakpoints.
                assert!(
                    (got - want).abs() < 1e-10 * scale,
                    "test {} component {c}: {got} vs {want}",
                    k + 1
                );
            }
        }
    }

    #[test]
    fn mirror_symmetry() {
        // Swapping the sides and reversing velocities mirrors the solution.
        for k in 0..5 {
            let s = solve_toro(k);
            let (l, r) = (s.left, s.right);
            let m = Riemann::solve(
                Primitive::new(r.rho, -r.u, r.p),
                Primitive::new(l.rho, -l.u, l.p),
                1.4,
            );
            for i in 0..50 {
                let xi = -20.0 + 40.0 * (i as f64 + 0.37) / 50.0;
                let (a, b) = (s.sample(xi), m.sample(-xi));
                // Both solves converge to 1e-12; states agree to 1e-10.
                let close = |x: f64, y: f64, sc: f64| (x - y).abs() < 1e-10 * sc;
                assert!(close(a.rho, b.rho, 1.0 + a.rho), "test {} xi {xi}", k + 1);
                assert!(close(a.u, -b.u, 1.0 + a.u.abs()), "test {} xi {xi}", k + 1);
                assert!(close(a.p, b.p, 1.0 + a.p), "test {} xi {xi}", k + 1);
            }
        }
    }

    #[test]
    #[should_panic(expected = "vacuum")]
    fn vacuum_is_refused() {
        // u_R - u_L = 20 > 2 (c_L + c_R) / (gamma - 1) = 5 sqrt(1.4) ~ 5.9.
        Riemann::solve(
            Primitive::new(1.0, -10.0, 1.0),
            Primitive::new(1.0, 10.0, 1.0),
            1.4,
        );
    }
}
