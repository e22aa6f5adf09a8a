//! Branch-and-bound scan matching over precomputed max-pooled grids (Hess, Kohler, Rapp,
//! Andor, "Real-time loop closure in 2D LIDAR SLAM", ICRA 2016, sec. V), exact with respect
//! to an exhaustive search over the same discretisation of the window.
//!
//! The score of a pose is the mean, over the scan's points, of the patch value in the cell
//! each transformed point falls in (Hess 2016, eq. (13)). The window is discretised at the
//! patch resolution in x and y, and in θ at the step for which the farthest point moves at
//! most one cell (Hess 2016, eq. (7)). A node of the search is a heading and a square block of
//! `2^h × 2^h` translations; its bound is the same mean taken over the level-`h` grid, which
//! holds for each cell the maximum over the block of cells starting there (Hess 2016,
//! sec. V-B; the multi-resolution bound of Olson, "Real-time correlative scan matching",
//! ICRA 2009, sec. IV): no translation in the block can score above it.

use crate::geometry::Pose2;

/// A dense patch of per-cell match scores in [0, 1] (e.g. a probability grid of a submap,
/// or a likelihood field sampled over a window).
#[derive(Debug, Clone, PartialEq)]
pub struct ScorePatch {
    /// World x of the centre of cell (0, 0), metres.
    pub origin_x_m: f64,
    /// World y of the centre of cell (0, 0), metres.
    pub origin_y_m: f64,
    /// Cell size, metres.
    pub resolution_m: f64,
    /// Number of columns (cells along x).
    pub width: usize,
    /// Number of rows (cells along y).
    pub height: usize,
    /// `width * height` values, row-major, row 0 = smallest y.
    pub values: Vec<f32>,
}

impl ScorePatch {
    /// The cell a world point falls in, as (column, row); may lie off the patch.
    #[inline]
    pub fn cell_of(&self, x_m: f64, y_m: f64) -> (i64, i64) {
        (
            ((x_m - self.origin_x_m) / self.resolution_m).round() as i64,
            ((y_m - self.origin_y_m) / self.resolution_m).round() as i64,
        )
    }

    /// The value of cell (column, row); 0 off the patch.
    #[inline]
    pub fn value(&self, col: i64, row: i64) -> f32 {
        if col < 0 || row < 0 || col >= self.width as i64 || row >= self.height as i64 {
            return 0.0;
        }
        self.values[row as usize * self.width + col as usize]
    }

    fn is_consistent(&self) -> bool {
        self.values.len() == self.width * self.height
            && self.resolution_m.is_finite()
            && self.resolution_m > 0.0
    }
}

/// Level values are stored as `u16` fixed point, `value = stored / LEVEL_SCALE`: half the
/// memory of `f32` for grids that cover a submap and its laser's reach several times over.
/// The scale is the likelihood field's, so a patch taken from a field is stored exactly.
const LEVEL_SCALE: f32 = 65535.0;

/// A patch value in [0, 1] as stored in a level (NaN as 0).
#[inline]
fn to_level(v: f32) -> u16 {
    (v.clamp(0.0, 1.0) * LEVEL_SCALE).round() as u16
}

/// One max-pooled level: cell `(c, r)` of the patch for `c` in `[-(2^h - 1), width)` holds
/// the maximum of the patch over `[c, c + 2^h) × [r, r + 2^h)` (0 off the patch).
#[derive(Debug, Clone)]
struct Level {
    /// `2^h - 1`: the padding on the low side.
    pad: i64,
    width: i64,
    height: i64,
    /// Fixed point, see [`LEVEL_SCALE`].
    values: Vec<u16>,
}

impl Level {
    #[cfg(test)]
    fn get(&self, col: i64, row: i64) -> f32 {
        self.stored(col, row) as f32 / LEVEL_SCALE
    }

    /// Whether cell `(col, row)` is stored (not off the padded patch).
    #[inline]
    fn holds(&self, col: i64, row: i64) -> bool {
        let (c, r) = (col + self.pad, row + self.pad);
        c >= 0 && r >= 0 && c < self.width && r < self.height
    }

    #[inline]
    fn stored(&self, col: i64, row: i64) -> u16 {
        if !self.holds(col, row) {
            return 0;
        }
        self.values[((row + self.pad) * self.width + col + self.pad) as usize]
    }
}

/// Max-pooled stack (Hess 2016 sec. V-B precomputation grids): level `h` holds for each cell
/// the max over the `2^h × 2^h` block starting there. Level 0 is the patch itself.
#[derive(Debug, Clone)]
pub struct PrecomputedGrids {
    origin_x_m: f64,
    origin_y_m: f64,
    resolution_m: f64,
    levels: Vec<Level>,
}

impl PrecomputedGrids {
    /// Builds `depth` levels (at least 1) from `patch`. An inconsistent patch (value count
    /// not `width * height`, or a resolution that is not a positive number) gives grids on
    /// which every pose scores 0.
    pub fn new(patch: &ScorePatch, depth: usize) -> Self {
        let depth = depth.clamp(1, 16);
        let mut levels = Vec::with_capacity(depth);
        let (w, h) = if patch.is_consistent() {
            (patch.width as i64, patch.height as i64)
        } else {
            (0, 0)
        };
        levels.push(Level {
            pad: 0,
            width: w,
            height: h,
            values: if w > 0 && h > 0 {
                patch.values.iter().map(|&v| to_level(v)).collect()
            } else {
                Vec::new()
            },
        });
        for k in 1..depth {
            let prev = &levels[k - 1];
            let s = 1i64 << (k - 1);
            let pad = (1i64 << k) - 1;
            let (lw, lh) = (w + pad, h + pad);
            let mut values = vec![0u16; (lw.max(0) * lh.max(0)) as usize];
            for r in 0..lh {
                let row = r - pad;
                for c in 0..lw {
                    let col = c - pad;
                    // The 2^k block at (col, row) is four 2^(k-1) blocks.
                    let m = prev
                        .stored(col, row)
                        .max(prev.stored(col + s, row))
                        .max(prev.stored(col, row + s))
                        .max(prev.stored(col + s, row + s));
                    values[(r * lw + c) as usize] = m;
                }
            }
            levels.push(Level {
                pad,
                width: lw,
                height: lh,
                values,
            });
        }
        PrecomputedGrids {
            origin_x_m: patch.origin_x_m,
            origin_y_m: patch.origin_y_m,
            resolution_m: if patch.is_consistent() {
                patch.resolution_m
            } else {
                1.0
            },
            levels,
        }
    }

    /// Number of levels.
    pub fn depth(&self) -> usize {
        self.levels.len()
    }

    /// Cell size, metres.
    pub fn resolution_m(&self) -> f64 {
        self.resolution_m
    }

    /// Memory held by the levels, bytes.
    pub fn bytes(&self) -> usize {
        self.levels
            .iter()
            .map(|l| l.values.len() * std::mem::size_of::<u16>())
            .sum()
    }
}

/// Half-widths of the search window around the centre pose.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SearchWindow {
    /// Half-width in x and in y, metres.
    pub linear_m: f64,
    /// Half-width in heading, radians.
    pub angular_rad: f64,
}

/// The best pose a search found.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BnbMatch {
    /// The pose of the robot.
    pub pose: Pose2,
    /// Mean cell value at the transformed points, in [0, 1].
    pub score: f64,
    /// Search nodes whose bound or score was evaluated.
    pub nodes_visited: u64,
    /// True when the pose lies on the window's boundary (its outermost translation in x or
    /// y, or its outermost heading): the score may still rise beyond it, so the best pose
    /// of a larger window may lie outside.
    pub on_edge: bool,
}

/// The discretised window: headings and, per heading, the scan's points in patch cells.
struct Discretised {
    center: Pose2,
    resolution_m: f64,
    angular_step_rad: f64,
    /// Heading offsets in steps, `-n..=n`.
    angular_steps: i64,
    /// Translation half-width in cells.
    linear_cells: i64,
    /// Per heading (index `k + n`), the cell of every point at the window's centre.
    cells: Vec<Vec<(i64, i64)>>,
    /// Per heading, the lowest and the highest column and row of `cells`.
    boxes: Vec<((i64, i64), (i64, i64))>,
}

/// Angular step for which the farthest point moves by about one cell (Hess 2016, eq. (7)).
fn angular_step(points: &[[f32; 2]], resolution_m: f64) -> f64 {
    let d_max = points
        .iter()
        .map(|p| (p[0] as f64).hypot(p[1] as f64))
        .fold(0.0, f64::max);
    if d_max <= resolution_m {
        return std::f64::consts::FRAC_PI_4;
    }
    (1.0 - resolution_m * resolution_m / (2.0 * d_max * d_max))
        .clamp(-1.0, 1.0)
        .acos()
}

impl Discretised {
    /// `None` for an empty scan or a non-finite centre (nothing to search).
    fn new(
        grids: &PrecomputedGrids,
        points: &[[f32; 2]],
        center: Pose2,
        window: &SearchWindow,
    ) -> Option<Self> {
        if points.is_empty() || !center.is_finite() {
            return None;
        }
        let r = grids.resolution_m;
        let step = angular_step(points, r);
        let lin = if window.linear_m.is_finite() {
            window.linear_m.max(0.0)
        } else {
            0.0
        };
        let ang = if window.angular_rad.is_finite() {
            window.angular_rad.clamp(0.0, std::f64::consts::PI)
        } else {
            0.0
        };
        let linear_cells = ((lin / r).ceil() as i64).min(1 << 20);
        let angular_steps = ((ang / step).ceil() as i64).min(1 << 16);
        let cells: Vec<Vec<(i64, i64)>> = (-angular_steps..=angular_steps)
            .map(|k| {
                let pose = Pose2::new(center.x, center.y, center.theta + k as f64 * step);
                let (s, c) = pose.theta.sin_cos();
                points
                    .iter()
                    .map(|p| {
                        let (px, py) = (p[0] as f64, p[1] as f64);
                        let wx = pose.x + c * px - s * py;
                        let wy = pose.y + s * px + c * py;
                        (
                            ((wx - grids.origin_x_m) / r).round() as i64,
                            ((wy - grids.origin_y_m) / r).round() as i64,
                        )
                    })
                    .collect()
            })
            .collect();
        let boxes = cells
            .iter()
            .map(|pts| {
                pts.iter().fold(
                    ((i64::MAX, i64::MAX), (i64::MIN, i64::MIN)),
                    |((c0, r0), (c1, r1)), &(c, r)| {
                        ((c0.min(c), r0.min(r)), (c1.max(c), r1.max(r)))
                    },
                )
            })
            .collect();
        Some(Discretised {
            center,
            boxes,
            resolution_m: r,
            angular_step_rad: step,
            angular_steps,
            linear_cells,
            cells,
        })
    }

    /// Mean of level `h` at the points of heading index `a` shifted by `(dx, dy)` cells.
    /// The stored fixed-point values are summed as integers (exact, and without a chain
    /// of dependent float adds); where the points' bounding box lies inside the level no
    /// point needs its own bounds test.
    #[inline]
    fn mean(&self, level: &Level, a: usize, dx: i64, dy: i64) -> f64 {
        let pts = &self.cells[a];
        if pts.is_empty() {
            return 0.0;
        }
        let ((c0, r0), (c1, r1)) = self.boxes[a];
        let sum: u64 = if level.holds(c0 + dx, r0 + dy) && level.holds(c1 + dx, r1 + dy) {
            let base = (dy + level.pad) * level.width + dx + level.pad;
            pts.iter()
                .map(|&(c, r)| u64::from(level.values[(base + r * level.width + c) as usize]))
                .sum()
        } else {
            pts.iter()
                .map(|&(c, r)| u64::from(level.stored(c + dx, r + dy)))
                .sum()
        };
        sum as f64 / (f64::from(LEVEL_SCALE) * pts.len() as f64)
    }

    /// See [`BnbMatch::on_edge`].
    fn on_edge(&self, a: usize, dx: i64, dy: i64) -> bool {
        let k = a as i64 - self.angular_steps;
        (self.linear_cells > 0 && (dx.abs() >= self.linear_cells || dy.abs() >= self.linear_cells))
            || (self.angular_steps > 0 && k.abs() >= self.angular_steps)
    }

    fn pose(&self, a: usize, dx: i64, dy: i64) -> Pose2 {
        let k = a as i64 - self.angular_steps;
        Pose2::new(
            self.center.x + dx as f64 * self.resolution_m,
            self.center.y + dy as f64 * self.resolution_m,
            self.center.theta + k as f64 * self.angular_step_rad,
        )
    }
}

/// A node of the search: heading index, the low corner of its block of translations, its
/// level and its bound.
#[derive(Clone, Copy)]
struct Node {
    a: usize,
    dx: i64,
    dy: i64,
    h: usize,
    bound: f64,
}

/// Best pose within `window` of `center` (x, y at the patch resolution, θ at Hess's angular
/// step from the farthest point), exact with respect to [`exhaustive_search`] over the same
/// discretisation (same best score; among equal scores either pose may be returned); `None`
/// when nothing reaches `min_score`. `points_robot` are beam endpoints in the robot frame.
pub fn branch_and_bound(
    grids: &PrecomputedGrids,
    points_robot: &[[f32; 2]],
    center: Pose2,
    window: &SearchWindow,
    min_score: f64,
) -> Option<BnbMatch> {
    search(grids, points_robot, center, window, min_score, None)
}

/// [`branch_and_bound`] over the window without the poses whose position lies within
/// `radius_m` of `(x, y)`: the best match somewhere else, to tell a unique match from one
/// on a ridge of equally good poses (a corridor's length). `None` when nothing outside
/// reaches `min_score`.
pub fn branch_and_bound_outside(
    grids: &PrecomputedGrids,
    points_robot: &[[f32; 2]],
    center: Pose2,
    window: &SearchWindow,
    min_score: f64,
    excluded: (f64, f64, f64),
) -> Option<BnbMatch> {
    search(
        grids,
        points_robot,
        center,
        window,
        min_score,
        Some(excluded),
    )
}

fn search(
    grids: &PrecomputedGrids,
    points_robot: &[[f32; 2]],
    center: Pose2,
    window: &SearchWindow,
    min_score: f64,
    excluded: Option<(f64, f64, f64)>,
) -> Option<BnbMatch> {
    let d = Discretised::new(grids, points_robot, center, window)?;
    let top = grids.depth() - 1;
    let block = 1i64 << top;
    let w = d.linear_cells;
    let mut visited = 0u64;
    // Root nodes: every heading × blocks of 2^top translations tiling [-w, w]², best bound
    // first (Hess 2016, Algorithm 3).
    let mut roots = Vec::new();
    for a in 0..d.cells.len() {
        let mut dx = -w;
        while dx <= w {
            let mut dy = -w;
            while dy <= w {
                let bound = d.mean(&grids.levels[top], a, dx, dy);
                visited += 1;
                roots.push(Node {
                    a,
                    dx,
                    dy,
                    h: top,
                    bound,
                });
                dy += block;
            }
            dx += block;
        }
    }
    sort_by_bound(&mut roots);
    let mut best: Option<(f64, Pose2, bool)> = None;
    // Depth-first: a stack whose top is the most promising child.
    let mut stack: Vec<Node> = roots.into_iter().rev().collect();
    let mut children = Vec::with_capacity(4);
    while let Some(n) = stack.pop() {
        let beaten = match best {
            Some((s, _, _)) => n.bound <= s,
            None => n.bound < min_score,
        };
        if beaten {
            continue;
        }
        if n.h == 0 {
            // At level 0 the bound is the score itself.
            let pose = d.pose(n.a, n.dx, n.dy);
            if let Some((x, y, r)) = excluded {
                if (pose.x - x).hypot(pose.y - y) < r {
                    continue;
                }
            }
            best = Some((n.bound, pose, d.on_edge(n.a, n.dx, n.dy)));
            continue;
        }
        let h = n.h - 1;
        let s = 1i64 << h;
        children.clear();
        for (ox, oy) in [(0, 0), (s, 0), (0, s), (s, s)] {
            let (dx, dy) = (n.dx + ox, n.dy + oy);
            if dx > w || dy > w {
                continue;
            }
            let bound = d.mean(&grids.levels[h], n.a, dx, dy);
            visited += 1;
            children.push(Node {
                a: n.a,
                dx,
                dy,
                h,
                bound,
            });
        }
        sort_by_bound(&mut children);
        stack.extend(children.iter().rev());
    }
    best.map(|(score, pose, on_edge)| BnbMatch {
        pose,
        score,
        nodes_visited: visited,
        on_edge,
    })
}

/// Highest bound first; ties in a fixed order so the search is deterministic.
fn sort_by_bound(nodes: &mut [Node]) {
    nodes.sort_by(|p, q| {
        q.bound
            .total_cmp(&p.bound)
            .then(p.a.cmp(&q.a))
            .then(p.dx.cmp(&q.dx))
            .then(p.dy.cmp(&q.dy))
    });
}

/// Scores every pose of the discretised window (the reference [`branch_and_bound`] is exact
/// against; slow: for tests and benches). Among equal scores the first in (heading, x, y)
/// order wins.
pub fn exhaustive_search(
    grids: &PrecomputedGrids,
    points_robot: &[[f32; 2]],
    center: Pose2,
    window: &SearchWindow,
    min_score: f64,
) -> Option<BnbMatch> {
    let d = Discretised::new(grids, points_robot, center, window)?;
    let w = d.linear_cells;
    let mut visited = 0u64;
    let mut best: Option<(f64, Pose2, bool)> = None;
    for a in 0..d.cells.len() {
        for dx in -w..=w {
            for dy in -w..=w {
                let score = d.mean(&grids.levels[0], a, dx, dy);
                visited += 1;
                if score >= min_score && best.is_none_or(|(s, _, _)| score > s) {
                    best = Some((score, d.pose(a, dx, dy), d.on_edge(a, dx, dy)));
                }
            }
        }
    }
    best.map(|(score, pose, on_edge)| BnbMatch {
        pose,
        score,
        nodes_visited: visited,
        on_edge,
    })
}

#[cfg(test)]
#[path = "branch_and_bound_tests.rs"]
mod tests;
