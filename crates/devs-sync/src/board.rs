//! [`Board`]: the hand-over of one fork–join round's work and results between a coordinator
//! and its workers, one slot per task, each slot stamped with the round it belongs to.
//!
//! The sector engine runs rounds: the coordinator decides what round `r` does (the committed
//! state and each sector's plan, which carry the commit of round `r - 1`), [`opens`](Board::open)
//! the round with one input per slot, and runs the round on a [`Pool`](crate::Pool); every part
//! [`takes`](Board::take) the inputs of its slots, works, and [`posts`](Board::post) one result
//! per slot; after the join the coordinator [`collects`](Board::collect) all of them.
//!
//! What the stamps rule out, whatever the interleaving (the loom tests check it):
//! - a part working on a stale round: `take` hands out only inputs of the open round, and
//!   the open round's inputs are written before the round is opened;
//! - a lost or stale result: `collect(r)` returns every slot's result of round `r` or names
//!   the first slot that has none, and never returns a result of another round;
//! - reading a slot before its writer finished: a slot is written and read whole under its
//!   lock, and `collect` after [`Pool::run`](crate::Pool::run) sees every post, because the
//!   join orders each part's writes before `run` returns.
//! - a round opened over results nobody collected: `open` panics.

use crate::sync::{self, AtomicUsize, Mutex, Ordering};

/// Per-slot inputs and results of the rounds of a fork–join computation.
pub struct Board<I, O> {
    /// The open round (0 before the first).
    round: AtomicUsize,
    inputs: Vec<Mutex<Option<(usize, I)>>>,
    results: Vec<Mutex<Option<(usize, O)>>>,
}

impl<I: Send, O: Send> Board<I, O> {
    /// A board of `slots` slots, no round open.
    pub fn new(slots: usize) -> Board<I, O> {
        Board {
            round: AtomicUsize::new(0),
            inputs: (0..slots).map(|_| Mutex::new(None)).collect(),
            results: (0..slots).map(|_| Mutex::new(None)).collect(),
        }
    }

    /// The number of slots.
    pub fn slots(&self) -> usize {
        self.inputs.len()
    }

    /// Coordinator: opens the next round with one input per slot and returns its number.
    /// Call it between runs of the pool, never while parts are working.
    ///
    /// # Panics
    ///
    /// If `inputs` does not have one entry per slot, or a result of an earlier round was
    /// never collected (the coordinator lost track of a round).
    pub fn open(&self, inputs: Vec<I>) -> usize {
        assert_eq!(inputs.len(), self.slots(), "one input per slot");
        for (k, slot) in self.results.iter().enumerate() {
            assert!(
                sync::lock(slot).is_none(),
                "slot {k} holds a result nobody collected"
            );
        }
        // Relaxed: only the coordinator writes `round`, and the pool's run publishes it.
        let round = self.round.load(Ordering::Relaxed) + 1;
        for (slot, input) in self.inputs.iter().zip(inputs) {
            *sync::lock(slot) = Some((round, input));
        }
        self.round.store(round, Ordering::Relaxed);
        round
    }

    /// Part: takes slot `slot`'s input of the open round, with the round's number; `None`
    /// if the slot has none (already taken, or never given).
    pub fn take(&self, slot: usize) -> Option<(usize, I)> {
        let round = self.round.load(Ordering::Relaxed);
        let mut guard = sync::lock(&self.inputs[slot]);
        match guard.take() {
            Some((r, input)) if r == round => Some((r, input)),
            // A stale input cannot be there (open overwrites every slot); put it back rather
            // than hand it out.
            other => {
                *guard = other;
                None
            }
        }
    }

    /// Part: posts slot `slot`'s result of round `round` (the number `take` gave).
    ///
    /// # Panics
    ///
    /// If the slot already holds a result (two posts to one slot in a round).
    pub fn post(&self, slot: usize, round: usize, result: O) {
        let mut guard = sync::lock(&self.results[slot]);
        assert!(guard.is_none(), "slot {slot} posted twice");
        *guard = Some((round, result));
    }

    /// Coordinator, after the join: every slot's result of round `round`, in slot order,
    /// emptying the slots; `Err(slot)` names the first slot without a result of that round
    /// (and leaves every slot empty).
    pub fn collect(&self, round: usize) -> Result<Vec<O>, usize> {
        let mut out = Vec::with_capacity(self.slots());
        let mut missing = None;
        for (k, slot) in self.results.iter().enumerate() {
            match sync::lock(slot).take() {
                Some((r, result)) if r == round => out.push(result),
                _ => {
                    missing.get_or_insert(k);
                }
            }
        }
        missing.map_or(Ok(out), Err)
    }
}

impl<I, O> std::fmt::Debug for Board<I, O> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Board")
            .field("slots", &self.inputs.len())
            .finish_non_exhaustive()
    }
}
