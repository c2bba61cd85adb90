//! Random scenes: spaces (walled box, periodic box, sphere off the origin), one to three
//! species of random radius, mass and valence, random impulses, binding rules with random
//! probability, length and off-rate, restitution 1 or 0.9 (with the TC model, t_c = 1e-4).
//! Every scene must keep the geometry laws at every sample time, conserve what its kind
//! conserves, and give the same physics trace however the detector is decomposed.
//!
//! Tolerances as in tps_tethers.rs (1e-9 relative for geometry) and tps_conservation.rs
//! (1e-10 relative for conserved quantities).

mod tps_support;

use tps_devs::devs::Engine;
use tps_devs::scene::{parse_scene, Scene};
use tps_devs::tps::run::TpsRun;
use tps_support::*;

struct Case {
    scene: Scene,
    periodic: bool,
    ri: bool,
    elastic: bool,
}

/// Random scene number `case`; periodic edges stay ≥ 8 (four grid cells: see the ignored
/// small-box tests in tps_tethers.rs).
fn random_case(case: u64) -> Case {
    let mut rng = TestRng::new(1000 + case);
    let kind = (rng.uniform() * 3.0) as u32;
    let ns = 1 + (rng.uniform() * 3.0) as usize;
    let e = if rng.uniform() < 0.2 { 0.9 } else { 1.0 };
    let mut s = format!("seed = {case}\nrestitution = {e:?}\n");
    if e < 1.0 {
        // Without the TC model a pair turning on a taut tether collapses (case 73 did, at
        // t = 4.7075): the run then stops with an error, as stability.rs checks.
        s += "tc = 1e-4\n";
    }
    let vol = match kind {
        0 | 1 => {
            let l = 8.0 + rng.uniform() * 6.0;
            s += &format!("[space]\nbox = [{l:?}, {l:?}, {l:?}]\n");
            if kind == 1 {
                s += "periodic = [true, true, true]\n";
            }
            l * l * l
        }
        _ => {
            let r = 5.0 + rng.uniform() * 3.0;
            s += &format!("[space]\nsphere = {{ radius = {r:?}, center = [1.0, 2.0, 3.0] }}\n");
            4.0 / 3.0 * std::f64::consts::PI * r.powi(3)
        }
    };
    let mut radii = Vec::new();
    let mut ri = false;
    for k in 0..ns {
        let r = 0.2 + rng.uniform() * 0.5;
        radii.push(r);
        let m = 10f64.powf(rng.uniform() * 2.0 - 1.0);
        let valence = 1 + (rng.uniform() * 3.0) as u32;
        s += &format!(
            "[[species]]\nname = \"S{k}\"\nradius = {r:?}\nmass = {m:?}\nvalence = {valence}\n"
        );
        if rng.uniform() < 0.4 {
            ri = true;
            s += &format!(
                "ri = {{ rate = {:?}, alpha = {:?}, kt = 1.0 }}\n",
                0.5 + rng.uniform() * 3.0,
                rng.uniform() * 1.6 - 0.8
            );
        }
    }
    for a in 0..ns {
        for b in a..ns {
            if rng.uniform() < 0.3 {
                let d = radii[a] + radii[b];
                let off = if rng.uniform() < 0.5 {
                    0.0
                } else {
                    rng.uniform()
                };
                s += &format!(
                    "[[binding]]\nspecies = [\"S{a}\", \"S{b}\"]\nprobability = {:?}\n\
                     length = {:?}\noff_rate = {off:?}\n",
                    rng.uniform(),
                    d * (1.05 + rng.uniform() * 0.5)
                );
            }
        }
    }
    let eta = 0.05 + rng.uniform() * 0.2;
    for (k, r) in radii.iter().enumerate() {
        let n = (eta / ns as f64 * vol / (4.0 / 3.0 * std::f64::consts::PI * r.powi(3))) as usize;
        s += &format!(
            "[[generate]]\nspecies = \"S{k}\"\ncount = {}\nkt = 1.0\n",
            n.min(300)
        );
    }
    Case {
        scene: parse_scene(&s, "random.toml").unwrap_or_else(|e| panic!("case {case}: {e}")),
        periodic: kind == 1,
        ri,
        elastic: e == 1.0,
    }
}

fn check_case(case: u64, samples: usize, events_per_sample: u64) {
    let c = random_case(case);
    let mut run = start(&c.scene);
    let mut g = geometry(&run, run.now());
    for _ in 0..samples {
        run.run_events(events_per_sample, |_| {})
            .unwrap_or_else(|e| panic!("case {case}: {e}"));
        let t = run.now();
        g.merge(geometry(&run, t));
    }
    let s = stats(&mut run);
    let tol = 1e-9;
    assert!(
        g.overlap < tol && g.tether_excess < tol && g.wall_excess < tol,
        "case {case}: {g:?}"
    );
    assert!(g.valence_excess <= 0, "case {case}: valence exceeded");
    assert!(
        s.max_overlap < tol && s.max_tether_excess < tol,
        "case {case}: {s:?}"
    );
    if c.elastic && !c.ri {
        assert!(s.energy_drift.unwrap().abs() < 1e-10, "case {case}: {s:?}");
    }
    if c.periodic && !c.ri {
        assert!(s.momentum_drift.unwrap() < 1e-10, "case {case}: {s:?}");
    }
}

/// False if fewer than two lattices fit the scene (nothing to compare).
fn same_trace_decomposed(case: u64, events: u64) -> bool {
    let c = random_case(case);
    let lattices: &[[usize; 3]] = if c.periodic {
        &[[1, 1, 1], [3, 3, 3], [4, 4, 4]]
    } else {
        &[[1, 1, 1], [2, 2, 2], [4, 4, 4]]
    };
    let mut hashes = Vec::new();
    for &dims in lattices {
        // Lattices too fine for the scene's interaction distance are refused: skip them.
        let Ok(root) = c.scene.system.build_with_subvolumes("TPS", dims) else {
            continue;
        };
        let mut r = TpsRun::new(root, Engine::Sequential, false).unwrap();
        r.run_events(events, |_| {}).unwrap();
        hashes.push((dims, stats(&mut r).trace_hash));
    }
    assert!(
        hashes.iter().all(|h| h.1 == hashes[0].1),
        "case {case}: {hashes:?}"
    );
    hashes.len() >= 2
}

#[test]
fn random_scenes_keep_the_laws() {
    for case in 0..16 {
        check_case(case, 20, 200);
    }
}

#[test]
fn random_scenes_decompose_to_the_same_trace() {
    for case in 100..106 {
        assert!(
            same_trace_decomposed(case, 4000),
            "case {case}: no lattice fits"
        );
    }
}

#[test]
#[ignore = "long: 300 random scenes"]
fn many_random_scenes_keep_the_laws_and_decompose() {
    for case in 0..300 {
        check_case(case, 40, 500);
        same_trace_decomposed(case, 10_000);
    }
}

/// Case 73 (a periodic gas with binding, e = 0.9 and random impulses) collapsed onto the
/// taut tether of particles 21 and 86 at t = 4.7075 before the generator gave inelastic
/// scenes a `tc`; with it the case keeps the laws past that time.
#[test]
fn random_case_73_runs_past_its_tether_collapse() {
    check_case(73, 40, 500);
}
