//! Checkpoint and resume of nerve-terminal runs through the command line: a run resumed
//! from any of its checkpoints, through action potentials, fusion, synapsin recovery and
//! recycling, ends with the uninterrupted run's trace and physics stats and writes the same
//! output series byte for byte (samples, events, snapshots, the trajectory appended to
//! without gaps or repeats); a run stopped by SIGINT resumes to the uninterrupted end; a
//! trajectory that is not the one the checkpoint recorded is refused.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use serde_json::Value;
use tps_devs::checkpoint::list_checkpoints;

const BIN: &str = env!("CARGO_BIN_EXE_tps-devs");

/// The stats that are functions of the committed trace and the state it leads to (wall
/// time and transition and stale counts are the engine's own).
const PHYSICS: [&str; 14] = [
    "trace_hash",
    "events",
    "collisions",
    "tether_collisions",
    "wall_collisions",
    "impulses",
    "attachments",
    "detachments",
    "escapes",
    "sim_time",
    "kinetic_energy",
    "energy_drift",
    "max_overlap",
    "max_tether_excess",
];

/// Outputs that must be identical, byte for byte, between a resumed and a whole run.
const SERIES: [&str; 5] = [
    "series.csv",
    "events.csv",
    "trajectory.xyz",
    "snapshot_t30.png",
    "snapshot_t55.5.png",
];

fn scratch(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("tps-devs-pntres-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// The compact nerve terminal, shortened: action potentials at 30, 60 and 90, recycling
/// after 15, snapshots at 30 and 55.5, to t = 110.
fn short_scene(dir: &Path) -> PathBuf {
    let text = include_str!("../scenes/pnt-compact.toml");
    let mut out = String::new();
    for line in text.lines() {
        let l = if line.starts_with("until =") {
            "until = 110.0".to_string()
        } else if line.starts_with("action_potentials =") {
            "action_potentials = { start = 30.0, interval = 30.0, count = 3 }\nrecycle_delay = 15.0"
                .to_string()
        } else if line.starts_with("snapshots =") {
            "snapshots = [30.0, 55.5]".to_string()
        } else {
            line.to_string()
        };
        out.push_str(&l);
        out.push('\n');
    }
    for key in ["until =", "action_potentials =", "snapshots ="] {
        assert!(
            text.lines().any(|l| l.starts_with(key)),
            "default scene lost '{key}'"
        );
    }
    let p = dir.join("pnt-short.toml");
    std::fs::write(&p, out).unwrap();
    p
}

fn cli(args: &[&str]) -> Output {
    let o = Command::new(BIN).args(args).output().unwrap();
    assert!(o.status.success(), "tps-devs {args:?} failed: {o:?}");
    o
}

fn json(path: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

fn physics(dir: &Path) -> Vec<(&'static str, Value)> {
    let s = json(&dir.join("stats.json"));
    PHYSICS.iter().map(|&k| (k, s[k].clone())).collect()
}

fn assert_same_outputs(a: &Path, b: &Path, what: &str) {
    assert_eq!(physics(a), physics(b), "{what}: physics stats differ");
    for f in SERIES {
        let (x, y) = (std::fs::read(a.join(f)), std::fs::read(b.join(f)));
        let (x, y) = (x.unwrap(), y.unwrap_or_default());
        assert!(!x.is_empty(), "{what}: {f} is empty");
        assert!(
            x == y,
            "{what}: {f} differs ({} vs {} bytes)",
            x.len(),
            y.len()
        );
    }
}

fn path(p: &Path) -> &str {
    p.to_str().unwrap()
}

#[test]
fn a_nerve_terminal_resumed_from_any_checkpoint_writes_the_uninterrupted_run() {
    let dir = scratch("every");
    let scene = short_scene(&dir);
    let (whole, ckd) = (dir.join("whole"), dir.join("ckd"));
    let common = ["--xyz-every", "10", "--quiet"];
    cli(&[&["run", path(&scene), "--out", path(&whole)], &common[..]].concat());
    cli(&[
        &[
            "run",
            path(&scene),
            "--out",
            path(&ckd),
            "--checkpoint-every",
            "25",
        ],
        &common[..],
    ]
    .concat());
    // Taking checkpoints changes nothing of the run.
    assert_same_outputs(&whole, &ckd, "checkpointed run");
    let events = std::fs::read_to_string(whole.join("events.csv")).unwrap();
    for kind in ["action_potential", "fusion"] {
        assert!(events.contains(kind), "the scene never had a {kind}");
    }
    let files = list_checkpoints(&ckd.join("checkpoints")).unwrap();
    let times: Vec<f64> = files.iter().map(|f| f.0.as_f64()).collect();
    assert_eq!(times, [25.0, 50.0, 75.0, 100.0]);
    for (t, file) in &files {
        let out = dir.join(format!("resumed-{}", t.as_f64()));
        cli(&["resume", path(file), "--out", path(&out), "--quiet"]);
        assert_same_outputs(&whole, &out, &format!("resumed from t = {}", t.as_f64()));
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_resumed_nerve_terminal_runs_on_past_the_original_end() {
    let dir = scratch("longer");
    let scene = short_scene(&dir);
    let (short, long) = (dir.join("short"), dir.join("long"));
    cli(&[
        "run",
        path(&scene),
        "--out",
        path(&short),
        "--checkpoint-every",
        "40",
        "--quiet",
    ]);
    cli(&[
        "run",
        path(&scene),
        "--out",
        path(&long),
        "--until",
        "140",
        "--quiet",
    ]);
    let files = list_checkpoints(&short.join("checkpoints")).unwrap();
    let out = dir.join("resumed");
    cli(&[
        "resume",
        path(&files[1].1),
        "--until",
        "140",
        "--out",
        path(&out),
        "--quiet",
    ]);
    assert_eq!(physics(&long), physics(&out));
    for f in ["series.csv", "events.csv"] {
        assert_eq!(
            std::fs::read(long.join(f)).unwrap(),
            std::fs::read(out.join(f)).unwrap(),
            "{f}"
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_sector_engine_resumes_a_nerve_terminal_to_the_sequential_trace() {
    let dir = scratch("par");
    let scene = short_scene(&dir);
    let (seq, par) = (dir.join("seq"), dir.join("par"));
    let trace = |name: &str| dir.join(name);
    let seq_trace = trace("seq.trace");
    cli(&[
        "run",
        path(&scene),
        "--out",
        path(&seq),
        "--trace",
        path(&seq_trace),
        "--quiet",
    ]);
    cli(&[
        "run",
        path(&scene),
        "--out",
        path(&par),
        "--engine",
        "parallel",
        "--threads",
        "3",
        "--checkpoint-every",
        "45",
        "--trace",
        path(&trace("par.trace")),
        "--quiet",
    ]);
    let files = list_checkpoints(&par.join("checkpoints")).unwrap();
    let out = dir.join("resumed");
    std::fs::remove_file(trace("par.trace")).unwrap();
    cli(&["resume", path(&files[0].1), "--out", path(&out), "--quiet"]);
    assert_eq!(physics(&seq), physics(&out));
    // The trace file: one 73-byte record per physics record (tps::observe), the same bytes
    // on both engines, and written whole again by the resumed run (its checkpoint kept the
    // bytes so far and the file's name).
    let bytes = std::fs::read(&seq_trace).unwrap();
    let events = json(&seq.join("stats.json"))["events"].as_u64().unwrap();
    assert_eq!(bytes.len() % 73, 0);
    assert!(
        bytes.len() as u64 / 73 >= events && events > 0,
        "{}",
        bytes.len()
    );
    assert!(std::fs::read(trace("par.trace")).unwrap() == bytes);
    let (whole, resumed) = (json(&par.join("stats.json")), json(&out.join("stats.json")));
    assert_eq!(resumed["threads"], 3);
    // The sector engine's own figures cover the whole run, not only the resumed part.
    let committed = |s: &Value| s["parallel"]["committed_events"].as_u64().unwrap();
    assert!(committed(&whole) > 0);
    assert_eq!(committed(&resumed), committed(&whole));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_trajectory_that_is_not_the_checkpointed_one_is_refused() {
    let dir = scratch("traj");
    let scene = short_scene(&dir);
    let a = dir.join("a");
    cli(&[
        "run",
        path(&scene),
        "--out",
        path(&a),
        "--checkpoint-every",
        "50",
        "--xyz-every",
        "10",
        "--quiet",
    ]);
    let files = list_checkpoints(&a.join("checkpoints")).unwrap();
    let traj = a.join("trajectory.xyz");
    let mut bytes = std::fs::read(&traj).unwrap();
    // One digit of the first frame's first particle changes.
    let k = bytes
        .iter()
        .enumerate()
        .skip(200)
        .find(|(_, b)| b.is_ascii_digit())
        .unwrap()
        .0;
    bytes[k] = if bytes[k] == b'7' { b'8' } else { b'7' };
    std::fs::write(&traj, &bytes).unwrap();
    let o = Command::new(BIN)
        .args(["resume", path(&files[0].1), "--quiet"])
        .output()
        .unwrap();
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("trajectory.xyz") && err.contains("not the file this run wrote"),
        "{err}"
    );
    // Cut short before the checkpoint's frames end: refused too.
    std::fs::write(&traj, &bytes[..bytes.len() / 4]).unwrap();
    let o = Command::new(BIN)
        .args(["resume", path(&files[0].1), "--quiet"])
        .output()
        .unwrap();
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("not the file this run wrote"), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[cfg(unix)]
#[test]
fn a_nerve_terminal_stopped_by_sigint_resumes_to_the_uninterrupted_end() {
    use std::time::{Duration, Instant};
    let dir = scratch("sigint");
    let a = dir.join("a");
    let scene = concat!(env!("CARGO_MANIFEST_DIR"), "/scenes/pnt-compact.toml");
    let mut c = Command::new(BIN)
        .args([
            "run",
            scene,
            "--until",
            "1000000",
            "--xyz-every",
            "5",
            "--out",
            path(&a),
            "--quiet",
            // Past the output estimate of a run this long; it is stopped within a second.
            "--force",
        ])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(Duration::from_millis(700));
    assert!(Command::new("kill")
        .args(["-INT", &c.id().to_string()])
        .status()
        .unwrap()
        .success());
    let t0 = Instant::now();
    while c.try_wait().unwrap().is_none() {
        assert!(
            t0.elapsed() < Duration::from_secs(60),
            "no stop after SIGINT"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    assert_eq!(c.wait().unwrap().code(), Some(130));
    let stopped = json(&a.join("stats.json"));
    assert_eq!(stopped["interrupted"], true);
    let files = list_checkpoints(&a.join("checkpoints")).unwrap();
    assert_eq!(files.len(), 1, "{files:?}");
    let stop = stopped["sim_time"].as_f64().unwrap();
    assert!(stop > 0.0);
    let end = ((stop / 5.0).ceil() * 5.0 + 10.0).to_string();
    let (b, whole) = (dir.join("b"), dir.join("whole"));
    cli(&[
        "resume",
        path(&files[0].1),
        "--until",
        &end,
        "--out",
        path(&b),
        "--quiet",
    ]);
    cli(&[
        "run",
        scene,
        "--until",
        &end,
        "--xyz-every",
        "5",
        "--out",
        path(&whole),
        "--quiet",
    ]);
    assert_eq!(json(&b.join("stats.json"))["interrupted"], false);
    assert_eq!(physics(&whole), physics(&b));
    for f in ["series.csv", "events.csv", "trajectory.xyz"] {
        assert!(
            std::fs::read(whole.join(f)).unwrap() == std::fs::read(b.join(f)).unwrap(),
            "{f} differs"
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// Options a nerve-terminal run cannot honour are refused, naming the scene and the
/// option, before anything is written.
#[test]
fn options_a_nerve_terminal_run_cannot_honour_are_refused() {
    let dir = scratch("refused");
    let scene = short_scene(&dir);
    for (option, value) in [("--events", "100"), ("--warmup", "100")] {
        let out = dir.join(option.trim_start_matches('-'));
        let o = Command::new(BIN)
            .args(["run", path(&scene), "--quiet", "--out", path(&out)])
            .args([option, value])
            .output()
            .unwrap();
        assert!(!o.status.success(), "{option} was accepted");
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(err.contains(option), "{option}: {err}");
        assert!(err.contains("pnt-short.toml"), "{option}: {err}");
        assert!(!out.exists(), "{option}: an output folder was written");
    }
    let _ = std::fs::remove_dir_all(&dir);
}
