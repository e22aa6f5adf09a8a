//! A scan's readings, held in a quarter of the memory where that loses nothing.
//!
//! Logs print ranges to the centimetre or the millimetre (Intel's, ACES's and FR079's to
//! the centimetre). A reading printed as `k / 100` parses to the f64 nearest to that
//! quotient, and `k as f64 / 100.0` is that same f64: IEEE division rounds correctly, and
//! so does the parse. So a scan whose every reading is such a quotient (with `k` up to
//! 65,535) is held as `u16` counts and read back bit for bit; any other scan (noise with
//! more digits, NaN, infinities, negative readings, readings beyond 655 m) is held as it
//! came, in f64. The filter, the refinement and the render see the same numbers either
//! way. Holding every scan of a log for the later stages is what this saves on: Intel's
//! 13,631 scans of 180 readings take 4.9 MB instead of 19.6 MB.

use serde::{Deserialize, Serialize};

/// The readings of a scan in metres, in beam order (see the module's documentation).
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(from = "Vec<f64>", into = "Vec<f64>")]
pub struct Ranges(Store);

#[derive(Debug, Clone)]
enum Store {
    /// Reading `i` is `counts[i] as f64 / per_m as f64` exactly.
    Counts { per_m: u16, counts: Vec<u16> },
    /// Readings as they came.
    Float(Vec<f64>),
}

/// The scales tried, counts per metre: centimetres, then millimetres.
const SCALES: [u16; 2] = [100, 1000];

impl Ranges {
    /// Number of readings.
    pub fn len(&self) -> usize {
        match &self.0 {
            Store::Counts { counts, .. } => counts.len(),
            Store::Float(v) => v.len(),
        }
    }

    /// True when the scan has no readings.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Reading `i`, metres.
    ///
    /// # Panics
    /// When `i` is out of bounds, as slice indexing does.
    #[inline]
    pub fn get(&self, i: usize) -> f64 {
        match &self.0 {
            Store::Counts { per_m, counts } => f64::from(counts[i]) / f64::from(*per_m),
            Store::Float(v) => v[i],
        }
    }

    /// The readings in beam order.
    pub fn iter(&self) -> Iter<'_> {
        Iter(match &self.0 {
            Store::Counts { per_m, counts } => Each::Counts(f64::from(*per_m), counts.iter()),
            Store::Float(v) => Each::Float(v.iter()),
        })
    }

    /// The readings as a vector.
    pub fn to_vec(&self) -> Vec<f64> {
        self.iter().collect()
    }

    /// Every `stride`-th reading, from the first (`stride` ≥ 1), held the same way.
    pub fn step_by(&self, stride: usize) -> Ranges {
        let stride = stride.max(1);
        Ranges(match &self.0 {
            Store::Counts { per_m, counts } => Store::Counts {
                per_m: *per_m,
                counts: counts.iter().step_by(stride).copied().collect(),
            },
            Store::Float(v) => Store::Float(v.iter().step_by(stride).copied().collect()),
        })
    }

    /// Bytes the readings take on the heap.
    pub fn heap_bytes(&self) -> usize {
        match &self.0 {
            Store::Counts { counts, .. } => counts.capacity() * std::mem::size_of::<u16>(),
            Store::Float(v) => v.capacity() * std::mem::size_of::<f64>(),
        }
    }

    /// True when the readings are held as counts (a quarter of the bytes).
    pub fn is_compact(&self) -> bool {
        matches!(self.0, Store::Counts { .. })
    }
}

/// The count for `r` at `per_m` per metre, when it reads back as exactly `r`.
fn count_of(r: f64, per_m: u16) -> Option<u16> {
    // -0.0 and the rest fail the bit test below.
    if r.is_nan() || r < 0.0 {
        return None;
    }
    let scale = f64::from(per_m);
    let k = (r * scale).round();
    if k > f64::from(u16::MAX) {
        return None;
    }
    let k = k as u16;
    ((f64::from(k) / scale).to_bits() == r.to_bits()).then_some(k)
}

impl From<Vec<f64>> for Ranges {
    fn from(v: Vec<f64>) -> Self {
        'scales: for per_m in SCALES {
            // Sized exactly: collecting through `Option` would double its way up.
            let mut counts = Vec::with_capacity(v.len());
            for &r in &v {
                match count_of(r, per_m) {
                    Some(k) => counts.push(k),
                    None => continue 'scales,
                }
            }
            return Ranges(Store::Counts { per_m, counts });
        }
        Ranges(Store::Float(v))
    }
}

impl From<Ranges> for Vec<f64> {
    fn from(r: Ranges) -> Self {
        match r.0 {
            Store::Float(v) => v,
            Store::Counts { .. } => r.to_vec(),
        }
    }
}

impl FromIterator<f64> for Ranges {
    fn from_iter<I: IntoIterator<Item = f64>>(iter: I) -> Self {
        Ranges::from(iter.into_iter().collect::<Vec<f64>>())
    }
}

impl Default for Ranges {
    /// No readings.
    fn default() -> Self {
        Ranges(Store::Float(Vec::new()))
    }
}

impl PartialEq<Vec<f64>> for Ranges {
    fn eq(&self, other: &Vec<f64>) -> bool {
        self.iter().eq(other.iter().copied())
    }
}

/// Equal when the readings are (as `Vec<f64>`'s `==`: a NaN equals nothing), however
/// they are held.
impl PartialEq for Ranges {
    fn eq(&self, other: &Self) -> bool {
        self.iter().eq(other.iter())
    }
}

/// The readings of a [`Ranges`], in beam order: the store is matched once, not per
/// reading.
#[derive(Debug, Clone)]
pub struct Iter<'a>(Each<'a>);

#[derive(Debug, Clone)]
enum Each<'a> {
    /// The counts per metre, and the counts.
    Counts(f64, std::slice::Iter<'a, u16>),
    Float(std::slice::Iter<'a, f64>),
}

impl Iterator for Iter<'_> {
    type Item = f64;

    #[inline]
    fn next(&mut self) -> Option<f64> {
        match &mut self.0 {
            Each::Counts(per_m, counts) => counts.next().map(|&k| f64::from(k) / *per_m),
            Each::Float(v) => v.next().copied(),
        }
    }

    fn size_hint(&self) -> (usize, Option<usize>) {
        match &self.0 {
            Each::Counts(_, counts) => counts.size_hint(),
            Each::Float(v) => v.size_hint(),
        }
    }
}

impl ExactSizeIterator for Iter<'_> {}

impl<'a> IntoIterator for &'a Ranges {
    type Item = f64;
    type IntoIter = Iter<'a>;

    fn into_iter(self) -> Iter<'a> {
        self.iter()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn bits(v: &[f64]) -> Vec<u64> {
        v.iter().map(|r| r.to_bits()).collect()
    }

    #[test]
    fn readings_printed_to_the_centimetre_or_millimetre_are_held_compactly_and_read_back_exactly() {
        for (text, compact) in [
            ("1.04 12.5 81.83 0 0.01 655.35", true),
            ("1.041 3.002 0.005 65.535", true),
            ("1.0413 2.5", false),
            ("1.04 NaN", false),
            ("1.04 inf", false),
            ("1.04 -1", false),
            ("700.5 1", false),
            ("", true),
        ] {
            let v: Vec<f64> = text
                .split_whitespace()
                .map(|t| t.parse().unwrap())
                .collect();
            let r = Ranges::from(v.clone());
            assert_eq!(r.is_compact(), compact, "{text}");
            assert_eq!(bits(&r.to_vec()), bits(&v), "{text}");
            assert_eq!(r.len(), v.len());
            for (i, x) in v.iter().enumerate() {
                assert_eq!(r.get(i).to_bits(), x.to_bits(), "{text}: reading {i}");
            }
            let every_2nd: Vec<f64> = v.iter().step_by(2).copied().collect();
            assert_eq!(bits(&r.step_by(2).to_vec()), bits(&every_2nd), "{text}");
        }
    }

    #[test]
    fn compact_readings_take_a_quarter_of_the_bytes_and_compare_by_value() {
        let v: Vec<f64> = (0..180).map(|i| f64::from(i + 50) / 100.0).collect();
        let compact = Ranges::from(v.clone());
        assert!(compact.is_compact());
        assert_eq!(compact.heap_bytes(), 180 * 2);
        let mut noisy = v.clone();
        noisy[7] += 1e-9;
        let float = Ranges::from(noisy);
        assert!(!float.is_compact());
        assert_eq!(float.heap_bytes(), 180 * 8);
        assert_ne!(compact, float);
        assert_eq!(compact, Ranges(Store::Float(v)));
        assert_ne!(Ranges::from(vec![f64::NAN]), Ranges::from(vec![f64::NAN]));
    }

    #[test]
    fn a_scan_round_trips_through_serde_as_a_list_of_numbers() {
        let r = Ranges::from(vec![1.04, 2.5]);
        let json = serde_json::to_string(&r).unwrap();
        assert_eq!(json, "[1.04,2.5]");
        let back: Ranges = serde_json::from_str(&json).unwrap();
        assert_eq!(back, r);
        assert!(back.is_compact());
    }
}
