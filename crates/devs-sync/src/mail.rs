//! [`Mail`]: messages handed from part to part between two runs of a pool, one slot per
//! (sender, receiver) pair.
//!
//! The simultaneous-event engine runs a step as two runs of a [`Pool`](crate::Pool): in the
//! first, each part computes its models' outputs and routes them, staging the messages for
//! each receiving part and [`posting`](Mail::post) them into slot (sender, receiver); in the
//! second, each part [`drains`](Mail::drain) its column, slot by slot in sender order, into
//! its models' bags. So messages cross threads with no global merge, and a receiver sees
//! them in (sender, emission) order whatever the threads' timing.
//!
//! What makes that hold (the loom tests check it):
//! - a slot is written only by its row's part in one run and read only by its column's
//!   part in the next, and the pool's join orders every write of a run before the next run
//!   starts, so a reader always finds the whole batch its sender posted;
//! - each slot is locked for its whole post or drain, so nothing is read half-written even
//!   if a caller broke the phase discipline (its locks are then merely contended);
//! - `post` swaps vectors, so a steady state allocates nothing: the sender gets back the
//!   vector its reader emptied in the step before, and `post` panics if the slot still holds
//!   messages nobody drained (a lost batch would otherwise be silent).

use crate::sync::{self, Mutex};

/// A grid of message slots: `rows` senders by `cols` receivers.
pub struct Mail<T> {
    cols: usize,
    slots: Vec<Mutex<Vec<T>>>,
}

impl<T: Send> Mail<T> {
    /// An empty grid of `rows` x `cols` slots.
    pub fn new(rows: usize, cols: usize) -> Mail<T> {
        Mail {
            cols,
            slots: (0..rows * cols).map(|_| Mutex::new(Vec::new())).collect(),
        }
    }

    /// Senders.
    pub fn rows(&self) -> usize {
        self.slots.len() / self.cols.max(1)
    }

    /// Receivers.
    pub fn cols(&self) -> usize {
        self.cols
    }

    fn slot(&self, from: usize, to: usize) -> &Mutex<Vec<T>> {
        assert!(to < self.cols, "receiver {to} of {}", self.cols);
        &self.slots[from * self.cols + to]
    }

    /// Sender `from`: hands `staged` to receiver `to` by swapping it with the slot, and gets
    /// back the slot's emptied vector (its capacity kept) in `staged`.
    ///
    /// # Panics
    ///
    /// If the slot still holds messages that were never drained.
    pub fn post(&self, from: usize, to: usize, staged: &mut Vec<T>) {
        let mut slot = sync::lock(self.slot(from, to));
        assert!(
            slot.is_empty(),
            "slot ({from}, {to}) holds {} undelivered messages",
            slot.len()
        );
        std::mem::swap(&mut *slot, staged);
    }

    /// Sender `from`: appends one message for receiver `to` (for a sender, such as the
    /// coordinator, that stages nothing of its own).
    pub fn push(&self, from: usize, to: usize, msg: T) {
        sync::lock(self.slot(from, to)).push(msg);
    }

    /// Receiver `to`: calls `f` on every message of slot (`from`, `to`), in the order they
    /// were posted, leaving the slot empty.
    pub fn drain(&self, from: usize, to: usize, f: impl FnMut(T)) {
        sync::lock(self.slot(from, to)).drain(..).for_each(f);
    }

    /// Messages waiting in slot (`from`, `to`).
    pub fn waiting(&self, from: usize, to: usize) -> usize {
        sync::lock(self.slot(from, to)).len()
    }
}

impl<T> std::fmt::Debug for Mail<T> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Mail")
            .field("cols", &self.cols)
            .field("slots", &self.slots.len())
            .finish_non_exhaustive()
    }
}
