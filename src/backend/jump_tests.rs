use super::*;
use crate::backend::solver::tests::square_loop;
use crate::backend::solver::{solve_rejecting_outliers, RobustLoss, SolverConfig};
use crate::filter::MotionModelConfig;

/// Straight 0.5 m steps east.
fn straight(n: usize) -> Vec<Pose2> {
    (0..n)
        .map(|k| Pose2::new(0.5 * k as f64, 0.0, 0.0))
        .collect()
}

#[test]
fn a_jump_is_a_step_the_odometry_did_not_make() {
    let odometry = straight(10);
    let mut poses = odometry.clone();
    // The matcher's usual corrections: 2 cm and 0.3° on every step.
    for (k, p) in poses.iter_mut().enumerate() {
        *p = Pose2::new(p.x + 0.02 * (k % 2) as f64, p.y, 0.005 * (k % 2) as f64);
    }
    // A wide search moved the particle 0.8 m back at node 6 (and it stayed moved).
    for p in &mut poses[6..] {
        p.x -= 0.8;
    }
    let j = jumps(&odometry, &poses, &MotionModelConfig::default());
    assert_eq!(
        j,
        [false, false, false, false, false, false, true, false, false, false]
    );
}

/// A square loop of 1 m steps whose heading drifts, until node `snap`, where the filter
/// came back to mapped space and a wide search put it where it really is (the drift
/// corrected at once); from there on its poses are right.
fn snapped_loop(side: usize, drift_rad: f64, snap: usize) -> (Vec<Pose2>, Vec<Pose2>) {
    let truth = square_loop(side);
    let mut filter = vec![truth[0]];
    for k in 1..truth.len() {
        if k >= snap {
            filter.push(truth[k]);
            continue;
        }
        let d = truth[k - 1].between(truth[k]);
        let last = filter[k - 1];
        filter.push(last.compose(Pose2::new(d.x, d.y, d.theta + drift_rad)));
    }
    (truth, filter)
}

#[test]
fn drift_the_filter_corrected_at_once_is_spread_back_over_the_loop() {
    let (truth, filter) = snapped_loop(10, 0.004, 36);
    // The odometry is the truth here: the jump at node 36 is no motion.
    let cfg = BackendConfig::default();
    let j = jumps(&truth, &filter, &MotionModelConfig::default());
    assert_eq!(j.iter().filter(|&&x| x).count(), 1);
    assert!(j[36]);
    let info = diagonal_information(cfg.sequential_sigma_m, cfg.sequential_sigma_rad);
    let closure = |to: usize| Edge {
        from: 0,
        to,
        measurement: truth[0].between(truth[to]),
        information: diagonal_information(cfg.closure_sigma_m, cfg.closure_sigma_rad),
        kind: EdgeKind::Closure,
    };
    // The return seen from the start: three scans before the jump, two after.
    let closures = [
        closure(31),
        closure(33),
        closure(35),
        closure(38),
        closure(40),
    ];
    let solver = SolverConfig {
        max_iterations: 50,
        loss: RobustLoss::Cauchy,
        loss_scale: 1.0,
    };
    let error_before_jump = |nodes: &[Pose2]| {
        (0..36)
            .map(|k| (nodes[k].x - truth[k].x).hypot(nodes[k].y - truth[k].y))
            .fold(0.0, f64::max)
    };
    let before = error_before_jump(&filter);
    assert!(before > 0.5, "the drift should be large: {before}");
    // The chain holds the jump as rigidly as any step: the closures before it are
    // rejected, even tried as a group, and the loop keeps its fold.
    let rigid = PoseGraph::chain(&filter, info);
    let sol = solve_rejecting_outliers(&rigid, &closures, &solver, 3.0, 3).unwrap();
    assert_eq!(sol.kept[..3], [false; 3], "{:?}", sol.kept);
    assert!(error_before_jump(&sol.nodes) > 0.5 * before);
    // Loosened, the jump goes back over the loop.
    let mut loose = PoseGraph::chain(&filter, info);
    loosen_jumps(&mut loose, &truth, &j, &cfg);
    let sol = solve_rejecting_outliers(&loose, &closures, &solver, 3.0, 3).unwrap();
    assert_eq!(sol.kept, vec![true; 5]);
    let after = error_before_jump(&sol.nodes);
    assert!(
        after < 0.2 * before,
        "max error before the jump {before} -> {after}"
    );
}

#[test]
fn a_dead_reckoned_step_carries_the_odometrys_noise_and_no_submap_edge_spans_it() {
    let odometry = straight(8);
    let cfg = BackendConfig::default();
    let motion = MotionModelConfig::default();
    let info = diagonal_information(cfg.sequential_sigma_m, cfg.sequential_sigma_rad);
    let mut chain = PoseGraph::chain(&odometry, info);
    let mut blind = vec![false; 8];
    blind[4] = true;
    loosen_blind(&mut chain, &odometry, &blind, &motion, &cfg);
    for e in &chain.edges {
        if e.to == 4 {
            // A 0.5 m step: srr · 0.5 = 0.05 m along, 0.3 · srr · 0.5 = 0.015 m across
            // (floored at the sequential 0.05 m), srt · 0.5 = 0.1 rad.
            let expect = Matrix3::from_diagonal(&Vector3::new(
                0.05f64.powi(-2),
                0.05f64.powi(-2),
                0.1f64.powi(-2),
            ));
            assert!((e.information - expect).norm() < 1e-6, "{}", e.information);
        } else {
            assert_eq!(e.information, info);
        }
    }
    // One submap over all eight nodes: its edges stop at the blind node.
    let submaps = split_into_submaps(
        &odometry.iter().map(|p| p.x).collect::<Vec<_>>(),
        &BackendConfig {
            submap_length_m: 100.0,
            ..cfg
        },
    );
    assert_eq!(submaps.len(), 1);
    chain.add_submap_edges(&submaps, |_| info, &blind);
    let spans = chain
        .edges
        .iter()
        .filter(|e| e.kind == EdgeKind::Submap)
        .filter(|e| e.from.min(e.to) < 4 && e.from.max(e.to) >= 4)
        .count();
    assert_eq!(spans, 0);
    assert!(chain.edges.iter().any(|e| e.kind == EdgeKind::Submap));
}

#[test]
fn the_scatter_of_a_turning_step_is_turned_into_the_frame_of_the_edge_error() {
    // Node 1 is a quarter turn on the spot from node 0, node 2 a step on from node 1.
    let poses = [
        Pose2::new(0.0, 0.0, 0.0),
        Pose2::new(0.0, 0.0, std::f64::consts::FRAC_PI_2),
        Pose2::new(0.0, 1.0, std::f64::consts::FRAC_PI_2),
    ];
    let fixed = diagonal_information(0.05, 0.01);
    let mut chain = PoseGraph::chain(&poses, fixed);
    // The particles scattered 2 cm along node 0's x (and little else) on the turn; no
    // scatter is known for the second step.
    let c = Matrix3::from_diagonal(&Vector3::new(4e-4, 1e-8, 1e-8));
    let cfg = BackendConfig {
        spread_scale: 1.0,
        spread_floor_m: 1e-4,
        spread_floor_rad: 1e-4,
        ..Default::default()
    };
    information_from_spread(&mut chain, &[None, Some(c), None], &[false; 3], &cfg);
    let info = chain.edges[0].information;
    // Node 0's x is node 1's -y: the soft direction is y in the edge's error.
    let floor2 = 1e-8;
    assert!(
        (info[(1, 1)] - 1.0 / (4e-4 + floor2)).abs() < 1e-6 * info[(1, 1)],
        "{info}"
    );
    assert!(
        (info[(0, 0)] - 1.0 / (1e-8 + floor2)).abs() < 1e-6 * info[(0, 0)],
        "{info}"
    );
    assert!(info[(0, 1)].abs() < 1e-6 * info[(0, 0)]);
    assert!((info[(2, 2)] - 1.0 / (1e-8 + floor2)).abs() < 1e-6 * info[(2, 2)]);
    // Without a scatter the edge keeps its information.
    assert_eq!(chain.edges[1].information, fixed);
    // The scale multiplies the standard deviations.
    let mut twice = PoseGraph::chain(&poses, fixed);
    let cfg2 = BackendConfig {
        spread_scale: 2.0,
        ..cfg
    };
    information_from_spread(&mut twice, &[None, Some(c), None], &[false; 3], &cfg2);
    let soft = twice.edges[0].information[(1, 1)];
    assert!((soft - 1.0 / (16e-4 + floor2)).abs() < 1e-6 * soft);
}
