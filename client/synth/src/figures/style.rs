//! Shared look of the figures: structure colours and markers, tick formatting. Display units
//! come from [`crate::units`].

use crate::data::SynthResult;
use crate::units::strip_negative_zero;

/// Colour-blind-aware palette of the first twelve plotted structures: Okabe–Ito without yellow
/// and black, then the distinct tones of Paul Tol's “muted” scheme.
const PALETTE: [(u8, u8, u8); 12] = [
    (0x00, 0x72, 0xB2),
    (0xD5, 0x5E, 0x00),
    (0x00, 0x9E, 0x73),
    (0xCC, 0x79, 0xA7),
    (0xE6, 0x9F, 0x00),
    (0x56, 0xB4, 0xE9),
    (0x33, 0x22, 0x88),
    (0x88, 0x22, 0x55),
    (0x11, 0x77, 0x33),
    (0x99, 0x99, 0x33),
    (0xAA, 0x44, 0x99),
    (0x66, 0x66, 0x66),
];

/// Colour of the structures that are never drawn (no valid particle).
const UNPLOTTED: (u8, u8, u8) = (0xB0, 0xB0, 0xB0);

/// Opacity of the markers of soft-limit violators (docs/model.md §5.8: “plotted transparently”).
/// No other element of a Pareto diagram uses this value.
pub(super) const SOFT_VIOLATION_OPACITY: f64 = 0.3;

/// The colour of plotting slot `k`: the [`PALETTE`], then hues spaced by the golden angle at
/// three brightness levels (distinct for every slot below 1000, checked by a test).
fn slot_color(k: usize) -> (u8, u8, u8) {
    if let Some(&c) = PALETTE.get(k) {
        return c;
    }
    let j = k - PALETTE.len();
    let hue = (j as f64 * 137.507_764_050_037_85).rem_euclid(360.0);
    let value = [0.55, 0.72, 0.88][j % 3];
    let saturation = [0.75, 0.6][(j / 3) % 2];
    hsv(hue, saturation, value)
}

/// RGB of a hue (deg), saturation and value in [0, 1].
pub(super) fn hsv(hue: f64, saturation: f64, value: f64) -> (u8, u8, u8) {
    let c = value * saturation;
    let h = hue / 60.0;
    let x = c * (1.0 - (h.rem_euclid(2.0) - 1.0).abs());
    let (r, g, b) = match h as u32 {
        0 => (c, x, 0.0),
        1 => (x, c, 0.0),
        2 => (0.0, c, x),
        3 => (0.0, x, c),
        4 => (x, 0.0, c),
        _ => (c, 0.0, x),
    };
    let m = value - c;
    let byte = |v: f64| ((v + m) * 255.0).round().clamp(0.0, 255.0) as u8;
    (byte(r), byte(g), byte(b))
}

/// Colour and marker of every structure of a run, assigned over the plotted structures: those
/// with at least one valid particle, in run order, get the plotting slots 0, 1, 2, … — so no two
/// plotted structures share a colour, and a structure looks the same in every figure of the run.
#[derive(Clone, Debug, PartialEq)]
pub(super) struct StructureStyles {
    /// Plotting slot per structure (`None` = never plotted).
    slots: Vec<Option<usize>>,
}

impl StructureStyles {
    /// The styles of `result`'s structures.
    pub(super) fn new(result: &SynthResult) -> Self {
        let mut next = 0;
        let slots = result
            .structures
            .iter()
            .map(|run| {
                run.particles.iter().any(|p| p.is_valid()).then(|| {
                    next += 1;
                    next - 1
                })
            })
            .collect();
        Self { slots }
    }

    /// The colour of structure `s` (neutral grey for a structure without valid particles).
    pub(super) fn color(&self, s: usize) -> (u8, u8, u8) {
        self.slots.get(s).copied().flatten().map_or(UNPLOTTED, slot_color)
    }

    /// The marker of structure `s`.
    pub(super) fn marker(&self, s: usize) -> Marker {
        Marker::of_slot(self.slots.get(s).copied().flatten().unwrap_or(0))
    }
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

    /// The marker of plotting slot `k`.
    fn of_slot(k: usize) -> Marker {
        Self::ALL[k % Self::ALL.len()]
    }

    /// The outline in whole pixels for size `r` (px), the circle as a 16-gon (plotters polygons).
    pub(super) fn pixels(self, r: f64) -> Vec<(i32, i32)> {
        let outline = self.outline(r).unwrap_or_else(|| {
            (0..16)
                .map(|k| {
                    let t = std::f64::consts::PI * k as f64 / 8.0;
                    (r * t.cos(), r * t.sin())
                })
                .collect()
        });
        outline.iter().map(|&(x, y)| (x.round() as i32, y.round() as i32)).collect()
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::data::tests::sample_result;

    #[test]
    fn ticks() {
        assert_eq!(format_tick(-0.001, 2), "0.00");
        assert_eq!(tick_decimals(120.0), 0);
        assert_eq!(tick_decimals(0.5), 2);
        assert_eq!(tick_decimals(f64::NAN), 0);
    }

    #[test]
    fn slot_colours_are_unique() {
        let colors: Vec<_> = (0..1000).map(slot_color).collect();
        for (i, c) in colors.iter().enumerate() {
            assert!(!colors[i + 1..].contains(c), "colour of slot {i} repeats");
            assert_ne!(*c, UNPLOTTED, "slot {i} looks unplotted");
        }
        assert_eq!(hsv(0.0, 1.0, 1.0), (255, 0, 0));
        assert_eq!(hsv(240.0, 1.0, 1.0), (0, 0, 255));
    }

    #[test]
    fn colours_are_assigned_over_the_plotted_structures() {
        // Ten structures as the default run, every other one without valid particles: the five
        // plotted ones take the first five palette colours; the structures 0 and 8 (6-RUS:G6P4 and
        // 6-RRUU:G3P3 of the default run) no longer share a colour.
        let mut r = sample_result();
        let template = r.structures[0].clone();
        let invalid = template.particles[1].stage;
        r.structures = (0..10)
            .map(|s| {
                let mut run = template.clone();
                run.name = format!("S{s}");
                if s % 2 == 1 {
                    run.particles.iter_mut().for_each(|p| p.stage = invalid);
                }
                run
            })
            .collect();
        let styles = StructureStyles::new(&r);
        let plotted: Vec<usize> = (0..10).step_by(2).collect();
        let colors: Vec<_> = plotted.iter().map(|&s| styles.color(s)).collect();
        assert_eq!(colors, PALETTE[..5]);
        assert_eq!(styles.color(1), UNPLOTTED);
        assert_ne!(styles.color(0), styles.color(8));
        let markers: Vec<Marker> = plotted.iter().map(|&s| styles.marker(s)).collect();
        assert_eq!(markers, Marker::ALL[..5]);
    }
}
