//! Model checks of the simultaneous-event engine's message hand-over with loom: the real
//! [`Pool`] and [`Mail`] code, built with loom's atomics, mutexes and threads, driven the
//! way `src/devs/parallel.rs` drives them: each step is two runs of the pool; in the first
//! each part stages messages for every receiving part and posts them into its row of the
//! grid, and the coordinator pushes its own (the root inputs) into the extra row; in the
//! second each part drains its column, the coordinator's row first, then the parts' rows
//! in order.
//!
//! ```text
//! RUSTFLAGS="--cfg loom" CARGO_TARGET_DIR=target/loom \
//!     cargo test -p devs-sync --release --test loom_mail
//! ```
//!
//! Checked in every explored interleaving: every receiver gets exactly the messages sent to
//! it in the step, whole, in (sender, emission) order, never one of another step; staged
//! vectors come back empty, so nothing is delivered twice. The negative model below drains
//! nothing in one step: the next post finds the batch still there and says so.
#![cfg(loom)]

use std::sync::Arc;

use devs_sync::{Job, Mail, Pool};
use loom::sync::atomic::{AtomicUsize, Ordering};
use loom::sync::Mutex;

fn model(bound: usize, f: impl Fn() + Sync + Send + 'static) {
    let mut builder = loom::model::Builder::new();
    if builder.preemption_bound.is_none() {
        builder.preemption_bound = Some(bound);
    }
    builder.check(f);
}

/// A message: (step, sender, receiver, emission number).
type Msg = (usize, usize, usize, usize);

/// Messages a sender emits for one receiver in a step: a different count per pair, so a
/// batch delivered to the wrong receiver or cut short shows.
fn count(from: usize, to: usize) -> usize {
    1 + (from + 2 * to) % 2
}

struct Step {
    mail: Mail<Msg>,
    /// 0: route (post rows), 1: deliver (drain columns). Relaxed: the pool publishes it.
    phase: AtomicUsize,
    step: AtomicUsize,
    /// Each part's staging vectors, one per receiver, kept between steps (the engine keeps
    /// them in its pieces).
    staged: Vec<Mutex<Vec<Vec<Msg>>>>,
    /// What each receiver drained in the last deliver run.
    got: Vec<Mutex<Vec<Msg>>>,
    /// Drain nothing in deliver runs (the negative model).
    lose: bool,
}

impl Job for Step {
    fn run(&self, part: usize, parts: usize) {
        let step = self.step.load(Ordering::Relaxed);
        if self.phase.load(Ordering::Relaxed) == 0 {
            let mut staged = self.staged[part].lock().unwrap();
            for to in 0..parts {
                assert!(
                    staged[to].is_empty(),
                    "a staged vector came back holding messages"
                );
                for k in 0..count(part, to) {
                    staged[to].push((step, part, to, k));
                }
                self.mail.post(part, to, &mut staged[to]);
            }
        } else if !self.lose {
            let mut got = self.got[part].lock().unwrap();
            got.clear();
            // The coordinator's row (`parts`) first, then the parts' rows in order.
            for from in std::iter::once(parts).chain(0..parts) {
                self.mail.drain(from, part, |m| got.push(m));
            }
        }
    }
}

fn expected(step: usize, to: usize, parts: usize) -> Vec<Msg> {
    let mut v = vec![(step, parts, to, 0)];
    for from in 0..parts {
        v.extend((0..count(from, to)).map(|k| (step, from, to, k)));
    }
    v
}

fn steps(threads: usize, n: usize) {
    let job = Arc::new(Step {
        mail: Mail::new(threads + 1, threads),
        phase: AtomicUsize::new(0),
        step: AtomicUsize::new(0),
        staged: (0..threads)
            .map(|_| Mutex::new((0..threads).map(|_| Vec::new()).collect()))
            .collect(),
        got: (0..threads).map(|_| Mutex::new(Vec::new())).collect(),
        lose: false,
    });
    let mut pool = Pool::new(threads, Arc::clone(&job));
    for step in 0..n {
        job.step.store(step, Ordering::Relaxed);
        job.phase.store(0, Ordering::Relaxed);
        pool.run();
        for to in 0..threads {
            job.mail.push(threads, to, (step, threads, to, 0));
        }
        job.phase.store(1, Ordering::Relaxed);
        pool.run();
        for to in 0..threads {
            assert_eq!(
                *job.got[to].lock().unwrap(),
                expected(step, to, threads),
                "receiver {to}, step {step}"
            );
            for from in 0..=threads {
                assert_eq!(
                    job.mail.waiting(from, to),
                    0,
                    "slot ({from}, {to}) not emptied"
                );
            }
        }
    }
    drop(pool);
}

#[test]
fn two_threads_exchange_in_order_over_two_steps() {
    model(2, || steps(2, 2));
}

#[test]
fn one_thread_exchanges_with_itself() {
    model(3, || steps(1, 2));
}

/// A receiver that drains nothing: the next step's post finds the batch and panics, so a
/// lost delivery cannot pass unnoticed.
#[test]
fn an_undrained_batch_is_refused() {
    model(2, || {
        let job = Arc::new(Step {
            mail: Mail::new(2, 1),
            phase: AtomicUsize::new(0),
            step: AtomicUsize::new(0),
            staged: vec![Mutex::new(vec![Vec::new()])],
            got: vec![Mutex::new(Vec::new())],
            lose: true,
        });
        let mut pool = Pool::new(1, Arc::clone(&job));
        pool.run();
        job.phase.store(1, Ordering::Relaxed);
        pool.run();
        assert_eq!(job.mail.waiting(0, 0), 1);
        job.phase.store(0, Ordering::Relaxed);
        let refused = pool.try_run().is_err();
        assert!(refused, "a post over an undrained batch went through");
    });
}
