//! What the command-line program does, as library functions: run a scene (TPS or PNT),
//! write a gas scene, benchmark. `main.rs` only parses arguments and calls these.

use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;
use std::sync::Arc;

use serde_json::json;

use crate::checkpoint::RunCheckpoint;
use crate::devs::{Engine, Time};
use crate::output;
use crate::pnt::observe::{resume_pnt, run_pnt, PntResult, PntRunOptions};
use crate::pnt::resume::{PntCheckpoint, PntPlan};
use crate::pnt::{Pnt, DEFAULT_SCENE};
use crate::scene::gas::{gas_scene, GasOptions};
use crate::scene::{load_scene, parse_scene, Scene};
use crate::tps::resume::{Goal, RunPlan, TpsCheckpoint, TpsJob};
use crate::tps::run::{Provenance, RunStats, TpsRun};
use crate::tps::sector::{AnyTpsRun, SectorOptions, SectorRun};

pub type AppResult<T> = Result<T, Box<dyn std::error::Error>>;

/// A command line that asks for something impossible (a flag's value, a combination of
/// flags): the program exits with status 2 for it, as for what the argument parser refuses.
#[derive(Debug)]
pub struct UsageError(pub String);

impl std::fmt::Display for UsageError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for UsageError {}

/// A [`UsageError`], boxed as every function here returns it.
pub fn usage(msg: impl Into<String>) -> Box<dyn std::error::Error> {
    Box::new(UsageError(msg.into()))
}

/// The exit status of a failed command: 2 for a wrong command line, 1 for anything else.
pub fn exit_status(e: &(dyn std::error::Error + 'static)) -> u8 {
    if e.is::<UsageError>() {
        2
    } else {
        1
    }
}

/// Whether `e` is the error of writing to a stdout whose reader has gone (`| head`).
pub fn is_broken_pipe(e: &(dyn std::error::Error + 'static)) -> bool {
    e.downcast_ref::<std::io::Error>()
        .is_some_and(|io| io.kind() == std::io::ErrorKind::BrokenPipe)
}

/// Writes `text` to stdout. Unlike `print!`, a closed pipe is an error to return (which
/// [`is_broken_pipe`] recognises), not a panic.
pub fn emit(text: &str) -> AppResult<()> {
    use std::io::Write;
    let mut out = std::io::stdout().lock();
    out.write_all(text.as_bytes())?;
    out.flush()?;
    Ok(())
}

/// A goal in simulated time given as `--until`, checked: finite and not negative.
pub fn until_arg(t: f64) -> AppResult<f64> {
    match Time::new(t) {
        Ok(x) if x.as_f64().is_finite() => Ok(x.as_f64()),
        Ok(_) => Err(usage(format!("--until: must be a finite time, got {t}"))),
        Err(e) => Err(usage(format!("--until: {e}, got {t}"))),
    }
}

/// How a run was asked to go.
#[derive(Clone, Debug)]
pub struct RunArgs {
    pub engine: String,
    pub threads: Option<usize>,
    pub until: Option<f64>,
    pub events: Option<u64>,
    pub warmup: u64,
    pub seed: Option<u64>,
    pub out: PathBuf,
    pub stats: Option<PathBuf>,
    pub trace: Option<PathBuf>,
    pub quiet: bool,
    /// PNT scenes: write `trajectory.xyz` with a frame every this much simulated time.
    pub xyz_every: Option<f64>,
    /// Stops the run at the next event once set (the flag of [`crate::interrupt::install`]).
    pub stop: Option<Arc<AtomicBool>>,
    /// TPS scenes: write a checkpoint at every multiple of this much simulated time.
    pub checkpoint_every: Option<f64>,
    /// Folder of the checkpoints [default: `OUT/checkpoints`].
    pub checkpoint: Option<PathBuf>,
    /// Run even if the outputs are estimated to exceed the disk budget.
    pub force: bool,
}

/// How a run ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RunEnd {
    /// It ran to its end.
    Completed,
    /// A stop was asked for; the outputs are whole and cover what ran.
    Interrupted,
}

impl Default for RunArgs {
    fn default() -> Self {
        RunArgs {
            engine: "sequential".into(),
            threads: None,
            until: None,
            events: None,
            warmup: 0,
            seed: None,
            out: PathBuf::from("out"),
            stats: None,
            trace: None,
            quiet: false,
            xyz_every: None,
            stop: None,
            checkpoint_every: None,
            checkpoint: None,
            force: false,
        }
    }
}

/// The engine a name asks for.
pub fn engine(name: &str, threads: Option<usize>) -> AppResult<Engine> {
    match name {
        "sequential" => Ok(Engine::Sequential),
        // The kernel's simultaneous-event engine (callers that run TPS or PNT scenes take
        // the sector engine for `parallel` instead).
        "parallel" => Ok(match (Engine::parallel_default(), threads) {
            (Engine::Parallel { threshold, .. }, Some(threads)) => {
                Engine::Parallel { threads, threshold }
            }
            (e, _) => e,
        }),
        other => Err(usage(format!(
            "unknown engine '{other}': use sequential or parallel"
        ))),
    }
}

/// The scene `text` (named `file` in errors), with its seed replaced by `seed` if given.
pub fn with_seed(text: &str, file: &str, seed: Option<u64>) -> AppResult<Scene> {
    Ok(crate::scene::spec::parse_scene_with_seed(text, file, seed)?)
}

/// Runs the embedded default nerve terminal into `out/`.
pub fn run_default(args: &RunArgs) -> AppResult<RunEnd> {
    let scene = with_seed(DEFAULT_SCENE, "<default PNT scene>", args.seed)?;
    run_loaded(scene, DEFAULT_SCENE, args)
}

/// Runs a scene file.
pub fn run_file(path: &Path, args: &RunArgs) -> AppResult<RunEnd> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| format!("{}: cannot read: {e}", path.display()))?;
    if crate::scene::is_celldevs(&text) {
        return run_celldevs(&text, &path.display().to_string(), args);
    }
    let scene = with_seed(&text, &path.display().to_string(), args.seed)?;
    run_loaded(scene, &text, args)
}

/// Runs a Cell-DEVS scene: `series.csv`, snapshots and `stats.json` into `out`.
fn run_celldevs(text: &str, file: &str, args: &RunArgs) -> AppResult<RunEnd> {
    use crate::celldevs::scene as cd;
    let refuse = |flag: &str| {
        Err(format!("{file}: {flag}: a Cell-DEVS run goes to a time (--until or the scene's celldevs.until) and writes series.csv, snapshots and stats.json").into())
    };
    if args.events.is_some() {
        return refuse("--events");
    }
    if args.warmup > 0 {
        return refuse("--warmup");
    }
    if args.xyz_every.is_some() {
        return refuse("--xyz-every");
    }
    if args.checkpoint_every.is_some() || args.checkpoint.is_some() {
        return refuse("--checkpoint-every");
    }
    if args.trace.is_some() {
        return refuse("--trace");
    }
    let engine = engine(
        if args.engine == "auto" {
            "sequential"
        } else {
            &args.engine
        },
        args.threads,
    )?;
    let scene = cd::parse(text, file)?;
    let model = cd::build(&scene, file, args.seed)?;
    let res = cd::run(
        &model,
        &cd::RunOptions {
            engine,
            until: args.until,
            out: Some(args.out.clone()),
            stats: args.stats.clone(),
            quiet: args.quiet,
            stop: args.stop.clone(),
        },
    )?;
    if !args.quiet {
        eprintln!("{}", serde_json::to_string_pretty(&res.stats)?);
        eprintln!("wrote {}", args.out.display());
    }
    Ok(if res.interrupted {
        RunEnd::Interrupted
    } else {
        RunEnd::Completed
    })
}

/// `bench celldevs`: the Cell-DEVS nerve-terminal rule on a `size` x `size` grid.
pub fn bench_celldevs(
    size: i32,
    engine: &str,
    threads: Option<usize>,
    until: u64,
    repeat: usize,
) -> AppResult<String> {
    let threads = threads.unwrap_or_else(devs_sync::default_threads);
    Ok(crate::celldevs::study::bench(
        size, engine, threads, until, repeat,
    )?)
}

fn run_loaded(scene: Scene, text: &str, args: &RunArgs) -> AppResult<RunEnd> {
    if scene.spec.pnt.is_some() {
        let (pnt, options) = pnt_run(scene, text, args)?;
        let plan = options.checkpoints.as_ref();
        check_destinations(
            Some(&args.out),
            plan.and_then(|p| p.every.map(|_| p.checkpoint_dir.as_path())),
            args.stats.as_deref(),
            args.trace.as_deref(),
        )?;
        bound_outputs(
            &Growth {
                particles: pnt.scene.system.n(),
                span: Some(options.until.unwrap_or(pnt.spec.until)),
                xyz_every: options.xyz_every.or(pnt.spec.trajectory_interval),
                checkpoint_every: plan.and_then(|p| p.every),
                out: &args.out,
            },
            args.force,
        )?;
        let res = run_pnt(&pnt, &options)?;
        return finish_pnt(res, args.stats.as_deref(), args.quiet);
    }
    let job = tps_job(&scene, text, args)?;
    check_job(&job, &scene, args.force)?;
    drive_job(job, &scene, args.stop.clone(), args.quiet)
}

/// The nerve terminal of `scene` (a scene with a `[pnt]` table, whose file holds `text`)
/// and the options of its run as `args` ask for it, checked: what `run` does before it
/// starts a PNT run.
pub fn pnt_run(scene: Scene, text: &str, args: &RunArgs) -> AppResult<(Pnt, PntRunOptions)> {
    // `parallel` is the sector engine (upper models sequential, TPS in windows);
    // `auto` runs the kernel's sequential engine.
    let engine_name = if args.engine == "auto" {
        "sequential"
    } else {
        &args.engine
    };
    let (eng, sectors) = pnt_engine(engine_name, args.threads)?;
    let every = checkpoint_period(args.checkpoint_every, args.checkpoint.as_deref())?;
    if args.events.is_some() {
        return Err(usage(format!(
            "{}: --events: a nerve-terminal run goes to a time (--until or the scene's pnt.until)",
            scene.file
        )));
    }
    if args.warmup > 0 {
        return Err(usage(format!(
            "{}: --warmup: a nerve-terminal run starts at t = 0 on its action-potential schedule and has no warm-up (its series start there)",
            scene.file
        )));
    }
    let until = args.until.map(until_arg).transpose()?;
    let seed = args.seed;
    scene.require_particles()?;
    let pnt = Pnt::from_scene(scene)?;
    warn_late_snapshots(&pnt, until.unwrap_or(pnt.spec.until));
    let plan = PntPlan {
        scene_text: text.to_owned(),
        scene_file: pnt.scene.file.clone(),
        seed,
        engine: engine_name.to_owned(),
        threads: args.threads,
        until: until.unwrap_or(pnt.spec.until),
        xyz_every: args.xyz_every,
        every,
        next: 1,
        checkpoint_dir: checkpoint_dir(args.checkpoint.as_deref(), &args.out),
        out: Some(args.out.clone()),
        stats: args.stats.clone(),
        trace: args.trace.clone(),
    };
    let options = PntRunOptions {
        engine: eng,
        engine_name: engine_name.to_owned(),
        out: Some(args.out.clone()),
        until,
        progress: !args.quiet,
        xyz_every: args.xyz_every,
        stop: args.stop.clone(),
        checkpoints: Some(plan),
        sectors,
        trace: args.trace.clone(),
    };
    Ok((pnt, options))
}

/// Checks, before a run starts, that `dir` (created if missing) takes a new file: a run
/// that could not write its outputs would lose them at its end. `what` names the option.
pub fn check_writable(dir: &Path, what: &str) -> AppResult<()> {
    let fail = |e: std::io::Error| {
        format!(
            "{what} {}: cannot write there ({e}); give a folder you can write to",
            dir.display()
        )
    };
    std::fs::create_dir_all(dir).map_err(fail)?;
    let probe = dir.join(format!(".tps-devs-probe-{}", std::process::id()));
    std::fs::OpenOptions::new()
        .write(true)
        .create(true)
        .truncate(true)
        .open(&probe)
        .map_err(fail)?;
    let _ = std::fs::remove_file(&probe);
    Ok(())
}

/// The folders a run writes into, checked with [`check_writable`]: the output folder, the
/// checkpoint folder (with a period) and the folders of the stats copy and the trace.
fn check_destinations(
    out: Option<&Path>,
    checkpoints: Option<&Path>,
    stats: Option<&Path>,
    trace: Option<&Path>,
) -> AppResult<()> {
    let parent = |p: &Path| match p.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => PathBuf::from("."),
    };
    if let Some(d) = out {
        check_writable(d, "--out")?;
    }
    if let Some(d) = checkpoints {
        check_writable(d, "--checkpoint")?;
    }
    if let Some(p) = stats {
        check_writable(&parent(p), "--stats")?;
    }
    if let Some(p) = trace {
        check_writable(&parent(p), "--trace")?;
    }
    Ok(())
}

/// Bytes a trajectory frame takes per particle (about 70 on the default terminal) and per
/// frame, rounded up.
const XYZ_BYTES: (f64, f64) = (90.0, 200.0);
/// Bytes a checkpoint takes per particle (84 for a gas, 110 for the default terminal) and
/// besides (30 kB for a gas), rounded up.
const CHECKPOINT_BYTES: (f64, f64) = (120.0, 40_000.0);

/// What a run will write that grows with its length, for [`bound_outputs`].
struct Growth<'a> {
    particles: usize,
    /// The simulated time the run covers from its start (or resume), where it is known.
    span: Option<f64>,
    xyz_every: Option<f64>,
    checkpoint_every: Option<f64>,
    out: &'a Path,
}

/// Refuses a run whose outputs are estimated to pass the disk limit (10 GiB or 90% of the
/// free disk, whichever is smaller; see `output::limits`), unless forced, naming the options
/// to change; and, unless forced, sets that limit for the writes themselves, which is how
/// runs of unknown length (`--events`) are held to it.
fn bound_outputs(g: &Growth, force: bool) -> AppResult<()> {
    use crate::output::limits::{disk_limit, set_limit, show_bytes};
    if force {
        return Ok(());
    }
    let limit = disk_limit(g.out);
    let mut options = Vec::new();
    let mut parts = Vec::new();
    let mut bytes = 0.0;
    let n = g.particles as f64;
    let span = g.span.unwrap_or(0.0);
    if let Some(dt) = g.xyz_every {
        let frames = (span / dt).floor() + 1.0;
        bytes += frames * (XYZ_BYTES.0 * n + XYZ_BYTES.1);
        parts.push(format!("{frames} trajectory frames"));
        options.push("--xyz-every");
    }
    if let Some(dt) = g.checkpoint_every {
        let files = (span / dt).floor();
        bytes += files * (CHECKPOINT_BYTES.0 * n + CHECKPOINT_BYTES.1);
        parts.push(format!("{files} checkpoints"));
        options.push("--checkpoint-every");
    }
    let hint = if options.is_empty() {
        "give --force to write more".to_owned()
    } else {
        format!("raise {} or give --force", options.join(" or "))
    };
    if g.span.is_some() && bytes > limit as f64 {
        return Err(usage(format!(
            "the outputs asked for would take about {} ({}), more than {} (10 GiB or 90% of \
             the free disk at {}, whichever is smaller): {hint}",
            show_bytes(bytes as u64),
            parts.join(" and "),
            show_bytes(limit),
            g.out.display()
        )));
    }
    set_limit(limit, hint);
    Ok(())
}

/// The engine a PNT run on `name` uses: the kernel's, or (for `parallel`) the sector
/// engine with the kernel's sequential engine for the whole-model instants.
fn pnt_engine(name: &str, threads: Option<usize>) -> AppResult<(Engine, Option<SectorOptions>)> {
    pnt_engine_with(
        name,
        &SectorOptions {
            threads,
            ..SectorOptions::default()
        },
    )
}

/// As [`pnt_engine`], with the sector engine's knobs as given (`sector.threads` included).
fn pnt_engine_with(
    name: &str,
    sector: &SectorOptions,
) -> AppResult<(Engine, Option<SectorOptions>)> {
    if name == "parallel" {
        return Ok((Engine::Sequential, Some(sector.clone())));
    }
    Ok((engine(name, sector.threads)?, None))
}

/// Writes a finished (or interrupted) PNT run's stats copy and prints its summary.
fn finish_pnt(res: PntResult, stats: Option<&Path>, quiet: bool) -> AppResult<RunEnd> {
    if let Some(p) = stats {
        output::write_atomic_bytes(
            p,
            (serde_json::to_string_pretty(&res.stats)? + "\n").as_bytes(),
        )?;
    }
    if !quiet {
        for f in &res.files {
            eprintln!("wrote {}", f.display());
        }
        if let Some(last) = res.samples.last() {
            eprintln!(
                "t = {}: {} vesicles remain, {} released, {} docked; {} physics events in {:.1} s",
                last.t,
                last.vesicles_remaining,
                last.released_total,
                last.docked,
                res.stats.events,
                res.stats.wall_seconds
            );
        }
        if res.stats.interrupted {
            if let Some(p) = res.checkpoints.last() {
                eprintln!(
                    "wrote {} (resume with `tps-devs resume` on it)",
                    p.display()
                );
            }
        }
    }
    emit(&format!("{}\n", serde_json::to_string(&res.stats)?))?;
    Ok(end_of(res.stats.interrupted, quiet))
}

/// A TPS run of `scene` (whose file holds `text`) as `args` ask for it, not yet started:
/// [`TpsJob::drive`] takes it to its end.
pub fn tps_job(scene: &Scene, text: &str, args: &RunArgs) -> AppResult<TpsJob> {
    if args.xyz_every.is_some() {
        return Err(usage(format!(
            "{}: --xyz-every: trajectories are written for nerve-terminal scenes (with a [pnt] table)",
            scene.file
        )));
    }
    scene.require_particles()?;
    let every = checkpoint_period(args.checkpoint_every, args.checkpoint.as_deref())?;
    let goal = match (args.until, args.events) {
        (Some(_), Some(_)) => return Err(usage("give --until or --events, not both")),
        (Some(t), None) => Goal::Until(until_arg(t)?),
        (None, Some(n)) => Goal::Events(n),
        (None, None) => Goal::Events(DEFAULT_EVENTS),
    };
    let (run, engine_label) = AnyTpsRun::new(
        &scene.system,
        &args.engine,
        &SectorOptions {
            threads: args.threads,
            ..SectorOptions::default()
        },
        args.trace.is_some(),
    )?;
    let plan = RunPlan {
        scene_text: text.to_owned(),
        scene_file: scene.file.clone(),
        seed: args.seed,
        engine: run.engine_kind().into(),
        engine_label,
        threads: run.threads(),
        warmup_target: run.physics_events() + args.warmup,
        goal,
        every,
        origin: run.now(),
        next: 1,
        checkpoint_dir: Some(checkpoint_dir(args.checkpoint.as_deref(), &args.out)),
        out: args.out.clone(),
        stats: args.stats.clone(),
        trace: args.trace.clone(),
    };
    Ok(TpsJob {
        run,
        plan,
        windowed: false,
        written: Vec::new(),
    })
}

/// What a TPS run without `--events` or `--until` runs: this many physics events after
/// warm-up.
pub const DEFAULT_EVENTS: u64 = 100_000;

/// The account of an `--engine auto` choice that `label` gives, where it differs from the
/// bare engine name.
fn engine_choice(engine: &str, label: &str) -> Option<String> {
    (label != engine).then(|| label.to_owned())
}

/// Snapshots the scene asks for after the run's end are not taken: says so on stderr.
fn warn_late_snapshots(pnt: &Pnt, until: f64) {
    let late: Vec<String> = pnt
        .spec
        .snapshots
        .iter()
        .filter(|&&t| t > until)
        .map(|t| t.to_string())
        .collect();
    if !late.is_empty() {
        eprintln!(
            "warning: {}: pnt.snapshots at t = {} lie after the run's end at t = {until} and \
             will not be taken",
            pnt.scene.file,
            late.join(", ")
        );
    }
}

/// The checkpoint period asked for, checked.
fn checkpoint_period(every: Option<f64>, dir: Option<&Path>) -> AppResult<Option<f64>> {
    match every {
        Some(t) if !(t > 0.0 && t.is_finite()) => Err(usage(format!(
            "--checkpoint-every: must be a positive time, got {t}"
        ))),
        None if dir.is_some() => Err(usage("--checkpoint: give --checkpoint-every too")),
        e => Ok(e),
    }
}

fn checkpoint_dir(dir: Option<&Path>, out: &Path) -> PathBuf {
    dir.map_or_else(|| out.join("checkpoints"), Path::to_path_buf)
}

/// Checks a TPS job's destinations and output size before it runs.
fn check_job(job: &TpsJob, scene: &Scene, force: bool) -> AppResult<()> {
    let plan = &job.plan;
    check_destinations(
        Some(&plan.out),
        plan.every.and(plan.checkpoint_dir.as_deref()),
        plan.stats.as_deref(),
        plan.trace.as_deref(),
    )?;
    // A run to a time covers that much after its warm-up, whose length is unknown; the
    // checkpoints of the warm-up and of runs to an event count are held to the limit as
    // they are written.
    let span = match plan.goal {
        Goal::Until(dt) => Some(dt),
        Goal::Events(_) => None,
    };
    bound_outputs(
        &Growth {
            particles: scene.system.n(),
            span,
            xyz_every: None,
            checkpoint_every: plan.every,
            out: &plan.out,
        },
        force,
    )
}

/// Takes a TPS run to its end (writing its checkpoints, and a final one if interrupted),
/// then writes its outputs.
fn drive_job(
    mut job: TpsJob,
    scene: &Scene,
    stop: Option<Arc<AtomicBool>>,
    quiet: bool,
) -> AppResult<RunEnd> {
    job.run.set_stop(stop);
    let bar = (!quiet).then(progress_bar);
    let goal = job.plan.goal;
    let warmup_target = job.plan.warmup_target;
    // Where the goal counts from: the statistics window's start, once the warm-up is over.
    let mut start = job.windowed.then(|| {
        let w = job.run.window_state();
        (w.t.as_f64(), w.physics_events)
    });
    let began = (std::time::Instant::now(), job.run.physics_events());
    let progress = |t: Time, events: u64| {
        let Some(b) = &bar else { return };
        let t = t.as_f64();
        if start.is_none() && events >= warmup_target {
            start = Some((t, events));
        }
        let rate = events.saturating_sub(began.1) as f64 / began.0.elapsed().as_secs_f64();
        match start {
            Some(from) => {
                b.set_position((goal_fraction(goal, from, t, events) * 1000.0) as u64);
                b.set_message(format!("t = {t:.4}, {events} physics events, {rate:.3e}/s"));
            }
            None => b.set_message(format!(
                "warm-up: {events} of {warmup_target} physics events, {rate:.3e}/s"
            )),
        }
    };
    job.drive(progress)?;
    if let Some(b) = bar {
        b.finish_and_clear();
    }
    let say = |p: &Path| {
        if !quiet {
            eprintln!("wrote {}", p.display());
        }
    };
    for p in &job.written {
        say(p);
    }
    if job.run.interrupted() {
        write_final_checkpoint(&mut job, quiet)?;
    }
    let plan = &job.plan;
    let stats = job.run.stats(tps_provenance(scene, plan));
    let text = serde_json::to_string_pretty(&stats)? + "\n";
    std::fs::create_dir_all(&plan.out).map_err(|e| format!("{}: {e}", plan.out.display()))?;
    let path = plan.out.join("stats.json");
    output::write_atomic_bytes(&path, text.as_bytes())?;
    say(&path);
    if let Some(p) = &plan.stats {
        output::write_atomic_bytes(p, text.as_bytes())?;
        say(p);
    }
    if let Some(p) = &plan.trace {
        let mut bytes = Vec::new();
        job.run.trace().write_bytes(&mut bytes)?;
        output::write_atomic_bytes(p, &bytes)?;
        say(p);
    }
    emit(&format!("{}\n", serde_json::to_string(&stats)?))?;
    Ok(end_of(stats.interrupted, quiet))
}

/// The provenance a TPS run's stats carry: the scene's hash, the engine that ran and, with
/// `--engine auto`, how it was chosen.
pub fn tps_provenance(scene: &Scene, plan: &RunPlan) -> Provenance {
    Provenance {
        scene_hash: scene.hash.clone(),
        engine: plan.engine.clone(),
        engine_choice: engine_choice(&plan.engine, &plan.engine_label),
    }
}

/// The bar of a run toward its goal: the fraction done (in thousandths), the time left and a
/// message of the run's time, events and speed.
fn progress_bar() -> indicatif::ProgressBar {
    let b = indicatif::ProgressBar::new(1000);
    b.set_style(
        indicatif::ProgressStyle::with_template("{bar:40} {percent:>3}% {msg}, {eta} left")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    b
}

/// How far a TPS run at time `t` with `events` physics events has come toward `goal`,
/// counted from `from` (the time and event count where the statistics window began), from
/// 0 to 1.
pub fn goal_fraction(goal: Goal, from: (f64, u64), t: f64, events: u64) -> f64 {
    let f = match goal {
        Goal::Until(dt) if dt > 0.0 => (t - from.0) / dt,
        Goal::Events(n) if n > 0 => events.saturating_sub(from.1) as f64 / n as f64,
        _ => 1.0,
    };
    f.clamp(0.0, 1.0)
}

/// Writes the final checkpoint of an interrupted TPS run, before its outputs, into the
/// run's checkpoint folder.
fn write_final_checkpoint(job: &mut TpsJob, quiet: bool) -> AppResult<()> {
    let dir = job
        .plan
        .checkpoint_dir
        .clone()
        .unwrap_or_else(|| job.plan.out.join("checkpoints"));
    let path = job.checkpoint(&dir)?;
    if !quiet {
        eprintln!(
            "wrote {} (resume with `tps-devs resume` on it)",
            path.display()
        );
    }
    Ok(())
}

/// How a resume was asked to go; unset fields keep what the checkpoint stored.
#[derive(Clone, Debug, Default)]
pub struct ResumeArgs {
    /// Overrides the goal: simulated time after the warm-up, as `run --until` counts it.
    pub until: Option<f64>,
    /// Overrides the goal: physics events after the warm-up, as `run --events` counts them.
    pub events: Option<u64>,
    pub out: Option<PathBuf>,
    pub stats: Option<PathBuf>,
    pub checkpoint_every: Option<f64>,
    pub checkpoint: Option<PathBuf>,
    pub quiet: bool,
    pub stop: Option<Arc<AtomicBool>>,
    /// Run even if the outputs are estimated to exceed the disk budget.
    pub force: bool,
}

/// Reads a checkpoint (refusing a bad file with the reason) and the scene it was taken of.
pub fn load_checkpoint(path: &Path) -> AppResult<(RunCheckpoint, Scene)> {
    let ck: RunCheckpoint = crate::checkpoint::read_checkpoint(path)?;
    let (text, file, seed) = match &ck {
        RunCheckpoint::Tps(c) => (&c.plan.scene_text, &c.plan.scene_file, c.plan.seed),
        RunCheckpoint::Pnt(c) => (&c.plan.scene_text, &c.plan.scene_file, c.plan.seed),
    };
    let scene = with_seed(text, file, seed)?;
    Ok((ck, scene))
}

/// Reads the checkpoint of a TPS run (refusing a bad file, or one of a nerve-terminal run,
/// with the reason) and the scene it was taken of.
pub fn load_tps_checkpoint(path: &Path) -> AppResult<(TpsCheckpoint, Scene)> {
    match load_checkpoint(path)? {
        (RunCheckpoint::Tps(ck), scene) => Ok((*ck, scene)),
        (RunCheckpoint::Pnt(_), _) => Err(format!(
            "{}: a nerve-terminal run's checkpoint: resume it with `tps-devs resume`",
            path.display()
        )
        .into()),
    }
}

/// The run checkpoint `path` holds, continued as `args` ask (not yet driven), and its
/// scene.
pub fn resume_job(path: &Path, args: &ResumeArgs) -> AppResult<(TpsJob, Scene)> {
    let (ck, scene) = load_tps_checkpoint(path)?;
    let mut plan = ck.plan;
    match (args.until, args.events) {
        (Some(_), Some(_)) => return Err(usage("give --until or --events, not both")),
        (Some(t), None) => plan.goal = Goal::Until(until_arg(t)?),
        (None, Some(n)) => plan.goal = Goal::Events(n),
        (None, None) => {}
    }
    if let Some(out) = &args.out {
        plan.out = out.clone();
    }
    if let Some(s) = &args.stats {
        plan.stats = Some(s.clone());
    }
    if let Some(every) = checkpoint_period(args.checkpoint_every, None)? {
        // A new period counts from where the resume starts.
        plan.every = Some(every);
        plan.origin = ck.state.t;
        plan.next = 1;
    }
    if let Some(dir) = &args.checkpoint {
        plan.checkpoint_dir = Some(dir.clone());
    } else if args.out.is_some() {
        plan.checkpoint_dir = Some(checkpoint_dir(None, &plan.out));
    }
    let windowed = ck.window.is_some();
    let window = ck.window.as_ref().map(|w| (w.t, w.physics_events));
    let run = AnyTpsRun::resume(
        &scene.system,
        &plan.engine,
        plan.threads,
        ck.state,
        ck.trace,
        ck.window,
        ck.sectors,
    )
    .map_err(|e| format!("{}: {e}", path.display()))?;
    if let Some((t0, e0)) = window {
        let (t, n) = (run.now().as_f64(), run.physics_events());
        let past = match plan.goal {
            Goal::Until(dt) => (run.now() > t0.plus(dt)).then(|| {
                format!(
                    "t = {t} ({} after warm-up), past the goal --until {dt}",
                    t - t0.as_f64()
                )
            }),
            Goal::Events(k) => (n > e0 + k).then(|| {
                format!(
                    "{} physics events after warm-up, past the goal --events {k}",
                    n - e0
                )
            }),
        };
        if let Some(p) = past {
            return Err(usage(format!(
                "{}: the checkpoint is at {p}: give a later goal",
                path.display()
            )));
        }
    }
    let job = TpsJob {
        run,
        plan,
        windowed,
        written: Vec::new(),
    };
    Ok((job, scene))
}

/// `resume CHECKPOINT`: continues the run a checkpoint holds to its goal (or the one
/// given), writing whole-run stats and, with a period, more checkpoints.
pub fn resume_file(path: &Path, args: &ResumeArgs) -> AppResult<RunEnd> {
    if let (RunCheckpoint::Pnt(ck), scene) = load_checkpoint(path)? {
        return resume_pnt_file(path, *ck, scene, args);
    }
    let (job, scene) = resume_job(path, args)?;
    check_job(&job, &scene, args.force)?;
    drive_job(job, &scene, args.stop.clone(), args.quiet)
}

/// Continues a nerve-terminal run from its checkpoint `ck`, as `args` ask.
fn resume_pnt_file(
    path: &Path,
    ck: PntCheckpoint,
    scene: Scene,
    args: &ResumeArgs,
) -> AppResult<RunEnd> {
    if args.events.is_some() {
        return Err(usage(format!(
            "{}: --events: a nerve-terminal run goes to a time (give --until)",
            path.display()
        )));
    }
    let pnt = Pnt::from_scene(scene)?;
    let n = pnt.scene.system.particles.len();
    ck.state
        .tps
        .check(pnt.scene.system.world.species.len())
        .and_then(|()| ck.state.upper.check(n, pnt.action_potentials.len()))
        .map_err(|e| format!("{}: {e}", path.display()))?;
    let mut plan = ck.plan.clone();
    let from = plan.out.clone();
    if let Some(t) = args.until {
        plan.until = until_arg(t)?;
    }
    let at = ck.state.tps.t.as_f64();
    if at > plan.until {
        return Err(usage(format!(
            "{}: the checkpoint is at t = {at}, past the goal t = {}: give a later --until",
            path.display(),
            plan.until
        )));
    }
    warn_late_snapshots(&pnt, plan.until);
    if let Some(out) = &args.out {
        plan.out = Some(out.clone());
    }
    if let Some(s) = &args.stats {
        plan.stats = Some(s.clone());
    }
    if let Some(every) = checkpoint_period(args.checkpoint_every, None)? {
        // A new period: its multiples still count from time zero, the first one after here.
        plan.every = Some(every);
        plan.next = (ck.state.tps.t.as_f64() / every).floor() as u64 + 1;
    }
    if let Some(dir) = &args.checkpoint {
        plan.checkpoint_dir = dir.clone();
    } else if let Some(out) = &args.out {
        plan.checkpoint_dir = checkpoint_dir(None, out);
    }
    check_destinations(
        plan.out.as_deref(),
        plan.every.map(|_| plan.checkpoint_dir.as_path()),
        plan.stats.as_deref(),
        plan.trace.as_deref(),
    )?;
    bound_outputs(
        &Growth {
            particles: pnt.scene.system.n(),
            span: Some(plan.until - at),
            xyz_every: plan.xyz_every,
            checkpoint_every: plan.every,
            out: plan.out.as_deref().unwrap_or(Path::new(".")),
        },
        args.force,
    )?;
    let (eng, sectors) = pnt_engine(&plan.engine, plan.threads)?;
    let options = PntRunOptions {
        engine: eng,
        sectors,
        engine_name: plan.engine.clone(),
        out: plan.out.clone(),
        until: Some(plan.until),
        progress: !args.quiet,
        xyz_every: plan.xyz_every,
        stop: args.stop.clone(),
        checkpoints: Some(plan.clone()),
        trace: plan.trace.clone(),
    };
    let res = resume_pnt(&pnt, ck, from.as_deref(), &options)?;
    finish_pnt(res, plan.stats.as_deref(), args.quiet)
}

fn end_of(interrupted: bool, quiet: bool) -> RunEnd {
    if !interrupted {
        return RunEnd::Completed;
    }
    if !quiet {
        eprintln!("interrupted: the outputs hold the run up to where it stopped");
    }
    RunEnd::Interrupted
}

/// The text of a gas scene (its options are the command line's flags, so a bad one is a
/// usage error).
pub fn scene_gas(o: &GasOptions) -> AppResult<String> {
    gas_scene(o).map_err(usage)
}

/// `bench gas`: one JSON line of throughput and memory; with `--engine both`, sequential
/// and parallel on the same scene in one process, with the speed-up and whether the traces
/// agree.
pub fn bench_gas(
    o: &GasOptions,
    events: u64,
    engine_name: &str,
    sector: &SectorOptions,
    repeats: usize,
) -> AppResult<String> {
    check_repeats(engine_name, repeats)?;
    let scene = parse_scene(&scene_gas(o)?, "<gas>")?;
    if engine_name == "both" {
        return bench_both(&scene, events, sector, repeats);
    }
    // What is resident before the models exist: the scene, not the parse's high-water mark
    // (a 10^6-particle scene's text and TOML tree peak far above what stays).
    let rss0 = resident_rss();
    let (mut run, label) = AnyTpsRun::new(&scene.system, engine_name, sector, false)?;
    // Melt and equilibrate a little before timing.
    run.run_events(scene.system.n() as u64, |_, _| {})?;
    run.begin_window();
    run.run_events(events, |_, _| {})?;
    let s = run.stats(Provenance {
        engine: run.engine_kind().into(),
        engine_choice: engine_choice(run.engine_kind(), &label),
        ..Provenance::default()
    });
    let peak = peak_rss();
    Ok(json!({
        "events_per_second": s.events_per_second,
        "events": s.events,
        "transitions": s.transitions,
        "particles": s.particles,
        "seconds": s.wall_seconds,
        "engine": s.engine,
        "engine_choice": s.engine_choice,
        "threads": s.threads,
        "peak_rss_bytes": peak,
        "bytes_per_particle": peak.zip(rss0).map(|(p, b)| (p.saturating_sub(b)) as f64 / s.particles as f64),
        "trace_hash": s.trace_hash,
        "parallel": s.parallel,
    })
    .to_string())
}

/// `--repeat` compares the engines, so it needs both of them, and at least one run each.
fn check_repeats(engine_name: &str, repeats: usize) -> AppResult<()> {
    if repeats == 0 {
        return Err(usage("bench: --repeat must be at least 1"));
    }
    if repeats > 1 && engine_name != "both" {
        return Err(usage(format!(
            "bench: --repeat {repeats} compares the two engines and needs --engine both, not \
             --engine {engine_name}"
        )));
    }
    Ok(())
}

/// The sequential engine and the sector engine on the same scene from the same warmed-up
/// state, each timed `repeats` times.
fn bench_both(
    scene: &Scene,
    events: u64,
    opts: &SectorOptions,
    repeats: usize,
) -> AppResult<String> {
    let warm = scene.system.n() as u64;
    let mut seq = TpsRun::new(scene.system.build("TPS"), Engine::Sequential, false)?;
    seq.run_events(warm, |_| {})?;
    let t = seq.now().next_up();
    seq.run_before(t)?;
    let state = seq.export_state(t);
    drop(seq);
    // Each timed run starts from `state`, so both engines cover the same events: those
    // after warm-up. The sequential one is built from it as a resumed run is, which
    // commits the trace the warmed-up models would have.
    let sequential = || -> AppResult<RunStats> {
        let root = scene
            .system
            .build_from_state("TPS", [1, 1, 1], &state, None)?;
        let mut seq = TpsRun::new(root, Engine::Sequential, false)?;
        seq.begin_window();
        seq.run_events(events, |_| {})?;
        Ok(seq.stats(Provenance::default()))
    };
    let parallel = || -> AppResult<RunStats> {
        let mut par = SectorRun::from_state(&scene.system, state.clone(), opts, false)?;
        par.run_events(events, |_| {})?;
        Ok(par.stats(Provenance::default()))
    };
    Ok(compare_repeated(repeats, sequential, parallel)?.to_string())
}

/// Times `sequential` and `parallel` `repeats` times each, in alternating order (the
/// sequential one first on even repeats), so that a shared machine's slow spells fall on
/// both engines alike, and compares them as the median repeat (by its own ratio: an even
/// count takes the upper of the two middle ones) with every repeat's speed-up beside it;
/// `hashes_match` says whether every run's trace matched.
fn compare_repeated(
    repeats: usize,
    mut sequential: impl FnMut() -> AppResult<RunStats>,
    mut parallel: impl FnMut() -> AppResult<RunStats>,
) -> AppResult<serde_json::Value> {
    let mut pairs = Vec::with_capacity(repeats);
    for r in 0..repeats {
        let pair = if r % 2 == 0 {
            let s = sequential()?;
            (s, parallel()?)
        } else {
            let p = parallel()?;
            (sequential()?, p)
        };
        pairs.push(pair);
    }
    let speedup = |(s, p): &(RunStats, RunStats)| s.wall_seconds / p.wall_seconds;
    let mut order: Vec<usize> = (0..pairs.len()).collect();
    order.sort_by(|&a, &b| speedup(&pairs[a]).total_cmp(&speedup(&pairs[b])));
    let (s, p) = &pairs[order[order.len() / 2]];
    let mut v = comparison(s, p);
    let matched = pairs.iter().all(|(s2, p2)| {
        s2.trace_hash == s.trace_hash
            && p2.trace_hash == s.trace_hash
            && s2.events == s.events
            && p2.events == s.events
    });
    v["hashes_match"] = json!(matched);
    v["repeats"] = json!(repeats);
    v["speedups"] = json!(pairs.iter().map(speedup).collect::<Vec<_>>());
    Ok(v)
}

/// The line `bench ... --engine both` prints: a sequential run's stats `s` against the
/// sector engine's `p` on the same scene and events.
fn comparison(s: &RunStats, p: &RunStats) -> serde_json::Value {
    let ps = p.parallel.clone().unwrap_or_default();
    json!({
        "particles": s.particles,
        "events": p.events,
        "sim_time": p.sim_time,
        "sequential_events_per_second": s.events_per_second,
        "parallel_events_per_second": p.events_per_second,
        "speedup": s.wall_seconds / p.wall_seconds,
        "hashes_match": s.trace_hash == p.trace_hash && s.events == p.events,
        "sequential_trace_hash": s.trace_hash,
        "parallel_trace_hash": p.trace_hash,
        "threads": p.threads,
        "sectors": ps.sectors,
        "windows": ps.windows,
        "validation_failure_rate": ps.validation_failure_rate,
        "halo_fraction": ps.halo_fraction,
        "serial_fraction": ps.serial_fraction,
        "discarded_fraction": ps.discarded_fraction,
        "mode": ps.mode,
        "sector_stats": ps,
    })
}

/// `bench pnt`: times a PNT scene (to `until`, default the scene's); with `--engine both`,
/// the kernel's sequential engine and then the sector engine, in one process, as one JSON
/// line like `bench gas`'s.
pub fn bench_pnt(
    scene: Option<&Path>,
    engine_name: &str,
    sector: &SectorOptions,
    until: Option<f64>,
    repeats: usize,
) -> AppResult<String> {
    check_repeats(engine_name, repeats)?;
    let scene = match scene {
        Some(p) => load_scene(p)?,
        None => parse_scene(DEFAULT_SCENE, "<default PNT scene>")?,
    };
    let pnt = Pnt::from_scene(scene)?;
    if engine_name == "both" {
        let sequential = || -> AppResult<RunStats> {
            let opts = PntRunOptions {
                until,
                ..PntRunOptions::default()
            };
            Ok(run_pnt(&pnt, &opts)?.stats)
        };
        let parallel = || -> AppResult<RunStats> {
            let opts = PntRunOptions {
                until,
                engine_name: "parallel".into(),
                sectors: pnt_engine_with("parallel", sector)?.1,
                ..PntRunOptions::default()
            };
            Ok(run_pnt(&pnt, &opts)?.stats)
        };
        return Ok(compare_repeated(repeats, sequential, parallel)?.to_string());
    }
    let (engine, sectors) = pnt_engine_with(engine_name, sector)?;
    let res = run_pnt(
        &pnt,
        &PntRunOptions {
            engine,
            engine_name: engine_name.into(),
            until,
            sectors,
            ..PntRunOptions::default()
        },
    )?;
    Ok(json!({
        "events_per_second": res.stats.events_per_second,
        "events": res.stats.events,
        "particles": res.stats.particles,
        "seconds": res.stats.wall_seconds,
        "engine": engine_name,
        "threads": res.stats.threads,
        "trace_hash": res.stats.trace_hash,
    })
    .to_string())
}

/// Peak resident set size of this process (Linux), if known.
pub fn peak_rss() -> Option<u64> {
    proc_status_bytes("VmHWM:")
}

/// Resident set size of this process now (Linux), if known.
pub fn resident_rss() -> Option<u64> {
    proc_status_bytes("VmRSS:")
}

/// A `kB` field of `/proc/self/status`, in bytes.
fn proc_status_bytes(field: &str) -> Option<u64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = s.lines().find(|l| l.starts_with(field))?;
    let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024)
}

/// What `sweep` is asked: the command line's arguments.
pub struct SweepArgs<'a> {
    pub scene: &'a Path,
    pub key: &'a str,
    pub values: &'a str,
    pub seeds: u64,
    pub until: Option<f64>,
    pub out: &'a Path,
    pub threads: Option<usize>,
    pub quiet: bool,
}

/// `sweep`: runs a PNT scene file for each value of one key and several seeds, writes
/// `sweep.csv`, `sweep_runs.csv` and `sweep.png`/`.svg` into `out`, and prints the table.
pub fn sweep(a: &SweepArgs<'_>) -> AppResult<()> {
    let SweepArgs {
        scene,
        key,
        values,
        seeds,
        until,
        out,
        threads,
        quiet,
    } = *a;
    if let Some(u) = until {
        if !(u.is_finite() && u >= 0.0) {
            return Err(format!("--until must be a non-negative number, got {u}").into());
        }
    }
    let text = std::fs::read_to_string(scene)
        .map_err(|e| format!("{}: cannot read: {e}", scene.display()))?;
    if crate::scene::is_celldevs(&text) {
        if until.is_some() {
            return Err(format!(
                "{}: --until: a Cell-DEVS sweep runs to the scene's celldevs.until; set it there",
                scene.display()
            )
            .into());
        }
        let values: Vec<String> = values.split(',').map(|v| v.trim().to_owned()).collect();
        let engine = match threads {
            Some(t) if t > 1 => engine("parallel", Some(t))?,
            _ => Engine::Sequential,
        };
        let file = scene.display().to_string();
        let runs =
            crate::celldevs::study::sweep(&text, &file, key, &values, seeds, engine, !quiet)?;
        let files = crate::celldevs::study::write_sweep(&runs, key, out)?;
        if !quiet {
            for f in &files {
                eprintln!("wrote {}", f.display());
            }
        }
        return emit(&std::fs::read_to_string(&files[0])?);
    }
    let spec = crate::pnt::sweep::SweepSpec {
        text,
        file: scene.display().to_string(),
        key: key.to_owned(),
        values: values.split(',').map(|v| v.trim().to_owned()).collect(),
        seeds,
        until,
        threads,
    };
    let res = crate::pnt::sweep::run_sweep(&spec, !quiet).map_err(|e| e.to_string())?;
    let files = res.write(out).map_err(|e| e.to_string())?;
    if !quiet {
        for f in &files {
            eprintln!("wrote {}", f.display());
        }
    }
    emit(&std::fs::read_to_string(&files[0])?)
}

/// `accuracy SUITE`: runs a work-precision suite, writes `accuracy.csv` and its plots into
/// `out`, and prints the CSV.
pub fn accuracy(suite: &str, out: &Path, quick: bool, quiet: bool) -> AppResult<()> {
    use crate::accuracy::{run_suite, AccuracyOptions, Suite};
    let suite: Suite = suite.parse()?;
    let report = run_suite(
        suite,
        &AccuracyOptions {
            quick,
            progress: !quiet,
        },
    )?;
    let files = report.write(out)?;
    if !quiet {
        for f in &files {
            eprintln!("wrote {}", f.display());
        }
    }
    emit(&report.csv())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_progress_of_a_run_counts_from_the_end_of_its_warm_up() {
        let from = (2.0, 1000);
        assert_eq!(goal_fraction(Goal::Until(4.0), from, 3.0, 5000), 0.25);
        assert_eq!(goal_fraction(Goal::Until(4.0), from, 7.0, 5000), 1.0);
        assert_eq!(goal_fraction(Goal::Events(400), from, 9.0, 1100), 0.25);
        assert_eq!(goal_fraction(Goal::Events(400), from, 9.0, 900), 0.0);
        assert_eq!(goal_fraction(Goal::Events(0), from, 9.0, 900), 1.0);
    }
}
