//! Synchronisation pieces of the `tps-devs` parallel coordinator.
//!
//! The parallel DEVS coordinator fans the transitions of one instant out over worker threads,
//! and the sector-parallel particle engine will do the same with one window per sector. Both
//! call "run this on every thread and wait" very often (up to 10^5–10^6 times per second for
//! small steps), so a fresh `rayon::scope` or thread spawn per step costs more than the work.
//! This crate holds the small pieces that make that cheap, each model-checked with
//! [loom](https://docs.rs/loom):
//!
//! - [`Job`]: a unit of work split into `parts` parts, run once per part.
//! - [`Pool`]: a persistent fork–join pool of `threads - 1` workers plus the calling thread;
//!   [`Pool::run`] runs every part of its job exactly once and returns when all have finished.
//! - [`Board`]: per-slot inputs and results of a round, stamped with the round's number:
//!   how the sector engine hands each sector its window (carrying the last commit) and takes
//!   back what the sector found, after the pool's join.
//! - [`Mail`]: a grid of message slots, one per (sender, receiver) pair of parts: how the
//!   simultaneous-event engine hands the messages its parts routed in one run of the pool
//!   to the parts that deliver them in the next.
//! - [`default_threads`]: the machine's available parallelism.
//!
//! # The protocol of [`Pool::run`]
//!
//! Two atomic words carry a run; a mutex with two condition variables is only used by a side
//! that has spun for a while and decided to sleep.
//!
//! - **`state`** (caller → workers) packs a *generation* counter, a *shutdown* bit and the
//!   number of workers parked on the work condvar. The caller starts run `g + 1` with one
//!   `fetch_add` of one generation (`Release`), publishing everything it wrote before,
//!   including the reset of `done`. A worker that ran generation `g` waits until the generation
//!   differs from `g`, loading with `Acquire` so it sees what the caller published. Equality
//!   is all it needs, and wrap-around is harmless, because the caller cannot start `g + 2`
//!   before this worker has finished `g + 1`: a worker is never more than one generation
//!   behind.
//! - **`done`** (workers → caller) packs the number of workers finished with the current run
//!   and a *caller parked* bit. Each worker adds one with `Release` after its part; the caller
//!   loads it with `Acquire` until it reads `threads - 1`. Every `fetch_add` is a
//!   read-modify-write, so the value the caller reads ends a release sequence that contains
//!   every worker's add: that one acquire load makes every part's writes happen-before the
//!   return of `run()`. The caller resets `done` to 0 with a `Relaxed` store before bumping
//!   the generation; the bump's `Release` orders the reset before any worker's add.
//!
//! **Spinning, then parking.** Each waiting side polls its word a bounded number of times
//! (4096, some tens of microseconds) with [`spin_loop`](std::hint::spin_loop) hints, so
//! back-to-back runs cost a couple of atomic operations and no system call. Then it takes the
//! mutex and *announces* itself with a read-modify-write on the very word it waits on
//! (`state += 1 sleeper`, or `done |= caller parked`), and only sleeps if the value that RMW
//! returned still shows nothing to do. The other side's signalling operation (`state += 1 generation`, `done += 1`) is an
//! RMW on the same word, and all RMWs on one word are totally ordered. So either the
//! announcement came first, and the signaller sees it in the value its RMW returns, takes the
//! mutex (which the sleeper holds until it is inside `wait`) and notifies; or the signal came
//! first, and the announcer sees it in the value its RMW returns and does not sleep. No
//! wake-up is lost, and no `SeqCst` store-load (Dekker) reasoning is needed, which loom does
//! not model fully anyway.
//!
//! **Shutdown.** Dropping the pool sets the shutdown bit with the same kind of RMW, notifies
//! under the mutex, and joins every worker.
//!
//! **Threads.** A spinning worker holds its core, so give a pool no more threads than cores
//! ([`default_threads`]); on an oversubscribed machine the spin only delays the thread it is
//! waiting for.
//!
//! **Panics.** A part that panics is caught on its thread ([`std::panic::catch_unwind`]), the
//! worker counts itself done as usual and stays alive, and the caller waits for all the other
//! parts before it re-raises the panic ([`Pool::run`]) or returns it ([`Pool::try_run`]). So a
//! panicking job never hangs `run()`, never leaves a part running behind the caller's back,
//! and the pool stays usable afterwards.
//!
//! # Example
//!
//! ```
//! use std::sync::atomic::{AtomicU64, Ordering};
//! use std::sync::Arc;
//! use devs_sync::{Job, Pool};
//!
//! /// Sums 0..n, each part taking a strided share.
//! struct Sum {
//!     n: u64,
//!     partial: Vec<AtomicU64>,
//! }
//!
//! impl Job for Sum {
//!     fn run(&self, part: usize, parts: usize) {
//!         let s = (part as u64..self.n).step_by(parts).sum();
//!         // Relaxed is enough: `run()` returning makes this visible to the caller.
//!         self.partial[part].store(s, Ordering::Relaxed);
//!     }
//! }
//!
//! let threads = 3;
//! let job = Arc::new(Sum { n: 1000, partial: (0..threads).map(|_| AtomicU64::new(0)).collect() });
//! let mut pool = Pool::new(threads, job);
//! pool.run();
//! let total: u64 = pool.job().partial.iter().map(|p| p.load(Ordering::Relaxed)).sum();
//! assert_eq!(total, 999 * 1000 / 2);
//! ```
//!
//! # Overhead
//!
//! `examples/overhead.rs` times `run()` of a job that does nothing:
//! `cargo run -p devs-sync --release --example overhead [threads]`. With two threads on the
//! two-core development machine (which was busy with other builds, so take these as upper
//! bounds): about 120–160 ns per run back to back, 210–250 ns after 1 µs of caller work
//! between runs, against 1.2 ns inline with one thread and 25–45 µs for a
//! `std::thread::scope` with one spawn. After the workers have parked (idle for longer than
//! the ~60 µs spin) a run pays condvar wake-ups: 110–125 µs there, dominated by scheduling
//! latency on the loaded machine.
//!
//! # Model checking
//!
//! ```text
//! RUSTFLAGS="--cfg loom" CARGO_TARGET_DIR=target/loom \
//!     cargo test -p devs-sync --release --test loom
//! ```
#![forbid(unsafe_code)]
#![warn(missing_docs)]

mod board;
mod mail;
mod pool;
mod sync;

pub use board::Board;
pub use mail::Mail;
pub use pool::{default_threads, Job, Pool};
