//! The Rao-Blackwellized particle filter: motion model, particles, resampling and the
//! per-scan step.

mod config;
mod mapper;
mod motion_model;
mod particle;
mod resampling;
mod trajectory;

pub use config::{ConfigError, MapperConfig, RefineConfig};
pub use mapper::{Mapper, MapperError, StepStats};
pub use motion_model::MotionModelConfig;
pub use particle::Particle;
pub use resampling::{low_variance_resample, neff, normalized_weights};
pub use trajectory::Trajectory;
