//! Simulated time: a totally ordered value with `+inf` for passive models, precise far from 0.
//!
//! A `Time` is an integer epoch plus an `f64` offset in `[0, 1)`. The epoch is `floor(t)`, a
//! pure function of the instant, so every path (sequential, parallel, resumed) holds the same
//! bits for the same instant. At t = 1e9 an `f64` alone has a spacing of 1.2e-7; here the
//! spacing is that of the offset, about 1e-16, so events 1e-6 apart stay distinct and exact.

use std::cmp::Ordering;
use std::fmt;

/// `x.floor()`, bit for bit (signed zeros, infinities and NaN included), without the
/// library call that `f64::floor` is on targets without SSE4.1: event times, calendar
/// buckets and cell coordinates take one on every prediction.
#[inline]
pub fn floor(x: f64) -> f64 {
    // Beyond 2^52 every f64 is an integer (and so are the infinities); NaN goes this way.
    if x.is_nan() || x.abs() >= 4_503_599_627_370_496.0 {
        return x;
    }
    let t = x as i64 as f64;
    if t > x {
        t - 1.0
    } else if t == 0.0 {
        // x in [0, 1) gives +0, and -0 stays -0, as floor does.
        0.0f64.copysign(x)
    } else {
        t
    }
}

/// An instant of simulated time. `Time::INFINITY` is later than every finite instant.
///
/// Deserialising checks what every constructor keeps (see [`Time::from_raw_parts`]): the
/// order compares the offset's bits, which is the order of times only for offsets in
/// `[0, 1)`.
#[derive(Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
#[serde(try_from = "RawTime")]
pub struct Time {
    epoch: i64,
    offset: f64,
}

/// A time's two fields as stored, before they are checked.
#[derive(serde::Deserialize)]
struct RawTime {
    epoch: i64,
    offset: f64,
}

impl TryFrom<RawTime> for Time {
    type Error = String;

    fn try_from(r: RawTime) -> Result<Time, String> {
        Time::from_raw_parts(r.epoch, r.offset).ok_or_else(|| {
            format!(
                "epoch {} with offset {:e} is not a time (the offset must lie in [0, 1), and be 0 at infinity)",
                r.epoch, r.offset
            )
        })
    }
}

/// Why a number cannot be a time.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TimeError {
    NaN,
    Negative,
    TooLarge,
}

impl fmt::Display for TimeError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            TimeError::NaN => write!(f, "time is NaN"),
            TimeError::Negative => write!(f, "time is negative"),
            TimeError::TooLarge => write!(f, "time is beyond 2^62"),
        }
    }
}

impl std::error::Error for TimeError {}

/// Epochs beyond this are treated as infinity; it keeps epoch arithmetic far from overflow.
const MAX_EPOCH: i64 = 1 << 62;

impl Time {
    pub const ZERO: Time = Time {
        epoch: 0,
        offset: 0.0,
    };
    pub const INFINITY: Time = Time {
        epoch: i64::MAX,
        offset: 0.0,
    };

    /// Converts a finite non-negative number (or `+inf`) into a time; NaN is rejected here,
    /// where it would enter the simulation.
    pub fn new(t: f64) -> Result<Time, TimeError> {
        if t.is_nan() {
            return Err(TimeError::NaN);
        }
        if t < 0.0 {
            return Err(TimeError::Negative);
        }
        if t == f64::INFINITY {
            return Ok(Time::INFINITY);
        }
        let whole = floor(t);
        if whole >= MAX_EPOCH as f64 {
            return Err(TimeError::TooLarge);
        }
        Ok(Time {
            epoch: whole as i64,
            offset: t - whole,
        })
    }

    /// Builds a time from its two parts, normalising the offset into `[0, 1)`.
    pub fn from_parts(epoch: i64, offset: f64) -> Time {
        Time { epoch, offset: 0.0 }.plus(offset)
    }

    pub fn epoch(self) -> i64 {
        self.epoch
    }

    pub fn offset(self) -> f64 {
        self.offset
    }

    pub fn is_infinite(self) -> bool {
        self.epoch == i64::MAX
    }

    pub fn is_finite(self) -> bool {
        !self.is_infinite()
    }

    /// The nearest `f64` (loses the offset's digits far from 0; for display and statistics).
    pub fn as_f64(self) -> f64 {
        if self.is_infinite() {
            f64::INFINITY
        } else {
            self.epoch as f64 + self.offset
        }
    }

    /// `self + d` for a duration `d >= 0` (NaN and negative durations are caller bugs and
    /// are treated as 0 so that time never runs backwards). `+inf` gives `Time::INFINITY`.
    #[inline]
    pub fn plus(self, d: f64) -> Time {
        if self.is_infinite() || d == f64::INFINITY {
            return Time::INFINITY;
        }
        let d = if d > 0.0 { d } else { 0.0 };
        let s = self.offset + d;
        if s < 1.0 {
            return Time {
                epoch: self.epoch,
                offset: s,
            };
        }
        let whole = floor(s);
        if whole >= MAX_EPOCH as f64 || self.epoch >= MAX_EPOCH - whole as i64 {
            return Time::INFINITY;
        }
        let offset = s - whole;
        // `s - whole` can round up to 1.0 when `s` is just below an integer.
        if offset >= 1.0 {
            Time {
                epoch: self.epoch + whole as i64 + 1,
                offset: 0.0,
            }
        } else {
            Time {
                epoch: self.epoch + whole as i64,
                offset,
            }
        }
    }

    /// The earliest instant after `self`: the boundary "just after" an instant, so that
    /// "every event before `t.next_up()`" means "every event up to and including `t`".
    pub fn next_up(self) -> Time {
        if self.is_infinite() {
            return self;
        }
        // The offset is finite and non-negative, so the next float is one more in its bits.
        let next = f64::from_bits(self.offset.to_bits() + 1);
        if next < 1.0 {
            Time {
                epoch: self.epoch,
                offset: next,
            }
        } else {
            Time {
                epoch: self.epoch + 1,
                offset: 0.0,
            }
        }
    }

    /// `self - earlier` as a duration; `+inf` if `self` is infinite and `earlier` is not.
    #[inline]
    pub fn since(self, earlier: Time) -> f64 {
        if self.epoch == earlier.epoch {
            // The bits of the general form below: offsets are never -0, so their difference
            // is not -0 and 0.0 + it is itself (two infinities give 0 either way). The
            // neighbour scan takes this branch for nearly every candidate.
            return self.offset - earlier.offset;
        }
        if self.is_infinite() {
            return if earlier.is_infinite() {
                0.0
            } else {
                f64::INFINITY
            };
        }
        (self.epoch - earlier.epoch) as f64 + (self.offset - earlier.offset)
    }

    /// The bits that identify this instant in traces: epoch then offset, little-endian.
    pub fn to_le_bytes(self) -> [u8; 16] {
        let mut b = [0u8; 16];
        b[..8].copy_from_slice(&self.epoch.to_le_bytes());
        b[8..].copy_from_slice(&self.offset.to_bits().to_le_bytes());
        b
    }

    /// Inverse of [`Time::to_le_bytes`]; `None` if the bytes are not a normalised time.
    pub fn from_le_bytes(b: [u8; 16]) -> Option<Time> {
        let epoch = i64::from_le_bytes(b[..8].try_into().ok()?);
        let offset = f64::from_bits(u64::from_le_bytes(b[8..].try_into().ok()?));
        Time::from_raw_parts(epoch, offset)
    }

    /// The time with exactly these fields, if they are ones a constructor makes: an offset
    /// in `[0, 1)` that is not -0, and 0 at infinity. Stored times (checkpoints, resumed
    /// runs) come back through here, so a damaged file cannot break the order.
    pub fn from_raw_parts(epoch: i64, offset: f64) -> Option<Time> {
        let valid = (0.0..1.0).contains(&offset)
            && offset.is_sign_positive()
            && (epoch == i64::MAX) <= (offset == 0.0);
        valid.then_some(Time { epoch, offset })
    }
}

impl Eq for Time {}

impl Ord for Time {
    #[inline]
    fn cmp(&self, other: &Self) -> Ordering {
        // Every constructor keeps the offset in [0, 1) (never -0), where the order of the
        // bits is `total_cmp`'s order without its sign fix-up: this compare runs on every
        // candidate pair and every queue step.
        (self.epoch, self.offset.to_bits()).cmp(&(other.epoch, other.offset.to_bits()))
    }
}

impl PartialOrd for Time {
    #[inline]
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}

impl std::hash::Hash for Time {
    fn hash<H: std::hash::Hasher>(&self, state: &mut H) {
        self.epoch.hash(state);
        self.offset.to_bits().hash(state);
    }
}

impl fmt::Debug for Time {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        fmt::Display::fmt(self, f)
    }
}

impl fmt::Display for Time {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.is_infinite() {
            write!(f, "inf")
        } else if self.epoch < (1 << 52) {
            write!(f, "{}", self.as_f64())
        } else {
            write!(f, "{}+{}", self.epoch, self.offset)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn floor_is_the_library_floor_bit_for_bit() {
        let mut xs = vec![
            0.0,
            -0.0,
            0.5,
            -0.5,
            1.0,
            -1.0,
            1.0 - f64::EPSILON / 2.0,
            -f64::MIN_POSITIVE,
            f64::MIN_POSITIVE,
            4_503_599_627_370_495.5,
            -4_503_599_627_370_495.5,
            4_503_599_627_370_496.0,
            9.3e18,
            -9.3e18,
            1e300,
            -1e300,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::MAX,
            f64::MIN,
        ];
        // Integers and their neighbours in ulps, over many magnitudes.
        let mut state = 0x9e37_79b9_7f4a_7c15u64;
        for _ in 0..20_000 {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            let mag = 10f64.powi((state % 40) as i32 - 20);
            let x = ((state >> 11) as f64 / (1u64 << 53) as f64 - 0.5) * mag;
            xs.push(x);
            let r = x.round();
            xs.extend([
                r,
                f64::from_bits(r.to_bits() + 1),
                f64::from_bits(r.to_bits().max(1) - 1),
            ]);
        }
        for x in xs {
            assert_eq!(floor(x).to_bits(), x.floor().to_bits(), "floor({x:e})");
        }
        assert!(floor(f64::NAN).is_nan());
    }

    #[test]
    fn nan_and_negative_are_rejected() {
        assert_eq!(Time::new(f64::NAN), Err(TimeError::NaN));
        assert_eq!(Time::new(-1.0), Err(TimeError::Negative));
        assert!(Time::new(f64::INFINITY).unwrap().is_infinite());
    }

    #[test]
    fn order_is_total_and_infinity_is_last() {
        let a = Time::new(1.5).unwrap();
        let b = Time::new(2.25).unwrap();
        assert!(a < b && b < Time::INFINITY && Time::ZERO < a);
        assert_eq!(a.plus(0.75), b);
    }

    #[test]
    fn keeps_microsecond_spacing_at_one_billion() {
        let t0 = Time::new(1e9).unwrap();
        let mut t = t0;
        for _ in 0..1000 {
            t = t.plus(1e-6);
        }
        // With f64 alone 1e9 + 1e-6 == 1e9 + 0 (spacing 1.2e-7 rounds the steps); here each
        // step is kept, so after 1000 steps we are 1e-3 later to about 1e-13.
        assert!((t.since(t0) - 1e-3).abs() < 1e-12, "{}", t.since(t0));
        assert!(t0.plus(1e-6) > t0);
        assert!((t0.plus(1e-6).since(t0) - 1e-6).abs() < 1e-15);
    }

    #[test]
    fn offset_stays_normalised() {
        let mut t = Time::ZERO;
        for i in 0..10_000 {
            t = t.plus(0.1 + (i % 7) as f64 * 0.3);
            assert!((0.0..1.0).contains(&t.offset()));
        }
        let just_below = Time::new(0.999_999_999_999_999_9).unwrap();
        let n = just_below.plus(1e-17);
        assert!((0.0..1.0).contains(&n.offset()));
    }

    #[test]
    fn bytes_round_trip_and_reject_garbage() {
        let t = Time::new(12345.678).unwrap();
        assert_eq!(Time::from_le_bytes(t.to_le_bytes()), Some(t));
        let mut bad = t.to_le_bytes();
        bad[8..].copy_from_slice(&2.0f64.to_bits().to_le_bytes());
        assert_eq!(Time::from_le_bytes(bad), None);
        // A negative zero offset is not a normalised time (the order reads the offset's bits).
        bad[8..].copy_from_slice(&(-0.0f64).to_bits().to_le_bytes());
        assert_eq!(Time::from_le_bytes(bad), None);
    }

    #[test]
    fn deserialising_keeps_times_normalised() {
        let t = Time::new(12345.678).unwrap();
        let text = serde_json::to_string(&t).unwrap();
        assert_eq!(serde_json::from_str::<Time>(&text).unwrap(), t);
        let inf = serde_json::to_string(&Time::INFINITY).unwrap();
        assert!(serde_json::from_str::<Time>(&inf).unwrap().is_infinite());
        for bad in [
            r#"{"epoch":3,"offset":1.5}"#,
            r#"{"epoch":3,"offset":-0.25}"#,
            r#"{"epoch":3,"offset":-0.0}"#,
            r#"{"epoch":9223372036854775807,"offset":0.5}"#,
        ] {
            let err = serde_json::from_str::<Time>(bad).unwrap_err().to_string();
            assert!(err.contains("is not a time"), "{bad}: {err}");
        }
    }

    #[test]
    fn order_is_epoch_then_offset() {
        let ts = [
            Time::ZERO,
            Time::new(5e-324).unwrap(),
            Time::new(0.25).unwrap(),
            Time::new(0.999_999_999_999_999_9).unwrap(),
            Time::new(1.0).unwrap(),
            Time::new(1.5).unwrap(),
            Time::new(1e9).unwrap().plus(1e-6),
            Time::INFINITY,
        ];
        for (i, a) in ts.iter().enumerate() {
            for (j, b) in ts.iter().enumerate() {
                assert_eq!(a.cmp(b), i.cmp(&j), "{a:?} vs {b:?}");
                assert_eq!(a.cmp(b), a.as_f64().total_cmp(&b.as_f64()).then(i.cmp(&j)));
            }
        }
    }

    #[test]
    fn huge_durations_saturate_to_infinity() {
        assert!(Time::ZERO.plus(1e300).is_infinite());
        assert!(Time::INFINITY.plus(1.0).is_infinite());
        assert_eq!(Time::INFINITY.since(Time::ZERO), f64::INFINITY);
    }
}
