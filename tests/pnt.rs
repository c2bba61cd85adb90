//! The nerve terminal: conservation of vesicles, release only from docked vesicles and only
//! at action potentials, the synapsin cycle, and scene validation.

mod pnt_support;

use std::path::Path;

use pnt_support::{decode_png, scratch, TINY};

use tps_devs::devs::{Engine, Time};
use tps_devs::output::{read_csv, read_series_table, read_xyz};
use tps_devs::pnt::observe::{mean_over, run_pnt, sample, PntRunOptions, Sample, SERIES_COLUMNS};
use tps_devs::pnt::sweep::RunSummary;
use tps_devs::pnt::{Pnt, DEFAULT_SCENE};
use tps_devs::scene::{load_scene, parse_scene};
use tps_devs::tps::run::{Provenance, TpsRun};

fn opts(until: f64) -> PntRunOptions {
    PntRunOptions {
        until: Some(until),
        ..PntRunOptions::default()
    }
}

/// The compact terminal (vesicles packed at the active zone): the scene of the tests of
/// mechanics below, which need a cluster at the zone from the start.
const COMPACT: &str = include_str!("../scenes/pnt-compact.toml");

fn compact_with(edit: &str, with: &str) -> Pnt {
    assert!(COMPACT.contains(edit), "the compact scene has '{edit}'");
    let text = COMPACT.replace(edit, with);
    Pnt::from_scene(parse_scene(&text, "pnt.toml").unwrap()).unwrap()
}

/// Sample statistics of the mean normalized distance over `[a, b)`: (mean, standard
/// deviation).
fn distance_stats(samples: &[Sample], a: f64, b: f64) -> (f64, f64) {
    let v: Vec<f64> = samples
        .iter()
        .filter(|s| s.t >= a && s.t < b)
        .map(|s| s.mean_normalized_distance)
        .collect();
    let m = v.iter().sum::<f64>() / v.len() as f64;
    let var = v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / v.len() as f64;
    (m, var.sqrt())
}

/// The four behaviours of the paper's Figure 15 in one run's series, each as the issue of
/// the model states it: what fails, in words (empty if all hold), and a line of figures.
///
/// - fall: the mean normalized distance just before the first action potential is at
///   least 20% below its value at t = 0;
/// - temporary rise: after each action potential it rises by at least 0.02 and by at least
///   3 standard deviations of its fluctuation over the 100 time units before it, and peaks
///   within the first third of the interval to the next one (or to the end);
/// - recovery: before the next action potential (the end, after the last) it is back down
///   by at least half the rise;
/// - depletion: vesicles remaining fall at each action potential.
fn four_behaviours(samples: &[Sample], aps: &[f64]) -> (Vec<String>, String) {
    let mut fails = Vec::new();
    let mut line = String::new();
    let d = |s: &Sample| s.mean_normalized_distance;
    let last_before = |t: f64| samples.iter().rev().find(|s| s.t < t).unwrap();
    let end = samples.last().unwrap().t;
    let d0 = d(&samples[0]);
    let pre = d(last_before(aps[0]));
    let fall = 1.0 - pre / d0;
    line += &format!("fall {:.0}% ({d0:.3} -> {pre:.3})", 100.0 * fall);
    if fall < 0.2 {
        fails.push(format!("fall: {:.1}% < 20%", 100.0 * fall));
    }
    for (k, &a) in aps.iter().enumerate() {
        let next = aps.get(k + 1).copied().unwrap_or(end + 1e-9);
        let (base, sd) = distance_stats(samples, a - 100.0, a);
        let after: Vec<&Sample> = samples.iter().filter(|s| s.t > a && s.t < next).collect();
        let peak = *after.iter().max_by(|x, y| d(x).total_cmp(&d(y))).unwrap();
        let rise = d(peak) - base;
        let back = d(peak) - d(after.last().unwrap());
        let ap = k + 1;
        line += &format!(
            "; AP{ap}: rise {rise:.3} ({:.1} sd) at +{:.0}, back {:.0}%",
            rise / sd,
            peak.t - a,
            100.0 * back / rise
        );
        if rise < 0.02 || rise < 3.0 * sd {
            fails.push(format!("rise at AP{ap}: {rise:.4} (sd before {sd:.4})"));
        }
        if peak.t - a > (next.min(end) - a) / 3.0 {
            fails.push(format!("rise at AP{ap}: peak at +{:.0}", peak.t - a));
        }
        if back < 0.5 * rise {
            fails.push(format!("recovery after AP{ap}: {back:.4} of {rise:.4}"));
        }
        let (before, after) = (
            last_before(a).vesicles_remaining,
            after.last().unwrap().vesicles_remaining,
        );
        if after >= before {
            fails.push(format!("depletion at AP{ap}: {before} -> {after}"));
        }
    }
    (fails, line)
}

/// Runs the default scene for each of `seeds` (in parallel on the test's threads), each to
/// its end; the first seed also writes its outputs into `out`.
fn default_runs(seeds: &[u64], out: &Path) -> Vec<(u64, tps_devs::pnt::observe::PntResult)> {
    let threads = std::thread::available_parallelism().map_or(2, |n| n.get().min(seeds.len()));
    let next = std::sync::atomic::AtomicUsize::new(0);
    let results = parking_lot::Mutex::new(Vec::new());
    std::thread::scope(|s| {
        for _ in 0..threads {
            s.spawn(|| loop {
                let k = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                let Some(&seed) = seeds.get(k) else {
                    break;
                };
                let text = DEFAULT_SCENE.replace("seed = 1", &format!("seed = {seed}"));
                let pnt = Pnt::from_scene(parse_scene(&text, "pnt-default.toml").unwrap()).unwrap();
                let o = PntRunOptions {
                    out: (k == 0).then(|| out.to_path_buf()),
                    xyz_every: (k == 0).then_some(300.0),
                    ..PntRunOptions::default()
                };
                let res = run_pnt(&pnt, &o).unwrap();
                results.lock().push((seed, res));
            });
        }
    });
    let mut results = results.into_inner();
    results.sort_by_key(|r| r.0);
    results
}

/// The four behaviours on each of `seeds` of the default scene (each seed on its own), and
/// what every run must do anyway: the failures, one line each.
fn default_scene_behaviour(
    seeds: &[u64],
    out: &Path,
) -> (Vec<String>, Vec<(u64, tps_devs::pnt::observe::PntResult)>) {
    let results = default_runs(seeds, out);
    let mut fails = Vec::new();
    for (seed, res) in &results {
        assert_eq!(
            res.action_potentials,
            vec![600.0, 900.0, 1200.0],
            "seed {seed}"
        );
        let initial = res.samples[0].vesicles_remaining;
        assert_eq!(initial, 200, "the scene asks for 200 vesicles");
        for s in &res.samples {
            // No recycling in the default scene: remaining + released = initial.
            assert_eq!(
                s.vesicles_remaining + s.released_total,
                initial,
                "t = {}",
                s.t
            );
            if s.t < 600.0 {
                assert_eq!(s.released_total, 0, "no release before the first AP");
            }
        }
        assert!(
            res.stats.max_overlap < 1e-9,
            "overlap {}",
            res.stats.max_overlap
        );
        let (f, line) = four_behaviours(&res.samples, &res.action_potentials);
        eprintln!("seed {seed}: {line}");
        fails.extend(f.into_iter().map(|f| format!("seed {seed}: {f}")));
    }
    (fails, results)
}

/// The default scene shows Figure 15's four behaviours ([`four_behaviours`]) on seeds 1–8,
/// each seed on its own, from each run's series: the acceptance check of docs/pnt.md, run
/// with `cargo test --release --test pnt -- --ignored`. It takes ~4 CPU-minutes (8 runs
/// of ~5·10⁶ events, in parallel on the test's threads), more than the test suite may.
#[test]
#[ignore = "8 full runs of the default scene, ~4 CPU-minutes; docs/pnt.md gives its outcome"]
fn default_scene_falls_rises_recovers_and_depletes_on_seeds_1_to_8() {
    let dir = scratch("default-8");
    let (fails, _) = default_scene_behaviour(&[1, 2, 3, 4, 5, 6, 7, 8], &dir);
    let _ = std::fs::remove_dir_all(&dir);
    assert!(fails.is_empty(), "{}", fails.join("\n"));
}

/// The default scene's first seed shows the four behaviours, and its outputs read back
/// whole: the check the test suite affords of the default scene (one run of ~5·10⁶ events).
#[test]
fn default_scene_seed_1_falls_rises_recovers_and_depletes_and_writes_its_outputs() {
    let dir = scratch("default");
    let (fails, results) = default_scene_behaviour(&[1], &dir);
    assert!(fails.is_empty(), "{}", fails.join("\n"));

    // The outputs of seed 1, read back.
    let (_, res) = &results[0];
    let released = res.samples.last().unwrap().released_total;
    let table = read_series_table(&dir.join("series.csv")).unwrap();
    assert_eq!(table.columns, SERIES_COLUMNS);
    assert_eq!(table.rows.len(), (1450.0 / 5.0) as usize + 1);
    let (header, rows) = read_csv(&dir.join("events.csv")).unwrap();
    assert_eq!(header[..2], ["t".to_string(), "kind".to_string()]);
    assert_eq!(
        rows.iter().filter(|r| r[1] == "action_potential").count(),
        3
    );
    assert_eq!(rows.iter().filter(|r| r[1] == "fusion").count(), released);
    for f in [
        "figure15.png",
        "snapshot_t600.png",
        "snapshot_t620.png",
        "snapshot_t680.png",
        "snapshot_t900.png",
    ] {
        let (w, h) = decode_png(&dir.join(f));
        assert!(w > 100 && h > 100, "{f}: {w}x{h}");
    }
    assert!(dir.join("figure15.svg").exists());
    let frames = read_xyz(&dir.join("trajectory.xyz")).unwrap();
    let times: Vec<f64> = frames.iter().map(|f| f.time.unwrap()).collect();
    assert_eq!(times, [0., 300., 600., 900., 1200., 1450.]);
    assert!(frames.iter().all(|f| f.atoms.len() == 1200));
    let gone = frames[5].atoms.iter().filter(|a| !a.3).count();
    assert_eq!(gone, released, "removed particles are flagged, not dropped");
    let stats: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("stats.json")).unwrap()).unwrap();
    assert_eq!(stats["seed"], 1);
    let _ = std::fs::remove_dir_all(&dir);
}

/// The synapsin cycle on the compact terminal: every tether breaks at an action potential,
/// half the bound fraction is back within the time affinity recovery and rebinding take,
/// and without synapsin nothing binds.
#[test]
fn synapsin_lets_go_at_an_action_potential_and_binds_again() {
    let pnt = compact_with("count = 3 }", "count = 1 }");
    let res = run_pnt(&pnt, &opts(760.0)).unwrap();
    let sum = RunSummary::of(&res.samples, &res.action_potentials);
    assert!(sum.bound_before > 0.5, "bound before: {}", sum.bound_before);
    assert_eq!(
        sum.bound_after, 0.0,
        "bound fraction right after the first AP"
    );
    // Affinity returns at 0.02 per tau: half the synapsin may bind again after
    // ln 2 / 0.02 = 35 tau, and the bound fraction cannot be half back before that.
    assert!(
        sum.half_recovery_time > 2f64.ln() / 0.02 * 0.5 && sum.half_recovery_time < 300.0,
        "half recovery after {}",
        sum.half_recovery_time
    );
    let later = mean_over(&res.samples, 700.0, 760.0, |s| s.bound_synapsin_fraction);
    assert!(later > 0.5 * sum.bound_before, "synapsin rebinds: {later}");
    // Only docked vesicles fuse: at most the vesicles docked at the AP are released.
    let released = res.samples.last().unwrap().released_total;
    assert!(released as f64 <= sum.docked_before_first_ap);
    let knockout = compact_with("count = 600", "count = 0");
    let ko = run_pnt(&knockout, &opts(620.0)).unwrap();
    assert!(ko
        .samples
        .iter()
        .all(|s| s.clusters == 0 && s.largest_cluster == 0 && s.bound_synapsin_fraction == 0.0));
    let ko_sum = RunSummary::of(&ko.samples, &ko.action_potentials);
    assert!(
        ko_sum.half_recovery_time.is_nan(),
        "nothing bound, nothing recovers"
    );
}

#[test]
fn without_docking_nothing_is_released() {
    // Only docked vesicles fuse: with docking impossible, action potentials release nothing.
    let pnt = compact_with(
        "probability = 1.0\nlength = 6.0",
        "probability = 0.0\nlength = 6.0",
    );
    let res = run_pnt(&pnt, &opts(610.0)).unwrap();
    assert!(res
        .samples
        .iter()
        .all(|s| s.docked == 0 && s.released_total == 0));
}

#[test]
fn bad_pnt_scenes_name_the_key() {
    for (edit, with, key) in [
        (
            "release_probability = 0.5",
            "release_probability = 1.5",
            "pnt.release_probability",
        ),
        (
            "cap_radius = 113.0",
            "cap_radius = 5000.0",
            "docking[0].cap_radius",
        ),
        ("count = 200", "count = -3", "generate[0].count"),
        ("radius = 20.0", "radius = -20.0", "species[0].radius"),
        ("count = 3 }", "count = -1 }", "pnt.action_potentials.count"),
    ] {
        let text = DEFAULT_SCENE.replace(edit, with);
        let err = parse_scene(&text, "bad.toml")
            .and_then(Pnt::from_scene)
            .unwrap_err();
        assert_eq!(err.key, key, "{err}");
        assert!(err.to_string().starts_with("bad.toml: "), "{err}");
    }
}

#[test]
fn trajectory_interval_key_writes_frames() {
    let text = TINY.replace("until = 140.0", "until = 110.0\ntrajectory_interval = 25.0");
    let pnt = Pnt::from_scene(parse_scene(&text, "tiny.toml").unwrap()).unwrap();
    let dir = scratch("xyz");
    let res = run_pnt(
        &pnt,
        &PntRunOptions {
            out: Some(dir.clone()),
            ..PntRunOptions::default()
        },
    )
    .unwrap();
    let frames = read_xyz(&dir.join("trajectory.xyz")).unwrap();
    // 0, 25, 50, 75, 100 and the end, 110.
    let times: Vec<f64> = frames.iter().map(|f| f.time.unwrap()).collect();
    assert_eq!(times, vec![0.0, 25.0, 50.0, 75.0, 100.0, 110.0]);
    assert!(frames.iter().all(|f| f.atoms.len() == 80));
    let released = res.samples.last().unwrap().released_total;
    assert_eq!(frames[5].atoms.iter().filter(|a| !a.3).count(), released);
    let bad = TINY.replace("until = 140.0", "until = 110.0\ntrajectory_interval = -1.0");
    let err = parse_scene(&bad, "tiny.toml")
        .and_then(Pnt::from_scene)
        .unwrap_err();
    assert_eq!(err.key, "pnt.trajectory_interval");
    let _ = std::fs::remove_dir_all(&dir);
}

/// Binding given as k_on, or as K_d with k_off, becomes the per-collision probability of
/// the Collins–Kimball law (docs/pnt.md, "Binding rates"), computed here from the
/// formula with the default scene's numbers.
#[test]
fn binding_rates_convert_to_a_per_collision_probability() {
    use std::f64::consts::PI;
    // Synapsin (m 0.25) and vesicle (m 1), kT 30, RI rate 1: D = 120 and 30; sigma = 25.
    let sigma: f64 = 25.0;
    let k_coll = PI * sigma * sigma * (8.0 * (30.0 / 0.25 + 30.0) / PI).sqrt();
    let k_d = 4.0 * PI * sigma * (120.0 + 30.0);
    let k_on = |p: f64| 1.0 / (1.0 / k_d + 1.0 / (p * k_coll));
    let probability = |text: &str| {
        let scene = parse_scene(text, "pnt.toml").unwrap();
        let (s, v) = (
            scene.species_index("synapsin").unwrap(),
            scene.species_index("vesicle").unwrap(),
        );
        let rule = scene.system.world.pair(s, v).binding.unwrap();
        (rule.probability, rule.off_rate)
    };
    const RULE: &str = "probability = 0.5\nlength = 31.0\noff_rate = 0.0005\n";
    let with = |rule: &str| {
        assert!(COMPACT.contains(RULE));
        COMPACT.replace(RULE, &format!("{rule}\nlength = 31.0\n"))
    };
    let k = k_on(0.3);
    let (p, off) = probability(&with(&format!("k_on = {k}\noff_rate = 0.0005")));
    assert!((p - 0.3).abs() < 1e-9, "{p}");
    assert_eq!(off, 0.0005);
    // kd = k_off / k_on. A measured k_off includes rebinding: the tether breaks faster, by
    // the escape probability 1 − k_on / k_D.
    let tether = |k_off: f64| k_off / (1.0 - k / k_d);
    let (p, off) = probability(&with(&format!("kd = {}\nk_off = 0.002", 0.002 / k)));
    assert!((p - 0.3).abs() < 1e-9, "{p}");
    assert!((off - tether(0.002)).abs() < 1e-15, "{off}");
    // kd with k_on gives the off side.
    let (p, off) = probability(&with(&format!("kd = 1e-4\nk_on = {k}")));
    assert!((p - 0.3).abs() < 1e-9, "{p}");
    assert!((off - tether(1e-4 * k)).abs() < 1e-15, "{off}");
    for (rule, key, why) in [
        (
            format!("k_on = {}", 1.01 * k_on(1.0)),
            "binding[0].k_on",
            "faster",
        ),
        (
            format!("probability = 0.5\nk_on = {k}"),
            "binding[0].k_on",
            "over-determine",
        ),
        (
            "kd = 1e-6".to_string(),
            "binding[0].kd",
            "needs the measured `k_off`",
        ),
        ("k_on = -1.0".to_string(), "binding[0].k_on", "negative"),
        (
            "probability = 0.5\noff_rate = 1.0\nk_off = 1.0".to_string(),
            "binding[0].k_off",
            "over-determine",
        ),
        (
            "off_rate = 1.0".to_string(),
            "binding[0].probability",
            "on side",
        ),
    ] {
        let err = parse_scene(&with(&rule), "bad.toml").unwrap_err();
        assert_eq!(err.key, key, "{err}");
        assert!(err.reason.contains(why), "{err}");
    }
}

#[test]
fn literature_scene_parses_validates_and_runs() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/pnt-literature.toml");
    let scene = load_scene(&path).unwrap();
    let pnt = Pnt::from_scene(scene).unwrap();
    // The literature's numbers, unscaled (docs/pnt.md).
    let w = &pnt.scene.system.world;
    let v = &w.species[pnt.vesicle as usize];
    assert_eq!((v.radius, pnt.radius), (20.0, 500.0));
    let area = 2.0
        * std::f64::consts::PI
        * pnt.radius
        * pnt.radius
        * (1.0 - (pnt.active_zone_radius / pnt.radius).cos());
    assert!((area / 1e6 - 0.04).abs() < 0.002, "active zone {area} nm^2");
    let res = run_pnt(&pnt, &opts(1.0)).unwrap();
    assert_eq!(res.samples[0].vesicles_remaining, 200);
}

/// The deformable membrane: a shell of tethered particles anchored to the rigid sphere
/// (src/pnt/membrane.rs). It keeps its shape while it fluctuates, and its tethers hold.
#[test]
fn deformable_membrane_holds_its_shape() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/pnt-membrane.toml");
    let pnt = Pnt::from_scene(load_scene(&path).unwrap()).unwrap();
    let m = pnt.membrane.expect("the scene has a membrane");
    let sys = &pnt.scene.system;
    let shell: Vec<usize> = (0..sys.n())
        .filter(|&i| sys.particles[i].species == m)
        .collect();
    // Centres on a sphere of 500 − 15 = 485 at 40 apart: 4π 485² / ((√3/2) 40²) = 2134,
    // less the active zone's hole, the fraction (1 − cos(113/500)) / 2 = 1.27%: 2107.
    assert!(
        (shell.len() as i64 - 2107).abs() <= 5,
        "{} membrane particles",
        shell.len()
    );
    // Each has its neighbour tethers: about six on a closed hexagonal net.
    let per = 2.0 * sys.tethers.len() as f64 / shell.len() as f64;
    assert!((5.0..=7.0).contains(&per), "{per} tethers per particle");
    let mut run = TpsRun::new(pnt.build(), Engine::Sequential, false).unwrap();
    let t = Time::new(100.0).unwrap();
    run.run_until(t, |_| {}).unwrap();
    let stats = run.stats(Provenance::default());
    assert!(
        stats.max_tether_excess < 1e-9,
        "{}",
        stats.max_tether_excess
    );
    assert!(stats.max_overlap < 1e-9, "{}", stats.max_overlap);
    // A net held only by maximum lengths crumples (to ~350 nm by t = 600 in a trial without
    // anchors); anchored with 20 nm of play it stays near 485.
    let radii: Vec<f64> = shell
        .iter()
        .map(|&i| (run.responder().particles()[i].traj.at(t) - pnt.center).length())
        .collect();
    let lo = radii.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = radii.iter().copied().fold(0.0, f64::max);
    let mean = radii.iter().sum::<f64>() / radii.len() as f64;
    // No particle passes the rigid sphere. A particle is anchored only once it has touched
    // the wall, so a single one may wander inwards before that; the shell as a whole keeps
    // its radius to within the anchors' play.
    assert!(hi <= 485.0 + 1e-6, "radii {lo}..{hi}");
    assert!(
        mean > 485.0 - 20.0,
        "the shell crumples: mean radius {mean}"
    );
    assert!(lo < 485.0 - 1.0, "the membrane moves: {lo}");
    // Synapsin still binds vesicles inside it.
    let bound = sample(&pnt, run.responder(), t, 0).bound_synapsin_fraction;
    assert!(bound > 0.5, "bound fraction {bound}");
    // Bad membranes name their key.
    let text = std::fs::read_to_string(&path).unwrap();
    for (edit, with, key) in [
        ("valence = 12", "valence = 3", "pnt.membrane.species"),
        ("spacing = 40.0", "spacing = 25.0", "pnt.membrane.spacing"),
        ("slack = 1.1", "slack = 0.5", "pnt.membrane.slack"),
        ("anchor = 20.0", "anchor = -1.0", "pnt.membrane.anchor"),
    ] {
        assert!(text.contains(edit), "{edit}");
        let err = parse_scene(&text.replace(edit, with), "m.toml")
            .and_then(Pnt::from_scene)
            .unwrap_err();
        assert_eq!(err.key, key, "{err}");
    }
}

/// The binding law end to end: A + B <-> AB in a periodic box, given as a measured k_on and
/// k_off, settles near the law of mass action N_AB V / (N_A N_B) = k_on / k_off. The
/// Collins–Kimball law is an approximation at this mean free path (1/10 of the contact
/// distance): measured, 15% more bound pairs than the law (19% with a 10.5 tether); taking
/// k_off as the tether's own rate, without the rebinding correction, gives 68% more. The
/// mean over 26 samples of a count of ~160 is good to ~4%. Tolerance: 30%.
#[test]
fn measured_rates_give_back_the_equilibrium_constant() {
    let (k_on, k_off, n, side): (f64, f64, f64, f64) = (120.0, 0.02, 1000.0, 300.0);
    let text = format!(
        r#"
seed = 3
[space]
box = [{side:.1}, {side:.1}, {side:.1}]
periodic = [true, true, true]
[[species]]
name = "a"
radius = 5.0
valence = 1
ri = {{ rate = 1.0, kt = 1.0 }}
[[species]]
name = "b"
radius = 5.0
valence = 1
ri = {{ rate = 1.0, kt = 1.0 }}
[[generate]]
species = "a"
count = {n:.0}
kt = 1.0
[[generate]]
species = "b"
count = {n:.0}
kt = 1.0
[[binding]]
species = ["a", "b"]
k_on = {k_on:.3}
k_off = {k_off:.3}
length = 12.0
"#
    );
    let scene = parse_scene(&text, "ab.toml").unwrap();
    let mut run = TpsRun::new(scene.system.build("TPS"), Engine::Sequential, false).unwrap();
    let mut bound = Vec::new();
    for k in 0..=40 {
        let t = Time::new(10.0 * k as f64).unwrap();
        run.run_until(t, |_| {}).unwrap();
        // Relaxation takes ~1 / (k_off + 2 k_on N / V) = 36; sample after 150.
        if k >= 15 {
            let pairs = run.responder().particles()[..n as usize]
                .iter()
                .filter(|p| !p.links.is_empty())
                .count();
            bound.push(pairs as f64);
        }
    }
    let measured = bound.iter().sum::<f64>() / bound.len() as f64;
    // x = (K / V) (N − x)², the smaller root.
    let kv = k_on / k_off / side.powi(3);
    let b = 2.0 * kv * n + 1.0;
    let expect = (b - (b * b - 4.0 * kv * kv * n * n).sqrt()) / (2.0 * kv);
    assert!(
        (measured / expect - 1.0).abs() < 0.3,
        "bound pairs {measured}, law of mass action {expect}"
    );
}

/// The PNT layer keeps the engine's contract: the parallel coordinator commits the
/// sequential run's physics trace (action potential, fusion and affinity loss included).
#[test]
fn parallel_engine_commits_the_same_pnt_trace() {
    let pnt = Pnt::from_scene(parse_scene(TINY, "tiny.toml").unwrap()).unwrap();
    let run = |engine| {
        run_pnt(
            &pnt,
            &PntRunOptions {
                engine,
                ..opts(110.0)
            },
        )
        .unwrap()
    };
    let seq = run(Engine::Sequential);
    let par = run(Engine::Parallel {
        threads: 2,
        threshold: 1,
    });
    assert_eq!(seq.action_potentials, vec![100.0]);
    assert_eq!(seq.stats.trace_hash, par.stats.trace_hash);
    assert_eq!(seq.samples, par.samples);
}

#[test]
fn recycled_vesicles_come_back_and_are_counted() {
    // Released vesicles return 20 τ after fusing: remaining + released − recycled = initial
    // at every row, and the vesicles that come back are really in the compartment again.
    let text = COMPACT.replace(
        "fusion_delay = 2.0",
        "fusion_delay = 2.0\nrecycle_delay = 20.0",
    );
    assert!(text.contains("recycle_delay"));
    let pnt = Pnt::from_scene(parse_scene(&text, "recycle.toml").unwrap()).unwrap();
    let res = tps_devs::pnt::observe::run_pnt(
        &pnt,
        &tps_devs::pnt::observe::PntRunOptions {
            until: Some(700.0),
            ..Default::default()
        },
    )
    .unwrap();
    let initial = res.samples[0].vesicles_remaining;
    for s in &res.samples {
        assert_eq!(
            s.vesicles_remaining + s.released_total - s.recycled_total,
            initial,
            "t = {}",
            s.t
        );
        assert!(s.recycled_total <= s.released_total);
    }
    let last = res.samples.last().unwrap();
    assert!(last.released_total > 0, "something was released");
    assert_eq!(
        last.recycled_total, last.released_total,
        "all released at 600 are back by 700"
    );
    assert!(
        res.stats.max_overlap < 1e-9,
        "re-inserted vesicles never overlap: {}",
        res.stats.max_overlap
    );
}

/// The large benchmark scene validates and holds at least 10^5 particles.
#[test]
fn large_scene_validates() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/scenes/pnt-large.toml");
    let scene = tps_devs::scene::load_scene(std::path::Path::new(path)).unwrap();
    assert!(
        scene.system.n() >= 100_000,
        "{} particles",
        scene.system.n()
    );
    assert!(tps_devs::pnt::Pnt::from_scene(scene).is_ok());
}
