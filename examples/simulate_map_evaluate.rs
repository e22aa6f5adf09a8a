//! Simulates the office world, maps the log, and scores the result against the ground truth.
//!
//! ```text
//! cargo run --release --example simulate_map_evaluate
//! ```
//!
//! Prints the trajectory error (ATE after a rigid alignment, RPE over 1 m) of the mapped
//! poses and of the raw odometry, and the map quality (precision, recall, F1 of the walls)
//! of the rendered map against the simulated world. Takes a few seconds in release.

use gridslam::eval::{ate, evaluate_map, rpe, MapQualityOptions};
use gridslam::filter::MapperConfig;
use gridslam::geometry::Pose2;
use gridslam::sim::{office_route, office_world, simulate, Route, SimConfig};
use gridslam::slam::map_scans;
use std::error::Error;
use std::time::Instant;

/// Scans and their true poses share timestamps exactly; any small tolerance matches them.
const TIME_TOLERANCE_S: f64 = 1e-6;

fn main() -> Result<(), Box<dyn Error>> {
    let world = office_world();
    let route = Route::new(office_route())?;
    let sim_cfg = SimConfig::default();
    let t0 = Instant::now();
    let sim = simulate(&world, &route, &sim_cfg)?;
    let drift = sim.odometry_drift();
    println!(
        "simulated {} scans ({:.0} m, {:.0} s) in {:.2} s; raw odometry ends {:.2} m / {:.1}° off",
        sim.scans.len(),
        drift.path_length_m,
        drift.duration_s,
        t0.elapsed().as_secs_f64(),
        drift.end_point_error_m,
        drift.end_heading_error_rad.to_degrees()
    );

    let cfg = MapperConfig::default();
    let t1 = Instant::now();
    let out = map_scans(&sim.scans, &cfg, cfg.resolution_m, &mut |_| {})?;
    println!(
        "mapped with {} particles in {:.2} s: {} processed scans, {} resamplings",
        cfg.particles,
        t1.elapsed().as_secs_f64(),
        out.stats.len(),
        out.stats.iter().filter(|s| s.resampled).count()
    );

    let stamped = |poses: &mut dyn Iterator<Item = Pose2>| -> Vec<(f64, Pose2)> {
        sim.scans
            .iter()
            .zip(poses)
            .map(|(s, p)| (s.timestamp_s, p))
            .collect()
    };
    let estimate = stamped(&mut out.poses.iter().copied());
    let odometry = stamped(&mut sim.scans.iter().map(|s| s.odometry));
    for (name, poses) in [("mapped  ", &estimate), ("odometry", &odometry)] {
        let a = ate(poses, &sim.truth, TIME_TOLERANCE_S)?;
        let r = rpe(poses, &sim.truth, 1.0, TIME_TOLERANCE_S)?;
        println!(
            "{name}: ATE rmse {:.4} m (max {:.4} m, heading {:.2}°); RPE/1 m {:.4} m, {:.2}°",
            a.rmse_m, a.max_m, a.rotation_rmse_deg, r.translation_rmse_m, r.rotation_rmse_deg
        );
    }

    let quality = evaluate_map(&out.map.to_image(0), &world, MapQualityOptions::default())?;
    print!("{quality}");
    Ok(())
}
