//! Evaluation: relations metric, trajectory errors, map quality.

mod distance_transform;
mod map_quality;
mod relations;
mod trajectory_error;

pub use distance_transform::squared_distance_transform;
pub use map_quality::{evaluate_map, MapQualityOptions, MapQualityReport};
pub use relations::{
    evaluate_relations, read_relations, EvalError, MeanStd, Relation, RelationsReport,
    DEFAULT_TIME_TOLERANCE_S,
};
pub use trajectory_error::{ate, rpe, AteReport, RpeReport};
