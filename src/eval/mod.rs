//! Evaluation: relations metric, trajectory errors, map quality.
