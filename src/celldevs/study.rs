//! Studies of a Cell-DEVS nerve terminal: a sweep of one scene key over values and seeds
//! (cumulative release against time, release per action potential), and the benchmark of
//! the two engines on a large grid.

use std::path::{Path, PathBuf};
use std::time::Instant;

use serde_json::json;

use super::observe::totals;
use super::pnt::{ApSchedule, PntLayout};
use super::scene::{self, CdResult, Model, RunOptions, SceneFile};
use crate::devs::parallel::{thread_cpu_ns, PhaseProfile};
use crate::devs::{hex16, Engine, NoObserver, Time};
use crate::output::{write_atomic, xy_plot, SeriesTable, XySeries};

/// One run of a sweep.
pub struct SweepRun {
    pub value: String,
    pub seed: u64,
    pub series: SeriesTable,
}

/// Runs the scene once per value of the dotted `key` and seed (the scene's seed plus
/// 0..seeds), on `engine`.
pub fn sweep(
    text: &str,
    file: &str,
    key: &str,
    values: &[String],
    seeds: u64,
    engine: Engine,
    progress: bool,
) -> CdResult<Vec<SweepRun>> {
    if values.is_empty() || seeds == 0 {
        return Err(format!(
            "{file}: a sweep needs at least one value and one seed"
        ));
    }
    let mut runs = Vec::new();
    for v in values {
        let mut doc: toml::Value = text.parse().map_err(|e| format!("{file}: {e}"))?;
        crate::pnt::sweep::set_key(&mut doc, file, key, v)?;
        let changed = toml::to_string(&doc).map_err(|e| e.to_string())?;
        let s: SceneFile = scene::parse(&changed, file)?;
        if s.celldevs.pnt.is_none() {
            return Err(format!(
                "{file}: a sweep runs nerve-terminal scenes ([celldevs.pnt])"
            ));
        }
        for k in 0..seeds {
            let seed = s.celldevs.seed + k;
            let m = scene::build(&s, file, Some(seed))?;
            if progress {
                eprintln!("sweep: {key} = {v}, seed {seed}");
            }
            let r = scene::run(
                &m,
                &RunOptions {
                    engine,
                    until: None,
                    out: None,
                    stats: None,
                    quiet: true,
                    stop: None,
                },
            )?;
            runs.push(SweepRun {
                value: v.clone(),
                seed,
                series: r.series,
            });
        }
    }
    Ok(runs)
}

fn column(t: &SeriesTable, name: &str) -> Vec<f64> {
    t.column(name).unwrap_or_default()
}

/// Writes `sweep.csv` (per run: value, seed, action potentials, released, release per
/// action potential, and the release of the first and the last action potential's
/// sampling interval) and `release.png`/`.svg` (mean cumulative release against time per
/// value); returns the files, the CSV first.
pub fn write_sweep(runs: &[SweepRun], key: &str, out: &Path) -> CdResult<Vec<PathBuf>> {
    let csv = out.join("sweep.csv");
    let mut text =
        format!("{key},seed,action_potentials,released_total,release_per_action_potential\n");
    let mut series: Vec<XySeries> = Vec::new();
    for r in runs {
        let aps = column(&r.series, "action_potentials")
            .last()
            .copied()
            .unwrap_or(0.0);
        let rel = column(&r.series, "released_total")
            .last()
            .copied()
            .unwrap_or(0.0);
        let per = if aps > 0.0 { rel / aps } else { 0.0 };
        text += &format!("{},{},{aps},{rel},{per}\n", r.value, r.seed);
    }
    let mut values: Vec<&str> = runs.iter().map(|r| r.value.as_str()).collect();
    values.dedup();
    for v in values {
        let mine: Vec<&SweepRun> = runs.iter().filter(|r| r.value == v).collect();
        let t = column(&mine[0].series, "t");
        let points = t
            .iter()
            .enumerate()
            .map(|(i, &ti)| {
                let mean = mine
                    .iter()
                    .map(|r| {
                        column(&r.series, "released_total")
                            .get(i)
                            .copied()
                            .unwrap_or(f64::NAN)
                    })
                    .sum::<f64>()
                    / mine.len() as f64;
                (ti, mean)
            })
            .collect();
        series.push(XySeries {
            name: format!("{} = {v}", key.rsplit('.').next().unwrap_or(key)),
            points,
            y_intervals: None,
        });
    }
    write_atomic(&csv, |w| w.write_all(text.as_bytes())).map_err(|e| e.to_string())?;
    let mut files = vec![csv];
    files.extend(
        xy_plot(
            &out.join("release"),
            "Cumulative release from the reserve pool",
            "t (generations)",
            "vesicles released",
            &series,
            false,
            false,
        )
        .map_err(|e| e.to_string())?,
    );
    Ok(files)
}

/// The nerve terminal of `scenes/celldevs-pnt.toml` scaled to a `size` x `size` grid: the
/// same densities of vesicles and synapsin in a compartment that fills the grid, 64 x 64
/// blocks, an action potential at generation `until / 2`.
pub fn bench_model(size: i32, until: u64, seed: u64) -> CdResult<Model> {
    if !(16..=8192).contains(&size) || size % 2 != 0 {
        return Err(format!(
            "bench celldevs: --size {size}: use an even size in 16..=8192"
        ));
    }
    let text = include_str!("../../scenes/celldevs-pnt.toml");
    let mut s = scene::parse(text, "scenes/celldevs-pnt.toml")?;
    let base = s
        .celldevs
        .pnt
        .clone()
        .ok_or("the nerve-terminal scene has no [celldevs.pnt]")?;
    let area = |r: f64| std::f64::consts::PI * r * r;
    let radius = size as f64 / 2.0 - 1.0;
    let k = area(radius - 2.0) / area(base.compartment.radius - 2.0);
    s.celldevs.width = size;
    s.celldevs.height = size;
    s.celldevs.until = until as f64;
    s.celldevs.block = [64, 64];
    let p = s.celldevs.pnt.as_mut().expect("checked above");
    p.compartment = PntLayout {
        radius,
        active_zone_cells: (base.compartment.active_zone_cells as f64 * radius
            / base.compartment.radius) as u32,
        vesicles: (base.compartment.vesicles as f64 * k) as u32,
        synapsin: (base.compartment.synapsin as f64 * k) as u32,
        pool_radius: base.compartment.pool_radius * radius / base.compartment.radius,
    };
    p.action_potentials = ApSchedule {
        first: until / 2,
        interval: 0,
        count: 1,
    };
    scene::build(&s, "bench celldevs", Some(seed))
}

fn loadavg() -> Option<f64> {
    std::fs::read_to_string("/proc/loadavg")
        .ok()?
        .split_whitespace()
        .next()?
        .parse()
        .ok()
}

/// One timed run.
struct Timed {
    wall: f64,
    updates: u64,
    hash: u64,
    parallel_phases: u64,
    /// CPU time of the calling thread over the run (s).
    main_cpu: f64,
    profile: Option<PhaseProfile>,
}

fn timed(m: &Model, engine: Engine, until: u64) -> CdResult<Timed> {
    let mut sim = scene::simulator(m, engine)?;
    sim.profile_parallel(true);
    let base = totals(&sim, &m.space, 0).updates;
    let cpu = thread_cpu_ns();
    let start = Instant::now();
    sim.run_until(
        Time::new(until as f64).map_err(|e| e.to_string())?,
        &mut NoObserver,
    )
    .map_err(|e| e.to_string())?;
    let wall = start.elapsed().as_secs_f64();
    let main_cpu = thread_cpu_ns().saturating_sub(cpu) as f64 * 1e-9;
    let updates = totals(&sim, &m.space, 0).updates - base;
    Ok(Timed {
        wall,
        updates,
        hash: sim.trace().map_or(0, |t| t.hash()),
        parallel_phases: sim.stats().parallel_phases,
        main_cpu,
        profile: sim.parallel_profile(),
    })
}

/// What the CPU times of a parallel run say it would take with a core per thread: the
/// calling thread's time outside the worker phases (the sequential part), plus each
/// phase's longest part; and the sequential run's CPU time over that (an Amdahl bound
/// that counts the phases' imbalance, and does not move with the load of the machine).
fn cpu_bound(seq: &Timed, par: &Timed) -> serde_json::Value {
    let Some(p) = par.profile else {
        return serde_json::Value::Null;
    };
    let ns = 1e-9;
    let outside = (par.main_cpu - p.caller_ns as f64 * ns).max(0.0);
    let critical = outside + p.critical_ns as f64 * ns;
    json!({
        "sequential_cpu_seconds": seq.main_cpu,
        "parallel_main_cpu_seconds": par.main_cpu,
        "outside_phases_cpu_seconds": outside,
        "phases_parts_cpu_seconds": p.parts_ns as f64 * ns,
        "phases_critical_cpu_seconds": p.critical_ns as f64 * ns,
        "critical_path_cpu_seconds": critical,
        "sequential_fraction": outside / (outside + p.parts_ns as f64 * ns),
        "speedup_bound": if critical > 0.0 { json!(seq.main_cpu / critical) } else { serde_json::Value::Null },
    })
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// `bench celldevs`: the nerve-terminal rule on a `size` x `size` grid for `until`
/// generations on `engine` (`sequential`, `parallel` or `both`), `repeat` times each,
/// alternating; one JSON line.
pub fn bench(
    size: i32,
    engine: &str,
    threads: usize,
    until: u64,
    repeat: usize,
) -> CdResult<String> {
    if repeat == 0 {
        return Err("bench celldevs: --repeat must be at least 1".into());
    }
    let m = bench_model(size, until, 1)?;
    let par = Engine::Parallel {
        threads,
        threshold: 0,
    };
    let load_before = loadavg();
    let (seq_on, par_on) = match engine {
        "sequential" => (true, false),
        "parallel" => (false, true),
        "both" => (true, true),
        other => {
            return Err(format!(
                "bench celldevs: --engine {other}: use sequential, parallel or both"
            ))
        }
    };
    let (mut s, mut p) = (Vec::new(), Vec::new());
    for r in 0..repeat {
        if r % 2 == 0 {
            if seq_on {
                s.push(timed(&m, Engine::Sequential, until)?);
            }
            if par_on {
                p.push(timed(&m, par, until)?);
            }
        } else {
            if par_on {
                p.push(timed(&m, par, until)?);
            }
            if seq_on {
                s.push(timed(&m, Engine::Sequential, until)?);
            }
        }
    }
    let side = |runs: &[Timed]| {
        if runs.is_empty() {
            return serde_json::Value::Null;
        }
        let secs = median(runs.iter().map(|r| r.wall).collect());
        json!({
            "cell_updates_per_second": runs[0].updates as f64 / secs,
            "median_seconds": secs,
            "seconds": runs.iter().map(|r| r.wall).collect::<Vec<_>>(),
            "main_thread_cpu_seconds": runs.iter().map(|r| r.main_cpu).collect::<Vec<_>>(),
            "cell_updates": runs[0].updates,
            "trace_hash": hex16(runs[0].hash),
            "parallel_phases": runs[0].parallel_phases,
        })
    };
    let all: Vec<u64> = s.iter().chain(&p).map(|r| r.hash).collect();
    let speedups: Vec<f64> = s.iter().zip(&p).map(|(a, b)| a.wall / b.wall).collect();
    // The CPU-time bound of the pair whose bound is the median.
    let mut bounds: Vec<serde_json::Value> =
        s.iter().zip(&p).map(|(a, b)| cpu_bound(a, b)).collect();
    bounds.sort_by(|a, b| {
        let f = |v: &serde_json::Value| v["speedup_bound"].as_f64().unwrap_or(0.0);
        f(a).total_cmp(&f(b))
    });
    let cpu = bounds
        .get(bounds.len() / 2)
        .cloned()
        .unwrap_or(serde_json::Value::Null);
    let cells = m.space.cells();
    let v = json!({
        "size": size,
        "cells": cells,
        "generations": until,
        "blocks": m.space.blocks().0 * m.space.blocks().1,
        "threads": threads,
        "threshold": scene::parallel_threshold(&m.space),
        "repeats": repeat,
        "sequential": side(&s),
        "parallel": side(&p),
        "speedup": if speedups.is_empty() { serde_json::Value::Null } else { json!(median(speedups.clone())) },
        "speedups": speedups,
        "hashes_match": all.windows(2).all(|w| w[0] == w[1])
            && s.iter().chain(&p).all(|r| r.updates == s.first().or(p.first()).map_or(0, |f| f.updates)),
        "cpu": cpu,
        "loadavg_before": load_before,
        "loadavg_after": loadavg(),
        "vesicles": m.pnt.as_ref().map(|p| p.compartment.vesicles),
        "synapsin": m.pnt.as_ref().map(|p| p.compartment.synapsin),
    });
    Ok(v.to_string())
}
