//! Stability on stiff and extreme scenes (issue 6, item 2; DESIGN "Measuring", Stability):
//! mass ratio 10^4, size ratio 20, taut tethers, grazing and simultaneous collisions,
//! coordinates around 1e6, inelastic collisions, very high random-impulse rates, and the
//! cases that wait for missing features (growing radii, a start time of 1e9, the TC model).
//!
//! Each case asserts, on the scene in `scenes/stiff/`:
//! - no NaN or infinity in any particle state (position, velocity, start time);
//! - overlap within a stated tolerance, both as the run saw it (`max_overlap`, measured at
//!   every blocking collision) and by an independent pairwise check of the final states,
//!   which also checks walls and tethers;
//! - tether excess (`max_tether_excess`) within a stated tolerance;
//! - time advances: a bound on transitions at one instant (the kernel's livelock bound is
//!   lowered to it, so a zero-time livelock fails fast) and simulated time that grows;
//! - energy conserved where it must be (e = 1, no RI, elastic walls).
//!
//! Rounding budget used by the tolerances. A position is `x0 + v (t − t0)`; evaluating it
//! and the separation of two of them costs a few ulps of the coordinates, ulp(x) ≈ 2.2e-16
//! |x|. The contact time is the cancellation-free root, so the separation at the predicted
//! contact misses d by a few ulps of the coordinates as well. In a box of side ≤ 64 that is
//! ≤ 64 × 2.2e-16 × (a few) ≈ 1e-13 absolute; a relative overlap tolerance of 1e-11 for
//! d ≥ 0.5 is then 50× above the rounding budget and far below any physical overlap (a
//! skipped collision overlaps by O(v dt), i.e. O(0.1)).
//!
//! Energy: an elastic impulse conserves kinetic energy for any unit normal, so only the
//! rounding of the velocity updates moves it, a few ulps of the pair's energy per event.
//! As a random walk that is about √n × 4e-16 relative after n events (1e5 events:
//! 1.3e-13); the bound 1e-12 is the "~1e-12 relative", 8× that estimate, and grows
//! like √n beyond 1e5 events. Measured, the drift was not a random walk: it grew linearly
//! and upwards (mass ratio: 7.9e-14 after 1e5 events, 2.3e-12 after 3e6; taut chains:
//! 4.1e-13 after 2e5, 6.8e-12 after 3e6, beyond the bound). Per event, from the trace:
//! +5.6e-18 of the energy per blocking collision and −1.6e-18 per tether collision (z = 119
//! and −29 over 1e5 each), from the impulse taking Δx/|Δx| as exactly unit, whose |n|² − 1
//! is biased. The impulse law now divides by |n|²: mass ratio 1.9e-14 after 1e5 and
//! 5.7e-13 after 3e6; taut chains 1.7e-13 after 2e5 and 3.1e-12 after 3e6, within the
//! bound. A smaller bias is left (+6e-19 and +1.1e-18 per blocking and tether collision,
//! z = 15 and 28), from the rounding of the velocity updates.
//!
//! - the sector engine, at 2 and 3 threads, commits the sequential physics trace
//!   (`sector_matches_sequential`, over each case's first events); where it is cheap, a
//!   case also checks that 1 and 8 subvolumes commit the same trace.

use std::path::PathBuf;

use glam::DVec3;
use tps_devs::devs::{DevsError, Engine, Time};
use tps_devs::scene::{load_scene, Scene};
use tps_devs::tps::msg::TetherEnd;
use tps_devs::tps::run::{Provenance, RunStats, TpsRun};
use tps_devs::tps::sector::{SectorOptions, SectorRun};
use tps_devs::tps::world::Wall;

fn scene_path(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("scenes/stiff")
        .join(name)
}

fn scene(name: &str) -> Scene {
    load_scene(&scene_path(name)).unwrap_or_else(|e| panic!("{e}"))
}

/// A sequential run of `s` with `dims` subvolumes, keeping the trace bytes, with the
/// livelock bound lowered to `bound` transitions at one instant.
fn start(s: &Scene, dims: [usize; 3], bound: u64) -> TpsRun {
    let root = s.system.build_with_subvolumes("TPS", dims).unwrap();
    let mut r = TpsRun::new(root, Engine::Sequential, true).unwrap();
    r.sim.set_livelock_bound(bound);
    r
}

/// Steps until simulated time passes `until` or `max_events` physics events happened.
fn run_to(r: &mut TpsRun, until: f64, max_events: u64) -> Result<(), DevsError> {
    let until = Time::new(until).unwrap();
    let target = r.physics_events() + max_events;
    while r.sim.next_time() <= until && r.physics_events() < target {
        if !r.step()? {
            break;
        }
    }
    Ok(())
}

/// The trace bytes so far: records of 73 bytes (16 of time, kind, two u32 ids, 6 f64).
fn trace_bytes(r: &mut TpsRun) -> Vec<u8> {
    let mut bytes = Vec::new();
    r.trace.write_bytes(&mut bytes).unwrap();
    assert_eq!(bytes.len() % 73, 0);
    bytes
}

/// The largest number of physics records (collisions of every kind, impulses) at one
/// instant.
fn max_physics_at_one_instant(r: &mut TpsRun) -> usize {
    let bytes = trace_bytes(r);
    let (mut best, mut run, mut last) = (0, 0, None);
    for rec in bytes.chunks(73) {
        if rec[16] > 3 {
            continue; // not a physics event (attachment, loading, restitution, ...)
        }
        let t = &rec[..16];
        if last == Some(t) {
            run += 1;
        } else {
            run = 1;
            last = Some(t);
        }
        best = best.max(run);
    }
    best
}

/// Tolerances of the independent check of a state.
#[derive(Clone, Copy, Debug)]
struct Tol {
    /// Pair overlap (d − |Δx|) / d.
    overlap: f64,
    /// Tether excess (|Δx| − d_t) / d_t.
    tether: f64,
    /// Wall penetration, as a length.
    wall: f64,
}

/// What the independent check found.
#[derive(Clone, Copy, Debug, Default)]
struct Found {
    overlap: f64,
    tether: f64,
    wall: f64,
}

/// Checks the state at the run's current time: every particle finite, no pair overlapping,
/// no particle through a wall, no tether stretched, each beyond its tolerance.
fn check_state(r: &TpsRun, tol: Tol, what: &str) -> Found {
    let t = r.now();
    let resp = r.responder();
    let w = resp.world();
    let ps = resp.particles();
    // Growing radii (compression): every length at its scale now.
    let scale = w.growth(t).scale;
    let mut found = Found::default();
    let mut x = Vec::with_capacity(ps.len());
    for (i, p) in ps.iter().enumerate() {
        let ok = p.traj.x0.is_finite() && p.traj.v.is_finite() && p.traj.t0.as_f64().is_finite();
        assert!(ok, "{what}: particle {i} is not finite: {:?}", p.traj);
        let xi = p.traj.at(t);
        assert!(xi.is_finite(), "{what}: particle {i} at {xi}");
        x.push(xi);
    }
    for i in 0..ps.len() {
        if !ps[i].present {
            continue;
        }
        let ri = w.species[ps[i].species as usize].radius * scale;
        for wall in &w.walls {
            let pen = match *wall {
                Wall::Plane { axis, high, at } => {
                    if high {
                        x[i][axis] + ri - at
                    } else {
                        at - (x[i][axis] - ri)
                    }
                }
                Wall::SphereInside { center, radius } => (x[i] - center).length() + ri - radius,
            };
            found.wall = found.wall.max(pen);
            assert!(
                pen <= tol.wall,
                "{what}: particle {i} at {} is {pen:e} through {wall:?}",
                x[i]
            );
        }
        for j in i + 1..ps.len() {
            if !ps[j].present {
                continue;
            }
            let d = w.pair(ps[i].species, ps[j].species).blocking * scale;
            let dist = w.separation(x[i], x[j]).length();
            let ov = (d - dist) / d;
            found.overlap = found.overlap.max(ov);
            assert!(
                ov <= tol.overlap,
                "{what}: particles {i} and {j} overlap by {ov:e} of d = {d} at t = {}",
                t.as_f64()
            );
        }
        for l in &ps[i].links {
            let (other, d_t) = (l.tether.other, l.tether.length);
            let dist = match other {
                TetherEnd::Particle(j) => w.separation(x[i], x[j as usize]).length(),
                TetherEnd::Anchor(p) => w.separation(x[i], p).length(),
            };
            let ex = (dist - d_t) / d_t;
            found.tether = found.tether.max(ex);
            assert!(
                ex <= tol.tether,
                "{what}: tether of {i} ({other:?}) stretched by {ex:e} of d_t = {d_t}"
            );
        }
    }
    found
}

/// Asserts the run's own diagnostics and prints them with the independent findings.
fn check_stats(s: &RunStats, found: Found, tol: Tol, what: &str) {
    println!(
        "{what}: events {} (pairs {}, tethers {}, walls {}, impulses {}), sim_time {:?}, \
         energy_drift {:?}, momentum_drift {:?}, max_overlap {:e}, max_tether_excess {:e}, \
         max_events_at_one_instant {}, stale {}, wall {:.3} s, final check {found:?}",
        s.events,
        s.collisions,
        s.tether_collisions,
        s.wall_collisions,
        s.impulses,
        s.sim_time,
        s.energy_drift,
        s.momentum_drift,
        s.max_overlap,
        s.max_tether_excess,
        s.max_events_at_one_instant,
        s.stale_collisions,
        s.wall_seconds
    );
    assert!(
        s.max_overlap <= tol.overlap,
        "{what}: max_overlap {:e} beyond {:e}",
        s.max_overlap,
        tol.overlap
    );
    assert!(
        s.max_tether_excess <= tol.tether,
        "{what}: max_tether_excess {:e} beyond {:e}",
        s.max_tether_excess,
        tol.tether
    );
    assert!(
        s.kinetic_energy.is_some_and(f64::is_finite),
        "{what}: kinetic energy {:?}",
        s.kinetic_energy
    );
}

fn stats(r: &mut TpsRun) -> RunStats {
    r.stats(Provenance::default())
}

/// Relative energy drift bound of an elastic run of `events` events (see the module
/// comment): 1e-12 up to 1e5 events, growing like √n beyond.
fn energy_bound(events: u64) -> f64 {
    1e-12 * (events as f64 / 1e5).sqrt().max(1.0)
}

/// The elastic cases share this: run `max_events` physics events (or to `until`), then
/// assert the state, the diagnostics, that simulated time reached `min_time`, and energy
/// conservation.
fn elastic_case(
    name: &str,
    until: f64,
    max_events: u64,
    min_time: f64,
    bound: u64,
    tol: Tol,
) -> (TpsRun, RunStats) {
    let s = scene(name);
    let mut r = start(&s, [1, 1, 1], bound);
    run_to(&mut r, until, max_events).unwrap_or_else(|e| panic!("{name}: {e}"));
    let found = check_state(&r, tol, name);
    let st = stats(&mut r);
    check_stats(&st, found, tol, name);
    let t = st.sim_time.expect("finite time");
    assert!(
        t >= min_time,
        "{name}: time reached only {t} after {} events (wanted {min_time})",
        st.events
    );
    let drift = st.energy_drift.expect("finite energy drift");
    assert!(
        drift.abs() <= energy_bound(st.events),
        "{name}: energy drift {drift:e} after {} events",
        st.events
    );
    (r, st)
}

/// Rounding tolerances for scenes whose coordinates stay below 64 (module comment).
const TIGHT: Tol = Tol {
    overlap: 1e-11,
    tether: 1e-11,
    wall: 1e-12,
};

/// Transitions at one instant allowed in an ordinary scene: each physics event costs a
/// handful of transitions (subvolume, responder, tracker, subvolume again), so 10^4 is
/// hundreds of events at one instant, far above what a random scene produces and far
/// below the kernel's default TPS bound of 10^7.
const INSTANT_BOUND: u64 = 10_000;

/// Same physics trace with 1 and with 8 subvolumes, up to time `until`.
fn decomposition_independent(name: &str, until: f64) {
    let s = scene(name);
    let hash = |dims| {
        let mut r = start(&s, dims, INSTANT_BOUND);
        r.run_until(Time::new(until).unwrap(), |_| {}).unwrap();
        (stats(&mut r).trace_hash, r.physics_events())
    };
    let (one, n) = hash([1, 1, 1]);
    let (eight, m) = hash([2, 2, 2]);
    assert!(n > 1000, "{name}: only {n} events");
    assert_eq!((one, n), (eight, m), "{name}: 1 vs 8 subvolumes differ");
}

/// The sector engine at 2 and 3 threads commits exactly the sequential physics trace over
/// the first `events` physics events of `name` (DESIGN's trace contract), whatever mode
/// (windows or serial rounds) it chooses for the scene.
fn sector_matches_sequential(name: &str, events: u64) {
    sector_matches_sequential_on(name, &scene(name), events);
}

fn sector_matches_sequential_on(name: &str, s: &Scene, events: u64) {
    let mut seq = TpsRun::new(s.system.build("TPS"), Engine::Sequential, false).unwrap();
    seq.run_events(events, |_| {}).unwrap();
    let want = stats(&mut seq);
    assert!(
        want.events >= events.min(1000),
        "{name}: only {} events",
        want.events
    );
    for threads in [2, 3] {
        let o = SectorOptions {
            threads: Some(threads),
            ..Default::default()
        };
        let mut par = SectorRun::new(&s.system, &o, false)
            .unwrap_or_else(|e| panic!("{name}: sector engine refused: {e}"));
        par.run_events(events, |_| {})
            .unwrap_or_else(|e| panic!("{name}: sector engine at {threads} threads: {e}"));
        let got = par.stats(Provenance::default());
        let mode = got.parallel.as_ref().map(|p| p.mode.clone());
        assert_eq!(
            (got.events, &got.trace_hash),
            (want.events, &want.trace_hash),
            "{name}: sector engine at {threads} threads ({mode:?}) vs sequential"
        );
    }
}

// Event budgets keep the CI part well under a second per case. The minimum simulated
// times are a quarter of what these scenes reach (measured: mass ratio ~110 events per
// unit time, size ratio ~50, taut chains ~3.6e7): a run whose clock crawls far behind its
// event count has time standing (nearly) still.

#[test]
fn mass_ratio_ten_thousand() {
    let (_, st) = elastic_case(
        "mass_ratio.toml",
        f64::INFINITY,
        100_000,
        100_000.0 / 110.0 / 4.0,
        INSTANT_BOUND,
        TIGHT,
    );
    assert!(st.collisions > 30_000, "too few pair collisions: {st:?}");
    sector_matches_sequential("mass_ratio.toml", 20_000);
}

#[test]
fn size_ratio_twenty() {
    let (_, st) = elastic_case(
        "size_ratio.toml",
        f64::INFINITY,
        30_000,
        30_000.0 / 50.0 / 4.0,
        INSTANT_BOUND,
        TIGHT,
    );
    assert!(st.collisions > 5_000, "too few pair collisions: {st:?}");
    sector_matches_sequential("size_ratio.toml", 10_000);
    // (No 8-subvolume check: cubes of side 15 are too small for the big-big contact
    // distance 10, and the detector refuses them.)
}

#[test]
fn taut_tether_chains() {
    // d_t − d_b = 1e-6: a pair rattles across its shell about 10^6 times per unit time.
    let (_, st) = elastic_case(
        "taut_chains.toml",
        f64::INFINITY,
        200_000,
        200_000.0 / 3.6e7 / 4.0,
        INSTANT_BOUND,
        TIGHT,
    );
    assert!(st.tether_collisions > 50_000, "{st:?}");
    decomposition_independent("taut_chains.toml", 1e-4);
    sector_matches_sequential("taut_chains.toml", 20_000);
}

/// The impact parameter of grazing pair k as the f64 positions hold it: the distance of
/// the partner's centre from the mover's line (the mover moves along +x).
fn impact_parameter(s: &Scene, k: usize) -> f64 {
    let (a, b) = (s.system.particles[2 * k], s.system.particles[2 * k + 1]);
    assert_eq!(a.velocity, DVec3::X);
    let off = b.position - a.position;
    (off.y * off.y + off.z * off.z).sqrt()
}

#[test]
fn grazing_collisions() {
    let name = "grazing.toml";
    let s = scene(name);
    // First pass only (t < 15: the movers cross their partners near t = 6 and reach no
    // wall before t = 35), so each pair's outcome is its own grazing collision.
    let mut r = start(&s, [1, 1, 1], 1_000);
    run_to(&mut r, 15.0, 10_000).unwrap();
    let mut collided = vec![false; s.system.n() / 2];
    for rec in trace_bytes(&mut r).chunks(73) {
        if rec[16] == 0 {
            let a = u32::from_le_bytes(rec[17..21].try_into().unwrap()) as usize;
            let b = u32::from_le_bytes(rec[21..25].try_into().unwrap()) as usize;
            assert_eq!((a % 2, b), (0, a + 1), "only the pairs meet");
            collided[a / 2] = true;
        }
    }
    for (k, &hit) in collided.iter().enumerate() {
        // A collision must happen iff the impact parameter is below d = 1, except within
        // the band where rounding decides. The blocking law's discriminant b² − a c is
        // formed from terms of size |Δx|² |Δv|² and cancels down to (d² − b²)|Δv|², so it
        // resolves 1 − b only to about ε |Δx|² / d² at the separation |Δx| the pair was
        // predicted from: up to about 3 here (a neighbour cell), i.e. 2e-15. The band,
        // 1e-13, allows for the few roundings of each term and the offset written in
        // decimal. (Measured: a miss by 1.8e-15 of d collides.)
        let b = impact_parameter(&s, k);
        println!("grazing pair {k}: 1 - b = {:e}, collided {hit}", 1.0 - b);
        if (1.0 - b).abs() > 1e-13 {
            assert_eq!(hit, b < 1.0, "pair {k}: impact parameter 1 - {:e}", 1.0 - b);
        }
    }
    let found = check_state(&r, TIGHT, name);
    check_stats(&stats(&mut r), found, TIGHT, name);
    // Then the whole run: everything bounces around the box for a while.
    let (mut r, st) = elastic_case(name, 400.0, 50_000, 390.0, 1_000, TIGHT);
    println!(
        "grazing: max physics at one instant {}",
        max_physics_at_one_instant(&mut r)
    );
    assert!(st.collisions >= 16, "{st:?}");
    sector_matches_sequential(name, 2_000);
}

#[test]
fn lattice_rows_simultaneous_head_on() {
    let name = "lattice_rows.toml";
    let (mut r, st) = elastic_case(name, 400.0, 100_000, 390.0, 100_000, TIGHT);
    let most = max_physics_at_one_instant(&mut r);
    println!("lattice rows: max physics at one instant {most}");
    // 36 rows of 3 pairs meet at t = 1: all 108 collisions at one instant.
    assert!(most >= 108, "only {most} events at one instant");
    // Binary-fraction data: equal-mass head-on exchanges and wall reversals are exact.
    for (i, p) in r.responder().particles().iter().enumerate() {
        assert_eq!(p.traj.v.x.abs(), 0.5, "particle {i}: {:?}", p.traj);
        assert_eq!(
            (p.traj.v.y, p.traj.v.z),
            (0.0, 0.0),
            "particle {i}: {:?}",
            p.traj
        );
    }
    assert_eq!(st.energy_drift, Some(0.0));
    decomposition_independent(name, 40.0);
    sector_matches_sequential(name, 20_000);
}

#[test]
fn lattice_cross_simultaneous() {
    let name = "lattice_cross.toml";
    let (mut r, _) = elastic_case(name, 400.0, 100_000, 390.0, 100_000, TIGHT);
    let most = max_physics_at_one_instant(&mut r);
    println!("lattice cross: max physics at one instant {most}");
    assert!(most >= 50, "only {most} events at one instant");
    sector_matches_sequential(name, 20_000);
}

#[test]

fn lattice_cross_decomposition_independent() {
    // These runs used to part at t = 14: the first bag of collisions held (212, 215) with 8
    // subvolumes but not with one, because a subvolume kept only one of a particle's
    // simultaneous events (its least among those whose contact point it owns), so which
    // one depended on the cubes. Subvolumes now file every event at a slot's earliest time
    // (`Subvolume::scan`), and the traces agree to t = 40.
    decomposition_independent("lattice_cross.toml", 40.0);
}

/// ulp(1e6) = 1.2e-10 and ulp(2e6) = 2.3e-10: positions, separations and contact times
/// carry a few of those, so overlaps of ~1e-9 of d = 1 are rounding. 1e-8 is 40 ulps of a
/// coordinate; a skipped collision would overlap by O(0.1). Walls: 1e-8 of length likewise.
const FAR: Tol = Tol {
    overlap: 1e-8,
    tether: 1e-8,
    wall: 1e-8,
};

#[test]
fn coordinates_around_a_million() {
    // Measured ~550 events per unit time.
    let (_, st) = elastic_case(
        "far_sphere.toml",
        f64::INFINITY,
        50_000,
        50_000.0 / 550.0 / 4.0,
        INSTANT_BOUND,
        FAR,
    );
    assert!(st.collisions > 10_000, "{st:?}");
    decomposition_independent("far_sphere.toml", 20.0);
    sector_matches_sequential("far_sphere.toml", 20_000);
}

#[test]

fn coordinates_around_two_million_in_a_box() {
    // The gas expands from the corner, so few events are pair collisions and most
    // transitions are cell crossings far from the origin: the physics must hold there (how
    // fast is a benchmark's question, not a test's).
    let (_, st) = elastic_case(
        "far_corner.toml",
        f64::INFINITY,
        1_000,
        0.0,
        INSTANT_BOUND,
        FAR,
    );
    assert_eq!(st.events, 1_000, "{st:?}");
    sector_matches_sequential("far_corner.toml", 1_000);
}

/// An inelastic run (e = 0.5, no RI): run to `until` within `max_events`; time must reach
/// `until`, energy must only fall, and nothing may overlap or stand still.
fn inelastic_case(name: &str, until: f64, max_events: u64) {
    let s = scene(name);
    let mut r = start(&s, [1, 1, 1], INSTANT_BOUND);
    let mut energy = stats(&mut r).kinetic_energy.unwrap();
    let e0 = energy;
    // Step in slices of simulated time, checking the state between them.
    let slices = 10;
    for k in 1..=slices {
        let t = until * k as f64 / slices as f64;
        let left = max_events.saturating_sub(r.physics_events());
        run_to(&mut r, t, left).unwrap_or_else(|e| panic!("{name}: {e}"));
        let found = check_state(&r, TIGHT, name);
        let st = stats(&mut r);
        check_stats(&st, found, TIGHT, name);
        let now = st.kinetic_energy.unwrap();
        // Inelastic impulses only remove energy: it may rise by rounding alone.
        assert!(
            now <= energy * (1.0 + 1e-12),
            "{name}: kinetic energy rose from {energy} to {now} by t = {}",
            r.now().as_f64()
        );
        energy = now;
        assert!(
            r.sim.next_time().as_f64() > t,
            "{name}: time stood still at t = {} after {} events (kinetic energy {now:e} of \
             {e0}; wanted t = {t})",
            r.now().as_f64(),
            r.physics_events()
        );
    }
    sector_matches_sequential(name, 20_000);
}

#[test]
fn inelastic_dilute_in_a_closed_box() {
    // Haff's law: collisions per particle grow only like log t once the gas has cooled,
    // so 200 particles reach t = 200 in well under 4e5 events unless they collapse.
    inelastic_case("inelastic_dilute.toml", 200.0, 400_000);
}

#[test]
fn inelastic_collapse_in_a_closed_box() {
    // Packing fraction 0.21. At t = 37.718 particle 188 slides along the top wall over
    // particle 332, which touches the low x wall: the three contacts collide at that one
    // instant, each collision shrinking the normal approaches by about half. Once an
    // approach was down to the rounding of Δx·Δv (1e-18 against |Δv| = 8e-3) its sign was
    // noise and the collisions went on without end (a Livelock after 1.7e6 events at that
    // instant). The blocking law now leaves a contact alone whose approach is below that
    // resolution (physics::predict_blocking), and the run goes on.
    inelastic_case("inelastic.toml", 200.0, 400_000);
}

#[test]
fn inelastic_collapse_with_loading() {
    inelastic_case("inelastic_loading.toml", 200.0, 400_000);
}

#[test]
fn very_high_random_impulse_rate() {
    let name = "ri_high_rate.toml";
    let s = scene(name);
    let mut r = start(&s, [1, 1, 1], INSTANT_BOUND);
    // λ = 1e4 per particle, 200 particles: 2e6 impulses per unit time; to t = 0.05.
    let t_end = 0.05;
    run_to(&mut r, t_end, 400_000).unwrap_or_else(|e| panic!("{name}: {e}"));
    let found = check_state(&r, TIGHT, name);
    let st = stats(&mut r);
    check_stats(&st, found, TIGHT, name);
    let t = st.sim_time.unwrap();
    assert!(t >= t_end * 0.999, "{name}: time reached only {t}");
    // Impulses: Poisson with mean 200 λ t = 1e5; 5 standard deviations (1.6e3).
    let expected = 200.0 * 1e4 * t;
    assert!(
        (st.impulses as f64 - expected).abs() < 5.0 * expected.sqrt(),
        "{name}: {} impulses, expected {expected}",
        st.impulses
    );
    // α = 0 redraws every velocity from Maxwell–Boltzmann, so the kinetic temperature is a
    // mean of 600 squared standard normals: relative standard deviation √(2/600) = 0.058;
    // 5 of them is 0.29.
    let kt = st.kinetic_temperature.unwrap();
    assert!((kt - 1.0).abs() < 0.29, "{name}: kinetic temperature {kt}");
    // Free-particle mean squared displacement 6D[t − τ(1 − e^(−t/τ))], D = 1e-4, τ = 1e-4:
    // collisions hardly matter over a displacement of 0.005. The sample mean over 200
    // particles has relative standard deviation about √(2/600) = 0.058 (3 Gaussian axes
    // each); 5 of them is 0.29.
    let (d, tau) = (1e-4, 1e-4);
    let msd = 6.0 * d * (t - tau * (1.0 - (-t / tau).exp()));
    let got = st.mean_squared_displacement.unwrap();
    assert!(
        (got - msd).abs() < 0.29 * msd,
        "{name}: MSD {got:e}, theory {msd:e}"
    );
    sector_matches_sequential(name, 50_000);
}

// Cases that need features the crate does not have yet. Each scene is written in
// `scenes/stiff/` with a proposed key; the test loads and runs it and fails until the
// feature exists.

/// Packing fraction of the run's particles at its current time (radii at their scale).
fn packing_fraction(r: &TpsRun) -> f64 {
    let w = r.responder().world();
    let s = w.growth(r.now()).scale;
    let vol: f64 = r
        .responder()
        .particles()
        .iter()
        .map(|p| {
            4.0 / 3.0 * std::f64::consts::PI * (w.species[p.species as usize].radius * s).powi(3)
        })
        .sum();
    vol / w.space.volume()
}

#[test]
fn compression_towards_jamming() {
    let name = "jamming_ls.toml";
    let s = scene(name);
    let stop = s.system.world.compression.expect("a compression").stop;
    let mut r = start(&s, [1, 1, 1], INSTANT_BOUND);
    // Halfway, checked on the way: growing, nothing overlapping.
    run_to(&mut r, stop.as_f64() / 2.0, 5_000_000).unwrap_or_else(|e| panic!("{name}: {e}"));
    let half = packing_fraction(&r);
    check_state(&r, TIGHT, name);
    assert!(half > 0.3 && half < 0.6, "{name}: eta {half} halfway");
    // Then past the stop, where the radii stay at η = 0.60 (a dense glassy packing).
    run_to(&mut r, stop.as_f64() + 1.0, 5_000_000).unwrap_or_else(|e| panic!("{name}: {e}"));
    let found = check_state(&r, TIGHT, name);
    let st = stats(&mut r);
    check_stats(&st, found, TIGHT, name);
    let eta = packing_fraction(&r);
    println!(
        "{name}: eta {half} at t = {}, {eta} at t = {}",
        stop.as_f64() / 2.0,
        r.now().as_f64()
    );
    assert!(
        r.sim.next_time() > stop,
        "{name}: time stood still at {} before the stop at {}",
        r.now().as_f64(),
        stop.as_f64()
    );
    assert!(eta >= 0.60 - 1e-12, "{name}: reached only eta = {eta}");
    // The sector engine runs it in serial rounds, says so, and commits the same trace.
    let o = SectorOptions {
        threads: Some(2),
        ..Default::default()
    };
    let mut par = SectorRun::new(&s.system, &o, false).unwrap();
    par.run_events(20_000, |_| {}).unwrap();
    let ps = par.stats(Provenance::default());
    let mode = &ps.parallel.as_ref().unwrap().mode;
    assert!(mode.starts_with("serial: compression"), "{mode}");
    let root = s.system.build("TPS");
    let mut seq = TpsRun::new(root, Engine::Sequential, false).unwrap();
    seq.run_events(20_000, |_| {}).unwrap();
    assert_eq!(
        stats(&mut seq).trace_hash,
        ps.trace_hash,
        "{name}: sector vs sequential"
    );
}

#[test]
fn compression_is_validated() {
    let text = std::fs::read_to_string(scene_path("jamming_ls.toml")).unwrap();
    let bad = |from: &str, to: &str, key: &str| {
        let t = text.replace(from, to);
        let err = tps_devs::scene::parse_scene(&t, "jamming_ls.toml").unwrap_err();
        assert_eq!(err.key, key, "{err}");
        assert_eq!(err.file, "jamming_ls.toml");
    };
    bad(
        "growth_rate = 0.01",
        "growth_rate = -0.01",
        "compression.growth_rate",
    );
    bad(
        "growth_rate = 0.01",
        "growth_rate = nan",
        "compression.growth_rate",
    );
    bad(
        "target_eta = 0.60",
        "target_eta = 0.2",
        "compression.target_eta",
    );
    bad(
        "target_eta = 0.60",
        "target_eta = 0.75",
        "compression.target_eta",
    );
    bad(
        "[space]",
        "[loading]\nrestitution_time = 0.01\n[space]",
        "compression",
    );
}

#[test]
fn compression_in_a_walled_box() {
    // The jamming gas without periodic axes, grown to η = 0.5: the walls close in on the
    // growing spheres at v ± ṙ.
    let name = "jamming_ls.toml (walled, to 0.5)";
    let text = std::fs::read_to_string(scene_path("jamming_ls.toml"))
        .unwrap()
        .replace("periodic = [true, true, true]", "")
        .replace("target_eta = 0.60", "target_eta = 0.50");
    let s = tps_devs::scene::parse_scene(&text, name).unwrap();
    let stop = s.system.world.compression.unwrap().stop;
    let mut r = start(&s, [1, 1, 1], INSTANT_BOUND);
    run_to(&mut r, stop.as_f64() + 1.0, 3_000_000).unwrap_or_else(|e| panic!("{name}: {e}"));
    let found = check_state(&r, TIGHT, name);
    let st = stats(&mut r);
    check_stats(&st, found, TIGHT, name);
    assert!(st.wall_collisions > 1000, "{st:?}");
    assert!(r.sim.next_time() > stop, "{name}: time stood still");
    let eta = packing_fraction(&r);
    assert!(eta >= 0.50 - 1e-12, "{name}: reached only eta = {eta}");
}

#[test]
fn simulated_time_offset_1e9() {
    let (r, _) = elastic_case(
        "time_offset_1e9.toml",
        f64::INFINITY,
        50_000,
        10.0,
        INSTANT_BOUND,
        TIGHT,
    );
    assert!(r.now().as_f64() >= 1e9, "the run did not start at 1e9");
    sector_matches_sequential("time_offset_1e9.toml", 20_000);
}

#[test]
fn inelastic_collapse_tc_model() {
    inelastic_case("inelastic_tc.toml", 200.0, 400_000);
    // Only a scene with `tc` keeps per-particle collision times.
    let plain = start(&scene("inelastic.toml"), [1, 1, 1], INSTANT_BOUND);
    assert!(plain.responder().export().1.last_collision.is_empty());
    let tc = start(&scene("inelastic_tc.toml"), [1, 1, 1], INSTANT_BOUND);
    assert_eq!(tc.responder().export().1.last_collision.len(), 400);
}

/// The TC model keeps more energy than plain e = 0.5 (collisions within t_c of another
/// are elastic), and with t_c beyond any gap between collisions it is exactly elastic.
#[test]
fn tc_model_makes_close_collisions_elastic() {
    let energy_after = |tc: Option<f64>, until: f64| {
        let mut s = scene("inelastic.toml");
        std::sync::Arc::make_mut(&mut s.system.world).tc = tc;
        let mut r = start(&s, [1, 1, 1], INSTANT_BOUND);
        let e0 = stats(&mut r).kinetic_energy.unwrap();
        run_to(&mut r, until, 1_000_000).unwrap();
        let st = stats(&mut r);
        (st.kinetic_energy.unwrap() / e0, st.events)
    };
    let (plain, _) = energy_after(None, 5.0);
    let (tc, _) = energy_after(Some(1e-2), 5.0);
    let (all, n) = energy_after(Some(1e9), 5.0);
    println!("kinetic energy at t = 5 of its start: e = 0.5 {plain}, t_c = 1e-2 {tc}, t_c = 1e9 {all} ({n} events)");
    assert!(plain < tc && tc < 1.0, "plain {plain}, tc {tc}");
    // Only each particle's first collision is inelastic with t_c = 1e9.
    assert!(all > tc, "all {all}, tc {tc}");
}

#[test]
fn tc_key_is_validated() {
    let text = std::fs::read_to_string(scene_path("inelastic_tc.toml")).unwrap();
    for bad in ["-1e-5", "nan", "inf"] {
        let t = text.replace("tc = 1e-5", &format!("tc = {bad}"));
        let err = tps_devs::scene::parse_scene(&t, "inelastic_tc.toml").unwrap_err();
        assert_eq!(
            (err.file.as_str(), err.key.as_str()),
            ("inelastic_tc.toml", "tc"),
            "{err}"
        );
        assert!(!err.reason.is_empty(), "{err}");
    }
    let t = text.replace("tc = 1e-5", "tc = 0.0");
    assert_eq!(
        tps_devs::scene::parse_scene(&t, "x.toml")
            .unwrap()
            .system
            .world
            .tc,
        Some(0.0)
    );
}

// Long versions, run with `cargo test --release -- --ignored`.

#[test]
#[ignore = "long: 3e6 events"]
fn long_mass_ratio_ten_thousand() {
    elastic_case(
        "mass_ratio.toml",
        f64::INFINITY,
        3_000_000,
        3e6 / 110.0 / 4.0,
        INSTANT_BOUND,
        TIGHT,
    );
}

#[test]
#[ignore = "long: 3e6 events"]
fn long_taut_tether_chains() {
    elastic_case(
        "taut_chains.toml",
        f64::INFINITY,
        3_000_000,
        3e6 / 3.6e7 / 4.0,
        INSTANT_BOUND,
        TIGHT,
    );
}

#[test]
#[ignore = "long: to t = 1e4"]
fn long_inelastic_collapse() {
    inelastic_case("inelastic_dilute.toml", 1e4, 5_000_000);
}

#[test]
#[ignore = "long: to t = 1e4"]
fn long_inelastic_collapse_with_loading() {
    inelastic_case("inelastic_loading.toml", 1e4, 5_000_000);
}

#[test]

fn grazing_collisions_predicted_from_far_away() {
    let name = "grazing_far.toml";
    let s = scene(name);
    let mut r = start(&s, [1, 1, 1], 1_000);
    // The movers reach their partners near t = 1e4 and the far walls only after 2e6.
    run_to(&mut r, 2e4, 1_000).unwrap();
    let mut collided = vec![false; s.system.n() / 2];
    for rec in trace_bytes(&mut r).chunks(73) {
        if rec[16] == 0 {
            let a = u32::from_le_bytes(rec[17..21].try_into().unwrap()) as usize;
            collided[a / 2] = true;
        }
    }
    // Coordinates near 1e3 resolve the impact parameter to ~1e-13, so every pair with
    // 1 − b ≥ 1e-10 must collide (the same band as grazing_collisions, 1e-13, would hold
    // if the discriminant were formed as |Δv|² d² − |Δx × Δv|², which does not cancel).
    let mut missed = Vec::new();
    for (k, &hit) in collided.iter().enumerate() {
        let b = impact_parameter(&s, k);
        println!(
            "far grazing pair {k}: 1 - b = {:e}, collided {hit}",
            1.0 - b
        );
        if !hit {
            missed.push((k, 1.0 - b));
        }
    }
    // Coordinates stay below 1.2e4, where an ulp is 1.8e-12: positions and separations
    // carry ~1e-11 absolute; 1e-10 of d = 1 is 10x that. Measured max_overlap: 3.1e-9
    // (pair 2, 1 − b = 1e-7), 1700 ulps: with |Δx| = 1e4, b² − a c is the difference of
    // two numbers near 1e8 and comes out 1.937e-7 instead of 2.000e-7 (pairs 4 and 5:
    // exactly 0, so they collide at closest approach, overlapping by all of 1 − b). The
    // same root with the discriminant formed as a d² − |Δx × Δv|² overlaps by ≤ 3e-15.
    let tol = Tol {
        overlap: 1e-10,
        tether: 1e-10,
        wall: 1e-10,
    };
    let found = check_state(&r, tol, name);
    check_stats(&stats(&mut r), found, tol, name);
    assert!(missed.is_empty(), "{name}: grazes missed: {missed:?}");
}

/// The compact PNT scene with loading (restitution time 0.001) and `seed`, run to t = 400.
/// Vesicles (mass 1) and synapsin (0.25) in a sphere, tethered by binding and docking:
/// loading meets tethers. Seed 3 used to stand still at t = 162.78: a docked vesicle loaded
/// with a neighbour was pulled out of its group by its anchor tether, re-loaded with it at
/// once, and so on at ever shorter intervals (a Zeno sequence). Tethers now pull a loaded
/// member's group whole (`Responder::body_group`). About 8 s a seed here.
fn pnt_with_loading(seed: u64) {
    let what = format!("pnt + loading, seed {seed}");
    let text = include_str!("../scenes/pnt-compact.toml").replace(
        "seed = 1",
        &format!("seed = {seed}\n[loading]\nrestitution_time = 0.001"),
    );
    let s = tps_devs::scene::parse_scene(&text, "pnt-compact.toml + loading").unwrap();
    let mut r = start(&s, [1, 1, 1], INSTANT_BOUND);
    run_to(&mut r, 400.0, 10_000_000).unwrap_or_else(|e| panic!("{what}: {e}"));
    assert!(
        r.sim.next_time().as_f64() > 400.0,
        "{what}: stopped at t = {}",
        r.now().as_f64()
    );
    let found = check_state(&r, TIGHT_PNT, &what);
    check_stats(&stats(&mut r), found, TIGHT_PNT, &what);
    sector_matches_sequential_on(&what, &s, 20_000);
}

#[test]
fn loading_in_the_pnt_scene() {
    pnt_with_loading(3);
}

#[test]
#[ignore = "long: five seeds, about 45 s"]
fn loading_in_the_pnt_scene_seeds_1_to_5() {
    for seed in 1..=5 {
        pnt_with_loading(seed);
    }
}

/// Coordinates up to 500 nm: ulp(500) = 1.1e-13, so a few ulps of d = 25..40 is ~1e-14
/// relative; 1e-11 keeps the same 1000× margin as [`TIGHT`].
const TIGHT_PNT: Tol = Tol {
    overlap: 1e-11,
    tether: 1e-11,
    wall: 1e-10,
};

/// A pair turning on a taut tether with e = 0.9 collapses onto it (its retractions come e
/// times sooner each time, ~180 of them, then time creeps by rounding: measured, 2e6
/// events advanced it by 2e-9), and so does a particle running round the inside of a
/// sphere wall (which, before the tether law's discriminant was b² − a c, left its
/// compartment at the collapse). Without `tc` the run must stop with an error that names
/// the particles and `tc`, not creep on or break its walls; with `tc` they go on turning
/// with time advancing.
fn collapse_is_reported_and_the_tc_model_resolves_it(name: &str, who: &str, collapse_at: f64) {
    let s = scene(name);
    let mut r = start(&s, [1, 1, 1], INSTANT_BOUND);
    let err = run_to(&mut r, 50.0, 200_000).expect_err("the collapse must stop the run");
    match &err {
        DevsError::Stalled { time, reason, .. } => {
            let msg = err.to_string();
            assert!(reason.contains(who) && reason.contains("`tc`"), "{msg}");
            // The collapse point of the scene: after it only rounding moves time.
            assert!((time.as_f64() - collapse_at).abs() < 1e-4, "{msg}");
        }
        e => panic!("{name}: wanted a stalled run, got {e}"),
    }
    assert!(
        r.physics_events() < 200_000,
        "reported only after {} events",
        r.physics_events()
    );
    check_state(&r, TIGHT, name);

    let mut s = s;
    std::sync::Arc::make_mut(&mut s.system.world).tc = Some(1e-3);
    let mut r = start(&s, [1, 1, 1], INSTANT_BOUND);
    let e0 = stats(&mut r).kinetic_energy.unwrap();
    run_to(&mut r, 50.0, 2_000_000).unwrap_or_else(|e| panic!("{name} with tc: {e}"));
    assert!(
        r.sim.next_time().as_f64() > 50.0,
        "time crept: t = {}",
        r.now()
    );
    check_state(&r, TIGHT, name);
    let st = stats(&mut r);
    assert!(st.max_tether_excess < TIGHT.tether, "{st:?}");
    // Inelastic until t_c takes over: energy lost, never gained.
    let e1 = st.kinetic_energy.unwrap();
    assert!(e1 < e0 && e1 > 0.0, "energy {e0} -> {e1}");
    sector_matches_sequential_on(name, &s, 20_000);
}

#[test]
fn taut_tether_collapse_is_reported_and_the_tc_model_resolves_it() {
    collapse_is_reported_and_the_tc_model_resolves_it(
        "tether_collapse.toml",
        "particles 0 and 1",
        23.4582452,
    );
}

#[test]
fn sphere_wall_collapse_is_reported_and_the_tc_model_resolves_it() {
    collapse_is_reported_and_the_tc_model_resolves_it(
        "sphere_collapse.toml",
        "particle 0 and its tether anchor or sphere wall",
        46.2732,
    );
}
