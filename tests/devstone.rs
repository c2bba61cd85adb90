//! DEVStone counts against their closed forms, and the command line's handling of bad input.
//!
//! The closed forms, for width w and depth d (levels k = 1..d-1 counted from the top; the
//! innermost level holds one atom that receives the seeder's message once):
//!
//! - LI: every atom gets one message: int = ext = events = (w-1)(d-1) + 1.
//! - HI, HO: atom i of a level gets the level's input at micro-step 0 and its predecessor's
//!   outputs at 1..i-1, so i inputs at distinct micro-steps: w(w-1)/2 (d-1) + 1 of each.
//! - HOmod: level k receives on input 2 at S_k = 1 + (k-1)(w-1) consecutive micro-steps,
//!   M_1 = 1 value at the top and M_k = (w-1) S_k below (one per first-row atom above). Each
//!   triangle atom (rows 2..w, w(w-1)/2 of them) fires once per arrival step; the first row
//!   (w-1 atoms) receives at S_k + w - 1 distinct steps. So per level
//!   int = ext = w(w-1)/2 S_k + (w-1)(S_k + w - 1), and
//!   events = 2(w-1) M_k + S_k ((w-1)(w-2)/2 + (w-1)^2), plus 1 of each for the inner atom.

use std::process::Command;

use tps_devs::devstone::{self, DevstoneConfig, EngineKind, ModelKind};

#[derive(Debug, PartialEq, Eq)]
struct Expected {
    int: u64,
    ext: u64,
    events: u64,
}

fn closed_form(kind: ModelKind, w: u64, d: u64) -> Expected {
    let same = |n: u64| Expected {
        int: n,
        ext: n,
        events: n,
    };
    match kind {
        ModelKind::Li => same((w - 1) * (d - 1) + 1),
        ModelKind::Hi | ModelKind::Ho => same(w * (w - 1) / 2 * (d - 1) + 1),
        ModelKind::HoMod => {
            let (mut trans, mut events) = (1, 1);
            for k in 1..d {
                let s = 1 + (k - 1) * (w - 1);
                let m = if k == 1 { 1 } else { (w - 1) * s };
                trans += w * (w - 1) / 2 * s + (w - 1) * (s + w - 1);
                events +=
                    2 * (w - 1) * m + s * ((w - 1) * w.saturating_sub(2) / 2 + (w - 1) * (w - 1));
            }
            Expected {
                int: trans,
                ext: trans,
                events,
            }
        }
    }
}

#[test]
fn closed_forms_agree_with_hand_counted_cases() {
    // HOmod 2x2, counted by hand: row-1 atom gets the seeder's value at step 0 and row 2's
    // at step 1 (2 transitions of each kind); the row-2 atom and the inner atom one each.
    assert_eq!(
        closed_form(ModelKind::HoMod, 2, 2),
        Expected {
            int: 4,
            ext: 4,
            events: 4
        }
    );
    // HI 3x2: atoms 1, 2 and the inner one: 1 + 2 + 1.
    assert_eq!(closed_form(ModelKind::Hi, 3, 2).int, 4);
}

fn run(kind: ModelKind, w: usize, d: usize) -> devstone::DevstoneReport {
    let cfg = DevstoneConfig {
        trace: false,
        ..DevstoneConfig::new(kind, w, d)
    };
    devstone::run_devstone(&cfg).unwrap()
}

#[test]
fn counts_equal_the_closed_forms() {
    let shapes: &[(ModelKind, &[(usize, usize)])] = &[
        (
            ModelKind::Li,
            &[(1, 1), (1, 6), (6, 1), (2, 2), (3, 7), (10, 10), (17, 4)],
        ),
        (
            ModelKind::Hi,
            &[(1, 1), (1, 6), (6, 1), (2, 2), (3, 7), (10, 10), (17, 4)],
        ),
        (
            ModelKind::Ho,
            &[(1, 1), (1, 6), (6, 1), (2, 2), (3, 7), (10, 10), (17, 4)],
        ),
        (
            ModelKind::HoMod,
            &[
                (1, 1),
                (1, 4),
                (4, 1),
                (2, 2),
                (3, 3),
                (5, 4),
                (8, 6),
                (12, 3),
            ],
        ),
    ];
    for &(kind, list) in shapes {
        for &(w, d) in list {
            let r = run(kind, w, d);
            let e = closed_form(kind, w as u64, d as u64);
            let got = Expected {
                int: r.internal_transitions,
                ext: r.external_transitions,
                events: r.events,
            };
            assert_eq!(got, e, "{kind} {w}x{d}");
            assert_eq!(r.atoms, kind.atoms(w, d) as u64);
        }
    }
}

#[test]
fn kernel_counters_agree_with_the_atoms_counts() {
    for kind in ModelKind::ALL {
        let cfg = DevstoneConfig::new(kind, 7, 5);
        let mut sim = devstone::simulator(&cfg).unwrap();
        sim.run(&mut tps_devs::devs::NoObserver).unwrap();
        let c = devstone::counts(&sim);
        let s = sim.stats();
        // The seeder's one internal transition is the kernel's, not DEVStone's.
        assert_eq!(
            s.internal + s.confluent,
            c.internal_transitions + 1,
            "{kind}"
        );
        assert_eq!(s.external + s.confluent, c.external_transitions, "{kind}");
        assert_eq!(s.delivered, c.events, "{kind}");
        assert_eq!(sim.flat().len() as u128, kind.atoms(7, 5) + 1);
    }
}

#[test]
fn shapes_have_the_published_atom_counts() {
    // (w-1)(d-1)+1 for LI/HI/HO; HOmod adds the triangle: (w-1 + w(w-1)/2)(d-1) + 1.
    assert_eq!(ModelKind::Ho.atoms(300, 300), 299 * 299 + 1);
    assert_eq!(ModelKind::HoMod.atoms(40, 40), (39 + 780) * 39 + 1);
}

#[test]
fn report_is_one_json_line_with_the_required_fields() {
    let r = devstone::run_devstone(&DevstoneConfig::new(ModelKind::Ho, 4, 3)).unwrap();
    let line = r.to_json_line();
    assert!(!line.contains('\n'));
    let v: serde_json::Value = serde_json::from_str(&line).unwrap();
    for key in [
        "model",
        "width",
        "depth",
        "engine",
        "threads",
        "internal_transitions",
        "external_transitions",
        "events",
        "seconds",
        "trace_hash",
    ] {
        assert!(v.get(key).is_some(), "missing {key} in {line}");
    }
    assert_eq!(v["model"], "HO");
    assert_eq!(v["internal_transitions"], 4 * 3 / 2 * 2 + 1);
    let hash = v["trace_hash"].as_str().unwrap();
    assert!(
        hash.len() == 16 && hash.chars().all(|c| c.is_ascii_hexdigit()),
        "{hash}"
    );
}

#[test]
fn parallel_engine_reports_what_it_ran() {
    let cfg = DevstoneConfig {
        engine: EngineKind::Parallel,
        threads: Some(2),
        threshold: Some(1),
        ..DevstoneConfig::new(ModelKind::Hi, 6, 3)
    };
    let par = devstone::run_devstone(&cfg).unwrap();
    let seq = devstone::run_devstone(&DevstoneConfig::new(ModelKind::Hi, 6, 3)).unwrap();
    assert_eq!((par.engine.as_str(), par.threads), ("parallel", 2));
    assert!(par.parallel_phases > 0);
    assert_eq!(par.trace_hash, seq.trace_hash);
    assert_eq!(par.internal_transitions, seq.internal_transitions);
}

#[test]
fn a_measured_threshold_that_turns_the_workers_off_prints_null_and_says_so() {
    // Without busy-work the measured threshold never pays for threads: no threshold (null
    // in the JSON line, not usize::MAX), no parallel phase, and the report says why. With
    // heavy busy-work the measured threshold is finite and the workers run.
    let cfg = |work| DevstoneConfig {
        engine: EngineKind::Parallel,
        threads: Some(2),
        int_work: work,
        ext_work: work,
        ..DevstoneConfig::new(ModelKind::Li, 40, 3)
    };
    let off = devstone::run_devstone(&cfg(0)).unwrap();
    assert_eq!((off.threshold, off.parallel_phases), (None, 0));
    assert!(
        off.workers.as_deref().unwrap().contains("turned them off"),
        "{:?}",
        off.workers
    );
    let line = off.to_json_line();
    assert!(line.contains("\"threshold\":null"), "{line}");
    assert!(!line.contains("18446744073709551615"), "{line}");
    let on = devstone::run_devstone(&cfg(2000)).unwrap();
    assert!(on.threshold.is_some_and(|t| t <= 39), "{:?}", on.threshold);
    assert!(on.parallel_phases > 0);
    assert!(on
        .workers
        .as_deref()
        .unwrap()
        .starts_with("transition phases of"));
}

#[test]
fn bad_configurations_are_errors_not_panics() {
    let bad = [
        DevstoneConfig::new(ModelKind::Li, 0, 3),
        DevstoneConfig::new(ModelKind::Li, 3, 0),
        DevstoneConfig::new(ModelKind::Li, 3, devstone::MAX_DEPTH + 1),
        DevstoneConfig::new(ModelKind::HoMod, 100_000, 10),
        DevstoneConfig {
            threads: Some(0),
            ..DevstoneConfig::new(ModelKind::Li, 3, 3)
        },
    ];
    for cfg in bad {
        assert!(devstone::run_devstone(&cfg).is_err(), "{cfg:?}");
    }
    assert!("HOMOD".parse::<ModelKind>().is_ok());
    assert!("XO".parse::<ModelKind>().is_err());
}

#[test]
fn the_deepest_allowed_model_flattens() {
    // The kernel flattens recursively: the depth limit must be one a test thread survives.
    let r = run(ModelKind::Li, 1, devstone::MAX_DEPTH);
    assert_eq!(r.internal_transitions, 1);
}

fn cli(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_tps-devs"))
        .args(args)
        .output()
        .expect("the binary runs")
}

#[test]
fn cli_prints_the_report() {
    let out = cli(&[
        "devstone", "--model", "homod", "--width", "3", "--depth", "3",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let stdout = String::from_utf8(out.stdout).unwrap();
    assert_eq!(stdout.lines().count(), 1);
    let v: serde_json::Value = serde_json::from_str(stdout.trim()).unwrap();
    let e = closed_form(ModelKind::HoMod, 3, 3);
    assert_eq!(v["model"], "HOmod");
    assert_eq!(v["internal_transitions"], e.int);
    assert_eq!(v["events"], e.events);
    assert_eq!(v["engine"], "sequential");
}

#[test]
fn cli_rejects_bad_input_with_a_message() {
    let cases: &[(&[&str], &str)] = &[
        (&["--model", "HO", "--width", "0", "--depth", "3"], "width"),
        (&["--model", "HO", "--width", "3", "--depth", "0"], "depth"),
        (
            &["--model", "XY", "--width", "3", "--depth", "3"],
            "unknown DEVStone model",
        ),
        (&["--model", "HO", "--width", "-2", "--depth", "3"], "width"),
        (
            &[
                "--model", "HO", "--width", "3", "--depth", "3", "--engine", "gpu",
            ],
            "unknown engine",
        ),
        (
            &[
                "--model",
                "HO",
                "--width",
                "3",
                "--depth",
                "3",
                "--threads",
                "0",
            ],
            "threads",
        ),
        (
            &["--model", "HO", "--width", "3", "--depth", "5000"],
            "depth",
        ),
        (
            &["--model", "HOmod", "--width", "100000", "--depth", "10"],
            "above the limit",
        ),
        (&["--width", "3", "--depth", "3"], "--model"),
    ];
    for (args, needle) in cases {
        let mut full = vec!["devstone"];
        full.extend_from_slice(args);
        let out = cli(&full);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{args:?} succeeded");
        assert!(out.status.code().is_some(), "{args:?} died by a signal");
        assert!(
            stderr.contains(needle),
            "{args:?}: stderr lacks {needle:?}: {stderr}"
        );
        assert!(!stderr.contains("panicked"), "{args:?} panicked: {stderr}");
        assert!(out.stdout.is_empty(), "{args:?} printed a report");
    }
}
