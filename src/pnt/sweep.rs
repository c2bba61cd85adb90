//! Parameter sweeps: the paper's motivating question (how does synapsin concentration set
//! the number of docked vesicles available to action potentials?) asked over many runs.
//! One key of a scene takes each of several values; each value runs with several seeds
//! (the scene's seed plus 0..K−1), spread over the cores; each run is reduced to a
//! [`RunSummary`], and the summaries of one value to means with 95% intervals.

use std::path::{Path, PathBuf};

use rayon::prelude::*;

use super::observe::{run_pnt, PntRunOptions, Sample};
use super::Pnt;
use crate::output::{self, SeriesTable, XySeries};
use crate::scene::parse_scene;

/// Action potentials of a train whose release a run reports one by one
/// ([`RunSummary::release_at_ap`]): depression shows in how release falls along them.
pub const TRAIN: usize = 10;

/// What one run says about the questions a sweep asks.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RunSummary {
    /// Docked vesicles at the last sample before the first action potential (at the end if
    /// there is none).
    pub docked_before_first_ap: f64,
    /// Vesicles released over the run divided by the action potentials in it (NaN if none).
    pub release_per_ap: f64,
    /// Mean bound synapsin fraction over the last fifth of the time before the first action
    /// potential.
    pub bound_before: f64,
    /// Lowest bound synapsin fraction between the first action potential and the next one
    /// (or the end).
    pub bound_after: f64,
    /// Time from the first action potential until the bound fraction has recovered half of
    /// its drop (NaN if it does not within that interval).
    pub half_recovery_time: f64,
    /// Mean normalized distance of vesicles to the active zone, over the same window as
    /// `bound_before`.
    pub distance_before: f64,
    /// Vesicles in the largest cluster at the last sample before the first action potential.
    pub largest_cluster_before: f64,
    /// Vesicles released by action potential k = 1..[`TRAIN`] (index k − 1; NaN for one
    /// that did not fire, and where the fusions are not known: [`RunSummary::of`] alone).
    pub release_at_ap: [f64; TRAIN],
}

/// Names of the [`RunSummary`] fields, in the order of [`RunSummary::values`].
pub const SUMMARY_COLUMNS: [&str; 7 + TRAIN] = [
    "docked_before_first_ap",
    "release_per_ap",
    "bound_before",
    "bound_after",
    "half_recovery_time",
    "distance_before",
    "largest_cluster_before",
    "release_ap1",
    "release_ap2",
    "release_ap3",
    "release_ap4",
    "release_ap5",
    "release_ap6",
    "release_ap7",
    "release_ap8",
    "release_ap9",
    "release_ap10",
];

impl RunSummary {
    /// Reduces a run's samples, given the times of its action potentials (ascending).
    pub fn of(samples: &[Sample], action_potentials: &[f64]) -> RunSummary {
        let end = samples.last().map_or(0.0, |s| s.t);
        let t1 = action_potentials.first().copied();
        let before: Vec<&Sample> = samples
            .iter()
            .filter(|s| t1.map_or(true, |t| s.t < t))
            .collect();
        let horizon = t1.unwrap_or(end);
        let window: Vec<&Sample> = before
            .iter()
            .copied()
            .filter(|s| s.t >= 0.8 * horizon)
            .collect();
        let mean = |f: &dyn Fn(&Sample) -> f64| {
            window.iter().map(|s| f(s)).sum::<f64>() / window.len() as f64
        };
        let bound_before = mean(&|s| s.bound_synapsin_fraction);
        let distance_before = mean(&|s| s.mean_normalized_distance);
        let docked_before_first_ap = before.last().map_or(f64::NAN, |s| s.docked as f64);
        let largest_cluster_before = before.last().map_or(f64::NAN, |s| s.largest_cluster as f64);
        let released = samples.last().map_or(0, |s| s.released_total) as f64;
        let release_per_ap = if action_potentials.is_empty() {
            f64::NAN
        } else {
            released / action_potentials.len() as f64
        };
        let (mut bound_after, mut half_recovery_time) = (f64::NAN, f64::NAN);
        if let Some(t1) = t1 {
            let t2 = action_potentials.get(1).copied().unwrap_or(f64::INFINITY);
            let after: Vec<&Sample> = samples.iter().filter(|s| s.t >= t1 && s.t < t2).collect();
            if let Some((k, low)) = after
                .iter()
                .enumerate()
                .min_by(|a, b| {
                    a.1.bound_synapsin_fraction
                        .total_cmp(&b.1.bound_synapsin_fraction)
                })
                .map(|(k, s)| (k, s.bound_synapsin_fraction))
            {
                bound_after = low;
                // Without a drop (no synapsin, or none bound) there is nothing to recover.
                if bound_before > low {
                    let half = low + 0.5 * (bound_before - low);
                    half_recovery_time = after[k..]
                        .iter()
                        .find(|s| s.bound_synapsin_fraction >= half)
                        .map_or(f64::NAN, |s| s.t - t1);
                }
            }
        }
        RunSummary {
            docked_before_first_ap,
            release_per_ap,
            bound_before,
            bound_after,
            half_recovery_time,
            distance_before,
            largest_cluster_before,
            release_at_ap: [f64::NAN; TRAIN],
        }
    }

    /// The summary with the release at each of the first [`TRAIN`] action potentials,
    /// from the times of the run's fusions: a fusion at t belongs to the last action
    /// potential at or before t − `fusion_delay` (fusion follows its action potential by
    /// exactly that delay, so a train faster than the samples is still resolved).
    pub fn with_fusions(
        mut self,
        fusions: &[f64],
        action_potentials: &[f64],
        fusion_delay: f64,
    ) -> RunSummary {
        let mut counts = [0usize; TRAIN];
        for &t in fusions {
            let cause = t - fusion_delay;
            let slack = 1e-9 * t.abs().max(1.0);
            let k = action_potentials.partition_point(|&a| a <= cause + slack);
            if (1..=TRAIN).contains(&k) {
                counts[k - 1] += 1;
            }
        }
        for (k, r) in self.release_at_ap.iter_mut().enumerate() {
            *r = if k < action_potentials.len() {
                counts[k] as f64
            } else {
                f64::NAN
            };
        }
        self
    }

    pub fn values(&self) -> [f64; 7 + TRAIN] {
        let mut v = [f64::NAN; 7 + TRAIN];
        v[..7].copy_from_slice(&[
            self.docked_before_first_ap,
            self.release_per_ap,
            self.bound_before,
            self.bound_after,
            self.half_recovery_time,
            self.distance_before,
            self.largest_cluster_before,
        ]);
        v[7..].copy_from_slice(&self.release_at_ap);
        v
    }

    /// The summary whose [`RunSummary::values`] are `v` (None unless there are as many as
    /// [`SUMMARY_COLUMNS`]).
    pub fn from_values(v: &[f64]) -> Option<RunSummary> {
        if v.len() != SUMMARY_COLUMNS.len() {
            return None;
        }
        let mut release_at_ap = [f64::NAN; TRAIN];
        release_at_ap.copy_from_slice(&v[7..]);
        Some(RunSummary {
            docked_before_first_ap: v[0],
            release_per_ap: v[1],
            bound_before: v[2],
            bound_after: v[3],
            half_recovery_time: v[4],
            distance_before: v[5],
            largest_cluster_before: v[6],
            release_at_ap,
        })
    }
}

/// Two-sided 97.5% quantile of Student's t with `df` degrees of freedom: exact (to three
/// decimals) up to 30, then 1.96 + 2.5/df, within 0.002 of the true value beyond.
pub fn t_quantile_975(df: usize) -> f64 {
    const T: [f64; 30] = [
        12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228, 2.201, 2.179, 2.160,
        2.145, 2.131, 2.120, 2.110, 2.101, 2.093, 2.086, 2.080, 2.074, 2.069, 2.064, 2.060, 2.056,
        2.052, 2.048, 2.045, 2.042,
    ];
    match df {
        0 => f64::NAN,
        1..=30 => T[df - 1],
        _ => 1.96 + 2.5 / df as f64,
    }
}

/// Mean and 95% confidence interval of the mean (Student's t) of the finite values in `xs`:
/// (mean, low, high, n). One value has no interval (low and high NaN); none, all NaN.
pub fn mean_interval(xs: &[f64]) -> (f64, f64, f64, usize) {
    let v: Vec<f64> = xs.iter().copied().filter(|x| x.is_finite()).collect();
    let n = v.len();
    if n == 0 {
        return (f64::NAN, f64::NAN, f64::NAN, 0);
    }
    let mean = v.iter().sum::<f64>() / n as f64;
    if n == 1 {
        return (mean, f64::NAN, f64::NAN, 1);
    }
    let var = v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1) as f64;
    let half = t_quantile_975(n - 1) * (var / n as f64).sqrt();
    (mean, mean - half, mean + half, n)
}

/// A sweep as asked for.
#[derive(Clone, Debug)]
pub struct SweepSpec {
    /// Scene text and the name it goes by in errors.
    pub text: String,
    pub file: String,
    /// Dotted path into the scene, array elements by index: `generate.1.count`.
    pub key: String,
    /// The values, as written (each must be a number).
    pub values: Vec<String>,
    pub seeds: u64,
    /// Simulated time of each run (the scene's `pnt.until` if absent).
    pub until: Option<f64>,
    pub threads: Option<usize>,
}

/// One run of a sweep.
#[derive(Clone, Debug)]
pub struct SweepRun {
    pub value: f64,
    pub seed: u64,
    pub summary: RunSummary,
    /// The run's physics trace hash, 16 hex digits as its stats give it.
    pub trace_hash: String,
}

/// Result of a sweep: every run, in (value, seed) order.
#[derive(Clone, Debug)]
pub struct SweepResult {
    pub key: String,
    pub values: Vec<f64>,
    pub runs: Vec<SweepRun>,
    /// What the sweep warned of before it ran (see [`no_action_potential_warnings`]).
    pub warnings: Vec<String>,
    /// The swept quantity as the plot's axis names it ([`axis_label`]).
    pub x_label: String,
}

/// The swept key in the words of biology, for the plot's axis: a generator's count is
/// "<species> copies per terminal", the `[pnt]` and binding keys their meaning with units;
/// any other key is named as written.
pub fn axis_label(doc: &toml::Value, key: &str) -> String {
    let parts: Vec<&str> = key.split('.').collect();
    let time = doc
        .get("pnt")
        .and_then(|p| p.get("time_label"))
        .and_then(|v| v.as_str())
        .map(|l| l.to_owned());
    match parts.as_slice() {
        ["generate", i, "count"] => {
            let species = i
                .parse::<usize>()
                .ok()
                .and_then(|i| doc.get("generate")?.get(i)?.get("species")?.as_str());
            match species {
                Some(sp) => format!("{sp} copies per terminal"),
                None => key.to_owned(),
            }
        }
        ["pnt", "release_probability"] => "release probability of a docked vesicle".into(),
        ["pnt", "affinity_recovery_rate"] => {
            "rate of synapsin's affinity recovery (per unit of time)".into()
        }
        ["pnt", "fusion_delay"] => match time {
            Some(t) => format!("fusion delay ({t})"),
            None => "fusion delay".into(),
        },
        ["binding", _, "off_rate"] => "synapsin-vesicle tether off-rate (per unit of time)".into(),
        ["binding", _, "probability"] => "synapsin-vesicle binding probability per contact".into(),
        ["docking", _, "sites"] => "docking sites per vesicle".into(),
        ["species", i, "valence"] => {
            let species = i
                .parse::<usize>()
                .ok()
                .and_then(|i| doc.get("species")?.get(i)?.get("name")?.as_str());
            match species {
                Some(sp) => format!("binding sites per {sp}"),
                None => key.to_owned(),
            }
        }
        _ => key.to_owned(),
    }
}

fn key_error(file: &str, key: &str, reason: impl std::fmt::Display) -> String {
    format!("{file}: --param {key}: {reason}")
}

/// Sets the dotted `key` of a parsed scene to `value`. Every step but the last must exist
/// (a table key or an array index); the last is replaced keeping its type (integer, float,
/// boolean, string) or, if the table has no such key yet, added as the number written, so
/// that a key the scene leaves at its default can be swept too; the scene's own validation
/// then rejects keys that do not exist at all.
pub fn set_key(doc: &mut toml::Value, file: &str, key: &str, value: &str) -> Result<(), String> {
    let parts: Vec<&str> = key.split('.').collect();
    if parts.iter().any(|p| p.is_empty()) {
        return Err(key_error(file, key, "a dotted path has no empty parts"));
    }
    let mut here = doc;
    let mut path = String::new();
    for (depth, part) in parts.iter().enumerate() {
        let last = depth + 1 == parts.len();
        let at = if path.is_empty() {
            "the scene".to_owned()
        } else {
            format!("'{path}'")
        };
        here = match here {
            toml::Value::Table(t) => {
                if last && !t.contains_key(*part) {
                    let v = parse_number(value).ok_or_else(|| {
                        key_error(file, key, format!("'{value}' is not a number"))
                    })?;
                    t.insert((*part).to_owned(), v);
                    return Ok(());
                }
                t.get_mut(*part)
                    .ok_or_else(|| key_error(file, key, format!("{at} has no key '{part}'")))?
            }
            toml::Value::Array(a) => {
                let n = a.len();
                let i: usize = part.parse().map_err(|_| {
                    key_error(
                        file,
                        key,
                        format!("{at} is a list; '{part}' must be an index 0..{n}"),
                    )
                })?;
                a.get_mut(i).ok_or_else(|| {
                    key_error(file, key, format!("{at} has {n} entries, no index {i}"))
                })?
            }
            _ => {
                return Err(key_error(
                    file,
                    key,
                    format!("{at} is a value, not a table or list"),
                ))
            }
        };
        if !path.is_empty() {
            path.push('.');
        }
        path.push_str(part);
    }
    let bad = |what: &str| key_error(file, key, format!("'{value}' is not {what}"));
    *here = match here {
        toml::Value::Integer(_) => toml::Value::Integer(
            value
                .parse()
                .map_err(|_| bad("an integer, as the scene's value is"))?,
        ),
        toml::Value::Float(_) => toml::Value::Float(value.parse().map_err(|_| bad("a number"))?),
        toml::Value::Boolean(_) => {
            toml::Value::Boolean(value.parse().map_err(|_| bad("true or false"))?)
        }
        toml::Value::String(_) => toml::Value::String(value.to_owned()),
        _ => {
            return Err(key_error(
                file,
                key,
                "is a table or list; name one of its values",
            ))
        }
    };
    Ok(())
}

fn parse_number(s: &str) -> Option<toml::Value> {
    s.parse::<i64>()
        .map(toml::Value::Integer)
        .ok()
        .or_else(|| s.parse::<f64>().ok().map(toml::Value::Float))
}

/// The scene text of one sweep point: `key = value` (as written) in the scene `doc` (read
/// from `file`), and its seed, the edited scene's seed plus `offset`; with the name the
/// point's scene goes by in errors.
pub fn point_text(
    doc: &toml::Value,
    file: &str,
    key: &str,
    value: &str,
    offset: u64,
) -> Result<(String, String, u64), String> {
    let mut d = doc.clone();
    set_key(&mut d, file, key, value)?;
    // The base seed after the edit, so that sweeping `seed` itself works too.
    let base = match d.get("seed") {
        None => 0,
        Some(toml::Value::Integer(s)) if *s >= 0 => *s as u64,
        Some(other) => {
            return Err(format!(
                "{file}: seed: must be a non-negative integer, got {other}"
            ))
        }
    };
    let seed = base + offset;
    if let toml::Value::Table(t) = &mut d {
        t.insert("seed".into(), toml::Value::Integer(seed as i64));
    }
    let text = toml::to_string(&d).map_err(|e| format!("{file}: {e}"))?;
    let name = format!("{file} with {key} = {value}, seed {seed}");
    Ok((text, name, seed))
}

/// The nerve terminal of one sweep point (see [`point_text`]), checked, and its seed.
pub fn point_scene(
    doc: &toml::Value,
    file: &str,
    key: &str,
    value: &str,
    offset: u64,
) -> Result<(Pnt, u64), String> {
    let (text, name, seed) = point_text(doc, file, key, value, offset)?;
    let scene = parse_scene(&text, &name).map_err(|e| e.to_string())?;
    let pnt = Pnt::from_scene(scene).map_err(|e| e.to_string())?;
    Ok((pnt, seed))
}

/// Runs one sweep point to `until` (the scene's `pnt.until` if absent) on the sequential
/// engine and reduces it to the sweep's summary: the run every sweep makes, on whatever
/// machine it runs.
pub fn run_point(pnt: &Pnt, value: f64, seed: u64, until: Option<f64>) -> Result<SweepRun, String> {
    let res = run_pnt(
        pnt,
        &PntRunOptions {
            until,
            ..PntRunOptions::default()
        },
    )
    .map_err(|e| format!("{}: {e}", pnt.scene.file))?;
    let fusions: Vec<f64> = res
        .log
        .iter()
        .filter(|(_, kind, _)| kind == "fusion")
        .map(|(t, _, _)| *t)
        .collect();
    let summary = RunSummary::of(&res.samples, &res.action_potentials).with_fusions(
        &fusions,
        &res.action_potentials,
        pnt.spec.fusion_delay,
    );
    Ok(SweepRun {
        value,
        seed,
        summary,
        trace_hash: res.stats.trace_hash,
    })
}

/// One point of a sweep, ready to run: its value's index, its seed, its nerve terminal.
pub type SweepPoint = (usize, u64, Pnt);

/// Every point of a sweep, built and checked: the values as numbers, and each (value's
/// index, seed, nerve terminal) in (value, seed) order. A bad key or value fails here,
/// before any run starts.
pub fn sweep_points(spec: &SweepSpec) -> Result<(Vec<f64>, Vec<SweepPoint>), String> {
    if spec.values.is_empty() {
        return Err("--values: give at least one value".into());
    }
    if spec.seeds == 0 {
        return Err("--seeds: give at least one seed".into());
    }
    let doc: toml::Value = toml::from_str(&spec.text).map_err(|e| format!("{}: {e}", spec.file))?;
    let mut values = Vec::new();
    for v in &spec.values {
        let x: f64 = v
            .trim()
            .parse()
            .map_err(|_| format!("--values: '{v}' is not a number"))?;
        values.push(x);
    }
    let mut jobs = Vec::new();
    for (vi, v) in spec.values.iter().enumerate() {
        for k in 0..spec.seeds {
            let (pnt, seed) = point_scene(&doc, &spec.file, &spec.key, v.trim(), k)?;
            jobs.push((vi, seed, pnt));
        }
    }
    Ok((values, jobs))
}

/// A warning for each value whose runs fire no action potential before their end (`until`,
/// else the scene's `pnt.until`): release and recovery are then not measured at all.
pub fn no_action_potential_warnings(spec: &SweepSpec, points: &[SweepPoint]) -> Vec<String> {
    let mut out = Vec::new();
    for (vi, v) in spec.values.iter().enumerate() {
        let Some((_, _, pnt)) = points.iter().find(|p| p.0 == vi) else {
            continue;
        };
        let until = spec.until.unwrap_or(pnt.spec.until);
        if pnt.action_potentials.iter().any(|&t| t < until) {
            continue;
        }
        let first = match pnt.action_potentials.first() {
            Some(t) => format!("the first is at t = {t}"),
            None => "the scene has none".to_owned(),
        };
        out.push(format!(
            "warning: {} with {} = {}: no action potential fires before until = {until} \
             ({first}), so release and recovery are not measured",
            spec.file,
            spec.key,
            v.trim()
        ));
    }
    out
}

/// Runs every (value, seed) of the sweep on the cores and returns every run's summary.
/// Every point's scene is built and checked before any run starts, so that a bad key or
/// value fails at once.
pub fn run_sweep(
    spec: &SweepSpec,
    progress: bool,
) -> Result<SweepResult, Box<dyn std::error::Error + Send + Sync>> {
    let (values, jobs) = sweep_points(spec)?;
    let warnings = no_action_potential_warnings(spec, &jobs);
    let doc: toml::Value = toml::from_str(&spec.text).map_err(|e| format!("{}: {e}", spec.file))?;
    let x_label = axis_label(&doc, &spec.key);
    for w in &warnings {
        eprintln!("{w}");
    }
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(spec.threads.unwrap_or(0))
        .build()?;
    let total = jobs.len();
    let done = std::sync::atomic::AtomicUsize::new(0);
    let runs: Result<Vec<SweepRun>, String> = pool.install(|| {
        jobs.into_par_iter()
            .map(|(vi, seed, pnt)| {
                let started = std::time::Instant::now();
                let run = run_point(&pnt, values[vi], seed, spec.until)?;
                let n = done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
                if progress {
                    eprintln!(
                        "sweep: {n}/{total} done ({} = {}, seed {seed}, {:.1} s)",
                        spec.key,
                        spec.values[vi],
                        started.elapsed().as_secs_f64()
                    );
                }
                Ok(run)
            })
            .collect()
    });
    Ok(SweepResult {
        key: spec.key.clone(),
        values,
        runs: runs?,
        warnings,
        x_label,
    })
}

impl SweepResult {
    /// Per value: mean, 95% low, 95% high of each summary column, and the seeds counted.
    pub fn table(&self) -> SeriesTable {
        let mut cols = vec!["value".to_owned(), "seeds".to_owned()];
        for c in SUMMARY_COLUMNS {
            cols.push(format!("{c}_mean"));
            cols.push(format!("{c}_lo95"));
            cols.push(format!("{c}_hi95"));
        }
        let mut t = SeriesTable::new(cols);
        for &v in &self.values {
            let runs: Vec<&SweepRun> = self.runs.iter().filter(|r| r.value == v).collect();
            let mut row = vec![v, runs.len() as f64];
            for c in 0..SUMMARY_COLUMNS.len() {
                let xs: Vec<f64> = runs.iter().map(|r| r.summary.values()[c]).collect();
                let (m, lo, hi, _) = mean_interval(&xs);
                row.extend([m, lo, hi]);
            }
            t.push(row);
        }
        t
    }

    /// Every run: value, seed and its summary (`sweep_runs.csv` adds each run's
    /// `trace_hash` after these).
    pub fn runs_table(&self) -> SeriesTable {
        let mut cols = vec!["value".to_owned(), "seed".to_owned()];
        cols.extend(SUMMARY_COLUMNS.iter().map(|c| c.to_string()));
        let mut t = SeriesTable::new(cols);
        for r in &self.runs {
            let mut row = vec![r.value, r.seed as f64];
            row.extend(r.summary.values());
            t.push(row);
        }
        t
    }

    /// Writes `sweep.csv` (means and 95% intervals per value), `sweep_runs.csv` (every run,
    /// with its trace hash in hex) and `sweep.png`/`.svg` (docked vesicles before the first
    /// action potential and release per action potential against the value, with their
    /// intervals).
    pub fn write(
        &self,
        dir: &Path,
    ) -> Result<Vec<PathBuf>, Box<dyn std::error::Error + Send + Sync>> {
        std::fs::create_dir_all(dir)
            .map_err(|e| format!("{}: cannot create the output folder: {e}", dir.display()))?;
        let table = self.table();
        let p = dir.join("sweep.csv");
        table.write_csv(&p)?;
        let mut files = vec![p];
        let p = dir.join("sweep_runs.csv");
        let hashes: Vec<String> = self.runs.iter().map(|r| r.trace_hash.clone()).collect();
        self.runs_table()
            .write_csv_with_text(&p, Some(("trace_hash", &hashes)))?;
        files.push(p);
        let series = |name: &str, col: &str| {
            let get = |c: String| table.column(&c).unwrap_or_default();
            let (m, lo, hi) = (
                get(format!("{col}_mean")),
                get(format!("{col}_lo95")),
                get(format!("{col}_hi95")),
            );
            let keep: Vec<usize> = (0..m.len()).filter(|&i| m[i].is_finite()).collect();
            // Intervals only where there are (at least two seeds).
            let has = keep.iter().all(|&i| lo[i].is_finite() && hi[i].is_finite());
            XySeries {
                name: name.to_owned(),
                points: keep.iter().map(|&i| (self.values[i], m[i])).collect(),
                y_intervals: has.then(|| keep.iter().map(|&i| (lo[i], hi[i])).collect()),
            }
        };
        let mut plotted = vec![series(
            "docked before the first action potential",
            "docked_before_first_ap",
        )];
        // Depression along the train: release at the first, second and last of it.
        let fired = (0..TRAIN)
            .filter(|&k| {
                self.runs
                    .iter()
                    .any(|r| r.summary.release_at_ap[k].is_finite())
            })
            .count();
        for k in [1, 2, fired].into_iter().filter(|&k| k >= 1 && k <= fired) {
            let name = format!("released at action potential {k}");
            if !plotted.iter().any(|s| s.name == name) {
                plotted.push(series(&name, &format!("release_ap{k}")));
            }
        }
        let plotted: Vec<XySeries> = plotted
            .into_iter()
            .filter(|s| !s.points.is_empty())
            .collect();
        if !plotted.is_empty() {
            files.extend(output::xy_plot(
                &dir.join("sweep"),
                "Docked and released vesicles (means over seeds, 95% intervals)",
                &self.x_label,
                "vesicles per terminal",
                &plotted,
                false,
                false,
            )?);
        }
        Ok(files)
    }
}
