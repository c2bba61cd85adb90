//! The Tethered Particle System as DEVS models: RI, the detector (tracker and subvolumes),
//! the responder; the physics laws they share; the world description; traces and stats.

pub mod build;
pub mod grid;
pub mod images;
pub mod kinetics;
pub mod lists;
pub mod msg;
pub mod observe;
pub mod physics;
pub mod queue;
pub mod responder;
pub mod resume;
pub mod ri;
pub mod rng;
pub mod run;
pub mod sector;
pub mod state;
pub mod subvolume;
pub mod theory;
pub mod tracker;
pub mod world;
