//! The likelihood field of a particle's map: for every cell, how plausible a beam endpoint
//! is there — a Gaussian of the distance to the nearest occupied cell, cut off at a few
//! sigma (Thrun, Burgard, Fox, *Probabilistic Robotics*, 2005, sec. 6.4).
//!
//! The field is kept exactly equal to what it would be if computed from scratch from the
//! grid: after each insertion, [`LikelihoodField::update`] stamps the kernel of every cell
//! that became occupied and recomputes the window around every cell that stopped being
//! occupied, across tile borders. It is stored in tiles behind `Arc` like the grid, so a
//! resampled particle shares its parent's field.

use super::branch_and_bound::ScorePatch;
use crate::grid::{
    CellIndex, GridGeometry, TileIndex, TileTable, TiledGrid, TILE_CELLS, TILE_SIZE,
};
use serde::{Deserialize, Serialize};
use std::sync::Arc;

/// Shape of the likelihood field.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FieldConfig {
    /// Standard deviation of the Gaussian around an occupied cell, metres.
    pub sigma_m: f64,
    /// Cut-off distance of the Gaussian, in multiples of `sigma_m`.
    pub cutoff_sigmas: f64,
}

impl Default for FieldConfig {
    fn default() -> Self {
        // Twice GMapping's 0.05 m: a wider basin keeps the particles' matches from
        // locking onto the wrong wall on long, sparse beams (ACES), at no cost in accuracy
        // on Intel (measured; see the README).
        FieldConfig {
            sigma_m: 0.1,
            cutoff_sigmas: 3.0,
        }
    }
}

impl FieldConfig {
    /// Checks the ranges; the error names the field.
    pub fn validate(&self) -> Result<(), String> {
        if !(self.sigma_m.is_finite() && self.sigma_m > 0.0) {
            return Err(format!("sigma_m is {}, must be > 0", self.sigma_m));
        }
        if !(self.cutoff_sigmas.is_finite()
            && self.cutoff_sigmas >= 1.0
            && self.cutoff_sigmas <= 10.0)
        {
            return Err(format!(
                "cutoff_sigmas is {}, must lie in [1, 10]",
                self.cutoff_sigmas
            ));
        }
        Ok(())
    }
}

/// `floor(x)` as an integer and the fraction `x - floor(x)` in [0, 1), without a libm
/// call (the default x86-64 target has no SSE4.1 `roundss`) and without Rust's saturating
/// float-to-integer conversion, which costs more than the rest of a field sample: adding
/// 1.5 · 2^23 rounds `x` to an integer held in the low mantissa bits. Exact for
/// |x| < 2^22 cells, which [`MapperConfig`](crate::filter::MapperConfig) guarantees
/// (`limits.max_extent_m / resolution_m`); beyond, the cell is wrong but the lookup stays
/// in bounds.
#[inline(always)]
fn floor_split(x: f32) -> (i32, f32) {
    const MAGIC: f32 = 12_582_912.0;
    let shifted = x + MAGIC;
    let rounded = shifted - MAGIC;
    // Branch-free: beams end left and right of the origin in equal numbers, so a branch
    // here would be mispredicted half the time.
    let above = (rounded > x) as i32;
    let i = (shifted.to_bits() as i32)
        .wrapping_sub(MAGIC.to_bits() as i32)
        .wrapping_sub(above);
    (i, x - (rounded - above as f32))
}

/// Field values are stored as `u16` fixed point: `value = stored / FIELD_SCALE`. Half the
/// memory of `f32` keeps a scan's working set in the faster caches; the resolution
/// (1.5·10⁻⁵) is far below the beam noise.
const FIELD_SCALE: f32 = 65535.0;

/// Reused buffers of [`LikelihoodField::update`].
#[derive(Default)]
struct RecomputeScratch {
    candidates: Vec<CellIndex>,
    occupied: Vec<CellIndex>,
    /// Recomputed values over the candidates' bounding box, row-major.
    best: Vec<u16>,
}

/// One tile of field values in [0, 1] (fixed point, see `FIELD_SCALE`).
#[derive(Clone)]
pub struct FieldTile([u16; TILE_CELLS]);

impl FieldTile {
    /// The stored values at `o` and its `+x`, `+y` and `+x+y` neighbours, in this tile.
    #[inline(always)]
    fn corners(&self, o: usize) -> [f32; 4] {
        // One bounds check for the window instead of one per value.
        let v = &self.0[o..o + TILE_SIZE + 2];
        [
            v[0] as f32,
            v[1] as f32,
            v[TILE_SIZE] as f32,
            v[TILE_SIZE + 1] as f32,
        ]
    }
}

/// The tile of the last lookup, for a run of lookups that mostly stay in one tile.
struct TileCache<'a> {
    index: TileIndex,
    tile: Option<&'a FieldTile>,
}

impl Default for TileCache<'_> {
    fn default() -> Self {
        TileCache {
            index: TileIndex {
                x: i32::MIN,
                y: i32::MIN,
            },
            tile: None,
        }
    }
}

impl<'a> TileCache<'a> {
    /// The stored values of the cells `c`, `+x`, `+y`, `+x+y` of `field` (zero where no
    /// tile exists); the tile is looked up only when it is not the last one.
    #[inline(always)]
    fn corners(&mut self, field: &'a LikelihoodField, c: CellIndex) -> [f32; 4] {
        let last = TILE_SIZE as i32 - 1;
        let (x, y) = (c.x & last, c.y & last);
        if x < last && y < last {
            // All four cells lie in one tile.
            let ti = c.tile();
            if ti != self.index {
                self.index = ti;
                self.tile = field.tiles.get(ti).map(|t| &**t);
            }
            match self.tile {
                None => [0.0; 4],
                Some(t) => t.corners(y as usize * TILE_SIZE + x as usize),
            }
        } else {
            field.corners_across_tiles(c)
        }
    }
}

/// Bilinear interpolation of four stored values, as a field value.
#[inline(always)]
fn lerp2(v00: f32, v10: f32, v01: f32, v11: f32, ax: f32, ay: f32) -> f32 {
    let bottom = v00 + (v10 - v00) * ax;
    let top = v01 + (v11 - v01) * ax;
    (bottom + (top - bottom) * ay) * (1.0 / FIELD_SCALE)
}

impl Default for FieldTile {
    fn default() -> Self {
        FieldTile([0; TILE_CELLS])
    }
}

/// The tiles the box `lo..=hi` touches, each with the box's columns and rows inside it
/// (inclusive ranges of cell indices).
fn tiles_in_box(
    lo: CellIndex,
    hi: CellIndex,
) -> impl Iterator<Item = (TileIndex, (i32, i32), (i32, i32))> {
    let (tlo, thi) = (lo.tile(), hi.tile());
    (tlo.y..=thi.y).flat_map(move |ty| {
        (tlo.x..=thi.x).map(move |tx| {
            let ti = TileIndex { x: tx, y: ty };
            let base = ti.cell(0, 0);
            let last = TILE_SIZE as i32 - 1;
            (
                ti,
                (lo.x.max(base.x), hi.x.min(base.x + last)),
                (lo.y.max(base.y), hi.y.min(base.y + last)),
            )
        })
    })
}

/// `dst[i] = max(dst[i], src[i])`, in a form the compiler vectorises.
#[inline]
fn max_into(dst: &mut [u16], src: &[u16]) {
    for (d, &k) in dst.iter_mut().zip(src) {
        *d = (*d).max(k);
    }
}

/// The likelihood field of one grid.
#[derive(Clone)]
pub struct LikelihoodField {
    geometry: GridGeometry,
    radius: i32,
    /// `(2r+1)²` kernel values (fixed point), row-major, centre at `(r, r)`.
    kernel: Arc<[u16]>,
    tiles: TileTable<FieldTile>,
}

impl std::fmt::Debug for LikelihoodField {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LikelihoodField")
            .field("radius_cells", &self.radius)
            .field("tiles", &self.tiles.present().count())
            .finish()
    }
}

impl LikelihoodField {
    /// An empty field (no occupied cells) for grids of `geometry`.
    pub fn new(geometry: GridGeometry, cfg: &FieldConfig) -> Self {
        let res = geometry.resolution_m();
        let radius = ((cfg.sigma_m * cfg.cutoff_sigmas / res).ceil() as i32).clamp(1, 32);
        let cutoff2 = (cfg.sigma_m * cfg.cutoff_sigmas).powi(2);
        let side = (2 * radius + 1) as usize;
        let mut kernel = vec![0u16; side * side];
        for dy in -radius..=radius {
            for dx in -radius..=radius {
                let d2 = ((dx * dx + dy * dy) as f64) * res * res;
                let v = if d2 <= cutoff2 {
                    ((-d2 / (2.0 * cfg.sigma_m * cfg.sigma_m)).exp() * FIELD_SCALE as f64).round()
                        as u16
                } else {
                    0
                };
                kernel[(dy + radius) as usize * side + (dx + radius) as usize] = v;
            }
        }
        LikelihoodField {
            geometry,
            radius,
            kernel: kernel.into(),
            tiles: TileTable::default(),
        }
    }

    /// The field of `grid`, computed from scratch.
    pub fn from_grid(grid: &TiledGrid, cfg: &FieldConfig) -> Self {
        let mut f = LikelihoodField::new(*grid.geometry(), cfg);
        let occupied: Vec<CellIndex> = grid
            .tiles()
            .filter(|(_, t)| t.occupied_count() > 0)
            .flat_map(|(ti, t)| {
                (0..TILE_CELLS)
                    .filter(|&o| crate::grid::is_occupied_raw(t.raw(o)))
                    .map(move |o| ti.cell(o % TILE_SIZE, o / TILE_SIZE))
            })
            .collect();
        for c in occupied {
            f.stamp(c);
        }
        f
    }

    /// Cut-off radius in cells.
    pub fn radius_cells(&self) -> i32 {
        self.radius
    }

    /// The grid geometry the field is defined on.
    pub fn geometry(&self) -> &GridGeometry {
        &self.geometry
    }

    fn cover(&mut self, lo: CellIndex, hi: CellIndex) {
        self.tiles.grow_to_cover(lo.tile(), hi.tile(), 2);
    }

    /// Calls `f(row, x0, y)` for every row of the box `lo..=hi` within each tile, `row`
    /// being the tile's cells `(x0..=x1, y)`, visiting one tile at a time so that each tile
    /// is made writable once. The table must cover the box.
    fn for_each_row_in_box(
        &mut self,
        lo: CellIndex,
        hi: CellIndex,
        mut f: impl FnMut(&mut [u16], i32, i32),
    ) {
        for (ti, (x0, x1), (y0, y1)) in tiles_in_box(lo, hi) {
            let Some(tile) = self.tiles.get_mut(ti) else {
                continue;
            };
            let base = ti.cell(0, 0);
            for y in y0..=y1 {
                let row = ((y - base.y) as usize) * TILE_SIZE;
                let cells = row + (x0 - base.x) as usize..=row + (x1 - base.x) as usize;
                f(&mut tile.0[cells], x0, y);
            }
        }
    }

    /// Adds the kernel of an occupied cell `c` (each cell keeps the larger value), a row
    /// at a time so that the compiler can vectorise the maximum.
    fn stamp(&mut self, c: CellIndex) {
        let r = self.radius;
        let (lo, hi) = (
            CellIndex::new(c.x - r, c.y - r),
            CellIndex::new(c.x + r, c.y + r),
        );
        self.cover(lo, hi);
        let kernel = Arc::clone(&self.kernel);
        let side = (2 * r + 1) as usize;
        self.for_each_row_in_box(lo, hi, |row, x0, y| {
            let start = (y - c.y + r) as usize * side + (x0 - c.x + r) as usize;
            max_into(row, &kernel[start..start + row.len()]);
        });
    }

    /// Recomputes the values around `c`, a cell that stopped being occupied. Only cells
    /// whose value `c` could have given (value ≤ kernel(q − c)) can change; the others
    /// owe their value to another, nearer occupied cell and are left alone.
    fn recompute_around(&mut self, grid: &TiledGrid, c: CellIndex, scratch: &mut RecomputeScratch) {
        let r = self.radius;
        let side = 2 * r + 1;
        scratch.candidates.clear();
        let (mut cand_lo, mut cand_hi) = (c, c);
        for dy in -r..=r {
            for dx in -r..=r {
                let k = self.kernel[((dy + r) * side + dx + r) as usize];
                let q = CellIndex::new(c.x + dx, c.y + dy);
                let v = self.stored(q);
                if k > 0 && v <= k {
                    scratch.candidates.push(q);
                    cand_lo = CellIndex::new(cand_lo.x.min(q.x), cand_lo.y.min(q.y));
                    cand_hi = CellIndex::new(cand_hi.x.max(q.x), cand_hi.y.max(q.y));
                }
            }
        }
        if scratch.candidates.is_empty() {
            return;
        }
        // The occupied cells that can reach a candidate: within `r` of the candidates'
        // bounding box.
        scratch.occupied.clear();
        let (lo, hi) = (
            CellIndex::new(cand_lo.x - r, cand_lo.y - r),
            CellIndex::new(cand_hi.x + r, cand_hi.y + r),
        );
        for (ti, (x0, x1), (y0, y1)) in tiles_in_box(lo, hi) {
            let Some(tile) = grid.tile(ti).filter(|t| t.occupied_count() > 0) else {
                continue;
            };
            let base = ti.cell(0, 0);
            for y in y0..=y1 {
                let row = ((y - base.y) as usize) * TILE_SIZE;
                for x in x0..=x1 {
                    if crate::grid::is_occupied_raw(tile.raw(row + (x - base.x) as usize)) {
                        scratch.occupied.push(CellIndex::new(x, y));
                    }
                }
            }
        }
        // The best kernel value each cell of the candidates' box gets from those occupied
        // cells, one kernel row at a time (as `stamp` does).
        let bw = (cand_hi.x - cand_lo.x + 1) as usize;
        scratch.best.clear();
        scratch
            .best
            .resize(bw * (cand_hi.y - cand_lo.y + 1) as usize, 0);
        for o in &scratch.occupied {
            let (x0, x1) = ((o.x - r).max(cand_lo.x), (o.x + r).min(cand_hi.x));
            let (y0, y1) = ((o.y - r).max(cand_lo.y), (o.y + r).min(cand_hi.y));
            if x0 > x1 {
                continue;
            }
            let n = (x1 - x0 + 1) as usize;
            for y in y0..=y1 {
                let k0 = ((y - o.y + r) * side + (x0 - o.x + r)) as usize;
                let b0 = (y - cand_lo.y) as usize * bw + (x0 - cand_lo.x) as usize;
                max_into(&mut scratch.best[b0..b0 + n], &self.kernel[k0..k0 + n]);
            }
        }
        for i in 0..scratch.candidates.len() {
            let q = scratch.candidates[i];
            let best = scratch.best[(q.y - cand_lo.y) as usize * bw + (q.x - cand_lo.x) as usize];
            if self.stored(q) != best {
                self.cover(q, q);
                if let Some(t) = self.tiles.get_mut(q.tile()) {
                    t.0[q.offset_in_tile()] = best;
                }
            }
        }
    }

    /// Brings the field up to date after the cells `flipped` changed their occupied state
    /// in `grid` (as reported by [`TiledGrid::insert_scan`]).
    pub fn update(&mut self, grid: &TiledGrid, flipped: &[CellIndex]) {
        let mut occ = RecomputeScratch::default();
        for &c in flipped {
            if grid.is_occupied(c) {
                self.stamp(c);
            }
        }
        for &c in flipped {
            if !grid.is_occupied(c) {
                self.recompute_around(grid, c, &mut occ);
            }
        }
    }

    /// Stored (fixed-point) value of one cell; 0 where no tile exists.
    #[inline]
    fn stored(&self, c: CellIndex) -> u16 {
        self.tiles
            .get(c.tile())
            .map_or(0, |t| t.0[c.offset_in_tile()])
    }

    /// Stored (fixed-point) value of one cell, as `f32`.
    #[inline]
    fn raw(&self, c: CellIndex) -> f32 {
        self.stored(c) as f32
    }

    /// Field value of one cell.
    #[inline]
    pub fn value(&self, c: CellIndex) -> f32 {
        self.stored(c) as f32 / FIELD_SCALE
    }

    /// The field over the cells `lo..=hi` (inclusive corners) as a dense [`ScorePatch`] for
    /// [`branch_and_bound`](super::branch_and_bound): cell (0, 0) of the patch is `lo`. An
    /// empty range (`hi` below `lo` on either axis) gives an empty patch.
    pub fn score_patch(&self, lo: CellIndex, hi: CellIndex) -> ScorePatch {
        let width = (hi.x as i64 - lo.x as i64 + 1).max(0) as usize;
        let height = (hi.y as i64 - lo.y as i64 + 1).max(0) as usize;
        let mut values = Vec::with_capacity(width * height);
        for row in 0..height as i32 {
            for col in 0..width as i32 {
                values.push(self.value(CellIndex::new(lo.x + col, lo.y + row)));
            }
        }
        let origin = self.geometry.cell_center(lo);
        ScorePatch {
            origin_x_m: origin.x,
            origin_y_m: origin.y,
            resolution_m: self.geometry.resolution_m(),
            width,
            height,
            values,
        }
    }

    /// The field at a point given in cell units (`x / resolution`), bilinearly
    /// interpolated between cell centres.
    #[inline(always)]
    pub fn sample(&self, x_cells: f32, y_cells: f32) -> f32 {
        let (cx, ax) = floor_split(x_cells - 0.5);
        let (cy, ay) = floor_split(y_cells - 0.5);
        let [v00, v10, v01, v11] = TileCache::default().corners(self, CellIndex::new(cx, cy));
        lerp2(v00, v10, v01, v11, ax, ay)
    }

    /// The sum of [`sample`](Self::sample) over `points` (cell units), in order: the same
    /// value, faster. The points go in chunks through passes the compiler can vectorise
    /// (the cell split and the interpolation), with only the lookups one by one; a scan's
    /// consecutive endpoints mostly fall in the same tile, so the tile is looked up only
    /// when it changes.
    #[inline]
    pub fn sum_samples(&self, points: impl Iterator<Item = (f32, f32)>) -> f32 {
        self.sum_mapped_samples(points, |v| v)
    }

    /// The sum of `f` of [`sample`](Self::sample) over `points`, in order, as
    /// [`sum_samples`](Self::sum_samples) computes it.
    #[inline(always)]
    pub fn sum_mapped_samples(
        &self,
        mut points: impl Iterator<Item = (f32, f32)>,
        f: impl Fn(f32) -> f32,
    ) -> f32 {
        const CHUNK: usize = 64;
        let mut sum = 0.0f32;
        let mut cache = TileCache::default();
        let (mut xs, mut ys) = ([0.0f32; CHUNK], [0.0f32; CHUNK]);
        let (mut ix, mut iy) = ([0i32; CHUNK], [0i32; CHUNK]);
        let mut corners = [[0.0f32; 4]; CHUNK];
        let mut values = [0.0f32; CHUNK];
        loop {
            let mut n = 0;
            for (x, y) in points.by_ref().take(CHUNK) {
                xs[n] = x;
                ys[n] = y;
                n += 1;
            }
            if n == 0 {
                break;
            }
            for k in 0..n {
                let (cx, ax) = floor_split(xs[k] - 0.5);
                let (cy, ay) = floor_split(ys[k] - 0.5);
                ix[k] = cx;
                iy[k] = cy;
                xs[k] = ax;
                ys[k] = ay;
            }
            for k in 0..n {
                corners[k] = cache.corners(self, CellIndex::new(ix[k], iy[k]));
            }
            for k in 0..n {
                let [v00, v10, v01, v11] = corners[k];
                values[k] = lerp2(v00, v10, v01, v11, xs[k], ys[k]);
            }
            for &v in &values[..n] {
                sum += f(v);
            }
            if n < CHUNK {
                break;
            }
        }
        sum
    }

    /// The stored values of the cells `c`, `+x`, `+y`, `+x+y`, across tile borders.
    #[cold]
    #[inline(never)]
    fn corners_across_tiles(&self, c: CellIndex) -> [f32; 4] {
        [
            self.raw(c),
            self.raw(CellIndex::new(c.x + 1, c.y)),
            self.raw(CellIndex::new(c.x, c.y + 1)),
            self.raw(CellIndex::new(c.x + 1, c.y + 1)),
        ]
    }

    /// Number of field tiles that exist.
    pub fn tile_count(&self) -> usize {
        self.tiles.present().count()
    }

    /// Bytes of the field tiles not yet in `seen` (which collects tile addresses), so that
    /// a set of fields can be measured with each shared tile counted once.
    pub fn unique_bytes(&self, seen: &mut std::collections::HashSet<usize>) -> u64 {
        let mut b = 0;
        for t in self.tiles.present() {
            if seen.insert(Arc::as_ptr(t) as usize) {
                b += std::mem::size_of::<FieldTile>() as u64;
            }
        }
        b
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::Point2;
    use crate::grid::{InsertScratch, LogOddsConfig, MapLimits, WorldBeam};
    use rand::{Rng, SeedableRng};

    fn grid() -> TiledGrid {
        TiledGrid::new(
            GridGeometry::new(0.05).unwrap(),
            &LogOddsConfig::default(),
            MapLimits::default(),
        )
    }

    fn assert_same_field(a: &LikelihoodField, b: &LikelihoodField, lo: CellIndex, hi: CellIndex) {
        for y in lo.y..=hi.y {
            for x in lo.x..=hi.x {
                let c = CellIndex::new(x, y);
                assert_eq!(a.value(c), b.value(c), "field differs at {c:?}");
            }
        }
    }

    #[test]
    fn the_chunked_sum_equals_sampling_point_by_point_in_order() {
        let mut g = grid();
        let mut scratch = InsertScratch::default();
        // Walls across several tiles, with unobserved tiles around them.
        let beams: Vec<WorldBeam> = (0..400)
            .map(|i| WorldBeam {
                end: Point2::new(-4.0 + 0.02 * i as f64, 3.3 + 0.5 * ((i / 50) % 2) as f64),
                hit: true,
            })
            .collect();
        g.insert_scan(Point2::new(0.0, 0.0), &beams, &mut scratch)
            .unwrap();
        let f = LikelihoodField::from_grid(&g, &FieldConfig::default());
        let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(3);
        let points: Vec<(f32, f32)> = (0..300)
            .map(|_| (rng.gen_range(-100.0..100.0), rng.gen_range(50.0..90.0)))
            .chain((0..100).map(|i| (63.5 + 0.01 * i as f32, 63.9 + 0.002 * i as f32)))
            .collect();
        for n in [0, 1, 63, 64, 65, 200, 400] {
            let mut one_by_one = 0.0f32;
            for &(x, y) in &points[..n] {
                one_by_one += f.sample(x, y);
            }
            assert_eq!(
                f.sum_samples(points[..n].iter().copied()),
                one_by_one,
                "n = {n}"
            );
        }
        assert!(f.sum_samples(points.iter().copied()) > 1.0);
        // A mapped sum is the sum of the mapped samples, in the same order.
        let mapped: f32 = points.iter().map(|&(x, y)| f.sample(x, y).powi(4)).sum();
        assert_eq!(
            f.sum_mapped_samples(points.iter().copied(), |v| v.powi(4)),
            mapped
        );
    }

    #[test]
    fn a_sample_interpolates_the_four_cells_around_it_inside_a_tile_and_across_its_borders() {
        let mut g = grid();
        let mut scratch = InsertScratch::default();
        // A wall along y = 3.175 m (cells 63 and 64 are on either side of the tile border
        // at 3.2 m) and one along x = 3.175 m, so that every kind of corner has values.
        let beams: Vec<WorldBeam> = (0..300)
            .flat_map(|i| {
                let t = -1.0 + 0.02 * i as f64;
                [
                    WorldBeam {
                        end: Point2::new(t, 3.175),
                        hit: true,
                    },
                    WorldBeam {
                        end: Point2::new(3.175, t),
                        hit: true,
                    },
                ]
            })
            .collect();
        g.insert_scan(Point2::new(1.0, 1.0), &beams, &mut scratch)
            .unwrap();
        let f = LikelihoodField::from_grid(&g, &FieldConfig::default());
        let reference = |x: f32, y: f32| {
            let (fx, fy) = ((x - 0.5).floor(), (y - 0.5).floor());
            let (ax, ay) = (x - 0.5 - fx, y - 0.5 - fy);
            let (cx, cy) = (fx as i32, fy as i32);
            let v = |dx, dy| f.value(CellIndex::new(cx + dx, cy + dy));
            let bottom = v(0, 0) + (v(1, 0) - v(0, 0)) * ax;
            let top = v(0, 1) + (v(1, 1) - v(0, 1)) * ax;
            bottom + (top - bottom) * ay
        };
        let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(11);
        let mut checked = 0;
        for _ in 0..4000 {
            // Cell units around the tile corner at (64, 64), half of them within a cell of
            // a border.
            let (x, y): (f32, f32) = (rng.gen_range(40.0..90.0), rng.gen_range(40.0..90.0));
            let (x, y) = if rng.gen_bool(0.5) {
                (64.0 + (x - 64.0) * 0.04, 64.0 + (y - 64.0) * 0.04)
            } else {
                (x, y)
            };
            let (got, want) = (f.sample(x, y), reference(x, y));
            assert!(
                (got - want).abs() < 1e-5,
                "({x}, {y}): {got} against {want}"
            );
            checked += usize::from(want > 0.01);
        }
        assert!(checked > 1000, "{checked} samples near the walls");
    }

    #[test]
    fn the_cell_split_is_floor_and_fraction() {
        for x in [
            -1.0e6f32, -3.5, -2.0, -0.75, -1.0e-7, 0.0, 0.25, 0.5, 1.5, 2.5, 99.999, 1.0e6,
        ] {
            let (i, a) = floor_split(x);
            assert_eq!(i as f32, x.floor(), "{x}");
            assert_eq!(a, x - x.floor(), "{x}");
        }
    }

    #[test]
    fn field_peaks_on_occupied_cells_and_vanishes_past_the_cutoff() {
        let mut g = grid();
        g.update_cell(CellIndex::new(0, 0), true).unwrap();
        // sigma one cell, cut off at 3 sigma: exp(-1/2) one cell away, nothing at 4 cells.
        let cfg = FieldConfig {
            sigma_m: 0.05,
            cutoff_sigmas: 3.0,
        };
        let f = LikelihoodField::from_grid(&g, &cfg);
        assert_eq!(f.value(CellIndex::new(0, 0)), 1.0);
        assert!((f.value(CellIndex::new(1, 0)) - (-0.5f32).exp()).abs() < 1e-4);
        assert!(f.value(CellIndex::new(3, 0)) > 0.0);
        assert_eq!(f.value(CellIndex::new(4, 0)), 0.0);
        // Bilinear: at a cell centre the sample is the cell's value; between two cells it is
        // their mean.
        assert!((f.sample(0.5, 0.5) - 1.0).abs() < 1e-6);
        let mid = f.sample(1.0, 0.5);
        assert!((mid - (1.0 + f.value(CellIndex::new(1, 0))) / 2.0).abs() < 1e-6);
    }

    #[test]
    fn incremental_field_equals_field_from_scratch_across_tile_borders() {
        // Random scans from positions near a tile corner (cells 64, 64 and 0, 0) so that
        // flips happen on both sides of tile borders, including flips back to free.
        let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(7);
        let cfg = FieldConfig::default();
        let mut g = grid();
        let mut f = LikelihoodField::new(*g.geometry(), &cfg);
        let mut s = InsertScratch::default();
        for step in 0..60 {
            let origin = Point2::new(rng.gen_range(2.9..3.5), rng.gen_range(-0.3..0.3));
            let beams: Vec<WorldBeam> = (0..40)
                .map(|_| WorldBeam {
                    end: Point2::new(rng.gen_range(0.0..6.5), rng.gen_range(-3.3..3.3)),
                    hit: rng.gen_bool(0.8),
                })
                .collect();
            g.insert_scan(origin, &beams, &mut s).unwrap();
            f.update(&g, &s.flipped);
            if step % 10 == 9 {
                let fresh = LikelihoodField::from_grid(&g, &cfg);
                assert_same_field(
                    &f,
                    &fresh,
                    CellIndex::new(-10, -80),
                    CellIndex::new(140, 80),
                );
            }
        }
    }

    #[test]
    fn a_cell_that_stops_being_occupied_leaves_the_field_on_the_other_tile_too() {
        let cfg = FieldConfig::default();
        let mut g = grid();
        let wall = CellIndex::new(63, 10); // last column of tile 0; its kernel reaches tile 1
        g.update_cell(wall, true).unwrap();
        let mut f = LikelihoodField::from_grid(&g, &cfg);
        assert!(f.value(CellIndex::new(64, 10)) > 0.5);
        let mut flipped = Vec::new();
        while g.is_occupied(wall) {
            if g.update_cell(wall, false).unwrap() {
                flipped.push(wall);
            }
        }
        f.update(&g, &flipped);
        assert_eq!(f.value(CellIndex::new(64, 10)), 0.0);
        assert_eq!(f.value(wall), 0.0);
    }

    #[test]
    fn cloned_field_is_not_changed_by_its_siblings_update() {
        let cfg = FieldConfig::default();
        let mut g = grid();
        g.update_cell(CellIndex::new(5, 5), true).unwrap();
        let f = LikelihoodField::from_grid(&g, &cfg);
        let mut f2 = f.clone();
        let mut g2 = g.clone();
        g2.update_cell(CellIndex::new(20, 5), true).unwrap();
        f2.update(&g2, &[CellIndex::new(20, 5)]);
        assert_eq!(f.value(CellIndex::new(20, 5)), 0.0);
        assert_eq!(f2.value(CellIndex::new(20, 5)), 1.0);
    }
}
