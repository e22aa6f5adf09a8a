//! `gridslam eval`: relations metric, trajectory errors, map quality.

use anyhow::{Context, Result};
use clap::{Args, Subcommand};
use gridslam::eval::{
    ate, evaluate_map, evaluate_relations, read_relations, rpe, MapQualityOptions,
    DEFAULT_TIME_TOLERANCE_S,
};
use gridslam::export::{load_map, read_tum};
use gridslam::Pose2;
use std::io::BufReader;
use std::path::{Path, PathBuf};

/// Evaluate a result.
#[derive(Debug, Subcommand)]
pub enum EvalCommand {
    /// Kümmerle et al.'s relations metric of a trajectory (relations matched by timestamp).
    Relations {
        /// TUM trajectory.
        trajectory: PathBuf,
        /// Relations file (`t1 t2 x y z roll pitch yaw` per line).
        relations: PathBuf,
        #[command(flatten)]
        common: EvalFlags,
    },
    /// ATE (after rigid alignment) and RPE of a trajectory against ground truth.
    Trajectory {
        /// TUM trajectory.
        trajectory: PathBuf,
        /// Ground truth (TUM).
        ground_truth: PathBuf,
        /// Travelled distance between the poses of an RPE pair, metres.
        #[arg(long, default_value_t = 1.0, value_name = "M")]
        delta: f64,
        #[command(flatten)]
        common: EvalFlags,
    },
    /// Map quality against a true map (both map_server YAML, same frame unless --align).
    Map {
        /// The map to evaluate (YAML).
        map: PathBuf,
        /// The true map (YAML).
        truth: PathBuf,
        /// Distance within which a wall counts as matched, metres (default one cell of the
        /// coarser map).
        #[arg(long, value_name = "M")]
        tolerance: Option<f64>,
        /// Score the map after the rigid transform that aligns its trajectory to the true
        /// one (the trajectory error's alignment), instead of in the frames as they are.
        #[arg(long, num_args = 2, value_names = ["TRAJECTORY", "GROUND_TRUTH"])]
        align: Option<Vec<PathBuf>>,
        #[command(flatten)]
        common: EvalFlags,
    },
}

/// Output choices.
#[derive(Debug, Args)]
pub struct EvalFlags {
    /// Print JSON instead of text.
    #[arg(long)]
    pub json: bool,
}

fn load_trajectory(path: &Path) -> Result<Vec<(f64, Pose2)>> {
    Ok(read_tum(path)?
        .into_iter()
        .map(|p| (p.timestamp_s, p.pose))
        .collect())
}

fn print<T: serde::Serialize + std::fmt::Display>(report: &T, json: bool) -> Result<()> {
    if json {
        super::say(serde_json::to_string_pretty(report)?)?;
    } else {
        super::say(report)?;
    }
    Ok(())
}

pub fn run(cmd: &EvalCommand) -> Result<()> {
    match cmd {
        EvalCommand::Relations {
            trajectory,
            relations,
            common,
        } => {
            let traj = load_trajectory(trajectory)?;
            let file = std::fs::File::open(relations)
                .with_context(|| format!("opening relations '{}'", relations.display()))?;
            let rel = read_relations(BufReader::new(file), &relations.display().to_string())?;
            let report = evaluate_relations(&traj, &rel, DEFAULT_TIME_TOLERANCE_S);
            print(&report, common.json)
        }
        EvalCommand::Trajectory {
            trajectory,
            ground_truth,
            delta,
            common,
        } => {
            let est = load_trajectory(trajectory)?;
            let gt = load_trajectory(ground_truth)?;
            let a = ate(&est, &gt, DEFAULT_TIME_TOLERANCE_S)?;
            let r = rpe(&est, &gt, *delta, DEFAULT_TIME_TOLERANCE_S)?;
            if common.json {
                super::say(serde_json::to_string_pretty(
                    &serde_json::json!({ "ate": a, "rpe": r }),
                )?)?;
            } else {
                super::say(format!("{a}\n{r}"))?;
            }
            Ok(())
        }
        EvalCommand::Map {
            map,
            truth,
            tolerance,
            align,
            common,
        } => {
            let est = load_map(map)?;
            let gt = load_map(truth)?;
            let alignment = match align.as_deref() {
                Some([trajectory, ground_truth]) => {
                    let e = load_trajectory(trajectory)?;
                    let g = load_trajectory(ground_truth)?;
                    Some(ate(&e, &g, DEFAULT_TIME_TOLERANCE_S)?.alignment)
                }
                // clap takes exactly two values.
                _ => None,
            };
            let report = evaluate_map(
                &est,
                &gt,
                MapQualityOptions {
                    tolerance_m: *tolerance,
                    alignment,
                },
            )?;
            print(&report, common.json)
        }
    }
}
