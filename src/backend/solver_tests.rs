use super::*;
use crate::backend::pose_graph::{diagonal_information, Edge, EdgeKind};

/// A closed square loop of `4 * side` unit steps, 90° turns at the corners: node `k`'s true
/// pose. The last node is back at the first.
pub(in crate::backend) fn square_loop(side: usize) -> Vec<Pose2> {
    let mut poses = vec![Pose2::IDENTITY];
    for k in 0..4 * side {
        let turn = if (k + 1) % side == 0 {
            std::f64::consts::FRAC_PI_2
        } else {
            0.0
        };
        let last = *poses.last().unwrap();
        poses.push(last.compose(Pose2::new(1.0, 0.0, turn)));
    }
    poses
}

/// The poses implied by the true steps with a heading bias of `drift_rad` per step and a
/// scale error `scale`.
fn drifted(truth: &[Pose2], drift_rad: f64, scale: f64) -> Vec<Pose2> {
    let mut out = vec![truth[0]];
    for w in truth.windows(2) {
        let d = w[0].between(w[1]);
        let d = Pose2::new(d.x * scale, d.y * scale, d.theta + drift_rad);
        let last = *out.last().unwrap();
        out.push(last.compose(d));
    }
    out
}

fn max_error(a: &[Pose2], b: &[Pose2]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(p, q)| (p.x - q.x).hypot(p.y - q.y))
        .fold(0.0, f64::max)
}

fn cfg(loss: RobustLoss) -> SolverConfig {
    SolverConfig {
        max_iterations: 50,
        loss,
        loss_scale: 1.0,
    }
}

#[test]
fn one_true_closure_pulls_a_drifted_loop_back_onto_the_truth() {
    let truth = square_loop(10);
    let start = drifted(&truth, 0.01, 1.02);
    let before = max_error(&start, &truth);
    assert!(before > 2.0, "the drift should be large: {before}");
    // The chain's uncertainty covers its drift (0.01 rad per step against 0.05).
    let mut g = PoseGraph::chain(&start, diagonal_information(0.05, 0.05));
    let last = truth.len() - 1;
    g.add_closure(
        0,
        last,
        truth[0].between(truth[last]),
        diagonal_information(0.05, 0.02),
    );
    let (nodes, report) = optimize(&g, &cfg(RobustLoss::Cauchy)).unwrap();
    assert!(report.final_cost < 0.5 * report.initial_cost, "{report:?}");
    let end = nodes[last];
    assert!(end.translation_norm() < 0.05, "end node at {end:?}");
    // The closure fixes the shape, not only the end: every node is far closer than before.
    let after = max_error(&nodes, &truth);
    assert!(after < 0.25 * before, "max error {before} -> {after}");
    assert_eq!(nodes[0], start[0], "node 0 is the gauge");
}

/// A wrong closure (3 m off) on a loop whose chain is exact: the robust loss must keep the
/// trajectory; without one (a scale so large the loss is quadratic) it folds.
#[test]
fn one_wrong_closure_does_not_fold_the_trajectory_under_the_robust_loss() {
    let truth = square_loop(10);
    let chain = PoseGraph::chain(&truth, diagonal_information(0.02, 0.005));
    let closure_info = diagonal_information(0.05, 0.02);
    let wrong = truth[5]
        .between(truth[25])
        .compose(Pose2::new(3.0, 0.0, 0.0));
    let mut g = chain.clone();
    g.add_closure(5, 25, wrong, closure_info);
    let quadratic = SolverConfig {
        loss_scale: 1e6,
        ..cfg(RobustLoss::Huber)
    };
    let (folded, _) = optimize(&g, &quadratic).unwrap();
    let folded = max_error(&folded, &truth);
    assert!(
        folded > 1.0,
        "without a robust loss it should fold: {folded}"
    );
    // Cauchy alone keeps the trajectory; Huber bounds the pull to a fraction of the fold.
    let (nodes, _) = optimize(&g, &cfg(RobustLoss::Cauchy)).unwrap();
    let cauchy = max_error(&nodes, &truth);
    assert!(
        cauchy < 0.05,
        "Cauchy: the wrong closure moved a node {cauchy} m"
    );
    let (nodes, _) = optimize(&g, &cfg(RobustLoss::Huber)).unwrap();
    let huber = max_error(&nodes, &truth);
    assert!(
        huber < 0.5 * folded,
        "Huber: {huber} m against {folded} m folded"
    );
    // With either loss, the closure stays far off at the solution, is rejected, and the
    // solve without it gives back the exact trajectory.
    let closure = *g.edges.last().unwrap();
    for loss in [RobustLoss::Huber, RobustLoss::Cauchy] {
        let sol = solve_rejecting_outliers(&chain, &[closure], &cfg(loss), 3.0, 3).unwrap();
        assert_eq!(sol.kept, vec![false], "{loss:?}");
        assert!(max_error(&sol.nodes, &truth) < 1e-9, "{loss:?}");
    }
}

#[test]
fn a_true_closure_wins_over_a_wrong_one_and_only_the_wrong_one_is_rejected() {
    let truth = square_loop(8);
    let start = drifted(&truth, 0.008, 1.0);
    let chain = PoseGraph::chain(&start, diagonal_information(0.05, 0.05));
    let info = diagonal_information(0.05, 0.02);
    let last = truth.len() - 1;
    let closures = [
        Edge {
            from: 0,
            to: last,
            measurement: truth[0].between(truth[last]),
            information: info,
            kind: EdgeKind::Closure,
        },
        Edge {
            from: 3,
            to: 20,
            measurement: truth[3]
                .between(truth[20])
                .compose(Pose2::new(0.0, 4.0, 0.5)),
            information: info,
            kind: EdgeKind::Closure,
        },
    ];
    for loss in [RobustLoss::Huber, RobustLoss::Cauchy] {
        let sol = solve_rejecting_outliers(&chain, &closures, &cfg(loss), 3.0, 3).unwrap();
        assert_eq!(sol.kept, vec![true, false], "{loss:?}");
        let end = sol.nodes[last];
        assert!(end.translation_norm() < 0.05, "{loss:?}: end at {end:?}");
    }
}

#[test]
fn robust_losses_are_quadratic_near_zero_and_grow_slower_far_out() {
    for loss in [RobustLoss::Huber, RobustLoss::Cauchy] {
        assert!((loss.cost(1e-4, 1.0) - 1e-4).abs() < 1e-7);
        assert!((loss.weight(1e-4, 1.0) - 1.0).abs() < 1e-3);
        assert!(loss.cost(100.0, 1.0) < 100.0);
        assert!(loss.weight(100.0, 1.0) < 0.2);
    }
    assert!(RobustLoss::Cauchy.cost(1e4, 1.0) < RobustLoss::Huber.cost(1e4, 1.0));
}

#[test]
fn an_edge_to_a_missing_node_is_an_error() {
    let mut g = PoseGraph::chain(
        &[Pose2::IDENTITY, Pose2::new(1.0, 0.0, 0.0)],
        Matrix3::identity(),
    );
    g.add_closure(0, 7, Pose2::IDENTITY, Matrix3::identity());
    let err = optimize(&g, &cfg(RobustLoss::Huber)).unwrap_err();
    assert!(
        err.to_string().contains("edge 1 joins nodes 0 and 7"),
        "{err}"
    );
    // The same from the robust solve, with the lone-closure rule on: an error, not a
    // panic.
    let closure = g.edges.pop().unwrap();
    let err = solve_with_fallback(
        &g,
        None,
        &[closure],
        &cfg(RobustLoss::Cauchy),
        3.0,
        3,
        Some(15.0),
    )
    .unwrap_err();
    assert!(err.to_string().contains("nodes 0 and 7"), "{err}");
}

/// An exact 400-node loop and one closure at its end 0.5° and 5 cm off, as a closure
/// scored just above the threshold can be. Chained only by consecutive edges, the solver
/// absorbs the error by turning every edge a little and bends the middle of the loop; with
/// every node also tied to its submaps' anchors it leaves the error in the closure.
#[test]
fn submap_edges_keep_a_slightly_wrong_closure_from_bending_an_exact_loop() {
    let truth = square_loop(100);
    let last = truth.len() - 1;
    let off = Pose2::new(0.05, 0.0, 0.5f64.to_radians());
    let closure = truth[0].between(truth[last]).compose(off);
    let path: Vec<f64> = (0..truth.len()).map(|k| k as f64).collect();
    let submaps =
        crate::backend::split_into_submaps(&path, &crate::backend::BackendConfig::default());
    let bend = |with_submap_edges: bool| {
        let info = diagonal_information(0.05, 0.01);
        let mut g = PoseGraph::chain(&truth, info);
        if with_submap_edges {
            g.add_submap_edges(&submaps, |_| info, &[]);
        }
        g.add_closure(0, last, closure, diagonal_information(0.05, 0.02));
        let (nodes, _) = optimize(&g, &cfg(RobustLoss::Cauchy)).unwrap();
        max_error(&nodes, &truth)
    };
    let (chain_only, with_submaps) = (bend(false), bend(true));
    eprintln!("largest shift: chain only {chain_only:.3} m, with submap edges {with_submaps:.3} m");
    assert!(
        chain_only > 0.2,
        "the chain alone did not bend: {chain_only} m"
    );
    assert!(
        with_submaps < 0.3 * chain_only,
        "submap edges: {with_submaps} m against {chain_only} m"
    );
}

#[test]
fn submap_edges_tie_each_node_to_its_own_and_the_previous_anchor() {
    let poses = square_loop(10);
    let path: Vec<f64> = (0..poses.len()).map(|k| k as f64).collect();
    let cfg = crate::backend::BackendConfig {
        submap_length_m: 9.0,
        ..Default::default()
    };
    let submaps = crate::backend::split_into_submaps(&path, &cfg);
    assert!(submaps.len() >= 4);
    let mut g = PoseGraph::chain(&poses, diagonal_information(0.05, 0.01));
    let chained = g.edges.len();
    g.add_submap_edges(&submaps, |_| diagonal_information(0.05, 0.01), &[]);
    let added: Vec<&Edge> = g.edges[chained..].iter().collect();
    for (s, sm) in submaps.iter().enumerate() {
        for node in sm.first..=sm.last {
            let mut anchors: Vec<usize> = added
                .iter()
                .filter(|e| e.to == node)
                .map(|e| e.from)
                .collect();
            anchors.sort_unstable();
            let mut expect: Vec<usize> = std::iter::once(sm.anchor)
                .chain(s.checked_sub(1).map(|p| submaps[p].anchor))
                .filter(|&a| a != node)
                .collect();
            expect.sort_unstable();
            assert_eq!(anchors, expect, "node {node} of submap {s}");
        }
    }
    assert!(added.iter().all(|e| e.kind == EdgeKind::Submap));
    // At the poses they were made from, they cost nothing.
    assert!(added
        .iter()
        .all(|e| crate::backend::edge_chi2(e, &g.nodes) < 1e-18));
}

/// Closures `to → from` at the true relative poses, one per node of `to`.
fn true_closures(truth: &[Pose2], from: usize, to: &[usize], offset: Pose2) -> Vec<Edge> {
    to.iter()
        .map(|&k| Edge {
            from,
            to: k,
            measurement: truth[from].between(truth[k]).compose(offset),
            information: diagonal_information(0.05, 0.02),
            kind: EdgeKind::Closure,
        })
        .collect()
}

/// The filter came back 2.7 m and 23° off (0.01 rad of heading drift per step, at the
/// chain's own σ of 0.01 rad): four closures of the return into the first submap
/// agree on that one correction. Started from the filter's poses, the robust loss
/// down-weights them all and the first solve rejects them; tried together by least
/// squares the graph takes them, and the loop closes.
#[test]
fn a_loop_the_filter_failed_to_close_is_taken_by_a_group_of_agreeing_closures() {
    let truth = square_loop(10);
    let start = drifted(&truth, 0.01, 1.0);
    let last = truth.len() - 1;
    let before = max_error(&start, &truth);
    assert!(before > 2.0, "the drift should fold the loop: {before}");
    let chain = PoseGraph::chain(&start, diagonal_information(0.05, 0.01));
    let closures = true_closures(
        &truth,
        0,
        &[last - 3, last - 2, last - 1, last],
        Pose2::IDENTITY,
    );
    // Cauchy (the default): alone, the first solve rejects the four.
    let cauchy = cfg(RobustLoss::Cauchy);
    let alone = solve_rejecting_outliers(&chain, &closures, &cauchy, 3.0, 100).unwrap();
    assert_eq!(alone.kept, vec![false; 4], "no group of 100 can form");
    assert!(max_error(&alone.nodes, &truth) > 2.0);
    // Huber's pull grows with the error and closes this loop by itself; with either loss
    // the solve with groups gives the closed loop.
    for loss in [RobustLoss::Huber, RobustLoss::Cauchy] {
        let sol = solve_rejecting_outliers(&chain, &closures, &cfg(loss), 3.0, 3).unwrap();
        assert_eq!(sol.kept, vec![true; 4], "{loss:?}");
        let groups = (loss == RobustLoss::Cauchy) as usize;
        assert_eq!(sol.groups_accepted, groups, "{loss:?}");
        let end = sol.nodes[last];
        assert!(end.translation_norm() < 0.1, "{loss:?}: end at {end:?}");
        let after = max_error(&sol.nodes, &truth);
        assert!(
            after < 0.05 * before,
            "{loss:?}: max error {before} -> {after}"
        );
    }
}

/// Three closures that agree with each other, all 3 m wrong (a look-alike place seen three
/// times), against an exact and stiff chain: least squares cannot fit them, so they stay
/// rejected and the trajectory stays as it was. Two agreeing closures are no group.
#[test]
fn a_group_the_graph_cannot_take_stays_rejected() {
    let truth = square_loop(10);
    let chain = PoseGraph::chain(&truth, diagonal_information(0.02, 0.005));
    let wrong = true_closures(&truth, 5, &[24, 25, 26], Pose2::new(3.0, 0.0, 0.0));
    for loss in [RobustLoss::Huber, RobustLoss::Cauchy] {
        let sol = solve_rejecting_outliers(&chain, &wrong, &cfg(loss), 3.0, 3).unwrap();
        assert_eq!(sol.kept, vec![false; 3], "{loss:?}");
        assert_eq!(sol.groups_accepted, 0, "{loss:?}");
        assert!(max_error(&sol.nodes, &truth) < 1e-9, "{loss:?}");
    }
    let chain = PoseGraph::chain(
        &drifted(&truth, 0.01, 1.0),
        diagonal_information(0.05, 0.01),
    );
    let last = truth.len() - 1;
    let pair = true_closures(&truth, 0, &[last - 1, last], Pose2::IDENTITY);
    let sol = solve_rejecting_outliers(&chain, &pair, &cfg(RobustLoss::Cauchy), 3.0, 3).unwrap();
    assert_eq!(sol.kept, vec![false; 2]);
    assert_eq!(sol.groups_accepted, 0);
}

#[test]
fn closures_that_ask_for_one_correction_form_a_group_and_an_odd_one_does_not() {
    let truth = square_loop(10);
    let start = drifted(&truth, 0.01, 1.0);
    let chain = PoseGraph::chain(&start, diagonal_information(0.05, 0.01));
    let last = truth.len() - 1;
    let mut closures = true_closures(&truth, 0, &[last - 2, last - 1, last], Pose2::IDENTITY);
    // Into the same anchor, but asking for a different correction (a look-alike 2 m off).
    closures.extend(true_closures(
        &truth,
        0,
        &[last - 4],
        Pose2::new(2.0, 0.0, 0.0),
    ));
    // Into another anchor.
    closures.extend(true_closures(&truth, 3, &[last - 5], Pose2::IDENTITY));
    let rejected = vec![false; closures.len()];
    assert_eq!(
        consistent_group(&chain, &closures, &rejected, 0, 3.0),
        vec![0, 1, 2]
    );
    assert_eq!(
        consistent_group(&chain, &closures, &rejected, 3, 3.0),
        vec![4]
    );
    // Kept closures are not candidates.
    let mut keep = rejected.clone();
    keep[1] = true;
    assert_eq!(
        consistent_group(&chain, &closures, &keep, 0, 3.0),
        vec![0, 2]
    );
}

/// The loop of the group test, its chain's information ten times too confident (0.001 rad
/// a step against a drift of 0.01): the four agreeing closures of the return are more
/// than the chain can take, and they stay rejected. With the chain at 0.01 rad as the
/// fallback, the group's loop takes that information, the group is kept and the loop
/// closes; a look-alike group that the fallback cannot take either stays rejected.
#[test]
fn a_group_the_confident_chain_cannot_take_is_kept_with_the_fallback_over_its_loop() {
    let truth = square_loop(10);
    let start = drifted(&truth, 0.01, 1.0);
    let last = truth.len() - 1;
    let before = max_error(&start, &truth);
    let confident = PoseGraph::chain(&start, diagonal_information(0.005, 0.001));
    let fallback = PoseGraph::chain(&start, diagonal_information(0.05, 0.01));
    let closures = true_closures(
        &truth,
        0,
        &[last - 3, last - 2, last - 1, last],
        Pose2::IDENTITY,
    );
    let cauchy = cfg(RobustLoss::Cauchy);
    let alone = solve_rejecting_outliers(&confident, &closures, &cauchy, 3.0, 3).unwrap();
    assert_eq!(alone.kept, vec![false; 4]);
    assert_eq!(alone.groups_accepted, 0);
    let sol = solve_with_fallback(
        &confident,
        Some(&fallback),
        &closures,
        &cauchy,
        3.0,
        3,
        None,
    )
    .unwrap();
    assert_eq!(sol.kept, vec![true; 4]);
    assert_eq!((sol.groups_accepted, sol.groups_softened), (1, 1));
    let after = max_error(&sol.nodes, &truth);
    assert!(after < 0.05 * before, "max error {before} -> {after}");
    // The graph solved is the fallback's over the loop: every chain edge from node 0 to
    // the last closure's node.
    assert!(sol
        .graph
        .edges
        .iter()
        .filter(|e| e.kind == EdgeKind::Sequential)
        .all(|e| e.information == fallback.edges[0].information));
    // Three closures 3 m wrong against the exact chain: no information of the fallback's
    // makes them fit.
    let exact = PoseGraph::chain(&truth, diagonal_information(0.005, 0.001));
    let exact_fallback = PoseGraph::chain(&truth, diagonal_information(0.02, 0.005));
    let wrong = true_closures(&truth, 5, &[24, 25, 26], Pose2::new(3.0, 0.0, 0.0));
    let sol =
        solve_with_fallback(&exact, Some(&exact_fallback), &wrong, &cauchy, 3.0, 3, None).unwrap();
    assert_eq!(sol.kept, vec![false; 3]);
    assert_eq!(sol.groups_softened, 0);
    assert!(max_error(&sol.nodes, &truth) < 1e-9);
}

#[test]
fn a_lone_closure_a_soft_chain_would_take_is_held_out_and_a_return_of_agreeing_ones_is_kept() {
    // An exact loop whose chain is soft over three steps (loosened jumps, say: 1 m), and
    // one wrong closure 1 m off into the start (a look-alike place).
    let truth = square_loop(10);
    let mut chain = PoseGraph::chain(&truth, diagonal_information(0.05, 0.01));
    for e in chain
        .edges
        .iter_mut()
        .filter(|e| [12, 20, 28].contains(&e.to))
    {
        e.information = diagonal_information(1.0, 0.5);
    }
    let info = diagonal_information(0.05, 0.02);
    let wrong = Edge {
        from: 2,
        to: 36,
        measurement: truth[2]
            .between(truth[36])
            .compose(Pose2::new(1.0, 0.0, 0.0)),
        information: info,
        kind: EdgeKind::Closure,
    };
    let cauchy = cfg(RobustLoss::Cauchy);
    // Put into the first solve like any closure, the soft steps take it and it fits.
    let taken = solve_with_fallback(&chain, None, &[wrong], &cauchy, 3.0, 3, None).unwrap();
    assert_eq!(taken.kept, vec![true]);
    assert!(max_error(&taken.nodes, &truth) > 0.5);
    // Lone (no other scan's closure agrees with it), it waits, and the solution without it
    // does not agree with it.
    let path: Vec<f64> = (0..truth.len()).map(|k| k as f64).collect();
    assert!(is_lone(&chain, &path, &[wrong], 0, 3.0, 15.0));
    let held = solve_with_fallback(&chain, None, &[wrong], &cauchy, 3.0, 3, Some(15.0)).unwrap();
    assert_eq!(held.kept, vec![false]);
    assert!(max_error(&held.nodes, &truth) < 1e-9);
    // A drifted return: three scans in a row, each matched into a different submap of the
    // start, ask for one motion; none is lone, and they close the loop.
    let start = drifted(&truth, 0.004, 1.0);
    let drifted_chain = PoseGraph::chain(&start, diagonal_information(0.05, 0.01));
    let last = truth.len() - 1;
    let returns: Vec<Edge> = [(0, last), (3, last - 1), (6, last - 2)]
        .iter()
        .map(|&(from, to)| Edge {
            from,
            to,
            measurement: truth[from].between(truth[to]),
            information: info,
            kind: EdgeKind::Closure,
        })
        .collect();
    let before = max_error(&start, &truth);
    for k in 0..returns.len() {
        assert!(!is_lone(&drifted_chain, &path, &returns, k, 3.0, 15.0));
    }
    let sol =
        solve_with_fallback(&drifted_chain, None, &returns, &cauchy, 3.0, 3, Some(15.0)).unwrap();
    assert_eq!(sol.kept, vec![true; 3]);
    let after = max_error(&sol.nodes, &truth);
    assert!(after < 0.25 * before, "max error {before} -> {after}");
    // One of them alone is lone, and is held back.
    assert!(is_lone(&drifted_chain, &path, &returns[..1], 0, 3.0, 15.0));
}
