//! The messages of the TPS models (Figure 7): collisions, impulses, responses, tether
//! changes, removals, and the physics records the responder outputs.

use glam::DVec3;

use crate::devs::{Fnv64, Time, TraceDigest};

/// A particle's straight-line motion: position `x0` at time `t0`, velocity `v`.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Trajectory {
    pub x0: DVec3,
    pub v: DVec3,
    pub t0: Time,
}

impl Trajectory {
    /// Position at `t`: x0 + v (t − t0).
    #[inline]
    pub fn at(&self, t: Time) -> DVec3 {
        self.x0 + self.v * t.since(self.t0)
    }
}

/// "No particle" in id fields.
pub const NONE: u32 = u32::MAX;

/// What kind of physics event a record or a scheduled collision is. The order of the
/// variants is the canonical order of the physics trace at one instant.
#[derive(
    Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, serde::Serialize, serde::Deserialize,
)]
#[repr(u8)]
pub enum EventKind {
    /// Blocking collision of two particles.
    Collision = 0,
    /// Tethering collision: a tethered pair (or a particle and its anchor) at d_t.
    TetherCollision = 1,
    /// A particle against a wall.
    WallCollision = 2,
    Impulse = 3,
    Attachment = 4,
    Detachment = 5,
    Loading = 6,
    Restitution = 7,
    Escape = 8,
    Fusion = 9,
    /// A removed particle put back (vesicle recycling).
    Insertion = 10,
}

impl EventKind {
    /// Physics events as DESIGN counts them (events per second, `--events`): collisions of
    /// every kind and random impulses.
    pub fn is_physics(self) -> bool {
        matches!(
            self,
            EventKind::Collision
                | EventKind::TetherCollision
                | EventKind::WallCollision
                | EventKind::Impulse
        )
    }
}

/// The other end of a tether: a particle, or a fixed point (a docking site on a wall).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub enum TetherEnd {
    Particle(u32),
    Anchor(DVec3),
}

/// A tether of one particle, as the detector needs it for prediction.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Tether {
    pub other: TetherEnd,
    pub length: f64,
}

/// A collision found by a subvolume, with the event counters its prediction used, so that
/// the responder can drop it if either particle has moved on since.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub struct Collision {
    pub kind: EventKind,
    pub i: u32,
    /// The partner particle, or `NONE` for walls and anchors.
    pub j: u32,
    /// Wall index for wall collisions, tether slot for anchor tethers, else 0.
    pub aux: u32,
    pub ci: u32,
    pub cj: u32,
}

/// A new trajectory for one particle, from the responder to the detector.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Response {
    pub id: u32,
    pub traj: Trajectory,
    pub counter: u32,
    /// False once the particle has left the system (escape, fusion).
    pub present: bool,
}

/// A tether made or broken.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TetherChange {
    pub a: u32,
    pub tether: Tether,
    pub attached: bool,
}

/// One physics event as the physics trace records it: kind, particle ids (ascending,
/// `NONE` where absent) and the post-event velocities of those particles. The two
/// diagnostics ride along so that statistics are reduced from the committed records, in
/// the trace's canonical order, whichever engine committed them; they are not hashed.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct PhysicsRecord {
    pub kind: EventKind,
    pub ids: [u32; 2],
    pub v: [DVec3; 2],
    /// r_ij · Δp_i of a blocking collision's impulse (its collision-virial term), else 0.
    pub virial: f64,
    /// Penetration of a blocking collision relative to the blocking distance, or stretch
    /// of a tethering collision beyond d_t relative to d_t; else 0.
    pub strain: f64,
}

/// Signals from the layers above TPS (action potentials and the like).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Signal {
    /// An action potential, numbered from 0.
    ActionPotential(u32),
    /// Set the binding affinity of every particle of a species.
    Affinity { species: u16, on: bool },
    /// Set the binding affinity of one particle.
    ParticleAffinity { id: u32, on: bool },
}

/// Every message of a TPS (and PNT) simulation.
#[derive(Clone, Debug, PartialEq)]
pub enum Msg {
    Collision(Collision),
    /// A random impulse: the particle and its standard-normal draw ξ (RI knows no velocities).
    Impulse {
        id: u32,
        xi: DVec3,
    },
    Response(Response),
    Tether(TetherChange),
    /// A particle joins a subvolume's search (tracker -> subvolume).
    Join {
        response: Response,
        tethers: Vec<Tether>,
    },
    /// A particle leaves a subvolume's search (tracker -> subvolume).
    Leave {
        id: u32,
    },
    /// Remove a particle from the system (fusion, escape).
    Remove {
        id: u32,
        kind: EventKind,
    },
    /// Put a removed particle back at a free spot inside the sphere (`center`, `radius`).
    Insert {
        id: u32,
        center: DVec3,
        radius: f64,
    },
    Physics(PhysicsRecord),
    Signal(Signal),
    /// Set a halo copy to its owner's state, or take the owner's particle in (sector
    /// engine, at a window boundary). Boxed: it is rare and the largest message, and every
    /// message is moved through the kernel's bags at the size of the largest.
    Sync(Box<SyncState>),
    /// A particle's tethers, as a whole (responder -> detector, after a `Sync`).
    Tethers {
        id: u32,
        tethers: Vec<Tether>,
    },
}

/// A particle's trajectory, event count, periodic image, tethers and affinity, as its
/// owner has them; for a particle the models take in, its random-impulse stream too. With
/// `present` false, the models let go of a copy they no longer need.
#[derive(Clone, Debug, PartialEq)]
pub struct SyncState {
    pub id: u32,
    pub present: bool,
    pub traj: Trajectory,
    pub counter: u32,
    pub image: [i32; 3],
    pub links: super::responder::Links,
    pub affinity: bool,
    pub ri: Option<super::ri::RiStream>,
}

impl TraceDigest for Msg {
    fn digest(&self, h: &mut Fnv64) {
        match self {
            Msg::Collision(c) => {
                h.write_u8(0);
                h.write_u8(c.kind as u8);
                h.write_u32(c.i);
                h.write_u32(c.j);
                h.write_u32(c.aux);
            }
            Msg::Impulse { id, xi } => {
                h.write_u8(1);
                h.write_u32(*id);
                write_vec(h, *xi);
            }
            Msg::Response(r) | Msg::Join { response: r, .. } => {
                h.write_u8(2);
                h.write_u32(r.id);
                write_vec(h, r.traj.x0);
                write_vec(h, r.traj.v);
                h.write_time(r.traj.t0);
            }
            Msg::Tether(t) => {
                h.write_u8(3);
                h.write_u32(t.a);
                h.write_u8(t.attached as u8);
            }
            Msg::Leave { id } => {
                h.write_u8(4);
                h.write_u32(*id);
            }
            Msg::Remove { id, kind } => {
                h.write_u8(5);
                h.write_u32(*id);
                h.write_u8(*kind as u8);
            }
            Msg::Insert { id, center, radius } => {
                h.write_u8(8);
                h.write_u32(*id);
                write_vec(h, *center);
                h.write_f64(*radius);
            }
            Msg::Physics(p) => {
                h.write_u8(6);
                p.digest(h);
            }
            Msg::Sync(s) => {
                h.write_u8(9);
                h.write_u32(s.id);
                h.write_u8(s.present as u8);
                write_vec(h, s.traj.x0);
                write_vec(h, s.traj.v);
                h.write_time(s.traj.t0);
            }
            Msg::Tethers { id, tethers } => {
                h.write_u8(10);
                h.write_u32(*id);
                h.write_u32(tethers.len() as u32);
            }
            Msg::Signal(s) => {
                h.write_u8(7);
                match s {
                    Signal::ActionPotential(k) => h.write_u32(*k),
                    Signal::Affinity { species, on } => {
                        h.write_u16(*species);
                        h.write_u8(*on as u8)
                    }
                    Signal::ParticleAffinity { id, on } => {
                        h.write_u32(*id);
                        h.write_u8(*on as u8)
                    }
                }
            }
        }
    }
}

fn write_vec(h: &mut Fnv64, v: DVec3) {
    h.write_f64(v.x);
    h.write_f64(v.y);
    h.write_f64(v.z);
}

impl TraceDigest for PhysicsRecord {
    /// The record's bytes in the physics trace (after the time): kind u8, ids 2×u32,
    /// velocities 6×f64 bits, little-endian.
    fn digest(&self, h: &mut Fnv64) {
        h.write_u8(self.kind as u8);
        h.write_u32(self.ids[0]);
        h.write_u32(self.ids[1]);
        write_vec(h, self.v[0]);
        write_vec(h, self.v[1]);
    }
}
