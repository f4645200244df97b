//! Checkpoints of a synthesis run, written after every completed iteration so that an
//! interrupted run resumes exactly where it stopped (bit for bit, docs/model.md §5.8).
//!
//! Layout under `<out>/checkpoint/`: `run.json` (version, settings, wall time), per structure
//! `k` `swarm-<k>.json` (its complete swarm and particle count, rewritten atomically) and
//! `particles-<k>.jsonl` (its evaluated particles, one JSON object per line, only appended).
//! A crash between a log append and the swarm write leaves surplus lines, which the particle
//! count cuts off.

use std::fs::{self, File, OpenOptions};
use std::io::{BufRead, BufReader, BufWriter, Write};
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::data::{Particle, SynthSettings};
use crate::mopso::Mopso;

/// Format version of `run.json` and `state.json` (5: swarms with the restart state of
/// `--guidance restart`; 4: the settings and swarms name `--guidance`;
/// 3: the settings name the task's identity, `task_id`, `--init` and `--dominance`; swarms with
/// violations).
const VERSION: u32 = 5;

/// Checkpoint failures.
#[derive(Debug, thiserror::Error)]
pub enum CheckpointError {
    /// A file could not be read or written.
    #[error("checkpoint {path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// A file is not a checkpoint of this prfit version.
    #[error("checkpoint {path} is malformed: {detail}")]
    Malformed {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        detail: String,
    },
}

/// The run-level part of a checkpoint.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunState {
    /// Format version.
    pub version: u32,
    /// Settings of the run (a resume must match them).
    pub settings: SynthSettings,
    /// Wall time of the previous parts of the run (s).
    pub wall_s: f64,
}

impl RunState {
    /// The state of a fresh run.
    pub fn new(settings: &SynthSettings) -> Self {
        RunState { version: VERSION, settings: settings.clone(), wall_s: 0.0 }
    }
}

/// One structure's part of a checkpoint, after its last completed iteration.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct StructureState {
    /// The complete swarm.
    pub swarm: Mopso,
    /// Particles evaluated so far (the valid prefix of the structure's log).
    pub particle_count: usize,
    /// Evaluation wall time so far (s).
    pub wall_s: f64,
    /// Evaluation CPU time so far (s, [`crate::data::StructureRun::eval_cpu_s`]; absent in
    /// older checkpoints: 0).
    #[serde(default)]
    pub eval_cpu_s: f64,
}

/// A structure as a checkpoint left it.
#[derive(Clone, Debug, PartialEq)]
pub struct Resumed {
    /// Its swarm state.
    pub state: StructureState,
    /// Its evaluated particles.
    pub particles: Vec<Particle>,
}

/// The checkpoint folder of one results directory.
#[derive(Clone, Debug)]
pub struct Checkpoint {
    dir: PathBuf,
}

impl Checkpoint {
    /// The checkpoint folder of results directory `out`.
    pub fn new(out: &Path) -> Self {
        Checkpoint { dir: out.join("checkpoint") }
    }

    /// The folder.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    fn run_path(&self) -> PathBuf {
        self.dir.join("run.json")
    }

    fn swarm_path(&self, k: usize) -> PathBuf {
        self.dir.join(format!("swarm-{k}.json"))
    }

    fn particles_path(&self, k: usize) -> PathBuf {
        self.dir.join(format!("particles-{k}.jsonl"))
    }

    /// Whether a checkpoint exists.
    pub fn exists(&self) -> bool {
        self.run_path().is_file()
    }

    /// Starts a fresh checkpoint for `run`: removes an old one and writes `run.json`.
    pub fn start(&self, run: &RunState) -> Result<(), CheckpointError> {
        self.remove()?;
        fs::create_dir_all(&self.dir).map_err(io(&self.dir))?;
        self.save_run(run)
    }

    /// Rewrites `run.json`.
    pub fn save_run(&self, run: &RunState) -> Result<(), CheckpointError> {
        write_atomic(&self.run_path(), run)
    }

    /// Records structure `k`'s completed iteration: appends its new `particles` to the log,
    /// then rewrites its swarm file.
    pub fn save_structure(
        &self,
        k: usize,
        particles: &[Particle],
        state: &StructureState,
    ) -> Result<(), CheckpointError> {
        self.append(k, particles)?;
        write_atomic(&self.swarm_path(k), state)
    }

    fn append(&self, k: usize, particles: &[Particle]) -> Result<(), CheckpointError> {
        let path = self.particles_path(k);
        let file = OpenOptions::new().create(true).append(true).open(&path).map_err(io(&path))?;
        let mut w = BufWriter::new(file);
        for p in particles {
            serde_json::to_writer(&mut w, p).map_err(|e| malformed(&path, e))?;
            w.write_all(b"\n").map_err(io(&path))?;
        }
        w.flush().map_err(io(&path))
    }

    /// Reads the run state and, for each of its `n` structures, the swarm state (if the
    /// structure started) with its logged particles.
    pub fn load(&self) -> Result<(RunState, Vec<Option<Resumed>>), CheckpointError> {
        let run = self.load_run()?;
        let mut structures = Vec::new();
        for k in 0..run.settings.structures.len() {
            let path = self.swarm_path(k);
            if !path.is_file() {
                structures.push(None);
                continue;
            }
            let state: StructureState = read_json(&path)?;
            let path = self.particles_path(k);
            let mut list = Vec::with_capacity(state.particle_count);
            if state.particle_count > 0 {
                let file = File::open(&path).map_err(io(&path))?;
                for line in BufReader::new(file).lines().take(state.particle_count) {
                    let line = line.map_err(io(&path))?;
                    list.push(serde_json::from_str(&line).map_err(|e| malformed(&path, e))?);
                }
            }
            if list.len() != state.particle_count {
                let detail = format!("{} particles, expected {}", list.len(), state.particle_count);
                return Err(malformed(&path, detail));
            }
            structures.push(Some(Resumed { state, particles: list }));
        }
        Ok((run, structures))
    }

    /// Reads the run state (`run.json`) only; a checkpoint of another format version is
    /// [`CheckpointError::Malformed`], naming the version.
    pub fn load_run(&self) -> Result<RunState, CheckpointError> {
        let path = self.run_path();
        let value: serde_json::Value = read_json(&path)?;
        let version = value.get("version").and_then(serde_json::Value::as_u64);
        if version != Some(u64::from(VERSION)) {
            let found = version.map_or_else(|| "none".to_owned(), |v| v.to_string());
            return Err(malformed(&path, format!("format version {found} (expected {VERSION})")));
        }
        serde_json::from_value(value).map_err(|e| malformed(&path, e))
    }

    /// Rewrites structure `k`'s log to exactly `particles` (after a resume cut off surplus
    /// lines), so that later appends continue a consistent log.
    pub fn rewrite_log(&self, k: usize, particles: &[Particle]) -> Result<(), CheckpointError> {
        let path = self.particles_path(k);
        File::create(&path).map_err(io(&path))?;
        self.append(k, particles)
    }

    /// Removes the checkpoint (after a completed run).
    pub fn remove(&self) -> Result<(), CheckpointError> {
        match fs::remove_dir_all(&self.dir) {
            Err(e) if e.kind() != std::io::ErrorKind::NotFound => Err(io(&self.dir)(e)),
            _ => Ok(()),
        }
    }
}

fn write_atomic<T: Serialize>(path: &Path, value: &T) -> Result<(), CheckpointError> {
    let tmp = path.with_extension("json.tmp");
    let text = serde_json::to_vec(value).map_err(|e| malformed(path, e))?;
    fs::write(&tmp, text).map_err(io(&tmp))?;
    fs::rename(&tmp, path).map_err(io(path))
}

fn read_json<T: for<'de> Deserialize<'de>>(path: &Path) -> Result<T, CheckpointError> {
    let text = fs::read(path).map_err(io(path))?;
    serde_json::from_slice(&text).map_err(|e| malformed(path, e))
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> CheckpointError + '_ {
    move |source| CheckpointError::Io { path: path.to_owned(), source }
}

fn malformed(path: &Path, detail: impl ToString) -> CheckpointError {
    CheckpointError::Malformed { path: path.to_owned(), detail: detail.to_string() }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_checkpoint_of_another_format_version_names_it() {
        let dir = tempfile::tempdir().expect("temporary folder");
        let checkpoint = Checkpoint::new(dir.path());
        fs::create_dir_all(checkpoint.dir()).unwrap();
        // Version 1 had no task identity: its settings do not parse, its version is reported.
        fs::write(checkpoint.run_path(), br#"{"version":1,"settings":{},"wall_s":0}"#).unwrap();
        let e = checkpoint.load_run().unwrap_err();
        assert!(matches!(&e, CheckpointError::Malformed { .. }), "{e}");
        assert!(e.to_string().contains(&format!("format version 1 (expected {VERSION})")), "{e}");
        fs::write(checkpoint.run_path(), b"[]").unwrap();
        assert!(checkpoint.load_run().unwrap_err().to_string().contains("format version none"));
    }
}
