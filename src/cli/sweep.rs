//! `gridslam sweep`: the particle-count benchmark, and `gridslam sweep merge` for shards.

use super::config::FilterFlags;
use super::input::InputFlags;
use super::progress::progress_bar;
use anyhow::{Context, Result};
use clap::{Args, Subcommand};
use gridslam::eval::read_relations;
use gridslam::export::{load_map, read_tum};
use gridslam::sweep::{
    merge_shard_files, read_shard_json, run_sweep, write_exports, Reference, RunRecord, RunSpec,
    Shard, Summary, SweepInfo, SweepObserver, SweepPlan,
};
use indicatif::ProgressBar;
use std::io::BufReader;
use std::path::{Path, PathBuf};

/// Benchmark particle count against map quality and time on one log.
#[derive(Debug, Args)]
#[command(args_conflicts_with_subcommands = true)]
pub struct SweepCommand {
    #[command(subcommand)]
    pub merge: Option<SweepSubcommand>,
    #[command(flatten)]
    pub run: SweepArgs,
}

/// Subcommands of `sweep`.
#[derive(Debug, Subcommand)]
pub enum SweepSubcommand {
    /// Combine the sweep.json files of shards into the exports of the whole sweep.
    Merge {
        /// sweep.json files written by `gridslam sweep --shard K/N`.
        #[arg(required = true)]
        shards: Vec<PathBuf>,
        /// Output directory (sweep.csv, sweep.json, sweep.md, sweep.png).
        #[arg(short, long, value_name = "DIR")]
        output: PathBuf,
        /// Overwrite gridslam's files in an existing output directory.
        #[arg(long)]
        force: bool,
        /// Merge even if some runs of the sweep are missing.
        #[arg(long)]
        allow_incomplete: bool,
    },
}

/// A sweep over particle counts and seeds.
#[derive(Debug, Args)]
pub struct SweepArgs {
    /// CARMEN log.
    pub log: Option<PathBuf>,
    /// Particle counts, comma separated.
    #[arg(long, value_delimiter = ',', default_value = "1,2,5,10,20,30,50,100")]
    pub particles: Vec<usize>,
    /// Number of seeds per particle count (seeds first-seed, first-seed+1, ...).
    #[arg(long, default_value_t = 5)]
    pub seeds: usize,
    /// First seed.
    #[arg(long, default_value_t = 0)]
    pub first_seed: u64,
    /// Relations file of the log (real logs): scores each run with the relations metric.
    #[arg(long, value_name = "FILE", conflicts_with = "ground_truth")]
    pub relations: Option<PathBuf>,
    /// Ground-truth trajectory (TUM, simulated logs): ATE and RPE.
    #[arg(long, value_name = "TUM")]
    pub ground_truth: Option<PathBuf>,
    /// True map (map_server YAML) for map F1 and wall distance; needs --ground-truth.
    #[arg(long, value_name = "YAML", requires = "ground_truth")]
    pub true_map: Option<PathBuf>,
    /// Run only shard K of N (every N-th run, starting at run K-1); merge with `sweep merge`.
    #[arg(long, value_name = "K/N")]
    pub shard: Option<Shard>,
    /// Output directory (sweep.csv, sweep.json, sweep.md, sweep.png).
    #[arg(short, long, value_name = "DIR")]
    pub output: Option<PathBuf>,
    /// Overwrite gridslam's files in an existing output directory.
    #[arg(long)]
    pub force: bool,
    /// Cell size of the exported maps, metres (default: the matching resolution).
    #[arg(long, value_name = "M")]
    pub map_resolution: Option<f64>,
    /// No progress bar.
    #[arg(long, short = 'q')]
    pub quiet: bool,
    #[command(flatten)]
    pub input: InputFlags,
    #[command(flatten)]
    pub filter: FilterFlags,
}

/// Progress over the whole sweep, weighted by particles × scans.
struct Progress {
    bar: ProgressBar,
    scans: u64,
    done_work: u64,
    quiet: bool,
}

impl SweepObserver for Progress {
    fn run_started(&mut self, run: &RunSpec, done_runs: usize, total_runs: usize) {
        self.bar.set_message(format!(
            "run {}/{total_runs}: {} particles, seed {}",
            done_runs + 1,
            run.particles,
            run.seed
        ));
    }

    fn scans_done(&mut self, run: &RunSpec, scans_done: usize, _scans_total: usize) {
        self.bar
            .set_position(self.done_work + run.particles as u64 * scans_done as u64);
    }

    fn run_finished(&mut self, done_runs: usize, total_runs: usize, r: &RunRecord) {
        self.done_work += r.particles as u64 * self.scans;
        self.bar.set_position(self.done_work);
        if self.quiet {
            return;
        }
        let err = r
            .relations_translation_mean_m
            .map(|e| format!("{e:.4} m relations"))
            .or(r.ate_rmse_m.map(|e| format!("{e:.4} m ATE")))
            .unwrap_or_default();
        self.bar.println(format!(
            "[{done_runs}/{total_runs}] {} particles, seed {}: {:.2} s {err}",
            r.particles, r.seed, r.wall_s
        ));
    }
}

fn write(output: &Path, force: bool, records: &[RunRecord], summary: &Summary) -> Result<()> {
    let dir = gridslam::output::OutputDir::prepare(output, force)?;
    let written = write_exports(&dir.file("sweep"), records, summary)?;
    for p in written {
        eprintln!("wrote {}", p.display());
    }
    super::say(summary.line())?;
    Ok(())
}

pub fn run(cmd: &SweepCommand) -> Result<()> {
    if let Some(SweepSubcommand::Merge {
        shards,
        output,
        force,
        allow_incomplete,
    }) = &cmd.merge
    {
        let mut files = Vec::new();
        for path in shards {
            let f = std::fs::File::open(path)
                .with_context(|| format!("opening shard '{}'", path.display()))?;
            files.push(read_shard_json(
                BufReader::new(f),
                &path.display().to_string(),
            )?);
        }
        let (info, records) = merge_shard_files(files, !allow_incomplete)?;
        let summary = Summary::new(info, &records);
        return write(output, *force, &records, &summary);
    }
    let args = &cmd.run;
    let log_path = args.log.as_ref().context(
        "give the log to sweep: gridslam sweep LOG --particles ... (or gridslam sweep merge ...)",
    )?;
    let output = args
        .output
        .as_ref()
        .context("give an output directory with -o DIR")?;
    let base = args.filter.build(None)?;
    let reference = if let Some(rel) = &args.relations {
        let f = std::fs::File::open(rel)
            .with_context(|| format!("opening relations '{}'", rel.display()))?;
        Reference::Relations(read_relations(
            BufReader::new(f),
            &rel.display().to_string(),
        )?)
    } else if let Some(gt) = &args.ground_truth {
        let truth = read_tum(gt)?
            .into_iter()
            .map(|p| (p.timestamp_s, p.pose))
            .collect();
        let true_map = args.true_map.as_deref().map(load_map).transpose()?;
        Reference::GroundTruth { truth, true_map }
    } else {
        Reference::None
    };
    let log_name = log_path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| log_path.display().to_string());
    let mut plan = SweepPlan::new(
        log_name,
        args.particles.clone(),
        SweepPlan::consecutive_seeds(args.first_seed, args.seeds),
        base,
        reference,
    );
    if let Some(r) = args.map_resolution {
        plan.map_resolution_m = r;
    }
    plan.validate()?;
    // Fail on the output directory before the hours of work, not after.
    gridslam::output::OutputDir::prepare(output, args.force)?;
    let log = args.input.load(log_path)?;
    let shard = args.shard.unwrap_or(Shard::ALL);
    let runs = shard.select(&plan.runs());
    let scans = log.scans.len() as u64;
    let work: u64 = runs.iter().map(|r| r.particles as u64 * scans).sum();
    let mut progress = Progress {
        bar: progress_bar(work, "particle-scans", args.quiet),
        scans,
        done_work: 0,
        quiet: args.quiet,
    };
    let records = run_sweep(&log.scans, &plan, &runs, &mut progress)?;
    progress.bar.finish_and_clear();
    let summary = Summary::new(SweepInfo::of(&plan, Some(shard)), &records);
    write(output, true, &records, &summary)
}
