//! Scan matching: the likelihood field of a map and the hill-climbing matcher.

mod hill_climb;
mod likelihood_field;
mod prepared_scan;

pub use hill_climb::{hill_climb, scan_log_likelihood, scan_score, MatchResult, MatcherConfig};
pub use likelihood_field::{FieldConfig, FieldTile, LikelihoodField};
pub use prepared_scan::PreparedScan;
