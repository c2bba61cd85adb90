//! One run of a scene from Python, as `tps-devs run` makes it, and the wait for it.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc;
use std::sync::Arc;
use std::time::Duration;

use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyDict};

use tps_devs::app::{self, RunArgs};
use tps_devs::devs::{Atomic, Time};
use tps_devs::output::{self, read_xyz};
use tps_devs::pnt::observe::{run_pnt, run_pnt_model};
use tps_devs::tps::msg::Msg;
use tps_devs::tps::run::RunStats;

use crate::model::{Fault, PyModel};
use crate::{error, ModelError, Parsed};

/// Stack of the run's thread: the binary's main thread has 8 MiB; the run gets room to
/// spare for the deep scenes too.
const RUN_STACK: usize = 64 << 20;

/// How often the waiting thread looks at Python's signals.
const SIGNAL_POLL: Duration = Duration::from_millis(50);

/// Runs `f` on a thread of its own with the GIL released, and waits for it. While it
/// runs, the calling thread looks at Python's signals every [`SIGNAL_POLL`]: a signal
/// handler's exception (`KeyboardInterrupt` on Ctrl-C) sets `stop`, which ends the run at
/// its next event with whole outputs, as the binary's Ctrl-C does, and is returned beside
/// `f`'s result once the run has ended. Signals are seen on Python's main thread only.
pub fn wait_for<T: Send>(
    py: Python<'_>,
    stop: Option<&AtomicBool>,
    f: impl FnOnce() -> T + Send,
) -> PyResult<(T, Option<PyErr>)> {
    let (tx, rx) = mpsc::channel::<()>();
    std::thread::scope(|s| {
        let handle = std::thread::Builder::new()
            .name("tps-devs run".into())
            .stack_size(RUN_STACK)
            .spawn_scoped(s, move || {
                let r = f();
                let _ = tx.send(());
                r
            })
            .map_err(|e| error(format!("cannot start the run's thread: {e}")))?;
        let mut signalled = None;
        let mut rx = rx;
        loop {
            // A Receiver is not Sync: it goes into the GIL-free closure and comes back.
            let (done, back) = py.detach(move || (rx.recv_timeout(SIGNAL_POLL), rx));
            rx = back;
            if !matches!(done, Err(mpsc::RecvTimeoutError::Timeout)) {
                break;
            }
            if signalled.is_none() {
                if let Err(e) = py.check_signals() {
                    // A run that cannot stop part-way (a sweep point) is let finish.
                    if let Some(stop) = stop {
                        stop.store(true, Ordering::SeqCst);
                    }
                    signalled = Some(e);
                }
            }
        }
        let r = py
            .detach(|| handle.join())
            .map_err(|_| error("the run panicked (a bug: please report it)"))?;
        Ok((r, signalled))
    })
}

/// What a run gives back to Python.
struct Outcome {
    stats: RunStats,
    /// `series.csv`'s rows (nerve-terminal runs).
    series: Option<Vec<[f64; 9]>>,
    /// `events.csv`'s rows: time, kind, particle (nerve-terminal runs).
    events: Option<Vec<(f64, String, String)>>,
    files: Vec<PathBuf>,
}

/// Runs the scene `text` (named `file` in errors) as `tps-devs run` does with the same
/// options, writing its outputs into `out` if given; `action` and `kinase`, Python models,
/// take the place of a nerve terminal's models of those names. Returns a dict: `stats` (JSON text),
/// `series` and `events` (rows, nerve-terminal runs), `frames` (with `frames_every`),
/// `files`, and `signal`, the exception of a signal that stopped the run, if one did.
/// `parsed`, the scene `text` as `check_scene` parsed it, saves parsing it again.
#[pyfunction]
#[pyo3(signature = (text, file, *, until=None, events=None, engine="sequential".to_owned(),
                    threads=None, seed=None, out=None, frames_every=None, progress=false,
                    action=None, kinase=None, parsed=None))]
#[allow(clippy::too_many_arguments)]
pub fn run<'py>(
    py: Python<'py>,
    text: String,
    file: String,
    until: Option<f64>,
    events: Option<u64>,
    engine: String,
    threads: Option<usize>,
    seed: Option<u64>,
    out: Option<PathBuf>,
    frames_every: Option<f64>,
    progress: bool,
    action: Option<Bound<'py, PyAny>>,
    kinase: Option<Bound<'py, PyAny>>,
    parsed: Option<Bound<'py, Parsed>>,
) -> PyResult<Bound<'py, PyDict>> {
    if threads == Some(0) {
        return Err(error("threads: must be at least 1"));
    }
    if frames_every.is_some() && out.is_none() {
        return Err(error(
            "frames_every: the frames are read from the run's output folder; give out",
        ));
    }
    let stop = Arc::new(AtomicBool::new(false));
    let fault = Fault::new(stop.clone());
    let mut models = Vec::new();
    for (name, obj) in [("action", action), ("kinase", kinase)] {
        models.push(match obj {
            Some(o) => Some(PyModel::new(name, &o, fault.clone())?),
            None => None,
        });
    }
    let kinase = models.pop().flatten();
    let action = models.pop().flatten();
    let args = RunArgs {
        engine,
        threads,
        until,
        events,
        seed,
        out: out.clone().unwrap_or_default(),
        quiet: !progress,
        xyz_every: frames_every,
        stop: Some(stop.clone()),
        ..RunArgs::default()
    };
    let parsed = parsed.map(|p| p.get().scene.clone());
    let (result, signal) = wait_for(py, Some(&stop), || {
        run_scene(&text, &file, parsed, &args, out.as_deref(), action, kinase)
            .map_err(|e| e.to_string())
    })?;
    if let Some(f) = fault.take() {
        let err = ModelError::new_err(format!(
            "model '{}' raised in {} at t = {}: {}",
            f.model, f.method, f.t, f.error
        ));
        err.set_cause(py, Some(f.error));
        return Err(err);
    }
    let o = result.map_err(error)?;
    let d = PyDict::new(py);
    d.set_item("stats", serde_json::to_string(&o.stats).map_err(error)?)?;
    d.set_item(
        "series",
        o.series
            .map(|s| s.into_iter().map(Vec::from).collect::<Vec<_>>()),
    )?;
    d.set_item("events", o.events)?;
    d.set_item(
        "files",
        o.files
            .iter()
            .map(|p| p.display().to_string())
            .collect::<Vec<_>>(),
    )?;
    let frames = match (frames_every, &out) {
        (Some(_), Some(dir)) => Some(frames(py, dir)?),
        _ => None,
    };
    d.set_item("frames", frames)?;
    d.set_item("signal", signal.map(|e| e.into_value(py)))?;
    Ok(d)
}

/// The run itself, on the run's thread.
fn run_scene(
    text: &str,
    file: &str,
    parsed: Option<tps_devs::scene::Scene>,
    args: &RunArgs,
    out: Option<&Path>,
    action: Option<PyModel>,
    kinase: Option<PyModel>,
) -> app::AppResult<Outcome> {
    let scene = match (parsed, args.seed) {
        // What `with_seed` gives without a seed: the text parsed.
        (Some(scene), None) => scene,
        _ => app::with_seed(text, file, args.seed)?,
    };
    if scene.spec.pnt.is_none() {
        if action.is_some() || kinase.is_some() {
            return Err(format!(
                "{file}: models: a Python model takes the place of one of a nerve terminal's \
                 models, and this scene has no [pnt] table"
            )
            .into());
        }
        return run_tps(scene, text, args, out);
    }
    let (pnt, mut options) = app::pnt_run(scene, text, args)?;
    // No checkpoints from Python; outputs only where asked for.
    options.checkpoints = None;
    options.out = out.map(Path::to_path_buf);
    let res = if action.is_none() && kinase.is_none() {
        run_pnt(&pnt, &options)?
    } else {
        if options.sectors.is_some() {
            return Err(format!(
                "{file}: models: a Python model runs on the sequential engine; the \
                 parallel one rebuilds the models above the particles itself"
            )
            .into());
        }
        let boxed = |m: Option<PyModel>| m.map(|m| Box::new(m) as Box<dyn Atomic<Msg>>);
        let model = pnt.build_replacing(boxed(action), boxed(kinase))?;
        run_pnt_model(&pnt, model, &options)?
    };
    let mut events: Vec<(f64, String, String)> = res
        .action_potentials
        .iter()
        .map(|&t| (t, "action_potential".to_owned(), String::new()))
        .chain(res.log)
        .collect();
    // As events.csv orders them.
    events.sort_by(|a, b| a.0.total_cmp(&b.0));
    Ok(Outcome {
        stats: res.stats,
        series: Some(res.samples.iter().map(|s| s.row()).collect()),
        events: Some(events),
        files: res.files,
    })
}

/// A TPS run, as `tps-devs run` drives it, with its stats written into `out` if given.
fn run_tps(
    scene: tps_devs::scene::Scene,
    text: &str,
    args: &RunArgs,
    out: Option<&Path>,
) -> app::AppResult<Outcome> {
    let mut job = app::tps_job(&scene, text, args)?;
    job.run.set_stop(args.stop.clone());
    let bar = (!args.quiet).then(indicatif_spinner);
    job.drive(|t: Time, events: u64| {
        if let Some(b) = &bar {
            b.set_message(format!("t = {:.4}, {events} physics events", t.as_f64()));
            b.tick();
        }
    })?;
    if let Some(b) = bar {
        b.finish_and_clear();
    }
    let stats = job.run.stats(app::tps_provenance(&scene, &job.plan));
    let mut files = Vec::new();
    if let Some(dir) = out {
        std::fs::create_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
        let p = dir.join("stats.json");
        let text = serde_json::to_string_pretty(&stats)? + "\n";
        output::write_atomic_bytes(&p, text.as_bytes())?;
        files.push(p);
    }
    Ok(Outcome {
        stats,
        series: None,
        events: None,
        files,
    })
}

fn indicatif_spinner() -> indicatif::ProgressBar {
    indicatif::ProgressBar::new_spinner()
}

/// The run's trajectory, read back from `dir`: times, positions as little-endian f64
/// bytes (frame, particle, axis), species names and presence bytes (frame, particle).
fn frames<'py>(py: Python<'py>, dir: &Path) -> PyResult<Bound<'py, PyDict>> {
    let frames = read_xyz(&dir.join("trajectory.xyz")).map_err(error)?;
    let n = frames.first().map_or(0, |f| f.atoms.len());
    let mut pos = Vec::with_capacity(frames.len() * n * 24);
    let mut present = Vec::with_capacity(frames.len() * n);
    for f in &frames {
        for (_, x, _, p) in &f.atoms {
            for c in x {
                pos.extend_from_slice(&c.to_le_bytes());
            }
            present.push(u8::from(*p));
        }
    }
    let d = PyDict::new(py);
    d.set_item(
        "times",
        frames
            .iter()
            .map(|f| f.time.unwrap_or(f64::NAN))
            .collect::<Vec<_>>(),
    )?;
    d.set_item("particles", n)?;
    d.set_item("positions", PyBytes::new(py, &pos))?;
    d.set_item("present", PyBytes::new(py, &present))?;
    d.set_item(
        "species",
        frames
            .first()
            .map(|f| f.atoms.iter().map(|a| a.0.clone()).collect::<Vec<_>>())
            .unwrap_or_default(),
    )?;
    Ok(d)
}
