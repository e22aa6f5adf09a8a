//! Planar rigid-body poses and angle arithmetic.
//!
//! Every pose composition in gridslam goes through [`Pose2`]; nothing else does this
//! arithmetic. The float type is `f64` throughout the geometry (beam endpoints in the
//! matcher's inner loop are `f32`, see [`crate::matching`]).

use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// Wraps an angle in radians into (-pi, pi].
#[inline]
pub fn wrap_angle(angle_rad: f64) -> f64 {
    if angle_rad > -PI && angle_rad <= PI {
        return angle_rad;
    }
    if !angle_rad.is_finite() {
        return angle_rad;
    }
    let mut a = angle_rad.rem_euclid(2.0 * PI); // [0, 2pi)
    if a > PI {
        a -= 2.0 * PI;
    }
    a
}

/// A point in the plane, metres.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Point2 {
    /// x in metres.
    pub x: f64,
    /// y in metres.
    pub y: f64,
}

impl Point2 {
    /// A point from its coordinates in metres.
    pub const fn new(x: f64, y: f64) -> Self {
        Self { x, y }
    }

    /// Euclidean norm of the point seen as a vector.
    pub fn norm(self) -> f64 {
        self.x.hypot(self.y)
    }
}

/// A rigid transform (or pose) in the plane: translation in metres, heading in radians,
/// heading kept wrapped to (-pi, pi].
///
/// `a.compose(b)` is `a ⊕ b`: `b` expressed in the frame of `a`, brought into the frame
/// `a` is expressed in.
///
/// ```
/// use gridslam::Pose2;
/// let a = Pose2::new(1.0, 2.0, 0.5);
/// let b = Pose2::new(-0.3, 0.7, 2.9);
/// let back = a.compose(a.between(b));
/// assert!((back.x - b.x).abs() < 1e-12 && (back.y - b.y).abs() < 1e-12);
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Pose2 {
    /// x in metres.
    pub x: f64,
    /// y in metres.
    pub y: f64,
    /// Heading in radians, in (-pi, pi].
    pub theta: f64,
}

impl Pose2 {
    /// The identity transform.
    pub const IDENTITY: Pose2 = Pose2 {
        x: 0.0,
        y: 0.0,
        theta: 0.0,
    };

    /// A pose from x, y in metres and a heading in radians (wrapped).
    #[inline]
    pub fn new(x: f64, y: f64, theta: f64) -> Self {
        Self {
            x,
            y,
            theta: wrap_angle(theta),
        }
    }

    /// `self ⊕ other`.
    #[inline]
    pub fn compose(self, other: Pose2) -> Pose2 {
        let (s, c) = self.theta.sin_cos();
        Pose2::new(
            self.x + c * other.x - s * other.y,
            self.y + s * other.x + c * other.y,
            self.theta + other.theta,
        )
    }

    /// The inverse transform: `self.compose(self.inverse())` is the identity.
    #[inline]
    pub fn inverse(self) -> Pose2 {
        let (s, c) = self.theta.sin_cos();
        Pose2::new(
            -c * self.x - s * self.y,
            s * self.x - c * self.y,
            -self.theta,
        )
    }

    /// `self⁻¹ ⊕ other`: where `other` is, seen from `self`.
    #[inline]
    pub fn between(self, other: Pose2) -> Pose2 {
        let (s, c) = self.theta.sin_cos();
        let dx = other.x - self.x;
        let dy = other.y - self.y;
        Pose2::new(c * dx + s * dy, -s * dx + c * dy, other.theta - self.theta)
    }

    /// Brings a point given in this pose's frame into the frame the pose is expressed in.
    #[inline]
    pub fn transform_point(self, p: Point2) -> Point2 {
        self.point_transform()(p)
    }

    /// [`transform_point`](Self::transform_point) for many points: the sine and cosine
    /// are taken once.
    #[inline]
    pub fn point_transform(self) -> impl Fn(Point2) -> Point2 {
        let (s, c) = self.theta.sin_cos();
        move |p| Point2::new(self.x + c * p.x - s * p.y, self.y + s * p.x + c * p.y)
    }

    /// The translation part as a point.
    #[inline]
    pub fn translation(self) -> Point2 {
        Point2::new(self.x, self.y)
    }

    /// Length of the translation part, metres.
    #[inline]
    pub fn translation_norm(self) -> f64 {
        self.x.hypot(self.y)
    }

    /// True when all three components are finite.
    pub fn is_finite(self) -> bool {
        self.x.is_finite() && self.y.is_finite() && self.theta.is_finite()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: Pose2, b: Pose2) -> bool {
        (a.x - b.x).abs() < 1e-9
            && (a.y - b.y).abs() < 1e-9
            && wrap_angle(a.theta - b.theta).abs() < 1e-9
    }

    #[test]
    fn wrap_angle_maps_into_half_open_interval() {
        assert_eq!(wrap_angle(PI), PI);
        assert!((wrap_angle(-PI) - PI).abs() < 1e-12);
        assert!((wrap_angle(3.0 * PI) - PI).abs() < 1e-9);
        assert!((wrap_angle(2.0 * PI + 0.25) - 0.25).abs() < 1e-12);
        assert!((wrap_angle(-2.0 * PI - 0.25) + 0.25).abs() < 1e-12);
        assert_eq!(wrap_angle(0.1), 0.1);
    }

    #[test]
    fn compose_with_inverse_is_identity() {
        let a = Pose2::new(3.0, -1.5, 2.5);
        assert!(close(a.compose(a.inverse()), Pose2::IDENTITY));
        assert!(close(a.inverse().compose(a), Pose2::IDENTITY));
    }

    #[test]
    fn between_undoes_compose() {
        let a = Pose2::new(0.5, 0.25, -1.0);
        let d = Pose2::new(1.0, -2.0, 3.0);
        assert!(close(a.between(a.compose(d)), d));
        assert!(close(
            a.between(a.compose(d)),
            a.inverse().compose(a.compose(d))
        ));
    }

    #[test]
    fn compose_is_associative() {
        let a = Pose2::new(1.0, 2.0, 0.3);
        let b = Pose2::new(-2.0, 0.5, -2.9);
        let c = Pose2::new(0.1, 0.1, 3.0);
        assert!(close(a.compose(b).compose(c), a.compose(b.compose(c))));
    }

    #[test]
    fn transform_point_rotates_then_translates() {
        let a = Pose2::new(1.0, 0.0, std::f64::consts::FRAC_PI_2);
        let p = a.transform_point(Point2::new(1.0, 0.0));
        assert!((p.x - 1.0).abs() < 1e-12 && (p.y - 1.0).abs() < 1e-12);
        let q = a.compose(Pose2::new(1.0, 0.0, 0.0));
        assert!((q.x - p.x).abs() < 1e-12 && (q.y - p.y).abs() < 1e-12);
    }
}
