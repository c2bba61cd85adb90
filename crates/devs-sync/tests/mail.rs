//! [`Mail`] on real threads: batches arrive whole and in order, the sender gets back an
//! emptied vector, and a batch nobody drained is refused.

use std::sync::Arc;

use devs_sync::{Job, Mail, Pool};
use std::sync::Mutex;

struct Exchange {
    mail: Mail<(usize, usize)>,
    phase: Mutex<usize>,
    staged: Vec<Mutex<Vec<(usize, usize)>>>,
    got: Vec<Mutex<Vec<(usize, usize)>>>,
}

impl Job for Exchange {
    fn run(&self, part: usize, parts: usize) {
        if *self.phase.lock().unwrap() == 0 {
            let mut staged = self.staged[part].lock().unwrap();
            for to in 0..parts {
                assert!(staged.is_empty());
                staged.extend((0..100 + to).map(|k| (part, k)));
                self.mail.post(part, to, &mut staged);
            }
        } else {
            let mut got = self.got[part].lock().unwrap();
            got.clear();
            for from in 0..parts {
                self.mail.drain(from, part, |m| got.push(m));
            }
        }
    }
}

#[test]
fn batches_arrive_whole_in_sender_order_every_step() {
    let threads = 3;
    let job = Arc::new(Exchange {
        mail: Mail::new(threads, threads),
        phase: Mutex::new(0),
        staged: (0..threads).map(|_| Mutex::new(Vec::new())).collect(),
        got: (0..threads).map(|_| Mutex::new(Vec::new())).collect(),
    });
    let mut pool = Pool::new(threads, Arc::clone(&job));
    for _ in 0..50 {
        *job.phase.lock().unwrap() = 0;
        pool.run();
        *job.phase.lock().unwrap() = 1;
        pool.run();
        for to in 0..threads {
            let want: Vec<_> = (0..threads)
                .flat_map(|from| (0..100 + to).map(move |k| (from, k)))
                .collect();
            assert_eq!(*job.got[to].lock().unwrap(), want, "receiver {to}");
        }
    }
}

#[test]
#[should_panic(expected = "undelivered")]
fn a_post_over_an_undrained_batch_panics() {
    let mail = Mail::new(1, 1);
    let mut a = vec![1];
    mail.post(0, 0, &mut a);
    let mut b = vec![2];
    mail.post(0, 0, &mut b);
}
