//! Model checks of the sector engine's window protocol with loom: the real [`Pool`] and
//! [`Board`] code, built with loom's atomics, mutexes and threads, driven the way
//! `src/tps/sector.rs` drives them: the coordinator opens a round whose inputs carry the
//! last commit, runs the pool, collects every slot's result after the join, commits, and
//! publishes the commit before opening the next round.
//!
//! ```text
//! RUSTFLAGS="--cfg loom" CARGO_TARGET_DIR=target/loom \
//!     cargo test -p devs-sync --release --test loom_board
//! ```
//!
//! Checked in every explored interleaving: no result is lost or taken from another round;
//! no slot is read before its writer finished (the value is whole and the round's); no part
//! starts round k + 1 without seeing the commit of round k. The last check was tried
//! against a deliberate bug (the commit stored by a thread the coordinator does not join
//! before the next round): loom finds the interleaving at once. A part that skips its post
//! is the negative model below.
#![cfg(loom)]

use std::sync::Arc;

use devs_sync::{Board, Job, Pool};
use loom::sync::atomic::{AtomicUsize, Ordering};

fn model(bound: usize, f: impl Fn() + Sync + Send + 'static) {
    let mut builder = loom::model::Builder::new();
    if builder.preemption_bound.is_none() {
        builder.preemption_bound = Some(bound);
    }
    builder.check(f);
}

/// A window's input: the commit it starts from and the sector's number.
type Input = (usize, usize);

/// The sector engine's job: each part works the slots `part, part + parts, ...`.
struct Windows {
    board: Board<Input, (usize, usize)>,
    /// The last commit, as the coordinator publishes it (Relaxed on purpose: only the
    /// protocol's own edges may make it visible).
    commit: AtomicUsize,
    /// Skip the post of this slot (a deliberate bug, for the negative check).
    skip: Option<usize>,
}

impl Job for Windows {
    fn run(&self, part: usize, parts: usize) {
        for slot in (part..self.board.slots()).step_by(parts) {
            let Some((round, (commit, k))) = self.board.take(slot) else {
                panic!("slot {slot} had no input in its round");
            };
            assert_eq!(k, slot);
            // The commit this window starts from is the one published.
            assert_eq!(
                self.commit.load(Ordering::Relaxed),
                commit,
                "slot {slot} started round {round} before the last commit was visible"
            );
            if self.skip == Some(slot) {
                continue;
            }
            self.board.post(slot, round, (round, commit + slot + 1));
        }
    }
}

fn windows(threads: usize, slots: usize, rounds: usize) {
    let job = Arc::new(Windows {
        board: Board::new(slots),
        commit: AtomicUsize::new(0),
        skip: None,
    });
    let mut pool = Pool::new(threads, Arc::clone(&job));
    let mut commit = 0;
    for _ in 0..rounds {
        let round = job.board.open((0..slots).map(|k| (commit, k)).collect());
        pool.run();
        let results = job.board.collect(round).expect("a result was lost");
        assert_eq!(results.len(), slots);
        for (k, &(r, v)) in results.iter().enumerate() {
            assert_eq!(r, round, "slot {k}: a result of another round");
            assert_eq!(
                v,
                commit + k + 1,
                "slot {k}: a result read before it was whole"
            );
        }
        // The commit of this round: what the next round's windows must start from.
        commit += results.iter().map(|r| r.1).sum::<usize>();
        job.commit.store(commit, Ordering::Relaxed);
    }
    drop(pool);
}

#[test]
fn two_threads_two_sectors_three_windows() {
    model(3, || windows(2, 2, 3));
}

/// More sectors than threads: a part works several slots in one round.
#[test]
fn two_threads_three_sectors_two_windows() {
    model(2, || windows(2, 3, 2));
}

#[test]
fn one_thread_runs_every_slot_inline() {
    model(3, || windows(1, 2, 2));
}

/// A part that does not post: the coordinator is told which slot, never handed a stale
/// or partial result, and the board is clean for the next round.
#[test]
fn a_missing_result_is_named() {
    model(3, || {
        let job = Arc::new(Windows {
            board: Board::new(2),
            commit: AtomicUsize::new(0),
            skip: Some(1),
        });
        let mut pool = Pool::new(2, Arc::clone(&job));
        let round = job.board.open(vec![(0, 0), (0, 1)]);
        pool.run();
        assert_eq!(job.board.collect(round), Err(1));
        // Nothing of round 1 is left behind to be mistaken for round 2's.
        let round2 = job.board.open(vec![(0, 0), (0, 1)]);
        pool.run();
        assert_eq!(job.board.collect(round2), Err(1));
    });
}
