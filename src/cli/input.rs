//! Reading a log for a subcommand, with the user's range and bad-line choices.

use anyhow::{Context, Result};
use clap::Args;
use gridslam::geometry::Pose2;
use gridslam::log::ros::BagOptions;
use gridslam::log::{load_scans, LoadedScans, ReaderOptions, Scan, ScanLog};
use std::path::Path;

/// How to read the log.
#[derive(Debug, Args, Default, Clone)]
pub struct InputFlags {
    /// The laser's "no return" value, metres: readings at or above it never mark a hit.
    /// Default: a PARAM of the log, else the log's largest reading if it repeats often
    /// (Intel: 81.83, ACES: 50.00), else 81.83.
    #[arg(long, value_name = "M")]
    pub max_range: Option<f64>,
    /// Skip malformed lines (counted and reported) instead of stopping at the first one; in a
    /// bag, messages that do not decode and unusable scans.
    #[arg(long)]
    pub skip_bad_lines: bool,
    #[command(flatten)]
    pub bag: BagFlags,
}

/// How a ROS bag becomes scans (CARMEN logs ignore these).
#[derive(Debug, Args, Default, Clone)]
pub struct BagFlags {
    /// The sensor_msgs/LaserScan topic. Default: the bag's only one.
    #[arg(long, value_name = "TOPIC")]
    pub scan_topic: Option<String>,
    /// Take odometry from this nav_msgs/Odometry topic instead of /tf.
    #[arg(long, value_name = "TOPIC")]
    pub odom_topic: Option<String>,
    /// Odometry frame of the /tf transform odom -> base (default odom).
    #[arg(long, value_name = "FRAME")]
    pub odom_frame: Option<String>,
    /// The robot's frame (default base_link).
    #[arg(long, value_name = "FRAME")]
    pub base_frame: Option<String>,
    /// The laser's pose on the robot, metres and radians, instead of /tf_static's
    /// base -> laser transform.
    #[arg(long, value_name = "X,Y,YAW", allow_hyphen_values = true)]
    pub laser_pose: Option<String>,
    /// A scan is skipped (and counted) when the odometry samples around its stamp are more
    /// than this apart, seconds (default 0.5).
    #[arg(long, value_name = "S")]
    pub max_odometry_gap: Option<f64>,
}

impl BagFlags {
    /// The validated options.
    pub fn options(&self) -> Result<BagOptions> {
        let mut o = BagOptions::default();
        o.scan_topic.clone_from(&self.scan_topic);
        o.odom_topic.clone_from(&self.odom_topic);
        if let Some(f) = &self.odom_frame {
            o.odom_frame.clone_from(f);
        }
        if let Some(f) = &self.base_frame {
            o.base_frame.clone_from(f);
        }
        if let Some(text) = &self.laser_pose {
            let v: Vec<f64> = text
                .split(',')
                .map(|p| p.trim().parse::<f64>())
                .collect::<Result<_, _>>()
                .ok()
                .filter(|v: &Vec<f64>| v.len() == 3 && v.iter().all(|x| x.is_finite()))
                .with_context(|| {
                    format!("--laser-pose is '{text}', expected three numbers x,y,yaw (m, m, rad)")
                })?;
            o.laser_pose = Some(Pose2::new(v[0], v[1], v[2]));
        }
        if let Some(g) = self.max_odometry_gap {
            anyhow::ensure!(
                g.is_finite() && g > 0.0,
                "--max-odometry-gap is {g}, must be a positive number of seconds"
            );
            o.max_odometry_gap_s = g;
        }
        Ok(o)
    }
}

/// A log's scans in memory.
pub struct LoadedLog {
    pub scans: Vec<Scan>,
}

impl InputFlags {
    /// The whole log in memory.
    pub fn load(&self, path: &Path) -> Result<LoadedLog> {
        let loaded = self.load_within(path, u64::MAX)?;
        let ScanLog::Memory(scans) = loaded.scans else {
            anyhow::bail!(
                "reading log '{}': it does not fit in memory",
                path.display()
            );
        };
        Ok(LoadedLog { scans })
    }

    /// The log, in memory if its scans take at most `memory_bytes`, else a file read again
    /// for each pass.
    pub fn load_within(&self, path: &Path, memory_bytes: u64) -> Result<LoadedScans> {
        if let Some(m) = self.max_range {
            anyhow::ensure!(
                m.is_finite() && m > 0.0,
                "--max-range is {m}, must be a positive number of metres"
            );
        }
        let opts = ReaderOptions {
            skip_bad_lines: self.skip_bad_lines,
            ..ReaderOptions::default()
        };
        let bag = self.bag.options()?;
        load_scans(path, &opts, &bag, self.max_range, memory_bytes)
            .with_context(|| format!("reading log '{}'", path.display()))
    }
}
