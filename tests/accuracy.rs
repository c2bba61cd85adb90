//! The work-precision suites: the Brownian-dynamics baseline against free diffusion and
//! hard-core exclusion, loading at restitution time 0 against the exact run, the low-φ
//! long-time self-diffusion of the TPS RI gas against Cichocki–Felderhof, the Figure-15
//! series error of the PNT rows, and the `accuracy` command's CSV.

use std::process::Command;

use glam::DVec3;
use rand::SeedableRng;
use rand_xoshiro::Xoshiro256PlusPlus;
use tps_devs::accuracy::bd::BrownianBox;
use tps_devs::accuracy::diffusion::{mean_and_standard_error, tps_diffusion, DiffusionSetup};
use tps_devs::accuracy::restitution::{
    measure, pnt_setup, series_error, PNT_DISTANCE, PNT_REMAINING,
};
use tps_devs::accuracy::{
    restitution_setup, restitution_times, window_setup, COLUMNS, WINDOW_SETTINGS,
};
use tps_devs::pnt::observe::Sample;
use tps_devs::tps::rng::uniform01;

#[test]
fn bd_free_diffusion_has_msd_six_d0_t() {
    // Spheres of diameter 1e-6 in a box of side 200: 5000 of them essentially never meet
    // (each sweeps ~1e-10 of the volume), so every move is taken and x(t) − x(0) is a sum
    // of Gaussian steps of variance 2 D0 dt per axis. |Δx|² / 6t then has mean D0 and
    // relative SD √(2/3) per sphere; the mean over 5000 has a relative SE of 1.15%, and
    // the bound below is 4.5 of those. D0 = 0.7 so that a law that drops D0, or the 2 of
    // 2 D0 dt, is off by 30% or more.
    let (n, l, d0, dt, steps) = (5000, 200.0, 0.7, 0.01, 100);
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(3);
    let x0: Vec<DVec3> = (0..n)
        .map(|_| {
            DVec3::new(
                uniform01(&mut rng),
                uniform01(&mut rng),
                uniform01(&mut rng),
            ) * l
        })
        .collect();
    let mut bd = BrownianBox::new(&x0, l, 1e-6, d0, 9).unwrap();
    for _ in 0..steps {
        bd.step(dt);
    }
    assert_eq!(bd.rejections, 0);
    let t = steps as f64 * dt;
    let per: Vec<f64> = bd
        .positions()
        .iter()
        .zip(&x0)
        .map(|(x, y)| (*x - *y).length_squared() / (6.0 * t))
        .collect();
    let (d, se) = mean_and_standard_error(&per);
    assert!(se < 0.013 * d0, "SE {se}");
    assert!(
        (d - d0).abs() < 4.5 * 0.0115 * d0,
        "MSD/6t = {d} ± {se}, expected D0 = {d0}"
    );
}

#[test]
fn bd_never_leaves_an_overlap() {
    // φ = 0.3 with large steps (rms 0.14σ per axis): many proposals overlap and must be
    // rejected. Every pair is checked after every sweep.
    let setup = DiffusionSetup {
        phi: 0.3,
        n: 200,
        seed: 2,
        warmup: 0.0,
        duration: 1.0,
        sample_dt: 0.25,
        lags: (1, 2),
    };
    let mut bd = BrownianBox::new(
        &setup.start_positions().unwrap(),
        setup.box_len(),
        1.0,
        1.0,
        4,
    )
    .unwrap();
    for k in 0..100 {
        bd.step(0.01);
        assert_eq!(bd.closest_overlap(), None, "after sweep {k}");
    }
    let rejected = bd.rejections as f64 / bd.attempts as f64;
    assert!(
        rejected > 0.2,
        "the test must exercise rejection: {rejected}"
    );
    // An overlapping start is refused, not simulated.
    let err = BrownianBox::new(&[DVec3::ZERO, DVec3::new(0.5, 0.0, 0.0)], 10.0, 1.0, 1.0, 1);
    assert!(err.is_err());
}

#[test]
fn restitution_time_zero_is_the_exact_run() {
    let setup = restitution_setup(true);
    let exact = measure(&setup, None).unwrap();
    let zero = measure(&setup, Some(0.0)).unwrap();
    assert_eq!(zero.trace_hash, exact.trace_hash);
    assert_eq!(zero.events, exact.events);
    assert_eq!(
        zero.compressibility_z.to_bits(),
        exact.compressibility_z.to_bits()
    );
    assert_eq!(
        zero.light_mean_free_time.to_bits(),
        exact.light_mean_free_time.to_bits()
    );
    assert_eq!(zero.loads, 0);
    let loaded = measure(&setup, Some(0.01)).unwrap();
    assert!(loaded.loads > 0);
    assert_ne!(loaded.trace_hash, exact.trace_hash);
    // The virial counts the momentum that loads and restitutions exchange: Z of a dense
    // loaded gas is far above the ideal-gas 1 (it is 1 if loads are left out).
    assert!(
        loaded.compressibility_z > 0.5 * exact.compressibility_z,
        "Z {} loaded vs {} exact",
        loaded.compressibility_z,
        exact.compressibility_z
    );
}

#[test]
fn figure15_series_error_is_the_rms_over_sample_times() {
    let sample = |t: f64, remaining: usize, d: f64| Sample {
        t,
        vesicles_remaining: remaining,
        docked: 0,
        released_total: 0,
        recycled_total: 0,
        mean_normalized_distance: d,
        bound_synapsin_fraction: 0.0,
        clusters: 0,
        largest_cluster: 0,
    };
    let exact = [sample(0.0, 200, 0.2), sample(5.0, 190, 0.3)];
    let run = [sample(0.0, 197, 0.5), sample(5.0, 194, -0.1)];
    let e = series_error(&run, &exact).unwrap();
    // Differences (0.3, −0.4) and (−3, 4): RMS √((0.09 + 0.16)/2) and √((9 + 16)/2).
    assert!((e.distance - 0.125f64.sqrt()).abs() < 1e-15, "{e:?}");
    assert_eq!(e.remaining, 12.5f64.sqrt());
    assert_eq!(e.samples, 2);
    assert_eq!(series_error(&exact, &exact).unwrap().distance, 0.0);
    let shifted = [sample(0.0, 200, 0.2), sample(6.0, 190, 0.3)];
    assert!(series_error(&shifted, &exact).is_err());
    assert!(series_error(&exact[..1], &exact).is_err());
}

#[test]
fn low_density_ri_gas_diffuses_at_cichocki_felderhof() {
    // φ = 0.05, λ = 100 at D0 = 1: 1000 spheres over 32 Brownian times. D_L/D0 = 1 − 2.10φ
    // = 0.895 to first order in φ. The bound is 4 standard errors of the measurement plus
    // 0.02 for what the reference leaves out: the O(φ²) term and the finite-λ (inertial)
    // bias, which the overdamped suite measures at 1.4% ± 2% (docs/accuracy.md). Free
    // spheres (a code that misses collisions) would give 1.0, well outside the bound.
    let setup = DiffusionSetup {
        phi: 0.05,
        n: 1000,
        seed: 5,
        warmup: 1.0,
        duration: 32.0,
        sample_dt: 0.25,
        lags: (4, 16),
    };
    let m = tps_diffusion(&setup, 100.0).unwrap();
    assert!(m.stat_error < 0.012, "SE {}", m.stat_error);
    let reference = 1.0 - 2.10 * 0.05;
    assert!(
        (m.d_ratio - reference).abs() < 4.0 * m.stat_error + 0.02,
        "D_L/D0 = {} ± {}, Cichocki–Felderhof {reference}",
        m.d_ratio,
        m.stat_error
    );
    assert!(m.min_distance > 1.0 - 1e-9, "overlap: {}", m.min_distance);
}

#[test]
fn accuracy_command_writes_a_parseable_csv() {
    let dir = std::env::temp_dir().join(format!("tps-accuracy-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let out = Command::new(env!("CARGO_BIN_EXE_tps-devs"))
        .args(["accuracy", "restitution", "--quick", "--quiet", "--out"])
        .arg(&dir)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let (header, rows) = tps_devs::output::read_csv(&dir.join("accuracy.csv")).unwrap();
    assert_eq!(header[..COLUMNS.len()], COLUMNS);
    assert_eq!(header[COLUMNS.len()..], ["samples"]);
    // The gas: exact, another seed and two restitution times, each with Z and the light
    // mean free time. The nerve terminal: exact, another seed, restitution time 0 and the
    // same two times, each with the two Figure-15 errors.
    let times = restitution_times(true);
    assert_eq!(times.len(), 2);
    assert_eq!(rows.len(), 8 + 2 * (3 + times.len()));
    let col = |name: &str| header.iter().position(|c| c == name).unwrap();
    let num = |r: &Vec<String>, name: &str| -> f64 { r[col(name)].parse().unwrap() };
    for r in &rows {
        assert_eq!(r[col("suite")], "restitution");
        for c in [
            "knob_value",
            "value",
            "reference",
            "abs_error",
            "wall_seconds",
        ] {
            let v: f64 = r[col(c)].parse().unwrap();
            assert!(v.is_finite() && v >= 0.0, "{c} = {v}");
        }
        let events: u64 = r[col("events")].parse().unwrap();
        assert!(events > 0);
        let (v, reference, abs): (f64, f64, f64) = (
            r[col("value")].parse().unwrap(),
            r[col("reference")].parse().unwrap(),
            r[col("abs_error")].parse().unwrap(),
        );
        assert_eq!(abs, (v - reference).abs());
    }
    assert!(dir.join("restitution_z_seconds.png").exists());
    assert!(dir.join("restitution_z_events.svg").exists());
    // The PNT rows: each series error is a difference from the exact run (reference 0).
    let pnt: Vec<&Vec<String>> = rows
        .iter()
        .filter(|r| r[col("series")].starts_with("PNT"))
        .collect();
    assert_eq!(pnt.len(), 2 * (3 + times.len()));
    let find = |series: &str, tau: f64, obs: &str| {
        let hits: Vec<&&Vec<String>> = pnt
            .iter()
            .filter(|r| {
                r[col("series")] == series
                    && num(r, "knob_value") == tau
                    && r[col("observable")] == obs
            })
            .collect();
        assert_eq!(hits.len(), 1, "{series} at {tau}, {obs}: {hits:?}");
        (*hits[0]).clone()
    };
    let (dist, remaining) = (PNT_DISTANCE, PNT_REMAINING);
    let exact = find("PNT exact", 0.0, dist);
    assert_eq!(exact[col("reference_kind")], "self");
    let setup = pnt_setup(true);
    for r in &pnt {
        assert_eq!(num(r, "reference"), 0.0);
        assert_eq!(num(r, "abs_error"), num(r, "value"));
        // Sampled every 5 from 0 to the end, at the same times in every run.
        assert_eq!(num(r, "samples"), setup.until / 5.0 + 1.0, "{r:?}");
        // Normalized distances lie in [0, 1]; 200 vesicles at most remain.
        let bound = if r[col("observable")] == dist {
            1.0
        } else {
            200.0
        };
        assert!(num(r, "value") < bound, "{r:?}");
    }
    for obs in [dist, remaining] {
        assert_eq!(num(&find("PNT exact", 0.0, obs), "value"), 0.0);
        // Loading at restitution time 0 is the exact run: the same series and events.
        let zero = find("PNT loading", 0.0, obs);
        assert_eq!(num(&zero, "value"), 0.0, "{zero:?}");
        assert_eq!(num(&zero, "events"), num(&exact, "events"));
    }
    // Another seed and loading both move the vesicles: their distance series differ.
    assert!(num(&find("PNT exact seed 2", 0.0, dist), "value") > 0.0);
    for &tau in times {
        let r = find("PNT loading", tau, dist);
        assert!(num(&r, "value") > 0.0, "{r:?}");
    }
    assert!(dir
        .join("restitution_figure_15_distance_seconds.png")
        .exists());
    assert!(dir
        .join("restitution_figure_15_vesicles_remaining_events.svg")
        .exists());
    let _ = std::fs::remove_dir_all(&dir);
    let out = Command::new(env!("CARGO_BIN_EXE_tps-devs"))
        .args(["accuracy", "nonsense", "--quick", "--out"])
        .arg(&dir)
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("unknown accuracy suite 'nonsense'"), "{err}");
}

#[test]
fn every_window_length_commits_the_sequential_trace() {
    // The sector engine's contract: the sequential trace bit for bit at any window length.
    // A row's error is 1 when its trace hash differs from the sequential run's, and the
    // Z and mean free time reduced from its trace must then be the same bits too.
    let dir = std::env::temp_dir().join(format!("tps-accuracy-window-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let out = Command::new(env!("CARGO_BIN_EXE_tps-devs"))
        .args(["accuracy", "window", "--quick", "--quiet", "--out"])
        .arg(&dir)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let (header, rows) = tps_devs::output::read_csv(&dir.join("accuracy.csv")).unwrap();
    assert_eq!(header[..COLUMNS.len()], COLUMNS);
    let col = |name: &str| header.iter().position(|c| c == name).unwrap();
    let num = |r: &Vec<String>, name: &str| -> f64 { r[col(name)].parse().unwrap() };
    // The sequential reference, then one row per window setting, each exactly once.
    assert_eq!(rows.len(), WINDOW_SETTINGS.len() + 1);
    assert_eq!(rows[0][col("series")], "sequential");
    for (w, r) in WINDOW_SETTINGS.iter().zip(&rows[1..]) {
        match w {
            Some(w) => assert_eq!(num(r, "knob_value"), *w),
            None => {
                assert!(num(r, "knob_value").is_nan());
                assert_eq!(r[col("series")], "sectors adaptive window");
            }
        }
    }
    let setup = window_setup(true);
    let events = num(&rows[0], "events");
    assert!(events > 1000.0, "{events} events");
    let mut failed = 0.0;
    for r in &rows {
        assert_eq!(r[col("suite")], "window");
        assert_eq!(num(r, "value"), 0.0, "trace differs: {r:?}");
        assert_eq!(num(r, "abs_error"), 0.0, "{r:?}");
        assert_eq!(num(r, "z_abs_diff"), 0.0, "{r:?}");
        assert_eq!(num(r, "mean_free_time_abs_diff"), 0.0, "{r:?}");
        assert_eq!(num(r, "events"), events);
        if r[col("series")] == "sectors fixed window" {
            // The knob took effect: a fixed window w covers the span in at least span / w
            // windows (more where windows failed short of their end).
            let w = num(r, "knob_value");
            let windows = num(r, "windows");
            assert!(
                windows >= (setup.duration / w).floor(),
                "window {w}: {windows} windows"
            );
            failed += num(r, "failed_windows");
        }
    }
    // The long windows fail, so the comparison covers re-runs of failed windows too.
    assert!(failed > 0.0);
    assert!(dir.join("window_seconds.png").exists());
    let _ = std::fs::remove_dir_all(&dir);
}

mod bd_pnt {
    use tps_devs::accuracy::bd_pnt::{
        bd_pnt_plan, bd_pnt_scene, bd_pnt_scene_with, BdPnt, BdPntPlan, OBSERVABLES, TPS_SERIES,
    };
    use tps_devs::accuracy::{run_suite, AccuracyOptions, Suite};
    use tps_devs::pnt::Pnt;
    use tps_devs::scene::parse_scene;

    #[test]
    fn bd_pnt_never_overlaps_leaves_the_sphere_or_overstretches_a_tether() {
        // The default nerve terminal (200 vesicles, 600 synapsin) with action potentials at
        // 20 and 30, at a large step (synapsin moves 7 nm rms per axis, more than the 6 nm
        // of slack its tethers have): most proposals hit a neighbour, a tether or the wall
        // and must be rejected. Every pair and tether is checked after every step.
        let plan = bd_pnt_plan(true);
        let pnt = bd_pnt_scene(&plan, 1).unwrap();
        let dt = 0.2;
        let mut bd = BdPnt::new(&pnt, dt, 7).unwrap();
        for k in 1..=(plan.until / dt).round() as u64 {
            bd.run_to(k as f64 * dt);
            let b = bd.breaches();
            // Accepted moves keep |Δx|² ≥ d², so only the rounding of a square root is left.
            assert!(b.overlap <= 1e-9, "overlap {} at step {k}", b.overlap);
            assert!(
                b.tether_excess <= 1e-9,
                "tether excess {} at step {k}",
                b.tether_excess
            );
            assert!(
                b.wall_excess <= 1e-9,
                "wall excess {} at step {k}",
                b.wall_excess
            );
        }
        let c = bd.counts;
        assert!(c.rejections > c.attempts / 10, "{c:?}");
        // The constraints were exercised: tethers made, docks made, tethers broken by the
        // action potentials.
        assert!(
            c.bindings > 100 && c.dockings > 0 && c.unbindings > 100,
            "{c:?}"
        );
    }

    /// A dilute gas of `n` vesicles (D0 = 30 / (1 · 2 · (1 − 0.25)) = 20) in a sphere of
    /// radius 5000, without binding, docking or action potentials.
    fn free_vesicles(n: usize) -> Pnt {
        let text = format!(
            r#"
seed = 4
[space]
sphere = {{ radius = 5000.0 }}
[[species]]
name = "vesicle"
radius = 20.0
mass = 1.0
ri = {{ rate = 2.0, alpha = 0.25, kt = 30.0 }}
[[generate]]
species = "vesicle"
count = {n}
kt = 30.0
within = {{ center = [0.0, 0.0, 0.0], radius = 3000.0 }}
[pnt]
vesicle = "vesicle"
until = 10.0
"#
        );
        Pnt::from_scene(parse_scene(&text, "free vesicles").unwrap()).unwrap()
    }

    #[test]
    fn bd_pnt_free_vesicles_have_msd_six_d0_t() {
        // 2000 vesicles at volume fraction 6e-4, 3000 nm from a wall they cannot reach (rms
        // displacement 35 nm): nearly every move is taken and |Δx|² / 6t has mean D0 = 20
        // with a relative SD of √(2/3) per vesicle, an SE of 1.8% over 2000. The bound is
        // 4.5 of those; D0 without (1 − α) (15), without λ (40) or kT/m (30) is 25% or more
        // off.
        let pnt = free_vesicles(2000);
        let mut bd = BdPnt::new(&pnt, 0.1, 11).unwrap();
        let x0 = bd.positions();
        bd.run_to(10.0);
        assert!((bd.time() - 10.0).abs() < 1e-12);
        assert!(
            bd.counts.rejections * 100 < bd.counts.attempts,
            "{:?}",
            bd.counts
        );
        let per: Vec<f64> = bd
            .positions()
            .iter()
            .zip(&x0)
            .map(|(x, y)| (*x - *y).length_squared() / (6.0 * 10.0))
            .collect();
        let (d, se) = super::mean_and_standard_error(&per);
        let d0 = 20.0;
        assert!(se < 0.02 * d0, "SE {se}");
        assert!(
            (d - d0).abs() < 4.5 * 0.0183 * d0,
            "MSD/6t = {d} ± {se}, expected D0 = {d0}"
        );
    }

    #[test]
    fn bd_pnt_vesicles_leave_only_by_fusion_and_return_only_by_recycling() {
        // Release probability 1 and recycling after 10: every docked vesicle fuses 2 after
        // each of five action potentials and comes back 10 later. After every step, the
        // change in vesicles remaining is returns − fusions of that step, and remaining +
        // released − recycled is the 200 the scene started with.
        let plan = BdPntPlan {
            until: 120.0,
            action_potentials: (20.0, 20.0, 5),
            ..bd_pnt_plan(true)
        };
        let edits = [
            ("pnt.release_probability", "1.0"),
            ("pnt.recycle_delay", "10.0"),
        ];
        let pnt = bd_pnt_scene_with(&plan, 2, &edits).unwrap();
        let dt = 0.25;
        let mut bd = BdPnt::new(&pnt, dt, 5).unwrap();
        let mut last = bd.sample();
        let mut last_counts = bd.counts;
        assert_eq!(last.vesicles_remaining, 200);
        for k in 1..=(plan.until / dt).round() as u64 {
            bd.run_to(k as f64 * dt);
            let s = bd.sample();
            let c = bd.counts;
            let fused = (c.fusions - last_counts.fusions) as i64;
            let back = (c.insertions - last_counts.insertions) as i64;
            let change = s.vesicles_remaining as i64 - last.vesicles_remaining as i64;
            assert_eq!(change, back - fused, "step {k}: {last:?} -> {s:?}");
            assert_eq!(
                s.vesicles_remaining + s.released_total - s.recycled_total,
                200,
                "step {k}: {s:?}"
            );
            assert_eq!(s.released_total as u64, c.fusions);
            assert_eq!(s.recycled_total as u64, c.insertions);
            (last, last_counts) = (s, c);
        }
        // Fusions fall on the first step boundary at or after an action potential plus the
        // fusion delay (2); returns 10 after their fusion.
        let aps: Vec<f64> = (0..5).map(|k| 20.0 + 20.0 * k as f64).collect();
        for &(t, kind, id) in &bd.log {
            let ok = match kind {
                "fusion" => aps.iter().any(|a| t >= a + 2.0 - 1e-9 && t < a + 2.0 + dt),
                _ => bd
                    .log
                    .iter()
                    .any(|&(f, k, j)| k == "fusion" && j == id && (t - f - 10.0).abs() < 1e-9),
            };
            assert!(ok, "{kind} of {id} at {t}");
        }
        assert!(bd.counts.fusions >= 3, "{:?}", bd.counts);
        assert!(bd.counts.insertions >= 1, "{:?}", bd.counts);
    }

    #[test]
    fn brownian_pnt_quick_suite_writes_its_rows() {
        let o = AccuracyOptions {
            quick: true,
            progress: false,
        };
        let plan = bd_pnt_plan(true);
        let report = run_suite(Suite::BrownianPnt, &o).unwrap();
        let means = if plan.bd_seeds.len() > 1 {
            plan.steps.len()
        } else {
            0
        };
        let per_obs = plan.tps_seeds.len() + plan.bd_seeds.len() * plan.steps.len() + means;
        assert_eq!(report.rows.len(), OBSERVABLES.len() * per_obs);
        for r in &report.rows {
            assert!(r.value.is_finite() && r.value >= 0.0, "{r:?}");
            assert!(r.wall_seconds > 0.0 && r.events > 0, "{r:?}");
            let extra = |c: &str| r.extra.iter().find(|e| e.0 == c).map(|e| e.1);
            let refs = extra("reference_seeds").unwrap();
            if r.series == TPS_SERIES {
                assert_eq!(r.knob_value, 0.0);
                assert_eq!(refs, plan.tps_seeds.len() as f64 - 1.0);
            } else {
                assert!(plan.steps.contains(&r.knob_value), "{r:?}");
                assert_eq!(refs, plan.tps_seeds.len() as f64);
                let rej = extra("rejected_fraction").unwrap();
                assert!(rej > 0.0 && rej < 1.0, "{r:?}");
                // Every rejection has at least one cause.
                let causes: f64 = [
                    "rejected_by_wall",
                    "rejected_by_tether",
                    "rejected_by_contact",
                ]
                .iter()
                .map(|c| extra(c).unwrap())
                .sum();
                assert!(causes >= rej - 1e-12, "{r:?}");
            }
        }
        // Two reference seeds, each against the other: the same RMS twice.
        for (obs, _) in OBSERVABLES {
            let tps: Vec<f64> = report
                .rows
                .iter()
                .filter(|r| r.observable == obs && r.series == TPS_SERIES)
                .map(|r| r.value)
                .collect();
            assert_eq!(tps.len(), 2);
            assert_eq!(tps[0], tps[1], "{obs}");
        }
        let dir = std::env::temp_dir().join(format!("bd-pnt-quick-{}", std::process::id()));
        let files = report.write(&dir).unwrap();
        let csv = std::fs::read_to_string(dir.join("accuracy.csv")).unwrap();
        assert_eq!(csv.lines().count(), 1 + report.rows.len());
        assert!(csv.lines().next().unwrap().ends_with(
            "rejected_fraction,rejected_by_wall,rejected_by_tether,rejected_by_contact"
        ));
        for (obs, _) in OBSERVABLES {
            let stem = format!("brownian-pnt_{}_seconds", obs.replace(' ', "_"));
            for ext in ["png", "svg"] {
                let p = dir.join(format!("{stem}.{ext}"));
                assert!(files.contains(&p) && p.exists(), "{}", p.display());
            }
        }
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
