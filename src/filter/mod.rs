//! The Rao-Blackwellized particle filter: motion model, particles, resampling and the
//! per-scan step.

mod alignment;
mod config;
mod gaussian_proposal;
mod mapper;
mod motion_model;
mod odometry_bias;
mod particle;
mod resampling;
mod revealed;
mod trajectory;
mod wide_search;

pub use alignment::{axis_alignment, frame_turn, MIN_ENDPOINTS, MIN_TURN_RAD};
pub use config::{ConfigError, MapperConfig, RefineConfig};
pub use gaussian_proposal::{GaussianConfig, GaussianProposal, GaussianSampling, ProposalKind};
pub use mapper::{Mapper, MapperError, StepStats};
pub use motion_model::{MotionModelConfig, MotionPrior};
pub use odometry_bias::{OdometryBias, OdometryBiasEstimate};
pub use particle::Particle;
pub use resampling::{low_variance_resample, neff, normalized_weights};
pub use revealed::{seen_from_last_position, LeaveOutRevealed};
pub use trajectory::Trajectory;
pub use wide_search::{agreement, WideOutcome, WideSearch, WideSearchConfig, WideSearchMode};
