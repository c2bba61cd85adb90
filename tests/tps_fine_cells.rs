//! Fine cells for the small species (a few big particles among many small ones, as vesicles
//! among synapsin) change what the detector scans, never the physics: the same scene with
//! and without them commits the identical trace, in one subvolume or eight, on the
//! sequential engine and on the sector engine. Each test also checks that the fine cells
//! were in use where it says so.

mod tps_support;

use std::sync::Arc;

use tps_devs::devs::Engine;
use tps_devs::scene::Scene;
use tps_devs::tps::run::{Provenance, RunStats, TpsRun};
use tps_devs::tps::sector::{SectorOptions, SectorRun};
use tps_devs::tps::subvolume::Subvolume;
use tps_devs::tps::world::FineCells;
use tps_support::scene;

/// A box of side 30 with 12 big particles (radius 3) among 4,000 small ones (radius 0.5,
/// volume fraction 0.08) that bind to them, with random impulses: the cells must be 7.5
/// wide for the big ones (binding length 7) and hold about 16 small particles each, where
/// cells of 1.07 hold 0.05.
fn mixed(periodic: bool, seed: u64) -> Scene {
    scene(&scene_text(
        periodic,
        seed,
        30.0,
        "mass = 20.0",
        3.0,
        12,
        4000,
        7.0,
        0.5,
    ))
}

#[allow(clippy::too_many_arguments)]
fn scene_text(
    periodic: bool,
    seed: u64,
    side: f64,
    big_mass: &str,
    big_radius: f64,
    big: usize,
    small: usize,
    binding: f64,
    ri_rate: f64,
) -> String {
    let p = if periodic {
        "periodic = [true, true, true]\n"
    } else {
        ""
    };
    format!(
        "seed = {seed}\n[space]\nbox = [{side:?}, {side:?}, {side:?}]\n{p}\n\
         [[species]]\nname = \"big\"\nradius = {big_radius:?}\n{big_mass}\nvalence = 4\n\n\
         [[species]]\nname = \"small\"\nradius = 0.5\nmass = 1.0\nvalence = 1\n\
         ri = {{ rate = {ri_rate:?}, alpha = 0.2, kt = 1.0 }}\n\n\
         [[generate]]\nspecies = \"big\"\ncount = {big}\nkt = 1.0\n\n\
         [[generate]]\nspecies = \"small\"\ncount = {small}\nkt = 1.0\n\n\
         [[binding]]\nspecies = [\"small\", \"big\"]\nprobability = 0.3\nlength = {binding:?}\n\
         off_rate = 0.05\n"
    )
}

fn with_fine_cells(mut s: Scene, f: FineCells) -> Scene {
    Arc::make_mut(&mut s.system.world).fine_cells = f;
    s
}

fn without_fine_cells(s: Scene) -> Scene {
    with_fine_cells(s, FineCells::Off)
}

/// The run's stats, and whether any of its subvolumes kept fine cells.
fn run(s: &Scene, dims: [usize; 3], events: u64) -> (RunStats, bool) {
    let root = s.system.build_with_subvolumes("TPS", dims).unwrap();
    let mut r = TpsRun::new(root, Engine::Sequential, false).unwrap();
    r.run_events(events, |_| {}).unwrap();
    let fine = (0..r.sim.flat().len()).any(|i| {
        r.sim
            .model::<Subvolume>(i)
            .is_some_and(|s| s.has_fine_cells())
    });
    let st = r.stats(Provenance::default());
    assert!(st.max_overlap < 1e-9, "overlap {}", st.max_overlap);
    (st, fine)
}

fn assert_same_physics(a: &RunStats, b: &RunStats, what: &str) {
    assert_eq!(a.trace_hash, b.trace_hash, "{what}: traces differ");
    assert_eq!(a.events, b.events, "{what}");
    assert_eq!(a.tether_collisions, b.tether_collisions, "{what}");
    assert!(a.tether_collisions > 0, "{what}: no tether was exercised");
}

#[test]
fn fine_cells_keep_the_periodic_trace() {
    let (fine, in_use) = run(&mixed(true, 3), [1, 1, 1], 60_000);
    let (plain, plain_in_use) = run(&without_fine_cells(mixed(true, 3)), [1, 1, 1], 60_000);
    assert_same_physics(&fine, &plain, "periodic");
    assert!(in_use, "the fine cells were not in use");
    assert!(!plain_in_use, "fine cells where they were turned off");
}

#[test]
fn fine_cells_keep_the_walled_trace_in_eight_subvolumes() {
    let (fine8, in_use) = run(&mixed(false, 4), [2, 2, 2], 60_000);
    let (plain8, plain_in_use) = run(&without_fine_cells(mixed(false, 4)), [2, 2, 2], 60_000);
    let (fine1, _) = run(&mixed(false, 4), [1, 1, 1], 60_000);
    assert_same_physics(&fine8, &plain8, "walled, 8 subvolumes");
    assert_same_physics(&fine8, &fine1, "walled, 8 against 1 subvolume");
    assert!(in_use, "the fine cells were not in use");
    assert!(!plain_in_use, "fine cells where they were turned off");
}

/// One immovable big particle (radius 5) at the centre of a walled box of side 100 and six
/// small ones (radius 0.5) 40 away along ±x, ±y, ±z, each moving at unit speed straight at
/// it: each meets it at distance 5.5, at t = 34.5, and nothing else happens before t = 40.
/// Coarse cells are over 11 wide (the big pair's 10 and two skins), so every small particle
/// starts more than a cell away from the big one and finds it only in a list it builds on
/// the way, from the coarse cells around its own; the big one, at rest, never builds again.
#[test]
fn a_small_particle_finds_a_big_one_it_flies_at_from_cells_away() {
    let mut text = String::from(
        "seed = 1\n[space]\nbox = [100.0, 100.0, 100.0]\n\n\
         [[species]]\nname = \"big\"\nradius = 5.0\nimmovable = true\n\n\
         [[species]]\nname = \"small\"\nradius = 0.5\nmass = 1.0\n\n",
    );
    let c = glam::DVec3::splat(50.0);
    text += &tps_support::particle("big", c, glam::DVec3::ZERO);
    for a in 0..3 {
        for s in [-1.0, 1.0] {
            let mut d = glam::DVec3::ZERO;
            d[a] = s;
            text += &tps_support::particle("small", c + 40.0 * d, -d);
        }
    }
    for f in [FineCells::Always, FineCells::Off] {
        let s = with_fine_cells(scene(&text), f);
        let mut r = tps_support::start(&s);
        r.run_until(tps_support::time(40.0), |_| {}).unwrap();
        let st = tps_support::stats(&mut r);
        assert_eq!(
            st.collisions, 6,
            "{f:?}: six small-big collisions at t = 34.5"
        );
        assert!(st.max_overlap < 1e-9, "{f:?}: overlap {}", st.max_overlap);
        assert_eq!(st.wall_collisions, 0, "{f:?}");
    }
}

#[test]
fn fine_cells_keep_the_sector_engines_trace() {
    let s = mixed(true, 5);
    let (seq, _) = run(&s, [1, 1, 1], 40_000);
    for threads in [2, 3] {
        let mut r = SectorRun::new(
            &s.system,
            &SectorOptions {
                threads: Some(threads),
                ..SectorOptions::default()
            },
            false,
        )
        .unwrap();
        r.run_events(40_000, |_| {}).unwrap();
        let par = r.stats(Provenance::default());
        assert_same_physics(&seq, &par, &format!("{threads} threads"));
    }
}
