//! Sweeps of the nerve terminal: tables, plots, warnings and intervals.

mod pnt_support;

use pnt_support::{decode_png, scratch, TINY};
use tps_devs::output::{read_csv, read_series_table};
use tps_devs::pnt::sweep::{mean_interval, run_sweep, SweepResult, SweepSpec};

fn tiny_sweep(key: &str, values: &[&str], seeds: u64) -> Result<SweepResult, String> {
    tiny_sweep_until(key, values, seeds, None)
}

fn tiny_sweep_until(
    key: &str,
    values: &[&str],
    seeds: u64,
    until: Option<f64>,
) -> Result<SweepResult, String> {
    run_sweep(
        &SweepSpec {
            text: TINY.into(),
            file: "tiny.toml".into(),
            key: key.into(),
            values: values.iter().map(|v| v.to_string()).collect(),
            seeds,
            until,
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
        assert_eq!(s.release_at_ap[0], s.docked_before_first_ap, "{s:?}");
        assert!(
            s.release_at_ap[1..].iter().all(|r| r.is_nan()),
            "one AP: {s:?}"
        );
    }
    assert!(res.warnings.is_empty(), "{:?}", res.warnings);
    assert_eq!(res.x_label, "synapsin copies per terminal");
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
fn a_sweep_that_ends_before_the_first_action_potential_warns() {
    // TINY's only action potential is at t = 100.
    assert!(TINY.contains("action_potential_times = [100.0]"));
    let res = tiny_sweep_until("pnt.release_probability", &["0.5", "1"], 1, Some(60.0)).unwrap();
    assert_eq!(res.warnings.len(), 2, "{:?}", res.warnings);
    for (w, v) in res.warnings.iter().zip(["0.5", "1"]) {
        assert!(
            w.contains(&format!("pnt.release_probability = {v}"))
                && w.contains("no action potential fires before until = 60")
                && w.contains("t = 100"),
            "{w}"
        );
    }
    // One seed: a mean, no interval.
    let t = res.table();
    let lo = t.column("docked_before_first_ap_lo95").unwrap();
    assert!(lo.iter().all(|x| x.is_nan()), "{lo:?}");
    let res = tiny_sweep_until("pnt.release_probability", &["0.5"], 1, Some(120.0)).unwrap();
    assert!(res.warnings.is_empty(), "{:?}", res.warnings);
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
    // One value has a mean but no interval.
    let (m, lo, hi, n) = mean_interval(&[f64::NAN, 4.0]);
    assert_eq!((m, n), (4.0, 1));
    assert!(lo.is_nan() && hi.is_nan());
}
