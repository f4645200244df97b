//! Shards of a run and their merge (docs/interfaces.md §5 “Beyond one machine”).
//!
//! `--shard K/N` runs the structures at the positions `K-1`, `K-1+N`, `K-1+2N`, … of the run's
//! structure list (round robin in list order, [`ShardSpec::select`]) as a run of its own, in its
//! own folder. Every structure's swarm is seeded by the run seed and the structure's name alone
//! (docs/model.md §5.8), and its records do not depend on the batch it is evaluated in
//! (docs/model.md §5.6), so a structure finds the same particles in a shard as in the whole run.
//! A shard leaves its complete result in [`SHARD_FILE`]; [`merge`] reassembles the whole run's
//! [`SynthResult`] from the shards in the structure order of the unsharded run, and the same
//! artifact and figure writers as a run then write byte-identical files (apart from wall and CPU
//! times in `summary.json` and the report).

use std::fmt;
use std::fs::File;
use std::io::{BufReader, BufWriter, Write};
use std::path::{Path, PathBuf};
use std::str::FromStr;

use serde::{Deserialize, Serialize};

use crate::artifacts::ArtifactError;
use crate::checkpoint::Checkpoint;
use crate::data::{Shard, StructureRun, SynthResult, SynthSettings};
use crate::run::{moves, settings_difference};

/// The file of a shard's results folder that holds its complete result (settings, every
/// structure's metadata and particles bit for bit, times) for [`merge`].
pub const SHARD_FILE: &str = "shard.json";

/// Format version of [`SHARD_FILE`].
const SHARD_VERSION: u32 = 1;

/// `summary.json`: the artifact that marks a finished results folder (docs/interfaces.md §5).
const SUMMARY: &str = "summary.json";

/// `--shard K/N`: the `K`-th (1-based) of `N` disjoint parts of the structure list.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ShardSpec {
    /// `K`, in `1..=N`.
    pub index: usize,
    /// `N`, at least 1.
    pub count: usize,
}

impl FromStr for ShardSpec {
    type Err = String;

    /// Parses `K/N` with `1 ≤ K ≤ N`.
    fn from_str(s: &str) -> Result<Self, String> {
        let usage = || format!("`{s}` is not K/N with 1 ≤ K ≤ N (e.g. 1/4: the first of 4 shards)");
        let (k, n) = s.trim().split_once('/').ok_or_else(usage)?;
        let (index, count) = match (k.trim().parse::<usize>(), n.trim().parse::<usize>()) {
            (Ok(k), Ok(n)) => (k, n),
            _ => return Err(usage()),
        };
        if index == 0 || index > count {
            return Err(usage());
        }
        Ok(ShardSpec { index, count })
    }
}

impl fmt::Display for ShardSpec {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

impl ShardSpec {
    /// The shard's part of `list`: the entries at the positions `K-1`, `K-1+N`, … in list order.
    pub fn select<T: Clone>(&self, list: &[T]) -> Vec<T> {
        list.iter().skip(self.index - 1).step_by(self.count).cloned().collect()
    }

    /// The shard of the whole run over `structures`: its part and the [`Shard`] that records it.
    /// Every shard must get a structure, so `N` may not exceed the list's length.
    pub fn shard(&self, structures: &[String]) -> Result<(Vec<String>, Shard), String> {
        if self.count > structures.len() {
            return Err(format!(
                "--shard {self}: the run has {} structure{}, so at most {} shards",
                structures.len(),
                if structures.len() == 1 { "" } else { "s" },
                structures.len()
            ));
        }
        let shard = Shard { index: self.index, count: self.count, structures: structures.to_vec() };
        Ok((self.select(structures), shard))
    }
}

impl From<&Shard> for ShardSpec {
    fn from(s: &Shard) -> Self {
        ShardSpec { index: s.index, count: s.count }
    }
}

/// Why shards cannot be merged (every case an input error).
#[derive(Debug, thiserror::Error)]
pub enum MergeError {
    /// A folder holds no finished run.
    #[error("{dir} holds no finished run (no {SUMMARY}): run its shard first")]
    NoRun {
        /// The folder.
        dir: String,
    },
    /// A folder holds an interrupted or incomplete run.
    #[error("{dir} holds an unfinished shard ({detail}): rerun its command to resume it")]
    Unfinished {
        /// The folder.
        dir: String,
        /// What is unfinished.
        detail: String,
    },
    /// A folder holds a run that is not a shard.
    #[error("{dir} holds no shard: its run was not started with --shard K/N (no {SHARD_FILE})")]
    NotAShard {
        /// The folder.
        dir: String,
    },
    /// The shard file cannot be read.
    #[error("{path}: {detail}")]
    Unreadable {
        /// The file.
        path: String,
        /// Why.
        detail: String,
    },
    /// Two shards belong to runs of other settings.
    #[error("{a} and {b} are shards of different runs ({detail})")]
    Settings {
        /// The first shard's folder.
        a: String,
        /// The other shard's folder.
        b: String,
        /// Which setting differs.
        detail: String,
    },
    /// Two folders hold the same shard.
    #[error("{a} and {b} both hold shard {shard}")]
    Overlap {
        /// The first folder.
        a: String,
        /// The other folder.
        b: String,
        /// `K/N`.
        shard: String,
    },
    /// No shard folder is given.
    #[error("no shard folders to merge")]
    NoShards,
    /// Shards of the run are not given.
    #[error(
        "shard{} {} of the run {} missing (merge needs all {count} shards)",
        if missing.len() == 1 { "" } else { "s" },
        missing.join(", "),
        if missing.len() == 1 { "is" } else { "are" }
    )]
    Missing {
        /// `K/N` of each missing shard.
        missing: Vec<String>,
        /// `N`.
        count: usize,
    },
    /// A shard's structures are not its part of the run's list.
    #[error("{dir}: {detail}")]
    Inconsistent {
        /// The folder.
        dir: String,
        /// What is wrong.
        detail: String,
    },
}

/// The serialized form of [`SHARD_FILE`].
#[derive(Serialize)]
struct ShardFileRef<'a> {
    version: u32,
    result: &'a SynthResult,
}

/// [`SHARD_FILE`] as read back.
#[derive(Deserialize)]
struct ShardFile {
    version: u32,
    result: SynthResult,
}

/// Writes `result` (a shard's) as `dir/`[`SHARD_FILE`]: compact JSON, every number exact.
pub fn write_shard_file(result: &SynthResult, dir: &Path) -> Result<(), ArtifactError> {
    let path = dir.join(SHARD_FILE);
    let io = |source| ArtifactError::Io { path: path.clone(), source };
    let mut w = BufWriter::new(File::create(&path).map_err(io)?);
    serde_json::to_writer(&mut w, &ShardFileRef { version: SHARD_VERSION, result })
        .map_err(|source| ArtifactError::Json { path: path.clone(), source })?;
    w.write_all(b"\n").and_then(|()| w.flush()).map_err(io)
}

/// The result of the finished shard in `dir`: its `summary.json` exists, no checkpoint is left
/// and its [`SHARD_FILE`] is of this format version and of a shard.
pub fn load_shard(dir: &Path) -> Result<SynthResult, MergeError> {
    let name = dir.display().to_string();
    if !dir.join(SUMMARY).is_file() {
        return Err(MergeError::NoRun { dir: name });
    }
    if Checkpoint::new(dir).exists() {
        let detail = "interrupted; its checkpoint is kept".to_owned();
        return Err(MergeError::Unfinished { dir: name, detail });
    }
    let path = dir.join(SHARD_FILE);
    if !path.is_file() {
        return Err(MergeError::NotAShard { dir: name });
    }
    let unreadable = |detail: String| MergeError::Unreadable { path: path.display().to_string(), detail };
    let file = File::open(&path).map_err(|e| unreadable(e.to_string()))?;
    let value: ShardFile = serde_json::from_reader(BufReader::new(file))
        .map_err(|e| unreadable(format!("not a shard file of this prfit version: {e}")))?;
    if value.version != SHARD_VERSION {
        return Err(unreadable(format!("format version {} (expected {SHARD_VERSION})", value.version)));
    }
    if value.result.settings.shard.is_none() {
        return Err(MergeError::NotAShard { dir: name });
    }
    Ok(value.result)
}

/// The settings of the whole run a shard belongs to (`None` for a whole run).
fn whole_run(settings: &SynthSettings) -> Option<SynthSettings> {
    let shard = settings.shard.as_ref()?;
    Some(SynthSettings { structures: shard.structures.clone(), shard: None, ..settings.clone() })
}

/// Reassembles the whole run from its shards (`(folder, result)` in any order, each from
/// [`load_shard`]): every shard `1..=N` of one run exactly once, of equal settings (structure
/// list, budget, seed, task, objectives, `--init`, `--dominance`, time limit), each complete
/// (every structure did its iterations, unless the time limit ended the shard). The result has
/// the settings of the unsharded run (the evaluators of the shards joined by `+` where they
/// differ), its structures in the run's order with their Pareto sets and the combined one
/// recomputed; its wall time is the sum of the shards' (their run one after another), and the
/// time limit ended it if it ended any shard.
pub fn merge(shards: Vec<(PathBuf, SynthResult)>) -> Result<SynthResult, MergeError> {
    let dir = |p: &Path| p.display().to_string();
    // Each shard with its `K/N` and the settings of its whole run.
    let mut given = Vec::with_capacity(shards.len());
    for (path, result) in shards {
        let (Some(shard), Some(whole)) = (&result.settings.shard, whole_run(&result.settings)) else {
            return Err(MergeError::NotAShard { dir: dir(&path) });
        };
        given.push((ShardSpec::from(shard), whole, path, result));
    }
    let Some((first, whole, first_path, _)) = given.first() else {
        return Err(MergeError::NoShards);
    };
    let (count, whole) = (first.count, whole.clone());
    for (spec, other, path, _) in &given[1..] {
        let detail = settings_difference(&whole, other)
            .or_else(|| (spec.count != count).then(|| format!("shards: {count} vs {}", spec.count)))
            .or_else(|| {
                (whole.time_limit_s != other.time_limit_s).then(|| {
                    let limit = |t: Option<f64>| t.map_or_else(|| "none".to_owned(), |t| format!("{t} s"));
                    format!("time limit: {} vs {}", limit(whole.time_limit_s), limit(other.time_limit_s))
                })
            });
        if let Some(detail) = detail {
            return Err(MergeError::Settings { a: dir(first_path), b: dir(path), detail });
        }
    }

    let mut slots: Vec<Option<(PathBuf, SynthResult)>> = (0..count).map(|_| None).collect();
    for (spec, _, path, result) in given {
        check_part(&path, &result, &spec, &whole.structures)?;
        let slot = &mut slots[spec.index - 1];
        if let Some((other, _)) = slot {
            return Err(MergeError::Overlap { a: dir(other), b: dir(&path), shard: spec.to_string() });
        }
        *slot = Some((path, result));
    }
    let missing: Vec<String> = (slots.iter().enumerate())
        .filter(|(_, s)| s.is_none())
        .map(|(k, _)| ShardSpec { index: k + 1, count }.to_string())
        .collect();
    if !missing.is_empty() {
        return Err(MergeError::Missing { missing, count });
    }

    let results: Vec<SynthResult> = slots.into_iter().flatten().map(|(_, r)| r).collect();
    let mut evaluators: Vec<&str> = Vec::new();
    for r in &results {
        if !evaluators.contains(&r.settings.evaluator.as_str()) {
            evaluators.push(&r.settings.evaluator);
        }
    }
    let settings = SynthSettings { evaluator: evaluators.join("+"), ..whole };
    let wall_s = results.iter().map(|r| r.wall_s).sum();
    let time_limited = results.iter().any(|r| r.time_limited);
    let mut parts: Vec<std::vec::IntoIter<StructureRun>> =
        results.into_iter().map(|r| r.structures.into_iter()).collect();
    // Round robin: position i of the list is entry i / N of shard i % N + 1.
    let structures: Vec<StructureRun> =
        (0..settings.structures.len()).filter_map(|i| parts[i % count].next()).collect();
    let mut result = SynthResult { settings, structures, combined_pareto: Vec::new(), wall_s, time_limited };
    result.update_pareto();
    Ok(result)
}

/// Checks that the shard `spec` in `path` ran its part of `structures`, each structure to its
/// last iteration unless the time limit ended it.
fn check_part(
    path: &Path,
    result: &SynthResult,
    spec: &ShardSpec,
    structures: &[String],
) -> Result<(), MergeError> {
    let inconsistent = |detail: String| MergeError::Inconsistent { dir: path.display().to_string(), detail };
    let part = spec.select(structures);
    if result.settings.structures != part {
        return Err(inconsistent(format!(
            "shard {spec} ran {} but its part of the run's list is {}",
            result.settings.structures.join(","),
            part.join(",")
        )));
    }
    let names: Vec<&str> = result.structures.iter().map(|r| r.name.as_str()).collect();
    if names != part {
        return Err(inconsistent(format!("shard {spec} holds the results of {}", names.join(","))));
    }
    let moves = moves(&result.settings);
    if let Some(r) = result.structures.iter().find(|r| r.iterations < moves && !result.time_limited) {
        return Err(MergeError::Unfinished {
            dir: path.display().to_string(),
            detail: format!("{} did {} of {moves} iterations", r.name, r.iterations),
        });
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::data::tests::sample_result;

    fn spec(s: &str) -> ShardSpec {
        s.parse().unwrap_or_else(|e| panic!("{s}: {e}"))
    }

    #[test]
    fn k_of_n_parses_with_one_based_k_up_to_n() {
        assert_eq!(spec("1/1"), ShardSpec { index: 1, count: 1 });
        assert_eq!(spec(" 3/4 "), ShardSpec { index: 3, count: 4 });
        assert_eq!(spec("2/3").to_string(), "2/3");
        for bad in ["0/2", "3/2", "1/0", "0/0", "1", "1/", "/2", "a/b", "-1/2", "1/2/3", "1.0/2", ""] {
            let e = bad.parse::<ShardSpec>().expect_err(bad);
            assert!(e.contains("K/N"), "{bad}: {e}");
        }
    }

    #[test]
    fn the_shards_partition_the_list_round_robin_in_list_order() {
        let list: Vec<usize> = (0..10).collect();
        for n in 1..=10 {
            let parts: Vec<Vec<usize>> =
                (1..=n).map(|k| ShardSpec { index: k, count: n }.select(&list)).collect();
            // Disjoint and complete: each entry in exactly one part, in list order within it.
            let mut all: Vec<usize> = parts.iter().flatten().copied().collect();
            all.sort_unstable();
            assert_eq!(all, list, "{n} shards");
            for (k, part) in parts.iter().enumerate() {
                assert!(part.iter().all(|i| i % n == k), "{n} shards: part {k} is round robin");
                assert!(part.windows(2).all(|w| w[0] < w[1]), "in list order");
                // Balanced: sizes differ by at most one, the first parts the larger.
                assert_eq!(part.len(), 10 / n + usize::from(k < 10 % n));
            }
        }
        assert_eq!(spec("2/3").select(&["a", "b", "c", "d"]), ["b"]);
        assert_eq!(spec("1/3").select(&["a", "b", "c", "d"]), ["a", "d"]);
    }

    #[test]
    fn a_shard_needs_a_structure() {
        let list: Vec<String> = ["a", "b"].map(String::from).to_vec();
        let (part, shard) = spec("2/2").shard(&list).expect("2 shards of 2");
        assert_eq!(part, ["b"]);
        assert_eq!(shard, Shard { index: 2, count: 2, structures: list.clone() });
        let e = spec("1/3").shard(&list).expect_err("3 shards of 2");
        assert!(e.contains("--shard 1/3") && e.contains("at most 2 shards"), "{e}");
    }

    /// The shards `1..=n` of `whole` (its structures dealt round robin), as the run would leave
    /// them.
    fn shards_of(whole: &SynthResult, n: usize) -> Vec<(PathBuf, SynthResult)> {
        (1..=n)
            .map(|k| {
                let spec = ShardSpec { index: k, count: n };
                let (part, shard) = spec.shard(&whole.settings.structures).expect("shard");
                let mut r = whole.clone();
                r.settings.structures = part;
                r.settings.shard = Some(shard);
                r.structures = spec.select(&whole.structures);
                r.wall_s = k as f64;
                r.update_pareto();
                (PathBuf::from(format!("s{k}")), r)
            })
            .collect()
    }

    #[test]
    fn merged_shards_are_the_whole_run() {
        let mut whole = sample_result();
        let mut third = whole.structures[0].clone();
        third.name = "6-RUUR:G8P2".into();
        third.particles.truncate(1);
        whole.structures.push(third);
        whole.settings.structures.push("6-RUUR:G8P2".into());
        whole.update_pareto();
        for n in 1..=3 {
            let mut shards = shards_of(&whole, n);
            shards.reverse();
            let merged = merge(shards).expect("merge");
            let expected = SynthResult { wall_s: (1..=n).sum::<usize>() as f64, ..whole.clone() };
            // `Debug` prints every `f64` exactly, and NaN equal to NaN.
            assert_eq!(format!("{merged:?}"), format!("{expected:?}"), "{n} shards");
        }
        // Different evaluators are both named; a time-limited shard limits the whole.
        let mut shards = shards_of(&whole, 2);
        shards[1].1.settings.evaluator = "server".into();
        shards[1].1.time_limited = true;
        let merged = merge(shards).expect("merge");
        assert_eq!(merged.settings.evaluator, "in-process+server");
        assert!(merged.time_limited);
    }

    #[test]
    fn shards_of_other_runs_overlapping_missing_or_unfinished_are_refused() {
        let whole = sample_result();
        let message = |shards| merge(shards).expect_err("refused").to_string();
        let mut shards = shards_of(&whole, 2);
        shards[1].1.settings.seed = 9;
        assert_eq!(message(shards), "s1 and s2 are shards of different runs (seed: 1 vs 9)");
        let mut shards = shards_of(&whole, 2);
        shards[0].1.settings.time_limit_s = Some(60.0);
        assert!(message(shards).contains("(time limit: 60 s vs none)"));
        let mut shards = shards_of(&whole, 2);
        shards[1].1.settings.particles = 4;
        assert!(message(shards).contains("(particles: 3 vs 4)"));
        let mut shards = shards_of(&whole, 2);
        shards.push(shards_of(&whole, 1).remove(0));
        assert!(message(shards).contains("(shards: 2 vs 1)"));

        let mut shards = shards_of(&whole, 2);
        let mut again = shards[0].clone();
        again.0 = PathBuf::from("copy");
        shards.push(again);
        assert_eq!(message(shards), "s1 and copy both hold shard 1/2");
        let mut shards = shards_of(&whole, 2);
        shards.remove(0);
        assert_eq!(message(shards), "shard 1/2 of the run is missing (merge needs all 2 shards)");
        assert_eq!(message(Vec::new()), "no shard folders to merge");

        let mut shards = shards_of(&whole, 2);
        shards[1].1.structures[0].iterations = 0;
        assert_eq!(
            message(shards),
            "s2 holds an unfinished shard (6-RRRS:G6P4 did 0 of 1 iterations): rerun its command to resume it"
        );
        let mut shards = shards_of(&whole, 2);
        shards[0].1.structures[0].name = "6-RUUR:G8P2".into();
        assert!(message(shards).contains("shard 1/2 holds the results of 6-RUUR:G8P2"));
        let mut shards = shards_of(&whole, 2);
        shards[0].1.settings.shard = None;
        assert!(message(shards).contains("s1 holds no shard"));
    }

    #[test]
    fn the_shard_file_round_trips_and_marks_a_finished_shard() {
        let dir = tempfile::tempdir().expect("temporary folder");
        let (path, shard) = shards_of(&sample_result(), 2).remove(1);
        let e = load_shard(dir.path()).expect_err("empty folder");
        assert!(matches!(e, MergeError::NoRun { .. }), "{e}");
        std::fs::write(dir.path().join(SUMMARY), "{}").unwrap();
        assert!(matches!(load_shard(dir.path()), Err(MergeError::NotAShard { .. })));
        write_shard_file(&shard, dir.path()).expect("write");
        let loaded = load_shard(dir.path()).expect("load");
        assert_eq!(format!("{loaded:?}"), format!("{shard:?}"), "{}", path.display());
        std::fs::create_dir_all(Checkpoint::new(dir.path()).dir()).unwrap();
        std::fs::write(Checkpoint::new(dir.path()).dir().join("run.json"), "{}").unwrap();
        assert!(matches!(load_shard(dir.path()), Err(MergeError::Unfinished { .. })));
    }
}
