//! Observation of the pipeline's stage groups (docs/model.md §5.1): a [`GroupClock`] passed into
//! [`super::pipeline::evaluate_with`] is told where each group begins, so a caller can measure
//! what a structure costs without the core reading a clock. [`evaluate`](super::evaluate) uses
//! [`NoClock`], whose calls compile away.

/// The stage groups a [`GroupClock`] sees, in pipeline order (docs/model.md §5.1 groups 1–5; the
/// §7 design search is split off group 5).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum StageGroup {
    /// Groups 1–2: the input conversion and the parameter checks (codes 45, 44 … 36).
    ParameterChecks,
    /// Group 3: the particle's reference points, assembly-mode discovery and the per-mode
    /// reference checks (codes 35 … 23).
    ReferencePoints,
    /// Group 4: trajectory IK and the checks on the stored samples (codes 22 … 11).
    Trajectory,
    /// Group 5 without the design search: checks 10 … 1 and the objectives.
    Post,
    /// The link-strength design search of group 5 (docs/model.md §7).
    DesignSearch,
}

impl StageGroup {
    /// Every group in pipeline order; `ALL[g.index()] == g`.
    pub const ALL: [StageGroup; 5] = [
        StageGroup::ParameterChecks,
        StageGroup::ReferencePoints,
        StageGroup::Trajectory,
        StageGroup::Post,
        StageGroup::DesignSearch,
    ];

    /// Position in [`StageGroup::ALL`].
    pub fn index(self) -> usize {
        self as usize
    }

    /// The wire name (`stats` reply, `prfit bench --stats`).
    pub fn name(self) -> &'static str {
        match self {
            StageGroup::ParameterChecks => "parameter_checks",
            StageGroup::ReferencePoints => "reference_points",
            StageGroup::Trajectory => "trajectory",
            StageGroup::Post => "post",
            StageGroup::DesignSearch => "design_search",
        }
    }
}

/// Observer of the stage groups of one particle's evaluation. The pipeline calls
/// [`GroupClock::begin`] whenever the work switches to a group (the first call opens the
/// particle; a group may be begun again, e.g. once per assembly mode), and [`GroupClock::end`]
/// once when the particle is done. Time between two calls belongs to the group begun first (so the
/// mode selection and the record, group 6, count to the last group a particle reached).
pub trait GroupClock {
    /// From now on the work belongs to `group`.
    fn begin(&mut self, group: StageGroup);
    /// The particle is done.
    fn end(&mut self);
}

/// The clock that observes nothing (the plain [`evaluate`](super::evaluate)).
#[derive(Clone, Copy, Debug, Default)]
pub struct NoClock;

impl GroupClock for NoClock {
    #[inline(always)]
    fn begin(&mut self, _group: StageGroup) {}
    #[inline(always)]
    fn end(&mut self) {}
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::evaluation::pipeline::{evaluate, evaluate_with};
    use crate::evaluation::stage::Stage;
    use crate::evaluation::testing::{VALID, custom_model, hrc_model, record_bits, uniform_particle};
    use crate::evaluation::workspace::Workspace;
    use crate::math::SplitMix64;
    use crate::task::Limit;

    /// A clock that writes down its calls (`None` = end).
    #[derive(Default)]
    struct Log(Vec<Option<StageGroup>>);

    impl GroupClock for Log {
        fn begin(&mut self, group: StageGroup) {
            self.0.push(Some(group));
        }
        fn end(&mut self) {
            self.0.push(None);
        }
    }

    #[test]
    fn groups_are_listed_in_order_with_distinct_names() {
        for (i, g) in StageGroup::ALL.iter().enumerate() {
            assert_eq!(g.index(), i);
            assert!(StageGroup::ALL[..i].iter().all(|h| h.name() != g.name() && h < g));
        }
    }

    /// `evaluate_with` of `p` on `model`: the record bits equal `evaluate`'s, and the calls.
    fn observed(model: &crate::evaluation::Model, p: &[f64]) -> (Stage, Vec<Option<StageGroup>>) {
        let mut ws = Workspace::new(model);
        let mut log = Log::default();
        let e = evaluate_with(model, p, &mut ws, &mut log);
        assert_eq!(record_bits(model, &e), record_bits(model, &evaluate(model, p, &mut ws)));
        (e.stage, log.0)
    }

    #[test]
    fn the_pipeline_reports_its_groups_in_order_and_the_clock_changes_nothing() {
        use StageGroup::*;
        let model = hrc_model();
        let (stage, calls) = observed(&model, &VALID[0]);
        assert_eq!(stage, Stage::Valid);
        assert_eq!(calls[..2], [Some(ParameterChecks), Some(ReferencePoints)]);
        assert_eq!(calls.last(), Some(&None));
        assert_eq!(calls.iter().filter(|c| c.is_none()).count(), 1, "one end per particle");
        // Every mode begins at its reference checks; a valid particle has one mode through post,
        // without the design search (the default section suffices).
        let modes = calls.iter().filter(|c| **c == Some(ReferencePoints)).count() - 1;
        assert!(modes >= 1 && calls.contains(&Some(Trajectory)) && calls.contains(&Some(Post)));
        assert!(!calls.contains(&Some(DesignSearch)));
        for w in calls.windows(2) {
            if let [Some(a), Some(b)] = *w {
                assert!(b == ReferencePoints || b == Post || a < b, "{a:?} → {b:?} in {calls:?}");
            }
        }
        // An input or parameter abort sees only the first group.
        let (stage, calls) = observed(&model, &[0.5; 13]);
        assert!(!stage.is_valid());
        let (stage, nan) = observed(&model, &[f64::NAN; 13]);
        assert_eq!((stage, nan), (Stage::InvalidInput, vec![Some(ParameterChecks), None]));
        assert_eq!(calls[0], Some(ParameterChecks));
        // A material-stress limit below the default section's stress runs the design search
        // inside post (the limit of the pipeline tests).
        let design = custom_model(|d| d.limits.material_stress = Limit::hard(0.05));
        let (stage, calls) = observed(&design, &VALID[0]);
        assert_eq!(stage, Stage::Valid);
        let at = calls.iter().position(|c| *c == Some(DesignSearch)).expect("design search");
        assert_eq!((calls[at - 1], calls[at + 1]), (Some(Post), Some(Post)));
        // Random particles: identical records with and without the clock.
        let mut rng = SplitMix64::new(5);
        for _ in 0..20 {
            let p = uniform_particle(&model, &mut rng);
            let (_, calls) = observed(&model, &p);
            assert_eq!((calls.first(), calls.last()), (Some(&Some(ParameterChecks)), Some(&None)));
        }
    }
}
