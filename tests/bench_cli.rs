//! `tps-devs bench gas` through the command line: the line it prints carries what it was
//! asked to time, and the sector engine's knobs reach the engine whichever `--engine` runs
//! it (they once reached `--engine both` only, and `--engine parallel` ran the defaults).

use std::process::Command;

use serde_json::Value;

fn bench(args: &[&str]) -> Value {
    let o = Command::new(env!("CARGO_BIN_EXE_tps-devs"))
        .args([
            "bench", "gas", "--n", "500", "--eta", "0.2", "--events", "20000",
        ])
        .args(args)
        .output()
        .unwrap();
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
