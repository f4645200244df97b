//! Fixed-size linear algebra helpers for the hot paths.

use nalgebra::{Matrix6, SVD};

/// 2-norm condition number `σ_max/σ_min` of a 6×6 matrix (∞ if singular or non-finite).
pub fn cond6(m: &Matrix6<f64>) -> f64 {
    if !m.iter().all(|v| v.is_finite()) {
        return f64::INFINITY;
    }
    let sv = SVD::new(*m, false, false).singular_values;
    let (mut lo, mut hi) = (f64::INFINITY, 0.0_f64);
    for &s in sv.iter() {
        lo = lo.min(s);
        hi = hi.max(s);
    }
    if lo <= 0.0 { f64::INFINITY } else { hi / lo }
}
