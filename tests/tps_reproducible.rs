//! The physics trace is a function of the scene and its seed only: the same run twice, on
//! the simultaneous-event engine with any threshold, or on the sector engine with any
//! number of threads, commits the identical trace (hash and counts); another seed gives
//! another trace.

mod tps_support;

use tps_devs::devs::Engine;
use tps_devs::scene::Scene;
use tps_devs::tps::run::{Provenance, TpsRun};
use tps_devs::tps::sector::{SectorOptions, SectorRun};
use tps_support::*;

/// Random impulses, binding with an off-rate and walls: every source of randomness and
/// every kind of physics record.
fn busy(seed: u64) -> Scene {
    scene(&format!(
        "seed = {seed}\n[space]\nsphere = {{ radius = 6.0 }}\n\n\
         [[species]]\nname = \"A\"\nradius = 0.5\nmass = 1.0\nvalence = 2\n\
         ri = {{ rate = 1.0, alpha = 0.2, kt = 1.0 }}\n\n\
         [[species]]\nname = \"B\"\nradius = 0.3\nmass = 0.3\n\n\
         [[binding]]\nspecies = [\"A\", \"A\"]\nprobability = 0.4\nlength = 1.3\noff_rate = 0.3\n\n\
         [[generate]]\nspecies = \"A\"\ncount = 120\nkt = 1.0\n\n\
         [[generate]]\nspecies = \"B\"\ncount = 80\nkt = 1.0\n"
    ))
}

fn run(sc: &Scene, engine: Engine, events: u64) -> (String, u64, u64, u64, f64) {
    let mut r = TpsRun::new(sc.system.build("TPS"), engine, false).unwrap();
    r.run_events(events, |_| {}).unwrap();
    let s = r.stats(Provenance::default());
    (
        s.trace_hash,
        s.events,
        s.attachments,
        s.impulses,
        r.now().as_f64(),
    )
}

/// As [`run`], on the sector engine with `threads` threads (one sector each).
fn run_sectors(sc: &Scene, threads: usize, events: u64) -> (String, u64, u64, u64, f64) {
    let opts = SectorOptions {
        threads: Some(threads),
        ..SectorOptions::default()
    };
    let mut r = SectorRun::new(&sc.system, &opts, false).unwrap();
    r.run_events(events, |_| {}).unwrap();
    let s = r.stats(Provenance::default());
    (
        s.trace_hash,
        s.events,
        s.attachments,
        s.impulses,
        r.now().as_f64(),
    )
}

#[test]
fn same_scene_same_trace_on_every_engine() {
    let sc = busy(3);
    let seq = run(&sc, Engine::Sequential, 30_000);
    assert!(
        seq.2 > 100 && seq.3 > 1000,
        "the run must bind and kick: {seq:?}"
    );
    assert_eq!(run(&sc, Engine::Sequential, 30_000), seq);
    let parallel = |threshold| Engine::Parallel {
        threads: 2,
        threshold,
    };
    assert_eq!(
        run(&sc, parallel(64), 30_000),
        seq,
        "parallel, threshold 64"
    );
    // Threshold 1 forks every step onto the pool (tens of µs per step on a busy 2-core
    // machine), so it runs a shorter stretch.
    assert_eq!(
        run(&sc, parallel(1), 2_000),
        run(&sc, Engine::Sequential, 2_000),
        "parallel, threshold 1"
    );
    for threads in [1, 2, 3] {
        assert_eq!(
            run_sectors(&sc, threads, 30_000),
            seq,
            "sector engine, {threads} threads"
        );
    }
    let other = run(&busy(4), Engine::Sequential, 30_000);
    assert_ne!(other.0, seq.0, "another seed must give another trace");
}
