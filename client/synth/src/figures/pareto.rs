//! Two-objective Pareto diagrams (paper Fig. 4).

use plotters::prelude::*;

use super::render::message_figure;
use super::style::{
    Marker, ObjectiveDisplay, SOFT_VIOLATION_OPACITY, format_tick, structure_color, tick_decimals,
};
use super::{Drawn, FigureError};
use crate::data::{StructureRun, SynthResult};

/// The objective pairs of the paper's Fig. 4 (a)–(d) plus the torque–speed pair.
pub(super) const PAIRS: [(&str, &str); 4] = [("f3", "f4"), ("f3", "f5"), ("f1", "f5"), ("f5", "f6")];

/// Canvas size (px).
const SIZE: (u32, u32) = (820, 620);
/// Marker size (px).
const MARKER_SIZE: f64 = 5.0;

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

/// Index of the objective `name` in `run`.
fn objective_index(run: &StructureRun, name: &str) -> Option<usize> {
    run.objectives.iter().position(|o| o.name == name)
}

/// The Pareto diagram of the objective pair `(x, y)`; `None` if no structure reports both.
pub(super) fn draw(
    result: &SynthResult,
    (x_name, y_name): (&str, &str),
) -> Result<Option<Drawn>, FigureError> {
    let Some((first, ix, iy)) = result
        .structures
        .iter()
        .find_map(|r| Some((r, objective_index(r, x_name)?, objective_index(r, y_name)?)))
    else {
        return Ok(None);
    };
    let (dx, dy) =
        (ObjectiveDisplay::new(&first.objectives[ix]), ObjectiveDisplay::new(&first.objectives[iy]));
    let mut series = Vec::new();
    let mut missing = 0;
    for (s, run) in result.structures.iter().enumerate() {
        let (Some(ix), Some(iy)) = (objective_index(run, x_name), objective_index(run, y_name)) else {
            continue;
        };
        let (front, m) = front_2d(run, ix, iy);
        missing += m;
        if !front.is_empty() {
            series.push((s, run.name.as_str(), front));
        }
    }
    let stem = format!("pareto_{x_name}_{y_name}");
    let title = format!("Pareto diagram: {} vs. {}", dx.label(), dy.label());
    let caption = caption(&dx, &dy, missing);
    let svg = if series.is_empty() {
        message_figure(SIZE.0, SIZE.1, &title, "no valid designs")
    } else {
        plot(&title, &dx, &dy, &series)
            .map_err(|message| FigureError::Draw { stem: stem.clone(), message })?
    };
    Ok(Some(Drawn { stem, title, caption, svg }))
}

/// How to read the diagram.
fn caption(dx: &ObjectiveDisplay, dy: &ObjectiveDisplay, missing: usize) -> String {
    let reversed: Vec<&str> = [dx, dy].iter().filter(|d| d.maximize).map(|d| d.name.as_str()).collect();
    let mut text = format!(
        "For every structure (one colour and marker each) the valid designs that are non-dominated \
         regarding {} and {} alone, compared in normalized objectives; axes show physical values. \
         Transparent markers exceed a soft threshold of the task. Good values are at the lower left",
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
    if missing > 0 {
        text.push_str(&format!(" {missing} valid designs without a physical value are not shown."));
    }
    text
}

/// Display value with the axis orientation: maximized objectives are negated (reversed axis).
fn plotted(d: &ObjectiveDisplay, si: f64) -> f64 {
    if d.maximize { -d.value(si) } else { d.value(si) }
}

/// Axis range of plotted values with a 6 % margin (a unit margin around a single value).
fn axis_range(values: impl Iterator<Item = f64>) -> (f64, f64) {
    let (lo, hi) = values.fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), v| (l.min(v), h.max(v)));
    if !(lo <= hi) {
        return (0.0, 1.0);
    }
    let span = hi - lo;
    let pad = if span > 0.0 { 0.06 * span } else { (0.1 * lo.abs()).max(1.0) };
    (lo - pad, hi + pad)
}

/// The marker outline in whole pixels, the circle as a 16-gon (legend entries).
fn marker_pixels(marker: Marker) -> Vec<(i32, i32)> {
    let outline = marker.outline(MARKER_SIZE).unwrap_or_else(|| {
        (0..16)
            .map(|k| {
                let t = std::f64::consts::PI * k as f64 / 8.0;
                (MARKER_SIZE * t.cos(), MARKER_SIZE * t.sin())
            })
            .collect()
    });
    outline.iter().map(|&(x, y)| (x.round() as i32, y.round() as i32)).collect()
}

/// The chart.
fn plot(
    title: &str,
    dx: &ObjectiveDisplay,
    dy: &ObjectiveDisplay,
    series: &[(usize, &str, Vec<ParetoPoint>)],
) -> Result<String, String> {
    let all = || series.iter().flat_map(|(_, _, f)| f.iter());
    let xr = axis_range(all().map(|p| plotted(dx, p.x)));
    let yr = axis_range(all().map(|p| plotted(dy, p.y)));
    let (x_dec, y_dec) = (tick_decimals(xr.1 - xr.0), tick_decimals(yr.1 - yr.0));
    let (sx, sy) = (if dx.maximize { -1.0 } else { 1.0 }, if dy.maximize { -1.0 } else { 1.0 });
    let x_fmt = move |v: &f64| format_tick(sx * v, x_dec);
    let y_fmt = move |v: &f64| format_tick(sy * v, y_dec);
    let axis_desc = |d: &ObjectiveDisplay| {
        let unit = if d.unit.is_empty() { String::new() } else { format!("{}, ", d.unit) };
        if d.maximize { format!("{} ({unit}reversed axis)", d.label()) } else { d.label_with_unit() }
    };
    let e = |e: DrawingAreaErrorKind<std::io::Error>| e.to_string();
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
        for (s, name, front) in series {
            let color = structure_color(*s);
            let (base, marker) = (RGBColor(color.0, color.1, color.2), Marker::of_structure(*s));
            // Soft violators first, so that the opaque markers stay on top.
            let ordered = front.iter().filter(|p| !p.soft_ok).chain(front.iter().filter(|p| p.soft_ok));
            let at = |p: &ParetoPoint| (plotted(dx, p.x), plotted(dy, p.y));
            let style =
                |p: &ParetoPoint| base.mix(if p.soft_ok { 1.0 } else { SOFT_VIOLATION_OPACITY }).filled();
            let r = MARKER_SIZE as u32;
            let anno = if marker == Marker::Circle {
                chart.draw_series(ordered.map(|p| EmptyElement::at(at(p)) + Circle::new((0, 0), r, style(p))))
            } else {
                let px = marker_pixels(marker);
                chart.draw_series(
                    ordered.map(|p| EmptyElement::at(at(p)) + Polygon::new(px.clone(), style(p))),
                )
            };
            anno.map_err(e)?
                .label(format!("{name} ({})", front.len()))
                .legend(move |c| EmptyElement::at(c) + Polygon::new(marker_pixels(marker), base.filled()));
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
        let drawn = draw(&r, ("f1", "f3")).unwrap().unwrap();
        assert!(drawn.caption.contains("1 valid designs without a physical value"));
        assert!(!drawn.svg.contains("NaN"));
    }

    #[test]
    fn reversed_axes_for_maximized_objectives() {
        let r = sample_result();
        let drawn = draw(&r, ("f1", "f3")).unwrap().unwrap();
        assert!(drawn.caption.contains("f1 and f3 are reversed"));
        assert!(drawn.svg.contains("reversed axis"));
        assert_eq!(plotted(&ObjectiveDisplay::new(&r.structures[0].objectives[1]), 0.05), -50.0);
        assert_eq!(plotted(&ObjectiveDisplay::new(&r.structures[0].objectives[2]), 4.0), 4.0);
    }

    #[test]
    fn unreported_pair_is_skipped() {
        assert!(draw(&sample_result(), ("f5", "f6")).unwrap().is_none());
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
    fn axis_range_handles_degenerate_input() {
        assert_eq!(axis_range([].into_iter()), (0.0, 1.0));
        assert_eq!(axis_range([5.0].into_iter()), (4.0, 6.0));
        let (lo, hi) = axis_range([0.0, 10.0].into_iter());
        assert!((lo + 0.6).abs() < 1e-12 && (hi - 10.6).abs() < 1e-12);
    }
}
