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
