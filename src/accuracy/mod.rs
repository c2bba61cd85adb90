//! Work-precision reports (`tps-devs accuracy SUITE`): for each knob that trades accuracy
//! for run time, the error of an observable against a reference (theory where it exists,
//! else the exact or most converged run) next to the events and seconds the run took.
//! Each suite writes `accuracy.csv` and log–log plots of error against run time (`window`:
//! run time against the knob).
//!
//! Suites: `restitution` (loading's restitution time), `overdamped` (RI rate towards the
//! Brownian limit at fixed D0), `brownian` (a time-stepped Brownian-dynamics baseline beside
//! TPS), `window` (the sector engine's window length against the sequential trace; the
//! error there is identically zero by contract, so its plot is run time against the knob),
//! `brownian-pnt` (the baseline beside the event-driven PNT on the Figure-15 series).

pub mod bd;
pub mod bd_pnt;
pub mod diffusion;
pub mod restitution;
pub mod window;

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::str::FromStr;

use crate::output::{format_f64, write_atomic_bytes, xy_plot, XySeries};
use diffusion::{bd_diffusion, theory_reference, tps_diffusion, DiffusionSetup, Measured};
use restitution::LoadingSetup;

/// A work-precision suite.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Suite {
    Restitution,
    Overdamped,
    Brownian,
    Window,
    BrownianPnt,
}

/// The compact nerve terminal as a TOML document with `seed`, `pnt.until` and, if given,
/// the action potentials `(start, interval, count)` set: the scene the PNT suites edit
/// further. `file` names it in errors.
fn compact_pnt_document(
    file: &str,
    seed: u64,
    until: f64,
    action_potentials: Option<(f64, f64, u32)>,
) -> Result<toml::Value, String> {
    let mut doc: toml::Value =
        toml::from_str(crate::pnt::COMPACT_SCENE).map_err(|e| format!("{file}: {e}"))?;
    let mut set =
        |key: &str, value: String| crate::pnt::sweep::set_key(&mut doc, file, key, &value);
    set("seed", seed.to_string())?;
    set("pnt.until", format!("{until:?}"))?;
    if let Some((start, interval, count)) = action_potentials {
        set("pnt.action_potentials.start", format!("{start:?}"))?;
        set("pnt.action_potentials.interval", format!("{interval:?}"))?;
        set("pnt.action_potentials.count", count.to_string())?;
    }
    Ok(doc)
}

impl Suite {
    pub const NAMES: [&'static str; 5] = [
        "restitution",
        "overdamped",
        "brownian",
        "window",
        "brownian-pnt",
    ];

    pub fn name(self) -> &'static str {
        Self::NAMES[self as usize]
    }
}

impl FromStr for Suite {
    type Err = String;
    fn from_str(s: &str) -> Result<Suite, String> {
        match s {
            "restitution" => Ok(Suite::Restitution),
            "overdamped" => Ok(Suite::Overdamped),
            "brownian" => Ok(Suite::Brownian),
            "window" => Ok(Suite::Window),
            "brownian-pnt" => Ok(Suite::BrownianPnt),
            o => Err(format!(
                "unknown accuracy suite '{o}': use one of {}",
                Suite::NAMES.join(", ")
            )),
        }
    }
}

/// How big a suite's runs are.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct AccuracyOptions {
    /// Small systems and short runs (seconds per suite), for tests and CI.
    pub quick: bool,
    /// One line per run on stderr.
    pub progress: bool,
}

/// One run's measurement of one observable.
#[derive(Clone, Debug, PartialEq)]
pub struct Row {
    pub suite: &'static str,
    /// The method and system this point belongs to (one plot series).
    pub series: String,
    pub knob: &'static str,
    pub knob_value: f64,
    pub observable: &'static str,
    pub value: f64,
    /// Standard error of `value` from the run's own samples (NaN where not estimated).
    pub stat_error: f64,
    pub reference: f64,
    /// `theory`, `exact run`, `converged run` or `self` (the row is the reference).
    pub reference_kind: &'static str,
    pub events: u64,
    pub wall_seconds: f64,
    /// Figures only this suite reports, as (column, value): appended to the CSV after
    /// [`COLUMNS`], blank in rows that lack one.
    pub extra: Vec<(&'static str, f64)>,
}

impl Row {
    pub fn abs_error(&self) -> f64 {
        (self.value - self.reference).abs()
    }
    pub fn rel_error(&self) -> f64 {
        self.abs_error() / self.reference.abs()
    }
    /// The error a plot shows: relative, or absolute where the reference is 0 (an error
    /// measured as a difference from the reference run, such as an RMS over a series).
    pub fn plotted_error(&self) -> f64 {
        if self.reference == 0.0 {
            self.abs_error()
        } else {
            self.rel_error()
        }
    }
}

/// The columns of `accuracy.csv`, in order.
pub const COLUMNS: [&str; 13] = [
    "suite",
    "series",
    "knob",
    "knob_value",
    "observable",
    "value",
    "stat_error",
    "reference",
    "reference_kind",
    "abs_error",
    "rel_error",
    "events",
    "wall_seconds",
];

/// What a suite measured.
#[derive(Clone, Debug, PartialEq)]
pub struct Report {
    pub suite: Suite,
    pub rows: Vec<Row>,
}

impl Report {
    /// The suite's own columns after [`COLUMNS`], in the order rows first name them.
    pub fn extra_columns(&self) -> Vec<&'static str> {
        let mut cols: Vec<&'static str> = Vec::new();
        for (name, _) in self.rows.iter().flat_map(|r| &r.extra) {
            if !cols.contains(name) {
                cols.push(name);
            }
        }
        cols
    }

    /// The CSV text (names here never hold commas or quotes).
    pub fn csv(&self) -> String {
        let extra = self.extra_columns();
        let mut s = COLUMNS.join(",");
        for c in &extra {
            s.push(',');
            s.push_str(c);
        }
        s.push('\n');
        for r in &self.rows {
            let _ = write!(
                s,
                "{},{},{},{},{},{},{},{},{},{},{},{},{}",
                r.suite,
                r.series,
                r.knob,
                format_f64(r.knob_value),
                r.observable,
                format_f64(r.value),
                format_f64(r.stat_error),
                format_f64(r.reference),
                r.reference_kind,
                format_f64(r.abs_error()),
                format_f64(r.rel_error()),
                r.events,
                format_f64(r.wall_seconds),
            );
            for c in &extra {
                s.push(',');
                if let Some((_, v)) = r.extra.iter().find(|(name, _)| name == c) {
                    s.push_str(&format_f64(*v));
                }
            }
            s.push('\n');
        }
        s
    }

    /// Writes `accuracy.csv` and, per observable, `<suite>_<observable>_seconds.png/.svg`
    /// (and `_events` for the restitution suite): relative error (absolute where the
    /// reference is 0) against run time, each axis log-scaled where it spans a decade, one
    /// series per method and system. Rows that are their own reference (error 0) are
    /// left out of the plots.
    pub fn write(&self, out: &Path) -> Result<Vec<PathBuf>, String> {
        std::fs::create_dir_all(out).map_err(|e| format!("{}: {e}", out.display()))?;
        let csv = out.join("accuracy.csv");
        write_atomic_bytes(&csv, self.csv().as_bytes()).map_err(|e| e.to_string())?;
        let mut files = vec![csv];
        if self.suite == Suite::Window {
            files.extend(window_plot(&self.rows, out)?);
            return Ok(files);
        }
        if self.suite == Suite::BrownianPnt {
            files.extend(bd_pnt::bd_pnt_plots(&self.rows, out)?);
            return Ok(files);
        }
        let mut observables: Vec<&str> = Vec::new();
        for r in &self.rows {
            if !observables.contains(&r.observable) {
                observables.push(r.observable);
            }
        }
        let axes: &[(&str, &str)] = match self.suite {
            Suite::Restitution => &[("seconds", "wall seconds"), ("events", "physics events")],
            _ => &[("seconds", "wall seconds")],
        };
        for obs in observables {
            for &(axis, label) in axes {
                let mut series: Vec<XySeries> = Vec::new();
                for r in self.rows.iter().filter(|r| r.observable == obs) {
                    let x = if axis == "events" {
                        r.events as f64
                    } else {
                        r.wall_seconds
                    };
                    let y = r.plotted_error();
                    if !(x > 0.0 && y > 0.0 && x.is_finite() && y.is_finite()) {
                        continue;
                    }
                    match series.iter_mut().find(|s| s.name == r.series) {
                        Some(s) => s.points.push((x, y)),
                        None => series.push(XySeries {
                            name: r.series.clone(),
                            points: vec![(x, y)],
                            y_intervals: None,
                        }),
                    }
                }
                if series.is_empty() {
                    continue;
                }
                // A log axis spanning less than a decade gets no tick labels from the
                // plotting helper, so such a narrow range is drawn linear.
                let spans_a_decade = |v: &dyn Fn(&(f64, f64)) -> f64| {
                    let vs = series.iter().flat_map(|s| s.points.iter().map(v));
                    let (lo, hi) =
                        vs.fold((f64::INFINITY, 0.0f64), |(a, b), x| (a.min(x), b.max(x)));
                    hi >= 10.0 * lo
                };
                let (log_x, log_y) = (spans_a_decade(&|p| p.0), spans_a_decade(&|p| p.1));
                let stem = out.join(format!("{}_{}_{axis}", self.suite.name(), slug(obs)));
                let title = format!("{}: error of {obs} against {label}", self.suite.name());
                let relative = self
                    .rows
                    .iter()
                    .any(|r| r.observable == obs && r.reference != 0.0);
                let y_label = if relative {
                    format!("relative error of {obs}")
                } else {
                    format!("error of {obs}")
                };
                files.extend(
                    xy_plot(&stem, &title, label, &y_label, &series, log_x, log_y)
                        .map_err(|e| e.to_string())?,
                );
            }
        }
        Ok(files)
    }
}

fn slug(s: &str) -> String {
    s.chars()
        .map(|c| if c.is_ascii_alphanumeric() { c } else { '_' })
        .collect::<String>()
        .to_lowercase()
}

/// Runs one suite.
pub fn run_suite(suite: Suite, o: &AccuracyOptions) -> Result<Report, String> {
    let rows = match suite {
        Suite::Restitution => restitution_suite(o)?,
        Suite::Overdamped => diffusion_suite(o, false)?,
        Suite::Brownian => diffusion_suite(o, true)?,
        Suite::Window => window_suite(o)?,
        Suite::BrownianPnt => bd_pnt::bd_pnt_suite(o)?,
    };
    Ok(Report { suite, rows })
}

/// The restitution times of the restitution suite (besides the exact runs).
pub fn restitution_times(quick: bool) -> &'static [f64] {
    if quick {
        &[0.01, 0.1]
    } else {
        &[0.001, 0.003, 0.01, 0.03, 0.1]
    }
}

/// The heavy–light scene of the restitution suite.
pub fn restitution_setup(quick: bool) -> LoadingSetup {
    // Heavy volume fraction 256 π / (6 · 6.7³) = 0.45 (a dense fluid; the lattice melts).
    if quick {
        LoadingSetup {
            heavy: 32,
            light: 25,
            box_len: 3.35,
            seed: 11,
            warmup: 5.0,
            duration: 20.0,
        }
    } else {
        LoadingSetup {
            heavy: 256,
            light: 200,
            box_len: 6.7,
            seed: 11,
            warmup: 20.0,
            duration: 400.0,
        }
    }
}

fn restitution_suite(o: &AccuracyOptions) -> Result<Vec<Row>, String> {
    let setup = restitution_setup(o.quick);
    let times = restitution_times(o.quick);
    let exact = restitution::measure(&setup, None)?;
    let report = |what: &str, m: &restitution::LoadingMeasured| {
        if o.progress {
            eprintln!(
                "restitution {what}: Z = {:.5}, light mean free time = {:.5}, {} events, {} loads, {:.2} s",
                m.compressibility_z, m.light_mean_free_time, m.events, m.loads, m.seconds
            );
        }
    };
    report("exact", &exact);
    let mut runs = vec![("exact".to_string(), 0.0, exact.clone(), "self")];
    // The exact run with another seed: the statistical noise floor of the comparison.
    let other = restitution::measure(
        &LoadingSetup {
            seed: setup.seed + 1,
            ..setup.clone()
        },
        None,
    )?;
    let other_name = format!("exact seed {}", setup.seed + 1);
    report(&other_name, &other);
    runs.push((other_name, 0.0, other, "exact run"));
    for &tau in times {
        let m = restitution::measure(&setup, Some(tau))?;
        report(&format!("restitution time {tau}"), &m);
        runs.push(("loading".into(), tau, m, "exact run"));
    }
    let mut rows = Vec::new();
    for (series, tau, m, kind) in runs {
        for (obs, value, reference) in [
            ("Z", m.compressibility_z, exact.compressibility_z),
            (
                "light mean free time",
                m.light_mean_free_time,
                exact.light_mean_free_time,
            ),
        ] {
            rows.push(Row {
                suite: "restitution",
                series: series.clone(),
                knob: "restitution_time",
                knob_value: tau,
                observable: obs,
                value,
                stat_error: f64::NAN,
                reference,
                reference_kind: kind,
                events: m.events,
                wall_seconds: m.seconds,
                extra: Vec::new(),
            });
        }
    }
    rows.extend(restitution::pnt_rows(o.quick, times, o.progress)?);
    Ok(rows)
}

/// The systems, RI rates and BD steps of the diffusion suites.
pub struct DiffusionPlan {
    pub setups: Vec<DiffusionSetup>,
    pub rates: Vec<f64>,
    pub steps: Vec<f64>,
    /// Extra RI rates run at one volume fraction only, (φ, λ), beyond `rates`: the
    /// converged reference where no theory holds and the ladder has not yet converged.
    pub reference_rates: Vec<(f64, f64)>,
}

impl DiffusionPlan {
    /// The RI rates run at φ, in rising order: the last one is the reference where no
    /// theory holds.
    pub fn rates_at(&self, phi: f64) -> Vec<f64> {
        let mut r = self.rates.clone();
        r.extend(
            self.reference_rates
                .iter()
                .filter(|p| p.0 == phi)
                .map(|p| p.1),
        );
        r
    }
}

pub fn diffusion_plan(quick: bool) -> DiffusionPlan {
    let phis = [0.05, 0.1, 0.2, 0.3];
    let setup = |phi: f64| {
        if quick {
            DiffusionSetup {
                phi,
                n: 64,
                seed: 5,
                warmup: 0.5,
                duration: 3.0,
                sample_dt: 0.25,
                lags: (2, 6),
            }
        } else {
            DiffusionSetup {
                phi,
                n: 500,
                seed: 5,
                warmup: 1.0,
                duration: 16.0,
                sample_dt: 0.25,
                lags: (4, 16),
            }
        }
    };
    DiffusionPlan {
        setups: phis.iter().map(|&p| setup(p)).collect(),
        rates: if quick {
            vec![10.0, 100.0]
        } else {
            vec![10.0, 30.0, 100.0, 300.0, 1000.0]
        },
        steps: if quick {
            vec![1e-2, 1e-3]
        } else {
            vec![1e-2, 5e-3, 2e-3, 1e-3, 5e-4, 2e-4]
        },
        // At φ = 0.3, λ = 300 → 1000 still moved D_L by 4 standard errors; λ = 3000 (a
        // velocity persistence length of 0.018σ, 3e7 events) is the reference there
        // (docs/accuracy.md shows how the ladder converges).
        reference_rates: if quick {
            Vec::new()
        } else {
            vec![(0.3, 3000.0)]
        },
    }
}

fn diffusion_suite(o: &AccuracyOptions, with_bd: bool) -> Result<Vec<Row>, String> {
    let plan = diffusion_plan(o.quick);
    let suite = if with_bd { "brownian" } else { "overdamped" };
    let mut rows = Vec::new();
    for setup in &plan.setups {
        let phi = setup.phi;
        let mut tps: Vec<(f64, Measured)> = Vec::new();
        for lambda in plan.rates_at(phi) {
            let m = tps_diffusion(setup, lambda)?;
            if o.progress {
                eprintln!(
                    "{suite} TPS phi = {phi}, lambda = {lambda}: D_L/D0 = {:.4} ± {:.4}, {} events, {:.2} s",
                    m.d_ratio, m.stat_error, m.events, m.seconds
                );
            }
            tps.push((lambda, m));
        }
        let mut bd = Vec::new();
        if with_bd {
            for &dt in &plan.steps {
                let m = bd_diffusion(setup, dt)?;
                if o.progress {
                    eprintln!(
                        "{suite} BD phi = {phi}, dt = {dt}: D_L/D0 = {:.4} ± {:.4}, {:.1}% rejected, {:.2} s",
                        m.d_ratio,
                        m.stat_error,
                        100.0 * m.rejected,
                        m.seconds
                    );
                }
                bd.push((dt, m));
            }
        }
        let (top_lambda, top) = *tps.last().expect("at least one rate");
        let (reference, kind) = match theory_reference(phi) {
            Some(r) => (r, "theory"),
            None => (top.d_ratio, "converged run"),
        };
        let row = |series: String, knob, value: f64, m: &Measured, kind| Row {
            suite,
            series,
            knob,
            knob_value: value,
            observable: "D_L/D0",
            value: m.d_ratio,
            stat_error: m.stat_error,
            reference,
            reference_kind: kind,
            events: m.events,
            wall_seconds: m.seconds,
            extra: Vec::new(),
        };
        for (lambda, m) in &tps {
            let k = if kind == "converged run" && *lambda == top_lambda {
                "self"
            } else {
                kind
            };
            rows.push(row(format!("TPS phi={phi}"), "ri_rate", *lambda, m, k));
        }
        for (dt, m) in &bd {
            rows.push(row(format!("BD phi={phi}"), "bd_time_step", *dt, m, kind));
        }
    }
    Ok(rows)
}

/// The gas of the window suite: a dense fluid (η = 0.4) melted from an fcc lattice.
pub fn window_setup(quick: bool) -> window::WindowSetup {
    if quick {
        // Large enough that the two sectors' halos do not cover the whole box, so that long
        // windows do fail.
        window::WindowSetup {
            n: 2048,
            eta: 0.4,
            seed: 3,
            warmup: 0.5,
            duration: 1.0,
            threads: 2,
        }
    } else {
        window::WindowSetup {
            n: 4000,
            eta: 0.4,
            seed: 3,
            warmup: 2.0,
            duration: 20.0,
            threads: 2,
        }
    }
}

/// The window lengths the suite runs the sector engine at (`None`: adaptive).
pub const WINDOW_SETTINGS: [Option<f64>; 7] = [
    Some(0.005),
    Some(0.01),
    Some(0.02),
    Some(0.05),
    Some(0.1),
    Some(0.2),
    None,
];

fn window_suite(o: &AccuracyOptions) -> Result<Vec<Row>, String> {
    let setup = window_setup(o.quick);
    let (gas, seq) = setup.warm_up()?;
    let reference = window::measure_sequential(&gas, seq)?;
    if o.progress {
        eprintln!(
            "window sequential: Z = {:.6}, mean free time = {:.6}, {} events, {:.2} s, hash {}",
            reference.compressibility_z,
            reference.mean_free_time,
            reference.events,
            reference.seconds,
            reference.trace_hash
        );
    }
    let row = |series: &str, window: Option<f64>, m: &window::WindowMeasured, kind| {
        let mut extra = vec![
            (
                "z_abs_diff",
                (m.compressibility_z - reference.compressibility_z).abs(),
            ),
            (
                "mean_free_time_abs_diff",
                (m.mean_free_time - reference.mean_free_time).abs(),
            ),
        ];
        if let Some(p) = &m.sector {
            let or_nan = |v: Option<f64>| v.unwrap_or(f64::NAN);
            extra.extend([
                ("windows", p.windows as f64),
                ("failed_windows", p.failed_windows as f64),
                ("validation_failure_rate", or_nan(p.validation_failure_rate)),
                ("halo_fraction", or_nan(p.halo_fraction)),
                ("discarded_fraction", or_nan(p.discarded_fraction)),
                ("mean_window", or_nan(p.mean_window)),
                ("seconds_speculate", p.seconds_speculate),
                ("seconds_rerun", p.seconds_rerun),
            ]);
        }
        Row {
            suite: "window",
            series: series.to_string(),
            knob: "window",
            knob_value: window.unwrap_or(f64::NAN),
            observable: "trace mismatch",
            // The contract is the sequential trace bit for bit: any other trace is wrong.
            value: if m.trace_hash == reference.trace_hash {
                0.0
            } else {
                1.0
            },
            stat_error: f64::NAN,
            reference: 0.0,
            reference_kind: kind,
            events: m.events,
            wall_seconds: m.seconds,
            extra,
        }
    };
    let mut rows = vec![row("sequential", None, &reference, "self")];
    for window in WINDOW_SETTINGS {
        let m = window::measure_sectors(&gas, setup.threads, window)?;
        if o.progress {
            let p = m.sector.clone().unwrap_or_default();
            eprintln!(
                "window {}: {} events, {:.2} s, {} windows ({} failed), halo fraction {:.3}, hash {}{}",
                window.map_or("adaptive".to_string(), |w| w.to_string()),
                m.events,
                m.seconds,
                p.windows,
                p.failed_windows,
                p.halo_fraction.unwrap_or(f64::NAN),
                m.trace_hash,
                if m.trace_hash == reference.trace_hash { "" } else { " DIFFERS" },
            );
        }
        let series = if window.is_some() {
            "sectors fixed window"
        } else {
            "sectors adaptive window"
        };
        rows.push(row(series, window, &m, "exact run"));
    }
    Ok(rows)
}

/// `window_seconds.png/.svg`: wall seconds against window length, the adaptive run at its
/// mean committed window, the sequential run as a level line. The error is not plotted: it
/// is zero wherever the traces agree, and the title says whether they all do.
fn window_plot(rows: &[Row], out: &Path) -> Result<Vec<PathBuf>, String> {
    let mean_window = |r: &Row| {
        r.extra
            .iter()
            .find(|(c, _)| *c == "mean_window")
            .map_or(f64::NAN, |e| e.1)
    };
    let fixed: Vec<(f64, f64)> = rows
        .iter()
        .filter(|r| r.series == "sectors fixed window")
        .map(|r| (r.knob_value, r.wall_seconds))
        .collect();
    let adaptive: Vec<(f64, f64)> = rows
        .iter()
        .filter(|r| r.series == "sectors adaptive window")
        .map(|r| (mean_window(r), r.wall_seconds))
        .filter(|p| p.0 > 0.0 && p.0.is_finite())
        .collect();
    let xs = fixed.iter().chain(&adaptive).map(|p| p.0);
    let (lo, hi) = xs.fold((f64::INFINITY, 0.0f64), |(a, b), x| (a.min(x), b.max(x)));
    if fixed.is_empty() {
        return Ok(Vec::new());
    }
    let mut series = vec![XySeries {
        name: "sector engine, fixed window".into(),
        points: fixed,
        y_intervals: None,
    }];
    if !adaptive.is_empty() {
        series.push(XySeries {
            name: "sector engine, adaptive (at its mean window)".into(),
            points: adaptive,
            y_intervals: None,
        });
    }
    if let Some(s) = rows.iter().find(|r| r.series == "sequential") {
        series.push(XySeries {
            name: "sequential".into(),
            points: vec![(lo, s.wall_seconds), (hi, s.wall_seconds)],
            y_intervals: None,
        });
    }
    let wrong = rows.iter().filter(|r| r.abs_error() != 0.0).count();
    let verdict = if wrong == 0 {
        "trace error 0 at every length".to_string()
    } else {
        format!("{wrong} traces DIFFER")
    };
    xy_plot(
        &out.join("window_seconds"),
        &format!("window: wall seconds by window length, {verdict}"),
        "window length (simulated time)",
        "wall seconds",
        &series,
        hi >= 10.0 * lo,
        false,
    )
    .map_err(|e| e.to_string())
}
