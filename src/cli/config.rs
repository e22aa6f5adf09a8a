//! Building the mapper's configuration: defaults, then the `--config` TOML file, then the
//! flags; errors name the flag and the config key.

use anyhow::{Context, Result};
use clap::Args;
use gridslam::backend::{BackendConfig, RobustLoss};
use gridslam::filter::{
    GaussianSampling, LeaveOutRevealed, MapperConfig, ProposalKind, WideSearchMode,
};
use std::path::PathBuf;

/// The filter's parameters as flags. Each overrides the config file's value.
#[derive(Debug, Args, Default)]
pub struct FilterFlags {
    /// TOML file with any subset of the configuration (see the config.toml a run writes).
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Cell size of the particles' maps in metres [GMapping: delta] (default 0.05).
    #[arg(long, value_name = "M")]
    pub resolution: Option<f64>,
    /// Process a scan after this much travel, metres [GMapping: linearUpdate] (default 1.0).
    #[arg(long, value_name = "M")]
    pub linear_update: Option<f64>,
    /// ... or this much rotation, radians [GMapping: angularUpdate] (default 0.5).
    #[arg(long, value_name = "RAD")]
    pub angular_update: Option<f64>,
    /// Keep every hill climb from the motion sample, even one that a climb from the
    /// particle's noise-free prediction outweighs N to 1 (default: take the latter).
    #[arg(long)]
    pub no_climb_restart: bool,
    /// While the laser is carried back from where it looks, leave the endpoints on the
    /// surfaces the motion revealed beside the robot out of the climb: `rear-laser` (for a
    /// laser that looks backwards on the robot), `always` (also a forward laser on a robot
    /// driving in reverse) or `off` (default rear-laser).
    #[arg(long, value_name = "WHEN", value_parser = ["off", "rear-laser", "always"])]
    pub leave_out_revealed: Option<String>,
    /// Map in the odometry frame as it is, not turned to put the first scan's walls
    /// along the grid (default: turned, and the outputs turned back).
    #[arg(long)]
    pub no_align: bool,
    /// Resample when Neff < this × particles [GMapping: resampleThreshold] (default 0.5).
    #[arg(long, value_name = "FRACTION")]
    pub resample_threshold: Option<f64>,
    /// Returns beyond this are cut and only clear, metres [GMapping: maxUrange] (default 80).
    #[arg(long, value_name = "M")]
    pub max_usable_range: Option<f64>,
    /// Insert a return into the maps only where it lies at least this many cells round the
    /// arc from the last one inserted; the matcher still uses every return. An experiment
    /// for lasers with many beams per degree, superseded by --min-beam-spacing (default 0:
    /// every return).
    #[arg(long, value_name = "CELLS")]
    pub insert_beam_spacing: Option<f64>,
    /// Map every n-th beam of each scan only, n the largest that keeps those beams at most
    /// this far apart, degrees: a laser with 1,081 beams over 180° is mapped with 181, one
    /// per degree, the spacing the filter's constants are measured at (default 1; 0: every
    /// beam).
    #[arg(long, value_name = "DEG")]
    pub min_beam_spacing: Option<f64>,
    /// Odometry noise: translation per translation [GMapping: srr] (default 0.1).
    #[arg(long)]
    pub srr: Option<f64>,
    /// Odometry noise: rotation per translation [GMapping: srt] (default 0.2).
    #[arg(long)]
    pub srt: Option<f64>,
    /// Odometry noise: translation per rotation [GMapping: str] (default 0.1).
    #[arg(long = "str")]
    pub str_: Option<f64>,
    /// Odometry noise: rotation per rotation [GMapping: stt] (default 0.2).
    #[arg(long)]
    pub stt: Option<f64>,
    /// Matcher's first translational step, metres [GMapping: lstep] (default 0.05).
    #[arg(long, value_name = "M")]
    pub lstep: Option<f64>,
    /// Matcher's first rotational step, radians [GMapping: astep] (default 0.05).
    #[arg(long, value_name = "RAD")]
    pub astep: Option<f64>,
    /// Step halvings of the matcher [GMapping: iterations] (default 5).
    #[arg(long)]
    pub iterations: Option<u32>,
    /// Matches scoring below this keep the odometry pose [GMapping: minimumScore] (default 0).
    #[arg(long)]
    pub minimum_score: Option<f64>,
    /// A match scoring below this (or below a tenth of a small scan's beams) is blind: the
    /// particle moves by its noise-free odometry step, and the wide search takes no such
    /// match; 0 turns it off (default 10).
    #[arg(long, value_name = "SCORE")]
    pub blind_score: Option<f64>,
    /// Weight smoothing [GMapping: ogain] (default 3).
    #[arg(long)]
    pub ogain: Option<f64>,
    /// Use every (N+1)-th beam for matching [GMapping: lskip] (default 0).
    #[arg(long, value_name = "N")]
    pub beam_skip: Option<usize>,
    /// The climb's larger steps score every N-th beam only (default 1: every beam).
    #[arg(long, value_name = "N")]
    pub coarse_beam_stride: Option<usize>,
    /// Number of the climb's smallest steps that score every beam (default 2).
    #[arg(long, value_name = "N")]
    pub fine_levels: Option<u32>,
    /// Those smallest steps climb on the field raised to this power, 1, 2 or 4: a field
    /// √P times narrower (default 4).
    #[arg(long, value_name = "P")]
    pub fine_power: Option<u32>,
    /// Sigma of the likelihood field, metres [GMapping: sigma] (default 0.1).
    #[arg(long, value_name = "M")]
    pub field_sigma: Option<f64>,
    /// The likelihood field ends this many sigmas from an occupied cell (default 3).
    #[arg(long, value_name = "SIGMAS")]
    pub field_cutoff: Option<f64>,
    /// Log-likelihood of a beam whose endpoint lies where the field is zero, and the floor
    /// of every beam's, in the particles' weights (default -6).
    #[arg(long, value_name = "LL", allow_negative_numbers = true)]
    pub unmatched_beam_log_likelihood: Option<f64>,
    /// Occupancy probability a beam's endpoint gives its cell, in (0.5, 1) (default 0.7).
    #[arg(long, value_name = "P")]
    pub hit_probability: Option<f64>,
    /// Occupancy probability a beam gives the cells it passes, in (0, 0.5) (default 0.4).
    #[arg(long, value_name = "P")]
    pub miss_probability: Option<f64>,
    /// A cell's occupancy probability is clamped at or above this, in (0, 0.5) (default
    /// 0.05).
    #[arg(long, value_name = "P")]
    pub min_probability: Option<f64>,
    /// ... and at or below this, in (0.5, 1) (default 0.97).
    #[arg(long, value_name = "P")]
    pub max_probability: Option<f64>,
    /// An odometry step longer than this between two scans is a glitch, replaced by no
    /// motion and counted, metres (default 5).
    #[arg(long, value_name = "M")]
    pub max_odometry_step: Option<f64>,
    /// Proposal: `gmapping` (the matcher's mode, GMapping's code) or `gaussian` (the
    /// paper's Gaussian around it, weighted by eta) (default gmapping).
    #[arg(long, value_name = "KIND", value_parser = ["gmapping", "gaussian"])]
    pub proposal: Option<String>,
    /// Temperature of the Gaussian proposal's likelihood (default 3).
    #[arg(long, value_name = "T")]
    pub gaussian_temperature: Option<f64>,
    /// Where the Gaussian proposal evaluates likelihood × motion model: `grid` (3×3×3
    /// around the mode, ±lstep) or `axes` (its principal axes out to ±3σ, so that the
    /// odometry holds the pose where the scan is flat) (default axes).
    #[arg(long, value_name = "KIND", value_parser = ["grid", "axes"])]
    pub gaussian_sampling: Option<String>,
    /// Wide-window search when the odometry is wrong: `off`, `auto` (when the local match
    /// is poor against the recent ones) or `always` (default auto).
    #[arg(long, value_name = "MODE", value_parser = ["off", "auto", "always"])]
    pub wide_search: Option<String>,
    /// Wide search: smallest half-width of the window in x and y, metres (default 1.0).
    #[arg(long, value_name = "M")]
    pub wide_window: Option<f64>,
    /// Wide search: the window is at least this times the odometry path since the last
    /// processed scan (default 2).
    #[arg(long, value_name = "FACTOR")]
    pub wide_step_factor: Option<f64>,
    /// Wide search: half-width of the window in heading, radians (default 0.6).
    #[arg(long, value_name = "RAD")]
    pub wide_angle: Option<f64>,
    /// Wide search: only endpoints this close take part, metres (default 20).
    #[arg(long, value_name = "M")]
    pub wide_max_range: Option<f64>,
    /// Wide search runs when the local agreement < this × the recent median (default 0.8).
    #[arg(long, value_name = "RATIO")]
    pub wide_trigger: Option<f64>,
    /// Wide search: number of processed scans the recent median is taken over (default 20).
    #[arg(long, value_name = "SCANS")]
    pub wide_history: Option<usize>,
    /// Wide match taken when its agreement >= this × the recent median (default 0.95) ...
    #[arg(long, value_name = "RATIO")]
    pub wide_accept: Option<f64>,
    /// ... and exceeds the local agreement by this (default 0.2).
    #[arg(long, value_name = "GAIN")]
    pub wide_min_gain: Option<f64>,
    /// Share of the particles that take the wide match (default 0.5).
    #[arg(long, value_name = "FRACTION")]
    pub wide_share: Option<f64>,
    /// The wide match is not taken when a pose at least --wide-ambiguity-radius from it
    /// scores this share of its score or more (default 0.95).
    #[arg(long, value_name = "RATIO")]
    pub wide_ambiguity: Option<f64>,
    /// See --wide-ambiguity, metres (default 0.5).
    #[arg(long, value_name = "M")]
    pub wide_ambiguity_radius: Option<f64>,
    /// Wide search: do not also run it when a climb from the odometry step reversed, not
    /// driven or driven twice fits as well as usual where the local match does not.
    #[arg(long)]
    pub no_wide_probe: bool,
    /// Wide search: a match the probe found is taken when it beats the local one by this
    /// many median absolute deviations of the recent agreements (default 6).
    #[arg(long, value_name = "MADS")]
    pub wide_probe_gain: Option<f64>,
    /// Wide search: processed scans a refused match with no rival is weighed over, its
    /// gains summed, in [1, 10] (default 2; 1 decides at its own scan only).
    #[arg(long, value_name = "SCANS")]
    pub wide_looks: Option<usize>,
    /// Do not refine every scan's pose against the final map (GMapping's behaviour).
    #[arg(long)]
    pub no_refine: bool,
    /// Passes of the refinement, each matching every scan against the map the pass before
    /// rendered, in [0, 10] (default 1).
    #[arg(long, value_name = "N")]
    pub refine_passes: Option<u32>,
    /// Do not check every scan against the final map.
    #[arg(long)]
    pub no_check: bool,
    /// Map check: an endpoint agrees within this distance of a wall, metres (default 0.1).
    #[arg(long, value_name = "M")]
    pub check_tolerance: Option<f64>,
    /// Map check: scans in the running median of each scan's agreement (default 9).
    #[arg(long, value_name = "SCANS")]
    pub check_window: Option<usize>,
    /// Map check: a ray sees through a wall farther than this before its end, m (default 0.3).
    #[arg(long, value_name = "M")]
    pub check_margin: Option<f64>,
    /// Map check: a cell is a wall above this occupancy probability (default 0.95).
    #[arg(long, value_name = "P")]
    pub check_wall_probability: Option<f64>,
    /// Map check: a scan is low below (1 - this) × the run's median agreement (default 0.5).
    #[arg(long, value_name = "SHARE")]
    pub check_drop: Option<f64>,
    /// Map check: a stretch has at least this many low scans (default 5).
    #[arg(long, value_name = "SCANS")]
    pub check_min_scans: Option<usize>,
    /// Map check: low scans at most this many scans apart form one stretch (default 10).
    #[arg(long, value_name = "SCANS")]
    pub check_merge_gap: Option<usize>,
    /// Largest map side, metres (default 2000): a bound against garbage poses.
    #[arg(long, value_name = "M")]
    pub max_extent: Option<f64>,
    /// Largest memory of all particles' maps together, MiB (default 8192).
    #[arg(long, value_name = "MIB")]
    pub max_map_memory: Option<f64>,
    /// A log whose scans take more than this is not held in memory: the refinement, the
    /// render and the check read it again from the file (CARMEN logs and bags; same result),
    /// MiB (default 256; 0: always read again).
    #[arg(long, value_name = "MIB")]
    pub scan_memory: Option<f64>,
    #[command(flatten)]
    pub backend: BackendFlags,
}

/// The back end's parameters as flags (`[backend]` in the config file).
#[derive(Debug, Args, Default)]
pub struct BackendFlags {
    /// Skip the back end (no loop closure, no pose-graph optimisation): the filter alone.
    #[arg(long)]
    pub no_loop_closure: bool,
    /// Path length of one submap, metres (default 15).
    #[arg(long, value_name = "M")]
    pub submap_length: Option<f64>,
    /// Cell size of the submaps searched for closures, metres (default 0.05).
    #[arg(long, value_name = "M")]
    pub closure_resolution: Option<f64>,
    /// Sigma of the submaps' likelihood fields, metres (default 0.05).
    #[arg(long, value_name = "M")]
    pub closure_field_sigma: Option<f64>,
    /// Levels of precomputed grids of the branch and bound (default 7).
    #[arg(long, value_name = "N")]
    pub bnb_depth: Option<usize>,
    /// A submap is tried only this much path after it, metres (default 30).
    #[arg(long, value_name = "M")]
    pub min_loop_path: Option<f64>,
    /// Search closures for every N-th processed scan (default 3).
    #[arg(long, value_name = "N")]
    pub closure_stride: Option<usize>,
    /// Submaps tried per scan, nearest first (default 2).
    #[arg(long, value_name = "N")]
    pub closure_candidates: Option<usize>,
    /// Try submaps within this distance plus the window, metres (default 3).
    #[arg(long, value_name = "M")]
    pub closure_max_distance: Option<f64>,
    /// Closure search half-width in x and y at zero path, metres (default 0.5).
    #[arg(long, value_name = "M")]
    pub closure_window: Option<f64>,
    /// Growth of the half-width per metre driven since the submap (default 0.01).
    #[arg(long, value_name = "M_PER_M")]
    pub closure_window_per_m: Option<f64>,
    /// Largest closure search half-width, metres (default 4).
    #[arg(long, value_name = "M")]
    pub closure_window_max: Option<f64>,
    /// Closure heading half-width at zero path, radians (default 0.1).
    #[arg(long, value_name = "RAD")]
    pub closure_angular_window: Option<f64>,
    /// Growth of the heading half-width per metre (default 0.001).
    #[arg(long, value_name = "RAD_PER_M")]
    pub closure_angular_window_per_m: Option<f64>,
    /// Largest closure heading half-width, radians (default 0.3).
    #[arg(long, value_name = "RAD")]
    pub closure_angular_window_max: Option<f64>,
    /// Accept a closure from this branch-and-bound score on, in [0, 1] (default 0.55).
    #[arg(long, value_name = "SCORE")]
    pub closure_min_score: Option<f64>,
    /// Use every (N+1)-th beam in the closure search (default 1).
    #[arg(long, value_name = "N")]
    pub closure_beam_skip: Option<usize>,
    /// Tie nodes only to their neighbours, not also to their submaps' anchors.
    #[arg(long)]
    pub no_submap_edges: bool,
    /// Std. dev. of consecutive pose-graph edges, metres (default 0.05).
    #[arg(long, value_name = "M")]
    pub sequential_sigma: Option<f64>,
    /// ... in heading, radians (default 0.01).
    #[arg(long, value_name = "RAD")]
    pub sequential_sigma_angle: Option<f64>,
    /// Consecutive edges take their information from the scatter of the particles'
    /// matched steps instead of the fixed sigmas above (README, "The chain's information
    /// from the particles' scatter").
    #[arg(long)]
    pub sequential_from_spread: bool,
    /// Submap edges keep the fixed sigmas, not the information of the consecutive edge
    /// into their node.
    #[arg(long)]
    pub no_submap_edges_from_spread: bool,
    /// Multiplier on the scatter's standard deviations (default 1).
    #[arg(long, value_name = "X")]
    pub spread_scale: Option<f64>,
    /// Added in quadrature to the scatter in x and y, metres (default 0.01).
    #[arg(long, value_name = "M")]
    pub spread_floor: Option<f64>,
    /// ... in heading, radians (default 0.002).
    #[arg(long, value_name = "RAD")]
    pub spread_floor_angle: Option<f64>,
    /// Std. dev. of loop-closure edges, metres (default 0.05).
    #[arg(long, value_name = "M")]
    pub closure_sigma: Option<f64>,
    /// ... in heading, radians (default 0.02).
    #[arg(long, value_name = "RAD")]
    pub closure_sigma_angle: Option<f64>,
    /// Robust loss on closures: huber or cauchy (default cauchy).
    #[arg(long, value_name = "LOSS")]
    pub closure_loss: Option<LossArg>,
    /// Scale of the robust loss, standard deviations (default 1).
    #[arg(long, value_name = "SIGMAS")]
    pub closure_loss_scale: Option<f64>,
    /// Reject closures still this many std. devs. off after optimising (default 3).
    #[arg(long, value_name = "SIGMAS")]
    pub closure_outlier: Option<f64>,
    /// Closures rejected by the first solve that agree on one correction, into one
    /// submap from at least this many scans, are tried together (default 3).
    #[arg(long, value_name = "N")]
    pub closure_group: Option<usize>,
    /// Put a lone closure (a large correction no other scan's closure into its submap
    /// agrees with) into the first solve like any other, as before.
    #[arg(long)]
    pub no_hold_lone_closures: bool,
    /// Where a submap's length of scans has less than this share of its strongest
    /// direction's information in another, take the odometry along it (default 0.15; 0 off).
    #[arg(long, value_name = "RATIO")]
    pub degenerate_ratio: Option<f64>,
    /// Test each step against a map of this many scans before it for a relocalisation
    /// (default 0, off; 10 is the measured setting).
    #[arg(long, value_name = "N")]
    pub relocalisation_nodes: Option<usize>,
    /// A step whose pose loses this share of the scan's fit on that map relocalised: its
    /// edge takes the local match's step (default 0.4).
    #[arg(long, value_name = "SHARE")]
    pub relocalisation_lost_fit: Option<f64>,
    /// Largest Levenberg-Marquardt iterations per solve (default 30).
    #[arg(long, value_name = "N")]
    pub solver_iterations: Option<u32>,
}

/// The robust loss as a flag value.
#[derive(Debug, Clone, Copy, clap::ValueEnum)]
pub enum LossArg {
    /// Huber: linear growth past the scale.
    Huber,
    /// Cauchy: the pull fades as the error grows.
    Cauchy,
}

impl From<LossArg> for RobustLoss {
    fn from(a: LossArg) -> Self {
        match a {
            LossArg::Huber => RobustLoss::Huber,
            LossArg::Cauchy => RobustLoss::Cauchy,
        }
    }
}

impl BackendFlags {
    fn apply(&self, b: &mut BackendConfig) {
        if self.no_loop_closure {
            b.enabled = false;
        }
        if let Some(v) = self.submap_length {
            b.submap_length_m = v;
        }
        if let Some(v) = self.closure_resolution {
            b.resolution_m = v;
        }
        if let Some(v) = self.closure_field_sigma {
            b.field_sigma_m = v;
        }
        if let Some(v) = self.bnb_depth {
            b.bnb_depth = v;
        }
        if let Some(v) = self.min_loop_path {
            b.min_loop_path_m = v;
        }
        if let Some(v) = self.closure_stride {
            b.node_stride = v;
        }
        if let Some(v) = self.closure_candidates {
            b.max_candidates_per_node = v;
        }
        if let Some(v) = self.closure_max_distance {
            b.max_distance_m = v;
        }
        if let Some(v) = self.closure_window {
            b.window_linear_m = v;
        }
        if let Some(v) = self.closure_window_per_m {
            b.window_linear_per_m = v;
        }
        if let Some(v) = self.closure_window_max {
            b.window_linear_max_m = v;
        }
        if let Some(v) = self.closure_angular_window {
            b.window_angular_rad = v;
        }
        if let Some(v) = self.closure_angular_window_per_m {
            b.window_angular_per_m = v;
        }
        if let Some(v) = self.closure_angular_window_max {
            b.window_angular_max_rad = v;
        }
        if let Some(v) = self.closure_min_score {
            b.min_score = v;
        }
        if let Some(v) = self.closure_beam_skip {
            b.beam_skip = v;
        }
        if self.no_submap_edges {
            b.submap_edges = false;
        }
        if let Some(v) = self.sequential_sigma {
            b.sequential_sigma_m = v;
        }
        if let Some(v) = self.sequential_sigma_angle {
            b.sequential_sigma_rad = v;
        }
        if self.sequential_from_spread {
            b.sequential_from_spread = true;
        }
        if self.no_submap_edges_from_spread {
            b.submap_edges_from_spread = false;
        }
        if let Some(v) = self.spread_scale {
            b.spread_scale = v;
        }
        if let Some(v) = self.spread_floor {
            b.spread_floor_m = v;
        }
        if let Some(v) = self.spread_floor_angle {
            b.spread_floor_rad = v;
        }
        if let Some(v) = self.closure_sigma {
            b.closure_sigma_m = v;
        }
        if let Some(v) = self.closure_sigma_angle {
            b.closure_sigma_rad = v;
        }
        if let Some(v) = self.closure_loss {
            b.loss = v.into();
        }
        if let Some(v) = self.closure_loss_scale {
            b.loss_scale = v;
        }
        if let Some(v) = self.closure_outlier {
            b.outlier_sigmas = v;
        }
        if let Some(v) = self.closure_group {
            b.min_group_closures = v;
        }
        if self.no_hold_lone_closures {
            b.hold_lone_closures = false;
        }
        if let Some(v) = self.degenerate_ratio {
            b.degenerate_ratio = v;
        }
        if let Some(v) = self.relocalisation_nodes {
            b.relocalisation_nodes = v;
        }
        if let Some(v) = self.relocalisation_lost_fit {
            b.relocalisation_lost_fit = v;
        }
        if let Some(v) = self.solver_iterations {
            b.max_iterations = v;
        }
    }
}

/// Particle count and seed of one run (a sweep sets them per run instead).
#[derive(Debug, Args, Default)]
pub struct RunFlags {
    /// Number of particles [GMapping: particles] (default 30).
    #[arg(long, short = 'p')]
    pub particles: Option<usize>,
    /// Seed of all randomness (default 0); same seed, same output for any thread count.
    #[arg(long)]
    pub seed: Option<u64>,
}

/// Config key -> flag, for error messages.
const FLAG_OF_KEY: &[(&str, &str)] = &[
    ("particles", "--particles"),
    ("resolution_m", "--resolution"),
    ("max_usable_range_m", "--max-usable-range"),
    ("insert_beam_spacing_cells", "--insert-beam-spacing"),
    ("min_beam_spacing_deg", "--min-beam-spacing"),
    ("linear_update_m", "--linear-update"),
    ("angular_update_rad", "--angular-update"),
    ("resample_threshold", "--resample-threshold"),
    ("restart_stuck_climbs", "--no-climb-restart"),
    ("leave_out_revealed", "--leave-out-revealed"),
    ("align_to_walls", "--no-align"),
    ("ogain", "--ogain"),
    ("motion.srr", "--srr"),
    ("motion.srt", "--srt"),
    ("motion.str", "--str"),
    ("motion.stt", "--stt"),
    ("matcher.linear_step_m", "--lstep"),
    ("matcher.angular_step_rad", "--astep"),
    ("matcher.iterations", "--iterations"),
    ("matcher.minimum_score", "--minimum-score"),
    ("matcher.blind_score", "--blind-score"),
    ("matcher.beam_skip", "--beam-skip"),
    ("matcher.coarse_beam_stride", "--coarse-beam-stride"),
    ("matcher.fine_levels", "--fine-levels"),
    ("matcher.fine_power", "--fine-power"),
    ("field.sigma_m", "--field-sigma"),
    ("field.cutoff_sigmas", "--field-cutoff"),
    (
        "matcher.unmatched_beam_log_likelihood",
        "--unmatched-beam-log-likelihood",
    ),
    ("sensor.hit_probability", "--hit-probability"),
    ("sensor.miss_probability", "--miss-probability"),
    ("sensor.min_probability", "--min-probability"),
    ("sensor.max_probability", "--max-probability"),
    ("max_odometry_step_m", "--max-odometry-step"),
    ("refine.passes", "--refine-passes"),
    ("gaussian.temperature", "--gaussian-temperature"),
    ("wide.linear_window_m", "--wide-window"),
    ("wide.step_factor", "--wide-step-factor"),
    ("wide.angular_window_rad", "--wide-angle"),
    ("wide.max_range_m", "--wide-max-range"),
    ("wide.trigger_ratio", "--wide-trigger"),
    ("wide.accept_ratio", "--wide-accept"),
    ("wide.min_gain", "--wide-min-gain"),
    ("wide.mixture_share", "--wide-share"),
    ("wide.ambiguity_ratio", "--wide-ambiguity"),
    ("wide.ambiguity_radius_m", "--wide-ambiguity-radius"),
    ("wide.history", "--wide-history"),
    ("wide.probe_failures", "--no-wide-probe"),
    ("wide.probe_gain_mads", "--wide-probe-gain"),
    ("wide.looks", "--wide-looks"),
    ("check.endpoint_tolerance_m", "--check-tolerance"),
    ("check.window_scans", "--check-window"),
    ("check.see_through_margin_m", "--check-margin"),
    ("check.wall_probability", "--check-wall-probability"),
    ("check.relative_drop", "--check-drop"),
    ("check.min_scans", "--check-min-scans"),
    ("check.merge_gap_scans", "--check-merge-gap"),
    ("limits.max_extent_m", "--max-extent"),
    ("limits.max_map_memory_mib", "--max-map-memory"),
    ("scan_memory_mib", "--scan-memory"),
    ("backend.submap_length_m", "--submap-length"),
    ("backend.resolution_m", "--closure-resolution"),
    ("backend.field_sigma_m", "--closure-field-sigma"),
    ("backend.bnb_depth", "--bnb-depth"),
    ("backend.min_loop_path_m", "--min-loop-path"),
    ("backend.node_stride", "--closure-stride"),
    ("backend.max_candidates_per_node", "--closure-candidates"),
    ("backend.max_distance_m", "--closure-max-distance"),
    ("backend.window_linear_m", "--closure-window"),
    ("backend.window_linear_per_m", "--closure-window-per-m"),
    ("backend.window_linear_max_m", "--closure-window-max"),
    ("backend.window_angular_rad", "--closure-angular-window"),
    (
        "backend.window_angular_per_m",
        "--closure-angular-window-per-m",
    ),
    (
        "backend.window_angular_max_rad",
        "--closure-angular-window-max",
    ),
    ("backend.min_score", "--closure-min-score"),
    ("backend.beam_skip", "--closure-beam-skip"),
    ("backend.submap_edges", "--no-submap-edges"),
    ("backend.sequential_sigma_m", "--sequential-sigma"),
    ("backend.sequential_sigma_rad", "--sequential-sigma-angle"),
    ("backend.sequential_from_spread", "--sequential-from-spread"),
    (
        "backend.submap_edges_from_spread",
        "--no-submap-edges-from-spread",
    ),
    ("backend.spread_scale", "--spread-scale"),
    ("backend.spread_floor_m", "--spread-floor"),
    ("backend.spread_floor_rad", "--spread-floor-angle"),
    ("backend.closure_sigma_m", "--closure-sigma"),
    ("backend.closure_sigma_rad", "--closure-sigma-angle"),
    ("backend.loss", "--closure-loss"),
    ("backend.loss_scale", "--closure-loss-scale"),
    ("backend.outlier_sigmas", "--closure-outlier"),
    ("backend.min_group_closures", "--closure-group"),
    ("backend.hold_lone_closures", "--no-hold-lone-closures"),
    ("backend.degenerate_ratio", "--degenerate-ratio"),
    ("backend.relocalisation_nodes", "--relocalisation-nodes"),
    (
        "backend.relocalisation_lost_fit",
        "--relocalisation-lost-fit",
    ),
    ("backend.max_iterations", "--solver-iterations"),
];

impl FilterFlags {
    /// Defaults, then the config file, then the flags (and `run`'s, if given); validated.
    pub fn build(&self, run: Option<&RunFlags>) -> Result<MapperConfig> {
        let mut cfg = match &self.config {
            None => MapperConfig::default(),
            Some(path) => {
                let text = std::fs::read_to_string(path)
                    .with_context(|| format!("reading config file '{}'", path.display()))?;
                toml::from_str(&text).with_context(|| {
                    format!(
                        "config file '{}' is not a valid gridslam config",
                        path.display()
                    )
                })?
            }
        };
        macro_rules! set {
            ($flag:expr, $field:expr) => {
                if let Some(v) = $flag {
                    $field = v;
                }
            };
        }
        if let Some(run) = run {
            set!(run.particles, cfg.particles);
            set!(run.seed, cfg.seed);
        }
        set!(self.resolution, cfg.resolution_m);
        set!(self.linear_update, cfg.linear_update_m);
        set!(self.angular_update, cfg.angular_update_rad);
        set!(self.resample_threshold, cfg.resample_threshold);
        if self.no_climb_restart {
            cfg.restart_stuck_climbs = false;
        }
        match self.leave_out_revealed.as_deref() {
            Some("off") => cfg.leave_out_revealed = LeaveOutRevealed::Off,
            Some("always") => cfg.leave_out_revealed = LeaveOutRevealed::Always,
            Some(_) => cfg.leave_out_revealed = LeaveOutRevealed::RearLaser,
            None => {}
        }
        if self.no_align {
            cfg.align_to_walls = false;
        }
        set!(self.max_usable_range, cfg.max_usable_range_m);
        set!(self.insert_beam_spacing, cfg.insert_beam_spacing_cells);
        set!(self.min_beam_spacing, cfg.min_beam_spacing_deg);
        set!(self.srr, cfg.motion.srr);
        set!(self.srt, cfg.motion.srt);
        set!(self.str_, cfg.motion.str_);
        set!(self.stt, cfg.motion.stt);
        set!(self.lstep, cfg.matcher.linear_step_m);
        set!(self.astep, cfg.matcher.angular_step_rad);
        set!(self.iterations, cfg.matcher.iterations);
        set!(self.minimum_score, cfg.matcher.minimum_score);
        set!(self.blind_score, cfg.matcher.blind_score);
        set!(self.ogain, cfg.ogain);
        set!(self.beam_skip, cfg.matcher.beam_skip);
        set!(self.coarse_beam_stride, cfg.matcher.coarse_beam_stride);
        set!(self.fine_levels, cfg.matcher.fine_levels);
        set!(self.fine_power, cfg.matcher.fine_power);
        set!(self.field_sigma, cfg.field.sigma_m);
        set!(self.field_cutoff, cfg.field.cutoff_sigmas);
        set!(
            self.unmatched_beam_log_likelihood,
            cfg.matcher.unmatched_beam_log_likelihood
        );
        set!(self.hit_probability, cfg.sensor.hit_probability);
        set!(self.miss_probability, cfg.sensor.miss_probability);
        set!(self.min_probability, cfg.sensor.min_probability);
        set!(self.max_probability, cfg.sensor.max_probability);
        set!(self.max_odometry_step, cfg.max_odometry_step_m);
        set!(self.refine_passes, cfg.refine.passes);
        set!(self.max_extent, cfg.limits.max_extent_m);
        set!(self.max_map_memory, cfg.limits.max_map_memory_mib);
        set!(self.scan_memory, cfg.scan_memory_mib);
        set!(self.gaussian_temperature, cfg.gaussian.temperature);
        set!(self.wide_window, cfg.wide.linear_window_m);
        set!(self.wide_step_factor, cfg.wide.step_factor);
        set!(self.wide_angle, cfg.wide.angular_window_rad);
        set!(self.wide_max_range, cfg.wide.max_range_m);
        set!(self.wide_trigger, cfg.wide.trigger_ratio);
        set!(self.wide_accept, cfg.wide.accept_ratio);
        set!(self.wide_min_gain, cfg.wide.min_gain);
        set!(self.wide_share, cfg.wide.mixture_share);
        set!(self.wide_ambiguity, cfg.wide.ambiguity_ratio);
        set!(self.wide_ambiguity_radius, cfg.wide.ambiguity_radius_m);
        set!(self.wide_history, cfg.wide.history);
        set!(self.wide_probe_gain, cfg.wide.probe_gain_mads);
        set!(self.wide_looks, cfg.wide.looks);
        if self.no_wide_probe {
            cfg.wide.probe_failures = false;
        }
        match self.proposal.as_deref() {
            Some("gaussian") => cfg.proposal = ProposalKind::Gaussian,
            Some(_) => cfg.proposal = ProposalKind::Gmapping,
            None => {}
        }
        match self.gaussian_sampling.as_deref() {
            Some("axes") => cfg.gaussian.sampling = GaussianSampling::Axes,
            Some(_) => cfg.gaussian.sampling = GaussianSampling::Grid,
            None => {}
        }
        match self.wide_search.as_deref() {
            Some("off") => cfg.wide.mode = WideSearchMode::Off,
            Some("always") => cfg.wide.mode = WideSearchMode::Always,
            Some(_) => cfg.wide.mode = WideSearchMode::Auto,
            None => {}
        }
        if self.no_refine {
            cfg.refine.enabled = false;
        }
        if self.no_check {
            cfg.check.enabled = false;
        }
        set!(self.check_tolerance, cfg.check.endpoint_tolerance_m);
        set!(self.check_window, cfg.check.window_scans);
        set!(self.check_margin, cfg.check.see_through_margin_m);
        set!(self.check_wall_probability, cfg.check.wall_probability);
        set!(self.check_drop, cfg.check.relative_drop);
        set!(self.check_min_scans, cfg.check.min_scans);
        set!(self.check_merge_gap, cfg.check.merge_gap_scans);
        self.backend.apply(&mut cfg.backend);
        if let Err(e) = cfg.validate() {
            let msg = e.0;
            let hint = FLAG_OF_KEY
                .iter()
                .find(|(key, _)| msg.starts_with(&format!("{key} ")))
                .map(|(key, flag)| format!(" (set with {flag}, or `{key}` in the config file)"))
                .unwrap_or_default();
            anyhow::bail!("invalid configuration: {msg}{hint}");
        }
        Ok(cfg)
    }
}
