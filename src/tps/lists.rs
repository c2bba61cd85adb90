//! The detector's neighbour lists, one per particle slot, each in a block of fixed size: a
//! slot's list is one contiguous read with no pointer to follow, and building it again
//! allocates nothing. The rare list longer than its block keeps the rest apart, so a
//! vesicle among many synapsin heads costs only itself more.
//!
//! A list behaves as a `Vec<u32>` would: pushed at its end, an entry removed by moving the
//! last one into its place. Its order is that sequence's, the block's entries first.

use std::collections::HashMap;

/// Slots in a list's block: a dense gas's lists hold about a dozen.
pub const BLOCK: usize = 16;

#[derive(Clone, Debug, Default)]
pub struct NeighbourLists {
    blocks: Vec<[u32; BLOCK]>,
    len: Vec<u32>,
    /// The entries past `BLOCK`, by slot, for the lists that have any.
    spill: HashMap<u32, Vec<u32>>,
}

impl NeighbourLists {
    pub fn with_capacity(n: usize) -> NeighbourLists {
        NeighbourLists {
            blocks: Vec::with_capacity(n),
            len: Vec::with_capacity(n),
            spill: HashMap::new(),
        }
    }

    /// Adds an empty list for a new slot (numbered as the lists so far).
    pub fn push_slot(&mut self) {
        self.blocks.push([0; BLOCK]);
        self.len.push(0);
    }

    pub fn len(&self, k: u32) -> usize {
        self.len[k as usize] as usize
    }

    /// Slot `k`'s list, in two parts (the second empty unless the list outgrew its block).
    #[inline(always)]
    pub fn parts(&self, k: u32) -> (&[u32], &[u32]) {
        let n = self.len(k);
        if n <= BLOCK {
            (&self.blocks[k as usize][..n], &[])
        } else {
            (&self.blocks[k as usize], self.spilled(k))
        }
    }

    #[inline(never)]
    fn spilled(&self, k: u32) -> &[u32] {
        &self.spill[&k]
    }

    /// Appends slot `k`'s list to `out`.
    pub fn copy_into(&self, k: u32, out: &mut Vec<u32>) {
        let (a, b) = self.parts(k);
        out.extend_from_slice(a);
        out.extend_from_slice(b);
    }

    #[inline(always)]
    pub fn push(&mut self, k: u32, q: u32) {
        let n = self.len(k);
        if n < BLOCK {
            self.blocks[k as usize][n] = q;
        } else {
            self.spill.entry(k).or_default().push(q);
        }
        self.len[k as usize] += 1;
    }

    /// Takes the first `q` out of slot `k`'s list, the last entry taking its place; false
    /// if the list holds no `q`.
    #[inline]
    pub fn remove(&mut self, k: u32, q: u32) -> bool {
        let n = self.len(k);
        if n <= BLOCK {
            let block = &mut self.blocks[k as usize];
            let Some(pos) = block[..n].iter().position(|&x| x == q) else {
                return false;
            };
            block[pos] = block[n - 1];
            self.len[k as usize] -= 1;
            return true;
        }
        self.remove_spilled(k, q)
    }

    /// [`Self::remove`] from a list past its block.
    #[inline(never)]
    fn remove_spilled(&mut self, k: u32, q: u32) -> bool {
        let n = self.len(k);
        let (a, b) = self.parts(k);
        let Some(pos) = a
            .iter()
            .position(|&x| x == q)
            .or_else(|| b.iter().position(|&x| x == q).map(|p| p + BLOCK))
        else {
            return false;
        };
        let last = if n > BLOCK {
            let spill = self.spill.get_mut(&k).expect("a list past its block");
            let last = spill.pop().expect("a list past its block");
            if spill.is_empty() {
                self.spill.remove(&k);
            }
            last
        } else {
            self.blocks[k as usize][n - 1]
        };
        if pos < n - 1 {
            if pos < BLOCK {
                self.blocks[k as usize][pos] = last;
            } else {
                self.spill.get_mut(&k).expect("a list past its block")[pos - BLOCK] = last;
            }
        }
        self.len[k as usize] -= 1;
        true
    }

    pub fn clear(&mut self, k: u32) {
        if self.len(k) > BLOCK {
            self.spill.remove(&k);
        }
        self.len[k as usize] = 0;
    }

    /// Slot `k`'s list becomes `list`.
    pub fn set(&mut self, k: u32, list: &[u32]) {
        self.clear(k);
        let (a, b) = list.split_at(list.len().min(BLOCK));
        self.blocks[k as usize][..a.len()].copy_from_slice(a);
        if !b.is_empty() {
            self.spill.insert(k, b.to_vec());
        }
        self.len[k as usize] = list.len() as u32;
    }

    /// Renumbers the slots, first moving the lists: new slot `k`'s list is old slot
    /// `order[k]`'s ([`super::queue::permute`]'s order). [`Self::rename`] must follow.
    pub fn permute(&mut self, order: &mut [u32]) {
        super::queue::permute(&mut self.blocks, order);
        super::queue::permute(&mut self.len, order);
    }

    /// Renumbers the slots, second renaming the entries (and the slots whose lists
    /// outgrew their blocks) by `map`, old slot -> new slot.
    pub fn rename(&mut self, map: impl Fn(u32) -> u32) {
        for (block, &n) in self.blocks.iter_mut().zip(&self.len) {
            for q in &mut block[..(n as usize).min(BLOCK)] {
                *q = map(*q);
            }
        }
        self.spill = std::mem::take(&mut self.spill)
            .into_iter()
            .map(|(k, v)| (map(k), v.into_iter().map(&map).collect()))
            .collect();
    }

    /// Like `clone_from`, into the destination's buffers.
    pub fn copy_from(&mut self, src: &NeighbourLists) {
        self.blocks.clone_from(&src.blocks);
        self.len.clone_from(&src.len);
        self.spill.clone_from(&src.spill);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn list(l: &NeighbourLists, k: u32) -> Vec<u32> {
        let mut v = Vec::new();
        l.copy_into(k, &mut v);
        v
    }

    /// Pushes and removes across the block's end give what a `Vec` with `swap_remove`
    /// gives, entry for entry and in order, and a list that shrinks back into its block
    /// keeps nothing apart.
    #[test]
    fn behaves_as_a_vec_with_swap_remove() {
        let mut l = NeighbourLists::default();
        l.push_slot();
        l.push_slot();
        let mut v: Vec<u32> = Vec::new();
        let mut state = 0x2545_f491u64;
        let mut rnd = |m: u64| {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state % m) as u32
        };
        for step in 0..20_000 {
            if rnd(3) > 0 && v.len() < 3 * BLOCK {
                let q = rnd(60);
                v.push(q);
                l.push(1, q);
            } else {
                let q = rnd(60);
                let had = v.iter().position(|&x| x == q).map(|p| v.swap_remove(p));
                assert_eq!(l.remove(1, q), had.is_some(), "step {step}");
            }
            assert_eq!(list(&l, 1), v, "step {step}");
            assert_eq!(l.spill.is_empty(), v.len() <= BLOCK, "step {step}");
        }
        assert_eq!(l.len(0), 0);
    }

    #[test]
    fn set_and_renumber_keep_each_list_with_its_slot() {
        let mut l = NeighbourLists::default();
        for _ in 0..3 {
            l.push_slot();
        }
        let long: Vec<u32> = (0..BLOCK as u32 + 5).map(|q| q % 3).collect();
        l.set(0, &[1, 2]);
        l.set(1, &long);
        l.set(2, &[0]);
        // New slot k is old slot order[k]; old -> new is 0 -> 2, 1 -> 0, 2 -> 1.
        let map = [2u32, 0, 1];
        l.permute(&mut [1, 2, 0]);
        l.rename(|q| map[q as usize]);
        assert_eq!(list(&l, 2), vec![0, 1]);
        let renamed: Vec<u32> = long.iter().map(|&q| map[q as usize]).collect();
        assert_eq!(list(&l, 0), renamed);
        assert_eq!(list(&l, 1), vec![2]);
        l.set(0, &[7]);
        assert!(l.spill.is_empty());
        assert_eq!(list(&l, 0), vec![7]);
    }
}
