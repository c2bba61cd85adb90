//! A cell space: a 2D grid of Cell-DEVS cells as a coupled model.
//!
//! The space is cut into rectangular blocks of cells ([`super::cell::Cells`]); each block is
//! an atomic model, coupled to every block whose cells its cells read. With 1 x 1 blocks it
//! is literally Wainer and Giambiasi's coupled model of cells, one atomic model per cell;
//! larger blocks are the same coupled model with each block of cells replaced by its
//! resultant, which gives the same states at the same instants (a test checks it) at a
//! fraction of the kernel's per-model cost, and gives the simultaneous-event engine work
//! items large enough to pay for its threads. `docs/celldevs.md` says why.

use std::fmt;
use std::sync::Arc;

use super::cell::{BlockPlace, CellMsg, Cells};
use super::delay::DelayKind;
use super::rule::{CellState, LocalRule};
use crate::devs::{Coupled, Time};

/// Inputs a space may declare (each block has one port per input).
pub const MAX_INPUTS: usize = 4;

/// Bytes of memory per cell, as built: padded states, interior map, evaluation counters,
/// activation marks, the delay queue's entries and future states, with headroom.
pub const BYTES_PER_CELL: u64 = 40;

/// What is beyond the edges of the grid.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Border {
    /// The grid is a torus.
    Wrapped,
    /// Cells beyond the edge hold this state, forever.
    Walled(CellState),
}

/// The shape of a cell space.
#[derive(Debug, Clone)]
pub struct CellSpace {
    pub name: String,
    pub width: i32,
    pub height: i32,
    pub border: Border,
    pub delay: DelayKind,
    /// Block size (cells per block along x and y); the last block of a row or column may
    /// be smaller.
    pub block: (i32, i32),
    /// Names of the space's input ports (at most [`MAX_INPUTS`]); an input reaches every
    /// cell, whose rule sees it in [`super::rule::RuleCtx::input`].
    pub inputs: Vec<String>,
    pub seed: u64,
}

/// A cell space that cannot be built: which of its keys (as a scene names them under
/// `celldevs.`), and why.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SpaceError {
    pub key: &'static str,
    pub reason: String,
}

impl fmt::Display for SpaceError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}: {}", self.key, self.reason)
    }
}

impl std::error::Error for SpaceError {}

impl CellSpace {
    /// Blocks along x and y.
    pub fn blocks(&self) -> (i32, i32) {
        (
            (self.width + self.block.0 - 1) / self.block.0.max(1),
            (self.height + self.block.1 - 1) / self.block.1.max(1),
        )
    }

    pub fn cells(&self) -> u64 {
        self.width.max(0) as u64 * self.height.max(0) as u64
    }

    /// Checks the shape against the rule and the memory at hand (`available` bytes, if
    /// known).
    pub fn check(&self, rule: &dyn LocalRule, available: Option<u64>) -> Result<(), SpaceError> {
        self.check_size(available)?;
        self.check_shape(rule)
    }

    /// Checks the grid's sides, its cell count and its memory (`available` bytes, if known).
    pub fn check_size(&self, available: Option<u64>) -> Result<(), SpaceError> {
        let err = |s: String| {
            Err(SpaceError {
                key: "width",
                reason: s,
            })
        };
        if self.width < 1 || self.height < 1 {
            return err(format!(
                "the grid is {} x {}: both sides must be at least 1",
                self.width, self.height
            ));
        }
        let cells = self.cells();
        if cells > u32::MAX as u64 / 2 {
            return err(format!(
                "{} x {} = {cells} cells: at most {} are supported",
                self.width,
                self.height,
                u32::MAX / 2
            ));
        }
        if let Some(avail) = available {
            let need = cells * BYTES_PER_CELL;
            if need > avail {
                return err(format!(
                    "{} x {} cells need about {} MiB, more than the {} MiB of memory available",
                    self.width,
                    self.height,
                    need >> 20,
                    avail >> 20
                ));
            }
        }
        Ok(())
    }

    fn check_shape(&self, rule: &dyn LocalRule) -> Result<(), SpaceError> {
        let err = |key: &'static str, reason: String| Err(SpaceError { key, reason });
        let r = rule.neighbourhood().radius();
        for (b, side, name) in [
            (self.block.0, self.width, "x"),
            (self.block.1, self.height, "y"),
        ] {
            if b < 1 {
                return err(
                    "block",
                    format!("the block size along {name} is {b}: it must be at least 1"),
                );
            }
            if b < r && b < side {
                return err(
                    "block",
                    format!(
                        "the block size along {name} is {b}, below the neighbourhood's radius \
                         {r}: a block's halo would reach beyond its neighbouring blocks"
                    ),
                );
            }
        }
        if self.inputs.len() > MAX_INPUTS {
            return err(
                "inputs",
                format!(
                    "{} inputs: a cell space has at most {MAX_INPUTS}",
                    self.inputs.len()
                ),
            );
        }
        if rule.state_count() == 0 || rule.state_count() > CellState::MAX as usize + 1 {
            return err(
                "rules.states",
                format!("the rule declares {} states", rule.state_count()),
            );
        }
        Ok(())
    }

    /// The flattened index, within the space, of the block holding cell (x, y): blocks are
    /// added row by row.
    pub fn block_of(&self, x: i32, y: i32) -> usize {
        let (nx, _) = self.blocks();
        ((y / self.block.1) * nx + x / self.block.0) as usize
    }

    /// The coupled model: one [`Cells`] block per block of the grid, named `b<x>_<y>`, each
    /// coupled to the blocks it reads; the space's inputs go to every block.
    pub fn build(
        &self,
        rule: Arc<dyn LocalRule>,
        initial: &[CellState],
        start: Time,
    ) -> Result<Coupled<CellMsg>, SpaceError> {
        self.check(rule.as_ref(), None)?;
        if initial.len() as u64 != self.cells() {
            return Err(SpaceError {
                key: "initial",
                reason: format!(
                    "{} initial states for {} cells",
                    initial.len(),
                    self.cells()
                ),
            });
        }
        let (nx, ny) = self.blocks();
        let wall = match self.border {
            Border::Wrapped => None,
            Border::Walled(s) => Some(s),
        };
        let mut c = Coupled::new(self.name.clone());
        for name in &self.inputs {
            c.input(name.clone());
        }
        let name = |bx: i32, by: i32| format!("b{bx}_{by}");
        for by in 0..ny {
            for bx in 0..nx {
                let (x0, y0) = (bx * self.block.0, by * self.block.1);
                let place = BlockPlace {
                    x0,
                    y0,
                    w: self.block.0.min(self.width - x0),
                    h: self.block.1.min(self.height - y0),
                    space_w: self.width,
                    space_h: self.height,
                    wall,
                };
                let cells = Cells::new(place, initial, rule.clone(), self.delay, self.seed, start);
                c.add_atomic(name(bx, by), cells);
            }
        }
        for by in 0..ny {
            for bx in 0..nx {
                let mut targets = Vec::new();
                for dy in -1..=1 {
                    for dx in -1..=1 {
                        let (tx, ty) = (bx + dx, by + dy);
                        let (tx, ty) = match self.border {
                            Border::Wrapped => (tx.rem_euclid(nx), ty.rem_euclid(ny)),
                            Border::Walled(_) => {
                                if !(0..nx).contains(&tx) || !(0..ny).contains(&ty) {
                                    continue;
                                }
                                (tx, ty)
                            }
                        };
                        if (tx, ty) != (bx, by) && !targets.contains(&(tx, ty)) {
                            targets.push((tx, ty));
                        }
                    }
                }
                targets.sort_by_key(|&(x, y)| (y, x));
                for (tx, ty) in targets {
                    c.ic(&name(bx, by), "out", &name(tx, ty), "neighbours");
                }
                for (k, input) in self.inputs.iter().enumerate() {
                    c.eic(input, &name(bx, by), &format!("input{k}"));
                }
            }
        }
        Ok(c)
    }
}
