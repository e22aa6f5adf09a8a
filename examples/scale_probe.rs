//! Why maps come out too long under range noise: the map is built from the *true* poses of
//! the processed scans (the filter's update rule, defaults), and each new processed scan is
//! hill-climbed against it from its true pose before it is inserted. The mean offset of
//! those climbs along the robot's heading is the bias one step of the filter adds on its
//! own; the slope of the score ahead at the true pose, split by the beams' bearing, says
//! which beams pull. The README's "Why maps came out long under range noise" quotes it.
//!
//! Run: `cargo run --release --example scale_probe -- SIM_DIR [OPTIONS]` on a
//! `gridslam simulate` output (`log.clf.gz`, `truth.tum`). Options:
//! - `--field-sigma M`, `--fine-power P`, `--hit P`, `--miss P`: the likelihood field's
//!   width, the power of the field the climb's finest steps use, the sensor model's hit and
//!   miss probabilities (defaults: the mapper's);
//! - `--surfaces`: match against a field made only of the occupied cells that have a free
//!   4-neighbour (the map's surfaces as seen from free space), rebuilt from scratch around
//!   the robot for every scan (slow, an experiment; the mapper has no such field);
//! - `--start-turn DEG`, `--start-ahead M`: start each climb this far off the true pose
//!   (how much of a prediction's error the climb leaves);
//! - `--beam-skip N`, `--beam-offset K`: climb with every (N+1)-th endpoint only, from the
//!   K-th (the map is still built from every beam, as `gridslam map --beam-skip` does);
//! - `--dump FILE`: one line per endpoint: scan, world x, y, bearing (deg), heading (deg),
//!   slope of its score ahead (per metre), its score.

use gridslam::export::read_tum;
use gridslam::filter::MapperConfig;
use gridslam::grid::{CellIndex, GridGeometry, InsertScratch, TiledGrid, TILE_CELLS, TILE_SIZE};
use gridslam::log::{read_all, ReaderOptions};
use gridslam::matching::{hill_climb, scan_score, LikelihoodField, PreparedScan};
use gridslam::{Point2, Pose2};
use std::io::Write;

/// Bearing classes of the beams, degrees from the heading (upper bounds).
const CLASSES: [f64; 7] = [20.0, 45.0, 70.0, 110.0, 135.0, 160.0, 181.0];
/// Step of the score's slope, metres.
const H: f64 = 0.01;

struct Options {
    dir: std::path::PathBuf,
    cfg: MapperConfig,
    surfaces: bool,
    start_offset: Pose2,
    beam_offset: usize,
    dump: Option<std::io::BufWriter<std::fs::File>>,
}

fn options() -> Result<Options, Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let usage = "usage: scale_probe SIM_DIR [--field-sigma M] [--fine-power P] [--hit P] \
                 [--miss P] [--surfaces] [--start-turn DEG] [--start-ahead M] [--beam-skip N] \
                 [--beam-offset K] [--dump FILE]";
    let dir = std::path::PathBuf::from(args.next().ok_or(usage)?);
    let mut cfg = MapperConfig::default();
    let (mut surfaces, mut dump, mut beam_offset) = (false, None, 0);
    let mut start_offset = Pose2::IDENTITY;
    while let Some(a) = args.next() {
        let mut value = || args.next().ok_or(usage);
        match a.as_str() {
            "--field-sigma" => cfg.field.sigma_m = value()?.parse()?,
            "--fine-power" => cfg.matcher.fine_power = value()?.parse()?,
            "--hit" => cfg.sensor.hit_probability = value()?.parse()?,
            "--miss" => cfg.sensor.miss_probability = value()?.parse()?,
            "--surfaces" => surfaces = true,
            "--beam-skip" => cfg.matcher.beam_skip = value()?.parse()?,
            "--beam-offset" => beam_offset = value()?.parse()?,
            "--start-turn" => start_offset.theta = value()?.parse::<f64>()?.to_radians(),
            "--start-ahead" => start_offset.x = value()?.parse()?,
            "--dump" => dump = Some(std::io::BufWriter::new(std::fs::File::create(value()?)?)),
            _ => return Err(usage.into()),
        }
    }
    cfg.validate()?;
    Ok(Options {
        dir,
        cfg,
        surfaces,
        start_offset,
        beam_offset,
        dump,
    })
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let Options {
        dir,
        cfg,
        surfaces,
        start_offset,
        beam_offset,
        mut dump,
    } = options()?;
    let (scans, _, _) = read_all(&dir.join("log.clf.gz"), &ReaderOptions::default())?;
    let truth: Vec<Pose2> = read_tum(&dir.join("truth.tum"))?
        .into_iter()
        .map(|p| p.pose)
        .collect();
    let geometry = GridGeometry::new(cfg.resolution_m).ok_or("resolution")?;
    let mut grid = TiledGrid::new(geometry, &cfg.sensor, cfg.limits);
    let mut field = LikelihoodField::new(geometry, &cfg.field);
    let mut scratch = InsertScratch::default();
    let mut beams = Vec::new();
    let mut last: Option<Pose2> = None;
    let (mut n, mut ahead, mut left, mut turn, mut turn_sq) = (0usize, 0.0, 0.0, 0.0, 0.0);
    let mut slopes = [0.0f64; CLASSES.len()];
    let mut counts = [0usize; CLASSES.len()];
    for (k, (scan, &pose)) in scans.iter().zip(&truth).enumerate() {
        if let Some(l) = last {
            let d = l.between(pose);
            if d.translation_norm() < cfg.linear_update_m && d.theta.abs() < cfg.angular_update_rad
            {
                continue;
            }
        }
        let mut prepared = PreparedScan::new(scan, cfg.max_usable_range_m, 0);
        prepared.hits = (prepared.hits.iter().skip(beam_offset))
            .step_by(cfg.matcher.beam_skip + 1)
            .copied()
            .collect();
        if last.is_some() {
            let local;
            let f = if surfaces {
                local = surface_field(&grid, &cfg, pose);
                &local
            } else {
                &field
            };
            let start = pose.compose(start_offset);
            let d = pose.between(hill_climb(f, start, &prepared.hits, &cfg.matcher).pose);
            ahead += d.x;
            left += d.y;
            turn += d.theta;
            turn_sq += d.theta * d.theta;
            let slope = |hits: &[[f32; 2]]| {
                let at = |o: f64| scan_score(f, pose.compose(Pose2::new(o, 0.0, 0.0)), hits);
                (at(H) - at(-H)) / (2.0 * H)
            };
            for &p in &prepared.hits {
                let bearing = (p[1] as f64).atan2(p[0] as f64).to_degrees();
                let c = CLASSES
                    .iter()
                    .position(|&hi| bearing.abs() < hi)
                    .unwrap_or(0);
                let s = slope(&[p]);
                slopes[c] += s;
                counts[c] += 1;
                if let Some(out) = dump.as_mut() {
                    let w = pose.transform_point(Point2::new(p[0] as f64, p[1] as f64));
                    writeln!(
                        out,
                        "{k} {:.4} {:.4} {bearing:.2} {:.3} {:.4} {:.4}",
                        w.x,
                        w.y,
                        pose.theta.to_degrees(),
                        s,
                        scan_score(f, pose, &[p])
                    )?;
                }
            }
            n += 1;
        }
        let origin = prepared.world_beams(pose, &mut beams);
        grid.insert_scan(origin, &beams, &mut scratch)?;
        field.update(&grid, &scratch.flipped);
        last = Some(pose);
    }
    let m = n.max(1) as f64;
    println!("{n} processed scans climbed from their true pose on the map of the true poses:");
    println!(
        "  mean offset of the climb: ahead {:+.4} m, left {:+.4} m, turn {:+.4} deg",
        ahead / m,
        left / m,
        (turn / m).to_degrees()
    );
    println!("  rms turn {:.4} deg", (turn_sq / m).sqrt().to_degrees());
    for (c, (s, k)) in slopes.iter().zip(counts).enumerate() {
        let lo = if c == 0 { 0.0 } else { CLASSES[c - 1] };
        println!(
            "  beams at {lo:>3.0}-{:>3.0} deg: {:6.1} per scan, slope of the score ahead {:+8.2} per m",
            CLASSES[c].min(180.0),
            k as f64 / m,
            s / m
        );
    }
    Ok(())
}

/// The field of the surface cells only (occupied, with a known free 4-neighbour) within
/// 35 m of `pose`, from scratch.
fn surface_field(grid: &TiledGrid, cfg: &MapperConfig, pose: Pose2) -> LikelihoodField {
    let geo = *grid.geometry();
    let reach = (35.0 / geo.resolution_m()) as i32;
    let c = geo.cell_of(pose.translation());
    let mut surfaces = TiledGrid::new(geo, &cfg.sensor, cfg.limits);
    let free = |q: CellIndex| grid.is_known(q) && !grid.is_occupied(q);
    for (ti, tile) in grid.tiles() {
        let base = ti.cell(0, 0);
        if tile.occupied_count() == 0
            || (base.x - c.x).abs() > reach
            || (base.y - c.y).abs() > reach
        {
            continue;
        }
        for o in 0..TILE_CELLS {
            let q = ti.cell(o % TILE_SIZE, o / TILE_SIZE);
            let at = |dx: i32, dy: i32| CellIndex::new(q.x + dx, q.y + dy);
            if grid.is_occupied(q)
                && (free(at(1, 0)) || free(at(-1, 0)) || free(at(0, 1)) || free(at(0, -1)))
            {
                // One hit makes a cell occupied; a cell inside the map limits cannot fail.
                let _ = surfaces.update_cell(q, true);
            }
        }
    }
    LikelihoodField::from_grid(&surfaces, &cfg.field)
}
