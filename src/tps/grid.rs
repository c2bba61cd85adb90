//! The cell grid inside a subvolume: cubic-ish cells at least as wide as the largest
//! interaction distance, so that every partner within reach sits in one of 27 cells.

use glam::DVec3;

use super::msg::NONE;

/// `c.rem_euclid(dims)`, with the division only for a coordinate outside the grid.
#[inline]
fn wrap_coord(c: i32, dims: i32) -> i32 {
    if (0..dims).contains(&c) {
        c
    } else {
        c.rem_euclid(dims)
    }
}

/// A regular grid over `[0, extent)` in a subvolume's local frame, wrapped on periodic axes.
#[derive(Debug)]
pub struct CellGrid {
    pub cell: DVec3,
    pub dims: [i32; 3],
    pub wrap: [bool; 3],
    heads: Vec<u32>,
}

/// Field by field, so that `clone_from` (a sector's fork into last window's spare) writes
/// into the destination's heads instead of allocating new ones.
impl Clone for CellGrid {
    fn clone(&self) -> Self {
        CellGrid {
            cell: self.cell,
            dims: self.dims,
            wrap: self.wrap,
            heads: self.heads.clone(),
        }
    }

    fn clone_from(&mut self, src: &Self) {
        self.cell = src.cell;
        self.dims = src.dims;
        self.wrap = src.wrap;
        self.heads.clone_from(&src.heads);
    }
}

impl CellGrid {
    /// A grid over `extent` with cells no narrower than `min_cell` (and at most `max_cells`
    /// cells in all, so that tiny reach in a big space does not exhaust memory).
    pub fn new(extent: DVec3, min_cell: f64, wrap: [bool; 3], max_cells: usize) -> CellGrid {
        let mut width = min_cell.max(1e-300);
        loop {
            let dims: [i32; 3] = std::array::from_fn(|a| {
                ((extent[a] / width).floor() as i64).clamp(1, 1 << 20) as i32
            });
            let total = dims.iter().map(|&d| d as usize).product::<usize>();
            if total <= max_cells.max(1) {
                let cell = DVec3::new(
                    extent.x / dims[0] as f64,
                    extent.y / dims[1] as f64,
                    extent.z / dims[2] as f64,
                );
                return CellGrid {
                    cell,
                    dims,
                    wrap,
                    heads: vec![NONE; total],
                };
            }
            width *= 1.25;
        }
    }

    /// Cell coordinates of a local position, unwrapped (may lie outside `[0, dims)` on a
    /// wrapped axis; clamped into the grid on others).
    #[inline]
    pub fn coords(&self, p: DVec3) -> [i32; 3] {
        std::array::from_fn(|a| {
            let c = crate::devs::time::floor(p[a] / self.cell[a]);
            let c = if c.is_finite() {
                c.clamp(-1e9, 1e9) as i32
            } else {
                0
            };
            if self.wrap[a] {
                c
            } else {
                c.clamp(0, self.dims[a] - 1)
            }
        })
    }

    /// Flat index of (unwrapped) cell coordinates.
    #[inline]
    pub fn index(&self, c: [i32; 3]) -> usize {
        let w = |a: usize| wrap_coord(c[a], self.dims[a]) as usize;
        (w(2) * self.dims[1] as usize + w(1)) * self.dims[0] as usize + w(0)
    }

    #[inline]
    pub fn head(&self, cell: usize) -> u32 {
        self.heads[cell]
    }

    #[inline]
    pub fn set_head(&mut self, cell: usize, slot: u32) {
        self.heads[cell] = slot;
    }

    /// The distinct flat indices of the cells around `c` (27, fewer when an axis is short),
    /// z outermost, x innermost.
    #[inline]
    pub fn neighbours(&self, c: [i32; 3], out: &mut [usize; 27]) -> usize {
        let (xs, nx) = self.around(c, 0);
        let (ys, ny) = self.around(c, 1);
        let (zs, nz) = self.around(c, 2);
        let (dx, dy) = (self.dims[0] as usize, self.dims[1] as usize);
        if (nx, ny, nz) == (3, 3, 3) {
            // The common case, with fixed trip counts the compiler unrolls.
            for (iz, &z) in zs.iter().enumerate() {
                for (iy, &y) in ys.iter().enumerate() {
                    let row = (z * dy + y) * dx;
                    for (ix, &x) in xs.iter().enumerate() {
                        out[(iz * 3 + iy) * 3 + ix] = row + x;
                    }
                }
            }
            return 27;
        }
        let mut n = 0;
        for &z in &zs[..nz] {
            for &y in &ys[..ny] {
                let row = (z * dy + y) * dx;
                for &x in &xs[..nx] {
                    out[n] = row + x;
                    n += 1;
                }
            }
        }
        n
    }

    /// The distinct wrapped coordinates next to `c` along axis `a` (itself included), in
    /// increasing offset order, and how many there are.
    #[inline(always)]
    fn around(&self, c: [i32; 3], a: usize) -> ([usize; 3], usize) {
        let dims = self.dims[a];
        let (lo, hi) = if self.wrap[a] {
            match dims {
                1 => (0, 0),
                2 => (0, 1),
                _ => (-1, 1),
            }
        } else {
            (
                if c[a] > 0 { -1 } else { 0 },
                if c[a] < dims - 1 { 1 } else { 0 },
            )
        };
        // One division at most: the neighbours of a wrapped coordinate are one step
        // either way, wrapped by a comparison.
        let base = wrap_coord(c[a], dims);
        let mut w = [0usize; 3];
        let mut n = 0;
        for d in lo..=hi {
            let v = base + d;
            w[n] = if v < 0 {
                v + dims
            } else if v >= dims {
                v - dims
            } else {
                v
            } as usize;
            n += 1;
        }
        (w, n)
    }

    /// When a point at local `p` moving at `v` leaves cell `c`: (time, axis, +1/−1), or
    /// `None` if it never does (at rest, or at the edge of an unwrapped grid).
    #[inline]
    pub fn exit(&self, c: [i32; 3], p: DVec3, v: DVec3) -> Option<(f64, usize, i32)> {
        let mut best: Option<(f64, usize, i32)> = None;
        for a in 0..3 {
            let (t, dir) = if v[a] > 0.0 {
                if !self.wrap[a] && c[a] >= self.dims[a] - 1 {
                    continue;
                }
                (((c[a] + 1) as f64 * self.cell[a] - p[a]) / v[a], 1)
            } else if v[a] < 0.0 {
                if !self.wrap[a] && c[a] <= 0 {
                    continue;
                }
                ((c[a] as f64 * self.cell[a] - p[a]) / v[a], -1)
            } else {
                continue;
            };
            let t = t.max(0.0);
            if best.map_or(true, |b| t < b.0) {
                best = Some((t, a, dir));
            }
        }
        best
    }
}

impl CellGrid {
    /// This grid with every cell cut into `k`³ equal cells (`k` along each axis), so that
    /// fine cell `c` lies in coarse cell `c.div_euclid(k)`.
    pub fn refined(&self, k: i32) -> CellGrid {
        let dims = self.dims.map(|d| d * k);
        let total = dims.iter().map(|&d| d as usize).product::<usize>();
        CellGrid {
            cell: self.cell / k as f64,
            dims,
            wrap: self.wrap,
            heads: vec![NONE; total],
        }
    }

    /// A grid of exactly `dims` cells over `extent` (the tracker's lattice of subvolumes).
    pub fn lattice(extent: DVec3, dims: [usize; 3], wrap: [bool; 3]) -> CellGrid {
        let d = dims.map(|d| d as i32);
        CellGrid {
            cell: DVec3::new(
                extent.x / dims[0] as f64,
                extent.y / dims[1] as f64,
                extent.z / dims[2] as f64,
            ),
            dims: d,
            wrap,
            heads: Vec::new(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn neighbours_wrap_like_rem_euclid() {
        let g = CellGrid::new(DVec3::new(5.0, 2.0, 1.0), 1.0, [true, true, true], 1000);
        for c in [[0, 0, 0], [4, 1, 0], [-1, 3, 7], [9, -6, -1]] {
            let mut out = [0usize; 27];
            let n = g.neighbours(c, &mut out);
            let mut want = Vec::new();
            for dz in -1..=1 {
                for dy in -1..=1 {
                    for dx in -1..=1 {
                        want.push(g.index([c[0] + dx, c[1] + dy, c[2] + dz]));
                    }
                }
            }
            want.sort_unstable();
            want.dedup();
            let mut got = out[..n].to_vec();
            got.sort_unstable();
            assert_eq!(got, want, "around {c:?}");
        }
    }
}
