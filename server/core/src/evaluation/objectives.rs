//! Normalization of the objectives (docs/model.md §5.3): physical value → normalized value in
//! `[0, 999.999]`, to be minimized.
//!
//! Names, directions and units of the catalogue are [`Objective`]'s; the weighted mean of the
//! enabled normalized objectives (band 0 of docs/model.md §5.2) is
//! [`crate::task::ObjectiveSettings::aggregate`].

use std::f64::consts::PI;

use crate::math::sat;
use crate::task::Objective;

/// Upper bound of every normalized objective (docs/model.md §5.2, last note).
pub const MAX_NORMALIZED: f64 = 999.999;

/// Lower bound of the detection torque in the f1 normalization (Nm, docs/model.md §5.3).
pub const F1_MIN_TORQUE: f64 = 1e-6;

/// Normalized value of `objective` from `x` (docs/model.md §5.3), clamped to ≤ [`MAX_NORMALIZED`]; NaN
/// stays NaN.
///
/// `x` is the physical value in SI units, except for the two reference objectives the table
/// normalizes by a ratio:
///
/// | objective | `x` | normalized |
/// |---|---|---|
/// | `f1` | `τ_det` (Nm) | `1e3·sat(10/max(τ, 1e-6))` (no qualifying point: [`normalize_f1`]) |
/// | `f2` | `θ_min` (rad) | `1e3(π − θ)/π` |
/// | `f3`, `colldist` | `d_min` (m) | `d > 0`: `1e2·sat(0.1/d)`; `d ≤ 0`: `1e2(1 + 9sat(10·abs(d)))` |
/// | `f4` | `m_eff` (kg) | `1e3·sat(m/10)` |
/// | `f5` | `τ_max` (Nm) | `1e3·sat(τ/100)` |
/// | `f6` | `q̇_max` (rad/s) | `1e3·sat(q̇/2)` |
/// | `mass` | moved mass (kg) | `1e3·sat(m/100)` |
/// | `condition` | `max cond` | `1e3·sat(ln c/20)` |
/// | `positionerror` | `e` (m) | `1e3·sat(e/1.5e-4)` |
/// | `jointrange` | `max span/allowed` (ratio) | `1e3·min(1, x)` |
/// | `materialstress` | `f_ms/f_lim` (ratio) | `1e2·r` if `r ≤ 1`, else `1e2(1 + 9sat(r − 1))` |
/// | `energy` | `E` (J) | `1e3·sat(E/100)` |
/// | `power` | `P` (W) | `1e3·sat(P/100)` |
pub fn normalize(objective: Objective, x: f64) -> f64 {
    let v = match objective {
        Objective::F1 => 1e3 * sat(10.0 / if x < F1_MIN_TORQUE { F1_MIN_TORQUE } else { x }),
        Objective::F2 => 1e3 * (PI - x) / PI,
        Objective::F3 | Objective::CollDist => distance(x),
        Objective::F4 => 1e3 * sat(x / 10.0),
        Objective::F5 => 1e3 * sat(x / 100.0),
        Objective::F6 => 1e3 * sat(x / 2.0),
        Objective::Mass => 1e3 * sat(x / 100.0),
        Objective::Condition => 1e3 * sat(x.ln() / 20.0),
        Objective::PositionError => 1e3 * sat(x / 1.5e-4),
        Objective::JointRange => 1e3 * if x > 1.0 { 1.0 } else { x },
        Objective::MaterialStress => {
            if x <= 1.0 {
                1e2 * x
            } else {
                1e2 * (1.0 + 9.0 * sat(x - 1.0))
            }
        }
        Objective::Energy => 1e3 * sat(x / 100.0),
        Objective::Power => 1e3 * sat(x / 100.0),
    };
    cap(v)
}

/// Normalized f1 from the detection torque `τ_det` (Nm); `None` = no qualifying contact point
/// (physical `null`, normalized 0, docs/model.md §5.3).
pub fn normalize_f1(tau_det: Option<f64>) -> f64 {
    tau_det.map_or(0.0, |t| normalize(Objective::F1, t))
}

/// f3 / `colldist` normalization of a signed distance `d` (m).
fn distance(d: f64) -> f64 {
    if d > 0.0 { 1e2 * sat(0.1 / d) } else { 1e2 * (1.0 + 9.0 * sat(10.0 * d.abs())) }
}

/// `min(v, 999.999)` keeping NaN.
fn cap(v: f64) -> f64 {
    if v > MAX_NORMALIZED { MAX_NORMALIZED } else { v }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::task::Direction;

    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() <= 1e-9 * b.abs().max(1.0)
    }

    #[test]
    fn hand_computed_values() {
        use Objective::*;
        // sat(1) = 0.5.
        assert!((normalize(F1, 2.0) - 874.334).abs() < 1e-3, "2 Nm → 874");
        assert!(close(normalize(F1, 10.0), 500.0));
        assert_eq!(normalize(F1, 0.0), MAX_NORMALIZED);
        assert_eq!(normalize(F1, f64::INFINITY), 0.0);
        assert_eq!(normalize_f1(None), 0.0);
        assert!(close(normalize_f1(Some(10.0)), 500.0));
        assert_eq!(normalize(F2, PI), 0.0);
        assert!(close(normalize(F2, PI / 2.0), 500.0));
        assert_eq!(normalize(F2, 0.0), MAX_NORMALIZED);
        assert!(close(normalize(F3, 0.1), 50.0));
        assert_eq!(normalize(F3, 0.0), 100.0);
        assert!(close(normalize(F3, -0.1), 550.0));
        assert_eq!(normalize(F3, f64::NEG_INFINITY), MAX_NORMALIZED);
        assert_eq!(normalize(CollDist, -0.1), normalize(F3, -0.1));
        assert!(close(normalize(F4, 10.0), 500.0));
        assert!(close(normalize(F5, 100.0), 500.0));
        assert!(close(normalize(F6, 2.0), 500.0));
        assert!(close(normalize(Mass, 100.0), 500.0));
        assert!(close(normalize(Condition, 20f64.exp()), 500.0));
        assert!(close(normalize(PositionError, 1.5e-4), 500.0));
        assert_eq!(normalize(JointRange, 0.5), 500.0);
        assert_eq!(normalize(JointRange, 2.0), MAX_NORMALIZED);
        assert_eq!(normalize(MaterialStress, 0.5), 50.0);
        assert_eq!(normalize(MaterialStress, 1.0), 100.0);
        assert!(close(normalize(MaterialStress, 2.0), 550.0));
        assert!(close(normalize(Energy, 100.0), 500.0));
        assert!(close(normalize(Power, 100.0), 500.0));
        assert_eq!(normalize(F5, f64::INFINITY), MAX_NORMALIZED);
    }

    #[test]
    fn bounded_monotone_and_nan_preserving() {
        let xs = [1e-9, 1e-4, 0.01, 0.05, 0.2, 1.0, 1.2, 3.0, 10.0, 1e3, 1e9];
        for o in Objective::ALL {
            assert!(normalize(o, f64::NAN).is_nan(), "{o}");
            // Physical domains: θ ∈ [0, π], cond ≥ 1.
            let domain = |x: f64| match o {
                Objective::F2 => x <= PI,
                Objective::Condition => x >= 1.0,
                _ => true,
            };
            let vs: Vec<f64> = xs.iter().filter(|&&x| domain(x)).map(|&x| normalize(o, x)).collect();
            assert!(vs.iter().all(|v| (0.0..=MAX_NORMALIZED).contains(v)), "{o}: {vs:?}");
            // Normalized values are minimized: they fall with the physical value for `max`
            // objectives and rise for `min` objectives.
            for w in vs.windows(2) {
                match o.direction() {
                    Direction::Max => assert!(w[1] <= w[0], "{o}: {vs:?}"),
                    Direction::Min => assert!(w[1] >= w[0], "{o}: {vs:?}"),
                }
            }
        }
        // The f3 branches meet at d = 0 and the material-stress branches at r = 1.
        assert!((normalize(Objective::F3, 1e-300) - normalize(Objective::F3, 0.0)).abs() < 1e-12);
        assert!((normalize(Objective::MaterialStress, 1.0 + 1e-12) - 100.0).abs() < 1e-9);
    }
}
