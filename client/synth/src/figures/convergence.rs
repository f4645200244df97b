//! `figures/convergence.svg` (docs/interfaces.md §5 “Additions”): per structure and iteration the
//! valid particles so far and the hypervolume of its f3–f4 front ([`crate::convergence`]).

use plotters::coord::Shift;
use plotters::prelude::*;

use super::render::message_figure;
use super::style::{StructureStyles, format_tick, tick_decimals};
use super::{Drawn, FigureError};
use crate::convergence::{Convergence, MOVING_THRESHOLD, REFERENCE, WINDOW_FRACTION, convergence, describe};
use crate::data::SynthResult;

/// Canvas size (px).
const SIZE: (u32, u32) = (1400, 600);
/// Marker size in the legend and at the line ends (px).
const LEGEND_MARKER: f64 = 4.5;
/// Stem of the figure.
pub(super) const STEM: &str = "convergence";

/// The convergence figure; `None` for a run without structures.
pub(super) fn draw(result: &SynthResult, styles: &StructureStyles) -> Result<Option<Drawn>, FigureError> {
    if result.structures.is_empty() {
        return Ok(None);
    }
    let data: Vec<Convergence> = result.structures.iter().map(convergence).collect();
    let plotted: Vec<usize> =
        (0..data.len()).filter(|&s| data[s].valid_so_far.last().is_some_and(|&v| v > 0)).collect();
    let title = "Convergence: valid particles and f3–f4 hypervolume per iteration".to_owned();
    let without: Vec<&str> = (0..data.len())
        .filter(|s| !plotted.contains(s))
        .map(|s| result.structures[s].name.as_str())
        .collect();
    let mut caption = format!(
        "Left: valid particles evaluated so far, per structure and iteration (0 = initial swarm). Right: \
         hypervolume of the structure's f3–f4 front of those particles in normalized objectives, reference \
         point (f3, f4) = ({}, {}), as the dominated share of [0, {}] × [0, {}] (larger is better). A front \
         is still moving when its hypervolume grew by more than {} % over the last {} % of the iterations \
         (grey band); the legend says which.",
        REFERENCE[0],
        REFERENCE[1],
        REFERENCE[0],
        REFERENCE[1],
        100.0 * MOVING_THRESHOLD,
        100.0 * WINDOW_FRACTION
    );
    if !without.is_empty() {
        caption.push_str(&format!(" Without valid particles (not drawn): {}.", without.join(", ")));
    }
    let svg = if plotted.is_empty() {
        message_figure(SIZE.0, SIZE.1, &title, "no valid designs")
    } else {
        plot(result, styles, &data, &plotted, &title)
            .map_err(|message| FigureError::Draw { stem: STEM.to_owned(), message })?
    };
    Ok(Some(Drawn { stem: STEM.to_owned(), title, caption, svg }))
}

type Area<'a> = DrawingArea<SVGBackend<'a>, Shift>;

/// The two panels.
fn plot(
    result: &SynthResult,
    styles: &StructureStyles,
    data: &[Convergence],
    plotted: &[usize],
    title: &str,
) -> Result<String, String> {
    let e = |e: DrawingAreaErrorKind<std::io::Error>| e.to_string();
    let last = plotted.iter().map(|&s| data[s].valid_so_far.len() - 1).max().unwrap_or(0);
    let window = ((WINDOW_FRACTION * last as f64).ceil() as usize).clamp(1, last.max(1));
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, SIZE).into_drawing_area();
        root.fill(&WHITE).map_err(e)?;
        let body = root.titled(title, ("sans-serif", 22)).map_err(e)?;
        let panels = body.split_evenly((1, 2));
        let valid = |s: usize| data[s].valid_so_far.iter().map(|&v| v as f64).collect::<Vec<f64>>();
        let series: Vec<(usize, Vec<f64>, String)> =
            plotted.iter().map(|&s| (s, valid(s), result.structures[s].name.clone())).collect();
        panel(&panels[0], styles, "valid particles so far", &series, last, None, true).map_err(e)?;
        let hv: Vec<(usize, Vec<f64>, String)> = plotted
            .iter()
            .filter_map(|&s| {
                let h = data[s].hypervolume.clone()?;
                let label = format!("{} — {}", result.structures[s].name, describe(data[s].trend.as_ref()));
                Some((s, h, label))
            })
            .collect();
        let band = (last > 0).then_some((last - window) as f64);
        let hv_desc = "f3–f4 hypervolume (share of the reference box)";
        panel(&panels[1], styles, hv_desc, &hv, last, band, false).map_err(e)?;
        root.present().map_err(e)?;
    }
    Ok(svg)
}

/// One panel: a line per structure over the iterations `0 ..= last`, the legend at the upper
/// left (the curves only grow); `band` = start of the grey window of the moving test; `counts` =
/// integer values (whole-number ticks, at least 0..5).
fn panel(
    area: &Area<'_>,
    styles: &StructureStyles,
    y_desc: &str,
    series: &[(usize, Vec<f64>, String)],
    last: usize,
    band: Option<f64>,
    counts: bool,
) -> Result<(), DrawingAreaErrorKind<std::io::Error>> {
    let y_max = series.iter().flat_map(|(_, v, _)| v.iter().copied()).fold(0.0, f64::max);
    let y_hi = match (counts, y_max > 0.0) {
        (true, _) => (1.08 * y_max).max(5.0),
        (false, true) => 1.08 * y_max,
        (false, false) => 1.0,
    };
    let x_hi = (last as f64).max(1.0);
    let y_dec = if counts { 0 } else { tick_decimals(y_hi) };
    let y_labels = if counts { (y_hi.floor() as usize + 1).min(9) } else { 9 };
    let y_fmt = move |v: &f64| format_tick(*v, y_dec);
    let x_fmt = |v: &f64| format_tick(*v, 0);
    let mut chart = ChartBuilder::on(area)
        .margin(16)
        .x_label_area_size(50)
        .y_label_area_size(70)
        .build_cartesian_2d(0.0..x_hi, 0.0..y_hi)?;
    chart
        .configure_mesh()
        .x_desc("iteration")
        .y_desc(y_desc)
        .x_label_formatter(&x_fmt)
        .y_label_formatter(&y_fmt)
        .x_labels(last.clamp(1, 10) + 1)
        .y_labels(y_labels)
        .label_style(("sans-serif", 14))
        .axis_desc_style(("sans-serif", 16))
        .bold_line_style(RGBColor(225, 225, 225))
        .max_light_lines(0)
        .draw()?;
    if let Some(start) = band {
        chart.draw_series(std::iter::once(Rectangle::new(
            [(start, 0.0), (last as f64, y_hi)],
            RGBColor(0xE4, 0xE4, 0xE4).mix(0.7).filled(),
        )))?;
    }
    for (s, values, label) in series {
        let c = styles.color(*s);
        let color = RGBColor(c.0, c.1, c.2);
        let marker = styles.marker(*s);
        let points: Vec<(f64, f64)> = values.iter().enumerate().map(|(t, &v)| (t as f64, v)).collect();
        let end = points.last().copied();
        chart.draw_series(LineSeries::new(points, color.stroke_width(2)))?.label(label.as_str()).legend(
            move |(x, y)| {
                EmptyElement::at((x, y))
                    + PathElement::new(vec![(-8, 0), (8, 0)], color.stroke_width(2))
                    + Polygon::new(marker.pixels(LEGEND_MARKER), color.filled())
            },
        );
        chart.draw_series(
            end.map(|p| EmptyElement::at(p) + Polygon::new(marker.pixels(LEGEND_MARKER), color.filled())),
        )?;
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperLeft)
        .background_style(WHITE.mix(0.85))
        .border_style(RGBColor(160, 160, 160))
        .label_font(("sans-serif", 13))
        .draw()?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::data::tests::sample_result;

    #[test]
    fn draws_every_structure_with_valid_particles() {
        let r = sample_result();
        let drawn = draw(&r, &StructureStyles::new(&r)).unwrap().unwrap();
        assert_eq!(drawn.stem, "convergence");
        for run in &r.structures {
            assert!(drawn.svg.contains(&run.name), "{}", run.name);
        }
        assert!(drawn.caption.contains("reference point (f3, f4) = (100, 1000)"));
        assert!(!drawn.caption.contains("Without valid particles"));
        let mut r = r;
        r.structures.clear();
        assert!(draw(&r, &StructureStyles::new(&r)).unwrap().is_none());
    }
}
