//! A spatial hash for building scenes: finds placed particles near a point, with periodic
//! wrap, in time linear in the number of particles.

use std::collections::HashMap;

use glam::DVec3;

use crate::tps::world::World;

pub struct NeighbourHash {
    cell: DVec3,
    dims: [i64; 3],
    periodic: [bool; 3],
    cells: HashMap<[i64; 3], Vec<usize>>,
}

impl NeighbourHash {
    /// Cells at least `min_cell` wide; on periodic axes they tile the box exactly.
    pub fn new(world: &World, min_cell: f64) -> NeighbourHash {
        let len = world.space.box_len();
        let periodic = world.space.periodic();
        let min_cell = min_cell.max(1e-9);
        let dims: [i64; 3] = std::array::from_fn(|a| ((len[a] / min_cell).floor() as i64).max(1));
        let cell = DVec3::from_array(std::array::from_fn(|a| {
            if periodic[a] {
                len[a] / dims[a] as f64
            } else {
                min_cell
            }
        }));
        NeighbourHash {
            cell,
            dims,
            periodic,
            cells: HashMap::new(),
        }
    }

    fn key(&self, x: DVec3) -> [i64; 3] {
        std::array::from_fn(|a| {
            // Clamped so that the neighbouring cells' keys (k ± 1) cannot overflow in a box
            // of 1e300; clamping merges far cells but never separates neighbours.
            let k = ((x[a] / self.cell[a]).floor() as i64).clamp(-(1 << 60), 1 << 60);
            if self.periodic[a] {
                k.rem_euclid(self.dims[a])
            } else {
                k
            }
        })
    }

    /// Files item `i` at (wrapped) position `x`.
    pub fn insert(&mut self, i: usize, x: DVec3) {
        let k = self.key(x);
        self.cells.entry(k).or_default().push(i);
    }

    /// Calls `f` for every filed item in the 27 cells around `x`, each once.
    pub fn for_near(&self, x: DVec3, mut f: impl FnMut(usize) -> bool) {
        let c = self.key(x);
        let mut seen: [[i64; 3]; 27] = [[i64::MIN; 3]; 27];
        let mut n = 0;
        for dz in -1..=1 {
            for dy in -1..=1 {
                for dx in -1..=1 {
                    let mut q = [c[0] + dx, c[1] + dy, c[2] + dz];
                    for ((qa, &p), &d) in q.iter_mut().zip(&self.periodic).zip(&self.dims) {
                        if p {
                            *qa = qa.rem_euclid(d);
                        }
                    }
                    if seen[..n].contains(&q) {
                        continue;
                    }
                    seen[n] = q;
                    n += 1;
                    for &j in self.cells.get(&q).map(Vec::as_slice).unwrap_or(&[]) {
                        if !f(j) {
                            return;
                        }
                    }
                }
            }
        }
    }
}
