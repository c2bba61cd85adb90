//! The board's bookkeeping on real threads: results come back in slot order with their
//! round, a missing one is named, a round cannot be opened over uncollected results.
#![cfg(not(loom))]

use std::sync::Arc;

use devs_sync::{Board, Job, Pool};

struct Square {
    board: Board<u64, u64>,
}

impl Job for Square {
    fn run(&self, part: usize, parts: usize) {
        for slot in (part..self.board.slots()).step_by(parts) {
            if let Some((round, x)) = self.board.take(slot) {
                self.board.post(slot, round, x * x);
            }
        }
    }
}

#[test]
fn results_come_back_in_slot_order_every_round() {
    let job = Arc::new(Square {
        board: Board::new(5),
    });
    let mut pool = Pool::new(2, Arc::clone(&job));
    for r in 1..=50u64 {
        let round = job.board.open((0..5).map(|k| r + k).collect());
        assert_eq!(round as u64, r);
        pool.run();
        let got = job.board.collect(round).unwrap();
        assert_eq!(got, (0..5).map(|k| (r + k) * (r + k)).collect::<Vec<_>>());
    }
}

#[test]
fn a_slot_without_result_is_named_and_a_stale_round_refused() {
    let board: Board<u32, u32> = Board::new(3);
    let round = board.open(vec![1, 2, 3]);
    for slot in [0, 2] {
        let (r, x) = board.take(slot).unwrap();
        board.post(slot, r, x);
    }
    assert!(board.take(0).is_none(), "an input is handed out once");
    assert_eq!(board.collect(round), Err(1));
    // A result posted under an old round number is not this round's.
    let round = board.open(vec![4, 5, 6]);
    for slot in 0..3 {
        let (r, x) = board.take(slot).unwrap();
        board.post(slot, if slot == 1 { r - 1 } else { r }, x);
    }
    assert_eq!(board.collect(round), Err(1));
}

#[test]
#[should_panic(expected = "nobody collected")]
fn opening_over_uncollected_results_panics() {
    let board: Board<u32, u32> = Board::new(1);
    let round = board.open(vec![1]);
    let (r, x) = board.take(0).unwrap();
    assert_eq!(r, round);
    board.post(0, r, x);
    board.open(vec![2]);
}
