//! Routes of waypoints and the path follower that turns them into true poses at the scan
//! rate.
//!
//! The robot drives like a careful indoor robot: at each waypoint it turns in place (the
//! shorter way) toward the next one at `turn_rate_radps`, then drives straight at
//! `speed_mps`; its heading is always the direction of motion. A true pose is sampled every
//! `1 / scan_rate_hz` seconds, the first at the first waypoint, the last at the final one.

use crate::geometry::{wrap_angle, Point2, Pose2};
use serde::{Deserialize, Serialize};

use super::{require_positive, SimError};

/// A route: the waypoints the robot drives through, in order.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Route {
    /// Waypoints in world coordinates, metres.
    pub waypoints: Vec<Point2>,
}

impl Route {
    /// A route through `waypoints` (at least 2, all finite).
    pub fn new(waypoints: Vec<Point2>) -> Result<Route, SimError> {
        if waypoints.len() < 2 {
            return Err(SimError::TooFewWaypoints {
                name: "route".to_string(),
                count: waypoints.len(),
            });
        }
        if let Some((index, p)) = waypoints
            .iter()
            .enumerate()
            .find(|(_, p)| !(p.x.is_finite() && p.y.is_finite()))
        {
            return Err(SimError::NonFiniteWaypoint {
                index,
                x: p.x,
                y: p.y,
            });
        }
        Ok(Route { waypoints })
    }

    /// Length of the polyline through the waypoints, metres.
    pub fn length_m(&self) -> f64 {
        self.waypoints
            .windows(2)
            .map(|w| distance(w[0], w[1]))
            .sum()
    }

    /// The route as waypoints-file text (`x y` per line), readable by [`parse_waypoints`].
    pub fn to_text(&self) -> String {
        let mut s = String::from("# waypoints: x y (metres, world frame), one per line\n");
        for p in &self.waypoints {
            s.push_str(&format!("{} {}\n", p.x, p.y));
        }
        s
    }
}

/// Reads a waypoints file: one `x y` pair (metres) per line; `#` starts a comment; blank
/// lines are skipped. `name` (usually the file name) is used in error messages.
pub fn parse_waypoints(text: &str, name: &str) -> Result<Route, SimError> {
    let syntax = |line: usize, message: String| SimError::WaypointSyntax {
        name: name.to_string(),
        line,
        message,
    };
    let mut waypoints = Vec::new();
    for (i, raw) in text.lines().enumerate() {
        let line = i + 1;
        let content = raw.split('#').next().unwrap_or("").trim();
        if content.is_empty() {
            continue;
        }
        let fields: Vec<&str> = content.split_whitespace().collect();
        if fields.len() != 2 {
            return Err(syntax(
                line,
                format!(
                    "expected 2 numbers 'x y' (metres), found {} field(s) in '{content}'",
                    fields.len()
                ),
            ));
        }
        let mut xy = [0.0f64; 2];
        for (slot, (field, axis)) in xy.iter_mut().zip(fields.iter().zip(["x", "y"])) {
            *slot = field
                .parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| syntax(line, format!("{axis} '{field}' is not a finite number")))?;
        }
        waypoints.push(Point2::new(xy[0], xy[1]));
    }
    if waypoints.len() < 2 {
        return Err(SimError::TooFewWaypoints {
            name: name.to_string(),
            count: waypoints.len(),
        });
    }
    Ok(Route { waypoints })
}

/// How the robot moves and how often it scans.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MotionConfig {
    /// Forward speed, m/s (the Intel robot drove at 0.3–0.5 m/s).
    pub speed_mps: f64,
    /// Turning rate when turning in place at a waypoint, rad/s.
    pub turn_rate_radps: f64,
    /// Scans per second (Intel: ~5 Hz).
    pub scan_rate_hz: f64,
}

impl Default for MotionConfig {
    fn default() -> Self {
        MotionConfig {
            speed_mps: 0.4,
            turn_rate_radps: 0.6,
            scan_rate_hz: 5.0,
        }
    }
}

impl MotionConfig {
    /// Checks that every field is finite and positive.
    pub fn validate(&self) -> Result<(), SimError> {
        require_positive("motion.speed_mps", self.speed_mps)?;
        require_positive("motion.turn_rate_radps", self.turn_rate_radps)?;
        require_positive("motion.scan_rate_hz", self.scan_rate_hz)
    }
}

/// One piece of the motion: a turn in place or a straight drive.
#[derive(Debug, Clone, Copy)]
enum Segment {
    Turn {
        at: Point2,
        from_rad: f64,
        delta_rad: f64,
        duration_s: f64,
    },
    Straight {
        from: Point2,
        heading_rad: f64,
        length_m: f64,
        duration_s: f64,
    },
}

impl Segment {
    fn duration_s(&self) -> f64 {
        match *self {
            Segment::Turn { duration_s, .. } | Segment::Straight { duration_s, .. } => duration_s,
        }
    }

    /// The pose `t` seconds into the segment (clamped to its end).
    fn pose_at(&self, t: f64) -> Pose2 {
        let f = if self.duration_s() > 0.0 {
            (t / self.duration_s()).clamp(0.0, 1.0)
        } else {
            1.0
        };
        match *self {
            Segment::Turn {
                at,
                from_rad,
                delta_rad,
                ..
            } => Pose2::new(at.x, at.y, from_rad + f * delta_rad),
            Segment::Straight {
                from,
                heading_rad,
                length_m,
                ..
            } => {
                let d = f * length_m;
                Pose2::new(
                    from.x + d * heading_rad.cos(),
                    from.y + d * heading_rad.sin(),
                    heading_rad,
                )
            }
        }
    }
}

fn distance(a: Point2, b: Point2) -> f64 {
    (b.x - a.x).hypot(b.y - a.y)
}

/// Breaks the route into turns and straight drives. The robot starts facing the first
/// waypoint it drives to; repeated waypoints are skipped.
fn segments(route: &Route, cfg: &MotionConfig) -> Vec<Segment> {
    let mut out = Vec::new();
    let mut heading: Option<f64> = None;
    for w in route.waypoints.windows(2) {
        let (a, b) = (w[0], w[1]);
        let length_m = distance(a, b);
        if length_m < 1e-9 {
            continue;
        }
        let bearing = (b.y - a.y).atan2(b.x - a.x);
        if let Some(h) = heading {
            let delta_rad = wrap_angle(bearing - h);
            if delta_rad.abs() > 1e-12 {
                out.push(Segment::Turn {
                    at: a,
                    from_rad: h,
                    delta_rad,
                    duration_s: delta_rad.abs() / cfg.turn_rate_radps,
                });
            }
        }
        out.push(Segment::Straight {
            from: a,
            heading_rad: bearing,
            length_m,
            duration_s: length_m / cfg.speed_mps,
        });
        heading = Some(bearing);
    }
    out
}

/// The true robot poses at the scan times `k / scan_rate_hz`, k = 0, 1, ..., from the first
/// waypoint to the last (the last sample is the end of the route). `cfg` must be valid
/// ([`MotionConfig::validate`]); a route whose waypoints all coincide yields a single pose.
pub fn follow_route(route: &Route, cfg: &MotionConfig) -> Vec<Pose2> {
    let segs = segments(route, cfg);
    let Some(first) = segs.first() else {
        let p = route.waypoints.first().copied().unwrap_or_default();
        return vec![Pose2::new(p.x, p.y, 0.0)];
    };
    let total_s: f64 = segs.iter().map(Segment::duration_s).sum();
    let n_samples = (total_s * cfg.scan_rate_hz - 1e-9).ceil().max(0.0) as usize + 1;
    let mut poses = Vec::with_capacity(n_samples);
    let mut seg_index = 0usize;
    let mut seg_start_s = 0.0f64;
    let mut seg = *first;
    for k in 0..n_samples {
        let t = (k as f64 / cfg.scan_rate_hz).min(total_s);
        while t > seg_start_s + seg.duration_s() && seg_index + 1 < segs.len() {
            seg_start_s += seg.duration_s();
            seg_index += 1;
            seg = segs[seg_index];
        }
        poses.push(seg.pose_at(t - seg_start_s));
    }
    poses
}

#[cfg(test)]
mod tests {
    use super::*;

    fn square() -> Route {
        Route::new(vec![
            Point2::new(0.0, 0.0),
            Point2::new(4.0, 0.0),
            Point2::new(4.0, 3.0),
            Point2::new(0.0, 3.0),
            Point2::new(0.0, 0.0),
        ])
        .unwrap()
    }

    #[test]
    fn waypoints_file_with_comments_and_blank_lines_is_read() {
        let text = "# a route\n1.5 2\n\n  3 -4.25   # the corner\n5e-1 0\n";
        let route = parse_waypoints(text, "w.txt").unwrap();
        assert_eq!(
            route.waypoints,
            vec![
                Point2::new(1.5, 2.0),
                Point2::new(3.0, -4.25),
                Point2::new(0.5, 0.0)
            ]
        );
        assert_eq!(parse_waypoints(&route.to_text(), "again").unwrap(), route);
    }

    #[test]
    fn waypoint_with_missing_coordinate_is_rejected_with_line_number() {
        let err = parse_waypoints("0 0\n# c\n1\n", "w.txt").unwrap_err();
        assert!(
            matches!(err, SimError::WaypointSyntax { line: 3, .. }),
            "{err}"
        );
        assert!(err.to_string().contains("w.txt' line 3"), "{err}");
    }

    #[test]
    fn waypoint_with_bad_number_is_rejected_with_line_number() {
        let err = parse_waypoints("0 0\n1 nan\n", "w.txt").unwrap_err();
        assert!(
            matches!(err, SimError::WaypointSyntax { line: 2, .. }),
            "{err}"
        );
        let err = parse_waypoints("0 0\n1 2 3\n", "w.txt").unwrap_err();
        assert!(
            matches!(err, SimError::WaypointSyntax { line: 2, .. }),
            "{err}"
        );
    }

    #[test]
    fn single_waypoint_is_too_few() {
        let err = parse_waypoints("# only one\n1 1\n", "w.txt").unwrap_err();
        assert_eq!(
            err,
            SimError::TooFewWaypoints {
                name: "w.txt".into(),
                count: 1
            }
        );
        assert!(Route::new(vec![Point2::new(0.0, 0.0)]).is_err());
    }

    #[test]
    fn follower_passes_every_waypoint_and_ends_at_the_last() {
        let cfg = MotionConfig::default();
        let route = square();
        let poses = follow_route(&route, &cfg);
        let step = cfg.speed_mps / cfg.scan_rate_hz;
        for (i, w) in route.waypoints.iter().enumerate() {
            let nearest = poses
                .iter()
                .map(|p| distance(p.translation(), *w))
                .fold(f64::INFINITY, f64::min);
            assert!(nearest <= step / 2.0 + 1e-9, "waypoint {i}: {nearest}");
        }
        let last = poses.last().unwrap();
        assert!(distance(last.translation(), Point2::new(0.0, 0.0)) < 1e-9);
        let first = poses[0];
        assert!(first.x.abs() < 1e-12 && first.theta.abs() < 1e-12);
    }

    #[test]
    fn follower_moves_at_configured_speed_and_scan_rate() {
        let cfg = MotionConfig {
            speed_mps: 0.5,
            turn_rate_radps: 0.8,
            scan_rate_hz: 4.0,
        };
        let route = square();
        let poses = follow_route(&route, &cfg);
        let step = cfg.speed_mps / cfg.scan_rate_hz;
        let turn_step = cfg.turn_rate_radps / cfg.scan_rate_hz;
        let mut full_steps = 0;
        for w in poses.windows(2) {
            let d = distance(w[0].translation(), w[1].translation());
            let dtheta = wrap_angle(w[1].theta - w[0].theta).abs();
            assert!(d <= step + 1e-9, "moved {d} in one scan");
            assert!(dtheta <= turn_step + 1e-9, "turned {dtheta} in one scan");
            if (d - step).abs() < 1e-9 {
                full_steps += 1;
            }
        }
        // Duration: 14 m of driving and three 90° turns.
        let expected_s = 14.0 / 0.5 + 3.0 * std::f64::consts::FRAC_PI_2 / 0.8;
        let expected_n = (expected_s * 4.0).ceil() as usize + 1;
        assert_eq!(poses.len(), expected_n);
        assert!(full_steps as f64 > 0.8 * (14.0 / step), "{full_steps}");
    }

    #[test]
    fn heading_follows_the_direction_of_motion() {
        let poses = follow_route(&square(), &MotionConfig::default());
        for w in poses.windows(2) {
            let (dx, dy) = (w[1].x - w[0].x, w[1].y - w[0].y);
            // Between two samples on the same straight drive (a sample pair spanning a
            // corner moves along one heading and ends turned to the next).
            if dx.hypot(dy) > 1e-6 && w[0].theta == w[1].theta {
                let bearing = dy.atan2(dx);
                assert!(wrap_angle(bearing - w[1].theta).abs() < 1e-9);
            }
        }
    }

    #[test]
    fn u_turn_turns_in_place_by_pi() {
        let route = Route::new(vec![
            Point2::new(0.0, 0.0),
            Point2::new(2.0, 0.0),
            Point2::new(0.0, 0.0),
        ])
        .unwrap();
        let poses = follow_route(&route, &MotionConfig::default());
        let at_turn: Vec<_> = poses
            .iter()
            .filter(|p| distance(p.translation(), Point2::new(2.0, 0.0)) < 1e-9)
            .collect();
        // pi / 0.6 rad/s ≈ 5.2 s at 5 Hz: about 26 samples standing at the far end.
        assert!(at_turn.len() >= 25, "{}", at_turn.len());
        assert!(wrap_angle(poses.last().unwrap().theta - std::f64::consts::PI).abs() < 1e-9);
    }
}
