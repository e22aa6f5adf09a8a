//! `gridslam simulate`: a CARMEN log with ground truth from a world and a route.

use anyhow::{Context, Result};
use clap::Args;
use flate2::{write::GzEncoder, Compression};
use gridslam::export::{load_map, write_atomically, StampedPose};
use gridslam::log::{CarmenWriter, Param};
use gridslam::output::OutputDir;
use gridslam::sim::{parse_waypoints, simulate, FaultRate, SimConfig};
use std::path::PathBuf;

/// Simulate a robot with a laser and odometry driving a route through a world.
/// Writes log.clf.gz (FLASER + ODOM), truth.tum (the true pose of every scan), sim.toml,
/// and faults.json when odometry faults were injected.
#[derive(Debug, Args)]
pub struct SimulateArgs {
    /// World map (map_server YAML + PGM/PNG); occupied cells are walls.
    pub world: PathBuf,
    /// Waypoints file: one `x y` (metres) per line, `#` comments.
    #[arg(long, value_name = "FILE")]
    pub route: PathBuf,
    /// Output directory.
    #[arg(short, long, value_name = "DIR")]
    pub output: PathBuf,
    /// Seed of the noise (default 1).
    #[arg(long)]
    pub seed: Option<u64>,
    /// TOML file with simulator settings (speed, scan rate, noise; see sim.toml of a run).
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Overwrite gridslam's files in an existing output directory.
    #[arg(long)]
    pub force: bool,
    /// An odometry fault, `KIND=RATE:MIN:MAX` (events per 100 m, size range in metres or,
    /// for kick, degrees); KIND is reverse, jump, kick, slip or stall. Repeatable;
    /// overrides the config's `[faults]` entry of that kind.
    #[arg(long, value_name = "KIND=RATE:MIN:MAX")]
    pub fault: Vec<String>,
}

/// Parses one `--fault` value into `cfg`.
fn set_fault(cfg: &mut SimConfig, spec: &str) -> Result<()> {
    let bad = || {
        anyhow::anyhow!(
            "--fault '{spec}': expected KIND=RATE:MIN:MAX, e.g. reverse=2:0.3:0.5 \
             (KIND: reverse, jump, kick, slip, stall)"
        )
    };
    let (kind, rest) = spec.split_once('=').ok_or_else(bad)?;
    let v: Vec<f64> = rest
        .split(':')
        .map(|x| x.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .map_err(|_| bad())?;
    let [per_100m, lo, hi] = v[..] else {
        return Err(bad());
    };
    let rate = FaultRate {
        per_100m,
        size: [lo, hi],
    };
    let f = &mut cfg.faults;
    match kind.trim() {
        "reverse" => f.reverse = rate,
        "jump" => f.jump = rate,
        "kick" => f.kick = rate,
        "slip" => f.slip = rate,
        "stall" => f.stall = rate,
        _ => return Err(bad()),
    }
    Ok(())
}

pub fn run(args: &SimulateArgs) -> Result<()> {
    let mut cfg = match &args.config {
        None => SimConfig::default(),
        Some(p) => {
            let text =
                std::fs::read_to_string(p).with_context(|| format!("reading '{}'", p.display()))?;
            toml::from_str(&text)
                .with_context(|| format!("'{}' is not a valid simulator config", p.display()))?
        }
    };
    if let Some(seed) = args.seed {
        cfg.seed = seed;
    }
    for spec in &args.fault {
        set_fault(&mut cfg, spec)?;
    }
    let out = OutputDir::prepare(&args.output, args.force)?;
    let world = load_map(&args.world)?;
    let text = std::fs::read_to_string(&args.route)
        .with_context(|| format!("reading route '{}'", args.route.display()))?;
    let route = parse_waypoints(&text, &args.route.display().to_string())?;
    let sim = simulate(&world, &route, &cfg).context("simulating")?;
    let log_path = out.file("log.clf.gz");
    write_atomically(&log_path, |w| {
        let mut carmen = CarmenWriter::new(GzEncoder::new(w, Compression::best()));
        carmen.write_header()?;
        carmen.write_comment(&format!(
            "simulated by gridslam {} (seed {}) in world '{}' along route '{}'",
            env!("CARGO_PKG_VERSION"),
            cfg.seed,
            args.world.display(),
            args.route.display()
        ))?;
        carmen.write_param(&Param {
            name: "robot_frontlaser_offset".into(),
            value: "0.0".into(),
        })?;
        for scan in &sim.scans {
            carmen.write_odom(
                scan.odometry,
                0.0,
                0.0,
                0.0,
                scan.timestamp_s,
                &scan.host,
                scan.logger_timestamp_s,
            )?;
            carmen.write_scan(scan)?;
        }
        carmen.flush()?;
        carmen.into_inner().finish()?;
        Ok(())
    })?;
    let truth: Vec<StampedPose> = sim
        .truth
        .iter()
        .map(|&(timestamp_s, pose)| StampedPose { timestamp_s, pose })
        .collect();
    gridslam::export::write_tum(&out.file("truth.tum"), &truth)?;
    out.write_toml("sim.toml", &cfg)?;
    if !sim.faults.is_empty() {
        out.write_json("faults.json", &sim.faults)?;
        eprintln!(
            "injected {} odometry faults (faults.json): {}",
            sim.faults.len(),
            ["reverse", "jump", "kick", "slip", "stall"]
                .iter()
                .map(|k| format!("{} {k}", sim.faults.iter().filter(|e| e.kind == *k).count()))
                .collect::<Vec<_>>()
                .join(", ")
        );
    }
    let drift = sim.odometry_drift();
    eprintln!(
        "simulated {} scans over {:.0} m in {:.0} s; raw odometry drifts {:.2} m by the end (ATE {:.2} m) -> {}",
        sim.scans.len(),
        drift.path_length_m,
        drift.duration_s,
        drift.end_point_error_m,
        drift.ate_rmse_m,
        out.path().display()
    );
    Ok(())
}
