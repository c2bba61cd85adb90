//! Conservation laws of elastic TPS scenes without random impulses, checked from the stats
//! and independently from the particle states: kinetic energy always, momentum in periodic
//! scenes, angular momentum about the centre of a spherical compartment, immovable particles
//! that never move, and no overlap or wall penetration at many sample times.
//!
//! Tolerances. Every collision changes velocities by one impulse computed in f64, so energy
//! and momentum change by rounding only, ~1e-16 relative per event; over 1e5 events that
//! is a random walk of ~1e-16·√1e5 ≈ 3e-14 (worst case linear: 1e-11). 1e-10 relative is
//! the bound and sits above both, while a wrong impulse (a wrong mass, a lost
//! factor of (1 + e), a wrong normal) changes energy by O(1) in one event. Geometry: a
//! predicted contact lands on the contact distance to a few ulps (physics.rs tests 1e-12
//! relative), so 1e-9 relative separates rounding from a missed collision, which lets
//! particles pass into each other by O(σ).

mod tps_support;

use glam::DVec3;
use tps_support::*;

/// Overlap, tether excess (relative) and wall excess (absolute, in σ ≈ 1 units) allowed.
const GEOM_TOL: f64 = 1e-9;
const CONSERVATION_TOL: f64 = 1e-10;

fn header(seed: u64, space: &str) -> String {
    format!("seed = {seed}\n\n[space]\n{space}\n\n")
}

fn species(name: &str, radius: f64, mass: f64) -> String {
    format!("[[species]]\nname = \"{name}\"\nradius = {radius:?}\nmass = {mass:?}\n\n")
}

fn generate(species: &str, count: usize, kt: f64) -> String {
    format!("[[generate]]\nspecies = \"{species}\"\ncount = {count}\nkt = {kt:?}\n\n")
}

/// Periodic box with three species: radii 0.2, 0.5, 1.0 and masses 0.01, 1, 100 (a mass
/// ratio of 10^4), η ≈ 0.15.
fn periodic_mixed(seed: u64) -> String {
    header(
        seed,
        "box = [12.0, 12.0, 12.0]\nperiodic = [true, true, true]",
    ) + &species("B", 1.0, 100.0)
        + &species("A", 0.5, 1.0)
        + &species("C", 0.2, 0.01)
        + &generate("B", 30, 1.0)
        + &generate("A", 150, 1.0)
        + &generate("C", 100, 1.0)
}

/// Walled (non-periodic) box with immovable obstacles and two mobile species.
fn walled_box_with_obstacles(seed: u64) -> String {
    let mut s = header(seed, "box = [10.0, 9.0, 11.0]")
        + "[[species]]\nname = \"O\"\nradius = 1.0\nimmovable = true\n\n"
        + &species("A", 0.4, 1.0)
        + &species("H", 0.6, 20.0);
    for x in [
        [3.0, 3.0, 3.0],
        [7.0, 3.0, 3.0],
        [5.0, 6.0, 5.5],
        [3.0, 6.0, 8.0],
        [7.0, 6.0, 8.0],
        [1.0, 1.0, 5.5],
    ] {
        s += &particle("O", DVec3::from_array(x), DVec3::ZERO);
    }
    s + &generate("H", 20, 1.0) + &generate("A", 150, 1.5)
}

/// A spherical compartment off the origin, with an immovable particle at its centre.
fn sphere_compartment(seed: u64) -> String {
    header(seed, "sphere = { radius = 5.5, center = [1.0, -2.0, 3.0] }")
        + "[[species]]\nname = \"O\"\nradius = 1.2\nimmovable = true\n\n"
        + &species("A", 0.4, 1.0)
        + &species("H", 0.8, 30.0)
        + &particle("O", DVec3::new(1.0, -2.0, 3.0), DVec3::ZERO)
        + &generate("H", 10, 1.0)
        + &generate("A", 120, 1.0)
}

struct Checked {
    geometry: Geometry,
    stats: tps_devs::tps::run::RunStats,
    energy: (f64, f64),
    momentum: (DVec3, DVec3, f64),
    angular: Option<(DVec3, DVec3, f64)>,
    immovable_moved: f64,
}

/// Runs `text` to simulated time `t_end`, sampling geometry and conserved quantities.
fn check(text: &str, t_end: f64, samples: usize) -> Checked {
    let sc = scene(text);
    let mut run = start(&sc);
    let center = match sc.system.world.space {
        tps_devs::tps::world::Space::Sphere { center, .. } => Some(center),
        _ => None,
    };
    let angular = |run: &tps_devs::tps::run::TpsRun, t| {
        let x = positions(run, t);
        let mut l = DVec3::ZERO;
        let mut scale = 0.0;
        for (p, x) in run.responder().particles().iter().zip(x) {
            let w = run.responder().world();
            if w.inv_mass(p.species) > 0.0 {
                let m = w.mass(p.species) * (x - center.unwrap()).cross(p.traj.v);
                l += m;
                scale += m.length();
            }
        }
        (l, scale)
    };
    let (e0, p0, _) = kinetics(&run);
    let l0 = center.map(|_| angular(&run, run.now()));
    let fixed: Vec<(usize, DVec3)> = run
        .responder()
        .particles()
        .iter()
        .enumerate()
        .filter(|(_, p)| run.responder().world().inv_mass(p.species) == 0.0)
        .map(|(i, p)| (i, p.traj.at(run.now())))
        .collect();
    let mut worst = geometry(&run, run.now());
    let mut moved: f64 = 0.0;
    let mut worst_l: Option<(DVec3, DVec3, f64)> = None;
    for k in 1..=samples {
        let t = time(t_end * k as f64 / samples as f64);
        run.run_until(t, |_| {}).unwrap();
        worst.merge(geometry(&run, t));
        let parts = run.responder().particles();
        for &(i, x0) in &fixed {
            moved = moved.max((parts[i].traj.at(t) - x0).length());
            moved = moved.max(parts[i].traj.v.length());
        }
        if let Some((la, sa)) = l0 {
            let (l, s) = angular(&run, t);
            let dev = (l - la).length() / sa.max(s);
            if worst_l.map_or(true, |w| dev > w.2) {
                worst_l = Some((la, l, dev));
            }
        }
    }
    let (e1, p1, scale) = kinetics(&run);
    Checked {
        geometry: worst,
        stats: stats(&mut run),
        energy: (e0, e1),
        momentum: (p0, p1, scale),
        angular: worst_l,
        immovable_moved: moved,
    }
}

fn assert_elastic(name: &str, c: &Checked, min_events: u64) {
    let s = &c.stats;
    eprintln!("{name}: {s:?}\n{:?}", c.geometry);
    assert!(
        s.events >= min_events,
        "{name}: only {} physics events",
        s.events
    );
    let (e0, e1) = c.energy;
    assert!(
        ((e1 - e0) / e0).abs() < CONSERVATION_TOL,
        "{name}: kinetic energy {e0} -> {e1}"
    );
    assert!(
        s.energy_drift.unwrap().abs() < CONSERVATION_TOL,
        "{name}: energy_drift {:?}",
        s.energy_drift
    );
    let g = c.geometry;
    assert!(g.overlap < GEOM_TOL, "{name}: overlap {}", g.overlap);
    assert!(
        g.wall_excess < GEOM_TOL,
        "{name}: a particle lies {} beyond a wall",
        g.wall_excess
    );
    assert!(
        s.max_overlap < GEOM_TOL,
        "{name}: max_overlap {}",
        s.max_overlap
    );
    assert_eq!(
        c.immovable_moved, 0.0,
        "{name}: an immovable particle moved"
    );
}

#[test]
fn periodic_mixed_masses_and_sizes_conserve_energy_and_momentum() {
    let c = check(&periodic_mixed(5), 200.0, 200);
    assert_elastic("periodic mixed", &c, 50_000);
    let (p0, p1, scale) = c.momentum;
    assert!(
        (p1 - p0).length() < CONSERVATION_TOL * scale,
        "momentum {p0} -> {p1} (scale {scale})"
    );
    assert!(c.stats.momentum_drift.unwrap() < CONSERVATION_TOL);
    assert!(c.stats.collisions == c.stats.events);
}

#[test]
fn walled_box_with_immovable_obstacles_conserves_energy() {
    let c = check(&walled_box_with_obstacles(9), 600.0, 200);
    assert_elastic("walled box", &c, 50_000);
    assert!(
        c.stats.wall_collisions > 1000,
        "walls must be hit: {:?}",
        c.stats
    );
}

#[test]
fn sphere_compartment_conserves_energy_and_angular_momentum() {
    let c = check(&sphere_compartment(13), 500.0, 200);
    assert_elastic("sphere", &c, 30_000);
    assert!(c.stats.wall_collisions > 1000);
    // Wall impulses and impulses from the immovable particle at the centre are radial from
    // the centre, pair impulses act along the line of centres: no torque about the centre.
    let (l0, l1, dev) = c.angular.unwrap();
    assert!(
        dev < CONSERVATION_TOL,
        "angular momentum {l0} -> {l1} ({dev})"
    );
}

#[test]
fn simultaneous_contacts_resolve_pairwise_and_exactly() {
    // Newton's cradle: a ball at speed 1 meets a row of five touching balls of equal mass.
    // Each contact is an elastic exchange of velocities at the same instant, so the last
    // ball leaves at exactly 1 and all others rest (the values are exact in f64).
    let mut s = header(1, "box = [20.0, 10.0, 10.0]") + &species("A", 0.5, 1.0);
    s += &particle("A", DVec3::new(2.0, 5.0, 5.0), DVec3::X);
    for k in 0..5 {
        s += &particle("A", DVec3::new(5.0 + k as f64, 5.0, 5.0), DVec3::ZERO);
    }
    let mut run = start(&scene(&s));
    run.run_until(time(5.0), |_| {}).unwrap();
    let v: Vec<DVec3> = run
        .responder()
        .particles()
        .iter()
        .map(|p| p.traj.v)
        .collect();
    assert_eq!(
        v,
        [
            DVec3::ZERO,
            DVec3::ZERO,
            DVec3::ZERO,
            DVec3::ZERO,
            DVec3::ZERO,
            DVec3::X
        ]
    );
    assert_eq!(stats(&mut run).collisions, 5);

    // Two balls hit a resting middle one from both sides at the same instant. Applied in
    // (kind, ids) order, the exchanges (0,1), (1,2), (0,1) send the outer ones back at
    // their speeds and leave the middle one at rest: energy and momentum exactly kept.
    let s = header(1, "box = [20.0, 10.0, 10.0]")
        + &species("A", 0.5, 1.0)
        + &particle("A", DVec3::new(3.0, 5.0, 5.0), DVec3::X)
        + &particle("A", DVec3::new(5.0, 5.0, 5.0), DVec3::ZERO)
        + &particle("A", DVec3::new(7.0, 5.0, 5.0), -DVec3::X);
    let mut run = start(&scene(&s));
    let g = run_checking(&mut run, 3.0, 300);
    let v: Vec<DVec3> = run
        .responder()
        .particles()
        .iter()
        .map(|p| p.traj.v)
        .collect();
    assert_eq!(v, [-DVec3::X, DVec3::ZERO, DVec3::X]);
    assert!(g.overlap <= 0.0, "{g:?}");
}

#[test]
fn slab_periodic_in_x_and_y_conserves_momentum_along_its_faces() {
    // Periodic in x and y, walls at z = 0 and 8: wall impulses are along z only, so the x
    // and y momentum are conserved (to rounding) and z momentum is not.
    let text = header(2, "box = [9.0, 9.0, 8.0]\nperiodic = [true, true, false]")
        + &species("A", 0.5, 1.0)
        + &species("H", 0.8, 6.0)
        + &generate("H", 15, 1.0)
        + &generate("A", 120, 1.0);
    let c = check(&text, 300.0, 150);
    assert_elastic("slab", &c, 40_000);
    assert!(c.stats.wall_collisions > 2000);
    let (p0, p1, scale) = c.momentum;
    assert!(
        (p1.x - p0.x).abs() < CONSERVATION_TOL * scale
            && (p1.y - p0.y).abs() < CONSERVATION_TOL * scale,
        "momentum along the faces {p0} -> {p1}"
    );
    assert!((p1.z - p0.z).abs() > 1e-3 * scale, "walls must change p_z");
}

#[test]
fn restitution_scales_every_normal_relative_velocity_by_e() {
    // e = 0.7 in a walled box with two masses. From the physics records (post-event
    // velocities) and the velocities before, each pair collision must keep the pair's
    // momentum and tangential relative velocity and turn the normal relative velocity
    // (along the change Δv' − Δv, which the impulse law makes parallel to n) into −e
    // times itself; each wall collision the same with the wall's normal axis.
    let e = 0.7;
    let text = format!("restitution = {e}\n")
        + &header(8, "box = [8.0, 8.0, 8.0]")
        + &species("A", 0.5, 1.0)
        + &species("H", 0.7, 5.0)
        + &generate("H", 10, 1.0)
        + &generate("A", 60, 1.0);
    let sc = scene(&text);
    let masses: Vec<f64> = sc
        .system
        .particles
        .iter()
        .map(|p| sc.system.world.species[p.species as usize].mass)
        .collect();
    let mut v: Vec<DVec3> = sc.system.particles.iter().map(|p| p.velocity).collect();
    let mut run = start(&sc);
    let rec = record(&mut run);
    // Inelastic collapse is near for a closed box: stop while the gas still moves.
    run.run_events(3000, |_| {}).unwrap();
    let (mut pairs, mut walls) = (0, 0);
    for (_, r) in rec.0.borrow().iter() {
        use tps_devs::tps::msg::EventKind;
        let [i, j] = r.ids;
        match r.kind {
            EventKind::Collision => {
                let (i, j) = (i as usize, j as usize);
                let (mi, mj) = (masses[i], masses[j]);
                let (before, after) = (v[j] - v[i], r.v[1] - r.v[0]);
                let scale = before.length() + 1e-300;
                let dp = (r.v[0] - v[i]) * mi + (r.v[1] - v[j]) * mj;
                assert!(
                    dp.length() < 1e-12 * (mi + mj) * scale,
                    "pair momentum {dp}"
                );
                let change = after - before;
                if change.length() > 1e-12 * scale {
                    let n = change.normalize();
                    let ratio = after.dot(n) / before.dot(n);
                    assert!((ratio + e).abs() < 1e-9, "normal ratio {ratio}, want −{e}");
                    let tang = |w: DVec3| w - n * w.dot(n);
                    assert!((tang(after) - tang(before)).length() < 1e-12 * scale);
                    pairs += 1;
                }
                v[i] = r.v[0];
                v[j] = r.v[1];
            }
            EventKind::WallCollision => {
                let i = i as usize;
                let (before, after) = (v[i], r.v[0]);
                let change = after - before;
                if change.length() > 0.0 {
                    let axis = (0..3)
                        .max_by(|&a, &b| change[a].abs().total_cmp(&change[b].abs()))
                        .unwrap();
                    for a in 0..3 {
                        if a == axis {
                            assert!((after[a] + e * before[a]).abs() < 1e-12 * before.length());
                        } else {
                            assert_eq!(after[a], before[a], "a wall changes one axis only");
                        }
                    }
                    walls += 1;
                }
                v[i] = after;
            }
            _ => {}
        }
    }
    assert!(
        pairs > 1000 && walls > 200,
        "{pairs} pair and {walls} wall collisions"
    );
    let g = geometry(&run, run.now());
    assert!(g.overlap < GEOM_TOL && g.wall_excess < GEOM_TOL, "{g:?}");
}
