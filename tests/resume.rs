//! Checkpoint and resume of TPS runs: a run resumed from any of its checkpoints commits the
//! uninterrupted run's trace bit for bit and reports the same whole-run physics stats, on
//! the sequential engine and the sector engine at 1 and 3 threads; taking the checkpoints
//! changes nothing; bad checkpoint files, and a nerve-terminal checkpoint where a TPS run
//! is expected, are refused with the reason; a run stopped by SIGINT leaves a checkpoint that resumes to the same end.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use serde_json::Value;
use tps_devs::app::{resume_job, tps_job, ResumeArgs, RunArgs};
use tps_devs::checkpoint::list_checkpoints;
use tps_devs::scene::gas::GasOptions;
use tps_devs::scene::parse_scene;
use tps_devs::scene::spec::Lattice;
use tps_devs::tps::resume::TpsJob;
use tps_devs::tps::run::Provenance;

const BIN: &str = env!("CARGO_BIN_EXE_tps-devs");
const TAUT: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/scenes/stiff/taut_chains.toml");
const PNT: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/scenes/pnt-compact.toml");

/// The stats that are functions of the committed trace and the state it leads to; wall
/// time, transition and stale counts and the sector engine's figures are the engine's own.
const PHYSICS: [&str; 23] = [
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
    "particles",
    "kinetic_energy",
    "kinetic_temperature",
    "momentum",
    "energy_drift",
    "momentum_drift",
    "mean_free_time",
    "compressibility_z",
    "mean_squared_displacement",
    "max_overlap",
    "max_tether_excess",
    "max_events_at_one_instant",
    "seed",
];

fn scratch(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("tps-devs-resume-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn gas(n: usize, ri_rate: Option<f64>) -> String {
    tps_devs::app::scene_gas(&GasOptions {
        n,
        eta: 0.3,
        seed: 5,
        lattice: Lattice::Random,
        kt: 1.0,
        ri_rate,
        ri_alpha: 0.4,
    })
    .unwrap()
}

fn physics(s: &Value) -> Vec<(&'static str, Value)> {
    PHYSICS.iter().map(|&k| (k, s[k].clone())).collect()
}

fn stats_of(job: &mut TpsJob) -> Value {
    let label = job.plan.engine_label.clone();
    serde_json::to_value(job.run.stats(Provenance {
        scene_hash: String::new(),
        engine: label,
        engine_choice: None,
    }))
    .unwrap()
}

/// How a run of the matrix goes.
struct Case<'a> {
    tag: &'a str,
    text: String,
    warmup: u64,
    until: Option<f64>,
    events: Option<u64>,
    every: f64,
}

/// Runs `case` uninterrupted, then with checkpoints, then resumed from every checkpoint,
/// on `engine` with `threads`; every run's physics stats must be the uninterrupted one's.
fn check_case(case: &Case, engine: &str, threads: Option<usize>) -> (usize, Value) {
    let scene = parse_scene(&case.text, case.tag).unwrap();
    let dir = scratch(&format!("{}-{engine}-{threads:?}", case.tag));
    let args = RunArgs {
        engine: engine.into(),
        threads,
        until: case.until,
        events: case.events,
        warmup: case.warmup,
        out: dir.join("out"),
        quiet: true,
        ..RunArgs::default()
    };
    let mut whole = tps_job(&scene, &case.text, &args).unwrap();
    whole.drive(|_, _| {}).unwrap();
    let reference = stats_of(&mut whole);
    assert!(reference["events"].as_u64().unwrap() > 0, "{reference}");

    let ck_dir = dir.join("ck");
    let mut with = tps_job(
        &scene,
        &case.text,
        &RunArgs {
            checkpoint_every: Some(case.every),
            checkpoint: Some(ck_dir.clone()),
            ..args.clone()
        },
    )
    .unwrap();
    with.drive(|_, _| {}).unwrap();
    let what = format!("{} on {engine} {threads:?}", case.tag);
    assert_eq!(
        physics(&stats_of(&mut with)),
        physics(&reference),
        "{what}: taking checkpoints changed the run"
    );
    let files = list_checkpoints(&ck_dir).unwrap();
    assert_eq!(files.len(), with.written.len());
    assert!(files.len() >= 2, "{what}: only {} checkpoints", files.len());
    for (t, path) in &files {
        let (mut resumed, _) = resume_job(
            path,
            &ResumeArgs {
                out: Some(dir.join("resumed")),
                quiet: true,
                ..ResumeArgs::default()
            },
        )
        .unwrap();
        assert_eq!(resumed.run.now(), *t);
        resumed.drive(|_, _| {}).unwrap();
        let stats = stats_of(&mut resumed);
        assert_eq!(
            physics(&stats),
            physics(&reference),
            "{what}: resumed from t = {}",
            t.as_f64()
        );
        // The sector engine's own figures cover the whole run too: every event it
        // committed, before the checkpoint and after.
        let committed = |s: &Value| s["parallel"]["committed_events"].clone();
        assert_eq!(committed(&stats), committed(&reference), "{what}");
        if engine == "parallel" {
            assert!(committed(&stats).as_u64().unwrap() > 0, "{what}: {stats}");
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
    (files.len(), reference)
}

/// The matrix over engines; returns the (common) reference stats.
fn check_all_engines(case: &Case) -> Value {
    let mut refs: Vec<Value> = Vec::new();
    for (engine, threads) in [
        ("sequential", None),
        ("parallel", Some(1)),
        ("parallel", Some(3)),
    ] {
        refs.push(check_case(case, engine, threads).1);
    }
    // The sector engine commits the sequential trace.
    for r in &refs[1..] {
        assert_eq!(physics(r), physics(&refs[0]), "{}", case.tag);
    }
    refs.swap_remove(0)
}

#[test]
fn gas_with_random_impulses_resumes_to_the_same_trace() {
    let r = check_all_engines(&Case {
        tag: "ri",
        text: gas(300, Some(0.5)),
        warmup: 300,
        until: Some(2.0),
        events: None,
        every: 0.45,
    });
    assert!(r["impulses"].as_u64().unwrap() > 0, "{r}");
}

#[test]
fn periodic_gas_resumes_to_the_same_trace_with_checkpoints_in_the_warmup() {
    let text = gas(400, None);
    // The warm-up covers the first checkpoints: the window begins after a resume.
    let case = Case {
        tag: "gas",
        text,
        warmup: 3000,
        until: None,
        events: Some(6000),
        every: 0.7,
    };
    check_all_engines(&case);
}

#[test]
fn tethered_chains_in_a_walled_box_resume_to_the_same_trace() {
    // The taut chains with slack tethers, long enough for beads to reach the walls.
    let text = std::fs::read_to_string(TAUT)
        .unwrap()
        .replace("length = 1.000001", "length = 1.5");
    let r = check_all_engines(&Case {
        tag: "chains",
        text,
        warmup: 0,
        until: Some(30.0),
        events: None,
        every: 7.0,
    });
    assert!(r["tether_collisions"].as_u64().unwrap() > 0, "{r}");
    assert!(r["wall_collisions"].as_u64().unwrap() > 0, "{r}");
}

#[test]
fn tc_model_resumes_to_the_same_trace() {
    // The per-particle collision times ride in the checkpoint: with t_c = 0.5 most
    // collisions after a resume fall within t_c of one before it.
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/scenes/stiff/inelastic_tc.toml"
    ))
    .unwrap()
    .replace("tc = 1e-5", "tc = 0.5");
    let r = check_all_engines(&Case {
        tag: "tc",
        text,
        warmup: 0,
        until: Some(4.0),
        events: None,
        every: 0.9,
    });
    assert!(r["collisions"].as_u64().unwrap() > 1000, "{r}");
}

#[test]
fn taut_chains_resume_to_the_same_trace() {
    // Sequential only: the sector engine's first window on this scene speculates millions
    // of rattles before it adapts (tens of seconds).
    let (n, _) = check_case(
        &Case {
            tag: "taut",
            text: std::fs::read_to_string(TAUT).unwrap(),
            warmup: 0,
            until: None,
            events: Some(30_000),
            every: 0.0002,
        },
        "sequential",
        None,
    );
    assert!(n >= 3);
}

fn cli(args: &[&str]) -> Output {
    Command::new(BIN).args(args).output().unwrap()
}

fn json(path: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

#[test]
fn the_command_line_resumes_with_the_same_stats_and_trace_bytes() {
    let dir = scratch("cli");
    let scene = dir.join("gas.toml");
    std::fs::write(&scene, gas(200, Some(0.3))).unwrap();
    let s = scene.to_str().unwrap();
    let p = |n: &str| dir.join(n).to_str().unwrap().to_owned();
    let base = ["run", s, "--until", "1.5", "--warmup", "200", "--quiet"];
    let o = cli(&[&base[..], &["--out", &p("a"), "--trace", &p("a.trace")]].concat());
    assert!(o.status.success(), "{o:?}");
    let o = cli(&[
        &base[..],
        &["--out", &p("b"), "--trace", &p("b.trace")],
        &["--checkpoint-every", "0.4", "--checkpoint", &p("ck")],
    ]
    .concat());
    assert!(o.status.success(), "{o:?}");
    let reference = json(&dir.join("a/stats.json"));
    let files = list_checkpoints(&dir.join("ck")).unwrap();
    assert!(files.len() >= 3, "{files:?}");
    let ck = files[1].1.to_str().unwrap().to_owned();
    let trace = std::fs::read(dir.join("a.trace")).unwrap();
    assert!(!trace.is_empty());
    assert_eq!(std::fs::read(dir.join("b.trace")).unwrap(), trace);
    std::fs::remove_file(dir.join("b.trace")).unwrap();
    // The resumed run writes its stats and the whole run's trace where the run would have.
    let o = cli(&[
        "resume",
        &ck,
        "--out",
        &p("c"),
        "--stats",
        &p("c.json"),
        "--quiet",
    ]);
    assert!(o.status.success(), "{o:?}");
    for f in ["b/stats.json", "c/stats.json", "c.json"] {
        assert_eq!(physics(&json(&dir.join(f))), physics(&reference), "{f}");
    }
    // The checkpoint kept the trace bytes so far: the resumed run writes all of them.
    assert_eq!(std::fs::read(dir.join("b.trace")).unwrap(), trace);

    // A longer goal on resume: the same as running that far at once.
    let o = cli(&["resume", &ck, "--until", "2.5", "--out", &p("d"), "--quiet"]);
    assert!(o.status.success(), "{o:?}");
    let o = cli(&[
        "run",
        s,
        "--until",
        "2.5",
        "--warmup",
        "200",
        "--quiet",
        "--out",
        &p("e"),
    ]);
    assert!(o.status.success(), "{o:?}");
    assert_eq!(
        physics(&json(&dir.join("d/stats.json"))),
        physics(&json(&dir.join("e/stats.json")))
    );

    // Corrupted checkpoints are refused with the container's reason.
    let good = std::fs::read(&ck).unwrap();
    let mut flipped = good.clone();
    let mid = flipped.len() / 2;
    flipped[mid] ^= 0x10;
    let bad = dir.join("flipped.tpsck");
    std::fs::write(&bad, &flipped).unwrap();
    let cut = dir.join("cut.tpsck");
    std::fs::write(&cut, &good[..good.len() - 100]).unwrap();
    for (file, reason) in [(&bad, "checksum mismatch"), (&cut, "truncated")] {
        let o = cli(&[
            "resume",
            file.to_str().unwrap(),
            "--out",
            &p("x"),
            "--quiet",
        ]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success(), "{o:?}");
        assert!(
            err.contains(reason) && err.contains(file.to_str().unwrap()),
            "{err}"
        );
    }
    assert!(
        !dir.join("x").exists(),
        "a refused checkpoint wrote outputs"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_nerve_terminal_checkpoint_is_refused_where_a_tps_run_is_expected() {
    let dir = scratch("pnt");
    let o = cli(&[
        "run",
        PNT,
        "--until",
        "2",
        "--checkpoint-every",
        "1",
        "--out",
        dir.to_str().unwrap(),
        "--quiet",
    ]);
    assert!(o.status.success(), "{o:?}");
    let files = list_checkpoints(&dir.join("checkpoints")).unwrap();
    assert_eq!(files.len(), 2, "{files:?}");
    let err = tps_devs::app::load_tps_checkpoint(&files[0].1).unwrap_err();
    assert!(
        err.to_string()
            .contains("a nerve-terminal run's checkpoint"),
        "{err}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[cfg(unix)]
#[test]
fn a_run_stopped_by_sigint_resumes_to_the_uninterrupted_end() {
    use std::time::{Duration, Instant};
    let dir = scratch("sigint");
    let scene = dir.join("gas.toml");
    std::fs::write(&scene, gas(500, Some(0.2))).unwrap();
    let s = scene.to_str().unwrap();
    let p = |n: &str| dir.join(n).to_str().unwrap().to_owned();
    let mut c = Command::new(BIN)
        .args([
            "run",
            s,
            "--events",
            "1000000000000",
            "--out",
            &p("a"),
            "--quiet",
        ])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(Duration::from_millis(400));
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
    let stopped = json(&dir.join("a/stats.json"));
    assert_eq!(stopped["interrupted"], true);
    let files = list_checkpoints(&dir.join("a/checkpoints")).unwrap();
    assert_eq!(files.len(), 1, "{files:?}");
    // The stopped run's stats and its checkpoint agree on where it stopped.
    let done = stopped["events"].as_u64().unwrap();
    assert!(done > 0);
    let goal = (done + 20_000).to_string();
    let ck = files[0].1.to_str().unwrap().to_owned();
    let o = cli(&[
        "resume",
        &ck,
        "--events",
        &goal,
        "--out",
        &p("b"),
        "--quiet",
    ]);
    assert!(o.status.success(), "{o:?}");
    let o = cli(&["run", s, "--events", &goal, "--out", &p("c"), "--quiet"]);
    assert!(o.status.success(), "{o:?}");
    let (resumed, whole) = (
        json(&dir.join("b/stats.json")),
        json(&dir.join("c/stats.json")),
    );
    assert_eq!(resumed["interrupted"], false);
    assert_eq!(physics(&resumed), physics(&whole));
    let _ = std::fs::remove_dir_all(&dir);
}
