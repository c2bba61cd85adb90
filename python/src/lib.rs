//! `tps_devs._native`: the library's runs, scenes and sweep points for the Python package
//! `tps_devs`, which wraps them in its classes (`Scene`, `Result`, `Atomic`, `sweep`).
//!
//! Every function here goes through the library's own paths (`app`, `pnt`, `scene`), so
//! that a run from Python is the run the binary makes: same checks, same errors, same
//! trace. A run goes on a thread of its own with the GIL released; the calling thread
//! waits for it, looking at Python's signals between waits, so that Ctrl-C stops the run
//! as it stops the binary's (see [`run::wait_for`]).

mod model;
mod run;

use pyo3::create_exception;
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

use tps_devs::pnt::sweep::{point_scene, point_text, run_point, sweep_points};
use tps_devs::pnt::sweep::{RunSummary, SUMMARY_COLUMNS};
use tps_devs::pnt::sweep::{SweepResult, SweepRun, SweepSpec};
use tps_devs::pnt::{Pnt, DEFAULT_SCENE};
use tps_devs::scene::gas::{gas_scene, GasOptions};
use tps_devs::scene::spec::Lattice;
use tps_devs::scene::{parse_scene, Scene};

/// The same heap as the binary's (its allocator asks for huge pages on the particle
/// arrays), so that a run from Python is as fast as one from the command line.
#[global_allocator]
static ALLOCATOR: huge_pages::HugePageAlloc = huge_pages::HugePageAlloc;

create_exception!(
    tps_devs,
    Error,
    pyo3::exceptions::PyValueError,
    "A scene, a key or a run's options the engine refuses; the message is the command line's."
);
create_exception!(
    tps_devs,
    ModelError,
    Error,
    "A Python model raised inside a run; the run stopped, and its cause is the model's exception."
);

/// An error of the library as the Python exception `tps_devs.Error`.
pub(crate) fn error(e: impl std::fmt::Display) -> PyErr {
    Error::new_err(e.to_string())
}

/// A scene parsed and checked, kept so that a run does not parse it again (a large
/// generated scene takes longer to place than to run).
#[pyclass(frozen, module = "tps_devs")]
pub struct Parsed {
    pub(crate) scene: Scene,
    /// "pnt" (a scene with a `[pnt]` table) or "tps".
    #[pyo3(get)]
    kind: &'static str,
}

/// The scene `text` (named `file` in errors), checked as `run` checks it.
#[pyfunction]
fn check_scene(py: Python<'_>, text: &str, file: &str) -> PyResult<Parsed> {
    py.detach(|| parsed(text, file)).map_err(error)
}

fn parsed(text: &str, name: &str) -> Result<Parsed, String> {
    let scene = parse_scene(text, name).map_err(|e| e.to_string())?;
    if scene.spec.pnt.is_none() {
        return Ok(Parsed { scene, kind: "tps" });
    }
    // The nerve terminal's own checks; the run builds it again from the scene.
    Pnt::from_scene(scene.clone()).map_err(|e| e.to_string())?;
    Ok(Parsed { scene, kind: "pnt" })
}

/// The scene `text` with the dotted `key` set to `value` (written as on the command
/// line), checked as `sweep --param KEY --values VALUE` checks its first point, with the
/// same errors: the edited text, and the scene parsed (under its own name, not the
/// point's).
#[pyfunction]
fn set_key(
    py: Python<'_>,
    text: &str,
    file: &str,
    key: &str,
    value: &str,
) -> PyResult<(String, Parsed)> {
    py.detach(|| -> Result<(String, Parsed), String> {
        let doc: toml::Value = toml::from_str(text).map_err(|e| format!("{file}: {e}"))?;
        let (edited, name, _) = point_text(&doc, file, key, value, 0)?;
        let mut p = parsed(&edited, &name)?;
        p.scene.file = file.to_owned();
        Ok((edited, p))
    })
    .map_err(error)
}

/// The default nerve-terminal scene (`tps-devs scene pnt`).
#[pyfunction]
fn default_pnt() -> &'static str {
    DEFAULT_SCENE
}

/// A periodic hard-sphere gas scene (`tps-devs scene gas`).
#[pyfunction]
#[pyo3(signature = (n, eta, seed=1, lattice="random", kt=1.0, ri_rate=None, ri_alpha=0.0))]
fn gas(
    n: usize,
    eta: f64,
    seed: u64,
    lattice: &str,
    kt: f64,
    ri_rate: Option<f64>,
    ri_alpha: f64,
) -> PyResult<String> {
    let lattice = match lattice {
        "random" => Lattice::Random,
        "fcc" => Lattice::Fcc,
        o => return Err(error(format!("lattice must be random or fcc, got '{o}'"))),
    };
    gas_scene(&GasOptions {
        n,
        eta,
        seed,
        lattice,
        kt,
        ri_rate,
        ri_alpha,
    })
    .map_err(error)
}

/// Checks every point of a sweep as `tps-devs sweep` does before it runs any, with its
/// errors; returns the values as numbers.
#[pyfunction]
fn sweep_values(
    py: Python<'_>,
    text: String,
    file: String,
    key: String,
    values: Vec<String>,
    seeds: u64,
) -> PyResult<Vec<f64>> {
    let spec = SweepSpec {
        text,
        file,
        key,
        values,
        seeds,
        until: None,
        threads: None,
    };
    py.detach(|| sweep_points(&spec).map(|(values, _)| values))
        .map_err(error)
}

/// One point of a sweep: the scene with `key = value`, seed = its seed plus `offset`, run
/// to `until` as the command line's `sweep` runs it. Returns (value, seed, summary values
/// in the order of `SUMMARY_COLUMNS`, trace hash).
#[pyfunction]
#[pyo3(signature = (text, file, key, value, offset, until=None))]
fn sweep_point(
    py: Python<'_>,
    text: &str,
    file: &str,
    key: &str,
    value: &str,
    offset: u64,
    until: Option<f64>,
) -> PyResult<(f64, u64, Vec<f64>, String)> {
    let x: f64 = value
        .trim()
        .parse()
        .map_err(|_| error(format!("--values: '{value}' is not a number")))?;
    let doc: toml::Value = toml::from_str(text).map_err(|e| error(format!("{file}: {e}")))?;
    let (pnt, seed) = point_scene(&doc, file, key, value.trim(), offset).map_err(error)?;
    let (r, signal) = run::wait_for(py, None, move || run_point(&pnt, x, seed, until))?;
    // Ctrl-C during a point lets it finish, then stops the sweep.
    if let Some(e) = signal {
        return Err(e);
    }
    let r = r.map_err(error)?;
    Ok((r.value, r.seed, r.summary.values().to_vec(), r.trace_hash))
}

/// The table of `sweep.csv` from a sweep's runs, each (value, seed, summary values,
/// trace hash) as `sweep_point` returns them: (columns, rows).
#[pyfunction]
fn sweep_table(
    key: String,
    values: Vec<f64>,
    runs: Vec<(f64, u64, Vec<f64>, String)>,
) -> PyResult<(Vec<String>, Vec<Vec<f64>>)> {
    let mut out = Vec::with_capacity(runs.len());
    for (value, seed, v, trace_hash) in runs {
        let n = SUMMARY_COLUMNS.len();
        let summary = RunSummary::from_values(&v)
            .ok_or_else(|| PyValueError::new_err(format!("a run's summary has {n} values")))?;
        out.push(SweepRun {
            value,
            seed,
            summary,
            trace_hash,
        });
    }
    let t = SweepResult {
        key,
        values,
        runs: out,
        warnings: Vec::new(),
        x_label: String::new(),
    }
    .table();
    Ok((t.columns, t.rows))
}

#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(check_scene, m)?)?;
    m.add_function(wrap_pyfunction!(set_key, m)?)?;
    m.add_function(wrap_pyfunction!(default_pnt, m)?)?;
    m.add_function(wrap_pyfunction!(gas, m)?)?;
    m.add_function(wrap_pyfunction!(run::run, m)?)?;
    m.add_function(wrap_pyfunction!(sweep_values, m)?)?;
    m.add_function(wrap_pyfunction!(sweep_point, m)?)?;
    m.add_function(wrap_pyfunction!(sweep_table, m)?)?;
    m.add_class::<model::Message>()?;
    m.add_class::<Parsed>()?;
    m.add("Error", m.py().get_type::<Error>())?;
    m.add("ModelError", m.py().get_type::<ModelError>())?;
    m.add("SUMMARY_COLUMNS", SUMMARY_COLUMNS.to_vec())?;
    m.add(
        "SERIES_COLUMNS",
        tps_devs::pnt::observe::SERIES_COLUMNS.to_vec(),
    )?;
    Ok(())
}
