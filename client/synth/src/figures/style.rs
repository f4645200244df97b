//! Shared look of the figures: structure colours and markers, display units of the objectives
//! and number formatting.

use std::f64::consts::PI;

use prfit_core::task::Objective;

use crate::data::ObjectiveMeta;

/// Colour-blind-safe palette (Okabe–Ito, yellow replaced by two dark tones), indexed by
/// structure.
const PALETTE: [(u8, u8, u8); 8] = [
    (0x00, 0x72, 0xB2),
    (0xD5, 0x5E, 0x00),
    (0x00, 0x9E, 0x73),
    (0xCC, 0x79, 0xA7),
    (0xE6, 0x9F, 0x00),
    (0x56, 0xB4, 0xE9),
    (0x33, 0x22, 0x88),
    (0x88, 0x22, 0x55),
];

/// Opacity of the markers of soft-limit violators (docs/model.md §5.8: “plotted transparently”).
/// No other element of a Pareto diagram uses this value.
pub(super) const SOFT_VIOLATION_OPACITY: f64 = 0.3;

/// The colour of structure `s` (RGB); colour and marker pairs repeat after 24 structures.
pub(super) fn structure_color(s: usize) -> (u8, u8, u8) {
    PALETTE[s % PALETTE.len()]
}

/// `#RRGGBB` of an RGB triple.
pub(super) fn hex(c: (u8, u8, u8)) -> String {
    format!("#{:02X}{:02X}{:02X}", c.0, c.1, c.2)
}

/// A filled marker shape.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum Marker {
    /// Disc.
    Circle,
    /// Axis-aligned square.
    Square,
    /// Triangle pointing up.
    TriangleUp,
    /// Square on its corner.
    Diamond,
    /// Triangle pointing down.
    TriangleDown,
    /// Thick plus sign.
    Plus,
}

impl Marker {
    const ALL: [Marker; 6] = [
        Marker::Circle,
        Marker::Square,
        Marker::TriangleUp,
        Marker::Diamond,
        Marker::TriangleDown,
        Marker::Plus,
    ];

    /// The marker of structure `s`.
    pub(super) fn of_structure(s: usize) -> Marker {
        Self::ALL[s % Self::ALL.len()]
    }

    /// Outline of the marker for size `r` (px, about the circumradius; y down), `None` for the
    /// circle.
    pub(super) fn outline(self, r: f64) -> Option<Vec<(f64, f64)>> {
        let h = r * 0.85;
        let t = r * 0.32;
        Some(match self {
            Marker::Circle => return None,
            Marker::Square => vec![(-h, -h), (h, -h), (h, h), (-h, h)],
            Marker::TriangleUp => vec![(0.0, -r * 1.1), (r, r * 0.7), (-r, r * 0.7)],
            Marker::TriangleDown => vec![(0.0, r * 1.1), (r, -r * 0.7), (-r, -r * 0.7)],
            Marker::Diamond => vec![(0.0, -r * 1.15), (r * 1.15, 0.0), (0.0, r * 1.15), (-r * 1.15, 0.0)],
            Marker::Plus => vec![
                (-t, -r),
                (t, -r),
                (t, -t),
                (r, -t),
                (r, t),
                (t, t),
                (t, r),
                (-t, r),
                (-t, t),
                (-r, t),
                (-r, -t),
                (-t, -t),
            ],
        })
    }
}

/// How an objective is shown: description, display unit and the factor SI → display unit.
#[derive(Clone, Debug, PartialEq)]
pub(super) struct ObjectiveDisplay {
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
    pub(super) fn new(meta: &ObjectiveMeta) -> Self {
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
    pub(super) fn label(&self) -> String {
        if self.description.is_empty() {
            self.name.clone()
        } else {
            format!("{} {}", self.name, self.description)
        }
    }

    /// `f3 clamping distance (mm)`.
    pub(super) fn label_with_unit(&self) -> String {
        if self.unit.is_empty() { self.label() } else { format!("{} ({})", self.label(), self.unit) }
    }

    /// Display value of an SI value.
    pub(super) fn value(&self, si: f64) -> f64 {
        si * self.factor
    }

    /// `12.3 mm` (`n/a` for a non-finite value).
    pub(super) fn format(&self, si: f64) -> String {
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

/// The units of the SI catalogue that figures show unchanged.
const UNITS_AS_IS: [&str; 7] = ["Nm", "kg", "rad/s", "J", "W", "s", "N"];

/// Display unit and factor SI → display of an SI unit: lengths in mm, angles in deg, the
/// [`UNITS_AS_IS`] as they are; anything else is shown without unit.
fn display_unit(unit: &str) -> (&'static str, f64) {
    match unit {
        "m" => ("mm", 1e3),
        "rad" => ("deg", 180.0 / PI),
        _ => (UNITS_AS_IS.into_iter().find(|&u| u == unit).unwrap_or(""), 1.0),
    }
}

/// A value with about three significant digits (`n/a` if not finite, never `-0`).
pub(super) fn format_number(v: f64) -> String {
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

/// Decimals for tick labels of an axis spanning `span` display units with about eight ticks.
pub(super) fn tick_decimals(span: f64) -> usize {
    if !(span > 0.0) || !span.is_finite() {
        return 0;
    }
    let step = span / 8.0;
    let magnitude = step.log10().floor();
    let decimals = -magnitude;
    if decimals <= 0.0 { 0 } else { (decimals as usize).min(6) }
}

/// A tick label with fixed decimals (never `-0`).
pub(super) fn format_tick(v: f64, decimals: usize) -> String {
    strip_negative_zero(format!("{v:.decimals$}"))
}

/// `-0.00` → `0.00`.
fn strip_negative_zero(s: String) -> String {
    match s.strip_prefix('-') {
        Some(rest) if rest.chars().all(|c| c == '0' || c == '.') => rest.to_owned(),
        _ => s,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbers_and_ticks() {
        assert_eq!(format_number(123.456), "123");
        assert_eq!(format_number(12.345), "12.3");
        assert_eq!(format_number(-0.0001), "-1.00e-4");
        assert_eq!(format_number(-0.0), "0");
        assert_eq!(format_number(f64::NAN), "n/a");
        assert_eq!(format_tick(-0.001, 2), "0.00");
        assert_eq!(tick_decimals(120.0), 0);
        assert_eq!(tick_decimals(0.5), 2);
        assert_eq!(tick_decimals(f64::NAN), 0);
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
    }

    #[test]
    fn markers_are_distinct_for_the_first_structures() {
        let styles: Vec<_> = (0..24).map(|s| (structure_color(s), Marker::of_structure(s))).collect();
        for i in 0..styles.len() {
            assert!(!styles[i + 1..].contains(&styles[i]), "style {i} repeats");
        }
    }
}
