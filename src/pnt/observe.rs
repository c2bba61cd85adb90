//! The observables of a nerve terminal over time (Figure 15 and beyond), and the run that
//! samples them and writes `series.csv`, `events.csv`, `figure15.png/svg`, snapshots,
//! `stats.json` and, when asked, `trajectory.xyz`.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::resume::{take_state, upper_state, PntCheckpoint, PntModelState, PntPlan};
use super::Pnt;
use crate::checkpoint::{checkpoint_file_name, write_checkpoint, RunCheckpoint};
use crate::devs::{Engine, Observer, PortId, Time};
use crate::output::{
    self, EventLog, Figure15Data, OutputError, SeriesTable, SnapParticle, SnapshotData, XyzAtom,
    XyzCell, XyzProgress, XyzWriter,
};
use crate::tps::msg::{EventKind, Msg, Signal, TetherEnd};
use crate::tps::responder::{Link, Responder};
use crate::tps::run::{Provenance, RunStats, TpsRun};

/// Columns of `series.csv`.
pub const SERIES_COLUMNS: [&str; 9] = [
    "t",
    "vesicles_remaining",
    "docked",
    "released_total",
    "recycled_total",
    "mean_normalized_distance_to_az",
    "bound_synapsin_fraction",
    "clusters",
    "largest_cluster",
];

/// One row of observables.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Sample {
    pub t: f64,
    pub vesicles_remaining: usize,
    pub docked: usize,
    pub released_total: usize,
    /// Released vesicles put back so far: remaining + released − recycled = initial.
    pub recycled_total: usize,
    pub mean_normalized_distance: f64,
    pub bound_synapsin_fraction: f64,
    pub clusters: usize,
    pub largest_cluster: usize,
}

impl Sample {
    /// The sample as a row of `series.csv`, in the order of [`SERIES_COLUMNS`].
    pub fn row(&self) -> [f64; 9] {
        [
            self.t,
            self.vesicles_remaining as f64,
            self.docked as f64,
            self.released_total as f64,
            self.recycled_total as f64,
            self.mean_normalized_distance,
            self.bound_synapsin_fraction,
            self.clusters as f64,
            self.largest_cluster as f64,
        ]
    }
}

/// What the observables need of one particle: the one view every method (the event-driven
/// responder, the time-stepped baseline of `accuracy::bd_pnt`) gives of its state, so that
/// one definition of the series serves them all.
#[derive(Clone, Copy, Debug)]
pub struct ParticleView<'a> {
    pub species: u16,
    pub present: bool,
    pub position: glam::DVec3,
    pub links: &'a [Link],
}

/// Computes the observables from the responder's state at `t`.
pub fn sample(pnt: &Pnt, r: &Responder, t: Time, released_total: usize) -> Sample {
    let views: Vec<ParticleView> = r
        .particles()
        .iter()
        .map(|p| ParticleView {
            species: p.species,
            present: p.present,
            position: p.traj.at(t),
            links: &p.links,
        })
        .collect();
    let recycled_total = r.insertions_total() as usize;
    sample_of(pnt, t.as_f64(), &views, released_total, recycled_total)
}

/// The observables of particles `ps` (indexed by particle id) at `t`: the definition of
/// the Figure-15 series and the rest of `series.csv`.
pub fn sample_of(
    pnt: &Pnt,
    t: f64,
    ps: &[ParticleView],
    released_total: usize,
    recycled_total: usize,
) -> Sample {
    let mut remaining = 0;
    let mut docked = 0;
    let mut dist = 0.0;
    let (mut syn, mut bound) = (0usize, 0usize);
    for p in ps {
        if !p.present {
            continue;
        }
        if p.species == pnt.vesicle {
            remaining += 1;
            if p.links
                .iter()
                .any(|l| matches!(l.tether.other, TetherEnd::Anchor(_)))
            {
                docked += 1;
            }
            dist += pnt.normalized_distance(p.position);
        } else if Some(p.species) == pnt.synapsin {
            syn += 1;
            if p.links
                .iter()
                .any(|l| matches!(l.tether.other, TetherEnd::Particle(_)))
            {
                bound += 1;
            }
        }
    }
    // Clusters: connected components of the tether graph holding at least two vesicles.
    let n = ps.len();
    let mut parent: Vec<usize> = (0..n).collect();
    fn find(p: &mut [usize], mut i: usize) -> usize {
        while p[i] != i {
            p[i] = p[p[i]];
            i = p[i];
        }
        i
    }
    for (i, p) in ps.iter().enumerate() {
        if !p.present {
            continue;
        }
        for l in p.links {
            if let TetherEnd::Particle(j) = l.tether.other {
                let (a, b) = (find(&mut parent, i), find(&mut parent, j as usize));
                if a != b {
                    parent[a] = b;
                }
            }
        }
    }
    let mut count = vec![0usize; n];
    for (i, p) in ps.iter().enumerate() {
        if p.present && p.species == pnt.vesicle {
            let root = find(&mut parent, i);
            count[root] += 1;
        }
    }
    let sizes: Vec<usize> = count.into_iter().filter(|&c| c >= 2).collect();
    Sample {
        t,
        vesicles_remaining: remaining,
        docked,
        released_total,
        recycled_total,
        mean_normalized_distance: if remaining > 0 {
            dist / remaining as f64
        } else {
            f64::NAN
        },
        bound_synapsin_fraction: if syn > 0 {
            bound as f64 / syn as f64
        } else {
            0.0
        },
        clusters: sizes.len(),
        largest_cluster: sizes.iter().copied().max().unwrap_or(0),
    }
}

/// Counts fusions, logs events as they cross the responder, and notes each action
/// potential when its model sends it (so a user's own stimulus model is logged too).
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct EventCounter {
    responder: u32,
    fusions: usize,
    log: Vec<(f64, String, String)>,
    action_potentials: Vec<(f64, u32)>,
}

impl EventCounter {
    /// Notes action potential `k` at `t`, once however many ports carry it.
    pub fn note_action_potential(&mut self, t: Time, k: u32) {
        if !self.action_potentials.iter().any(|&(_, j)| j == k) {
            self.action_potentials.push((t.as_f64(), k));
        }
    }

    /// Counts and logs a physics record of `kind` for particle `id` that left the
    /// responder at `t` (fusions and escapes; other kinds are not logged).
    pub fn record(&mut self, t: Time, kind: EventKind, id: u32) {
        match kind {
            EventKind::Fusion => {
                self.fusions += 1;
                self.log.push((t.as_f64(), "fusion".into(), id.to_string()));
            }
            EventKind::Escape => self.log.push((t.as_f64(), "escape".into(), id.to_string())),
            _ => {}
        }
    }
}

impl Observer<Msg> for EventCounter {
    fn on_output(&mut self, t: Time, model: u32, _port: PortId, msg: &Msg) {
        match msg {
            Msg::Signal(Signal::ActionPotential(k)) => self.note_action_potential(t, *k),
            Msg::Physics(r) if model == self.responder => self.record(t, r.kind, r.ids[0]),
            _ => {}
        }
    }
}

/// What a PNT run produced.
pub struct PntResult {
    pub samples: Vec<Sample>,
    /// Times of the action potentials that happened during the run, in order.
    pub action_potentials: Vec<f64>,
    pub stats: RunStats,
    /// Fusions, escapes and the other logged events as `events.csv` lists them besides
    /// the action potentials: (time, kind, particle).
    pub log: Vec<(f64, String, String)>,
    pub files: Vec<PathBuf>,
    /// Checkpoint files written, in order.
    pub checkpoints: Vec<PathBuf>,
}

/// Options of a PNT run.
pub struct PntRunOptions {
    pub engine: Engine,
    pub engine_name: String,
    pub out: Option<PathBuf>,
    pub until: Option<f64>,
    pub progress: bool,
    /// Write `trajectory.xyz` (into `out`) with a frame every this much simulated time;
    /// overrides the scene's `pnt.trajectory_interval`.
    pub xyz_every: Option<f64>,
    /// Stops the run at the next event once set (see [`crate::interrupt`]); the outputs then
    /// hold what ran, and the stats say `interrupted`.
    pub stop: Option<std::sync::Arc<std::sync::atomic::AtomicBool>>,
    /// Where and how often to checkpoint; with a plan, an interrupted run also writes a
    /// final checkpoint.
    pub checkpoints: Option<PntPlan>,
    /// Run on the sector engine with these options (`engine` is then not used).
    pub sectors: Option<crate::tps::sector::SectorOptions>,
    /// Write the physics trace (binary, documented in [`crate::tps::observe`]) here, whole
    /// at the end of the run.
    pub trace: Option<PathBuf>,
}

impl Default for PntRunOptions {
    fn default() -> Self {
        PntRunOptions {
            engine: Engine::Sequential,
            engine_name: "sequential".into(),
            out: None,
            until: None,
            progress: false,
            xyz_every: None,
            stop: None,
            checkpoints: None,
            sectors: None,
            trace: None,
        }
    }
}

/// Runs the nerve terminal, sampling every `sample_interval`, and writes the outputs into
/// `out` if given.
pub fn run_pnt(pnt: &Pnt, o: &PntRunOptions) -> Result<PntResult, Box<dyn std::error::Error>> {
    if let Some(so) = &o.sectors {
        let run = super::parallel::PntSectorRun::new(pnt, so, o.trace.is_some())?;
        let driver = Driver::Sectors(Box::new(run));
        return drive(pnt, driver, Observed::default(), None, o);
    }
    run_pnt_model(pnt, pnt.build(), o)
}

/// A responder to look at: the kernel run's own, or one made from the committed state.
enum View<'a> {
    Borrowed(&'a Responder),
    Owned(Box<Responder>),
}

impl std::ops::Deref for View<'_> {
    type Target = Responder;
    fn deref(&self) -> &Responder {
        match self {
            View::Borrowed(r) => r,
            View::Owned(r) => r,
        }
    }
}

/// The engine a PNT run is on: the kernel's, or the sector engine (upper models on their
/// own simulator, TPS in windows).
enum Driver {
    Kernel(
        Box<TpsRun>,
        std::sync::Arc<parking_lot::Mutex<EventCounter>>,
    ),
    Sectors(Box<super::parallel::PntSectorRun>),
}

impl Driver {
    /// A kernel run that logs into a counter starting from `counter`.
    fn kernel(mut run: TpsRun, counter: EventCounter) -> Driver {
        let counter = std::sync::Arc::new(parking_lot::Mutex::new(EventCounter {
            responder: run.responder as u32,
            ..counter
        }));
        struct Shared(std::sync::Arc<parking_lot::Mutex<EventCounter>>);
        impl Observer<Msg> for Shared {
            fn on_output(&mut self, t: Time, model: u32, port: PortId, msg: &Msg) {
                self.0.lock().on_output(t, model, port, msg);
            }
        }
        run.extra = Some(Box::new(Shared(counter.clone())));
        Driver::Kernel(Box::new(run), counter)
    }

    fn set_stop(&mut self, stop: Option<std::sync::Arc<std::sync::atomic::AtomicBool>>) {
        match self {
            Driver::Kernel(r, _) => r.stop = stop,
            Driver::Sectors(r) => r.tps.stop = stop,
        }
    }

    /// Runs every event before `c` (none at it), unless a stop is asked for.
    fn run_to_boundary(&mut self, c: Time) -> Result<(), Box<dyn std::error::Error>> {
        match self {
            Driver::Kernel(r, _) => Ok(r.run_to_boundary(c, |_| {})?),
            Driver::Sectors(r) => Ok(r.run_before(c)?),
        }
    }

    /// Every model's state at boundary `c`, where [`Driver::run_to_boundary`] left the run.
    fn state_at_boundary(&mut self, c: Time) -> Result<PntModelState, String> {
        match self {
            Driver::Kernel(r, _) => Ok(PntModelState {
                tps: r.export_state(c),
                upper: upper_state(r)?,
            }),
            Driver::Sectors(r) => r.model_state(),
        }
    }

    /// Every model's state at the boundary after the instant an interrupted run stands in.
    fn take_state(&mut self) -> Result<PntModelState, String> {
        match self {
            Driver::Kernel(r, _) => take_state(r),
            Driver::Sectors(r) => r.model_state(),
        }
    }

    fn trace(&self) -> &crate::tps::observe::PhysicsTrace {
        match self {
            Driver::Kernel(r, _) => &r.trace,
            Driver::Sectors(r) => &r.tps.trace,
        }
    }

    fn window_state(&self) -> crate::tps::run::WindowState {
        match self {
            Driver::Kernel(r, _) => r.window_state(),
            Driver::Sectors(r) => r.tps.window_state(),
        }
    }

    /// The sector engine's own counters (none on the kernel's engines).
    fn carry(&self) -> Option<crate::tps::sector::SectorCarry> {
        match self {
            Driver::Kernel(..) => None,
            Driver::Sectors(r) => Some(r.tps.carry()),
        }
    }

    /// What the run has logged, as a checkpoint keeps it.
    fn counter(&self) -> EventCounter {
        match self {
            Driver::Kernel(_, c) => c.lock().clone(),
            Driver::Sectors(r) => r.log.clone(),
        }
    }

    fn run_until(&mut self, t: Time) -> Result<(), Box<dyn std::error::Error>> {
        match self {
            Driver::Kernel(r, _) => Ok(r.run_until(t, |_| {})?),
            Driver::Sectors(r) => Ok(r.run_until(t)?),
        }
    }
    fn interrupted(&self) -> bool {
        match self {
            Driver::Kernel(r, _) => r.interrupted(),
            Driver::Sectors(r) => r.interrupted(),
        }
    }
    fn responder(&self) -> View<'_> {
        match self {
            Driver::Kernel(r, _) => View::Borrowed(r.responder()),
            Driver::Sectors(r) => View::Owned(Box::new(r.responder())),
        }
    }
    fn physics_events(&self) -> u64 {
        match self {
            Driver::Kernel(r, _) => r.physics_events(),
            Driver::Sectors(r) => r.physics_events(),
        }
    }
    fn fusions(&self) -> usize {
        match self {
            Driver::Kernel(_, c) => c.lock().fusions,
            Driver::Sectors(r) => r.log.fusions,
        }
    }
    fn stats(&mut self, p: Provenance) -> RunStats {
        match self {
            Driver::Kernel(r, _) => r.stats(p),
            Driver::Sectors(r) => r.stats(p),
        }
    }
    /// Action potential times, and the log of fusions and escapes.
    fn log(&self) -> (Vec<f64>, Vec<(f64, String, String)>) {
        match self {
            Driver::Kernel(_, c) => {
                let c = c.lock();
                (
                    c.action_potentials.iter().map(|a| a.0).collect(),
                    c.log.clone(),
                )
            }
            Driver::Sectors(r) => (
                r.log.action_potentials.iter().map(|a| a.0).collect(),
                r.log.log.clone(),
            ),
        }
    }
}

/// The times at which a run stops to look: samples every `dt` (and at the end), trajectory
/// frames every `frame_dt`, snapshots at their times. Each list is ascending and ends at or
/// before `until`.
struct Stops {
    samples: Vec<f64>,
    frames: Vec<f64>,
    snapshots: Vec<f64>,
}

/// Most stops of one kind a run may ask for: a typo in an interval must not exhaust the
/// memory the stop lists (and the samples) take.
pub const MAX_STOPS: f64 = 1e7;

/// The times a run samples at: every multiple of `step` before `until`, and `until`.
/// `key` names the setting in the error when that asks for more than [`MAX_STOPS`].
pub fn stop_grid(until: f64, step: f64, key: &str) -> Result<Vec<f64>, String> {
    let count = (until / step).ceil() + 1.0;
    if count > MAX_STOPS {
        return Err(format!(
            "{key} = {step} asks for {count:.3e} stops up to t = {until}; at most \
             {MAX_STOPS:.0e} are allowed: raise the interval"
        ));
    }
    let mut v: Vec<f64> = (0..)
        .map(|k| k as f64 * step)
        .take_while(|&t| t < until)
        .collect();
    v.push(until);
    Ok(v)
}

impl Stops {
    fn new(until: f64, dt: f64, frame_dt: Option<f64>, snapshots: &[f64]) -> Result<Stops, String> {
        let grid = |step: f64, key: &str| stop_grid(until, step, key);
        let mut snaps: Vec<f64> = snapshots.iter().copied().filter(|&t| t <= until).collect();
        snaps.sort_by(f64::total_cmp);
        snaps.dedup();
        Ok(Stops {
            samples: grid(dt, "pnt.sample_interval")?,
            frames: match frame_dt {
                Some(f) => grid(
                    f,
                    "the trajectory interval (--xyz-every or pnt.trajectory_interval)",
                )?,
                None => Vec::new(),
            },
            snapshots: snaps,
        })
    }

    /// Every stop, ascending, without repeats.
    fn all(&self) -> Vec<f64> {
        let mut v: Vec<f64> = self
            .samples
            .iter()
            .chain(&self.frames)
            .chain(&self.snapshots)
            .copied()
            .collect();
        v.sort_by(f64::total_cmp);
        v.dedup();
        v
    }
}

/// What a PNT run has observed so far. Its checkpoints carry it, so that a resumed run
/// writes the whole run's outputs: every sample, event and snapshot since the start, and
/// the trajectory frames already on disk.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct Observed {
    pub samples: Vec<Sample>,
    pub counter: EventCounter,
    pub snapshots: Vec<(f64, SnapshotData)>,
    /// The last stop (sample, frame or snapshot time) done; `None` before the first.
    pub done: Option<f64>,
    /// Trajectory frames written, if the run writes a trajectory.
    pub xyz: Option<XyzProgress>,
}

/// Runs `model` (a PNT coupled model built from `pnt`, e.g. by [`Pnt::build_with`]) and
/// observes it as [`run_pnt`] does.
pub fn run_pnt_model(
    pnt: &Pnt,
    model: crate::devs::Coupled<Msg>,
    o: &PntRunOptions,
) -> Result<PntResult, Box<dyn std::error::Error>> {
    let run = TpsRun::new(model, o.engine, o.trace.is_some())?;
    drive(
        pnt,
        Driver::kernel(run, EventCounter::default()),
        Observed::default(),
        None,
        o,
    )
}

/// Continues the run checkpoint `ck` holds, as `o` asks (its `until`, `out`, engine and
/// checkpoint plan override the checkpoint's). The trajectory, if the run writes one, is
/// appended to the one in `trajectory_from` (the folder the run wrote into), which must
/// start with the frames the checkpoint recorded.
pub fn resume_pnt(
    pnt: &Pnt,
    ck: PntCheckpoint,
    trajectory_from: Option<&Path>,
    o: &PntRunOptions,
) -> Result<PntResult, Box<dyn std::error::Error>> {
    let mut observed = ck.observed;
    let counter = std::mem::take(&mut observed.counter);
    let run = match &o.sectors {
        Some(so) => {
            let mut r = super::parallel::PntSectorRun::resume(
                pnt, so, &ck.state, ck.trace, ck.window, counter,
            )?;
            if let Some(c) = ck.sectors {
                r.tps.restore_carry(c);
            }
            Driver::Sectors(Box::new(r))
        }
        None => {
            let model = pnt.build_from_state(&ck.state)?;
            let mut run = TpsRun::new(model, o.engine, ck.trace.keeps_bytes())?;
            let i = run.responder;
            run.trace = ck.trace;
            run.trace.rebind(i);
            run.restore_window(ck.window);
            Driver::kernel(run, counter)
        }
    };
    drive(pnt, run, observed, trajectory_from, o)
}

/// Takes a PNT run from where it stands (fresh, or resumed with what it had `observed`)
/// to its end, sampling at every stop and checkpointing as `o.checkpoints` plans.
fn drive(
    pnt: &Pnt,
    mut run: Driver,
    mut observed: Observed,
    trajectory_from: Option<&Path>,
    o: &PntRunOptions,
) -> Result<PntResult, Box<dyn std::error::Error>> {
    run.set_stop(o.stop.clone());
    let until = o.until.unwrap_or(pnt.spec.until);
    if !(until.is_finite() && until >= 0.0) {
        return Err(format!("--until must be a non-negative number, got {until}").into());
    }
    let frame_dt = o.xyz_every.or(pnt.spec.trajectory_interval);
    if let Some(f) = o.xyz_every {
        if !(f.is_finite() && f > 0.0) {
            return Err(format!("--xyz-every must be positive, got {f}").into());
        }
    }
    let stops = Stops::new(
        until,
        pnt.spec.sample_interval,
        frame_dt,
        &pnt.spec.snapshots,
    )
    .map_err(|e| format!("{}: {e}", pnt.scene.file))?;
    let mut xyz = match (&o.out, frame_dt) {
        (Some(dir), Some(_)) => {
            std::fs::create_dir_all(dir)
                .map_err(|e| format!("{}: cannot create the output folder: {e}", dir.display()))?;
            let (c, r) = (pnt.center, pnt.radius);
            let cell = XyzCell::aligned_box((c - r).to_array(), (c + r).to_array());
            let n = pnt.scene.system.n();
            let path = dir.join(TRAJECTORY);
            Some(match &observed.xyz {
                Some(progress) => {
                    let from = trajectory_from.unwrap_or(dir).join(TRAJECTORY);
                    XyzWriter::resume(&from, &path, n, cell, progress)?
                }
                None => XyzWriter::create(&path, n, cell)?,
            })
        }
        _ => None,
    };
    let mut plan = o.checkpoints.clone();
    let mut written = Vec::new();
    let bar = if o.progress {
        let b = indicatif::ProgressBar::new(1000);
        b.set_style(
            indicatif::ProgressStyle::with_template("{bar:40} t = {msg}")
                .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
        );
        Some(b)
    } else {
        None
    };
    let started = std::time::Instant::now();
    let on = |list: &[f64], t: f64| list.binary_search_by(|x| x.total_cmp(&t)).is_ok();
    let due: Vec<f64> = stops
        .all()
        .into_iter()
        .filter(|&t| observed.done.map_or(true, |d| t > d))
        .collect();
    for ts in due {
        let t = Time::new(ts)?;
        // Periodic checkpoints at or before this stop, each at the boundary before its time.
        while let Some(p) = plan.as_mut() {
            let c = p.next_checkpoint();
            if c > t {
                break;
            }
            run.run_to_boundary(c)?;
            if run.interrupted() {
                break;
            }
            p.next += 1;
            let state = run.state_at_boundary(c)?;
            written.push(checkpoint(p, state, &run, &mut observed, &mut xyz)?);
        }
        if !run.interrupted() {
            run.run_until(t)?;
        }
        if run.interrupted() {
            // The series ends at the last stop reached, so that it stays on its grid.
            break;
        }
        if on(&stops.samples, ts) {
            let released = run.fusions();
            let s = sample(pnt, &run.responder(), t, released);
            observed.samples.push(s);
        }
        if on(&stops.frames, ts) {
            if let Some(w) = xyz.as_mut() {
                write_frame(w, &run.responder(), t)?;
            }
        }
        if on(&stops.snapshots, ts) {
            let snap = snapshot(pnt, &run.responder(), t);
            observed.snapshots.push((ts, snap));
        }
        observed.done = Some(ts);
        if let Some(b) = &bar {
            b.set_position((ts / until.max(f64::MIN_POSITIVE) * 1000.0) as u64);
            let rate = run.physics_events() as f64 / started.elapsed().as_secs_f64().max(1e-9);
            b.set_message(format!("{ts:.0} / {until}, {:.2e} events/s", rate));
        }
    }
    if let Some(b) = bar {
        b.finish_and_clear();
    }
    if run.interrupted() {
        if let Some(p) = plan.as_ref() {
            let state = run.take_state()?;
            written.push(checkpoint(p, state, &run, &mut observed, &mut xyz)?);
        }
    }
    let stats = run.stats(Provenance {
        scene_hash: pnt.scene.hash.clone(),
        engine: o.engine_name.clone(),
        engine_choice: None,
    });
    let (action_potentials, log) = run.log();
    let mut files = Vec::new();
    if let Some(dir) = &o.out {
        files = write_outputs(
            pnt,
            dir,
            &observed.samples,
            &action_potentials,
            &log,
            &observed.snapshots,
            &stats,
        )?;
        if let Some(w) = xyz {
            files.push(w.finish()?);
        }
    }
    if let Some(path) = &o.trace {
        let mut bytes = Vec::new();
        run.trace().clone().write_bytes(&mut bytes)?;
        output::write_atomic_bytes(path, &bytes)?;
        files.push(path.clone());
    }
    Ok(PntResult {
        samples: observed.samples,
        action_potentials,
        stats,
        log,
        files,
        checkpoints: written,
    })
}

/// File name of the trajectory in the output folder.
const TRAJECTORY: &str = "trajectory.xyz";

/// Writes a checkpoint of the run standing at the boundary `state` was taken at: first the
/// trajectory so far (so the checkpoint never expects frames the disk lacks), then the
/// checkpoint file, named by its time, into the plan's folder.
fn checkpoint(
    plan: &PntPlan,
    state: PntModelState,
    run: &Driver,
    observed: &mut Observed,
    xyz: &mut Option<XyzWriter>,
) -> Result<PathBuf, Box<dyn std::error::Error>> {
    if let Some(w) = xyz.as_mut() {
        observed.xyz = Some(w.publish()?);
    }
    let mut observed = observed.clone();
    observed.counter = run.counter();
    let t = state.tps.t;
    let ck = RunCheckpoint::Pnt(Box::new(PntCheckpoint {
        plan: plan.clone(),
        state,
        trace: run.trace().clone(),
        window: run.window_state(),
        observed,
        sectors: run.carry(),
    }));
    let dir = &plan.checkpoint_dir;
    std::fs::create_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    let path = dir.join(checkpoint_file_name(t));
    write_checkpoint(&path, &ck)?;
    Ok(path)
}

/// One trajectory frame: every particle ever in the system, in id order, so the atom
/// count stays constant; removed ones keep their last position with `present = 0`.
fn write_frame(w: &mut XyzWriter, r: &Responder, t: Time) -> Result<(), OutputError> {
    let world = r.world();
    let atoms: Vec<XyzAtom> = r
        .particles()
        .iter()
        .map(|p| {
            let sp = &world.species[p.species as usize];
            XyzAtom {
                species: &sp.name,
                pos: p.traj.at(t).to_array(),
                radius: sp.radius,
                present: p.present,
            }
        })
        .collect();
    w.write_frame(t.as_f64(), &atoms)
}

/// Colours of the snapshots: vesicles, docked vesicles, synapsin, membrane particles.
const VESICLE: [u8; 3] = [40, 90, 220];
const DOCKED: [u8; 3] = [240, 160, 20];
const SYNAPSIN: [u8; 3] = [220, 40, 40];
const MEMBRANE: [u8; 3] = [170, 170, 170];

fn snapshot(pnt: &Pnt, r: &Responder, t: Time) -> SnapshotData {
    let particles = r
        .particles()
        .iter()
        .map(|p| {
            let x = p.traj.at(t);
            let docked = p
                .links
                .iter()
                .any(|l| matches!(l.tether.other, TetherEnd::Anchor(_)));
            SnapParticle {
                pos: x.to_array(),
                radius: r.world().species[p.species as usize].radius,
                color: if p.species == pnt.vesicle {
                    if docked {
                        DOCKED
                    } else {
                        VESICLE
                    }
                } else if Some(p.species) == pnt.membrane {
                    MEMBRANE
                } else {
                    SYNAPSIN
                },
                present: p.present,
            }
        })
        .collect();
    let mut legend = vec![
        ("vesicle".to_owned(), VESICLE),
        ("docked vesicle".to_owned(), DOCKED),
    ];
    if pnt.synapsin.is_some() {
        legend.push(("synapsin".to_owned(), SYNAPSIN));
    }
    if pnt.membrane.is_some() {
        legend.push(("membrane particle".to_owned(), MEMBRANE));
    }
    // A bar of a round length near a fifth of the compartment's diameter.
    let target = 0.4 * pnt.radius;
    let bar = [
        10.0, 20.0, 50.0, 100.0, 200.0, 500.0, 1000.0, 2000.0, 5000.0,
    ]
    .into_iter()
    .min_by(|a: &f64, b: &f64| (a - target).abs().total_cmp(&(b - target).abs()))
    .unwrap_or(target);
    SnapshotData {
        particles,
        membrane: Some((pnt.center.to_array(), pnt.radius)),
        active_zone: Some((pnt.active_zone.to_array(), pnt.active_zone_radius)),
        time: t.as_f64(),
        label: String::new(),
        caption: Some(format!("t = {}", pnt.time_text(t.as_f64()))),
        legend,
        scale_bar: Some((bar, format!("{} nm", crate::output::number_text(bar)))),
        active_zone_label: (pnt.active_zone_radius > 0.0).then(|| "active zone".to_owned()),
    }
}

fn write_outputs(
    pnt: &Pnt,
    dir: &Path,
    samples: &[Sample],
    action_potentials: &[f64],
    log: &[(f64, String, String)],
    snapshots: &[(f64, SnapshotData)],
    stats: &RunStats,
) -> Result<Vec<PathBuf>, Box<dyn std::error::Error>> {
    std::fs::create_dir_all(dir)
        .map_err(|e| format!("{}: cannot create the output folder: {e}", dir.display()))?;
    let mut files = Vec::new();
    let mut table = SeriesTable::new(SERIES_COLUMNS);
    for s in samples {
        table.push(s.row().to_vec());
    }
    let p = dir.join("series.csv");
    table.write_csv(&p)?;
    files.push(p);
    let mut events = EventLog::new(["particle"]);
    for &t in action_potentials {
        events.push(t, "action_potential", vec![String::new()]);
    }
    for (t, kind, detail) in log {
        events.push(*t, kind, vec![detail.clone()]);
    }
    events.events.sort_by(|a, b| a.t.total_cmp(&b.t));
    let p = dir.join("events.csv");
    events.write_csv(&p)?;
    files.push(p);
    let fig = Figure15Data {
        t: samples.iter().map(|s| s.t).collect(),
        vesicles: samples
            .iter()
            .map(|s| s.vesicles_remaining as f64)
            .collect(),
        distance: samples.iter().map(|s| s.mean_normalized_distance).collect(),
        action_potentials: action_potentials.to_vec(),
        time_label: pnt.spec.time_label.clone(),
        seconds_per_time_unit: pnt.spec.seconds_per_time_unit,
    };
    files.extend(output::figure15(&dir.join("figure15"), &fig)?);
    for (t, snap) in snapshots {
        let p = dir.join(format!("snapshot_t{t}.png"));
        output::render_snapshot(&p, snap, 800)?;
        files.push(p);
    }
    let p = dir.join("stats.json");
    output::write_atomic_bytes(&p, (serde_json::to_string_pretty(stats)? + "\n").as_bytes())?;
    files.push(p);
    Ok(files)
}

/// Mean of the observable `f` over samples with `t` in `[a, b)`.
pub fn mean_over(samples: &[Sample], a: f64, b: f64, f: impl Fn(&Sample) -> f64) -> f64 {
    let v: Vec<f64> = samples
        .iter()
        .filter(|s| s.t >= a && s.t < b)
        .map(f)
        .collect();
    v.iter().sum::<f64>() / v.len() as f64
}
