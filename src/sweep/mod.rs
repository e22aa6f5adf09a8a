//! The particle-count benchmark: run the mapper on one log for several particle counts and
//! seeds, measure time and memory, score each run against the log's reference, and export
//! the results (CSV, JSON, a Markdown table, a PNG plot) with a one-line recommendation.
//!
//! # Use
//!
//! ```no_run
//! # fn scans() -> Vec<gridslam::log::Scan> { Vec::new() }
//! use gridslam::filter::MapperConfig;
//! use gridslam::sweep::{
//!     run_sweep, write_exports, Reference, RunRecord, Shard, Summary, SweepInfo, SweepPlan,
//! };
//! let scans = scans(); // loaded from the log
//! let plan = SweepPlan::new(
//!     "intel.clf",
//!     vec![1, 5, 10, 30],
//!     SweepPlan::consecutive_seeds(0, 5),
//!     MapperConfig::default(),
//!     Reference::None, // or Reference::Relations(..) / Reference::GroundTruth { .. }
//! );
//! let shard: Shard = "1/1".parse()?;
//! let runs = shard.select(&plan.runs());
//! let mut observer = |done: usize, total: usize, r: &RunRecord| {
//!     eprintln!("{done}/{total}: {} particles, seed {}: {:.1} s", r.particles, r.seed, r.wall_s);
//! };
//! let records = run_sweep(&scans, &plan, &runs, &mut observer)?;
//! let summary = Summary::new(SweepInfo::of(&plan, Some(shard)), &records);
//! // sweep.csv, sweep.json, sweep.md, sweep.png (or each exporter of all_exporters())
//! write_exports(std::path::Path::new("sweep"), &records, &summary)?;
//! println!("{}", summary.line());
//! # Ok::<(), gridslam::sweep::SweepError>(())
//! ```
//!
//! # What is measured
//!
//! See [`RunRecord`]: wall and CPU time of the mapping (scoring is not timed), scans per
//! second, the process's peak resident memory during the run (Linux: the high-water mark is
//! reset before each run), the run's own data peak (all particles' maps and likelihood
//! fields at their largest, shared tiles counted once, plus a bound on the trajectories),
//! relations errors or ATE/RPE and map F1 / wall distance, divergence
//! ([`DivergenceThresholds`]), resampling steps and processed scans.
//!
//! # Scheduling
//!
//! Runs go one at a time, each parallel over its particles (see [`run`] for why).
//!
//! # Distributing a sweep
//!
//! The runs of a plan have a fixed order ([`SweepPlan::runs`]: particle counts outer, seeds
//! inner); shard `K/N` ([`Shard`]) takes the runs whose index `i` has `i % N == K - 1`. Each
//! shard is an ordinary sweep that writes its own JSON export; merging the JSON files
//! ([`read_shard_json`], [`merge_shard_files`]) checks that they come from the same sweep,
//! that no run is missing or conflicting, and gives exactly the runs of the unsharded
//! sweep, so every export made from them is byte-for-byte the one the unsharded sweep
//! makes. With the CLI, with any job runner:
//!
//! ```text
//! # GNU parallel, 4 shards on one or more machines (--sshlogin ...)
//! parallel gridslam sweep intel.clf --particles 1,5,10,30 --seeds 5 \
//!     --shard {}/4 --out shard{} ::: 1 2 3 4
//! # Slurm array: #SBATCH --array=1-4, then in the job script
//! gridslam sweep intel.clf ... --shard ${SLURM_ARRAY_TASK_ID}/4 --out shard${SLURM_ARRAY_TASK_ID}
//! # Kubernetes indexed Job (completionMode: Indexed, completions: 4)
//! gridslam sweep intel.clf ... --shard $((JOB_COMPLETION_INDEX + 1))/4 --out /results/shard$((JOB_COMPLETION_INDEX + 1))
//! # then, with all shard outputs in one place
//! gridslam sweep merge shard*/sweep.json --out merged
//! ```
//!
//! Every shard must use the same log, particle counts, seeds and mapper settings; shards
//! should run on machines of one kind if their times are to be compared. As many shards as
//! seeds balances the work best: each shard then runs every particle count once.

mod export;
#[cfg(test)]
mod fixtures;
mod measure;
mod merge;
mod plan;
mod plot;
pub mod run;
mod summary;
#[cfg(test)]
mod tests;

pub use export::{
    all_exporters, write_exports, CsvExporter, Exporter, JsonExporter, MarkdownExporter, CSV_HEADER,
};
pub use merge::{merge_shard_files, merge_shards, read_shard_json, ShardFile};
pub use plan::{DivergenceThresholds, Reference, RunSpec, Shard, SweepPlan};
pub use plot::PlotPng;
pub use run::{run_one, run_sweep, RunRecord, SweepObserver};
pub use summary::{
    ErrorMetric, ParticleSummary, Recommendation, Spread, Summary, SweepInfo, WITHIN_BEST,
};

use crate::eval::EvalError;
use crate::export::ExportError;
use crate::slam::SlamError;

/// Errors of a sweep, its exports and the merging of shards.
#[derive(Debug, thiserror::Error)]
pub enum SweepError {
    /// The plan cannot be run.
    #[error("sweep plan: {what}: {message}")]
    InvalidPlan {
        /// Which part of the plan.
        what: String,
        /// What is wrong and what is accepted.
        message: String,
    },
    /// A shard given as text is not `K/N` with `1 <= K <= N`.
    #[error("shard '{text}': {message}")]
    BadShard {
        /// The text given.
        text: String,
        /// What is wrong.
        message: String,
    },
    /// A mapping run failed.
    #[error("run with {particles} particles, seed {seed}: {source}")]
    Slam {
        /// Particles of the run.
        particles: usize,
        /// Seed of the run.
        seed: u64,
        /// What the mapper said.
        source: SlamError,
    },
    /// Scoring a run against the reference failed.
    #[error("scoring the run with {particles} particles, seed {seed}: {source}")]
    Evaluation {
        /// Particles of the run.
        particles: usize,
        /// Seed of the run.
        seed: u64,
        /// What the evaluation said.
        source: EvalError,
    },
    /// An export could not be produced.
    #[error("{format} export: {message}")]
    Export {
        /// Which format.
        format: &'static str,
        /// What went wrong.
        message: String,
    },
    /// A shard's JSON export could not be read.
    #[error(
        "reading sweep shard '{name}': {message} (expected the .json export of \
         `gridslam sweep`)"
    )]
    ReadShard {
        /// File name.
        name: String,
        /// What the JSON reader said.
        message: String,
    },
    /// Two shards hold different results for the same run.
    #[error(
        "run {index} is in two shard outputs with different results ({} particles, seed {} \
         vs {} particles, seed {}): merge each shard's output once, from the same sweep",
        first.0, first.1, second.0, second.1
    )]
    ConflictingRuns {
        /// Plan index of the run.
        index: usize,
        /// `(particles, seed)` of the first.
        first: (usize, u64),
        /// `(particles, seed)` of the second.
        second: (usize, u64),
    },
    /// An export file could not be written.
    #[error(transparent)]
    Write(#[from] ExportError),
    /// Shard outputs do not fit together.
    #[error("merging sweep shards: {0}")]
    Merge(String),
}
