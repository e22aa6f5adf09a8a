//! Odometry faults: the ways real odometry goes wrong beyond drift and noise, injected into
//! a simulated drive so that the filter can be tested where the odometry lies.
//!
//! | fault | the robot | the odometry |
//! |---|---|---|
//! | `reverse` | backs up `size` m, stands `reverse_pause_s` s (default 0) and drives forward again | logs the backing as forward motion (FR079's fault) |
//! | `jump` | drives on | jumps `size` m sideways or along, once |
//! | `kick` | drives on | turns `size` degrees at once |
//! | `slip` | stands still while the wheels spin `size` m | moves on |
//! | `stall` | drives `size` m | does not move |
//!
//! Each fault has a rate (events per 100 m driven) and a size range; event positions and
//! sizes are drawn from a stream of their own seeded by the simulator's seed, so the same
//! config gives the same log. A `reverse` happens only where the last `size` metres of the
//! route were straight (so that backing up follows free space the robot just drove through).

use super::{require_non_negative, SimError};
use crate::geometry::Pose2;
use rand::Rng;
use serde::{Deserialize, Serialize};

/// Rate and size of one kind of fault.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FaultRate {
    /// Expected events per 100 m driven (0 = never).
    pub per_100m: f64,
    /// Smallest and largest size (metres, or degrees for `kick`).
    pub size: [f64; 2],
}

impl Default for FaultRate {
    fn default() -> Self {
        FaultRate {
            per_100m: 0.0,
            size: [0.0, 0.0],
        }
    }
}

/// The `[faults]` section of the simulator config. All rates default to 0 (no faults).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FaultsConfig {
    /// Backing up logged as forward motion; size = distance backed, m.
    pub reverse: FaultRate,
    /// Seconds the robot stands after backing up, before it drives forward again (FR079
    /// backs up and then stands or turns on the spot). 0: it drives on at once.
    pub reverse_pause_s: f64,
    /// Odometry jumps; size = jump length, m.
    pub jump: FaultRate,
    /// Heading kicks; size = degrees.
    pub kick: FaultRate,
    /// Wheel slip, odometry moves while the robot stands; size = metres of false motion.
    pub slip: FaultRate,
    /// Stalls, the robot moves while the odometry stands; size = metres missed.
    pub stall: FaultRate,
}

/// One injected fault, for the record.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct FaultEvent {
    /// Index of the first scan the fault affects.
    pub scan_index: usize,
    /// `reverse`, `jump`, `kick`, `slip` or `stall`.
    pub kind: &'static str,
    /// Its size (metres, or degrees for `kick`).
    pub size: f64,
}

/// What the odometry does at one step of the faulty drive.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum OdometryStep {
    /// Integrates the true motion (with the usual noise).
    Normal,
    /// Integrates the true motion with its direction flipped to forward.
    Reversed,
    /// Does not move.
    Frozen,
    /// Moves by this (robot frame) while the robot stands.
    Slipping(Pose2),
    /// Integrates the true motion, then this extra step (a jump or a kick).
    Glitch(Pose2),
}

impl FaultsConfig {
    /// Checks every rate and size.
    pub fn validate(&self) -> Result<(), SimError> {
        require_non_negative("faults.reverse_pause_s", self.reverse_pause_s)?;
        if self.reverse_pause_s > 3600.0 {
            return Err(SimError::InvalidConfig {
                field: "faults.reverse_pause_s",
                value: self.reverse_pause_s,
                reason: "must be at most 3600 s",
            });
        }
        for (name, f) in self.kinds() {
            let field = |what: &'static str| -> &'static str {
                // Field names for the error message.
                match (name, what) {
                    ("reverse", "rate") => "faults.reverse.per_100m",
                    ("reverse", _) => "faults.reverse.size",
                    ("jump", "rate") => "faults.jump.per_100m",
                    ("jump", _) => "faults.jump.size",
                    ("kick", "rate") => "faults.kick.per_100m",
                    ("kick", _) => "faults.kick.size",
                    ("slip", "rate") => "faults.slip.per_100m",
                    ("slip", _) => "faults.slip.size",
                    ("stall", "rate") => "faults.stall.per_100m",
                    _ => "faults.stall.size",
                }
            };
            require_non_negative(field("rate"), f.per_100m)?;
            require_non_negative(field("size"), f.size[0])?;
            require_non_negative(field("size"), f.size[1])?;
            if f.size[0] > f.size[1] || f.per_100m > 1000.0 {
                return Err(SimError::InvalidConfig {
                    field: field("size"),
                    value: f.size[0],
                    reason: "the smallest size must not exceed the largest, and a rate \
                             must be at most 1000 per 100 m",
                });
            }
        }
        Ok(())
    }

    fn kinds(&self) -> [(&'static str, FaultRate); 5] {
        [
            ("reverse", self.reverse),
            ("jump", self.jump),
            ("kick", self.kick),
            ("slip", self.slip),
            ("stall", self.stall),
        ]
    }

    /// Whether any fault can happen.
    pub fn any(&self) -> bool {
        self.kinds().iter().any(|(_, f)| f.per_100m > 0.0)
    }

    /// The faulty drive: the true poses at scan times (with the manoeuvres the faults add)
    /// and what the odometry does at each step. `step_m` is the distance driven per scan,
    /// `scan_period_s` the time between scans.
    pub(crate) fn inject<R: Rng>(
        &self,
        rng: &mut R,
        truth: &[Pose2],
        step_m: f64,
        scan_period_s: f64,
    ) -> (Vec<Pose2>, Vec<OdometryStep>, Vec<FaultEvent>) {
        let pause_scans = (self.reverse_pause_s / scan_period_s).round() as usize;
        let mut poses = Vec::with_capacity(truth.len());
        let mut steps = Vec::with_capacity(truth.len());
        let mut events = Vec::new();
        let n_per = |m: f64| ((m / step_m.max(1e-6)).round() as usize).max(1);
        let mut frozen_left = 0usize;
        for (k, &pose) in truth.iter().enumerate() {
            let moved = if k > 0 {
                truth[k - 1].between(pose).translation_norm()
            } else {
                0.0
            };
            poses.push(pose);
            steps.push(if frozen_left > 0 {
                frozen_left -= 1;
                OdometryStep::Frozen
            } else {
                OdometryStep::Normal
            });
            if moved < 0.5 * step_m || frozen_left > 0 {
                // Faults strike while driving, one at a time.
                continue;
            }
            for (name, f) in self.kinds() {
                // One draw per kind and step, whether or not it fires, so that the stream
                // stays aligned when a rate changes.
                let fire = rng.gen_bool((f.per_100m * moved / 100.0).clamp(0.0, 1.0));
                let size = rng.gen_range(f.size[0]..=f.size[1]);
                let side: f64 = rng.gen_range(-1.0..1.0);
                if !fire || size <= 0.0 {
                    continue;
                }
                let at = poses.len() - 1;
                match name {
                    "reverse" => {
                        let n = n_per(size);
                        if !straight_behind(truth, k, size) {
                            continue;
                        }
                        for j in 1..=n {
                            poses.push(pose.compose(Pose2::new(
                                -size * j as f64 / n as f64,
                                0.0,
                                0.0,
                            )));
                            steps.push(OdometryStep::Reversed);
                        }
                        let backed = poses[poses.len() - 1];
                        for _ in 0..pause_scans {
                            poses.push(backed);
                            steps.push(OdometryStep::Normal);
                        }
                        for j in 1..=n {
                            poses.push(pose.compose(Pose2::new(
                                -size + size * j as f64 / n as f64,
                                0.0,
                                0.0,
                            )));
                            steps.push(OdometryStep::Normal);
                        }
                    }
                    "jump" => {
                        let a = side * std::f64::consts::PI;
                        if let Some(s) = steps.last_mut() {
                            *s = OdometryStep::Glitch(Pose2::new(
                                size * a.cos(),
                                size * a.sin(),
                                0.0,
                            ));
                        }
                    }
                    "kick" => {
                        if let Some(s) = steps.last_mut() {
                            *s = OdometryStep::Glitch(Pose2::new(
                                0.0,
                                0.0,
                                side.signum() * size.to_radians(),
                            ));
                        }
                    }
                    "slip" => {
                        let n = n_per(size);
                        for _ in 0..n {
                            poses.push(pose);
                            steps.push(OdometryStep::Slipping(Pose2::new(
                                size / n as f64,
                                0.0,
                                0.0,
                            )));
                        }
                    }
                    _ => frozen_left = n_per(size),
                }
                events.push(FaultEvent {
                    scan_index: at,
                    kind: name,
                    size,
                });
                break;
            }
        }
        (poses, steps, events)
    }
}

/// Whether the route's last `size` metres before pose `k` lie on the line behind it (the
/// robot can back up over free space it just drove through).
fn straight_behind(truth: &[Pose2], k: usize, size: f64) -> bool {
    let p = truth[k];
    let mut travelled = 0.0;
    let mut j = k;
    while j > 0 && travelled < size {
        travelled += truth[j - 1].between(truth[j]).translation_norm();
        j -= 1;
        let rel = p.between(truth[j]);
        if rel.y.abs() > 0.05 || rel.x > 0.0 || rel.theta.abs() > 0.05 {
            return false;
        }
    }
    travelled >= size
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    fn straight(n: usize) -> Vec<Pose2> {
        (0..n)
            .map(|i| Pose2::new(i as f64 * 0.1, 0.0, 0.0))
            .collect()
    }

    #[test]
    fn no_faults_leave_the_drive_as_it_is() {
        let t = straight(100);
        let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(1);
        let (poses, steps, events) = FaultsConfig::default().inject(&mut rng, &t, 0.1, 0.2);
        assert_eq!(poses, t);
        assert!(steps.iter().all(|s| *s == OdometryStep::Normal));
        assert!(events.is_empty());
    }

    #[test]
    fn a_reverse_backs_the_robot_up_and_returns_it() {
        let t = straight(200);
        let cfg = FaultsConfig {
            reverse: FaultRate {
                per_100m: 20.0,
                size: [0.5, 0.5],
            },
            ..Default::default()
        };
        let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(3);
        let (poses, steps, events) = cfg.inject(&mut rng, &t, 0.1, 0.2);
        assert!(!events.is_empty());
        let e = events[0];
        assert_eq!(e.kind, "reverse");
        let start = poses[e.scan_index];
        let back = poses[e.scan_index + 5];
        assert!((start.x - back.x - 0.5).abs() < 1e-9, "{start:?} {back:?}");
        assert_eq!(steps[e.scan_index + 1], OdometryStep::Reversed);
        assert_eq!(poses[e.scan_index + 10], start);
        assert_eq!(poses.len(), steps.len());
        assert!(poses.len() >= 200 + 10 * events.len());
        // With a pause of 1 s (5 scans) the robot stands where it backed to, on the
        // odometry's normal (standing) steps, before it drives back.
        let paused = FaultsConfig {
            reverse_pause_s: 1.0,
            ..cfg
        };
        let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(3);
        let (poses, steps, events) = paused.inject(&mut rng, &t, 0.1, 0.2);
        let e = events[0];
        let back = poses[e.scan_index + 5];
        for k in e.scan_index + 6..=e.scan_index + 10 {
            assert_eq!(poses[k], back, "scan {k}");
            assert_eq!(steps[k], OdometryStep::Normal);
        }
        assert_eq!(poses[e.scan_index + 15], start);
        assert!(FaultsConfig {
            reverse_pause_s: -1.0,
            ..cfg
        }
        .validate()
        .is_err());
    }

    #[test]
    fn faults_come_at_about_their_rate_and_the_same_seed_gives_the_same_faults() {
        let t = straight(10_001); // 1 km
        let cfg = FaultsConfig {
            jump: FaultRate {
                per_100m: 2.0,
                size: [0.5, 2.0],
            },
            kick: FaultRate {
                per_100m: 2.0,
                size: [10.0, 45.0],
            },
            ..Default::default()
        };
        let run = |seed| {
            cfg.inject(&mut rand_pcg::Pcg64Mcg::seed_from_u64(seed), &t, 0.1, 0.2)
                .2
        };
        let events = run(5);
        assert_eq!(events, run(5));
        let jumps = events.iter().filter(|e| e.kind == "jump").count();
        let kicks = events.iter().filter(|e| e.kind == "kick").count();
        // 20 expected of each over 1 km.
        assert!((8..=35).contains(&jumps), "{jumps} jumps");
        assert!((8..=35).contains(&kicks), "{kicks} kicks");
        assert!(events
            .iter()
            .all(|e| (e.kind == "jump" && (0.5..=2.0).contains(&e.size))
                || (e.kind == "kick" && (10.0..=45.0).contains(&e.size))));
    }

    #[test]
    fn bad_sizes_are_rejected_with_the_field_name() {
        let cfg = FaultsConfig {
            kick: FaultRate {
                per_100m: 1.0,
                size: [45.0, 10.0],
            },
            ..Default::default()
        };
        let e = cfg.validate().unwrap_err().to_string();
        assert!(e.contains("faults.kick.size"), "{e}");
    }
}
