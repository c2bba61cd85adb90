//! The Parallel DEVS formalism: time, atomic and coupled models, couplings and their
//! flattening, the sequential simulator, the simultaneous-event parallel engine, and traces.
//! Knows nothing of particles.

pub mod coupled;
pub mod error;
pub mod model;
pub mod parallel;
mod piece;
pub mod schedule;
pub mod simulator;
pub mod time;
pub mod trace;

pub use coupled::{Coupled, Dest, FlatModel};
pub use error::DevsError;
pub use model::{AsAny, Atomic, Bag, Outbox, Outgoing, PortId, TransitionKind};
pub use parallel::PhaseProfile;
pub use simulator::{Engine, KernelStats, Message, NoObserver, Observer, Simulator};
pub use time::{Time, TimeError};
pub use trace::{hex16, Fnv64, KernelRecord, KernelTrace, TraceDigest};
