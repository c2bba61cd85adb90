//! tps-devs: a Parallel DEVS engine, the Tethered Particle System built on it, and models of
//! the presynaptic nerve terminal built on that. The layers depend only downwards:
//! `devs` (the formalism) <- `tps` (particles) <- `pnt` (the nerve terminal); `scene` turns
//! files into models and `output` turns results into files.
#![forbid(unsafe_code)]

pub mod accuracy;
pub mod app;
pub mod celldevs;
pub mod checkpoint;
pub mod devs;
pub mod devstone;
pub mod interrupt;
pub mod output;
pub mod pnt;
pub mod scene;
pub mod tps;
