//! The periodic-image rule of pair predictions, with its per-axis constants computed once
//! (the neighbour scan applies it to every candidate pair). `World::separation_in_image`
//! and `World::other_images` are this rule; walled and spherical spaces have no images.

use glam::DVec3;

use super::world::Space;

/// Per-axis constants of the image rule: on an axis without images both bounds are
/// infinite, so no comparison ever shifts along it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Images {
    size: DVec3,
    /// Half the box: a separation beyond it is nearer through another image.
    half: DVec3,
    /// Half the box less two interaction distances: a separation beyond it may meet
    /// through the next-nearest image first.
    near: DVec3,
}

impl Images {
    pub fn new(space: &Space, reach: f64) -> Images {
        let mut im = Images {
            size: DVec3::ONE,
            half: DVec3::INFINITY,
            near: DVec3::INFINITY,
        };
        if let Space::Box { size, periodic } = *space {
            im.size = size;
            for a in 0..3 {
                if periodic[a] {
                    im.half[a] = 0.5 * size[a];
                    im.near[a] = 0.5 * size[a] - 2.0 * reach;
                }
            }
        }
        im
    }

    /// Separation x_j − x_i evaluated at a reference time (`raw_ref`, unwrapped), taken in
    /// the periodic image that is nearest at the current time (`raw_now`). Predictions use
    /// it: the image that matters is the one the pair is near now, while the reference-time
    /// value keeps the bits independent of when the prediction is made.
    #[inline(always)]
    pub fn separation_in_image(&self, raw_ref: DVec3, raw_now: DVec3) -> DVec3 {
        let mut d = raw_ref;
        // Nearly always within half a box: one vector comparison first, instead of
        // calling `round` (a library call on the hot path) or six scalar tests.
        if !raw_now.abs().cmpgt(self.half).any() {
            return d;
        }
        if raw_now.x > self.half.x || raw_now.x < -self.half.x {
            d.x -= self.size.x * (raw_now.x / self.size.x).round();
        }
        if raw_now.y > self.half.y || raw_now.y < -self.half.y {
            d.y -= self.size.y * (raw_now.y / self.size.y).round();
        }
        if raw_now.z > self.half.z || raw_now.z < -self.half.z {
            d.z -= self.size.z * (raw_now.z / self.size.z).round();
        }
        d
    }

    /// Whether every pair separated by at most `span` along each axis (nearest image) is
    /// far from every other image, so that [`Self::other_images`] is `None` for it.
    pub fn only_nearest_within(&self, span: DVec3) -> bool {
        span.cmplt(self.near).all()
    }

    /// For a pair separated by `sep_now` (nearest image), the shift to the next-nearest
    /// image along each periodic axis where that image is within two interaction
    /// distances of being as near (0 elsewhere); `None` if there is no such axis. In small
    /// boxes a pair can meet through that image before either particle builds its
    /// neighbour list again and is predicted again.
    #[inline(always)]
    pub fn other_images(&self, sep_now: DVec3) -> Option<[f64; 3]> {
        let far = sep_now.abs().cmpgt(self.near);
        if !far.any() {
            return None;
        }
        let mut s = [0.0; 3];
        for (a, s) in s.iter_mut().enumerate() {
            if far.test(a) {
                *s = -self.size[a].copysign(sep_now[a]);
            }
        }
        Some(s)
    }
}
