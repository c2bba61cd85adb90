//! Errors of model building and simulation.

use std::fmt;

use super::time::Time;

/// What went wrong while wiring or running a DEVS model.
#[derive(Debug, Clone, PartialEq)]
pub enum DevsError {
    /// A coupling names a model that the coupled model does not contain.
    UnknownModel { coupled: String, model: String },
    /// A coupling names a port the model does not declare.
    UnknownPort {
        model: String,
        port: String,
        direction: &'static str,
    },
    /// Two children of one coupled model share a name.
    DuplicateModel { coupled: String, model: String },
    /// An internal coupling from a model to itself, which DEVS forbids.
    SelfCoupling {
        coupled: String,
        model: String,
        from_port: String,
        to_port: String,
    },
    /// More transitions at one instant than the bound allows: a zero-time loop.
    Livelock {
        time: Time,
        transitions: u64,
        models: Vec<String>,
        /// What the layer above the kernel found at that instant (the TPS run: which
        /// physics events repeated, and why), if it could tell.
        cause: Option<String>,
    },
    /// A model found that simulated time will no longer advance usefully: it creeps by
    /// rounding-sized steps, which the bound on transitions at one instant does not see.
    Stalled {
        time: Time,
        model: String,
        reason: String,
    },
    /// Injected input at a time earlier than the simulation's current time.
    InputInPast { time: Time, now: Time },
    /// A simulator cannot be forked because one of its models cannot be copied.
    NotForkable { model: String },
}

impl fmt::Display for DevsError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            DevsError::UnknownModel { coupled, model } => {
                write!(
                    f,
                    "coupled model '{coupled}' has no submodel named '{model}'"
                )
            }
            DevsError::UnknownPort {
                model,
                port,
                direction,
            } => write!(f, "model '{model}' has no {direction} port named '{port}'"),
            DevsError::DuplicateModel { coupled, model } => write!(
                f,
                "coupled model '{coupled}' has two submodels named '{model}'"
            ),
            DevsError::SelfCoupling {
                coupled,
                model,
                from_port,
                to_port,
            } => write!(
                f,
                "coupled model '{coupled}' couples '{model}.{from_port}' to its own input \
                 '{model}.{to_port}'; DEVS forbids a model coupled directly to itself"
            ),
            DevsError::Livelock {
                time,
                transitions,
                models,
                cause,
            } => {
                write!(
                    f,
                    "zero-time livelock: {transitions} transitions at t = {time} without time \
                     advancing; models involved: {}",
                    models.join(", ")
                )?;
                match cause {
                    Some(c) => write!(f, "; {c}"),
                    None => Ok(()),
                }
            }
            DevsError::Stalled {
                time,
                model,
                reason,
            } => write!(f, "run stalled at t = {time} ({model}): {reason}"),
            DevsError::InputInPast { time, now } => {
                write!(
                    f,
                    "input injected at t = {time}, before the current time {now}"
                )
            }
            DevsError::NotForkable { model } => write!(
                f,
                "model '{model}' cannot be forked (its `Atomic::fork` returns None)"
            ),
        }
    }
}

impl std::error::Error for DevsError {}
