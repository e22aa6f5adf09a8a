//! Exact Euclidean distance transform of a binary raster.
//!
//! Source: P. F. Felzenszwalb and D. P. Huttenlocher, "Distance Transforms of Sampled
//! Functions", Theory of Computing 8 (2012), 415–428. The squared Euclidean transform is
//! separable: a 1-D transform along every column, then along every row of the result. Each
//! 1-D pass computes the lower envelope of the parabolas `(q - p)² + f(p)` rooted at the
//! sampled points `p` (Algorithm 1 of the paper) in linear time.
//!
//! Points that are not sites carry `f = +inf`; such points never enter the envelope (the
//! paper uses a large finite value instead; skipping them keeps the arithmetic exact and
//! the result `+inf` where a whole raster has no site).

/// Squared Euclidean distance, in cells², from every cell of a `width × height` raster to the
/// nearest cell whose entry in `sites` is `true` (`sites` row-major, `width * height` long).
///
/// Distances are measured between cell centres; a site has distance 0. Where the raster has
/// no site at all, every entry is `f64::INFINITY`. Entries of `sites` past `width * height`
/// are ignored and missing ones count as "no site", so a mismatched slice cannot panic.
pub fn squared_distance_transform(width: usize, height: usize, sites: &[bool]) -> Vec<f64> {
    let n = width * height;
    let mut grid: Vec<f64> = (0..n)
        .map(|i| match sites.get(i) {
            Some(true) => 0.0,
            _ => f64::INFINITY,
        })
        .collect();
    if n == 0 {
        return grid;
    }
    let longest = width.max(height);
    let mut f = vec![0.0; longest];
    let mut d = vec![0.0; longest];
    let mut env = LowerEnvelope::with_capacity(longest);

    // Columns.
    for col in 0..width {
        for row in 0..height {
            f[row] = grid[row * width + col];
        }
        env.transform(&f[..height], &mut d[..height]);
        for row in 0..height {
            grid[row * width + col] = d[row];
        }
    }
    // Rows.
    for row in grid.chunks_exact_mut(width) {
        f[..width].copy_from_slice(row);
        env.transform(&f[..width], row);
    }
    grid
}

/// Scratch space of the 1-D transform: the roots `v` of the parabolas in the envelope and
/// the boundaries `z` between them (names as in the paper).
struct LowerEnvelope {
    v: Vec<usize>,
    z: Vec<f64>,
}

impl LowerEnvelope {
    fn with_capacity(n: usize) -> Self {
        LowerEnvelope {
            v: Vec::with_capacity(n),
            z: Vec::with_capacity(n + 1),
        }
    }

    /// `d[q] = min_p (q - p)² + f[p]` over the finite `f[p]`; `+inf` if none is finite.
    /// `f` and `d` have the same length.
    fn transform(&mut self, f: &[f64], d: &mut [f64]) {
        debug_assert_eq!(f.len(), d.len());
        let v = &mut self.v;
        let z = &mut self.z;
        v.clear();
        z.clear();
        for (q, &fq) in f.iter().enumerate() {
            if !fq.is_finite() {
                continue;
            }
            let qf = q as f64;
            // Pop parabolas hidden by the new one.
            loop {
                let Some(&p) = v.last() else {
                    v.push(q);
                    z.push(f64::NEG_INFINITY);
                    break;
                };
                let pf = p as f64;
                let s = ((fq + qf * qf) - (f[p] + pf * pf)) / (2.0 * (qf - pf));
                // z holds the left boundary of every parabola in v.
                let left = z.last().copied().unwrap_or(f64::NEG_INFINITY);
                if s <= left {
                    v.pop();
                    z.pop();
                } else {
                    v.push(q);
                    z.push(s);
                    break;
                }
            }
        }
        if v.is_empty() {
            d.fill(f64::INFINITY);
            return;
        }
        let mut k = 0;
        for (q, dq) in d.iter_mut().enumerate() {
            let qf = q as f64;
            while k + 1 < v.len() && z[k + 1] < qf {
                k += 1;
            }
            let p = v[k];
            let diff = qf - p as f64;
            *dq = diff * diff + f[p];
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_pcg::Pcg64;

    fn brute_force(width: usize, height: usize, sites: &[bool]) -> Vec<f64> {
        let mut out = vec![f64::INFINITY; width * height];
        for r in 0..height {
            for c in 0..width {
                for sr in 0..height {
                    for sc in 0..width {
                        if sites[sr * width + sc] {
                            let dx = c as f64 - sc as f64;
                            let dy = r as f64 - sr as f64;
                            let d = dx * dx + dy * dy;
                            if d < out[r * width + c] {
                                out[r * width + c] = d;
                            }
                        }
                    }
                }
            }
        }
        out
    }

    #[test]
    fn transform_equals_brute_force_on_random_grids() {
        let mut rng = Pcg64::seed_from_u64(7);
        for trial in 0..300 {
            let width = rng.gen_range(1..=17);
            let height = rng.gen_range(1..=17);
            let density = [0.01, 0.05, 0.2, 0.6][trial % 4];
            let sites: Vec<bool> = (0..width * height).map(|_| rng.gen_bool(density)).collect();
            let fast = squared_distance_transform(width, height, &sites);
            let slow = brute_force(width, height, &sites);
            assert_eq!(fast, slow, "trial {trial}: {width}x{height}");
        }
    }

    #[test]
    fn raster_without_sites_is_infinite_everywhere() {
        let d = squared_distance_transform(4, 3, &[false; 12]);
        assert!(d.iter().all(|v| v.is_infinite()));
    }

    #[test]
    fn single_site_gives_squared_cell_distances() {
        let mut sites = vec![false; 5 * 4];
        sites[5 + 1] = true; // col 1, row 1
        let d = squared_distance_transform(5, 4, &sites);
        assert_eq!(d[5 + 1], 0.0);
        assert_eq!(d[3 * 5 + 4], 9.0 + 4.0);
        assert_eq!(d[0], 2.0);
    }

    #[test]
    fn short_site_slice_counts_missing_cells_as_no_site() {
        let d = squared_distance_transform(3, 1, &[true]);
        assert_eq!(d, vec![0.0, 1.0, 4.0]);
        assert!(squared_distance_transform(0, 5, &[]).is_empty());
    }
}
