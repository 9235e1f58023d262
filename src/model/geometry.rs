//! Slider-crank geometry and kinematics of the crank inerter (paper eqs 2-9, 17-18, 30-31).
//!
//! The crank OA (length `r`) carries the flywheel; the rod AB (length `l`) links it to the
//! slider B at distance x_B = x_B0 - x from the crank axis O (eq 6). Everything here works in any
//! length unit: with `r = 1` the same code gives the non-dimensional A(Y), B(Y) of eqs 30-31.

use serde::{Deserialize, Serialize};

use super::error::{finite, open_interval, positive, ModelError};

/// Geometry of a slider-crank: crank radius `r`, rod length `l` and initial slider distance `x_b0`.
///
/// Validated at construction: r > 0, l > r, l - r < x_b0 < l + r.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "RawGeometry", deny_unknown_fields)]
pub struct CrankGeometry {
    r: f64,
    l: f64,
    x_b0: f64,
}

/// Unvalidated geometry as read from a file.
#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawGeometry {
    r: f64,
    l: f64,
    x_b0: f64,
}

impl TryFrom<RawGeometry> for CrankGeometry {
    type Error = ModelError;
    fn try_from(raw: RawGeometry) -> Result<Self, ModelError> {
        CrankGeometry::new(raw.r, raw.l, raw.x_b0)
    }
}

/// The kinematic coefficients at one displacement: a, b and their slopes (all per unit of x).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Coefficients {
    /// a(x) = (dphi/dx)^2 (eq 17).
    pub a: f64,
    /// b(x) = a'(x)/2 (eq 18).
    pub b: f64,
    /// da/dx.
    pub da: f64,
    /// db/dx.
    pub db: f64,
}

impl CrankGeometry {
    /// Builds a geometry, checking r > 0, l > r and l - r < x_b0 < l + r.
    pub fn new(r: f64, l: f64, x_b0: f64) -> Result<Self, ModelError> {
        positive("r", r)?;
        finite("l", l)?;
        if l <= r {
            return Err(ModelError::OutOfRange {
                field: "l",
                value: l,
                allowed: format!("> r = {}", crate::numeric::Num(r)),
            });
        }
        open_interval("x_b0", x_b0, l - r, l + r)?;
        Ok(Self { r, l, x_b0 })
    }

    /// The non-dimensional geometry of eqs 30-31: r = 1, l = L, x_b0 = X_B0.
    pub fn nondimensional(l_ratio: f64, xb0_ratio: f64) -> Result<Self, ModelError> {
        finite("l_ratio", l_ratio)?;
        if l_ratio <= 1.0 {
            return Err(ModelError::OutOfRange {
                field: "l_ratio",
                value: l_ratio,
                allowed: "> 1".into(),
            });
        }
        open_interval("xb0_ratio", xb0_ratio, l_ratio - 1.0, l_ratio + 1.0)?;
        Self::new(1.0, l_ratio, xb0_ratio)
    }

    /// This geometry with every length divided by r (so r = 1).
    pub fn scaled_by_r(&self) -> Self {
        Self {
            r: 1.0,
            l: self.l / self.r,
            x_b0: self.x_b0 / self.r,
        }
    }

    /// Crank radius r.
    pub fn r(&self) -> f64 {
        self.r
    }

    /// Connecting-rod length l.
    pub fn l(&self) -> f64 {
        self.l
    }

    /// Initial distance x_B0 from the crank axis to the slider.
    pub fn x_b0(&self) -> f64 {
        self.x_b0
    }

    /// Slider distance x_B(x) = x_B0 - x (eq 6).
    pub fn x_b(&self, x: f64) -> f64 {
        self.x_b0 - x
    }

    /// Displacement of the inner dead point x_B = l - r (the upper end of the stroke in x).
    pub fn dead_point_upper(&self) -> f64 {
        self.x_b0 - (self.l - self.r)
    }

    /// Displacement of the outer dead point x_B = l + r (the lower end of the stroke in x).
    pub fn dead_point_lower(&self) -> f64 {
        self.x_b0 - (self.l + self.r)
    }

    /// The open interval of displacements between the dead points, (lower, upper).
    pub fn stroke(&self) -> (f64, f64) {
        (self.dead_point_lower(), self.dead_point_upper())
    }

    /// Full stroke between the dead points (always 2 r).
    pub fn stroke_length(&self) -> f64 {
        2.0 * self.r
    }

    /// The stroke kept `margin` (a fraction of the crank radius r, the one-sided stroke) away
    /// from each dead point: margin 0.01 with x_b0 = l gives |x| <= 0.99 r.
    pub fn usable_stroke(&self, margin: f64) -> (f64, f64) {
        let m = margin * self.r;
        (self.dead_point_lower() + m, self.dead_point_upper() - m)
    }

    /// True when x lies strictly between the dead points.
    pub fn contains(&self, x: f64) -> bool {
        let (lo, hi) = self.stroke();
        x > lo && x < hi
    }

    /// Err unless x lies strictly between the dead points.
    pub fn check(&self, x: f64) -> Result<(), ModelError> {
        let (lower, upper) = self.stroke();
        if self.contains(x) {
            Ok(())
        } else {
            Err(ModelError::BeyondDeadPoint { x, lower, upper })
        }
    }

    /// D(x_B) = 2l^2(r^2 + x_B^2) - (r^2 - x_B^2)^2 - l^4 (the radicand of eq 5), in the factored
    /// form (l + r - x_B)(l - r + x_B)(x_B + r - l)(x_B + r + l), which stays accurate near the
    /// dead points where D -> 0.
    fn radicand(&self, u: f64) -> f64 {
        let (r, l) = (self.r, self.l);
        (l + r - u) * (l - r + u) * (u + r - l) * (u + r + l)
    }

    /// cos(phi) of the crank angle (eq 4).
    pub fn cos_phi(&self, x: f64) -> f64 {
        let u = self.x_b(x);
        (u * u + self.r * self.r - self.l * self.l) / (2.0 * u * self.r)
    }

    /// Crank angle phi in [0, pi] (eqs 4-5); NaN outside the stroke.
    pub fn phi(&self, x: f64) -> f64 {
        let u = self.x_b(x);
        let sin = self.radicand(u).sqrt() / (2.0 * u * self.r);
        sin.atan2(self.cos_phi(x))
    }

    /// dphi/dx = (x_B^2 + l^2 - r^2) / (x_B sqrt(D)) (from eq 8, with dx_B/dx = -1).
    pub fn dphi_dx(&self, x: f64) -> f64 {
        let u = self.x_b(x);
        (u * u + self.l * self.l - self.r * self.r) / (u * self.radicand(u).sqrt())
    }

    /// a(x) = (dphi/dx)^2 (eq 17; eq 30 when r = 1).
    pub fn a(&self, x: f64) -> f64 {
        self.coefficients(x).a
    }

    /// b(x) = a'(x)/2 (eq 18; eq 31 when r = 1).
    pub fn b(&self, x: f64) -> f64 {
        self.coefficients(x).b
    }

    /// a, b and their slopes at x (eqs 17-18). Outside the stroke the values are not finite.
    ///
    /// With u = x_B, N = u^2 + l^2 - r^2 and D as in `radicand`, a = N^2 / (u^2 D) and
    /// b = a g with g = 1/u + 2u(r^2 + l^2 - u^2)/D - 2u/N, since d/dx = -d/du and
    /// dD/du = 4u(r^2 + l^2 - u^2). Then da/dx = 2b and db/dx = a (2 g^2 - dg/du).
    pub fn coefficients(&self, x: f64) -> Coefficients {
        let (r2, l2) = (self.r * self.r, self.l * self.l);
        let u = self.x_b(x);
        let u2 = u * u;
        let n = u2 + l2 - r2;
        let d = self.radicand(u);
        let s = r2 + l2 - u2;
        let a = n * n / (u2 * d);
        let g = 1.0 / u + 2.0 * u * s / d - 2.0 * u / n;
        let dg =
            -1.0 / u2 + (2.0 * (r2 + l2) - 6.0 * u2) / d - 8.0 * u2 * s * s / (d * d) - 2.0 / n
                + 4.0 * u2 / (n * n);
        let b = a * g;
        Coefficients {
            a,
            b,
            da: 2.0 * b,
            db: a * (2.0 * g * g - dg),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Eq 18 exactly as printed, as an independent check of b = a'/2.
    fn b_eq18(g: &CrankGeometry, x: f64) -> f64 {
        let (r, l) = (g.r(), g.l());
        let u = g.x_b0() - x;
        let d = 2.0 * l * l * (r * r + u * u) - (r * r - u * u).powi(2) - l.powi(4);
        let num = (r * r - l * l - u * u)
            * ((l * l - r * r).powi(3)
                + (3.0 * r.powi(4) + 2.0 * l * l * r * r - 5.0 * l.powi(4)) * u * u
                + 3.0 * (l * l - r * r) * u.powi(4)
                + u.powi(6));
        num / (u.powi(3) * d * d)
    }

    #[test]
    fn a_at_centre_matches_paper_value() {
        let g = CrankGeometry::nondimensional(10.0, 10.0).unwrap();
        assert!((g.a(0.0) - 39601.0 / 39900.0).abs() < 1e-15);
    }

    #[test]
    fn b_matches_eq18_as_printed() {
        let g = CrankGeometry::new(15.0, 100.0, 99.5).unwrap();
        for i in 0..=100 {
            let x = -15.4 + 29.8 * f64::from(i) / 100.0; // stroke is (-15.5, 14.5)
            let (mine, paper) = (g.b(x), b_eq18(&g, x));
            assert!(
                (mine - paper).abs() <= 1e-9 * paper.abs().max(1e-12),
                "x={x}"
            );
        }
    }

    #[test]
    fn geometry_rejects_impossible_values() {
        assert!(matches!(
            CrankGeometry::new(15.0, 10.0, 10.0),
            Err(ModelError::OutOfRange { field: "l", .. })
        ));
        assert!(matches!(
            CrankGeometry::new(15.0, 100.0, 120.0),
            Err(ModelError::OutOfRange { field: "x_b0", .. })
        ));
        assert!(matches!(
            CrankGeometry::new(f64::NAN, 100.0, 100.0),
            Err(ModelError::NotFinite { field: "r", .. })
        ));
        assert!(matches!(
            CrankGeometry::new(-1.0, 100.0, 100.0),
            Err(ModelError::OutOfRange { field: "r", .. })
        ));
    }

    #[test]
    fn dead_points_bound_the_stroke() {
        let g = CrankGeometry::new(15.0, 100.0, 100.0).unwrap();
        assert_eq!(g.stroke(), (-15.0, 15.0));
        assert!(g.check(15.0).is_err());
        assert!(g.check(14.99).is_ok());
        // x_B = l - r: crank and rod folded back (phi = pi); x_B = l + r: stretched (phi = 0).
        assert!((g.phi(15.0 - 1e-12) - std::f64::consts::PI).abs() < 1e-4);
        assert!(g.phi(-15.0 + 1e-12).abs() < 1e-4);
    }
}
