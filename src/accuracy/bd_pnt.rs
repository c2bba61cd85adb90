//! A time-stepped Brownian-dynamics model of the nerve terminal, the method step-based
//! particle simulators (Smoldyn, ReaDDy) use, run from the same PNT scene as the
//! event-driven model so that the `brownian-pnt` suite can put the two side by side on the
//! Figure-15 series ([`crate::pnt::observe::sample_of`] defines it for both).
//!
//! Each step of length Δt is one Euler–Maruyama sweep in particle order: a particle of a
//! species with random impulses proposes x' = x + √(2 D0 Δt) ξ with D0 = kT/(m λ (1 − α))
//! (`theory::ri_diffusion_coefficient`); species without random impulses stay put. Where a
//! rule of the event-driven PNT has no step-based analogue, the standard one stands in:
//!
//! - **walls**: a move that pokes through the compartment (`Wall::crosses`) is rejected;
//! - **blocking**: a move closer than the blocking distance to any particle, where that one
//!   stands now, is rejected (a cell list, [`super::bd::CellList`], finds the neighbours);
//! - **binding**: each particle such a rejected move ran into is a contact; if the pair has a
//!   binding rule, both have affinity and a free site, they are not tethered yet and the
//!   mover's current centre is within the tether distance of the partner, they tether with
//!   the rule's probability (so the binding rate per contact time grows as Δt shrinks: the
//!   per-step probability is not rescaled with Δt, as in the simplest step-based codes);
//! - **tethers**: a move that takes a tethered particle beyond d_t of its partner or anchor is
//!   rejected;
//! - **docking**: a rejected move through the wall inside a docking cap (`WallBinding::covers`)
//!   tethers the particle, with the rule's probability, to the point where the move crossed
//!   the sphere of contact (a centre position, as the event-driven anchor is), if that point
//!   is within the tether length of where it stands;
//! - **off-rates**: a tether's life is drawn at its making, exponential at the off-rate, and
//!   it breaks at the first step boundary after: per step that is a break with probability
//!   1 − exp(−k Δt), the same law;
//! - **action potentials, kinase, fusion, recycling**: at the first step boundary at or after
//!   each scheduled time, with the upper models' own draws (`models::fuses`,
//!   `models::affinity_recovery_delay`) and recycling's spot rule
//!   (`responder::insertion_spot`); a docked vesicle is one holding a tether to an anchor.
//!
//! The baseline converges, as Δt → 0, to the overdamped limit of the scene with
//! diffusion-limited binding, not to the event-driven run (whose particles keep velocities
//! for 1/λ and bind with the probability per ballistic collision): its error against the
//! event-driven reference has a floor that is the difference between the two models.

use std::cmp::Reverse;
use std::collections::BinaryHeap;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

use glam::DVec3;
use rand::{RngCore, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;

use super::bd::CellList;
use super::{AccuracyOptions, Row};
use crate::output::{xy_plot, XySeries};
use crate::pnt::models::{affinity_recovery_delay, fuses};
use crate::pnt::observe::{run_pnt, sample_of, stop_grid, ParticleView, PntRunOptions, Sample};
use crate::pnt::Pnt;
use crate::tps::msg::{Tether, TetherEnd};
use crate::tps::responder::{docking_sites, has_free_site, insertion_spot, Link};
use crate::tps::rng::{exponential, standard_normal3, uniform01};
use crate::tps::theory::ri_diffusion_coefficient;
use crate::tps::world::{Space, Wall, World};

/// One particle of the baseline: where it stands, and its tethers in the responder's form
/// (so the series sees both methods alike).
#[derive(Clone, Debug)]
struct Part {
    species: u16,
    x: DVec3,
    present: bool,
    affinity: bool,
    links: Vec<Link>,
}

/// What a baseline run did.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct BdPntCounts {
    pub steps: u64,
    /// Moves proposed and rejected.
    pub attempts: u64,
    pub rejections: u64,
    /// Rejections by cause (a move may have several): through a wall, beyond a tether,
    /// into a neighbour.
    pub rejected_wall: u64,
    pub rejected_tether: u64,
    pub rejected_contact: u64,
    /// Tethers made between particles, and dockings (tethers to the wall).
    pub bindings: u64,
    pub dockings: u64,
    /// Tethers broken (off-rate, affinity loss, fusion).
    pub unbindings: u64,
    pub fusions: u64,
    pub insertions: u64,
}

/// The worst breach of a constraint in the current state (0 where none is breached).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Breaches {
    /// Largest (blocking distance − centre distance) over present pairs.
    pub overlap: f64,
    /// Largest (centre distance − tether length) over tethers.
    pub tether_excess: f64,
    /// Largest distance by which a particle pokes through a wall.
    pub wall_excess: f64,
}

/// The nerve terminal under time-stepped Brownian dynamics.
pub struct BdPnt {
    pnt: Pnt,
    world: Arc<World>,
    dt: f64,
    /// Free diffusion coefficient per species (0: does not move).
    d0: Vec<f64>,
    parts: Vec<Part>,
    cells: CellList,
    rng: Xoshiro256PlusPlus,
    /// Step boundaries passed: the state is at time `step · dt`.
    step: u64,
    /// Action potentials (step due, number, time), and how many have fired.
    action_potentials: Vec<(u64, u32, f64)>,
    fired: usize,
    recoveries: BinaryHeap<Reverse<(u64, u32)>>,
    fusions: BinaryHeap<Reverse<(u64, u32)>>,
    returns: BinaryHeap<Reverse<(u64, u32)>>,
    /// Tether breaks: (step due, particle holding the schedule, serial).
    breaks: BinaryHeap<Reverse<(u64, u32, u64)>>,
    next_serial: u64,
    released: usize,
    recycled: usize,
    pub counts: BdPntCounts,
    /// Fusions and insertions as (time, kind, particle), in order.
    pub log: Vec<(f64, &'static str, u32)>,
}

impl BdPnt {
    /// The nerve terminal of `pnt` at its start, stepped by `dt`, with random draws from
    /// `seed`.
    pub fn new(pnt: &Pnt, dt: f64, seed: u64) -> Result<BdPnt, String> {
        if !(dt.is_finite() && dt > 0.0) {
            return Err(format!("the BD time step must be positive, got {dt}"));
        }
        let sys = &pnt.scene.system;
        let world = sys.world.clone();
        let d0 = world
            .species
            .iter()
            .map(|s| {
                s.ri.map_or(0.0, |ri| {
                    ri_diffusion_coefficient(ri.kt, s.mass, ri.rate, ri.alpha)
                })
            })
            .collect();
        let mut parts: Vec<Part> = sys
            .particles
            .iter()
            .map(|p| Part {
                species: p.species,
                x: p.position,
                present: true,
                affinity: true,
                links: Vec::new(),
            })
            .collect();
        let mut next_serial = 1;
        for t in &sys.tethers {
            let link = |other| Link {
                tether: Tether {
                    other,
                    length: t.length,
                },
                serial: next_serial,
                dynamic: false,
                breaks_at: None,
            };
            parts[t.a as usize].links.push(link(t.other));
            if let TetherEnd::Particle(b) = t.other {
                parts[b as usize].links.push(link(TetherEnd::Particle(t.a)));
            }
            next_serial += 1;
        }
        let reach = world.pairs.iter().map(|p| p.blocking).fold(0.0, f64::max);
        let lo = pnt.center - DVec3::splat(pnt.radius);
        let mut cells = CellList::empty(lo, 2.0 * pnt.radius, reach, parts.len(), false);
        for (i, p) in parts.iter().enumerate() {
            cells.insert(i, p.x);
        }
        let mut b = BdPnt {
            pnt: pnt.clone(),
            world,
            dt,
            d0,
            parts,
            cells,
            rng: Xoshiro256PlusPlus::seed_from_u64(seed),
            step: 0,
            action_potentials: Vec::new(),
            fired: 0,
            recoveries: BinaryHeap::new(),
            fusions: BinaryHeap::new(),
            returns: BinaryHeap::new(),
            breaks: BinaryHeap::new(),
            next_serial,
            released: 0,
            recycled: 0,
            counts: BdPntCounts::default(),
            log: Vec::new(),
        };
        b.action_potentials = pnt
            .action_potentials
            .iter()
            .enumerate()
            .map(|(k, &t)| (b.step_at(t), k as u32, t))
            .collect();
        Ok(b)
    }

    /// Simulated time now.
    pub fn time(&self) -> f64 {
        self.step as f64 * self.dt
    }

    /// The first step boundary at or after `t` (a time within rounding of a boundary is on
    /// it).
    fn step_at(&self, t: f64) -> u64 {
        let s = t / self.dt;
        let k = s.round();
        if (s - k).abs() <= 1e-9 * s.abs().max(1.0) {
            k.max(0.0) as u64
        } else {
            s.ceil().max(0.0) as u64
        }
    }

    /// Steps until the state is at the first boundary at or after `t`, with everything due
    /// there done.
    pub fn run_to(&mut self, t: f64) {
        let target = self.step_at(t);
        while self.step < target {
            self.boundary();
            self.sweep();
            self.step += 1;
            self.counts.steps += 1;
        }
        self.boundary();
    }

    /// The observables now.
    pub fn sample(&self) -> Sample {
        let views: Vec<ParticleView> = self
            .parts
            .iter()
            .map(|p| ParticleView {
                species: p.species,
                present: p.present,
                position: p.x,
                links: &p.links,
            })
            .collect();
        sample_of(&self.pnt, self.time(), &views, self.released, self.recycled)
    }

    /// Everything scheduled at or before the current boundary: action potentials, fusions,
    /// returns, affinity recoveries and tether breaks, in that order.
    fn boundary(&mut self) {
        while let Some(&(at, k, t)) = self.action_potentials.get(self.fired) {
            if at > self.step {
                break;
            }
            self.fired += 1;
            self.action_potential(k, t);
        }
        for id in due(&mut self.fusions, self.step) {
            self.fuse(id);
        }
        for id in due(&mut self.returns, self.step) {
            self.insert(id);
        }
        for id in due(&mut self.recoveries, self.step) {
            self.parts[id as usize].affinity = true;
        }
        while let Some(&Reverse((at, i, serial))) = self.breaks.peek() {
            if at > self.step {
                break;
            }
            self.breaks.pop();
            self.detach(i, serial);
        }
    }

    /// Action potential `k` at scene time `t`: synapsin loses its affinity (its tethers
    /// break) and recovers at the kinase's rate; each docked vesicle fuses with the release
    /// probability after the fusion delay.
    fn action_potential(&mut self, k: u32, t: f64) {
        let seed = self.world.seed;
        if let Some(s) = self.pnt.synapsin {
            self.recoveries.clear();
            let rate = self.pnt.spec.affinity_recovery_rate;
            for id in 0..self.parts.len() as u32 {
                if self.parts[id as usize].species != s {
                    continue;
                }
                self.set_affinity_off(id);
                if rate > 0.0 {
                    let back = t + affinity_recovery_delay(seed, id, k, rate);
                    self.recoveries.push(Reverse((self.step_at(back), id)));
                }
            }
        }
        let (p, delay) = (
            self.pnt.spec.release_probability,
            self.pnt.spec.fusion_delay,
        );
        for id in 0..self.parts.len() as u32 {
            let q = &self.parts[id as usize];
            let docked = q.present
                && q.species == self.pnt.vesicle
                && q.links
                    .iter()
                    .any(|l| l.dynamic && matches!(l.tether.other, TetherEnd::Anchor(_)));
            if docked && fuses(seed, id, k, p) {
                self.fusions.push(Reverse((self.step_at(t + delay), id)));
            }
        }
    }

    fn set_affinity_off(&mut self, id: u32) {
        let p = &mut self.parts[id as usize];
        p.affinity = false;
        for s in crate::tps::responder::broken_by_affinity_loss(&p.links) {
            self.detach(id, s);
        }
    }

    /// Exocytosis: the vesicle leaves with all its tethers, and comes back after the
    /// recycle delay if the scene recycles.
    fn fuse(&mut self, id: u32) {
        let i = id as usize;
        if !self.parts[i].present {
            return;
        }
        let serials: Vec<u64> = self.parts[i].links.iter().map(|l| l.serial).collect();
        for s in serials {
            self.detach(id, s);
        }
        self.parts[i].present = false;
        self.cells.remove(i, self.parts[i].x);
        self.released += 1;
        self.counts.fusions += 1;
        let t = self.time();
        self.log.push((t, "fusion", id));
        if let Some(d) = self.pnt.spec.recycle_delay {
            self.returns.push(Reverse((self.step_at(t + d), id)));
        }
    }

    /// Recycling: the vesicle comes back at a free spot with affinity and no tethers; if
    /// none is found it stays away, as in the event-driven model.
    fn insert(&mut self, id: u32) {
        let i = id as usize;
        if self.parts[i].present {
            return;
        }
        let (center, radius) = self.pnt.recycling_ball();
        let me = self.parts[i].species;
        let r = self.world.species[me as usize].radius;
        let (parts, world, rng) = (&self.parts, &self.world, &mut self.rng);
        let spot = insertion_spot(
            world,
            center,
            radius,
            r,
            |_| Xoshiro256PlusPlus::seed_from_u64(rng.next_u64()),
            |x| {
                parts.iter().enumerate().any(|(j, q)| {
                    q.present && j != i && (q.x - x).length() < world.pair(me, q.species).blocking
                })
            },
        );
        let Some(x) = spot else {
            return;
        };
        let p = &mut self.parts[i];
        p.x = x;
        p.present = true;
        p.affinity = true;
        p.links.clear();
        self.cells.insert(i, x);
        self.recycled += 1;
        self.counts.insertions += 1;
        self.log.push((self.time(), "insertion", id));
    }

    /// The responder's rule (`responder::has_free_site`).
    fn free_site(&self, i: usize, to_wall: bool) -> bool {
        let p = &self.parts[i];
        let valence = self.world.species[p.species as usize].valence;
        let sites = docking_sites(&self.world, p.species);
        has_free_site(&p.links, p.affinity, valence, sites, to_wall)
    }

    fn end_position(&self, end: TetherEnd) -> DVec3 {
        match end {
            TetherEnd::Particle(j) => self.parts[j as usize].x,
            TetherEnd::Anchor(a) => a,
        }
    }

    /// Makes a tether from `i` and schedules its break at the off-rate.
    fn attach(&mut self, i: u32, other: TetherEnd, length: f64, off_rate: f64) {
        let serial = self.next_serial;
        self.next_serial += 1;
        let link = Link {
            tether: Tether { other, length },
            serial,
            dynamic: true,
            breaks_at: None,
        };
        self.parts[i as usize].links.push(link);
        if let TetherEnd::Particle(j) = other {
            self.parts[j as usize].links.push(Link {
                tether: Tether {
                    other: TetherEnd::Particle(i),
                    length,
                },
                ..link
            });
            self.counts.bindings += 1;
        } else {
            self.counts.dockings += 1;
        }
        if off_rate > 0.0 {
            let at = self.time() + exponential(&mut self.rng, off_rate);
            let due = self.step_at(at).max(self.step + 1);
            self.breaks.push(Reverse((due, i, serial)));
        }
    }

    /// Breaks tether `serial` of particle `i` at both ends, if it still exists.
    fn detach(&mut self, i: u32, serial: u64) {
        let links = &mut self.parts[i as usize].links;
        let Some(pos) = links.iter().position(|l| l.serial == serial) else {
            return;
        };
        let link = links.remove(pos);
        if let TetherEnd::Particle(j) = link.tether.other {
            let lj = &mut self.parts[j as usize].links;
            if let Some(q) = lj.iter().position(|l| l.serial == serial) {
                lj.remove(q);
            }
        }
        self.counts.unbindings += 1;
    }

    /// One Euler–Maruyama sweep over the particles in index order.
    fn sweep(&mut self) {
        let mut contacts: Vec<usize> = Vec::new();
        for i in 0..self.parts.len() {
            let (si, x) = (self.parts[i].species, self.parts[i].x);
            let d = self.d0[si as usize];
            if !self.parts[i].present || d <= 0.0 {
                continue;
            }
            let y = x + standard_normal3(&mut self.rng) * (2.0 * d * self.dt).sqrt();
            self.counts.attempts += 1;
            let r = self.world.species[si as usize].radius;
            let wall = self.world.walls.iter().position(|w| w.crosses(y, r));
            let stretched = self.parts[i]
                .links
                .iter()
                .any(|l| (y - self.end_position(l.tether.other)).length() > l.tether.length);
            contacts.clear();
            let (parts, world) = (&self.parts, &self.world);
            self.cells.for_near(y, |j| {
                if j != i && parts[j].present {
                    let b = world.pair(si, parts[j].species).blocking;
                    if (parts[j].x - y).length_squared() < b * b {
                        contacts.push(j);
                    }
                }
                true
            });
            if wall.is_none() && !stretched && contacts.is_empty() {
                self.cells.relocate(i, x, y);
                self.parts[i].x = y;
                continue;
            }
            self.counts.rejections += 1;
            self.counts.rejected_wall += wall.is_some() as u64;
            self.counts.rejected_tether += stretched as u64;
            self.counts.rejected_contact += !contacts.is_empty() as u64;
            if let Some(w) = wall {
                self.try_dock(i, w, x, y);
            }
            contacts.sort_unstable();
            for &j in &contacts {
                self.try_bind(i, j);
            }
        }
    }

    fn try_bind(&mut self, i: usize, j: usize) {
        let (si, sj) = (self.parts[i].species, self.parts[j].species);
        let Some(rule) = self.world.pair(si, sj).binding else {
            return;
        };
        let tethered = self.parts[i]
            .links
            .iter()
            .any(|l| l.tether.other == TetherEnd::Particle(j as u32));
        if tethered || !self.free_site(i, false) || !self.free_site(j, false) {
            return;
        }
        // A tether made now must hold now.
        if (self.parts[i].x - self.parts[j].x).length() > rule.length {
            return;
        }
        if uniform01(&mut self.rng) < rule.probability {
            self.attach(
                i as u32,
                TetherEnd::Particle(j as u32),
                rule.length,
                rule.off_rate,
            );
        }
    }

    /// A move from `x` to `y` through wall `w`: docks at the crossing point if a docking
    /// rule covers it.
    fn try_dock(&mut self, i: usize, w: usize, x: DVec3, y: DVec3) {
        let si = self.parts[i].species;
        let Some(rule) = self
            .world
            .wall_bindings
            .iter()
            .find(|b| b.species == si && b.wall as usize == w)
            .copied()
        else {
            return;
        };
        if !self.free_site(i, true) {
            return;
        }
        let wall = self.world.walls[w];
        let r = self.world.species[si as usize].radius;
        let a = contact_crossing(&wall, r, x, y);
        if !rule.covers(&wall, a) || (a - x).length() > rule.length {
            return;
        }
        if uniform01(&mut self.rng) < rule.probability {
            self.attach(i as u32, TetherEnd::Anchor(a), rule.length, rule.off_rate);
        }
    }

    /// The worst breach of blocking, tethers and walls now (all pairs checked).
    pub fn breaches(&self) -> Breaches {
        let mut b = Breaches::default();
        let ps = &self.parts;
        for (i, p) in ps.iter().enumerate() {
            if !p.present {
                continue;
            }
            let r = self.world.species[p.species as usize].radius;
            if let Space::Sphere { center, radius } = self.world.space {
                b.wall_excess = b.wall_excess.max((p.x - center).length() - (radius - r));
            }
            for q in &ps[i + 1..] {
                if q.present {
                    let d = self.world.pair(p.species, q.species).blocking;
                    b.overlap = b.overlap.max(d - (q.x - p.x).length());
                }
            }
            for l in &p.links {
                let e = (p.x - self.end_position(l.tether.other)).length() - l.tether.length;
                b.tether_excess = b.tether_excess.max(e);
            }
        }
        b.overlap = b.overlap.max(0.0);
        b.tether_excess = b.tether_excess.max(0.0);
        b.wall_excess = b.wall_excess.max(0.0);
        b
    }

    /// Unwrapped positions of all particles (removed ones where they left).
    pub fn positions(&self) -> Vec<DVec3> {
        self.parts.iter().map(|p| p.x).collect()
    }
}

/// Where the centre's move from `x` (inside) to `y` (through `wall`) crosses the surface
/// of centres touching the wall.
fn contact_crossing(wall: &Wall, r: f64, x: DVec3, y: DVec3) -> DVec3 {
    let d = y - x;
    let s = match *wall {
        Wall::SphereInside { center, radius } => {
            let (p, rho) = (x - center, radius - r);
            let (a, b, c) = (d.length_squared(), p.dot(d), p.length_squared() - rho * rho);
            // c ≤ 0 (x inside): the root in [0, 1], cancellation-free for b > 0.
            let disc = (b * b - a * c).max(0.0).sqrt();
            if b > 0.0 {
                -c / (b + disc)
            } else {
                (disc - b) / a
            }
        }
        Wall::Plane { axis, high, at } => {
            let face = if high { at - r } else { at + r };
            (face - x[axis]) / d[axis]
        }
    };
    x + d * s.clamp(0.0, 1.0)
}

fn due(q: &mut BinaryHeap<Reverse<(u64, u32)>>, step: u64) -> Vec<u32> {
    let mut ids = Vec::new();
    while let Some(&Reverse((at, id))) = q.peek() {
        if at > step {
            break;
        }
        q.pop();
        ids.push(id);
    }
    ids.sort_unstable();
    ids
}

/// A baseline run's series and what it cost.
#[derive(Clone, Debug)]
pub struct BdPntRun {
    pub samples: Vec<Sample>,
    pub counts: BdPntCounts,
    pub seconds: f64,
}

/// Runs the baseline on `pnt` up to `until`, sampling on the event-driven run's grid (every
/// `pnt.sample_interval` and at the end) at the first step boundary at or after each time.
pub fn run_bd_pnt(pnt: &Pnt, dt: f64, seed: u64, until: f64) -> Result<BdPntRun, String> {
    let started = Instant::now();
    let grid = stop_grid(until, pnt.spec.sample_interval, "pnt.sample_interval")?;
    let mut bd = BdPnt::new(pnt, dt, seed)?;
    let mut samples = Vec::with_capacity(grid.len());
    for t in grid {
        bd.run_to(t);
        samples.push(Sample { t, ..bd.sample() });
    }
    Ok(BdPntRun {
        samples,
        counts: bd.counts,
        seconds: started.elapsed().as_secs_f64(),
    })
}

/// The runs of the `brownian-pnt` suite: the compact PNT scene shortened to `until` with
/// its action potentials moved inside that span.
#[derive(Clone, Debug, PartialEq)]
pub struct BdPntPlan {
    pub until: f64,
    /// Action potentials: first, interval, count.
    pub action_potentials: (f64, f64, u32),
    /// Seeds of the event-driven reference runs (scene seeds: each its own start too).
    pub tps_seeds: Vec<u64>,
    /// Seeds the baseline runs at every step (the scene seed and the baseline's draws).
    pub bd_seeds: Vec<u64>,
    pub steps: Vec<f64>,
}

pub fn bd_pnt_plan(quick: bool) -> BdPntPlan {
    if quick {
        BdPntPlan {
            until: 40.0,
            action_potentials: (20.0, 10.0, 2),
            tps_seeds: vec![1, 2],
            bd_seeds: vec![1],
            steps: vec![1.0, 0.2],
        }
    } else {
        BdPntPlan {
            until: 400.0,
            action_potentials: (200.0, 100.0, 2),
            tps_seeds: vec![1, 2, 3, 4],
            bd_seeds: vec![1, 2, 3, 4],
            steps: vec![1.0, 0.5, 0.2, 0.1, 0.05, 0.02, 0.01],
        }
    }
}

/// The compact PNT scene with `plan`'s span and action potentials, at scene seed `seed`.
pub fn bd_pnt_scene(plan: &BdPntPlan, seed: u64) -> Result<Pnt, String> {
    bd_pnt_scene_with(plan, seed, &[])
}

/// [`bd_pnt_scene`] with further `(dotted key, value)` edits, as `sweep` makes them.
pub fn bd_pnt_scene_with(
    plan: &BdPntPlan,
    seed: u64,
    edits: &[(&str, &str)],
) -> Result<Pnt, String> {
    let file = "the compact PNT scene";
    let mut doc =
        super::compact_pnt_document(file, seed, plan.until, Some(plan.action_potentials))?;
    for (k, v) in edits {
        crate::pnt::sweep::set_key(&mut doc, file, k, v)?;
    }
    if let Some(toml::Value::Table(t)) = doc.get_mut("pnt") {
        t.remove("snapshots");
    }
    let text = toml::to_string(&doc).map_err(|e| format!("{file}: {e}"))?;
    let name = format!("{file} (until {}, seed {seed})", plan.until);
    let scene = crate::scene::parse_scene(&text, &name).map_err(|e| e.to_string())?;
    Pnt::from_scene(scene).map_err(|e| e.to_string())
}

/// An observable of the series: its name and how a sample gives it.
pub type Observable = (&'static str, fn(&Sample) -> f64);

/// The observables the suite compares.
pub const OBSERVABLES: [Observable; 3] = [
    ("mean normalized distance", |s| s.mean_normalized_distance),
    ("vesicles remaining", |s| s.vesicles_remaining as f64),
    ("bound synapsin fraction", |s| s.bound_synapsin_fraction),
];

/// The pointwise mean of several series.
fn mean_series(runs: &[Vec<f64>]) -> Vec<f64> {
    let n = runs[0].len();
    (0..n)
        .map(|k| runs.iter().map(|r| r[k]).sum::<f64>() / runs.len() as f64)
        .collect()
}

/// The error norm of the suite: RMS over sample times of `series` against `reference`.
pub fn rms_between(series: &[f64], reference: &[f64]) -> f64 {
    let s: f64 = series
        .iter()
        .zip(reference)
        .map(|(x, r)| (x - r).powi(2))
        .sum();
    (s / reference.len() as f64).sqrt()
}

/// The `brownian-pnt` suite: event-driven PNT runs at every reference seed, the baseline at
/// every step, and per run and observable the RMS over sample times of its series against
/// the mean series of the event-driven runs (a reference run: against the mean of the
/// others, which makes it the seed-to-seed noise floor of one run).
pub fn bd_pnt_suite(o: &AccuracyOptions) -> Result<Vec<Row>, String> {
    let plan = bd_pnt_plan(o.quick);
    if plan.tps_seeds.len() < 2 {
        return Err("brownian-pnt needs at least two reference seeds".into());
    }
    let mut tps: Vec<(u64, Vec<Sample>, u64, f64)> = Vec::new();
    for &seed in &plan.tps_seeds {
        let pnt = bd_pnt_scene(&plan, seed)?;
        let started = Instant::now();
        let r = run_pnt(&pnt, &PntRunOptions::default()).map_err(|e| e.to_string())?;
        let secs = started.elapsed().as_secs_f64();
        if o.progress {
            eprintln!(
                "brownian-pnt TPS seed {seed}: {} events, {secs:.2} s",
                r.stats.events
            );
        }
        tps.push((seed, r.samples, r.stats.events, secs));
    }
    let mut bd: Vec<(u64, f64, BdPntRun)> = Vec::new();
    for &seed in &plan.bd_seeds {
        let pnt = bd_pnt_scene(&plan, seed)?;
        for &dt in &plan.steps {
            let r = run_bd_pnt(&pnt, dt, seed, plan.until)?;
            if o.progress {
                eprintln!(
                    "brownian-pnt BD seed {seed}, dt = {dt}: {} moves, {:.1}% rejected ({:.1}% by tethers, {:.1}% by neighbours, {:.1}% by the wall), {} bindings, {} dockings, {} fusions, {:.2} s",
                    r.counts.attempts,
                    100.0 * r.counts.rejections as f64 / r.counts.attempts.max(1) as f64,
                    100.0 * r.counts.rejected_tether as f64 / r.counts.attempts.max(1) as f64,
                    100.0 * r.counts.rejected_contact as f64 / r.counts.attempts.max(1) as f64,
                    100.0 * r.counts.rejected_wall as f64 / r.counts.attempts.max(1) as f64,
                    r.counts.bindings,
                    r.counts.dockings,
                    r.counts.fusions,
                    r.seconds
                );
            }
            bd.push((seed, dt, r));
        }
    }
    let len = tps[0].1.len();
    if tps.iter().any(|r| r.1.len() != len) || bd.iter().any(|r| r.2.samples.len() != len) {
        return Err("brownian-pnt: the runs' series have different sample grids".into());
    }
    let mut rows = Vec::new();
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    for (obs, f) in OBSERVABLES {
        let values = |run: &[Sample]| run.iter().map(f).collect::<Vec<f64>>();
        let all: Vec<Vec<f64>> = tps.iter().map(|r| values(&r.1)).collect();
        let reference = mean_series(&all);
        let row = |series: String, knob_value: f64, own: &[f64], refs: &[f64], n_refs: usize| {
            let rms = rms_between(own, refs);
            let ref_mean = mean(refs);
            Row {
                suite: "brownian-pnt",
                series,
                knob: "bd_time_step",
                knob_value,
                observable: obs,
                value: rms,
                stat_error: f64::NAN,
                reference: 0.0,
                reference_kind: "exact run",
                events: 0,
                wall_seconds: 0.0,
                extra: vec![
                    ("series_mean", mean(own)),
                    ("reference_mean", ref_mean),
                    ("relative_rms", rms / ref_mean.abs()),
                    ("reference_seeds", n_refs as f64),
                ],
            }
        };
        for (k, (seed, _, events, secs)) in tps.iter().enumerate() {
            let others: Vec<Vec<f64>> = (0..all.len())
                .filter(|&m| m != k)
                .map(|m| all[m].clone())
                .collect();
            let mut r = row(
                TPS_SERIES.into(),
                0.0,
                &all[k],
                &mean_series(&others),
                others.len(),
            );
            r.events = *events;
            r.wall_seconds = *secs;
            r.extra.push(("seed", *seed as f64));
            rows.push(r);
        }
        let rejected = |c: &BdPntCounts| c.rejections as f64 / c.attempts.max(1) as f64;
        for (seed, dt, run) in &bd {
            let own = values(&run.samples);
            let mut r = row(format!("BD seed {seed}"), *dt, &own, &reference, tps.len());
            r.events = run.counts.attempts;
            r.wall_seconds = run.seconds;
            r.extra.push(("seed", *seed as f64));
            r.extra.push(("rejected_fraction", rejected(&run.counts)));
            let c = &run.counts;
            let per_move = |n: u64| n as f64 / c.attempts.max(1) as f64;
            r.extra
                .push(("rejected_by_wall", per_move(c.rejected_wall)));
            r.extra
                .push(("rejected_by_tether", per_move(c.rejected_tether)));
            r.extra
                .push(("rejected_by_contact", per_move(c.rejected_contact)));
            rows.push(r);
        }
        // The baseline's mean over its seeds: most of the seed noise averages out, so what
        // is left above the reference's own noise is the method's bias.
        if plan.bd_seeds.len() > 1 {
            for &dt in &plan.steps {
                let runs: Vec<&BdPntRun> = bd.iter().filter(|r| r.1 == dt).map(|r| &r.2).collect();
                let own = mean_series(&runs.iter().map(|r| values(&r.samples)).collect::<Vec<_>>());
                let mut r = row(
                    format!("BD mean of {} seeds", runs.len()),
                    dt,
                    &own,
                    &reference,
                    tps.len(),
                );
                r.events = runs.iter().map(|r| r.counts.attempts).sum();
                r.wall_seconds = runs.iter().map(|r| r.seconds).sum();
                let rej = runs.iter().map(|r| rejected(&r.counts)).sum::<f64>();
                r.extra.push(("rejected_fraction", rej / runs.len() as f64));
                rows.push(r);
            }
        }
    }
    Ok(rows)
}

/// Series name of the event-driven rows (each against the mean of the other seeds).
pub const TPS_SERIES: &str = "TPS exact one seed";

/// `brownian-pnt_<observable>_seconds.png/.svg`: RMS error of the series against wall
/// seconds, log–log, one series per method (the event-driven runs are the noise floor).
pub fn bd_pnt_plots(rows: &[Row], out: &Path) -> Result<Vec<PathBuf>, String> {
    let mut files = Vec::new();
    for (obs, _) in OBSERVABLES {
        let mut keyed: Vec<(&str, XySeries)> = Vec::new();
        for r in rows.iter().filter(|r| r.observable == obs) {
            let (x, y) = (r.wall_seconds, r.abs_error());
            if !(x > 0.0 && y > 0.0 && x.is_finite() && y.is_finite()) {
                continue;
            }
            match keyed.iter_mut().find(|k| k.0 == r.series) {
                Some(k) => k.1.points.push((x, y)),
                None => keyed.push((
                    &r.series,
                    XySeries {
                        name: if r.series == TPS_SERIES {
                            "TPS, one exact run (noise floor)".to_string()
                        } else {
                            format!("{}, dt from {} down", r.series, r.knob_value)
                        },
                        points: vec![(x, y)],
                        y_intervals: None,
                    },
                )),
            }
        }
        let mut series: Vec<XySeries> = keyed.into_iter().map(|k| k.1).collect();
        if series.is_empty() {
            continue;
        }
        for s in &mut series {
            if s.name.starts_with("TPS") {
                s.points.sort_by(|a, b| a.0.total_cmp(&b.0));
            }
        }
        let xs = series.iter().flat_map(|s| s.points.iter().map(|p| p.0));
        let (lo, hi) = xs.fold((f64::INFINITY, 0.0f64), |(a, b), x| (a.min(x), b.max(x)));
        let stem = out.join(format!("brownian-pnt_{}_seconds", super::slug(obs)));
        files.extend(
            xy_plot(
                &stem,
                &format!("brownian-pnt: RMS error of {obs} over time against wall seconds"),
                "wall seconds",
                &format!("RMS error of {obs}"),
                &series,
                hi >= 10.0 * lo,
                true,
            )
            .map_err(|e| e.to_string())?,
        );
    }
    Ok(files)
}
