//! Group 2 of the pipeline (docs/model.md §5.1, §5.2 codes 44 … 36): checks on the parameters alone,
//! before any kinematics.

use std::f64::consts::{FRAC_PI_2, PI};

use super::model::Model;
use super::stage::Penalty;
use crate::robot::RobotDescription;
use crate::robot::params::RadiusLimits;

/// Half-width of the forbidden neighbourhoods of the conic base elevation around 0, 90° and 180°
/// (rad, `param_conic_base_near_axis`, docs/model.md §5.2 code 36).
pub const CONIC_AXIS_MARGIN: f64 = 5.0 * PI / 180.0;

/// Smallest admissible `Σ|d|/Σ|a|` of a mirrored leg (`param_mirror_ratio`, docs/model.md §5.2 code 44).
pub const MIN_MIRROR_RATIO: f64 = 0.05;

/// Group 2 (docs/model.md §5.1, §5.2 codes 44 … 36): checks on the parameters alone, in descending
/// band order; `None` if all pass.
///
/// Codes 41 (`param_base_tilt`), 40 (`param_min_joint_distance`) and 37
/// (`param_conic_base_elevation`) need limits (`φ_max`, `L_min`, `γ_max`) that no task defines
/// (docs/model.md §4.3/§4.5 list none), so they never apply.
pub(super) fn parameter_checks(model: &Model, desc: &RobotDescription) -> Option<Penalty> {
    let structure = model.structure();
    let limits = model.task().limits();
    let settings = model.layout().settings();
    if structure.mirror {
        let sum = |v: &[f64; 6]| v.iter().map(|x| x.abs()).sum::<f64>();
        let r = sum(&desc.leg.d) / sum(&desc.leg.a);
        if !(r >= MIN_MIRROR_RATIO) {
            return Some(Penalty::param_mirror_ratio(r));
        }
    }
    if let Some(limit) = limits.max_platform_base_ratio {
        let ratio = desc.platform.radius / desc.base.radius;
        if !(ratio <= limit) {
            return Some(Penalty::param_platform_base_ratio(ratio, limit));
        }
    }
    if let Some(limit) = limits.max_chain_length {
        let reach = desc.leg.reach();
        if !(reach <= limit) {
            return Some(Penalty::param_chain_length(reach, limit));
        }
    }
    if let RadiusLimits::Absolute(bounds) = settings.platform_radius {
        let r = structure.platform.effective_radius(&desc.platform);
        if let Some(rho) = relative_excess(r, bounds) {
            return Some(Penalty::param_platform_size(rho));
        }
    }
    if let RadiusLimits::Absolute(bounds) = settings.base_radius {
        let r = structure.base.effective_radius(&desc.base);
        if let Some(rho) = relative_excess(r, bounds) {
            return Some(Penalty::param_base_size(rho));
        }
    }
    if structure.base.has_elevation() {
        let gamma = desc.base.angle;
        let delta = gamma.abs().min((gamma - FRAC_PI_2).abs()).min((gamma - PI).abs());
        if !(delta >= CONIC_AXIS_MARGIN) {
            return Some(Penalty::param_conic_base_near_axis(gamma));
        }
    }
    None
}

/// Relative excess of `r` over `[lo, hi]`: `r/hi − 1` above, `1 − r/lo` below, `None` inside
/// (NaN counts as an excess).
fn relative_excess(r: f64, [lo, hi]: [f64; 2]) -> Option<f64> {
    if r > hi {
        Some(r / hi - 1.0)
    } else if r < lo {
        Some(1.0 - r / lo)
    } else if r.is_nan() {
        Some(f64::NAN)
    } else {
        None
    }
}
