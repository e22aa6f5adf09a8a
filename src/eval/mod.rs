//! Evaluation: relations metric, trajectory errors, map quality.

mod distance_transform;
mod relations;

pub use distance_transform::squared_distance_transform;
pub use relations::{
    evaluate_relations, read_relations, EvalError, MeanStd, Relation, RelationsReport,
    DEFAULT_TIME_TOLERANCE_S,
};
