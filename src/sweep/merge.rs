//! Combining the outputs of a sharded sweep.
//!
//! A sweep split with `--shard K/N` over N jobs writes one JSON export per shard; reading
//! them back ([`read_shard_json`]) and merging them ([`merge_shard_files`]) gives the runs of
//! the whole sweep, from which every export is made as if the sweep had run in one go.

use super::run::RunRecord;
use super::summary::SweepInfo;
use super::SweepError;
use serde::Deserialize;
use std::collections::BTreeMap;
use std::io::Read;

/// The part of a JSON export that merging needs: what the sweep is and its runs.
#[derive(Debug, Clone, PartialEq, Deserialize)]
pub struct ShardFile {
    /// The sweep (with the shard it is, if any).
    pub sweep: SweepInfo,
    /// The runs of this file.
    pub runs: Vec<RunRecord>,
}

/// Reads a JSON export written by [`super::JsonExporter`]; `name` is used in errors only.
pub fn read_shard_json(reader: impl Read, name: &str) -> Result<ShardFile, SweepError> {
    serde_json::from_reader(reader).map_err(|e| SweepError::ReadShard {
        name: name.to_string(),
        message: e.to_string(),
    })
}

/// Merges the runs of several shards into one list sorted by index. A run found in more
/// than one shard must be the same in all of them (it is then kept once); the same index
/// with different content is an error.
pub fn merge_shards(shards: Vec<Vec<RunRecord>>) -> Result<Vec<RunRecord>, SweepError> {
    let mut by_index: BTreeMap<usize, RunRecord> = BTreeMap::new();
    for record in shards.into_iter().flatten() {
        match by_index.get(&record.index) {
            Some(existing) if *existing != record => {
                return Err(SweepError::ConflictingRuns {
                    index: record.index,
                    first: (existing.particles, existing.seed),
                    second: (record.particles, record.seed),
                })
            }
            Some(_) => {}
            None => {
                by_index.insert(record.index, record);
            }
        }
    }
    Ok(by_index.into_values().collect())
}

/// Merges shard files of one sweep: checks that all describe the same sweep (log, particle
/// counts, seeds), that every run is the one the plan puts at its index, and, when
/// `require_complete`, that no run of the sweep is missing. Returns the sweep (without a
/// shard) and the merged runs.
pub fn merge_shard_files(
    files: Vec<ShardFile>,
    require_complete: bool,
) -> Result<(SweepInfo, Vec<RunRecord>), SweepError> {
    let Some(first) = files.first() else {
        return Err(SweepError::Merge("no shard files given".to_string()));
    };
    let info = SweepInfo {
        shard: None,
        ..first.sweep.clone()
    };
    for f in &files {
        let same = SweepInfo {
            shard: None,
            ..f.sweep.clone()
        };
        if same != info {
            return Err(SweepError::Merge(format!(
                "shard {} is of a different sweep: log '{}', particle counts {:?}, seeds {:?}; \
                 the first file has log '{}', particle counts {:?}, seeds {:?}",
                shard_name(&f.sweep),
                f.sweep.log_name,
                f.sweep.particle_counts,
                f.sweep.seeds,
                info.log_name,
                info.particle_counts,
                info.seeds
            )));
        }
        for r in &f.runs {
            if info.run_at(r.index) != Some((r.particles, r.seed)) {
                return Err(SweepError::Merge(format!(
                    "shard {} has run {} with {} particles and seed {}, which is not run {} \
                     of the sweep {:?} × seeds {:?}",
                    shard_name(&f.sweep),
                    r.index,
                    r.particles,
                    r.seed,
                    r.index,
                    info.particle_counts,
                    info.seeds
                )));
            }
        }
    }
    let shard_count = files.iter().find_map(|f| f.sweep.shard.map(|s| s.n));
    let runs = merge_shards(files.into_iter().map(|f| f.runs).collect())?;
    if require_complete && runs.len() < info.total_runs() {
        let missing: Vec<usize> = (0..info.total_runs())
            .filter(|i| runs.binary_search_by_key(i, |r| r.index).is_err())
            .collect();
        let mut shown: Vec<String> = missing.iter().take(10).map(|i| i.to_string()).collect();
        if missing.len() > 10 {
            shown.push("...".to_string());
        }
        let hint = match shard_count {
            Some(n) => {
                let mut ks: Vec<usize> = missing.iter().map(|i| i % n + 1).collect();
                ks.dedup();
                ks.sort_unstable();
                ks.dedup();
                let ks: Vec<String> = ks.iter().map(|k| format!("{k}/{n}")).collect();
                format!("; run (or add the output of) shard {}", ks.join(", "))
            }
            None => String::new(),
        };
        return Err(SweepError::Merge(format!(
            "{} of the sweep's {} runs are missing (indices {}){hint}",
            missing.len(),
            info.total_runs(),
            shown.join(", ")
        )));
    }
    Ok((info, runs))
}

fn shard_name(info: &SweepInfo) -> String {
    info.shard
        .map_or("(whole sweep)".to_string(), |s| s.to_string())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sweep::export::{Exporter, JsonExporter};
    use crate::sweep::fixtures::{fake_info, fake_records};
    use crate::sweep::{Shard, Summary};

    fn shard_file(k: usize, n: usize) -> ShardFile {
        let shard = Shard::new(k, n).unwrap();
        let records: Vec<RunRecord> = fake_records()
            .into_iter()
            .filter(|r| shard.contains(r.index))
            .collect();
        let sweep = SweepInfo {
            shard: Some(shard),
            ..fake_info()
        };
        let bytes = JsonExporter
            .export(&records, &Summary::new(sweep, &records))
            .unwrap();
        read_shard_json(bytes.as_slice(), &format!("shard{k}.json")).unwrap()
    }

    #[test]
    fn three_shards_merged_export_the_same_bytes_as_the_whole_sweep() {
        let files = vec![shard_file(2, 3), shard_file(3, 3), shard_file(1, 3)];
        let (info, merged) = merge_shard_files(files, true).unwrap();
        let whole = fake_records();
        assert_eq!(merged, whole);
        let s_merged = Summary::new(info, &merged);
        let s_whole = Summary::new(fake_info(), &whole);
        crate::sweep::fixtures::assert_same_exports(&merged, &s_merged, &whole, &s_whole);
    }

    #[test]
    fn identical_duplicate_is_kept_once_and_conflict_is_an_error() {
        let records = fake_records();
        let merged = merge_shards(vec![records.clone(), records[..2].to_vec()]).unwrap();
        assert_eq!(merged, records);
        let mut changed = records[1].clone();
        changed.wall_s += 1.0;
        let err = merge_shards(vec![records, vec![changed]]).unwrap_err();
        assert!(err.to_string().contains("run 1"), "{err}");
    }

    #[test]
    fn missing_shard_is_named() {
        let err = merge_shard_files(vec![shard_file(1, 3), shard_file(3, 3)], true).unwrap_err();
        let msg = err.to_string();
        assert!(msg.contains("2 of the sweep's 6 runs are missing"), "{msg}");
        assert!(
            msg.contains("indices 1, 4") && msg.contains("shard 2/3"),
            "{msg}"
        );
        let (_, partial) =
            merge_shard_files(vec![shard_file(1, 3), shard_file(3, 3)], false).unwrap();
        assert_eq!(partial.len(), 4);
    }

    #[test]
    fn shard_of_another_sweep_is_rejected() {
        let mut other = shard_file(2, 3);
        other.sweep.log_name = "aces.clf".to_string();
        let err = merge_shard_files(vec![shard_file(1, 3), other], false).unwrap_err();
        assert!(err.to_string().contains("aces.clf"), "{err}");
        let mut wrong = shard_file(2, 3);
        wrong.runs[0].seed = 7;
        let err = merge_shard_files(vec![wrong], false).unwrap_err();
        assert!(err.to_string().contains("seed 7"), "{err}");
    }

    #[test]
    fn unreadable_json_names_the_file() {
        let err = read_shard_json(&b"{\"sweep\": 3"[..], "out/s1.json").unwrap_err();
        assert!(err.to_string().contains("out/s1.json"), "{err}");
    }
}
