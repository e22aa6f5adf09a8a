//! Integer line traversal between two cells (Bresenham 1965): the cells a beam crosses.

use super::cell::{CellIndex, TileIndex, TILE_SIZE};

/// Calls `visit` for every cell on the digital line from `from` to `to`, `from` first,
/// `to` last (both included). Steps are 8-connected; each cell is visited once.
#[inline]
pub fn for_each_cell_on_line(from: CellIndex, to: CellIndex, mut visit: impl FnMut(CellIndex)) {
    let mut c = from;
    walk(from, to, |step| {
        match step {
            Step::X(s) => c.x += s,
            Step::Y(s) => c.y += s,
            Step::Visit => visit(c),
        };
        true
    });
}

/// A visitor of [`for_each_cell_on_line_by_tile`].
pub trait TileLineVisitor {
    /// The line enters tile `t` (also called for the first cell's tile).
    fn enter(&mut self, t: TileIndex);
    /// The next cell, by its offset in the tile last entered; `false` ends the walk.
    fn cell(&mut self, offset: usize) -> bool;
}

/// The cells of [`for_each_cell_on_line`], for visitors that address cells by tile: the
/// walk tells `visitor` each tile as the line enters it, then each cell by its offset in
/// that tile, until the line ends or the visitor says stop. Cheaper than working out each
/// cell's tile: only a step across a tile border costs more than an add.
#[inline]
pub fn for_each_cell_on_line_by_tile(
    from: CellIndex,
    to: CellIndex,
    visitor: &mut impl TileLineVisitor,
) {
    let mask = TILE_SIZE as i32 - 1;
    let mut c = from;
    let mut offset = c.offset_in_tile();
    visitor.enter(c.tile());
    walk(from, to, |step| {
        // The coordinate that moved, its step, and the offset's stride along it.
        let (coord, s, stride) = match step {
            Step::Visit => return visitor.cell(offset),
            Step::X(s) => {
                c.x += s;
                (c.x, s, 1)
            }
            Step::Y(s) => {
                c.y += s;
                (c.y, s, TILE_SIZE as isize)
            }
        };
        // The coordinate inside the tile wrapped: a new tile.
        if coord & mask == (if s > 0 { 0 } else { mask }) {
            visitor.enter(c.tile());
            offset = c.offset_in_tile();
        } else {
            offset = offset.wrapping_add((s as isize * stride) as usize);
        }
        true
    });
}

/// One event of [`walk`].
#[derive(Clone, Copy)]
enum Step {
    /// Visit the current cell.
    Visit,
    /// Move by ±1 in x.
    X(i32),
    /// Move by ±1 in y.
    Y(i32),
}

/// The all-octant form of Bresenham's error loop (`err = dx - dy`; step x when
/// `2·err ≥ -dy`, step y when `2·err ≤ dx`), written per major axis: the major coordinate
/// steps on every cell, so only the minor step needs a test, and the loop runs a known
/// number of times (`same_cells_as_the_two_test_error_loop` checks the two forms against
/// each other). Emits `Visit` for every cell, the two ends included, and the moves between;
/// stops when `emit` returns `false`.
#[inline(always)]
fn walk(from: CellIndex, to: CellIndex, mut emit: impl FnMut(Step) -> bool) {
    let dx = (to.x as i64 - from.x as i64).abs();
    let dy = -(to.y as i64 - from.y as i64).abs();
    let sx = if from.x < to.x { 1 } else { -1 };
    let sy = if from.y < to.y { 1 } else { -1 };
    let mut err = dx + dy;
    if dx >= -dy {
        // x-major: `2·err ≥ dy` holds on every step.
        for _ in 0..dx {
            if !emit(Step::Visit) {
                return;
            }
            let e2 = 2 * err;
            err += dy;
            emit(Step::X(sx));
            if e2 <= dx {
                err += dx;
                emit(Step::Y(sy));
            }
        }
    } else {
        // y-major: `2·err ≤ dx` holds on every step.
        for _ in 0..-dy {
            if !emit(Step::Visit) {
                return;
            }
            let e2 = 2 * err;
            if e2 >= dy {
                err += dy;
                emit(Step::X(sx));
            }
            err += dx;
            emit(Step::Y(sy));
        }
    }
    emit(Step::Visit);
}

#[cfg(test)]
mod tests {
    use super::*;

    fn line(a: (i32, i32), b: (i32, i32)) -> Vec<(i32, i32)> {
        let mut v = Vec::new();
        for_each_cell_on_line(CellIndex::new(a.0, a.1), CellIndex::new(b.0, b.1), |c| {
            v.push((c.x, c.y))
        });
        v
    }

    #[test]
    fn line_starts_and_ends_at_the_given_cells() {
        for (a, b) in [
            ((0, 0), (7, 3)),
            ((-5, 2), (3, -9)),
            ((4, 4), (4, -4)),
            ((-70, 0), (65, 1)),
        ] {
            let v = line(a, b);
            assert_eq!(v[0], a);
            assert_eq!(*v.last().unwrap(), b);
            let expected = (b.0 - a.0).abs().max((b.1 - a.1).abs()) as usize + 1;
            assert_eq!(
                v.len(),
                expected,
                "8-connected line visits max(|dx|,|dy|)+1 cells"
            );
        }
    }

    #[test]
    fn consecutive_cells_are_neighbours() {
        let v = line((-3, 11), (17, -2));
        for w in v.windows(2) {
            assert!((w[0].0 - w[1].0).abs() <= 1 && (w[0].1 - w[1].1).abs() <= 1);
        }
    }

    /// The textbook loop the per-axis form above must reproduce cell for cell.
    fn two_test_error_loop(from: CellIndex, to: CellIndex) -> Vec<(i32, i32)> {
        let dx = (to.x as i64 - from.x as i64).abs();
        let dy = -(to.y as i64 - from.y as i64).abs();
        let sx = if from.x < to.x { 1 } else { -1 };
        let sy = if from.y < to.y { 1 } else { -1 };
        let (mut x, mut y) = (from.x, from.y);
        let mut err = dx + dy;
        let mut v = Vec::new();
        loop {
            v.push((x, y));
            if x == to.x && y == to.y {
                return v;
            }
            let e2 = 2 * err;
            if e2 >= dy {
                err += dy;
                x += sx;
            }
            if e2 <= dx {
                err += dx;
                y += sy;
            }
        }
    }

    #[test]
    fn same_cells_as_the_two_test_error_loop() {
        // Every direction and length up to 120 cells, and a sample of long beams (a 50 m
        // beam is 1000 cells at 0.05 m).
        let mut ends: Vec<(i32, i32)> = (-120..=120)
            .flat_map(|x| (-120..=120).map(move |y| (x, y)))
            .collect();
        ends.extend((0..720).map(|k| {
            let a = k as f64 * std::f64::consts::PI / 360.0;
            (
                (1003.0 * a.cos()).round() as i32,
                (997.0 * a.sin()).round() as i32,
            )
        }));
        let from = CellIndex::new(7, -3);
        for (x, y) in ends {
            let to = CellIndex::new(from.x + x, from.y + y);
            assert_eq!(
                line((from.x, from.y), (to.x, to.y)),
                two_test_error_loop(from, to),
                "to {to:?}"
            );
        }
    }

    #[test]
    fn by_tile_walk_gives_the_same_cells_and_enters_each_tile_on_arrival() {
        let from = CellIndex::new(-70, 130);
        for (x, y) in [
            (300, 1),
            (-1, 257),
            (129, -128),
            (-200, -190),
            (0, 0),
            (63, 64),
        ] {
            let to = CellIndex::new(from.x + x, from.y + y);
            #[derive(Default)]
            struct Record {
                tile: Option<TileIndex>,
                cells: Vec<CellIndex>,
                entered: Vec<TileIndex>,
            }
            impl TileLineVisitor for Record {
                fn enter(&mut self, t: TileIndex) {
                    self.tile = Some(t);
                    self.entered.push(t);
                }
                fn cell(&mut self, o: usize) -> bool {
                    let t = self.tile.expect("a tile is entered before the first cell");
                    self.cells.push(t.cell(o % TILE_SIZE, o / TILE_SIZE));
                    true
                }
            }
            let mut r = Record::default();
            for_each_cell_on_line_by_tile(from, to, &mut r);
            let (cells, entered) = (r.cells, r.entered);
            let mut expected = Vec::new();
            for_each_cell_on_line(from, to, |c| expected.push(c));
            assert_eq!(cells, expected, "to {to:?}");
            let mut tiles: Vec<_> = expected.iter().map(|c| c.tile()).collect();
            tiles.dedup();
            assert_eq!(entered, tiles, "to {to:?}");
        }
    }

    #[test]
    fn degenerate_line_is_one_cell() {
        assert_eq!(line((2, -3), (2, -3)), vec![(2, -3)]);
    }

    #[test]
    fn axis_aligned_lines_are_straight() {
        assert_eq!(line((0, 0), (3, 0)), vec![(0, 0), (1, 0), (2, 0), (3, 0)]);
        assert_eq!(line((0, 0), (0, -2)), vec![(0, 0), (0, -1), (0, -2)]);
    }
}
