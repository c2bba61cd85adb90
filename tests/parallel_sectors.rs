//! The sector-parallel engine commits the sequential trace: same hash, same stats, at 1, 2,
//! 3, 4 and 8 threads, for gases, walls, RI, tethers and loading; forced validation
//! failures change nothing. A long set over many seeds runs with `--ignored`.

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
    assert_eq!(seq.attachments, par.attachments, "{what}: attachments");
    assert_eq!(seq.detachments, par.detachments, "{what}: detachments");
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

fn opts(threads: usize) -> SectorOptions {
    SectorOptions {
        threads: Some(threads),
        ..Default::default()
    }
}

/// Runs `scene` on both engines and checks the parallel run against the sequential one.
fn check(scene: &Scene, events: u64, o: SectorOptions, what: &str) -> RunStats {
    let seq = sequential(scene, events);
    let par = sectors(scene, events, o);
    assert_same(&seq, &par, what);
    par
}

#[test]
fn gas_two_threads_matches_sequential() {
    let s = gas(4000, 0.3, 1, Lattice::Fcc, None);
    let par = check(&s, 40_000, opts(2), "gas 2 threads");
    let p = par.parallel.unwrap();
    assert!(p.windows > 0 && p.mode == "sectors", "{p:?}");
    assert_eq!(p.sectors, 2);
    // The sectors did run in parallel phases, and halos did redundant work.
    assert!(p.serial_fraction.unwrap() < 0.5, "{p:?}");
    assert!(p.halo_fraction.unwrap() > 0.0, "{p:?}");
}

#[test]
fn gases_across_densities_and_thread_counts() {
    for (k, (eta, lattice)) in [
        (0.05, Lattice::Random),
        (0.2, Lattice::Random),
        (0.4, Lattice::Fcc),
        (0.5, Lattice::Fcc),
    ]
    .into_iter()
    .enumerate()
    {
        let n = if lattice == Lattice::Fcc { 2048 } else { 1500 };
        let s = gas(n, eta, 10 + k as u64, lattice, None);
        let seq = sequential(&s, 12_000);
        for threads in [1, 2, 3, 4, 8] {
            let par = sectors(&s, 12_000, opts(threads));
            assert_same(&seq, &par, &format!("eta {eta}, {threads} threads"));
            assert_eq!(par.parallel.unwrap().sectors, threads);
        }
    }
}

/// The thread counts every scene kind is checked at.
const THREAD_COUNTS: [usize; 5] = [1, 2, 3, 4, 8];

#[test]
fn random_impulses_match_sequential() {
    let s = gas(2000, 0.2, 3, Lattice::Random, Some(5.0));
    let seq = sequential(&s, 20_000);
    assert!(seq.impulses > 1000, "impulses {}", seq.impulses);
    for threads in THREAD_COUNTS {
        let par = sectors(&s, 20_000, opts(threads));
        assert_same(&seq, &par, &format!("RI gas, {threads} threads"));
    }
}

#[test]
fn many_seeds_match_sequential() {
    for seed in 0..6 {
        let s = gas(1372, 0.3, 100 + seed, Lattice::Random, None);
        check(&s, 8_000, opts(2), &format!("seed {seed}"));
    }
}

/// Tiny allowances and long fixed windows make windows fail all the time; the trace must
/// not change, and failures must have happened. With forks (the default) the windows after
/// failures continue in the forks instead of rebuilding every sector's models.
#[test]
fn forced_validation_failures_keep_the_trace() {
    let s = gas(864, 0.4, 7, Lattice::Fcc, None);
    let forced = |forks| SectorOptions {
        threads: Some(2),
        sectors: Some(4),
        delta: Some(0.02),
        window: Some(0.5),
        forks,
        take_in: None,
    };
    let seq = sequential(&s, 5_000);
    let par = sectors(&s, 5_000, forced(None));
    assert_same(&seq, &par, "forced failures");
    let p = par.parallel.unwrap();
    assert!(p.failed_windows > 0, "{p:?}");
    assert!(p.validation_failure_rate.unwrap() > 0.5, "{p:?}");
    let rebuilt = sectors(&s, 5_000, forced(Some(false)));
    assert_same(&seq, &rebuilt, "forced failures, no forks");
    let r = rebuilt.parallel.unwrap();
    assert_eq!((r.forks, r.fork_resumes), (0, 0), "{r:?}");
    // Nearly every failure rebuilt without forks; with them, most continued in forks.
    assert!(r.rebuilds * 2 > r.failed_windows, "{r:?}");
    assert!(p.fork_resumes * 2 > p.failed_windows, "{p:?}");
    assert!(p.rebuilds * 2 < r.rebuilds, "{p:?}\n{r:?}");
}

/// The stiff scenes of the stability suite: walls, spheres, tethers, mass and size ratios,
/// grazing and lattice starts, times around 1e9, coordinates around 1e6.
#[test]
fn stiff_scenes_match_sequential() {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/scenes/stiff");
    let mut checked = 0;
    for name in [
        "mass_ratio",
        "size_ratio",
        "taut_chains",
        "grazing",
        "lattice_rows",
        "lattice_cross",
        "time_offset_1e9",
        "far_corner",
        "far_sphere",
        "ri_high_rate",
        "inelastic_loading",
    ] {
        let path = format!("{dir}/{name}.toml");
        let s = tps_devs::scene::load_scene(std::path::Path::new(&path)).unwrap();
        let seq = sequential(&s, 3_000);
        for threads in THREAD_COUNTS {
            let par = sectors(&s, 3_000, opts(threads));
            assert_same(&seq, &par, &format!("{name}, {threads} threads"));
            let p = par.parallel.unwrap();
            if name == "inelastic_loading" {
                // Loaded groups span sectors: serial rounds, and the stats say so.
                assert!(p.mode.starts_with("serial"), "{p:?}");
                assert_eq!(p.serial_fraction, Some(1.0));
            } else {
                assert_eq!(p.mode, "sectors");
            }
        }
        checked += 1;
    }
    assert_eq!(checked, 11);
}
/// `run_until` on both engines ends at the same instant with the same trace.
#[test]
fn run_until_matches_sequential() {
    let s = gas(1500, 0.3, 5, Lattice::Random, Some(2.0));
    let until = tps_devs::devs::Time::new(0.8).unwrap();
    let mut seq = TpsRun::new(s.system.build("TPS"), Engine::Sequential, false).unwrap();
    seq.run_until(until, |_| {}).unwrap();
    let a = seq.stats(Provenance::default());
    let mut par = SectorRun::new(&s.system, &opts(2), false).unwrap();
    par.run_until(until, |_| {}).unwrap();
    let b = par.stats(Provenance::default());
    assert_same(&a, &b, "run_until");
    assert!(a.events > 1000);
}

/// A scene where nothing ever happens ends instead of committing empty windows forever.
#[test]
fn a_scene_at_rest_ends() {
    let s = scene(
        "seed = 1\n[space]\nbox = [10.0, 10.0, 10.0]\n\n[[species]]\nname = \"A\"\nradius = 0.5\n\n\
         [[particles]]\nspecies = \"A\"\nposition = [2.0, 5.0, 5.0]\nvelocity = [0.0, 0.0, 0.0]\n\
         [[particles]]\nspecies = \"A\"\nposition = [8.0, 5.0, 5.0]\nvelocity = [0.0, 0.0, 0.0]\n",
    );
    let mut run = SectorRun::new(&s.system, &opts(2), false).unwrap();
    run.run_events(100, |_| {}).unwrap();
    assert_eq!(run.physics_events(), 0);
}

/// Dynamic binding (with off-rates and valence), docking to the wall and Brownian motion:
/// the TPS part of the default nerve terminal, at every thread count the issue names. The
/// windows split it (no serial rounds), and tethers were made and broken in the run.
#[test]
fn binding_and_docking_match_sequential() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/scenes/pnt-compact.toml");
    let s = tps_devs::scene::load_scene(std::path::Path::new(path)).unwrap();
    for threads in [1, 2, 3, 4, 8] {
        let par = check(&s, 20_000, opts(threads), &format!("{threads} threads"));
        assert!(par.attachments > 100, "{par:?}");
        let p = par.parallel.unwrap();
        assert_eq!(p.mode, "sectors", "{p:?}");
        if threads > 1 {
            assert!(p.serial_fraction.unwrap() < 0.5, "{p:?}");
        }
    }
}

/// The default nerve terminal's TPS with fast off-rates: tethers made and broken all the
/// time (valence counts change near sector edges), over seeds.
fn fast_binding(seed: u64) -> Scene {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/scenes/pnt-compact.toml");
    let text = std::fs::read_to_string(path)
        .unwrap()
        .replace("seed = 1", &format!("seed = {seed}"))
        .replace("off_rate = 0.0005", "off_rate = 0.5");
    scene(&text)
}

#[test]
fn fast_off_rates_match_sequential_over_seeds() {
    for seed in [2, 3, 4] {
        let s = fast_binding(seed);
        let par = check(&s, 15_000, opts(2), &format!("seed {seed}"));
        assert!(par.detachments > 50, "{par:?}");
        let p = par.parallel.unwrap();
        assert_eq!(p.mode, "sectors");
        // Halo copies whose tethers went astray were set to their owners' between
        // windows (not rebuilt), and the trace above is still the sequential one.
        assert!(p.synced_bonds > 0, "{p:?}");
    }
}

/// Thin halos and long windows force failures in a scene with binding; the trace stays.
#[test]
fn forced_failures_with_binding_keep_the_trace() {
    let s = fast_binding(6);
    let par = check(
        &s,
        15_000,
        SectorOptions {
            threads: Some(3),
            delta: Some(0.02),
            window: Some(3.0),
            ..Default::default()
        },
        "forced",
    );
    let p = par.parallel.clone().unwrap();
    assert!(p.failed_windows > 0, "{p:?}");
    assert!(par.detachments > 50, "{par:?}");
}

/// A gas of valence-1 particles that bind on every free collision and break fast: whether
/// a partner is free is read at every collision.
fn valence_gas(seed: u64) -> Scene {
    let text = gas_scene(&GasOptions {
        n: 3000,
        eta: 0.3,
        seed,
        lattice: Lattice::Random,
        kt: 1.0,
        ri_rate: None,
        ri_alpha: 0.5,
    })
    .unwrap()
    .replace("mass = 1.0\n", "mass = 1.0\nvalence = 1\n")
        + "\n[[binding]]\nspecies = [\"A\", \"A\"]\nprobability = 1.0\nlength = 1.3\noff_rate = 5.0\n";
    scene(&text)
}

#[test]
fn valence_limited_binding_gas_matches_sequential() {
    for seed in [1, 2] {
        let s = valence_gas(seed);
        let seq = sequential(&s, 40_000);
        assert!(seq.detachments > 1000, "{seq:?}");
        for threads in THREAD_COUNTS {
            let par = sectors(&s, 40_000, opts(threads));
            assert_same(&seq, &par, &format!("seed {seed}, {threads} threads"));
        }
    }
}

/// The long set (`cargo test --release --test parallel_sectors -- --ignored`): every kind
/// of TPS scene the fast tests check (gases from dilute to dense, random impulses, dynamic
/// tethers with fast off-rates in a sphere, valence-limited binding) over many seeds, at
/// every thread count, in longer runs.
#[test]
#[ignore]
fn long_set_matches_sequential() {
    for seed in 20..32 {
        let scenes = [
            (
                "gas 0.1",
                gas(1500, 0.1, seed, Lattice::Random, None),
                40_000,
            ),
            (
                "gas 0.3",
                gas(2000, 0.3, seed, Lattice::Random, None),
                40_000,
            ),
            (
                "gas 0.45",
                gas(2048, 0.45, seed, Lattice::Fcc, None),
                40_000,
            ),
            (
                "RI gas",
                gas(2000, 0.2, seed, Lattice::Random, Some(5.0)),
                40_000,
            ),
            ("fast binding", fast_binding(seed), 30_000),
            ("valence gas", valence_gas(seed), 40_000),
        ];
        for (name, s, events) in scenes {
            let seq = sequential(&s, events);
            for threads in THREAD_COUNTS {
                let par = sectors(&s, events, opts(threads));
                assert_same(
                    &seq,
                    &par,
                    &format!("{name}, seed {seed}, {threads} threads"),
                );
            }
        }
    }
}

/// Thin halos over many sectors: a tethered partner of a halo copy is often outside the
/// sector, so the copy's off-rate breaks are not scheduled there and its valence goes
/// wrong. Only the tether-history check sees it (without it this run's trace differs).
#[test]
fn wrong_valence_of_halo_copies_is_caught() {
    let s = valence_gas(2);
    let thin = SectorOptions {
        threads: Some(4),
        sectors: Some(8),
        delta: Some(0.02),
        window: Some(0.1),
        forks: None,
        take_in: None,
    };
    let par = check(&s, 40_000, thin, "thin halos");
    let p = par.parallel.unwrap();
    assert!(p.halo_failures > 0, "{p:?}");
}

/// Thin halos over four slabs, in models that take particles in and so are kept for many
/// windows: a sector's copy of q and q's sector's copy of p can both go wrong before p and
/// q meet, so that neither sector sees the meeting and no halo check fires. Only the
/// mutual-divergence check catches it (without it these traces differ from the sequential
/// ones). Taking particles in is on here whatever the default (`TAKE_IN_MISSING`): the
/// hole is the engine's, taking in only makes it show.
#[test]
fn meetings_both_sectors_missed_are_caught() {
    let s = gas(4000, 0.3, 3, Lattice::Random, None);
    for window in [0.05, 0.2] {
        let thin = SectorOptions {
            threads: Some(2),
            sectors: Some(4),
            delta: Some(0.02),
            window: Some(window),
            forks: None,
            take_in: Some(true),
        };
        let par = check(&s, 100_000, thin, &format!("window {window}"));
        let p = par.parallel.unwrap();
        assert!(p.failed_windows > 100, "{p:?}");
        assert!(p.joined_copies > 0, "{p:?}");
    }
}

/// `--engine auto` takes the sector engine only with two threads, a thin halo and an idle
/// machine. The halo share is 2 · cuts · (reach + 2δ) / L with two periodic slabs: a dilute
/// gas of 4,000 at η = 0.02 has L = 47.1 and share 0.144 (under the 0.17 bound), the same
/// number at η = 0.3 has L = 19.0 and share 0.357.
#[test]
fn auto_takes_the_sector_engine_only_where_it_pays() {
    use tps_devs::tps::sector::auto_sequential_reason;
    let on = |threads: usize| SectorOptions {
        threads: Some(threads),
        ..SectorOptions::default()
    };
    let dilute = gas(4000, 0.02, 1, Lattice::Random, None);
    let dense = gas(4000, 0.3, 1, Lattice::Random, None);
    assert_eq!(
        auto_sequential_reason(&dilute.system, &on(2), Some(0.0)),
        None
    );
    assert_eq!(auto_sequential_reason(&dilute.system, &on(2), None), None);
    let why = auto_sequential_reason(&dense.system, &on(2), Some(0.0)).expect("dense: sequential");
    assert!(why.contains("halo share 0.36"), "{why}");
    let why = auto_sequential_reason(&dilute.system, &on(1), Some(0.0)).expect("one thread");
    assert!(why.contains("one thread"), "{why}");
    let why = auto_sequential_reason(&dilute.system, &on(2), Some(1e6)).expect("busy machine");
    assert!(why.contains("busy"), "{why}");
    // The knobs the run would use: a wider allowance (δ = 1: halo 3, share 0.25) or a
    // third slab (share 0.22) thickens the halo past the bound.
    let wide = SectorOptions {
        delta: Some(1.0),
        ..on(2)
    };
    let why = auto_sequential_reason(&dilute.system, &wide, Some(0.0)).expect("wide halo");
    assert!(why.contains("halo share 0.25"), "{why}");
    let three = SectorOptions {
        sectors: Some(3),
        ..on(2)
    };
    let why = auto_sequential_reason(&dilute.system, &three, Some(0.0)).expect("three slabs");
    assert!(why.contains("halo share 0.22"), "{why}");
    // Point particles interact at no distance: the sector engine refuses a zero allowance.
    let points = scene(
        "seed = 1\n[space]\nbox = [10.0, 10.0, 10.0]\nperiodic = [true, true, true]\n\n\
         [[species]]\nname = \"P\"\nradius = 0.0\nmass = 1.0\n\n\
         [[generate]]\nspecies = \"P\"\ncount = 10\nkt = 1.0\n",
    );
    let why = auto_sequential_reason(&points.system, &on(2), Some(0.0)).expect("no reach");
    assert!(why.contains("allowance must be positive"), "{why}");
}

/// An event target ends a run inside a window. That cut is no validation failure, and the
/// windows after it do not shrink as if it were one; the last window ends near the target
/// instead of far past it. One sector has no halo, so nothing may fail at all (before the
/// fix this run counted 5 failures in 44 windows and threw away 12% of its events).
#[test]
fn an_event_target_is_no_failure() {
    let s = gas(4000, 0.4, 1, Lattice::Fcc, None);
    let mut seq = TpsRun::new(s.system.build("TPS"), Engine::Sequential, false).unwrap();
    let mut par = SectorRun::new(&s.system, &opts(1), false).unwrap();
    // A warm-up, as `--warmup` runs one, then the run itself.
    for n in [4_000, 100_000] {
        seq.run_events(n, |_| {}).unwrap();
        par.run_events(n, |_| {}).unwrap();
    }
    let (seq, par) = (
        seq.stats(Provenance::default()),
        par.stats(Provenance::default()),
    );
    assert_same(&seq, &par, "one sector, two targets");
    let p = par.parallel.unwrap();
    assert_eq!((p.failed_windows, p.halo_failures), (0, 0), "{p:?}");
    assert!(p.discarded_fraction.unwrap() < 0.05, "{p:?}");
}
