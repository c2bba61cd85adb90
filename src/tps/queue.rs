//! The detector's future-event queue: an indexed min-heap with one key per particle slot
//! (the earliest time filed for that slot). A slot's key is changed in place, so the
//! queue never holds superseded entries: its size is the number of slots with a finite
//! key, and a pop never meets garbage (the lazy-deletion heap it replaces held several
//! stale entries per particle and spent a quarter of the run popping them).

use crate::devs::Time;

/// "Not in the heap".
const ABSENT: u32 = u32::MAX;

/// Children per node: a 4-ary heap is half as deep as a binary one, and a node's children
/// sit side by side in memory, so a sift down touches half the cache lines.
const ARITY: usize = 4;

/// Min-heap of `(time, slot)` with a position index per slot. Ties in time are ordered by
/// slot, so the order is a function of the keys alone (and not of the heap's shape).
#[derive(Clone, Debug, Default)]
pub struct SlotQueue {
    heap: Vec<(Time, u32)>,
    pos: Vec<u32>,
}

impl SlotQueue {
    pub fn with_capacity(n: usize) -> SlotQueue {
        SlotQueue {
            heap: Vec::with_capacity(n),
            pos: Vec::with_capacity(n),
        }
    }

    /// The earliest key and its slot.
    #[inline]
    pub fn peek(&self) -> Option<(Time, u32)> {
        self.heap.first().copied()
    }

    /// Slot `k`'s key (`INFINITY` if it has none).
    #[inline]
    pub fn key(&self, k: u32) -> Time {
        match self.pos.get(k as usize) {
            Some(&p) if p != ABSENT => self.heap[p as usize].0,
            _ => Time::INFINITY,
        }
    }

    /// Sets slot `k`'s key; `INFINITY` takes the slot out.
    pub fn set(&mut self, k: u32, t: Time) {
        if self.pos.len() <= k as usize {
            self.pos.resize(k as usize + 1, ABSENT);
        }
        let p = self.pos[k as usize];
        if t.is_infinite() {
            if p != ABSENT {
                self.remove_at(p as usize);
            }
            return;
        }
        if p == ABSENT {
            self.heap.push((t, k));
            let i = self.heap.len() - 1;
            self.pos[k as usize] = i as u32;
            self.sift_up(i);
            return;
        }
        let old = self.heap[p as usize].0;
        self.heap[p as usize].0 = t;
        if t < old {
            self.sift_up(p as usize);
        } else if t > old {
            self.sift_down(p as usize);
        }
    }

    /// Renames every slot through `map` (old slot -> new slot), keeping the keys.
    pub fn relabel(&mut self, map: &[u32]) {
        for e in &mut self.heap {
            e.1 = map[e.1 as usize];
        }
        // Tie order is by slot, so the heap order may have changed: rebuild it.
        self.heap.sort_unstable();
        self.pos.clear();
        self.pos.resize(map.len(), ABSENT);
        for (i, e) in self.heap.iter().enumerate() {
            self.pos[e.1 as usize] = i as u32;
        }
    }

    fn remove_at(&mut self, i: usize) {
        let k = self.heap[i].1;
        self.pos[k as usize] = ABSENT;
        let last = self.heap.pop().expect("non-empty");
        if i < self.heap.len() {
            self.heap[i] = last;
            self.pos[last.1 as usize] = i as u32;
            if i > 0 && last < self.heap[(i - 1) / ARITY] {
                self.sift_up(i);
            } else {
                self.sift_down(i);
            }
        }
    }

    #[inline]
    fn sift_up(&mut self, mut i: usize) {
        let e = self.heap[i];
        while i > 0 {
            let parent = (i - 1) / ARITY;
            let p = self.heap[parent];
            if e >= p {
                break;
            }
            self.heap[i] = p;
            self.pos[p.1 as usize] = i as u32;
            i = parent;
        }
        self.heap[i] = e;
        self.pos[e.1 as usize] = i as u32;
    }

    #[inline]
    fn sift_down(&mut self, mut i: usize) {
        let n = self.heap.len();
        let e = self.heap[i];
        loop {
            let first = ARITY * i + 1;
            if first >= n {
                break;
            }
            let mut c = first;
            let mut ch = self.heap[first];
            for j in first + 1..(first + ARITY).min(n) {
                let x = self.heap[j];
                if x < ch {
                    c = j;
                    ch = x;
                }
            }
            if ch >= e {
                break;
            }
            self.heap[i] = ch;
            self.pos[ch.1 as usize] = i as u32;
            i = c;
        }
        self.heap[i] = e;
        self.pos[e.1 as usize] = i as u32;
    }

    pub fn len(&self) -> usize {
        self.heap.len()
    }

    pub fn is_empty(&self) -> bool {
        self.heap.is_empty()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn t(x: f64) -> Time {
        Time::new(x).unwrap()
    }

    #[test]
    fn keys_change_in_place_and_pop_in_order() {
        let mut q = SlotQueue::default();
        let keys = [5.0, 1.0, 4.0, 1.0, 9.0, 2.0, 6.0];
        for (k, &x) in keys.iter().enumerate() {
            q.set(k as u32, t(x));
        }
        q.set(4, t(0.5));
        q.set(1, t(7.0));
        q.set(6, Time::INFINITY);
        assert_eq!(q.len(), 6);
        assert_eq!(q.key(6), Time::INFINITY);
        let mut got = Vec::new();
        while let Some((time, k)) = q.peek() {
            got.push((time.as_f64(), k));
            q.set(k, Time::INFINITY);
        }
        assert_eq!(
            got,
            vec![(0.5, 4), (1.0, 3), (2.0, 5), (4.0, 2), (5.0, 0), (7.0, 1)]
        );
    }

    #[test]
    fn relabel_keeps_keys() {
        let mut q = SlotQueue::default();
        q.set(0, t(3.0));
        q.set(1, t(1.0));
        q.set(2, t(2.0));
        q.relabel(&[2, 0, 1]);
        assert_eq!(q.key(2), t(3.0));
        assert_eq!(q.key(0), t(1.0));
        assert_eq!(q.key(1), t(2.0));
        assert_eq!(q.peek(), Some((t(1.0), 0)));
    }
}
