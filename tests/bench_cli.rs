//! `tps-devs bench gas` through the command line: the line it prints carries what it was
//! asked to time, and the sector engine's knobs reach the engine whichever `--engine` runs
//! it (they once reached `--engine both` only, and `--engine parallel` ran the defaults).

use std::process::Command;

use serde_json::Value;

fn bench_output(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_tps-devs"))
        .args([
            "bench", "gas", "--n", "500", "--eta", "0.2", "--events", "20000",
        ])
        .args(args)
        .output()
        .unwrap()
}

fn bench(args: &[&str]) -> Value {
    let o = bench_output(args);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let line = String::from_utf8(o.stdout).unwrap();
    assert_eq!(line.trim().lines().count(), 1, "not one line: {line}");
    serde_json::from_str(line.trim()).unwrap()
}

/// The halo is the reach (σ = 1 here) plus twice δ; a fixed window bounds every window
/// (the last of a run may be cut short); no forks are taken when they are switched off.
fn assert_knobs_reached(p: &Value, what: &str) {
    let halo = p["halo_width"].as_f64().unwrap();
    assert!(
        (halo - 1.2).abs() < 1e-6,
        "{what}: halo width {halo}, not 1 + 2 × 0.1"
    );
    let mean = p["mean_window"].as_f64().unwrap();
    assert!(
        mean <= 0.004 * (1.0 + 1e-9),
        "{what}: mean window {mean} above the fixed 0.004"
    );
    assert!(p["windows"].as_u64().unwrap() >= 10, "{what}: {p}");
    assert_eq!(p["forks"].as_u64(), Some(0), "{what}: forks taken");
}

const KNOBS: [&str; 7] = [
    "--threads",
    "2",
    "--sector-delta",
    "0.1",
    "--sector-window",
    "0.004",
    "--sector-no-forks",
];

#[test]
fn sector_knobs_reach_a_parallel_bench() {
    let v = bench(&[&["--engine", "parallel"][..], &KNOBS].concat());
    assert_eq!(v["events"].as_u64(), Some(20000));
    assert_eq!(v["particles"].as_u64(), Some(500));
    assert_knobs_reached(&v["parallel"], "--engine parallel");
}

#[test]
fn sector_knobs_reach_a_compared_bench() {
    let v = bench(&[&["--engine", "both"][..], &KNOBS].concat());
    assert_eq!(v["hashes_match"], Value::Bool(true), "{v}");
    assert_knobs_reached(&v["sector_stats"], "--engine both");
}

/// Repeats alternate the engines from one warmed-up state: every run commits the same trace,
/// and the line is the median repeat's, with each repeat's speed-up listed.
#[test]
fn a_repeated_comparison_reports_its_median_repeat() {
    let v = bench(&["--engine", "both", "--threads", "2", "--repeat", "3"]);
    assert_eq!(v["hashes_match"], Value::Bool(true), "{v}");
    assert_eq!(v["repeats"].as_u64(), Some(3));
    let mut ups: Vec<f64> = v["speedups"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect();
    assert_eq!(ups.len(), 3, "{v}");
    ups.sort_by(f64::total_cmp);
    assert_eq!(v["speedup"].as_f64(), Some(ups[1]), "not the median: {v}");
    // The median repeat's own rates give its speed-up (same events, so the time ratio).
    let (s, p) = (
        v["sequential_events_per_second"].as_f64().unwrap(),
        v["parallel_events_per_second"].as_f64().unwrap(),
    );
    assert!((p / s / ups[1] - 1.0).abs() < 1e-9, "{v}");
    // The trace is the one a single comparison commits.
    let once = bench(&["--engine", "both", "--threads", "2"]);
    assert_eq!(v["sequential_trace_hash"], once["parallel_trace_hash"]);
    assert_eq!(once["repeats"].as_u64(), Some(1));
}

#[test]
fn repeats_without_both_engines_are_refused() {
    for (args, needle) in [
        (&["--repeat", "2"][..], "--engine both"),
        (
            &["--engine", "parallel", "--repeat", "2"][..],
            "--engine both",
        ),
        (&["--engine", "both", "--repeat", "0"][..], "at least 1"),
    ] {
        let o = bench_output(args);
        assert!(!o.status.success(), "{args:?} ran");
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(
            err.contains("--repeat") && err.contains(needle),
            "{args:?}: {err}"
        );
        assert!(o.stdout.is_empty(), "{args:?} printed a line");
    }
}
