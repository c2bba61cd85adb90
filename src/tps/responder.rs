//! The responder: the one model that knows masses and velocities. It turns collisions and
//! random impulses into new trajectories (responses), makes and breaks tethers, removes
//! particles, and outputs one physics record per event. It is also where the run's physics
//! statistics are accumulated, since every physics event passes through it.

use std::cmp::Reverse;
use std::collections::BinaryHeap;
use std::sync::Arc;

use glam::DVec3;

use super::msg::{
    Collision, EventKind, Msg, PhysicsRecord, Response, Signal, SyncState, Tether, TetherChange,
    TetherEnd, Trajectory, NONE,
};
use super::physics;
use super::rng::{exponential, keyed_rng, standard_normal3, uniform01, DrawKind};
use super::world::{Wall, World};
use crate::devs::{Atomic, Bag, DevsError, Outbox, Outgoing, PortId, Time};

/// Output ports of the responder.
pub mod port {
    use crate::devs::PortId;
    pub const RESPONSE: PortId = 0;
    pub const COLLISION: PortId = 1;
    pub const IMPULSE: PortId = 2;
    pub const ATTACHMENT: PortId = 3;
    pub const DETACHMENT: PortId = 4;
    pub const ESCAPE: PortId = 5;
    pub const LOADING: PortId = 6;
    pub const RESTITUTION: PortId = 7;
    pub const INSERTION: PortId = 8;
    /// A re-synchronised particle's tethers, as a whole (to the detector, like responses):
    /// the engine's, not physics.
    pub const RESYNC: PortId = 9;
    pub const NAMES: [&str; 10] = [
        "response",
        "collision",
        "impulse",
        "attachment",
        "detachment",
        "escape",
        "loading",
        "restitution",
        "insertion",
        "resync",
    ];
    /// Input ports.
    pub const IN_COLLISION: PortId = 0;
    pub const IN_IMPULSE: PortId = 1;
    pub const IN_TRANSITION: PortId = 2;
    pub const IN_REMOVE: PortId = 3;
    pub const IN_INSERT: PortId = 4;
    pub const IN_SYNC: PortId = 5;
    pub const IN_NAMES: [&str; 6] = [
        "collision",
        "impulse",
        "transition",
        "remove",
        "insert",
        "sync",
    ];
}

/// A tether as the responder keeps it.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Link {
    pub tether: Tether,
    /// Identifies this tether among all ever made, so that a scheduled break of a tether
    /// that is gone already does nothing.
    pub serial: u64,
    /// Made by a binding rule (breaks on affinity loss); static tethers never break.
    pub dynamic: bool,
    /// When the tether breaks at its off-rate, on the end that made it (the other end and
    /// tethers that never break: `None`). The schedule lives with the particle, so that a
    /// state assembled particle by particle (the sector engine) carries it along.
    #[serde(default)]
    pub breaks_at: Option<Time>,
}

/// A particle's tethers. Almost every particle of a large system holds none, so the list
/// costs one pointer while empty (a `Vec` costs three words): `None` is the only empty
/// form, so that equal lists compare equal. Checkpoints store it as a plain sequence.
// The box is the point: it makes the empty list one word.
#[allow(clippy::box_collection)]
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Links(Option<Box<Vec<Link>>>);

impl Links {
    pub fn push(&mut self, link: Link) {
        self.0.get_or_insert_with(Default::default).push(link);
    }

    /// Removes and returns the link at `index`, which must be in range.
    pub fn remove(&mut self, index: usize) -> Link {
        let list = self
            .0
            .as_mut()
            .unwrap_or_else(|| panic!("link {index} of a particle without tethers"));
        let link = list.remove(index);
        if list.is_empty() {
            self.0 = None;
        }
        link
    }

    pub fn clear(&mut self) {
        self.0 = None;
    }
}

impl std::ops::Deref for Links {
    type Target = [Link];
    fn deref(&self) -> &[Link] {
        self.0.as_deref().map_or(&[], Vec::as_slice)
    }
}

impl std::ops::DerefMut for Links {
    fn deref_mut(&mut self) -> &mut [Link] {
        self.0.as_deref_mut().map_or(&mut [], Vec::as_mut_slice)
    }
}

impl<'a> IntoIterator for &'a Links {
    type Item = &'a Link;
    type IntoIter = std::slice::Iter<'a, Link>;
    fn into_iter(self) -> Self::IntoIter {
        self.iter()
    }
}

impl From<Vec<Link>> for Links {
    fn from(list: Vec<Link>) -> Links {
        Links((!list.is_empty()).then(|| Box::new(list)))
    }
}

impl serde::Serialize for Links {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_seq(self.iter())
    }
}

impl<'de> serde::Deserialize<'de> for Links {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Links, D::Error> {
        Vec::<Link>::deserialize(d).map(Links::from)
    }
}

#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Particle {
    pub traj: Trajectory,
    /// The particle's event count: it keys the particle's random draws, so it is the same
    /// in every engine.
    pub counter: u32,
    /// Validity token of the trajectory within one set of models: bumped by every new
    /// trajectory, and by a sector's re-synchronisation of a halo copy, so that predictions
    /// made from an older trajectory are recognised as stale.
    #[serde(default)]
    pub tick: u32,
    /// Mass and inverse mass are the species' ([`World::mass`], [`World::inv_mass`]).
    pub species: u16,
    /// Periodic image of the trajectory's start point, for unwrapped positions.
    pub image: [i32; 3],
    pub present: bool,
    pub affinity: bool,
    pub links: Links,
}

impl Particle {
    /// In the system and free to move (not of an immovable species): the particles whose
    /// kinetic energy, momentum and displacement the statistics count.
    #[inline]
    pub fn is_mobile(&self, world: &World) -> bool {
        self.present && world.inv_mass(self.species) > 0.0
    }
}

/// The serials of the tethers a particle loses with its affinity: those a binding rule made
/// (static tethers never break). Every model of a terminal applies this one rule.
pub fn broken_by_affinity_loss(links: &[Link]) -> Vec<u64> {
    links
        .iter()
        .filter(|l| l.dynamic)
        .map(|l| l.serial)
        .collect()
}

/// The docking sites a particle of `species` has apart from its valence: a docking rule's
/// `sites`, if the species' rules give them (validation makes them agree).
pub fn docking_sites(world: &World, species: u16) -> Option<u32> {
    world
        .wall_bindings
        .iter()
        .find(|b| b.species == species)
        .and_then(|b| b.sites)
}

/// Whether a particle holding `links`, with `affinity`, can take one more tether: to a
/// particle (`to_wall` false) or to a wall point (`to_wall` true: docking). Every tether
/// takes one of the species' `valence` sites, unless the species has docking `sites` of
/// its own: then its docking tethers take those and leave its valence to binding. Every
/// model of a terminal applies this one rule.
pub fn has_free_site(
    links: &[Link],
    affinity: bool,
    valence: u32,
    sites: Option<u32>,
    to_wall: bool,
) -> bool {
    if !affinity {
        return false;
    }
    let Some(sites) = sites else {
        return (links.len() as u32) < valence;
    };
    let docked = links
        .iter()
        .filter(|l| l.dynamic && matches!(l.tether.other, TetherEnd::Anchor(_)))
        .count() as u32;
    if to_wall {
        docked < sites
    } else {
        (links.len() as u32 - docked) < valence
    }
}

/// The responder's own counters of the statistics window. Physics counts and diagnostics
/// (collisions, virial, overlap, tether excess) are not here: they are reduced from the
/// physics records in canonical order ([`super::observe::PhysicsTally`]), for every engine.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ResponderStats {
    /// Collisions that arrived after one of their particles had moved on.
    pub stale: u64,
    /// Collisions that were loaded, and group restitutions.
    pub loads: u64,
    pub restitutions: u64,
    /// The most particles one loaded group held.
    pub max_group_size: u64,
    /// Removed particles put back.
    pub insertions: u64,
}

/// One pending load: the collision it stands for and the relative motion it took away.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Load {
    pub a: u32,
    pub b: u32,
    /// Contact normal of the collision, for its impulse at restitution.
    pub n: DVec3,
    /// Velocity each member gave up to the group's common velocity, given back at
    /// restitution.
    pub given: Vec<(u32, DVec3)>,
    /// The bodies that collided: the members moving with `a` and with `b` just before the
    /// load (each a rigid group or a lone particle). At restitution the impulse acts on
    /// these bodies whole, so each stays rigid while older loads inside it are undone, and
    /// energy comes back exactly for e = 1.
    pub side_a: Vec<u32>,
    pub side_b: Vec<u32>,
}

/// A loaded group: particles that move together at their common velocity until
/// restitution. Groups form a forest: a particle is in at most one group, and only a load
/// between two groups merges them (a tree edge), so a merge never makes a cycle; a load
/// inside one group (a chord, after a wall or impulse broke its common motion) joins
/// nothing. Restitution undoes the loads in reverse order, each giving back exactly the
/// velocities it took, and then applies that collision's impulse.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Group {
    pub members: Vec<u32>,
    pub loads: Vec<Load>,
    /// Loads that merged two groups: always `members.len() - 1`.
    pub edges: usize,
    pub serial: u64,
}

#[derive(Clone)]
enum Action {
    Collision(Collision),
    Impulse(u32, DVec3),
    Remove(u32, EventKind),
    Insert(u32, DVec3, f64),
    Signal(Signal),
}

impl Action {
    fn key(&self) -> (u8, u32, u32, u32) {
        match self {
            Action::Collision(c) => (c.kind as u8, c.i, c.j, c.aux),
            Action::Impulse(id, _) => (EventKind::Impulse as u8, *id, 0, 0),
            Action::Remove(id, k) => (*k as u8, *id, 0, 0),
            Action::Insert(id, _, _) => (EventKind::Insertion as u8, *id, 0, 0),
            Action::Signal(_) => (u8::MAX, 0, 0, 0),
        }
    }
}

pub struct Responder {
    world: Arc<World>,
    parts: Vec<Particle>,
    out: Outgoing<Msg>,
    breaks: BinaryHeap<Reverse<(Time, u32, u64)>>,
    next_serial: u64,
    groups: Vec<Group>,
    /// Each particle's loaded group (`NONE`: none); empty in a scene without loading,
    /// which never forms a group. Read through [`Responder::group`].
    group_of: Vec<u32>,
    /// Insertions over the whole run (statistics windows reset `stats`, not this).
    inserted_total: u64,
    free_groups: Vec<u32>,
    restitutions: BinaryHeap<Reverse<(Time, u32, u64)>>,
    stats: ResponderStats,
    actions: Vec<Action>,
    /// Collision-virial term of the load or restitution being recorded.
    pending_virial: f64,
    /// The TC model only: each particle's last collision (empty without `tc`).
    last_collision: Vec<Option<Time>>,
    /// Watches for inelastic collapse onto a curved constraint (no `tc`, e < 1).
    collapse: CollapseWatch,
}

/// Sliding retractions ([`physics::sliding_retraction`]) of one pair in a row, with no
/// sliding retraction of another pair between, that make an inelastic collapse. A grazing
/// retraction happens by chance once in ~1e9; a collapsing pair makes one per event.
pub const COLLAPSE_RUN: u32 = 1000;

/// The pair of the latest sliding retraction, how many it made in a row, and when a run of
/// [`COLLAPSE_RUN`] was first reached. It only reports: the physics goes on unchanged.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
struct CollapseWatch {
    pair: (u32, u32),
    run: u32,
    found: Option<(Time, u32, u32)>,
}

impl CollapseWatch {
    fn retraction(&mut self, i: u32, j: u32, sliding: bool, t: Time) {
        if !sliding {
            if self.pair == (i, j) {
                self.run = 0;
            }
            return;
        }
        if self.pair != (i, j) {
            self.pair = (i, j);
            self.run = 0;
        }
        self.run += 1;
        if self.run >= COLLAPSE_RUN && self.found.is_none() {
            self.found = Some((t, i, j));
        }
    }
}

/// The responder's state besides its particles, at an event boundary (nothing pending to
/// emit): scheduled tether breaks and restitutions, loaded groups, serial counters, stats.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ResponderState {
    pub breaks: Vec<(Time, u32, u64)>,
    pub next_serial: u64,
    pub groups: Vec<Group>,
    pub group_of: Vec<u32>,
    pub inserted_total: u64,
    pub free_groups: Vec<u32>,
    pub restitutions: Vec<(Time, u32, u64)>,
    pub stats: ResponderStats,
    /// The TC model only: each particle's last collision (empty without `tc`).
    #[serde(default)]
    pub last_collision: Vec<Option<Time>>,
}

impl ResponderState {
    /// Whether the state holds anything a window over part of space cannot split: loaded
    /// groups or pending restitutions (tether breaks ride on their particles' links).
    pub fn has_shared_schedule(&self) -> bool {
        !self.restitutions.is_empty() || self.groups.iter().any(|g| !g.members.is_empty())
    }
}

/// The serial of a tether made by particle `i` at its event count `counter`: unique (a
/// particle makes at most one tether per event), above every static tether's, and the same
/// whichever set of models makes it (a global count would differ between sectors).
fn dynamic_serial(i: u32, counter: u32) -> u64 {
    (1 << 63) | ((i as u64) << 32) | counter as u64
}

/// Where recycling puts a removed particle of radius `r` back: the first of up to 10,000
/// tries that lies in the ball (`center`, `radius`), inside every wall, and where `clash`
/// finds no particle within blocking distance. Try `k` draws its point from `rng_for(k)`:
/// uniform in the cube around the ball, kept if inside it. `None` if every try fails.
pub fn insertion_spot<R: rand::RngCore>(
    world: &World,
    center: DVec3,
    radius: f64,
    r: f64,
    mut rng_for: impl FnMut(u64) -> R,
    clash: impl Fn(DVec3) -> bool,
) -> Option<DVec3> {
    for attempt in 0..10_000u64 {
        let mut rng = rng_for(attempt);
        let u = DVec3::new(
            uniform01(&mut rng),
            uniform01(&mut rng),
            uniform01(&mut rng),
        ) * 2.0
            - DVec3::ONE;
        if u.length_squared() > 1.0 {
            continue;
        }
        let x = center + u * radius;
        if world.walls.iter().any(|w| w.crosses(x, r)) || clash(x) {
            continue;
        }
        return Some(x);
    }
    None
}

/// Unwrapped position of `p` at `t`: its trajectory plus the periodic images it crossed.
pub fn unwrapped_position(world: &World, p: &Particle, t: Time) -> DVec3 {
    let l = world.space.box_len();
    p.traj.at(t)
        + DVec3::new(
            p.image[0] as f64 * l.x,
            p.image[1] as f64 * l.y,
            p.image[2] as f64 * l.z,
        )
}

impl Responder {
    pub fn new(world: Arc<World>, parts: Vec<Particle>) -> Responder {
        let next_serial = parts.iter().map(|p| p.links.len() as u64).sum::<u64>() + 1;
        let n = parts.len();
        let world_tc = world.tc.is_some();
        let loads = world.active_loading().is_some();
        Responder {
            groups: Vec::new(),
            group_of: if loads { vec![NONE; n] } else { Vec::new() },
            inserted_total: 0,
            free_groups: Vec::new(),
            restitutions: BinaryHeap::new(),
            world,
            parts,
            out: Outgoing::default(),
            breaks: BinaryHeap::new(),
            next_serial,
            stats: ResponderStats::default(),
            actions: Vec::new(),
            pending_virial: 0.0,
            last_collision: if world_tc { vec![None; n] } else { Vec::new() },
            collapse: CollapseWatch::default(),
        }
    }

    /// What both engines call after each step, `steps` being their kernel's count: every
    /// [`super::run::COLLAPSE_CHECK_STEPS`] steps, an inelastic collapse onto a tether or a
    /// sphere wall seen so far (a run of [`COLLAPSE_RUN`] sliding retractions of one pair
    /// in a scene with e < 1 and no `tc`) is the run's error.
    pub fn check_collapse(&self, steps: u64) -> Result<(), DevsError> {
        if steps % super::run::COLLAPSE_CHECK_STEPS != 0 {
            return Ok(());
        }
        match self.collapse.found {
            Some(c) => Err(super::observe::collapse_error(c, &self.world)),
            None => Ok(()),
        }
    }

    /// Notes a retraction of (i, j) at a curved constraint, `dx` pointing outwards along
    /// it and `dv` the relative velocity, where collapse is possible (e < 1, no `tc`).
    fn watch_retraction(&mut self, i: u32, j: u32, dx: DVec3, dv: DVec3, t: Time) {
        if self.world.restitution < 1.0 && self.world.tc.is_none() {
            let dist = dx.length();
            let normal = if dist > 0.0 { dx.dot(dv) / dist } else { 0.0 };
            let sliding = physics::sliding_retraction(normal, dv.length());
            self.collapse.retraction(i, j, sliding, t);
        }
    }

    pub fn particles(&self) -> &[Particle] {
        &self.parts
    }

    /// The responder's state at an event boundary: its particles and the rest.
    pub fn export(&self) -> (Vec<Particle>, ResponderState) {
        debug_assert!(
            self.out.is_empty(),
            "exported with output pending: not an event boundary"
        );
        let sorted = |h: &BinaryHeap<Reverse<(Time, u32, u64)>>| {
            let mut v: Vec<_> = h.iter().map(|r| r.0).collect();
            v.sort();
            v
        };
        (
            self.parts.clone(),
            ResponderState {
                // The links carry their breaks (see `Link::breaks_at`).
                breaks: Vec::new(),
                next_serial: self.next_serial,
                groups: self.groups.clone(),
                group_of: self.group_of.clone(),
                inserted_total: self.inserted_total,
                free_groups: self.free_groups.clone(),
                restitutions: sorted(&self.restitutions),
                stats: self.stats,
                last_collision: self.last_collision.clone(),
            },
        )
    }

    /// A responder continuing from an exported state.
    pub fn restore(world: Arc<World>, parts: Vec<Particle>, s: ResponderState) -> Responder {
        let mut r = Responder::new(world, parts);
        // Breaks ride on the links (`Link::breaks_at`; `s.breaks` is empty in every state
        // this build exports, and a listed break fires only where its link carries its
        // time, see `internal`). A break of a particle these models do not hold is not
        // theirs to make.
        let mut breaks: Vec<(Time, u32, u64)> = s.breaks;
        for (i, p) in r.parts.iter().enumerate() {
            if !p.present {
                continue;
            }
            for l in &p.links {
                if let Some(at) = l.breaks_at {
                    breaks.push((at, i as u32, l.serial));
                }
            }
        }
        breaks.sort();
        breaks.dedup();
        r.breaks = breaks.into_iter().map(Reverse).collect();
        r.next_serial = s.next_serial;
        r.groups = s.groups;
        if !r.group_of.is_empty() && s.group_of.len() == r.parts.len() {
            r.group_of = s.group_of;
        }
        r.inserted_total = s.inserted_total;
        r.free_groups = s.free_groups;
        r.restitutions = s.restitutions.into_iter().map(Reverse).collect();
        r.stats = s.stats;
        if s.last_collision.len() == r.last_collision.len() {
            r.last_collision = s.last_collision;
        }
        r
    }

    pub fn stats(&self) -> &ResponderStats {
        &self.stats
    }

    /// Removed particles put back over the whole run.
    pub fn insertions_total(&self) -> u64 {
        self.inserted_total
    }

    pub fn reset_stats(&mut self) {
        self.stats = ResponderStats::default();
    }

    pub fn world(&self) -> &World {
        &self.world
    }

    /// Unwrapped position of particle `i` at `t` (periodic images added back).
    pub fn unwrapped(&self, i: usize, t: Time) -> DVec3 {
        unwrapped_position(&self.world, &self.parts[i], t)
    }

    fn respond(&mut self, i: u32, x: DVec3, v: DVec3, t: Time) {
        let (x0, shift) = self.world.wrap(x);
        let p = &mut self.parts[i as usize];
        for (img, s) in p.image.iter_mut().zip(shift) {
            *img += s;
        }
        p.traj = Trajectory { x0, v, t0: t };
        p.counter = p.counter.wrapping_add(1);
        self.announce(i);
    }

    /// Sends particle `i`'s trajectory to the detector under a fresh validity token.
    fn announce(&mut self, i: u32) {
        let p = &mut self.parts[i as usize];
        p.tick = p.tick.wrapping_add(1);
        self.out.push(
            port::RESPONSE,
            Msg::Response(Response {
                id: i,
                traj: p.traj,
                counter: p.tick,
                present: p.present,
            }),
        );
    }

    /// Sets a halo copy to its owner's state, or takes in a particle these models did not
    /// hold (the sector engine, between windows), and gives the detector its tethers
    /// where they changed. The models then stand as models built over the owner's state.
    fn sync(&mut self, s: &SyncState) {
        let i = s.id;
        let p = &mut self.parts[i as usize];
        if !s.present {
            // Let go: the detector forgets it as it forgets a removed particle, with no
            // record. A model built without it would hold its partners' ends of their
            // tethers and schedule none of its own breaks: its links go, so the breaks it
            // made find no tether (see `internal`); a take-in brings them back.
            debug_assert!(p.present);
            p.present = false;
            p.links = Links::default();
            self.announce(i);
            return;
        }
        let joins = !p.present;
        p.present = true;
        p.traj = s.traj;
        p.counter = s.counter;
        p.image = s.image;
        p.affinity = s.affinity;
        let relink = joins || p.links != s.links;
        if relink {
            // A particle taken in had no breaks scheduled here (see `restore`).
            let old = std::mem::replace(&mut p.links, s.links.clone());
            let scheduled: &[Link] = if joins { &[] } else { &old };
            for l in self.parts[i as usize].links.iter() {
                if let (Some(at), false) = (l.breaks_at, scheduled.contains(l)) {
                    // A break these models had and lost finds no tether and does nothing,
                    // as any break of a tether already gone.
                    self.breaks.push(Reverse((at, i, l.serial)));
                }
            }
        }
        // The response first: a particle taken in joins the detector before its tethers.
        self.announce(i);
        if relink {
            let tethers = self.parts[i as usize]
                .links
                .iter()
                .map(|l| l.tether)
                .collect();
            self.out.push(port::RESYNC, Msg::Tethers { id: i, tethers });
        }
    }

    fn record(&mut self, port: PortId, kind: EventKind, a: u32, b: u32) {
        // A load's or restitution's momentum exchange rides on its (first) record.
        let virial = match kind {
            EventKind::Loading | EventKind::Restitution => std::mem::take(&mut self.pending_virial),
            _ => 0.0,
        };
        self.record_with(port, kind, a, b, virial, 0.0);
    }

    /// A physics record with its diagnostics (see [`PhysicsRecord`]).
    fn record_with(
        &mut self,
        port: PortId,
        kind: EventKind,
        a: u32,
        b: u32,
        virial: f64,
        strain: f64,
    ) {
        let (a, b) = if b != NONE && b < a { (b, a) } else { (a, b) };
        let v = |k: u32| {
            if k == NONE {
                DVec3::ZERO
            } else {
                self.parts[k as usize].traj.v
            }
        };
        let rec = PhysicsRecord {
            kind,
            ids: [a, b],
            v: [v(a), v(b)],
            virial,
            strain,
        };
        self.out.push(port, Msg::Physics(rec));
    }

    fn valid(&self, id: u32, tick: u32) -> bool {
        let p = &self.parts[id as usize];
        p.present && p.tick == tick
    }

    fn collide(&mut self, c: Collision, t: Time) {
        if !self.valid(c.i, c.ci) || (c.j != NONE && !self.valid(c.j, c.cj)) {
            self.stats.stale += 1;
            return;
        }
        let e = self.restitution_at(&c, t);
        match c.kind {
            EventKind::Collision | EventKind::TetherCollision if c.j != NONE => {
                let (i, j) = (c.i as usize, c.j as usize);
                let tethered = self.parts[i]
                    .links
                    .iter()
                    .find(|l| l.tether.other == TetherEnd::Particle(c.j))
                    .map(|l| l.tether.length);
                if c.kind == EventKind::TetherCollision && tethered.is_none() {
                    self.stats.stale += 1;
                    return;
                }
                let xi = self.parts[i].traj.at(t);
                let xj = self.parts[j].traj.at(t);
                let dx = self.world.separation(xi, xj);
                let dv = self.parts[j].traj.v - self.parts[i].traj.v;
                let dist = dx.length();
                let approaching = dx.dot(dv) < 0.0;
                let (mut vi, mut vj) = (self.parts[i].traj.v, self.parts[j].traj.v);
                let mut loaded = false;
                let mut tether_impulse = None;
                let mut virial = 0.0;
                let strain;
                let (inv_i, inv_j) = (self.inv_mass_of(i), self.inv_mass_of(j));
                if c.kind == EventKind::Collision {
                    let d0 = self
                        .world
                        .pair(self.parts[i].species, self.parts[j].species)
                        .blocking;
                    // Growing radii: the surfaces close at Δv·n − ḋ.
                    let g = self.world.growth(t);
                    let (d, dd) = (d0 * g.scale, d0 * g.rate);
                    strain = (d - dist) / d;
                    let loading = self.world.active_loading();
                    let closing = dx.dot(dv) - dist * dd < 0.0;
                    if closing && dist > 0.0 {
                        let n = dx / dist;
                        if let Some(l) = loading {
                            self.load(c.i, c.j, n, t, t.plus(l.restitution_time));
                            loaded = true;
                        } else {
                            let jimp =
                                physics::collision_impulse_growing(n, dv, inv_i, inv_j, e, dd);
                            (vi, vj) = physics::apply_pair_impulse(vi, vj, inv_i, inv_j, jimp);
                            virial = (-dx).dot(jimp);
                        }
                    }
                } else {
                    let d = tethered.expect("checked");
                    strain = (dist - d) / d;
                    // Found coming back inside, the retraction is a null event of rounding
                    // (the pair slides on its tether): it counts as sliding too.
                    self.watch_retraction(c.i, c.j, dx, dv, t);
                    if !approaching && dist > 0.0 {
                        // A tether from outside a loaded group pulls the group whole.
                        let n = dx / dist;
                        let (bi, bj) = (self.body_inv_mass(c.i, c.j), self.body_inv_mass(c.j, c.i));
                        if bi + bj > 0.0 {
                            tether_impulse = Some(physics::collision_impulse(n, dv, bi, bj, e));
                        }
                    }
                }
                if let Some(jimp) = tether_impulse {
                    self.kick_body(c.i, c.j, jimp, t);
                    self.kick_body(c.j, c.i, -jimp, t);
                } else if !loaded {
                    // A load has already moved every member at the group's velocity.
                    self.respond(c.i, xi, vi, t);
                    self.respond(c.j, xj, vj, t);
                }
                self.record_with(port::COLLISION, c.kind, c.i, c.j, virial, strain);
                if loaded {
                    self.record(port::LOADING, EventKind::Loading, c.i, c.j);
                }
                if c.kind == EventKind::Collision && tethered.is_none() {
                    self.try_bind(c.i, c.j, t);
                }
            }
            EventKind::TetherCollision => {
                let i = c.i as usize;
                let Some(link) = self.parts[i].links.get(c.aux as usize).copied() else {
                    self.stats.stale += 1;
                    return;
                };
                let TetherEnd::Anchor(p) = link.tether.other else {
                    self.stats.stale += 1;
                    return;
                };
                let x = self.parts[i].traj.at(t);
                let dx = self.world.separation(x, p);
                let dist = dx.length();
                let v = self.parts[i].traj.v;
                let strain = (dist - link.tether.length) / link.tether.length;
                // Δv = 0 − v; separating when Δx·Δv > 0. The anchor is immovable (inverse
                // mass 0) and pulls a loaded member's group whole.
                let inv = self.body_inv_mass(c.i, NONE);
                self.watch_retraction(c.i, NONE, dx, -v, t);
                if dx.dot(-v) > 0.0 && dist > 0.0 && inv > 0.0 {
                    let jimp = physics::collision_impulse(dx / dist, -v, inv, 0.0, e);
                    self.kick_body(c.i, NONE, jimp, t);
                } else {
                    self.respond(c.i, x, v, t);
                }
                self.record_with(
                    port::COLLISION,
                    EventKind::TetherCollision,
                    c.i,
                    NONE,
                    0.0,
                    strain,
                );
            }
            EventKind::WallCollision => {
                let i = c.i as usize;
                let wall = self.world.walls[c.aux as usize];
                let x = self.parts[i].traj.at(t);
                let v = self.parts[i].traj.v;
                let n = wall.normal(x);
                // Growing radii: the surface closes on the wall ṙ faster.
                let rdot = self.world.species[self.parts[i].species as usize].radius
                    * self.world.growth(t).rate;
                let moving_out = match wall {
                    Wall::SphereInside { .. } => v.dot(n) > 0.0,
                    Wall::Plane { high, .. } if rdot > 0.0 => {
                        (if high { v.dot(n) } else { -v.dot(n) }) + rdot > 0.0
                    }
                    Wall::Plane { axis, high, .. } => (v[axis] > 0.0) == high && v[axis] != 0.0,
                };
                // A loaded group meets the wall as one body: its total mass takes the
                // impulse, so it keeps moving together instead of colliding with itself.
                let inv = self.body_inv_mass(c.i, NONE);
                if let Wall::SphereInside { .. } = wall {
                    self.watch_retraction(c.i, NONE, n, v, t);
                }
                let jw = match wall {
                    _ if !moving_out => DVec3::ZERO,
                    Wall::Plane { high, .. } if rdot > 0.0 => {
                        let towards = if high { n } else { -n };
                        physics::wall_impulse_growing(towards, v, inv, e, rdot)
                    }
                    _ => physics::wall_impulse(n, v, inv, e),
                };
                self.kick_body(c.i, NONE, jw, t);
                self.record(port::COLLISION, EventKind::WallCollision, c.i, NONE);
                self.try_dock(c.i, c.aux as u16, x, t);
            }
            _ => {}
        }
    }

    /// The restitution of collision `c` at `t`: the scene's, or with the TC model
    /// [`physics::tc_restitution`] of the time since either particle's last collision,
    /// which becomes `t`.
    fn restitution_at(&mut self, c: &Collision, t: Time) -> f64 {
        let e = self.world.restitution;
        let Some(tc) = self.world.tc else {
            return e;
        };
        let mut since = f64::INFINITY;
        for k in [c.i, c.j] {
            if let Some(last) = self.last_collision.get_mut(k as usize) {
                if let Some(l) = *last {
                    since = since.min(t.since(l));
                }
                *last = Some(t);
            }
        }
        physics::tc_restitution(e, since, tc)
    }

    /// Loads the collision of pair (a, b) with normal `n`: their groups merge (or a chord
    /// is added), every member moves at the group's common velocity, and the group's
    /// restitution moves to `due`.
    fn load(&mut self, a: u32, b: u32, n: DVec3, t: Time, due: Time) {
        debug_assert!(
            !self.group_of.is_empty(),
            "loading without group bookkeeping"
        );
        let (ga, gb) = (self.group(a), self.group(b));
        let chord = ga != NONE && ga == gb;
        let side = |g: u32, m: u32| {
            if g == NONE || chord {
                vec![m]
            } else {
                self.groups[g as usize].members.clone()
            }
        };
        let (side_a, side_b) = (side(ga, a), side(gb, b));
        let g = match (ga, gb) {
            _ if chord => ga,
            (NONE, NONE) => {
                let g = self.free_groups.pop().unwrap_or_else(|| {
                    self.groups.push(Group::default());
                    (self.groups.len() - 1) as u32
                });
                for m in [a, b] {
                    self.groups[g as usize].members.push(m);
                    self.group_of[m as usize] = g;
                }
                g
            }
            (g, NONE) | (NONE, g) => {
                let m = if ga == NONE { a } else { b };
                self.groups[g as usize].members.push(m);
                self.group_of[m as usize] = g;
                g
            }
            (g, h) => {
                // The younger group's loads follow the older's, keeping load order.
                let other = std::mem::take(&mut self.groups[h as usize]);
                for &m in &other.members {
                    self.group_of[m as usize] = g;
                }
                let grp = &mut self.groups[g as usize];
                grp.members.extend(other.members);
                grp.loads.extend(other.loads);
                grp.edges += other.edges;
                self.free_groups.push(h);
                g
            }
        };
        let members: Vec<(f64, DVec3)> = self.groups[g as usize]
            .members
            .iter()
            .map(|&m| (self.inv_mass_of(m as usize), self.parts[m as usize].traj.v))
            .collect();
        let v = physics::group_velocity(&members);
        let exchange: Vec<(u32, DVec3)> = self.groups[g as usize]
            .members
            .iter()
            .zip(&members)
            .map(|(&m, &(_, u))| (m, v - u))
            .collect();
        self.pending_virial += self.exchange_virial(&exchange, t);
        let given = self.groups[g as usize]
            .members
            .iter()
            .zip(&members)
            .map(|(&m, &(_, u))| (m, u - v))
            .collect();
        let serial = self.next_serial;
        self.next_serial += 1;
        let grp = &mut self.groups[g as usize];
        grp.loads.push(Load {
            a,
            b,
            n,
            given,
            side_a,
            side_b,
        });
        if !chord {
            grp.edges += 1;
        }
        grp.serial = serial;
        self.stats.max_group_size = self.stats.max_group_size.max(grp.members.len() as u64);
        self.restitutions.push(Reverse((due, g, serial)));
        self.stats.loads += 1;
        // Every member now moves at the group's velocity.
        let mut members = self.groups[g as usize].members.clone();
        members.sort_unstable();
        for m in members {
            let x = self.parts[m as usize].traj.at(t);
            self.respond(m, x, v, t);
        }
    }

    /// The virial Σ x_m · m Δv_m of a momentum exchange inside one group at `t`, with the
    /// positions taken relative to one member (minimum image): the exchange conserves
    /// momentum, so the origin drops out. An immovable member, which takes up the rest of
    /// the momentum, is that reference, so its own term vanishes.
    fn exchange_virial(&self, dv: &[(u32, DVec3)], t: Time) -> f64 {
        let Some(&(r, _)) = dv
            .iter()
            .find(|(m, _)| self.inv_mass_of(*m as usize) == 0.0)
            .or(dv.first())
        else {
            return 0.0;
        };
        let x_ref = self.parts[r as usize].traj.at(t);
        dv.iter()
            .filter(|(m, _)| self.inv_mass_of(*m as usize) > 0.0)
            .map(|&(m, d)| {
                let p = &self.parts[m as usize];
                self.world
                    .separation(x_ref, p.traj.at(t))
                    .dot(d * self.world.mass(p.species))
            })
            .sum()
    }

    /// Inverse mass of a body made of `members` (0 if any is immovable).
    /// Inverse mass of particle `i`: its species'.
    #[inline]
    fn inv_mass_of(&self, i: usize) -> f64 {
        self.world.inv_mass(self.parts[i].species)
    }

    fn side_inv_mass(&self, members: &[u32]) -> f64 {
        let mut m = 0.0;
        for &k in members {
            let inv = self.inv_mass_of(k as usize);
            if inv == 0.0 {
                return 0.0;
            }
            m += 1.0 / inv;
        }
        1.0 / m
    }

    /// Particle `id`'s loaded group (`NONE`: none, and always without loading).
    #[inline]
    fn group(&self, id: u32) -> u32 {
        self.group_of.get(id as usize).copied().unwrap_or(NONE)
    }

    /// The body an outside impulse on particle `i` moves: its loaded group whole, or `i`
    /// alone (`NONE`). An impulse from a wall, an anchor, a random impulse or a tether to a
    /// particle outside the group acts on the group as one rigid body: were it to move one
    /// member, the group's common motion would break, the member would collide with its
    /// own group again (a chord), and a member held by a tether could re-load and be pulled
    /// out again at ever shorter intervals without end (a Zeno livelock). `partner` is the
    /// other particle of a pair impulse (`NONE` for none); between two members of one
    /// group an impulse is internal and moves each alone.
    fn body_group(&self, i: u32, partner: u32) -> u32 {
        let g = self.group(i);
        if partner != NONE && self.group(partner) == g {
            NONE
        } else {
            g
        }
    }

    /// Inverse mass of the body of `i` against `partner` (see [`Self::body_group`]): its
    /// group's total mass (0 if a member is immovable), or its own.
    fn body_inv_mass(&self, i: u32, partner: u32) -> f64 {
        match self.body_group(i, partner) {
            NONE => self.inv_mass_of(i as usize),
            g => self.side_inv_mass(&self.groups[g as usize].members),
        }
    }

    /// Applies momentum `dp` to the body of `i` against `partner` (see
    /// [`Self::body_group`]): every member of a loaded group moves at the new common
    /// velocity, since the group shares one velocity; a lone particle takes it alone.
    fn kick_body(&mut self, i: u32, partner: u32, dp: DVec3, t: Time) {
        let inv = self.body_inv_mass(i, partner);
        let v = physics::apply_impulse(self.parts[i as usize].traj.v, inv, dp);
        let members = match self.body_group(i, partner) {
            NONE => vec![i],
            g => {
                let mut m = self.groups[g as usize].members.clone();
                m.sort_unstable();
                m
            }
        };
        for m in members {
            let x = self.parts[m as usize].traj.at(t);
            self.respond(m, x, v, t);
        }
    }

    /// Restitutes group `g`: the loads in reverse order, each giving back the velocities
    /// it took and then applying its collision's impulse; then one response per member.
    fn restitute(&mut self, g: u32, t: Time) {
        let grp = std::mem::take(&mut self.groups[g as usize]);
        self.free_groups.push(g);
        let mut v: Vec<(u32, DVec3)> = grp
            .members
            .iter()
            .map(|&m| (m, self.parts[m as usize].traj.v))
            .collect();
        v.sort_unstable_by_key(|x| x.0);
        let at = |v: &Vec<(u32, DVec3)>, id: u32| {
            v.binary_search_by_key(&id, |x| x.0)
                .expect("load members are group members")
        };
        let e = self.world.restitution;
        for l in grp.loads.iter().rev() {
            for &(m, dv) in &l.given {
                let k = at(&v, m);
                v[k].1 += dv;
            }
            let (ia, ib) = (at(&v, l.a), at(&v, l.b));
            let (inv_a, inv_b) = (self.side_inv_mass(&l.side_a), self.side_inv_mass(&l.side_b));
            let dv = v[ib].1 - v[ia].1;
            // The collision's own impulse, if the restored bodies still approach.
            if dv.dot(l.n) < 0.0 {
                let j = physics::collision_impulse(l.n, dv, inv_a, inv_b, e);
                for &m in &l.side_a {
                    let k = at(&v, m);
                    v[k].1 += j * inv_a;
                }
                for &m in &l.side_b {
                    let k = at(&v, m);
                    v[k].1 -= j * inv_b;
                }
            }
        }
        let exchange: Vec<(u32, DVec3)> = v
            .iter()
            .map(|&(m, vm)| (m, vm - self.parts[m as usize].traj.v))
            .collect();
        self.pending_virial += self.exchange_virial(&exchange, t);
        for &(m, vm) in &v {
            self.group_of[m as usize] = NONE;
            if self.parts[m as usize].present {
                let x = self.parts[m as usize].traj.at(t);
                self.respond(m, x, vm, t);
            }
        }
        for l in grp.loads.iter().rev() {
            self.record(port::RESTITUTION, EventKind::Restitution, l.a, l.b);
        }
        self.stats.restitutions += 1;
    }

    /// Groups not yet restituted (for tests of the forest invariants).
    pub fn groups(&self) -> impl Iterator<Item = &Group> {
        self.groups.iter().filter(|g| !g.members.is_empty())
    }

    fn free_site(&self, i: u32, to_wall: bool) -> bool {
        let p = &self.parts[i as usize];
        let valence = self.world.species[p.species as usize].valence;
        let sites = docking_sites(&self.world, p.species);
        has_free_site(&p.links, p.affinity, valence, sites, to_wall)
    }

    fn try_bind(&mut self, i: u32, j: u32, t: Time) {
        let (si, sj) = (
            self.parts[i as usize].species,
            self.parts[j as usize].species,
        );
        let Some(rule) = self.world.pair(si, sj).binding else {
            return;
        };
        if !self.free_site(i, false) || !self.free_site(j, false) {
            return;
        }
        let key = self.parts[i as usize].counter as u64;
        let mut rng = keyed_rng(self.world.seed, DrawKind::Binding, i as u64, j as u64, key);
        if uniform01(&mut rng) >= rule.probability {
            return;
        }
        self.attach(i, TetherEnd::Particle(j), rule.length, rule.off_rate, t);
    }

    fn try_dock(&mut self, i: u32, wall: u16, x: DVec3, t: Time) {
        let sp = self.parts[i as usize].species;
        let Some(rule) = self
            .world
            .wall_bindings
            .iter()
            .find(|b| b.species == sp && b.wall == wall)
            .copied()
        else {
            return;
        };
        if !self.free_site(i, true) {
            return;
        }
        if !rule.covers(&self.world.walls[wall as usize], x) {
            return;
        }
        let key = self.parts[i as usize].counter as u64;
        let mut rng = keyed_rng(
            self.world.seed,
            DrawKind::Binding,
            i as u64,
            NONE as u64,
            key,
        );
        if uniform01(&mut rng) >= rule.probability {
            return;
        }
        self.attach(i, TetherEnd::Anchor(x), rule.length, rule.off_rate, t);
    }

    /// Makes a tether and schedules its break at the off-rate.
    pub fn attach(&mut self, i: u32, other: TetherEnd, length: f64, off_rate: f64, t: Time) {
        let serial = dynamic_serial(i, self.parts[i as usize].counter);
        let tether = Tether { other, length };
        let j = match other {
            TetherEnd::Particle(j) => j,
            TetherEnd::Anchor(_) => NONE,
        };
        let breaks_at = (off_rate > 0.0).then(|| {
            // Keyed by the pair and i's own event counter, not by the global serial: a
            // draw must not depend on how many tethers were made elsewhere first (which a
            // sector of the parallel engine cannot know).
            let mut rng = keyed_rng(
                self.world.seed,
                DrawKind::Unbinding,
                i as u64,
                j as u64,
                self.parts[i as usize].counter as u64,
            );
            t.plus(exponential(&mut rng, off_rate))
        });
        let link = Link {
            tether,
            serial,
            dynamic: true,
            breaks_at,
        };
        self.parts[i as usize].links.push(link);
        if j != NONE {
            self.parts[j as usize].links.push(Link {
                tether: Tether {
                    other: TetherEnd::Particle(i),
                    length,
                },
                breaks_at: None,
                ..link
            });
        }
        if let Some(at) = breaks_at {
            self.breaks.push(Reverse((at, i, serial)));
        }
        self.out.push(
            port::RESPONSE,
            Msg::Tether(TetherChange {
                a: i,
                tether,
                attached: true,
            }),
        );
        self.record(port::ATTACHMENT, EventKind::Attachment, i, j);
    }

    /// Breaks the tether `serial` of particle `i`, if it still exists.
    fn detach(&mut self, i: u32, serial: u64) {
        let Some(pos) = self.parts[i as usize]
            .links
            .iter()
            .position(|l| l.serial == serial)
        else {
            return;
        };
        let link = self.parts[i as usize].links.remove(pos);
        let j = match link.tether.other {
            TetherEnd::Particle(j) => {
                let lj = &mut self.parts[j as usize].links;
                if let Some(q) = lj.iter().position(|l| l.serial == serial) {
                    lj.remove(q);
                }
                j
            }
            TetherEnd::Anchor(_) => NONE,
        };
        self.out.push(
            port::RESPONSE,
            Msg::Tether(TetherChange {
                a: i,
                tether: link.tether,
                attached: false,
            }),
        );
        self.record(port::DETACHMENT, EventKind::Detachment, i, j);
    }

    fn impulse(&mut self, id: u32, xi: DVec3, t: Time) {
        let p = &self.parts[id as usize];
        if !p.present {
            return;
        }
        let Some(ri) = self.world.species[p.species as usize].ri else {
            return;
        };
        let x = p.traj.at(t);
        let mass = self.world.mass(p.species);
        let v = physics::random_impulse_velocity(p.traj.v, ri.alpha, ri.kt, mass, xi);
        let dp = (v - p.traj.v) * mass;
        // A loaded member passes its kick to the whole group.
        if self.group(id) != NONE {
            self.kick_body(id, NONE, dp, t);
        } else {
            self.respond(id, x, v, t);
        }
        self.record(port::IMPULSE, EventKind::Impulse, id, NONE);
    }

    fn remove(&mut self, id: u32, kind: EventKind, t: Time) {
        if !self.parts[id as usize].present {
            return;
        }
        // A particle leaves its loaded group whole: the group restitutes first.
        let g = self.group(id);
        if g != NONE {
            self.restitute(g, t);
        }
        let serials: Vec<u64> = self.parts[id as usize]
            .links
            .iter()
            .map(|l| l.serial)
            .collect();
        for s in serials {
            self.detach(id, s);
        }
        let x = self.parts[id as usize].traj.at(t);
        self.parts[id as usize].present = false;
        self.respond(id, x, DVec3::ZERO, t);
        self.record(port::ESCAPE, kind, id, NONE);
    }

    /// Puts removed particle `id` back at a free spot of the sphere (`center`, `radius`),
    /// with fresh affinity, no tethers and a thermal velocity. Spots are keyed draws by the
    /// particle's event counter; after 10,000 overlapping tries the insertion is given up.
    fn insert(&mut self, id: u32, center: DVec3, radius: f64, t: Time) {
        let i = id as usize;
        if self.parts[i].present {
            return;
        }
        let sp = &self.world.species[self.parts[i].species as usize];
        let r = sp.radius;
        let kt = sp.ri.map_or(0.0, |ri| ri.kt);
        let counter = self.parts[i].counter as u64;
        let me = self.parts[i].species;
        let seed = self.world.seed;
        let spot = insertion_spot(
            &self.world,
            center,
            radius,
            r,
            |attempt| keyed_rng(seed, DrawKind::Placement, id as u64, attempt, counter),
            |x| {
                self.parts.iter().enumerate().any(|(j, q)| {
                    q.present
                        && j != i
                        && self.world.separation(x, q.traj.at(t)).length()
                            < self.world.pair(me, q.species).blocking
                })
            },
        );
        if let Some(x) = spot {
            let v = if kt > 0.0 && self.inv_mass_of(i) > 0.0 {
                let mut vr = keyed_rng(
                    self.world.seed,
                    DrawKind::Velocity,
                    id as u64,
                    NONE as u64,
                    counter,
                );
                standard_normal3(&mut vr) * (kt * self.inv_mass_of(i)).sqrt()
            } else {
                DVec3::ZERO
            };
            let p = &mut self.parts[i];
            p.present = true;
            p.affinity = true;
            p.links.clear();
            self.respond(id, x, v, t);
            self.stats.insertions += 1;
            self.inserted_total += 1;
            self.record(port::INSERTION, EventKind::Insertion, id, NONE);
        }
    }

    fn set_affinity(&mut self, id: u32, on: bool) {
        let p = &mut self.parts[id as usize];
        if p.affinity == on {
            return;
        }
        p.affinity = on;
        if !on {
            for s in broken_by_affinity_loss(&p.links) {
                self.detach(id, s);
            }
        }
    }

    fn signal(&mut self, s: Signal) {
        match s {
            Signal::Affinity { species, on } => {
                for id in 0..self.parts.len() as u32 {
                    if self.parts[id as usize].species == species {
                        self.set_affinity(id, on);
                    }
                }
            }
            Signal::ParticleAffinity { id, on } => self.set_affinity(id, on),
            Signal::ActionPotential(_) => {}
        }
    }
}

impl Atomic<Msg> for Responder {
    fn input_ports(&self) -> Vec<String> {
        port::IN_NAMES.iter().map(|s| s.to_string()).collect()
    }

    fn fork(&self) -> Option<Box<dyn Atomic<Msg>>> {
        Some(Box::new(self.clone()))
    }

    fn output_ports(&self) -> Vec<String> {
        port::NAMES.iter().map(|s| s.to_string()).collect()
    }

    fn time_advance(&self) -> f64 {
        f64::INFINITY
    }

    fn next_event_time(&self, last: Time) -> Time {
        let b = self.breaks.peek().map_or(Time::INFINITY, |r| r.0 .0);
        let r = self.restitutions.peek().map_or(Time::INFINITY, |r| r.0 .0);
        self.out.next_time(last, b.min(r).max(last))
    }

    fn output(&self, _t: Time, out: &mut Outbox<Msg>) {
        self.out.emit(out);
    }

    fn internal(&mut self, t: Time) {
        if self.out.sent() {
            return;
        }
        while let Some(&Reverse((at, i, serial))) = self.breaks.peek() {
            if at > t {
                break;
            }
            self.breaks.pop();
            // Only the tether this break was drawn for: a serial names its maker and the
            // maker's event counter, and a kept sector model can hold a break from a halo
            // copy's discarded history whose serial the committed history, set back by
            // re-synchronisation, makes again with another break time.
            let drawn = |l: &Link| l.serial == serial && l.breaks_at == Some(at);
            if self.parts[i as usize].links.iter().any(drawn) {
                self.detach(i, serial);
            }
        }
        while let Some(&Reverse((at, g, serial))) = self.restitutions.peek() {
            if at > t {
                break;
            }
            self.restitutions.pop();
            // A later load moved the group's restitution; this entry is superseded.
            let grp = &self.groups[g as usize];
            if grp.serial == serial && !grp.members.is_empty() {
                self.restitute(g, t);
            }
        }
    }

    fn external(&mut self, t: Time, _e: f64, bag: &Bag<Msg>) {
        let mut actions = std::mem::take(&mut self.actions);
        actions.clear();
        for (_, m) in bag {
            match m {
                Msg::Sync(s) => self.sync(s),
                Msg::Collision(c) => actions.push(Action::Collision(*c)),
                Msg::Impulse { id, xi } => actions.push(Action::Impulse(*id, *xi)),
                Msg::Remove { id, kind } => actions.push(Action::Remove(*id, *kind)),
                Msg::Insert { id, center, radius } => {
                    actions.push(Action::Insert(*id, *center, *radius))
                }
                Msg::Signal(s) => actions.push(Action::Signal(*s)),
                _ => {}
            }
        }
        // Canonical order (kind, ids): the same set of events is applied in the same order
        // however the detector is decomposed. Signals keep their arrival order, last.
        actions.sort_by_key(|a| a.key());
        for a in actions.drain(..) {
            match a {
                Action::Collision(c) => self.collide(c, t),
                Action::Impulse(id, xi) => self.impulse(id, xi, t),
                Action::Remove(id, kind) => self.remove(id, kind, t),
                Action::Insert(id, center, radius) => self.insert(id, center, radius, t),
                Action::Signal(s) => self.signal(s),
            }
        }
        self.actions = actions;
    }
}

/// Field by field, so that `clone_from` writes into the destination's buffers: the sector
/// engine copies a whole responder into last window's spare at every window's start.
impl Clone for Responder {
    fn clone(&self) -> Self {
        Responder {
            world: Arc::clone(&self.world),
            parts: self.parts.clone(),
            out: self.out.clone(),
            breaks: self.breaks.clone(),
            next_serial: self.next_serial,
            groups: self.groups.clone(),
            group_of: self.group_of.clone(),
            inserted_total: self.inserted_total,
            free_groups: self.free_groups.clone(),
            restitutions: self.restitutions.clone(),
            stats: self.stats,
            actions: self.actions.clone(),
            pending_virial: self.pending_virial,
            last_collision: self.last_collision.clone(),
            collapse: self.collapse,
        }
    }

    fn clone_from(&mut self, src: &Self) {
        // Destructured, so that a new field cannot be left out.
        let Responder {
            world,
            parts,
            out,
            breaks,
            next_serial,
            groups,
            group_of,
            inserted_total,
            free_groups,
            restitutions,
            stats,
            actions,
            pending_virial,
            last_collision,
            collapse,
        } = self;
        world.clone_from(&src.world);
        parts.clone_from(&src.parts);
        out.clone_from(&src.out);
        breaks.clone_from(&src.breaks);
        *next_serial = src.next_serial;
        groups.clone_from(&src.groups);
        group_of.clone_from(&src.group_of);
        *inserted_total = src.inserted_total;
        free_groups.clone_from(&src.free_groups);
        restitutions.clone_from(&src.restitutions);
        *stats = src.stats;
        actions.clone_from(&src.actions);
        *pending_virial = src.pending_virial;
        last_collision.clone_from(&src.last_collision);
        *collapse = src.collapse;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Memory per particle is a stated limit (docs/tps.md "Known limits"): the responder's
    /// record keeps mass to the species and an empty tether list to one word.
    #[test]
    fn particle_record_stays_small() {
        assert_eq!(std::mem::size_of::<Links>(), 8);
        assert!(
            std::mem::size_of::<Particle>() <= 96,
            "{}",
            std::mem::size_of::<Particle>()
        );
    }

    #[test]
    fn collapse_is_a_run_of_one_pairs_sliding_retractions() {
        let t = Time::new(2.0).unwrap();
        let mut w = CollapseWatch::default();
        for _ in 1..COLLAPSE_RUN {
            w.retraction(3, 7, true, t);
        }
        assert_eq!(w.found, None, "one short of the run");
        // Another pair's ordinary retraction leaves the run alone; its sliding one, or
        // an ordinary one of the same pair, starts it again.
        w.retraction(1, 2, false, t);
        w.retraction(3, 7, true, t);
        assert_eq!(w.found, Some((t, 3, 7)));
        let mut w = CollapseWatch::default();
        for k in 0..3 * COLLAPSE_RUN {
            let pair = if k % 2 == 0 { (3, 7) } else { (1, 2) };
            w.retraction(pair.0, pair.1, true, t);
            if k % 500 == 0 {
                w.retraction(1, 2, false, t);
            }
        }
        assert_eq!(w.found, None, "two pairs taking turns are not one collapse");
        let mut w = CollapseWatch::default();
        for k in 0..3 * COLLAPSE_RUN {
            w.retraction(3, 7, k % 999 != 0, t);
        }
        assert_eq!(w.found, None, "an ordinary retraction breaks the run");
        assert!(!physics::sliding_retraction(1e-8, 1.0));
        assert!(physics::sliding_retraction(1e-10, 1.0));
        assert!(
            physics::sliding_retraction(-1e-16, 1.0),
            "found coming back: sliding"
        );
    }

    #[test]
    fn links_empty_form_is_unique() {
        let link = Link {
            tether: Tether {
                other: TetherEnd::Anchor(DVec3::ZERO),
                length: 1.0,
            },
            serial: 1,
            dynamic: false,
            breaks_at: None,
        };
        let mut l = Links::default();
        l.push(link);
        assert_eq!(l.len(), 1);
        assert_eq!(l.remove(0), link);
        assert!(l.is_empty());
        assert_eq!(l, Links::default());
        assert_eq!(Links::from(Vec::new()), Links::default());
        let bytes = postcard::to_stdvec(&Links::from(vec![link, link])).unwrap();
        let back: Links = postcard::from_bytes(&bytes).unwrap();
        assert_eq!(back.len(), 2);
    }
}
