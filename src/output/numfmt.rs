//! Number formatting shared by the text writers (CSV, XYZ): shortest text that parses back to
//! the same `f64` bits.

/// Formats `v` as the shortest decimal text that parses back (`str::parse::<f64>`, Python's
/// `float`, pandas) to exactly the same value.
///
/// Integral values print without a fractional part (`3`, not `3.0`). Rust's plain `{}` never
/// uses an exponent, so 1e-300 would be 300 digits long; values below 1e-6 or from 1e16 up
/// print in exponent form (`1e-7`, `2.5e20`), which is just as exact and stays short.
/// Non-finite values print as `NaN`, `inf`, `-inf`.
pub fn format_f64(v: f64) -> String {
    let a = v.abs();
    if v.is_finite() && a != 0.0 && !(1e-6..1e16).contains(&a) {
        format!("{v:e}")
    } else {
        format!("{v}")
    }
}

/// A number as a person reads it on a figure: up to 6 significant digits, no float noise.
pub fn number_text(t: f64) -> String {
    if t == 0.0 {
        return "0".into();
    }
    let a = t.abs();
    if !(1e-3..1e7).contains(&a) {
        return format!("{t:.4e}");
    }
    let decimals = (5 - a.log10().floor() as i32).clamp(0, 8) as usize;
    let s = format!("{t:.decimals$}");
    if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        s
    }
}

/// A duration in seconds in the unit that reads best: ms below 1 s, s below 2 min, min
/// below 2 h, else h; three significant digits.
pub fn seconds_text(s: f64) -> String {
    let (v, unit) = match s.abs() {
        a if a < 1.0 => (s * 1e3, "ms"),
        a if a < 120.0 => (s, "s"),
        a if a < 7200.0 => (s / 60.0, "min"),
        _ => (s / 3600.0, "h"),
    };
    let a = v.abs();
    let decimals = if a == 0.0 || a >= 100.0 {
        0
    } else if a >= 10.0 {
        1
    } else {
        2
    };
    let t = format!("{v:.decimals$}");
    let t = if t.contains('.') {
        t.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        t
    };
    format!("{t} {unit}")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn durations_read_in_their_unit() {
        assert_eq!(seconds_text(0.05), "50 ms");
        assert_eq!(seconds_text(12.0), "12 s");
        assert_eq!(seconds_text(600.0), "10 min");
        assert_eq!(seconds_text(9000.0), "2.5 h");
        assert_eq!(number_text(600.0), "600");
        assert_eq!(number_text(0.025), "0.025");
    }

    #[test]
    fn integral_values_have_no_fraction() {
        assert_eq!(format_f64(3.0), "3");
        assert_eq!(format_f64(-200.0), "-200");
        assert_eq!(format_f64(0.0), "0");
    }

    #[test]
    fn extremes_use_exponent_and_stay_short() {
        assert_eq!(format_f64(1e-7), "1e-7");
        assert_eq!(format_f64(2.5e20), "2.5e20");
        assert!(format_f64(f64::MIN_POSITIVE).len() < 30);
        assert!(format_f64(f64::MAX).len() < 30);
        assert_eq!(format_f64(0.25), "0.25");
    }

    #[test]
    fn round_trips_bit_for_bit() {
        // A spread of magnitudes and awkward mantissas, including subnormals.
        let mut x: u64 = 0x9E37_79B9_7F4A_7C15;
        let mut values = vec![
            0.1,
            1.0 / 3.0,
            -0.0,
            5e-324,
            1e-6,
            f64::from_bits(1e16_f64.to_bits() - 1), // just below the exponent switch
            1e16,
            f64::MAX,
            f64::MIN,
            1e9 + 1e-6,
        ];
        for _ in 0..2000 {
            // xorshift: deterministic pseudo-random bit patterns over all finite f64.
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            let v = f64::from_bits(x);
            if v.is_finite() {
                values.push(v);
            }
        }
        for v in values {
            let s = format_f64(v);
            let back: f64 = s.parse().unwrap();
            assert_eq!(back.to_bits(), v.to_bits(), "{v:?} -> {s}");
        }
    }

    #[test]
    fn non_finite_spellings_parse_back() {
        assert_eq!(format_f64(f64::INFINITY), "inf");
        assert_eq!(format_f64(f64::NEG_INFINITY), "-inf");
        assert!(format_f64(f64::NAN).parse::<f64>().unwrap().is_nan());
    }
}
