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
}

/// Names of the [`RunSummary`] fields, in the order of [`RunSummary::values`].
pub const SUMMARY_COLUMNS: [&str; 7] = [
    "docked_before_first_ap",
    "release_per_ap",
    "bound_before",
    "bound_after",
    "half_recovery_time",
    "distance_before",
    "largest_cluster_before",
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
        }
    }

    pub fn values(&self) -> [f64; 7] {
        [
            self.docked_before_first_ap,
            self.release_per_ap,
            self.bound_before,
            self.bound_after,
            self.half_recovery_time,
            self.distance_before,
            self.largest_cluster_before,
        ]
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
/// (mean, low, high, n). With one value the interval is that value; with none, all NaN.
pub fn mean_interval(xs: &[f64]) -> (f64, f64, f64, usize) {
    let v: Vec<f64> = xs.iter().copied().filter(|x| x.is_finite()).collect();
    let n = v.len();
    if n == 0 {
        return (f64::NAN, f64::NAN, f64::NAN, 0);
    }
    let mean = v.iter().sum::<f64>() / n as f64;
    if n == 1 {
        return (mean, mean, mean, 1);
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
    Ok(SweepRun {
        value,
        seed,
        summary: RunSummary::of(&res.samples, &res.action_potentials),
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

/// Runs every (value, seed) of the sweep on the cores and returns every run's summary.
/// Every point's scene is built and checked before any run starts, so that a bad key or
/// value fails at once.
pub fn run_sweep(
    spec: &SweepSpec,
    progress: bool,
) -> Result<SweepResult, Box<dyn std::error::Error + Send + Sync>> {
    let (values, jobs) = sweep_points(spec)?;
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
            XySeries {
                name: name.to_owned(),
                points: keep.iter().map(|&i| (self.values[i], m[i])).collect(),
                y_intervals: Some(keep.iter().map(|&i| (lo[i], hi[i])).collect()),
            }
        };
        let plotted: Vec<XySeries> = [
            series(
                "docked before the first action potential",
                "docked_before_first_ap",
            ),
            series("released per action potential", "release_per_ap"),
        ]
        .into_iter()
        .filter(|s| !s.points.is_empty())
        .collect();
        if !plotted.is_empty() {
            files.extend(output::xy_plot(
                &dir.join("sweep"),
                &format!("Sweep of {} (means, 95% intervals over seeds)", self.key),
                &self.key,
                "vesicles",
                &plotted,
                false,
                false,
            )?);
        }
        Ok(files)
    }
}
