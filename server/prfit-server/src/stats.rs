//! Server statistics reported by the control command `stats`.

use std::time::Instant;

use prfit_core::evaluation::StageGroup;
use prfit_schema::control::{GroupStats, ModelStats, StageStats, StatsReply, StatusCount};
use prfit_schema::{BatchStatus, N_STAGES, RecordLayout, STAGE_NAMES, format_model_id};

use crate::group_times::GroupTimes;

/// Models whose counters the statistics keep: the most recently evaluated ones (the default
/// model cache capacity), so clients loading ever new models cannot grow the reply without bound.
pub const MODEL_STATS_CAPACITY: usize = crate::registry::DEFAULT_MODEL_CACHE_CAPACITY;

/// Counters of one model: particles, their evaluation time and the time per stage group.
#[derive(Debug, Clone)]
struct ModelCounters {
    id: u64,
    structure: String,
    particles: u64,
    eval_us: f64,
    groups: GroupTimes,
}

/// Counters of batches, particles, statuses and final stages since start or the last reset.
#[derive(Debug, Clone)]
pub struct ServerStats {
    since: Instant,
    batches: u64,
    particles: u64,
    compute_ns: u64,
    control_requests: u64,
    status_counts: [u64; BatchStatus::ALL.len()],
    stage_counts: [u64; N_STAGES],
    stage_us: [f64; N_STAGES],
    /// Most recently evaluated first, at most [`MODEL_STATS_CAPACITY`].
    models: Vec<ModelCounters>,
}

impl Default for ServerStats {
    fn default() -> Self {
        Self::new()
    }
}

impl ServerStats {
    /// Zeroed counters starting now.
    pub fn new() -> Self {
        Self {
            since: Instant::now(),
            batches: 0,
            particles: 0,
            compute_ns: 0,
            control_requests: 0,
            status_counts: [0; BatchStatus::ALL.len()],
            stage_counts: [0; N_STAGES],
            stage_us: [0.0; N_STAGES],
            models: Vec::new(),
        }
    }

    fn count_status(&mut self, status: BatchStatus) {
        if let Some(i) = BatchStatus::ALL.iter().position(|s| *s == status) {
            self.status_counts[i] += 1;
        }
        self.batches += 1;
    }

    /// Records a failed batch.
    pub fn record_failed_batch(&mut self, status: BatchStatus) {
        self.count_status(status);
    }

    /// Records a successful batch: its records (of `width` entries each) and its compute time.
    pub fn record_batch(&mut self, records: &[f64], width: usize, compute_ns: u64) {
        self.record_evaluated(BatchStatus::Ok, records, width, compute_ns);
    }

    /// Records a batch cancelled between chunks (status `cancelled`, also when the client
    /// disconnected and got no response): the records of its finished prefix and their compute
    /// time.
    pub fn record_cancelled(&mut self, records: &[f64], width: usize, compute_ns: u64) {
        self.record_evaluated(BatchStatus::Cancelled, records, width, compute_ns);
    }

    fn record_evaluated(&mut self, status: BatchStatus, records: &[f64], width: usize, compute_ns: u64) {
        self.count_status(status);
        self.compute_ns += compute_ns;
        if width < RecordLayout::FIXED {
            return;
        }
        for rec in records.chunks_exact(width) {
            self.particles += 1;
            let code = rec[RecordLayout::STAGE_CODE];
            if code >= 0.0 && code < N_STAGES as f64 {
                let c = code as usize;
                self.stage_counts[c] += 1;
                let us = rec[RecordLayout::EVAL_US];
                if us.is_finite() {
                    self.stage_us[c] += us;
                }
            }
        }
    }

    /// Records one evaluated chunk of the model `model_id` with the description `description`:
    /// `particles` particles of `eval_us` summed evaluation time (µs) and their time per stage
    /// group. The model moves to the front; the least recently evaluated model beyond
    /// [`MODEL_STATS_CAPACITY`] is forgotten.
    pub fn record_chunk(
        &mut self,
        model_id: u64,
        description: &str,
        particles: usize,
        eval_us: f64,
        groups: &GroupTimes,
    ) {
        let mut entry = match self.models.iter().position(|m| m.id == model_id) {
            Some(i) => self.models.remove(i),
            None => ModelCounters {
                id: model_id,
                structure: description.lines().next().unwrap_or_default().to_owned(),
                particles: 0,
                eval_us: 0.0,
                groups: GroupTimes::default(),
            },
        };
        entry.particles += particles as u64;
        entry.eval_us += eval_us;
        entry.groups.add(groups);
        self.models.insert(0, entry);
        self.models.truncate(MODEL_STATS_CAPACITY);
    }

    /// Records an answered control request.
    pub fn record_control(&mut self) {
        self.control_requests += 1;
    }

    /// Reply of the `stats` command.
    pub fn reply(&self, models_loaded: usize) -> StatsReply {
        StatsReply {
            uptime_s: self.since.elapsed().as_secs_f64(),
            batches: self.batches,
            particles: self.particles,
            compute_s: self.compute_ns as f64 * 1e-9,
            control_requests: self.control_requests,
            models_loaded: models_loaded as u32,
            batch_status: BatchStatus::ALL
                .iter()
                .zip(self.status_counts)
                .filter(|(_, n)| *n > 0)
                .map(|(s, count)| StatusCount { status: s.name().to_owned(), code: s.code(), count })
                .collect(),
            stages: (0..N_STAGES)
                .filter(|&c| self.stage_counts[c] > 0)
                .map(|c| StageStats {
                    code: c as u32,
                    stage: STAGE_NAMES[c].to_owned(),
                    count: self.stage_counts[c],
                    total_us: self.stage_us[c],
                })
                .collect(),
            models: self.models.iter().map(model_stats).collect(),
        }
    }
}

/// The reply entry of one model's counters.
fn model_stats(m: &ModelCounters) -> ModelStats {
    ModelStats {
        model_id: format_model_id(m.id),
        structure: m.structure.clone(),
        particles: m.particles,
        total_us: m.eval_us,
        groups: StageGroup::ALL
            .iter()
            .filter(|g| m.groups.count[g.index()] > 0)
            .map(|g| GroupStats {
                group: g.name().to_owned(),
                count: m.groups.count[g.index()],
                total_us: m.groups.ns[g.index()] as f64 * 1e-3,
            })
            .collect(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counts_stages_and_statuses() {
        let mut s = ServerStats::new();
        // Two records of width 4: one valid (2 µs), one invalid_input (3 µs).
        s.record_batch(&[1.0, 0.0, 0.0, 2.0, 1e14, 45.0, f64::NAN, 3.0], 4, 10);
        s.record_failed_batch(BatchStatus::UnknownModel);
        s.record_control();
        s.record_cancelled(&[1.0, 0.0, 0.0, 4.0], 4, 5);
        s.record_failed_batch(BatchStatus::ClientLimit);
        let r = s.reply(1);
        assert_eq!((r.batches, r.particles, r.control_requests), (4, 3, 1));
        assert_eq!(r.compute_s, 15.0 * 1e-9);
        assert_eq!(r.stages.len(), 2);
        assert_eq!((r.stages[0].stage.as_str(), r.stages[0].count, r.stages[0].total_us), ("valid", 2, 6.0));
        assert_eq!((r.stages[1].code, r.stages[1].total_us), (45, 3.0));
        let counts: Vec<(&str, u64)> = r.batch_status.iter().map(|s| (s.status.as_str(), s.count)).collect();
        assert_eq!(counts, [("ok", 1), ("unknown_model", 1), ("cancelled", 1), ("client_limit", 1)]);
        assert!(r.models.is_empty());
    }

    #[test]
    fn models_keep_their_group_times_most_recent_first() {
        let mut s = ServerStats::new();
        let mut groups = GroupTimes::default();
        let (p, t) = (StageGroup::ParameterChecks.index(), StageGroup::Trajectory.index());
        (groups.count[p], groups.ns[p], groups.count[t], groups.ns[t]) = (2, 1500, 1, 4000);
        s.record_chunk(7, "6-RUS:G6P4\nhrc", 2, 6.0, &groups);
        s.record_chunk(9, "null:3", 5, 1.0, &GroupTimes::default());
        s.record_chunk(7, "6-RUS:G6P4\nhrc", 1, 2.0, &groups);
        let r = s.reply(2);
        assert_eq!(r.models.len(), 2);
        let (m, null) = (&r.models[0], &r.models[1]);
        assert_eq!((m.model_id.as_str(), m.structure.as_str()), ("0000000000000007", "6-RUS:G6P4"));
        assert_eq!((m.particles, m.total_us, null.particles, null.structure.as_str()), (3, 8.0, 5, "null:3"));
        let names: Vec<(&str, u64, f64)> =
            m.groups.iter().map(|g| (g.group.as_str(), g.count, g.total_us)).collect();
        assert_eq!(names, [("parameter_checks", 4, 3.0), ("trajectory", 2, 8.0)]);
        assert!(null.groups.is_empty());
        for id in 0..2 * MODEL_STATS_CAPACITY as u64 {
            s.record_chunk(100 + id, "null:1", 1, 1.0, &GroupTimes::default());
        }
        let r = s.reply(0);
        assert_eq!(r.models.len(), MODEL_STATS_CAPACITY);
        assert_eq!(r.models[0].model_id, format_model_id(100 + 2 * MODEL_STATS_CAPACITY as u64 - 1));
    }
}
