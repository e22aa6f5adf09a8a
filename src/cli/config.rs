//! Building the mapper's configuration: defaults, then the `--config` TOML file, then the
//! flags; errors name the flag and the config key.

use anyhow::{Context, Result};
use clap::Args;
use gridslam::filter::{MapperConfig, ProposalKind, WideSearchMode};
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
    /// Resample when Neff < this × particles [GMapping: resampleThreshold] (default 0.5).
    #[arg(long, value_name = "FRACTION")]
    pub resample_threshold: Option<f64>,
    /// Returns beyond this are cut and only clear, metres [GMapping: maxUrange] (default 80).
    #[arg(long, value_name = "M")]
    pub max_usable_range: Option<f64>,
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
    /// Weight smoothing [GMapping: ogain] (default 3).
    #[arg(long)]
    pub ogain: Option<f64>,
    /// Use every (N+1)-th beam for matching [GMapping: lskip] (default 0).
    #[arg(long, value_name = "N")]
    pub beam_skip: Option<usize>,
    /// Sigma of the likelihood field, metres [GMapping: sigma] (default 0.1).
    #[arg(long, value_name = "M")]
    pub field_sigma: Option<f64>,
    /// Proposal: `gmapping` (the matcher's mode, GMapping's code) or `gaussian` (the
    /// paper's Gaussian around it, weighted by eta) (default gmapping).
    #[arg(long, value_name = "KIND", value_parser = ["gmapping", "gaussian"])]
    pub proposal: Option<String>,
    /// Temperature of the Gaussian proposal's likelihood (default 3).
    #[arg(long, value_name = "T")]
    pub gaussian_temperature: Option<f64>,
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
    /// Wide search runs when the local agreement < this × the recent median (default 0.7).
    #[arg(long, value_name = "RATIO")]
    pub wide_trigger: Option<f64>,
    /// Wide match taken when its agreement >= this × the recent median (default 0.95) ...
    #[arg(long, value_name = "RATIO")]
    pub wide_accept: Option<f64>,
    /// ... and exceeds the local agreement by this (default 0.2).
    #[arg(long, value_name = "GAIN")]
    pub wide_min_gain: Option<f64>,
    /// Share of the particles that take the wide match (default 0.5).
    #[arg(long, value_name = "FRACTION")]
    pub wide_share: Option<f64>,
    /// Do not refine every scan's pose against the final map (GMapping's behaviour).
    #[arg(long)]
    pub no_refine: bool,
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
    ("linear_update_m", "--linear-update"),
    ("angular_update_rad", "--angular-update"),
    ("resample_threshold", "--resample-threshold"),
    ("ogain", "--ogain"),
    ("motion.srr", "--srr"),
    ("motion.srt", "--srt"),
    ("motion.str", "--str"),
    ("motion.stt", "--stt"),
    ("matcher.linear_step_m", "--lstep"),
    ("matcher.angular_step_rad", "--astep"),
    ("matcher.iterations", "--iterations"),
    ("matcher.minimum_score", "--minimum-score"),
    ("matcher.beam_skip", "--beam-skip"),
    ("field.sigma_m", "--field-sigma"),
    ("gaussian.temperature", "--gaussian-temperature"),
    ("wide.linear_window_m", "--wide-window"),
    ("wide.step_factor", "--wide-step-factor"),
    ("wide.angular_window_rad", "--wide-angle"),
    ("wide.max_range_m", "--wide-max-range"),
    ("wide.trigger_ratio", "--wide-trigger"),
    ("wide.accept_ratio", "--wide-accept"),
    ("wide.min_gain", "--wide-min-gain"),
    ("wide.mixture_share", "--wide-share"),
    ("check.endpoint_tolerance_m", "--check-tolerance"),
    ("check.window_scans", "--check-window"),
    ("check.see_through_margin_m", "--check-margin"),
    ("check.wall_probability", "--check-wall-probability"),
    ("check.relative_drop", "--check-drop"),
    ("check.min_scans", "--check-min-scans"),
    ("check.merge_gap_scans", "--check-merge-gap"),
    ("limits.max_extent_m", "--max-extent"),
    ("limits.max_map_memory_mib", "--max-map-memory"),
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
        set!(self.max_usable_range, cfg.max_usable_range_m);
        set!(self.srr, cfg.motion.srr);
        set!(self.srt, cfg.motion.srt);
        set!(self.str_, cfg.motion.str_);
        set!(self.stt, cfg.motion.stt);
        set!(self.lstep, cfg.matcher.linear_step_m);
        set!(self.astep, cfg.matcher.angular_step_rad);
        set!(self.iterations, cfg.matcher.iterations);
        set!(self.minimum_score, cfg.matcher.minimum_score);
        set!(self.ogain, cfg.ogain);
        set!(self.beam_skip, cfg.matcher.beam_skip);
        set!(self.field_sigma, cfg.field.sigma_m);
        set!(self.max_extent, cfg.limits.max_extent_m);
        set!(self.max_map_memory, cfg.limits.max_map_memory_mib);
        set!(self.gaussian_temperature, cfg.gaussian.temperature);
        set!(self.wide_window, cfg.wide.linear_window_m);
        set!(self.wide_step_factor, cfg.wide.step_factor);
        set!(self.wide_angle, cfg.wide.angular_window_rad);
        set!(self.wide_max_range, cfg.wide.max_range_m);
        set!(self.wide_trigger, cfg.wide.trigger_ratio);
        set!(self.wide_accept, cfg.wide.accept_ratio);
        set!(self.wide_min_gain, cfg.wide.min_gain);
        set!(self.wide_share, cfg.wide.mixture_share);
        match self.proposal.as_deref() {
            Some("gaussian") => cfg.proposal = ProposalKind::Gaussian,
            Some(_) => cfg.proposal = ProposalKind::Gmapping,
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
