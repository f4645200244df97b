//! Display units of the report and the figures (docs/interfaces.md §5): one unit per quantity in
//! every table and diagram — lengths in mm (the position error in µm), angles in deg, the material
//! stress in % of the admissible stress, torques in Nm, masses in kg, speeds in rad/s, power in W.
//! The files for machines (`summary.json`, CSV, Parquet) keep SI units.

use std::f64::consts::PI;

use prfit_core::task::Objective;

use crate::data::ObjectiveMeta;

/// How an objective is shown: description, display unit and the factor SI → display unit.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct ObjectiveDisplay {
    /// Objective name (`f3`).
    pub name: String,
    /// Short description (`clamping distance`).
    pub description: &'static str,
    /// Display unit (`mm`; empty = dimensionless).
    pub unit: &'static str,
    /// Display value = `factor` · SI value.
    pub factor: f64,
    /// Whether large physical values are better.
    pub maximize: bool,
}

impl ObjectiveDisplay {
    /// Display form of a reported objective (docs/model.md §5.3): lengths in mm (position error in
    /// µm), angles in deg, the material stress in % of the limit, everything else in SI.
    pub(crate) fn new(meta: &ObjectiveMeta) -> Self {
        let known = meta.name.parse::<Objective>().ok();
        let description = known.map_or("", |o| o.text().label);
        let (unit, factor) = match known {
            Some(Objective::PositionError) => ("µm", 1e6),
            Some(Objective::MaterialStress) => ("%", 100.0),
            Some(o) => display_unit(o.unit()),
            None => display_unit(&meta.unit),
        };
        Self { name: meta.name.clone(), description, unit, factor, maximize: meta.maximize }
    }

    /// `f3 clamping distance` (name and description).
    pub(crate) fn label(&self) -> String {
        if self.description.is_empty() {
            self.name.clone()
        } else {
            format!("{} {}", self.name, self.description)
        }
    }

    /// `f3 clamping distance (mm)`.
    pub(crate) fn label_with_unit(&self) -> String {
        if self.unit.is_empty() { self.label() } else { format!("{} ({})", self.label(), self.unit) }
    }

    /// Display value of an SI value.
    pub(crate) fn value(&self, si: f64) -> f64 {
        si * self.factor
    }

    /// `12.3 mm` (`n/a` for a non-finite value).
    pub(crate) fn format(&self, si: f64) -> String {
        let v = self.value(si);
        if !v.is_finite() {
            "n/a".to_owned()
        } else if self.unit.is_empty() {
            format_number(v)
        } else {
            format!("{} {}", format_number(v), self.unit)
        }
    }
}

/// The units of the SI catalogue that are shown unchanged.
const UNITS_AS_IS: [&str; 7] = ["Nm", "kg", "rad/s", "J", "W", "s", "N"];

/// Display unit and factor SI → display of an SI unit: lengths in mm, angles in deg, the
/// [`UNITS_AS_IS`] as they are; anything else (`1`) is shown without unit.
pub(crate) fn display_unit(unit: &str) -> (&'static str, f64) {
    match unit {
        "m" => ("mm", 1e3),
        "rad" => ("deg", 180.0 / PI),
        _ => (UNITS_AS_IS.into_iter().find(|&u| u == unit).unwrap_or(""), 1.0),
    }
}

/// A value with about three significant digits (`n/a` if not finite, never `-0`).
pub(crate) fn format_number(v: f64) -> String {
    if !v.is_finite() {
        return "n/a".to_owned();
    }
    let a = v.abs();
    let s = if a == 0.0 {
        "0".to_owned()
    } else if !(1e-3..1e6).contains(&a) {
        format!("{v:.2e}")
    } else {
        let decimals = if a >= 100.0 {
            0
        } else if a >= 10.0 {
            1
        } else if a >= 1.0 {
            2
        } else {
            3
        };
        format!("{v:.decimals$}")
    };
    strip_negative_zero(s)
}

/// `-0.00` → `0.00`.
pub(crate) fn strip_negative_zero(s: String) -> String {
    match s.strip_prefix('-') {
        Some(rest) if rest.chars().all(|c| c == '0' || c == '.') => rest.to_owned(),
        _ => s,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbers() {
        assert_eq!(format_number(123.456), "123");
        assert_eq!(format_number(12.345), "12.3");
        assert_eq!(format_number(-0.0001), "-1.00e-4");
        assert_eq!(format_number(-0.0), "0");
        assert_eq!(format_number(f64::NAN), "n/a");
    }

    #[test]
    fn display_units() {
        let meta = |n: &str, u: &str, max| ObjectiveMeta { name: n.into(), unit: u.into(), maximize: max };
        let f3 = ObjectiveDisplay::new(&meta("f3", "m", true));
        assert_eq!(f3.label_with_unit(), "f3 clamping distance (mm)");
        assert_eq!(f3.format(0.0452), "45.2 mm");
        let f2 = ObjectiveDisplay::new(&meta("f2", "rad", true));
        assert!((f2.value(PI) - 180.0).abs() < 1e-12);
        let other = ObjectiveDisplay::new(&meta("custom", "Nm", false));
        assert_eq!(other.label_with_unit(), "custom (Nm)");
        assert_eq!(display_unit("1"), ("", 1.0));
        assert_eq!(display_unit("rad/s"), ("rad/s", 1.0));
    }
}
