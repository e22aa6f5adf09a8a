//! The transforms of a bag: `/tf` edges over time (odometry: `odom -> base_link`) and the
//! `/tf_static` tree (the laser's mounting: `base_link -> laser`, possibly over several frames).

use super::messages::StampedPose;
use crate::geometry::Pose2;
use crate::log::odometry::{OdomSample, OdometrySeries};
use std::collections::{BTreeMap, BTreeSet};

/// A frame name without ROS 1's leading slash.
pub fn frame_name(frame: &str) -> &str {
    frame.trim_start_matches('/')
}

/// The transforms read from a bag.
#[derive(Debug, Default, Clone)]
pub struct TfTree {
    /// `(parent, child)` -> samples, from `/tf`.
    dynamic: BTreeMap<(String, String), Vec<OdomSample>>,
    /// `(parent, child)` -> pose of child in parent, from `/tf_static` (the last one wins).
    statics: BTreeMap<(String, String), Pose2>,
}

impl TfTree {
    /// Adds one transform, from `/tf_static` if `is_static`.
    pub fn add(&mut self, t: StampedPose, is_static: bool) {
        let key = (
            frame_name(&t.header.frame_id).to_string(),
            frame_name(&t.child_frame_id).to_string(),
        );
        if is_static {
            self.statics.insert(key, t.pose);
        } else {
            self.dynamic.entry(key).or_default().push(OdomSample {
                pose: t.pose,
                time_s: t.header.stamp_s(),
            });
        }
    }

    /// The samples of the `/tf` edge `parent -> child`, if the bag has it.
    pub fn series(&self, parent: &str, child: &str) -> Option<OdometrySeries> {
        let key = (parent.to_string(), child.to_string());
        self.dynamic
            .get(&key)
            .map(|s| OdometrySeries::new(s.clone()))
    }

    /// The pose of `to` in `from` through `/tf_static` edges (either direction), if connected.
    pub fn static_pose(&self, from: &str, to: &str) -> Option<Pose2> {
        let mut seen = BTreeSet::from([from.to_string()]);
        let mut frontier = vec![(from.to_string(), Pose2::IDENTITY)];
        while let Some((frame, pose)) = frontier.pop() {
            if frame == to {
                return Some(pose);
            }
            for ((p, c), t) in &self.statics {
                let next = if *p == frame {
                    Some((c, pose.compose(*t)))
                } else if *c == frame {
                    Some((p, pose.compose(t.inverse())))
                } else {
                    None
                };
                if let Some((n, np)) = next {
                    if seen.insert(n.clone()) {
                        frontier.push((n.clone(), np));
                    }
                }
            }
        }
        None
    }

    /// Every edge as `parent -> child (/tf, N)` or `parent -> child (/tf_static)`.
    pub fn edges(&self) -> Vec<String> {
        let mut out: Vec<String> = self
            .dynamic
            .iter()
            .map(|((p, c), s)| format!("{p} -> {c} (/tf, {})", s.len()))
            .collect();
        out.extend(
            self.statics
                .keys()
                .map(|(p, c)| format!("{p} -> {c} (/tf_static)")),
        );
        out
    }

    /// [`TfTree::edges`] joined for a message, `none` when empty.
    pub fn edges_text(&self) -> String {
        let e = self.edges();
        if e.is_empty() {
            "none".to_string()
        } else {
            e.join(", ")
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::log::ros::wire::Header;

    fn t(parent: &str, child: &str, pose: Pose2, time_s: f64) -> StampedPose {
        StampedPose {
            header: Header {
                sec: time_s as i64,
                nanosec: 0,
                frame_id: parent.into(),
            },
            child_frame_id: child.into(),
            pose,
        }
    }

    #[test]
    fn laser_mount_is_composed_over_static_frames_in_either_direction() {
        let mut tf = TfTree::default();
        tf.add(
            t("/base_link", "mount", Pose2::new(0.1, 0.0, 0.0), 0.0),
            true,
        );
        // Stored child -> parent: the tree walks it backwards.
        tf.add(t("laser", "mount", Pose2::new(0.0, -0.2, 0.0), 0.0), true);
        let p = tf.static_pose("base_link", "laser").unwrap();
        assert!(
            (p.x - 0.1).abs() < 1e-12 && (p.y - 0.2).abs() < 1e-12,
            "{p:?}"
        );
        assert!(tf.static_pose("base_link", "camera").is_none());
    }

    #[test]
    fn odometry_edge_keeps_its_samples_over_time() {
        let mut tf = TfTree::default();
        tf.add(
            t("odom", "base_link", Pose2::new(0.0, 0.0, 0.0), 1.0),
            false,
        );
        tf.add(
            t("odom", "base_link", Pose2::new(1.0, 0.0, 0.0), 2.0),
            false,
        );
        let s = tf.series("odom", "base_link").unwrap();
        assert_eq!(s.len(), 2);
        assert!((s.at(1.5, 1.0).unwrap().x - 0.5).abs() < 1e-12);
        assert!(tf.series("map", "odom").is_none());
        assert_eq!(tf.edges(), vec!["odom -> base_link (/tf, 2)"]);
    }
}
