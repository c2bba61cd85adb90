//! The physics trace and the run statistics of a TPS (or PNT) simulation.
//!
//! Physics trace encoding: one record per physics message that crosses the responder, in
//! canonical order (time, kind, ids); records of one instant with equal (kind, ids) keep
//! their causal order. Each record is 16 bytes of time ([`Time::to_le_bytes`]), then the
//! 57 bytes of [`PhysicsRecord`]'s digest (kind u8, ids 2×u32 with u32::MAX for none,
//! post-event velocities of those ids 6×f64 bits, zero for none), all little-endian. The
//! trace hash is FNV-1a-64 over that byte stream. It does not depend on the decomposition
//! or the thread count, so it is what `trace_hash` means in stats.

use std::io::Write;

use super::msg::{EventKind, Msg, PhysicsRecord};
use super::world::World;
use crate::devs::{DevsError, Fnv64, Observer, PortId, Time, TraceDigest};

/// Physics counts and diagnostics of a statistics window, reduced from the records in the
/// trace's canonical order, so that every engine that commits the same trace gets the same
/// bits.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct PhysicsTally {
    pub collisions: u64,
    pub tether_collisions: u64,
    pub wall_collisions: u64,
    pub impulses: u64,
    pub attachments: u64,
    pub detachments: u64,
    pub escapes: u64,
    /// Σ r_ij · Δp_i over the momentum exchanged between particles (blocking collisions,
    /// loads and restitutions), for the collision virial.
    pub virial: f64,
    pub max_overlap: f64,
    pub max_tether_excess: f64,
}

impl PhysicsTally {
    fn add(&mut self, r: &PhysicsRecord) {
        match r.kind {
            EventKind::Collision => {
                self.collisions += 1;
                self.virial += r.virial;
                self.max_overlap = self.max_overlap.max(r.strain);
            }
            EventKind::TetherCollision => {
                self.tether_collisions += 1;
                self.max_tether_excess = self.max_tether_excess.max(r.strain);
            }
            EventKind::WallCollision => self.wall_collisions += 1,
            EventKind::Impulse => self.impulses += 1,
            EventKind::Loading | EventKind::Restitution => self.virial += r.virial,
            EventKind::Attachment => self.attachments += 1,
            EventKind::Detachment => self.detachments += 1,
            EventKind::Escape => self.escapes += 1,
            _ => {}
        }
    }
}

/// Collects the physics trace (hash, optionally bytes) and counts physics events. It
/// serializes whole (hash state, the current instant's pending records, counters, kept
/// bytes), so a checkpointed run continues its trace bit for bit.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct PhysicsTrace {
    responder: u32,
    instant: Time,
    /// Records of the current instant, with their arrival numbers.
    pending: Vec<(PhysicsRecord, u64)>,
    arrived: u64,
    /// Records that arrived before this number belong to an earlier statistics window.
    window_from: u64,
    tally: PhysicsTally,
    hash: Fnv64,
    records: u64,
    physics_events: u64,
    at_instant: u64,
    max_at_instant: u64,
    bytes: Option<Vec<u8>>,
}

impl PhysicsTrace {
    /// Observes the responder at flattened index `responder`.
    pub fn new(responder: usize, keep_bytes: bool) -> PhysicsTrace {
        PhysicsTrace {
            responder: responder as u32,
            instant: Time::ZERO,
            pending: Vec::new(),
            arrived: 0,
            window_from: 0,
            tally: PhysicsTally::default(),
            hash: Fnv64::new(),
            records: 0,
            physics_events: 0,
            at_instant: 0,
            max_at_instant: 0,
            bytes: keep_bytes.then(Vec::new),
        }
    }

    /// Observes the responder at flattened index `responder` from now on (a trace restored
    /// into models built afresh).
    pub fn rebind(&mut self, responder: usize) {
        self.responder = responder as u32;
    }

    /// Whether the trace bytes are kept (for a trace file).
    pub fn keeps_bytes(&self) -> bool {
        self.bytes.is_some()
    }

    fn flush(&mut self) {
        // Stable: equal keys keep their causal order.
        self.pending.sort_by_key(|(r, _)| (r.kind, r.ids));
        for (r, seq) in self.pending.drain(..) {
            if seq >= self.window_from {
                self.tally.add(&r);
            }
            self.hash.write_time(self.instant);
            r.digest(&mut self.hash);
            if let Some(b) = &mut self.bytes {
                b.extend_from_slice(&self.instant.to_le_bytes());
                b.push(r.kind as u8);
                b.extend_from_slice(&r.ids[0].to_le_bytes());
                b.extend_from_slice(&r.ids[1].to_le_bytes());
                for v in r.v {
                    for c in [v.x, v.y, v.z] {
                        b.extend_from_slice(&c.to_bits().to_le_bytes());
                    }
                }
            }
            self.records += 1;
        }
    }

    /// Starts a statistics window: the tally counts only records from now on.
    pub fn begin_window(&mut self) {
        self.window_from = self.arrived;
        self.tally = PhysicsTally::default();
    }

    /// The window's tally so far (flushing the current instant).
    pub fn tally(&mut self) -> PhysicsTally {
        self.flush();
        self.tally
    }

    /// Commits one record at `t` (times never decrease): what observing the responder's
    /// output does, for engines that assemble the trace themselves.
    pub fn commit(&mut self, t: Time, r: PhysicsRecord) {
        if t != self.instant {
            self.flush();
            self.instant = t;
            self.at_instant = 0;
        }
        if r.kind.is_physics() {
            self.physics_events += 1;
            self.at_instant += 1;
            self.max_at_instant = self.max_at_instant.max(self.at_instant);
        }
        self.pending.push((r, self.arrived));
        self.arrived += 1;
    }

    /// The trace hash so far (flushing the current instant).
    pub fn hash(&mut self) -> u64 {
        self.flush();
        self.hash.finish()
    }

    pub fn records(&mut self) -> u64 {
        self.flush();
        self.records
    }

    /// Physics events as DESIGN counts them: collisions of every kind and random impulses.
    pub fn physics_events(&self) -> u64 {
        self.physics_events
    }

    /// The most physics events committed at one instant.
    pub fn max_events_at_one_instant(&self) -> u64 {
        self.max_at_instant
    }

    /// The records of the instant being committed, which a livelock leaves unflushed.
    pub fn pending_at(&self, t: Time) -> impl Iterator<Item = &PhysicsRecord> {
        let now = self.instant == t;
        self.pending.iter().filter(move |_| now).map(|(r, _)| r)
    }

    /// Writes the trace bytes kept so far.
    pub fn write_bytes(&mut self, w: &mut dyn Write) -> std::io::Result<()> {
        self.flush();
        if let Some(b) = &self.bytes {
            w.write_all(b)?;
        }
        Ok(())
    }
}

impl Observer<Msg> for PhysicsTrace {
    fn on_output(&mut self, t: Time, model: u32, _port: PortId, msg: &Msg) {
        if model != self.responder {
            return;
        }
        if let Msg::Physics(r) = msg {
            self.commit(t, *r);
        }
    }
}

/// Says in physics terms why a TPS run stood still: to a kernel [`DevsError::Livelock`] it
/// adds the commonest physics event among `records` (those of the instant it stood at) and,
/// for collisions with restitution below 1 and no TC model, the likely cause and its
/// remedy. Any other error, or a livelock without physics records, passes unchanged.
pub fn explain_livelock<'a>(
    err: DevsError,
    records: impl IntoIterator<Item = &'a PhysicsRecord>,
    world: &World,
) -> DevsError {
    let DevsError::Livelock {
        time,
        transitions,
        models,
        cause: None,
    } = err
    else {
        return err;
    };
    let mut counts = std::collections::HashMap::<(EventKind, [u32; 2]), u64>::new();
    let mut total = 0u64;
    for r in records {
        if r.kind.is_physics() {
            *counts.entry((r.kind, r.ids)).or_default() += 1;
            total += 1;
        }
    }
    // Ties go to the smallest key, so the message does not depend on hashing order.
    let top = counts
        .into_iter()
        .max_by(|a, b| a.1.cmp(&b.1).then(b.0.cmp(&a.0)));
    let cause = top.map(|((kind, ids), n)| {
        let what = match kind {
            EventKind::Collision => "blocking collisions",
            EventKind::TetherCollision => "tether collisions",
            EventKind::WallCollision => "wall collisions",
            _ => "random impulses",
        };
        let who = match ids {
            [i, crate::tps::msg::NONE] => format!("particle {i}"),
            [i, j] => format!("particles {i} and {j}"),
        };
        let mut c = format!("{total} physics events at that instant, {n} of them {what} of {who}");
        if kind != EventKind::Impulse && world.restitution < 1.0 && world.tc.is_none() {
            c += &format!(". {}", collapse_remedy(world));
        }
        c
    });
    DevsError::Livelock {
        time,
        transitions,
        models,
        cause,
    }
}

/// Why restitution below 1 without the TC model can stop a run, and what to set.
fn collapse_remedy(world: &World) -> String {
    format!(
        "With restitution {} and no `tc` this is inelastic collapse: each inelastic \
         collision brings the next one closer in time, until time stands still (a pair \
         turning on a taut tether, or a particle on a sphere wall, collapses so). Set `tc` \
         in the scene (the TC model: a collision within t_c of a particle's last one is \
         elastic; docs/tps.md, \"Inelastic collapse\")",
        world.restitution
    )
}

/// The error for an inelastic collapse the responder saw
/// ([`Responder::check_collapse`]): at `t`, particle `i` and `j` (`NONE`: its anchor or a
/// sphere wall) kept sliding on their constraint.
///
/// [`Responder::check_collapse`]: super::responder::Responder::check_collapse
pub fn collapse_error((t, i, j): (Time, u32, u32), world: &World) -> DevsError {
    let who = if j == crate::tps::msg::NONE {
        format!("particle {i} and its tether anchor or sphere wall")
    } else {
        format!("particles {i} and {j}")
    };
    DevsError::Stalled {
        time: t,
        model: "responder".into(),
        reason: format!(
            "{who} met their constraint {} times in a row sliding along it (normal speed \
             below {:e} of their relative speed), and each such event advances time by \
             rounding only. {}",
            super::responder::COLLAPSE_RUN,
            crate::tps::physics::SLIDING_SPEED_RATIO,
            collapse_remedy(world)
        ),
    }
}
