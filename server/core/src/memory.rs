//! Memory of compiled models (docs/model.md §9.3, §10.2 rule 1): fallible allocation of the buffers
//! whose sizes come from the task (reference points, trajectory samples), and the per-model
//! memory budget a caller checks when it loads a model.
//!
//! A model needs `threads × workspace + model` bytes: every evaluation thread owns one
//! `evaluation::Workspace`, sized by the task's IK points and trajectory samples
//! (`evaluation::Workspace::bytes_for`), and the model holds the task itself
//! (trajectory samples, points). [`MemoryBudget::check`] refuses a model whose
//! [`MemoryNeed::total`] exceeds the limit with a [`BudgetError`] that names the numbers, before
//! any workspace is allocated. The default limit is half the physical memory
//! ([`MemoryBudget::from_meminfo`]).

use std::fmt;

/// Where Linux reports the physical memory (`MemTotal:` line, kB).
pub const MEMINFO_PATH: &str = "/proc/meminfo";

/// `n` values of `T` in bytes (saturating).
pub fn bytes_of<T>(n: usize) -> u64 {
    (n as u64).saturating_mul(size_of::<T>() as u64)
}

/// A buffer sized by the task could not be allocated.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("cannot allocate {} for {what}", Bytes(*bytes))]
pub struct AllocError {
    /// What the buffer holds.
    pub what: &'static str,
    /// Requested size (bytes).
    pub bytes: u64,
}

/// An empty vector with room for exactly `n` values, or the [`AllocError`] (instead of the
/// process abort of `Vec::with_capacity`).
pub fn try_with_capacity<T>(what: &'static str, n: usize) -> Result<Vec<T>, AllocError> {
    let mut v = Vec::new();
    v.try_reserve_exact(n).map_err(|_| AllocError { what, bytes: bytes_of::<T>(n) })?;
    Ok(v)
}

/// `vec![value; n]`, or the [`AllocError`] (instead of the process abort of `vec!`).
pub fn try_vec<T: Clone>(what: &'static str, n: usize, value: T) -> Result<Vec<T>, AllocError> {
    let mut v = try_with_capacity(what, n)?;
    v.resize(n, value);
    Ok(v)
}

/// Memory one model needs for a pool of threads (bytes), with the task sizes behind it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct MemoryNeed {
    /// Evaluation threads, one workspace each.
    pub threads: usize,
    /// Trajectory samples of the task (0 for a points-only task).
    pub samples: usize,
    /// IK points of the task (reference points and distinct key poses).
    pub ik_points: usize,
    /// Heap and inline bytes of one workspace.
    pub workspace_bytes: u64,
    /// Bytes of the model itself (task with its trajectory, layouts).
    pub model_bytes: u64,
}

impl MemoryNeed {
    /// `threads × workspace_bytes + model_bytes` (saturating).
    pub fn total(&self) -> u64 {
        (self.threads as u64).saturating_mul(self.workspace_bytes).saturating_add(self.model_bytes)
    }
}

impl fmt::Display for MemoryNeed {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{} of evaluation memory for {} thread{} ({} per thread for {} trajectory samples and {} IK \
             points, plus {} for the model)",
            Bytes(self.total()),
            self.threads,
            if self.threads == 1 { "" } else { "s" },
            Bytes(self.workspace_bytes),
            self.samples,
            self.ik_points,
            Bytes(self.model_bytes),
        )
    }
}

/// A model is larger than its budget.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error(
    "the task needs {need}, limit {}; use a larger trajectory `ts`, fewer reference points or fewer \
     threads",
    Bytes(*limit)
)]
pub struct BudgetError {
    /// What the model needs.
    pub need: MemoryNeed,
    /// The budget (bytes).
    pub limit: u64,
}

/// Largest memory one loaded model may need (bytes, [`MemoryNeed::total`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct MemoryBudget {
    max_bytes: u64,
}

impl MemoryBudget {
    /// The budget when the physical memory is unknown: 4 GiB.
    pub const FALLBACK_BYTES: u64 = 4 << 30;

    /// A budget of `max_bytes`.
    pub const fn new(max_bytes: u64) -> Self {
        Self { max_bytes }
    }

    /// The limit (bytes).
    pub const fn max_bytes(&self) -> u64 {
        self.max_bytes
    }

    /// The default budget from the text of [`MEMINFO_PATH`]: half of `MemTotal`, or
    /// [`Self::FALLBACK_BYTES`] when the text is missing or has no such line.
    pub fn from_meminfo(meminfo: Option<&str>) -> Self {
        let total_kb = meminfo.and_then(|text| {
            text.lines().find_map(|line| {
                let kb = line.strip_prefix("MemTotal:")?.trim().strip_suffix("kB")?;
                kb.trim().parse::<u64>().ok()
            })
        });
        match total_kb {
            Some(kb) if kb > 0 => Self::new(kb.saturating_mul(1024) / 2),
            _ => Self::new(Self::FALLBACK_BYTES),
        }
    }

    /// `Ok` if `need` fits the budget, else the [`BudgetError`] with the numbers.
    pub fn check(&self, need: MemoryNeed) -> Result<(), BudgetError> {
        if need.total() <= self.max_bytes { Ok(()) } else { Err(BudgetError { need, limit: self.max_bytes }) }
    }
}

/// Bytes in decimal units for messages (`47.9 GB`).
#[derive(Clone, Copy, Debug)]
struct Bytes(u64);

impl fmt::Display for Bytes {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let b = self.0 as f64;
        match self.0 {
            0..1_000_000 => write!(f, "{:.1} kB", b / 1e3),
            1_000_000..1_000_000_000 => write!(f, "{:.1} MB", b / 1e6),
            _ => write!(f, "{:.1} GB", b / 1e9),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn meminfo_gives_half_the_total() {
        let text = "MemTotal:       24000000 kB\nMemFree:         1000 kB\nMemAvailable:   22000000 kB\n";
        assert_eq!(MemoryBudget::from_meminfo(Some(text)).max_bytes(), 24_000_000 * 1024 / 2);
        assert_eq!(MemoryBudget::from_meminfo(None).max_bytes(), MemoryBudget::FALLBACK_BYTES);
        assert_eq!(
            MemoryBudget::from_meminfo(Some("MemFree: 3 kB\n")).max_bytes(),
            MemoryBudget::FALLBACK_BYTES
        );
    }

    #[test]
    fn fallible_allocation_reports_instead_of_aborting() {
        let e = try_vec::<[f64; 6]>("test buffer", usize::MAX / 64, [0.0; 6]).unwrap_err();
        assert_eq!(e.what, "test buffer");
        assert!(
            e.to_string().starts_with("cannot allocate ") && e.to_string().ends_with(" GB for test buffer"),
            "{e}"
        );
        assert_eq!(try_vec("small", 3, 1u8).unwrap(), [1, 1, 1]);
        assert_eq!(try_with_capacity::<u64>("small", 5).unwrap().capacity(), 5);
    }

    #[test]
    fn budget_check_names_the_numbers() {
        let need = MemoryNeed {
            threads: 2,
            samples: 9_200_000,
            ik_points: 18,
            workspace_bytes: 23_900_000_000,
            model_bytes: 1_500_000_000,
        };
        assert_eq!(need.total(), 49_300_000_000);
        assert!(MemoryBudget::new(need.total()).check(need).is_ok());
        let e = MemoryBudget::new(12_000_000_000).check(need).unwrap_err();
        let text = e.to_string();
        for part in [
            "49.3 GB",
            "2 threads",
            "23.9 GB per thread",
            "9200000 trajectory samples",
            "limit 12.0 GB",
            "`ts`",
        ] {
            assert!(text.contains(part), "{part:?} missing in {text}");
        }
        let saturated = MemoryNeed { threads: usize::MAX, workspace_bytes: u64::MAX, ..need };
        assert_eq!(saturated.total(), u64::MAX);
    }
}
