//! The tiled copy-on-write log-odds occupancy grid.
