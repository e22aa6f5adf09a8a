//! The mapper's configuration: one struct per component, nested in [`MapperConfig`].
//! `Default` gives the documented defaults (GMapping's, as slam_gmapping sets them, where
//! GMapping has the parameter).

use super::gaussian_proposal::{GaussianConfig, ProposalKind};
use super::motion_model::MotionModelConfig;
use super::wide_search::WideSearchConfig;
use crate::backend::BackendConfig;
use crate::grid::{LogOddsConfig, MapLimits};
use crate::matching::{FieldConfig, MatcherConfig};
use serde::{Deserialize, Serialize};

/// Everything the particle filter needs to know.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MapperConfig {
    /// Number of particles (GMapping `particles`).
    pub particles: usize,
    /// Seed of all randomness; the same seed gives the same result for any thread count.
    pub seed: u64,
    /// Cell size of the particles' maps used for matching, metres (GMapping `delta`).
    pub resolution_m: f64,
    /// Returns beyond this are cut to it and only clear free space, metres
    /// (GMapping `maxUrange`).
    pub max_usable_range_m: f64,
    /// Returns are inserted into the maps only where they lie at least this many cells
    /// apart round the arc from the last one inserted (see
    /// [`PreparedScan::thinned`](crate::matching::PreparedScan::thinned)); the matcher
    /// still uses every return. 0 (the default) inserts every beam. An experiment for
    /// lasers with many beams per degree, superseded by `min_beam_spacing_deg`: it mends
    /// the grid-aligned 1 km loop, and is erratic with its walls off the grid (README).
    pub insert_beam_spacing_cells: f64,
    /// Each scan is mapped with every n-th beam only, n the largest that keeps those beams
    /// at most this far apart, degrees ([`LaserGeometry::stride_for_spacing`]): a laser
    /// with 1,081 beams over 180° is mapped with 181, one per degree, as if it were the
    /// 1° laser the filter's constants are measured with (GMapping's, Intel's and ACES's).
    /// Lasers with beams this far apart or more are mapped as they are. 0 maps every beam.
    /// Why: neighbouring beams much closer than a degree do not measure independently,
    /// and mapped one by one they sharpen the weights and bias the maps (README, "Known
    /// limitation: lasers with many beams per degree").
    ///
    /// [`LaserGeometry::stride_for_spacing`]: crate::log::LaserGeometry::stride_for_spacing
    pub min_beam_spacing_deg: f64,
    /// A scan is processed after the robot travelled this far since the last processed
    /// scan, metres (GMapping `linearUpdate`).
    pub linear_update_m: f64,
    /// ... or turned this much, radians (GMapping `angularUpdate`).
    pub angular_update_rad: f64,
    /// Resample when Neff drops below this fraction of the particle count
    /// (GMapping `resampleThreshold`).
    pub resample_threshold: f64,
    /// Smoothing of the weights: log-likelihoods are divided by `ogain · N` before
    /// normalising (GMapping `ogain`).
    pub ogain: f64,
    /// An odometry step longer than this between two scans is taken as a glitch and
    /// replaced by no motion (counted in the statistics), metres.
    pub max_odometry_step_m: f64,
    /// A particle whose hill climb from its motion sample ends scoring below its own
    /// noise-free prediction (the odometry step from its last pose) climbs again from that
    /// prediction, and takes that end when the first one's smoothed weight would be below
    /// 1/N of it (log-likelihood gap over `ogain · N · ln N`).
    pub restart_stuck_climbs: bool,
    /// Where the step since the last processed scan carries the laser back from where it
    /// looks by half `linear_update_m` or more (a rear laser, a robot driving in reverse),
    /// the endpoints a laser at the last processed position, turned as now, could not
    /// have seen are left out of the hill climb: surfaces the motion revealed, which the
    /// field would pull onto the mapped walls beside them (see `filter::revealed`). The
    /// weights and the map use every endpoint. `rear-laser` (the default) makes the test
    /// for lasers that look backwards on the robot only.
    pub leave_out_revealed: super::revealed::LeaveOutRevealed,
    /// Map in the odometry frame turned so that the walls of the first scan run along the
    /// grid's axes (see `filter::axis_alignment`); the outputs are turned back.
    pub align_to_walls: bool,
    /// The proposal the particles' poses are drawn from: `gmapping` (the matcher's mode)
    /// or `gaussian` (the paper's Gaussian around it).
    pub proposal: ProposalKind,
    /// Odometry motion model.
    pub motion: MotionModelConfig,
    /// Scan matcher.
    pub matcher: MatcherConfig,
    /// Likelihood field.
    pub field: FieldConfig,
    /// Occupancy update.
    pub sensor: LogOddsConfig,
    /// Map size limits.
    pub limits: MapLimits,
    /// Refinement of every scan's pose against the final map.
    pub refine: RefineConfig,
    /// Wide-window search when the odometry is wrong.
    pub wide: WideSearchConfig,
    /// Settings of the Gaussian proposal.
    pub gaussian: GaussianConfig,
    /// The consistency check of every scan against the final map.
    pub check: crate::check::CheckConfig,
    /// The back end between the filter and the refinement: submaps, loop closures and
    /// pose-graph optimisation.
    pub backend: BackendConfig,
    /// A log (CARMEN or ROS bag) whose scans take more memory than this is not held in
    /// memory: the refinement, the render and the check read it again from the file, MiB
    /// (0: always read again). The result is the same either way.
    pub scan_memory_mib: f64,
}

/// Refinement of the final trajectory: every scan (processed or not) is matched against
/// the best particle's final map, starting from its odometry-composed pose.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RefineConfig {
    /// Whether to refine at all (off gives GMapping's behaviour).
    pub enabled: bool,
    /// Number of passes; each later pass matches against the map rendered from the
    /// previous pass's poses.
    pub passes: u32,
}

/// Largest map side in cells: 2^22 (210 km at 5 cm cells).
const MAX_CELLS_ACROSS: f64 = 4_194_304.0;

impl Default for RefineConfig {
    fn default() -> Self {
        RefineConfig {
            enabled: true,
            passes: 1,
        }
    }
}

impl Default for MapperConfig {
    fn default() -> Self {
        MapperConfig {
            particles: 30,
            seed: 0,
            resolution_m: 0.05,
            max_usable_range_m: 80.0,
            insert_beam_spacing_cells: 0.0,
            min_beam_spacing_deg: 1.0,
            linear_update_m: 1.0,
            angular_update_rad: 0.5,
            resample_threshold: 0.5,
            ogain: 3.0,
            max_odometry_step_m: 5.0,
            restart_stuck_climbs: true,
            leave_out_revealed: super::revealed::LeaveOutRevealed::RearLaser,
            align_to_walls: true,
            motion: MotionModelConfig::default(),
            matcher: MatcherConfig::default(),
            field: FieldConfig::default(),
            sensor: LogOddsConfig::default(),
            limits: MapLimits::default(),
            refine: RefineConfig::default(),
            wide: WideSearchConfig::default(),
            proposal: ProposalKind::Gmapping,
            gaussian: GaussianConfig::default(),
            check: crate::check::CheckConfig::default(),
            backend: BackendConfig::default(),
            scan_memory_mib: 256.0,
        }
    }
}

/// A configuration value outside its allowed range.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("invalid configuration: {0}")]
pub struct ConfigError(pub String);

impl MapperConfig {
    /// [`MapperConfig::insert_beam_spacing_cells`] in metres.
    pub fn insert_spacing_m(&self) -> f64 {
        self.insert_beam_spacing_cells * self.resolution_m
    }

    /// [`MapperConfig::min_beam_spacing_deg`] in radians.
    pub fn min_beam_spacing_rad(&self) -> f64 {
        self.min_beam_spacing_deg.to_radians()
    }

    /// [`MapperConfig::scan_memory_mib`] in bytes.
    pub fn scan_memory_bytes(&self) -> u64 {
        (self.scan_memory_mib * 1024.0 * 1024.0) as u64
    }

    /// Checks every value; the error names the config key and the allowed range.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let e = |s: String| Err(ConfigError(s));
        if self.particles == 0 || self.particles > 10_000 {
            return e(format!(
                "particles is {}, must lie in [1, 10000]",
                self.particles
            ));
        }
        let pos = |name: &str, v: f64, hi: f64| -> Result<(), ConfigError> {
            if v.is_finite() && v > 0.0 && v <= hi {
                Ok(())
            } else {
                Err(ConfigError(format!("{name} is {v}, must lie in (0, {hi}]")))
            }
        };
        pos("resolution_m", self.resolution_m, 10.0)?;
        pos("max_usable_range_m", self.max_usable_range_m, 1000.0)?;
        if !(self.insert_beam_spacing_cells.is_finite()
            && (0.0..=100.0).contains(&self.insert_beam_spacing_cells))
        {
            return Err(ConfigError(format!(
                "insert_beam_spacing_cells is {}, must lie in [0, 100]",
                self.insert_beam_spacing_cells
            )));
        }
        if !(self.min_beam_spacing_deg.is_finite()
            && (0.0..=90.0).contains(&self.min_beam_spacing_deg))
        {
            return e(format!(
                "min_beam_spacing_deg is {}, must lie in [0, 90]",
                self.min_beam_spacing_deg
            ));
        }
        pos("linear_update_m", self.linear_update_m, 1000.0)?;
        pos("angular_update_rad", self.angular_update_rad, 100.0)?;
        pos("resample_threshold", self.resample_threshold, 1.0)?;
        pos("ogain", self.ogain, 1.0e6)?;
        pos("max_odometry_step_m", self.max_odometry_step_m, 1.0e6)?;
        pos("limits.max_extent_m", self.limits.max_extent_m, 1.0e6)?;
        // The matcher computes cell coordinates in `f32` and splits them exactly only
        // below 2^22 cells from the origin.
        let cells = self.limits.max_extent_m / self.resolution_m;
        if cells > MAX_CELLS_ACROSS {
            return e(format!(
                "limits.max_extent_m / resolution_m is {cells:.0} cells, must be at most \
                 {MAX_CELLS_ACROSS:.0} (a smaller extent or a coarser resolution)"
            ));
        }
        pos(
            "limits.max_map_memory_mib",
            self.limits.max_map_memory_mib,
            1.0e7,
        )?;
        if !(self.scan_memory_mib.is_finite() && (0.0..=1.0e7).contains(&self.scan_memory_mib)) {
            return e(format!(
                "scan_memory_mib is {}, must lie in [0, 10000000]",
                self.scan_memory_mib
            ));
        }
        if self.refine.passes > 10 {
            return e(format!(
                "refine.passes is {}, must lie in [0, 10]",
                self.refine.passes
            ));
        }
        self.check
            .validate()
            .map_err(|m| ConfigError(format!("check.{m}")))?;
        self.motion.validate().map_err(ConfigError)?;
        self.gaussian
            .validate()
            .map_err(|m| ConfigError(format!("gaussian.{m}")))?;
        self.wide
            .validate()
            .map_err(|m| ConfigError(format!("wide.{m}")))?;
        self.matcher
            .validate()
            .map_err(|m| ConfigError(format!("matcher.{m}")))?;
        self.field
            .validate()
            .map_err(|m| ConfigError(format!("field.{m}")))?;
        self.sensor
            .validate()
            .map_err(|m| ConfigError(format!("sensor.{m}")))?;
        self.backend.validate().map_err(ConfigError)?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid_and_bad_values_are_named() {
        assert!(MapperConfig::default().validate().is_ok());
        let c = MapperConfig {
            particles: 0,
            ..Default::default()
        };
        assert!(c.validate().unwrap_err().to_string().contains("particles"));
        let c = MapperConfig {
            resample_threshold: 1.5,
            ..Default::default()
        };
        assert!(c
            .validate()
            .unwrap_err()
            .to_string()
            .contains("resample_threshold is 1.5, must lie in (0, 1]"));
        let c = MapperConfig {
            resolution_m: -0.05,
            ..Default::default()
        };
        assert!(c
            .validate()
            .unwrap_err()
            .to_string()
            .contains("resolution_m"));
    }

    #[test]
    fn a_memory_limit_too_small_for_the_maps_stops_the_run_with_a_clear_error() {
        use crate::filter::{Mapper, MapperError};
        use crate::geometry::Pose2;
        use crate::log::Scan;
        let mut cfg = MapperConfig {
            particles: 4,
            ..Default::default()
        };
        cfg.limits.max_map_memory_mib = 0.01;
        let mut mapper = Mapper::new(cfg).unwrap();
        let scan = |i: usize| {
            Scan::test_flaser(
                vec![3.0; 180],
                Pose2::new(i as f64 * 2.0, 0.0, 0.0),
                i as f64,
            )
        };
        let mut result = Ok(None);
        for i in 0..30 {
            result = mapper.process(&scan(i));
            if result.is_err() {
                break;
            }
        }
        let err = result.unwrap_err();
        assert!(matches!(err, MapperError::MemoryLimit { .. }));
        assert!(err.to_string().contains("--max-map-memory"), "{err}");
    }

    #[test]
    fn config_round_trips_through_toml_and_rejects_unknown_keys() {
        let c = MapperConfig::default();
        let text = toml::to_string(&c).unwrap();
        assert!(text.contains("str = 0.1"), "GMapping's name kept: {text}");
        let back: MapperConfig = toml::from_str(&text).unwrap();
        assert_eq!(back, c);
        let partial: MapperConfig =
            toml::from_str("particles = 5\n[matcher]\niterations = 3\n").unwrap();
        assert_eq!(partial.particles, 5);
        assert_eq!(partial.matcher.iterations, 3);
        assert!(toml::from_str::<MapperConfig>("particle = 5\n").is_err());
    }
}
