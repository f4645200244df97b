//! Radar charts of selected designs (paper Fig. 6/7), hand-drawn SVG.

use std::f64::consts::PI;

use super::Drawn;
use super::render::{Anchor, Paint, SvgDoc, TextStyle, message_figure};
use super::style::{Marker, ObjectiveDisplay, format_number, hex, structure_color};
use crate::data::{SelectedDesign, SynthResult};

/// Canvas size (px).
const SIZE: (u32, u32) = (1120, 780);
/// Chart centre and outer radius (px).
const CENTER: (f64, f64) = (450.0, 440.0);
const RADIUS: f64 = 220.0;
/// Radius fraction of the worst value, so that polygons never collapse into the centre.
const INNER: f64 = 0.15;

/// One radar axis: an objective and its scale over the Pareto designs of all structures.
#[derive(Clone, Debug, PartialEq)]
pub(super) struct RadarAxis {
    /// Display form.
    pub display: ObjectiveDisplay,
    /// Best (smallest) and worst normalized value over the scale set.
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

/// The radar content: axes and the compared designs `(structure, particle)`, the chosen design
/// first.
#[derive(Clone, Debug, PartialEq)]
pub(super) struct RadarData {
    /// Axes in selection order.
    pub axes: Vec<RadarAxis>,
    /// Normalized values of each compared design on each axis.
    pub values: Vec<Vec<f64>>,
    /// Physical values (SI), same layout.
    pub phys: Vec<Vec<f64>>,
    /// Compared designs, the chosen one first.
    pub members: Vec<(usize, usize)>,
    /// Objective the comparison picks by, `None` = the compromise (nearest to the ideal point).
    pub criterion: Option<usize>,
}

/// `(normalized, physical)` of objective `name` for `member`, if reported.
fn value(result: &SynthResult, member: (usize, usize), name: &str) -> Option<(f64, f64)> {
    let run = result.structures.get(member.0)?;
    let p = run.particles.get(member.1)?;
    let k = run.objectives.iter().position(|o| o.name == name)?;
    Some((*p.norm.get(k)?, *p.phys.get(k)?))
}

/// Builds the axes from the design's selected objectives, scales them over the union of every
/// structure's Pareto set, and picks per other leg chain its Pareto design that is best in the
/// design's criterion (`best_<name>`) or nearest to the ideal point (otherwise). `None` if the
/// design does not exist.
pub(super) fn radar_data(result: &SynthResult, design: &SelectedDesign) -> Option<RadarData> {
    let run = result.structures.get(design.member.0)?;
    run.particles.get(design.member.1)?;
    let names: Vec<&str> =
        run.selected.iter().filter_map(|&k| run.objectives.get(k)).map(|o| o.name.as_str()).collect();
    let pool: Vec<(usize, usize)> = result
        .structures
        .iter()
        .enumerate()
        .flat_map(|(s, r)| r.pareto.iter().map(move |&i| (s, i)))
        .filter(|&m| names.iter().all(|n| value(result, m, n).is_some()))
        .collect();
    let mut axes = Vec::with_capacity(names.len());
    for (j, name) in names.iter().enumerate() {
        let meta = &run.objectives[run.selected[j]];
        let mut best = (f64::INFINITY, f64::NAN);
        let mut worst = (f64::NEG_INFINITY, f64::NAN);
        for &m in pool.iter().chain(std::iter::once(&design.member)) {
            let Some((n, p)) = value(result, m, name) else { continue };
            if n < best.0 {
                best = (n, p);
            }
            if n > worst.0 {
                worst = (n, p);
            }
        }
        axes.push(RadarAxis {
            display: ObjectiveDisplay::new(meta),
            best: best.0,
            worst: worst.0,
            best_phys: best.1,
            worst_phys: worst.1,
        });
    }
    let norms = |m: (usize, usize)| -> Vec<f64> {
        names.iter().map(|n| value(result, m, n).map_or(f64::NAN, |v| v.0)).collect()
    };
    // Squared distance to the ideal point with every axis scaled to [0, 1].
    let distance = |m: (usize, usize)| -> f64 {
        norms(m)
            .iter()
            .zip(&axes)
            .map(|(v, a)| if a.worst > a.best { ((v - a.best) / (a.worst - a.best)).powi(2) } else { 0.0 })
            .sum()
    };
    let criterion = design.label.strip_prefix("best_").and_then(|name| names.iter().position(|n| *n == name));
    let key = |m: (usize, usize)| -> (f64, f64) {
        let d = distance(m);
        match criterion {
            Some(c) => (norms(m)[c], d),
            None => (d, 0.0),
        }
    };
    let mut members = vec![design.member];
    let mut chains: Vec<&str> = vec![run.chain.as_str()];
    for r in &result.structures {
        if chains.contains(&r.chain.as_str()) {
            continue;
        }
        chains.push(r.chain.as_str());
        let best =
            pool.iter().copied().filter(|&(s, _)| result.structures[s].chain == r.chain).min_by(|&a, &b| {
                let (ka, kb) = (key(a), key(b));
                ka.0.total_cmp(&kb.0).then(ka.1.total_cmp(&kb.1)).then(a.cmp(&b))
            });
        members.extend(best);
    }
    let phys = members
        .iter()
        .map(|&m| names.iter().map(|n| value(result, m, n).map_or(f64::NAN, |v| v.1)).collect())
        .collect();
    let values = members.iter().map(|&m| norms(m)).collect();
    Some(RadarData { axes, values, phys, members, criterion })
}

/// Point at radius fraction `f` on axis `k` of `m` (first axis up, clockwise).
fn point(k: usize, m: usize, f: f64) -> (f64, f64) {
    let theta = -PI / 2.0 + 2.0 * PI * k as f64 / m as f64;
    (CENTER.0 + RADIUS * f * theta.cos(), CENTER.1 + RADIUS * f * theta.sin())
}

/// The radar figure of `design`; `None` if the design does not exist.
pub(super) fn draw(result: &SynthResult, design: &SelectedDesign) -> Option<Drawn> {
    let data = radar_data(result, design)?;
    let run = &result.structures[design.member.0];
    let stem = format!("radar_{}", super::file_label(&design.label));
    let title = format!("Radar chart: {} — {}", design.title, run.name);
    let criterion_text = match data.criterion {
        Some(c) => format!("best in {}", data.axes[c].display.label()),
        None => "nearest to the ideal point (objectives scaled to [0, 1], equal weights)".to_owned(),
    };
    let caption = format!(
        "Selected design “{}” ({}, thick outline) and, for comparison, the Pareto design of every \
         other leg chain that is {criterion_text}. One axis per optimized objective, scaled from the worst \
         (inner ring) to the best (outer ring) normalized value over all structures' Pareto designs: \
         best values are on the outside. Axis labels give the highlighted design's physical value and \
         the axis range; dashed outlines exceed a soft threshold.",
        design.title, run.name
    );
    let svg = if data.axes.is_empty() {
        message_figure(SIZE.0, SIZE.1, &title, "no optimized objectives")
    } else {
        plot(result, &data, &title, &criterion_text)
    };
    Some(Drawn { stem, title, caption, svg })
}

/// The chart.
fn plot(result: &SynthResult, data: &RadarData, title: &str, criterion: &str) -> String {
    let m = data.axes.len();
    let mut doc = SvgDoc::new(SIZE.0, SIZE.1);
    let cx = f64::from(SIZE.0) / 2.0;
    doc.text((cx, 34.0), &TextStyle::new(20.0, Anchor::Middle, "#000000").bold(true), title);
    doc.text((cx, 58.0), &TextStyle::new(14.0, Anchor::Middle, "#444444"), &format!("Compared: {criterion}"));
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
    // Polygons: comparisons first, the chosen design on top.
    for (d, &(s, i)) in data.members.iter().enumerate().rev() {
        let color = hex(structure_color(s));
        let chosen = d == 0;
        let vertices: Vec<(f64, f64)> =
            (0..m).map(|k| point(k, m, data.axes[k].radius(data.values[d][k]))).collect();
        let soft_ok = result.structures[s].particles[i].soft_ok(&result.structures[s].constraints);
        let mut paint = Paint::line(&color, if chosen { 3.5 } else { 2.0 })
            .with_fill(&color, if chosen { 0.18 } else { 0.05 });
        if !soft_ok {
            paint = paint.dashed("7 4");
        }
        doc.path(&vertices, m >= 3, &paint);
        for &v in &vertices {
            marker(&mut doc, v, Marker::of_structure(s), &color, if chosen { 5.0 } else { 3.5 });
        }
    }
    // Axis labels: description, the chosen design's value, the range.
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
        let value = axis.display.format(data.phys[0][k]);
        let range = format!(
            "worst {} · best {}",
            format_number(axis.display.value(axis.worst_phys)),
            format_number(axis.display.value(axis.best_phys))
        );
        let (label, color) = (axis.display.label(), hex(structure_color(data.members[0].0)));
        let lines: [(&str, f64, &str, bool); 3] =
            [(&label, 15.0, "#000000", true), (&value, 14.0, &color, true), (&range, 12.0, "#666666", false)];
        let height = 17.0 * 3.0;
        let top = if s < -0.3 {
            y - height + 6.0
        } else if s > 0.3 {
            y + 10.0
        } else {
            y - height / 2.0 + 12.0
        };
        for (l, (text, size, color, bold)) in lines.iter().enumerate() {
            doc.text((x, top + 17.0 * l as f64), &TextStyle::new(*size, anchor, color).bold(*bold), text);
        }
    }
    // Legend.
    let (lx, mut ly) = (860.0, 130.0);
    doc.text((lx, ly - 26.0), &TextStyle::new(15.0, Anchor::Start, "#000000").bold(true), "Structures");
    for (d, &(s, i)) in data.members.iter().enumerate() {
        let run = &result.structures[s];
        let color = hex(structure_color(s));
        let mut paint = Paint::line(&color, if d == 0 { 3.5 } else { 2.0 });
        let soft_ok = run.particles[i].soft_ok(&run.constraints);
        if !soft_ok {
            paint = paint.dashed("7 4");
        }
        doc.line((lx, ly - 5.0), (lx + 34.0, ly - 5.0), &paint);
        marker(&mut doc, (lx + 17.0, ly - 5.0), Marker::of_structure(s), &color, 4.5);
        let note = if d == 0 { " (selected)" } else { "" };
        let style = TextStyle::new(14.0, Anchor::Start, "#000000").bold(d == 0);
        doc.text((lx + 44.0, ly), &style, &format!("{}{note}", run.name));
        ly += 24.0;
    }
    ly += 10.0;
    for line in ["outer ring: best value", "inner ring: worst value", "(over all Pareto designs)"] {
        doc.text((lx, ly), &TextStyle::new(12.0, Anchor::Start, "#666666"), line);
        ly += 16.0;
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

    #[test]
    fn compares_the_best_design_of_every_other_chain_in_the_criterion() {
        let r = sample_result();
        let designs = select_designs(&r);
        // best_f1 is (1, 0) (6-RRRS); 6-RUS's Pareto set {0, 2} is best in f1 with particle 0.
        let data = radar_data(&r, &designs[1]).unwrap();
        assert_eq!(data.members, [(1, 0), (0, 0)]);
        assert_eq!(data.criterion, Some(0));
        // best_f3 is (0, 2); 6-RRRS's Pareto set {0, 1} is best in f3 with particle 1 (210).
        let data = radar_data(&r, &designs[2]).unwrap();
        assert_eq!(data.members, [(0, 2), (1, 1)]);
        assert_eq!(data.axes.len(), 3);
    }

    #[test]
    fn axes_are_scaled_best_outside_over_all_pareto_designs() {
        let r = sample_result();
        let data = radar_data(&r, &select_designs(&r)[1]).unwrap();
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
    fn compromise_picks_the_nearest_to_the_ideal_point_per_chain() {
        let r = sample_result();
        let designs = select_designs(&r);
        let data = radar_data(&r, &designs[0]).unwrap();
        assert_eq!(data.criterion, None);
        assert_eq!(data.members.len(), 2);
        let other = data.members[1];
        assert_ne!(r.structures[other.0].chain, r.structures[data.members[0].0].chain);
    }

    #[test]
    fn missing_design_gives_no_figure() {
        let r = sample_result();
        let d = SelectedDesign { label: "x".into(), title: "X".into(), member: (5, 0) };
        assert!(draw(&r, &d).is_none());
    }
}
