//! Work-precision reports (`tps-devs accuracy SUITE`): for each knob that trades accuracy
//! for run time, the error of an observable against a reference (theory where it exists,
//! else the exact or most converged run) next to the events and seconds the run took.
//! Each suite writes `accuracy.csv` and log–log plots of error against run time.
//!
//! Suites: `restitution` (loading's restitution time), `overdamped` (RI rate towards the
//! Brownian limit at fixed D0), `brownian` (a time-stepped Brownian-dynamics baseline beside
//! TPS), `window` (the sector engine's window length; it needs that engine).

pub mod bd;
pub mod diffusion;
pub mod restitution;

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
}

impl Suite {
    pub const NAMES: [&'static str; 4] = ["restitution", "overdamped", "brownian", "window"];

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
}

impl Row {
    pub fn abs_error(&self) -> f64 {
        (self.value - self.reference).abs()
    }
    pub fn rel_error(&self) -> f64 {
        self.abs_error() / self.reference.abs()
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
    /// The CSV text (names here never hold commas or quotes).
    pub fn csv(&self) -> String {
        let mut s = COLUMNS.join(",") + "\n";
        for r in &self.rows {
            let _ = writeln!(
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
        }
        s
    }

    /// Writes `accuracy.csv` and, per observable, `<suite>_<observable>_seconds.png/.svg`
    /// (and `_events` for the restitution suite): relative error against run time, log–log,
    /// one series per method and system. Rows that are their own reference (error 0) are
    /// left out of the plots.
    pub fn write(&self, out: &Path) -> Result<Vec<PathBuf>, String> {
        std::fs::create_dir_all(out).map_err(|e| format!("{}: {e}", out.display()))?;
        let csv = out.join("accuracy.csv");
        write_atomic_bytes(&csv, self.csv().as_bytes()).map_err(|e| e.to_string())?;
        let mut files = vec![csv];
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
                    let y = r.rel_error();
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
                // plotting helper, so such a narrow run-time range is drawn linear.
                let xs = series.iter().flat_map(|s| s.points.iter().map(|p| p.0));
                let (lo, hi) = xs.fold((f64::INFINITY, 0.0f64), |(a, b), x| (a.min(x), b.max(x)));
                let log_x = hi >= 10.0 * lo;
                let stem = out.join(format!("{}_{}_{axis}", self.suite.name(), slug(obs)));
                let title = format!("{}: error of {obs} against {label}", self.suite.name());
                files.extend(
                    xy_plot(
                        &stem,
                        &title,
                        label,
                        &format!("relative error of {obs}"),
                        &series,
                        log_x,
                        true,
                    )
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
        Suite::Window => {
            return Err("accuracy suite 'window' needs the sector engine (issue 5)".into())
        }
    };
    Ok(Report { suite, rows })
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
    let times: &[f64] = if o.quick {
        &[0.01, 0.1]
    } else {
        &[0.001, 0.003, 0.01, 0.03, 0.1]
    };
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
            });
        }
    }
    Ok(rows)
}

/// The systems, RI rates and BD steps of the diffusion suites.
pub struct DiffusionPlan {
    pub setups: Vec<DiffusionSetup>,
    pub rates: Vec<f64>,
    pub steps: Vec<f64>,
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
    }
}

fn diffusion_suite(o: &AccuracyOptions, with_bd: bool) -> Result<Vec<Row>, String> {
    let plan = diffusion_plan(o.quick);
    let suite = if with_bd { "brownian" } else { "overdamped" };
    let mut rows = Vec::new();
    for setup in &plan.setups {
        let phi = setup.phi;
        let mut tps: Vec<(f64, Measured)> = Vec::new();
        for &lambda in &plan.rates {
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
