//! LRU cache of compiled models keyed by model id (docs/model.md §9.3: 64 models).

use std::sync::Arc;

use crate::model::ServedModel;

/// Default capacity of the model cache (docs/model.md §9.3).
pub const DEFAULT_MODEL_CACHE_CAPACITY: usize = 64;

struct Entry {
    id: u64,
    model: Arc<dyn ServedModel>,
    last_used: u64,
    /// Measured wall-clock cost of one particle on the whole pool (ns), see [`ModelRegistry::cost_ns`].
    cost_ns: Option<f64>,
    /// Measured evaluation time of one particle on one thread (ns), see [`ModelRegistry::eval_ns`].
    eval_ns: Option<f64>,
}

/// The running estimate `old` after the measurement `ns`: the mean of both (the first
/// measurement alone); a non-finite `ns` is ignored.
fn average(old: Option<f64>, ns: f64) -> Option<f64> {
    if !ns.is_finite() {
        return old;
    }
    Some(old.map_or(ns, |old| 0.5 * (old + ns)))
}

/// Least-recently-used cache of loaded models. Lookups by id are linear (capacity is small) and
/// eviction is deterministic (oldest use first).
pub struct ModelRegistry {
    capacity: usize,
    clock: u64,
    entries: Vec<Entry>,
}

impl ModelRegistry {
    /// Empty cache holding at most `capacity` (≥ 1) models.
    pub fn new(capacity: usize) -> Self {
        Self { capacity: capacity.max(1), clock: 0, entries: Vec::new() }
    }

    /// Capacity of the cache.
    pub fn capacity(&self) -> usize {
        self.capacity
    }

    /// Number of loaded models.
    pub fn len(&self) -> usize {
        self.entries.len()
    }

    /// Whether no model is loaded.
    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }

    fn tick(&mut self) -> u64 {
        self.clock += 1;
        self.clock
    }

    /// The model with `id`, marked as most recently used.
    pub fn get(&mut self, id: u64) -> Option<Arc<dyn ServedModel>> {
        let now = self.tick();
        self.entries.iter_mut().find(|e| e.id == id).map(|e| {
            e.last_used = now;
            Arc::clone(&e.model)
        })
    }

    /// Inserts (or replaces) `model` under `id`; returns the id evicted to make room, if any.
    pub fn insert(&mut self, id: u64, model: Arc<dyn ServedModel>) -> Option<u64> {
        let now = self.tick();
        if let Some(e) = self.entries.iter_mut().find(|e| e.id == id) {
            e.model = model;
            e.last_used = now;
            (e.cost_ns, e.eval_ns) = (None, None);
            return None;
        }
        let mut evicted = None;
        if self.entries.len() >= self.capacity {
            let oldest = self.entries.iter().enumerate().min_by_key(|(_, e)| e.last_used).map(|(i, _)| i);
            if let Some(i) = oldest {
                evicted = Some(self.entries.swap_remove(i).id);
            }
        }
        self.entries.push(Entry { id, model, last_used: now, cost_ns: None, eval_ns: None });
        evicted
    }

    /// Measured wall-clock time per particle of the model `id` when evaluated on the whole pool
    /// (ns; an exponential average over chunks), `None` before its first chunk or if not loaded.
    /// Does not count as a use for the LRU order.
    pub fn cost_ns(&self, id: u64) -> Option<f64> {
        self.entries.iter().find(|e| e.id == id).and_then(|e| e.cost_ns)
    }

    /// Measured evaluation time of one particle of the model `id` on one thread (ns, the mean
    /// `eval_us` of a chunk; an exponential average over chunks), `None` before its first chunk
    /// or if not loaded. Does not count as a use for the LRU order.
    pub fn eval_ns(&self, id: u64) -> Option<f64> {
        self.entries.iter().find(|e| e.id == id).and_then(|e| e.eval_ns)
    }

    /// Adds the measurements of one chunk of model `id`: `wall_ns` per particle of the chunk
    /// ([`ModelRegistry::cost_ns`]) and `eval_ns`, the mean evaluation time of its particles
    /// ([`ModelRegistry::eval_ns`]). Ignored if the model is no longer loaded; a non-finite value
    /// is ignored.
    pub fn record_cost(&mut self, id: u64, wall_ns: f64, eval_ns: f64) {
        if let Some(e) = self.entries.iter_mut().find(|e| e.id == id) {
            e.cost_ns = average(e.cost_ns, wall_ns);
            e.eval_ns = average(e.eval_ns, eval_ns);
        }
    }

    /// Removes the model with `id`; returns whether it was loaded.
    pub fn remove(&mut self, id: u64) -> bool {
        let before = self.entries.len();
        self.entries.retain(|e| e.id != id);
        before != self.entries.len()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::NullModel;

    fn m(d: usize) -> Arc<dyn ServedModel> {
        Arc::new(NullModel::new(d, 0).unwrap())
    }

    #[test]
    fn evicts_least_recently_used() {
        let mut r = ModelRegistry::new(2);
        assert_eq!(r.insert(1, m(1)), None);
        assert_eq!(r.insert(2, m(2)), None);
        assert!(r.get(1).is_some());
        assert_eq!(r.insert(3, m(3)), Some(2));
        assert!(r.get(2).is_none());
        assert_eq!(r.get(3).unwrap().dimension(), 3);
        assert_eq!(r.insert(3, m(4)), None, "replacing does not evict");
        assert_eq!(r.len(), 2);
        assert_eq!((r.cost_ns(3), r.eval_ns(3)), (None, None));
        r.record_cost(3, 100.0, 10.0);
        r.record_cost(3, 300.0, f64::NAN);
        r.record_cost(3, f64::INFINITY, 30.0);
        r.record_cost(9, 1.0, 1.0);
        assert_eq!((r.cost_ns(3), r.cost_ns(9)), (Some(200.0), None));
        assert_eq!((r.eval_ns(3), r.eval_ns(9)), (Some(20.0), None));
        r.insert(3, m(3));
        assert_eq!((r.cost_ns(3), r.eval_ns(3)), (None, None), "a replaced model is measured anew");
        assert!(r.remove(1));
        assert!(!r.remove(1));
        assert_eq!(r.len(), 1);
    }
}
