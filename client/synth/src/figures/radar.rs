//! Radar charts comparing the selected designs of the leg chains (paper Fig. 6/7), hand-drawn SVG:
//! one chart per kind of selection (the compromises, the best f1, …), one design per leg chain.

use std::f64::consts::PI;

use super::Drawn;
use super::render::{Anchor, Paint, SvgDoc, TextStyle, message_figure};
use super::style::{Marker, StructureStyles, hex};
use crate::data::{SelectedDesign, SynthResult, compromise_objectives};
use crate::units::{ObjectiveDisplay, format_number};

/// Candidate axes in drawing order (docs/interfaces.md §5): f1, f3, f4, f5, f6 and f2 unless it is
/// at its optimum for every compared design.
const AXES: [&str; 6] = ["f1", "f2", "f3", "f4", "f5", "f6"];

/// f2 counts as at its optimum of 180° within this distance (rad): the clamping angle is π
/// exactly when no joint qualifies and within rounding of π for straight legs.
pub(super) const F2_OPTIMUM_TOLERANCE: f64 = 1e-9;

/// Canvas width (px); the height grows with the number of compared designs.
const WIDTH: u32 = 1000;
/// Chart centre and outer radius (px).
const CENTER: (f64, f64) = (500.0, 390.0);
const RADIUS: f64 = 220.0;
/// Top of the value table (px) and its row height.
const TABLE_TOP: f64 = 730.0;
const ROW: f64 = 24.0;
/// Radius fraction of the worst value, so that polygons never collapse into the centre.
const INNER: f64 = 0.15;

/// One radar axis: an objective and its scale over the Pareto designs of all structures.
#[derive(Clone, Debug, PartialEq)]
pub(super) struct RadarAxis {
    /// Display form.
    pub display: ObjectiveDisplay,
    /// Best (smallest) normalized value over the scale set.
    pub best: f64,
    /// Worst normalized value.
    pub worst: f64,
    /// Physical values (SI) of the designs at the best and worst normalized value.
    pub best_phys: f64,
    /// See `best_phys`.
    pub worst_phys: f64,
}

impl RadarAxis {
    /// Radius fraction in `[INNER, 1]` of a normalized value: 1 = best, `INNER` = worst; 0 for a
    /// non-finite value.
    pub(super) fn radius(&self, norm: f64) -> f64 {
        if !norm.is_finite() {
            return 0.0;
        }
        let frac = if self.worst > self.best { (self.worst - norm) / (self.worst - self.best) } else { 1.0 };
        INNER + (1.0 - INNER) * frac.clamp(0.0, 1.0)
    }
}

/// Whether f2 is an axis, and why.
#[derive(Clone, Debug, PartialEq)]
pub(super) enum F2Axis {
    /// f2 is not reported by every compared design.
    NotReported,
    /// Left out: at 180° for every compared design.
    AtOptimum,
    /// Shown: below 180° for the listed designs (indices into [`RadarData::designs`]).
    Shown(Vec<usize>),
}

/// The radar content: axes and the compared designs.
#[derive(Clone, Debug, PartialEq)]
pub(super) struct RadarData {
    /// Axes in drawing order.
    pub axes: Vec<RadarAxis>,
    /// Normalized values of each compared design on each axis.
    pub values: Vec<Vec<f64>>,
    /// Physical values (SI), same layout.
    pub phys: Vec<Vec<f64>>,
    /// The compared designs, one per leg chain.
    pub designs: Vec<SelectedDesign>,
    /// The f2 rule's outcome.
    pub f2: F2Axis,
}

/// `(normalized, physical)` of objective `name` for `member`, if reported.
fn value(result: &SynthResult, member: (usize, usize), name: &str) -> Option<(f64, f64)> {
    let run = result.structures.get(member.0)?;
    let p = run.particles.get(member.1)?;
    let k = run.objective_index(name)?;
    Some((*p.norm.get(k)?, *p.phys.get(k)?))
}

/// The radar of `designs` (designs pointing nowhere are dropped): the [`AXES`] every compared
/// design reports, f2 only if one of them is below 180° by more than [`F2_OPTIMUM_TOLERANCE`];
/// each axis scaled over the union of every structure's Pareto set. `None` without a design.
pub(super) fn radar_data(result: &SynthResult, designs: &[&SelectedDesign]) -> Option<RadarData> {
    let designs: Vec<SelectedDesign> =
        designs.iter().filter(|d| exists(result, d.member)).map(|d| (*d).clone()).collect();
    if designs.is_empty() {
        return None;
    }
    let reported = |name: &str| designs.iter().all(|d| value(result, d.member, name).is_some());
    let below_optimum: Vec<usize> = (0..designs.len())
        .filter(|&k| {
            value(result, designs[k].member, "f2")
                .is_some_and(|(_, phys)| !(phys >= PI - F2_OPTIMUM_TOLERANCE))
        })
        .collect();
    let f2 = if !reported("f2") {
        F2Axis::NotReported
    } else if below_optimum.is_empty() {
        F2Axis::AtOptimum
    } else {
        F2Axis::Shown(below_optimum)
    };
    let names: Vec<&str> =
        AXES.into_iter().filter(|&n| reported(n) && (n != "f2" || matches!(f2, F2Axis::Shown(_)))).collect();
    let pool: Vec<(usize, usize)> = result
        .structures
        .iter()
        .enumerate()
        .flat_map(|(s, r)| r.pareto.iter().map(move |&i| (s, i)))
        .filter(|&m| names.iter().all(|n| value(result, m, n).is_some()))
        .chain(designs.iter().map(|d| d.member))
        .collect();
    let first = &result.structures[designs[0].member.0];
    let axes: Vec<RadarAxis> = names
        .iter()
        .filter_map(|name| {
            let meta = first.objectives.get(first.objective_index(name)?)?;
            let mut best = (f64::INFINITY, f64::NAN);
            let mut worst = (f64::NEG_INFINITY, f64::NAN);
            for &m in &pool {
                let Some((n, p)) = value(result, m, name) else { continue };
                if n < best.0 {
                    best = (n, p);
                }
                if n > worst.0 {
                    worst = (n, p);
                }
            }
            Some(RadarAxis {
                display: ObjectiveDisplay::new(meta),
                best: best.0,
                worst: worst.0,
                best_phys: best.1,
                worst_phys: worst.1,
            })
        })
        .collect();
    let names: Vec<&str> = axes.iter().map(|a| a.display.name.as_str()).collect();
    let table = |pick: fn((f64, f64)) -> f64| -> Vec<Vec<f64>> {
        designs
            .iter()
            .map(|d| names.iter().map(|n| value(result, d.member, n).map_or(f64::NAN, pick)).collect())
            .collect()
    };
    let (values, phys) = (table(|v| v.0), table(|v| v.1));
    Some(RadarData { axes, values, phys, designs, f2 })
}

/// Whether `member` is a particle of `result`.
fn exists(result: &SynthResult, (s, i): (usize, usize)) -> bool {
    result.structures.get(s).is_some_and(|r| i < r.particles.len())
}

/// What the designs of `kind` are, for titles and captions.
fn kind_text(result: &SynthResult, kind: &str) -> (String, String) {
    match kind.strip_prefix("best_") {
        Some(name) => (format!("best {name}"), format!("the chain's Pareto design with the best {name}")),
        None => {
            let weighed = compromise_objectives(result).join(" and ");
            (
                kind.to_owned(),
                format!(
                    "the chain's compromise: its Pareto design with the smallest equally weighted sum of \
                     {weighed}, each scaled to [0, 1] over the combined Pareto set"
                ),
            )
        }
    }
}

/// Point at radius fraction `f` on axis `k` of `m` (first axis up, clockwise).
fn point(k: usize, m: usize, f: f64) -> (f64, f64) {
    let theta = -PI / 2.0 + 2.0 * PI * k as f64 / m as f64;
    (CENTER.0 + RADIUS * f * theta.cos(), CENTER.1 + RADIUS * f * theta.sin())
}

/// The radar figure `radar_<kind>` of the designs of one kind (one per leg chain); `None` if none
/// of them exists.
pub(super) fn draw(
    result: &SynthResult,
    styles: &StructureStyles,
    kind: &str,
    designs: &[&SelectedDesign],
) -> Option<Drawn> {
    let data = radar_data(result, designs)?;
    let stem = format!("radar_{}", super::file_label(kind));
    let (short, long) = kind_text(result, kind);
    let title = format!("Radar chart: {short} of each leg chain");
    let f2_text = match &data.f2 {
        F2Axis::NotReported => String::new(),
        F2Axis::AtOptimum => {
            " f2 (clamping angle) is left out: it is at its optimum of 180° for every compared design."
                .to_owned()
        }
        F2Axis::Shown(below) => {
            let list: Vec<String> = below
                .iter()
                .map(|&k| {
                    let run = &result.structures[data.designs[k].member.0];
                    let angle = value(result, data.designs[k].member, "f2").map_or(f64::NAN, |v| v.1);
                    format!("{} ({:.1}°)", run.name, angle.to_degrees())
                })
                .collect();
            format!(
                " f2 (clamping angle) is an axis: it is below its optimum of 180° for {}.",
                list.join(", ")
            )
        }
    };
    let axes: Vec<&str> = data.axes.iter().map(|a| a.display.name.as_str()).collect();
    let caption = format!(
        "One design per leg chain: {long}. Axes {}, each scaled from the worst (inner ring) to the best \
         (outer ring) normalized value over all structures' Pareto designs, so best values are on the \
         outside; the labels give that range and the table the designs' physical values.{f2_text} Dashed \
         outlines and * mark designs that exceed a soft limit.",
        axes.join(", ")
    );
    let svg = if data.axes.is_empty() {
        message_figure(WIDTH, height(data.designs.len()), &title, "no objectives to compare")
    } else {
        plot(result, styles, &data, &title)
    };
    Some(Drawn { stem, title, caption, svg })
}

/// Canvas height for `n` compared designs.
fn height(n: usize) -> u32 {
    (TABLE_TOP + ROW * (n as f64 + 1.0) + 40.0) as u32
}

/// The chart and its value table.
fn plot(result: &SynthResult, styles: &StructureStyles, data: &RadarData, title: &str) -> String {
    let m = data.axes.len();
    let mut doc = SvgDoc::new(WIDTH, height(data.designs.len()));
    let cx = f64::from(WIDTH) / 2.0;
    doc.text((cx, 34.0), &TextStyle::new(20.0, Anchor::Middle, "#000000").bold(true), title);
    doc.text(
        (cx, 58.0),
        &TextStyle::new(14.0, Anchor::Middle, "#444444"),
        "outer ring: best value, inner ring: worst value over all Pareto designs",
    );
    // Grid: rings at the worst value, 1/3, 2/3 and the best; spokes.
    let grid = Paint::line("#D0D0D0", 1.0);
    for f in [INNER, INNER + (1.0 - INNER) / 3.0, INNER + 2.0 * (1.0 - INNER) / 3.0, 1.0] {
        if m >= 3 {
            let ring: Vec<(f64, f64)> = (0..m).map(|k| point(k, m, f)).collect();
            doc.path(&ring, true, &grid);
        } else {
            doc.circle(CENTER, RADIUS * f, &grid);
        }
    }
    for k in 0..m {
        doc.line(CENTER, point(k, m, 1.0), &Paint::line("#A0A0A0", 1.0));
    }
    let soft_ok = |d: &SelectedDesign| {
        let run = &result.structures[d.member.0];
        run.particles[d.member.1].soft_ok(&run.constraints)
    };
    let outline = |d: &SelectedDesign, color: &str| {
        let paint = Paint::line(color, 2.5);
        if soft_ok(d) { paint } else { paint.dashed("7 4") }
    };
    // Polygons in reverse order, so that the first chain is on top.
    for (k, d) in data.designs.iter().enumerate().rev() {
        let color = hex(styles.color(d.member.0));
        let vertices: Vec<(f64, f64)> =
            (0..m).map(|a| point(a, m, data.axes[a].radius(data.values[k][a]))).collect();
        doc.path(&vertices, m >= 3, &outline(d, &color).with_fill(&color, 0.07));
        for &v in &vertices {
            marker(&mut doc, v, styles.marker(d.member.0), &color, 4.0);
        }
    }
    // Axis labels: description with unit, the range.
    for (k, axis) in data.axes.iter().enumerate() {
        let theta = -PI / 2.0 + 2.0 * PI * k as f64 / m as f64;
        let (c, s) = (theta.cos(), theta.sin());
        let (x, y) = (CENTER.0 + (RADIUS + 18.0) * c, CENTER.1 + (RADIUS + 18.0) * s);
        let anchor = if c > 0.3 {
            Anchor::Start
        } else if c < -0.3 {
            Anchor::End
        } else {
            Anchor::Middle
        };
        let range = format!(
            "worst {} · best {}",
            format_number(axis.display.value(axis.worst_phys)),
            format_number(axis.display.value(axis.best_phys))
        );
        let lines: [(&str, f64, &str, bool); 2] =
            [(&axis.display.label_with_unit(), 15.0, "#000000", true), (&range, 12.0, "#666666", false)];
        let top = if s < -0.3 {
            y - 2.0 * 17.0 + 6.0
        } else if s > 0.3 {
            y + 10.0
        } else {
            y - 17.0 / 2.0 + 6.0
        };
        for (l, (text, size, color, bold)) in lines.iter().enumerate() {
            doc.text((x, top + 17.0 * l as f64), &TextStyle::new(*size, anchor, color).bold(*bold), text);
        }
    }
    // The value table, which is also the legend.
    let (x0, name_width) = (40.0, 280.0);
    let col = (f64::from(WIDTH) - 2.0 * x0 - name_width) / m as f64;
    let head = TextStyle::new(13.0, Anchor::End, "#000000").bold(true);
    doc.text(
        (x0, TABLE_TOP),
        &TextStyle::new(13.0, Anchor::Start, "#000000").bold(true),
        "leg chain — structure",
    );
    for (a, axis) in data.axes.iter().enumerate() {
        let unit =
            if axis.display.unit.is_empty() { String::new() } else { format!(" ({})", axis.display.unit) };
        doc.text(
            (x0 + name_width + col * (a as f64 + 1.0), TABLE_TOP),
            &head,
            &format!("{}{unit}", axis.display.name),
        );
    }
    doc.line((x0, TABLE_TOP + 6.0), (f64::from(WIDTH) - x0, TABLE_TOP + 6.0), &Paint::line("#999999", 1.0));
    for (k, d) in data.designs.iter().enumerate() {
        let y = TABLE_TOP + ROW * (k as f64 + 1.0);
        let color = hex(styles.color(d.member.0));
        doc.line((x0, y - 5.0), (x0 + 34.0, y - 5.0), &outline(d, &color));
        marker(&mut doc, (x0 + 17.0, y - 5.0), styles.marker(d.member.0), &color, 4.5);
        let run = &result.structures[d.member.0];
        let mark = if soft_ok(d) { "" } else { " *" };
        doc.text(
            (x0 + 44.0, y),
            &TextStyle::new(13.0, Anchor::Start, "#000000"),
            &format!("{} — {}{mark}", d.chain, run.name),
        );
        for (a, axis) in data.axes.iter().enumerate() {
            let v = format_number(axis.display.value(data.phys[k][a]));
            doc.text(
                (x0 + name_width + col * (a as f64 + 1.0), y),
                &TextStyle::new(13.0, Anchor::End, "#000000"),
                &v,
            );
        }
    }
    doc.finish()
}

/// A filled marker of `shape` at `c`.
fn marker(doc: &mut SvgDoc, c: (f64, f64), shape: Marker, color: &str, r: f64) {
    let paint = Paint::filled(color, 1.0);
    match shape.outline(r) {
        None => doc.circle(c, r, &paint),
        Some(outline) => {
            let pts: Vec<(f64, f64)> = outline.iter().map(|&(x, y)| (c.0 + x, c.1 + y)).collect();
            doc.path(&pts, true, &paint);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::data::select_designs;
    use crate::data::tests::sample_result;

    /// The sample with f2, f5 and f6 reported: f2 = π for every particle unless `bent`.
    fn with_paper_objectives(bent: Option<(usize, usize, f64)>) -> SynthResult {
        let mut r = sample_result();
        for (s, run) in r.structures.iter_mut().enumerate() {
            for (name, unit, max) in [("f2", "rad", true), ("f5", "Nm", false), ("f6", "rad/s", false)] {
                run.objectives.push(crate::data::ObjectiveMeta {
                    name: name.into(),
                    unit: unit.into(),
                    maximize: max,
                });
            }
            for (i, p) in run.particles.iter_mut().enumerate() {
                let f2 = match bent {
                    Some((bs, bi, angle)) if (bs, bi) == (s, i) => angle,
                    _ => PI,
                };
                p.norm.extend([1e3 * (PI - f2) / PI, 100.0 + i as f64, 200.0 + s as f64]);
                p.phys.extend([f2, 10.0 + i as f64, 1.0 + s as f64]);
            }
        }
        r
    }

    fn of_kind<'a>(designs: &'a [SelectedDesign], kind: &str) -> Vec<&'a SelectedDesign> {
        designs.iter().filter(|d| d.kind == kind).collect()
    }

    fn axis_names(data: &RadarData) -> Vec<&str> {
        data.axes.iter().map(|a| a.display.name.as_str()).collect()
    }

    #[test]
    fn compares_one_design_per_chain_on_the_paper_axes() {
        let r = with_paper_objectives(None);
        let designs = select_designs(&r);
        let data = radar_data(&r, &of_kind(&designs, "compromise")).unwrap();
        let chains: Vec<&str> = data.designs.iter().map(|d| d.chain.as_str()).collect();
        assert_eq!(chains, ["6-RUS", "6-RRRS"]);
        // f2 = 180° everywhere: left out, and the caption says so.
        assert_eq!(axis_names(&data), ["f1", "f3", "f4", "f5", "f6"]);
        assert_eq!(data.f2, F2Axis::AtOptimum);
        let drawn =
            draw(&r, &StructureStyles::new(&r), "compromise", &of_kind(&designs, "compromise")).unwrap();
        assert_eq!(drawn.stem, "radar_compromise");
        assert!(drawn.caption.contains("f2 (clamping angle) is left out"), "{}", drawn.caption);
        assert!(drawn.caption.contains("f3 and f4"));
    }

    #[test]
    fn f2_becomes_an_axis_when_a_compared_design_is_below_180_degrees() {
        // The 6-RRRS compromise is (1, 1) (see data::tests); bend its f2 to 150°.
        let r = with_paper_objectives(Some((1, 1, 150f64.to_radians())));
        let designs = select_designs(&r);
        let compromises = of_kind(&designs, "compromise");
        assert_eq!(compromises[1].member, (1, 1));
        let data = radar_data(&r, &compromises).unwrap();
        assert_eq!(axis_names(&data), ["f1", "f2", "f3", "f4", "f5", "f6"]);
        assert_eq!(data.f2, F2Axis::Shown(vec![1]));
        let drawn = draw(&r, &StructureStyles::new(&r), "compromise", &compromises).unwrap();
        assert!(drawn.caption.contains("6-RRRS:G6P4 (150.0°)"), "{}", drawn.caption);
        // A bent design that is not compared does not bring f2 in; a hair below π neither.
        let r = with_paper_objectives(Some((0, 3, 1.0)));
        assert_eq!(
            radar_data(&r, &of_kind(&select_designs(&r), "compromise")).unwrap().f2,
            F2Axis::AtOptimum
        );
        let r = with_paper_objectives(Some((1, 1, PI - 1e-12)));
        assert_eq!(
            radar_data(&r, &of_kind(&select_designs(&r), "compromise")).unwrap().f2,
            F2Axis::AtOptimum
        );
    }

    #[test]
    fn without_f2_and_f5_f6_the_axes_are_the_reported_ones() {
        let r = sample_result();
        let designs = select_designs(&r);
        let data = radar_data(&r, &of_kind(&designs, "best_f3")).unwrap();
        assert_eq!(axis_names(&data), ["f1", "f3", "f4"]);
        assert_eq!(data.f2, F2Axis::NotReported);
        let members: Vec<(usize, usize)> = data.designs.iter().map(|d| d.member).collect();
        assert_eq!(members, [(0, 2), (1, 1)]);
    }

    #[test]
    fn axes_are_scaled_best_outside_over_all_pareto_designs() {
        let r = sample_result();
        let designs = select_designs(&r);
        let data = radar_data(&r, &of_kind(&designs, "best_f1")).unwrap();
        // f1 over the Pareto designs {(0,0): 100, (0,2): 300, (1,0): 50, (1,1): 120}.
        let f1 = &data.axes[0];
        assert_eq!((f1.best, f1.worst), (50.0, 300.0));
        assert_eq!((f1.best_phys, f1.worst_phys), (0.5, 3.0));
        assert_eq!(f1.radius(50.0), 1.0);
        assert_eq!(f1.radius(300.0), INNER);
        assert!(f1.radius(100.0) > f1.radius(120.0));
        assert_eq!(f1.radius(f64::NAN), 0.0);
    }

    #[test]
    fn missing_designs_give_no_figure() {
        let r = sample_result();
        let d = SelectedDesign {
            label: "x".into(),
            kind: "compromise".into(),
            chain: "6-RUS".into(),
            title: "X".into(),
            member: (5, 0),
        };
        assert!(draw(&r, &StructureStyles::new(&r), "compromise", &[&d]).is_none());
    }
}
