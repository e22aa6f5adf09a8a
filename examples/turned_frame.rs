//! The same log with its odometry frame turned: the building and the scans unchanged, only
//! the angle between the walls and the grid. Maps a bundled log turned by each angle given,
//! filter alone (no back end), with the frame aligned to the walls (the default) and as it
//! is (`align_to_walls = false`), and prints the ATE of both against the log's truth. The
//! README's "Walls at an angle to the grid" quotes its output.
//!
//! Run: `cargo run --release --example turned_frame -- maps/long_loop 0 2 20 45`
//! (`SEED=S` for another seed, `BACKEND=1` with the back end on).

use gridslam::eval::{ate, DEFAULT_TIME_TOLERANCE_S};
use gridslam::export::read_tum;
use gridslam::filter::MapperConfig;
use gridslam::log::{read_all, ReaderOptions};
use gridslam::slam::map_scans;
use gridslam::Pose2;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let dir = std::path::PathBuf::from(args.next().unwrap_or_else(|| "maps/long_loop".into()));
    let angles: Vec<f64> = args.map(|a| a.parse()).collect::<Result<_, _>>()?;
    let (scans, _, _) = read_all(&dir.join("log.clf.gz"), &ReaderOptions::default())?;
    let truth: Vec<(f64, Pose2)> = read_tum(&dir.join("truth.tum"))?
        .into_iter()
        .map(|p| (p.timestamp_s, p.pose))
        .collect();
    let mut cfg = MapperConfig {
        seed: std::env::var("SEED")
            .ok()
            .map(|s| s.parse())
            .transpose()?
            .unwrap_or(0),
        ..Default::default()
    };
    cfg.backend.enabled = std::env::var_os("BACKEND").is_some();
    println!("turn_deg,ate_aligned_m,frame_turn_deg,ate_as_is_m");
    for deg in angles {
        let turn = Pose2::new(0.0, 0.0, deg.to_radians());
        let mut turned = scans.clone();
        for s in &mut turned {
            s.odometry = turn.compose(s.odometry);
        }
        let run = |align: bool| -> Result<(f64, f64), Box<dyn std::error::Error>> {
            let c = MapperConfig {
                align_to_walls: align,
                ..cfg.clone()
            };
            let out = map_scans(&turned, &c, c.resolution_m, &mut |_| {})?;
            let est: Vec<(f64, Pose2)> = turned
                .iter()
                .zip(&out.poses)
                .map(|(s, &p)| (s.timestamp_s, p))
                .collect();
            let e = ate(&est, &truth, DEFAULT_TIME_TOLERANCE_S)?;
            Ok((e.rmse_m, out.frame_rotation_rad.to_degrees()))
        };
        let (aligned, frame) = run(true)?;
        let (as_is, _) = run(false)?;
        println!("{deg},{aligned:.4},{frame:.3},{as_is:.4}");
    }
    Ok(())
}
