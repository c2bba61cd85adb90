//! Shared helpers of the TPS integration tests: scenes from text, runs, independent
//! geometry checks from the particle states, and a few distributions.
#![allow(dead_code)]

use std::cell::RefCell;
use std::rc::Rc;

use glam::DVec3;
use tps_devs::devs::{Engine, Observer, PortId, Time};
use tps_devs::scene::{parse_scene, Scene};
use tps_devs::tps::msg::{EventKind, Msg, PhysicsRecord, TetherEnd, NONE};
use tps_devs::tps::rng::{keyed_rng, standard_normal3, uniform01, DrawKind};
use tps_devs::tps::run::{Provenance, RunStats, TpsRun};
use tps_devs::tps::world::Space;

/// Parses scene text, panicking with the scene error.
pub fn scene(text: &str) -> Scene {
    match parse_scene(text, "test.toml") {
        Ok(s) => s,
        Err(e) => panic!("scene does not validate: {e}\n{text}"),
    }
}

pub fn start(scene: &Scene) -> TpsRun {
    TpsRun::new(scene.system.build("TPS"), Engine::Sequential, false).unwrap()
}

pub fn time(t: f64) -> Time {
    Time::new(t).unwrap()
}

pub fn stats(run: &mut TpsRun) -> RunStats {
    run.stats(Provenance::default())
}

/// A small deterministic random source for building scenes in tests.
pub struct TestRng {
    seed: u64,
    n: u64,
}

impl TestRng {
    pub fn new(seed: u64) -> TestRng {
        TestRng { seed, n: 0 }
    }
    pub fn uniform(&mut self) -> f64 {
        self.n += 1;
        uniform01(&mut keyed_rng(
            self.seed,
            DrawKind::Custom(77),
            self.n,
            0,
            0,
        ))
    }
    pub fn normal3(&mut self) -> DVec3 {
        self.n += 1;
        standard_normal3(&mut keyed_rng(
            self.seed,
            DrawKind::Custom(78),
            self.n,
            0,
            0,
        ))
    }
}

pub fn fmt3(v: DVec3) -> String {
    format!("[{:?}, {:?}, {:?}]", v.x, v.y, v.z)
}

/// TOML of one explicit particle.
pub fn particle(species: &str, x: DVec3, v: DVec3) -> String {
    format!(
        "[[particles]]\nspecies = \"{species}\"\nposition = {}\nvelocity = {}\n\n",
        fmt3(x),
        fmt3(v)
    )
}

pub fn tether(a: usize, b: usize, length: f64) -> String {
    format!("[[tethers]]\na = {a}\nb = {b}\nlength = {length:?}\n\n")
}

/// Positions of all particles at `t` (which must not lie before the last event).
pub fn positions(run: &TpsRun, t: Time) -> Vec<DVec3> {
    run.responder()
        .particles()
        .iter()
        .map(|p| p.traj.at(t))
        .collect()
}

/// Kinetic energy, momentum and Σ m|v| of the mobile particles, from the particle states.
pub fn kinetics(run: &TpsRun) -> (f64, DVec3, f64) {
    let mut e = 0.0;
    let mut p = DVec3::ZERO;
    let mut s = 0.0;
    let w = run.responder().world();
    for q in run.responder().particles() {
        if q.present && w.inv_mass(q.species) > 0.0 {
            let m = w.mass(q.species);
            e += 0.5 * m * q.traj.v.length_squared();
            p += m * q.traj.v;
            s += m * q.traj.v.length();
        }
    }
    (e, p, s)
}

/// The worst geometric violations at time `t`, measured from the particle states alone.
#[derive(Clone, Copy, Debug, Default)]
pub struct Geometry {
    /// Largest (d_b − |Δx|) / d_b over all present pairs.
    pub overlap: f64,
    /// Largest (|Δx| − d_t) / d_t over all tethers.
    pub tether_excess: f64,
    /// Largest distance by which a particle's surface lies beyond a wall.
    pub wall_excess: f64,
    /// Largest number of tethers on a particle minus its valence (only for particles
    /// without static tethers), and the largest tether count seen.
    pub valence_excess: i64,
    pub max_links: usize,
}

impl Geometry {
    pub fn merge(&mut self, o: Geometry) {
        self.overlap = self.overlap.max(o.overlap);
        self.tether_excess = self.tether_excess.max(o.tether_excess);
        self.wall_excess = self.wall_excess.max(o.wall_excess);
        self.valence_excess = self.valence_excess.max(o.valence_excess);
        self.max_links = self.max_links.max(o.max_links);
    }
}

/// Checks every pair (O(N²): keep N in the hundreds), every tether and every wall at `t`.
pub fn geometry(run: &TpsRun, t: Time) -> Geometry {
    let r = run.responder();
    let w = r.world();
    let parts = r.particles();
    let x = positions(run, t);
    let mut g = Geometry {
        overlap: f64::NEG_INFINITY,
        tether_excess: f64::NEG_INFINITY,
        wall_excess: f64::NEG_INFINITY,
        valence_excess: i64::MIN,
        max_links: 0,
    };
    for i in 0..parts.len() {
        if !parts[i].present {
            continue;
        }
        for j in i + 1..parts.len() {
            if !parts[j].present
                || (w.inv_mass(parts[i].species) == 0.0 && w.inv_mass(parts[j].species) == 0.0)
            {
                continue;
            }
            let d = w.pair(parts[i].species, parts[j].species).blocking;
            if d > 0.0 {
                let sep = w.separation(x[i], x[j]).length();
                g.overlap = g.overlap.max((d - sep) / d);
            }
        }
        for l in &parts[i].links {
            let other = match l.tether.other {
                TetherEnd::Particle(j) => x[j as usize],
                TetherEnd::Anchor(a) => a,
            };
            let sep = w.separation(x[i], other).length();
            g.tether_excess = g
                .tether_excess
                .max((sep - l.tether.length) / l.tether.length);
        }
        let sp = &w.species[parts[i].species as usize];
        if parts[i].links.iter().all(|l| l.dynamic) {
            g.valence_excess = g
                .valence_excess
                .max(parts[i].links.len() as i64 - sp.valence as i64);
        }
        g.max_links = g.max_links.max(parts[i].links.len());
        let rad = sp.radius;
        let beyond = match w.space {
            Space::Box { size, periodic } => (0..3)
                .filter(|&a| !periodic[a])
                .map(|a| (rad - x[i][a]).max(x[i][a] + rad - size[a]))
                .fold(f64::NEG_INFINITY, f64::max),
            Space::Sphere { center, radius } => (x[i] - center).length() + rad - radius,
        };
        g.wall_excess = g.wall_excess.max(beyond);
    }
    g
}

/// Runs to `t_end`, checking the geometry at `samples` equally spaced times (and at the
/// start); returns the worst of all.
pub fn run_checking(run: &mut TpsRun, t_end: f64, samples: usize) -> Geometry {
    let mut worst = geometry(run, run.now());
    for k in 1..=samples {
        let t = time(t_end * k as f64 / samples as f64);
        run.run_until(t, |_| {}).unwrap();
        worst.merge(geometry(run, t));
    }
    worst
}

/// Every physics record the responder emits, in emission order, with its time.
#[derive(Clone, Default)]
pub struct Records(pub Rc<RefCell<Vec<(f64, PhysicsRecord)>>>);

impl Observer<Msg> for Records {
    fn on_output(&mut self, t: Time, _model: u32, _port: PortId, msg: &Msg) {
        if let Msg::Physics(r) = msg {
            self.0.borrow_mut().push((t.as_f64(), *r));
        }
    }
}

/// Attaches a [`Records`] observer to the run (it sees only responder outputs that are
/// physics records; other models emit none).
pub fn record(run: &mut TpsRun) -> Records {
    let rec = Records::default();
    run.extra = Some(Box::new(rec.clone()));
    rec
}

pub fn is_pair(r: &PhysicsRecord, kind: EventKind) -> bool {
    r.kind == kind && r.ids[1] != NONE
}

/// erf by its everywhere-convergent positive series
/// erf(x) = (2/√π) e^(−x²) Σ_n 2^n x^(2n+1) / (1·3·…·(2n+1)), with no cancellation, so it
/// is accurate to rounding for the x a test meets (|x| ≤ 10).
pub fn erf(x: f64) -> f64 {
    if x < 0.0 {
        return -erf(-x);
    }
    if x > 10.0 {
        return 1.0;
    }
    let mut term = x;
    let mut sum = x;
    let mut n = 0.0;
    while term > 1e-17 * sum {
        n += 1.0;
        term *= 2.0 * x * x / (2.0 * n + 1.0);
        sum += term;
    }
    2.0 / std::f64::consts::PI.sqrt() * (-x * x).exp() * sum
}

/// The Maxwell–Boltzmann speed distribution function at kT for mass m:
/// F(v) = erf(u/√2) − √(2/π) u e^(−u²/2), u = v / √(kT/m).
pub fn maxwell_speed_cdf(v: f64, kt: f64, m: f64) -> f64 {
    let u = v / (kt / m).sqrt();
    erf(u / 2f64.sqrt()) - (2.0 / std::f64::consts::PI).sqrt() * u * (-0.5 * u * u).exp()
}

/// Mean and standard error of the mean of `xs` (samples taken as independent).
pub fn mean_se(xs: &[f64]) -> (f64, f64) {
    let n = xs.len() as f64;
    let mean = xs.iter().sum::<f64>() / n;
    let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0);
    (mean, (var / n).sqrt())
}
