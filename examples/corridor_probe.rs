//! Why a plain corridor comes out short: the scan's log-likelihood along the corridor at
//! the pose the true motion predicts, for every processed scan in the corridor of
//! `maps/corridor` (one particle, defaults), split by where the endpoints fall in the
//! particle's map at that pose: in observed cells, or in cells no beam has reached yet.
//! The README's "Known limitation: featureless corridors" quotes its output.
//!
//! Run: `cargo run --release --example corridor_probe -- maps/corridor`

use gridslam::export::read_tum;
use gridslam::filter::{Mapper, MapperConfig};
use gridslam::log::{read_all, ReaderOptions};
use gridslam::matching::{hill_climb, scan_log_likelihood, PreparedScan};
use gridslam::sim::corridor::{CORRIDOR_LENGTH_M, CORRIDOR_START_X_M};
use gridslam::{Point2, Pose2};

/// Offsets along the robot's x at which the likelihood is taken, metres.
const STEP_M: f64 = 0.05;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let dir = std::path::PathBuf::from(
        std::env::args()
            .nth(1)
            .unwrap_or_else(|| "maps/corridor".into()),
    );
    let (scans, _, _) = read_all(&dir.join("log.clf.gz"), &ReaderOptions::default())?;
    let truth: Vec<Pose2> = read_tum(&dir.join("truth.tum"))?
        .into_iter()
        .map(|p| p.pose)
        .collect();
    let cfg = MapperConfig {
        particles: 1,
        ..Default::default()
    };
    let mut mapper = Mapper::new(cfg.clone())?;
    // Past the first 4 m of the corridor, and 12 m before its end (8 m laser).
    let inside =
        |x: f64| x > CORRIDOR_START_X_M + 4.0 && x < CORRIDOR_START_X_M + CORRIDOR_LENGTH_M - 12.0;
    let mut last: Option<(usize, Pose2)> = None;
    let (mut n, mut unobserved, mut beams) = (0usize, 0usize, 0usize);
    let (mut climb_all, mut climb_observed) = (0.0, 0.0);
    let mut slopes = [0.0f64; 3];
    for (k, scan) in scans.iter().enumerate() {
        let mut probe = None;
        if let (Some((kp, xp)), true) = (last, inside(truth[k].x)) {
            let p = &mapper.particles()[0];
            let predicted = xp.compose(truth[kp].between(truth[k]));
            let prepared = PreparedScan::new(scan, cfg.max_usable_range_m, 0);
            let geo = *p.grid.geometry();
            let (observed, rest): (Vec<[f32; 2]>, Vec<[f32; 2]>) =
                prepared.hits.iter().partition(|h| {
                    let w = predicted.transform_point(Point2::new(h[0] as f64, h[1] as f64));
                    p.grid.is_known(geo.cell_of(w))
                });
            // d ll / d(backwards), per metre: ll two steps back minus two steps ahead.
            let slope = |hits: &[[f32; 2]]| {
                let at = |o: f64| {
                    let x = predicted.compose(Pose2::new(o, 0.0, 0.0));
                    scan_log_likelihood(
                        &p.field,
                        x,
                        hits,
                        cfg.matcher.unmatched_beam_log_likelihood,
                    )
                };
                (at(-2.0 * STEP_M) - at(2.0 * STEP_M)) / (4.0 * STEP_M)
            };
            let along = |hits: &[[f32; 2]]| {
                let m = hill_climb(&p.field, predicted, hits, &cfg.matcher);
                predicted.between(m.pose).x
            };
            probe = Some((
                [slope(&prepared.hits), slope(&observed), slope(&rest)],
                (along(&prepared.hits), along(&observed)),
                (rest.len(), prepared.hits.len()),
            ));
        }
        if mapper.process(scan)?.is_some() {
            if let Some((s, (ca, co), (u, b))) = probe {
                for (a, v) in slopes.iter_mut().zip(s) {
                    *a += v;
                }
                climb_all += ca;
                climb_observed += co;
                unobserved += u;
                beams += b;
                n += 1;
            }
            last = Some((k, mapper.particles()[0].pose));
        }
    }
    let m = n.max(1) as f64;
    println!("{n} processed scans in the corridor, at the true motion's prediction:");
    println!(
        "  endpoints in cells no beam has reached: {:.1} of {:.1} per scan",
        unobserved as f64 / m,
        beams as f64 / m
    );
    println!(
        "  slope of the log-likelihood towards where the robot came from, per metre: \
         all endpoints {:+.1}, observed cells only {:+.1}, unobserved only {:+.1}",
        slopes[0] / m,
        slopes[1] / m,
        slopes[2] / m
    );
    println!(
        "  hill climb from there, along the corridor: all endpoints {:+.3} m, observed \
         cells only {:+.3} m",
        climb_all / m,
        climb_observed / m
    );
    Ok(())
}
