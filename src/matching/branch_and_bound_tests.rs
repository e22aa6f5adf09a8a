use super::*;
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64Mcg;

const RES: f64 = 0.05;

/// Points along the walls of an 8 m × 6 m room with a pillar, a niche and a doorway stub,
/// every 2.5 cm, in world coordinates (room centred at the origin).
fn room_points() -> Vec<(f64, f64)> {
    let mut pts = Vec::new();
    let mut wall = |a: (f64, f64), b: (f64, f64)| {
        let n = ((b.0 - a.0).hypot(b.1 - a.1) / 0.025).ceil() as usize;
        for i in 0..=n {
            let t = i as f64 / n as f64;
            pts.push((a.0 + (b.0 - a.0) * t, a.1 + (b.1 - a.1) * t));
        }
    };
    wall((-4.0, -3.0), (4.0, -3.0));
    wall((4.0, -3.0), (4.0, 3.0));
    wall((4.0, 3.0), (-4.0, 3.0));
    wall((-4.0, 3.0), (-4.0, -3.0));
    wall((1.0, 0.5), (1.4, 0.5));
    wall((1.4, 0.5), (1.4, 1.1));
    wall((-2.0, 3.0), (-2.0, 2.0));
    wall((-2.0, 2.0), (-1.2, 2.0));
    wall((2.5, -3.0), (2.5, -2.2));
    pts
}

/// A probability-like patch of the room: 1 in every cell a wall point falls in, 0.5 in
/// their 8-neighbours, 0.1 elsewhere (a blurred occupancy grid).
fn room_patch() -> ScorePatch {
    let (w, h) = (180usize, 140usize);
    let mut patch = ScorePatch {
        origin_x_m: -4.5,
        origin_y_m: -3.5,
        resolution_m: RES,
        width: w,
        height: h,
        values: vec![0.1; w * h],
    };
    let cells: Vec<(i64, i64)> = room_points()
        .iter()
        .map(|&(x, y)| patch.cell_of(x, y))
        .collect();
    for &(c, r) in &cells {
        for dr in -1..=1 {
            for dc in -1..=1 {
                let (cc, rr) = ((c + dc) as usize, (r + dr) as usize);
                let v = &mut patch.values[rr * w + cc];
                *v = v.max(0.5);
            }
        }
    }
    for &(c, r) in &cells {
        patch.values[r as usize * w + c as usize] = 1.0;
    }
    patch
}

/// The room's wall points seen from `pose`, every 3rd point.
fn scan_from(pose: Pose2) -> Vec<[f32; 2]> {
    let inv = pose.inverse();
    room_points()
        .iter()
        .step_by(3)
        .map(|&(x, y)| {
            let p = inv.transform_point(crate::geometry::Point2::new(x, y));
            [p.x as f32, p.y as f32]
        })
        .collect()
}

#[test]
fn levels_hold_the_max_over_the_block_starting_at_each_cell() {
    let mut rng = Pcg64Mcg::seed_from_u64(3);
    let (w, h) = (13usize, 9usize);
    let patch = ScorePatch {
        origin_x_m: 0.0,
        origin_y_m: 0.0,
        resolution_m: 0.1,
        width: w,
        height: h,
        // Values as a likelihood field stores them (u16 fixed point), which the levels
        // hold exactly.
        values: (0..w * h)
            .map(|_| rng.gen_range(0..=65535u16) as f32 / 65535.0)
            .collect(),
    };
    let grids = PrecomputedGrids::new(&patch, 4);
    assert_eq!(grids.depth(), 4);
    for (k, level) in grids.levels.iter().enumerate() {
        let size = 1i64 << k;
        for r in -size..h as i64 + 1 {
            for c in -size..w as i64 + 1 {
                let mut m = 0.0f32;
                for rr in r..r + size {
                    for cc in c..c + size {
                        m = m.max(patch.value(cc, rr));
                    }
                }
                assert_eq!(level.get(c, r), m, "level {k} cell ({c}, {r})");
            }
        }
    }
    let cells: usize = (0..4)
        .map(|k| (w + (1 << k) - 1) * (h + (1 << k) - 1))
        .sum();
    assert_eq!(grids.bytes(), cells * 2);
}

#[test]
fn scan_at_random_known_offsets_is_recovered_within_a_cell_and_an_angular_step() {
    let patch = room_patch();
    let grids = PrecomputedGrids::new(&patch, 6);
    let window = SearchWindow {
        linear_m: 0.5,
        angular_rad: 10f64.to_radians(),
    };
    let mut rng = Pcg64Mcg::seed_from_u64(42);
    for _ in 0..30 {
        let truth = Pose2::new(
            rng.gen_range(-1.5..1.5),
            rng.gen_range(-1.0..1.0),
            rng.gen_range(-3.1..3.1),
        );
        let points = scan_from(truth);
        let step = angular_step(&points, RES);
        let center = Pose2::new(
            truth.x + rng.gen_range(-0.4..0.4),
            truth.y + rng.gen_range(-0.4..0.4),
            truth.theta + rng.gen_range(-8f64..8.0).to_radians(),
        );
        let m = branch_and_bound(&grids, &points, center, &window, 0.5)
            .expect("the true pose scores far above 0.5");
        let dtheta = crate::geometry::wrap_angle(m.pose.theta - truth.theta).abs();
        assert!(
            (m.pose.x - truth.x).abs() <= RES + 1e-9
                && (m.pose.y - truth.y).abs() <= RES + 1e-9
                && dtheta <= step + 1e-9,
            "truth {truth:?}, from {center:?} found {:?} (step {step})",
            m.pose
        );
        assert!(m.score > 0.7, "score {}", m.score);
    }
}

/// A 8 m × 8 m patch at 0.1 m centred at the origin whose value falls off linearly with
/// the distance from `peak` (0 at 6 m): the best pose is the one nearest to putting the
/// points on it.
fn cone_patch(peak: (f64, f64)) -> ScorePatch {
    let (w, h) = (80usize, 80usize);
    let mut patch = ScorePatch {
        origin_x_m: -4.0,
        origin_y_m: -4.0,
        resolution_m: 0.1,
        width: w,
        height: h,
        values: vec![0.0; w * h],
    };
    for r in 0..h {
        for c in 0..w {
            let (x, y) = (-4.0 + (c as f64 + 0.5) * 0.1, -4.0 + (r as f64 + 0.5) * 0.1);
            let d = (x - peak.0).hypot(y - peak.1);
            patch.values[r * w + c] = (1.0 - d / 6.0).max(0.0) as f32;
        }
    }
    patch
}

#[test]
fn a_match_the_window_cuts_off_is_on_its_edge_and_one_inside_is_not() {
    let both = |patch: &ScorePatch, points: &[[f32; 2]], window: &SearchWindow| {
        let grids = PrecomputedGrids::new(patch, 3);
        let fast = branch_and_bound(&grids, points, Pose2::IDENTITY, window, 0.0).unwrap();
        let slow = exhaustive_search(&grids, points, Pose2::IDENTITY, window, 0.0).unwrap();
        assert_eq!(fast.on_edge, slow.on_edge, "{fast:?} against {slow:?}");
        fast
    };
    let point = [[0.0f32, 0.0]];
    let fixed = |linear_m| SearchWindow {
        linear_m,
        angular_rad: 0.0,
    };
    // The peak 0.3 m away, inside a 0.5 m window: found there (within a cell), not on
    // the edge.
    let m = both(&cone_patch((0.3, -0.2)), &point, &fixed(0.5));
    assert!(
        (m.pose.x - 0.3).abs() < 0.11 && (m.pose.y + 0.2).abs() < 0.11,
        "{m:?}"
    );
    assert!(!m.on_edge, "{m:?}");
    // 1.5 m away: the window holds only the poses on the way to it, and the best is on
    // its edge.
    let m = both(&cone_patch((1.5, 0.0)), &point, &fixed(0.5));
    assert!(m.on_edge && (m.pose.x - 0.5).abs() < 1e-9, "{m:?}");
    // A point 2 m ahead and the peak 2 m to the left: reached by turning 90 degrees, the
    // window turns 30; its best heading is its outermost.
    let m = both(
        &cone_patch((0.0, 2.0)),
        &[[2.0, 0.0]],
        &SearchWindow {
            linear_m: 0.0,
            angular_rad: 30f64.to_radians(),
        },
    );
    assert!(m.on_edge && m.pose.theta > 25f64.to_radians(), "{m:?}");
    let m = both(
        &cone_patch((2.0f64 * 0.2f64.cos(), 2.0 * 0.2f64.sin())),
        &[[2.0, 0.0]],
        &SearchWindow {
            linear_m: 0.0,
            angular_rad: 30f64.to_radians(),
        },
    );
    assert!(!m.on_edge && (m.pose.theta - 0.2).abs() < 0.06, "{m:?}");
}

#[test]
fn branch_and_bound_equals_exhaustive_search_on_small_random_cases() {
    let mut rng = Pcg64Mcg::seed_from_u64(7);
    for case in 0..25 {
        let (w, h) = (rng.gen_range(10..40), rng.gen_range(10..40));
        let patch = ScorePatch {
            origin_x_m: rng.gen_range(-1.0..1.0),
            origin_y_m: rng.gen_range(-1.0..1.0),
            resolution_m: 0.1,
            width: w,
            height: h,
            values: (0..w * h).map(|_| rng.gen_range(0.0f32..1.0)).collect(),
        };
        let depth = rng.gen_range(1..5);
        let grids = PrecomputedGrids::new(&patch, depth);
        let n = rng.gen_range(1..30);
        let points: Vec<[f32; 2]> = (0..n)
            .map(|_| [rng.gen_range(-2.0f32..2.0), rng.gen_range(-2.0f32..2.0)])
            .collect();
        let center = Pose2::new(
            patch.origin_x_m + w as f64 * 0.05,
            patch.origin_y_m + h as f64 * 0.05,
            rng.gen_range(-3.0..3.0),
        );
        let window = SearchWindow {
            linear_m: rng.gen_range(0.0..0.7),
            angular_rad: rng.gen_range(0.0..0.3),
        };
        let min_score = rng.gen_range(0.0..0.6);
        let fast = branch_and_bound(&grids, &points, center, &window, min_score);
        let slow = exhaustive_search(&grids, &points, center, &window, min_score);
        match (fast, slow) {
            (None, None) => {}
            (Some(f), Some(s)) => {
                assert_eq!(f.score, s.score, "case {case}: scores differ");
                assert!(
                    f.nodes_visited <= s.nodes_visited * 2,
                    "case {case}: {} nodes against {}",
                    f.nodes_visited,
                    s.nodes_visited
                );
            }
            (f, s) => panic!("case {case}: bnb {f:?}, exhaustive {s:?}"),
        }
    }
}

#[test]
fn branch_and_bound_visits_far_fewer_nodes_than_exhaustive_search_on_the_room() {
    let patch = room_patch();
    let grids = PrecomputedGrids::new(&patch, 6);
    let truth = Pose2::new(0.3, -0.2, 0.7);
    let points = scan_from(truth);
    let window = SearchWindow {
        linear_m: 0.6,
        angular_rad: 0.1,
    };
    let center = Pose2::new(0.1, 0.1, 0.65);
    let fast = branch_and_bound(&grids, &points, center, &window, 0.3).unwrap();
    let slow = exhaustive_search(&grids, &points, center, &window, 0.3).unwrap();
    assert_eq!(fast.score, slow.score);
    assert_eq!(fast.pose, slow.pose);
    assert!(
        fast.nodes_visited * 10 < slow.nodes_visited,
        "{} nodes against {}",
        fast.nodes_visited,
        slow.nodes_visited
    );
}

#[test]
fn nothing_is_returned_below_min_score() {
    let patch = room_patch();
    let grids = PrecomputedGrids::new(&patch, 5);
    let truth = Pose2::new(-0.5, 0.4, -1.2);
    let points = scan_from(truth);
    let window = SearchWindow {
        linear_m: 0.2,
        angular_rad: 0.05,
    };
    let best = branch_and_bound(&grids, &points, truth, &window, 0.0).unwrap();
    assert!(branch_and_bound(&grids, &points, truth, &window, best.score + 1e-6).is_none());
    let at = branch_and_bound(&grids, &points, truth, &window, best.score).unwrap();
    assert_eq!(at.score, best.score);
    // A scan of the room shifted 2 m away from any wall structure scores low.
    let wrong = Pose2::new(truth.x + 20.0, truth.y, truth.theta);
    assert!(branch_and_bound(&grids, &points, wrong, &window, 0.05).is_none());
}

#[test]
fn points_off_the_patch_score_zero() {
    let patch = ScorePatch {
        origin_x_m: 0.0,
        origin_y_m: 0.0,
        resolution_m: 0.1,
        width: 10,
        height: 10,
        values: vec![1.0; 100],
    };
    let grids = PrecomputedGrids::new(&patch, 3);
    let still = SearchWindow {
        linear_m: 0.0,
        angular_rad: 0.0,
    };
    // Two points on the patch, two past its right edge.
    let points = [[0.2f32, 0.5], [0.5, 0.5], [1.5, 0.5], [3.0, 0.5]];
    let m = branch_and_bound(&grids, &points, Pose2::IDENTITY, &still, 0.0).unwrap();
    assert_eq!(m.score, 0.5);
    let all_off = [[-5.0f32, 0.0], [20.0, 20.0]];
    let m = branch_and_bound(&grids, &all_off, Pose2::IDENTITY, &still, 0.0).unwrap();
    assert_eq!(m.score, 0.0);
    assert!(branch_and_bound(&grids, &all_off, Pose2::IDENTITY, &still, 0.01).is_none());
}

#[test]
fn inconsistent_patch_and_empty_scan_find_nothing() {
    let bad = ScorePatch {
        origin_x_m: 0.0,
        origin_y_m: 0.0,
        resolution_m: 0.1,
        width: 10,
        height: 10,
        values: vec![1.0; 7],
    };
    let grids = PrecomputedGrids::new(&bad, 3);
    let window = SearchWindow {
        linear_m: 0.3,
        angular_rad: 0.1,
    };
    assert!(branch_and_bound(&grids, &[[0.1, 0.1]], Pose2::IDENTITY, &window, 0.01).is_none());
    let good = ScorePatch {
        values: vec![1.0; 100],
        ..bad
    };
    let grids = PrecomputedGrids::new(&good, 3);
    assert!(branch_and_bound(&grids, &[], Pose2::IDENTITY, &window, 0.0).is_none());
}
