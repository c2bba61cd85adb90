//! Reading a running cell space: totals over its blocks and the whole grid, from the
//! simulator's models (between steps, so every block holds the same instant).

use super::cell::{BadState, CellMsg, Cells};
use super::rule::CellState;
use super::space::CellSpace;
use crate::devs::Simulator;

/// Sums over every block of a space.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Totals {
    /// Cells per state.
    pub counts: Vec<u64>,
    /// Entries into each state.
    pub entered: Vec<u64>,
    /// Local-rule evaluations (cell updates).
    pub updates: u64,
    /// The order-free digest of every change (wrapping sum of the blocks').
    pub change_digest: u64,
    /// Outputs still queued.
    pub pending: u64,
    /// The first bad state of a rule, in block order.
    pub bad: Option<BadState>,
}

/// The blocks of a space whose first block is model `first` of `sim`.
pub fn blocks<'a>(
    sim: &'a Simulator<CellMsg>,
    space: &CellSpace,
    first: usize,
) -> impl Iterator<Item = &'a Cells> + 'a {
    let (nx, ny) = space.blocks();
    (first..first + (nx * ny) as usize).filter_map(move |i| sim.model::<Cells>(i))
}

pub fn totals(sim: &Simulator<CellMsg>, space: &CellSpace, first: usize) -> Totals {
    let mut t = Totals::default();
    for b in blocks(sim, space, first) {
        if t.counts.is_empty() {
            t.counts = vec![0; b.counts().len()];
            t.entered = vec![0; b.entered().len()];
        }
        for (a, x) in t.counts.iter_mut().zip(b.counts()) {
            *a += x;
        }
        for (a, x) in t.entered.iter_mut().zip(b.entered()) {
            *a += x;
        }
        t.updates += b.updates();
        t.change_digest = t.change_digest.wrapping_add(b.change_digest());
        t.pending += b.pending() as u64;
        t.bad = t.bad.or(b.bad_state());
    }
    t
}

/// Every cell's state, row by row.
pub fn grid(sim: &Simulator<CellMsg>, space: &CellSpace, first: usize) -> Vec<CellState> {
    let mut g = vec![0; space.cells() as usize];
    for b in blocks(sim, space, first) {
        let p = b.place();
        for y in p.y0..p.y0 + p.h {
            for x in p.x0..p.x0 + p.w {
                g[(y * space.width + x) as usize] = b.state(x, y).unwrap_or(0);
            }
        }
    }
    g
}
