//! A particle: a pose hypothesis with its own map, likelihood field and trajectory.

use super::trajectory::Trajectory;
use crate::geometry::Pose2;
use crate::grid::TiledGrid;
use crate::matching::LikelihoodField;

/// One hypothesis of the robot's path and the map it implies. Cloning (resampling) shares
/// the map's tiles, the field's tiles and the trajectory's past.
#[derive(Debug, Clone)]
pub struct Particle {
    /// Current pose.
    pub pose: Pose2,
    /// Log-weight since the last resampling (the filter's importance weight).
    pub log_weight: f64,
    /// Log-weight accumulated over the particle's whole history (picks the best particle).
    pub accumulated_log_weight: f64,
    /// The particle's occupancy grid.
    pub grid: TiledGrid,
    /// The likelihood field of `grid`.
    pub field: LikelihoodField,
    /// Poses at the processed scans.
    pub trajectory: Trajectory,
}

impl Particle {
    /// Its pose at the last processed scan (the current pose before the first update);
    /// composed with the odometry step since, the noise-free prediction.
    pub fn last_processed_pose(&self) -> Pose2 {
        self.trajectory.last().map_or(self.pose, |(_, q)| q)
    }
}
