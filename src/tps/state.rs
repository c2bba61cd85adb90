//! The dynamic state of a TPS system at an event boundary: every particle (trajectory,
//! event counter, periodic image, tethers), the responder's schedules and groups, and each
//! RI stream's position. Predictions are not part of it: a detector built from a state
//! predicts them again from the trajectories, with the same bits, because a prediction is a
//! function of the trajectories it pairs (DESIGN, "Nothing rewrites a particle's (x0, t0)
//! except its own events"). This is what the sector engine hands between windows and what a
//! checkpoint stores.

use serde::{Deserialize, Serialize};

use super::msg::Msg;
use super::responder::{Particle, Responder, ResponderState};
use super::ri::{RandomImpulseGenerator, RiStream};
use crate::devs::{FlatModel, Simulator, Time};

/// A TPS system's state at boundary `t`: every event before `t` has happened, none at or
/// after it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TpsState {
    pub t: Time,
    pub particles: Vec<Particle>,
    pub responder: ResponderState,
    /// One stream per particle; empty when the system has no random impulses.
    pub ri: Vec<RiStream>,
}

/// The flattened indices of a TPS model's responder and RI model (if it has random
/// impulses): what every engine needs to take a state from its models.
pub(crate) fn locate(flat: &FlatModel<Msg>) -> (Option<usize>, Option<usize>) {
    let find = |suffix: &str| (0..flat.len()).find(|&i| flat.name(i).ends_with(suffix));
    (find(".responder"), find(".RI"))
}

/// Every RI stream of the models, if they have an RI model.
pub(crate) fn ri_streams(sim: &Simulator<Msg>, ri: Option<usize>) -> Option<Vec<RiStream>> {
    ri.and_then(|i| sim.model::<RandomImpulseGenerator>(i))
        .map(|g| g.streams())
}

/// The state of TPS models standing at boundary `t` (every event before it done, none at
/// or after it).
pub(crate) fn export(
    sim: &Simulator<Msg>,
    responder: usize,
    ri: Option<usize>,
    t: Time,
) -> TpsState {
    let (particles, responder) = sim
        .model::<Responder>(responder)
        .expect("the responder index names the responder")
        .export();
    TpsState {
        t,
        particles,
        responder,
        ri: ri_streams(sim, ri).unwrap_or_default(),
    }
}

impl TpsState {
    /// Checks that the state is one a TPS system of `n_species` species can continue from:
    /// every number finite where it must be, every particle, group and species index in
    /// range, every particle–particle tether held by both ends. A checkpoint passes its
    /// checksum before it is decoded, so this only stops a state that was wrong when it was
    /// written (a bug) or edited since: it is refused with the reason instead of a panic
    /// deep inside the models.
    pub fn check(&self, n_species: usize) -> Result<(), String> {
        let n = self.particles.len();
        if !self.t.is_finite() {
            return Err(format!("the state's time {} is not finite", self.t));
        }
        let id = |what: &str, i: u32| {
            if (i as usize) < n {
                Ok(())
            } else {
                Err(format!("{what} names particle {i}, but there are {n}"))
            }
        };
        let finite = |what: &str, i: usize, v: glam::DVec3| {
            if v.is_finite() {
                Ok(())
            } else {
                Err(format!("particle {i}: {what} {v} is not finite"))
            }
        };
        for (i, p) in self.particles.iter().enumerate() {
            if p.species as usize >= n_species {
                return Err(format!(
                    "particle {i} has species {}, but the scene has {n_species}",
                    p.species
                ));
            }
            finite("position", i, p.traj.x0)?;
            finite("velocity", i, p.traj.v)?;
            if !p.traj.t0.is_finite() {
                return Err(format!("particle {i}: trajectory time is not finite"));
            }
            for l in &p.links {
                if !(l.tether.length.is_finite() && l.tether.length > 0.0) {
                    return Err(format!("particle {i}: tether length {}", l.tether.length));
                }
                match l.tether.other {
                    super::msg::TetherEnd::Particle(j) => {
                        id(&format!("a tether of particle {i}"), j)?;
                        let back = self.particles[j as usize].links.iter().any(|m| {
                            m.serial == l.serial
                                && m.tether.other == super::msg::TetherEnd::Particle(i as u32)
                        });
                        if j as usize == i || !back {
                            return Err(format!(
                                "the tether between particles {i} and {j} is not held by both"
                            ));
                        }
                    }
                    super::msg::TetherEnd::Anchor(a) => finite("tether anchor", i, a)?,
                }
            }
        }
        let r = &self.responder;
        for &(_, i, _) in &r.breaks {
            id("a scheduled tether break", i)?;
        }
        let groups = r.groups.len();
        let group = |what: &str, g: u32| {
            if (g as usize) < groups {
                Ok(())
            } else {
                Err(format!("{what} names group {g}, but there are {groups}"))
            }
        };
        for g in &r.groups {
            for &m in &g.members {
                id("a loaded group", m)?;
            }
            for l in &g.loads {
                for &m in [l.a, l.b]
                    .iter()
                    .chain(&l.side_a)
                    .chain(&l.side_b)
                    .chain(l.given.iter().map(|(m, _)| m))
                {
                    id("a load", m)?;
                }
            }
        }
        if !r.group_of.is_empty() && r.group_of.len() != n {
            return Err(format!(
                "the group index has {} entries for {n} particles",
                r.group_of.len()
            ));
        }
        for &g in &r.group_of {
            if g != super::msg::NONE {
                group("a particle's group", g)?;
            }
        }
        for &g in &r.free_groups {
            group("the free group list", g)?;
        }
        for &(_, g, _) in &r.restitutions {
            group("a scheduled restitution", g)?;
        }
        if !self.ri.is_empty() && self.ri.len() != n {
            return Err(format!(
                "the state has {} random-impulse streams for {n} particles",
                self.ri.len()
            ));
        }
        Ok(())
    }
}
