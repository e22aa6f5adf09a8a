//! The wide-window match: when the odometry is wrong by more than the hill climb can
//! recover (a robot backing up logged as driving forward, a jump, a heading kick), a
//! branch-and-bound search over a window of metres and tens of degrees around the
//! prediction finds where the scan fits the map (Olson, "Real-time correlative scan
//! matching", ICRA 2009; Hess et al., ICRA 2016, sec. V).
//!
//! **When it runs** (`mode = "auto"`): the best particle's scan is hill-climbed from its
//! noise-free prediction (its last pose and the odometry step: the search tests the
//! odometry, not the motion sample's noise) first; if the match's *agreement* (mean likelihood-field value over the beams
//! whose endpoints fall in observed cells) is below `trigger_ratio` times the median
//! agreement of the last `history` processed scans, the local match is poor against what
//! this log normally achieves, and the wide search runs. It also runs when the local match
//! is below `accept_ratio` times the median (not as good as usual, though not poor) and a
//! climb from one of the odometry's usual failures does reach it: the step's translation
//! reversed (a robot backing up logged as driving forward), not driven (wheels slipping)
//! or driven twice (an encoder stalling for part of the step). In a corridor such an
//! error moves the scan along the walls, most beams still agree, and the agreement drops
//! to 0.75-0.85 of the usual only (`maps/faults` made with other simulator seeds); the
//! three climbs cost a fraction of one search and run only below `accept_ratio`. As the
//! drop is milder, the evidence asked of the result is stronger: a match found this way
//! must beat the local one by `probe_gain_mads` times the median absolute deviation of
//! the recent agreements, not by `min_gain`.
//! `mode = "always"` runs it at every processed scan, `"off"` never.
//!
//! **The window** is `max(linear_window_m, step_factor · s)` in x and y, where `s` is the
//! odometry's path since the last processed scan (a jump of up to `linear_window_m`;
//! odometry that has the direction wrong is off by twice the path: `step_factor = 2`), and
//! `angular_window_rad` in heading.
//!
//! **What it changes.** The wide match is refined by the hill climb and taken only if its
//! agreement beats the local match's by `min_gain`, with at least half of the local match's
//! overlap with the observed map (so that a scan pushed into unknown space, where nothing
//! contradicts it, does not win). Agreement counts only observed cells because an endpoint
//! beyond the map's frontier says nothing either way; counting it as a miss would favour
//! poses that pull the scan back into the mapped area, as in a corridor. The correction
//! (prediction⁻¹ ⊕ wide pose, in the robot frame) is then applied to a share
//! `mixture_share` of the particles (at least one, and never all: a single particle keeps the
//! odometry's), the others keep the odometry's prediction: a mixture
//! of the motion model and a scan-driven proposal (Thrun, Fox, Burgard, Dellaert, "Robust
//! Monte Carlo localization for mobile robots", Artificial Intelligence 128, 2001, sec. 3).
//! Whichever hypothesis explains the following scans keeps its weight; the selective
//! resampling removes the other. Only the best particle's map is searched (one search per
//! processed scan, not one per particle): the odometry's error is the same for all
//! particles, and their local matches absorb their differences.

use super::motion_model::MotionModelConfig;
use crate::geometry::Pose2;
use crate::grid::TiledGrid;
use crate::matching::{
    branch_and_bound, branch_and_bound_outside, hill_climb, LikelihoodField, MatcherConfig,
    PrecomputedGrids, ScorePatch, SearchWindow,
};
use serde::{Deserialize, Serialize};
use std::collections::VecDeque;

/// When the wide search runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum WideSearchMode {
    /// Never.
    Off,
    /// When the local match's agreement is poor against the recent ones.
    Auto,
    /// At every processed scan.
    Always,
}

/// Settings of the wide-window search.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct WideSearchConfig {
    /// When it runs.
    pub mode: WideSearchMode,
    /// Half-width of the window in x and y at least, metres.
    pub linear_window_m: f64,
    /// The window's half-width is at least this times the odometry's path since the last
    /// processed scan.
    pub step_factor: f64,
    /// Half-width of the window in heading, radians.
    pub angular_window_rad: f64,
    /// Only endpoints this close to the robot take part in the search, metres (the hill
    /// climb that follows uses every beam).
    pub max_range_m: f64,
    /// `auto` runs the search when the local agreement is below this times the recent
    /// median.
    pub trigger_ratio: f64,
    /// Number of processed scans the recent median is taken over.
    pub history: usize,
    /// The wide match is taken when its agreement exceeds the local one's by this ...
    pub min_gain: f64,
    /// ... and reaches this times the recent median (it fits as well as this log's scans
    /// normally do).
    pub accept_ratio: f64,
    /// Share of the particles that take the wide match's correction.
    pub mixture_share: f64,
    /// The wide match is ambiguous, and not taken, when a pose at least
    /// `ambiguity_radius_m` from it scores this share of its search score or more.
    pub ambiguity_ratio: f64,
    /// See `ambiguity_ratio`, metres.
    pub ambiguity_radius_m: f64,
    /// `auto` also runs the search when a climb from the odometry step reversed, not
    /// driven or driven twice reaches `accept_ratio` where the local match does not.
    pub probe_failures: bool,
    /// A match found that way is taken when its agreement exceeds the local one's by this
    /// many times the median absolute deviation of the recent agreements (instead of
    /// `min_gain`).
    pub probe_gain_mads: f64,
    /// Processed scans a refused match may be looked at over, 1 to 10 (1: decided at its
    /// own scan only). A match with no rival that beats the local one but not by enough
    /// is looked at again at the next processed scan, on the map it was refused on: its
    /// gains add up, and it is taken once their sum reaches the gain asked of one scan.
    pub looks: usize,
}

impl Default for WideSearchConfig {
    fn default() -> Self {
        WideSearchConfig {
            mode: WideSearchMode::Auto,
            linear_window_m: 1.0,
            step_factor: 2.0,
            angular_window_rad: 0.6,
            max_range_m: 20.0,
            trigger_ratio: 0.8,
            history: 20,
            min_gain: 0.2,
            accept_ratio: 0.95,
            mixture_share: 0.5,
            ambiguity_ratio: 0.95,
            ambiguity_radius_m: 0.5,
            probe_failures: true,
            probe_gain_mads: 6.0,
            looks: 2,
        }
    }
}

impl WideSearchConfig {
    /// Checks the ranges; the error names the field.
    pub fn validate(&self) -> Result<(), String> {
        let check = |name: &str, v: f64, lo: f64, hi: f64| {
            if v.is_finite() && v >= lo && v <= hi {
                Ok(())
            } else {
                Err(format!("{name} is {v}, must lie in [{lo}, {hi}]"))
            }
        };
        check("linear_window_m", self.linear_window_m, 0.0, 20.0)?;
        check("step_factor", self.step_factor, 0.0, 10.0)?;
        check("angular_window_rad", self.angular_window_rad, 0.0, 3.2)?;
        check("max_range_m", self.max_range_m, 1.0, 1000.0)?;
        check("trigger_ratio", self.trigger_ratio, 0.0, 1.0)?;
        check("min_gain", self.min_gain, 0.0, 1.0)?;
        check("accept_ratio", self.accept_ratio, 0.0, 1.0)?;
        check("mixture_share", self.mixture_share, 0.0, 1.0)?;
        check("ambiguity_ratio", self.ambiguity_ratio, 0.0, 1.0)?;
        check("ambiguity_radius_m", self.ambiguity_radius_m, 0.0, 20.0)?;
        check("probe_gain_mads", self.probe_gain_mads, 0.0, 1000.0)?;
        if self.looks == 0 || self.looks > 10 {
            return Err(format!("looks is {}, must lie in [1, 10]", self.looks));
        }
        if self.history == 0 || self.history > 10_000 {
            return Err(format!(
                "history is {}, must lie in [1, 10000]",
                self.history
            ));
        }
        Ok(())
    }
}

/// Agreement of a scan with a map at `pose`: the mean field value over the endpoints that
/// fall in observed cells, and the share of endpoints that do.
pub fn agreement(
    field: &LikelihoodField,
    grid: &TiledGrid,
    pose: Pose2,
    hits: &[[f32; 2]],
) -> (f64, f64) {
    let geometry = *field.geometry();
    let k = geometry.cells_per_m() as f32;
    let (s, c) = pose.theta.sin_cos();
    let (s, c) = (s as f32, c as f32);
    let (mut sum, mut n) = (0.0f64, 0usize);
    for &[px, py] in hits {
        let x = pose.x as f32 + c * px - s * py;
        let y = pose.y as f32 + s * px + c * py;
        let cell = geometry.cell_of(crate::geometry::Point2::new(x as f64, y as f64));
        if grid.is_known(cell) {
            n += 1;
            sum += field.sample(x * k, y * k) as f64;
        }
    }
    let mean = if n > 0 { sum / n as f64 } else { 0.0 };
    (mean, n as f64 / hits.len().max(1) as f64)
}

/// What the wide search did at one processed scan.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct WideOutcome {
    /// Whether the search ran.
    pub ran: bool,
    /// Whether its correction was applied.
    pub applied: bool,
    /// Whether it ran because a climb from one of the odometry's usual failures fit as
    /// well as usual where the local match did not (not because the local match was poor).
    pub probe_found: bool,
    /// The correction, prediction⁻¹ ⊕ wide pose (robot frame), when it ran.
    pub correction: Option<Pose2>,
    /// Agreement of the local match of the best particle.
    pub local_agreement: f64,
    /// Share of the best particle's endpoints in observed cells at its local match.
    pub local_overlap: f64,
    /// Agreement of the wide match, when it ran.
    pub wide_agreement: Option<f64>,
    /// Share of endpoints in observed cells at the wide match, when it ran.
    pub wide_overlap: Option<f64>,
    /// Search nodes evaluated.
    pub nodes: u64,
    /// Search score of the wide match and of the best pose at least `ambiguity_radius_m`
    /// from it (when one reached `ambiguity_ratio` of it), when the search ran.
    pub search_score: Option<f64>,
    /// See `search_score`.
    pub rival_score: Option<f64>,
    /// Whether the applied correction exceeds 3 standard deviations of the motion model
    /// for the odometry step in some component: the scans overrode the odometry.
    pub beyond_motion_3_sigma: bool,
    /// Whether the wide match lies where one of the odometry's usual failures (the step
    /// reversed, not driven or driven twice) puts the robot, within the motion model's
    /// 3σ of it: the correction is then held to `trigger_ratio` of the recent median, not
    /// `accept_ratio`.
    pub explained: bool,
    /// Which look at a refused match this outcome is: 0 for a match found at this scan,
    /// 2 (or more) for one refused at an earlier scan and looked at again here (see
    /// `looks`); its correction and wide agreement are then the second look's.
    pub look: usize,
    /// The gains of a match looked at again, summed over its looks so far.
    pub looks_gain: Option<f64>,
    /// Where a match taken at a later look put the robot at the previous processed scan
    /// (world frame): the particles that take the correction move their pose there too.
    pub refused_pose: Option<Pose2>,
}

/// A match refused at an earlier scan, to be looked at again (see
/// [`WideSearchConfig::looks`]).
#[derive(Debug, Clone)]
struct Refused {
    /// Where the match put the robot at its scan.
    pose: Pose2,
    /// Its gains over the local match so far, summed.
    gain: f64,
    /// The gain its looks must add up to: the one its own scan asked for.
    needed_gain: f64,
    /// Looks taken so far.
    looks: usize,
    explained: bool,
    /// The best particle's map and field at the scan it was refused at (shared tiles:
    /// nothing is copied until that particle writes them).
    grid: TiledGrid,
    field: LikelihoodField,
}

/// The wide search's state over a run: the recent agreements the trigger compares with,
/// and a refused match waiting for its next look.
#[derive(Debug, Clone, Default)]
pub struct WideSearch {
    recent: VecDeque<f64>,
    refused: Option<Refused>,
}

impl WideSearch {
    /// Decides whether to search around `predicted` (the best particle's prediction, its
    /// last pose composed with the odometry step `step`), and searches. `path_m` is the
    /// odometry's path since the last processed scan. Returns the outcome; `correction` is
    /// set and `applied` true when the particles should move.
    #[allow(clippy::too_many_arguments)]
    pub fn run(
        &mut self,
        cfg: &WideSearchConfig,
        matcher: &MatcherConfig,
        motion: &MotionModelConfig,
        field: &LikelihoodField,
        grid: &TiledGrid,
        predicted: Pose2,
        step: Pose2,
        hits: &[[f32; 2]],
        matched_beams: usize,
        path_m: f64,
    ) -> WideOutcome {
        let mut out = WideOutcome::default();
        if cfg.mode == WideSearchMode::Off || hits.is_empty() {
            return out;
        }
        let local = hill_climb(field, predicted, hits, matcher);
        let (local_agreement, local_overlap) = agreement(field, grid, local.pose, hits);
        out.local_agreement = local_agreement;
        out.local_overlap = local_overlap;
        let median = median(&self.recent);
        let poor = median.is_some_and(|m| local_agreement < cfg.trigger_ratio * m);
        // Where the probe runs (auto mode, the local match below `accept_ratio` of the
        // median but not poor), the gain a match found from a failure hypothesis must
        // show: far outside the scatter of this log's agreements (on ACES the probe's
        // false finds gained 1.7-3.2 times it, the faults it found in simulated logs and
        // FR079 11-23 times). The scatter is of the agreements before this scan's.
        let probe = median
            .filter(|&m| {
                cfg.mode == WideSearchMode::Auto
                    && cfg.probe_failures
                    && !poor
                    && local_agreement < cfg.accept_ratio * m
            })
            .map(|m| (m, cfg.probe_gain_mads * mad(&self.recent, m)));
        self.recent.push_back(local_agreement);
        if self.recent.len() > cfg.history {
            self.recent.pop_front();
        }
        if let Some(r) = self.refused.take() {
            if let Some(taken) = self.look_again(
                cfg,
                matcher,
                r,
                predicted,
                local.pose,
                step,
                hits,
                matched_beams,
                median,
            ) {
                let mut taken = taken;
                taken.local_agreement = local_agreement;
                taken.local_overlap = local_overlap;
                return taken;
            }
        }
        if let Some((m, probe_gain)) = probe {
            out.probe_found = odometry_failures(predicted, step).any(|start| {
                let p = hill_climb(field, start, hits, matcher);
                let (a, o) = agreement(field, grid, p.pose, hits);
                a >= cfg.accept_ratio * m
                    && a > local_agreement + probe_gain
                    && o >= 0.5 * local_overlap
            });
        }
        if !(cfg.mode == WideSearchMode::Always || poor || out.probe_found) {
            return out;
        }
        out.ran = true;
        let near: Vec<[f32; 2]> = hits
            .iter()
            .copied()
            .filter(|&[x, y]| ((x * x + y * y) as f64) <= cfg.max_range_m * cfg.max_range_m)
            .collect();
        let near: Vec<[f32; 2]> = near
            .iter()
            .copied()
            .step_by(near.len().div_ceil(MAX_SEARCH_POINTS).max(1))
            .collect();
        if near.is_empty() {
            return out;
        }
        let window = SearchWindow {
            linear_m: cfg.linear_window_m.max(cfg.step_factor * path_m),
            angular_rad: cfg.angular_window_rad,
        };
        let geometry = field.geometry();
        let reach = cfg.max_range_m + window.linear_m;
        let lo = geometry.cell_of(crate::geometry::Point2::new(
            predicted.x - reach,
            predicted.y - reach,
        ));
        let hi = geometry.cell_of(crate::geometry::Point2::new(
            predicted.x + reach,
            predicted.y + reach,
        ));
        let patch = max_pool_2x(&field.score_patch(lo, hi));
        let grids = PrecomputedGrids::new(&patch, SEARCH_DEPTH);
        let Some(m) = branch_and_bound(&grids, &near, predicted, &window, 0.0) else {
            return out;
        };
        out.nodes = m.nodes_visited;
        out.search_score = Some(m.score);
        // A match on a ridge of equally good poses (a plain corridor's length) says
        // nothing about where along the ridge the robot is: the odometry knows better.
        let rival = branch_and_bound_outside(
            &grids,
            &near,
            predicted,
            &window,
            cfg.ambiguity_ratio * m.score,
            (m.pose.x, m.pose.y, cfg.ambiguity_radius_m),
        );
        out.rival_score = rival.map(|r| r.score);
        if let Some(r) = rival {
            out.nodes += r.nodes_visited;
        }
        let wide = hill_climb(field, m.pose, hits, matcher);
        let (wide_agreement, wide_overlap) = agreement(field, grid, wide.pose, hits);
        out.wide_agreement = Some(wide_agreement);
        out.wide_overlap = Some(wide_overlap);
        out.correction = Some(predicted.between(wide.pose));
        let typical = median.unwrap_or(wide_agreement);
        let gain = match probe {
            Some((_, probe_gain)) if out.probe_found => probe_gain,
            _ => cfg.min_gain,
        };
        // A wide match where the odometry's own failure puts the robot needs less from
        // the map: the odometry says how it went wrong, and the match says where that
        // left the robot. FR079 backs up while logging forward motion; there the right
        // match (2 m back, no rival, agreement 0.91 where the local match has 0.56)
        // missed `accept_ratio` on some seeds by a few thousandths and the map folded
        // ("FR079 over many seeds" in the README). False corrections the ratio refuses
        // (ACES: sideways, 0.5 m) are not where a failure of the step puts the robot.
        out.explained = odometry_failures(predicted, step)
            .any(|f| motion.within_sigmas(step, f.between(wide.pose), 3.0));
        let ratio = if out.explained {
            cfg.trigger_ratio
        } else {
            cfg.accept_ratio
        };
        // The agreement is a mean over the endpoints in observed cells; over a handful
        // of them (a scan in open space) it is high by chance.
        out.applied = rival.is_none()
            && !matcher.is_blind(wide.score, matched_beams)
            && wide_agreement > local_agreement + gain
            && wide_agreement >= ratio * typical
            && wide_overlap >= 0.5 * local_overlap;
        if out.applied {
            // The corrected scan is the new normal, not the poor one.
            if let Some(last) = self.recent.back_mut() {
                *last = wide_agreement;
            }
        } else if cfg.looks > 1
            && !m.on_edge
            && rival.is_none()
            && !matcher.is_blind(wide.score, matched_beams)
            && wide_agreement > local_agreement
            && wide_overlap >= 0.5 * local_overlap
        {
            // Unique and better than the local match, but not by enough: one scan's
            // evidence. The next scan's is independent of it (other beams, another
            // pose), so it is weighed again then, on this map. Not a match on the
            // window's edge: the best pose may lie beyond it, and this one be only the
            // nearest the window holds.
            self.refused = Some(Refused {
                pose: wide.pose,
                gain: wide_agreement - local_agreement,
                needed_gain: gain,
                looks: 1,
                explained: out.explained,
                grid: grid.clone(),
                field: field.clone(),
            });
        }
        out
    }

    /// The next look at a refused match `r`: its pose moved by this scan's odometry `step`
    /// and climbed on the map `r` was refused on, against `local`, this scan's local match
    /// on the current map, both weighed on that map. The current map holds the last scan
    /// inserted where the filter put it: if that was wrong, the climb from `predicted`
    /// follows it (on `maps/faults` simulated with other seeds, a climb from the
    /// prediction on the map before ended at the refused match, and on the current map
    /// 0.5 m away, where the filter stayed). The match is taken, as a correction of
    /// `predicted`, when it beats the local one again, and the gains of its looks add up
    /// to the gain its own scan asked for: evidence summed over scans against one
    /// threshold, as in a sequential test (Wald, "Sequential tests of statistical
    /// hypotheses", 1945). It must also fit as this log's scans usually do
    /// (`accept_ratio` of the median) even where the odometry's failure explains it: the
    /// two relaxations do not add up (on the plain corridor loop an explained look-alike
    /// at 0.8 of the median, 2.9 m from a local match 7 m off, added up to the gain and
    /// folded the map). While
    /// it keeps gaining but has not reached that, it waits for another look, up to
    /// `looks`; a look where it does not gain drops it.
    #[allow(clippy::too_many_arguments)]
    fn look_again(
        &mut self,
        cfg: &WideSearchConfig,
        matcher: &MatcherConfig,
        r: Refused,
        predicted: Pose2,
        local: Pose2,
        step: Pose2,
        hits: &[[f32; 2]],
        matched_beams: usize,
        median: Option<f64>,
    ) -> Option<WideOutcome> {
        let hypothesis = hill_climb(&r.field, r.pose.compose(step), hits, matcher);
        let (a, o) = agreement(&r.field, &r.grid, hypothesis.pose, hits);
        let (a_local, o_local) = agreement(&r.field, &r.grid, local, hits);
        let gain = r.gain + (a - a_local);
        let fits = a > a_local
            && o >= 0.5 * o_local
            && !matcher.is_blind(hypothesis.score, matched_beams)
            && a >= cfg.accept_ratio * median.unwrap_or(a);
        let looks = r.looks + 1;
        if fits && gain >= r.needed_gain {
            if let Some(last) = self.recent.back_mut() {
                *last = a;
            }
            return Some(WideOutcome {
                ran: true,
                applied: true,
                correction: Some(predicted.between(hypothesis.pose)),
                wide_agreement: Some(a),
                wide_overlap: Some(o),
                explained: r.explained,
                look: looks,
                looks_gain: Some(gain),
                refused_pose: Some(r.pose),
                ..Default::default()
            });
        }
        if fits && looks < cfg.looks {
            self.refused = Some(Refused {
                pose: hypothesis.pose,
                gain,
                looks,
                ..r
            });
        }
        None
    }
}

/// The poses the robot would be at if the odometry's step (`predicted` is the last pose
/// composed with `step`) had its translation reversed, not driven or driven twice; the
/// heading change is kept.
fn odometry_failures(predicted: Pose2, step: Pose2) -> impl Iterator<Item = Pose2> {
    let base = predicted.compose(step.inverse());
    [-1.0, 0.0, 2.0]
        .into_iter()
        .map(move |f| base.compose(Pose2::new(f * step.x, f * step.y, step.theta)))
}

/// Levels of the precomputed grids: blocks of up to 2^5 = 32 cells (3.2 m at 10 cm).
const SEARCH_DEPTH: usize = 6;

/// The search uses at most this many endpoints, evenly spread over the scan.
const MAX_SEARCH_POINTS: usize = 120;

/// The patch at half the resolution, each cell the maximum of the 2 × 2 cells it covers:
/// the search runs on a grid of twice the map's cell size (a quarter of the translations,
/// half the headings) and the hill climb that follows restores the map's resolution.
fn max_pool_2x(p: &ScorePatch) -> ScorePatch {
    let (w, h) = (p.width.div_ceil(2), p.height.div_ceil(2));
    let mut values = vec![0.0f32; w * h];
    for row in 0..p.height {
        for col in 0..p.width {
            let v = &mut values[(row / 2) * w + col / 2];
            *v = v.max(p.values[row * p.width + col]);
        }
    }
    ScorePatch {
        origin_x_m: p.origin_x_m + 0.5 * p.resolution_m,
        origin_y_m: p.origin_y_m + 0.5 * p.resolution_m,
        resolution_m: 2.0 * p.resolution_m,
        width: w,
        height: h,
        values,
    }
}

/// The median absolute deviation of `v` from `m`.
fn mad(v: &VecDeque<f64>, m: f64) -> f64 {
    let d: VecDeque<f64> = v.iter().map(|x| (x - m).abs()).collect();
    median(&d).unwrap_or(0.0)
}

fn median(v: &VecDeque<f64>) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    let mut s: Vec<f64> = v.iter().copied().collect();
    s.sort_by(f64::total_cmp);
    Some(s[s.len() / 2])
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::Point2;
    use crate::grid::{InsertScratch, WorldBeam};
    use crate::matching::hill_climb::tests::room;
    use crate::matching::FieldConfig;
    use rand::{Rng, SeedableRng};

    /// The hill climb's test room, with its inside observed as free from the origin.
    fn observed_room() -> (TiledGrid, Vec<[f32; 2]>) {
        let (mut grid, hits) = room();
        let beams: Vec<WorldBeam> = hits
            .iter()
            .map(|&[x, y]| WorldBeam {
                end: Point2::new(x as f64, y as f64),
                hit: true,
            })
            .collect();
        grid.insert_scan(Point2::new(0.0, 0.0), &beams, &mut InsertScratch::default())
            .unwrap();
        (grid, hits)
    }

    /// One search with `mode = "always"` and the default settings.
    fn search_once(
        field: &LikelihoodField,
        grid: &TiledGrid,
        predicted: Pose2,
        hits: &[[f32; 2]],
    ) -> WideOutcome {
        WideSearch::default().run(
            &always(),
            &MatcherConfig::default(),
            &MotionModelConfig::default(),
            field,
            grid,
            predicted,
            Pose2::IDENTITY,
            hits,
            hits.len(),
            0.0,
        )
    }

    fn always() -> WideSearchConfig {
        WideSearchConfig {
            mode: WideSearchMode::Always,
            ..Default::default()
        }
    }

    #[test]
    fn the_search_recovers_predictions_up_to_a_metre_and_thirty_degrees_off() {
        let (grid, hits) = observed_room();
        let field = LikelihoodField::from_grid(&grid, &FieldConfig::default());
        let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(9);
        for _ in 0..20 {
            let predicted = Pose2::new(
                rng.gen_range(-0.8..0.8),
                rng.gen_range(-0.6..0.6),
                rng.gen_range(-30.0f64..30.0).to_radians(),
            );
            let out = search_once(&field, &grid, predicted, &hits);
            assert!(out.ran, "from {predicted:?}: {out:?}");
            // The search's own answer, whether or not the local match was good enough.
            let found = predicted.compose(out.correction.unwrap());
            assert!(
                found.translation_norm() < 0.03 && found.theta.abs() < 1f64.to_radians(),
                "from {predicted:?} the search ended at {found:?}"
            );
        }
    }

    #[test]
    fn a_good_local_match_is_kept_and_auto_does_not_search_when_matches_are_normal() {
        let (grid, hits) = observed_room();
        let field = LikelihoodField::from_grid(&grid, &FieldConfig::default());
        let predicted = Pose2::new(0.02, -0.01, 0.01);
        let out = search_once(&field, &grid, predicted, &hits);
        assert!(out.ran && !out.applied, "{out:?}");
        let mut search = WideSearch::default();
        for _ in 0..5 {
            let out = search.run(
                &WideSearchConfig::default(),
                &MatcherConfig::default(),
                &MotionModelConfig::default(),
                &field,
                &grid,
                predicted,
                Pose2::IDENTITY,
                &hits,
                hits.len(),
                0.0,
            );
            assert!(!out.ran, "{out:?}");
        }
        // That auto does search, and takes the match, where the hill climb fails is
        // pinned end to end on maps/faults (tests/mapping.rs).
    }

    #[test]
    fn a_match_where_the_odometry_reversed_needs_less_agreement_than_one_it_cannot_explain() {
        let (grid, hits) = observed_room();
        let field = LikelihoodField::from_grid(&grid, &FieldConfig::default());
        // The robot backed up 0.7 m while turning by 0.4 rad, from `last` to the origin,
        // and the odometry logged the same turn with 0.7 m forward.
        let step = Pose2::new(0.7, 0.0, 0.4);
        let last = Pose2::new(-0.7, 0.0, 0.4).inverse();
        let predicted = last.compose(step);
        let wide = search_once(&field, &grid, predicted, &hits)
            .wide_agreement
            .expect("the search ran");
        // This log's scans usually agree better: the match reaches 0.9 of the usual,
        // above `trigger_ratio` (0.8) and below `accept_ratio` (0.95).
        let cfg = WideSearchConfig::default();
        let run = |step: Pose2| {
            let mut search = WideSearch {
                recent: std::iter::repeat_n(wide / 0.9, cfg.history).collect(),
                refused: None,
            };
            search.run(
                &cfg,
                &MatcherConfig::default(),
                &MotionModelConfig::default(),
                &field,
                &grid,
                predicted,
                step,
                &hits,
                hits.len(),
                0.7,
            )
        };
        let reversed = run(step);
        assert!(
            reversed.ran && reversed.explained && reversed.applied,
            "{reversed:?}"
        );
        let found = predicted.compose(reversed.correction.expect("a correction"));
        assert!(found.translation_norm() < 0.03, "{found:?}");
        // The same match where the odometry logged no motion: no failure of that step
        // puts the robot there, and the match must reach `accept_ratio`.
        let unexplained = run(Pose2::IDENTITY);
        assert!(
            unexplained.ran && !unexplained.explained && !unexplained.applied,
            "{unexplained:?}"
        );
    }

    /// The room seen from the origin while the odometry jumped 1.2 m and 0.3 rad (beyond
    /// the hill climb's reach): the field, the grid, the scan, the prediction, and a
    /// search whose settings ask a little more gain than this one scan's match shows, in
    /// a log whose usual agreement the match reaches.
    #[allow(clippy::type_complexity)]
    fn refused_once(
        looks: usize,
    ) -> (
        LikelihoodField,
        TiledGrid,
        Vec<[f32; 2]>,
        Pose2,
        WideSearchConfig,
        WideSearch,
        f64,
    ) {
        let (grid, hits) = observed_room();
        let field = LikelihoodField::from_grid(&grid, &FieldConfig::default());
        let predicted = Pose2::new(0.85, 0.85, 0.3);
        let first = search_once(&field, &grid, predicted, &hits);
        let (local, wide) = (first.local_agreement, first.wide_agreement.unwrap());
        assert!(wide > local + 0.1, "{first:?}");
        let cfg = WideSearchConfig {
            min_gain: wide - local + 0.01,
            looks,
            ..Default::default()
        };
        let search = WideSearch {
            recent: std::iter::repeat_n(wide, cfg.history).collect(),
            refused: None,
        };
        (
            field,
            grid,
            hits,
            predicted,
            cfg,
            search,
            wide - local + 0.01,
        )
    }

    /// One processed scan of `search`: the same scan at `predicted`, the odometry `step`.
    fn look(
        search: &mut WideSearch,
        cfg: &WideSearchConfig,
        (field, grid, hits): (&LikelihoodField, &TiledGrid, &[[f32; 2]]),
        predicted: Pose2,
        step: Pose2,
    ) -> WideOutcome {
        search.run(
            cfg,
            &MatcherConfig::default(),
            &MotionModelConfig::default(),
            field,
            grid,
            predicted,
            step,
            hits,
            hits.len(),
            0.0,
        )
    }

    #[test]
    fn a_match_refused_for_its_gain_is_taken_when_the_next_scan_gains_again() {
        // The robot stands at the origin for two scans; the odometry logs no motion to the
        // second.
        let run_two = |looks: usize| {
            let (field, grid, hits, predicted, cfg, mut search, needed) = refused_once(looks);
            let map = (&field, &grid, hits.as_slice());
            let a = look(&mut search, &cfg, map, predicted, Pose2::IDENTITY);
            // The filter kept its local match: the second prediction is that, not moved.
            let local_pose = hill_climb(&field, predicted, &hits, &MatcherConfig::default()).pose;
            let b = look(&mut search, &cfg, map, local_pose, Pose2::IDENTITY);
            (a, b, local_pose, needed)
        };
        let (a, b, local_pose, needed) = run_two(2);
        assert!(a.ran && !a.applied && a.look == 0, "{a:?}");
        assert!(b.applied && b.look == 2, "{b:?}");
        assert!(b.looks_gain.unwrap() >= needed, "{b:?}");
        let found = local_pose.compose(b.correction.unwrap());
        assert!(
            found.translation_norm() < 0.03 && found.theta.abs() < 0.02,
            "{found:?}"
        );
        let earlier = b.refused_pose.unwrap();
        assert!(earlier.translation_norm() < 0.03, "{earlier:?}");
        // Decided at its own scan only, the match is lost, and the next scan (whose local
        // match is as poor) searches afresh and is refused the same way.
        let (a, b, _, _) = run_two(1);
        assert!(!a.applied && !b.applied && b.look == 0, "{a:?} {b:?}");
    }

    #[test]
    fn a_look_where_the_refused_match_does_not_gain_drops_it() {
        let (field, grid, hits, predicted, cfg, mut search, _) = refused_once(3);
        let map = (&field, &grid, hits.as_slice());
        assert!(!look(&mut search, &cfg, map, predicted, Pose2::IDENTITY).applied);
        // The scan was right after all: the filter's pose is the truth at the next scan,
        // and the refused match, moved by the odometry's step back, is where it was not.
        let b = look(&mut search, &cfg, map, Pose2::IDENTITY, predicted.inverse());
        assert!(!b.applied && b.look == 0, "{b:?}");
        assert!(search.refused.is_none());
    }

    /// A plain corridor 2 m wide and 30 m long, observed from the origin; the scan sees
    /// its walls within 6 m.
    fn observed_corridor() -> (TiledGrid, Vec<[f32; 2]>) {
        let geo = crate::grid::GridGeometry::new(0.05).unwrap();
        let mut grid = TiledGrid::new(
            geo,
            &crate::grid::LogOddsConfig::default(),
            crate::grid::MapLimits::default(),
        );
        let mut beams = Vec::new();
        for i in -600..=600 {
            let x = i as f64 * 0.025;
            for y in [-1.0 + 0.025, 1.0 + 0.025] {
                beams.push(WorldBeam {
                    end: Point2::new(x, y),
                    hit: true,
                });
            }
        }
        let mut scratch = InsertScratch::default();
        for _ in 0..3 {
            for x0 in [-12.0, -6.0, 0.0, 6.0, 12.0] {
                grid.insert_scan(Point2::new(x0, 0.0), &beams, &mut scratch)
                    .unwrap();
            }
        }
        let hits = beams
            .iter()
            .filter(|b| b.end.x.abs() < 6.0)
            .step_by(3)
            .map(|b| [b.end.x as f32, b.end.y as f32])
            .collect();
        (grid, hits)
    }

    #[test]
    fn a_match_along_a_plain_corridor_is_ambiguous_and_not_taken() {
        let (grid, hits) = observed_corridor();
        let field = LikelihoodField::from_grid(&grid, &FieldConfig::default());
        // Off across the corridor and along it: across, the scan can tell; along, not.
        let predicted = Pose2::new(0.8, 0.3, 0.05);
        let out = search_once(&field, &grid, predicted, &hits);
        assert!(out.ran, "{out:?}");
        assert!(out.rival_score.is_some() && !out.applied, "{out:?}");
        // The two best poses lie along the corridor, not across it.
        let found = predicted.compose(out.correction.unwrap());
        assert!(found.y.abs() < 0.1 && found.theta.abs() < 0.05, "{found:?}");
    }

    #[test]
    fn a_match_in_a_room_with_features_is_unique() {
        let (grid, hits) = observed_room();
        let field = LikelihoodField::from_grid(&grid, &FieldConfig::default());
        let predicted = Pose2::new(0.7, -0.4, 0.3);
        let out = search_once(&field, &grid, predicted, &hits);
        assert!(out.ran && out.rival_score.is_none(), "{out:?}");
    }

    #[test]
    fn agreement_ignores_endpoints_in_unobserved_cells() {
        let (grid, hits) = observed_room();
        let field = LikelihoodField::from_grid(&grid, &FieldConfig::default());
        let (a, overlap) = agreement(&field, &grid, Pose2::IDENTITY, &hits);
        assert!(a > 0.9 && overlap > 0.99, "{a} {overlap}");
        // Far away from the room every endpoint is in unobserved space.
        let (a, overlap) = agreement(&field, &grid, Pose2::new(100.0, 0.0, 0.0), &hits);
        assert_eq!((a, overlap), (0.0, 0.0));
    }

    #[test]
    fn bad_settings_are_named() {
        let c = WideSearchConfig {
            trigger_ratio: 1.5,
            ..Default::default()
        };
        assert!(c.validate().unwrap_err().contains("trigger_ratio"));
    }
}
