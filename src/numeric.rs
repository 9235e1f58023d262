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

/// Why a time integration over a period stopped short of its end: a numerical failure of the
/// integrator, at the phase (time over the forcing period, in radians) it reached.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize, thiserror::Error)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum IntegrationFailure {
    /// Dopri5 took its whole step budget.
    #[error("Dopri5 took its {steps} steps and stopped at phase {}", Num(*.phase))]
    StepBudget {
        /// The phase reached.
        phase: f64,
        /// The budget.
        steps: u32,
    },
    /// The step size fell below what the phase's precision resolves.
    #[error("the step size underflowed at phase {}", Num(*.phase))]
    StepUnderflow {
        /// The phase reached.
        phase: f64,
    },
    /// Dopri5's stiffness test fired.
    #[error("the problem became stiff at phase {}", Num(*.phase))]
    Stiff {
        /// The phase reached.
        phase: f64,
    },
    /// The initial state or the frequency is not a finite number.
    #[error("the initial state or the frequency is not finite")]
    NonFiniteStart,
    /// The integrator returned before the end of the period, or a non-finite state there.
    #[error("the integration stopped at phase {} of {}", Num(*.reached), Num(*.end))]
    ShortOfEnd {
        /// The last phase with a finite state.
        reached: f64,
        /// The phase it had to reach.
        end: f64,
    },
    /// Dense output returned fewer samples than asked for.
    #[error("dense output has {got} of {wanted} samples")]
    MissingSamples {
        /// Samples returned.
        got: usize,
        /// Samples asked for.
        wanted: usize,
    },
}

impl From<ode_solvers::dop_shared::IntegrationError> for IntegrationFailure {
    fn from(e: ode_solvers::dop_shared::IntegrationError) -> Self {
        use ode_solvers::dop_shared::IntegrationError as E;
        match e {
            E::MaxNumStepReached { x, n_step } => Self::StepBudget {
                phase: x,
                steps: n_step,
            },
            E::StepSizeUnderflow { x } => Self::StepUnderflow { phase: x },
            E::StiffnessDetected { x } => Self::Stiff { phase: x },
        }
    }
}

/// Brent's method for a maximum of f on [a, b] (parabolic steps through the three best points,
/// golden-section steps where a parabola would not shrink the bracket fast enough; Brent 1973,
/// ch. 5), at most 100 steps, until the maximiser is known to `tol` plus sqrt(eps) of its size.
/// A smooth maximum takes about a quarter of the evaluations of golden section. f returns the
/// value at a point and a payload (e.g. the solution found there), or None to give the search
/// up (then the search returns None). Returns (point, value, payload) of the best point found.
pub fn brent_max<T>(
    a: f64,
    b: f64,
    tol: f64,
    mut f: impl FnMut(f64) -> Option<(f64, T)>,
) -> Option<(f64, f64, T)> {
    const SHRINK: f64 = 0.381_966_011_250_105_1; // (3 - sqrt 5) / 2
    let rel = f64::EPSILON.sqrt();
    let (mut a, mut b) = if a <= b { (a, b) } else { (b, a) };
    let mut x = a + SHRINK * (b - a);
    let (mut fx, mut payload) = f(x)?;
    let (mut w, mut fw, mut v, mut fv) = (x, fx, x, fx);
    // The last step and the one before it (Brent's d and e).
    let (mut step, mut before) = (0.0f64, 0.0f64);
    for _ in 0..100 {
        let mid = 0.5 * (a + b);
        let tol1 = rel * x.abs() + tol / 3.0;
        if (x - mid).abs() <= 2.0 * tol1 - 0.5 * (b - a) {
            break;
        }
        let parabola = (before.abs() > tol1)
            .then(|| {
                let r = (x - w) * (fx - fv);
                let q = (x - v) * (fx - fw);
                let p = (x - v) * q - (x - w) * r;
                let q = 2.0 * (q - r);
                let (p, q) = if q > 0.0 { (-p, q) } else { (p, -q) };
                // Accept the vertex if it lies inside the bracket and the step is less than
                // half the step before last.
                (p.abs() < (0.5 * q * before).abs() && p > q * (a - x) && p < q * (b - x))
                    .then(|| p / q)
            })
            .flatten();
        match parabola {
            Some(d) => {
                before = step;
                step = d;
                let u = x + d;
                // Not too close to the bracket's ends.
                if u - a < 2.0 * tol1 || b - u < 2.0 * tol1 {
                    step = if mid >= x { tol1 } else { -tol1 };
                }
            }
            None => {
                before = if x >= mid { a - x } else { b - x };
                step = SHRINK * before;
            }
        }
        let u = if step.abs() >= tol1 {
            x + step
        } else {
            x + tol1.copysign(step)
        };
        let (fu, pu) = f(u)?;
        // A tie keeps x (the maximum lies between the two): on a flat top, moving x to the
        // trial point would walk it away from the maximum.
        if fu > fx {
            if u >= x {
                a = x;
            } else {
                b = x;
            }
            (v, fv, w, fw) = (w, fw, x, fx);
            (x, fx, payload) = (u, fu, pu);
        } else {
            if u < x {
                a = u;
            } else {
                b = u;
            }
            if fu >= fw || w == x {
                (v, fv, w, fw) = (w, fw, u, fu);
            } else if fu >= fv || v == x || v == w {
                (v, fv) = (u, fu);
            }
        }
    }
    Some((x, fx, payload))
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
    use super::{brent_max, Num};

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

    /// Golden section to the same bracket: the reference Brent's method must beat.
    fn golden_evaluations(a: f64, b: f64, tol: f64) -> usize {
        let steps = ((b - a) / tol).ln() / (0.5 * (1.0 + 5f64.sqrt())).ln();
        2 + steps.ceil() as usize
    }

    #[test]
    fn brent_max_finds_the_vertex_of_a_parabola_in_a_few_steps() {
        let mut calls = 0;
        let (x, v, n) = brent_max(-1.0, 2.0, 1e-12, |x| {
            calls += 1;
            Some((3.0 - (x - 0.3).powi(2), x))
        })
        .unwrap();
        assert!((x - 0.3).abs() < 1e-8 && (v - 3.0).abs() < 1e-15 && n == x);
        assert!(calls <= 10, "{calls} evaluations for a parabola");
    }

    #[test]
    fn brent_max_finds_a_smooth_maximum_with_fewer_evaluations_than_golden_section() {
        // cos peaks at 0 with value 1; the bracket is lopsided; the tolerance is the callers'
        // (1e-8 of the bracket: finer than that, the values near the top are equal to
        // rounding and any search only walks in the noise).
        for (a, b) in [(-1.0, 0.5), (-0.01, 0.03), (-2.0, 3.0)] {
            let mut calls = 0;
            let tol = 1e-8 * (b - a);
            let (x, v, _) = brent_max(a, b, tol, |x: f64| {
                calls += 1;
                Some(((x * 1.3).cos() + 0.1 * x.powi(3), ()))
            })
            .unwrap();
            assert!(
                x.abs() < 1e-8 && (v - 1.0).abs() < 1e-15,
                "{a} {b}: {x} {v}"
            );
            let golden = golden_evaluations(a, b, tol);
            assert!(
                3 * calls < golden,
                "{calls} evaluations against golden's {golden}"
            );
        }
    }

    #[test]
    fn brent_max_returns_an_end_for_a_monotone_function() {
        // To sqrt(eps) of the point's size: 1.5e-8 from the end at 1.
        let (x, v, _) = brent_max(0.0, 1.0, 1e-10, |x| Some((x, ()))).unwrap();
        assert!((1.0 - x) < 3e-8 && (1.0 - v) < 3e-8, "{x}");
    }

    #[test]
    fn brent_max_gives_up_when_asked() {
        let mut calls = 0;
        let r = brent_max(0.0, 1.0, 1e-12, |x| {
            calls += 1;
            (calls < 5).then_some((-(x - 0.7f64).abs(), ()))
        });
        assert!(r.is_none() && calls == 5);
    }
}
