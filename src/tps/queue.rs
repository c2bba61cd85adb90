//! The detector's future-event queues: one key per particle slot (the earliest time filed
//! for that slot). A slot's key is changed in place, so the queue never holds superseded
//! entries: its size is the number of slots with a finite key.
//!
//! It is a calendar queue (Brown, 1988): time is cut into buckets of one width, each bucket
//! a list of the slots whose key falls in it, and the earliest key is found by walking the
//! buckets from the last minimum on. Setting a key and finding the next minimum touch a
//! few slots whatever the size, where a heap walks its depth with a cache miss per level:
//! that walk was a fifth of a run of 10^5 particles. The bucket width follows the keys
//! (rebuilt when buckets get crowded or runs of them empty).
//!
//! [`SlotQueue`] holds no keys: it reads them from its owner's store through a key function
//! (slot -> key), because the detector's keys are the times of what the slots have filed,
//! and a second copy would cost 16 bytes a particle. The tests drive it through a harness
//! that keeps a store of keys of its own.
//!
//! A key is a [`QueueKey`]: a time, which picks the bucket, and whatever else orders keys at
//! one time (the detector's key says whether a slot's next due item is a physics event or
//! a neighbour-list rebuild, so that one queue orders both).

use crate::devs::Time;

/// What a queue orders slots by: a time (its bucket) first, then anything `Ord` adds at
/// equal times. [`QueueKey::NONE`], the only key at infinite time, means "not queued".
pub trait QueueKey: Copy + Ord + std::fmt::Debug {
    const NONE: Self;
    fn time(self) -> Time;
}

impl QueueKey for Time {
    const NONE: Time = Time::INFINITY;

    #[inline]
    fn time(self) -> Time {
        self
    }
}

/// "No slot".
const ABSENT: u32 = u32::MAX;

/// Fewest buckets.
const MIN_BUCKETS: usize = 16;

/// A slot's neighbours in its bucket's list.
#[derive(Clone, Copy, Debug)]
struct Node {
    next: u32,
    prev: u32,
}

const EMPTY: Node = Node {
    next: ABSENT,
    prev: ABSENT,
};

/// Slots ordered by keys `(time, slot)` that the caller stores, with the least at hand.
/// Ties in time are ordered by slot, so the order is a function of the keys alone (not of
/// the buckets).
///
/// Every operation that compares takes the key function, which must give every slot's
/// current key (one at infinite time: not queued); a key changes only through
/// [`SlotQueue::set`], which is told the slot's previous key.
#[derive(Debug)]
pub struct SlotQueue<K: QueueKey = Time> {
    nodes: Vec<Node>,
    heads: Vec<u32>,
    /// Buckets per unit time (the inverse width).
    rate: f64,
    len: usize,
    /// No key lies in a bucket before this one (bucket numbers are not wrapped).
    cur: i64,
    /// The least key and its slot.
    min: Option<(K, u32)>,
    /// Work of the minimum searches since the last rebuild: slots looked at, empty buckets
    /// passed, searches.
    looked: u64,
    passed: u64,
    searches: u64,
}

impl<K: QueueKey> Default for SlotQueue<K> {
    fn default() -> SlotQueue<K> {
        SlotQueue::with_capacity(0)
    }
}

impl<K: QueueKey> SlotQueue<K> {
    pub fn with_capacity(n: usize) -> SlotQueue<K> {
        SlotQueue {
            nodes: Vec::with_capacity(n),
            heads: vec![ABSENT; MIN_BUCKETS],
            rate: 1.0,
            len: 0,
            cur: i64::MAX,
            min: None,
            looked: 0,
            passed: 0,
            searches: 0,
        }
    }

    /// The earliest key and its slot.
    #[inline]
    pub fn peek(&self) -> Option<(K, u32)> {
        self.min
    }

    /// The bucket number of a time: monotone in the time (an f64 sum rounds monotonically).
    #[inline]
    fn number(&self, t: Time) -> i64 {
        crate::devs::time::floor(t.as_f64() * self.rate) as i64
    }

    #[inline]
    fn bucket(&self, number: i64) -> usize {
        (number as u64 & (self.heads.len() as u64 - 1)) as usize
    }

    /// Slot `k`'s key has changed from `old` to `key(k)` (a key at infinite time takes the
    /// slot out).
    pub fn set(&mut self, k: u32, old: K, key: impl Fn(u32) -> K) {
        let t = key(k);
        let queued = !t.time().is_infinite();
        if self.nodes.len() <= k as usize {
            self.nodes.resize(k as usize + 1, EMPTY);
        }
        if !old.time().is_infinite() {
            self.unlink(k, old.time());
        }
        if queued {
            self.link(k, t.time());
        }
        match self.min {
            Some((_, m)) if m == k => self.search(&key),
            Some(m) if queued && (t, k) < m => self.min = Some((t, k)),
            None if queued => self.min = Some((t, k)),
            _ => {}
        }
        self.adapt(&key);
    }

    /// Resizes the buckets when they are too many or too few for the keys, and changes
    /// their width when searches look at too many slots or pass too many empty buckets.
    fn adapt(&mut self, key: &impl Fn(u32) -> K) {
        if self.len > 2 * self.heads.len()
            || (self.heads.len() > MIN_BUCKETS && 4 * self.len < self.heads.len())
        {
            self.rebuild(None, key);
        } else if self.searches >= 1024 && self.searches as usize >= self.len {
            // Crowded buckets: narrower ones; long runs of empty ones: wider ones. A slot
            // looked at costs a key (two times, for the detector) and a compare, an empty
            // bucket passed only a load: narrower from four a search on.
            let looked = self.looked as f64 / self.searches as f64;
            let passed = self.passed as f64 / self.searches as f64;
            // Narrower only while bucket numbers stay exact integers in an f64 (keys all at
            // one instant crowd a bucket at any width).
            let scale = self.min.map_or(1.0, |m| m.0.time().as_f64().abs() + 1.0);
            if looked > 4.0 && passed < 2.0 && self.rate * 2.0 * scale < 1e15 {
                self.rebuild(Some(self.rate * 2.0), key);
            } else if passed > 6.0 && looked < 3.0 {
                self.rebuild(Some(self.rate * 0.5), key);
            } else {
                (self.looked, self.passed, self.searches) = (0, 0, 0);
            }
        }
    }

    /// The keys of the slots in `changed` have changed, each from the key it was filed
    /// under (given beside it) to `key(slot)`; a slot appears once. The same queue as
    /// [`SlotQueue::set`] on each in turn, with one search for the least key at most.
    pub fn set_many(&mut self, changed: &[(u32, K)], key: impl Fn(u32) -> K) {
        let mut lost_min = false;
        for &(k, old) in changed {
            if self.nodes.len() <= k as usize {
                self.nodes.resize(k as usize + 1, EMPTY);
            }
            if !old.time().is_infinite() {
                self.unlink(k, old.time());
            }
            lost_min |= self.min.is_some_and(|(_, m)| m == k);
        }
        if lost_min {
            self.min = None;
        }
        for &(k, _) in changed {
            let t = key(k);
            if t.time().is_infinite() {
                continue;
            }
            self.link(k, t.time());
            if !lost_min && self.min.map_or(true, |m| (t, k) < m) {
                self.min = Some((t, k));
            }
        }
        if lost_min {
            self.search(&key);
        }
        self.adapt(&key);
    }

    /// Puts slot `k`, of key `t`, at the head of its bucket's list.
    fn link(&mut self, k: u32, t: Time) {
        let number = self.number(t);
        let b = self.bucket(number);
        let head = self.heads[b];
        self.nodes[k as usize] = Node {
            next: head,
            prev: ABSENT,
        };
        if head != ABSENT {
            self.nodes[head as usize].prev = k;
        }
        self.heads[b] = k;
        self.len += 1;
        if number < self.cur {
            self.cur = number;
        }
    }

    /// Takes slot `k`, filed under key `t`, out of its bucket's list.
    fn unlink(&mut self, k: u32, t: Time) {
        let Node { next, prev } = self.nodes[k as usize];
        if prev != ABSENT {
            self.nodes[prev as usize].next = next;
        } else {
            let b = self.bucket(self.number(t));
            self.heads[b] = next;
        }
        if next != ABSENT {
            self.nodes[next as usize].prev = prev;
        }
        self.nodes[k as usize] = EMPTY;
        self.len -= 1;
    }

    /// Finds the least key from bucket `cur` on.
    fn search(&mut self, key: &impl Fn(u32) -> K) {
        self.min = None;
        if self.len == 0 {
            self.cur = i64::MAX;
            return;
        }
        self.searches += 1;
        for _ in 0..self.heads.len() {
            let mut best: Option<(K, u32)> = None;
            let mut s = self.heads[self.bucket(self.cur)];
            // `number(t) == cur` without the floor: bucket numbers are integers far below
            // 2^53 (the rate is capped so), exact in an f64, as is the next one.
            let lo = self.cur as f64;
            while s != ABSENT {
                let t = key(s);
                self.looked += 1;
                let x = t.time().as_f64() * self.rate;
                if x >= lo && x < lo + 1.0 && best.map_or(true, |b| (t, s) < b) {
                    best = Some((t, s));
                }
                s = self.nodes[s as usize].next;
            }
            if best.is_some() {
                self.min = best;
                return;
            }
            self.passed += 1;
            self.cur = self.cur.saturating_add(1);
        }
        // A whole round of buckets without the least key: it lies further on; find it
        // directly.
        let mut best: Option<(K, u32)> = None;
        for &head in &self.heads {
            let mut s = head;
            while s != ABSENT {
                let t = key(s);
                if best.map_or(true, |b| (t, s) < b) {
                    best = Some((t, s));
                }
                s = self.nodes[s as usize].next;
            }
        }
        self.min = best;
        self.cur = best.map_or(i64::MAX, |(t, _)| self.number(t.time()));
    }

    /// Puts every key into a fresh set of buckets, of width `1 / rate` if given, else of a
    /// width estimated from the keys (about two keys a bucket near the front).
    fn rebuild(&mut self, rate: Option<f64>, key: &impl Fn(u32) -> K) {
        let finite = || {
            (0..self.nodes.len() as u32)
                .map(|k| key(k).time())
                .filter(|t| !t.is_infinite())
        };
        let count = finite().count();
        self.rate = match rate {
            Some(r) => r,
            None => {
                let least = finite().map(|t| t.as_f64()).fold(f64::INFINITY, f64::min);
                let mean = finite().map(|t| t.as_f64() - least).sum::<f64>() / count.max(1) as f64;
                // Keys spread over about twice their mean distance from the least.
                let width = 4.0 * mean / count.max(1) as f64;
                if width > 0.0 && width.is_finite() {
                    1.0 / width
                } else {
                    self.rate
                }
            }
        };
        if !(self.rate.is_finite() && self.rate > 0.0) {
            self.rate = 1.0;
        }
        let buckets = count.next_power_of_two().max(MIN_BUCKETS);
        self.heads.clear();
        self.heads.resize(buckets, ABSENT);
        self.len = 0;
        self.cur = i64::MAX;
        for k in 0..self.nodes.len() as u32 {
            let t = key(k).time();
            if !t.is_infinite() {
                self.link(k, t);
            }
        }
        (self.looked, self.passed, self.searches) = (0, 0, 0);
        self.search(key);
    }

    /// Frees the slots' nodes ahead of a renumbering, after which only
    /// [`SlotQueue::renumbered`] may be called: the caller's renumbering lists then take
    /// the nodes' place instead of adding to the run's peak memory.
    pub fn release(&mut self) {
        self.nodes = Vec::new();
        self.min = None;
    }

    /// The caller has renumbered its `n` slots (keys and all): files them afresh.
    pub fn renumbered(&mut self, n: usize, key: impl Fn(u32) -> K) {
        self.nodes.clear();
        self.nodes.resize(n, EMPTY);
        let rate = self.rate;
        self.rebuild(Some(rate), &key);
    }

    pub fn len(&self) -> usize {
        self.len
    }

    pub fn is_empty(&self) -> bool {
        self.len == 0
    }
}

/// The high bit of a slot number: marks an entry of `order` done while it is walked.
pub const MARK: u32 = 1 << 31;

/// Reorders `v` in place so that `v[new]` is what `v[order[new]]` was, cycle by cycle,
/// marking the entries of `order` (numbers below [`MARK`]) as it goes instead of keeping a
/// list of the done ones; `order` is unchanged after.
pub fn permute<T>(v: &mut [T], order: &mut [u32]) {
    debug_assert_eq!(v.len(), order.len());
    debug_assert!(
        order.len() < MARK as usize,
        "slot numbers must stay below MARK"
    );
    for start in 0..v.len() {
        if order[start] & MARK != 0 {
            continue;
        }
        let mut i = start;
        loop {
            let j = order[i] as usize;
            order[i] |= MARK;
            if j == start {
                break;
            }
            v.swap(i, j);
            i = j;
        }
    }
    for o in order.iter_mut() {
        *o &= !MARK;
    }
}

/// Turns the permutation `order` (new -> old) into its inverse (old -> new), in place.
pub fn invert(order: &mut [u32]) {
    debug_assert!(
        order.len() < MARK as usize,
        "slot numbers must stay below MARK"
    );
    for start in 0..order.len() {
        if order[start] & MARK != 0 {
            continue;
        }
        // Along the cycle start -> order[start] -> ...: each entry becomes its predecessor.
        let mut prev = start as u32;
        let mut j = order[start];
        while j as usize != start {
            let next = order[j as usize];
            order[j as usize] = prev | MARK;
            prev = j;
            j = next;
        }
        order[start] = prev | MARK;
    }
    for o in order.iter_mut() {
        *o &= !MARK;
    }
}

/// Field by field, so that `clone_from` reuses the destination's buffers (see
/// `Subvolume`'s `clone_from`).
impl<K: QueueKey> Clone for SlotQueue<K> {
    fn clone(&self) -> Self {
        SlotQueue {
            nodes: self.nodes.clone(),
            heads: self.heads.clone(),
            rate: self.rate,
            len: self.len,
            cur: self.cur,
            min: self.min,
            looked: self.looked,
            passed: self.passed,
            searches: self.searches,
        }
    }

    fn clone_from(&mut self, src: &Self) {
        // Destructured, so that a new field cannot be left out.
        let SlotQueue {
            nodes,
            heads,
            rate,
            len,
            cur,
            min,
            looked,
            passed,
            searches,
        } = self;
        nodes.clone_from(&src.nodes);
        heads.clone_from(&src.heads);
        *rate = src.rate;
        *len = src.len;
        *cur = src.cur;
        *min = src.min;
        *looked = src.looked;
        *passed = src.passed;
        *searches = src.searches;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::BTreeSet;

    fn t(x: f64) -> Time {
        Time::new(x).unwrap()
    }

    /// A [`SlotQueue`] with its own store of keys: the harness the tests drive it through.
    #[derive(Debug)]
    struct KeyedQueue<K: QueueKey = Time> {
        keys: Vec<K>,
        queue: SlotQueue<K>,
    }

    impl<K: QueueKey> Default for KeyedQueue<K> {
        fn default() -> KeyedQueue<K> {
            KeyedQueue {
                keys: Vec::new(),
                queue: SlotQueue::default(),
            }
        }
    }

    impl<K: QueueKey> KeyedQueue<K> {
        /// The earliest key and its slot.
        #[inline]
        fn peek(&self) -> Option<(K, u32)> {
            self.queue.peek()
        }

        /// Slot `k`'s key ([`QueueKey::NONE`] if it has none).
        #[inline]
        fn key(&self, k: u32) -> K {
            self.keys.get(k as usize).copied().unwrap_or(K::NONE)
        }

        /// Sets slot `k`'s key; one at infinite time takes the slot out.
        fn set(&mut self, k: u32, t: K) {
            if self.keys.len() <= k as usize {
                self.keys.resize(k as usize + 1, K::NONE);
            }
            let old = std::mem::replace(&mut self.keys[k as usize], t);
            let keys = &self.keys;
            self.queue.set(k, old, |s| keys[s as usize]);
        }

        /// Renumbers the slots so that new slot `k` is old slot `order[k]`, keeping the keys
        /// ([`permute`]'s order).
        fn reorder(&mut self, order: &mut [u32]) {
            debug_assert!(self.keys[order.len().min(self.keys.len())..]
                .iter()
                .all(|t| t.time().is_infinite()));
            self.keys.resize(order.len(), K::NONE);
            permute(&mut self.keys, order);
            let keys = &self.keys;
            self.queue.renumbered(order.len(), |s| keys[s as usize]);
        }

        fn len(&self) -> usize {
            self.queue.len()
        }
    }

    #[test]
    fn keys_change_in_place_and_pop_in_order() {
        let mut q = KeyedQueue::default();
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
    fn permute_and_invert_in_place_match_a_copy() {
        for order in [
            vec![0u32, 1, 2, 3, 4, 5],
            vec![5, 4, 3, 2, 1, 0],
            vec![1, 2, 3, 4, 5, 0],
            vec![3, 0, 4, 1, 5, 2],
            vec![2, 0, 1, 5, 3, 4],
        ] {
            let old: Vec<u32> = (0..6).map(|k| 10 * k).collect();
            let want: Vec<u32> = order.iter().map(|&o| old[o as usize]).collect();
            let mut v = old.clone();
            let mut o = order.clone();
            permute(&mut v, &mut o);
            assert_eq!(v, want, "order {order:?}");
            assert_eq!(o, order);
            invert(&mut o);
            for (new, &old) in order.iter().enumerate() {
                assert_eq!(o[old as usize], new as u32, "order {order:?}");
            }
        }
    }

    #[test]
    fn reorder_keeps_keys() {
        let mut q = KeyedQueue::default();
        q.set(0, t(3.0));
        q.set(1, t(1.0));
        q.set(2, t(2.0));
        // New slot 2 is old slot 0, and so on (old -> new: 0 -> 2, 1 -> 0, 2 -> 1).
        q.reorder(&mut [1, 2, 0]);
        assert_eq!(q.key(2), t(3.0));
        assert_eq!(q.key(0), t(1.0));
        assert_eq!(q.key(1), t(2.0));
        assert_eq!(q.peek(), Some((t(1.0), 0)));
    }

    /// A key with a second part (as the detector's: event or rebuild).
    #[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
    struct Tagged(Time, bool);

    impl QueueKey for Tagged {
        const NONE: Tagged = Tagged(Time::INFINITY, false);

        fn time(self) -> Time {
            self.0
        }
    }

    /// Keys at one time order by their second part before their slot, and a change of the
    /// second part alone moves the slot.
    #[test]
    fn ties_in_time_order_by_the_key_then_the_slot() {
        let mut q: KeyedQueue<Tagged> = KeyedQueue::default();
        q.set(0, Tagged(t(1.0), true));
        q.set(1, Tagged(t(1.0), false));
        q.set(2, Tagged(t(1.0), true));
        q.set(3, Tagged(t(1.0), false));
        assert_eq!(q.peek(), Some((Tagged(t(1.0), false), 1)));
        q.set(1, Tagged(t(1.0), true));
        assert_eq!(q.peek(), Some((Tagged(t(1.0), false), 3)));
        q.set(3, Tagged(t(1.0), true));
        assert_eq!(q.peek(), Some((Tagged(t(1.0), true), 0)));
        q.set(2, Tagged(t(0.5), true));
        assert_eq!(q.peek(), Some((Tagged(t(0.5), true), 2)));
        q.set(2, Tagged::NONE);
        q.set(0, Tagged::NONE);
        assert_eq!(q.len(), 2);
        assert_eq!(q.peek(), Some((Tagged(t(1.0), true), 1)));
    }

    /// Drives a queue and an ordered set with the same changes, `steps` of them, and checks
    /// after each that the queue's least key is the set's first: `slots(step)` slots are in
    /// play, `key(step, now, r, rnd)` gives a slot its new key (`now` is the latest key
    /// popped; `r` below 0.5 also pops the least), and every `relabel_every` steps the slots
    /// are renumbered (new slot k is old slot (7k + 3) mod n, unless n is a multiple of 7).
    fn agrees_with_an_ordered_set_for<K: QueueKey>(
        seed: u64,
        steps: u32,
        relabel_every: u32,
        slots: impl Fn(u32) -> u32,
        mut key: impl FnMut(u32, f64, f64, &mut dyn FnMut() -> f64) -> K,
    ) {
        let mut q: KeyedQueue<K> = KeyedQueue::default();
        let mut keys: Vec<K> = Vec::new();
        let mut set: BTreeSet<(K, u32)> = BTreeSet::new();
        let mut state = seed;
        let mut rnd = move || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 11) as f64 / (1u64 << 53) as f64
        };
        let mut now = 0.0;
        for step in 0..steps {
            let k = (rnd() * slots(step) as f64) as u32;
            if keys.len() <= k as usize {
                keys.resize(k as usize + 1, K::NONE);
            }
            let r = rnd();
            let new = key(step, now, r, &mut rnd);
            set.remove(&(keys[k as usize], k));
            keys[k as usize] = new;
            if !new.time().is_infinite() {
                set.insert((new, k));
            }
            q.set(k, new);
            assert_eq!(q.peek(), set.first().copied(), "step {step}");
            assert_eq!(q.len(), set.len());
            // Pop the least now and then, as the detector does.
            if r < 0.5 {
                if let Some((least, k)) = q.peek() {
                    now = least.time().as_f64().max(now);
                    set.remove(&(least, k));
                    keys[k as usize] = K::NONE;
                    q.set(k, K::NONE);
                    assert_eq!(q.peek(), set.first().copied(), "pop at {step}");
                }
            }
            if step % relabel_every == relabel_every - 1 {
                let n = keys.len() as u32;
                if n % 7 != 0 {
                    let mut order: Vec<u32> = (0..n).map(|k| (k * 7 + 3) % n).collect();
                    keys = order.iter().map(|&o| keys[o as usize]).collect();
                    set = keys
                        .iter()
                        .enumerate()
                        .filter(|(_, key)| !key.time().is_infinite())
                        .map(|(k, &key)| (key, k as u32))
                        .collect();
                    q.reorder(&mut order);
                    assert_eq!(q.peek(), set.first().copied(), "relabel at {step}");
                }
            }
        }
    }

    /// Changes made in batches through [`SlotQueue::set_many`] (each slot once a batch,
    /// its old key beside it), with pops of the least between batches, give the least key
    /// of an ordered set after every batch: when the batch moves the least slot and when it
    /// does not, through bucket resizes.
    #[test]
    fn batches_of_changes_agree_with_an_ordered_set() {
        let mut keys: Vec<Time> = vec![Time::INFINITY; 2000];
        let mut q: SlotQueue<Time> = SlotQueue::default();
        let mut set: BTreeSet<(Time, u32)> = BTreeSet::new();
        let mut state = 0x853c_49e6_748f_ea9bu64;
        let mut rnd = move || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 11) as f64 / (1u64 << 53) as f64
        };
        let mut now = 0.0;
        let mut moved_least = 0;
        for batch in 0..20_000u32 {
            // Few slots at first (the buckets grow), all of them later.
            let slots = if batch < 2000 { 40 } else { 2000 };
            let mut changed: Vec<(u32, Time)> = Vec::new();
            for _ in 0..1 + (rnd() * 6.0) as usize {
                let k = (rnd() * slots as f64) as u32;
                if changed.iter().any(|c| c.0 == k) {
                    continue;
                }
                let old = keys[k as usize];
                // Several changes to one slot in a batch: only the last counts.
                for _ in 0..1 + (rnd() * 3.0) as usize {
                    keys[k as usize] = if rnd() < 0.2 {
                        Time::INFINITY
                    } else {
                        t(now + rnd() * 3.0)
                    };
                }
                set.remove(&(old, k));
                if keys[k as usize].is_finite() {
                    set.insert((keys[k as usize], k));
                }
                moved_least += q.peek().is_some_and(|m| m.1 == k) as u32;
                changed.push((k, old));
            }
            q.set_many(&changed, |s| keys[s as usize]);
            assert_eq!(q.peek(), set.first().copied(), "batch {batch}");
            assert_eq!(q.len(), set.len());
            if let Some((least, k)) = q.peek() {
                now = least.as_f64();
                set.remove(&(least, k));
                keys[k as usize] = Time::INFINITY;
                q.set(k, least, |s| keys[s as usize]);
                assert_eq!(q.peek(), set.first().copied(), "pop after {batch}");
            }
        }
        assert!(
            moved_least > 100,
            "the batches moved the least slot {moved_least} times"
        );
    }

    /// A two-part key, with most keys tied in time (a few distinct times, each crowding a
    /// bucket), and relabelling.
    #[test]
    fn a_two_part_key_agrees_with_an_ordered_set() {
        agrees_with_an_ordered_set_for(
            0x2545_f491_4f6c_dd1d,
            60_000,
            20_000,
            |_| 500,
            |_, now, r, rnd| {
                if r < 0.15 {
                    Tagged::NONE
                } else {
                    Tagged(t(now + (rnd() * 4.0).floor() * 0.25), rnd() < 0.5)
                }
            },
        );
    }

    /// Through growth, shrinking, ties, clustered and far keys, large times and relabelling.
    #[test]
    fn agrees_with_an_ordered_set() {
        let phase = |step: u32| (step / 20_000) % 5;
        agrees_with_an_ordered_set_for(
            0x9e37_79b9_7f4a_7c15,
            200_000,
            50_000,
            |step| if phase(step) == 2 { 50 } else { 3000 },
            |step, now, r, rnd| match phase(step) {
                _ if r < 0.2 => Time::INFINITY,
                3 => t(1e9 + now + (r * 4.0).floor() * 1e-3),
                4 if r > 0.9 => t(now + 1e6 * r),
                _ => t(now + rnd() * 3.0),
            },
        );
    }
}
