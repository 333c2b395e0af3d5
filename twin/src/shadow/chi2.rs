//! The χ² distribution's upper tail and its inverse, for the detector's thresholds: the
//! regularised incomplete gamma function by its series (x < a + 1) and Lentz's continued
//! fraction (otherwise), Numerical Recipes §6.2, in logarithms so a tail of 10⁻¹² is exact to
//! rounding; the quantile by bisection on the tail's logarithm.

/// ln Γ(x), x > 0 (Lanczos, g = 7, n = 9; |error| < 1e-13 relative).
fn ln_gamma(x: f64) -> f64 {
    const G: [f64; 9] = [
        0.999_999_999_999_809_9,
        676.520_368_121_885_1,
        -1_259.139_216_722_402_8,
        771.323_428_777_653_1,
        -176.615_029_162_140_6,
        12.507_343_278_686_905,
        -0.138_571_095_265_720_12,
        9.984_369_578_019_572e-6,
        1.505_632_735_149_311_6e-7,
    ];
    if x < 0.5 {
        // Reflection.
        let pi = std::f64::consts::PI;
        return (pi / (pi * x).sin()).ln() - ln_gamma(1.0 - x);
    }
    let x = x - 1.0;
    let mut a = G[0];
    let t = x + 7.5;
    for (i, g) in G.iter().enumerate().skip(1) {
        a += g / (x + i as f64);
    }
    0.5 * (2.0 * std::f64::consts::PI).ln() + (x + 0.5) * t.ln() - t + a.ln()
}

/// ln Q(a, x), the regularised upper incomplete gamma function.
fn ln_gamma_q(a: f64, x: f64) -> f64 {
    if x <= 0.0 {
        return 0.0;
    }
    let lead = a * x.ln() - x - ln_gamma(a);
    if x < a + 1.0 {
        // P by its series; Q = 1 − P.
        let (mut sum, mut term, mut n) = (1.0 / a, 1.0 / a, a);
        for _ in 0..10_000 {
            n += 1.0;
            term *= x / n;
            sum += term;
            if term.abs() < sum.abs() * 1e-16 {
                break;
            }
        }
        let p = (lead + sum.ln()).exp();
        (1.0 - p).max(f64::MIN_POSITIVE).ln()
    } else {
        // Q by its continued fraction (modified Lentz).
        let tiny = 1e-300;
        let mut b = x + 1.0 - a;
        let mut c = 1.0 / tiny;
        let mut d = 1.0 / b;
        let mut h = d;
        for i in 1..10_000 {
            let an = -(i as f64) * (i as f64 - a);
            b += 2.0;
            d = an * d + b;
            if d.abs() < tiny {
                d = tiny;
            }
            c = b + an / c;
            if c.abs() < tiny {
                c = tiny;
            }
            d = 1.0 / d;
            let delta = d * c;
            h *= delta;
            if (delta - 1.0).abs() < 1e-16 {
                break;
            }
        }
        lead + h.ln()
    }
}

/// P(X > x) for X ~ χ²(k).
pub fn sf(x: f64, k: f64) -> f64 {
    ln_gamma_q(0.5 * k, 0.5 * x).exp()
}

/// The x with P(X > x) = `alpha` for X ~ χ²(k) (0 < alpha < 1, k > 0).
pub fn isf(alpha: f64, k: f64) -> f64 {
    let target = alpha.clamp(1e-300, 1.0).ln();
    let (mut lo, mut hi) = (0.0, k.max(1.0));
    while ln_gamma_q(0.5 * k, 0.5 * hi) > target {
        lo = hi;
        hi *= 2.0;
    }
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if ln_gamma_q(0.5 * k, 0.5 * mid) > target {
            lo = mid;
        } else {
            hi = mid;
        }
        if hi - lo <= 1e-12 * hi {
            break;
        }
    }
    0.5 * (lo + hi)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// χ²(2)'s tail is e^{−x/2} exactly; the others are SciPy 1.x's `chi2.isf(alpha, k)`.
    #[test]
    fn the_tail_and_quantile_match_closed_forms_and_scipy() {
        for x in [0.1_f64, 1.0, 5.0, 30.0, 200.0] {
            let want = (-0.5 * x).exp();
            assert!((sf(x, 2.0) / want - 1.0).abs() < 1e-12, "x = {x}");
        }
        for (alpha, k, want) in [
            (1e-6, 250.0, 371.023_510_656_739_8),
            (6.944e-6, 250.0, 359.328_482_045_287_84),
            (0.05, 10.0, 18.307_038_053_275_15),
            (1e-3, 1.0, 10.827_566_170_662_733),
            (6.944e-6, 125.0, 205.952_749_838_235_15),
        ] {
            let x = isf(alpha, k);
            assert!(
                (x / want - 1.0).abs() < 1e-9,
                "isf({alpha}, {k}) = {x}, SciPy {want}"
            );
        }
    }
}
