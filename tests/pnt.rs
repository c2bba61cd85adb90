//! The nerve terminal: conservation of vesicles, release only from docked vesicles and only
//! at action potentials, the synapsin cycle, and scene validation.

use std::path::{Path, PathBuf};

use tps_devs::devs::{Engine, Time};
use tps_devs::output::{read_csv, read_series_table, read_xyz};
use tps_devs::pnt::observe::{mean_over, run_pnt, sample, PntRunOptions, SERIES_COLUMNS};
use tps_devs::pnt::sweep::{mean_interval, run_sweep, RunSummary, SweepResult, SweepSpec};
use tps_devs::pnt::{Pnt, DEFAULT_SCENE};
use tps_devs::scene::{load_scene, parse_scene};
use tps_devs::tps::run::{Provenance, TpsRun};

fn opts(until: f64) -> PntRunOptions {
    PntRunOptions {
        until: Some(until),
        ..PntRunOptions::default()
    }
}

fn default_with(edit: &str, with: &str) -> Pnt {
    assert!(
        DEFAULT_SCENE.contains(edit),
        "the default scene has '{edit}'"
    );
    let text = DEFAULT_SCENE.replace(edit, with);
    Pnt::from_scene(parse_scene(&text, "pnt.toml").unwrap()).unwrap()
}

fn scratch(tag: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("tps-devs-pnt-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

fn decode_png(path: &Path) -> (u32, u32) {
    let file = std::fs::File::open(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut reader = png::Decoder::new(std::io::BufReader::new(file))
        .read_info()
        .unwrap();
    let mut buf = vec![0; reader.output_buffer_size().unwrap()];
    let info = reader.next_frame(&mut buf).unwrap();
    (info.width, info.height)
}

/// The default scene's behaviour as docs/pnt.md states it, and its outputs read back.
/// Tolerances come from the spread over seeds 1..8 measured with
/// `tps-devs sweep scenes/pnt-default.toml --param pnt.release_probability --values 0.5
/// --seeds 8` (docs/pnt.md, "Behaviour"): any seed should pass, not just this one.
#[test]
fn default_scene_numbers_and_outputs() {
    let pnt = Pnt::from_scene(parse_scene(DEFAULT_SCENE, "default").unwrap()).unwrap();
    let dir = scratch("default");
    // Past the first AP and its recovery (half of it by ~100 tau), short of the second.
    let until = 760.0;
    let res = run_pnt(
        &pnt,
        &PntRunOptions {
            out: Some(dir.clone()),
            xyz_every: Some(100.0),
            ..opts(until)
        },
    )
    .unwrap();
    let initial = res.samples[0].vesicles_remaining;
    assert_eq!(initial, 200, "the scene asks for 200 vesicles");
    for s in &res.samples {
        // No recycling in the default scene: remaining + released = initial at every row.
        assert_eq!(
            s.vesicles_remaining + s.released_total,
            initial,
            "at t = {}",
            s.t
        );
        if s.t < 600.0 {
            assert_eq!(
                s.released_total, 0,
                "no action potential, no release (t = {})",
                s.t
            );
        }
    }
    assert_eq!(res.action_potentials, vec![600.0], "APs within the run");
    let sum = RunSummary::of(&res.samples, &res.action_potentials);
    // Measured over 8 seeds: 0.909, sd 0.006, all within 0.900..0.918.
    assert!(
        (sum.bound_before - 0.909).abs() < 0.03,
        "bound synapsin fraction before the first AP: {}",
        sum.bound_before
    );
    // Every synapsin loses its affinity at an action potential: all its tethers break.
    assert_eq!(
        sum.bound_after, 0.0,
        "bound fraction right after the first AP"
    );
    // Measured: 96 tau, sd 6, all within 90..105 (5-tau samples).
    assert!(
        (70.0..=130.0).contains(&sum.half_recovery_time),
        "time to recover half the bound fraction: {}",
        sum.half_recovery_time
    );
    // Synapsin holds the vesicles at the active zone: without it the packed start spreads
    // out by diffusion and the mean distance grows. Measured before the first AP, same
    // seeds: 0.30..0.36 with synapsin, 0.39..0.44 without (docs/pnt.md).
    let knockout = default_with("count = 600", "count = 0");
    let ko = run_pnt(&knockout, &opts(600.0)).unwrap();
    assert!(ko
        .samples
        .iter()
        .all(|s| s.clusters == 0 && s.largest_cluster == 0 && s.bound_synapsin_fraction == 0.0));
    let ko_sum = RunSummary::of(&ko.samples, &ko.action_potentials);
    assert!(
        sum.distance_before < ko_sum.distance_before,
        "distance to the active zone with synapsin {} vs without {}",
        sum.distance_before,
        ko_sum.distance_before
    );
    assert!(
        ko_sum.half_recovery_time.is_nan(),
        "nothing bound, nothing recovers"
    );
    // One cluster holds most vesicles before the AP (Figure 14a). Measured: 150 of 200,
    // sd 14, all within 129..166.
    assert!(
        sum.largest_cluster_before > 90.0,
        "largest cluster before the first AP: {}",
        sum.largest_cluster_before
    );
    // Measured: 4.75 docked vesicles, sd 1.6, all within 2..7.
    assert!(
        (1.0..=11.0).contains(&sum.docked_before_first_ap),
        "docked before the first AP: {}",
        sum.docked_before_first_ap
    );
    // Only docked vesicles fuse: the first AP (its fusions land at 602) releases at most the
    // vesicles docked at it.
    let released = res.samples.last().unwrap().released_total;
    assert!(
        released as f64 <= sum.docked_before_first_ap,
        "released {released} of {} docked",
        sum.docked_before_first_ap
    );
    let later = mean_over(&res.samples, 700.0, 760.0, |s| s.bound_synapsin_fraction);
    assert!(later > 0.5 * sum.bound_before, "synapsin rebinds: {later}");
    assert!(
        res.stats.max_overlap < 1e-9,
        "overlap {}",
        res.stats.max_overlap
    );

    // series.csv: the documented columns, one row per sample interval and the end.
    let table = read_series_table(&dir.join("series.csv")).unwrap();
    assert_eq!(table.columns, SERIES_COLUMNS);
    assert_eq!(table.rows.len(), (until / 5.0) as usize + 1);
    let remaining = table.column("vesicles_remaining").unwrap();
    assert_eq!(remaining[0], 200.0);
    // events.csv: the action potential, and one fusion per released vesicle.
    let (header, rows) = read_csv(&dir.join("events.csv")).unwrap();
    assert_eq!(header[..2], ["t".to_string(), "kind".to_string()]);
    let aps: Vec<f64> = rows
        .iter()
        .filter(|r| r[1] == "action_potential")
        .map(|r| r[0].parse().unwrap())
        .collect();
    assert_eq!(aps, vec![600.0]);
    assert_eq!(rows.iter().filter(|r| r[1] == "fusion").count(), released);
    // Figure 15 and the snapshots the scene asks for (Figure 14's times) within the run.
    for f in [
        "figure15.png",
        "snapshot_t600.png",
        "snapshot_t620.png",
        "snapshot_t680.png",
    ] {
        let (w, h) = decode_png(&dir.join(f));
        assert!(w > 100 && h > 100, "{f}: {w}x{h}");
    }
    assert!(dir.join("figure15.svg").exists());
    assert!(
        !dir.join("snapshot_t900.png").exists(),
        "900 is past the run"
    );
    // trajectory.xyz: a frame at 0, 100, ..., 700 and the end, every particle in each,
    // removed vesicles kept with present = 0.
    let frames = read_xyz(&dir.join("trajectory.xyz")).unwrap();
    let times: Vec<f64> = frames.iter().map(|f| f.time.unwrap()).collect();
    assert_eq!(times, [0., 100., 200., 300., 400., 500., 600., 700., 760.]);
    for (k, f) in frames.iter().enumerate() {
        assert_eq!(f.atoms.len(), 800, "frame {k}");
    }
    let gone = frames[8].atoms.iter().filter(|a| !a.3).count();
    assert_eq!(gone, released, "removed particles are flagged, not dropped");
    let stats: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("stats.json")).unwrap()).unwrap();
    assert_eq!(stats["seed"], 1);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn without_docking_nothing_is_released() {
    // Only docked vesicles fuse: with docking impossible, action potentials release nothing.
    let pnt = default_with(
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

/// A small terminal for sweeps and options: 20 vesicles and 60 synapsin near the active
/// zone of a 200 nm sphere, one action potential at 100.
const TINY: &str = r#"
seed = 7

[space]
sphere = { radius = 200.0 }

[[species]]
name = "vesicle"
radius = 20.0
valence = 6
ri = { rate = 1.0, kt = 30.0 }

[[species]]
name = "synapsin"
radius = 5.0
mass = 0.25
valence = 2
ri = { rate = 1.0, kt = 30.0 }

[[generate]]
species = "vesicle"
count = 20
kt = 30.0
within = { center = [0.0, 0.0, -80.0], radius = 110.0 }

[[generate]]
species = "synapsin"
count = 60
kt = 30.0
within = { center = [0.0, 0.0, -80.0], radius = 110.0 }

[[binding]]
species = ["synapsin", "vesicle"]
probability = 0.5
length = 31.0
off_rate = 0.0005

[[docking]]
species = "vesicle"
axis = [0.0, 0.0, -1.0]
cap_radius = 80.0
probability = 1.0
length = 6.0
off_rate = 0.0005

[pnt]
vesicle = "vesicle"
synapsin = "synapsin"
until = 140.0
sample_interval = 5.0
action_potential_times = [100.0]
release_probability = 1.0
fusion_delay = 2.0
affinity_recovery_rate = 0.05
"#;

fn tiny_sweep(key: &str, values: &[&str], seeds: u64) -> Result<SweepResult, String> {
    run_sweep(
        &SweepSpec {
            text: TINY.into(),
            file: "tiny.toml".into(),
            key: key.into(),
            values: values.iter().map(|v| v.to_string()).collect(),
            seeds,
            until: None,
            threads: Some(2),
        },
        false,
    )
    .map_err(|e| e.to_string())
}

#[test]
fn sweep_over_synapsin_count_writes_its_table_and_plot() {
    let res = tiny_sweep("generate.1.count", &["0", "60"], 2).unwrap();
    assert_eq!(res.runs.len(), 4);
    let seeds: Vec<u64> = res.runs.iter().map(|r| r.seed).collect();
    assert_eq!(seeds, vec![7, 8, 7, 8], "seeds are the scene's plus 0..K-1");
    for r in &res.runs {
        let s = r.summary;
        if r.value == 0.0 {
            assert_eq!(s.bound_before, 0.0, "no synapsin, nothing bound");
        } else {
            assert!(s.bound_before > 0.0, "synapsin binds: {s:?}");
        }
        // Release probability 1: every vesicle docked at the AP fuses, and the AP is the
        // run's only one.
        assert_eq!(s.release_per_ap, s.docked_before_first_ap, "{s:?}");
    }
    let dir = scratch("sweep");
    let files = res.write(&dir).unwrap();
    assert!(files.iter().any(|f| f.ends_with("sweep.svg")));
    let t = read_series_table(&dir.join("sweep.csv")).unwrap();
    assert_eq!(t.rows.len(), 2);
    assert_eq!(t.column("value").unwrap(), vec![0.0, 60.0]);
    assert_eq!(t.column("seeds").unwrap(), vec![2.0, 2.0]);
    for c in ["docked_before_first_ap", "release_per_ap", "bound_before"] {
        let m = t.column(&format!("{c}_mean")).unwrap();
        let lo = t.column(&format!("{c}_lo95")).unwrap();
        let hi = t.column(&format!("{c}_hi95")).unwrap();
        for i in 0..2 {
            assert!(
                lo[i] <= m[i] && m[i] <= hi[i],
                "{c}: {} {} {}",
                lo[i],
                m[i],
                hi[i]
            );
        }
    }
    let (header, runs) = read_csv(&dir.join("sweep_runs.csv")).unwrap();
    assert_eq!(runs.len(), 4);
    assert_eq!(header.last().map(String::as_str), Some("trace_hash"));
    for (row, run) in runs.iter().zip(&res.runs) {
        assert_eq!(row.last(), Some(&run.trace_hash));
        assert_eq!(run.trace_hash.len(), 16, "{}", run.trace_hash);
    }
    let (w, h) = decode_png(&dir.join("sweep.png"));
    assert!(w > 100 && h > 100);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn sweep_rejects_unknown_keys_and_bad_values() {
    for (key, values, wanted) in [
        ("generate.5.count", "1", "has 2 entries, no index 5"),
        ("pnt.no_such_key", "1", "unknown field `no_such_key`"),
        ("nothing.count", "1", "the scene has no key 'nothing'"),
        ("generate.x.count", "1", "must be an index"),
        ("generate.1.count", "many", "'many' is not a number"),
        ("generate.1.count", "2.5", "not an integer"),
        ("pnt.release_probability", "1.5", "pnt.release_probability"),
    ] {
        let err = tiny_sweep(key, &[values], 1).unwrap_err();
        assert!(err.contains(wanted), "{key} = {values}: {err}");
    }
}

#[test]
fn mean_interval_is_students_t() {
    // 1, 2, 3: mean 2, s = 1, t(0.975, 2) = 4.303, half width 4.303 / sqrt(3).
    let (m, lo, hi, n) = mean_interval(&[1.0, 2.0, 3.0]);
    let half = 4.303 / 3f64.sqrt();
    assert_eq!((m, n), (2.0, 3));
    assert!((lo - (2.0 - half)).abs() < 1e-12 && (hi - (2.0 + half)).abs() < 1e-12);
    // NaN (a run without the event) is left out, not averaged in.
    assert_eq!(mean_interval(&[f64::NAN, 4.0]), (4.0, 4.0, 4.0, 1));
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
        assert!(DEFAULT_SCENE.contains(RULE));
        DEFAULT_SCENE.replace(RULE, &format!("{rule}\nlength = 31.0\n"))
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
    let text = DEFAULT_SCENE.replace(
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
