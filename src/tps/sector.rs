//! The sector-parallel TPS engine (DESIGN, "Parallel execution", 2): events at different
//! times in distant regions run at once on worker threads, and the run commits exactly the
//! physics trace the sequential simulator commits.
//!
//! Space is cut into slabs along one axis, as many particles in each, one sector each (see
//! [`Slabs::balanced`]). A *round* starts from the committed state at boundary `t_w` and
//! speculates a window `[t_w, t_e)`: every sector builds the TPS models (responder, tracker,
//! subvolume, RI) over its own particles plus a halo of its neighbours', and runs them on
//! its own thread. Then each sector validates what it relied
//! on; `t*`, the earliest failure over all sectors, bounds the commit: every event before `t*`
//! is committed, by the sector owning its lowest particle id, in the trace's canonical order,
//! and the state at `t*` is assembled from each sector's own particles. `docs/parallel.md`
//! gives the argument that this is the sequential trace, bit for bit.
//!
//! What a sector relies on, and how it is checked:
//! - **Halo copies.** Wherever an own particle meets a halo particle at `t`, the halo copy's
//!   trajectory history up to `t` must equal its owner's; else the sector fails at `t`.
//! - **Reach.** No own particle may meet a particle the sector does not simulate. The halo
//!   holds every particle within `h = reach + 2δ` of the slab, and each particle's
//!   displacement during the window is bounded by its allowance `δ + max(0, d − h)` (d: its
//!   depth in its own slab), checked on the owner's piecewise-linear trajectory; a pair whose
//!   allowances both hold stays more than `reach` apart. The first excess fails the owner's
//!   sector at the exact time it happens.
//!
//! - **Tethers.** A halo copy's tether history must equal its owner's too (`bonds`).
//! - **Meetings both sectors missed.** Where a sector's copy of q and q's sector's copy of p
//!   have both left their owners' histories, and p and q could have come within reach,
//!   neither may have seen them meet: the window fails at the later divergence
//!   (`mutual_divergence`).
//!
//! What the windows cannot split (loaded groups) runs in serial rounds, and the stats say
//! so. The upper hierarchy of a PNT drives a sector run through `upper`.

use std::sync::Arc;

use glam::DVec3;
use serde::Serialize;

use super::build::System;
use super::msg::{Msg, PhysicsRecord, Trajectory, NONE};
use super::observe::PhysicsTrace;
use super::responder::Responder;
use super::ri::RandomImpulseGenerator;
use super::run::{window_stats, Provenance, RunStats, Window, WindowEnd, TPS_LIVELOCK_BOUND};
use super::state::TpsState;
use super::subvolume::Subvolume;
use super::tracker::Tracker;
use super::world::World;
use crate::devs::{Atomic, DevsError, Engine, Observer, PortId, Simulator, Time};

mod bonds;
pub mod upper;

/// How the sector engine is set up. `None` fields take their defaults.
#[derive(Clone, Debug, Default)]
pub struct SectorOptions {
    /// Worker threads (default: the machine's available parallelism).
    pub threads: Option<usize>,
    /// Sectors (default: one per thread).
    pub sectors: Option<usize>,
    /// Displacement allowance δ near sector boundaries, in units of the reach (default
    /// [`DEFAULT_DELTA`]).
    pub delta: Option<f64>,
    /// A fixed window length in simulated time; adaptive when `None`.
    pub window: Option<f64>,
    /// Whether each sector forks its models at a window's start, so that after a failure
    /// the fork is re-run to the commit point and continues there instead of a rebuild
    /// (default: yes). Off only to measure what the forks save.
    pub forks: Option<bool>,
    /// Whether kept models take in the particles a plan needs that they lack, instead of
    /// being rebuilt (default: yes, see [`TAKE_IN_MISSING`]).
    pub take_in: Option<bool>,
}

/// The sector engine's own figures, reported in stats beside the physics.
#[derive(Clone, Debug, Default, Serialize, serde::Deserialize, PartialEq)]
pub struct SectorStats {
    /// `sectors`, or `serial: <why>` when the scene needs what windows cannot split.
    pub mode: String,
    pub sectors: usize,
    pub halo_width: f64,
    /// Rounds that speculated a window over the sectors.
    pub windows: u64,
    /// Windows whose commit stopped short of their end.
    pub failed_windows: u64,
    /// Of those, the ones a halo copy failed (the rest: a displacement allowance).
    pub halo_failures: u64,
    /// Windows that stopped early because a sector's log outgrew its budget.
    pub budget_stops: u64,
    /// Windows that built their sectors' models afresh (the first, and after failures).
    pub rebuilds: u64,
    /// Rounds that ran one instant on the whole system, because a window failed at once.
    pub serial_rounds: u64,
    /// Halo copies re-synchronised to their owners' states between windows.
    pub synced_copies: u64,
    /// Of those, copies whose tethers or affinity were set (the rest differed only in
    /// their trajectories).
    #[serde(default)]
    pub synced_bonds: u64,
    /// Particles taken into kept models that lacked them (drifted in from beyond the
    /// build's margin); each would otherwise have cost a rebuild.
    #[serde(default)]
    pub joined_copies: u64,
    /// Copies kept models let go of, no longer in what a fresh build holds.
    #[serde(default)]
    pub dropped_copies: u64,
    /// failed windows / windows.
    pub validation_failure_rate: Option<f64>,
    /// Physics events simulated on halo copies (redundantly) / committed events.
    pub halo_fraction: Option<f64>,
    /// Events committed outside parallel phases / all committed events.
    pub serial_fraction: Option<f64>,
    /// Speculated events thrown away after a failure / committed events.
    pub discarded_fraction: Option<f64>,
    /// Mean simulated length of a committed window.
    pub mean_window: Option<f64>,
    pub committed_events: u64,
    /// Where the wall time went (coordinator's view, seconds): speculating windows
    /// (building and running the sectors' models), validating, re-running failed windows
    /// up to their t*, committing, and serial rounds.
    pub seconds_speculate: f64,
    pub seconds_validate: f64,
    pub seconds_rerun: f64,
    pub seconds_commit: f64,
    pub seconds_serial: f64,
    /// Of the speculation, the time spent building sector models and running them
    /// (summed over sectors), and how much longer the slowest sector took than the mean
    /// (summed over windows: the time the other threads wait at the join).
    pub seconds_build: f64,
    pub seconds_run: f64,
    pub seconds_imbalance: f64,
    /// CPU time the sectors' threads spent on windows (Linux; 0 elsewhere): on a shared
    /// machine the work the windows cost, apart from what other processes took.
    pub cpu_seconds_sectors: f64,
    /// Of those, the CPU time spent running windows (snapshots included): divided by
    /// `simulated_events`, the per-event cost to set against the sequential engine's.
    #[serde(default)]
    pub cpu_seconds_run: f64,
    /// Of those, the CPU time spent forking models at windows' starts.
    #[serde(default)]
    pub cpu_seconds_fork: f64,
    /// Physics events simulated by all sectors (halo copies and discarded work included).
    pub simulated_events: u64,
    /// Sector model sets forked at a window's start (see [`SectorOptions::forks`]).
    #[serde(default)]
    pub forks: u64,
    /// Failed windows whose sectors continued in their forks (re-run to the commit point)
    /// instead of rebuilding.
    #[serde(default)]
    pub fork_resumes: u64,
    /// Seconds (summed over sectors, on their threads) spent forking models and freeing
    /// the copies no longer needed, and re-running forks to the last commit point.
    #[serde(default)]
    pub seconds_fork: f64,
    #[serde(default)]
    pub seconds_catch_up: f64,
    /// Finer figures of where the wall time goes. On the sectors' threads (summed over
    /// sectors): planning a window. On the coordinator (serial), of the commit: the part
    /// that merges the sectors' records into the trace (the ordered hash and tally).
    #[serde(default)]
    pub seconds_plan: f64,
    #[serde(default)]
    pub seconds_commit_trace: f64,
    /// On the sectors' threads (summed over sectors): re-synchronising kept models' halo
    /// copies (part of `seconds_build`), and after running a window, indexing the logs,
    /// preparing the commit and checking displacements.
    #[serde(default)]
    pub seconds_sync: f64,
    #[serde(default)]
    pub seconds_index: f64,
    /// Speculation wall time beyond the slowest sector's task (summed over windows): the
    /// pool's wake-up and join, and the coordinator's reduction of the sectors' figures.
    #[serde(default)]
    pub seconds_join: f64,
}

/// Slabs along one axis: sector k holds `[cuts[k], cuts[k + 1])` of the coordinate
/// relative to the box's low face (on a periodic axis the last slab wraps round to
/// `cuts[0] + len`). The cuts split the particles evenly ([`Slabs::balanced`]): where
/// they cluster, as a nerve terminal's vesicles do near the active zone, slabs of equal
/// width would leave one sector with almost all the work.
#[derive(Clone, Debug)]
struct Slabs {
    axis: usize,
    len: f64,
    lo: f64,
    periodic: bool,
    count: usize,
    /// `count + 1` ascending bounds; on a walled axis the outer two are 0 and `len`, on a
    /// periodic one the last is the first plus `len`.
    cuts: Arc<[f64]>,
}

impl Slabs {
    /// Equal-width slabs along the longest axis (the last of equals): what a uniform
    /// scene would be cut into, for estimates made before there is a state.
    fn longest(world: &World, count: usize) -> Slabs {
        let l = world.space.box_len();
        let axis = (0..3)
            .max_by(|&a, &b| l[a].total_cmp(&l[b]))
            .expect("three axes");
        Slabs::uniform(world, axis, count)
    }

    /// Equal-width slabs along `axis`.
    fn uniform(world: &World, axis: usize, count: usize) -> Slabs {
        let count = count.max(1);
        let len = world.space.box_len()[axis];
        let cuts = (0..=count).map(|k| len * k as f64 / count as f64).collect();
        Slabs {
            axis,
            len,
            lo: world.space.lo()[axis],
            periodic: world.space.periodic()[axis],
            count,
            cuts,
        }
    }

    /// The slabs the sector engine uses for `state`: along each axis, cuts at the
    /// quantiles of the present particles' coordinates (equal counts per slab), and of
    /// the three axes the one whose cuts have the fewest particles within `halo` of them
    /// (the least redundant work); ties go to the longest axis, then the last. The
    /// partition decides only who simulates what, never the trace.
    fn balanced(world: &World, state: &TpsState, count: usize, halo: f64) -> Slabs {
        let count = count.max(1);
        let l = world.space.box_len();
        let mut best: Option<(usize, f64, Slabs)> = None;
        for axis in 0..3 {
            let mut s = Slabs::uniform(world, axis, count);
            let mut us: Vec<f64> = state
                .particles
                .iter()
                .filter(|p| p.present)
                .map(|p| s.coord(p.traj.at(state.t)))
                .collect();
            us.sort_by(f64::total_cmp);
            if count > 1 && us.len() >= 2 {
                let mut cuts = s.cuts.to_vec();
                for (k, c) in cuts.iter_mut().enumerate().take(count).skip(1) {
                    // Half-way between the two particles either side of the quantile, so
                    // that neither lies on the cut.
                    let j = (k * us.len() / count).clamp(1, us.len() - 1);
                    *c = 0.5 * (us[j - 1] + us[j]);
                }
                if cuts.windows(2).all(|w| w[0] < w[1]) {
                    s.cuts = cuts.into();
                }
            }
            let in_halo = us.iter().filter(|&&u| s.near_cut(u, halo)).count();
            let better = match &best {
                None => true,
                Some((n, len, _)) => in_halo < *n || (in_halo == *n && l[axis] >= *len),
            };
            if better {
                best = Some((in_halo, l[axis], s));
            }
        }
        best.expect("three axes").2
    }

    /// Whether coordinate `u` lies within `halo` of a cut that has a sector on its far
    /// side.
    fn near_cut(&self, u: f64, halo: f64) -> bool {
        let k = self.owner(u);
        self.count > 1 && self.depth(u, k) <= halo
    }

    /// The halo every sector simulates beyond its slab for a displacement allowance
    /// `delta`: a little more than reach + 2δ, so rounding in the checks cannot eat the
    /// margin.
    fn halo(world: &World, delta: f64) -> f64 {
        let l = world.space.box_len();
        world.reach + 2.0 * delta * (1.0 + 1e-9) + 1e-12 * l.x.max(l.y).max(l.z)
    }

    /// The work the halo copies add, as a share of the whole, in a uniform scene: each
    /// cut between slabs (`count` of them on a periodic axis, one fewer on a walled one)
    /// has a halo on either side.
    fn halo_share(&self, halo: f64) -> f64 {
        let cuts = if self.periodic {
            self.count
        } else {
            self.count - 1
        };
        2.0 * cuts as f64 * halo / self.len
    }

    /// Coordinate along the axis, relative to `lo` (wrapped on a periodic axis).
    fn coord(&self, x: DVec3) -> f64 {
        let u = x[self.axis] - self.lo;
        if self.periodic {
            wrap_periodic(u, self.len)
        } else {
            u
        }
    }

    /// `u` in the cuts' range: on a periodic axis, shifted by `len` below the first cut.
    fn unwrapped(&self, u: f64) -> f64 {
        if self.periodic && u < self.cuts[0] {
            u + self.len
        } else {
            u
        }
    }

    fn owner(&self, u: f64) -> usize {
        let u = self.unwrapped(u);
        // The first slab whose upper bound lies above `u`; walled axes send everything
        // outside the box to the outer slabs.
        self.cuts[1..self.count]
            .partition_point(|&c| c <= u)
            .min(self.count - 1)
    }

    /// Distance from `u` (inside slab `k`) to the nearest boundary that has a neighbour.
    fn depth(&self, u: f64, k: usize) -> f64 {
        if self.count == 1 {
            return f64::INFINITY;
        }
        let u = self.unwrapped(u);
        let (a, b) = (self.cuts[k], self.cuts[k + 1]);
        let lower = if self.periodic || k > 0 {
            u - a
        } else {
            f64::INFINITY
        };
        let upper = if self.periodic || k + 1 < self.count {
            b - u
        } else {
            f64::INFINITY
        };
        lower.min(upper).max(0.0)
    }

    /// Distance from `u` to slab `k` (0 inside).
    fn distance_to(&self, u: f64, k: usize) -> f64 {
        if self.owner(u) == k {
            return 0.0;
        }
        let (a, b) = (self.cuts[k], self.cuts[k + 1]);
        if self.periodic {
            wrap_periodic(a - u, self.len).min(wrap_periodic(u - b, self.len))
        } else if u < a {
            a - u
        } else {
            u - b
        }
    }
}

/// `x.rem_euclid(len)`, bit for bit, without the division where `x` is less than one
/// period outside `[0, len)`, as every coordinate a plan reads is (`fmod` was most of a
/// plan's pass over the particles). Below 0 `rem_euclid` adds `len` to `x % len = x`; from
/// `len` to `2 len`, `x - len` is exact (Sterbenz), as `fmod` is.
#[inline]
fn wrap_periodic(x: f64, len: f64) -> f64 {
    if (0.0..len).contains(&x) {
        x
    } else if x < 0.0 && x > -len {
        x + len
    } else if x >= len && x < 2.0 * len {
        x - len
    } else {
        x.rem_euclid(len)
    }
}

/// One sector's part of a round: whom it simulates and what each own particle may move.
struct Plan {
    own: Vec<u32>,
    /// Whether each particle is one of `own`.
    is_own: Vec<bool>,
    /// Own and halo particles: what the sector must simulate.
    mask: Vec<bool>,
    /// What a fresh build of the sector simulates: the halo and a margin, so that the
    /// models can be kept across windows while particles drift.
    build_mask: Vec<bool>,
    /// Displacement allowance of each own particle (same order as `own`); none is below
    /// the round's δ.
    allowance: Vec<f64>,
    /// The largest speed of an own particle at the boundary.
    speed_max: f64,
}

/// Sector `k`'s part of a round from the committed state: its own particles (by their
/// positions at the boundary) with their displacement allowances, its halo and what a
/// fresh build holds.
fn plan_sector(state: &TpsState, s: &Slabs, delta: f64, halo: f64, k: usize) -> Plan {
    let n = state.particles.len();
    let t_w = state.t;
    let mut plan = Plan {
        own: Vec::new(),
        is_own: vec![false; n],
        mask: vec![false; n],
        build_mask: vec![false; n],
        allowance: Vec::new(),
        speed_max: 0.0,
    };
    let mut v2_max = 0.0f64;
    for (i, p) in state.particles.iter().enumerate() {
        if !p.present {
            continue;
        }
        let u = s.coord(p.traj.at(t_w));
        if s.owner(u) == k {
            plan.own.push(i as u32);
            plan.is_own[i] = true;
            plan.mask[i] = true;
            let d = s.depth(u, k);
            plan.allowance.push(delta + (d - halo).max(0.0));
            v2_max = v2_max.max(p.traj.v.length_squared());
        } else {
            let d = s.distance_to(u, k);
            plan.mask[i] = d <= halo;
            plan.build_mask[i] = d <= BUILD_MARGIN * halo;
        }
    }
    // Tether partners always come along, however far a tether stretched.
    for &i in &plan.own {
        for l in &state.particles[i as usize].links {
            if let super::msg::TetherEnd::Particle(j) = l.tether.other {
                plan.mask[j as usize] = true;
            }
        }
    }
    for (b, &m) in plan.build_mask.iter_mut().zip(&plan.mask) {
        *b |= m;
    }
    plan.speed_max = v2_max.sqrt();
    plan
}

/// A trajectory update: particle, time, new trajectory, still present.
type Update = (u32, Time, Trajectory, bool);

/// What the responder of a sector's models told the world during a window.
#[derive(Default)]
struct Recorder {
    responder: u32,
    records: Vec<(Time, PhysicsRecord)>,
    /// Trajectory updates (particle, time, new trajectory, still present), in order.
    updates: Vec<Update>,
    /// Tether changes, per particle end.
    links: Vec<bonds::LinkUpdate>,
}

impl Observer<Msg> for Recorder {
    fn on_output(&mut self, t: Time, model: u32, _port: PortId, msg: &Msg) {
        if model != self.responder {
            return;
        }
        match msg {
            Msg::Physics(r) => self.records.push((t, *r)),
            Msg::Response(r) => self.updates.push((r.id, t, r.traj, r.present)),
            Msg::Tether(c) => bonds::log(&mut self.links, t, c),
            _ => {}
        }
    }
}

/// One sector's TPS models, built from the committed state.
struct SectorSim {
    sim: Simulator<Msg>,
    responder: usize,
    ri: Option<usize>,
    rec: Recorder,
    /// Halo copies re-synchronised at `synced_at`; their trajectory updates there are the
    /// engine's, not physics, and stay out of the histories.
    synced: Vec<u32>,
    synced_at: Time,
    /// How many of `synced` had their tethers or affinity set, how many were taken in,
    /// and how many let go.
    synced_bonds: usize,
    joined: usize,
    dropped: usize,
    /// Transitions and stale predictions already added to the run's totals: kept models
    /// carry their kernel's running counts from window to window.
    counted: (u64, u64),
    /// Particles the window's scheduled inputs change (an affinity regained changes no
    /// trajectory and makes no record, so snapshots and commits must be told).
    touched: Vec<u32>,
    /// The models as they stood at this window's start (synchronised, before the window's
    /// scheduled inputs), or models to free on the sector's own thread.
    spare: Option<Box<SectorSim>>,
    /// A fork waiting to be re-run to this boundary, where a failed window committed up to.
    catch_up: Option<Time>,
    /// Models that ran past the committed boundary and are not to be kept: the next
    /// window rebuilds, into their buffers, on the sector's own thread.
    spent: bool,
    /// A spent model set (a failed or re-run window's models) whose buffers the next fork
    /// writes into.
    reuse: Option<Box<SectorSim>>,
    /// The boundary at which every copy in these models last equalled the committed state
    /// (built or re-synchronised there), and the particles the models changed since: with
    /// the commit's changed particles, all that can differ at the next boundary (with
    /// repeats).
    matched: Option<Time>,
    dirty: Vec<u32>,
    /// Set when the whole of the last window was committed from these models: their own
    /// particles then, which are the committed ones (the re-synchronisation skips them).
    committed_own: Option<Vec<bool>>,
    /// Which particles these models hold: the responder's `present` flags, kept here
    /// from the logs (a particle leaves or enters only with a trajectory update), so that
    /// a window need not read every particle of the system to know.
    present: Vec<bool>,
}

/// A sector's part of committing a whole window, prepared on its own thread: its own
/// records in canonical order, the physics events it simulated on halo copies, and its own
/// particles that changed, as they stand at the window's end.
#[derive(Default)]
struct CommitPart {
    records: Vec<(Time, PhysicsRecord)>,
    halo_events: u64,
    changed: Vec<(u32, super::responder::Particle, Option<super::ri::RiStream>)>,
}

impl SectorSim {
    fn build(system: &System, state: &TpsState, mask: Option<&[bool]>) -> Result<Self, String> {
        let root = system.build_from_state("TPS", [1, 1, 1], state, mask)?;
        let flat = root.flatten().map_err(|e| e.to_string())?;
        let (responder, ri) = super::state::locate(&flat);
        let responder = responder.ok_or("no responder")?;
        let mut sim =
            Simulator::from_flat(flat, Engine::Sequential, state.t).map_err(|e| e.to_string())?;
        sim.set_livelock_bound(TPS_LIVELOCK_BOUND);
        let present = sim
            .model::<Responder>(responder)
            .ok_or("responder index")?
            .particles()
            .iter()
            .map(|p| p.present)
            .collect();
        Ok(SectorSim {
            sim,
            responder,
            ri,
            rec: Recorder {
                responder: responder as u32,
                ..Recorder::default()
            },
            synced: Vec::new(),
            synced_at: Time::INFINITY,
            synced_bonds: 0,
            joined: 0,
            dropped: 0,
            counted: (0, 0),
            touched: Vec::new(),
            spare: None,
            catch_up: None,
            spent: false,
            reuse: None,
            matched: None,
            dirty: Vec::new(),
            committed_own: None,
            present,
        })
    }

    /// A deep copy of these models standing where they stand (see
    /// [`Simulator::try_fork`]); an error names a model that cannot fork.
    fn fork(&self) -> Result<SectorSim, String> {
        Ok(SectorSim {
            sim: self.sim.try_fork().map_err(|e| e.to_string())?,
            responder: self.responder,
            ri: self.ri,
            rec: Recorder {
                responder: self.rec.responder,
                records: self.rec.records.clone(),
                updates: self.rec.updates.clone(),
                links: self.rec.links.clone(),
            },
            synced: self.synced.clone(),
            synced_at: self.synced_at,
            synced_bonds: self.synced_bonds,
            joined: self.joined,
            dropped: self.dropped,
            counted: self.counted,
            touched: self.touched.clone(),
            spare: None,
            catch_up: None,
            spent: false,
            reuse: None,
            matched: self.matched,
            dirty: self.dirty.clone(),
            committed_own: None,
            present: self.present.clone(),
        })
    }

    /// [`Self::fork`] into `dst`, a spent model set, reusing its buffers (no allocation and
    /// no page faults where the sizes fit): the same models as a fresh fork.
    fn fork_into(&self, dst: &mut SectorSim) -> Result<(), String> {
        self.sim
            .try_fork_into(&mut dst.sim, &mut copy_model)
            .map_err(|e| e.to_string())?;
        dst.responder = self.responder;
        dst.ri = self.ri;
        dst.rec.responder = self.rec.responder;
        dst.rec.records.clone_from(&self.rec.records);
        dst.rec.updates.clone_from(&self.rec.updates);
        dst.rec.links.clone_from(&self.rec.links);
        dst.synced.clone_from(&self.synced);
        dst.synced_at = self.synced_at;
        dst.synced_bonds = self.synced_bonds;
        dst.joined = self.joined;
        dst.dropped = self.dropped;
        dst.counted = self.counted;
        dst.touched.clone_from(&self.touched);
        dst.matched = self.matched;
        dst.dirty.clone_from(&self.dirty);
        dst.committed_own = None;
        dst.present.clone_from(&self.present);
        dst.spare = None;
        dst.catch_up = None;
        dst.spent = false;
        dst.reuse = None;
        Ok(())
    }

    /// A fork taken at a failed window's start, re-run to `b`, the boundary the window
    /// committed up to. Deterministic, so it makes exactly the failed run's steps before
    /// `b` and stands where those models stood at `b`: its own particles are the committed
    /// ones, its halo copies what the failed run had, to be re-synchronised like kept
    /// models'. `None` if an event is due exactly at `b` (its order against the
    /// re-synchronisation would differ from the sequential run's): then a rebuild.
    fn caught_up(mut self, b: Time) -> Result<Option<SectorSim>, String> {
        self.run_before(b).map_err(|e| e.to_string())?;
        if self.sim.next_time() <= b {
            return Ok(None);
        }
        // The failed window's commit counted these steps already, and its logs are
        // not this window's; what the steps changed may differ from the commit.
        self.note_dirty();
        self.counted = (
            self.sim.stats().transitions(),
            self.responder().stats().stale,
        );
        self.rec.records.clear();
        self.rec.updates.clear();
        self.rec.links.clear();
        self.synced.clear();
        self.touched.clear();
        Ok(Some(self))
    }

    /// Transitions and stale predictions since the last call.
    fn take_counts(&mut self) -> (u64, u64) {
        let now = (
            self.sim.stats().transitions(),
            self.responder().stats().stale,
        );
        let d = (now.0 - self.counted.0, now.1 - self.counted.1);
        self.counted = now;
        d
    }

    /// The states at boundary `t` (the models stand there) of the own particles that
    /// changed since update `from` and record `from_record` of this window's logs: a
    /// particle's trajectory, counter, image and RI stream change only with a trajectory
    /// update, its tethers only with an attachment or detachment record, so this is an undo
    /// log in reverse, O(changes) instead of O(particles) per stage. (An input that changes
    /// a particle otherwise, as the PNT's affinity switch does, must name it in a record
    /// before it may reach a window.)
    fn snapshot(&self, t: Time, own: &[bool], from: (usize, usize)) -> Snapshot {
        let parts = self.responder().particles();
        let records = self.rec.records.len();
        let mut ids: Vec<u32> = self.rec.updates[from.0..]
            .iter()
            .map(|u| u.0)
            .chain(self.rec.records[from.1..].iter().flat_map(|r| r.1.ids))
            .chain(self.touched.iter().copied())
            .filter(|&i| i != NONE && own[i as usize])
            .collect();
        ids.sort_unstable();
        ids.dedup();
        let streams = super::state::ri_streams(&self.sim, self.ri);
        Snapshot {
            t,
            changed: ids
                .into_iter()
                .map(|i| {
                    let st = streams.as_ref().map(|st| st[i as usize]);
                    (i, parts[i as usize].clone(), st)
                })
                .collect(),
            records,
        }
    }

    /// The particles these models changed in their last run, added to `dirty`, and who
    /// they hold now.
    fn note_dirty(&mut self) {
        let rec = &self.rec;
        for u in &rec.updates {
            self.present[u.0 as usize] = u.3;
        }
        debug_assert!(self
            .responder()
            .particles()
            .iter()
            .zip(&self.present)
            .all(|(p, &h)| p.present == h));
        let rec = &self.rec;
        self.dirty.extend(rec.updates.iter().map(|u| u.0));
        self.dirty.extend(
            rec.records
                .iter()
                .flat_map(|r| r.1.ids)
                .filter(|&i| i != NONE),
        );
        self.dirty.extend(self.touched.iter().copied());
    }

    /// Sets every present copy that differs from `state` to it, takes in every particle
    /// the plan's halo or build set names that these models lack and lets go of the
    /// copies neither names (without `take_in`, neither: a missing halo
    /// particle returns false), at boundary `state.t`; the models
    /// then stand as models built there over the particles they hold. False (nothing done)
    /// if a copy's tethers disagree with its partner's, which no sync mends.
    /// `changed` is the last commit's: the boundary it started from and the particles it
    /// changed. If the models matched the state at that boundary, only those particles and
    /// the models' own changes since can differ, and only they are compared; else all.
    fn sync_to(
        &mut self,
        state: &TpsState,
        changed: &Option<(Time, Vec<u32>)>,
        plan: &Plan,
        take_in: bool,
    ) -> Result<bool, String> {
        // Only present copies can differ, and of those not the own particles of a window
        // committed whole from these models.
        let own = self.committed_own.take();
        let present = &self.present;
        let may_differ =
            |i: u32| present[i as usize] && !own.as_ref().is_some_and(|o| o[i as usize]);
        let candidates: Option<Vec<u32>> = match (self.matched, changed) {
            (Some(m), Some((from, ids))) if m == *from => {
                let mut c: Vec<u32> = self
                    .dirty
                    .iter()
                    .chain(ids)
                    .copied()
                    .filter(|&i| may_differ(i))
                    .collect();
                c.sort_unstable();
                c.dedup();
                Some(c)
            }
            _ => None,
        };
        let parts = self.responder().particles();
        let all = (0..parts.len() as u32).filter(|&i| may_differ(i));
        let ids: Box<dyn Iterator<Item = u32> + '_> = match &candidates {
            Some(c) => Box::new(c.iter().copied()),
            None => Box::new(all),
        };
        let mut msgs = Vec::new();
        // Copies at the far end of a tether that changed: they changed too, and must be
        // set in the same bag, or the two ends would disagree.
        let mut partners = Vec::new();
        let mut bonds_set = 0;
        for i in ids {
            let (mine, truth) = (&parts[i as usize], &state.particles[i as usize]);
            if !truth.present {
                // It left the system (an escape) in its owner's history, not in this
                // copy's: only letting it go mends that (below).
                if !take_in {
                    return Ok(false);
                }
                continue;
            }
            let same_bonds = bonds::same_bonds(mine, truth);
            if !same_bonds {
                partners.extend(bonds::partners_of_changes(mine, truth));
                bonds_set += 1;
            }
            let same = same_bonds
                && mine.counter == truth.counter
                && mine.image == truth.image
                && same_trajectory(&mine.traj, &truth.traj);
            if !same {
                msgs.push(sync_state(i, truth, true, None));
            }
        }
        // Particles the plan needs and these models lack (drifted in from beyond the
        // build's margin) join with their owners' states and impulse streams, and so do
        // those a fresh build would hold beyond the halo: the margin is what keeps the
        // error front from the models' edge off the halo copies, and kept models whose
        // margin wore thin as particles drifted failed their windows sooner. Copies a
        // fresh build would not hold are let go, so the models hold what a fresh build
        // would and no more (an own particle's tether partners are in the halo).
        let mut joined = Vec::new();
        let mut dropped = Vec::new();
        for (i, truth) in state.particles.iter().enumerate() {
            let wanted = plan.mask[i] || plan.build_mask[i];
            if self.present[i] && !wanted && take_in {
                dropped.push(i as u32);
                continue;
            }
            if wanted && !self.present[i] && truth.present {
                if !take_in {
                    if plan.mask[i] {
                        return Ok(false);
                    }
                    continue;
                }
                joined.push(i as u32);
                msgs.push(sync_state(i as u32, truth, true, state.ri.get(i).copied()));
            }
        }
        msgs.sort_unstable_by_key(|m| m.id);
        let synced = |j: u32| msgs.binary_search_by_key(&j, |m| m.id).is_ok();
        if partners
            .iter()
            .any(|&j| parts[j as usize].present && !synced(j))
        {
            // A tether's two ends disagree about it: not a state a sync can mend.
            return Ok(false);
        }
        if !dropped.is_empty() {
            msgs.retain(|m| dropped.binary_search(&m.id).is_err());
            for &i in &dropped {
                msgs.push(sync_state(i, &parts[i as usize], false, None));
            }
            msgs.sort_unstable_by_key(|m| m.id);
        }
        for &j in &joined {
            self.present[j as usize] = true;
        }
        for &j in &dropped {
            self.present[j as usize] = false;
        }
        self.synced = msgs.iter().map(|m| m.id).collect();
        self.synced_bonds = bonds_set;
        self.joined = joined.len();
        self.dropped = dropped.len();
        self.synced_at = state.t;
        for m in msgs {
            self.sim
                .inject(
                    state.t,
                    super::build::tps_port::IN_SYNC_PORT,
                    Msg::Sync(Box::new(m)),
                )
                .map_err(|e| e.to_string())?;
        }
        Ok(true)
    }

    /// This window's trajectory updates, without the engine's re-synchronisations.
    fn take_updates(&mut self) -> Vec<Update> {
        let mut log = std::mem::take(&mut self.rec.updates);
        if !self.synced.is_empty() {
            let (at, synced) = (self.synced_at, &self.synced);
            log.retain(|u| !(u.1 == at && synced.binary_search(&u.0).is_ok()));
        }
        self.synced.clear();
        log
    }

    /// This window's part of the commit if the whole window is committed (see
    /// [`CommitPart`]): `by_particle` is the window's trajectory updates grouped by
    /// particle, `first` its index ([`index_updates`]).
    fn commit_part(&self, plan: &Plan, by_particle: &[Update], first: &[u32]) -> CommitPart {
        let mut part = CommitPart::default();
        // Particles a record names (a tether made or broken changes no trajectory), and
        // those the window's inputs changed.
        let mut ids: Vec<u32> = self.touched.clone();
        for &(t, rec) in &self.rec.records {
            ids.extend(rec.ids.iter().filter(|&&i| i != NONE));
            if plan.is_own[rec.ids[0] as usize] {
                part.records.push((t, rec));
            } else if rec.kind.is_physics() {
                part.halo_events += 1;
            }
        }
        // A stable sort keeps the causal order of records with equal keys.
        part.records.sort_by_key(|(t, r)| (*t, r.kind, r.ids));
        // Changed: an own particle with a trajectory update or named by a record; the
        // others are as the window found them. (Few are named without an update.)
        let updated = |i: u32| first[i as usize] != first[i as usize + 1];
        ids.retain(|&i| plan.is_own[i as usize] && !updated(i));
        ids.sort_unstable();
        ids.dedup();
        ids.extend(updated_particles(by_particle).filter(|&i| plan.is_own[i as usize]));
        let parts = self.responder().particles();
        let streams = super::state::ri_streams(&self.sim, self.ri);
        part.changed = ids
            .into_iter()
            .map(|i| {
                let st = streams.as_ref().map(|st| st[i as usize]);
                (i, parts[i as usize].clone(), st)
            })
            .collect();
        part
    }

    /// One step, as [`super::run::TpsRun::step`] takes it: a livelock explained in physics
    /// terms by the records of its instant, a collapse the responder saw reported.
    fn step(&mut self) -> Result<(), DevsError> {
        if let Err(e) = self.sim.step(&mut self.rec) {
            let t = self.sim.now();
            let at = self.rec.records.iter().filter(|r| r.0 == t).map(|r| &r.1);
            return Err(super::observe::explain_livelock(
                e,
                at,
                self.responder().world(),
            ));
        }
        self.responder().check_collapse(self.sim.stats().steps)
    }

    /// Runs every step before `t`.
    fn run_before(&mut self, t: Time) -> Result<(), DevsError> {
        while self.sim.next_time() < t {
            self.step()?;
        }
        Ok(())
    }

    /// Runs every step before `t`, unless the window's log grows past `budget` records
    /// first: then it finishes the current instant and returns the boundary after it.
    fn run_before_within(&mut self, t: Time, budget: usize) -> Result<Option<Time>, DevsError> {
        while self.sim.next_time() < t {
            if self.rec.records.len() >= budget {
                let now = self.sim.now();
                while self.sim.next_time() == now {
                    self.step()?;
                }
                return Ok(Some(now.next_up()));
            }
            self.step()?;
        }
        Ok(None)
    }

    fn responder(&self) -> &Responder {
        self.sim
            .model::<Responder>(self.responder)
            .expect("responder index")
    }

    fn export(&self, t: Time) -> TpsState {
        super::state::export(&self.sim, self.responder, self.ri, t)
    }
}

/// Copies a TPS model over its counterpart of the same type in place (`Clone::clone_from`,
/// which the big models implement field by field to keep their buffers); false for a pair
/// it does not know, which the kernel then forks afresh.
fn copy_model(src: &dyn Atomic<Msg>, dst: &mut dyn Atomic<Msg>) -> bool {
    fn copy<T: Clone + 'static>(src: &dyn Atomic<Msg>, dst: &mut dyn Atomic<Msg>) -> bool {
        match (
            src.as_any().downcast_ref::<T>(),
            dst.as_any_mut().downcast_mut::<T>(),
        ) {
            (Some(s), Some(d)) => {
                d.clone_from(s);
                true
            }
            _ => false,
        }
    }
    copy::<Subvolume>(src, dst)
        || copy::<Responder>(src, dst)
        || copy::<Tracker>(src, dst)
        || copy::<RandomImpulseGenerator>(src, dst)
}

/// Earliest time at which the displacement of a particle that started the window at
/// `start` (boundary `t_w`) along `segments` (its trajectories in order, the first one in
/// force at `t_w`, each with the time it took over) exceeds `allowance`, checked up to `t_e`.
fn displacement_failure(
    world: &World,
    start: DVec3,
    t_w: Time,
    t_e: Time,
    segments: &[(Time, Trajectory)],
    allowance: f64,
) -> Option<Time> {
    for (k, &(from, traj)) in segments.iter().enumerate() {
        let from = from.max(t_w);
        let to = segments.get(k + 1).map_or(t_e, |s| s.0);
        let end = world.separation(start, traj.at(to));
        if end.length_squared() <= allowance * allowance {
            continue;
        }
        // |a + v s| = allowance on this segment; the distance is convex in s, within the
        // allowance at the segment's start and beyond it at its end: one root in between.
        let a = world.separation(start, traj.at(from));
        let v = traj.v;
        let vv = v.length_squared();
        let av = a.dot(v);
        let c = a.length_squared() - allowance * allowance;
        let s = if vv > 0.0 && c < 0.0 {
            let disc = (av * av - vv * c).max(0.0);
            // c < 0: the larger root is positive; written without cancellation.
            let q = -av - disc.sqrt().copysign(av);
            let r1 = q / vv;
            let r2 = c / q;
            r1.max(r2).max(0.0)
        } else {
            0.0
        };
        return Some(from.plus(s).min(to));
    }
    None
}

/// Particles of `by_u` (sorted by slab coordinate) within `range` of `u` along the axis,
/// periodic images included.
fn candidates<'a>(
    by_u: &'a [(f64, u32)],
    u: f64,
    range: f64,
    slabs: &Slabs,
) -> impl Iterator<Item = u32> + 'a {
    let span = |lo: f64, hi: f64| {
        let a = by_u.partition_point(|e| e.0 < lo);
        let b = by_u.partition_point(|e| e.0 <= hi);
        by_u[a..b.max(a)].iter().map(|e| e.1)
    };
    let (lo, hi) = (u - range, u + range);
    let wrap = slabs.periodic && 2.0 * range < slabs.len;
    let all = slabs.periodic && !wrap;
    let main = if all {
        span(f64::NEG_INFINITY, f64::INFINITY)
    } else {
        span(lo, hi)
    };
    let below = if wrap && lo < 0.0 {
        span(lo + slabs.len, f64::INFINITY)
    } else {
        span(1.0, 0.0)
    };
    let above = if wrap && hi >= slabs.len {
        span(f64::NEG_INFINITY, hi - slabs.len)
    } else {
        span(1.0, 0.0)
    };
    main.chain(below).chain(above)
}

/// The largest distance from `start` along `segments` up to `t_e`: the distance is convex
/// on each segment, so its largest value is at a segment's end.
fn max_displacement(
    world: &World,
    start: DVec3,
    t_e: Time,
    segments: &[(Time, Trajectory)],
) -> f64 {
    let mut d2: f64 = 0.0;
    for (k, &(_, traj)) in segments.iter().enumerate() {
        let to = segments.get(k + 1).map_or(t_e, |s| s.0);
        d2 = d2.max(world.separation(start, traj.at(to)).length_squared());
    }
    d2.sqrt()
}

/// What one sector found in a window.
struct Speculation {
    sim: SectorSim,
    /// Update indices of each simulated particle: `updates[first[i]..first[i + 1]]` in the
    /// log sorted by particle.
    by_particle: Vec<Update>,
    first: Vec<u32>,
    /// Tether changes, by particle.
    links: bonds::LinkIndex,
    /// Halo copies re-synchronised at the window's start, of them those whose tethers or
    /// affinity were set, and those taken in and those let go.
    synced: (usize, usize, usize, usize),
    /// CPU seconds the sector's thread spent on the window, and of them on running it.
    cpu: f64,
    cpu_run: f64,
    cpu_fork: f64,
    /// Seconds spent building the models, and then running them (snapshots included).
    built: f64,
    ran: f64,
    /// Seconds spent forking the models and freeing spent ones, and re-running a fork.
    forked: f64,
    caught: f64,
    /// Seconds re-synchronising kept models (of `built`), indexing the logs and checking
    /// displacements after the run, and the whole task.
    sync: f64,
    indexed: f64,
    task: f64,
    /// Seconds making the sector's plan.
    planning: f64,
    rebuilt: bool,
    /// The models are a fork re-run to this window's start after a failure.
    resumed: bool,
    /// The particles the models held at the window's start.
    present: Vec<bool>,
    snapshots: Vec<Snapshot>,
    /// Where the sector stopped short of the window's end, its log full.
    stopped: Option<Time>,
    /// Each own particle's largest displacement from its place at the window's start.
    disp: Vec<(u32, f64)>,
    /// Instead of `disp`, one bound on every own particle's displacement, where that bound
    /// is within the smallest allowance (no own particle can have exceeded its own).
    disp_bound: Option<f64>,
    /// Own particles that went beyond their allowance, and when.
    violators: Vec<(u32, Time)>,
    /// The sector's plan, when it made it (the window's first run).
    plan: Option<Plan>,
    part: CommitPart,
}

/// How a successful window grows the next one. At N = 97 556, η = 0.4 (1e6 events),
/// growing by 2% and aiming at 0.4 of the mean horizon failed 0.095 of the windows against
/// 0.155 with 5% and 0.5, and built sector models 10.3 s against 13.5 s.
const WINDOW_GROWTH: f64 = 1.02;
/// What fraction of the running mean failure horizon a window aims at after a failure.
/// With forks a failure costs a re-run of the fork, not a rebuild, but aiming further
/// did not pay: at N = 97 556 (build margin 1.6, 1e6 events) aims 0.4, 0.6, 0.8 simulated
/// 1.23, 1.25, 1.29 M events in 81, 74, 60 windows, discarding 4%, 7%, 11% of the run.
const WINDOW_AIM: f64 = 0.4;

/// How far past the estimated time of an event target a window may run: a little, so that
/// the target usually falls inside the window rather than just beyond it.
const TARGET_REACH: f64 = 1.05;

/// The shortest window, as a fraction of the controller's, that the estimate of an event
/// target's time may make.
const TARGET_FLOOR: f64 = 0.25;

/// Whether kept models take in the particles a plan needs that they lack (else they are
/// rebuilt), unless [`SectorOptions::take_in`] says. On: it spares pnt-large nearly all its
/// rebuilds. (It needs each tether break tied to its tether: otherwise, in the long PNT
/// set at seed 27 and 4 threads, a stale break of a halo copy's discarded history, whose
/// serial the committed history makes again, breaks the new tether; a break fires only
/// for the tether it was drawn for, see `Responder::internal`.) The machinery is tested on its own
/// too (`a_synchronised_model_runs_as_a_fresh_build`).
pub const TAKE_IN_MISSING: bool = true;

/// How far beyond its halo a fresh build of a sector's models reaches, in halo widths.
/// The margin lets kept models (and forks) serve later windows while particles drift, and
/// it delays the error front from the models' edge, so windows last longer: at N = 97 556,
/// η = 0.4, 1e6 events, margins 1.25, 1.6, 2.0 ran 152, 74, 39 windows (forks, aim 0.6)
/// with 10, 1, 1 rebuilds for halo fractions 0.14, 0.18, 0.25.
const BUILD_MARGIN: f64 = 1.6;

/// The displacement allowance δ in units of the reach. A thinner halo (`reach + 2δ`) costs
/// less redundant work but shortens the failure horizon, so windows are shorter and fail
/// more often per unit time, each failure costing a rebuild. At N = 97 556, η = 0.4, 1e6
/// events: δ = 0.25, 0.35, 0.5, 0.75 simulated 1.15, 1.17, 1.37, 1.37 M events (halo
/// fractions 0.12, 0.15, 0.18, 0.23) with 17, 12, 10, 9 model builds per sector, and the
/// sectors' threads used 18.9, 17.2, 19.6, 19.3 CPU seconds.
pub const DEFAULT_DELTA: f64 = 0.35;

/// Stages of a window: snapshots are taken at the boundaries between them.
const STAGES: usize = 8;

/// A sector's own particles at a boundary inside a window: those that changed since the
/// previous snapshot (or the window's start), with their RI streams.
struct Snapshot {
    t: Time,
    changed: Vec<(u32, super::responder::Particle, Option<super::ri::RiStream>)>,
    /// How many of the sector's records came before the boundary.
    records: usize,
}

impl Speculation {
    fn history(&self, i: u32) -> &[Update] {
        let (a, b) = (self.first[i as usize], self.first[i as usize + 1]);
        &self.by_particle[a as usize..b as usize]
    }
}

/// Groups a sector's update log by particle (a counting sort, so each particle's updates
/// stay in order) and indexes it.
fn index_updates(n: usize, log: Vec<Update>) -> (Vec<Update>, Vec<u32>) {
    let mut first = vec![0u32; n + 1];
    for u in &log {
        first[u.0 as usize + 1] += 1;
    }
    for i in 0..n {
        first[i + 1] += first[i];
    }
    let Some(&fill) = log.first() else {
        return (log, first);
    };
    let mut next = first.clone();
    let mut out = vec![fill; log.len()];
    for u in log {
        let slot = &mut next[u.0 as usize];
        out[*slot as usize] = u;
        *slot += 1;
    }
    (out, first)
}

/// The `sync` input that sets particle `id` to state `p` (with its impulse stream `ri`
/// when it is taken in), or, with `present` false, lets the copy go (its links with it).
fn sync_state(
    id: u32,
    p: &super::responder::Particle,
    present: bool,
    ri: Option<super::ri::RiStream>,
) -> super::msg::SyncState {
    super::msg::SyncState {
        id,
        present,
        traj: p.traj,
        counter: p.counter,
        image: p.image,
        links: if present {
            p.links.clone()
        } else {
            Default::default()
        },
        affinity: p.affinity,
        ri,
    }
}

/// The particles of an update log grouped by particle ([`index_updates`]), each once.
fn updated_particles(by_particle: &[Update]) -> impl Iterator<Item = u32> + '_ {
    by_particle
        .iter()
        .enumerate()
        .filter(|&(k, u)| k == 0 || by_particle[k - 1].0 != u.0)
        .map(|(_, u)| u.0)
}

/// Bit-for-bit equality of two trajectories.
fn same_trajectory(a: &Trajectory, b: &Trajectory) -> bool {
    a.t0 == b.t0
        && a.x0.to_array().map(f64::to_bits) == b.x0.to_array().map(f64::to_bits)
        && a.v.to_array().map(f64::to_bits) == b.v.to_array().map(f64::to_bits)
}

/// The first time two histories of one particle differ (`INFINITY` if they agree).
fn divergence(a: &[Update], b: &[Update]) -> Time {
    let same = |x: &Update, y: &Update| x.1 == y.1 && x.3 == y.3 && same_trajectory(&x.2, &y.2);
    for k in 0..a.len().max(b.len()) {
        match (a.get(k), b.get(k)) {
            (Some(x), Some(y)) if same(x, y) => continue,
            (Some(x), Some(y)) => return x.1.min(y.1),
            (Some(x), None) | (None, Some(x)) => return x.1,
            (None, None) => unreachable!(),
        }
    }
    Time::INFINITY
}

/// Per sector, the copies it holds of other sectors' particles whose trajectory or tether
/// history left their owner's before `t_e`, with the time they did, in id order. Only a
/// particle with a change somewhere can have such a copy.
fn diverged_copies(specs: &[Speculation], owner: &[u32], t_e: Time) -> Vec<Vec<(u32, Time)>> {
    let mut ids: Vec<u32> = specs
        .iter()
        .flat_map(|s| updated_particles(&s.by_particle).chain(s.links.particles()))
        .collect();
    ids.sort_unstable();
    ids.dedup();
    let mut diverged = vec![Vec::new(); specs.len()];
    for i in ids {
        let o = owner[i as usize];
        if o == NONE {
            continue;
        }
        let truth = &specs[o as usize];
        for (k, s) in specs.iter().enumerate() {
            if k == o as usize || !s.present[i as usize] {
                continue;
            }
            let div =
                divergence(s.history(i), truth.history(i)).min(s.links.divergence(&truth.links, i));
            if div < t_e {
                diverged[k].push((i, div));
            }
        }
    }
    diverged
}

/// When copy `i` left its owner's history, from one sector's [`diverged_copies`] list.
fn divergence_of(list: &[(u32, Time)], i: u32) -> Time {
    list.binary_search_by_key(&i, |e| e.0)
        .map_or(Time::INFINITY, |k| list[k].1)
}

/// Each own particle's largest displacement in the window (the sectors' displacement
/// checks, or where a sector skipped them, its bound), by particle; 0 for the rest.
fn own_displacements(specs: &[Speculation], owner: &[u32]) -> Vec<f64> {
    let mut disp = vec![0.0f64; owner.len()];
    for (k, s) in specs.iter().enumerate() {
        for &(i, d) in &s.disp {
            disp[i as usize] = d;
        }
        if let Some(b) = s.disp_bound {
            for (d, &o) in disp.iter_mut().zip(owner) {
                if o as usize == k {
                    *d = b;
                }
            }
        }
    }
    disp
}

/// One particle's entry of [`own_displacements`], without the pass over every particle
/// (a sector's `disp` lists its own particles in id order).
fn own_displacement(specs: &[Speculation], owner: &[u32], i: u32) -> f64 {
    let o = owner[i as usize];
    if o == NONE {
        return 0.0;
    }
    let s = &specs[o as usize];
    s.disp_bound.unwrap_or_else(|| {
        s.disp
            .binary_search_by_key(&i, |e| e.0)
            .map_or(0.0, |k| s.disp[k].1)
    })
}

/// What every sector of a window shares: the committed state at the window's start (the
/// last commit), the plans, and what to run.
struct RoundInput {
    system: Arc<System>,
    state: Arc<TpsState>,
    /// The plans, for a re-run of what was validated; else each sector makes its own.
    plans: Option<Arc<Vec<Plan>>>,
    slabs: Slabs,
    delta: f64,
    halo: f64,
    /// The last commit's starting boundary and changed particles (see `SectorSim::sync_to`).
    changed: Arc<Option<(Time, Vec<u32>)>>,
    /// Inputs an upper hierarchy scheduled (kinase recoveries), by time.
    inputs: Arc<Vec<(Time, Msg)>>,
    /// A re-run to t*: in forks of the validated models, or in models rebuilt over the
    /// particle sets they held.
    replay: Option<Replay>,
    t_e: Time,
    check: bool,
    /// Whether each sector forks its models at the window's start.
    fork: bool,
    /// Whether kept models take in the particles the plan needs that they lack.
    take_in: bool,
}

/// How a window that failed before its first snapshot is run again to its t*.
enum Replay {
    /// In the forks taken at the window's start (the tasks carry them).
    Forks,
    /// In models rebuilt over the particle sets the validated models held.
    Rebuild(Vec<Vec<bool>>),
}

/// One sector's work in a window, as a worker takes it from the board.
struct SectorTask {
    round: Arc<RoundInput>,
    k: usize,
    live: Option<SectorSim>,
}

/// The pool's job: part p works the sectors p, p + threads, ... of the open window.
struct SectorJob {
    board: devs_sync::Board<SectorTask, Result<Speculation, String>>,
}

impl devs_sync::Job for SectorJob {
    fn run(&self, part: usize, parts: usize) {
        for k in (part..self.board.slots()).step_by(parts) {
            if let Some((number, task)) = self.board.take(k) {
                // The task (and its hold on the shared state) ends before the post.
                let result = task.run();
                self.board.post(k, number, result);
            }
        }
    }
}

/// The calling thread's time on a CPU so far (Linux's schedstat; 0 where there is none):
/// on a shared machine, what a sector's work cost whatever the other processes took.
fn thread_cpu_seconds() -> f64 {
    std::fs::read_to_string("/proc/thread-self/schedstat")
        .ok()
        .and_then(|s| s.split_whitespace().next()?.parse::<u64>().ok())
        .map_or(0.0, |ns| ns as f64 * 1e-9)
}

impl SectorTask {
    fn run(self) -> Result<Speculation, String> {
        let cpu = thread_cpu_seconds();
        let clock = std::time::Instant::now();
        let mut spec = self.work()?;
        spec.task = clock.elapsed().as_secs_f64();
        spec.cpu = thread_cpu_seconds() - cpu;
        Ok(spec)
    }

    fn work(mut self) -> Result<Speculation, String> {
        let round = &*self.round;
        let (system, state) = (&*round.system, &*round.state);
        let (t_e, check) = (round.t_e, round.check);
        // The sector plans its own part of the window (in parallel with the others), unless
        // a re-run must simulate what was validated.
        let clock = std::time::Instant::now();
        let planned = round
            .plans
            .is_none()
            .then(|| plan_sector(state, &round.slabs, round.delta, round.halo, self.k));
        let planning = clock.elapsed().as_secs_f64();
        let plan = match (&planned, &round.plans) {
            (Some(p), _) => p,
            (None, Some(all)) => &all[self.k],
            (None, None) => unreachable!("planned when no plans are given"),
        };
        let mask: &[bool] = match &round.replay {
            Some(Replay::Rebuild(m)) => &m[self.k],
            _ => &plan.build_mask,
        };
        let n = state.particles.len();
        let t_w = state.t;
        let clock = std::time::Instant::now();
        // Spent models the coordinator handed back (last window's unused fork, or failed or
        // re-run models) are kept for the next fork to write into; one set, no more.
        let mut live = self.live.take();
        let mut reuse: Option<Box<SectorSim>> = None;
        if let Some(sim) = &mut live {
            reuse = sim.spare.take().or(sim.reuse.take());
            sim.reuse = None;
        }
        if let Some(r) = &mut reuse {
            r.spare = None;
            r.reuse = None;
        }
        let mut forked = clock.elapsed().as_secs_f64();
        // A fork of the last (failed) window's models first catches up to its commit.
        let clock = std::time::Instant::now();
        let resumed = live.as_ref().is_some_and(|s| s.catch_up.is_some());
        let live = match live {
            Some(mut sim) if resumed => {
                let b = sim.catch_up.take().expect("resumed");
                debug_assert_eq!(b, t_w);
                sim.caught_up(b)?
            }
            other => other,
        };
        let caught = clock.elapsed().as_secs_f64();
        let clock = std::time::Instant::now();
        // Kept models: every halo copy that differs from its owner's committed state is set
        // to it at the boundary (the commit of the last window, published in `round`), and
        // the plan's particles they lack are taken in. A re-run in a fork starts where the
        // fork was taken: synchronised already.
        let mut sync = 0.0;
        let kept = match live {
            Some(sim) if sim.spent => {
                reuse = reuse.or(Some(Box::new(sim)));
                None
            }
            Some(sim) if matches!(round.replay, Some(Replay::Forks)) => Some(sim),
            Some(mut sim) => {
                let clock = std::time::Instant::now();
                let ok = sim.sync_to(state, &round.changed, plan, round.take_in)?;
                sync = clock.elapsed().as_secs_f64();
                if ok {
                    Some(sim)
                } else {
                    reuse = reuse.or(Some(Box::new(sim)));
                    None
                }
            }
            None => None,
        };
        let (mut sim, rebuilt, synced) = match kept {
            Some(sim) => {
                let synced = (
                    sim.synced.len() - sim.dropped,
                    sim.synced_bonds,
                    sim.joined,
                    sim.dropped,
                );
                (sim, false, synced)
            }
            None => (
                SectorSim::build(system, state, Some(mask))?,
                true,
                (0, 0, 0, 0),
            ),
        };
        // What the last commit left is for the synchronisation just done, or for none.
        sim.committed_own = None;
        if !matches!(round.replay, Some(Replay::Forks)) {
            // Built or synchronised: every copy equals the committed state now.
            sim.matched = Some(t_w);
            sim.dirty.clear();
        }
        let built = clock.elapsed().as_secs_f64();
        // The fork stands before the window's scheduled inputs: whoever re-runs it gives
        // it those before the boundary it runs to.
        let clock = std::time::Instant::now();
        let cpu_fork = thread_cpu_seconds();
        if round.fork {
            sim.spare = match reuse {
                Some(mut dst) => sim.fork_into(&mut dst).ok().map(|()| dst),
                None => sim.fork().ok().map(Box::new),
            };
        } else {
            sim.reuse = reuse;
        }
        forked += clock.elapsed().as_secs_f64();
        let cpu_fork = thread_cpu_seconds() - cpu_fork;
        let clock = std::time::Instant::now();
        sim.touched = upper::inject_inputs(&mut sim.sim, &round.inputs, t_w, t_e)?;
        // Who is in these models: a re-run to t* must simulate exactly these.
        let present = sim.present.clone();
        let built = built + clock.elapsed().as_secs_f64();
        let clock = std::time::Instant::now();
        let cpu_run = thread_cpu_seconds();
        // Snapshots of the own particles at stage boundaries inside the window:
        // a window that fails later commits up to the last one before its t*
        // without running anything again.
        let mut snapshots = Vec::new();
        // A window whose log outgrows a few events per particle stops early (a
        // first window far too long for a stiff scene, say).
        let budget = if check {
            8 * present.iter().filter(|&&p| p).count() + 1024
        } else {
            usize::MAX
        };
        let mut stopped = None;
        let mut logged = (0, 0);
        if check {
            for k in 1..STAGES {
                let b = t_w.plus(t_e.since(t_w) * k as f64 / STAGES as f64);
                if b <= t_w || b >= t_e {
                    continue;
                }
                stopped = sim
                    .run_before_within(b, budget)
                    .map_err(|e| e.to_string())?;
                if stopped.is_some() {
                    break;
                }
                let from = logged;
                logged = (sim.rec.updates.len(), sim.rec.records.len());
                snapshots.push(sim.snapshot(b, &plan.is_own, from));
            }
        }
        if stopped.is_none() {
            stopped = sim
                .run_before_within(t_e, budget)
                .map_err(|e| e.to_string())?;
        }
        let t_end = stopped.unwrap_or(t_e);
        let ran = clock.elapsed().as_secs_f64();
        let cpu_run = thread_cpu_seconds() - cpu_run;
        let clock = std::time::Instant::now();
        sim.note_dirty();
        let log = sim.take_updates();
        let (by_particle, first) = index_updates(n, log);
        let links = bonds::LinkIndex::new(n, std::mem::take(&mut sim.rec.links));
        // This sector's part of committing the whole window, prepared here in parallel
        // with the other sectors: the coordinator only merges and hashes.
        let part = sim.commit_part(plan, &by_particle, &first);
        let mut spec = Speculation {
            sim,
            by_particle,
            first,
            links,
            built,
            ran,
            forked,
            caught,
            sync,
            indexed: 0.0,
            task: 0.0,
            planning,
            rebuilt,
            resumed: resumed && !rebuilt,
            synced,
            cpu: 0.0,
            cpu_run,
            cpu_fork,
            present,
            snapshots,
            stopped,
            disp: Vec::new(),
            disp_bound: None,
            violators: Vec::new(),
            plan: None,
            part,
        };
        // A particle's displacement is at most its path length, at most the window's largest
        // speed times its length: where that is within δ, every allowance holds.
        let bound = if check {
            let v2 = spec
                .by_particle
                .iter()
                .filter(|u| u.3 && plan.is_own[u.0 as usize])
                .map(|u| u.2.v.length_squared())
                .fold(0.0f64, f64::max);
            let bound = plan.speed_max.max(v2.sqrt()) * t_end.since(t_w);
            (bound * (1.0 + 1e-9) <= round.delta).then_some(bound)
        } else {
            None
        };
        spec.disp_bound = bound;
        if check && bound.is_none() {
            let world = &system.world;
            let mut segs = Vec::new();
            for (&i, &allow) in plan.own.iter().zip(&plan.allowance) {
                let p = &state.particles[i as usize];
                segs.clear();
                segs.push((p.traj.t0, p.traj));
                segs.extend(spec.history(i).iter().filter(|u| u.3).map(|u| (u.1, u.2)));
                let start = p.traj.at(t_w);
                let d = max_displacement(world, start, t_end, &segs);
                spec.disp.push((i, d));
                if d > allow {
                    if let Some(f) = displacement_failure(world, start, t_w, t_end, &segs, allow) {
                        spec.violators.push((i, f));
                    }
                }
            }
        }
        spec.indexed = clock.elapsed().as_secs_f64();
        spec.plan = planned;
        Ok(spec)
    }
}

/// The sector engine's counters as a checkpoint carries them, so that the figures of a
/// resumed run cover the whole run.
#[derive(Clone, Debug, Default, PartialEq, Serialize, serde::Deserialize)]
pub struct SectorCarry {
    stats: SectorStats,
    committed_sim_time: f64,
    halo_events: u64,
    discarded_events: u64,
    serial_events: u64,
}

/// A TPS run on the sector engine.
pub struct SectorRun {
    system: Arc<System>,
    /// The committed state; shared with the sectors' tasks during a window.
    state: Arc<TpsState>,
    pub trace: PhysicsTrace,
    slabs: Slabs,
    delta: f64,
    halo: f64,
    window_len: f64,
    /// Running mean of how far into a window failures came (infinite before the first).
    horizon_mean: f64,
    /// The boundary just after the instant that reached an event target, when a window
    /// was cut there: windows after it toward the same target end there, so the target is
    /// met at a window's end instead of by one cut after another.
    target_boundary: Option<(u64, Time)>,
    /// Physics events committed per unit of simulated time in the last round toward an
    /// event target: where the target will fall, so that the last window ends near it.
    commit_rate: Option<f64>,
    adaptive: bool,
    /// Whether sectors fork their models at each window's start.
    forks: bool,
    take_in: bool,
    pool: devs_sync::Pool<SectorJob>,
    threads: usize,
    /// Why the scene runs in serial rounds only, if it does.
    serial_reason: Option<String>,
    stats: SectorStats,
    committed_sim_time: f64,
    halo_events: u64,
    discarded_events: u64,
    serial_events: u64,
    transitions: u64,
    stale: u64,
    /// The instant the run was last taken to, for the stats window.
    horizon: Time,
    window: Window,
    /// The sectors' models, kept from the last window.
    live: Option<Vec<SectorSim>>,
    /// Set by a signal: the run stops at the next round's boundary.
    pub stop: Option<std::sync::Arc<std::sync::atomic::AtomicBool>>,
    pub interrupted: bool,
    /// Committed records an upper hierarchy listens to (see `upper`), when one does.
    upper_log: Option<Vec<(Time, PhysicsRecord)>>,
    /// Inputs an upper hierarchy scheduled, by time: every set of models gets them.
    inputs: Arc<Vec<(Time, Msg)>>,
    /// The last commit's starting boundary and the particles it changed, for the kept
    /// models' re-synchronisation; `None` when unknown (then every copy is compared).
    changed: Arc<Option<(Time, Vec<u32>)>>,
}

impl SectorRun {
    pub fn new(system: &System, opts: &SectorOptions, keep_trace: bool) -> Result<Self, String> {
        Self::from_state(system, system.initial_state(), opts, keep_trace)
    }

    /// A run continuing from `state`.
    pub fn from_state(
        system: &System,
        state: TpsState,
        opts: &SectorOptions,
        keep_trace: bool,
    ) -> Result<Self, String> {
        let threads = opts
            .threads
            .unwrap_or_else(devs_sync::default_threads)
            .max(1);
        let sectors = opts.sectors.unwrap_or(threads).max(1);
        let world = &system.world;
        let delta = displacement_allowance(world, opts)?;
        let halo = Slabs::halo(world, delta);
        let slabs = Slabs::balanced(world, &state, sectors, halo);
        let serial_reason = serial_reason(world).or_else(|| {
            state
                .responder
                .has_shared_schedule()
                .then(|| "scheduled restitutions or tether breaks".to_string())
        });
        let pool = devs_sync::Pool::new(
            threads,
            Arc::new(SectorJob {
                board: devs_sync::Board::new(sectors),
            }),
        );
        let v_rms = {
            let (mut s, mut n) = (0.0, 0usize);
            for p in &state.particles {
                if p.is_mobile(world) {
                    s += p.traj.v.length_squared();
                    n += 1;
                }
            }
            (s / n.max(1) as f64).sqrt()
        };
        // Adaptive windows start short (a sixteenth of the time to cross the allowance at
        // the rms speed) and double until the first failure shows where the horizon is:
        // a first window far too long costs its whole length after an early failure.
        let window_len = opts.window.unwrap_or(if v_rms > 0.0 {
            delta / v_rms / 16.0
        } else {
            1.0
        });
        let mut run = SectorRun {
            system: Arc::new(system.clone()),
            horizon: state.t,
            state: Arc::new(state),
            trace: PhysicsTrace::new(0, keep_trace),
            slabs,
            delta,
            halo,
            window_len,
            horizon_mean: f64::INFINITY,
            target_boundary: None,
            commit_rate: None,
            adaptive: opts.window.is_none(),
            forks: opts.forks.unwrap_or(true),
            take_in: opts.take_in.unwrap_or(TAKE_IN_MISSING),
            pool,
            threads,
            stats: SectorStats {
                mode: serial_reason
                    .as_ref()
                    .map_or_else(|| "sectors".to_string(), |r| format!("serial: {r}")),
                sectors: if serial_reason.is_some() { 1 } else { sectors },
                halo_width: halo,
                ..SectorStats::default()
            },
            serial_reason,
            committed_sim_time: 0.0,
            halo_events: 0,
            discarded_events: 0,
            serial_events: 0,
            transitions: 0,
            stale: 0,
            window: Window::empty(),
            live: None,
            stop: None,
            interrupted: false,
            upper_log: None,
            inputs: Arc::new(Vec::new()),
            changed: Arc::new(None),
        };
        run.prepare()?;
        run.begin_window();
        Ok(run)
    }

    pub fn state(&self) -> &TpsState {
        &self.state
    }

    pub fn threads(&self) -> usize {
        self.threads
    }

    /// The latest instant the run has been taken to.
    pub fn now(&self) -> Time {
        self.horizon
    }

    pub fn physics_events(&self) -> u64 {
        self.trace.physics_events()
    }

    /// Runs until at least `n` more physics events are committed, finishing the instant of
    /// the last one (as [`super::run::TpsRun::run_events`] does).
    pub fn run_events(&mut self, n: u64, progress: impl FnMut(&SectorRun)) -> Result<(), String> {
        let target = self.physics_events() + n;
        self.run_events_to(target, Time::INFINITY, progress)?;
        Ok(())
    }

    /// Runs until `target` physics events are committed (finishing that instant) or to
    /// boundary `limit`, whichever comes first, as [`super::run::TpsRun::run_events_to`]
    /// does. True unless it stopped at `limit`.
    pub fn run_events_to(
        &mut self,
        target: u64,
        limit: Time,
        mut progress: impl FnMut(&SectorRun),
    ) -> Result<bool, String> {
        while self.physics_events() < target {
            if self.state.t >= limit {
                self.horizon = self.horizon.max(limit);
                return Ok(false);
            }
            let (events, t) = (self.physics_events(), self.state.t);
            if self.stop_now() || !self.round(limit, Some(target))? {
                break;
            }
            // A round that committed nothing says so too (rate 0: no estimate), or windows
            // sized from an earlier burst would stay tiny over an empty stretch.
            let span = self.state.t.since(t);
            if span > 0.0 {
                self.commit_rate = Some((self.physics_events() - events) as f64 / span);
            }
            progress(self);
        }
        Ok(true)
    }

    /// Commits every event before `limit` (none at it), stopping early if a stop is asked
    /// for; afterwards, unless interrupted, the committed state is at boundary `limit`.
    pub fn run_to_boundary(
        &mut self,
        limit: Time,
        mut progress: impl FnMut(&SectorRun),
    ) -> Result<(), String> {
        while self.state.t < limit {
            if self.stop_now() || !self.round(limit, None)? {
                break;
            }
            progress(self);
        }
        if !self.interrupted {
            self.horizon = self.horizon.max(limit);
        }
        Ok(())
    }

    /// The statistics window as a checkpoint stores it.
    pub fn window_state(&self) -> super::run::WindowState {
        self.window.snapshot(self.transitions, self.stale)
    }

    /// Continues the statistics window `w` of the run this one resumes.
    pub fn restore_window(&mut self, w: super::run::WindowState) {
        self.window = Window::restore(&self.system.world, w, self.transitions);
    }

    /// Runs every event up to and including `until`.
    pub fn run_until(
        &mut self,
        until: Time,
        mut progress: impl FnMut(&SectorRun),
    ) -> Result<(), String> {
        let limit = until.next_up();
        while self.state.t < limit {
            if self.stop_now() || !self.round(limit, None)? {
                break;
            }
            progress(self);
        }
        if !self.interrupted {
            self.horizon = self.horizon.max(until);
        }
        Ok(())
    }

    fn stop_now(&mut self) -> bool {
        if crate::interrupt::requested(&self.stop) {
            self.interrupted = true;
        }
        self.interrupted
    }

    /// Builds the sectors' models from the committed state before the run's clock starts,
    /// as the sequential engine builds its models before its own (the first window keeps
    /// them: a model set built and not run is the one the window would build).
    fn prepare(&mut self) -> Result<(), String> {
        if self.serial_reason.is_some() {
            return Ok(());
        }
        let t = self.state.t;
        let specs = self.speculate(None, None, None, t, false, false)?;
        self.changed = Arc::new(Some((t, Vec::new())));
        self.keep(specs.into_iter().map(|s| s.sim).collect())
    }

    /// One round: speculate, validate, commit. False when nothing is left to simulate.
    fn round(&mut self, limit: Time, target: Option<u64>) -> Result<bool, String> {
        if self.serial_reason.is_some() {
            return self.serial_round(limit, target, true);
        }
        let t_w = self.state.t;
        let mut t_e = t_w.plus(self.window_len).min(limit);
        if let Some(goal) = target {
            // A window that would run far past the target throws that part away: end it a
            // little beyond where the last round's rate puts the target, and where a cut
            // found the target's instant, there.
            if let Some(rate) = self.commit_rate.filter(|&r| r > 0.0) {
                let need = goal.saturating_sub(self.physics_events()) as f64;
                // Never below a quarter of the window the controller chose (a rate measured
                // in a burst, an inelastic collapse say, says little about the next stretch),
                // nor empty (which would end the run short of its target).
                let floor = t_w.plus(TARGET_FLOOR * self.window_len).max(t_w.next_up());
                t_e = t_e.min(t_w.plus(TARGET_REACH * need / rate).max(floor));
            }
            if let Some((g, b)) = self.target_boundary {
                if g == goal && b > t_w {
                    t_e = t_e.min(b);
                }
            }
        }
        if t_e <= t_w {
            return Ok(false);
        }
        let clock = std::time::Instant::now();
        let live = self.live.take();
        let mut specs = self.speculate(None, live, None, t_e, true, self.forks)?;
        let plans: Arc<Vec<Plan>> = Arc::new(
            specs
                .iter_mut()
                .map(|s| s.plan.take().expect("each sector plans its window"))
                .collect(),
        );
        self.stats.seconds_speculate += clock.elapsed().as_secs_f64();
        let clock = std::time::Instant::now();
        let owner = self.owners(&plans);
        let speculated: usize = specs.iter().map(|s| s.sim.rec.records.len()).sum();
        if speculated == 0
            && !limit.is_finite()
            && specs.iter().all(|s| !s.sim.sim.next_time().is_finite())
        {
            // Nothing will ever happen again.
            self.live = None;
            return Ok(false);
        }
        let t_stop = specs.iter().filter_map(|s| s.stopped).min();
        if t_stop.is_some() {
            self.stats.budget_stops += 1;
        }
        let t_disp = self.reach_failure(&specs, &owner, t_stop.unwrap_or(t_e));
        let mut t_star = t_disp.min(t_stop.unwrap_or(t_e));
        // Dependencies on halo copies, against their owners.
        let diverged = diverged_copies(&specs, &owner, t_star);
        for (k, spec) in specs.iter().enumerate() {
            let plan = &plans[k];
            for &(t, rec) in &spec.sim.rec.records {
                if t >= t_star {
                    break;
                }
                let [a, b] = rec.ids;
                if b == NONE {
                    continue;
                }
                let (own_a, own_b) = (owner[a as usize] == k as u32, owner[b as usize] == k as u32);
                let halo = match (own_a, own_b) {
                    (true, false) => b,
                    (false, true) => a,
                    _ => continue,
                };
                debug_assert!(plan.mask[halo as usize]);
                if divergence_of(&diverged[k], halo) <= t {
                    t_star = t_star.min(t);
                    break;
                }
            }
        }
        t_star = t_star.min(self.mutual_divergence(&owner, &diverged, &specs, t_star));
        // Validated up to here; a cut for the event target below is no failure, so neither
        // the failure counts nor the window's length (`adapt`) take it for one.
        let t_valid = t_star;
        // A target event count ends the commit at the instant that reaches it.
        if let Some(target) = target {
            let mut times: Vec<Time> = Vec::new();
            for (k, spec) in specs.iter().enumerate() {
                for &(t, rec) in &spec.sim.rec.records {
                    if t < t_star && owner[rec.ids[0] as usize] == k as u32 && rec.kind.is_physics()
                    {
                        times.push(t);
                    }
                }
            }
            let need = target.saturating_sub(self.physics_events()) as usize;
            if need > 0 && times.len() >= need {
                times.sort();
                t_star = t_star.min(times[need - 1].next_up());
                if t_star < t_valid {
                    self.target_boundary = Some((target, t_star));
                }
            }
        }
        if std::env::var_os("TPS_SECTOR_DEBUG").is_some() {
            eprintln!(
                "round t_w {} t_e {} t_disp {} t* {} live {}",
                t_w.as_f64(),
                t_e.as_f64(),
                t_disp.as_f64(),
                t_star.as_f64(),
                specs.iter().map(|s| !s.rebuilt as u8).sum::<u8>()
            );
        }
        self.stats.windows += 1;
        if t_valid < t_disp {
            self.stats.halo_failures += 1;
        }
        self.stats.seconds_validate += clock.elapsed().as_secs_f64();
        if t_star <= t_w {
            self.stats.failed_windows += 1;
            self.discarded_events += specs
                .iter()
                .map(|s| s.sim.rec.records.len() as u64)
                .sum::<u64>();
            self.adapt(t_w, t_valid, t_e, speculated);
            return self.serial_round(limit, target, false);
        }
        if t_star < t_e {
            // The latest snapshot before t*: commit up to it, nothing to run again.
            if let Some(k) = specs[0].snapshots.iter().rposition(|sn| sn.t <= t_star) {
                self.stats.failed_windows += (t_valid < t_e) as u64;
                let b = specs[0].snapshots[k].t;
                self.discarded_events += specs
                    .iter()
                    .map(|s| s.sim.rec.records.iter().filter(|r| r.0 >= b).count() as u64)
                    .sum::<u64>();
                self.adapt(t_w, t_valid, t_e, speculated);
                let clock = std::time::Instant::now();
                let mut specs = specs;
                // Re-running the forks to b costs the failed run's events before b; a rebuild
                // at b, about half an event per particle built (`bench`'s
                // seconds_build against its event rate: 0.35 in a gas of 97 556, 0.55 in
                // pnt-large). The cheaper goes on, judged from counts, not
                // clocks, so that a run's path does not depend on the machine's load.
                let rerun = |s: &Speculation| {
                    let events = s.sim.rec.records.iter().filter(|r| r.0 < b).count();
                    let built = s.present.iter().filter(|&&p| p).count() / 2;
                    (events, built)
                };
                let costs: Vec<(usize, usize)> = specs.iter().map(rerun).collect();
                let catch_up = costs.iter().map(|c| c.0).max().unwrap_or(0);
                let rebuild = costs.iter().map(|c| c.1).max().unwrap_or(0);
                let forks = if rebuild < catch_up {
                    None
                } else {
                    self.forks_to_resume(&mut specs, t_w, b)?
                };
                let mut sims = self.commit(&plans, &owner, specs, b, Some(k));
                self.live = Some(match forks {
                    Some(mut forks) => {
                        // The failed models are freed on their sectors' threads.
                        for (f, s) in forks.iter_mut().zip(sims) {
                            f.spare = Some(Box::new(s));
                        }
                        forks
                    }
                    None => {
                        for s in &mut sims {
                            s.spent = true;
                        }
                        sims
                    }
                });
                self.stats.seconds_commit += clock.elapsed().as_secs_f64();
                return Ok(true);
            }
        }
        let specs = if t_star < t_e {
            self.stats.failed_windows += (t_valid < t_e) as u64;
            self.discarded_events += specs
                .iter()
                .map(|s| s.sim.rec.records.iter().filter(|r| r.0 >= t_star).count() as u64)
                .sum::<u64>();
            // The very models that were validated, as forked at the window's start or
            // rebuilt from the committed state: they commit the same events before t*.
            let clock = std::time::Instant::now();
            let specs = if specs.iter().all(|s| s.sim.spare.is_some()) {
                let forks = specs
                    .into_iter()
                    .map(|s| {
                        let mut sim = s.sim;
                        let mut fork = *sim.spare.take().expect("checked");
                        fork.spare = Some(Box::new(sim));
                        fork
                    })
                    .collect();
                self.stats.fork_resumes += 1;
                self.speculate(
                    Some(&plans),
                    Some(forks),
                    Some(Replay::Forks),
                    t_star,
                    false,
                    false,
                )?
            } else {
                let present: Vec<Vec<bool>> = specs.into_iter().map(|s| s.present).collect();
                let replay = Some(Replay::Rebuild(present));
                self.speculate(Some(&plans), None, replay, t_star, false, false)?
            };
            self.stats.seconds_rerun += clock.elapsed().as_secs_f64();
            specs
        } else {
            specs
        };
        self.adapt(t_w, t_valid, t_e, speculated);
        // A halo failure's t* is the time of an event the re-run models have due there,
        // which would stop them being kept (see `keep`). Nothing happens in any sector
        // between its last step and t*, so the boundary just after the last step is the
        // same commit with no event at it.
        let b = specs
            .iter()
            .map(|s| s.sim.sim.now().next_up())
            .max()
            .filter(|&b| b > t_w && b < t_star && t_star < t_e)
            .unwrap_or(t_star);
        let clock = std::time::Instant::now();
        let sims = self.commit(&plans, &owner, specs, b, None);
        self.keep(sims)?;
        self.stats.seconds_commit += clock.elapsed().as_secs_f64();
        Ok(true)
    }

    /// The earliest time a particle beyond its displacement allowance may have come within
    /// reach of a particle that a sector involved did not simulate: the pair is safe if
    /// either sector holds the other's particle (the halo check then sees their meeting),
    /// or if their start distance exceeds their largest displacements plus the reach.
    fn reach_failure(&self, specs: &[Speculation], owner: &[u32], t_e: Time) -> Time {
        let mut t_fail = t_e;
        if specs.iter().all(|s| s.violators.is_empty()) {
            return t_fail;
        }
        let world = &self.system.world;
        let n = self.state.particles.len();
        let disp = own_displacements(specs, owner);
        let d_max = disp.iter().copied().fold(0.0, f64::max);
        let start = self.start_positions();
        // Particles by their coordinate along the slab axis, for a range search.
        let slabs = &self.slabs;
        let mut by_u: Vec<(f64, u32)> = (0..n)
            .filter(|&i| owner[i] != NONE)
            .map(|i| (slabs.coord(start[i]), i as u32))
            .collect();
        by_u.sort_by(|a, b| a.0.total_cmp(&b.0));
        let reach = world.reach;
        // Earliest first: the first violator that threatens a pair sets the failure time,
        // and no later one can set an earlier.
        let mut violators: Vec<(Time, usize, u32)> = specs
            .iter()
            .enumerate()
            .flat_map(|(y, s)| s.violators.iter().map(move |&(v, tv)| (tv, y, v)))
            .collect();
        violators.sort_unstable();
        // For each sector, the particles it does not simulate (in slab order): the only
        // ones a violator of it can meet unseen.
        let mut unseen: Vec<Option<Vec<(f64, u32)>>> = vec![None; specs.len()];
        for (tv, y, v) in violators {
            if tv >= t_fail {
                break;
            }
            let vi = v as usize;
            let range = disp[vi] + d_max + reach;
            let u = slabs.coord(start[vi]);
            let by_u = unseen[y].get_or_insert_with(|| {
                by_u.iter()
                    .copied()
                    .filter(|&(_, w)| !specs[y].present[w as usize])
                    .collect()
            });
            let threatened = candidates(by_u, u, range, slabs).any(|w| {
                let wi = w as usize;
                let x = owner[wi] as usize;
                if x == y || specs[x].present[vi] {
                    return false;
                }
                world.separation(start[vi], start[wi]).length() <= disp[vi] + disp[wi] + reach
            });
            if threatened {
                t_fail = tv;
            }
        }
        t_fail
    }

    /// Every particle's position at the window's start.
    fn start_positions(&self) -> Vec<DVec3> {
        (0..self.state.particles.len() as u32)
            .map(|i| self.start_position(i))
            .collect()
    }

    fn start_position(&self, i: u32) -> DVec3 {
        self.state.particles[i as usize].traj.at(self.state.t)
    }

    /// The earliest time two own particles of different sectors may have met with neither
    /// sector seeing it: each sector's copy of the other's particle had left its owner's
    /// history by then. A sector that misses a meeting of its own particle p with a wrong
    /// copy of q is caught by q's owner, which sees the meeting with its copy of p, but
    /// only if that copy is exact; this check fails the window wherever both copies were
    /// wrong and the two particles could have come within reach (their start distance
    /// within their largest displacements plus the reach), at the later divergence.
    fn mutual_divergence(
        &self,
        owner: &[u32],
        diverged: &[Vec<(u32, Time)>],
        specs: &[Speculation],
        t_e: Time,
    ) -> Time {
        if diverged.iter().all(Vec::is_empty) {
            return t_e;
        }
        let world = &self.system.world;
        // Only diverged copies' particles are looked at: no pass over every particle.
        let disp = |i: u32| own_displacement(specs, owner, i);
        let start = |i: u32| self.start_position(i);
        let slabs = &self.slabs;
        let mut t_fail = t_e;
        for (y, in_y) in diverged.iter().enumerate() {
            // Copies in y of x's particles, against copies in x of y's particles.
            for (x, in_x) in diverged.iter().enumerate() {
                let mut q: Vec<(f64, u32)> = in_x
                    .iter()
                    .filter(|&&(j, _)| owner[j as usize] as usize == y)
                    .map(|&(j, _)| (slabs.coord(start(j)), j))
                    .collect();
                if x == y || q.is_empty() {
                    continue;
                }
                q.sort_by(|a, b| a.0.total_cmp(&b.0));
                let q_max = q.iter().map(|&(_, j)| disp(j)).fold(0.0, f64::max);
                for &(p, tp) in in_y
                    .iter()
                    .filter(|&&(p, _)| owner[p as usize] as usize == x)
                {
                    if tp >= t_fail {
                        continue;
                    }
                    let (x_p, d_p) = (start(p), disp(p));
                    let range = d_p + q_max + world.reach;
                    for j in candidates(&q, slabs.coord(x_p), range, slabs) {
                        let apart = world.separation(x_p, start(j)).length();
                        if apart <= d_p + disp(j) + world.reach {
                            t_fail = t_fail.min(tp.max(divergence_of(in_x, j)));
                        }
                    }
                }
            }
        }
        t_fail
    }

    fn owners(&self, plans: &[Plan]) -> Vec<u32> {
        let mut owner = vec![NONE; self.state.particles.len()];
        for (k, p) in plans.iter().enumerate() {
            for &i in &p.own {
                owner[i as usize] = k as u32;
            }
        }
        owner
    }

    /// Sets the next window's length from how this one went: `speculated` records over
    /// `[t_w, t_e)`.
    fn adapt(&mut self, t_w: Time, t_star: Time, t_e: Time, speculated: usize) {
        if !self.adaptive {
            return;
        }
        // A failed window costs a rebuild of every sector (more than a window's work at
        // 10^5 particles) and the work after its last snapshot, a successful one only its
        // halo and the re-synchronisation of its wrong halo copies. Failure horizons
        // scatter, so aim at a fraction of their running mean, and creep up slowly while
        // windows succeed (the horizon can grow).
        if t_star >= t_e {
            if self.horizon_mean.is_finite() {
                self.window_len *= WINDOW_GROWTH;
                self.horizon_mean = self.horizon_mean.max(self.window_len);
            } else {
                self.window_len *= 2.0;
            }
        } else {
            let h = t_star.since(t_w);
            self.horizon_mean = if self.horizon_mean.is_finite() {
                0.7 * self.horizon_mean + 0.3 * h
            } else {
                h
            };
            self.window_len = (WINDOW_AIM * self.horizon_mean).max(self.window_len * 0.25);
        }
        // Keep a window's logs bounded: about 4 events per particle at this window's rate.
        let n = self.state.particles.len().max(1) as f64;
        let rate = speculated as f64 / t_e.since(t_w);
        if rate > 0.0 && rate.is_finite() {
            self.window_len = self.window_len.min(4.0 * n / rate);
        }
    }

    /// Every sector simulates `[t_w, t_e)` on its own thread of the pool (sector k always
    /// on thread k mod threads, so its models stay in that thread's caches and allocator
    /// arena), in the models kept from the last window where they hold what the plan needs
    /// (else built afresh from the committed state), and checks its own particles'
    /// displacements when `check`. The window's inputs and the sectors' results pass
    /// through the [`devs_sync::Board`] the loom models check.
    fn speculate(
        &mut self,
        plans: Option<&Arc<Vec<Plan>>>,
        live: Option<Vec<SectorSim>>,
        replay: Option<Replay>,
        t_e: Time,
        check: bool,
        fork: bool,
    ) -> Result<Vec<Speculation>, String> {
        let round = Arc::new(RoundInput {
            system: Arc::clone(&self.system),
            state: Arc::clone(&self.state),
            plans: plans.cloned(),
            slabs: self.slabs.clone(),
            delta: self.delta,
            halo: self.halo,
            changed: Arc::clone(&self.changed),
            inputs: Arc::clone(&self.inputs),
            replay,
            t_e,
            check,
            fork,
            take_in: self.take_in,
        });
        let sectors = self.slabs.count;
        let mut live: Vec<Option<SectorSim>> = match live {
            Some(v) => v.into_iter().map(Some).collect(),
            None => (0..sectors).map(|_| None).collect(),
        };
        let tasks = (0..sectors)
            .map(|k| SectorTask {
                round: Arc::clone(&round),
                k,
                live: live[k].take(),
            })
            .collect();
        drop(round);
        let clock = std::time::Instant::now();
        let number = self.pool.job().board.open(tasks);
        self.pool.run();
        let results = self
            .pool
            .job()
            .board
            .collect(number)
            .map_err(|k| format!("sector engine: sector {k} returned no result"))?;
        let specs: Vec<Speculation> = results.into_iter().collect::<Result<_, _>>()?;
        self.stats.synced_copies += specs.iter().map(|s| s.synced.0 as u64).sum::<u64>();
        self.stats.synced_bonds += specs.iter().map(|s| s.synced.1 as u64).sum::<u64>();
        self.stats.joined_copies += specs.iter().map(|s| s.synced.2 as u64).sum::<u64>();
        self.stats.dropped_copies += specs.iter().map(|s| s.synced.3 as u64).sum::<u64>();
        self.stats.seconds_build += specs.iter().map(|s| s.built).sum::<f64>();
        self.stats.seconds_run += specs.iter().map(|s| s.ran).sum::<f64>();
        self.stats.seconds_fork += specs.iter().map(|s| s.forked).sum::<f64>();
        self.stats.seconds_catch_up += specs.iter().map(|s| s.caught).sum::<f64>();
        self.stats.cpu_seconds_sectors += specs.iter().map(|s| s.cpu).sum::<f64>();
        self.stats.cpu_seconds_run += specs.iter().map(|s| s.cpu_run).sum::<f64>();
        self.stats.cpu_seconds_fork += specs.iter().map(|s| s.cpu_fork).sum::<f64>();
        self.stats.forks += specs.iter().filter(|s| s.sim.spare.is_some()).count() as u64;
        self.stats.fork_resumes += specs.iter().any(|s| s.resumed) as u64;
        let busy = |s: &Speculation| s.built + s.ran + s.forked + s.caught;
        let longest = specs.iter().map(busy).fold(0.0, f64::max);
        let mean = specs.iter().map(busy).sum::<f64>() / specs.len() as f64;
        self.stats.seconds_imbalance += longest - mean;
        self.stats.seconds_sync += specs.iter().map(|s| s.sync).sum::<f64>();
        self.stats.seconds_plan += specs.iter().map(|s| s.planning).sum::<f64>();
        self.stats.seconds_index += specs.iter().map(|s| s.indexed).sum::<f64>();
        self.stats.simulated_events += specs
            .iter()
            .map(|s| {
                s.sim
                    .rec
                    .records
                    .iter()
                    .filter(|r| r.1.kind.is_physics())
                    .count() as u64
            })
            .sum::<u64>();
        self.stats.rebuilds += specs.iter().any(|s| s.rebuilt) as u64;
        let longest_task = specs.iter().map(|s| s.task).fold(0.0, f64::max);
        self.stats.seconds_join += clock.elapsed().as_secs_f64() - longest_task;
        Ok(specs)
    }

    /// The forks the sectors took at the start of a window that failed and commits up to
    /// its snapshot at `b`, given the window's scheduled inputs before `b` and set to
    /// catch up to `b` in the next window (on their own threads); `None` if a sector has
    /// no fork (then the next window rebuilds).
    fn forks_to_resume(
        &self,
        specs: &mut [Speculation],
        t_w: Time,
        b: Time,
    ) -> Result<Option<Vec<SectorSim>>, String> {
        if specs.iter().any(|s| s.sim.spare.is_none()) {
            return Ok(None);
        }
        let mut forks = Vec::with_capacity(specs.len());
        for spec in specs {
            let mut fork = *spec.sim.spare.take().expect("checked");
            upper::inject_inputs(&mut fork.sim, &self.inputs, t_w, b)?;
            fork.catch_up = Some(b);
            forks.push(fork);
        }
        Ok(Some(forks))
    }

    /// Commits every event before `t_star` and the state there; gives the models back.
    fn commit(
        &mut self,
        plans: &[Plan],
        owner: &[u32],
        specs: Vec<Speculation>,
        t_star: Time,
        snapshot: Option<usize>,
    ) -> Vec<SectorSim> {
        let mut records: Vec<(Time, PhysicsRecord)> = Vec::new();
        let mut changed: Vec<u32> = Vec::new();
        let mut sims = Vec::with_capacity(specs.len());
        let t_w = self.state.t;
        // The sectors' tasks have ended, so this is the only hold: no copy.
        debug_assert_eq!(Arc::strong_count(&self.state), 1);
        Arc::make_mut(&mut self.state).t = t_star;
        for (k, spec) in specs.into_iter().enumerate() {
            let mut sim = spec.sim;
            // The validity token belongs to these models, not to the state.
            let state = Arc::make_mut(&mut self.state);
            let mut set = |i: u32, p: super::responder::Particle, st: Option<_>| {
                let slot = &mut state.particles[i as usize];
                let tick = slot.tick;
                *slot = p;
                slot.tick = tick;
                if let Some(st) = st {
                    state.ri[i as usize] = st;
                }
                changed.push(i);
            };
            if let Some(j) = snapshot {
                let upto = spec.snapshots[j].records;
                for (t, rec) in sim.rec.records.drain(..).take(upto) {
                    debug_assert!(t < t_star);
                    if owner[rec.ids[0] as usize] == k as u32 {
                        records.push((t, rec));
                    } else if rec.kind.is_physics() {
                        self.halo_events += 1;
                    }
                }
                // Undo logs in order: each particle ends at its latest change before b_j;
                // one that did not change keeps its state from the window's start.
                for sn in &spec.snapshots[..=j] {
                    for (i, p, st) in &sn.changed {
                        set(*i, p.clone(), *st);
                    }
                }
            } else {
                // The whole window: the sector prepared its part on its own thread.
                debug_assert!(sim.rec.records.iter().all(|r| r.0 < t_star));
                debug_assert_eq!(owner.len(), plans[k].is_own.len());
                sim.rec.records.clear();
                let part = spec.part;
                self.halo_events += part.halo_events;
                records.extend(part.records);
                for (i, p, st) in part.changed {
                    set(i, p, st);
                }
                sim.committed_own = Some(plans[k].is_own.clone());
            }
            sim.touched.clear();
            let (tr, stale) = sim.take_counts();
            self.transitions += tr;
            self.stale += stale;
            sims.push(sim);
        }
        // Canonical order; a stable sort keeps the causal order of records with equal keys,
        // which all come from one sector (the owner of their lowest id).
        let clock = std::time::Instant::now();
        records.sort_by_key(|(t, r)| (*t, r.kind, r.ids));
        let before = self.physics_events();
        let last = records.last().map(|r| r.0);
        for (t, r) in records {
            self.tap(t, &r);
            self.trace.commit(t, r);
        }
        self.stats.committed_events += self.physics_events() - before;
        self.committed_sim_time += t_star.since(t_w);
        if let Some(t) = last {
            self.horizon = self.horizon.max(t);
        }
        self.changed = Arc::new(Some((t_w, changed)));
        self.drop_spent_inputs();
        self.stats.seconds_commit_trace += clock.elapsed().as_secs_f64();
        sims
    }

    /// Keeps the sectors' models for the next window, their halo copies set to the
    /// committed state, unless an event is due exactly at the boundary (its order against
    /// the re-synchronisation would differ from the sequential run's): then the next window
    /// builds afresh.
    /// (The re-synchronisation itself runs on each sector's thread, first thing in the
    /// next window.)
    fn keep(&mut self, sims: Vec<SectorSim>) -> Result<(), String> {
        let b = self.state.t;
        let mut sims = sims;
        if sims.iter().any(|s| s.sim.next_time() <= b) {
            for s in &mut sims {
                s.spent = true;
            }
        }
        self.live = Some(sims);
        Ok(())
    }

    /// Runs the whole system sequentially from the committed state: one instant after a
    /// window that failed at its start (`whole` false), or, for a scene the windows cannot
    /// split, everything before `limit` (or up to `target` events) in slices.
    fn serial_round(
        &mut self,
        limit: Time,
        target: Option<u64>,
        whole: bool,
    ) -> Result<bool, String> {
        self.live = None;
        self.changed = Arc::new(None);
        let mut sim = SectorSim::build(&self.system, &self.state, None)?;
        upper::inject_inputs(&mut sim.sim, &self.inputs, self.state.t, limit)?;
        let before = self.physics_events();
        let mut boundary = self.state.t;
        loop {
            let t = sim.sim.next_time();
            if !t.is_finite() || t >= limit {
                if limit.is_finite() {
                    boundary = limit;
                }
                break;
            }
            sim.run_before(t.next_up()).map_err(|e| e.to_string())?;
            boundary = t.next_up();
            self.horizon = self.horizon.max(t);
            for (rt, r) in sim.rec.records.drain(..) {
                self.tap(rt, &r);
                self.trace.commit(rt, r);
            }
            let done = self.physics_events() - before;
            if !whole || target.is_some_and(|n| self.physics_events() >= n) || done >= 1 << 20 {
                break;
            }
        }
        if !whole {
            self.stats.serial_rounds += 1;
        }
        self.serial_events += self.physics_events() - before;
        let (tr, stale) = sim.take_counts();
        self.transitions += tr;
        self.stale += stale;
        if boundary <= self.state.t {
            return Ok(false);
        }
        self.committed_sim_time += boundary.since(self.state.t);
        self.state = Arc::new(sim.export(boundary));
        self.drop_spent_inputs();
        Ok(true)
    }

    /// Starts the statistics window now.
    pub fn begin_window(&mut self) {
        self.trace.begin_window();
        let t = self.horizon;
        self.window = Window::start(
            &self.system.world,
            &self.state.particles,
            t,
            self.transitions,
            self.physics_events(),
        );
    }

    /// The engine's own counters so far, as a checkpoint carries them.
    pub fn carry(&self) -> SectorCarry {
        SectorCarry {
            stats: self.stats.clone(),
            committed_sim_time: self.committed_sim_time,
            halo_events: self.halo_events,
            discarded_events: self.discarded_events,
            serial_events: self.serial_events,
        }
    }

    /// Continues the counters of the run this one resumes, so that its figures cover the
    /// whole run. The set-up (mode, sectors, halo width) stays this run's own.
    pub fn restore_carry(&mut self, c: SectorCarry) {
        let (mode, sectors, halo_width) = (
            self.stats.mode.clone(),
            self.stats.sectors,
            self.stats.halo_width,
        );
        self.stats = SectorStats {
            mode,
            sectors,
            halo_width,
            ..c.stats
        };
        self.committed_sim_time = c.committed_sim_time;
        self.halo_events = c.halo_events;
        self.discarded_events = c.discarded_events;
        self.serial_events = c.serial_events;
    }

    fn sector_stats(&self) -> SectorStats {
        let mut s = self.stats.clone();
        let committed = self.stats.committed_events + self.serial_events;
        let ratio = |a: u64, b: u64| (b > 0).then(|| a as f64 / b as f64);
        s.committed_events = committed;
        s.validation_failure_rate = ratio(s.failed_windows, s.windows);
        s.halo_fraction = ratio(self.halo_events, committed);
        s.serial_fraction = ratio(self.serial_events, committed);
        s.discarded_fraction = ratio(self.discarded_events, committed);
        s.mean_window = (s.windows > s.failed_windows || s.windows > 0)
            .then(|| self.committed_sim_time / s.windows.max(1) as f64);
        s
    }

    /// The statistics of the window so far, with the sector engine's figures.
    pub fn stats(&mut self, provenance: Provenance) -> RunStats {
        let trace_hash = self.trace.hash();
        let tally = self.trace.tally();
        let max_at = self.trace.max_events_at_one_instant();
        let mut s = window_stats(
            &self.window,
            WindowEnd {
                world: &self.system.world,
                parts: &self.state.particles,
                t: self.horizon,
                tally,
                trace_hash,
                max_events_at_one_instant: max_at,
                physics_events: self.physics_events(),
                transitions: self.transitions,
                stale: self.stale,
                threads: self.threads,
            },
            provenance,
        );
        s.parallel = Some(self.sector_stats());
        s.interrupted = self.interrupted;
        s
    }
}

/// A TPS run on either engine, for callers that choose at run time (the command line).
pub enum AnyTpsRun {
    Sequential(Box<super::run::TpsRun>),
    Sectors(Box<SectorRun>),
}

/// The displacement allowance δ near sector boundaries that `opts` gives, in the world's
/// units (δ in units of the reach); an error where it is not positive (point particles with
/// no tethers have no reach, so no halo can be cut for them).
fn displacement_allowance(world: &World, opts: &SectorOptions) -> Result<f64, String> {
    let delta = opts.delta.unwrap_or(DEFAULT_DELTA) * world.reach;
    if delta > 0.0 && delta.is_finite() {
        Ok(delta)
    } else {
        Err(format!(
            "sector engine: the displacement allowance must be positive (reach {}, delta {:?})",
            world.reach, opts.delta
        ))
    }
}

/// The largest halo share (estimated as [`Slabs::halo_share`]) at which `--engine auto`
/// takes the sector engine. Measured on 2 cores, quiet machine, gas at η = 0.40
/// (docs/parallel.md): estimated share 0.28 (N = 10 976) ran 0.95–1.02× the sequential
/// engine, 0.20 (32 000) 1.00–1.07×, 0.16 (55 296) 1.06–1.21×, 0.14 (97 556) 1.00–1.30×,
/// 0.06 (10^6) 1.21–1.24×.
pub const AUTO_MAX_HALO_SHARE: f64 = 0.17;

/// Why `--engine auto` runs `system` sequentially rather than on the sector engine set up
/// as `opts` says, with the machine's one-minute load average `load` (`None` if unknown);
/// `None` to take the sector engine. It needs two threads and two sectors, a scene the
/// windows can split, a thin halo, and cores to itself (two threads that meet at a barrier
/// every window wait for whichever one another process has descheduled: at load 7 on 2
/// cores the sector engine ran at 0.4–0.6×).
pub fn auto_sequential_reason(
    system: &System,
    opts: &SectorOptions,
    load: Option<f64>,
) -> Option<String> {
    let threads = opts.threads.unwrap_or_else(devs_sync::default_threads);
    if threads < 2 {
        return Some("one thread".into());
    }
    let sectors = opts.sectors.unwrap_or(threads);
    if sectors < 2 {
        return Some("one sector".into());
    }
    if let Some(r) = serial_reason(&system.world) {
        return Some(r);
    }
    let world = &system.world;
    let delta = match displacement_allowance(world, opts) {
        Ok(d) => d,
        Err(e) => return Some(e),
    };
    let share = Slabs::longest(world, sectors).halo_share(Slabs::halo(world, delta));
    if share > AUTO_MAX_HALO_SHARE || share.is_nan() {
        return Some(format!(
            "halo share {share:.2} above {AUTO_MAX_HALO_SHARE}: too few particles for {sectors} slabs"
        ));
    }
    let cores = devs_sync::default_threads() as f64;
    match load {
        Some(l) if l > cores - 0.5 => Some(format!(
            "load average {l:.2} on {cores} cores: the machine is busy"
        )),
        _ => None,
    }
}

/// The machine's one-minute load average, where the system says (Linux).
pub fn load_average() -> Option<f64> {
    std::fs::read_to_string("/proc/loadavg")
        .ok()?
        .split_whitespace()
        .next()?
        .parse()
        .ok()
}

impl AnyTpsRun {
    /// The run `engine` names: `sequential`, `parallel` (always the sector engine) or `auto`
    /// (the sector engine where it pays: enough particles, more than one thread, a scene
    /// the windows can split). Returns the run and the engine label its stats carry.
    pub fn new(
        system: &System,
        engine: &str,
        opts: &SectorOptions,
        keep_trace: bool,
    ) -> Result<(AnyTpsRun, String), String> {
        let seq = || -> Result<AnyTpsRun, String> {
            super::run::TpsRun::new(system.build("TPS"), Engine::Sequential, keep_trace)
                .map(|r| AnyTpsRun::Sequential(Box::new(r)))
                .map_err(|e| e.to_string())
        };
        match engine {
            "sequential" => Ok((seq()?, "sequential".into())),
            "parallel" => Ok((
                AnyTpsRun::Sectors(Box::new(SectorRun::new(system, opts, keep_trace)?)),
                "parallel".into(),
            )),
            "auto" => {
                let why_not = auto_sequential_reason(system, opts, load_average());
                match why_not {
                    Some(r) => Ok((seq()?, format!("auto: sequential ({r})"))),
                    None => Ok((
                        AnyTpsRun::Sectors(Box::new(SectorRun::new(system, opts, keep_trace)?)),
                        "auto: parallel".into(),
                    )),
                }
            }
            other => Err(format!(
                "unknown engine '{other}': use sequential, parallel or auto"
            )),
        }
    }

    pub fn run_events(
        &mut self,
        n: u64,
        mut progress: impl FnMut(Time, u64),
    ) -> Result<(), String> {
        match self {
            AnyTpsRun::Sequential(r) => r
                .run_events(n, |r| progress(r.now(), r.physics_events()))
                .map_err(|e| e.to_string()),
            AnyTpsRun::Sectors(r) => r.run_events(n, |r| progress(r.now(), r.physics_events())),
        }
    }

    pub fn run_until(
        &mut self,
        until: Time,
        mut progress: impl FnMut(Time, u64),
    ) -> Result<(), String> {
        match self {
            AnyTpsRun::Sequential(r) => r
                .run_until(until, |r| progress(r.now(), r.physics_events()))
                .map_err(|e| e.to_string()),
            AnyTpsRun::Sectors(r) => r.run_until(until, |r| progress(r.now(), r.physics_events())),
        }
    }

    pub fn begin_window(&mut self) {
        match self {
            AnyTpsRun::Sequential(r) => r.begin_window(),
            AnyTpsRun::Sectors(r) => r.begin_window(),
        }
    }

    pub fn now(&self) -> Time {
        match self {
            AnyTpsRun::Sequential(r) => r.now(),
            AnyTpsRun::Sectors(r) => r.now(),
        }
    }

    pub fn stats(&mut self, provenance: Provenance) -> RunStats {
        match self {
            AnyTpsRun::Sequential(r) => r.stats(provenance),
            AnyTpsRun::Sectors(r) => r.stats(provenance),
        }
    }

    /// A flag that, once set (by a signal), stops the run at the next event boundary.
    pub fn set_stop(&mut self, stop: Option<std::sync::Arc<std::sync::atomic::AtomicBool>>) {
        match self {
            AnyTpsRun::Sequential(r) => r.stop = stop,
            AnyTpsRun::Sectors(r) => r.stop = stop,
        }
    }

    /// Whether a run loop stopped early because the stop flag was set.
    pub fn interrupted(&self) -> bool {
        match self {
            AnyTpsRun::Sequential(r) => r.interrupted(),
            AnyTpsRun::Sectors(r) => r.interrupted,
        }
    }

    /// The run continuing from a checkpoint's `state` and `trace` on the engine `engine`
    /// names (`sequential` or `parallel`), and its statistics `window` if one had begun.
    pub fn resume(
        system: &System,
        engine: &str,
        threads: Option<usize>,
        state: TpsState,
        trace: PhysicsTrace,
        window: Option<super::run::WindowState>,
        carry: Option<SectorCarry>,
    ) -> Result<AnyTpsRun, String> {
        state.check(system.world.species.len())?;
        let keep = trace.keeps_bytes();
        let mut run = match engine {
            "sequential" => {
                let root = system.build_from_state("TPS", [1, 1, 1], &state, None)?;
                let r = super::run::TpsRun::new(root, Engine::Sequential, keep)
                    .map_err(|e| e.to_string())?;
                AnyTpsRun::Sequential(Box::new(r))
            }
            "parallel" => {
                let opts = SectorOptions {
                    threads,
                    ..SectorOptions::default()
                };
                AnyTpsRun::Sectors(Box::new(SectorRun::from_state(system, state, &opts, keep)?))
            }
            other => return Err(format!("unknown engine '{other}' in the checkpoint")),
        };
        match &mut run {
            AnyTpsRun::Sequential(r) => {
                let i = r.responder;
                r.trace = trace;
                r.trace.rebind(i);
                if let Some(w) = window {
                    r.restore_window(w);
                }
            }
            AnyTpsRun::Sectors(r) => {
                r.trace = trace;
                if let Some(w) = window {
                    r.restore_window(w);
                }
                if let Some(c) = carry {
                    r.restore_carry(c);
                }
            }
        }
        Ok(run)
    }

    /// The sector engine's counters, for a checkpoint (none on the sequential engine).
    pub fn carry(&self) -> Option<SectorCarry> {
        match self {
            AnyTpsRun::Sequential(_) => None,
            AnyTpsRun::Sectors(r) => Some(r.carry()),
        }
    }

    /// `sequential` or `parallel`: the engine this run is on, as [`AnyTpsRun::resume`]
    /// takes it.
    pub fn engine_kind(&self) -> &'static str {
        match self {
            AnyTpsRun::Sequential(_) => "sequential",
            AnyTpsRun::Sectors(_) => "parallel",
        }
    }

    pub fn threads(&self) -> Option<usize> {
        match self {
            AnyTpsRun::Sequential(_) => None,
            AnyTpsRun::Sectors(r) => Some(r.threads()),
        }
    }

    pub fn physics_events(&self) -> u64 {
        match self {
            AnyTpsRun::Sequential(r) => r.physics_events(),
            AnyTpsRun::Sectors(r) => r.physics_events(),
        }
    }

    /// See [`super::run::TpsRun::run_events_to`].
    pub fn run_events_to(
        &mut self,
        target: u64,
        limit: Time,
        mut progress: impl FnMut(Time, u64),
    ) -> Result<bool, String> {
        match self {
            AnyTpsRun::Sequential(r) => r
                .run_events_to(target, limit, |r| progress(r.now(), r.physics_events()))
                .map_err(|e| e.to_string()),
            AnyTpsRun::Sectors(r) => {
                r.run_events_to(target, limit, |r| progress(r.now(), r.physics_events()))
            }
        }
    }

    /// See [`super::run::TpsRun::run_to_boundary`].
    pub fn run_to_boundary(
        &mut self,
        limit: Time,
        mut progress: impl FnMut(Time, u64),
    ) -> Result<(), String> {
        match self {
            AnyTpsRun::Sequential(r) => r
                .run_to_boundary(limit, |r| progress(r.now(), r.physics_events()))
                .map_err(|e| e.to_string()),
            AnyTpsRun::Sectors(r) => {
                r.run_to_boundary(limit, |r| progress(r.now(), r.physics_events()))
            }
        }
    }

    /// The boundary the run stands at and its state there; a sequential run stopped between
    /// two steps of one instant first finishes that instant.
    pub fn take_state(&mut self) -> Result<TpsState, String> {
        match self {
            AnyTpsRun::Sequential(r) => {
                let b = r.finish_instant().map_err(|e| e.to_string())?;
                Ok(r.export_state(b))
            }
            AnyTpsRun::Sectors(r) => Ok(r.state().clone()),
        }
    }

    /// The statistics window as a checkpoint stores it.
    pub fn window_state(&self) -> super::run::WindowState {
        match self {
            AnyTpsRun::Sequential(r) => r.window_state(),
            AnyTpsRun::Sectors(r) => r.window_state(),
        }
    }

    pub fn trace(&mut self) -> &mut PhysicsTrace {
        match self {
            AnyTpsRun::Sequential(r) => &mut r.trace,
            AnyTpsRun::Sectors(r) => &mut r.trace,
        }
    }
}

/// Why a scene runs in serial rounds only on the sector engine, if it does.
fn serial_reason(world: &World) -> Option<String> {
    // Tethers, dynamic binding, off-rates and docking run in windows (see `bonds`).
    if world.active_loading().is_some() {
        Some("loading (groups span sectors)".to_string())
    } else if world.compression.is_some() {
        Some("compression (growing radii change every contact distance)".to_string())
    } else if world.tc.is_some() {
        Some("the TC model (per-particle collision times)".to_string())
    } else {
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::parse_scene;

    /// The fast wrap is `rem_euclid`, bit for bit, inside its fast ranges, at their edges
    /// and beyond them.
    #[test]
    fn wrap_periodic_is_rem_euclid() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(7);
        for len in [1.0f64, 50.4, 0.3, 1e3 / 7.0] {
            let mut xs = vec![0.0, -0.0, len, -len, 2.0 * len, -2.0 * len, 3.5 * len];
            for edge in [0.0f64, len, -len, 2.0 * len] {
                xs.push(f64::from_bits(edge.to_bits().wrapping_add(1)));
                xs.push(f64::from_bits(edge.to_bits().wrapping_sub(1)));
                xs.push(edge + len * 1e-17);
                xs.push(edge - len * 1e-13);
            }
            for _ in 0..10_000 {
                xs.push((rng.gen::<f64>() * 5.0 - 2.5) * len);
            }
            for x in xs {
                let (fast, slow) = (wrap_periodic(x, len), x.rem_euclid(len));
                assert_eq!(fast.to_bits(), slow.to_bits(), "x = {x:e}, len = {len}");
            }
        }
    }

    fn system(text: &str) -> System {
        parse_scene(text, "test.toml").expect("scene").system
    }

    fn owners(s: &Slabs, state: &TpsState) -> Vec<usize> {
        let mut n = vec![0; s.count];
        for p in &state.particles {
            n[s.owner(s.coord(p.traj.at(state.t)))] += 1;
        }
        n
    }

    /// A cluster in the low third of a walled box: equal-width slabs would leave the
    /// second sector nothing, the balanced cuts split it in half.
    #[test]
    fn balanced_slabs_split_a_cluster_evenly() {
        let sys = system(
            "seed = 3\n[space]\nbox = [120.0, 40.0, 40.0]\n\n\
             [[species]]\nname = \"A\"\nradius = 0.5\nmass = 1.0\n\n\
             [[generate]]\nspecies = \"A\"\ncount = 400\nkt = 1.0\n\
             within = { center = [20.0, 20.0, 20.0], radius = 15.0 }\n",
        );
        let state = sys.initial_state();
        let halo = Slabs::halo(&sys.world, 0.35);
        let uniform = Slabs::longest(&sys.world, 2);
        assert_eq!(owners(&uniform, &state), vec![400, 0]);
        for count in [2, 3, 4] {
            let s = Slabs::balanced(&sys.world, &state, count, halo);
            let n = owners(&s, &state);
            let (lo, hi) = (n.iter().min().unwrap(), n.iter().max().unwrap());
            assert!(hi - lo <= 1, "{count} slabs along axis {}: {n:?}", s.axis);
        }
    }

    /// A flat layer of particles in a cube: a cut along the layer's normal would put every
    /// particle in the halo, so the cuts go across the layer instead.
    #[test]
    fn balanced_slabs_cut_across_a_layer() {
        let mut text = String::from(
            "seed = 1\n[space]\nbox = [40.0, 40.0, 40.0]\nperiodic = [true, true, true]\n\n\
             [[species]]\nname = \"A\"\nradius = 0.5\nmass = 1.0\n\n",
        );
        for i in 0..20 {
            for j in 0..20 {
                let (x, y) = (1.0 + 2.0 * i as f64, 1.0 + 2.0 * j as f64);
                text += &format!(
                    "[[particles]]\nspecies = \"A\"\nposition = [{x:?}, {y:?}, 20.0]\n\
                     velocity = [0.0, 0.0, 0.0]\n\n"
                );
            }
        }
        let sys = system(&text);
        let state = sys.initial_state();
        let s = Slabs::balanced(&sys.world, &state, 2, Slabs::halo(&sys.world, 0.35));
        assert_ne!(s.axis, 2, "not along the layer's normal");
        assert_eq!(owners(&s, &state), vec![200, 200]);
        assert!(s.cuts.windows(2).all(|w| w[0] < w[1]), "{:?}", s.cuts);
    }

    /// Fewer particles than slabs (one, or none present): equal-width slabs, no panic.
    #[test]
    fn balanced_slabs_of_a_lone_particle_are_uniform() {
        let sys = system(
            "seed = 1\n[space]\nbox = [10.0, 10.0, 10.0]\n\n\
             [[species]]\nname = \"A\"\nradius = 0.5\nmass = 1.0\n\n\
             [[particles]]\nspecies = \"A\"\nposition = [2.0, 2.0, 2.0]\nvelocity = [1.0, 0.0, 0.0]\n",
        );
        let mut state = sys.initial_state();
        for present in [true, false] {
            state.particles[0].present = present;
            let s = Slabs::balanced(&sys.world, &state, 3, 1.0);
            assert_eq!(&s.cuts[..], &Slabs::uniform(&sys.world, s.axis, 3).cuts[..]);
        }
    }

    /// Depth and distance on a periodic axis whose cuts are not equally spaced.
    #[test]
    fn unequal_periodic_slabs_measure_depth_and_distance() {
        let sys = system(
            "seed = 1\n[space]\nbox = [10.0, 10.0, 10.0]\nperiodic = [true, true, true]\n\n\
             [[species]]\nname = \"A\"\nradius = 0.1\nmass = 1.0\n",
        );
        let mut s = Slabs::uniform(&sys.world, 2, 2);
        s.cuts = vec![0.0, 3.0, 10.0].into();
        assert_eq!((s.owner(1.0), s.owner(3.0), s.owner(9.9)), (0, 1, 1));
        assert_eq!(s.depth(1.0, 0), 1.0);
        assert_eq!(s.depth(2.5, 0), 0.5);
        assert_eq!(s.depth(9.0, 1), 1.0, "across the periodic face");
        assert_eq!(s.distance_to(9.0, 0), 1.0);
        assert_eq!(s.distance_to(4.0, 0), 1.0);
        assert_eq!(s.distance_to(2.0, 1), 1.0);
        assert_eq!(s.distance_to(6.0, 1), 0.0);
    }

    /// The tethers each subvolume of `sim` knows, per particle, in a canonical order.
    fn detector_tethers(sim: &SectorSim) -> Vec<Vec<(u32, u64)>> {
        let n = sim.responder().particles().len();
        let subs: Vec<&Subvolume> = (0..16).filter_map(|i| sim.sim.model(i)).collect();
        assert!(!subs.is_empty());
        (0..n as u32)
            .map(|id| {
                let mut ts: Vec<(u32, u64)> = subs
                    .iter()
                    .filter_map(|s| s.tethers(id))
                    .flatten()
                    .map(|t| match t.other {
                        super::super::msg::TetherEnd::Particle(j) => (j, t.length.to_bits()),
                        super::super::msg::TetherEnd::Anchor(x) => (NONE, x.x.to_bits()),
                    })
                    .collect();
                ts.sort_unstable();
                ts
            })
            .collect()
    }

    /// The default terminal with fast off-rates: tethers made and broken all the time,
    /// breaks scheduled on both ends' models.
    fn fast_binding_terminal() -> System {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/scenes/pnt-default.toml");
        let text = std::fs::read_to_string(path).unwrap();
        system(&text.replace("off_rate = 0.0005", "off_rate = 0.2"))
    }

    /// A plan that names `held` as halo and build set, and owns nothing.
    fn plan_naming(held: &[bool]) -> Plan {
        Plan {
            own: Vec::new(),
            is_own: vec![false; held.len()],
            mask: held.to_vec(),
            build_mask: held.to_vec(),
            allowance: Vec::new(),
            speed_max: 0.0,
        }
    }

    /// Runs `kept` (standing at a boundary after a sync) and `fresh` (built there) to `t2`
    /// and checks they make the same records, at least `min` of them, and leave every
    /// particle `held` names in the same state with the same impulse stream.
    fn assert_runs_alike(
        mut kept: SectorSim,
        mut fresh: SectorSim,
        t2: Time,
        min: usize,
        held: &[bool],
        what: &str,
    ) {
        kept.rec.records.clear();
        kept.run_before(t2).unwrap();
        fresh.run_before(t2).unwrap();
        assert!(
            fresh.rec.records.len() > min,
            "{what}: {}",
            fresh.rec.records.len()
        );
        assert!(kept.rec.records == fresh.rec.records, "{what}: the records");
        let (x, y) = (kept.export(t2), fresh.export(t2));
        assert_eq!(x.ri.len(), y.ri.len(), "{what}: impulse streams");
        for i in (0..held.len()).filter(|&i| held[i]) {
            let (p, q) = (&x.particles[i], &y.particles[i]);
            assert!(
                p.present == q.present
                    && p.counter == q.counter
                    && bonds::same_bonds(p, q)
                    && same_trajectory(&p.traj, &q.traj),
                "{what}: particle {i} at t2"
            );
            assert_eq!(x.ri.get(i), y.ri.get(i), "{what}: impulse stream of {i}");
        }
    }

    /// Models of two thirds of a terminal's particles, re-synchronised to the whole
    /// terminal's state (where the missing third changed every trajectory and tether) and
    /// taking that third in, stand as models built over that state: the detector knows the
    /// same tethers, and from there the two make the same records and reach the same state,
    /// bit for bit.
    #[test]
    fn a_synchronised_model_runs_as_a_fresh_build() {
        let ours = fast_binding_terminal();
        let n = ours.initial_state().particles.len();
        let t = |x: f64| Time::new(x).unwrap();
        let (t0, t1, t2) = (t(35.0), t(40.0), t(60.0));
        let all = vec![true; n];
        let mut whole = SectorSim::build(&ours, &ours.initial_state(), None).unwrap();
        whole.run_before(t0).unwrap();
        // Two thirds from t0: the rest keep the tethers they had there, unscheduled.
        let two_thirds: Vec<bool> = (0..n).map(|i| i % 3 != 0).collect();
        let mut kept = SectorSim::build(&ours, &whole.export(t0), Some(&two_thirds)).unwrap();
        kept.run_before(t1).unwrap();
        whole.run_before(t1).unwrap();
        let mut truth = whole.export(t1);
        // Affinity lost by some particles (as an action potential's kinase would take it).
        for p in truth.particles.iter_mut().step_by(5) {
            p.affinity = false;
        }
        assert!(kept
            .sync_to(&truth, &None, &plan_naming(&all), true)
            .unwrap());
        assert!(kept.joined > 200, "{} taken in", kept.joined);
        assert!(
            kept.synced_bonds > 50,
            "{} copies re-tethered",
            kept.synced_bonds
        );
        // The sync and its messages: steps at the boundary, nothing after it.
        while kept.sim.next_time() <= t1 {
            kept.step().unwrap();
        }
        assert_eq!(kept.sim.now(), t1);
        let fresh = SectorSim::build(&ours, &truth, None).unwrap();
        let (a, b) = (detector_tethers(&kept), detector_tethers(&fresh));
        let tethered = b.iter().filter(|t| !t.is_empty()).count();
        assert!(tethered > 100, "{tethered} tethered particles");
        for (id, (x, y)) in a.iter().zip(&b).enumerate() {
            assert_eq!(x, y, "particle {id}: the detector's tethers after the sync");
        }
        assert_runs_alike(kept, fresh, t2, 10_000, &all, "after the sync");
    }

    /// A model that lets go of the copies a plan no longer names stands as a fresh build
    /// over what it keeps: same records, same end state, bit for bit. The whole terminal
    /// runs to t1 with fast off-rates, then a plan names three quarters of it and the
    /// other quarter is let go, tethered particles among them (their partners that stay
    /// keep their ends, and the breaks the let-go particles made must not fire).
    #[test]
    fn a_model_that_lets_copies_go_runs_as_a_fresh_build() {
        let ours = fast_binding_terminal();
        let n = ours.initial_state().particles.len();
        let t = |x: f64| Time::new(x).unwrap();
        let (t1, t2) = (t(40.0), t(60.0));
        let mut kept = SectorSim::build(&ours, &ours.initial_state(), None).unwrap();
        kept.run_before(t1).unwrap();
        let truth = kept.export(t1);
        let held: Vec<bool> = (0..n).map(|i| i % 4 != 0).collect();
        assert!(kept
            .sync_to(&truth, &None, &plan_naming(&held), true)
            .unwrap());
        let tethered = (0..n)
            .filter(|&i| !held[i] && !truth.particles[i].links.is_empty())
            .count();
        assert_eq!(kept.dropped, (0..n).filter(|&i| !held[i]).count());
        assert!(tethered > 10, "{tethered} tethered particles let go");
        assert_eq!(kept.present, held, "who the models hold");
        while kept.sim.next_time() <= t1 {
            kept.step().unwrap();
        }
        let fresh = SectorSim::build(&ours, &truth, Some(&held)).unwrap();
        assert_runs_alike(kept, fresh, t2, 5_000, &held, "after letting go");
    }
}
