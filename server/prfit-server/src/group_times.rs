//! Time per stage group of the fitness pipeline (docs/model.md §5.1), measured by the server:
//! [`Stopwatch`] is the [`GroupClock`] the core's `evaluate_with` is given, [`GroupTimes`] the
//! sums it adds to (per pool worker, then per model in the `stats`, docs/interfaces.md §4).

use std::time::Instant;

use prfit_core::evaluation::{GroupClock, StageGroup};

/// Number of stage groups ([`StageGroup::ALL`]).
pub const N_GROUPS: usize = StageGroup::ALL.len();

/// Summed time per stage group and the number of particles that reached each.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct GroupTimes {
    /// Particles that entered the group (once per particle, however many modes).
    pub count: [u64; N_GROUPS],
    /// Time spent in the group, ns.
    pub ns: [u64; N_GROUPS],
}

impl GroupTimes {
    /// Whether nothing was measured.
    pub fn is_empty(&self) -> bool {
        self.count.iter().all(|&c| c == 0)
    }

    /// Adds `other` to these sums.
    pub fn add(&mut self, other: &GroupTimes) {
        for g in 0..N_GROUPS {
            self.count[g] += other.count[g];
            self.ns[g] += other.ns[g];
        }
    }

    /// These sums, leaving zeros behind.
    pub fn take(&mut self) -> GroupTimes {
        std::mem::take(self)
    }
}

/// The [`GroupClock`] of one particle: reads [`Instant`] at each group boundary and adds the
/// times to `times` when the particle ends.
#[derive(Debug)]
pub struct Stopwatch<'a> {
    times: &'a mut GroupTimes,
    current: Option<(StageGroup, Instant)>,
    entered: [bool; N_GROUPS],
}

impl<'a> Stopwatch<'a> {
    /// A stopwatch adding to `times`.
    pub fn new(times: &'a mut GroupTimes) -> Self {
        Self { times, current: None, entered: [false; N_GROUPS] }
    }

    /// Charges the running group up to `now`.
    fn stop(&mut self, now: Instant) {
        if let Some((group, since)) = self.current.take() {
            let g = group.index();
            self.times.ns[g] += u64::try_from(now.duration_since(since).as_nanos()).unwrap_or(u64::MAX);
            if !self.entered[g] {
                self.entered[g] = true;
                self.times.count[g] += 1;
            }
        }
    }
}

impl GroupClock for Stopwatch<'_> {
    fn begin(&mut self, group: StageGroup) {
        let now = Instant::now();
        self.stop(now);
        self.current = Some((group, now));
    }

    fn end(&mut self) {
        self.stop(Instant::now());
        self.entered = [false; N_GROUPS];
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stopwatch_charges_each_stretch_to_its_group_and_counts_particles_once() {
        let mut times = GroupTimes::default();
        for _ in 0..2 {
            let mut clock = Stopwatch::new(&mut times);
            clock.begin(StageGroup::ParameterChecks);
            clock.begin(StageGroup::ReferencePoints);
            // Two assembly modes: the reference group is begun again.
            for _ in 0..2 {
                clock.begin(StageGroup::ReferencePoints);
                clock.begin(StageGroup::Trajectory);
                let t = Instant::now();
                while t.elapsed().as_micros() < 50 {
                    std::hint::spin_loop();
                }
            }
            clock.end();
        }
        let [p, r, t, post, design] = StageGroup::ALL.map(|g| g.index());
        assert_eq!((times.count[p], times.count[r], times.count[t]), (2, 2, 2));
        assert_eq!((times.count[post], times.ns[post], times.count[design]), (0, 0, 0));
        assert!(times.ns[t] >= 4 * 50_000, "{times:?}");
        assert!(times.ns[t] > times.ns[r], "{times:?}");
        let mut sum = GroupTimes::default();
        sum.add(&times);
        sum.add(&times);
        assert_eq!(sum.count[t], 4);
        assert_eq!(times.take().ns[t] * 2, sum.ns[t]);
        assert!(times.is_empty() && !sum.is_empty());
    }
}
