//! Long-time self-diffusion D_L of crowded hard spheres, measured two ways on the same
//! systems: event-driven TPS with random impulses (rate λ raised at fixed free diffusion
//! D0, towards the overdamped limit) and the time-stepped Brownian baseline of [`super::bd`].
//!
//! Units: σ = 1, D0 = 1, kT = 1, so the Brownian time σ²/D0 is 1. D_L comes from the slope of
//! the mean squared displacement between two lags, not from MSD/6t: the slope drops the
//! short-time offset (the ballistic start, the cage), which MSD/6t carries for a long time.

use std::time::Instant;

use glam::DVec3;

use super::bd::BrownianBox;
use crate::devs::Engine;
use crate::scene::parse_scene;
use crate::tps::run::TpsRun;
use crate::tps::theory;

/// The system and the sampling of one D_L measurement.
#[derive(Clone, Debug, PartialEq)]
pub struct DiffusionSetup {
    /// Volume fraction φ = N π σ³ / (6 V).
    pub phi: f64,
    pub n: usize,
    pub seed: u64,
    /// Simulated time run before sampling starts.
    pub warmup: f64,
    /// Simulated time sampled.
    pub duration: f64,
    /// Time between position samples.
    pub sample_dt: f64,
    /// The two lags (in samples) whose MSD difference gives the slope.
    pub lags: (usize, usize),
}

/// Free diffusion coefficient, kT and RI memory of every diffusion scene.
pub const D0: f64 = 1.0;
const KT: f64 = 1.0;
const ALPHA: f64 = 0.0;

/// A measured D_L/D0 with its standard error and what it cost.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Measured {
    pub d_ratio: f64,
    pub stat_error: f64,
    /// TPS: physics events; BD: attempted moves.
    pub events: u64,
    pub seconds: f64,
    /// BD: the fraction of moves rejected (NaN for TPS).
    pub rejected: f64,
    /// The smallest pair distance seen at any sample, relative to σ (1 = touching).
    pub min_distance: f64,
}

impl DiffusionSetup {
    pub fn box_len(&self) -> f64 {
        let rho = theory::number_density_from_eta(self.phi, 1.0);
        (self.n as f64 / rho).cbrt()
    }

    fn samples(&self) -> usize {
        (self.duration / self.sample_dt).round() as usize
    }

    fn check(&self) -> Result<(), String> {
        let k = self.samples();
        if !(self.lags.0 < self.lags.1 && self.lags.1 < k) {
            return Err(format!(
                "lags {:?} must satisfy l1 < l2 < {k} samples",
                self.lags
            ));
        }
        Ok(())
    }

    /// A periodic box of N spheres (σ = 1) at φ with random impulses at rate λ, the mass
    /// chosen so that D0 = kT / (m λ (1 − α)) stays 1.
    pub fn ri_scene(&self, lambda: f64) -> String {
        let m = theory::ri_mass_from_diffusion(D0, KT, lambda, ALPHA);
        let l = self.box_len();
        format!(
            "# Crowded Brownian hard spheres: phi = {phi}, D0 = {D0}, lambda = {lambda}.\n\
             seed = {seed}\n[space]\nbox = [{l:?}, {l:?}, {l:?}]\nperiodic = [true, true, true]\n\n\
             [[species]]\nname = \"A\"\nradius = 0.5\nmass = {m:?}\n\
             ri = {{ rate = {lambda:?}, alpha = {ALPHA:?}, kt = {KT:?} }}\n\n\
             [[generate]]\nspecies = \"A\"\ncount = {n}\nkt = {KT:?}\n",
            phi = self.phi,
            seed = self.seed,
            n = self.n,
        )
    }

    /// The start positions every method shares (those of the RI scene, which do not
    /// depend on λ).
    pub fn start_positions(&self) -> Result<Vec<DVec3>, String> {
        let s = parse_scene(&self.ri_scene(1.0), "<diffusion scene>").map_err(|e| e.to_string())?;
        Ok(s.system.particles.iter().map(|p| p.position).collect())
    }
}

/// D_L/D0 of the TPS RI gas at rate λ.
pub fn tps_diffusion(setup: &DiffusionSetup, lambda: f64) -> Result<Measured, String> {
    setup.check()?;
    let wall = Instant::now();
    let scene =
        parse_scene(&setup.ri_scene(lambda), "<diffusion scene>").map_err(|e| e.to_string())?;
    let mut run = TpsRun::new(scene.system.build("TPS"), Engine::Sequential, false)
        .map_err(|e| e.to_string())?;
    let start = run.now();
    let mut samples = Vec::with_capacity(setup.samples() + 1);
    let mut min_distance = f64::INFINITY;
    for k in 0..=setup.samples() {
        let t = start.plus(setup.warmup + k as f64 * setup.sample_dt);
        run.run_until(t, |_| {}).map_err(|e| e.to_string())?;
        let r = run.responder();
        let x: Vec<DVec3> = (0..r.particles().len())
            .map(|i| r.unwrapped(i, t))
            .collect();
        if k == setup.samples() {
            min_distance = min_pair_distance(&x, setup.box_len());
        }
        samples.push(x);
    }
    let events = run.physics_events();
    let (d, se) = long_time_diffusion(&samples, setup.sample_dt, setup.lags);
    Ok(Measured {
        d_ratio: d / D0,
        stat_error: se / D0,
        events,
        seconds: wall.elapsed().as_secs_f64(),
        rejected: f64::NAN,
        min_distance,
    })
}

/// D_L/D0 of the Brownian-dynamics baseline at time step `dt` (which must divide the
/// sample interval).
pub fn bd_diffusion(setup: &DiffusionSetup, dt: f64) -> Result<Measured, String> {
    setup.check()?;
    let per_sample = (setup.sample_dt / dt).round() as usize;
    if per_sample == 0
        || ((per_sample as f64 * dt) - setup.sample_dt).abs() > 1e-9 * setup.sample_dt
    {
        return Err(format!(
            "BD step {dt} must divide the sample interval {}",
            setup.sample_dt
        ));
    }
    let warm_steps = (setup.warmup / dt).round() as usize;
    let wall = Instant::now();
    let mut bd = BrownianBox::new(
        &setup.start_positions()?,
        setup.box_len(),
        1.0,
        D0,
        setup.seed,
    )?;
    for _ in 0..warm_steps {
        bd.step(dt);
    }
    let mut samples = Vec::with_capacity(setup.samples() + 1);
    for k in 0..=setup.samples() {
        if k > 0 {
            for _ in 0..per_sample {
                bd.step(dt);
            }
        }
        samples.push(bd.positions().to_vec());
    }
    let (d, se) = long_time_diffusion(&samples, setup.sample_dt, setup.lags);
    let min_distance = min_pair_distance(bd.positions(), setup.box_len());
    Ok(Measured {
        d_ratio: d / D0,
        stat_error: se / D0,
        events: bd.attempts,
        seconds: wall.elapsed().as_secs_f64(),
        rejected: bd.rejections as f64 / bd.attempts as f64,
        min_distance,
    })
}

/// D from unwrapped positions sampled every `h`: per particle, the slope
/// (⟨|Δx(l2 h)|²⟩ − ⟨|Δx(l1 h)|²⟩) / (6 (l2 − l1) h), averaged over all time origins; then
/// the mean over particles and its standard error (particles are nearly independent; their
/// spread includes the noise of each one's own average).
pub fn long_time_diffusion(samples: &[Vec<DVec3>], h: f64, lags: (usize, usize)) -> (f64, f64) {
    let n = samples.first().map_or(0, |s| s.len());
    let msd = |i: usize, l: usize| {
        let origins = samples.len() - l;
        (0..origins)
            .map(|o| (samples[o + l][i] - samples[o][i]).length_squared())
            .sum::<f64>()
            / origins as f64
    };
    let per: Vec<f64> = (0..n)
        .map(|i| (msd(i, lags.1) - msd(i, lags.0)) / (6.0 * (lags.1 - lags.0) as f64 * h))
        .collect();
    mean_and_standard_error(&per)
}

/// Mean and standard error of the mean.
pub fn mean_and_standard_error(x: &[f64]) -> (f64, f64) {
    let n = x.len() as f64;
    let mean = x.iter().sum::<f64>() / n;
    let var = x.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0);
    (mean, (var / n).sqrt())
}

/// Smallest minimum-image distance between two of `x` in a cubic periodic box.
pub fn min_pair_distance(x: &[DVec3], l: f64) -> f64 {
    let mut m = f64::INFINITY;
    for i in 0..x.len() {
        for j in i + 1..x.len() {
            let d = x[j] - x[i];
            m = m.min((d - (d / l).round() * l).length());
        }
    }
    m
}

/// The D_L reference at φ: Cichocki–Felderhof's 1 − 2.10φ where first order in φ holds
/// (φ ≤ 0.1), else none (the suites then use their most converged run).
pub fn theory_reference(phi: f64) -> Option<f64> {
    (phi <= 0.1 + 1e-12).then(|| theory::brownian_hard_sphere_long_time_diffusion(phi))
}
