//! Cell encoding: log-odds of occupancy, with its constants, update and conversions.
//!
//! A cell stores `l = ln(p / (1 - p))` as `f32`. A hit adds `ln(p_hit / (1 - p_hit))`, a miss
//! adds `ln(p_miss / (1 - p_miss))` (negative), and the result is clamped to
//! `[l_min, l_max]` so that a cell can change its mind after enough contrary evidence
//! (Thrun, Burgard, Fox, *Probabilistic Robotics*, 2005, ch. 9).

use serde::{Deserialize, Serialize};

/// `ln(p / (1 - p))`.
#[inline]
pub fn log_odds_from_probability(p: f64) -> f64 {
    (p / (1.0 - p)).ln()
}

/// `1 / (1 + e^-l)`.
#[inline]
pub fn probability_from_log_odds(l: f64) -> f64 {
    1.0 / (1.0 + (-l).exp())
}

/// Sensor model of the occupancy update, in probabilities.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LogOddsConfig {
    /// Probability that a cell holding a beam endpoint is occupied, in (0.5, 1).
    pub hit_probability: f64,
    /// Probability that a cell a beam passed through is occupied, in (0, 0.5).
    pub miss_probability: f64,
    /// Lower clamp of a cell's occupancy probability, in (0, 0.5).
    pub min_probability: f64,
    /// Upper clamp of a cell's occupancy probability, in (0.5, 1).
    pub max_probability: f64,
}

impl Default for LogOddsConfig {
    fn default() -> Self {
        // One hit outweighs two misses, as GMapping's hits/visits > 0.25 rule roughly does.
        LogOddsConfig {
            hit_probability: 0.7,
            miss_probability: 0.4,
            min_probability: 0.05,
            max_probability: 0.97,
        }
    }
}

impl LogOddsConfig {
    /// Checks the ranges; the error names the field and the allowed range.
    pub fn validate(&self) -> Result<(), String> {
        let check = |name: &str, v: f64, lo: f64, hi: f64| {
            if v.is_finite() && v > lo && v < hi {
                Ok(())
            } else {
                Err(format!("{name} is {v}, must lie in ({lo}, {hi})"))
            }
        };
        check("hit_probability", self.hit_probability, 0.5, 1.0)?;
        check("miss_probability", self.miss_probability, 0.0, 0.5)?;
        check("min_probability", self.min_probability, 0.0, 0.5)?;
        check("max_probability", self.max_probability, 0.5, 1.0)?;
        Ok(())
    }

    /// The update constants in log-odds units.
    pub fn update(&self) -> LogOddsUpdate {
        LogOddsUpdate {
            hit: log_odds_from_probability(self.hit_probability) as f32,
            miss: log_odds_from_probability(self.miss_probability) as f32,
            min: log_odds_from_probability(self.min_probability) as f32,
            max: log_odds_from_probability(self.max_probability) as f32,
        }
    }
}

/// The update constants in log-odds, ready for the per-cell loop.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LogOddsUpdate {
    /// Added on a hit (> 0).
    pub hit: f32,
    /// Added on a miss (< 0).
    pub miss: f32,
    /// Lower clamp.
    pub min: f32,
    /// Upper clamp.
    pub max: f32,
}

impl LogOddsUpdate {
    /// The new value of a cell after a hit.
    #[inline]
    pub fn apply_hit(&self, l: f32) -> f32 {
        (l + self.hit).min(self.max)
    }

    /// The new value of a cell after a miss.
    #[inline]
    pub fn apply_miss(&self, l: f32) -> f32 {
        (l + self.miss).max(self.min)
    }
}

/// A cell counts as occupied (for matching and export) when its log-odds is above this,
/// i.e. its probability is above 0.5.
pub const OCCUPIED_LOG_ODDS: f32 = 0.0;

/// True when a cell with log-odds `l` is occupied.
#[inline]
pub fn is_occupied(l: f32) -> bool {
    l > OCCUPIED_LOG_ODDS
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn probability_and_log_odds_round_trip() {
        for p in [0.01, 0.2, 0.5, 0.7, 0.99] {
            assert!((probability_from_log_odds(log_odds_from_probability(p)) - p).abs() < 1e-12);
        }
        assert_eq!(log_odds_from_probability(0.5), 0.0);
    }

    #[test]
    fn updates_are_clamped() {
        let u = LogOddsConfig::default().update();
        let mut l = 0.0;
        for _ in 0..100 {
            l = u.apply_hit(l);
        }
        assert_eq!(l, u.max);
        for _ in 0..1000 {
            l = u.apply_miss(l);
        }
        assert_eq!(l, u.min);
        assert!(probability_from_log_odds(u.max as f64) < 0.971);
    }

    #[test]
    fn one_hit_outweighs_two_misses_but_not_three() {
        let u = LogOddsConfig::default().update();
        assert!(is_occupied(u.apply_miss(u.apply_miss(u.apply_hit(0.0)))));
        assert!(!is_occupied(
            u.apply_miss(u.apply_miss(u.apply_miss(u.apply_hit(0.0))))
        ));
    }

    #[test]
    fn out_of_range_probabilities_are_rejected_by_name() {
        let c = LogOddsConfig {
            hit_probability: 0.4,
            ..Default::default()
        };
        assert!(c.validate().unwrap_err().contains("hit_probability"));
        assert!(LogOddsConfig::default().validate().is_ok());
    }
}
