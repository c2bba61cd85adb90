//! A subvolume of the detector (the paper's Figures 9–11): it keeps its own representation
//! of the particles inside its outer sphere, a neighbour list per particle built from a cell
//! grid over them, and its own future events, and it schedules only the collisions whose
//! contact point lies in its cube.
//!
//! Neighbour lists (Verlet lists with a skin): a particle's list holds the particles whose
//! positions, when either list was last built, were within their blocking distance and two
//! skins of its own. Each particle builds its list again when it has moved a skin from where
//! it last built it, so no pair outside the lists can touch in between. A prediction scans
//! the list, about a dozen particles in a dense gas where the 27 cells around hold 70 to 80;
//! a rebuild reads the cells.
//!
//! Events are kept per particle slot: each slot holds its earliest predicted events (all
//! of them at that one time) and its next list rebuild, and one calendar queue orders the
//! slots by the earlier of the two (the event at a tie). Entries carry the event counters
//! of the particles they involve; one whose partner has moved on is dropped when it comes
//! due, and if it was the slot's last the particle predicts again. All valid events at the
//! earliest time go out together, so the set emitted at one instant does not depend on how
//! space was decomposed.
//!
//! A prediction is a function of the two trajectories (and walls): it is computed at the
//! later of the two start times, never at the instant it is made, so a detector built
//! afresh from the same trajectories predicts the same bits. The instant only picks the
//! periodic image the pair is near (unique unless the box is tiny, where the other nearby
//! images are tried as well) and clamps a root in the past to the present.
//!
//! The particle data a prediction reads (trajectory, counter) sit in compact records per
//! slot, and slots are renumbered in cell order from time to time, so that neighbours lie
//! close in memory.

use std::collections::HashMap;
use std::sync::Arc;

use glam::DVec3;

use super::grid::CellGrid;
use super::images::Images;
use super::lists::NeighbourLists;
use super::msg::{Collision, EventKind, Msg, Response, Tether, TetherEnd, NONE};
use super::physics;
use super::queue::{invert, permute, QueueKey, SlotQueue, MARK};
use super::world::{FineCells, World};
use crate::devs::{Atomic, Bag, Outbox, Time};

/// Largest number of cells one subvolume's grid may have.
const MAX_CELLS: usize = 1 << 24;

/// A predicted physics event.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
struct Entry {
    time: Time,
    kind: u8,
    i: u32,
    j: u32,
    aux: u32,
    ci: u32,
    cj: u32,
}

/// A slot's earliest event as the slot files it: an [`Entry`] less its owner's id and
/// counter, which are the slot's own (a slot's entries are cleared when its particle leaves
/// or its counter moves on), so 32 bytes, not 40.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct Filed {
    time: Time,
    /// The other particle (`NONE` for a wall or an anchor) and its counter.
    other: u32,
    other_c: u32,
    /// `aux << 3 | kind << 1 | owner_is_j`.
    tag: u32,
}

const NO_FILED: Filed = Filed {
    time: Time::INFINITY,
    other: NONE,
    other_c: 0,
    tag: 0,
};

/// Largest `aux` a filed event can carry (a wall's or a tether's index).
const MAX_AUX: u32 = u32::MAX >> 3;

impl Filed {
    /// `e`, an entry of the particle `owner` with counter `owner_c`.
    #[inline]
    fn of(e: &Entry, owner: u32, owner_c: u32) -> Filed {
        let owner_is_j = e.j == owner && e.j != NONE;
        debug_assert!(
            if owner_is_j {
                e.cj == owner_c
            } else {
                e.i == owner && e.ci == owner_c
            },
            "an entry filed with a slot not its particle's"
        );
        debug_assert!(e.aux <= MAX_AUX && e.kind < 4);
        let (other, other_c) = if owner_is_j { (e.i, e.ci) } else { (e.j, e.cj) };
        Filed {
            time: e.time,
            other,
            other_c,
            tag: e.aux << 3 | (e.kind as u32) << 1 | owner_is_j as u32,
        }
    }

    /// The entry again, given its owner's id and counter.
    #[inline]
    fn entry(&self, owner: u32, owner_c: u32) -> Entry {
        let (i, ci, j, cj) = if self.tag & 1 == 1 {
            (self.other, self.other_c, owner, owner_c)
        } else {
            (owner, owner_c, self.other, self.other_c)
        };
        Entry {
            time: self.time,
            kind: (self.tag >> 1 & 3) as u8,
            i,
            j,
            aux: self.tag >> 3,
            ci,
            cj,
        }
    }
}

/// What a slot has filed: its earliest event (a [`Filed`], flat) and its next neighbour-list
/// rebuild, in one record so that the queue reads a slot's key from one place.
#[derive(Clone, Copy, Debug)]
#[repr(C)]
struct Filing {
    time: Time,
    /// When the particle reaches the skin around where its list was built (`INFINITY`:
    /// never).
    rebuild: Time,
    other: u32,
    other_c: u32,
    tag: u32,
    /// Whether the slot's key has changed since the queue last learned its keys (it is then
    /// in [`Subvolume::changed`]). In the record's padding: no bytes of its own.
    changed: bool,
}

const NO_FILING: Filing = Filing {
    time: Time::INFINITY,
    rebuild: Time::INFINITY,
    other: NONE,
    other_c: 0,
    tag: 0,
    changed: false,
};

impl Filing {
    #[inline]
    fn first(&self) -> Filed {
        Filed {
            time: self.time,
            other: self.other,
            other_c: self.other_c,
            tag: self.tag,
        }
    }

    #[inline]
    fn set_first(&mut self, f: Filed) {
        self.time = f.time;
        self.other = f.other;
        self.other_c = f.other_c;
        self.tag = f.tag;
    }

    /// The slot's key in the detector's queue.
    #[inline]
    fn due(&self) -> Due {
        if self.time <= self.rebuild {
            Due {
                time: self.time,
                rebuild: false,
            }
        } else {
            Due {
                time: self.rebuild,
                rebuild: true,
            }
        }
    }
}

/// What a slot has due next and when: its earliest event, or its list rebuild if that is
/// strictly earlier. Ordered by time, then events before rebuilds, so the queue's least
/// key is an event exactly when the least event time is at or before the least rebuild
/// time: a rebuild goes first only if strictly earlier than every filed event (as
/// [`Subvolume::rebuild_due`] requires), and events at one time come in slot order.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
struct Due {
    time: Time,
    rebuild: bool,
}

impl QueueKey for Due {
    const NONE: Due = Due {
        time: Time::INFINITY,
        rebuild: false,
    };

    #[inline]
    fn time(self) -> Time {
        self.time
    }
}

/// A slot's trajectory: what a prediction reads of every neighbour, one cache line each.
#[derive(Clone, Copy, Debug)]
#[repr(align(64))]
struct Hot {
    x0: DVec3,
    v: DVec3,
    t0: Time,
}

/// Who a slot is: small, and read beside its trajectory. The species is the particle's,
/// for good, so it is read from the shared [`SpeciesOf`] by id rather than kept per slot.
#[derive(Clone, Copy, Debug)]
struct Meta {
    id: u32,
    counter: u32,
}

impl Hot {
    #[inline]
    fn at(&self, t: Time) -> DVec3 {
        self.x0 + self.v * t.since(self.t0)
    }
}

const FREE: Meta = Meta {
    id: NONE,
    counter: 0,
};

/// The rest of a slot: where its neighbour list was built.
#[derive(Clone, Copy, Debug)]
struct Cold {
    /// The world position at the list's build; the particle stays within the skin of it
    /// until its next rebuild.
    built: DVec3,
    /// Unwrapped cell coordinates of `built`, the cell the slot is filed in.
    cell: [i32; 3],
}

/// A slot's place in its cell's list: the next slot of the same cell (one way: taking a
/// slot out walks its cell's list, about one slot long, and saves 4 bytes a slot). Kept
/// apart from the particle records so that a neighbour scan can walk every candidate
/// list first (a small array that stays in cache) and then read the candidates'
/// records with independent loads, instead of one dependent cache miss after another.
#[derive(Clone, Copy, Debug)]
struct CellLink {
    next: u32,
}

const UNLINKED: CellLink = CellLink { next: NONE };

/// Each particle's species by id, shared by a detector's subvolumes. A scene whose
/// particles are all of one species (a gas) keeps that one number instead of a list of
/// them (2 bytes a particle).
#[derive(Clone, Debug)]
pub struct SpeciesOf {
    n: usize,
    /// Each particle's species; empty while all are `only`.
    each: Vec<u16>,
    only: u16,
}

impl SpeciesOf {
    pub fn new(species: &[u16]) -> SpeciesOf {
        let only = species.first().copied().unwrap_or(0);
        let each = if species.iter().all(|&s| s == only) {
            Vec::new()
        } else {
            species.to_vec()
        };
        SpeciesOf {
            n: species.len(),
            each,
            only,
        }
    }

    /// How many particles the system has.
    pub fn len(&self) -> usize {
        self.n
    }

    pub fn is_empty(&self) -> bool {
        self.n == 0
    }

    #[inline]
    pub fn get(&self, id: u32) -> u16 {
        if self.each.is_empty() {
            self.only
        } else {
            self.each[id as usize]
        }
    }
}

/// How this subvolume maps world positions into its grid, and what it owns.
#[derive(Clone, Copy, Debug)]
pub enum Region {
    /// The only subvolume: it owns everything; the grid covers the whole space.
    Whole,
    /// One cube of a lattice: it owns `[lo, hi)`; the grid covers the outer sphere around
    /// `center` of radius `outer`.
    Cube {
        lo: DVec3,
        hi: DVec3,
        center: DVec3,
        outer: f64,
    },
}

/// A finer grid for the small species of a scene where a few big particles set the width
/// every cell must have (vesicles of diameter 40 among synapsin of diameter 10: cells of 40
/// hold a dozen synapsin each, and a synapsin's scan of 27 of them tests ~330 pairs for the
/// ~5 it could meet). Small slots live in these cells, `k`³ to a cell of [`Subvolume::grid`]
/// and at least as wide as any interaction between two small species; big slots live in
/// the coarse grid. A small slot scans its 27 fine cells for small partners and the big
/// slots of the 27 coarse cells around the coarse cell its fine cell lies in; a big slot
/// scans the big slots of its 27 coarse cells and the small slots of every fine cell inside
/// them. So each pair is in each other's neighbourhood exactly where a single grid of coarse
/// cells would put it. These scans build the neighbour lists.
#[derive(Debug)]
struct Fine {
    grid: CellGrid,
    k: i32,
    /// Per species: lives in the coarse grid.
    big: Vec<bool>,
}

/// Field by field, so that a fork writes into the spare's buffers (the fine heads are k³
/// times the coarse ones).
impl Clone for Fine {
    fn clone(&self) -> Self {
        Fine {
            grid: self.grid.clone(),
            k: self.k,
            big: self.big.clone(),
        }
    }

    fn clone_from(&mut self, src: &Self) {
        self.grid.clone_from(&src.grid);
        self.k = src.k;
        self.big.clone_from(&src.big);
    }
}

/// The fine grid `grid`'s slots would gain from, if any: two or more fine cells per coarse
/// cell along every axis for the small species (those whose own interaction distance is
/// at most half a coarse cell), where the estimated scan cost falls by 30% or more. A
/// wrapped axis needs at least 3 coarse cells, so that the 27 around a cell are distinct.
fn fine_grid(world: &World, grid: &CellGrid, species_of: &SpeciesOf, skin: f64) -> Option<Fine> {
    let n = world.species.len();
    if world.fine_cells == FineCells::Off
        || n < 2
        || (0..3).any(|a| grid.wrap[a] && grid.dims[a] < 3)
    {
        return None;
    }
    let grown = world.compression.map_or(1.0, |c| c.final_scale());
    let reach = |a: usize, b: usize| {
        let p = world.pair(a as u16, b as u16);
        (p.blocking * grown).max(p.binding.map_or(0.0, |r| r.length))
    };
    let coarse = grid.cell.min_element();
    let big: Vec<bool> = (0..n).map(|a| reach(a, a) > 0.5 * coarse).collect();
    if big.iter().all(|&b| !b) || big.iter().all(|&b| b) {
        return None;
    }
    let mut small_reach: f64 = 0.0;
    for a in (0..n).filter(|&a| !big[a]) {
        for b in (0..n).filter(|&b| !big[b]) {
            small_reach = small_reach.max(reach(a, b));
        }
    }
    let width = cell_width(world, small_reach + 2.0 * skin);
    let mut k = ((coarse / width).floor() as i64).min(16) as i32;
    let cells = |k: i32| {
        grid.dims
            .iter()
            .map(|&d| (d * k) as usize)
            .product::<usize>()
    };
    while k >= 2 && cells(k) > MAX_CELLS {
        k -= 1;
    }
    if k < 2 {
        return None;
    }
    // What a scan costs, estimated at uniform density as cell heads read plus (about 8
    // times dearer) pairs tested, for every particle once: fine cells pay only where the
    // small particles are dense enough that their scans' pairs outweigh the fine cells a
    // big particle's scan reads.
    let count_big = (0..species_of.len() as u32)
        .filter(|&i| big[species_of.get(i) as usize])
        .count() as f64;
    let count_small = species_of.len() as f64 - count_big;
    let volume = world.space.box_len().element_product();
    let (coarse_cell, fine_cell) = (
        grid.cell.element_product(),
        grid.cell.element_product() / (k * k * k) as f64,
    );
    let per_coarse = |count: f64| 27.0 * coarse_cell * count / volume;
    const PAIR: f64 = 8.0;
    let single = (count_big + count_small) * (27.0 + PAIR * per_coarse(count_big + count_small));
    let small_scan =
        54.0 + PAIR * (27.0 * fine_cell * count_small / volume + per_coarse(count_big));
    let big_scan = 27.0 * (1 + k * k * k) as f64 + PAIR * per_coarse(count_big + count_small);
    let two = count_small * small_scan + count_big * big_scan;
    if world.fine_cells == FineCells::Auto && (two >= 0.7 * single || two.is_nan()) {
        return None;
    }
    Some(Fine {
        grid: grid.refined(k),
        k,
        big,
    })
}

/// The skin of the neighbour lists: a quarter of the smallest blocking distance (of the
/// largest reach where nothing blocks). A thicker skin makes longer lists; a thinner one
/// more rebuilds.
fn skin(world: &World) -> f64 {
    let smallest = world
        .pairs
        .iter()
        .map(|p| p.blocking)
        .filter(|&d| d > 0.0)
        .fold(f64::INFINITY, f64::min);
    let base = if smallest.is_finite() {
        smallest
    } else {
        world.reach
    };
    let s = SKIN * base;
    if s > 0.0 {
        s
    } else {
        1e-9 * world.space.box_len().max_element().max(1.0)
    }
}

/// The skin as a share of the smallest blocking distance.
const SKIN: f64 = 0.25;

/// The largest blocking distance of any species pair.
fn max_blocking(world: &World) -> f64 {
    world.pairs.iter().map(|p| p.blocking).fold(0.0, f64::max)
}

/// The narrowest cell that holds every partner within `reach` in the 27 around a particle:
/// `reach` with a relative margin, and one for rounding in positions, which scales with the
/// box.
fn cell_width(world: &World, reach: f64) -> f64 {
    reach * (1.0 + 1e-9) + 1e-12 * world.space.box_len().max_element()
}

/// The coarse cell a fine cell lies in.
#[inline]
fn coarse_of(c: [i32; 3], k: i32) -> [i32; 3] {
    c.map(|x| x.div_euclid(k))
}

/// Counters of the detector's own work (not physics events).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct SubvolumeStats {
    pub list_rebuilds: u64,
    pub predictions: u64,
    pub stale: u64,
}

pub struct Subvolume {
    world: Arc<World>,
    region: Region,
    images: Images,
    /// Cells as wide as the largest interaction: every slot's, unless `fine` takes the
    /// small species'.
    grid: CellGrid,
    fine: Option<Fine>,
    /// The fine cells a big slot's scan reads, gathered per scan.
    fine_cells: Vec<usize>,
    hot: Vec<Hot>,
    meta: Vec<Meta>,
    cold: Vec<Cold>,
    links: Vec<CellLink>,
    /// Each slot's neighbours: the slots whose build positions were within their pair's
    /// list distance of its own when either list was last built (symmetric).
    lists: NeighbourLists,
    /// How far a particle moves from its build position before its list is rebuilt.
    skin: f64,
    /// The scale of every blocking distance at its largest (compression grows them).
    grown: f64,
    /// Each slot's earliest predicted event (further events at the same time in `ties`)
    /// and its next list rebuild.
    filing: Vec<Filing>,
    ties: HashMap<u32, Vec<Entry>>,
    /// Slots by what they have due (the queue reads the keys from `filing`).
    queue: SlotQueue<Due>,
    /// The slots whose keys changed since the queue last learned them, each with the key
    /// the queue has it under. A collision changes each of its particles' keys three or
    /// four times (cleared, predicted, its rebuild); the queue moves each once.
    changed: Vec<(u32, Due)>,
    /// Tethers per slot; empty while the subvolume has never seen one.
    tethers: Vec<Vec<Tether>>,
    local: Vec<u32>,
    free: Vec<u32>,
    /// Events handed out at `tn`, with the id of the particle whose entry each was.
    emit: Vec<(Entry, u32)>,
    tn: Time,
    /// Events handed out and not yet answered, with the particle whose entry each was.
    handed: Vec<(Entry, u32)>,
    scratch: Vec<Entry>,
    /// The slots a neighbour scan reads, gathered before any is read.
    candidates: Vec<u32>,
    /// The slots the last list built has gained ([`Self::build_list`]).
    gained: Vec<u32>,
    /// One bit a slot, all clear between list builds: a build marks the old list in it.
    marks: Vec<u64>,
    /// The old list, during a build.
    old: Vec<u32>,
    touched: Vec<u32>,
    species_of: Arc<SpeciesOf>,
    /// Blocking needs nothing but the nearest image and a fixed contact distance: the
    /// neighbour scan's short path ([`Self::plain_blocking_event`]).
    plain_blocking: bool,
    /// The blocking distance of every species pair, when they all share one: the short
    /// path then needs no candidate's species before a collision is found.
    uniform_blocking: Option<f64>,
    /// Events processed since the slots were last put in cell order.
    since_sort: u64,
    stats: SubvolumeStats,
}

impl Subvolume {
    /// A subvolume over `region` of a system of `n_particles`, holding `members` at first.
    pub fn new(
        world: Arc<World>,
        region: Region,
        species_of: Arc<SpeciesOf>,
        members: impl IntoIterator<Item = (Response, Vec<Tether>), IntoIter: ExactSizeIterator>,
    ) -> Subvolume {
        let members = members.into_iter();
        let n_particles = species_of.len();
        let grown = world.compression.map_or(1.0, |c| c.final_scale());
        let reach = world.reach.max(max_blocking(&world) * grown);
        let skin = skin(&world);
        let min_cell = cell_width(&world, reach + 2.0 * skin);
        let grid = match region {
            Region::Whole => CellGrid::new(
                world.space.box_len(),
                min_cell,
                world.space.periodic(),
                MAX_CELLS,
            ),
            Region::Cube { outer, .. } => {
                CellGrid::new(DVec3::splat(2.0 * outer), min_cell, [false; 3], MAX_CELLS)
            }
        };
        let n = members.len();
        // Candidates lie in adjacent cells, under two cell widths apart along an axis (a
        // third for rounding); a short wrapped axis puts every particle among them.
        let images = world.images();
        let span = grid.cell * 3.0;
        let plain_blocking = matches!(region, Region::Whole)
            && world.compression.is_none()
            && (0..3).all(|a| !grid.wrap[a] || grid.dims[a] >= 4)
            && images.only_nearest_within(span);
        let d0 = world.pairs.first().map(|p| p.blocking);
        let uniform_blocking = d0.filter(|d| {
            world
                .pairs
                .iter()
                .all(|p| p.blocking.to_bits() == d.to_bits())
        });
        // Cells wider than the reach and two skins (a box that divides into few, or a
        // space so large that the cell count is capped) leave room for a thicker skin:
        // fewer rebuilds, at no cost in candidates. Where space is periodic, at most half
        // the reach: between two predictions of a pair its separation then moves by under
        // twice the reach, the margin within which the prediction tries the other images.
        let room = (grid.cell.min_element() - 1e-12 * world.space.box_len().max_element())
            / (1.0 + 1e-9)
            - reach;
        let mut wider = 0.5 * room * (1.0 - 1e-9);
        if world.space.periodic().iter().any(|&p| p) {
            wider = wider.min(0.5 * reach);
        }
        let skin = skin.max(wider);
        let fine = fine_grid(&world, &grid, &species_of, skin);
        let mut s = Subvolume {
            plain_blocking,
            uniform_blocking,
            images,
            world,
            region,
            grid,
            fine,
            fine_cells: Vec::new(),
            hot: Vec::with_capacity(n),
            meta: Vec::with_capacity(n),
            cold: Vec::with_capacity(n),
            links: Vec::with_capacity(n),
            lists: NeighbourLists::with_capacity(n),
            skin,
            grown,
            filing: Vec::with_capacity(n),
            ties: HashMap::new(),
            queue: SlotQueue::with_capacity(n),
            changed: Vec::new(),
            tethers: Vec::new(),
            local: vec![NONE; n_particles],
            free: Vec::new(),
            emit: Vec::new(),
            tn: Time::INFINITY,
            handed: Vec::new(),
            scratch: Vec::new(),
            candidates: Vec::new(),
            gained: Vec::new(),
            marks: Vec::new(),
            old: Vec::new(),
            touched: Vec::new(),
            species_of,
            since_sort: 0,
            stats: SubvolumeStats::default(),
        };
        let now = s.world.start;
        for (r, tethers) in members {
            if r.present {
                s.join(r, tethers, now);
            }
        }
        s.sort_slots();
        for k in 0..s.hot.len() as u32 {
            if s.meta[k as usize].id != NONE {
                s.predict(k, now);
                s.predict_rebuild(k, now);
            }
        }
        s.settle(now);
        s
    }

    pub fn stats(&self) -> SubvolumeStats {
        self.stats
    }

    /// Whether this subvolume keeps a finer grid for its small species ([`Fine`]).
    pub fn has_fine_cells(&self) -> bool {
        self.fine.is_some()
    }

    pub fn members(&self) -> usize {
        self.hot.len() - self.free.len()
    }

    /// Local-frame position of a world position.
    #[inline]
    fn to_local(&self, x: DVec3) -> DVec3 {
        match self.region {
            Region::Whole => self.world.wrap(x).0 - self.world.space.lo(),
            Region::Cube { center, outer, .. } => {
                self.world.separation(center, x) + DVec3::splat(outer)
            }
        }
    }

    #[inline]
    fn species(&self, m: &Meta) -> u16 {
        self.species_of.get(m.id)
    }

    /// Whether slot `k` lives in the fine grid.
    #[inline]
    fn is_fine(&self, k: u32) -> bool {
        self.fine
            .as_ref()
            .is_some_and(|f| !f.big[self.species(&self.meta[k as usize]) as usize])
    }

    /// The grid slot `k` lives in.
    #[inline]
    fn grid_of(&self, k: u32) -> &CellGrid {
        match &self.fine {
            Some(f) if self.is_fine(k) => &f.grid,
            _ => &self.grid,
        }
    }

    #[inline]
    fn grid_of_mut(&mut self, k: u32) -> &mut CellGrid {
        if self.is_fine(k) {
            &mut self
                .fine
                .as_mut()
                .expect("a fine slot has a fine grid")
                .grid
        } else {
            &mut self.grid
        }
    }

    #[inline]
    fn radius(&self, m: &Meta) -> f64 {
        self.world.species[self.species(m) as usize].radius
    }

    /// Of an immovable species (infinite mass).
    #[inline]
    fn immovable(&self, m: &Meta) -> bool {
        self.world.species[self.species(m) as usize]
            .mass
            .is_infinite()
    }

    /// The tethers this subvolume knows particle `id` by, if it holds the particle.
    pub fn tethers(&self, id: u32) -> Option<&[Tether]> {
        let k = *self.local.get(id as usize)?;
        (k != NONE).then(|| self.tethers_of(k))
    }

    #[inline]
    fn tethers_of(&self, k: u32) -> &[Tether] {
        self.tethers.get(k as usize).map_or(&[], |t| t.as_slice())
    }

    fn set_tethers(&mut self, k: u32, t: Vec<Tether>) {
        if t.is_empty() && self.tethers.is_empty() {
            return;
        }
        if self.tethers.len() < self.hot.len() {
            self.tethers.resize_with(self.hot.len(), Vec::new);
        }
        self.tethers[k as usize] = t;
    }

    fn join(&mut self, r: Response, tethers: Vec<Tether>, now: Time) {
        if self.local[r.id as usize] != NONE {
            self.update(r, now);
            let k = self.local[r.id as usize];
            self.set_tethers(k, tethers);
            return;
        }
        let hot = Hot {
            x0: r.traj.x0,
            v: r.traj.v,
            t0: r.traj.t0,
        };
        let meta = Meta {
            id: r.id,
            counter: r.counter,
        };
        let cold = Cold {
            built: DVec3::ZERO,
            cell: [0; 3],
        };
        let k = match self.free.pop() {
            Some(k) => {
                self.hot[k as usize] = hot;
                self.meta[k as usize] = meta;
                self.cold[k as usize] = cold;
                self.links[k as usize] = UNLINKED;
                k
            }
            None => {
                self.hot.push(hot);
                self.meta.push(meta);
                self.cold.push(cold);
                self.links.push(UNLINKED);
                self.lists.push_slot();
                self.filing.push(NO_FILING);
                if !self.tethers.is_empty() {
                    self.tethers.push(Vec::new());
                }
                (self.hot.len() - 1) as u32
            }
        };
        self.set_tethers(k, tethers);
        self.local[r.id as usize] = k;
        self.file(k, now);
        self.build_list(k);
    }

    /// Puts slot `k` into the cell of its position at `now`, which becomes its list's
    /// build position.
    fn file(&mut self, k: u32, now: Time) {
        let x = self.hot[k as usize].at(now);
        let c = self.grid_of(k).coords(self.to_local(x));
        let s = &mut self.cold[k as usize];
        s.built = x;
        s.cell = c;
        self.link(k);
    }

    /// Puts slot `k` at the head of the list of the cell its `cell` coordinates name.
    fn link(&mut self, k: u32) {
        let c = self.cold[k as usize].cell;
        let grid = self.grid_of_mut(k);
        let cell = grid.index(c);
        let head = grid.head(cell);
        grid.set_head(cell, k);
        self.links[k as usize] = CellLink { next: head };
    }

    fn unfile(&mut self, k: u32) {
        let c = self.cold[k as usize].cell;
        let next = self.links[k as usize].next;
        let grid = self.grid_of_mut(k);
        let cell = grid.index(c);
        let mut q = grid.head(cell);
        if q == k {
            grid.set_head(cell, next);
            return;
        }
        while self.links[q as usize].next != k {
            q = self.links[q as usize].next;
        }
        self.links[q as usize].next = next;
    }

    /// The list distance of the pair (slot `k`, slot `q`): their largest blocking distance
    /// and both skins. Two particles further apart than this at their builds cannot touch
    /// before one of them has moved a skin and built its list again.
    #[inline]
    fn list_distance(&self, k: u32, q: u32) -> f64 {
        let (a, b) = (
            self.species(&self.meta[k as usize]),
            self.species(&self.meta[q as usize]),
        );
        cell_width(
            &self.world,
            self.world.pair(a, b).blocking * self.grown + 2.0 * self.skin,
        )
    }

    /// The separation of two world positions in the nearest image.
    #[inline]
    fn nearest(&self, from: DVec3, to: DVec3) -> DVec3 {
        let raw = to - from;
        self.images.separation_in_image(raw, raw)
    }

    /// Takes slot `k` out of its neighbours' lists and empties its own.
    fn drop_list(&mut self, k: u32) {
        let mut list = std::mem::take(&mut self.candidates);
        list.clear();
        self.lists.copy_into(k, &mut list);
        self.lists.clear(k);
        for &q in &list {
            self.lists.remove(q, k);
        }
        self.candidates = list;
    }

    /// Builds slot `k`'s neighbour list afresh from the cells around its own (filed at its
    /// build position), and enters it in each neighbour's; `gained` becomes the slots in
    /// the new list and not in the old.
    fn build_list(&mut self, k: u32) {
        // The old list leaves its neighbours' lists, marked so that what is gained shows.
        let mut old = std::mem::take(&mut self.old);
        old.clear();
        self.lists.copy_into(k, &mut old);
        self.lists.clear(k);
        let words = self.hot.len().div_ceil(64);
        if self.marks.len() < words {
            self.marks.resize(words, 0);
        }
        for &q in &old {
            self.marks[q as usize >> 6] |= 1 << (q & 63);
            self.lists.remove(q, k);
        }
        let mut candidates = std::mem::take(&mut self.candidates);
        candidates.clear();
        let c = self.cold[k as usize].cell;
        let mut cells = [0usize; 27];
        let gather = |grid: &CellGrid, cells: &[usize], out: &mut Vec<u32>| {
            for &cell in cells {
                let mut q = grid.head(cell);
                while q != NONE {
                    out.push(q);
                    q = self.links[q as usize].next;
                }
            }
        };
        match &self.fine {
            None => {
                let nc = self.grid.neighbours(c, &mut cells);
                gather(&self.grid, &cells[..nc], &mut candidates);
            }
            Some(f) if self.is_fine(k) => {
                let mut fine = [0usize; 27];
                let nf = f.grid.neighbours(c, &mut fine);
                gather(&f.grid, &fine[..nf], &mut candidates);
                let nc = self.grid.neighbours(coarse_of(c, f.k), &mut cells);
                gather(&self.grid, &cells[..nc], &mut candidates);
            }
            Some(f) => {
                let nc = self.grid.neighbours(c, &mut cells);
                gather(&self.grid, &cells[..nc], &mut candidates);
                let mut fine = std::mem::take(&mut self.fine_cells);
                self.fine_inside(c, &mut fine);
                gather(&f.grid, &fine, &mut candidates);
                self.fine_cells = fine;
            }
        }
        let me = self.cold[k as usize].built;
        let me_immovable = self.immovable(&self.meta[k as usize]);
        let uniform = self.uniform_blocking.map(|d| {
            let l = cell_width(&self.world, d * self.grown + 2.0 * self.skin);
            l * l
        });
        let mut list = std::mem::take(&mut self.gained);
        list.clear();
        for &q in &candidates {
            if q == k || (me_immovable && self.immovable(&self.meta[q as usize])) {
                continue;
            }
            let r2 = self
                .nearest(me, self.cold[q as usize].built)
                .length_squared();
            let within = match uniform {
                Some(l2) => r2 < l2,
                None => r2 < self.list_distance(k, q).powi(2),
            };
            if within {
                list.push(q);
            }
        }
        for &q in &list {
            self.lists.push(q, k);
        }
        candidates.clear();
        candidates.extend(
            list.iter()
                .copied()
                .filter(|&q| self.marks[q as usize >> 6] & 1 << (q & 63) == 0),
        );
        for &q in &old {
            self.marks[q as usize >> 6] = 0;
        }
        self.lists.set(k, &list);
        self.old = old;
        self.gained = candidates;
        self.candidates = list;
    }

    fn update(&mut self, r: Response, now: Time) {
        let k = self.local[r.id as usize];
        if k == NONE {
            // Put back (recycling), heard without a tracker: it joins afresh, untethered.
            if r.present {
                self.join(r, Vec::new(), now);
            }
            return;
        }
        if !r.present {
            self.leave(r.id);
            return;
        }
        let m = &mut self.meta[k as usize];
        let moved_on = m.counter != r.counter;
        m.counter = r.counter;
        let h = &mut self.hot[k as usize];
        h.x0 = r.traj.x0;
        h.v = r.traj.v;
        h.t0 = r.traj.t0;
        if moved_on {
            // Every entry of this slot was stamped with its old counter.
            self.clear_events(k);
        }
        // A trajectory that starts off its old path (a particle put back elsewhere) is
        // outside the skin: its list is built again where it is now.
        if self.beyond_skin(k, now) {
            self.rebuild(k, now);
        }
    }

    /// Whether slot `k` is at or beyond its skin at `now`.
    #[inline]
    fn beyond_skin(&self, k: u32, now: Time) -> bool {
        let x = self.hot[k as usize].at(now);
        let d = self.nearest(self.cold[k as usize].built, x);
        d.length_squared() >= self.skin * self.skin
    }

    /// Files slot `k` where it is at `now` and builds its list there.
    fn rebuild(&mut self, k: u32, now: Time) {
        self.stats.list_rebuilds += 1;
        self.unfile(k);
        self.file(k, now);
        self.build_list(k);
    }

    fn leave(&mut self, id: u32) {
        let k = self.local[id as usize];
        if k == NONE {
            return;
        }
        self.unfile(k);
        self.drop_list(k);
        self.clear_events(k);
        self.set_rebuild(k, Time::INFINITY);
        self.meta[k as usize] = FREE;
        if let Some(t) = self.tethers.get_mut(k as usize) {
            t.clear();
        }
        self.local[id as usize] = NONE;
        self.free.push(k);
    }

    #[inline]
    fn owns(&self, p: DVec3) -> bool {
        match self.region {
            Region::Whole => true,
            Region::Cube { lo, hi, .. } => {
                let q = self.world.wrap(p).0;
                (0..3).all(|a| q[a] >= lo[a] && q[a] < hi[a])
            }
        }
    }

    fn clear_events(&mut self, k: u32) {
        self.set_first(k, NO_FILED);
        if !self.ties.is_empty() {
            self.ties.remove(&k);
        }
    }

    /// Slot `k`'s earliest event becomes `f`.
    #[inline]
    fn set_first(&mut self, k: u32, f: Filed) {
        self.refile(k, |r| r.set_first(f));
    }

    /// Slot `k`'s next list rebuild becomes `time`.
    #[inline]
    fn set_rebuild(&mut self, k: u32, time: Time) {
        self.refile(k, |r| r.rebuild = time);
    }

    /// Changes slot `k`'s filing; the queue learns of it at its next reading, and only if
    /// the slot's key moved (most changes are to the later of the two times).
    #[inline]
    fn refile(&mut self, k: u32, change: impl FnOnce(&mut Filing)) {
        let r = &mut self.filing[k as usize];
        let old = r.due();
        change(r);
        if !r.changed && r.due() != old {
            r.changed = true;
            self.changed.push((k, old));
        }
    }

    /// Tells the queue of the keys changed since it last learned them.
    fn sync_queue(&mut self) {
        if self.changed.is_empty() {
            return;
        }
        for &(k, _) in &self.changed {
            self.filing[k as usize].changed = false;
        }
        let filing = &self.filing;
        self.queue
            .set_many(&self.changed, |s| filing[s as usize].due());
        self.changed.clear();
    }

    /// The slot with the least key, and the key.
    #[inline]
    fn peek(&mut self) -> Option<(Due, u32)> {
        self.sync_queue();
        self.queue.peek()
    }

    /// Slot `k`'s entry `e` as the slot files it.
    #[inline]
    fn filed(&self, k: u32, e: &Entry) -> Filed {
        let m = &self.meta[k as usize];
        Filed::of(e, m.id, m.counter)
    }

    /// Slot `k`'s earliest event as an entry.
    #[inline]
    fn first_entry(&self, k: u32) -> Entry {
        let m = &self.meta[k as usize];
        self.filing[k as usize].first().entry(m.id, m.counter)
    }

    /// Files `found` (events all at one time) as slot `k`'s: they replace its entries if
    /// earlier, join them if at the same time, and are dropped if later (the slot predicts
    /// again before then if its earlier entries go stale).
    fn file_events(&mut self, k: u32, found: &[Entry]) {
        let Some(&e0) = found.first() else {
            return;
        };
        let cur = self.filing[k as usize].time;
        if e0.time > cur {
            return;
        }
        if e0.time < cur {
            if !self.ties.is_empty() {
                self.ties.remove(&k);
            }
            if found.len() > 1 {
                self.ties.insert(k, found[1..].to_vec());
            }
            self.set_first(k, self.filed(k, &e0));
            return;
        }
        let first = self.first_entry(k);
        for &e in found {
            if e == first {
                continue;
            }
            let list = self.ties.entry(k).or_default();
            if !list.contains(&e) {
                list.push(e);
            }
        }
    }

    /// Predicts slot `k`'s earliest events against its neighbours, its tethers and walls,
    /// and files them.
    fn predict(&mut self, k: u32, now: Time) {
        self.stats.predictions += 1;
        let mut found = std::mem::take(&mut self.scratch);
        found.clear();
        self.scan(k, now, self.lists.parts(k), true, &mut found);
        self.file_events(k, &found);
        self.scratch = found;
    }

    /// Predicts slot `k`'s events with the neighbours its list has just gained
    /// ([`Self::build_list`]'s `gained`), and files them. Nothing else can have changed:
    /// its trajectory is the one its filed events were predicted from, and each earlier
    /// neighbour has been predicted with it since either last moved (by whichever moved
    /// later, against its whole list), so a scan of the whole list would find those events
    /// again, or ones later than an event that one of the two has filed. That holds where
    /// a pair's prediction does not depend on when it is made, which is where
    /// [`Self::plain_blocking`] holds: elsewhere the instant picks the periodic images a
    /// pair is tried through, and in a small box a pair can come to meet through another
    /// image while neither moves, so a rebuild predicts against the whole list.
    fn predict_gained(&mut self, k: u32, now: Time) {
        self.stats.predictions += 1;
        let mut found = std::mem::take(&mut self.scratch);
        found.clear();
        self.scan(k, now, (&self.gained, &[]), false, &mut found);
        self.file_events(k, &found);
        self.scratch = found;
    }

    /// The fine cells inside the 27 coarse cells around coarse cell `c`, into `out`.
    fn fine_inside(&self, c: [i32; 3], out: &mut Vec<usize>) {
        out.clear();
        let f = self.fine.as_ref().expect("a fine grid");
        let range = |a: usize| (c[a] - 1)..=(c[a] + 1);
        let inside = |a: usize, x: i32| self.grid.wrap[a] || (0..self.grid.dims[a]).contains(&x);
        let k = f.k;
        for z in range(2).filter(|&z| inside(2, z)) {
            for y in range(1).filter(|&y| inside(1, y)) {
                for x in range(0).filter(|&x| inside(0, x)) {
                    for fz in z * k..(z + 1) * k {
                        for fy in y * k..(y + 1) * k {
                            for fx in x * k..(x + 1) * k {
                                out.push(f.grid.index([fx, fy, fz]));
                            }
                        }
                    }
                }
            }
        }
        // A short wrapped axis names some cells twice.
        out.sort_unstable();
        out.dedup();
    }

    /// Every event of slot `k` at its earliest time with the slots in `candidates` (and, if
    /// `all`, with its tethers and walls), not only the least: which of a particle's
    /// simultaneous events are filed must not depend on how space is cut, or neither would
    /// the set the responder sees at that instant.
    fn scan(
        &self,
        k: u32,
        now: Time,
        (list, more): (&[u32], &[u32]),
        all: bool,
        ties: &mut Vec<Entry>,
    ) {
        let w = &*self.world;
        let me = &self.hot[k as usize];
        let mm = self.meta[k as usize];
        // Blocking against every neighbour.
        // Most candidates start before `me` (it has just moved): its position at its own
        // start is then the one the pair law reads.
        let me_x0 = me.at(me.t0);
        let me_lag = now.since(me.t0);
        // Every candidate's trajectory is touched before any is used: the loads are
        // independent and few instructions apart, so their cache misses (one per candidate
        // in a large system) are in flight together rather than one per loop turn.
        // The fold's value means nothing; `black_box` keeps the loads.
        self.scan_blocking((me, mm), me_x0, me_lag, now, list, ties);
        if !more.is_empty() {
            self.scan_blocking((me, mm), me_x0, me_lag, now, more, ties);
        }
        if !all {
            return;
        }
        // Tethers.
        for (slot, t) in self.tethers_of(k).iter().enumerate() {
            match t.other {
                TetherEnd::Particle(j) => {
                    let q = self.local[j as usize];
                    if q == NONE {
                        continue;
                    }
                    let other = (&self.hot[q as usize], self.meta[q as usize]);
                    let (a, b) = if mm.id < other.1.id {
                        ((me, mm), other)
                    } else {
                        (other, (me, mm))
                    };
                    if let Some(e) =
                        self.pair_event(a, b, t.length, EventKind::TetherCollision, now)
                    {
                        consider(ties, e);
                    }
                }
                TetherEnd::Anchor(p) => {
                    let x = me.x0;
                    let dx = self.images.separation_in_image(p - x, p - me.at(now));
                    if let Some(dt) = physics::predict_tethering(dx, -me.v, t.length) {
                        let time = me.t0.plus(dt).max(now);
                        if self.owns(x + me.v * dt) {
                            consider(
                                ties,
                                Entry {
                                    time,
                                    kind: EventKind::TetherCollision as u8,
                                    i: mm.id,
                                    j: NONE,
                                    aux: slot as u32,
                                    ci: mm.counter,
                                    cj: 0,
                                },
                            );
                        }
                    }
                }
            }
        }
        // Walls.
        if !w.walls.is_empty() {
            let radius = self.radius(&mm);
            for (wi, wall) in w.walls.iter().enumerate() {
                if let Some(dt) = w.predict_wall(wall, me.x0, me.v, radius, me.t0) {
                    if self.owns(me.x0 + me.v * dt) {
                        consider(
                            ties,
                            Entry {
                                time: me.t0.plus(dt).max(now),
                                kind: EventKind::WallCollision as u8,
                                i: mm.id,
                                j: NONE,
                                aux: wi as u32,
                                ci: mm.counter,
                                cj: 0,
                            },
                        );
                    }
                }
            }
        }
    }

    /// Blocking of slot `k` (`me`, `mm`, its position at its own start and now − its
    /// start) against the slots of `part`, into `ties` (see [`Self::scan`]).
    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    fn scan_blocking(
        &self,
        (me, mm): (&Hot, Meta),
        me_x0: DVec3,
        me_lag: f64,
        now: Time,
        part: &[u32],
        ties: &mut Vec<Entry>,
    ) {
        let epochs = part
            .iter()
            .fold(0i64, |acc, &q| acc ^ self.hot[q as usize].t0.epoch());
        std::hint::black_box(epochs);
        for &q in part {
            // A particle has one slot here, so its own slot is the one to skip. The
            // other's record is read only where it is needed: in a large system it is a
            // cache miss of its own, and most candidates are receding.
            let other = &self.hot[q as usize];
            // The later start (either if equal: equal times are equal bits).
            let (tr, x_me, lag) = if other.t0 <= me.t0 {
                (me.t0, me_x0, me_lag)
            } else {
                (other.t0, me.at(other.t0), now.since(other.t0))
            };
            let x_other = other.at(tr);
            let e = if self.plain_blocking {
                self.plain_blocking_event((me, mm), (other, q), x_other - x_me, tr, lag, now, ties)
            } else {
                let om = self.meta[q as usize];
                self.general_blocking_event((me, mm), (other, om), (x_me, x_other), tr, lag, now)
            };
            if let Some(e) = e {
                consider(ties, e);
            }
        }
    }

    /// Files slot `k`'s next list rebuild, replacing the previous one: the instant it
    /// moves a skin away from its build position.
    fn predict_rebuild(&mut self, k: u32, now: Time) {
        let h = &self.hot[k as usize];
        let d = self.nearest(self.cold[k as usize].built, h.at(now));
        let (a, b, c) = (
            h.v.length_squared(),
            d.dot(h.v),
            d.length_squared() - self.skin * self.skin,
        );
        let time = if c >= 0.0 {
            now
        } else if a > 0.0 {
            now.plus((-b + (b * b - a * c).sqrt()) / a)
        } else {
            Time::INFINITY
        };
        self.set_rebuild(k, time);
    }

    /// The event of pair (a, b), `a.id < b.id`, at distance `d`: blocking or tethering.
    /// Computed from the pair in id order at the later of their start times, so that every
    /// subvolume that predicts it gets the same bits.
    #[inline]
    fn pair_event(
        &self,
        a: (&Hot, Meta),
        b: (&Hot, Meta),
        d: f64,
        kind: EventKind,
        now: Time,
    ) -> Option<Entry> {
        let tr = a.0.t0.max(b.0.t0);
        let x = (a.0.at(tr), b.0.at(tr));
        self.pair_event_at(a, b, x, tr, now.since(tr), d, kind, now)
    }

    /// [`Self::pair_event_at`] for blocking where [`Self::plain_blocking`] holds (one image,
    /// no growth, no ownership test), for the pair (owner `m`, candidate `o`) with
    /// `raw` = xo − xm at `tr`. The pair is taken in the owner's order, not in id order:
    /// swapping the pair negates Δx and Δv exactly (IEEE subtraction and rounding to the
    /// nearest image are symmetric), and the receding test and the blocking law read only
    /// products of the two, so the bits are those of the id-ordered pair; only the entry's
    /// fields are put in id order. The receding test comes before the pair's rule is read,
    /// and most candidates stop there; the candidate's record (slot `q`) is read only for
    /// the pair's rule, and not even then while every pair blocks at one distance; nor is it
    /// read for an event later than the scan's earliest so far (`found`), which the scan
    /// would drop.
    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    fn plain_blocking_event(
        &self,
        (m, mm): (&Hot, Meta),
        (o, q): (&Hot, u32),
        raw: DVec3,
        tr: Time,
        lag: f64,
        now: Time,
        found: &[Entry],
    ) -> Option<Entry> {
        let dv = o.v - m.v;
        let dx = self.images.separation_in_image(raw, raw + dv * lag);
        if dx.dot(dv) >= 0.0 {
            return None;
        }
        let pair_of = |om: Meta| if mm.id < om.id { (mm, om) } else { (om, mm) };
        let d = match self.uniform_blocking {
            Some(d) => d,
            None => {
                let (am, bm) = pair_of(self.meta[q as usize]);
                self.world
                    .pair(self.species(&am), self.species(&bm))
                    .blocking
            }
        };
        let dt = physics::predict_blocking(dx, dv, d)?;
        let time = tr.plus(dt).max(now);
        if found.first().is_some_and(|b| time > b.time) {
            return None;
        }
        let (am, bm) = pair_of(self.meta[q as usize]);
        Some(Entry {
            time,
            kind: EventKind::Collision as u8,
            i: am.id,
            j: bm.id,
            aux: 0,
            ci: am.counter,
            cj: bm.counter,
        })
    }

    /// Blocking of the pair (owner `m`, candidate `o`) with their positions at `tr` where
    /// [`Self::plain_blocking`] does not hold: [`Self::pair_event_at`] on the pair in id
    /// order. Kept out of line, so that the neighbour scan's loop holds only the short
    /// path's values in registers.
    #[inline(never)]
    fn general_blocking_event(
        &self,
        m: (&Hot, Meta),
        o: (&Hot, Meta),
        (xm, xo): (DVec3, DVec3),
        tr: Time,
        lag: f64,
        now: Time,
    ) -> Option<Entry> {
        let (a, b, x) = if m.1.id < o.1.id {
            (m, o, (xm, xo))
        } else {
            (o, m, (xo, xm))
        };
        let d = self
            .world
            .pair(self.species(&a.1), self.species(&b.1))
            .blocking;
        self.pair_event_at(a, b, x, tr, lag, d, EventKind::Collision, now)
    }

    /// [`Self::pair_event`] with the pair's positions `(xa, xb)` at `tr`, the later start,
    /// and `lag` = now − tr.
    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    fn pair_event_at(
        &self,
        (a, am): (&Hot, Meta),
        (b, bm): (&Hot, Meta),
        (xa, xb): (DVec3, DVec3),
        tr: Time,
        lag: f64,
        d: f64,
        kind: EventKind,
        now: Time,
    ) -> Option<Entry> {
        let dv = b.v - a.v;
        let raw = xb - xa;
        let mut dx = self.images.separation_in_image(raw, raw + dv * lag);
        // Growing radii (compression): the contact distance at tr and its growth.
        let (d, grow) = match self.world.compression {
            Some(c) if kind == EventKind::Collision => {
                let g = c.at(tr);
                (d * g.scale, (g.rate > 0.0).then_some((d * g.rate, g.left)))
            }
            _ => (d, None),
        };
        let block = |dx: DVec3| match grow {
            None => physics::predict_blocking(dx, dv, d),
            Some((dd, left)) => physics::predict_blocking_compressing(dx, dv, d, dd, left),
        };
        let shifts = if kind == EventKind::Collision {
            let shifts = self.images.other_images(dx + dv * lag);
            // A receding pair never blocks (the law's own first test), unless through
            // another image or growing: most candidates stop here.
            if shifts.is_none() && dx.dot(dv) >= 0.0 && grow.is_none() {
                return None;
            }
            shifts
        } else {
            None
        };
        let mut dt0 = match kind {
            EventKind::Collision => block(dx),
            _ => physics::predict_tethering(dx, dv, d),
        };
        {
            if let Some(shifts) = shifts {
                // Every combination of the nearby other images; the earliest meeting wins.
                for mask in 1..8u32 {
                    if (0..3).any(|a| mask & (1 << a) != 0 && shifts[a] == 0.0) {
                        continue;
                    }
                    let mut alt = dx;
                    for (a, s) in shifts.iter().enumerate() {
                        if mask & (1 << a) != 0 {
                            alt[a] += s;
                        }
                    }
                    if let Some(t) = block(alt) {
                        if dt0.map_or(true, |b| t < b) {
                            dt0 = Some(t);
                            dx = alt;
                        }
                    }
                }
            }
        }
        let dt = dt0?;
        if let Region::Cube { .. } = self.region {
            let xa_t = xa + a.v * dt;
            let rel = dx + dv * dt;
            let (ra, rb) = (self.radius(&am), self.radius(&bm));
            let p = if ra + rb > 0.0 {
                physics::contact_point(xa_t, rel, ra, rb)
            } else {
                xa_t + rel * 0.5
            };
            if !self.owns(p) {
                return None;
            }
        }
        Some(Entry {
            time: tr.plus(dt).max(now),
            kind: kind as u8,
            i: am.id,
            j: bm.id,
            aux: 0,
            ci: am.counter,
            cj: bm.counter,
        })
    }

    /// True if `e`, an entry of slot `owner`, still stands: its other particle (if any) is
    /// here with the counter the prediction used. The owner's own counter needs no check:
    /// a slot's entries are cleared when its counter moves on.
    #[inline]
    fn current(&self, owner: u32, e: &Entry) -> bool {
        let (other, other_c) = if e.i == owner {
            (e.j, e.cj)
        } else {
            (e.i, e.ci)
        };
        if other == NONE {
            return true;
        }
        let q = self.local[other as usize];
        q != NONE && self.meta[q as usize].counter == other_c
    }

    /// Drops slot `k`'s entries whose partner has moved on; true if any remain.
    fn prune(&mut self, k: u32) -> bool {
        let id = self.meta[k as usize].id;
        let mut rest: Vec<Entry> = Vec::new();
        if !self.ties.is_empty() {
            if let Some(list) = self.ties.remove(&k) {
                rest = list;
            }
        }
        let first = self.first_entry(k);
        if rest.is_empty() {
            if self.current(id, &first) {
                return true;
            }
            self.stats.stale += 1;
            self.clear_events(k);
            return false;
        }
        rest.insert(0, first);
        let before = rest.len();
        rest.retain(|e| self.current(id, e));
        self.stats.stale += (before - rest.len()) as u64;
        if rest.is_empty() {
            self.clear_events(k);
            return false;
        }
        // Same time: the key stays.
        let f = self.filed(k, &rest[0]);
        debug_assert_eq!(f.time, self.filing[k as usize].time, "ties share one time");
        self.filing[k as usize].set_first(f);
        if rest.len() > 1 {
            self.ties.insert(k, rest.split_off(1));
        }
        true
    }

    /// Moves slot `k`'s entries (all current, after `prune`) into `emit`.
    fn hand_out(&mut self, k: u32) {
        let id = self.meta[k as usize].id;
        self.emit.push((self.first_entry(k), id));
        if !self.ties.is_empty() {
            if let Some(list) = self.ties.remove(&k) {
                self.emit.extend(list.into_iter().map(|e| (e, id)));
            }
        }
        self.set_first(k, NO_FILED);
    }

    /// Restores the invariant that the earliest slot's entries stand, then collects every
    /// valid physics event at the earliest time into `emit` (rebuilds due then stay filed).
    /// A rebuild strictly earlier than every filed event goes first, and the events behind
    /// it are checked when they come to the front. A stale entry is thus repaired only when
    /// it comes to the front, and that changes nothing filed first:
    /// an event of the slot earlier than its stale entry involves a particle that moved
    /// since the slot last predicted, and that particle's own prediction (the same function
    /// of the two trajectories) has filed it already, in the subvolume that owns its
    /// contact point. A repair can find such an event again (a pair in contact after a
    /// collision at this very instant, its root clamped to `now`), never one nobody filed.
    fn settle(&mut self, now: Time) {
        loop {
            self.unemit();
            let next = loop {
                let Some((due, k)) = self.peek() else {
                    break Due::NONE;
                };
                if due.rebuild || self.prune(k) {
                    break due;
                }
                self.predict(k, now);
            };
            let t = next.time;
            self.tn = t;
            if next.rebuild || t.is_infinite() {
                return;
            }
            let mut restart = false;
            while let Some((due, k)) = self.peek() {
                if due.rebuild || due.time != t {
                    break;
                }
                if self.prune(k) {
                    self.hand_out(k);
                } else {
                    self.predict(k, now);
                    // A repaired prediction can come earlier than t: start over.
                    if self.peek().is_some_and(|p| p.0.time < t) {
                        restart = true;
                        break;
                    }
                }
            }
            if !restart {
                // Copies of one event (one per owner) next to each other, in canonical order.
                self.emit.sort_unstable();
                return;
            }
        }
    }

    /// Gives the handed-out events back to their slots (an input came before they went out).
    fn unemit(&mut self) {
        let emit = std::mem::take(&mut self.emit);
        for &(e, owner) in &emit {
            let k = self.local[owner as usize];
            self.file_events(k, std::slice::from_ref(&e));
        }
        self.emit = emit;
        self.emit.clear();
    }

    /// Rebuilds the lists due at `t`: each while it is strictly earlier than every filed
    /// event ([`Due`]'s order). The particle then predicts against its whole new list: its
    /// new neighbours' events with it are filed nowhere else yet.
    fn rebuild_due(&mut self, t: Time) {
        while let Some((due, k)) = self.peek() {
            if !due.rebuild || due.time > t {
                break;
            }
            self.rebuild(k, t);
            if self.plain_blocking {
                self.predict_gained(k, t);
            } else {
                self.predict(k, t);
            }
            self.predict_rebuild(k, t);
            // A particle that crosses its skin as soon as it is built (a speed so large that
            // the root rounds to 0, as in a damaged state) would rebuild here forever: its
            // next rebuild is at the next instant at the earliest, so that time moves on and
            // a run can be stopped between steps.
            if self.filing[k as usize].rebuild <= t {
                self.set_rebuild(k, t.next_up());
            }
        }
    }

    /// Predicts again every particle whose pair event was refused: handed out, but it has
    /// not moved on (its partner had a simultaneous event first), so it is left with no
    /// entries. Events neither of whose particles has moved are not answered yet and stay
    /// until their instant is over.
    fn repredict_handed(&mut self, now: Time) {
        let mut handed = std::mem::take(&mut self.handed);
        let mut refused = std::mem::take(&mut self.touched);
        refused.clear();
        handed.retain(|&(e, owner)| {
            let other = if e.i == owner { e.j } else { e.i };
            let c = |id: u32| {
                let k = self.local[id as usize];
                (k != NONE).then(|| self.meta[k as usize].counter)
            };
            let own_c = if e.i == owner { e.ci } else { e.cj };
            let other_c = if e.i == owner { e.cj } else { e.ci };
            let owner_still = c(owner) == Some(own_c);
            let other_still = c(other) == Some(other_c);
            // An answer comes at the event's own instant: one still pending later was
            // refused with neither particle moving (its tether had gone).
            let pending = owner_still && other_still && e.time == now;
            if owner_still && !pending {
                refused.push(owner);
            }
            pending
        });
        refused.sort_unstable();
        refused.dedup();
        for &id in &refused {
            let k = self.local[id as usize];
            self.predict(k, now);
        }
        refused.clear();
        self.touched = refused;
        self.handed = handed;
    }

    /// Renumbers the slots in cell order, so that a neighbour scan reads nearby memory.
    fn sort_slots(&mut self) {
        self.since_sort = 0;
        let n = self.hot.len();
        assert!(n < MARK as usize, "too many slots");
        // The queue is filed afresh below: its nodes (8 bytes a slot) make room for `order`.
        for &(k, _) in &self.changed {
            self.filing[k as usize].changed = false;
        }
        self.changed.clear();
        self.queue.release();
        let mut order: Vec<u32> = (0..n as u32).collect();
        // Fine slots in fine-cell order, then coarse ones in coarse-cell order.
        let fine_len = self
            .fine
            .as_ref()
            .map_or(0, |f| f.grid.dims.iter().map(|&d| d as usize).product());
        let key = |k: u32| -> usize {
            if self.meta[k as usize].id == NONE {
                usize::MAX
            } else if self.is_fine(k) {
                self.grid_of(k).index(self.cold[k as usize].cell)
            } else {
                fine_len + self.grid.index(self.cold[k as usize].cell)
            }
        };
        // Each slot's key once (a cell index costs some 30 instructions, and a sort asks for
        // keys at every comparison), in 4 bytes a slot: with `order` as much as the nodes.
        // Both grids have at most MAX_CELLS cells, so a cell's key fits; a free slot's is
        // u32::MAX, after every cell's.
        let keys: Vec<u32> = (0..n as u32)
            .map(|k| key(k).min(u32::MAX as usize) as u32)
            .collect();
        // Unstable (no buffer) is the same order: the keys with their slots are distinct.
        order.sort_unstable_by_key(|&k| (keys[k as usize], k));
        drop(keys);
        // In place, one array at a time, with nothing beside the slots but `order`: a copy
        // of the slots, or lists the size of `order`, would set the run's peak memory.
        permute(&mut self.hot, &mut order);
        permute(&mut self.meta, &mut order);
        permute(&mut self.cold, &mut order);
        permute(&mut self.links, &mut order);
        self.lists.permute(&mut order);
        permute(&mut self.filing, &mut order);
        if !self.tethers.is_empty() {
            permute(&mut self.tethers, &mut order);
        }
        let mut map = order;
        invert(&mut map);
        let relink = |x: u32| if x == NONE { NONE } else { map[x as usize] };
        for l in &mut self.links {
            l.next = relink(l.next);
        }
        self.lists.rename(|q| map[q as usize]);
        self.ties = std::mem::take(&mut self.ties)
            .into_iter()
            .map(|(k, v)| (map[k as usize], v))
            .collect();
        // Cell heads renamed through the slots of their cells (marked once renamed): the cost
        // follows the particles, not the grid, which can hold far more cells than slots.
        for pass in 0..2 {
            for k in 0..n {
                if self.meta[k].id == NONE {
                    continue;
                }
                let c = self.cold[k].cell;
                let grid = self.grid_of_mut(k as u32);
                let cell = grid.index(c);
                let head = grid.head(cell);
                if pass == 1 {
                    grid.set_head(cell, head & !MARK);
                } else if head & MARK == 0 {
                    grid.set_head(cell, map[head as usize] | MARK);
                }
            }
        }
        for l in self.local.iter_mut() {
            if *l != NONE {
                *l = map[*l as usize];
            }
        }
        self.free = (n - self.free.len()..n).map(|k| k as u32).rev().collect();
        drop(map);
        let filing = &self.filing;
        self.queue.renumbered(n, |s| filing[s as usize].due());
    }
}

impl Atomic<Msg> for Subvolume {
    fn input_ports(&self) -> Vec<String> {
        vec!["in".into()]
    }

    fn fork(&self) -> Option<Box<dyn Atomic<Msg>>> {
        Some(Box::new(self.clone()))
    }

    fn output_ports(&self) -> Vec<String> {
        vec!["collision".into()]
    }

    fn time_advance(&self) -> f64 {
        f64::INFINITY
    }

    fn next_event_time(&self, _last: Time) -> Time {
        self.tn
    }

    fn output(&self, t: Time, out: &mut Outbox<Msg>) {
        if t == self.tn {
            let mut last: Option<&Entry> = None;
            for (e, _) in &self.emit {
                // Copies of one event (one per owner) are consecutive; send it once.
                if last == Some(e) {
                    continue;
                }
                last = Some(e);
                out.send(
                    0,
                    Msg::Collision(Collision {
                        kind: kind_of(e.kind),
                        i: e.i,
                        j: e.j,
                        aux: e.aux,
                        ci: e.ci,
                        cj: e.cj,
                    }),
                );
            }
        }
    }

    fn internal(&mut self, t: Time) {
        // The emitted events now belong to the responder; their particles come back as
        // responses (or were already superseded, which also comes back as responses).
        self.since_sort += self.emit.len() as u64;
        for &(e, owner) in &self.emit {
            if e.j != NONE {
                self.handed.push((e, owner));
            }
        }
        self.emit.clear();
        self.rebuild_due(t);
        if self.since_sort > 8 * self.members() as u64 + 1024 {
            self.sort_slots();
        }
        self.settle(t);
    }

    fn external(&mut self, t: Time, _elapsed: f64, bag: &Bag<Msg>) {
        self.unemit();
        let mut touched = std::mem::take(&mut self.touched);
        touched.clear();
        for (_, msg) in bag {
            match msg {
                Msg::Response(r) => {
                    self.update(*r, t);
                    if r.present {
                        touched.push(r.id);
                    }
                }
                Msg::Join { response, tethers } => {
                    self.join(*response, tethers.clone(), t);
                    touched.push(response.id);
                }
                Msg::Leave { id } => self.leave(*id),
                Msg::Tethers { id, tethers } => {
                    let k = self.local[*id as usize];
                    if k != NONE {
                        self.set_tethers(k, tethers.clone());
                        self.clear_events(k);
                        touched.push(*id);
                    }
                }
                Msg::Tether(tc) => {
                    let ends = match tc.tether.other {
                        TetherEnd::Particle(b) => [tc.a, b],
                        TetherEnd::Anchor(_) => [tc.a, NONE],
                    };
                    for (n, &id) in ends.iter().enumerate() {
                        if id == NONE {
                            continue;
                        }
                        let k = self.local[id as usize];
                        if k == NONE {
                            continue;
                        }
                        let other = match tc.tether.other {
                            TetherEnd::Particle(_) => TetherEnd::Particle(ends[1 - n]),
                            a => a,
                        };
                        let mut list = self.tethers_of(k).to_vec();
                        if tc.attached {
                            list.push(Tether {
                                other,
                                length: tc.tether.length,
                            });
                        } else if let Some(pos) = list.iter().position(|x| x.other == other) {
                            list.remove(pos);
                        }
                        self.set_tethers(k, list);
                        // Its entries may include the event of a tether just broken, which
                        // the responder would refuse: predict from scratch.
                        self.clear_events(k);
                        touched.push(id);
                    }
                }
                _ => {}
            }
        }
        touched.sort_unstable();
        touched.dedup();
        for &id in &touched {
            let k = self.local[id as usize];
            if k != NONE {
                self.predict(k, t);
                self.predict_rebuild(k, t);
            }
        }
        touched.clear();
        self.touched = touched;
        if !self.handed.is_empty() {
            self.repredict_handed(t);
        }
        self.settle(t);
    }
}

/// Adds `e` to a scan's events at its earliest time so far (`ties`, all at one time).
#[inline(always)]
fn consider(ties: &mut Vec<Entry>, e: Entry) {
    match ties.first() {
        Some(b) if e.time > b.time => {}
        Some(b) if e.time == b.time => ties.push(e),
        _ => {
            ties.clear();
            ties.push(e);
        }
    }
}

fn kind_of(k: u8) -> EventKind {
    match k {
        0 => EventKind::Collision,
        1 => EventKind::TetherCollision,
        _ => EventKind::WallCollision,
    }
}

/// Field by field, so that `clone_from` writes into the destination's buffers: the sector
/// engine copies a whole subvolume into last window's spare at every window's start.
impl Clone for Subvolume {
    fn clone(&self) -> Self {
        Subvolume {
            world: Arc::clone(&self.world),
            region: self.region,
            images: self.images,
            grid: self.grid.clone(),
            fine: self.fine.clone(),
            fine_cells: self.fine_cells.clone(),
            hot: self.hot.clone(),
            meta: self.meta.clone(),
            cold: self.cold.clone(),
            links: self.links.clone(),
            lists: self.lists.clone(),
            skin: self.skin,
            grown: self.grown,
            filing: self.filing.clone(),
            ties: self.ties.clone(),
            queue: self.queue.clone(),
            changed: self.changed.clone(),
            tethers: self.tethers.clone(),
            local: self.local.clone(),
            free: self.free.clone(),
            emit: self.emit.clone(),
            tn: self.tn,
            handed: self.handed.clone(),
            scratch: self.scratch.clone(),
            candidates: self.candidates.clone(),
            gained: self.gained.clone(),
            marks: self.marks.clone(),
            old: self.old.clone(),
            touched: self.touched.clone(),
            species_of: Arc::clone(&self.species_of),
            plain_blocking: self.plain_blocking,
            uniform_blocking: self.uniform_blocking,
            since_sort: self.since_sort,
            stats: self.stats,
        }
    }

    fn clone_from(&mut self, src: &Self) {
        // Destructured, so that a new field cannot be left out.
        let Subvolume {
            world,
            region,
            images,
            grid,
            fine,
            fine_cells,
            hot,
            meta,
            cold,
            links,
            lists,
            skin,
            grown,
            filing,
            ties,
            queue,
            changed,
            tethers,
            local,
            free,
            emit,
            tn,
            handed,
            scratch,
            candidates,
            gained,
            marks,
            old,
            touched,
            species_of,
            plain_blocking,
            uniform_blocking,
            since_sort,
            stats,
        } = self;
        world.clone_from(&src.world);
        *region = src.region;
        *images = src.images;
        grid.clone_from(&src.grid);
        fine.clone_from(&src.fine);
        fine_cells.clone_from(&src.fine_cells);
        hot.clone_from(&src.hot);
        meta.clone_from(&src.meta);
        cold.clone_from(&src.cold);
        links.clone_from(&src.links);
        lists.copy_from(&src.lists);
        *skin = src.skin;
        *grown = src.grown;
        filing.clone_from(&src.filing);
        ties.clone_from(&src.ties);
        queue.clone_from(&src.queue);
        changed.clone_from(&src.changed);
        tethers.clone_from(&src.tethers);
        local.clone_from(&src.local);
        free.clone_from(&src.free);
        emit.clone_from(&src.emit);
        *tn = src.tn;
        handed.clone_from(&src.handed);
        scratch.clone_from(&src.scratch);
        candidates.clone_from(&src.candidates);
        gained.clone_from(&src.gained);
        marks.clone_from(&src.marks);
        old.clone_from(&src.old);
        touched.clone_from(&src.touched);
        species_of.clone_from(&src.species_of);
        *plain_blocking = src.plain_blocking;
        *uniform_blocking = src.uniform_blocking;
        *since_sort = src.since_sort;
        *stats = src.stats;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn species_of_one_species_keeps_no_list() {
        let one = SpeciesOf::new(&[3; 1000]);
        assert!(one.each.is_empty());
        assert_eq!((one.len(), one.get(0), one.get(999)), (1000, 3, 3));
        let mixed = SpeciesOf::new(&[0, 0, 2, 0, 1]);
        assert_eq!(mixed.len(), 5);
        assert_eq!(
            (0..5).map(|i| mixed.get(i)).collect::<Vec<_>>(),
            [0, 0, 2, 0, 1]
        );
    }
}
