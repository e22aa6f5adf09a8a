//! The whole mapping job on a sequence of scans: run the particle filter, give every scan
//! a pose, refine the poses against the final map, render the final map, and check every
//! scan against it ([`crate::check`]).

use crate::backend::{close_loops, BackendError, BackendOutput, SensorSettings};
use crate::check::{check_map, CheckError, CheckReport, ScanChecker};
use crate::export::StampedPose;
use crate::filter::{
    Mapper, MapperConfig, MapperError, MotionModelConfig, OdometryBiasEstimate, StepStats,
};
use crate::geometry::{wrap_angle, Pose2};
use crate::grid::TiledGrid;
use crate::log::{decimated_scans, LogError, Scan, Scans};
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

/// Where the refinement of every scan starts: the processed scans at their poses, the
/// skipped ones three ways (see [`refinement_starts`]).
#[derive(Debug, Clone, PartialEq)]
pub struct RefinementStarts {
    /// The last processed pose composed with the odometry since (GMapping's pose of a
    /// skipped scan).
    pub by_odometry: Vec<Pose2>,
    /// That plus the correction at the next processed scan shared out by scan count.
    pub by_scans: Vec<Pose2>,
    /// That plus the correction shared out by the odometry's motion.
    pub by_motion: Vec<Pose2>,
}

impl RefinementStarts {
    /// The starts after the first: the climbs try them where they differ.
    fn alternatives(&self) -> [&[Pose2]; 2] {
        [&self.by_odometry, &self.by_motion]
    }
}

/// Pose of every scan from the processed poses, three ways. A processed scan gets its pose
/// in all three. A skipped scan `k` after processed scan `j` gets
/// - `by_odometry`: `j`'s pose composed with the odometry since `j` (GMapping's behaviour);
/// - `by_scans`: that plus the share `(k - j) / (n - j)` of the correction the filter
///   applied at the next processed scan `n` (the difference between `n`'s pose and where
///   the odometry from `j` put it);
/// - `by_motion`: that plus the share of the correction that the odometry's motion from
///   `j` to `k` holds of its motion from `j` to `n`: for the position, of the distance it
///   logged; for the heading, of its heading noise in the motion model (`stt·|dθ| +
///   srt·|d|` over the scans' steps). Where it logged no motion, the share of the scans.
///
/// Each is right for one way odometry fails. When it jumped once, `by_odometry` is right up
/// to the jump. When it stood while the robot moved (a stall), the missing motion is spread
/// over time, as `by_scans` spreads it. When it logged the wrong motion (backing up logged
/// as forward, slip, a wrong scale), the error lies where it moved and not where it stood
/// or turned in place, as in `by_motion`. The refinement tries them all. Scans after the
/// last processed one follow the odometry in all three. `odometry` is every scan's
/// odometry pose.
pub fn refinement_starts(
    odometry: &[Pose2],
    processed: &[(usize, Pose2)],
    motion: &MotionModelConfig,
) -> RefinementStarts {
    // How far the odometry moved and how much heading noise it gathered up to each scan.
    let mut travelled = Vec::with_capacity(odometry.len());
    let mut total = (0.0, 0.0);
    for (k, &o) in odometry.iter().enumerate() {
        if let Some(&previous) = k.checked_sub(1).and_then(|p| odometry.get(p)) {
            let step = previous.between(o);
            let heading_sigma = motion.sigmas(step).2;
            if step.translation_norm().is_finite() && heading_sigma.is_finite() {
                total.0 += step.translation_norm();
                total.1 += heading_sigma;
            }
        }
        travelled.push(total);
    }
    let by_scans = |k: usize, j: usize, n: usize| (k - j) as f64 / (n - j) as f64;
    let by_motion = |k: usize, j: usize, n: usize, part: fn((f64, f64)) -> f64| {
        let whole = part(travelled[n]) - part(travelled[j]);
        if whole > 1e-9 {
            (part(travelled[k]) - part(travelled[j])) / whole
        } else {
            by_scans(k, j, n)
        }
    };
    let mut starts = RefinementStarts {
        by_odometry: Vec::with_capacity(odometry.len()),
        by_scans: Vec::with_capacity(odometry.len()),
        by_motion: Vec::with_capacity(odometry.len()),
    };
    let mut next = 0;
    let mut anchor: Option<(usize, Pose2)> = None;
    for (k, &scan_odometry) in odometry.iter().enumerate() {
        while next < processed.len() && processed[next].0 <= k {
            anchor = Some(processed[next]);
            next += 1;
        }
        let Some((j, p)) = anchor else {
            starts.by_odometry.push(scan_odometry);
            starts.by_scans.push(scan_odometry);
            starts.by_motion.push(scan_odometry);
            continue;
        };
        let odo = p.compose(odometry[j].between(scan_odometry));
        let (scans_share, motion_share) = match processed.get(next) {
            Some(&(n, pn)) if k > j && n < odometry.len() => {
                let predicted = p.compose(odometry[j].between(odometry[n]));
                let correction = Pose2::new(
                    pn.x - predicted.x,
                    pn.y - predicted.y,
                    wrap_angle(pn.theta - predicted.theta),
                );
                let shared = |position: f64, heading: f64| {
                    Pose2::new(
                        odo.x + position * correction.x,
                        odo.y + position * correction.y,
                        odo.theta + heading * correction.theta,
                    )
                };
                let s = by_scans(k, j, n);
                (
                    shared(s, s),
                    shared(by_motion(k, j, n, |t| t.0), by_motion(k, j, n, |t| t.1)),
                )
            }
            _ => (odo, odo),
        };
        starts.by_odometry.push(odo);
        starts.by_scans.push(scans_share);
        starts.by_motion.push(motion_share);
    }
    starts
}

/// Starting points closer than this (metres, radians) are climbed from once.
const SAME_START: (f64, f64) = (0.02, 0.01);

/// Matches every scan against `grid`'s likelihood field, starting at `poses[i]` and at
/// each `alternatives[a][i]` that is a different start (see [`refinement_starts`]),
/// keeping the best match.
pub fn refine_poses(
    scans: &[Scan],
    poses: &[Pose2],
    alternatives: &[&[Pose2]],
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
    alternatives: &[&[Pose2]],
    field: &LikelihoodField,
    cfg: &MapperConfig,
) -> Vec<Pose2> {
    let near = |a: Pose2, b: Pose2, (linear, angular): (f64, f64)| {
        let d = a.between(b);
        d.x.abs() < linear && d.y.abs() < linear && d.theta.abs() < angular
    };
    let first_step = (cfg.matcher.linear_step_m, cfg.matcher.angular_step_rad);
    scans
        .par_iter()
        .zip(poses.par_iter())
        .enumerate()
        .map(|(i, (scan, &start))| {
            let prepared = PreparedScan::new(scan, cfg.max_usable_range_m, cfg.matcher.beam_skip);
            let mut best = hill_climb(field, start, &prepared.hits, &cfg.matcher);
            let mut tried = vec![start];
            for alt in alternatives.iter().filter_map(|a| a.get(i).copied()) {
                let same = |t: &Pose2| {
                    let d = t.between(alt);
                    d.translation_norm() < SAME_START.0 && d.theta.abs() < SAME_START.1
                };
                // A start within the climb's first step of the best match would begin
                // where that climb ended. (On Intel this skips two in three of the
                // odometry's starts; 94 % of those end on the same pose to 5 mm.)
                if tried.iter().any(same) || near(best.pose, alt, first_step) {
                    continue;
                }
                tried.push(alt);
                let m = hill_climb(field, alt, &prepared.hits, &cfg.matcher);
                if m.score > best.score {
                    best = m;
                }
            }
            best.pose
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
    // The beams a mapping run would have used (`min_beam_spacing_deg`).
    let decimated = decimated_scans(scans, cfg.min_beam_spacing_rad());
    let scans = decimated.as_deref().unwrap_or(scans);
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
///
/// Every stage sees each scan with the beams [`MapperConfig::min_beam_spacing_deg`] keeps
/// ([`Scan::decimated`]), the same in memory and from a file.
pub fn map_log_cancellable(
    scans: Scans<'_>,
    cfg: &MapperConfig,
    map_resolution_m: f64,
    progress: &mut dyn FnMut(usize),
    cancel: &AtomicBool,
) -> Result<SlamOutput, SlamError> {
    let spacing_rad = cfg.min_beam_spacing_rad();
    match scans {
        Scans::Memory(s) => match decimated_scans(s, spacing_rad) {
            Some(kept) => map_passes(
                Scans::Memory(&kept),
                cfg,
                map_resolution_m,
                progress,
                cancel,
            ),
            None => map_passes(scans, cfg, map_resolution_m, progress, cancel),
        },
        Scans::File(f) if spacing_rad > 0.0 => {
            let f = f.decimating(spacing_rad);
            map_passes(Scans::File(&f), cfg, map_resolution_m, progress, cancel)
        }
        _ => map_passes(scans, cfg, map_resolution_m, progress, cancel),
    }
}

/// [`map_log_cancellable`] on scans already decimated.
fn map_passes(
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
    let mut starts = refinement_starts(&odometry, &processed, &cfg.motion);
    // The share by scan count is the first start (and the poses without refinement).
    let mut poses = std::mem::take(&mut starts.by_scans);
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
            starts = refinement_starts(&odometry, &out.processed, &cfg.motion);
            poses = std::mem::take(&mut starts.by_scans);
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
            // The first pass also tries the other starts; later passes start from the
            // refined poses alone.
            let alternatives = starts.alternatives().map(|a| &a[run.clone()]);
            let alternatives: &[&[Pose2]] = if pass == 0 { &alternatives } else { &[] };
            let part = refine_on_field(chunk, &poses[run], alternatives, &field, cfg);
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

#[cfg(test)]
mod tests {
    use super::*;

    /// Odometry along x: `steps[i]` metres between scan `i` and `i + 1`.
    fn odometry_along_x(steps: &[f64]) -> Vec<Pose2> {
        let mut x = 0.0;
        let mut out = vec![Pose2::new(0.0, 0.0, 0.0)];
        for s in steps {
            x += s;
            out.push(Pose2::new(x, 0.0, 0.0));
        }
        out
    }

    #[test]
    fn a_correction_is_spread_where_the_odometry_moved_not_where_it_stood() {
        // The robot backs up 0.4 m over four scans and then stands for four more, while
        // the odometry logs the backing as forward: the filter puts the next processed
        // scan 0.8 m behind where the odometry said.
        let odometry = odometry_along_x(&[0.1, 0.1, 0.1, 0.1, 0.0, 0.0, 0.0, 0.0]);
        let processed = [
            (0, Pose2::new(0.0, 0.0, 0.0)),
            (8, Pose2::new(-0.4, 0.0, 0.0)),
        ];
        let starts = refinement_starts(&odometry, &processed, &MotionModelConfig::default());
        let (by_odometry, interpolated) = (starts.by_odometry, starts.by_motion);
        let truth = [0.0, -0.1, -0.2, -0.3, -0.4, -0.4, -0.4, -0.4, -0.4];
        for (k, &x) in truth.iter().enumerate() {
            assert!(
                (interpolated[k].x - x).abs() < 1e-9,
                "scan {k}: {} against {x}",
                interpolated[k].x
            );
            assert!(interpolated[k].y.abs() < 1e-12 && interpolated[k].theta.abs() < 1e-12);
        }
        // (By the share of the scans, scan 4 would start at 0.4 - 0.8 / 2 = 0, 0.4 m off.)
        // The first start follows the odometry.
        assert!((by_odometry[4].x - 0.4).abs() < 1e-9);
    }

    #[test]
    fn a_heading_correction_follows_the_turn_and_an_odometry_that_stood_spreads_by_scan() {
        // Turning in place over the last two of four steps; the filter corrects the heading
        // by 0.2 rad: the position stays, the heading's correction lies on the turn.
        let odometry = [
            Pose2::new(0.0, 0.0, 0.0),
            Pose2::new(0.0, 0.0, 0.0),
            Pose2::new(0.0, 0.0, 0.0),
            Pose2::new(0.0, 0.0, 0.5),
            Pose2::new(0.0, 0.0, 1.0),
        ];
        let processed = [
            (0, Pose2::new(0.0, 0.0, 0.0)),
            (4, Pose2::new(0.0, 0.0, 1.2)),
        ];
        let motion = MotionModelConfig::default();
        let interpolated = refinement_starts(&odometry, &processed, &motion).by_motion;
        let heading = [0.0, 0.0, 0.0, 0.6, 1.2];
        for (k, &t) in heading.iter().enumerate() {
            assert!(
                (interpolated[k].theta - t).abs() < 1e-9,
                "scan {k}: {}",
                interpolated[k].theta
            );
        }
        // An odometry that logged nothing while the robot moved 0.3 m: by scan.
        let odometry = vec![Pose2::new(0.0, 0.0, 0.0); 4];
        let processed = [
            (0, Pose2::new(0.0, 0.0, 0.0)),
            (3, Pose2::new(0.3, 0.0, 0.0)),
        ];
        let starts = refinement_starts(&odometry, &processed, &motion);
        assert_eq!(starts.by_motion, starts.by_scans);
        let interpolated = starts.by_motion;
        for (k, p) in interpolated.iter().enumerate() {
            assert!((p.x - 0.1 * k as f64).abs() < 1e-9, "scan {k}: {}", p.x);
        }
    }
}
