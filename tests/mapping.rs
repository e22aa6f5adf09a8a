//! End-to-end tests of the library on the bundled simulated logs (maps/): rendering with
//! true poses reproduces the world, the particle filter beats raw odometry by a factor of
//! ten, and every particle's map is exactly what its own trajectory implies.

use gridslam::eval::{
    ate, evaluate_map, MapQualityOptions, MapQualityReport, DEFAULT_TIME_TOLERANCE_S,
};
use gridslam::export::{load_map, read_tum, OccupancyImage};
use gridslam::filter::{
    GaussianSampling, Mapper, MapperConfig, ProposalKind, RefineConfig, WideSearchMode,
};
use gridslam::log::{read_all, ReaderOptions, Scan};
use gridslam::render::{render_map, RenderConfig};
use gridslam::slam::{map_scans, refine_poses, refinement_starts, SlamOutput};
use gridslam::Pose2;
use std::path::Path;

struct Bundled {
    scans: Vec<Scan>,
    truth: Vec<(f64, Pose2)>,
    world: OccupancyImage,
}

fn bundled(name: &str) -> Bundled {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("maps")
        .join(name);
    let (scans, _, _) = read_all(&dir.join("log.clf.gz"), &ReaderOptions::default()).unwrap();
    let truth = read_tum(&dir.join("truth.tum"))
        .unwrap()
        .into_iter()
        .map(|p| (p.timestamp_s, p.pose))
        .collect();
    let world = load_map(&dir.join("world.yaml")).unwrap();
    Bundled {
        scans,
        truth,
        world,
    }
}

fn quality(map: &OccupancyImage, world: &OccupancyImage) -> MapQualityReport {
    evaluate_map(map, world, MapQualityOptions::default()).unwrap()
}

fn odometry_ate(b: &Bundled) -> f64 {
    let odo: Vec<(f64, Pose2)> = b
        .scans
        .iter()
        .map(|s| (s.timestamp_s, s.odometry))
        .collect();
    ate(&odo, &b.truth, DEFAULT_TIME_TOLERANCE_S)
        .unwrap()
        .rmse_m
}

/// The scans rendered at their true poses (the mapper's defaults, 0.05 m), scored
/// against the world.
fn render_at_true_poses(b: &Bundled) -> MapQualityReport {
    let cfg = MapperConfig::default();
    let poses: Vec<Pose2> = b.truth.iter().map(|&(_, p)| p).collect();
    let grid = render_map(
        &b.scans,
        &poses,
        &RenderConfig {
            resolution_m: 0.05,
            max_usable_range_m: cfg.max_usable_range_m,
            insert_beam_spacing_cells: cfg.insert_beam_spacing_cells,
            sensor: cfg.sensor,
            limits: cfg.limits,
        },
    )
    .unwrap();
    quality(&grid.to_image(5), &b.world)
}

#[test]
fn rendering_with_true_poses_reproduces_the_world() {
    for name in ["office", "loop"] {
        let q = render_at_true_poses(&bundled(name));
        eprintln!("{name}: render with true poses: {q}");
        assert!(
            q.precision >= 0.95,
            "{name}: rendered walls near true walls: {}",
            q.precision
        );
        assert!(
            q.recall >= 0.95,
            "{name}: observed true walls rendered: {}",
            q.recall
        );
    }
}

#[test]
fn mapper_beats_odometry_tenfold_and_matches_the_world_on_both_bundled_logs() {
    for name in ["office", "loop"] {
        let b = bundled(name);
        let (mapper_ate, q) = map_and_measure(&b, &MapperConfig::default());
        let odo_ate = odometry_ate(&b);
        eprintln!("{name}: ATE {mapper_ate:.4} m vs odometry {odo_ate:.3} m; {q}");
        assert!(
            odo_ate > 1.0,
            "{name}: the bundled log's odometry should drift by metres"
        );
        assert!(
            mapper_ate < odo_ate / 10.0,
            "{name}: ATE {mapper_ate} not below a tenth of {odo_ate}"
        );
        assert!(
            q.precision >= 0.9 && q.recall >= 0.9,
            "{name}: map vs world {q}"
        );
        if name == "loop" {
            // Closing the loop brings the error to centimetres (measured 0.052 m); see
            // the next test for what scan matching alone makes of the same log.
            assert!(mapper_ate < 0.1, "loop: ATE {mapper_ate}");
        }
    }
}

/// `cfg` run on a bundled log, and the ATE (m) of its trajectory.
fn map_bundled(b: &Bundled, cfg: &MapperConfig) -> (SlamOutput, f64) {
    let out = map_scans(&b.scans, cfg, 0.05, &mut |_| {}).unwrap();
    let e = output_ate(b, &out);
    (out, e)
}

/// The ATE (m) of a run's poses on a bundled log.
fn output_ate(b: &Bundled, out: &SlamOutput) -> f64 {
    output_ate_report(b, out).rmse_m
}

/// The ATE report (rmse, scale) of a run's poses on a bundled log.
fn output_ate_report(b: &Bundled, out: &SlamOutput) -> gridslam::eval::AteReport {
    let est: Vec<(f64, Pose2)> = b
        .scans
        .iter()
        .zip(&out.poses)
        .map(|(s, &p)| (s.timestamp_s, p))
        .collect();
    ate(&est, &b.truth, DEFAULT_TIME_TOLERANCE_S).unwrap()
}

/// The ATE (m) and map quality of `cfg` on a bundled log.
fn map_and_measure(b: &Bundled, cfg: &MapperConfig) -> (f64, MapQualityReport) {
    let (out, e) = map_bundled(b, cfg);
    (e, quality(&out.map.to_image(5), &b.world))
}

/// A front end that drifts: the matcher on the likelihood field alone, without the
/// narrowed field of its finest steps (`fine_power` 1, this project's matcher before it).
/// The default maps the bundled loop and the 1 km loop within centimetres even with one
/// particle (README, "Why maps came out long under range noise"), so the tests of what
/// catches a drifting front end (the back end, the map check, the climb restart) make it
/// drift this way.
fn drifting(mut cfg: MapperConfig) -> MapperConfig {
    cfg.matcher.fine_power = 1;
    cfg
}

#[test]
fn the_loop_log_needs_the_loop_closure() {
    // One particle without refinement is scan matching alone, with nothing to close the
    // loop: on the loop log the drifting matcher drifts by decimetres and leaves a map that
    // fails the bar the particle filter passes above (measured: ATE 0.29 m, precision 0.53;
    // with 30 particles 0.052 m and 0.95). If the log ever became easy enough for it, it
    // would stop testing the loop closure, and this test says so. (The default matcher
    // alone: 0.038 m; see `drifting`.)
    let b = bundled("loop");
    let mut cfg = drifting(MapperConfig {
        particles: 1,
        refine: RefineConfig {
            enabled: false,
            ..Default::default()
        },
        ..Default::default()
    });
    cfg.backend.enabled = false;
    let (e, q) = map_and_measure(&b, &cfg);
    eprintln!("loop, 1 particle, no refinement, no back end: ATE {e:.4} m; {q}");
    assert!(e > 0.15, "scan matching alone got the loop within {e} m");
    assert!(
        q.precision < 0.8,
        "scan matching alone mapped the loop: {q}"
    );
}

#[test]
fn every_particles_map_is_exactly_what_its_own_trajectory_implies() {
    // After resampling, particles share tiles; a write through one must never show up in
    // another. Each particle's grid must equal a fresh rendering of its own trajectory.
    let b = bundled("office");
    let cfg = MapperConfig {
        particles: 8,
        resample_threshold: 1.0, // resample whenever the weights are not all equal
        ..Default::default()
    };
    let mut mapper = Mapper::new(cfg.clone()).unwrap();
    let scans = &b.scans[..400];
    for s in scans {
        mapper.process(s).unwrap();
    }
    assert!(
        mapper.stats().iter().filter(|s| s.resampled).count() >= 2,
        "the test needs resampling"
    );
    let render_cfg = RenderConfig {
        resolution_m: cfg.resolution_m,
        max_usable_range_m: cfg.max_usable_range_m,
        insert_beam_spacing_cells: cfg.insert_beam_spacing_cells,
        sensor: cfg.sensor,
        limits: cfg.limits,
    };
    for (i, p) in mapper.particles().iter().enumerate() {
        let path = p.trajectory.to_vec();
        let own_scans: Vec<Scan> = path.iter().map(|&(k, _)| scans[k].clone()).collect();
        let own_poses: Vec<Pose2> = path.iter().map(|&(_, pose)| pose).collect();
        let expected = render_map(&own_scans, &own_poses, &render_cfg).unwrap();
        assert_eq!(
            expected.known_bounds(),
            p.grid.known_bounds(),
            "particle {i}"
        );
        let (lo, hi) = expected.known_bounds().unwrap();
        for y in lo.y..=hi.y {
            for x in lo.x..=hi.x {
                let c = gridslam::grid::CellIndex::new(x, y);
                assert_eq!(
                    expected.log_odds(c),
                    p.grid.log_odds(c),
                    "particle {i} cell {c:?}"
                );
            }
        }
    }
}

#[test]
fn refinement_does_not_make_the_trajectory_worse() {
    let b = bundled("office");
    let scans = &b.scans[..700];
    let run = |refine: bool| {
        let mut cfg = MapperConfig {
            particles: 10,
            ..Default::default()
        };
        cfg.refine.enabled = refine;
        let out = map_scans(scans, &cfg, 0.05, &mut |_| {}).unwrap();
        let est: Vec<(f64, Pose2)> = scans
            .iter()
            .zip(&out.poses)
            .map(|(s, &p)| (s.timestamp_s, p))
            .collect();
        ate(&est, &b.truth, DEFAULT_TIME_TOLERANCE_S)
            .unwrap()
            .rmse_m
    };
    let (with, without) = (run(true), run(false));
    eprintln!("ATE with refinement {with:.4} m, without {without:.4} m");
    assert!(
        with <= without * 1.05,
        "refined {with} vs unrefined {without}"
    );
}

/// The robot drives a metre and then turns on the spot before the next processed scan,
/// while its odometry logs the drive backwards (FR079 backs up so, logged as forward
/// motion). The filter found both processed poses; the skipped scans between them start
/// their refinement up to a metre off if the correction is shared out by scan count,
/// since half the scans are the turn. Shared out by the odometry's motion, it lies on the
/// drive, where the odometry was wrong.
#[test]
fn skipped_scans_of_a_drive_logged_backwards_before_a_turn_start_where_the_odometry_moved() {
    let b = bundled("office");
    let truth: Vec<Pose2> = b.truth.iter().map(|&(_, p)| p).collect();
    let step = |k: usize| truth[k - 1].between(truth[k]);
    let turn = (1..truth.len())
        .find(|&k| step(k).translation_norm() < 0.01 && step(k).theta.abs() > 0.01)
        .unwrap();
    let n = (turn..truth.len())
        .find(|&k| step(k).theta.abs() < 0.01)
        .unwrap()
        - 1;
    let j = turn - 12;
    let driven: f64 = (j + 1..turn).map(|k| step(k).translation_norm()).sum();
    assert!(
        driven > 0.8 && n - turn > 8,
        "drive {driven} m, turn {} scans",
        n - turn
    );
    let mut odometry = truth[..=n].to_vec();
    for k in j + 1..=n {
        let d = step(k);
        odometry[k] = odometry[k - 1].compose(Pose2::new(-d.x, -d.y, d.theta));
    }
    let cfg = MapperConfig::default();
    let starts = refinement_starts(&odometry, &[(j, truth[j]), (n, truth[n])], &cfg.motion);
    let grid = render_map(
        &b.scans,
        &truth,
        &RenderConfig::of_mapper(&cfg, cfg.resolution_m),
    )
    .unwrap();
    let worst = |alternatives: &[&[Pose2]]| {
        refine_poses(
            &b.scans[j..=n],
            &starts.by_scans[j..=n],
            alternatives,
            &grid,
            &cfg,
        )
        .iter()
        .zip(&truth[j..=n])
        .map(|(p, t)| p.between(*t).translation_norm())
        .fold(0.0, f64::max)
    };
    let with = worst(&[&starts.by_odometry[j..=n], &starts.by_motion[j..=n]]);
    let without = worst(&[&starts.by_odometry[j..=n]]);
    eprintln!(
        "scans {j}-{n}: worst refined pose {with:.3} m, without the motion's share {without:.3} m"
    );
    assert!(with < 0.05, "{with}");
    assert!(without > 0.3, "{without}");
}

/// maps/faults: the office drive with odometry that backs up as forward motion, jumps,
/// kicks, slips and stalls (maps/faults/faults.json lists the 14 faults). The hill climb
/// alone cannot recover a prediction a metre off; the wide search can.
#[test]
fn the_wide_search_maps_the_fault_log_that_the_hill_climb_alone_cannot() {
    let b = bundled("faults");
    let mut cfg = MapperConfig::default();
    cfg.wide.mode = WideSearchMode::Off;
    let (off_ate, off_q) = map_and_measure(&b, &cfg);
    cfg.wide.mode = WideSearchMode::Auto;
    let (ate, q) = map_and_measure(&b, &cfg);
    eprintln!("faults: hill climb alone ATE {off_ate:.4} m, {off_q}; with the wide search ATE {ate:.4} m, {q}");
    // Measured: 0.56 m and precision 0.31 alone; 0.028 m, precision 0.98, recall 0.95.
    assert!(
        off_ate > 0.3 && off_q.precision < 0.6,
        "alone: {off_ate} m, {off_q}"
    );
    assert!(ate < 0.06, "with the wide search: ATE {ate} m");
    assert!(
        q.precision >= 0.9 && q.recall >= 0.9,
        "with the wide search: {q}"
    );
}

#[test]
fn the_fault_log_maps_on_every_seed_when_the_wide_search_tests_the_odometry_not_a_sample() {
    // With the wide search climbing from the best particle's motion sample, seed 3 failed
    // (measured 0.62 m, with the trigger at 0.7 or 0.8) and seed 1 at 0.7 (0.26 m): a
    // sample drawn far off triggered the search, and its own noise was handed to half the
    // particles as a correction. Climbing from the noise-free prediction, the search
    // answers only for the odometry.
    let b = bundled("faults");
    for seed in 0..5 {
        let cfg = MapperConfig {
            seed,
            ..Default::default()
        };
        let (e, q) = map_and_measure(&b, &cfg);
        eprintln!("faults, seed {seed}: ATE {e:.4} m, {q}");
        assert!(e < 0.06, "seed {seed}: ATE {e} m");
    }
}

/// The bundled log `name`'s world, route and settings simulated again with `edit` applied
/// to its `sim.toml`.
fn resimulated(name: &str, edit: impl FnOnce(&mut gridslam::sim::SimConfig)) -> Bundled {
    resimulated_moved(name, (0.0, 0.0), edit)
}

/// [`resimulated`] with the world's origin moved by `shift` (metres) first: a fraction of
/// a cell puts every wall off the maps' cell boundaries, as no real building is on them.
fn resimulated_moved(
    name: &str,
    shift: (f64, f64),
    edit: impl FnOnce(&mut gridslam::sim::SimConfig),
) -> Bundled {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("maps")
        .join(name);
    let mut b = bundled(name);
    b.world.origin_x_m += shift.0;
    b.world.origin_y_m += shift.1;
    let mut cfg: gridslam::sim::SimConfig =
        toml::from_str(&std::fs::read_to_string(dir.join("sim.toml")).unwrap()).unwrap();
    edit(&mut cfg);
    let text = std::fs::read_to_string(dir.join("route.txt")).unwrap();
    let route = gridslam::sim::parse_waypoints(&text, "route.txt").unwrap();
    let sim = gridslam::sim::simulate(&b.world, &route, &cfg).unwrap();
    Bundled {
        scans: sim.scans,
        truth: sim.truth,
        world: b.world,
    }
}

#[test]
fn a_laser_with_six_beams_a_degree_is_mapped_one_beam_a_degree_and_holds_the_1_km_loop() {
    // The 1 km loop seen by 1,081 beams over 180° (a Hokuyo-like 0.17°), its walls moved
    // off the cell grid and the robot driving 0.973 m/s, so that neither the walls nor the
    // scans sit at one phase of the cells (README, "Known limitation: lasers with many
    // beams per degree"). Measured: every beam mapped, 1.32 m (seed 0); one a degree,
    // 0.025 / 0.045 m (seeds 0 / 1), map F1 0.88 / 0.87.
    let b = resimulated_moved("long_loop", (-0.0123, 0.0129), |cfg| {
        cfg.laser.n_beams = 1081;
        cfg.motion.speed_mps = 0.973;
    });
    let every_beam = MapperConfig {
        min_beam_spacing_deg: 0.0,
        ..Default::default()
    };
    let (every_ate, every_q) = map_and_measure(&b, &every_beam);
    eprintln!("1,081 beams, every one mapped: ATE {every_ate:.4} m, {every_q}");
    for seed in [0, 1] {
        let cfg = MapperConfig {
            seed,
            ..Default::default()
        };
        let (e, q) = map_and_measure(&b, &cfg);
        eprintln!("1,081 beams, one a degree, seed {seed}: ATE {e:.4} m, {q}");
        assert!(e < 0.07, "seed {seed}: ATE {e} m");
        assert!(q.f1 >= 0.8, "seed {seed}: {q}");
        if seed == 0 {
            assert!(
                every_ate > 4.0 * e,
                "every beam mapped: ATE {every_ate} m against {e} m one a degree"
            );
        }
    }
}

/// The fault log's world, route and settings simulated with another seed: other faults at
/// other places, a log this project did not tune on.
fn faults_with_sim_seed(seed: u64) -> Bundled {
    resimulated("faults", |cfg| cfg.seed = seed)
}

#[test]
fn odometry_faults_along_a_corridor_are_found_by_climbs_from_the_usual_failures() {
    // With simulator seeds 3, 6 and 7 (not the bundled log's 1) some faults (a reverse at
    // scan 396 of seed 2 in a corridor, for one) move the scan along the walls: the local
    // agreement falls to 0.75-0.8 of the usual only, under the trigger's 0.8, and the
    // wide search never ran. Measured without the probe: 0.79 / 0.30 / 0.79 m; with it
    // 0.050 / 0.033 / 0.037 m (seed 2 stays at 0.57 m, 1.20 m without: a stall at
    // scan 1063 the probe does not catch).
    for seed in [3, 6, 7] {
        let b = faults_with_sim_seed(seed);
        let mut cfg = MapperConfig::default();
        let (with, _) = map_and_measure(&b, &cfg);
        cfg.wide.probe_failures = false;
        let (without, _) = map_and_measure(&b, &cfg);
        eprintln!(
            "faults, simulator seed {seed}: ATE {with:.4} m with the probe, {without:.4} m without"
        );
        assert!(
            with < 0.07,
            "simulator seed {seed}: ATE {with} m with the probe"
        );
        assert!(
            without > 0.2,
            "simulator seed {seed}: {without} m without the probe"
        );
    }
}

/// The fault world with reversals only (20 per 100 m, 0.6-1.0 m), each ending with the
/// robot standing 2 s where it backed to, simulated with `seed`.
fn reversals_ending_standing(seed: u64) -> Bundled {
    resimulated("faults", |cfg| {
        cfg.seed = seed;
        cfg.faults = gridslam::sim::FaultsConfig {
            reverse: gridslam::sim::FaultRate {
                per_100m: 20.0,
                size: [0.6, 1.0],
            },
            reverse_pause_s: 2.0,
            ..Default::default()
        };
    })
}

/// The fault world with reversals only, each ending with the robot standing 2 s where it
/// backed to before it drives on (FR079 backs up and then stands or turns on the spot).
/// The filter takes each reversal's correction at the next processed scans; a skipped
/// scan's refinement that starts from the correction shared out by scan count puts the
/// standing scans short of where the robot stood. Measured (simulator seed 3): 0.025 m,
/// and 0.082 m with the start from the share by motion left out.
#[test]
fn reversals_that_end_standing_map_once_skipped_scans_share_the_correction_by_motion() {
    let (ate, q) = map_and_measure(&reversals_ending_standing(3), &MapperConfig::default());
    eprintln!("reversals ending standing: ATE {ate:.4} m, F1 {:.3}", q.f1);
    assert!(ate < 0.045, "ATE {ate} m");
}

/// A right wide match refused at its own scan for too little gain (0.19 where 0.2 is
/// asked) is taken at the next processed scan, where it gains again on the map it was
/// refused on, and the refused scan's pose moves with it (README, "A refused match looked
/// at again"). Measured, ATE with the second look / decided at its own scan only: fault
/// world simulator seed 4 0.023 / 0.117 m, seed 8 0.035 / 0.145 m; the reversals that end
/// standing, simulator seed 4, 0.031 / 0.541 m.
#[test]
fn a_wide_match_refused_for_its_gain_is_taken_when_the_next_scan_gains_again() {
    let cases = [
        ("faults, simulator seed 4", faults_with_sim_seed(4)),
        ("faults, simulator seed 8", faults_with_sim_seed(8)),
        (
            "reversals ending standing, simulator seed 4",
            reversals_ending_standing(4),
        ),
    ];
    for (name, b) in &cases {
        let mut cfg = MapperConfig::default();
        let (out, looked) = map_bundled(b, &cfg);
        let second_looks = out.stats.iter().filter(|s| s.wide.look >= 2).count();
        cfg.wide.looks = 1;
        let (_, once) = map_bundled(b, &cfg);
        eprintln!(
            "{name}: ATE {looked:.4} m with the second look ({second_looks} taken), {once:.4} m \
             decided at once"
        );
        assert!(second_looks >= 1, "{name}");
        assert!(looked < 0.05, "{name}: ATE {looked} m");
        assert!(once > 0.1, "{name}: {once} m decided at once");
    }
}

/// The map check of `cfg` on a bundled log: (ATE, the check's report).
#[test]
fn a_lone_look_alike_closure_after_odometry_faults_does_not_bend_the_map() {
    // Simulator seed 4 of the fault log (README, "Lone closures"): the filter alone maps
    // it (ATE 0.023 m since a refused wide match gets a second look, 0.117 m before; the
    // start and the end within 5 cm of the truth). The back end finds
    // one closure, scan 1546 into the start's submap, a look-alike match (score 0.61) that
    // is 21 standard deviations off the filter's poses; the six loosened jumps of the
    // faults let the chain take it, and the map bends by a metre (measured: 0.394 m).
    // Alone, it waits, and the solution without it does not agree with it.
    let b = faults_with_sim_seed(4);
    let mut cfg = MapperConfig::default();
    let (out, e) = map_bundled(&b, &cfg);
    let stats = &out.backend.as_ref().unwrap().stats;
    cfg.backend.hold_lone_closures = false;
    let (_, e_taken) = map_bundled(&b, &cfg);
    cfg.backend.enabled = false;
    let (_, e_alone) = map_bundled(&b, &cfg);
    eprintln!(
        "faults, simulator seed 4: ATE {e:.4} m ({} lone, {} kept), {e_taken:.4} m taking it, \
         {e_alone:.4} m without the back end",
        stats.lone_closures, stats.closures_accepted
    );
    assert!(stats.lone_closures >= 1);
    assert!(e < e_alone + 0.01, "ATE {e} m against {e_alone} m alone");
    assert!(e_taken > e + 0.2, "taken: {e_taken} m against {e} m");
}

fn map_and_check(b: &Bundled, cfg: &MapperConfig) -> (f64, gridslam::check::CheckReport) {
    let (out, e) = map_bundled(b, cfg);
    (e, out.check.expect("the check runs by default"))
}

#[test]
fn the_map_check_flags_the_folded_loop_and_passes_the_good_maps() {
    // Calibration on simulated truth (README, "Map check"): one drifting particle without
    // refinement folds the loop (ATE 0.29-0.45 m over seeds 0-4) and is flagged; the
    // defaults map both bundled logs within centimetres and are not.
    let loop_log = bundled("loop");
    for seed in [0, 1] {
        let mut folded = drifting(MapperConfig {
            particles: 1,
            seed,
            refine: RefineConfig {
                enabled: false,
                ..Default::default()
            },
            ..Default::default()
        });
        // Without the loop closure too: the back end closes this loop even for one
        // particle (ATE 0.061 m).
        folded.backend.enabled = false;
        let (e, check) = map_and_check(&loop_log, &folded);
        eprintln!(
            "loop, 1 particle, no refinement, no loop closure, seed {seed}: ATE {e:.3} m; {check}"
        );
        assert!(e > 0.15, "seed {seed} did not fold (ATE {e} m)");
        assert!(!check.stretches.is_empty(), "fold not flagged: {check}");
        // The stretch lies where the lap's two passes of the west corridor meet.
        assert!(check
            .stretches
            .iter()
            .any(|s| s.last_scan - s.first_scan >= 50));
    }
    for name in ["loop", "office"] {
        let b = bundled(name);
        let (e, check) = map_and_check(&b, &MapperConfig::default());
        eprintln!("{name}, defaults: ATE {e:.3} m; {check}");
        assert!(e < 0.1, "{name}: ATE {e} m");
        assert!(check.stretches.is_empty(), "{name}: false alarm: {check}");
        assert!(check.agreement > 0.95, "{name}: {check}");
        assert_eq!(check.scans.len(), b.scans.len());
    }
}

#[test]
fn the_map_check_flags_a_true_trajectory_bent_where_the_bent_end_meets_the_start() {
    // The true trajectory passes the check. Bent by 3 degrees two thirds of the way round
    // (every later pose turned about the pose at the bend, as a mapper without a loop
    // closure would leave it), its end comes back beside the start instead of onto it: the
    // check flags the passes there, in the west corridor, and nothing on the way round.
    let b = bundled("loop");
    let cfg = MapperConfig::default();
    let truth: Vec<Pose2> = b.truth.iter().map(|&(_, p)| p).collect();
    assert_eq!(truth.len(), b.scans.len());
    let (_, check) = gridslam::slam::check_trajectory(&b.scans, &truth, &cfg, 0.05).unwrap();
    assert!(check.stretches.is_empty(), "truth flagged: {check}");
    let bend = 1800;
    let pivot = Pose2::new(truth[bend].x, truth[bend].y, 0.0);
    let turn = pivot.compose(Pose2::new(0.0, 0.0, 3f64.to_radians()));
    let mut poses = truth.clone();
    for p in &mut poses[bend..] {
        *p = turn.compose(pivot.between(*p));
    }
    let (_, check) = gridslam::slam::check_trajectory(&b.scans, &poses, &cfg, 0.05).unwrap();
    eprintln!("{check}");
    assert!(!check.stretches.is_empty(), "bend not flagged: {check}");
    for s in &check.stretches {
        let near_end = poses[bend..]
            .iter()
            .any(|p| (p.x - s.worst_x_m).hypot(p.y - s.worst_y_m) < 3.0);
        assert!(near_end, "stretch away from where the passes meet: {s:?}");
        assert!((s.start_s - b.scans[s.first_scan].timestamp_s).abs() < 1e-9);
    }
}

#[test]
fn the_back_end_closes_the_loop_that_one_particle_cannot() {
    // One drifting particle follows its own drift round the loop (measured: ATE 0.28 m
    // without the back end); the loop closures against the submaps of the start bring it
    // to centimetres (measured 0.059 m).
    let b = bundled("loop");
    let mut cfg = drifting(MapperConfig {
        particles: 1,
        ..Default::default()
    });
    let (with, q) = map_and_measure(&b, &cfg);
    cfg.backend.enabled = false;
    let (without, _) = map_and_measure(&b, &cfg);
    eprintln!("loop, 1 particle: ATE {with:.4} m with the back end, {without:.4} m without; {q}");
    assert!(without > 0.2, "one particle alone got within {without} m");
    assert!(with < 0.1, "the back end left ATE {with} m");
}

#[test]
fn twin_rooms_tempt_wrong_closures_that_are_rejected_and_do_not_fold_the_map() {
    // Two identical rooms 8 m apart. With a window wide enough to see one room from the
    // other, the search finds closures between look-alike places; every one the solution
    // keeps is in the right room, the others are rejected (stats say how many), and the
    // trajectory is as good as without the back end.
    let b = bundled("twin_rooms");
    let mut cfg = MapperConfig {
        particles: 5,
        ..Default::default()
    };
    cfg.backend.window_linear_m = 9.0;
    cfg.backend.window_linear_max_m = 9.0;
    cfg.backend.max_distance_m = 10.0;
    cfg.backend.max_candidates_per_node = 5;
    let out = map_scans(&b.scans, &cfg, 0.05, &mut |_| {}).unwrap();
    let backend = out.backend.as_ref().expect("the back end ran");
    let stats = &backend.stats;
    eprintln!(
        "twin rooms: {} closures found, {} kept, {} rejected by the kernel",
        stats.closures_found, stats.closures_accepted, stats.rejected_by_kernel
    );
    assert!(
        stats.rejected_by_kernel > 0,
        "no wrong closure was tempting"
    );
    assert!(stats.closures_accepted > 0, "no true closure was found");
    let filter_pose = |scan: usize| {
        out.processed
            .iter()
            .find(|&&(i, _)| i == scan)
            .map(|&(_, p)| p)
            .unwrap()
    };
    for c in stats.closures.iter().filter(|c| c.kept) {
        let measured = filter_pose(c.anchor_scan).between(c.matched_pose);
        let truth = b.truth[c.anchor_scan].1.between(b.truth[c.scan].1);
        let off = measured.between(truth).translation_norm();
        // In the right room: the rooms are 8 m apart. (Measured: at most 0.34 m, most of
        // it the filter's own drift between the two ends, the grid-aligned twin rooms
        // mapping 1.6 % short at the defaults; 0.3 m on the field alone.)
        assert!(
            off < 1.0,
            "kept closure scan {} -> {} is {off} m off the truth",
            c.scan,
            c.anchor_scan
        );
    }
    let est: Vec<(f64, Pose2)> = b
        .scans
        .iter()
        .zip(&out.poses)
        .map(|(s, &p)| (s.timestamp_s, p))
        .collect();
    let with = ate(&est, &b.truth, DEFAULT_TIME_TOLERANCE_S)
        .unwrap()
        .rmse_m;
    cfg.backend.enabled = false;
    let (without, _) = map_and_measure(&b, &cfg);
    eprintln!("twin rooms: ATE {with:.4} m with the back end, {without:.4} m without");
    assert!(
        with <= without * 1.1 + 0.005,
        "the back end made the trajectory worse: {with} against {without}"
    );
}

/// `maps/hall` is what its world, route and `sim.toml` make (so `gridslam simulate` remakes
/// it), it is the large hall issue 12 measures on (a 50 m laser with 181 beams, scans about
/// 1 m apart, 900 m), and its truth aligns with its world: the scans rendered at the true
/// poses land on the world's walls.
#[test]
fn hall_log_is_remade_by_its_sim_toml_and_renders_the_hall_at_its_true_poses() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("maps/hall");
    let b = bundled("hall");
    let cfg: gridslam::sim::SimConfig =
        toml::from_str(&std::fs::read_to_string(dir.join("sim.toml")).unwrap()).unwrap();
    let text = std::fs::read_to_string(dir.join("route.txt")).unwrap();
    let route = gridslam::sim::parse_waypoints(&text, "route.txt").unwrap();
    let sim = gridslam::sim::simulate(&b.world, &route, &cfg).unwrap();
    assert_eq!(sim.scans.len(), b.scans.len());
    assert!(route.length_m() > 800.0, "{}", route.length_m());
    for (k, (s, t)) in sim.scans.iter().zip(&b.scans).enumerate() {
        assert_eq!(t.ranges.len(), 181, "scan {k}");
        assert!((s.timestamp_s - t.timestamp_s).abs() < 1e-6, "scan {k}");
        let worst = s
            .ranges
            .iter()
            .zip(&t.ranges)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        assert!(worst < 1e-3, "scan {k}: range off by {worst} m");
        assert!(
            s.odometry.between(t.odometry).translation_norm() < 1e-3,
            "scan {k}"
        );
    }
    for ((ts, p), (tt, q)) in sim.truth.iter().zip(&b.truth) {
        assert!((ts - tt).abs() < 1e-6 && p.between(*q).translation_norm() < 1e-4);
    }
    let steps: Vec<f64> = b
        .truth
        .windows(2)
        .map(|w| w[0].1.between(w[1].1).translation_norm())
        .filter(|&d| d > 0.5)
        .collect();
    let mean_step = steps.iter().sum::<f64>() / steps.len() as f64;
    assert!((0.9..1.2).contains(&mean_step), "scans {mean_step} m apart");
    let longest = b
        .scans
        .iter()
        .flat_map(|s| s.ranges.iter())
        .filter(|&r| r < 81.0)
        .fold(0.0, f64::max);
    assert!(
        longest > 45.0 && longest <= 50.5,
        "longest return {longest} m"
    );

    let q = render_at_true_poses(&b);
    eprintln!("hall: render with true poses: {q}");
    assert!(q.precision >= 0.9, "rendered walls near true walls: {q}");
    assert!(q.recall >= 0.9, "observed true walls rendered: {q}");
}

/// Relative error of the corridor's length in `poses` (one per scan): the distance between
/// the poses of the scans where the truth enters and leaves the corridor, against the
/// truth's.
fn corridor_length_error(b: &Bundled, poses: &[Pose2]) -> f64 {
    use gridslam::sim::corridor::{CORRIDOR_LENGTH_M, CORRIDOR_START_X_M};
    assert_eq!(b.truth.len(), poses.len());
    let at = |x: f64| b.truth.iter().position(|(_, p)| p.x >= x).unwrap();
    let (ka, kb) = (
        at(CORRIDOR_START_X_M),
        at(CORRIDOR_START_X_M + CORRIDOR_LENGTH_M),
    );
    let length = |a: Pose2, b: Pose2| a.between(b).translation_norm();
    length(poses[ka], poses[kb]) / length(b.truth[ka].1, b.truth[kb].1) - 1.0
}

/// maps/corridor: a plain 60 m corridor between two furnished rooms, an 8 m laser, and
/// odometry with 2 % noise per step and no scale error. Along the corridor the scans say
/// nothing, and their weak slope towards where the robot came from (endpoints beyond the
/// mapped part score less) made every proposal map it 10-13 % short. The Gaussian proposal
/// evaluated along its principal axes, with a motion model as good as the odometry
/// (srr 0.02), lets the odometry hold the length (measured -1.06 %; on the field alone,
/// `fine_power` 1, -0.19 %, seeds 1-4 -0.13 to -0.81 %, with the 3 x 3 x 3 grid -7.1 %;
/// the same world moved off the cell grid maps 1.0 % short with either, by the scale of
/// `gridslam eval trajectory`).
#[test]
fn the_gaussian_proposal_on_its_axes_keeps_a_plain_corridor_at_its_true_length() {
    let b = bundled("corridor");
    let mut cfg = MapperConfig {
        proposal: ProposalKind::Gaussian,
        ..Default::default()
    };
    cfg.gaussian.sampling = GaussianSampling::Axes;
    // The simulated odometry's translation noise (maps/corridor/sim.toml).
    cfg.motion.srr = 0.02;
    let (out, e) = map_bundled(&b, &cfg);
    let err = corridor_length_error(&b, &out.poses);
    let odometry: Vec<Pose2> = b.scans.iter().map(|s| s.odometry).collect();
    let odo_err = corridor_length_error(&b, &odometry);
    eprintln!(
        "corridor: length error {:+.2} % (odometry {:+.2} %), ATE {e:.3} m",
        100.0 * err,
        100.0 * odo_err
    );
    assert!(
        odo_err.abs() < 0.005,
        "the log's odometry should hold the length"
    );
    assert!(
        err.abs() < 0.02,
        "corridor length off by {:+.2} %",
        100.0 * err
    );
}

#[test]
fn a_climb_stuck_far_from_the_prediction_restarts_there_and_the_long_loop_does_not_diverge() {
    // The 1 km loop at seed 0: in the south corridor, motion samples drawn 16-40° off the
    // odometry climb into local optima that score half the true heading's. Tempered by
    // GMapping's 1 / (ogain · N), their weight deficit (~500 nats) leaves them a few
    // per cent of the weight; one survives a resampling 40 scans later, by when its map is
    // rotated consistently with its poses, and it takes over (measured: ATE 16.4 m).
    // Restarting such climbs from the noise-free prediction, and taking that end when the
    // first is dead weight (below 1/N of it after smoothing), removes those particles.
    // Found with the drifting matcher, whose map grows too long (see `drifting`); the
    // default holds the loop within centimetres with or without the restart.
    let b = bundled("long_loop");
    let mut cfg = drifting(MapperConfig::default());
    cfg.backend.enabled = false;
    let (out, with) = map_bundled(&b, &cfg);
    let restarts: usize = out.stats.iter().map(|s| s.climb_restarts).sum();
    let climbs = out.stats.len() * cfg.particles;
    cfg.restart_stuck_climbs = false;
    // The worst of those climbs end scoring below `blind_score`, and a blind particle
    // moves by its noise-free prediction too (README, "Scans that see nothing"): alone,
    // that also removes the particle that took over. Without either it diverges.
    let (_, blind_only) = map_bundled(&b, &cfg);
    cfg.matcher.blind_score = 0.0;
    let (_, without) = map_bundled(&b, &cfg);
    eprintln!(
        "long loop, seed 0: ATE {with:.3} m with restarts ({restarts} of {climbs} climbs), \
         {blind_only:.3} m with blind climbs alone put at the prediction, {without:.3} m \
         with neither"
    );
    assert!(with < 0.3, "ATE {with} m with the restarts");
    assert!(
        blind_only < 0.3,
        "ATE {blind_only} m with the blind rule alone"
    );
    assert!(
        without > 1.0,
        "seed 0 no longer diverges without them ({without} m)"
    );
    assert!(
        restarts > 0 && restarts * 20 < climbs,
        "{restarts} restarts of {climbs} climbs"
    );
}

#[test]
fn the_narrowed_finest_steps_map_the_1_km_loop_at_its_true_length() {
    // On the likelihood field alone the map of the 1 km loop comes out too long: the
    // field is flat over a wall's occupied cells and falls off only in front of them, so
    // range noise pulls a scan's endpoints into the walls, away from the sensor, and a
    // forward-looking laser's every match lands a few millimetres ahead (README, "Why maps
    // came out long under range noise"). The climb's finest steps on the field narrowed to
    // 0.05 m hold the length. Filter alone, seed 0.
    let b = bundled("long_loop");
    let mut cfg = MapperConfig::default();
    cfg.backend.enabled = false;
    let (out, _) = map_bundled(&b, &cfg);
    let narrowed = output_ate_report(&b, &out);
    let (out, _) = map_bundled(&b, &drifting(cfg));
    let wide = output_ate_report(&b, &out);
    eprintln!(
        "long loop, seed 0, filter alone: ATE {:.4} m, the truth {:.5} times the estimate; \
         on the field alone {:.4} m, {:.5}",
        narrowed.rmse_m, narrowed.scale, wide.rmse_m, wide.scale
    );
    assert!(narrowed.rmse_m < 0.03, "ATE {} m", narrowed.rmse_m);
    assert!(
        (narrowed.scale - 1.0).abs() < 2e-4,
        "scale {}",
        narrowed.scale
    );
    // What the narrowing removes: the field alone maps the loop too long.
    assert!(wide.scale < 0.9995, "the field alone: scale {}", wide.scale);
    assert!(wide.rmse_m > 3.0 * narrowed.rmse_m);
}

#[test]
fn walls_at_an_angle_to_the_grid_map_as_well_as_walls_along_it() {
    // The 1 km loop with its odometry frame turned by 20°: the same building and scans,
    // its walls at 20° to the grid. The grid draws such walls as staircases and the
    // matcher drifts on them; the filter maps in the frame turned back onto the walls
    // (README, "Walls at an angle to the grid"). Filter alone, seed 0.
    let mut b = bundled("long_loop");
    let turn = 20f64.to_radians();
    for s in &mut b.scans {
        s.odometry = Pose2::new(0.0, 0.0, turn).compose(s.odometry);
    }
    let mut cfg = MapperConfig::default();
    cfg.backend.enabled = false;
    let (out, aligned) = map_bundled(&b, &cfg);
    let (_, as_is) = map_bundled(
        &b,
        &MapperConfig {
            align_to_walls: false,
            ..cfg.clone()
        },
    );
    eprintln!(
        "long loop turned by 20°: ATE {aligned:.4} m in the frame turned by {:.3}°, \
         {as_is:.4} m in the odometry's",
        out.frame_rotation_rad.to_degrees()
    );
    assert!(aligned < 0.03, "ATE {aligned} m");
    assert!(as_is > 0.3, "without the turn: ATE {as_is} m");
    assert!((out.frame_rotation_rad + turn).abs() < 0.2f64.to_radians());
    // The outputs are in the odometry's frame: the first pose is where the odometry
    // starts.
    let (first, odometry) = (out.poses[0], b.scans[0].odometry);
    assert!(
        first.between(odometry).translation_norm() < 0.03,
        "{first:?}"
    );
    assert!(first.between(odometry).theta.abs() < 0.2f64.to_radians());
}

#[test]
fn open_ground_beyond_the_lasers_reach_is_crossed_on_the_odometry_with_its_learnt_drift() {
    // The 1 km loop cut by 45 m of open ground (README, "Scans that see nothing"): for
    // 15 m the 30 m laser sees nothing, and the odometry drifts 0.6°/m in heading. Filter
    // alone, seed 0. Sampling the motion model there (GMapping's way, `blind_score` 0)
    // spreads the particles' headings by tens of degrees and the map folds.
    let b = bundled("open_ground");
    let mut cfg = MapperConfig::default();
    cfg.backend.enabled = false;
    let (out, dead_reckoned) = map_bundled(&b, &cfg);
    let mut sampled = cfg.clone();
    sampled.matcher.blind_score = 0.0;
    let (_, as_sampled) = map_bundled(&b, &sampled);
    let blind = out.stats.iter().filter(|s| s.blind_particles > 0).count();
    let f1 = quality(&out.map.to_image(5), &b.world).f1;
    eprintln!(
        "open ground: ATE {dead_reckoned:.4} m (F1 {f1:.3}, {blind} blind scans, learnt \
         {:?}); sampled: {as_sampled:.3} m",
        out.odometry_bias
    );
    assert!(dead_reckoned < 0.10, "ATE {dead_reckoned} m");
    assert!(f1 > 0.9, "map F1 {f1}");
    assert!(as_sampled > 1.0, "sampled: ATE {as_sampled} m");
    // About 15 processed scans see nothing at all, more see only a few beams' worth.
    assert!(blind >= 10, "{blind} blind scans");
    // What was learnt is the simulated base's drift: 0.6°/m (0.0105 rad/m) to the left,
    // corrected to the right; 2 % long.
    let bias = out.odometry_bias;
    assert!((bias.heading_rad_per_m + 0.0105).abs() < 0.002, "{bias:?}");
    assert!((bias.scale + 0.0196).abs() < 0.005, "{bias:?}");
    // With the back end: the steps across the open ground are dead-reckoned, so their
    // edges carry the odometry's noise and take the closures' correction; with the
    // filter's stiffness there, the closures bent the whole loop (measured: F1 0.80).
    cfg.backend.enabled = true;
    let (with_backend, closed) = map_bundled(&b, &cfg);
    let f1_closed = quality(&with_backend.map.to_image(5), &b.world).f1;
    let stats = with_backend.backend.as_ref().map(|o| &o.stats);
    eprintln!(
        "open ground with the back end: ATE {closed:.4} m, F1 {f1_closed:.3}, {:?} blind nodes",
        stats.map(|s| s.blind_nodes)
    );
    assert!(stats.is_some_and(|s| s.blind_nodes >= 10 && s.closures_accepted > 0));
    assert!(closed < 0.10, "ATE {closed} m with the back end");
    assert!(f1_closed > 0.93, "map F1 {f1_closed} with the back end");
}

#[test]
fn the_plain_corridor_loop_folds_the_filter_alone_and_the_back_end_takes_the_odometry_there() {
    // The 1 km loop with 120 m of its east corridor stripped plain (README, "A plain
    // corridor on the 1 km loop"): where 30 particles alone end more than 1 m off. The
    // matcher slides back along the corridor (the featureless-corridor bias), every
    // particle alike, and the loop after it is mapped
    // consistently at the wrong place. Filter alone, seed 0 (measured: ATE 4.34 m, the
    // corridor 7.7 % short).
    let b = bundled("plain_corridor_loop");
    let mut cfg = MapperConfig::default();
    cfg.backend.enabled = false;
    let (out, e) = map_bundled(&b, &cfg);
    // The east leg's scans where the truth enters and leaves the plain part (y 20-140 m).
    let on_east_leg = |y: f64| {
        b.truth
            .iter()
            .position(|(_, p)| p.x > 350.0 && p.y >= y)
            .unwrap()
    };
    let (ka, kb) = (on_east_leg(20.0), on_east_leg(140.0));
    let off = |k: usize| {
        let (t, p) = (b.truth[k].1, out.poses[k]);
        ((p.x - t.x).powi(2) + (p.y - t.y).powi(2)).sqrt()
    };
    let length = |a: Pose2, c: Pose2| a.between(c).translation_norm();
    let shortening =
        1.0 - length(out.poses[ka], out.poses[kb]) / length(b.truth[ka].1, b.truth[kb].1);
    eprintln!(
        "plain corridor loop: ATE {e:.3} m; {:.3} m off entering the corridor, {:.3} m leaving \
         it, corridor {:.1} % short",
        off(ka),
        off(kb),
        100.0 * shortening
    );
    assert!(e > 1.0, "ATE {e} m: the filter alone should fail here");
    assert!(off(ka) < 0.1, "{} m off before the corridor", off(ka));
    assert!(
        shortening > 0.04,
        "corridor {:.1} % short",
        100.0 * shortening
    );
    // What the loop gets wrong after the corridor is that shortening, carried along: on
    // the way back down the west leg, 60 m before the start, it is as far off.
    let kc = kb
        + b.truth[kb..]
            .iter()
            .position(|(_, p)| p.x < 10.0 && p.y <= 60.0)
            .unwrap();
    assert!(
        (off(kb) - off(kc)).abs() < 1.0,
        "{} m off at scan {kc}",
        off(kc)
    );
    // The back end finds the stretch whose scans do not fix the position along the
    // corridor and takes the (drift-corrected) odometry's steps along it; the closures at
    // the start are then searched for near the truth (measured: ATE 0.126 m, the corridor
    // 0.3 % short, 111 nodes).
    cfg.backend.enabled = true;
    let (closed, e_closed) = map_bundled(&b, &cfg);
    let stats = &closed.backend.as_ref().unwrap().stats;
    let closed_shortening =
        1.0 - length(closed.poses[ka], closed.poses[kb]) / length(b.truth[ka].1, b.truth[kb].1);
    eprintln!(
        "with the back end: ATE {e_closed:.3} m, corridor {:.2} % short, {} nodes on the \
         odometry, {} closures kept",
        100.0 * closed_shortening,
        stats.unconstrained_nodes,
        stats.closures_accepted
    );
    assert!(e_closed < 0.25, "ATE {e_closed} m with the back end");
    assert!(
        closed_shortening.abs() < 0.02,
        "corridor {:.2} % short",
        100.0 * closed_shortening
    );
    assert!(
        stats.unconstrained_nodes >= 60 && stats.closures_accepted > 0,
        "{stats:?}"
    );
}

#[test]
fn where_the_filter_relocalised_the_back_end_takes_the_motion_and_the_closures_take_the_rest() {
    // Seed 3 of the plain corridor loop (README, "Steps where the filter relocalised"):
    // as the robot comes back to the start, the filter's step at scan 2013 is 0.26 m
    // longer than the robot drove, its correction of the west leg's drift onto the old
    // map. Held as a step, it closes the loop by itself and the west leg keeps its 0.2 m
    // error (measured: ATE 0.116 m, F1 0.61). On a map of the ten scans before it the
    // scan fits 44 % worse at the filter's pose than at its match there; the edge takes
    // that match's step (measured: ATE 0.068 m, F1 0.81).
    let b = bundled("plain_corridor_loop");
    let mut cfg = MapperConfig {
        seed: 3,
        ..MapperConfig::default()
    };
    // The test is off by default (README: where the drift built up just before the
    // step, the chain spreads the correction over the whole loop).
    cfg.backend.relocalisation_nodes = 10;
    let (out, e) = map_bundled(&b, &cfg);
    let f1 = quality(&out.map.to_image(5), &b.world).f1;
    let relocalised = out.backend.as_ref().unwrap().stats.relocalised_nodes;
    cfg.backend.relocalisation_nodes = 0;
    let (held, e_held) = map_bundled(&b, &cfg);
    let f1_held = quality(&held.map.to_image(5), &b.world).f1;
    eprintln!(
        "plain corridor loop, seed 3: ATE {e:.4} m, F1 {f1:.3}, {relocalised} relocalised \
         nodes; held as the filter's steps: ATE {e_held:.4} m, F1 {f1_held:.3}"
    );
    assert!(relocalised >= 1);
    assert_eq!(held.backend.as_ref().unwrap().stats.relocalised_nodes, 0);
    assert!(e < 0.09, "ATE {e} m");
    assert!(e_held > e + 0.03, "ATE {e_held} m held against {e} m");
    assert!(f1 > f1_held + 0.1, "F1 {f1} against {f1_held} held");
}

#[test]
fn the_back_end_takes_a_plain_corridors_length_from_the_odometry() {
    // maps/corridor at the defaults: the filter's corridor is 13 % short (see the Gaussian
    // proposal's test above); the back end, finding that the scans along it fix nothing
    // along it, takes the odometry's steps there (measured -1.9 % against -13.2 % with
    // `degenerate_ratio` 0). No loop to close: the odometry alone corrects it.
    let b = bundled("corridor");
    let cfg = MapperConfig::default();
    let (out, e) = map_bundled(&b, &cfg);
    let err = corridor_length_error(&b, &out.poses);
    let mut off = cfg.clone();
    off.backend.degenerate_ratio = 0.0;
    let (before, e_before) = map_bundled(&b, &off);
    let err_before = corridor_length_error(&b, &before.poses);
    eprintln!(
        "corridor: {:+.2} % (ATE {e:.3} m), without: {:+.2} % (ATE {e_before:.3} m)",
        100.0 * err,
        100.0 * err_before
    );
    assert!(
        err.abs() < 0.04,
        "corridor length off by {:+.2} %",
        100.0 * err
    );
    assert!(err_before < -0.08, "without: {:+.2} %", 100.0 * err_before);
    let stats = &out.backend.as_ref().unwrap().stats;
    assert!(stats.unconstrained_nodes >= 30, "{stats:?}");
    assert!(stats.weakest_stretch_ratio.is_some_and(|r| r < 0.15));
}

#[test]
fn a_laser_that_drops_out_for_eight_metres_is_bridged_on_the_odometry() {
    // The office log with the laser returning nothing for 20 s (8 m, turns included) three
    // times: a driver glitch, a cable. Blind particles dead-reckon with the drift learnt
    // before; sampling the motion model instead (`blind_score` 0) spreads the cloud there
    // and the filter comes back out of each dropout further off (measured, seeds 0-2: ATE
    // 0.042-0.049 m against 0.085-0.106 m).
    let mut b = bundled("office");
    for (k, s) in b.scans.iter_mut().enumerate() {
        if [300..400, 700..800, 1100..1200]
            .iter()
            .any(|r| r.contains(&k))
        {
            let no_echo = s.geometry.max_range_m;
            s.ranges = vec![no_echo; s.ranges.len()].into();
        }
    }
    let cfg = MapperConfig::default();
    let (out, bridged) = map_bundled(&b, &cfg);
    let mut sampled = cfg.clone();
    sampled.matcher.blind_score = 0.0;
    let (_, as_sampled) = map_bundled(&b, &sampled);
    let blind = out.stats.iter().filter(|s| s.blind_particles > 0).count();
    eprintln!("office, laser out 3 × 20 s: ATE {bridged:.4} m ({blind} blind scans), sampled {as_sampled:.4} m");
    assert!(blind >= 15, "{blind} blind scans");
    assert!(bridged < 0.07, "ATE {bridged} m");
    assert!(as_sampled > 1.5 * bridged, "sampled: ATE {as_sampled} m");
}

#[test]
fn the_particles_scatter_over_a_step_follows_the_filters_own_error_on_that_step() {
    // Each particle draws its own motion sample and climbs on its own map, so where they
    // end scatters by as much as the scan leaves the step open (StepStats::step_covariance).
    // On the bundled loop (filter alone, seed 0) that scatter should be the size of the
    // filter's actual error on the step against the truth, and larger where the error is.
    let b = bundled("loop");
    let mut cfg = MapperConfig::default();
    cfg.backend.enabled = false;
    cfg.refine.enabled = false;
    let (out, _) = map_bundled(&b, &cfg);
    assert_eq!(b.truth.len(), b.scans.len());
    let scatter: std::collections::HashMap<usize, [[f64; 3]; 3]> = out
        .stats
        .iter()
        .filter_map(|s| Some((s.scan_index, s.step_covariance?)))
        .collect();
    // (heading scatter, heading error, along-step scatter, along-step error) per step.
    let mut steps: Vec<[f64; 4]> = Vec::new();
    for w in out.processed.windows(2) {
        let ((i, a), (j, c)) = (w[0], w[1]);
        let Some(cov) = scatter.get(&j) else { continue };
        let e = b.truth[i].1.between(b.truth[j].1).between(a.between(c));
        steps.push([cov[2][2].sqrt(), e.theta.abs(), cov[0][0].sqrt(), e.x.abs()]);
    }
    assert!(steps.len() > 150, "{} steps with a scatter", steps.len());
    let rms = |v: &[[f64; 4]], c: usize| {
        (v.iter().map(|s| s[c] * s[c]).sum::<f64>() / v.len() as f64).sqrt()
    };
    let heading = rms(&steps, 1) / rms(&steps, 0);
    let along = rms(&steps, 3) / rms(&steps, 2);
    eprintln!(
        "loop, {} steps: heading error {:.5} rad RMS over scatter {:.5} ({heading:.2}), \
         along-step {:.4} m over {:.4} ({along:.2})",
        steps.len(),
        rms(&steps, 1),
        rms(&steps, 0),
        rms(&steps, 3),
        rms(&steps, 2)
    );
    assert!((0.5..2.5).contains(&heading), "heading ratio {heading}");
    assert!((0.5..2.5).contains(&along), "along-step ratio {along}");
    // The steps of larger heading scatter have the larger heading errors.
    steps.sort_by(|p, q| p[0].total_cmp(&q[0]));
    let (low, high) = steps.split_at(steps.len() / 2);
    assert!(
        rms(high, 1) > 1.3 * rms(low, 1),
        "heading error {:.5} rad where the scatter is high, {:.5} where it is low",
        rms(high, 1),
        rms(low, 1)
    );
}

/// The office's world, route and settings simulated again with the laser mounted off the
/// robot's origin (`[laser] offset`, robot frame: x, y, theta).
fn office_with_laser_offset(offset: [f64; 3]) -> Bundled {
    resimulated("office", |cfg| cfg.laser.offset = offset)
}

#[test]
fn a_laser_mounted_ahead_of_the_axle_and_turned_maps_as_one_on_it() {
    // Every stage (filter, back end, refinement, render) takes the scans' endpoints through
    // the laser's offset and turns the robot about its own origin. A stage that used the
    // laser's pose for the robot's, or turned about the laser, would leave the trajectory
    // off by the offset's lever arm at every turn (0.3 m here) and smear the walls.
    let cfg = MapperConfig {
        particles: 10,
        ..MapperConfig::default()
    };
    let plain = office_with_laser_offset([0.0; 3]);
    let mounted = office_with_laser_offset([0.3, 0.05, 0.3]);
    assert!(mounted.scans.iter().all(|s| s.laser_offset.x == 0.3));
    let (e_plain, q_plain) = map_and_measure(&plain, &cfg);
    let (e_mounted, q_mounted) = map_and_measure(&mounted, &cfg);
    println!(
        "on the axle: ATE {e_plain:.4} m, F1 {:.3}; mounted: ATE {e_mounted:.4} m, F1 {:.3}",
        q_plain.f1, q_mounted.f1
    );
    assert!(e_plain < 0.06, "{e_plain}");
    assert!(
        e_mounted < 1.5 * e_plain + 0.01,
        "{e_mounted} against {e_plain}"
    );
    assert!(
        q_mounted.f1 > q_plain.f1 - 0.05,
        "{} against {}",
        q_mounted.f1,
        q_plain.f1
    );
}

#[test]
fn a_laser_looking_backwards_maps_the_office_once_the_revealed_surfaces_are_left_out() {
    // Looking backwards, every metre driven brings the side walls beside the robot into
    // view, in unknown cells next to the walls mapped a metre back; the field pulls those
    // endpoints onto them and the map comes out short, a few centimetres a metre
    // (README, "Known limitation: a laser that sees behind"). The default leaves them out
    // of the climb for such a laser.
    let rear = office_with_laser_offset([0.0, 0.0, std::f64::consts::PI]);
    let cfg = MapperConfig {
        particles: 10,
        ..MapperConfig::default()
    };
    let off = MapperConfig {
        leave_out_revealed: gridslam::filter::LeaveOutRevealed::Off,
        ..cfg.clone()
    };
    let (e_default, q_default) = map_and_measure(&rear, &cfg);
    let (e_off, q_off) = map_and_measure(&rear, &off);
    println!(
        "rear laser: ATE {e_default:.4} m, F1 {:.3}; without the rule: ATE {e_off:.4} m, F1 {:.3}",
        q_default.f1, q_off.f1
    );
    assert!(e_default < 0.06, "{e_default}");
    assert!(q_default.f1 > 0.85, "{}", q_default.f1);
    assert!(e_off > 0.3, "{e_off}");
}
