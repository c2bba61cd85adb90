//! Running a TPS model: warm-up, a statistics window, and the stats a run reports (physics
//! counts, conservation diagnostics, hard-sphere observables, the trace hash, provenance).

use std::sync::atomic::AtomicBool;
use std::sync::Arc;
use std::time::Instant;

use glam::DVec3;
use serde::{Deserialize, Serialize};

use super::msg::Msg;
use super::observe::{PhysicsTally, PhysicsTrace};
use super::responder::{unwrapped_position, Particle, Responder};
use super::state::TpsState;
use super::world::World;
use crate::devs::{hex16, Coupled, DevsError, Engine, Observer, Simulator, Time};

/// Bound on transitions at one instant before a TPS run stops as a livelock.
pub const TPS_LIVELOCK_BOUND: u64 = 10_000_000;

/// Steps between two looks at the responder's collapse watch: a collapse makes an event a
/// step, so it is reported within this many events of being found.
pub const COLLAPSE_CHECK_STEPS: u64 = 4096;

/// What the statistics window starts from.
#[derive(Clone, Debug)]
pub(crate) struct Window {
    pub t: Time,
    pub wall: Instant,
    pub energy: f64,
    pub momentum: DVec3,
    pub momentum_scale: f64,
    /// Unwrapped start positions of the mobile particles present (none for the others).
    pub positions: StartPositions,
    pub transitions: u64,
    pub physics_events: u64,
    /// What the window counted before a resume, in models that no longer exist.
    pub carried: Carried,
}

/// The particles' unwrapped positions at the start of a statistics window, in single
/// precision where that rounds a coordinate by less than [`START_POSITION_ROUNDING`] of the
/// smallest particle diameter, else in double. The window holds one for every particle for
/// as long as it lasts, and at 24 bytes it was the largest per-particle array of a run
/// after the models' own. Only the mean squared displacement reads them: single precision
/// errs by 2^-24 |x| per axis (3e-6 σ at 50 σ from the origin), which biases a mean over
/// the particles by its square only; a space whose coordinates reach 2^24 × 1e-4 σ ≈ 1 700
/// σ from the origin (a box of ~10^7 particles, or a small scene placed far out) keeps
/// double. NaN marks a particle whose displacement the window does not count (a quarter
/// smaller than an `Option`).
#[derive(Clone, Debug, PartialEq)]
pub(crate) enum StartPositions {
    Single(Vec<[f32; 3]>),
    Double(Vec<DVec3>),
}

/// Largest rounding of a start position allowed in single precision, relative to the
/// smallest particle diameter (see [`StartPositions`]).
pub(crate) const START_POSITION_ROUNDING: f64 = 1e-4;

impl StartPositions {
    /// The positions `xs` (none: not counted) in the precision `world`'s extent allows.
    pub fn new(world: &World, xs: impl ExactSizeIterator<Item = Option<DVec3>>) -> Self {
        let (lo, len) = (world.space.lo(), world.space.box_len());
        // Unwrapped coordinates of a periodic space drift out of it: allow a box's worth.
        let reach = (lo.abs() + len).max_element() + len.max_element();
        let diameter = world
            .species
            .iter()
            .map(|s| 2.0 * s.radius)
            .fold(f64::INFINITY, f64::min);
        if reach * f64::from(f32::EPSILON) <= START_POSITION_ROUNDING * diameter {
            let single = |x: Option<DVec3>| x.map_or([f32::NAN; 3], |x| x.as_vec3().to_array());
            StartPositions::Single(xs.map(single).collect())
        } else {
            StartPositions::Double(xs.map(|x| x.unwrap_or(DVec3::NAN)).collect())
        }
    }

    /// Particle `i`'s start position, if the window counts it.
    pub fn get(&self, i: usize) -> Option<DVec3> {
        let x = match self {
            StartPositions::Single(v) => glam::Vec3::from_array(*v.get(i)?).as_dvec3(),
            StartPositions::Double(v) => *v.get(i)?,
        };
        (!x.x.is_nan()).then_some(x)
    }

    pub fn len(&self) -> usize {
        match self {
            StartPositions::Single(v) => v.len(),
            StartPositions::Double(v) => v.len(),
        }
    }

    fn empty() -> Self {
        StartPositions::Double(Vec::new())
    }
}

/// A window's counts from the runs before a resume, added to those of this one.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Carried {
    pub transitions: u64,
    pub stale: u64,
    pub wall_seconds: f64,
}

/// A statistics window as a checkpoint stores it: its start, and the engine counts it
/// had reached (which models built afresh on resume cannot count again).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct WindowState {
    pub t: Time,
    pub energy: f64,
    pub momentum: DVec3,
    pub momentum_scale: f64,
    pub positions: Vec<Option<DVec3>>,
    pub physics_events: u64,
    pub carried: Carried,
}

impl Window {
    /// This window as a checkpoint stores it, given the engine's transition and stale
    /// counts now.
    pub(crate) fn snapshot(&self, transitions: u64, stale: u64) -> WindowState {
        WindowState {
            t: self.t,
            energy: self.energy,
            momentum: self.momentum,
            momentum_scale: self.momentum_scale,
            positions: (0..self.positions.len())
                .map(|i| self.positions.get(i))
                .collect(),
            physics_events: self.physics_events,
            carried: Carried {
                transitions: transitions - self.transitions + self.carried.transitions,
                stale: stale + self.carried.stale,
                wall_seconds: self.wall.elapsed().as_secs_f64() + self.carried.wall_seconds,
            },
        }
    }

    /// The window of `w` continued in models whose transition count is `transitions` now.
    pub(crate) fn restore(world: &World, w: WindowState, transitions: u64) -> Window {
        Window {
            t: w.t,
            wall: Instant::now(),
            energy: w.energy,
            momentum: w.momentum,
            momentum_scale: w.momentum_scale,
            positions: StartPositions::new(world, w.positions.into_iter()),
            transitions,
            physics_events: w.physics_events,
            carried: w.carried,
        }
    }

    /// A placeholder until the first `begin_window`.
    pub(crate) fn empty() -> Window {
        Window {
            t: Time::ZERO,
            wall: Instant::now(),
            energy: 0.0,
            momentum: DVec3::ZERO,
            momentum_scale: 0.0,
            positions: StartPositions::empty(),
            transitions: 0,
            physics_events: 0,
            carried: Carried::default(),
        }
    }

    /// A window starting at `t` from these particles.
    pub(crate) fn start(
        world: &World,
        parts: &[Particle],
        t: Time,
        transitions: u64,
        physics_events: u64,
    ) -> Window {
        let (energy, momentum, momentum_scale) = kinetics(world, parts);
        let positions = StartPositions::new(
            world,
            parts
                .iter()
                .map(|p| p.is_mobile(world).then(|| unwrapped_position(world, p, t))),
        );
        Window {
            t,
            wall: Instant::now(),
            energy,
            momentum,
            momentum_scale,
            positions,
            transitions,
            physics_events,
            carried: Carried::default(),
        }
    }
}

/// What a window's statistics are computed from, besides its start.
pub(crate) struct WindowEnd<'a> {
    pub world: &'a World,
    pub parts: &'a [Particle],
    pub t: Time,
    pub tally: PhysicsTally,
    pub trace_hash: u64,
    pub max_events_at_one_instant: u64,
    pub physics_events: u64,
    pub transitions: u64,
    pub stale: u64,
    pub threads: usize,
}

/// The statistics of a window: one function for every engine, so that engines that commit
/// the same trace and end in the same state report the same numbers.
pub(crate) fn window_stats(w: &Window, end: WindowEnd<'_>, provenance: Provenance) -> RunStats {
    let wall = w.wall.elapsed().as_secs_f64() + w.carried.wall_seconds;
    let t = end.t;
    let s = end.tally;
    let events = end.physics_events - w.physics_events;
    let (energy, momentum, _) = kinetics(end.world, end.parts);
    // Walked twice rather than listed: a list would set the run's peak memory.
    let mobile = || (0..end.parts.len()).filter(|&i| end.parts[i].is_mobile(end.world));
    let n_mobile = mobile().count() as f64;
    let kinetic_temperature = if n_mobile > 0.0 {
        2.0 * energy / (3.0 * n_mobile)
    } else {
        f64::NAN
    };
    let sim_time = t.since(w.t);
    let mut msd = 0.0;
    let mut msd_n = 0usize;
    for i in mobile() {
        if let Some(x0) = w.positions.get(i) {
            msd += (unwrapped_position(end.world, &end.parts[i], t) - x0).length_squared();
            msd_n += 1;
        }
    }
    let compressibility_z = end
        .world
        .space
        .is_periodic()
        .then(|| 1.0 + s.virial / (3.0 * sim_time * n_mobile * kinetic_temperature));
    let finite = |x: f64| x.is_finite().then_some(x);
    RunStats {
        events,
        transitions: end.transitions - w.transitions + w.carried.transitions,
        collisions: s.collisions,
        tether_collisions: s.tether_collisions,
        wall_collisions: s.wall_collisions,
        impulses: s.impulses,
        attachments: s.attachments,
        detachments: s.detachments,
        escapes: s.escapes,
        sim_time: finite(sim_time),
        wall_seconds: wall,
        events_per_second: finite(events as f64 / wall),
        particles: end.parts.len(),
        kinetic_energy: finite(energy),
        kinetic_temperature: finite(kinetic_temperature),
        momentum: [finite(momentum.x), finite(momentum.y), finite(momentum.z)],
        energy_drift: finite((energy - w.energy) / w.energy),
        momentum_drift: finite((momentum - w.momentum).length() / w.momentum_scale),
        mean_free_time: finite(n_mobile * sim_time / (2.0 * s.collisions as f64)),
        compressibility_z: compressibility_z.and_then(finite),
        mean_squared_displacement: finite(msd / msd_n as f64),
        max_overlap: s.max_overlap.max(0.0),
        max_tether_excess: s.max_tether_excess.max(0.0),
        max_events_at_one_instant: end.max_events_at_one_instant,
        stale_collisions: end.stale + w.carried.stale,
        trace_hash: hex16(end.trace_hash),
        version: env!("CARGO_PKG_VERSION").to_string(),
        scene_hash: provenance.scene_hash,
        seed: end.world.seed,
        engine: provenance.engine,
        engine_choice: provenance.engine_choice,
        threads: end.threads,
        parallel: None,
        interrupted: false,
    }
}

/// A TPS (or PNT) simulation with its physics trace and statistics window.
pub struct TpsRun {
    pub sim: Simulator<Msg>,
    pub responder: usize,
    /// The RI model's flattened index, if the system has one.
    ri: Option<usize>,
    pub trace: PhysicsTrace,
    window: Window,
    /// Extra observers that see every output (PNT series and the like).
    pub extra: Option<Box<dyn Observer<Msg>>>,
    /// The latest time the run has been taken to (`run_until`), which may lie after the
    /// last transition: the window ends there.
    horizon: Time,
    /// When set (by a signal handler, see [`crate::interrupt`]), the run loops stop before
    /// their next step.
    pub stop: Option<Arc<AtomicBool>>,
    interrupted: bool,
}

struct Both<'a> {
    a: &'a mut PhysicsTrace,
    b: Option<&'a mut Box<dyn Observer<Msg>>>,
}

impl Observer<Msg> for Both<'_> {
    fn on_output(&mut self, t: Time, model: u32, port: crate::devs::PortId, msg: &Msg) {
        self.a.on_output(t, model, port, msg);
        if let Some(b) = &mut self.b {
            b.on_output(t, model, port, msg);
        }
    }
    fn on_root_output(&mut self, t: Time, port: crate::devs::PortId, msg: &Msg) {
        if let Some(b) = &mut self.b {
            b.on_root_output(t, port, msg);
        }
    }
}

impl TpsRun {
    /// Flattens `root`, which must contain exactly one atomic model named `responder`.
    pub fn new(root: Coupled<Msg>, engine: Engine, keep_trace: bool) -> Result<TpsRun, DevsError> {
        let flat = root.flatten()?;
        let (responder, ri) = super::state::locate(&flat);
        let responder = responder.ok_or_else(|| DevsError::UnknownModel {
            coupled: "root".into(),
            model: "responder".into(),
        })?;
        let start = {
            let m: &dyn crate::devs::Atomic<Msg> = flat.models[responder].as_ref();
            m.as_any()
                .downcast_ref::<Responder>()
                .map_or(Time::ZERO, |r| r.world().start)
        };
        let mut sim = Simulator::from_flat(flat, engine, start)?;
        sim.set_livelock_bound(TPS_LIVELOCK_BOUND);
        let mut run = TpsRun {
            sim,
            responder,
            ri,
            trace: PhysicsTrace::new(responder, keep_trace),
            window: Window::empty(),
            extra: None,
            horizon: start,
            stop: None,
            interrupted: false,
        };
        run.begin_window();
        Ok(run)
    }

    pub fn responder(&self) -> &Responder {
        self.sim
            .model::<Responder>(self.responder)
            .expect("responder index is checked at construction")
    }

    fn responder_mut(&mut self) -> &mut Responder {
        let i = self.responder;
        self.sim
            .model_mut::<Responder>(i)
            .expect("responder index is checked at construction")
    }

    /// The TPS state at boundary `t`. Only meaningful when every event before `t` has
    /// happened and none at or after it, which [`TpsRun::run_before`] leaves.
    pub fn export_state(&self, t: Time) -> TpsState {
        super::state::export(&self.sim, self.responder, self.ri, t)
    }

    /// Runs every step before `t` (none at `t`): afterwards the run is at boundary `t`.
    pub fn run_before(&mut self, t: Time) -> Result<(), DevsError> {
        while self.sim.next_time() < t {
            self.step()?;
        }
        self.horizon = self.horizon.max(t);
        Ok(())
    }

    /// Current time of the run: the later of the last transition and the time it was run
    /// up to.
    pub fn now(&self) -> Time {
        self.sim.now().max(self.horizon)
    }

    pub fn physics_events(&self) -> u64 {
        self.trace.physics_events()
    }

    /// Runs one step; false when nothing is left to do.
    pub fn step(&mut self) -> Result<bool, DevsError> {
        let mut obs = Both {
            a: &mut self.trace,
            b: self.extra.as_mut(),
        };
        match self.sim.step(&mut obs) {
            Ok(stepped) => {
                self.responder().check_collapse(self.sim.stats().steps)?;
                Ok(stepped.is_some())
            }
            Err(e) => {
                let t = self.sim.now();
                let world = self.responder().world();
                Err(super::observe::explain_livelock(
                    e,
                    self.trace.pending_at(t),
                    world,
                ))
            }
        }
    }

    /// Whether a run loop stopped early because [`TpsRun::stop`] was set.
    pub fn interrupted(&self) -> bool {
        self.interrupted
    }

    /// Checked before every step: true (and the run marked interrupted) once a stop was
    /// asked for.
    fn stop_now(&mut self) -> bool {
        if crate::interrupt::requested(&self.stop) {
            self.interrupted = true;
        }
        self.interrupted
    }

    /// Runs until `n` more physics events have happened (or nothing is left, or a stop was
    /// asked for), finishing the instant of the last one.
    pub fn run_events(&mut self, n: u64, progress: impl FnMut(&TpsRun)) -> Result<(), DevsError> {
        let target = self.physics_events() + n;
        self.run_events_to(target, Time::INFINITY, progress)?;
        Ok(())
    }

    /// Runs until the physics-event count reaches `target`, finishing the instant of the
    /// event that reaches it, or until boundary `limit`, whichever comes first (or nothing
    /// is left, or a stop was asked for). True unless it stopped at `limit`, which it then
    /// stands at; stopping there changes nothing of what the run commits afterwards.
    pub fn run_events_to(
        &mut self,
        target: u64,
        limit: Time,
        mut progress: impl FnMut(&TpsRun),
    ) -> Result<bool, DevsError> {
        let finish = self.physics_events() < target;
        let mut k = 0u32;
        while self.physics_events() < target {
            let next = self.sim.next_time();
            if next.is_infinite() {
                // Nothing is left to do: done, wherever the next checkpoint would be.
                break;
            }
            if next >= limit {
                self.horizon = self.horizon.max(limit);
                return Ok(false);
            }
            if self.stop_now() || !self.step()? {
                break;
            }
            k = k.wrapping_add(1);
            if k % 65536 == 0 {
                progress(self);
            }
        }
        // Finish the instant: a run then ends at an event boundary, which every engine can
        // reach (and a state can be taken at).
        let t = self.sim.now();
        while finish && self.sim.next_time() == t {
            self.step()?;
        }
        Ok(true)
    }

    /// Runs every step before `limit` (none at it), stopping early if a stop is asked for;
    /// afterwards, unless interrupted, the run stands at boundary `limit`.
    pub fn run_to_boundary(
        &mut self,
        limit: Time,
        mut progress: impl FnMut(&TpsRun),
    ) -> Result<(), DevsError> {
        let mut k = 0u32;
        while self.sim.next_time() < limit {
            if self.stop_now() {
                return Ok(());
            }
            self.step()?;
            k = k.wrapping_add(1);
            if k % 65536 == 0 {
                progress(self);
            }
        }
        self.horizon = self.horizon.max(limit);
        Ok(())
    }

    /// Finishes the current instant and returns the boundary just after it: where an
    /// interrupted run (which may stop between two steps of one instant) can be taken.
    pub fn finish_instant(&mut self) -> Result<Time, DevsError> {
        let t = self.sim.now();
        while self.sim.next_time() == t {
            self.step()?;
        }
        let b = t.next_up().max(self.horizon);
        self.horizon = b;
        Ok(b)
    }

    /// The statistics window as a checkpoint stores it.
    pub fn window_state(&self) -> WindowState {
        let transitions = self.sim.stats().transitions();
        self.window
            .snapshot(transitions, self.responder().stats().stale)
    }

    /// Continues the statistics window `w` (taken by [`TpsRun::window_state`] of the run
    /// this one resumes).
    pub fn restore_window(&mut self, w: WindowState) {
        let transitions = self.sim.stats().transitions();
        self.window = Window::restore(self.responder().world(), w, transitions);
        // The fresh models' stale count starts now; the window carries the earlier one.
        self.responder_mut().reset_stats();
    }

    /// Runs every step up to simulated time `until` (or until a stop was asked for; the
    /// run then stands at its last transition).
    pub fn run_until(
        &mut self,
        until: Time,
        mut progress: impl FnMut(&TpsRun),
    ) -> Result<(), DevsError> {
        let mut k = 0u32;
        while self.sim.next_time() <= until {
            if self.stop_now() {
                return Ok(());
            }
            self.step()?;
            k = k.wrapping_add(1);
            if k % 65536 == 0 {
                progress(self);
            }
        }
        self.horizon = self.horizon.max(until);
        Ok(())
    }

    /// Starts the statistics window now: physics counters reset, conservation references
    /// and start positions taken.
    pub fn begin_window(&mut self) {
        let t = self.now();
        let transitions = self.sim.stats().transitions();
        let physics_events = self.physics_events();
        self.responder_mut().reset_stats();
        self.trace.begin_window();
        // The old window's positions go before the new ones come: both at once would set
        // the run's peak memory (12 bytes a particle).
        self.window.positions = StartPositions::empty();
        let r = self.responder();
        self.window = Window::start(r.world(), r.particles(), t, transitions, physics_events);
    }

    /// The statistics of the window so far.
    pub fn stats(&mut self, provenance: Provenance) -> RunStats {
        let t = self.now();
        let trace_hash = self.trace.hash();
        let tally = self.trace.tally();
        let transitions = self.sim.stats().transitions();
        let max_at = self.trace.max_events_at_one_instant();
        let physics_events = self.physics_events();
        let threads = self.sim.threads();
        let r = self.responder();
        let mut s = window_stats(
            &self.window,
            WindowEnd {
                world: r.world(),
                parts: r.particles(),
                t,
                tally,
                trace_hash,
                max_events_at_one_instant: max_at,
                physics_events,
                transitions,
                stale: r.stats().stale,
                threads,
            },
            provenance,
        );
        s.interrupted = self.interrupted;
        s
    }
}

/// Kinetic energy, momentum and Σ m|v| (the scale momentum drift is relative to).
fn kinetics(world: &World, parts: &[Particle]) -> (f64, DVec3, f64) {
    let mut e = 0.0;
    let mut p = DVec3::ZERO;
    let mut scale = 0.0;
    for q in parts {
        if q.is_mobile(world) {
            let mass = world.mass(q.species);
            e += 0.5 * mass * q.traj.v.length_squared();
            p += mass * q.traj.v;
            scale += mass * q.traj.v.length();
        }
    }
    (e, p, scale)
}

/// Where a run came from, for its stats.
#[derive(Clone, Debug, Default)]
pub struct Provenance {
    pub scene_hash: String,
    /// The engine that ran: `sequential` or `parallel`.
    pub engine: String,
    /// How `--engine auto` chose it, where it did.
    pub engine_choice: Option<String>,
}

/// A run's statistics, as `stats.json` holds them. Non-finite values are null.
#[derive(Clone, Debug, Serialize)]
pub struct RunStats {
    pub events: u64,
    pub transitions: u64,
    pub collisions: u64,
    pub tether_collisions: u64,
    pub wall_collisions: u64,
    pub impulses: u64,
    pub attachments: u64,
    pub detachments: u64,
    pub escapes: u64,
    pub sim_time: Option<f64>,
    pub wall_seconds: f64,
    pub events_per_second: Option<f64>,
    pub particles: usize,
    pub kinetic_energy: Option<f64>,
    pub kinetic_temperature: Option<f64>,
    pub momentum: [Option<f64>; 3],
    pub energy_drift: Option<f64>,
    pub momentum_drift: Option<f64>,
    pub mean_free_time: Option<f64>,
    pub compressibility_z: Option<f64>,
    pub mean_squared_displacement: Option<f64>,
    pub max_overlap: f64,
    pub max_tether_excess: f64,
    pub max_events_at_one_instant: u64,
    pub stale_collisions: u64,
    pub trace_hash: String,
    pub version: String,
    pub scene_hash: String,
    pub seed: u64,
    pub engine: String,
    /// How `--engine auto` chose the engine (absent where no choice was made).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub engine_choice: Option<String>,
    pub threads: usize,
    /// The sector-parallel engine's own figures; absent for sequential runs.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub parallel: Option<super::sector::SectorStats>,
    /// The run was stopped by a signal before it reached its end; the figures cover what
    /// ran.
    pub interrupted: bool,
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The window's start positions are one per particle for the whole window: single
    /// precision where it is accurate enough, double where it is not.
    #[test]
    fn start_positions_are_single_only_where_accurate() {
        use crate::tps::world::{Space, Species};
        let bead = Species {
            name: "bead".into(),
            radius: 0.5,
            mass: 1.0,
            ri: None,
            valence: 0,
        };
        let boxed = |side: f64| Space::Box {
            size: DVec3::splat(side),
            periodic: [true; 3],
        };
        let mut world = World::new(vec![bead], boxed(50.0), 1);
        let x = DVec3::new(49.9, -0.1, 1e-3);
        let xs = [Some(x), None, Some(DVec3::new(3.0, 4.0, 0.5))];
        let p = StartPositions::new(&world, xs.into_iter());
        assert!(matches!(p, StartPositions::Single(_)), "{p:?}");
        assert_eq!(std::mem::size_of::<[f32; 3]>(), 12);
        let got = p.get(0).expect("a position was stored");
        assert!((got - x).abs().max_element() <= x.abs().max_element() * f32::EPSILON as f64);
        assert_eq!(p.get(1), None);
        assert_eq!(p.get(2), Some(DVec3::new(3.0, 4.0, 0.5)));
        assert_eq!(p.get(3), None);
        // A box reaching 1e6 rounds by 0.06 in single precision: double it is.
        world.space = boxed(1e6);
        let p = StartPositions::new(&world, xs.into_iter());
        assert_eq!(p.get(0), Some(x));
        assert!(matches!(p, StartPositions::Double(_)), "{p:?}");
    }
}
