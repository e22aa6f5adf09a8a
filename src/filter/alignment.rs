//! The map frame turned so that the walls run along the grid's axes.
//!
//! An occupancy grid draws a wall that runs at an angle to its axes as a staircase of
//! cells, and the likelihood field built on those cells has a ripple along the wall. Scan
//! matching against such a map drifts: the simulated 1 km loop (`maps/long_loop`), whose
//! walls lie along the grid, maps to 0.006 m with the filter alone; the same log with its
//! odometry frame turned by 2°, 5°, 10°, 20° or 45° (the building the same, only the angle
//! between its walls and the grid changed) to 2.05, 0.68, 0.65, 0.78 and 0.81 m (README,
//! "Walls at an angle to the grid"). Most buildings are rectilinear, and the robot's
//! starting heading, which fixes the odometry frame, is at no particular angle to them.
//! So the filter maps in the odometry frame turned by the angle that puts the walls the
//! first scan sees along the axes, and the outputs are turned back.
//!
//! Walls within half a degree of the axes map as well as walls along them (the same log
//! turned by ±0.5°: 0.008–0.009 m; by 1°: 0.013 and 0.16 m; by 1.5°: 1.84 m), so the
//! frame is turned only when the angle is larger than [`MIN_TURN_RAD`]; below it the map
//! stays in the odometry's frame, as without the alignment. On the first scans of the
//! bundled worlds simulated with five seeds each (35 scans, walls truly along the axes)
//! the angle found is within 0.13° of 0.
//!
//! The angle comes in two steps. First, the one at which the first scan's endpoints,
//! turned by it, project most sharply onto the two axes: the sum over cells of the map's
//! resolution of the squared counts of endpoints per column and per row. Walls along an
//! axis put their endpoints into few columns (or rows); at any other angle they spread
//! over many. That resolves the angle to about a cell over a wall's length. Then the
//! walls that projection found are fitted with lines, robustly, and the median of their
//! angles refines it ([`line_fit_correction`]).

use crate::geometry::Point2;

/// The coarse search's step, radians (0.5°).
const COARSE_STEP_RAD: f64 = 0.5 * std::f64::consts::PI / 180.0;

/// The fine search's step around the coarse optimum, radians (0.02°).
const FINE_STEP_RAD: f64 = 0.02 * std::f64::consts::PI / 180.0;

/// Angles this small are left alone: the grid holds walls that close to its axes (0.5°).
pub const MIN_TURN_RAD: f64 = 0.5 * std::f64::consts::PI / 180.0;

/// The turn of the map frame for a first scan whose endpoints (odometry frame) are
/// `points`: [`axis_alignment`]'s angle when it exceeds [`MIN_TURN_RAD`], else 0.
pub fn frame_turn(points: &[Point2], cell_m: f64) -> f64 {
    axis_alignment(points, cell_m)
        .filter(|a| a.abs() > MIN_TURN_RAD)
        .unwrap_or(0.0)
}

/// Fewer endpoints than this give no angle.
pub const MIN_ENDPOINTS: usize = 20;

/// The angle in [−45°, 45°) by which `points` must be turned (counter-clockwise) for their
/// walls to run along the axes, judged on cells of `cell_m`; `None` with fewer than
/// [`MIN_ENDPOINTS`] points.
pub fn axis_alignment(points: &[Point2], cell_m: f64) -> Option<f64> {
    if points.len() < MIN_ENDPOINTS || cell_m.is_nan() || cell_m <= 0.0 {
        return None;
    }
    let quarter = std::f64::consts::FRAC_PI_2;
    let mut best = (f64::NEG_INFINITY, 0.0);
    let coarse = (quarter / COARSE_STEP_RAD).round() as i64;
    for i in 0..coarse {
        let a = -0.5 * quarter + i as f64 * COARSE_STEP_RAD;
        let s = sharpness(points, a, cell_m);
        if s > best.0 {
            best = (s, a);
        }
    }
    let centre = best.1;
    let fine = (COARSE_STEP_RAD / FINE_STEP_RAD).round() as i64;
    for i in -fine..=fine {
        let a = centre + i as f64 * FINE_STEP_RAD;
        let s = sharpness(points, a, cell_m);
        if s > best.0 {
            best = (s, a);
        }
    }
    // The projections resolve the angle only to about a cell over a wall's length; the
    // walls they found, fitted by least squares, give it to a fraction of that.
    let mut a = best.1;
    for _ in 0..2 {
        a += line_fit_correction(points, a, cell_m);
    }
    // Into [−45°, 45°): the score repeats every quarter turn.
    Some(a - quarter * ((a + 0.5 * quarter) / quarter).floor())
}

/// Sum of the squared counts of `points`, turned by `angle`, per column and per row of
/// cells of `cell_m`.
fn sharpness(points: &[Point2], angle: f64, cell_m: f64) -> f64 {
    let inv = 1.0 / cell_m;
    let cell = |v: f64| (v * inv).floor() as i64;
    let (mut cols, mut rows): (Vec<i64>, Vec<i64>) = turned(points, angle)
        .map(|(x, y)| (cell(x), cell(y)))
        .unzip();
    squared_run_counts(&mut cols) + squared_run_counts(&mut rows)
}

/// `points` turned by `angle` (counter-clockwise about the origin), as `(x, y)`.
fn turned(points: &[Point2], angle: f64) -> impl Iterator<Item = (f64, f64)> + '_ {
    let (s, c) = angle.sin_cos();
    points
        .iter()
        .map(move |p| (c * p.x - s * p.y, s * p.x + c * p.y))
}

/// Columns or rows of cells (after turning by `angle`) holding at least this many
/// endpoints are walls to fit.
const MIN_WALL_ENDPOINTS: usize = 8;

/// After a wall's first fit, endpoints farther than this from its line (pilasters, door
/// recesses, people) are left out and the line fitted again, twice.
const WALL_GATE_M: f64 = 0.03;

/// The small further turn that makes the walls found at `angle` run exactly along the
/// axes: each column (row) of cells with at least [`MIN_WALL_ENDPOINTS`] endpoints, more
/// than its neighbours, gives a wall of the endpoints within two cells of it, fitted with
/// a line `x = c + m·y` (`y = c + m·x`) by least squares, and again on the endpoints
/// within [`WALL_GATE_M`] of that line. The turn is the median of the walls' angles,
/// each weighted by the inverse variance of its slope (`n · var` of the coordinate along
/// the wall): one wall fitted through a recess does not move it.
fn line_fit_correction(points: &[Point2], angle: f64, cell_m: f64) -> f64 {
    let turned: Vec<(f64, f64)> = turned(points, angle).collect();
    // (angle, weight) of every wall.
    let mut walls: Vec<(f64, f64)> = Vec::new();
    // Walls along y: across = x, along = y; a slope m turns the wall by −atan(m), so the
    // correction is +atan(m). Walls along x: the opposite sign.
    for (axis, sign) in [(0usize, 1.0), (1, -1.0)] {
        let across = |q: &(f64, f64)| if axis == 0 { q.0 } else { q.1 };
        let along = |q: &(f64, f64)| if axis == 0 { q.1 } else { q.0 };
        let mut bins: std::collections::BTreeMap<i64, usize> = Default::default();
        for q in &turned {
            *bins.entry((across(q) / cell_m).floor() as i64).or_default() += 1;
        }
        let count = |b: i64| bins.get(&b).copied().unwrap_or(0);
        for (&b, &n) in &bins {
            if n < MIN_WALL_ENDPOINTS || n < count(b - 1) || n < count(b + 1) {
                continue;
            }
            let lo = (b - 2) as f64 * cell_m;
            let hi = (b + 3) as f64 * cell_m;
            let mut wall: Vec<(f64, f64)> = turned
                .iter()
                .filter(|q| (lo..hi).contains(&across(q)))
                .map(|q| (along(q), across(q)))
                .collect();
            let Some(mut line) = fit_line(&wall) else {
                continue;
            };
            for _ in 0..2 {
                let (mu, mv, _, m) = line;
                let near: Vec<(f64, f64)> = wall
                    .iter()
                    .copied()
                    .filter(|&(u, v)| (v - (mv + m * (u - mu))).abs() < WALL_GATE_M)
                    .collect();
                match fit_line(&near) {
                    Some(l) if near.len() >= 4 => {
                        line = l;
                        wall = near;
                    }
                    _ => break,
                }
            }
            let (_, _, suu, m) = line;
            walls.push((sign * m.atan(), suu));
        }
    }
    weighted_median(&mut walls).unwrap_or(0.0)
}

/// The least-squares line `v = mv + m·(u − mu)` through `(u, v)` points: `(mu, mv, Σ(u −
/// mu)², m)`, or `None` when the points do not spread along `u`.
fn fit_line(points: &[(f64, f64)]) -> Option<(f64, f64, f64, f64)> {
    if points.len() < 2 {
        return None;
    }
    let k = points.len() as f64;
    let (mu, mv) = points
        .iter()
        .fold((0.0, 0.0), |(a, b), &(u, v)| (a + u / k, b + v / k));
    let (suu, suv) = points.iter().fold((0.0, 0.0), |(a, b), &(u, v)| {
        (a + (u - mu) * (u - mu), b + (u - mu) * (v - mv))
    });
    (suu > 0.0).then(|| (mu, mv, suu, suv / suu))
}

/// The value at which the weights of the `(value, weight)` pairs below and above it are
/// equal; `None` for no pairs.
fn weighted_median(pairs: &mut [(f64, f64)]) -> Option<f64> {
    pairs.sort_by(|a, b| a.0.total_cmp(&b.0));
    let total: f64 = pairs.iter().map(|p| p.1).sum();
    let mut acc = 0.0;
    for &(v, w) in pairs.iter() {
        acc += w;
        if acc >= 0.5 * total {
            return Some(v);
        }
    }
    pairs.last().map(|p| p.0)
}

/// Σ over distinct values of (how often it occurs)².
fn squared_run_counts(v: &mut [i64]) -> f64 {
    v.sort_unstable();
    let mut total = 0.0;
    let mut run = 0.0f64;
    for i in 0..v.len() {
        run += 1.0;
        if i + 1 == v.len() || v[i + 1] != v[i] {
            total += run * run;
            run = 0.0;
        }
    }
    total
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Endpoints on the walls of a 6 m × 4 m room, centred on the origin, turned by `turn`.
    fn room(turn: f64) -> Vec<Point2> {
        let mut pts = Vec::new();
        for i in 0..=60 {
            let x = -3.0 + i as f64 * 0.1;
            pts.push(Point2::new(x, -2.0));
            pts.push(Point2::new(x, 2.0));
        }
        for i in 0..=40 {
            let y = -2.0 + i as f64 * 0.1;
            pts.push(Point2::new(-3.0, y));
            pts.push(Point2::new(3.0, y));
        }
        turned(&pts, turn).map(|(x, y)| Point2::new(x, y)).collect()
    }

    #[test]
    fn the_angle_turns_a_turned_room_back_onto_the_axes() {
        for deg in [0.0f64, 3.0, 17.3, 40.0, -25.0, 60.0] {
            let turned = room(deg.to_radians());
            let a = axis_alignment(&turned, 0.05).expect("enough points");
            // Turning by `a` undoes the room's turn, up to a quarter turn.
            let left = (deg.to_radians() + a) / std::f64::consts::FRAC_PI_2;
            let off = (left - left.round()).abs() * 90.0;
            assert!(off < 0.01, "{deg}°: left {off}° off the axes");
            assert!((-45.0..45.0).contains(&a.to_degrees()));
        }
    }

    #[test]
    fn walls_within_half_a_degree_of_the_axes_leave_the_frame_as_it_is() {
        assert_eq!(frame_turn(&room(0.3f64.to_radians()), 0.05), 0.0);
        assert_eq!(frame_turn(&room(-0.4f64.to_radians()), 0.05), 0.0);
        let t = frame_turn(&room(3.0f64.to_radians()), 0.05);
        assert!((t.to_degrees() + 3.0).abs() < 0.1, "{}", t.to_degrees());
    }

    #[test]
    fn too_few_endpoints_give_no_angle() {
        let pts = vec![Point2::new(1.0, 0.0); MIN_ENDPOINTS - 1];
        assert_eq!(axis_alignment(&pts, 0.05), None);
    }
}
