//! Map quality: an estimated occupancy map scored against a true one in the same world frame.
//!
//! Sources: precision, recall and their harmonic mean F1 are the retrieval measures of
//! C. J. van Rijsbergen, "Information Retrieval" (2nd ed., 1979, ch. 7), applied to occupied
//! cells with a distance tolerance. The mean distance from every estimated wall cell to the
//! nearest true one follows the average-distance-to-nearest-neighbour map comparison of
//! R. Yagfarov, M. Ivanou, I. Afanasyev, "Map Comparison of Lidar-based 2D SLAM Algorithms
//! Using Precise Ground Truth", ICARCV 2018; here it is computed in both directions.
//! Distances come from the exact Euclidean distance transform of Felzenszwalb &
//! Huttenlocher 2012 (see [`super::distance_transform`]).
//!
//! Geometry: the maps may differ in resolution and origin (their yaw must be 0). A cell is
//! represented by its centre; the distance from a world point to the walls of a map is the
//! map's distance transform (centre to centre, in metres) **sampled at the cell containing the
//! point**. For a point outside that map's raster, it is the value at the nearest border cell
//! plus the distance from the point to that cell's centre (an upper bound by the triangle
//! inequality; exact when the nearest wall lies straight behind the border).
//!
//! Alignment: a SLAM map lives in the frame of its first pose, and an error in the first
//! metres' heading turns the whole map about it; at 350 m, 0.02° is 12 cm, more than the
//! usual one-cell tolerance, though every wall is where the map's own frame puts it. The
//! trajectory error is measured after the least-squares rigid alignment of the estimate to
//! the truth (Horn 1987, see [`super::ate`]) for that reason. With
//! [`MapQualityOptions::alignment`] the map is scored after the same kind of transform:
//! every estimated point is carried into the true frame by it, and every true point back by
//! its inverse, before the distance fields are sampled (no raster is resampled).
//!
//! Where a ratio has an empty denominator it is reported as 0, never NaN: no estimated walls
//! gives precision 0, no true walls recall 0, both 0 give F1 0.

use super::distance_transform::squared_distance_transform;
use super::relations::EvalError;
use crate::export::{CellState, OccupancyImage};
use crate::geometry::{Point2, Pose2};
use serde::Serialize;
use std::fmt;

/// Options of [`evaluate_map`].
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct MapQualityOptions {
    /// A wall cell counts as found when it lies within this distance of a wall cell of the
    /// other map, metres. `None` = one cell of the coarser map.
    pub tolerance_m: Option<f64>,
    /// The rigid transform that carries the estimate's frame into the truth's
    /// (`true point = alignment ⊕ estimated point`), e.g. [`super::AteReport::alignment`]
    /// of the map's trajectory against the true one. `None` = the frames are the same.
    pub alignment: Option<Pose2>,
}

/// Result of [`evaluate_map`].
///
/// "Observed true walls" are the true occupied cells within the tolerance of a cell the
/// estimate knows (free or occupied): the walls the estimate had a chance to see. `recall`,
/// `f1` and the truth-to-estimate distances use them; `recall_all` and `f1_all` use every true
/// wall, so a partly explored map scores low there.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MapQualityReport {
    /// Tolerance used, metres.
    pub tolerance_m: f64,
    /// The transform applied to the estimate before scoring, if any (see the options).
    pub alignment: Option<Pose2>,
    /// Occupied cells in the estimate.
    pub estimate_occupied_cells: usize,
    /// Occupied cells in the truth.
    pub truth_occupied_cells: usize,
    /// True occupied cells within the tolerance of the estimate's known space.
    pub truth_occupied_observed_cells: usize,
    /// Share of estimated occupied cells within the tolerance of a true occupied cell.
    pub precision: f64,
    /// Share of observed true walls within the tolerance of an estimated occupied cell.
    pub recall: f64,
    /// Share of all true occupied cells within the tolerance of an estimated occupied cell.
    pub recall_all: f64,
    /// Harmonic mean of `precision` and `recall`.
    pub f1: f64,
    /// Harmonic mean of `precision` and `recall_all`.
    pub f1_all: f64,
    /// Mean distance from estimated walls to the nearest true wall, metres (`None` when
    /// either map has no wall).
    pub estimate_to_truth_mean_m: Option<f64>,
    /// 95th percentile (nearest rank) of the same distances, metres.
    pub estimate_to_truth_p95_m: Option<f64>,
    /// Mean distance from observed true walls to the nearest estimated wall, metres
    /// (`None` when there is no observed true wall or no estimated wall).
    pub truth_to_estimate_mean_m: Option<f64>,
    /// 95th percentile (nearest rank) of the same distances, metres.
    pub truth_to_estimate_p95_m: Option<f64>,
    /// Share of true free cells that the estimate calls occupied (sampled at the true cell
    /// centres, no tolerance).
    pub false_occupied_rate: f64,
    /// Share of the true known cells (free or occupied) that the estimate knows.
    pub estimate_known: f64,
}

impl fmt::Display for MapQualityReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let m = |v: Option<f64>| v.map_or("n/a".to_string(), |d| format!("{d:.4} m"));
        writeln!(f, "map quality (tolerance {:.4} m)", self.tolerance_m)?;
        if let Some(a) = self.alignment {
            writeln!(
                f,
                "  estimate aligned to the truth by x {:+.4} m, y {:+.4} m, θ {:+.5}°",
                a.x,
                a.y,
                a.theta.to_degrees()
            )?;
        }
        writeln!(
            f,
            "  walls: {} estimated, {} true ({} observed)",
            self.estimate_occupied_cells,
            self.truth_occupied_cells,
            self.truth_occupied_observed_cells
        )?;
        writeln!(
            f,
            "  precision {:.4}, recall {:.4} (all walls {:.4}), F1 {:.4} (all walls {:.4})",
            self.precision, self.recall, self.recall_all, self.f1, self.f1_all
        )?;
        writeln!(
            f,
            "  estimate -> truth: mean {}, p95 {}",
            m(self.estimate_to_truth_mean_m),
            m(self.estimate_to_truth_p95_m)
        )?;
        writeln!(
            f,
            "  truth -> estimate: mean {}, p95 {}",
            m(self.truth_to_estimate_mean_m),
            m(self.truth_to_estimate_p95_m)
        )?;
        writeln!(
            f,
            "  false occupied {:.4}, estimate known {:.4}",
            self.false_occupied_rate, self.estimate_known
        )
    }
}

/// Scores `estimate` against `truth`. Both maps must have a finite positive resolution, a
/// finite origin, zero yaw and `width * height` cells; the tolerance must be finite and ≥ 0.
pub fn evaluate_map(
    estimate: &OccupancyImage,
    truth: &OccupancyImage,
    opts: MapQualityOptions,
) -> Result<MapQualityReport, EvalError> {
    validate(estimate, "estimated")?;
    validate(truth, "true")?;
    let tolerance_m = opts
        .tolerance_m
        .unwrap_or(estimate.resolution_m.max(truth.resolution_m));
    if !(tolerance_m.is_finite() && tolerance_m >= 0.0) {
        return Err(EvalError::InvalidArgument {
            name: "tolerance_m",
            value: tolerance_m,
            expected: "a finite distance in metres >= 0",
        });
    }
    if let Some(a) = opts.alignment {
        if !a.is_finite() {
            return Err(EvalError::InvalidArgument {
                name: "alignment",
                value: f64::NAN,
                expected: "a finite rigid transform",
            });
        }
    }
    // Slack for rounding in distances that equal the tolerance on paper.
    let within = |d: f64| d <= tolerance_m * (1.0 + 1e-9);
    // Estimated points into the true frame, and true points back.
    let to_truth = opts.alignment.unwrap_or_default();
    let to_estimate = to_truth.inverse();
    let carry = |t: Pose2, (x, y): (f64, f64)| {
        let p = t.transform_point(Point2::new(x, y));
        (p.x, p.y)
    };

    let truth_walls = DistanceField::new(truth, |s| s == CellState::Occupied);
    let estimate_walls = DistanceField::new(estimate, |s| s == CellState::Occupied);
    let estimate_known = DistanceField::new(estimate, |s| s != CellState::Unknown);

    let mut est_to_truth = Vec::new();
    for (col, row) in cells_in(estimate, CellState::Occupied) {
        let (x, y) = carry(to_truth, estimate.cell_center(col, row));
        est_to_truth.push(truth_walls.distance_m(x, y));
    }
    let mut truth_to_est = Vec::new(); // observed true walls only
    let mut found_all = 0usize;
    let truth_occupied_cells = truth.count(CellState::Occupied);
    for (col, row) in cells_in(truth, CellState::Occupied) {
        let (x, y) = carry(to_estimate, truth.cell_center(col, row));
        let d = estimate_walls.distance_m(x, y);
        if within(d) {
            found_all += 1;
        }
        if within(estimate_known.distance_m(x, y)) {
            truth_to_est.push(d);
        }
    }
    let precision = ratio(
        est_to_truth.iter().filter(|d| within(**d)).count(),
        est_to_truth.len(),
    );
    let recall = ratio(
        truth_to_est.iter().filter(|d| within(**d)).count(),
        truth_to_est.len(),
    );
    let recall_all = ratio(found_all, truth_occupied_cells);

    let (mut true_free, mut false_occupied, mut true_known, mut known) = (0, 0, 0, 0);
    for row in 0..truth.height as i64 {
        for col in 0..truth.width as i64 {
            let Some(state) = truth.get(col, row) else {
                continue;
            };
            if state == CellState::Unknown {
                continue;
            }
            let (x, y) = carry(to_estimate, truth.cell_center(col, row));
            let est = estimate.state_at(x, y);
            true_known += 1;
            known += usize::from(est != CellState::Unknown);
            if state == CellState::Free {
                true_free += 1;
                false_occupied += usize::from(est == CellState::Occupied);
            }
        }
    }

    let (e2t_mean, e2t_p95) = mean_and_p95(est_to_truth);
    let (t2e_mean, t2e_p95) = mean_and_p95(truth_to_est.clone());
    Ok(MapQualityReport {
        tolerance_m,
        alignment: opts.alignment,
        estimate_occupied_cells: estimate.count(CellState::Occupied),
        truth_occupied_cells,
        truth_occupied_observed_cells: truth_to_est.len(),
        precision,
        recall,
        recall_all,
        f1: f1(precision, recall),
        f1_all: f1(precision, recall_all),
        estimate_to_truth_mean_m: e2t_mean,
        estimate_to_truth_p95_m: e2t_p95,
        truth_to_estimate_mean_m: t2e_mean,
        truth_to_estimate_p95_m: t2e_p95,
        false_occupied_rate: ratio(false_occupied, true_free),
        estimate_known: ratio(known, true_known),
    })
}

fn validate(map: &OccupancyImage, which: &'static str) -> Result<(), EvalError> {
    let bad = |problem: String| Err(EvalError::BadMap { which, problem });
    if !(map.resolution_m.is_finite() && map.resolution_m > 0.0) {
        return bad(format!(
            "resolution {} m is not a positive number; check the map's YAML 'resolution'",
            map.resolution_m
        ));
    }
    if !(map.origin_x_m.is_finite() && map.origin_y_m.is_finite()) {
        return bad("origin is not finite; check the map's YAML 'origin'".to_string());
    }
    if map.origin_yaw_rad != 0.0 {
        return bad(format!(
            "origin yaw is {} rad; only maps with yaw 0 can be compared (rotate the map \
             into the world frame first)",
            map.origin_yaw_rad
        ));
    }
    if map.width.checked_mul(map.height) != Some(map.cells.len()) {
        return bad(format!(
            "{} cells for a {}x{} raster",
            map.cells.len(),
            map.width,
            map.height
        ));
    }
    Ok(())
}

/// `(col, row)` of every cell of `map` in state `s`.
fn cells_in(map: &OccupancyImage, s: CellState) -> impl Iterator<Item = (i64, i64)> + '_ {
    let width = map.width.max(1);
    map.cells
        .iter()
        .enumerate()
        .filter(move |(_, &c)| c == s)
        .map(move |(i, _)| ((i % width) as i64, (i / width) as i64))
}

fn ratio(num: usize, den: usize) -> f64 {
    if den == 0 {
        0.0
    } else {
        num as f64 / den as f64
    }
}

fn f1(precision: f64, recall: f64) -> f64 {
    if precision + recall > 0.0 {
        2.0 * precision * recall / (precision + recall)
    } else {
        0.0
    }
}

/// Mean and nearest-rank 95th percentile; `None` for an empty or infinite sample.
fn mean_and_p95(mut d: Vec<f64>) -> (Option<f64>, Option<f64>) {
    if d.is_empty() || d.iter().any(|v| !v.is_finite()) {
        return (None, None);
    }
    let mean = d.iter().sum::<f64>() / d.len() as f64;
    d.sort_by(f64::total_cmp);
    let rank = ((0.95 * d.len() as f64).ceil() as usize).clamp(1, d.len());
    (Some(mean), Some(d[rank - 1]))
}

/// Distance, in metres, from any world point to the nearest "site" cell of one map.
struct DistanceField<'a> {
    map: &'a OccupancyImage,
    /// Centre-to-centre distance in cells, row-major like the map.
    cells: Vec<f64>,
}

impl<'a> DistanceField<'a> {
    fn new(map: &'a OccupancyImage, is_site: impl Fn(CellState) -> bool) -> Self {
        let sites: Vec<bool> = map.cells.iter().map(|&c| is_site(c)).collect();
        let mut cells = squared_distance_transform(map.width, map.height, &sites);
        for v in &mut cells {
            *v = v.sqrt();
        }
        DistanceField { map, cells }
    }

    /// See the module documentation for points outside the raster.
    fn distance_m(&self, x_m: f64, y_m: f64) -> f64 {
        let m = self.map;
        if m.width == 0 || m.height == 0 {
            return f64::INFINITY;
        }
        let (col, row) = m.cell_of(x_m, y_m);
        let c = col.clamp(0, m.width as i64 - 1);
        let r = row.clamp(0, m.height as i64 - 1);
        let at = self.cells[r as usize * m.width + c as usize] * m.resolution_m;
        if (c, r) == (col, row) {
            return at;
        }
        let (cx, cy) = m.cell_center(c, r);
        at + (x_m - cx).hypot(y_m - cy)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Axis-aligned rectangle `[x0, x1) × [y0, y1)`, metres.
    type Rect = (f64, f64, f64, f64);

    /// A map whose cells are occupied where their centre lies in a wall, free elsewhere.
    fn raster(res: f64, ox: f64, oy: f64, w: usize, h: usize, walls: &[Rect]) -> OccupancyImage {
        let mut map = OccupancyImage::new(w, h, res, ox, oy, CellState::Free);
        for row in 0..h as i64 {
            for col in 0..w as i64 {
                let (x, y) = map.cell_center(col, row);
                if walls
                    .iter()
                    .any(|&(x0, y0, x1, y1)| x >= x0 && x < x1 && y >= y0 && y < y1)
                {
                    map.set(col, row, CellState::Occupied);
                }
            }
        }
        map
    }

    /// A room with an inner wall, on a 10 m × 8 m world.
    const ROOM: [Rect; 5] = [
        (1.0, 1.0, 9.0, 1.1),
        (1.0, 6.9, 9.0, 7.0),
        (1.0, 1.0, 1.1, 7.0),
        (8.9, 1.0, 9.0, 7.0),
        (4.0, 1.0, 4.2, 5.0),
    ];

    fn eval(est: &OccupancyImage, truth: &OccupancyImage) -> MapQualityReport {
        evaluate_map(est, truth, MapQualityOptions::default()).expect("valid maps")
    }

    #[test]
    fn identical_maps_score_f1_one_and_zero_distances() {
        let truth = raster(0.05, 0.0, 0.0, 200, 160, &ROOM);
        let r = eval(&truth, &truth);
        assert_eq!((r.precision, r.recall, r.recall_all), (1.0, 1.0, 1.0));
        assert_eq!((r.f1, r.f1_all), (1.0, 1.0));
        assert_eq!(r.estimate_to_truth_mean_m, Some(0.0));
        assert_eq!(r.estimate_to_truth_p95_m, Some(0.0));
        assert_eq!(r.truth_to_estimate_mean_m, Some(0.0));
        assert_eq!(r.truth_to_estimate_p95_m, Some(0.0));
        assert_eq!((r.false_occupied_rate, r.estimate_known), (0.0, 1.0));
        assert_eq!(r.tolerance_m, 0.05);
        assert!(r.to_string().contains("F1 1.0000"));
    }

    /// `truth` seen from a frame turned by `turn` (estimate = `turn`⁻¹ ⊕ truth), sampled
    /// cell by cell at the estimate's own raster: what a map whose first heading was off
    /// looks like.
    fn seen_from(truth: &OccupancyImage, turn: Pose2) -> OccupancyImage {
        let mut est = truth.clone();
        for row in 0..est.height as i64 {
            for col in 0..est.width as i64 {
                let (x, y) = est.cell_center(col, row);
                let p = turn.transform_point(Point2::new(x, y));
                est.set(col, row, truth.state_at(p.x, p.y));
            }
        }
        est
    }

    #[test]
    fn a_map_turned_about_its_start_scores_whole_only_once_aligned() {
        let truth = raster(0.05, 0.0, 0.0, 200, 160, &ROOM);
        // 1.5° about (1, 1): the far walls move by 15–25 cm, three to five cells.
        let start = Pose2::new(1.0, 1.0, 0.0);
        let turn = start
            .compose(Pose2::new(0.0, 0.0, 1.5_f64.to_radians()))
            .compose(start.inverse());
        let est = seen_from(&truth, turn);
        let as_is = eval(&est, &truth);
        assert!(as_is.f1 < 0.7, "in the frames as they are: {as_is}");
        let aligned = evaluate_map(
            &est,
            &truth,
            MapQualityOptions {
                alignment: Some(turn),
                ..Default::default()
            },
        )
        .expect("valid maps");
        assert!(aligned.f1 > 0.97, "aligned: {aligned}");
        assert!(aligned.false_occupied_rate < 0.01, "aligned: {aligned}");
        assert_eq!(aligned.alignment, Some(turn));
        assert!(aligned.to_string().contains("aligned to the truth"));
        // The wrong way round makes it worse, not better.
        let wrong = evaluate_map(
            &est,
            &truth,
            MapQualityOptions {
                alignment: Some(turn.inverse()),
                ..Default::default()
            },
        )
        .expect("valid maps");
        assert!(wrong.f1 < as_is.f1, "{wrong}");
    }

    #[test]
    fn an_alignment_that_is_not_finite_is_an_error() {
        let truth = raster(0.05, 0.0, 0.0, 40, 40, &ROOM);
        let r = evaluate_map(
            &truth,
            &truth,
            MapQualityOptions {
                alignment: Some(Pose2::new(f64::NAN, 0.0, 0.0)),
                ..Default::default()
            },
        );
        assert!(r.is_err());
    }

    #[test]
    fn walls_shifted_by_three_cells_are_three_cells_away() {
        let res = 0.05;
        // Parallel vertical walls of different lengths, far apart.
        let walls = [
            (1.0, 1.0, 1.05, 6.0),
            (3.0, 2.0, 3.05, 4.0),
            (6.0, 0.5, 6.05, 7.5),
        ];
        let truth = raster(res, 0.0, 0.0, 160, 160, &walls);
        let mut est = truth.clone();
        est.origin_x_m += 3.0 * res;
        let r = eval(&est, &truth);
        for d in [
            r.estimate_to_truth_mean_m,
            r.estimate_to_truth_p95_m,
            r.truth_to_estimate_mean_m,
            r.truth_to_estimate_p95_m,
        ] {
            let d = d.expect("walls on both sides");
            assert!((d - 3.0 * res).abs() < 1e-9, "{d}");
        }
        assert_eq!((r.precision, r.recall), (0.0, 0.0));
        // With a tolerance of three cells, every wall is found.
        let loose = evaluate_map(
            &est,
            &truth,
            MapQualityOptions {
                tolerance_m: Some(3.0 * res),
                ..Default::default()
            },
        )
        .expect("valid maps");
        assert_eq!((loose.precision, loose.recall, loose.f1), (1.0, 1.0, 1.0));
    }

    #[test]
    fn shifted_room_has_mean_distance_at_most_the_shift() {
        let res = 0.05;
        let truth = raster(res, 0.0, 0.0, 200, 160, &ROOM);
        let mut est = truth.clone();
        est.origin_x_m += 3.0 * res;
        let r = eval(&est, &truth);
        let mean = r.estimate_to_truth_mean_m.expect("walls");
        assert!(mean > 0.0 && mean <= 3.0 * res + 1e-9, "{mean}");
        assert!(r.false_occupied_rate > 0.0);
    }

    #[test]
    fn empty_estimate_has_zero_recall_and_precision() {
        let truth = raster(0.05, 0.0, 0.0, 200, 160, &ROOM);
        for fill in [CellState::Unknown, CellState::Free] {
            let est = OccupancyImage::new(200, 160, 0.05, 0.0, 0.0, fill);
            let r = eval(&est, &truth);
            assert_eq!((r.precision, r.recall, r.recall_all), (0.0, 0.0, 0.0));
            assert_eq!((r.f1, r.f1_all), (0.0, 0.0));
            assert_eq!(r.estimate_to_truth_mean_m, None);
            assert_eq!(r.truth_to_estimate_mean_m, None);
            assert_eq!(r.false_occupied_rate, 0.0);
            let known = if fill == CellState::Free { 1.0 } else { 0.0 };
            assert_eq!(r.estimate_known, known);
            assert!(r.to_string().contains("n/a"));
        }
    }

    #[test]
    fn coarser_estimate_of_same_walls_scores_f1_near_one() {
        let truth = raster(0.05, 0.0, 0.0, 200, 160, &ROOM);
        let est = raster(0.1, -0.5, -0.3, 110, 90, &ROOM);
        let r = eval(&est, &truth);
        assert_eq!(r.tolerance_m, 0.1);
        assert!(r.f1 > 0.99 && r.f1_all > 0.99, "{r}");
        assert!(r.estimate_to_truth_mean_m.expect("walls") < 0.05, "{r}");
        assert!(r.truth_to_estimate_mean_m.expect("walls") < 0.05, "{r}");
        assert!((r.estimate_known - 1.0).abs() < 1e-12);
    }

    #[test]
    fn partly_observed_estimate_separates_observed_and_all_recall() {
        let truth = raster(0.05, 0.0, 0.0, 200, 160, &ROOM);
        let mut est = truth.clone();
        // The estimate never saw the right half of the world.
        for row in 0..160 {
            for col in 100..200 {
                est.set(col, row, CellState::Unknown);
            }
        }
        let r = eval(&est, &truth);
        assert_eq!((r.precision, r.recall), (1.0, 1.0));
        assert!(r.recall_all > 0.3 && r.recall_all < 0.7, "{r}");
        assert!(r.truth_occupied_observed_cells < r.truth_occupied_cells);
        assert!(r.estimate_known > 0.4 && r.estimate_known < 0.6);
    }

    #[test]
    fn point_outside_true_raster_adds_distance_to_the_border() {
        // Truth: 10 × 10 at 0.1 m, a wall along its left column.
        let truth = raster(0.1, 0.0, 0.0, 10, 10, &[(0.0, 0.0, 0.1, 1.0)]);
        // Estimate: one wall cell centred at (-0.55, 0.55), outside the truth.
        let mut est = OccupancyImage::new(3, 3, 0.1, -0.6, 0.5, CellState::Free);
        est.set(0, 0, CellState::Occupied);
        let r = eval(&est, &truth);
        let d = r.estimate_to_truth_mean_m.expect("walls");
        assert!((d - 0.6).abs() < 1e-9, "{d}");
    }

    #[test]
    fn rotated_or_inconsistent_maps_are_rejected() {
        let good = raster(0.1, 0.0, 0.0, 10, 10, &[]);
        let mut yawed = good.clone();
        yawed.origin_yaw_rad = 0.1;
        let msg = evaluate_map(&yawed, &good, MapQualityOptions::default())
            .unwrap_err()
            .to_string();
        assert!(
            msg.contains("estimated map") && msg.contains("yaw"),
            "{msg}"
        );
        let mut short = good.clone();
        short.cells.pop();
        assert!(evaluate_map(&good, &short, MapQualityOptions::default()).is_err());
        let mut zero = good.clone();
        zero.resolution_m = 0.0;
        assert!(evaluate_map(&good, &zero, MapQualityOptions::default()).is_err());
        let neg = MapQualityOptions {
            tolerance_m: Some(-1.0),
            ..Default::default()
        };
        assert!(evaluate_map(&good, &good, neg).is_err());
    }
}
