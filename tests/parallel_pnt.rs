//! The nerve terminal on the sector engine commits the sequential PNT run's trace: action
//! potentials (affinity loss breaks synapsin tethers), docking, fusion, recycling and the
//! kinase's recoveries, at 1, 2, 3, 4 and 8 threads and over seeds.

use tps_devs::devs::Time;
use tps_devs::pnt::observe::{run_pnt, PntResult, PntRunOptions};
use tps_devs::pnt::parallel::PntSectorRun;
use tps_devs::pnt::Pnt;
use tps_devs::scene::parse_scene;
use tps_devs::tps::sector::SectorOptions;

/// A small bouton: vesicles near the active zone, synapsin binding them with a fast
/// off-rate, three action potentials, fusion after 2 time units, recycling after 3.
fn small_pnt(seed: u64, vesicles: usize, synapsin: usize, until: f64) -> Pnt {
    let text = format!(
        r#"seed = {seed}
[space]
sphere = {{ radius = 300.0 }}

[[species]]
name = "vesicle"
radius = 20.0
mass = 1.0
valence = 6
ri = {{ rate = 1.0, alpha = 0.0, kt = 30.0 }}

[[species]]
name = "synapsin"
radius = 5.0
mass = 0.25
valence = 2
ri = {{ rate = 1.0, alpha = 0.0, kt = 30.0 }}

[[generate]]
species = "vesicle"
count = {vesicles}
kt = 30.0
within = {{ center = [0.0, 0.0, -150.0], radius = 145.0 }}

[[generate]]
species = "synapsin"
count = {synapsin}
kt = 30.0
within = {{ center = [0.0, 0.0, -150.0], radius = 145.0 }}

[[binding]]
species = ["synapsin", "vesicle"]
probability = 0.5
length = 31.0
off_rate = 0.05

[[docking]]
species = "vesicle"
axis = [0.0, 0.0, -1.0]
cap_radius = 200.0
probability = 1.0
length = 6.0
off_rate = 0.01

[pnt]
vesicle = "vesicle"
synapsin = "synapsin"
until = {until}
sample_interval = 5.0
action_potentials = {{ start = 15.0, interval = 12.0, count = 3 }}
release_probability = 0.8
fusion_delay = 2.0
affinity_recovery_rate = 0.3
recycle_delay = 3.0
"#
    );
    Pnt::from_scene(parse_scene(&text, "small-pnt.toml").unwrap()).unwrap()
}

fn sequential(pnt: &Pnt) -> PntResult {
    run_pnt(pnt, &PntRunOptions::default()).unwrap()
}

fn sectors(pnt: &Pnt, threads: usize) -> PntResult {
    run_pnt(
        pnt,
        &PntRunOptions {
            engine_name: "parallel".into(),
            sectors: Some(SectorOptions {
                threads: Some(threads),
                ..SectorOptions::default()
            }),
            ..PntRunOptions::default()
        },
    )
    .unwrap()
}

/// Trace, event counts and every sample agree bit for bit.
fn assert_same(seq: &PntResult, par: &PntResult, what: &str) {
    let (s, p) = (&seq.stats, &par.stats);
    assert_eq!(s.trace_hash, p.trace_hash, "{what}: trace hash");
    assert_eq!(s.events, p.events, "{what}: events");
    assert_eq!(s.attachments, p.attachments, "{what}: attachments");
    assert_eq!(s.detachments, p.detachments, "{what}: detachments");
    assert_eq!(seq.action_potentials, par.action_potentials, "{what}: APs");
    assert_eq!(seq.samples.len(), par.samples.len(), "{what}: samples");
    // Every field of every sample, bit for bit: the row of series.csv holds them all.
    let columns = tps_devs::pnt::observe::SERIES_COLUMNS;
    for (a, b) in seq.samples.iter().zip(&par.samples) {
        for ((x, y), name) in a.row().iter().zip(b.row()).zip(columns) {
            assert_eq!(
                x.to_bits(),
                y.to_bits(),
                "{what}: {name} at {}: {x} vs {y}",
                a.t
            );
        }
    }
}

#[test]
fn pnt_with_action_potentials_and_fusion_matches_sequential() {
    let pnt = small_pnt(3, 40, 150, 55.0);
    let seq = sequential(&pnt);
    // The run exercises what it claims to: APs, fusions, recycling, tether breaks.
    assert_eq!(seq.action_potentials.len(), 3);
    let last = seq.samples.last().unwrap();
    assert!(last.released_total > 0, "no fusion: {last:?}");
    assert!(last.recycled_total > 0, "no recycling: {last:?}");
    assert!(seq.stats.detachments > 50, "{:?}", seq.stats);
    for threads in [1, 2, 3, 4, 8] {
        let par = sectors(&pnt, threads);
        assert_same(&seq, &par, &format!("{threads} threads"));
        let p = par.stats.parallel.as_ref().unwrap();
        assert_eq!(p.mode, "sectors", "{p:?}");
        if threads > 1 {
            assert!(p.serial_fraction.unwrap() < 0.5, "{p:?}");
        }
    }
}

#[test]
fn pnt_over_seeds_matches_sequential() {
    for seed in [11, 12, 13] {
        let pnt = small_pnt(seed, 30, 100, 45.0);
        let seq = sequential(&pnt);
        let par = sectors(&pnt, 2);
        assert_same(&seq, &par, &format!("seed {seed}"));
    }
}

/// A kept model can hold a tether break from a halo copy's discarded history. Serials are
/// the maker's event counter, which re-synchronisation sets back, so the committed history
/// can make a tether of that serial again with another break time; the stale break must
/// not break it. With particles taken into kept models (so models are kept long), seed 27
/// at 4 threads did: a synapsin–vesicle tether broke 0.005 early at t = 108.88.
#[test]
fn a_stale_break_does_not_break_a_tether_made_again() {
    let pnt = small_pnt(27, 60, 300, 120.0);
    let seq = sequential(&pnt);
    let par = run_pnt(
        &pnt,
        &PntRunOptions {
            engine_name: "parallel".into(),
            sectors: Some(SectorOptions {
                threads: Some(4),
                take_in: Some(true),
                ..SectorOptions::default()
            }),
            ..PntRunOptions::default()
        },
    )
    .unwrap();
    let p = par.stats.parallel.as_ref().unwrap();
    assert!(p.joined_copies > 0, "no particle was taken in: {p:?}");
    assert_same(&seq, &par, "seed 27, 4 threads, taking particles in");
}

/// Kinase recoveries are taken inside windows, without a whole-model instant; action
/// potentials and fusions are whole-model instants.
#[test]
fn upper_events_take_the_path_they_need() {
    let pnt = small_pnt(5, 30, 100, 45.0);
    let mut run = PntSectorRun::new(
        &pnt,
        &SectorOptions {
            threads: Some(2),
            ..SectorOptions::default()
        },
        false,
    )
    .unwrap();
    run.run_until(Time::new(45.0).unwrap()).unwrap();
    assert!(run.kinase_instants > 20, "{}", run.kinase_instants);
    // Three APs, and fusions two time units after each AP with a docked vesicle.
    assert!(run.whole_instants >= 3, "{}", run.whole_instants);
    assert!(run.whole_instants < 20, "{}", run.whole_instants);
}

/// The long set: more seeds, longer runs, every thread count.
#[test]
#[ignore]
fn pnt_long_set_matches_sequential() {
    for seed in 20..30 {
        let pnt = small_pnt(seed, 60, 300, 120.0);
        let seq = sequential(&pnt);
        for threads in [1, 2, 3, 4, 8] {
            let par = sectors(&pnt, threads);
            assert_same(&seq, &par, &format!("seed {seed}, {threads} threads"));
        }
    }
}
