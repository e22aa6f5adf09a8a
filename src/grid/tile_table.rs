//! A growable rectangle of optional `Arc` tiles, addressed by [`TileIndex`]. Shared by the
//! occupancy grid and the likelihood field, so both grow and share storage the same way.

use super::cell::TileIndex;
use std::sync::Arc;

/// Rectangle of tiles; absent tiles are `None`. Cloning copies pointers only.
#[derive(Debug)]
pub struct TileTable<T> {
    origin: TileIndex,
    width: usize,
    height: usize,
    slots: Vec<Option<Arc<T>>>,
}

// Not derived: a derive would demand `T: Clone` although only the `Arc`s are cloned.
impl<T> Clone for TileTable<T> {
    fn clone(&self) -> Self {
        TileTable {
            origin: self.origin,
            width: self.width,
            height: self.height,
            slots: self.slots.clone(),
        }
    }
}

impl<T> Default for TileTable<T> {
    fn default() -> Self {
        TileTable {
            origin: TileIndex { x: 0, y: 0 },
            width: 0,
            height: 0,
            slots: Vec::new(),
        }
    }
}

impl<T> TileTable<T> {
    /// First tile, width and height in tiles.
    pub fn bounds(&self) -> (TileIndex, usize, usize) {
        (self.origin, self.width, self.height)
    }

    /// Number of slots (present or not).
    pub fn slot_count(&self) -> usize {
        self.slots.len()
    }

    #[inline]
    fn slot(&self, t: TileIndex) -> Option<usize> {
        let dx = t.x.wrapping_sub(self.origin.x);
        let dy = t.y.wrapping_sub(self.origin.y);
        if dx < 0 || dy < 0 || dx as usize >= self.width || dy as usize >= self.height {
            return None;
        }
        Some(dy as usize * self.width + dx as usize)
    }

    /// True when the table's rectangle contains `t`.
    #[inline]
    pub fn covers(&self, t: TileIndex) -> bool {
        self.slot(t).is_some()
    }

    /// The tile at `t`, if present.
    #[inline]
    pub fn get(&self, t: TileIndex) -> Option<&Arc<T>> {
        self.slot(t).and_then(|s| self.slots[s].as_ref())
    }

    /// Removes the tile at `t` (if any).
    pub fn remove(&mut self, t: TileIndex) {
        if let Some(s) = self.slot(t) {
            self.slots[s] = None;
        }
    }

    /// The rectangle that would cover the current one and `lo..=hi`, as
    /// `(x0, y0, x1, y1)` inclusive.
    pub fn union_bounds(&self, lo: TileIndex, hi: TileIndex) -> (i32, i32, i32, i32) {
        if self.width == 0 {
            return (lo.x, lo.y, hi.x, hi.y);
        }
        (
            lo.x.min(self.origin.x),
            lo.y.min(self.origin.y),
            hi.x.max(self.origin.x + self.width as i32 - 1),
            hi.y.max(self.origin.y + self.height as i32 - 1),
        )
    }

    /// Grows the rectangle to cover `lo..=hi`, with `slack` extra tiles on each side that
    /// grows (so that steady growth does not re-allocate every time). Callers check the
    /// size limit first.
    pub fn grow_to_cover(&mut self, lo: TileIndex, hi: TileIndex, slack: i32) {
        if self.covers(lo) && self.covers(hi) {
            return;
        }
        let (mut x0, mut y0, mut x1, mut y1) = self.union_bounds(lo, hi);
        if self.width > 0 {
            if x0 < self.origin.x {
                x0 -= slack;
            }
            if y0 < self.origin.y {
                y0 -= slack;
            }
            if x1 > self.origin.x + self.width as i32 - 1 {
                x1 += slack;
            }
            if y1 > self.origin.y + self.height as i32 - 1 {
                y1 += slack;
            }
        }
        let (nw, nh) = ((x1 - x0 + 1) as usize, (y1 - y0 + 1) as usize);
        let mut slots: Vec<Option<Arc<T>>> = Vec::with_capacity(nw * nh);
        slots.resize_with(nw * nh, || None);
        for ty in 0..self.height {
            for tx in 0..self.width {
                let gx = (self.origin.x + tx as i32 - x0) as usize;
                let gy = (self.origin.y + ty as i32 - y0) as usize;
                slots[gy * nw + gx] = self.slots[ty * self.width + tx].take();
            }
        }
        self.origin = TileIndex { x: x0, y: y0 };
        self.width = nw;
        self.height = nh;
        self.slots = slots;
    }

    /// Present tiles with their indices.
    pub fn iter(&self) -> impl Iterator<Item = (TileIndex, &Arc<T>)> + '_ {
        self.slots.iter().enumerate().filter_map(move |(s, t)| {
            t.as_ref().map(|t| {
                (
                    TileIndex {
                        x: self.origin.x + (s % self.width) as i32,
                        y: self.origin.y + (s / self.width) as i32,
                    },
                    t,
                )
            })
        })
    }

    /// Present tiles.
    pub fn present(&self) -> impl Iterator<Item = &Arc<T>> + '_ {
        self.slots.iter().flatten()
    }
}

impl<T: Clone + Default> TileTable<T> {
    /// Takes the tile at `t` out of the table (a new default tile if absent), to be
    /// written elsewhere and given back with [`put`](Self::put). `None` if the table does
    /// not cover `t`.
    pub fn take_or_default(&mut self, t: TileIndex) -> Option<Arc<T>> {
        let s = self.slot(t)?;
        Some(self.slots[s].take().unwrap_or_default())
    }

    /// Puts `tile` at `t` (the table must cover `t`; otherwise the tile is dropped).
    pub fn put(&mut self, t: TileIndex, tile: Arc<T>) {
        if let Some(s) = self.slot(t) {
            self.slots[s] = Some(tile);
        }
    }

    /// The tile at `t` for writing: created if absent, copied first if another table shares
    /// it (`Arc::make_mut`). Returns `None` when `t` lies outside the rectangle.
    #[inline]
    pub fn get_mut(&mut self, t: TileIndex) -> Option<&mut T> {
        let s = self.slot(t)?;
        Some(Arc::make_mut(
            self.slots[s].get_or_insert_with(Default::default),
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn growth_keeps_tiles_at_their_indices() {
        let mut t: TileTable<u32> = TileTable::default();
        let a = TileIndex { x: 0, y: 0 };
        let b = TileIndex { x: -3, y: 5 };
        t.grow_to_cover(a, a, 2);
        *t.get_mut(a).unwrap() = 7;
        t.grow_to_cover(b, b, 2);
        *t.get_mut(b).unwrap() = 9;
        assert_eq!(t.get(a).map(|v| **v), Some(7));
        assert_eq!(t.get(b).map(|v| **v), Some(9));
        assert!(t.get(TileIndex { x: 100, y: 0 }).is_none());
        assert!(t.get_mut(TileIndex { x: 100, y: 0 }).is_none());
    }
}
