//! Delay kinds of Cell-DEVS cells (Wainer & Giambiasi): when a cell's new state is output.
//!
//! - **Transport**: every state the rule computes is output after its delay, in order; a
//!   later evaluation queues behind the earlier ones.
//! - **Inertial**: a new evaluation that gives a state other than the one pending cancels
//!   it (preemption); only a state that survives its whole delay is output.
//!
//! A [`DelayQueue`] holds the pending outputs of one block of cells by instant.

use std::collections::BTreeMap;

use super::rule::CellState;
use crate::devs::Time;

/// How a cell treats a new state computed while another is pending.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DelayKind {
    Transport,
    Inertial,
}

impl DelayKind {
    pub fn parse(s: &str) -> Option<DelayKind> {
        match s {
            "transport" => Some(DelayKind::Transport),
            "inertial" => Some(DelayKind::Inertial),
            _ => None,
        }
    }
}

/// The pending outputs of a block's cells (indexed 0..n), by instant.
#[derive(Debug, Clone)]
pub(crate) struct DelayQueue {
    kind: DelayKind,
    buckets: BTreeMap<Time, Vec<(u32, CellState)>>,
    spare: Vec<Vec<(u32, CellState)>>,
    /// The state a cell will hold once its pending outputs are out (its current state if
    /// none is pending).
    future: Vec<CellState>,
    /// Inertial: the instant of the cell's one pending output, `+inf` if none.
    pending_at: Vec<Time>,
}

impl DelayQueue {
    pub fn new(kind: DelayKind, states: impl Iterator<Item = CellState>) -> Self {
        let future: Vec<CellState> = states.collect();
        let pending_at = match kind {
            DelayKind::Transport => Vec::new(),
            DelayKind::Inertial => vec![Time::INFINITY; future.len()],
        };
        DelayQueue {
            kind,
            buckets: BTreeMap::new(),
            spare: Vec::new(),
            future,
            pending_at,
        }
    }

    /// The instant of the earliest pending output, `+inf` if none.
    pub fn next_time(&self) -> Time {
        self.buckets
            .first_key_value()
            .map_or(Time::INFINITY, |(t, _)| *t)
    }

    /// Cells with outputs pending.
    pub fn pending(&self) -> usize {
        self.buckets.values().map(Vec::len).sum()
    }

    fn push(&mut self, at: Time, cell: u32, s: CellState) {
        let spare = &mut self.spare;
        self.buckets
            .entry(at)
            .or_insert_with(|| spare.pop().unwrap_or_default())
            .push((cell, s));
    }

    /// Cell `cell`, now in state `current`, was evaluated to `new`, to be output at `at`.
    pub fn schedule(&mut self, cell: u32, current: CellState, new: CellState, at: Time) {
        let c = cell as usize;
        match self.kind {
            DelayKind::Transport => {
                if new != self.future[c] {
                    self.future[c] = new;
                    self.push(at, cell, new);
                }
            }
            DelayKind::Inertial => {
                if self.pending_at[c].is_finite() {
                    if new == self.future[c] {
                        return;
                    }
                    // Preempted: the pending state never comes out.
                    self.pending_at[c] = Time::INFINITY;
                    self.future[c] = current;
                }
                if new != current {
                    self.pending_at[c] = at;
                    self.future[c] = new;
                    self.push(at, cell, new);
                }
            }
        }
    }

    #[inline]
    fn valid(&self, t: Time, cell: u32, s: CellState) -> bool {
        match self.kind {
            DelayKind::Transport => true,
            DelayKind::Inertial => {
                self.pending_at[cell as usize] == t && self.future[cell as usize] == s
            }
        }
    }

    /// The outputs due at `t`, in the order they were scheduled (for λ, which may not
    /// change the queue).
    pub fn due(&self, t: Time) -> impl Iterator<Item = (u32, CellState)> + '_ {
        self.buckets
            .get(&t)
            .into_iter()
            .flatten()
            .copied()
            .filter(move |&(c, s)| self.valid(t, c, s))
    }

    /// Takes the outputs due at `t` into `out` (cleared first).
    pub fn take_due(&mut self, t: Time, out: &mut Vec<(u32, CellState)>) {
        out.clear();
        let Some(mut bucket) = self.buckets.remove(&t) else {
            return;
        };
        for &(c, s) in &bucket {
            if self.valid(t, c, s) {
                out.push((c, s));
                if self.kind == DelayKind::Inertial {
                    self.pending_at[c as usize] = Time::INFINITY;
                }
            }
        }
        bucket.clear();
        self.spare.push(bucket);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn t(x: f64) -> Time {
        Time::new(x).unwrap()
    }

    fn drain(q: &mut DelayQueue) -> Vec<(f64, u32, CellState)> {
        let mut all = Vec::new();
        let mut out = Vec::new();
        while q.next_time().is_finite() {
            let at = q.next_time();
            q.take_due(at, &mut out);
            all.extend(out.iter().map(|&(c, s)| (at.as_f64(), c, s)));
        }
        all
    }

    #[test]
    fn transport_outputs_every_state_and_inertial_only_the_survivor() {
        // Cell 0 in state 0 is evaluated to 1 (delay 3) at t = 0, then to 2 (delay 1) at
        // t = 1: transport outputs 1 at 3 and 2 at 2 (each after its own delay); inertial
        // cancels the pending 1 and outputs only 2 at 2.
        let mut tr = DelayQueue::new(DelayKind::Transport, [0].into_iter());
        tr.schedule(0, 0, 1, t(3.0));
        tr.schedule(0, 0, 2, t(2.0));
        assert_eq!(drain(&mut tr), vec![(2.0, 0, 2), (3.0, 0, 1)]);
        let mut inr = DelayQueue::new(DelayKind::Inertial, [0].into_iter());
        inr.schedule(0, 0, 1, t(3.0));
        inr.schedule(0, 0, 2, t(2.0));
        assert_eq!(drain(&mut inr), vec![(2.0, 0, 2)]);
        // Inertial: evaluated back to the current state cancels the pending one.
        let mut inr = DelayQueue::new(DelayKind::Inertial, [0].into_iter());
        inr.schedule(0, 0, 1, t(3.0));
        inr.schedule(0, 0, 0, t(2.0));
        assert!(drain(&mut inr).is_empty());
    }
}
