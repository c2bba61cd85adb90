//! Theory that runs are checked against: hard-sphere equilibrium references (packing
//! fraction, contact value, Carnahan–Starling pressure, Enskog collision rate and the
//! collision-virial identity), the free-particle statistics of random impulses, and the
//! Kolmogorov–Smirnov test used to compare sampled distributions with their laws.
//!
//! Hard spheres have diameter σ, mass m, temperature kT, number density ρ and packing
//! fraction η = π ρ σ³ / 6.

use std::f64::consts::PI;

/// Packing fraction η = π n σ³ / (6 V) of `n` spheres of diameter `sigma` in `volume`.
pub fn packing_fraction(n: usize, volume: f64, sigma: f64) -> f64 {
    PI * n as f64 * sigma.powi(3) / (6.0 * volume)
}

/// Number density ρ = 6 η / (π σ³) at packing fraction `eta`.
pub fn number_density_from_eta(eta: f64, sigma: f64) -> f64 {
    6.0 * eta / (PI * sigma.powi(3))
}

/// Carnahan–Starling contact value of the radial distribution, g(σ⁺) = (1 − η/2)/(1 − η)³.
pub fn contact_value(eta: f64) -> f64 {
    (1.0 - 0.5 * eta) / (1.0 - eta).powi(3)
}

/// Carnahan–Starling compressibility factor Z = PV/NkT = (1 + η + η² − η³)/(1 − η)³.
pub fn carnahan_starling_z(eta: f64) -> f64 {
    (1.0 + eta + eta * eta - eta.powi(3)) / (1.0 - eta).powi(3)
}

/// Enskog collision rate per particle Γ = 4 ρ σ² g(η) √(π kT / m), with g the
/// Carnahan–Starling contact value at η = π ρ σ³ / 6. (Each collision involves two
/// particles, so the system's collision rate is N Γ / 2.)
pub fn enskog_collision_rate(rho: f64, sigma: f64, kt: f64, m: f64) -> f64 {
    let eta = PI * rho * sigma.powi(3) / 6.0;
    4.0 * rho * sigma * sigma * contact_value(eta) * (PI * kt / m).sqrt()
}

/// Enskog mean free time per particle, 1 / Γ.
pub fn enskog_mean_free_time(rho: f64, sigma: f64, kt: f64, m: f64) -> f64 {
    1.0 / enskog_collision_rate(rho, sigma, kt, m)
}

/// The compressibility factor implied by a measured collision rate per particle Γ through
/// the collision virial, Z = 1 + (√π / 6) σ Γ √(m / kT) (one species, e = 1, equilibrium).
/// With Γ from Enskog this is Z = 1 + 4 η g(η), so a run can be checked without measuring
/// pressure separately.
pub fn z_from_collision_rate(gamma: f64, sigma: f64, m: f64, kt: f64) -> f64 {
    1.0 + PI.sqrt() / 6.0 * sigma * gamma * (m / kt).sqrt()
}

/// The velocity relaxation time τ = 1 / (λ (1 − α)) of a free particle under random
/// impulses at rate `lambda` with memory `alpha`.
pub fn ri_relaxation_time(lambda: f64, alpha: f64) -> f64 {
    1.0 / (lambda * (1.0 - alpha))
}

/// Diffusion coefficient of a free particle under random impulses, D = kT / (m λ (1 − α)).
pub fn ri_diffusion_coefficient(kt: f64, m: f64, lambda: f64, alpha: f64) -> f64 {
    kt / (m * lambda * (1.0 - alpha))
}

/// The random-impulse rate that gives diffusion coefficient `d`: λ = kT / (m D (1 − α)),
/// the inverse of [`ri_diffusion_coefficient`], so a scene can be set from a measured D.
pub fn ri_rate_from_diffusion(d: f64, kt: f64, m: f64, alpha: f64) -> f64 {
    kt / (m * d * (1.0 - alpha))
}

/// The mass that gives diffusion coefficient `d` at rate `lambda`: m = kT / (λ D (1 − α)),
/// the other inverse of [`ri_diffusion_coefficient`], for raising λ at fixed D towards the
/// overdamped (Brownian) limit.
pub fn ri_mass_from_diffusion(d: f64, kt: f64, lambda: f64, alpha: f64) -> f64 {
    kt / (lambda * d * (1.0 - alpha))
}

/// Long-time self-diffusion of Brownian hard spheres without hydrodynamic interactions,
/// D_L / D0 = 1 − 2.10 φ to first order in the volume fraction φ (Cichocki & Felderhof,
/// 1988); only a low-φ reference.
pub fn brownian_hard_sphere_long_time_diffusion(phi: f64) -> f64 {
    1.0 - 2.10 * phi
}

/// Mean squared displacement of a free particle under random impulses,
/// 6 D [t − τ (1 − e^(−t/τ))] = 6 D τ φ(t/τ) with φ(x) = x − 1 + e^(−x). φ is summed as its
/// series for small x, where the closed form cancels to nothing (at x = 1e-10 it has no
/// correct digit).
pub fn ri_msd(t: f64, d: f64, tau: f64) -> f64 {
    let x = t / tau;
    let phi = if x < 0.1 {
        // φ(x) = Σ_{k≥2} (−x)^k / k!; 12 terms leave a relative error below 1e-18 at x < 0.1.
        let mut term = 0.5 * x * x;
        let mut sum = term;
        for k in 3..=13 {
            term *= -x / k as f64;
            sum += term;
        }
        sum
    } else {
        x + (-x).exp_m1()
    };
    6.0 * d * tau * phi
}

/// Velocity autocorrelation ⟨v(0)·v(t)⟩ = (3 kT / m) e^(−λ (1 − α) t) of a free particle under
/// random impulses (for t ≥ 0).
pub fn ri_velocity_autocorrelation(t: f64, kt: f64, m: f64, lambda: f64, alpha: f64) -> f64 {
    3.0 * kt / m * (-t / ri_relaxation_time(lambda, alpha)).exp()
}

/// The Kolmogorov–Smirnov statistic D = sup |F_n(x) − F(x)| of `samples` against the
/// continuous distribution function `cdf`. NaN samples are a caller error (they sort last
/// and are compared as such).
pub fn ks_statistic(samples: &[f64], cdf: impl Fn(f64) -> f64) -> f64 {
    let mut sorted = samples.to_vec();
    sorted.sort_by(f64::total_cmp);
    let n = sorted.len() as f64;
    sorted
        .iter()
        .enumerate()
        .map(|(i, &x)| {
            let f = cdf(x);
            // The empirical CDF jumps from i/n to (i + 1)/n at the (i + 1)-th smallest sample.
            ((i + 1) as f64 / n - f).max(f - i as f64 / n)
        })
        .fold(0.0, f64::max)
}

/// The critical value of D at significance `alpha` for `n` samples: c(α) / (√n + 0.12 +
/// 0.11/√n) with c(α) = √(−ln(α/2) / 2), Stephens' (1970) approximation to the exact
/// distribution, good to about 1% for n ≥ 5 and the α used in tests (≤ 0.2). A correct
/// sampler exceeds it with probability about α.
pub fn ks_critical(n: usize, alpha: f64) -> f64 {
    let c = (-(0.5 * alpha).ln() / 2.0).sqrt();
    let rn = (n as f64).sqrt();
    c / (rn + 0.12 + 0.11 / rn)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::tps::rng::{keyed_rng, uniform01, DrawKind, NO_PARTNER};

    const ETAS: [f64; 6] = [0.0, 0.05, 0.1, 0.25, 0.4, 0.49];

    #[test]
    fn enskog_rate_through_the_virial_gives_one_plus_four_eta_g() {
        // Γ = 4ρσ²g√(πkT/m) into Z = 1 + (√π/6)σΓ√(m/kT) gives 1 + (4π/6)ρσ³g = 1 + 4ηg,
        // for any σ, m, kT.
        for (sigma, m, kt) in [(1.0, 1.0, 1.0), (0.3, 2.0, 0.7), (2.5, 0.1, 4.0)] {
            for eta in ETAS {
                let rho = number_density_from_eta(eta, sigma);
                let gamma = enskog_collision_rate(rho, sigma, kt, m);
                let z = z_from_collision_rate(gamma, sigma, m, kt);
                let expected = 1.0 + 4.0 * eta * contact_value(eta);
                assert!((z - expected).abs() < 1e-12 * expected, "η = {eta}");
                let tau = enskog_mean_free_time(rho, sigma, kt, m);
                if eta > 0.0 {
                    assert!((tau * gamma - 1.0).abs() < 1e-15);
                }
            }
        }
    }

    #[test]
    fn carnahan_starling_is_consistent_with_its_contact_value() {
        // The virial route for hard spheres, Z = 1 + 4ηg(σ⁺), holds for the CS pair.
        for eta in ETAS {
            let z = carnahan_starling_z(eta);
            assert!((z - (1.0 + 4.0 * eta * contact_value(eta))).abs() < 1e-13 * z);
        }
        assert_eq!(carnahan_starling_z(0.0), 1.0);
        assert_eq!(contact_value(0.0), 1.0);
    }

    #[test]
    fn carnahan_starling_reproduces_the_exact_low_density_virial_coefficients() {
        // Exact hard-sphere virial series: Z = 1 + 4η + 10η² + 18.365η³ + …; CS has 18 for
        // the third. So (Z − 1)/η → B2 = 4 and (Z − 1 − 4η)/η² → B3 = 10 as η → 0.
        let eta = 1e-4;
        let z = carnahan_starling_z(eta);
        assert!(((z - 1.0) / eta - 4.0).abs() < 20.0 * eta);
        let eta = 1e-3;
        let z = carnahan_starling_z(eta);
        assert!(((z - 1.0 - 4.0 * eta) / (eta * eta) - 10.0).abs() < 30.0 * eta);
    }

    #[test]
    fn enskog_rate_at_low_density_is_the_boltzmann_rate() {
        // Dilute gas: Γ = √2 π σ² ρ ⟨v⟩ with the Maxwell mean speed ⟨v⟩ = √(8kT/(πm))
        // (√2⟨v⟩ is the mean relative speed, πσ² the cross-section).
        let (sigma, kt, m) = (0.8, 1.5, 3.0);
        let rho = number_density_from_eta(1e-9, sigma);
        let mean_speed = (8.0 * kt / (PI * m)).sqrt();
        let boltzmann = 2f64.sqrt() * PI * sigma * sigma * rho * mean_speed;
        let gamma = enskog_collision_rate(rho, sigma, kt, m);
        assert!((gamma / boltzmann - 1.0).abs() < 1e-8);
    }

    #[test]
    fn packing_fraction_and_density_round_trip() {
        // 1000 unit spheres in a cube of edge 10: η = π/6 · 1000/1000.
        assert!((packing_fraction(1000, 1000.0, 1.0) - PI / 6.0).abs() < 1e-15);
        for eta in ETAS {
            let rho = number_density_from_eta(eta, 0.7);
            let eta2 = packing_fraction(1_000_000, 1_000_000.0 / rho, 0.7);
            assert!((eta2 - eta).abs() < 1e-15);
        }
    }

    #[test]
    fn random_impulse_msd_limits() {
        let (kt, m, lambda, alpha) = (1.3, 0.4, 5.0, 0.2);
        let d = ri_diffusion_coefficient(kt, m, lambda, alpha);
        let tau = ri_relaxation_time(lambda, alpha);
        assert!((ri_rate_from_diffusion(d, kt, m, alpha) - lambda).abs() < 1e-14 * lambda);
        // Ballistic: MSD = (3kT/m) t² (1 − x/3 + O(x²)), x = t/τ.
        for x in [1e-10, 1e-6, 1e-3] {
            let t = x * tau;
            let ratio = ri_msd(t, d, tau) / (3.0 * kt / m * t * t);
            assert!(
                (ratio - (1.0 - x / 3.0)).abs() < 4e-15 + x * x,
                "x = {x}: {ratio}"
            );
        }
        // Diffusive: MSD = 6Dt (1 − 1/x + e^(−x)/x), so within τ/t of 6Dt.
        for x in [1e3, 1e6] {
            let t = x * tau;
            let ratio = ri_msd(t, d, tau) / (6.0 * d * t);
            assert!((ratio - (1.0 - 1.0 / x)).abs() < 1e-13, "x = {x}: {ratio}");
        }
        // The series and the closed form agree where they meet (x = 0.1).
        let below = ri_msd(0.1 * tau * (1.0 - 1e-15), d, tau);
        let above = ri_msd(0.1 * tau, d, tau);
        assert!((below - above).abs() < 1e-12 * above);
    }

    #[test]
    fn random_impulse_vacf_integrates_to_the_diffusion_coefficient() {
        // Green–Kubo: D = (1/3) ∫₀^∞ ⟨v(0)·v(t)⟩ dt, and MSD'' = 2⟨v(0)·v(t)⟩.
        let (kt, m, lambda, alpha) = (0.9, 2.0, 3.0, -0.3);
        let d = ri_diffusion_coefficient(kt, m, lambda, alpha);
        let tau = ri_relaxation_time(lambda, alpha);
        let (steps, t_max) = (40_000, 40.0 * tau);
        let h = t_max / steps as f64;
        // Simpson's rule; the tail beyond 40τ is e^-40 of the total.
        let c = |t| ri_velocity_autocorrelation(t, kt, m, lambda, alpha);
        let mut s = c(0.0) + c(t_max);
        for k in 1..steps {
            s += if k % 2 == 1 { 4.0 } else { 2.0 } * c(k as f64 * h);
        }
        let integral = s * h / 3.0;
        assert!((integral / 3.0 / d - 1.0).abs() < 1e-10);
        for t in [0.1 * tau, tau, 3.0 * tau] {
            let dt = 1e-3 * tau;
            let second = (ri_msd(t + dt, d, tau) - 2.0 * ri_msd(t, d, tau)
                + ri_msd(t - dt, d, tau))
                / (dt * dt);
            assert!((second / (2.0 * c(t)) - 1.0).abs() < 1e-5, "t = {t}");
        }
    }

    #[test]
    fn ks_statistic_exact_cases() {
        let uniform = |u: f64| u.clamp(0.0, 1.0);
        // One sample at 1/2: the empirical CDF is off by 1/2 on either side of it.
        assert!((ks_statistic(&[0.5], uniform) - 0.5).abs() < 1e-15);
        // Samples at the midpoints (i − 1/2)/n, in any order: D = 1/(2n).
        let n = 50;
        let mut mids: Vec<f64> = (1..=n).map(|i| (i as f64 - 0.5) / n as f64).collect();
        mids.reverse();
        assert!((ks_statistic(&mids, uniform) - 0.5 / n as f64).abs() < 1e-15);
        // All samples at 0.9: D = 0.9.
        assert!((ks_statistic(&[0.9; 10], uniform) - 0.9).abs() < 1e-15);
    }

    #[test]
    fn ks_accepts_uniform_samples_and_rejects_skewed_ones() {
        let n = 5000;
        let mut rng = keyed_rng(11, DrawKind::Custom(1), 0, NO_PARTNER, 0);
        let u: Vec<f64> = (0..n).map(|_| uniform01(&mut rng)).collect();
        let uniform = |x: f64| x.clamp(0.0, 1.0);
        assert!(ks_statistic(&u, uniform) < ks_critical(n, 0.001));
        // u^1.5 is not uniform: its CDF is x^(2/3), off by up to 4/27 ≈ 0.148 (at x = 8/27),
        // far above the critical 1.95/√5000 ≈ 0.028.
        let skewed: Vec<f64> = u.iter().map(|x| x.powf(1.5)).collect();
        assert!(ks_statistic(&skewed, uniform) > ks_critical(n, 0.001));
        // Stephens' formula against tabulated asymptotic values: c(0.05) = 1.358,
        // c(0.01) = 1.628.
        let big = 1_000_000;
        let rn = (big as f64).sqrt();
        assert!((ks_critical(big, 0.05) * rn - 1.358).abs() < 2e-3);
        assert!((ks_critical(big, 0.01) * rn - 1.628).abs() < 2e-3);
    }
}
