//! The dynamic state of a TPS system at an event boundary: every particle (trajectory,
//! event counter, periodic image, tethers), the responder's schedules and groups, and each
//! RI stream's position. Predictions are not part of it: a detector built from a state
//! predicts them again from the trajectories, with the same bits, because a prediction is a
//! function of the trajectories it pairs (DESIGN, "Nothing rewrites a particle's (x0, t0)
//! except its own events"). This is what the sector engine hands between windows and what a
//! checkpoint stores.

use serde::{Deserialize, Serialize};

use super::responder::{Particle, ResponderState};
use super::ri::RiStream;
use crate::devs::Time;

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
