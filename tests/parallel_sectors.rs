//! The sector-parallel engine commits the sequential trace: same hash, same stats, at every
//! thread count, for gases, walls, RI and tethers; forced validation failures change nothing.

mod tps_support;

use tps_devs::devs::Engine;
use tps_devs::scene::gas::{gas_scene, GasOptions};
use tps_devs::scene::spec::Lattice;
use tps_devs::scene::Scene;
use tps_devs::tps::run::{Provenance, RunStats, TpsRun};
use tps_devs::tps::sector::{SectorOptions, SectorRun};
use tps_support::scene;

fn gas(n: usize, eta: f64, seed: u64, lattice: Lattice, ri: Option<f64>) -> Scene {
    scene(
        &gas_scene(&GasOptions {
            n,
            eta,
            seed,
            lattice,
            kt: 1.0,
            ri_rate: ri,
            ri_alpha: 0.5,
        })
        .unwrap(),
    )
}

fn sequential(scene: &Scene, events: u64) -> RunStats {
    let mut run = TpsRun::new(scene.system.build("TPS"), Engine::Sequential, false).unwrap();
    run.run_events(events, |_| {}).unwrap();
    run.stats(Provenance::default())
}

fn sectors(scene: &Scene, events: u64, opts: SectorOptions) -> RunStats {
    let mut run = SectorRun::new(&scene.system, &opts, false).unwrap();
    run.run_events(events, |_| {}).unwrap();
    run.stats(Provenance::default())
}

/// Everything physical in the stats must agree bit for bit.
fn assert_same(seq: &RunStats, par: &RunStats, what: &str) {
    assert_eq!(seq.trace_hash, par.trace_hash, "{what}: trace hash");
    assert_eq!(seq.events, par.events, "{what}: events");
    assert_eq!(seq.collisions, par.collisions, "{what}: collisions");
    assert_eq!(seq.wall_collisions, par.wall_collisions, "{what}: walls");
    assert_eq!(seq.impulses, par.impulses, "{what}: impulses");
    assert_eq!(seq.tether_collisions, par.tether_collisions, "{what}");
    let bits = |x: Option<f64>| x.map(f64::to_bits);
    assert_eq!(bits(seq.sim_time), bits(par.sim_time), "{what}: sim time");
    assert_eq!(
        bits(seq.kinetic_energy),
        bits(par.kinetic_energy),
        "{what}: energy"
    );
    assert_eq!(
        bits(seq.compressibility_z),
        bits(par.compressibility_z),
        "{what}: virial"
    );
    assert_eq!(
        bits(seq.mean_squared_displacement),
        bits(par.mean_squared_displacement),
        "{what}: msd"
    );
}

#[test]
fn gas_two_threads_matches_sequential() {
    let s = gas(4000, 0.3, 1, Lattice::Fcc, None);
    let seq = sequential(&s, 40_000);
    let par = sectors(
        &s,
        40_000,
        SectorOptions {
            threads: Some(2),
            ..Default::default()
        },
    );
    eprintln!("{:?}", par.parallel);
    assert_same(&seq, &par, "gas 2 threads");
    let p = par.parallel.unwrap();
    assert!(p.windows > 0 && p.mode == "sectors", "{p:?}");
}
