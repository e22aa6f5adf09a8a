//! Integer line traversal between two cells (Bresenham 1965): the cells a beam crosses.

use super::cell::CellIndex;

/// Calls `visit` for every cell on the digital line from `from` to `to`, `from` first,
/// `to` last (both included). Steps are 8-connected; each cell is visited once.
#[inline]
pub fn for_each_cell_on_line(from: CellIndex, to: CellIndex, mut visit: impl FnMut(CellIndex)) {
    let dx = (to.x as i64 - from.x as i64).abs();
    let dy = -(to.y as i64 - from.y as i64).abs();
    let sx = if from.x < to.x { 1 } else { -1 };
    let sy = if from.y < to.y { 1 } else { -1 };
    let (mut x, mut y) = (from.x, from.y);
    let mut err = dx + dy;
    loop {
        visit(CellIndex::new(x, y));
        if x == to.x && y == to.y {
            return;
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
