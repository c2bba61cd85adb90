//! Cell-DEVS over the DEVS kernel (Wainer & Giambiasi): cell spaces of cells whose local
//! rules read a neighbourhood and output new states after a transport or inertial delay.
//!
//! One file per concept: [`neighbourhood`] (von Neumann, Moore, offsets), [`delay`]
//! (transport, inertial), [`rule`] (the local-rule trait and keyed randomness), [`table`]
//! (rules written as `{result, delay, condition}` rows in a scene file), [`cell`] (a block
//! of cells as one atomic model), [`space`] (the cell space as a coupled model of blocks),
//! [`observe`] (reading a running space). [`pnt`] is the presynaptic nerve terminal of the
//! paper's Figures 2 and 3 on it, and [`scene`] its scene files, runs and outputs.
//! Uses only `devs/` (and `output/` for files).

pub mod cell;
pub mod delay;
pub mod neighbourhood;
pub mod observe;
pub mod pnt;
pub mod rule;
pub mod scene;
pub mod space;
pub mod study;
pub mod table;

pub use cell::{CellMsg, Cells};
pub use delay::DelayKind;
pub use neighbourhood::Neighbourhood;
pub use rule::{CellState, LocalRule, Neighbours, RuleCtx};
pub use space::{Border, CellSpace};
