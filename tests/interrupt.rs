//! Ctrl-C during `tps-devs run`: the first SIGINT (or SIGTERM) stops the run at the next
//! event and every output is written whole, with `interrupted: true` in the stats and exit
//! status 130; a second one exits at once and leaves no temporary file behind.
#![cfg(unix)]

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

const BIN: &str = env!("CARGO_BIN_EXE_tps-devs");
const COMPACT_SCENE: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/scenes/pnt-compact.toml");

fn scratch(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("tps-devs-int-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn start(args: &[&str]) -> Child {
    Command::new(BIN)
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

fn signal(c: &Child, sig: &str) {
    let ok = Command::new("kill")
        .args([sig, &c.id().to_string()])
        .status()
        .unwrap()
        .success();
    assert!(ok, "kill {sig} failed");
}

/// Waits for the child, killing it (and failing) if it does not stop within a minute.
fn finish(mut c: Child) -> Output {
    let t0 = Instant::now();
    while c.try_wait().unwrap().is_none() {
        if t0.elapsed() > Duration::from_secs(60) {
            let _ = c.kill();
            panic!("the run did not stop after the signal");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    c.wait_with_output().unwrap()
}

fn stats(path: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(path).unwrap();
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}\n{text}", path.display()))
}

/// Names in `dir` starting with '.': temporary files of unfinished writes.
fn hidden(dir: &Path) -> Vec<String> {
    std::fs::read_dir(dir)
        .map(|r| {
            r.map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
                .filter(|n| n.starts_with('.'))
                .collect()
        })
        .unwrap_or_default()
}

#[test]
fn sigint_stops_a_tps_run_and_writes_whole_outputs() {
    let dir = scratch("tps");
    let scene = dir.join("gas.toml");
    let text = tps_devs::app::scene_gas(&tps_devs::scene::gas::GasOptions {
        n: 500,
        eta: 0.3,
        seed: 3,
        lattice: tps_devs::scene::spec::Lattice::Random,
        kt: 1.0,
        ri_rate: None,
        ri_alpha: 0.0,
    })
    .unwrap();
    std::fs::write(&scene, text).unwrap();
    let out = dir.join("out");
    let (stats_path, trace) = (dir.join("stats.json"), dir.join("trace.bin"));
    let c = start(&[
        "run",
        scene.to_str().unwrap(),
        "--events",
        "1000000000000",
        "--out",
        out.to_str().unwrap(),
        "--stats",
        stats_path.to_str().unwrap(),
        "--trace",
        trace.to_str().unwrap(),
        "--quiet",
    ]);
    std::thread::sleep(Duration::from_millis(1500));
    signal(&c, "-INT");
    let o = finish(c);
    assert_eq!(o.status.code(), Some(130), "{o:?}");
    let s = stats(&out.join("stats.json"));
    assert_eq!(s["interrupted"], true, "{s}");
    let events = s["events"].as_u64().unwrap();
    assert!(events > 0 && events < 1_000_000_000_000, "{s}");
    assert!(s["sim_time"].as_f64().unwrap() > 0.0, "{s}");
    assert_eq!(stats(&stats_path), s);
    // The line on stdout is the same stats.
    let line: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(line["trace_hash"], s["trace_hash"]);
    // The trace holds every physics event of the run (warm-up 0, so all of them).
    let bytes = std::fs::read(&trace).unwrap();
    assert!(!bytes.is_empty());
    assert!(hidden(&out).is_empty() && hidden(&dir).is_empty());
}

#[test]
fn sigterm_stops_a_pnt_run_and_writes_whole_outputs() {
    let dir = scratch("pnt");
    let out = dir.join("out");
    let c = start(&[
        "run",
        COMPACT_SCENE,
        "--until",
        "10000000",
        "--out",
        out.to_str().unwrap(),
        "--xyz-every",
        "50",
        "--quiet",
        // A run this long would write more than the disk limit: it is stopped long before.
        "--force",
    ]);
    std::thread::sleep(Duration::from_millis(2000));
    signal(&c, "-TERM");
    let o = finish(c);
    assert_eq!(o.status.code(), Some(130), "{o:?}");
    let s = stats(&out.join("stats.json"));
    assert_eq!(s["interrupted"], true, "{s}");
    let sim_time = s["sim_time"].as_f64().unwrap();
    assert!(sim_time > 0.0 && sim_time < 1e7, "{s}");
    // The series is whole and on its grid (every 5 τ), ending at or before the stop.
    let series = tps_devs::output::read_series_table(&out.join("series.csv")).unwrap();
    let t = series.column("t").unwrap();
    assert!(t.len() >= 2, "{} rows", t.len());
    for (k, &tk) in t.iter().enumerate() {
        assert_eq!(tk, 5.0 * k as f64);
    }
    assert!(*t.last().unwrap() <= sim_time);
    tps_devs::output::read_csv(&out.join("events.csv")).unwrap();
    let frames = tps_devs::output::read_xyz(&out.join("trajectory.xyz")).unwrap();
    assert!(!frames.is_empty());
    assert!(out.join("figure15.png").exists());
    assert!(hidden(&out).is_empty(), "{:?}", hidden(&out));
}

#[test]
fn a_second_signal_exits_at_once_without_leaving_a_temporary_file() {
    let dir = scratch("twice");
    let out = dir.join("out");
    // A trajectory streams into a temporary file for the whole run.
    let c = start(&[
        "run",
        COMPACT_SCENE,
        "--until",
        "1000000",
        "--out",
        out.to_str().unwrap(),
        "--xyz-every",
        "1",
        "--quiet",
        "--force",
    ]);
    let t0 = Instant::now();
    while hidden(&out).is_empty() && t0.elapsed() < Duration::from_secs(30) {
        std::thread::sleep(Duration::from_millis(10));
    }
    assert!(
        !hidden(&out).is_empty(),
        "the trajectory's temporary file never appeared"
    );
    // Two signals that reach the process together: while it is stopped, SIGINT and SIGTERM
    // both wait (two of the same kind would merge into one), and both are delivered on
    // SIGCONT, before the run could finish its outputs after the first.
    signal(&c, "-STOP");
    signal(&c, "-INT");
    signal(&c, "-TERM");
    signal(&c, "-CONT");
    let o = finish(c);
    assert_eq!(o.status.code(), Some(130), "{o:?}");
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("second interrupt"), "{err}");
    assert!(hidden(&out).is_empty(), "{:?}", hidden(&out));
    // Whatever files there are, are whole.
    if out.join("trajectory.xyz").exists() {
        tps_devs::output::read_xyz(&out.join("trajectory.xyz")).unwrap();
    }
    if out.join("stats.json").exists() {
        stats(&out.join("stats.json"));
    }
}

#[test]
fn a_stopped_run_stands_at_its_last_transition() {
    use std::sync::atomic::{AtomicBool, Ordering};
    use std::sync::Arc;
    use tps_devs::devs::Engine;
    use tps_devs::tps::run::{Provenance, TpsRun};
    let scene = tps_devs::scene::parse_scene(
        &tps_devs::app::scene_gas(&tps_devs::scene::gas::GasOptions {
            n: 64,
            eta: 0.2,
            seed: 1,
            lattice: tps_devs::scene::spec::Lattice::Random,
            kt: 1.0,
            ri_rate: None,
            ri_alpha: 0.0,
        })
        .unwrap(),
        "gas.toml",
    )
    .unwrap();
    let mut run = TpsRun::new(scene.system.build("TPS"), Engine::Sequential, false).unwrap();
    let stop = Arc::new(AtomicBool::new(false));
    run.stop = Some(stop.clone());
    run.run_events(1000, |_| {}).unwrap();
    assert!(!run.interrupted());
    let (t, events) = (run.now(), run.physics_events());
    stop.store(true, Ordering::Relaxed);
    run.run_until(t.plus(100.0), |_| {}).unwrap();
    run.run_events(1000, |_| {}).unwrap();
    assert!(run.interrupted());
    // Not one more step, and the clock did not jump to the time asked for.
    assert_eq!((run.now(), run.physics_events()), (t, events));
    assert!(run.stats(Provenance::default()).interrupted);
}
