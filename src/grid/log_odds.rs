//! Cell encoding: log-odds of occupancy, with its constants, update and conversions.
//!
//! A cell stores `l = ln(p / (1 - p))` in 16-bit fixed point (`raw / LOG_ODDS_UNITS`). A hit
//! adds `ln(p_hit / (1 - p_hit))`, a miss adds `ln(p_miss / (1 - p_miss))` (negative), and
//! the result is clamped to `[l_min, l_max]` so that a cell can change its mind after enough
//! contrary evidence (Thrun, Burgard, Fox, *Probabilistic Robotics*, 2005, ch. 9).
//!
//! Fixed point halves a tile's memory against `f32` (the log-odds are most of a particle's
//! map), and the updates become exact integer sums. The step, 1/1024, is far below the
//! smallest update the sensor model allows (checked by [`LogOddsConfig::validate`]).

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

/// Fixed-point units per unit of log-odds in a cell.
pub const LOG_ODDS_UNITS: f32 = 1024.0;

/// The largest |log-odds| the sensor model may use: 31, probability 1 − 3·10⁻¹⁴ (a cell
/// holds up to 32767 / 1024 ≈ 32, and a hit or miss is added before the clamp).
pub const MAX_ABS_LOG_ODDS: f64 = 31.0;

/// A log-odds value as a cell stores it (rounded to the nearest step; saturating).
#[inline]
pub fn log_odds_to_raw(l: f32) -> i16 {
    (l * LOG_ODDS_UNITS)
        .round()
        .clamp(-(i16::MAX as f32), i16::MAX as f32) as i16
}

/// The log-odds a stored cell value stands for (exact).
#[inline]
pub fn raw_to_log_odds(raw: i16) -> f32 {
    raw as f32 * (1.0 / LOG_ODDS_UNITS)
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
            if !(v.is_finite() && v > lo && v < hi) {
                return Err(format!("{name} is {v}, must lie in ({lo}, {hi})"));
            }
            // What the cells' fixed point can hold, and an update it does not round away.
            let l = log_odds_from_probability(v);
            if l.abs() > MAX_ABS_LOG_ODDS {
                return Err(format!(
                    "{name} is {v}: its log-odds {l:.1} lie beyond ±{MAX_ABS_LOG_ODDS}, \
                     more than a map cell holds; use a value farther from 0 and 1"
                ));
            }
            if l.abs() * (LOG_ODDS_UNITS as f64) < 1.0 {
                return Err(format!(
                    "{name} is {v}: its log-odds {l:.5} are below a map cell's step \
                     1/{LOG_ODDS_UNITS}; use a value farther from 0.5"
                ));
            }
            Ok(())
        };
        check("hit_probability", self.hit_probability, 0.5, 1.0)?;
        check("miss_probability", self.miss_probability, 0.0, 0.5)?;
        check("min_probability", self.min_probability, 0.0, 0.5)?;
        check("max_probability", self.max_probability, 0.5, 1.0)?;
        Ok(())
    }

    /// The update constants in the cells' fixed point.
    pub fn update(&self) -> LogOddsUpdate {
        let raw = |p: f64| log_odds_to_raw(log_odds_from_probability(p) as f32);
        LogOddsUpdate {
            hit: raw(self.hit_probability),
            miss: raw(self.miss_probability),
            min: raw(self.min_probability),
            max: raw(self.max_probability),
        }
    }
}

/// The update constants in the cells' fixed point (see [`LOG_ODDS_UNITS`]), ready for the
/// per-cell loop.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LogOddsUpdate {
    /// Added on a hit (> 0).
    pub hit: i16,
    /// Added on a miss (< 0).
    pub miss: i16,
    /// Lower clamp.
    pub min: i16,
    /// Upper clamp.
    pub max: i16,
}

impl LogOddsUpdate {
    /// The new value of a cell after a hit.
    #[inline]
    pub fn apply_hit(&self, l: i16) -> i16 {
        (l as i32 + self.hit as i32).min(self.max as i32) as i16
    }

    /// The new value of a cell after a miss.
    #[inline]
    pub fn apply_miss(&self, l: i16) -> i16 {
        (l as i32 + self.miss as i32).max(self.min as i32) as i16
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

/// [`is_occupied`] of a stored cell value.
#[inline]
pub fn is_occupied_raw(raw: i16) -> bool {
    raw > 0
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
        let mut l = 0;
        for _ in 0..100 {
            l = u.apply_hit(l);
        }
        assert_eq!(l, u.max);
        for _ in 0..1000 {
            l = u.apply_miss(l);
        }
        assert_eq!(l, u.min);
        assert!(probability_from_log_odds(raw_to_log_odds(u.max) as f64) < 0.971);
    }

    #[test]
    fn one_hit_outweighs_two_misses_but_not_three() {
        let u = LogOddsConfig::default().update();
        assert!(is_occupied_raw(u.apply_miss(u.apply_miss(u.apply_hit(0)))));
        assert!(!is_occupied_raw(
            u.apply_miss(u.apply_miss(u.apply_miss(u.apply_hit(0))))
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
        // Beyond what a 16-bit cell holds, and too small a step for it.
        let c = LogOddsConfig {
            max_probability: 1.0 - 1e-15,
            ..Default::default()
        };
        assert!(c.validate().unwrap_err().contains("max_probability"));
        let c = LogOddsConfig {
            miss_probability: 0.4999,
            ..Default::default()
        };
        let e = c.validate().unwrap_err();
        assert!(e.contains("miss_probability") && e.contains("step"), "{e}");
    }

    #[test]
    fn stored_values_round_to_the_step_and_saturate() {
        assert_eq!(log_odds_to_raw(0.5), 512);
        assert_eq!(raw_to_log_odds(log_odds_to_raw(-1.25)), -1.25);
        assert_eq!(log_odds_to_raw(1e9), i16::MAX);
        assert_eq!(log_odds_to_raw(-1e9), -i16::MAX);
        assert_eq!(log_odds_to_raw(f32::NAN), 0);
        // The sensor model's extremes fit with a hit or miss to spare.
        let l = (MAX_ABS_LOG_ODDS as f32) * LOG_ODDS_UNITS;
        assert!(2.0 * l > i16::MAX as f32 && l + l < i32::MAX as f32);
    }
}
