//! The tracker: routes each new trajectory and tether change to the subvolumes that hold
//! the particle, and keeps those memberships (the paper's Figures 10–11): a particle that
//! enters a subvolume's inner sphere joins its search, one that leaves its outer sphere
//! leaves it. With a single subvolume every particle is always a member, and the tracker
//! keeps nothing per particle but whether it is present.

use std::cmp::Reverse;
use std::collections::BinaryHeap;
use std::sync::Arc;

use glam::DVec3;

use super::grid::CellGrid;
use super::msg::{Msg, Response, Tether, TetherEnd, NONE};
use super::physics;
use super::world::World;
use crate::devs::{Atomic, Bag, Outbox, Outgoing, PortId, Time};

/// The cubic lattice of subvolumes and their two spheres.
#[derive(Clone, Debug)]
pub struct Lattice {
    pub dims: [usize; 3],
    pub lo: DVec3,
    pub cube: DVec3,
    pub inner: f64,
    pub outer: f64,
    pub periodic: [bool; 3],
}

impl Lattice {
    /// The lattice of `dims` subvolumes over `world`'s space, or why it cannot be.
    pub fn new(world: &World, dims: [usize; 3]) -> Result<Lattice, String> {
        if dims.contains(&0) {
            return Err("every axis needs at least one subvolume".into());
        }
        let len = world.space.box_len();
        let cube = DVec3::new(
            len.x / dims[0] as f64,
            len.y / dims[1] as f64,
            len.z / dims[2] as f64,
        );
        let min_side = cube.min_element();
        // Every particle whose contact point lies in a cube is within `inner` of its centre.
        let inner = 0.5 * cube.length() + world.reach * (1.0 + 1e-9);
        let outer = inner + 0.05 * min_side;
        let periodic = world.space.periodic();
        let total: usize = dims.iter().product();
        if total > 1 {
            // Candidates are the 27 cubes around a particle's own, so no sphere may reach
            // a cube two steps away; on periodic axes that also keeps images apart.
            if outer >= 1.5 * min_side {
                return Err(format!(
                    "subvolumes of side {min_side} are too small for the interaction distance {}: \
                     sides must be at least about 1.7 times it",
                    world.reach
                ));
            }
            for a in 0..3 {
                if periodic[a] && dims[a] < 3 {
                    return Err(format!(
                        "a periodic axis needs 1 subvolume or at least 3 (axis {a} has {})",
                        dims[a]
                    ));
                }
            }
        }
        Ok(Lattice {
            dims,
            lo: world.space.lo(),
            cube,
            inner,
            outer,
            periodic,
        })
    }

    pub fn count(&self) -> usize {
        self.dims.iter().product()
    }

    pub fn coords(&self, k: usize) -> [i32; 3] {
        let x = k % self.dims[0];
        let y = (k / self.dims[0]) % self.dims[1];
        let z = k / (self.dims[0] * self.dims[1]);
        [x as i32, y as i32, z as i32]
    }

    /// Owned cube `[lo, hi)` of subvolume `k`; open-ended at walled faces of the space so
    /// that every contact point has exactly one owner.
    pub fn owned(&self, k: usize) -> (DVec3, DVec3) {
        let c = self.coords(k);
        let mut lo = DVec3::ZERO;
        let mut hi = DVec3::ZERO;
        for a in 0..3 {
            lo[a] = self.lo[a] + c[a] as f64 * self.cube[a];
            hi[a] = lo[a] + self.cube[a];
            if !self.periodic[a] {
                if c[a] == 0 {
                    lo[a] = f64::NEG_INFINITY;
                }
                if c[a] as usize == self.dims[a] - 1 {
                    hi[a] = f64::INFINITY;
                }
            }
        }
        (lo, hi)
    }

    pub fn center(&self, k: usize) -> DVec3 {
        let c = self.coords(k);
        self.lo + (DVec3::new(c[0] as f64, c[1] as f64, c[2] as f64) + 0.5) * self.cube
    }

    fn grid(&self) -> CellGrid {
        let extent = self.cube
            * DVec3::new(
                self.dims[0] as f64,
                self.dims[1] as f64,
                self.dims[2] as f64,
            );
        CellGrid::lattice(extent, self.dims, self.periodic)
    }
}

/// A particle's next membership event.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Crossing {
    Join(u32),
    Leave(u32),
    /// Leaves its lattice cube along `axis` in direction `dir`.
    Cube(usize, i32),
}

#[derive(Clone, Debug)]
struct Track {
    response: Response,
    tethers: Vec<Tether>,
    members: Vec<u32>,
    cube: [i32; 3],
    local0: DVec3,
    gen: u32,
    next: Option<Crossing>,
}

#[derive(Clone)]
pub struct Tracker {
    world: Arc<World>,
    lattice: Lattice,
    grid: CellGrid,
    /// Per particle, with more than one subvolume.
    tracks: Vec<Track>,
    /// Per particle, with one subvolume: whether it is in the system.
    present: Vec<bool>,
    fel: BinaryHeap<Reverse<(Time, u32, u32)>>,
    out: Outgoing<Msg>,
    scratch: Vec<u32>,
    /// Membership changes so far (detector work, not physics).
    pub crossings: u64,
}

impl Tracker {
    /// A tracker over a `lattice` of several cubes for the particles `initial`
    /// (trajectories and tethers); one subvolume has [`Tracker::whole`].
    pub fn new(
        world: Arc<World>,
        lattice: Lattice,
        initial: Vec<(Response, Vec<Tether>)>,
    ) -> Tracker {
        let mut t = Tracker::empty(world, lattice);
        assert!(!t.single(), "a lattice of one subvolume has Tracker::whole");
        t.tracks.reserve_exact(initial.len());
        for (response, tethers) in initial {
            t.tracks.push(Track {
                response,
                tethers,
                members: Vec::new(),
                cube: [0; 3],
                local0: DVec3::ZERO,
                gen: 0,
                next: None,
            });
        }
        for id in 0..t.tracks.len() as u32 {
            if t.tracks[id as usize].response.present {
                t.refile(id);
                let start = t.world.start;
                let members = t.within(id, start, t.lattice.inner);
                t.tracks[id as usize].members = members;
                t.schedule(id, start);
            }
        }
        t
    }

    /// The tracker of a detector of one subvolume, which builds that subvolume's members
    /// itself: it needs only who is `present`.
    pub fn whole(world: Arc<World>, lattice: Lattice, present: Vec<bool>) -> Tracker {
        assert_eq!(lattice.count(), 1, "a lattice of one subvolume");
        Tracker {
            present,
            ..Tracker::empty(world, lattice)
        }
    }

    fn empty(world: Arc<World>, lattice: Lattice) -> Tracker {
        let grid = lattice.grid();
        Tracker {
            world,
            lattice,
            grid,
            tracks: Vec::new(),
            present: Vec::new(),
            fel: BinaryHeap::new(),
            out: Outgoing::default(),
            scratch: Vec::new(),
            crossings: 0,
        }
    }

    /// Initial members of every subvolume, for building them.
    pub fn initial_members(&self) -> Vec<Vec<(Response, Vec<Tether>)>> {
        let mut m = vec![Vec::new(); self.lattice.count()];
        for tr in &self.tracks {
            for &k in &tr.members {
                m[k as usize].push((tr.response, tr.tethers.clone()));
            }
        }
        m
    }

    fn single(&self) -> bool {
        self.lattice.count() == 1
    }

    /// Puts particle `id` into the lattice cube its trajectory starts in.
    fn refile(&mut self, id: u32) {
        let tr = &mut self.tracks[id as usize];
        let p = self.world.wrap(tr.response.traj.x0).0 - self.lattice.lo;
        tr.local0 = p;
        tr.cube = self.grid.coords(p);
    }

    /// Subvolumes whose sphere of `radius` holds particle `id` at `t`, in index order.
    fn within(&self, id: u32, t: Time, radius: f64) -> Vec<u32> {
        if self.single() {
            return vec![0];
        }
        let tr = &self.tracks[id as usize];
        let x = tr.response.traj.at(t);
        let mut cells = [0usize; 27];
        let n = self.grid.neighbours(tr.cube, &mut cells);
        let mut v: Vec<u32> = cells[..n]
            .iter()
            .filter(|&&k| self.world.separation(self.lattice.center(k), x).length() <= radius)
            .map(|&k| k as u32)
            .collect();
        v.sort_unstable();
        v
    }

    /// Files particle `id`'s next membership event: leaving a member's outer sphere,
    /// entering a candidate's inner sphere, or leaving its lattice cube. The event says
    /// what it is, so that executing it always makes progress (no re-test of a distance
    /// that rounding leaves on the sphere).
    fn schedule(&mut self, id: u32, now: Time) {
        if self.single() {
            return;
        }
        let tr = &self.tracks[id as usize];
        let traj = tr.response.traj;
        // Spheres are tested from the position now: an entry "in the past" (the blocking
        // law's overlap rule) would otherwise fire again and again.
        let x = traj.at(now);
        let mut best: Option<(f64, Crossing)> = None;
        let mut consider = |dt: Option<f64>, c: Crossing| {
            if let Some(dt) = dt {
                if best.map_or(true, |b| dt < b.0) {
                    best = Some((dt, c));
                }
            }
        };
        let mut cells = [0usize; 27];
        let n = self.grid.neighbours(tr.cube, &mut cells);
        for &k in &cells[..n] {
            if tr.members.binary_search(&(k as u32)).is_err() {
                let rel = self.world.separation(self.lattice.center(k), x);
                consider(
                    physics::predict_sphere_outside(rel, traj.v, self.lattice.inner),
                    Crossing::Join(k as u32),
                );
            }
        }
        for &k in &tr.members {
            let rel = self.world.separation(self.lattice.center(k as usize), x);
            consider(
                physics::predict_sphere_inside(rel, traj.v, self.lattice.outer),
                Crossing::Leave(k),
            );
        }
        if let Some((dt, axis, dir)) = self.grid.exit(tr.cube, tr.local0, traj.v) {
            // Measured from the trajectory's start; expressed from now like the others.
            consider(
                Some((dt - now.since(traj.t0)).max(0.0)),
                Crossing::Cube(axis, dir),
            );
        }
        let tr = &mut self.tracks[id as usize];
        tr.gen = tr.gen.wrapping_add(1);
        tr.next = best.map(|b| b.1);
        if let Some((dt, _)) = best {
            self.fel.push(Reverse((now.plus(dt), id, tr.gen)));
        }
    }

    fn join(&mut self, id: u32, k: u32) {
        let tr = &mut self.tracks[id as usize];
        if let Err(pos) = tr.members.binary_search(&k) {
            tr.members.insert(pos, k);
            let msg = Msg::Join {
                response: tr.response,
                tethers: tr.tethers.clone(),
            };
            self.out.push(k as PortId, msg);
            self.crossings += 1;
        }
    }

    fn leave(&mut self, id: u32, k: u32) {
        let tr = &mut self.tracks[id as usize];
        if let Ok(pos) = tr.members.binary_search(&k) {
            tr.members.remove(pos);
            self.out.push(k as PortId, Msg::Leave { id });
            self.crossings += 1;
        }
    }

    /// Executes particle `id`'s filed membership event.
    fn cross(&mut self, id: u32, t: Time) {
        match self.tracks[id as usize].next {
            Some(Crossing::Join(k)) => self.join(id, k),
            Some(Crossing::Leave(k)) => self.leave(id, k),
            Some(Crossing::Cube(axis, dir)) => {
                self.tracks[id as usize].cube[axis] += dir;
                // A new cube brings new candidates; any inner sphere it is already in
                // is joined now.
                for k in self.within(id, t, self.lattice.inner) {
                    self.join(id, k);
                }
            }
            None => {}
        }
        self.schedule(id, t);
    }

    /// Brings particle `id`'s memberships up to date at `t` after a new trajectory:
    /// members stay while inside their outer sphere, inner spheres are joined.
    fn update_membership(&mut self, id: u32, t: Time) {
        let keep = self.within(id, t, self.lattice.outer);
        let enter = self.within(id, t, self.lattice.inner);
        let old = self.tracks[id as usize].members.clone();
        for &k in &old {
            if keep.binary_search(&k).is_err() {
                self.leave(id, k);
            }
        }
        for &k in &enter {
            self.join(id, k);
        }
    }

    /// [`Self::route`] with one subvolume: everything present is its member.
    fn route_single(&mut self, msg: &Msg) {
        match msg {
            Msg::Response(r) => {
                let was_present = std::mem::replace(&mut self.present[r.id as usize], r.present);
                if r.present && !was_present {
                    // Put back (recycling): it joins afresh, with no tethers.
                    let msg = Msg::Join {
                        response: *r,
                        tethers: Vec::new(),
                    };
                    self.out.push(0, msg);
                    self.crossings += 1;
                } else if was_present {
                    self.out.push(0, msg.clone());
                }
            }
            Msg::Tether(tc) => {
                let b = match tc.tether.other {
                    TetherEnd::Particle(b) => Some(b),
                    TetherEnd::Anchor(_) => None,
                };
                if self.present[tc.a as usize] || b.is_some_and(|b| self.present[b as usize]) {
                    self.out.push(0, msg.clone());
                }
            }
            Msg::Tethers { id, .. } if self.present[*id as usize] => {
                self.out.push(0, msg.clone());
            }
            _ => {}
        }
    }

    fn route(&mut self, msg: &Msg, t: Time) {
        if self.single() {
            return self.route_single(msg);
        }
        match msg {
            Msg::Response(r) => {
                let id = r.id;
                let was_present = self.tracks[id as usize].response.present;
                self.tracks[id as usize].response = *r;
                if r.present && !was_present {
                    // Put back (recycling): it joins afresh, with no tethers.
                    self.tracks[id as usize].tethers.clear();
                    self.tracks[id as usize].members.clear();
                    self.refile(id);
                    if self.single() {
                        self.join(id, 0);
                    } else {
                        self.update_membership(id, t);
                        self.schedule(id, t);
                    }
                    return;
                }
                for &k in &self.tracks[id as usize].members {
                    self.out.push(k as PortId, msg.clone());
                }
                if !r.present {
                    self.tracks[id as usize].members.clear();
                    self.tracks[id as usize].gen = self.tracks[id as usize].gen.wrapping_add(1);
                } else if !self.single() {
                    self.refile(id);
                    self.update_membership(id, t);
                    self.schedule(id, t);
                }
            }
            Msg::Tether(tc) => {
                let b = match tc.tether.other {
                    TetherEnd::Particle(b) => b,
                    TetherEnd::Anchor(_) => NONE,
                };
                self.apply_tether(tc.a, tc.tether, tc.attached, b);
                let mut to = std::mem::take(&mut self.scratch);
                to.clear();
                to.extend_from_slice(&self.tracks[tc.a as usize].members);
                if b != NONE {
                    to.extend_from_slice(&self.tracks[b as usize].members);
                }
                to.sort_unstable();
                to.dedup();
                for &k in &to {
                    self.out.push(k as PortId, msg.clone());
                }
                self.scratch = to;
            }
            Msg::Tethers { id, tethers } => {
                self.tracks[*id as usize].tethers = tethers.clone();
                for &k in &self.tracks[*id as usize].members {
                    self.out.push(k as PortId, msg.clone());
                }
            }
            _ => {}
        }
    }

    fn apply_tether(&mut self, a: u32, tether: Tether, attached: bool, b: u32) {
        let mut edit = |id: u32, other: TetherEnd| {
            let list = &mut self.tracks[id as usize].tethers;
            if attached {
                list.push(Tether {
                    other,
                    length: tether.length,
                });
            } else if let Some(p) = list.iter().position(|x| x.other == other) {
                list.remove(p);
            }
        };
        edit(a, tether.other);
        if b != NONE {
            edit(b, TetherEnd::Particle(a));
        }
    }
}

impl Atomic<Msg> for Tracker {
    fn input_ports(&self) -> Vec<String> {
        vec!["response".into()]
    }

    fn fork(&self) -> Option<Box<dyn Atomic<Msg>>> {
        Some(Box::new(self.clone()))
    }

    fn output_ports(&self) -> Vec<String> {
        (0..self.lattice.count())
            .map(|k| format!("sub{k}"))
            .collect()
    }

    fn time_advance(&self) -> f64 {
        f64::INFINITY
    }

    fn next_event_time(&self, last: Time) -> Time {
        self.out
            .next_time(last, self.fel.peek().map_or(Time::INFINITY, |r| r.0 .0))
    }

    fn output(&self, _t: Time, out: &mut Outbox<Msg>) {
        self.out.emit(out);
    }

    fn internal(&mut self, t: Time) {
        if self.out.sent() {
            return;
        }
        let mut due = std::mem::take(&mut self.scratch);
        due.clear();
        while let Some(&Reverse((at, id, gen))) = self.fel.peek() {
            if at > t {
                break;
            }
            self.fel.pop();
            if self.tracks[id as usize].gen == gen && self.tracks[id as usize].response.present {
                due.push(id);
            }
        }
        due.sort_unstable();
        for &id in &due {
            self.cross(id, t);
        }
        self.scratch = due;
    }

    fn external(&mut self, t: Time, _e: f64, bag: &Bag<Msg>) {
        for (_, m) in bag {
            self.route(m, t);
        }
    }
}
