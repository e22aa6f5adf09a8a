//! Builds a mapper configuration in code and from TOML, validates it, shows what a bad value
//! and an unknown key are told, and maps a short simulated log with it.
//!
//! ```text
//! cargo run --release --example custom_config
//! ```
//!
//! Every key of the TOML form is a field of [`MapperConfig`] (nested tables for `motion`,
//! `matcher`, `field`, `sensor`, `limits`, `refine`); missing keys keep their defaults and
//! unknown keys are refused.

use gridslam::eval::ate;
use gridslam::filter::{Mapper, MapperConfig};
use gridslam::matching::MatcherConfig;
use gridslam::sim::{office_route, office_world, simulate, Route, SimConfig};
use gridslam::slam::map_scans;
use std::error::Error;
use std::time::Instant;

/// The same settings as [`in_code`], as a user would write them in a file.
const CONFIG_TOML: &str = r#"
particles = 10
seed = 7
max_usable_range_m = 15.0
linear_update_m = 0.5
angular_update_rad = 0.25

[motion]
srr = 0.05
str = 0.05

[matcher]
iterations = 6
beam_skip = 1
"#;

/// Scans of the short log: the first 80 s of the office route.
const SHORT_LOG_SCANS: usize = 400;

/// A configuration built in code: fewer particles, more frequent updates, a 15 m usable
/// range, lighter odometry noise, every second beam for matching.
fn in_code() -> MapperConfig {
    let mut cfg = MapperConfig {
        particles: 10,
        seed: 7,
        max_usable_range_m: 15.0,
        linear_update_m: 0.5,
        angular_update_rad: 0.25,
        matcher: MatcherConfig {
            iterations: 6,
            beam_skip: 1,
            ..MatcherConfig::default()
        },
        ..MapperConfig::default()
    };
    cfg.motion.srr = 0.05;
    cfg.motion.str_ = 0.05;
    cfg
}

fn main() -> Result<(), Box<dyn Error>> {
    // 1. In code, and validated.
    let cfg = in_code();
    cfg.validate()?;
    println!(
        "in code: {} particles, linear update {} m, matcher iterations {}: valid",
        cfg.particles, cfg.linear_update_m, cfg.matcher.iterations
    );

    // 2. From TOML: the same configuration.
    let from_toml: MapperConfig = toml::from_str(CONFIG_TOML)?;
    from_toml.validate()?;
    println!(
        "from TOML: valid, {} the one built in code",
        if from_toml == cfg {
            "identical to"
        } else {
            "DIFFERENT from"
        }
    );

    // 3. What a user is told about a bad value (validation) and an unknown key (parsing).
    let bad = MapperConfig {
        resample_threshold: 1.5,
        ..cfg.clone()
    };
    match bad.validate() {
        Ok(()) => println!("resample_threshold = 1.5 was accepted (unexpected)"),
        Err(e) => println!("resample_threshold = 1.5 -> {e}"),
    }
    match Mapper::new(MapperConfig {
        particles: 0,
        ..cfg.clone()
    }) {
        Ok(_) => println!("particles = 0 was accepted (unexpected)"),
        Err(e) => println!("Mapper::new with particles = 0 -> {e}"),
    }
    match toml::from_str::<MapperConfig>("[matcher]\nlinear_step_m = -0.05\n") {
        Ok(c) => match c.validate() {
            Ok(()) => println!("matcher.linear_step_m = -0.05 was accepted (unexpected)"),
            Err(e) => println!("TOML matcher.linear_step_m = -0.05 -> {e}"),
        },
        Err(e) => println!("TOML matcher.linear_step_m = -0.05 -> parse error: {e}"),
    }
    match toml::from_str::<MapperConfig>("particle = 10\n") {
        Ok(_) => println!("unknown key 'particle' was accepted (unexpected)"),
        Err(e) => println!("TOML with unknown key 'particle' -> {}", e.message()),
    }

    // 4. Map a short simulated log with it and score the trajectory.
    let route = Route::new(office_route())?;
    let mut sim = simulate(&office_world(), &route, &SimConfig::default())?;
    sim.scans.truncate(SHORT_LOG_SCANS);
    sim.truth.truncate(SHORT_LOG_SCANS);
    let t0 = Instant::now();
    let out = map_scans(&sim.scans, &cfg, cfg.resolution_m, &mut |_| {})?;
    let estimate: Vec<_> = sim
        .scans
        .iter()
        .zip(&out.poses)
        .map(|(s, &p)| (s.timestamp_s, p))
        .collect();
    let odometry: Vec<_> = sim
        .scans
        .iter()
        .map(|s| (s.timestamp_s, s.odometry))
        .collect();
    let mapped = ate(&estimate, &sim.truth, 1e-6)?;
    let raw = ate(&odometry, &sim.truth, 1e-6)?;
    println!(
        "mapped {} scans ({} processed) in {:.2} s: ATE rmse {:.4} m (raw odometry {:.4} m); \
         map {} tiles",
        sim.scans.len(),
        out.stats.len(),
        t0.elapsed().as_secs_f64(),
        mapped.rmse_m,
        raw.rmse_m,
        out.map.tile_count()
    );
    println!("effective configuration:\n{}", toml::to_string(&cfg)?);
    Ok(())
}
