//! The command line as a new user meets it: what it prints, the exit status, and what it
//! refuses before a run starts. Exit status: 0 on success (also when stdout's reader has
//! gone), 1 for a failed run or a bad file, 2 for a wrong command line.

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};

const BIN: &str = env!("CARGO_BIN_EXE_tps-devs");

/// A fresh folder for one test.
fn scratch(tag: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("tps-devs-cli-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn tps(args: &[&str]) -> Output {
    Command::new(BIN)
        .args(args)
        .stdin(Stdio::null())
        .output()
        .unwrap()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// A small periodic gas scene in `dir`.
fn gas_scene(dir: &Path) -> PathBuf {
    let o = tps(&["scene", "gas", "--n", "200", "--eta", "0.2"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let path = dir.join("gas.toml");
    std::fs::write(&path, &o.stdout).unwrap();
    path
}

/// The default nerve terminal's scene text, with `edit` applied.
fn pnt_scene(dir: &Path, edit: impl Fn(String) -> String) -> PathBuf {
    let o = tps(&["scene", "pnt"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let path = dir.join("pnt.toml");
    std::fs::write(&path, edit(String::from_utf8(o.stdout).unwrap())).unwrap();
    path
}

/// Runs with a stdout whose reader has already gone, as `| true` leaves it.
fn with_closed_stdout(args: &[&str]) -> Output {
    let mut child = Command::new(BIN)
        .args(args)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    drop(child.stdout.take());
    child.wait_with_output().unwrap()
}

fn assert_status(o: &Output, code: i32, what: &str) {
    assert_eq!(
        o.status.code(),
        Some(code),
        "{what}: status {:?}, stderr: {}",
        o.status,
        stderr(o)
    );
}

#[test]
fn a_closed_stdout_ends_quietly_and_the_run_still_writes_its_files() {
    let dir = scratch("pipe");
    let scene = gas_scene(&dir);
    let out = dir.join("out");
    let runs: [&[&str]; 4] = [
        &["scene", "pnt"],
        &["scene", "gas", "--n", "200", "--eta", "0.2"],
        &[
            "run",
            scene.to_str().unwrap(),
            "--events",
            "2000",
            "--quiet",
            "--out",
            out.to_str().unwrap(),
        ],
        &[
            "bench", "gas", "--n", "200", "--eta", "0.2", "--events", "2000",
        ],
    ];
    for args in runs {
        let o = with_closed_stdout(args);
        assert_status(&o, 0, &args.join(" "));
        assert_eq!(stderr(&o), "", "{}: something on stderr", args.join(" "));
    }
    assert!(out.join("stats.json").is_file(), "the run wrote no stats");
}

#[test]
fn zero_threads_are_refused_everywhere() {
    let dir = scratch("threads");
    let scene = gas_scene(&dir);
    let s = scene.to_str().unwrap();
    let cases: [&[&str]; 4] = [
        &[
            "bench",
            "gas",
            "--n",
            "200",
            "--eta",
            "0.2",
            "--threads",
            "0",
        ],
        &["bench", "pnt", "--threads", "0"],
        &["run", s, "--threads", "0"],
        &[
            "sweep",
            s,
            "--param",
            "seed",
            "--values",
            "1",
            "--threads",
            "0",
        ],
    ];
    for args in cases {
        let o = tps(args);
        assert_status(&o, 2, &args.join(" "));
        assert!(stderr(&o).contains("--threads"), "{}", stderr(&o));
    }
}

#[test]
fn usage_errors_exit_2_and_failed_runs_exit_1() {
    let dir = scratch("status");
    let scene = gas_scene(&dir);
    let s = scene.to_str().unwrap();
    let out = dir.join("out");
    let o = out.to_str().unwrap();
    for args in [
        &["run", s, "--engine", "turbo", "--out", o][..],
        &["run", s, "--until", "1", "--events", "10", "--out", o],
        &["run", s, "--checkpoint", "ck", "--out", o],
        &["run", s, "--xyz-every", "1", "--out", o],
        &["bench", "gas", "--n", "200", "--eta", "0.9"],
        &[
            "bench", "gas", "--n", "200", "--eta", "0.2", "--repeat", "3",
        ],
        &["scene", "gas", "--n", "0", "--eta", "0.2"],
    ] {
        assert_status(&tps(args), 2, &args.join(" "));
    }
    let missing = dir.join("no-such-scene.toml");
    let r = tps(&["run", missing.to_str().unwrap(), "--out", o]);
    assert_status(&r, 1, "a missing scene file");
    std::fs::write(dir.join("bad.toml"), "seed = 1\n").unwrap();
    let bad = dir.join("bad.toml");
    assert_status(
        &tps(&["run", bad.to_str().unwrap(), "--out", o]),
        1,
        "a bad scene",
    );
}

#[test]
fn negative_numbers_get_the_programs_own_errors() {
    let dir = scratch("negative");
    let gas = gas_scene(&dir);
    let pnt = pnt_scene(&dir, |t| t);
    let out = dir.join("out");
    for scene in [&gas, &pnt] {
        let o = tps(&[
            "run",
            scene.to_str().unwrap(),
            "--until",
            "-1",
            "--out",
            out.to_str().unwrap(),
        ]);
        assert_status(&o, 2, "--until -1");
        assert!(stderr(&o).contains("time is negative"), "{}", stderr(&o));
    }
    let o = tps(&[
        "run",
        gas.to_str().unwrap(),
        "--checkpoint-every",
        "-2",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_status(&o, 2, "--checkpoint-every -2");
    assert!(stderr(&o).contains("positive time"), "{}", stderr(&o));
    let o = tps(&["scene", "gas", "--n", "200", "--eta", "-0.2"]);
    assert_status(&o, 2, "--eta -0.2");
    assert!(stderr(&o).contains("--eta must lie in"), "{}", stderr(&o));
}

/// The newest checkpoint file in `dir`.
fn last_checkpoint(dir: &Path) -> PathBuf {
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "tpsck"))
        .collect();
    files.sort();
    files.pop().expect("a checkpoint was written")
}

#[test]
fn a_resume_past_its_goal_is_refused() {
    let dir = scratch("resume-past");
    let gas = gas_scene(&dir);
    let pnt = pnt_scene(&dir, |t| t);
    for (scene, tag) in [(&gas, "gas"), (&pnt, "pnt")] {
        let out = dir.join(tag);
        let ck = out.join("ck");
        let o = tps(&[
            "run",
            scene.to_str().unwrap(),
            "--until",
            "4",
            "--checkpoint-every",
            "2",
            "--checkpoint",
            ck.to_str().unwrap(),
            "--quiet",
            "--out",
            out.to_str().unwrap(),
        ]);
        assert_status(&o, 0, tag);
        let last = last_checkpoint(&ck);
        let early = tps(&["resume", last.to_str().unwrap(), "--until", "2", "--quiet"]);
        assert_status(&early, 2, &format!("{tag}: resume at t = 4 to --until 2"));
        assert!(
            stderr(&early).contains("past the goal"),
            "{}",
            stderr(&early)
        );
        let later = tps(&["resume", last.to_str().unwrap(), "--until", "5", "--quiet"]);
        assert_status(&later, 0, &format!("{tag}: resume at t = 4 to --until 5"));
    }
}

#[test]
fn a_scene_without_particles_is_refused() {
    let dir = scratch("empty");
    let o = tps(&["scene", "gas", "--n", "200", "--eta", "0.2"]);
    let text = String::from_utf8(o.stdout)
        .unwrap()
        .replace("count = 200", "count = 0");
    let scene = dir.join("empty.toml");
    std::fs::write(&scene, text).unwrap();
    let o = tps(&[
        "run",
        scene.to_str().unwrap(),
        "--out",
        dir.join("out").to_str().unwrap(),
    ]);
    assert_status(&o, 1, "an empty scene");
    let e = stderr(&o);
    assert!(e.contains("empty.toml") && e.contains("generate"), "{e}");
    assert!(e.contains("no particles"), "{e}");
}

#[test]
fn snapshots_after_the_end_are_named_in_a_warning() {
    let dir = scratch("late-snapshots");
    let pnt = pnt_scene(&dir, |t| t);
    let o = tps(&[
        "run",
        pnt.to_str().unwrap(),
        "--until",
        "5",
        "--quiet",
        "--out",
        dir.join("out").to_str().unwrap(),
    ]);
    assert_status(&o, 0, "a short PNT run");
    let e = stderr(&o);
    assert!(e.contains("warning") && e.contains("pnt.snapshots"), "{e}");
    assert!(e.contains("600"), "the late snapshot times are named: {e}");
}

#[test]
fn a_region_outside_the_membrane_is_named_as_such() {
    let dir = scratch("within");
    let pnt = pnt_scene(&dir, |t| {
        let first = "count = 200\n";
        assert!(
            t.contains(first),
            "the default scene generates 200 vesicles"
        );
        t.replacen(
            first,
            "count = 200\nwithin = { center = [5000.0, 0.0, 0.0], radius = 100.0 }\n",
            1,
        )
    });
    let o = tps(&[
        "run",
        pnt.to_str().unwrap(),
        "--out",
        dir.join("out").to_str().unwrap(),
    ]);
    assert_status(&o, 1, "a region outside the membrane");
    let e = stderr(&o);
    assert!(e.contains("generate[0].within"), "{e}");
    assert!(e.contains("lies outside the compartment"), "{e}");
    assert!(!e.contains("could not place"), "{e}");
}

#[test]
fn an_unknown_key_in_the_pnt_table_names_its_line() {
    let dir = scratch("pnt-key");
    let pnt = pnt_scene(&dir, |t| t.replacen("[pnt]", "[pnt]\nbogus_key = 3", 1));
    let line = std::fs::read_to_string(&pnt)
        .unwrap()
        .lines()
        .position(|l| l.starts_with("bogus_key"))
        .unwrap()
        + 1;
    let o = tps(&[
        "run",
        pnt.to_str().unwrap(),
        "--out",
        dir.join("out").to_str().unwrap(),
    ]);
    assert_status(&o, 1, "an unknown [pnt] key");
    let e = stderr(&o);
    assert!(e.contains("pnt.bogus_key"), "{e}");
    assert!(e.contains(&format!("line {line}:")), "not line {line}: {e}");
}

#[test]
fn stats_name_the_engine_that_ran() {
    let dir = scratch("auto");
    let gas = gas_scene(&dir);
    let out = dir.join("out");
    let o = tps(&[
        "run",
        gas.to_str().unwrap(),
        "--engine",
        "auto",
        "--events",
        "2000",
        "--quiet",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_status(&o, 0, "--engine auto");
    let stats: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("stats.json")).unwrap()).unwrap();
    let engine = stats["engine"].as_str().unwrap();
    assert!(
        ["sequential", "parallel"].contains(&engine),
        "engine {engine:?}"
    );
    let choice = stats["engine_choice"].as_str().unwrap();
    assert!(choice.starts_with("auto"), "{choice}");
}

/// The subcommands a `--help` text lists.
fn subcommands(help: &str) -> Vec<String> {
    help.lines()
        .skip_while(|l| !l.starts_with("Commands:"))
        .skip(1)
        .take_while(|l| l.starts_with("  "))
        .filter_map(|l| l.split_whitespace().next())
        .filter(|c| *c != "help")
        .map(str::to_owned)
        .collect()
}

/// Every command's help, found from the top one down.
fn every_help(path: Vec<String>, into: &mut Vec<(String, String)>) {
    let mut args = path.clone();
    args.push("--help".into());
    let o = Command::new(BIN).args(&args).output().unwrap();
    assert!(o.status.success(), "{args:?}");
    let help = String::from_utf8(o.stdout).unwrap();
    for c in subcommands(&help) {
        let mut p = path.clone();
        p.push(c);
        every_help(p, into);
    }
    into.push((path.join(" "), help));
}

#[test]
fn every_option_of_every_command_says_what_it_does() {
    let mut helps = Vec::new();
    every_help(Vec::new(), &mut helps);
    assert!(helps.len() >= 10, "{} commands", helps.len());
    for (cmd, help) in &helps {
        for line in help.lines().filter(|l| l.trim_start().starts_with('-')) {
            let spec = line.trim_start();
            let described = spec
                .find("  ")
                .map(|i| spec[i..].trim())
                .filter(|d| !d.is_empty() && !d.starts_with('['));
            assert!(described.is_some(), "`{cmd}`: no description: {line}");
        }
    }
    let help_of = |cmd: &str| &helps.iter().find(|(c, _)| c == cmd).unwrap().1;
    let run = help_of("run");
    let engine = run.lines().find(|l| l.contains("--engine")).unwrap();
    assert!(engine.contains("auto"), "{engine}");
    let events = run.lines().find(|l| l.contains("--events")).unwrap();
    assert!(events.contains("100000"), "{events}");
    let every = run
        .lines()
        .find(|l| l.contains("--checkpoint-every"))
        .unwrap();
    assert!(every.contains("PNT"), "{every}");
    let top = help_of("");
    let resume = top
        .lines()
        .find(|l| l.trim_start().starts_with("resume"))
        .unwrap();
    assert!(resume.contains("PNT"), "{resume}");
}

#[test]
fn an_unwritable_output_folder_is_refused_before_the_run() {
    let dir = scratch("unwritable");
    let gas = gas_scene(&dir);
    // A folder below a plain file cannot be made, whoever runs the test (root included).
    std::fs::write(dir.join("plain-file"), "").unwrap();
    let out = dir.join("plain-file").join("out");
    let ck = dir.join("ck");
    let o = tps(&[
        "run",
        gas.to_str().unwrap(),
        "--until",
        "3",
        "--checkpoint-every",
        "1",
        "--checkpoint",
        ck.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_status(&o, 1, "an unwritable --out");
    let e = stderr(&o);
    assert!(
        e.contains("--out") && e.contains("cannot write there"),
        "{e}"
    );
    // Refused before the run: it wrote none of its checkpoints.
    let written = std::fs::read_dir(&ck).map_or(0, |d| d.count());
    assert_eq!(written, 0, "checkpoints were written before the refusal");
}

#[test]
fn an_output_that_cannot_be_written_at_the_end_goes_to_a_fallback_folder() {
    let dir = scratch("fallback");
    let gas = gas_scene(&dir);
    let out = dir.join("out");
    // The folder takes files, but stats.json cannot replace the folder of that name.
    std::fs::create_dir_all(out.join("stats.json")).unwrap();
    let tmp = dir.join("tmp");
    std::fs::create_dir_all(&tmp).unwrap();
    let o = Command::new(BIN)
        .args(["run", gas.to_str().unwrap(), "--events", "2000", "--quiet"])
        .args(["--out", out.to_str().unwrap()])
        .env("TMPDIR", &tmp)
        .output()
        .unwrap();
    assert_status(&o, 1, "stats.json blocked by a folder");
    let e = stderr(&o);
    let written: Vec<PathBuf> = walk(&tmp)
        .into_iter()
        .filter(|p| p.ends_with("stats.json"))
        .collect();
    assert_eq!(written.len(), 1, "{e}");
    let stats: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&written[0]).unwrap()).unwrap();
    assert_eq!(stats["events"].as_u64(), Some(2000));
    assert!(e.contains(written[0].to_str().unwrap()), "says where: {e}");
}

fn walk(dir: &Path) -> Vec<PathBuf> {
    let mut all = Vec::new();
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            all.extend(walk(&p));
        } else {
            all.push(p);
        }
    }
    all
}

#[test]
fn outputs_estimated_past_the_disk_limit_are_refused_unless_forced() {
    let dir = scratch("size");
    let pnt = pnt_scene(&dir, |t| t);
    let gas = gas_scene(&dir);
    let out = dir.join("out");
    let o = out.to_str().unwrap();
    let r = tps(&[
        "run",
        pnt.to_str().unwrap(),
        "--xyz-every",
        "1e-6",
        "--out",
        o,
    ]);
    assert_status(&r, 2, "a frame every 1e-6");
    assert!(stderr(&r).contains("raise --xyz-every"), "{}", stderr(&r));
    let r = tps(&[
        "run",
        gas.to_str().unwrap(),
        "--until",
        "100",
        "--checkpoint-every",
        "1e-9",
        "--out",
        o,
    ]);
    assert_status(&r, 2, "a checkpoint every 1e-9");
    assert!(
        stderr(&r).contains("raise --checkpoint-every"),
        "{}",
        stderr(&r)
    );
    assert!(
        walk(&out).is_empty(),
        "written before the refusal: {:?}",
        walk(&out)
    );
    // With a small limit, a run to an event count is stopped as its outputs reach it; the
    // same run with --force goes on.
    let limited = |extra: &[&str]| {
        Command::new(BIN)
            .args(["run", gas.to_str().unwrap(), "--events", "20000", "--quiet"])
            .args(["--checkpoint-every", "0.05", "--out", o])
            .args(extra)
            .env("TPS_DEVS_OUTPUT_LIMIT", "200000")
            .output()
            .unwrap()
    };
    let r = limited(&[]);
    assert_status(&r, 1, "checkpoints past the limit");
    assert!(stderr(&r).contains("would pass"), "{}", stderr(&r));
    let total: u64 = walk(&out).iter().map(|p| p.metadata().unwrap().len()).sum();
    assert!(total <= 200_000, "{total} bytes written");
    assert_status(&limited(&["--force"]), 0, "the same run forced");
}

#[test]
fn a_tps_run_names_each_file_it_writes() {
    let dir = scratch("wrote");
    let gas = gas_scene(&dir);
    let out = dir.join("out");
    let trace = dir.join("trace.bin");
    let o = tps(&[
        "run",
        gas.to_str().unwrap(),
        "--until",
        "1",
        "--checkpoint-every",
        "0.5",
        "--trace",
        trace.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_status(&o, 0, "a TPS run");
    let e = stderr(&o);
    for f in [out.join("stats.json"), trace] {
        assert!(e.contains(&format!("wrote {}", f.display())), "{e}");
    }
    let checkpoints = e.lines().filter(|l| l.ends_with(".tpsck")).count();
    assert_eq!(checkpoints, 2, "{e}");
}
