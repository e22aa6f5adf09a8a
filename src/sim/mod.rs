//! A laser and odometry simulator with ground truth.
