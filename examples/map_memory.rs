//! Where the memory of a run goes: the particles' grid tiles, their likelihood-field tiles
//! and tile tables (each shared tile counted once, as `Mapper::map_bytes` counts them), and
//! the scans the pipeline holds for the refinement and the render.
//!
//! Maps the log with the default configuration (and `PARTICLES`, default 30) and prints, at
//! every `EVERY`-th processed scan (default 50) and at the step where all maps together were
//! largest, one CSV row: `scans_done,grid_mib,field_mib,tables_mib,maps_mib,scans_mib`.
//! `benches/hall.sh` runs it on `maps/hall`.
//!
//! Run: `cargo run --release --example map_memory -- maps/hall/log.clf.gz [PARTICLES] [EVERY]`

use gridslam::filter::{Mapper, MapperConfig};
use gridslam::grid::Tile;
use gridslam::log::{detect_no_return_range, read_all, set_max_range, ReaderOptions, Scan};
use std::collections::HashSet;

/// Bytes held at one moment, split by kind.
#[derive(Debug, Clone, Copy, Default)]
struct Split {
    scans_done: usize,
    grid: u64,
    field: u64,
    tables: u64,
    scans: u64,
}

impl Split {
    fn maps(&self) -> u64 {
        self.grid + self.field + self.tables
    }

    fn row(&self) -> String {
        let mib = |b: u64| b as f64 / (1024.0 * 1024.0);
        format!(
            "{},{:.2},{:.2},{:.2},{:.2},{:.2}",
            self.scans_done,
            mib(self.grid),
            mib(self.field),
            mib(self.tables),
            mib(self.maps()),
            mib(self.scans)
        )
    }
}

fn split(mapper: &Mapper, scans: &[Scan]) -> Split {
    let (mut grid_seen, mut field_seen) = (HashSet::new(), HashSet::new());
    let mut s = Split {
        scans_done: mapper.scans_seen(),
        ..Split::default()
    };
    for p in mapper.particles() {
        for (_, t) in p.grid.tiles() {
            if grid_seen.insert(std::sync::Arc::as_ptr(t) as usize) {
                s.grid += Tile::BYTES as u64;
            }
        }
        s.field += p.field.unique_bytes(&mut field_seen);
        let (_, w, h) = p.grid.table_bounds();
        s.tables += (w * h * 16) as u64;
    }
    s.scans = scans
        .iter()
        .map(|scan| (std::mem::size_of::<Scan>() + scan.ranges.heap_bytes()) as u64)
        .sum();
    s
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let log = args
        .next()
        .ok_or("usage: map_memory LOG [PARTICLES] [EVERY]")?;
    let particles: usize = args.next().map_or(Ok(30), |a| a.parse())?;
    let every: usize = args.next().map_or(Ok(50), |a| a.parse())?;
    let (mut scans, _, _) = read_all(std::path::Path::new(&log), &ReaderOptions::default())?;
    // As `gridslam map` does: take the log's repeated largest reading as "no return".
    if let Some(marker) = detect_no_return_range(&scans) {
        set_max_range(&mut scans, marker.range_m);
    }
    let cfg = MapperConfig {
        particles,
        ..MapperConfig::default()
    };
    let mut mapper = Mapper::new(cfg)?;
    let mut peak = Split::default();
    println!("scans_done,grid_mib,field_mib,tables_mib,maps_mib,scans_mib");
    for (k, scan) in scans.iter().enumerate() {
        if mapper.process(scan)?.is_none() {
            continue;
        }
        let now = split(&mapper, &scans[..=k]);
        if now.maps() > peak.maps() {
            peak = now;
        }
        if mapper.stats().len() % every == 0 {
            println!("{}", now.row());
        }
    }
    println!("# peak of the maps");
    println!("{}", peak.row());
    Ok(())
}
