//! Pairwise `max`/`min` folds over values where NaN has a meaning: either "not reached yet"
//! (the other value wins) or "failed" (NaN wins and poisons the fold). The fitness pipeline
//! (docs/model.md §5.1, §5.4) uses the first kind for the physical values it reports as far as a mode
//! got, the second for worst-case values over samples, where one NaN is a numeric error.

/// `a op b`, except that a NaN operand yields the other one (NaN only if both are NaN).
#[inline]
fn ignoring_nan(a: f64, b: f64, op: fn(f64, f64) -> f64) -> f64 {
    if a.is_nan() {
        b
    } else if b.is_nan() {
        a
    } else {
        op(a, b)
    }
}

/// `a op b`, or NaN if either operand is NaN.
#[inline]
fn propagating_nan(a: f64, b: f64, op: fn(f64, f64) -> f64) -> f64 {
    if a.is_nan() || b.is_nan() { f64::NAN } else { op(a, b) }
}

/// Defines a public fold `fn(a: f64, b: f64) -> f64` as `$combine(a, b, $op)`.
macro_rules! nan_fold {
    ($(#[doc = $doc:literal])* $name:ident = $combine:ident($op:path)) => {
        $(#[doc = $doc])*
        #[inline]
        pub fn $name(a: f64, b: f64) -> f64 {
            $combine(a, b, $op)
        }
    };
}

nan_fold!(
    /// `max(a, b)` where NaN means "not reached yet": a reached value wins.
    max_ignoring_nan = ignoring_nan(f64::max)
);
nan_fold!(
    /// `min(a, b)` where NaN means "not reached yet": a reached value wins.
    min_ignoring_nan = ignoring_nan(f64::min)
);
nan_fold!(
    /// `max(a, b)` that propagates NaN: a failed value poisons the fold.
    max_propagating_nan = propagating_nan(f64::max)
);
nan_fold!(
    /// `min(a, b)` that propagates NaN: a failed value poisons the fold.
    min_propagating_nan = propagating_nan(f64::min)
);

#[cfg(test)]
mod tests {
    use super::*;

    const NAN: f64 = f64::NAN;

    #[test]
    fn ignoring_folds_skip_nan() {
        assert_eq!((max_ignoring_nan(1.0, 2.0), min_ignoring_nan(1.0, 2.0)), (2.0, 1.0));
        assert_eq!((max_ignoring_nan(NAN, -3.0), max_ignoring_nan(-3.0, NAN)), (-3.0, -3.0));
        assert_eq!((min_ignoring_nan(NAN, 4.0), min_ignoring_nan(4.0, NAN)), (4.0, 4.0));
        assert!(max_ignoring_nan(NAN, NAN).is_nan() && min_ignoring_nan(NAN, NAN).is_nan());
        let v = [NAN, 0.5, NAN, -1.0, 7.0, NAN];
        assert_eq!(v.iter().copied().fold(NAN, max_ignoring_nan), 7.0);
        assert_eq!(v.iter().copied().fold(NAN, min_ignoring_nan), -1.0);
    }

    #[test]
    fn propagating_folds_keep_nan() {
        assert_eq!((max_propagating_nan(1.0, 2.0), min_propagating_nan(1.0, 2.0)), (2.0, 1.0));
        for (a, b) in [(NAN, 1.0), (1.0, NAN), (NAN, NAN)] {
            assert!(max_propagating_nan(a, b).is_nan() && min_propagating_nan(a, b).is_nan());
        }
        let v = [0.5, -1.0, NAN, 7.0];
        assert!(v.iter().copied().fold(f64::NEG_INFINITY, max_propagating_nan).is_nan());
        assert_eq!(v[..2].iter().copied().fold(f64::NEG_INFINITY, max_propagating_nan), 0.5);
        assert_eq!(v[..2].iter().copied().fold(f64::INFINITY, min_propagating_nan), -1.0);
    }
}
