//! Small numerical kernels shared by several rooms (no model, no solver).
//!
//! ```
//! use crank_inerter::numeric::Num;
//!
//! // Numbers in messages: shortest form, at most 12 significant digits.
//! assert_eq!(Num(0.1 + 0.2).to_string(), "0.3");
//! ```

use std::fmt;

/// A number as a person reads it in a message: twelve significant digits at most, in the shortest
/// form for ordinary sizes,
/// scientific notation for the very large and very small (1e300 is not printed as 301 digits).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Num(pub f64);

impl fmt::Display for Num {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        // Twelve significant digits: a range computed as hi - lo reads 0.0005, not
        // 0.0004999999999999449.
        let v = self.0;
        let v = if v.is_finite() && v != 0.0 {
            format!("{v:.11e}").parse().unwrap_or(v)
        } else {
            v
        };
        let a = v.abs();
        if v == 0.0 || !v.is_finite() || (1e-4..1e9).contains(&a) {
            write!(f, "{v}")
        } else {
            write!(f, "{v:e}")
        }
    }
}

/// Golden-section search for a maximum of f on [a, b], at most 80 steps, until the bracket is
/// narrower than `tol`. f returns the value at a point and a payload (e.g. the solution found
/// there), or None to give the search up. Returns (point, value, payload) of the better of the
/// last two points.
pub fn golden_max<T>(
    a: f64,
    b: f64,
    tol: f64,
    mut f: impl FnMut(f64) -> Option<(f64, T)>,
) -> Option<(f64, f64, T)> {
    let ratio = 0.5 * (5f64.sqrt() - 1.0);
    let (mut a, mut b) = (a, b);
    let mut x1 = b - ratio * (b - a);
    let mut x2 = a + ratio * (b - a);
    let mut f1 = f(x1)?;
    let mut f2 = f(x2)?;
    for _ in 0..80 {
        if (b - a).abs() < tol {
            break;
        }
        if f1.0 > f2.0 {
            (b, x2, f2) = (x2, x1, f1);
            x1 = b - ratio * (b - a);
            f1 = f(x1)?;
        } else {
            (a, x1, f1) = (x1, x2, f2);
            x2 = a + ratio * (b - a);
            f2 = f(x2)?;
        }
    }
    Some(if f1.0 > f2.0 {
        (x1, f1.0, f1.1)
    } else {
        (x2, f2.0, f2.1)
    })
}

/// Deserializes `[lo, hi]` from exactly two numbers: TOML's reader fills a fixed-size array
/// from a longer one and drops the rest, which would hide a mistyped range.
pub fn exact_pair<'de, D: serde::Deserializer<'de>>(d: D) -> Result<[f64; 2], D::Error> {
    struct Pair;
    impl<'de> serde::de::Visitor<'de> for Pair {
        type Value = [f64; 2];
        fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
            f.write_str("an array of two numbers [lo, hi]")
        }
        fn visit_seq<A: serde::de::SeqAccess<'de>>(self, mut seq: A) -> Result<[f64; 2], A::Error> {
            let mut v = Vec::new();
            while let Some(x) = seq.next_element::<f64>()? {
                v.push(x);
            }
            <[f64; 2]>::try_from(v.as_slice())
                .map_err(|_| serde::de::Error::invalid_length(v.len(), &self))
        }
    }
    d.deserialize_any(Pair)
}

/// The maximum of a periodic sampled signal, refined by a parabola through the largest sample
/// and its two neighbours (which wrap round); the plain maximum of fewer than three samples
/// (NaN for none).
pub fn periodic_max(v: &[f64]) -> f64 {
    let m = v.len();
    if m < 3 {
        return v.iter().copied().reduce(f64::max).unwrap_or(f64::NAN);
    }
    let (i, &top) = v
        .iter()
        .enumerate()
        .max_by(|a, b| a.1.total_cmp(b.1))
        .unwrap_or((0, &f64::NAN));
    let (a, b) = (v[(i + m - 1) % m], v[(i + 1) % m]);
    let den = a - 2.0 * top + b;
    if den < 0.0 {
        let d = 0.5 * (a - b) / den;
        top - 0.25 * (a - b) * d
    } else {
        top
    }
}

#[cfg(test)]
mod tests {
    use super::{golden_max, Num};

    #[test]
    fn num_prints_extreme_values_in_scientific_notation() {
        assert_eq!(Num(1e300).to_string(), "1e300");
        assert_eq!(Num(-2.5e-7).to_string(), "-2.5e-7");
        assert_eq!(Num(0.05).to_string(), "0.05");
        assert_eq!(Num(12345.0).to_string(), "12345");
        assert_eq!(Num(f64::NAN).to_string(), "NaN");
        assert_eq!(Num(0.0).to_string(), "0");
        assert_eq!(Num(0.0015 - 0.001).to_string(), "0.0005");
    }

    #[test]
    fn golden_max_finds_the_maximum_of_a_parabola() {
        let (x, v, n) =
            golden_max(-1.0, 2.0, 1e-12, |x| Some((3.0 - (x - 0.3).powi(2), x))).unwrap();
        assert!((x - 0.3).abs() < 1e-6 && (v - 3.0).abs() < 1e-12 && n == x);
    }

    #[test]
    fn golden_max_gives_up_when_asked() {
        let mut calls = 0;
        let r = golden_max(0.0, 1.0, 1e-12, |_| {
            calls += 1;
            (calls < 5).then_some((1.0, ()))
        });
        assert!(r.is_none());
    }
}
