//! Neighbourhoods of a cell: the offsets of the cells its local rule reads.
//!
//! Von Neumann (|dx| + |dy| <= r), Moore (max(|dx|, |dy|) <= r), or any list of offsets.
//! The cell itself, offset (0, 0), is always a member: a cell whose own state changed is
//! evaluated again, as every cell whose neighbourhood changed is.

use std::fmt;

/// A neighbourhood as its offsets, (0, 0) first, then in the order given (or row by row).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Neighbourhood {
    offsets: Vec<(i32, i32)>,
    radius: i32,
}

/// A neighbourhood that cannot be built.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct NeighbourhoodError(pub String);

impl fmt::Display for NeighbourhoodError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for NeighbourhoodError {}

/// The largest radius a neighbourhood may have: a cell reads at most 33 x 33 cells.
pub const MAX_RADIUS: i32 = 16;

impl Neighbourhood {
    /// The cells within Manhattan distance `r` (r = 1: the cell and its four neighbours).
    pub fn von_neumann(r: i32) -> Result<Self, NeighbourhoodError> {
        Self::check_radius(r)?;
        Self::from_filter(r, |dx, dy| dx.abs() + dy.abs() <= r)
    }

    /// The cells within Chebyshev distance `r` (r = 1: the 3 x 3 block).
    pub fn moore(r: i32) -> Result<Self, NeighbourhoodError> {
        Self::check_radius(r)?;
        Self::from_filter(r, |_, _| true)
    }

    /// Any offsets (duplicates are an error); (0, 0) is added if missing.
    pub fn offsets(list: &[(i32, i32)]) -> Result<Self, NeighbourhoodError> {
        let mut offsets = vec![(0, 0)];
        for &(dx, dy) in list {
            if dx.abs() > MAX_RADIUS || dy.abs() > MAX_RADIUS {
                return Err(NeighbourhoodError(format!(
                    "offset ({dx}, {dy}) is beyond the largest radius, {MAX_RADIUS}"
                )));
            }
            if (dx, dy) == (0, 0) {
                continue;
            }
            if offsets.contains(&(dx, dy)) {
                return Err(NeighbourhoodError(format!(
                    "offset ({dx}, {dy}) is listed twice"
                )));
            }
            offsets.push((dx, dy));
        }
        let radius = offsets
            .iter()
            .map(|&(dx, dy)| dx.abs().max(dy.abs()))
            .max()
            .unwrap_or(0);
        Ok(Neighbourhood { offsets, radius })
    }

    fn check_radius(r: i32) -> Result<(), NeighbourhoodError> {
        if !(1..=MAX_RADIUS).contains(&r) {
            return Err(NeighbourhoodError(format!(
                "radius {r} is outside 1..={MAX_RADIUS}"
            )));
        }
        Ok(())
    }

    fn from_filter(r: i32, keep: impl Fn(i32, i32) -> bool) -> Result<Self, NeighbourhoodError> {
        let mut list = Vec::new();
        for dy in -r..=r {
            for dx in -r..=r {
                if keep(dx, dy) {
                    list.push((dx, dy));
                }
            }
        }
        Self::offsets(&list)
    }

    /// The offsets, (0, 0) first.
    pub fn list(&self) -> &[(i32, i32)] {
        &self.offsets
    }

    /// The largest |dx| or |dy|: how far a cell's reads reach.
    pub fn radius(&self) -> i32 {
        self.radius
    }

    pub fn len(&self) -> usize {
        self.offsets.len()
    }

    pub fn is_empty(&self) -> bool {
        self.offsets.is_empty()
    }

    /// The index of an offset in [`Self::list`], if it is a member.
    pub fn index_of(&self, dx: i32, dy: i32) -> Option<usize> {
        self.offsets.iter().position(|&o| o == (dx, dy))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shapes_have_the_textbook_sizes() {
        assert_eq!(Neighbourhood::von_neumann(1).unwrap().len(), 5);
        assert_eq!(Neighbourhood::moore(1).unwrap().len(), 9);
        assert_eq!(Neighbourhood::von_neumann(2).unwrap().len(), 13);
        assert_eq!(Neighbourhood::moore(2).unwrap().len(), 25);
        let n = Neighbourhood::offsets(&[(2, 0), (-1, 1)]).unwrap();
        assert_eq!(n.list(), &[(0, 0), (2, 0), (-1, 1)]);
        assert_eq!(n.radius(), 2);
        assert!(Neighbourhood::offsets(&[(1, 0), (1, 0)]).is_err());
        assert!(Neighbourhood::moore(0).is_err());
    }
}
