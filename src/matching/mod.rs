//! Scan matching: the likelihood field of a map, the hill-climbing matcher, and the
//! branch-and-bound matcher for wide search windows.

mod branch_and_bound;
pub(crate) mod hill_climb;
mod likelihood_field;
mod prepared_scan;

pub use branch_and_bound::{
    branch_and_bound, branch_and_bound_outside, exhaustive_search, BnbMatch, PrecomputedGrids,
    ScorePatch, SearchWindow,
};
pub use hill_climb::{hill_climb, scan_log_likelihood, scan_score, MatchResult, MatcherConfig};
pub use likelihood_field::{FieldConfig, FieldTile, LikelihoodField};
pub use prepared_scan::PreparedScan;
