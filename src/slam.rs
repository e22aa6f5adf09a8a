//! The whole mapping job on a sequence of scans: run the particle filter, give every scan
//! a pose, refine the poses against the final map, render the final map, and check every
//! scan against it ([`crate::check`]).

use crate::backend::{close_loops, BackendError, BackendOutput, SensorSettings};
use crate::check::{check_map, CheckError, CheckReport, ScanChecker};
use crate::export::StampedPose;
use crate::filter::{Mapper, MapperConfig, MapperError, OdometryBiasEstimate, StepStats};
use crate::geometry::{wrap_angle, Pose2};
use crate::grid::TiledGrid;
use crate::log::{LogError, Scan, Scans};
use crate::matching::{hill_climb, LikelihoodField, PreparedScan};
use crate::render::{render_map, render_scans, MapRenderer, RenderConfig, RenderError};
use nalgebra::Matrix3;
use rayon::prelude::*;
use std::collections::HashMap;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

/// Errors of a mapping run.
#[derive(Debug, thiserror::Error)]
pub enum SlamError {
    /// The filter failed.
    #[error(transparent)]
    Mapper(#[from] MapperError),
    /// Rendering failed.
    #[error(transparent)]
    Render(#[from] RenderError),
    /// The map check failed.
    #[error(transparent)]
    Check(#[from] CheckError),
    /// The back end failed.
    #[error(transparent)]
    Backend(#[from] BackendError),
    /// Reading the log again for a later pass failed (boxed: it is large, and rare).
    #[error(transparent)]
    Log(Box<LogError>),
    /// No scans were given.
    #[error("no scans to map")]
    NoScans,
    /// The run was cancelled (e.g. Ctrl-C) before it finished.
    #[error("cancelled after {0} scans")]
    Cancelled(usize),
}

impl From<LogError> for SlamError {
    fn from(e: LogError) -> Self {
        SlamError::Log(Box::new(e))
    }
}

/// What a mapping run produced.
#[derive(Debug)]
pub struct SlamOutput {
    /// One pose per scan, in scan order.
    pub poses: Vec<Pose2>,
    /// Poses of the best particle at the processed scans: `(scan index, pose)`.
    pub processed: Vec<(usize, Pose2)>,
    /// What the back end did (`None` when it is off); its optimised processed poses are
    /// what the refinement started from.
    pub backend: Option<BackendOutput>,
    /// Per processed scan statistics.
    pub stats: Vec<StepStats>,
    /// The final map rendered from `poses` at the map resolution.
    pub map: TiledGrid,
    /// Odometry steps replaced by no motion.
    pub odometry_glitches: usize,
    /// Every scan checked against `map` (`None` when the check is off).
    pub check: Option<CheckReport>,
    /// Where the time went.
    pub timings: Timings,
    /// The angle the filter's map frame was turned by from the odometry frame
    /// ([`Mapper::frame_rotation_rad`]); `poses`, `processed` and `map` are turned back,
    /// the back end's own `processed` poses (in `backend`) stay in the filter's frame.
    pub frame_rotation_rad: f64,
    /// The odometry's systematic error the filter learnt by the end of the log
    /// ([`Mapper::odometry_bias`]).
    pub odometry_bias: OdometryBiasEstimate,
}

impl SlamOutput {
    /// Every scan's pose stamped with the scan's (ipc) timestamp, in log order: the
    /// trajectory a TUM file holds. `scans` are the scans that were mapped.
    pub fn stamped_poses(&self, scans: &[Scan]) -> Vec<StampedPose> {
        self.stamped_at(Scans::Memory(scans))
    }

    /// [`SlamOutput::stamped_poses`] of any [`Scans`].
    pub fn stamped_at(&self, scans: Scans<'_>) -> Vec<StampedPose> {
        scans
            .timestamps()
            .into_iter()
            .zip(&self.poses)
            .map(|(timestamp_s, &pose)| StampedPose { timestamp_s, pose })
            .collect()
    }

    /// The largest memory all particles' maps held at once (from the steps where it was
    /// measured), bytes.
    pub fn peak_map_bytes(&self) -> u64 {
        self.stats
            .iter()
            .filter_map(|s| s.map_bytes)
            .max()
            .unwrap_or(0)
    }
}

/// Wall time of the phases of a run, seconds.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct Timings {
    /// The particle filter over all scans.
    pub filter_s: f64,
    /// The back end (submaps, loop closures, optimisation, and the render of the
    /// optimised map the refinement matches against).
    pub backend_s: f64,
    /// Refinement of every scan's pose.
    pub refine_s: f64,
    /// Rendering the final map.
    pub render_s: f64,
    /// Checking every scan against the final map.
    pub check_s: f64,
}

/// Pose of every scan from the processed poses, two ways. A processed scan gets its pose
/// in both. A skipped scan after processed scan `j` gets
/// - (first) `j`'s pose composed with the odometry since `j` (GMapping's behaviour), and
/// - (second) that plus the share `(k - j) / (n - j)` of the correction the filter applied
///   at the next processed scan `n` (the difference between `n`'s pose and where the
///   odometry from `j` put it).
///
/// When the odometry drifted or reversed between `j` and `n`, the second follows the
/// scans; when it jumped once, the first is right up to the jump. The refinement tries
/// both. Scans after the last processed one follow the odometry in both. `odometry` is
/// every scan's odometry pose.
pub fn poses_from_odometry(
    odometry: &[Pose2],
    processed: &[(usize, Pose2)],
) -> (Vec<Pose2>, Vec<Pose2>) {
    let mut by_odometry = Vec::with_capacity(odometry.len());
    let mut interpolated = Vec::with_capacity(odometry.len());
    let mut next = 0;
    let mut anchor: Option<(usize, Pose2)> = None;
    for (k, &scan_odometry) in odometry.iter().enumerate() {
        while next < processed.len() && processed[next].0 <= k {
            anchor = Some(processed[next]);
            next += 1;
        }
        let (odo, interp) = match anchor {
            Some((j, p)) => {
                let odo = p.compose(odometry[j].between(scan_odometry));
                let interp = match processed.get(next) {
                    Some(&(n, pn)) if k > j => {
                        let predicted = p.compose(odometry[j].between(odometry[n]));
                        let share = (k - j) as f64 / (n - j) as f64;
                        Pose2::new(
                            odo.x + share * (pn.x - predicted.x),
                            odo.y + share * (pn.y - predicted.y),
                            odo.theta + share * wrap_angle(pn.theta - predicted.theta),
                        )
                    }
                    _ => odo,
                };
                (odo, interp)
            }
            None => (scan_odometry, scan_odometry),
        };
        by_odometry.push(odo);
        interpolated.push(interp);
    }
    (by_odometry, interpolated)
}

/// Starting points closer than this (metres, radians) are climbed from once.
const SAME_START: (f64, f64) = (0.02, 0.01);

/// Matches every scan against `grid`'s likelihood field, starting at `poses[i]`; where
/// `alternatives[i]` is a different start (see [`poses_from_odometry`]), from both, keeping
/// the better match.
pub fn refine_poses(
    scans: &[Scan],
    poses: &[Pose2],
    alternatives: &[Pose2],
    grid: &TiledGrid,
    cfg: &MapperConfig,
) -> Vec<Pose2> {
    let field = LikelihoodField::from_grid(grid, &cfg.field);
    refine_on_field(scans, poses, alternatives, &field, cfg)
}

/// [`refine_poses`] against a field already built (the refinement of a log read run by
/// run builds it once).
fn refine_on_field(
    scans: &[Scan],
    poses: &[Pose2],
    alternatives: &[Pose2],
    field: &LikelihoodField,
    cfg: &MapperConfig,
) -> Vec<Pose2> {
    scans
        .par_iter()
        .zip(poses.par_iter().zip(alternatives.par_iter()))
        .map(|(scan, (&start, &alt))| {
            let prepared = PreparedScan::new(scan, cfg.max_usable_range_m, cfg.matcher.beam_skip);
            let m = hill_climb(field, start, &prepared.hits, &cfg.matcher);
            let d = start.between(alt);
            if d.translation_norm() < SAME_START.0 && d.theta.abs() < SAME_START.1 {
                return m.pose;
            }
            // The second start lies within the climb's first step of the match found:
            // a climb from there would begin where this one ended. (On Intel this skips
            // two climbs in three of the second starts; 94 % of those end on the same
            // pose to 5 mm.)
            let e = m.pose.between(alt);
            if e.x.abs() < cfg.matcher.linear_step_m
                && e.y.abs() < cfg.matcher.linear_step_m
                && e.theta.abs() < cfg.matcher.angular_step_rad
            {
                return m.pose;
            }
            let a = hill_climb(field, alt, &prepared.hits, &cfg.matcher);
            if a.score > m.score {
                a.pose
            } else {
                m.pose
            }
        })
        .collect()
}

/// The check of a given trajectory (another run's, another mapper's): the map `poses`
/// imply, rendered as [`map_scans`] renders its final map, and every scan checked
/// against it.
pub fn check_trajectory(
    scans: &[Scan],
    poses: &[Pose2],
    cfg: &MapperConfig,
    map_resolution_m: f64,
) -> Result<(TiledGrid, CheckReport), SlamError> {
    let map = render_map(
        scans,
        poses,
        &RenderConfig::of_mapper(cfg, map_resolution_m),
    )?;
    let report = check_map(scans, poses, &map, cfg.max_usable_range_m, &cfg.check)?;
    Ok((map, report))
}

/// Runs the mapper over `scans` and produces a pose for every scan and the final map at
/// `map_resolution_m`. `progress` is called with the number of scans done.
pub fn map_scans(
    scans: &[Scan],
    cfg: &MapperConfig,
    map_resolution_m: f64,
    progress: &mut dyn FnMut(usize),
) -> Result<SlamOutput, SlamError> {
    map_scans_cancellable(
        scans,
        cfg,
        map_resolution_m,
        progress,
        &AtomicBool::new(false),
    )
}

/// [`map_scans`] that stops with [`SlamError::Cancelled`] soon after `cancel` is set.
pub fn map_scans_cancellable(
    scans: &[Scan],
    cfg: &MapperConfig,
    map_resolution_m: f64,
    progress: &mut dyn FnMut(usize),
    cancel: &AtomicBool,
) -> Result<SlamOutput, SlamError> {
    map_log_cancellable(
        Scans::Memory(scans),
        cfg,
        map_resolution_m,
        progress,
        cancel,
    )
}

/// [`map_scans_cancellable`] on scans in memory or on a log file read again for each pass:
/// the filter's pass (which keeps the processed scans the back end needs), one pass per
/// refinement pass (each refines the scans and renders the next map from them as they
/// come) and one for the check. From a file, memory holds the maps and a few bytes per
/// scan, not the ranges; both give the same result.
pub fn map_log_cancellable(
    scans: Scans<'_>,
    cfg: &MapperConfig,
    map_resolution_m: f64,
    progress: &mut dyn FnMut(usize),
    cancel: &AtomicBool,
) -> Result<SlamOutput, SlamError> {
    if scans.is_empty() {
        return Err(SlamError::NoScans);
    }
    let n = scans.len();
    let mut timings = Timings::default();
    let t0 = Instant::now();
    let mut mapper = Mapper::new(cfg.clone())?;
    // The best particle's trajectory holds every processed scan, so `kept` lines up with it.
    let keep = cfg.backend.enabled && scans.is_file();
    let mut kept: Vec<Scan> = Vec::new();
    scans.for_each_chunk(&mut |first, chunk: &[Scan]| -> Result<(), SlamError> {
        for (k, scan) in chunk.iter().enumerate() {
            if cancel.load(Ordering::Relaxed) {
                return Err(SlamError::Cancelled(first + k));
            }
            if mapper.process(scan)?.is_some() && keep {
                kept.push(scan.clone());
            }
            progress(first + k + 1);
        }
        Ok(())
    })?;
    let stats = mapper.stats().to_vec();
    let odometry_glitches = mapper.odometry_glitches();
    let frame_rotation_rad = mapper.frame_rotation_rad();
    let odometry_bias = mapper.odometry_bias();
    // From the filter's frame back to the odometry's, for the outputs.
    let to_odometry = |p: Pose2| Pose2::new(0.0, 0.0, -frame_rotation_rad).compose(p);
    let best = mapper.into_best().ok_or(SlamError::NoScans)?;
    let processed = best.trajectory.to_vec();
    let odometry = scans.odometry();
    let (mut by_odometry, mut poses) = poses_from_odometry(&odometry, &processed);
    timings.filter_s = t0.elapsed().as_secs_f64();
    let render_cfg = |resolution_m| RenderConfig::of_mapper(cfg, resolution_m);
    // Back end: optimise the processed poses over loop closures; the skipped scans follow
    // their processed neighbours, and the refinement matches against the optimised map.
    let t_backend = Instant::now();
    let mut grid = best.grid;
    let backend = if cfg.backend.enabled {
        let node_scans: Vec<&Scan> = match scans {
            Scans::Memory(s) => processed.iter().map(|&(i, _)| &s[i]).collect(),
            Scans::File(_) => kept.iter().collect(),
        };
        let settings = SensorSettings::of_mapper(cfg);
        // Each node's step in the filter, by scan.
        let step_at: HashMap<usize, &StepStats> = stats.iter().map(|s| (s.scan_index, s)).collect();
        let at_node = |i: &usize| step_at.get(i).copied();
        // A node is blind where most particles' matches were: the scan saw nothing.
        let blind: Vec<bool> = processed
            .iter()
            .map(|(i, _)| at_node(i).is_some_and(|s| 2 * s.blind_particles >= cfg.particles))
            .collect();
        // Symmetric, so reading the rows as columns (nalgebra's `From`) is the same.
        let step_covariance: Vec<Option<Matrix3<f64>>> = processed
            .iter()
            .map(|(i, _)| Some(Matrix3::from(at_node(i)?.step_covariance?)))
            .collect();
        let out = close_loops(
            &node_scans,
            &processed,
            &blind,
            &step_covariance,
            &cfg.backend,
            &settings,
        )?;
        if out.changed {
            (by_odometry, poses) = poses_from_odometry(&odometry, &out.processed);
            if cfg.refine.enabled {
                // The particle's map again, but at the optimised poses: the processed
                // scans only (the skipped ones are not matched yet and would blur it).
                let processed_scans = out
                    .processed
                    .iter()
                    .zip(&node_scans)
                    .map(|(&(i, p), &s)| (i, s, p));
                grid = render_scans(processed_scans, &render_cfg(cfg.resolution_m))?;
            }
        }
        Some(out)
    } else {
        None
    };
    drop(kept);
    drop(odometry);
    timings.backend_s = t_backend.elapsed().as_secs_f64();
    // Refinement: each pass matches every scan against `grid` and renders the next map
    // from the refined poses, at the matching resolution, or the map's after the last.
    let t1 = Instant::now();
    let mut render_s = 0.0;
    let passes = if cfg.refine.enabled {
        cfg.refine.passes.max(1)
    } else {
        0
    };
    let mut map = None;
    for pass in 0..passes {
        if cancel.load(Ordering::Relaxed) {
            return Err(SlamError::Cancelled(n));
        }
        let last = pass + 1 == passes;
        let field = LikelihoodField::from_grid(&grid, &cfg.field);
        let resolution_m = if last {
            map_resolution_m
        } else {
            cfg.resolution_m
        };
        let mut next = MapRenderer::new(&render_cfg(resolution_m))?;
        let mut refined = Vec::with_capacity(n);
        scans.for_each_chunk(&mut |first, chunk: &[Scan]| -> Result<(), SlamError> {
            let run = first..first + chunk.len();
            // The first pass also tries the odometry-only starts; later passes start from
            // the refined poses alone.
            let alternatives = if pass == 0 { &by_odometry } else { &poses };
            let part = refine_on_field(chunk, &poses[run.clone()], &alternatives[run], &field, cfg);
            let t = Instant::now();
            next.insert_all(
                chunk
                    .iter()
                    .zip(&part)
                    .enumerate()
                    .map(|(k, (scan, &pose))| {
                        // The last pass renders the map in the odometry's frame.
                        (first + k, scan, if last { to_odometry(pose) } else { pose })
                    }),
            )?;
            render_s += t.elapsed().as_secs_f64();
            refined.extend(part);
            Ok(())
        })?;
        poses = refined;
        if last {
            map = Some(next.finish());
        } else {
            grid = next.finish();
        }
    }
    drop(grid);
    for p in poses.iter_mut() {
        *p = to_odometry(*p);
    }
    timings.refine_s = t1.elapsed().as_secs_f64() - render_s;
    let t2 = Instant::now();
    let map = match map {
        Some(m) => m,
        None => {
            let mut renderer = MapRenderer::new(&render_cfg(map_resolution_m))?;
            scans.for_each_chunk(&mut |first, chunk: &[Scan]| -> Result<(), SlamError> {
                let run = &poses[first..first + chunk.len()];
                renderer.insert_all(
                    chunk
                        .iter()
                        .zip(run)
                        .enumerate()
                        .map(|(k, (scan, &pose))| (first + k, scan, pose)),
                )?;
                Ok(())
            })?;
            renderer.finish()
        }
    };
    timings.render_s = render_s + t2.elapsed().as_secs_f64();
    let t3 = Instant::now();
    let check = if cfg.check.enabled {
        let mut checker = ScanChecker::new(&map, cfg.max_usable_range_m, &cfg.check);
        scans.for_each_chunk(&mut |first, chunk: &[Scan]| -> Result<(), SlamError> {
            checker.add(chunk, &poses[first..first + chunk.len()]);
            Ok(())
        })?;
        Some(checker.finish(&scans.timestamps(), &poses, &cfg.check)?)
    } else {
        None
    };
    timings.check_s = t3.elapsed().as_secs_f64();
    Ok(SlamOutput {
        check,
        timings,
        poses,
        processed: processed
            .into_iter()
            .map(|(i, p)| (i, to_odometry(p)))
            .collect(),
        backend,
        stats,
        map,
        odometry_glitches,
        frame_rotation_rad,
        odometry_bias,
    })
}
