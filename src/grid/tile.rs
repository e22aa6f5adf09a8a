//! One square tile of cells: log-odds plus a "known" bit per cell. Tiles live behind `Arc`
//! in the grid's table, so cloning a grid shares them and writing copies only the written one.

use super::cell::TILE_CELLS;
use bitvec::prelude::*;

type KnownBits = BitArr!(for TILE_CELLS, in u64, Lsb0);

/// A `TILE_SIZE × TILE_SIZE` block of cells, row-major.
#[derive(Clone)]
pub struct Tile {
    /// Log-odds in fixed point (see [`LOG_ODDS_UNITS`](super::log_odds::LOG_ODDS_UNITS)).
    log_odds: [i16; TILE_CELLS],
    known: KnownBits,
    /// Number of cells with `is_occupied(log_odds)`, kept up to date by the setters.
    occupied: u32,
}

impl Default for Tile {
    fn default() -> Self {
        Tile {
            log_odds: [0; TILE_CELLS],
            known: BitArray::ZERO,
            occupied: 0,
        }
    }
}

impl std::fmt::Debug for Tile {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Tile")
            .field("known_cells", &self.known.count_ones())
            .field("occupied_cells", &self.occupied)
            .finish()
    }
}

impl Tile {
    /// Log-odds of the cell at `offset`.
    #[inline]
    pub fn log_odds(&self, offset: usize) -> f32 {
        super::log_odds::raw_to_log_odds(self.log_odds[offset])
    }

    /// Log-odds of the cell at `offset` as stored (fixed point).
    #[inline]
    pub fn raw(&self, offset: usize) -> i16 {
        self.log_odds[offset]
    }

    /// Whether the cell at `offset` was ever observed.
    #[inline]
    pub fn is_known(&self, offset: usize) -> bool {
        self.known[offset]
    }

    /// Number of occupied cells in the tile.
    #[inline]
    pub fn occupied_count(&self) -> u32 {
        self.occupied
    }

    /// Number of observed cells in the tile.
    pub fn known_count(&self) -> usize {
        self.known.count_ones()
    }

    /// Sets a cell's log-odds (rounded to the cells' step), marks it known, and returns
    /// whether its occupied state changed.
    #[inline]
    pub fn set(&mut self, offset: usize, l: f32) -> bool {
        self.set_raw(offset, super::log_odds::log_odds_to_raw(l))
    }

    /// [`set`](Self::set) with a stored value.
    #[inline]
    pub fn set_raw(&mut self, offset: usize, l: i16) -> bool {
        self.known.set(offset, true);
        self.replace(offset, l)
    }

    /// Stores `l` at `offset` and keeps the occupied count; whether the occupied state
    /// changed.
    #[inline]
    fn replace(&mut self, offset: usize, l: i16) -> bool {
        let before = super::log_odds::is_occupied_raw(self.log_odds[offset]);
        let after = super::log_odds::is_occupied_raw(l);
        self.log_odds[offset] = l;
        if before != after {
            if after {
                self.occupied += 1;
            } else {
                self.occupied -= 1;
            }
        }
        before != after
    }

    /// Updates the 64 cells `64·word .. 64·word + 63` by the bits of `seen` (the cells a
    /// scan saw) and `hit` (those it saw occupied): a hit or a miss for each, each marked
    /// known, a word of known bits at once. Calls `flipped` with the offset of every cell
    /// whose occupied state changed.
    #[inline]
    pub fn update_word(
        &mut self,
        word: usize,
        seen: u64,
        hit: u64,
        u: &super::log_odds::LogOddsUpdate,
        mut flipped: impl FnMut(usize),
    ) {
        self.known.as_raw_mut_slice()[word] |= seen;
        let mut rest = seen;
        while rest != 0 {
            let b = rest.trailing_zeros() as usize;
            rest &= rest - 1;
            let offset = word * 64 + b;
            let l = self.log_odds[offset];
            let nl = if hit & (1 << b) != 0 {
                u.apply_hit(l)
            } else {
                u.apply_miss(l)
            };
            if self.replace(offset, nl) {
                flipped(offset);
            }
        }
    }

    /// Approximate heap bytes of one tile.
    pub const BYTES: usize = TILE_CELLS * 2 + TILE_CELLS / 8 + 16;
}
