//! Two-objective Pareto diagrams (paper Fig. 4) with the task's soft limits, robust axis ranges
//! (outliers drawn as triangles at the edge) and, for f5–f6, lines of constant rated power.

use plotters::element::DashedPathElement;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use super::render::message_figure;
use super::style::{Marker, SOFT_VIOLATION_OPACITY, StructureStyles, format_tick, tick_decimals};
use super::{Drawn, FigureError};
use crate::data::{SoftLimit, StructureRun, SynthResult};
use crate::units::{ObjectiveDisplay, format_number};

/// The objective pairs of the paper's Fig. 4 (a)–(d) plus the torque–speed pair.
pub(super) const PAIRS: [(&str, &str); 4] = [("f3", "f4"), ("f3", "f5"), ("f1", "f5"), ("f5", "f6")];

/// The pair with lines of constant rated power f5·f6 (docs/model.md §5.8).
const POWER_PAIR: (&str, &str) = ("f5", "f6");

/// Canvas size (px).
const SIZE: (u32, u32) = (820, 620);
/// Marker size (px).
const MARKER_SIZE: f64 = 5.0;
/// Size of the edge triangles of clipped designs (px).
const EDGE_MARKER_SIZE: f64 = 7.0;
/// Fewest values for a robust axis range; below, the axis spans every value.
const MIN_ROBUST: usize = 8;
/// Tukey's far-out factor: values beyond `Q1 − k·IQR` or `Q3 + k·IQR` are clipped.
const FENCE_IQR: f64 = 3.0;
/// Axis margin beyond the plotted values, as a share of their span.
const PAD: f64 = 0.06;
/// Position of clipped designs beyond the robust range, as a share of the span (inside [`PAD`]).
const EDGE_OFFSET: f64 = 0.035;
/// A soft limit outside the robust range widens the axis by at most this share of the span;
/// further away it is only named in the caption.
const LIMIT_REACH: f64 = 0.5;
/// Most lines of constant rated power.
const MAX_POWER_LINES: usize = 6;
/// Colour of the soft-limit lines.
const LIMIT_COLOR: RGBColor = RGBColor(0xB0, 0x00, 0x20);
/// Colour of the lines of constant rated power.
const POWER_COLOR: RGBColor = RGBColor(0x80, 0x80, 0x80);

/// One plotted design.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) struct ParetoPoint {
    /// Particle index in its structure.
    pub particle: usize,
    /// Physical x value (SI).
    pub x: f64,
    /// Physical y value (SI).
    pub y: f64,
    /// Every soft limit holds.
    pub soft_ok: bool,
}

/// The plotted designs of one structure regarding objectives `(ix, iy)`: its valid particles
/// with finite physical values that no other such particle dominates in the two normalized
/// objectives (identical points once, first kept); also returns how many valid particles lack a
/// physical value.
pub(super) fn front_2d(run: &StructureRun, ix: usize, iy: usize) -> (Vec<ParetoPoint>, usize) {
    let mut missing = 0;
    let mut candidates = Vec::new();
    for (i, p) in run.particles.iter().enumerate() {
        let (Some(&nx), Some(&ny), Some(&x), Some(&y)) =
            (p.norm.get(ix), p.norm.get(iy), p.phys.get(ix), p.phys.get(iy))
        else {
            continue;
        };
        if !p.is_valid() || !nx.is_finite() || !ny.is_finite() {
            continue;
        }
        if !x.is_finite() || !y.is_finite() {
            missing += 1;
            continue;
        }
        candidates.push((i, [nx, ny], x, y));
    }
    let front = non_dominated_2d(&candidates.iter().map(|c| c.1).collect::<Vec<_>>())
        .into_iter()
        .map(|k| {
            let (i, _, x, y) = candidates[k];
            ParetoPoint { particle: i, x, y, soft_ok: run.particles[i].soft_ok(&run.constraints) }
        })
        .collect();
    (front, missing)
}

/// Indices (ascending) of the non-dominated finite 2-D points (minimization), identical points
/// once (the first): a sweep over the points sorted by x, `O(n log n)`.
fn non_dominated_2d(points: &[[f64; 2]]) -> Vec<usize> {
    let mut order: Vec<usize> = (0..points.len()).collect();
    order.sort_by(|&a, &b| {
        let (p, q) = (points[a], points[b]);
        p[0].total_cmp(&q[0]).then(p[1].total_cmp(&q[1])).then(a.cmp(&b))
    });
    let mut front = Vec::new();
    // Smallest y among the points with a smaller x than the current group.
    let mut best_y = f64::INFINITY;
    let mut g = 0;
    while g < order.len() {
        let x = points[order[g]][0];
        let y_min = points[order[g]][1];
        if y_min < best_y {
            // The group's first point at its minimal y; its identical copies are dropped and the
            // rest of the group has a larger y at the same x.
            front.push(order[g]);
        }
        best_y = best_y.min(y_min);
        while g < order.len() && points[order[g]][0] == x {
            g += 1;
        }
    }
    front.sort_unstable();
    front
}

/// One structure's plotted designs.
struct Series<'a> {
    /// Structure index.
    s: usize,
    /// Structure name.
    name: &'a str,
    /// Its 2-D front.
    front: Vec<ParetoPoint>,
}

/// One axis of a diagram in plotted coordinates (display units, negated for maximized
/// objectives so that good values are at the lower left).
#[derive(Clone, Debug, PartialEq)]
struct Axis {
    /// Display form of the objective.
    display: ObjectiveDisplay,
    /// Values in `[lo, hi]` are drawn where they are; others at the edge.
    fence: (f64, f64),
    /// The axis range (the fence plus the margin).
    range: (f64, f64),
    /// The soft limit in plotted coordinates, if it lies within the range.
    limit: Option<f64>,
    /// The soft limit of the task on this objective.
    soft: Option<SoftLimit>,
}

impl Axis {
    /// The axis of objective `display` for the plotted values, with the soft limit `soft`.
    fn new(display: ObjectiveDisplay, values: &[f64], soft: Option<SoftLimit>) -> Self {
        let (mut lo, mut hi) = robust_range(values).unwrap_or((0.0, 1.0));
        let reach = LIMIT_REACH * extent(lo, hi);
        let limit = soft.map(|l| plotted(&display, l.limit)).filter(|&v| v > lo - reach && v < hi + reach);
        if let Some(v) = limit {
            (lo, hi) = (lo.min(v), hi.max(v));
        }
        let pad = PAD * extent(lo, hi);
        Self { display, fence: (lo, hi), range: (lo - pad, hi + pad), limit, soft }
    }

    /// Where a plotted value is drawn and on which side it is clipped (−1 low, +1 high, 0 not).
    fn place(&self, v: f64) -> (f64, i8) {
        let offset = EDGE_OFFSET * extent(self.fence.0, self.fence.1);
        if v < self.fence.0 {
            ((self.fence.0 - offset).max(self.range.0), -1)
        } else if v > self.fence.1 {
            ((self.fence.1 + offset).min(self.range.1), 1)
        } else {
            (v, 0)
        }
    }

    /// `f3 ≥ 30 mm` for the soft limit.
    fn limit_text(&self) -> Option<String> {
        let soft = self.soft?;
        Some(format!(
            "{} {} {}",
            self.display.name,
            if soft.lower { "≥" } else { "≤" },
            self.display.format(soft.limit)
        ))
    }
}

/// The span `hi − lo`; for a single value the span whose margin [`PAD`] is a tenth of the value
/// (at least 1).
fn extent(lo: f64, hi: f64) -> f64 {
    if hi > lo { hi - lo } else { (0.1 * lo.abs()).max(1.0) / PAD }
}

/// The Pareto diagram of the objective pair `(x, y)`; `None` if no structure reports both.
pub(super) fn draw(
    result: &SynthResult,
    styles: &StructureStyles,
    (x_name, y_name): (&str, &str),
) -> Result<Option<Drawn>, FigureError> {
    let Some((first, ix, iy)) = result
        .structures
        .iter()
        .find_map(|r| Some((r, r.objective_index(x_name)?, r.objective_index(y_name)?)))
    else {
        return Ok(None);
    };
    let (dx, dy) =
        (ObjectiveDisplay::new(&first.objectives[ix]), ObjectiveDisplay::new(&first.objectives[iy]));
    let mut series = Vec::new();
    let mut missing = 0;
    for (s, run) in result.structures.iter().enumerate() {
        let (Some(ix), Some(iy)) = (run.objective_index(x_name), run.objective_index(y_name)) else {
            continue;
        };
        let (front, m) = front_2d(run, ix, iy);
        missing += m;
        if !front.is_empty() {
            series.push(Series { s, name: run.name.as_str(), front });
        }
    }
    let stem = format!("pareto_{x_name}_{y_name}");
    let title = format!("Pareto diagram: {} vs. {}", dx.label(), dy.label());
    let all = || series.iter().flat_map(|ser| ser.front.iter());
    let xs: Vec<f64> = all().map(|p| plotted(&dx, p.x)).collect();
    let ys: Vec<f64> = all().map(|p| plotted(&dy, p.y)).collect();
    let ax = Axis::new(dx, &xs, first.soft_limit(x_name));
    let ay = Axis::new(dy, &ys, first.soft_limit(y_name));
    let power = ((x_name, y_name) == POWER_PAIR).then(|| power_lines(&ax, &ay, &xs, &ys));
    let clipped = xs.iter().zip(&ys).filter(|&(&x, &y)| ax.place(x).1 != 0 || ay.place(y).1 != 0).count();
    let powers: Vec<f64> = all().map(|p| p.x * p.y).collect();
    let caption =
        caption(&ax, &ay, missing, clipped, power.as_ref().map(|l| (l.as_slice(), powers.as_slice())));
    let svg = if series.is_empty() {
        message_figure(SIZE.0, SIZE.1, &title, "no valid designs")
    } else {
        plot(&title, &ax, &ay, styles, &series, power.as_deref().unwrap_or(&[]))
            .map_err(|message| FigureError::Draw { stem: stem.clone(), message })?
    };
    Ok(Some(Drawn { stem, title, caption, svg }))
}

/// How to read the diagram.
fn caption(
    ax: &Axis,
    ay: &Axis,
    missing: usize,
    clipped: usize,
    power: Option<(&[PowerLine], &[f64])>,
) -> String {
    let (dx, dy) = (&ax.display, &ay.display);
    let reversed: Vec<&str> = [dx, dy].iter().filter(|d| d.maximize).map(|d| d.name.as_str()).collect();
    let mut text = format!(
        "For every structure (one colour and marker each) the valid designs that are non-dominated \
         regarding {} and {} alone, compared in normalized objectives; axes show physical values. \
         Good values are at the lower left",
        dx.name, dy.name
    );
    match reversed.as_slice() {
        [] => text.push('.'),
        [one] => text.push_str(&format!(
            ": the axis of the maximized {one} is reversed (larger values toward the origin)."
        )),
        _ => text.push_str(&format!(
            ": the axes of the maximized {} are reversed (larger values toward the origin).",
            reversed.join(" and ")
        )),
    }
    let (shown, outside): (Vec<&Axis>, Vec<&Axis>) =
        [ax, ay].into_iter().filter(|a| a.soft.is_some()).partition(|a| a.limit.is_some());
    let names = |axes: &[&Axis]| axes.iter().filter_map(|a| a.limit_text()).collect::<Vec<_>>().join(" and ");
    if !shown.is_empty() {
        let plural = if shown.len() > 1 { "s" } else { "" };
        text.push_str(&format!(" Dashed red: the task's soft limit{plural} {}.", names(&shown)));
    }
    if !outside.is_empty() {
        let (plural, verb) = if outside.len() > 1 { ("s", "lie") } else { ("", "lies") };
        text.push_str(&format!(
            " The soft limit{plural} {} {verb} outside the plotted range.",
            names(&outside)
        ));
    }
    text.push_str(" Transparent markers exceed a soft limit of the task.");
    if let Some((lines, powers)) = power {
        if !lines.is_empty() {
            let levels: Vec<String> = lines.iter().map(|l| power_label(l.watts)).collect();
            text.push_str(&format!(" Grey curves: constant rated power f5·f6 of {} W.", levels.join(", ")));
        }
        if let Some((lo, median, hi)) = spread(powers) {
            text.push_str(&format!(
                " Rated power of the plotted designs: {}–{} W (median {} W).",
                format_number(lo),
                format_number(hi),
                format_number(median)
            ));
        }
    }
    if clipped > 0 {
        text.push_str(&format!(
            " {clipped} designs far outside the bulk (beyond {FENCE_IQR} interquartile ranges) are drawn \
             as outlined triangles at the edge, pointing to where they lie."
        ));
    }
    if missing > 0 {
        text.push_str(&format!(" {missing} valid designs without a physical value are not shown."));
    }
    text
}

/// A power level (1, 2.5, 5 × 10^k W) without trailing zeros: `50`, `2.5`, `0.25`.
fn power_label(watts: f64) -> String {
    let s = format_number(watts);
    if s.contains('.') && !s.contains('e') {
        s.trim_end_matches('0').trim_end_matches('.').to_owned()
    } else {
        s
    }
}

/// Smallest, median and largest of `values`; `None` if empty.
fn spread(values: &[f64]) -> Option<(f64, f64, f64)> {
    let mut v: Vec<f64> = values.iter().copied().filter(|x| x.is_finite()).collect();
    v.sort_by(f64::total_cmp);
    let n = v.len();
    let median = match n {
        0 => return None,
        _ if n % 2 == 1 => v[n / 2],
        _ => 0.5 * (v[n / 2 - 1] + v[n / 2]),
    };
    Some((v[0], median, v[n - 1]))
}

/// Display value with the axis orientation: maximized objectives are negated (reversed axis).
fn plotted(d: &ObjectiveDisplay, si: f64) -> f64 {
    if d.maximize { -d.value(si) } else { d.value(si) }
}

/// The `q`-quantile (linear interpolation) of sorted values.
fn quantile(sorted: &[f64], q: f64) -> f64 {
    let h = q * (sorted.len() - 1) as f64;
    let (k, f) = (h.floor() as usize, h - h.floor());
    match sorted.get(k + 1) {
        Some(&next) => sorted[k] + f * (next - sorted[k]),
        None => sorted[k],
    }
}

/// The range of the finite values that are drawn in place: Tukey's far-out fences
/// `[Q1 − 3·IQR, Q3 + 3·IQR]` limited to the values; every value for fewer than [`MIN_ROBUST`]
/// values or without spread between the quartiles. `None` without a finite value.
fn robust_range(values: &[f64]) -> Option<(f64, f64)> {
    let mut v: Vec<f64> = values.iter().copied().filter(|x| x.is_finite()).collect();
    v.sort_by(f64::total_cmp);
    let (&min, &max) = (v.first()?, v.last()?);
    if v.len() < MIN_ROBUST {
        return Some((min, max));
    }
    let (q1, q3) = (quantile(&v, 0.25), quantile(&v, 0.75));
    let iqr = q3 - q1;
    if !(iqr > 0.0) {
        return Some((min, max));
    }
    Some((min.max(q1 - FENCE_IQR * iqr), max.min(q3 + FENCE_IQR * iqr)))
}

/// A line of constant rated power in plotted coordinates.
#[derive(Clone, Debug, PartialEq)]
struct PowerLine {
    /// Rated power (W).
    watts: f64,
    /// The line inside the axis ranges, left to right.
    points: Vec<(f64, f64)>,
}

/// Lines of constant rated power `f5·f6` for the axes `ax` (f5) and `ay` (f6): levels of the
/// series 1, 2.5, 5 × 10^k W between half the smallest and twice the largest rated power of the
/// plotted designs (every other level if there are more than [`MAX_POWER_LINES`]), each the
/// hyperbola `y = P·c / x` (c = the display factors) where it crosses the plot.
fn power_lines(ax: &Axis, ay: &Axis, xs: &[f64], ys: &[f64]) -> Vec<PowerLine> {
    let scale = ax.display.factor * ay.display.factor;
    let powers: Vec<f64> =
        xs.iter().zip(ys).map(|(x, y)| x * y / scale).filter(|p| p.is_finite() && *p > 0.0).collect();
    let Some((lo, _, hi)) = spread(&powers) else { return Vec::new() };
    let (lo, hi) = (lo / 2.0, hi * 2.0);
    let mut levels = Vec::new();
    let mut decade = 10f64.powf(lo.log10().floor());
    while decade <= hi {
        for m in [1.0, 2.5, 5.0] {
            let p = m * decade;
            if p >= lo && p <= hi {
                levels.push(p);
            }
        }
        decade *= 10.0;
    }
    if levels.len() > MAX_POWER_LINES {
        levels = levels.into_iter().skip(1).step_by(2).collect();
    }
    let ((x_lo, x_hi), (y_lo, y_hi)) = (ax.range, ay.range);
    levels
        .into_iter()
        .filter_map(|watts| {
            let c = watts * scale;
            let start = x_lo.max(c / y_hi).max(f64::MIN_POSITIVE);
            let end = if y_lo > 0.0 { x_hi.min(c / y_lo) } else { x_hi };
            (y_hi > 0.0 && start < end).then(|| {
                let n = 48;
                let points = (0..=n)
                    .map(|k| {
                        let x = start * (end / start).powf(k as f64 / n as f64);
                        (x, (c / x).clamp(y_lo, y_hi))
                    })
                    .collect();
                PowerLine { watts, points }
            })
        })
        .collect()
}

/// A triangle pointing in the pixel direction `(dx, dy)` (each −1, 0 or 1).
fn edge_triangle(dx: i8, dy: i8) -> Vec<(i32, i32)> {
    let r = EDGE_MARKER_SIZE;
    let (ux, uy) = (f64::from(dx), f64::from(dy));
    let norm = ux.hypot(uy);
    let (ux, uy) = (ux / norm, uy / norm);
    let (px, py) = (-uy, ux);
    [(r, 0.0), (-0.6 * r, 0.8 * r), (-0.6 * r, -0.8 * r)]
        .iter()
        .map(|&(a, b)| ((a * ux + b * px).round() as i32, (a * uy + b * py).round() as i32))
        .collect()
}

/// The chart.
fn plot(
    title: &str,
    ax: &Axis,
    ay: &Axis,
    styles: &StructureStyles,
    series: &[Series<'_>],
    power: &[PowerLine],
) -> Result<String, String> {
    let (dx, dy) = (&ax.display, &ay.display);
    let (xr, yr) = (ax.range, ay.range);
    let (x_dec, y_dec) = (tick_decimals(xr.1 - xr.0), tick_decimals(yr.1 - yr.0));
    let (sx, sy) = (if dx.maximize { -1.0 } else { 1.0 }, if dy.maximize { -1.0 } else { 1.0 });
    let x_fmt = move |v: &f64| format_tick(sx * v, x_dec);
    let y_fmt = move |v: &f64| format_tick(sy * v, y_dec);
    let axis_desc = |d: &ObjectiveDisplay| {
        let unit = if d.unit.is_empty() { String::new() } else { format!("{}, ", d.unit) };
        if d.maximize { format!("{} ({unit}reversed axis)", d.label()) } else { d.label_with_unit() }
    };
    let e = |e: DrawingAreaErrorKind<std::io::Error>| e.to_string();
    let note = |anchor: Pos| TextStyle::from(("sans-serif", 13).into_font()).pos(anchor);
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, SIZE).into_drawing_area();
        root.fill(&WHITE).map_err(e)?;
        let mut chart = ChartBuilder::on(&root)
            .caption(title, ("sans-serif", 22))
            .margin(18)
            .x_label_area_size(58)
            .y_label_area_size(78)
            .build_cartesian_2d(xr.0..xr.1, yr.0..yr.1)
            .map_err(e)?;
        chart
            .configure_mesh()
            .x_desc(axis_desc(dx))
            .y_desc(axis_desc(dy))
            .x_label_formatter(&x_fmt)
            .y_label_formatter(&y_fmt)
            .x_labels(9)
            .y_labels(9)
            .label_style(("sans-serif", 15))
            .axis_desc_style(("sans-serif", 17))
            .bold_line_style(RGBColor(225, 225, 225))
            .max_light_lines(0)
            .draw()
            .map_err(e)?;
        // Lines of constant rated power, labelled at their upper left end (above it: the curves
        // fall to the right).
        for line in power {
            chart
                .draw_series(std::iter::once(PathElement::new(
                    line.points.clone(),
                    POWER_COLOR.stroke_width(1),
                )))
                .map_err(e)?;
            let label = format!("{} W", power_label(line.watts));
            // Below the top edge when the curve enters there.
            let at_top = line.points[0].1 >= yr.1 - 0.05 * (yr.1 - yr.0);
            let (v, offset) = if at_top { (VPos::Top, (10, 3)) } else { (VPos::Bottom, (6, -3)) };
            let style = note(Pos::new(HPos::Left, v)).color(&POWER_COLOR);
            chart
                .draw_series(std::iter::once(
                    EmptyElement::at(line.points[0]) + Text::new(label, offset, style),
                ))
                .map_err(e)?;
        }
        // Soft limits: a vertical line for x, a horizontal one for y, labelled at the lower left
        // (the corner the fronts leave free).
        let limit_style = note(Pos::new(HPos::Left, VPos::Bottom)).color(&LIMIT_COLOR);
        if let (Some(v), Some(text)) = (ax.limit, ax.limit_text()) {
            let line = vec![(v, yr.0), (v, yr.1)];
            chart
                .draw_series(std::iter::once(DashedPathElement::new(line, 8, 5, LIMIT_COLOR.stroke_width(2))))
                .map_err(e)?;
            // Left of a line in the right part of the plot, so that the label stays inside.
            let (style, dx) = if v > xr.0 + 0.6 * (xr.1 - xr.0) {
                (note(Pos::new(HPos::Right, VPos::Bottom)).color(&LIMIT_COLOR), -5)
            } else {
                (limit_style.clone(), 5)
            };
            chart
                .draw_series(std::iter::once(EmptyElement::at((v, yr.0)) + Text::new(text, (dx, -6), style)))
                .map_err(e)?;
        }
        if let (Some(v), Some(text)) = (ay.limit, ay.limit_text()) {
            let line = vec![(xr.0, v), (xr.1, v)];
            chart
                .draw_series(std::iter::once(DashedPathElement::new(line, 8, 5, LIMIT_COLOR.stroke_width(2))))
                .map_err(e)?;
            chart
                .draw_series(std::iter::once(
                    EmptyElement::at((xr.0, v)) + Text::new(text, (6, -5), limit_style),
                ))
                .map_err(e)?;
        }
        for ser in series {
            let color = styles.color(ser.s);
            let (base, marker) = (RGBColor(color.0, color.1, color.2), styles.marker(ser.s));
            let style =
                |p: &ParetoPoint| base.mix(if p.soft_ok { 1.0 } else { SOFT_VIOLATION_OPACITY }).filled();
            let at = |p: &ParetoPoint| {
                let ((x, cx), (y, cy)) = (ax.place(plotted(dx, p.x)), ay.place(plotted(dy, p.y)));
                ((x, y), (cx, cy))
            };
            // Soft violators first, so that the opaque markers stay on top.
            let ordered =
                || ser.front.iter().filter(|p| !p.soft_ok).chain(ser.front.iter().filter(|p| p.soft_ok));
            let inside = || ordered().filter(|p| at(p).1 == (0, 0));
            let r = MARKER_SIZE as u32;
            let anno = if marker == Marker::Circle {
                chart.draw_series(
                    inside().map(|p| EmptyElement::at(at(p).0) + Circle::new((0, 0), r, style(p))),
                )
            } else {
                let px = marker.pixels(MARKER_SIZE);
                chart.draw_series(
                    inside().map(|p| EmptyElement::at(at(p).0) + Polygon::new(px.clone(), style(p))),
                )
            };
            anno.map_err(e)?.label(format!("{} ({})", ser.name, ser.front.len())).legend(move |c| {
                EmptyElement::at(c) + Polygon::new(marker.pixels(MARKER_SIZE), base.filled())
            });
            // Clipped designs: outlined triangles at the edge, pointing outward (pixel y is down,
            // so a value clipped high on the y axis points up).
            for p in ordered() {
                let (pos, (cx, cy)) = at(p);
                if (cx, cy) == (0, 0) {
                    continue;
                }
                let (tx, ty) = if cx != 0 { (cx, 0) } else { (0, -cy) };
                let outline = edge_triangle(tx, ty);
                let mut closed = outline.clone();
                closed.push(outline[0]);
                chart
                    .draw_series(std::iter::once(
                        EmptyElement::at(pos)
                            + Polygon::new(outline, style(p))
                            + PathElement::new(closed, BLACK.stroke_width(1)),
                    ))
                    .map_err(e)?;
            }
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperRight)
            .background_style(WHITE.mix(0.85))
            .border_style(RGBColor(160, 160, 160))
            .label_font(("sans-serif", 15))
            .draw()
            .map_err(e)?;
        root.present().map_err(e)?;
    }
    Ok(svg)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::data::tests::sample_result;

    fn styles() -> StructureStyles {
        StructureStyles::new(&sample_result())
    }

    #[test]
    fn front_keeps_only_pairwise_non_dominated_valid_designs() {
        let r = sample_result();
        // Structure 0, objectives f1 (0) and f3 (1): norms (100, 200), invalid, (300, 100),
        // (400, 300); the last is dominated by the first.
        let (front, missing) = front_2d(&r.structures[0], 0, 1);
        let ids: Vec<usize> = front.iter().map(|p| p.particle).collect();
        assert_eq!(ids, [0, 2]);
        assert_eq!(missing, 0);
        assert!(front[0].soft_ok && !front[1].soft_ok);
        assert_eq!(front[1].x, 3.0);
    }

    #[test]
    fn nan_physical_values_are_skipped_and_counted() {
        let mut r = sample_result();
        r.structures[0].particles[0].phys[0] = f64::NAN;
        let (front, missing) = front_2d(&r.structures[0], 0, 1);
        let ids: Vec<usize> = front.iter().map(|p| p.particle).collect();
        // Particle 3 stays dominated by particle 2.
        assert_eq!(ids, [2]);
        assert_eq!(missing, 1);
        let drawn = draw(&r, &styles(), ("f1", "f3")).unwrap().unwrap();
        assert!(drawn.caption.contains("1 valid designs without a physical value"));
        assert!(!drawn.svg.contains("NaN"));
    }

    #[test]
    fn reversed_axes_for_maximized_objectives() {
        let r = sample_result();
        let drawn = draw(&r, &styles(), ("f1", "f3")).unwrap().unwrap();
        assert!(drawn.caption.contains("f1 and f3 are reversed"));
        assert!(drawn.svg.contains("reversed axis"));
        assert_eq!(plotted(&ObjectiveDisplay::new(&r.structures[0].objectives[1]), 0.05), -50.0);
        assert_eq!(plotted(&ObjectiveDisplay::new(&r.structures[0].objectives[2]), 4.0), 4.0);
    }

    #[test]
    fn unreported_pair_is_skipped() {
        assert!(draw(&sample_result(), &styles(), ("f5", "f6")).unwrap().is_none());
    }

    #[test]
    fn sweep_matches_the_pairwise_definition() {
        let mut rng = prfit_core::math::SplitMix64::new(7);
        let points: Vec<[f64; 2]> =
            (0..300).map(|_| [(rng.next_f64() * 20.0).floor(), (rng.next_f64() * 20.0).floor()]).collect();
        let mut expected: Vec<usize> = Vec::new();
        for k in prfit_core::pareto::non_dominated(&points) {
            if !expected.iter().any(|&j| points[j] == points[k]) {
                expected.push(k);
            }
        }
        assert!(expected.len() > 1);
        assert_eq!(non_dominated_2d(&points), expected);
    }

    #[test]
    fn robust_range_clips_far_outliers_only() {
        assert_eq!(robust_range(&[]), None);
        assert_eq!(robust_range(&[5.0, f64::NAN]), Some((5.0, 5.0)));
        // Few values: every value is in range.
        assert_eq!(robust_range(&[1.0, 2.0, 100.0]), Some((1.0, 100.0)));
        // 1..=10 and 80: Q1 = 3.5, Q3 = 8.5, IQR = 5; the upper fence 23.5 clips 80.
        let mut v: Vec<f64> = (1..=10).map(f64::from).collect();
        v.push(80.0);
        assert_eq!(robust_range(&v), Some((1.0, 23.5)));
        // Without an outlier the range is the data's.
        v.pop();
        assert_eq!(robust_range(&v), Some((1.0, 10.0)));
        // No spread between the quartiles: the full range.
        let flat = [3.0, 3.0, 3.0, 3.0, 3.0, 3.0, 3.0, 3.0, 9.0];
        assert_eq!(robust_range(&flat), Some((3.0, 9.0)));
    }

    /// The display of objective `name` of the sample (`f5`, `f6` added as Nm and rad/s).
    fn display(name: &str, unit: &str, maximize: bool) -> ObjectiveDisplay {
        ObjectiveDisplay::new(&crate::data::ObjectiveMeta { name: name.into(), unit: unit.into(), maximize })
    }

    #[test]
    fn axis_places_outliers_at_the_edge_and_keeps_near_limits() {
        let mut v: Vec<f64> = (1..=10).map(f64::from).collect();
        v.push(80.0);
        let soft = Some(SoftLimit { limit: 30.0, lower: false });
        let a = Axis::new(display("f5", "Nm", false), &v, soft);
        // The limit 30 lies within half a span (22.5 · 0.5) of the fence 23.5: the axis reaches it.
        assert_eq!((a.fence, a.limit), ((1.0, 30.0), Some(30.0)));
        let (x, side) = a.place(80.0);
        assert_eq!(side, 1);
        assert!(x > 30.0 && x < a.range.1);
        assert_eq!(a.place(5.0), (5.0, 0));
        assert_eq!(a.limit_text().unwrap(), "f5 ≤ 30.0 Nm");
        // A far limit leaves the range alone.
        let far = Axis::new(display("f5", "Nm", false), &v, Some(SoftLimit { limit: 500.0, lower: false }));
        assert_eq!((far.fence, far.limit), ((1.0, 23.5), None));
        // A lower limit on a maximized objective in mm: f3 ≥ 30 mm at plotted −30.
        let f3 = Axis::new(
            display("f3", "m", true),
            &[-50.0, -35.0],
            Some(SoftLimit { limit: 0.03, lower: true }),
        );
        assert_eq!(f3.limit, Some(-30.0));
        assert_eq!(f3.limit_text().unwrap(), "f3 ≥ 30.0 mm");
    }

    #[test]
    fn power_lines_cross_the_plot_at_constant_product() {
        let (xs, ys) = ([10.0, 20.0, 40.0], [5.0, 2.5, 1.2]);
        let ax = Axis::new(display("f5", "Nm", false), &xs, None);
        let ay = Axis::new(display("f6", "rad/s", false), &ys, None);
        let lines = power_lines(&ax, &ay, &xs, &ys);
        let watts: Vec<f64> = lines.iter().map(|l| l.watts).collect();
        // Rated powers 50, 50, 48 W: levels between 24 and 100 W.
        assert_eq!(watts, [25.0, 50.0, 100.0]);
        for line in &lines {
            for &(x, y) in &line.points {
                assert!(x >= ax.range.0 && x <= ax.range.1 && y >= ay.range.0 && y <= ay.range.1);
                assert!((x * y - line.watts).abs() < 1e-9 * line.watts, "{x} · {y}");
            }
        }
        assert_eq!(spread(&[50.0, 48.0, 50.0]), Some((48.0, 50.0, 50.0)));
        assert_eq!(
            [power_label(50.0), power_label(2.5), power_label(0.25), power_label(100.0)],
            ["50", "2.5", "0.25", "100"]
        );
    }

    #[test]
    fn edge_triangles_point_outward() {
        let right = edge_triangle(1, 0);
        assert_eq!(right[0], (7, 0));
        let up = edge_triangle(0, -1);
        assert_eq!(up[0], (0, -7));
    }
}
