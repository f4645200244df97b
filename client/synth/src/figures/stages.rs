//! `figures/stage_mix.svg`: where the particles of each structure end — one stacked horizontal bar
//! per structure with the share of its evaluated particles per stage (the first violated
//! constraint or `valid`, docs/model.md §5.2), in band order. Hand-drawn SVG.

use prfit_core::evaluation::Stage;

use super::Drawn;
use super::render::{Anchor, Paint, SvgDoc, TextStyle, message_figure};
use super::style::{hex, hsv};
use crate::data::SynthResult;

/// Stem of the figure.
pub(super) const STEM: &str = "stage_mix";

/// Canvas width (px); the height grows with the structures and the legend.
const WIDTH: u32 = 1100;
/// Left end and length of the bars (px).
const BAR_X: f64 = 220.0;
const BAR_LEN: f64 = 680.0;
/// Top of the first bar, row pitch and bar height (px).
const TOP: f64 = 78.0;
const ROW: f64 = 28.0;
const BAR_H: f64 = 19.0;
/// Legend columns and row pitch (px).
const LEGEND_COLUMNS: usize = 4;
const LEGEND_ROW: f64 = 20.0;
/// Narrowest segment (px) that carries its stage code.
const LABEL_MIN_WIDTH: f64 = 20.0;

/// The evaluation groups of the stages (docs/model.md §5.1), as code ranges with the hue and
/// saturation of their colours: within a group the stages differ in brightness.
const GROUPS: [(u8, u8, &str, f64, f64); 7] = [
    (0, 0, "valid", 160.0, 1.0),
    (1, 10, "after the trajectory", 32.0, 0.85),
    (11, 22, "trajectory", 210.0, 0.75),
    (23, 35, "reference points", 285.0, 0.55),
    (36, 44, "parameters", 25.0, 0.3),
    (45, 45, "input", 0.0, 0.0),
    (46, 46, "numeric error", 355.0, 0.9),
];

/// The colour of a stage: around its group's hue, hue shift and brightness spread over the group
/// by the golden ratio (two offsets), so that neighbouring codes differ clearly.
fn stage_color(stage: Stage) -> (u8, u8, u8) {
    let code = stage.code();
    let (first, last, _, hue, saturation) =
        GROUPS.into_iter().find(|g| (g.0..=g.1).contains(&code)).unwrap_or(GROUPS[GROUPS.len() - 1]);
    if first == last {
        return hsv(hue, saturation, if saturation > 0.0 { 0.75 } else { 0.2 });
    }
    let j = f64::from(code - first) * 0.618_033_988_749_895;
    let (shift, light) = (j.fract(), (j + 0.5).fract());
    hsv((hue + 50.0 * (shift - 0.5)).rem_euclid(360.0), saturation, 0.42 + 0.5 * light)
}

/// Whether text on `c` should be white (dark background).
fn dark(c: (u8, u8, u8)) -> bool {
    0.299 * f64::from(c.0) + 0.587 * f64::from(c.1) + 0.114 * f64::from(c.2) < 140.0
}

/// The stage-mix figure; `None` for a run without structures.
pub(super) fn draw(result: &SynthResult) -> Option<Drawn> {
    if result.structures.is_empty() {
        return None;
    }
    let counts: Vec<Vec<(Stage, usize)>> = result.structures.iter().map(|r| r.stage_counts()).collect();
    let mut occurring: Vec<Stage> = counts.iter().flatten().map(|&(s, _)| s).collect();
    occurring.sort();
    occurring.dedup();
    let title = "Stage mix: where the particles of each structure end".to_owned();
    let groups: Vec<String> =
        GROUPS[1..5].iter().map(|&(a, b, name, _, _)| format!("{name} ({a}–{b})")).collect();
    let caption = format!(
        "Per structure the share of its evaluated particles by stage — the first violated constraint, or \
         valid (docs/model.md §5.2) — left to right in band order: valid, then the checks {}, \
         invalid input (45) and numeric errors (46). Colours follow the evaluation groups; numbers in \
         the bars are stage codes; the right column gives the evaluations and the valid share.",
        groups.join(", ")
    );
    let height = |legend_rows: usize| {
        (TOP + ROW * result.structures.len() as f64 + 30.0 + LEGEND_ROW * legend_rows as f64 + 20.0) as u32
    };
    let legend_rows = occurring.len().div_ceil(LEGEND_COLUMNS);
    let svg = if occurring.is_empty() {
        message_figure(WIDTH, height(0), &title, "no evaluated particles")
    } else {
        plot(result, &counts, &occurring, &title, height(legend_rows))
    };
    Some(Drawn { stem: STEM.to_owned(), title, caption, svg })
}

/// The bars and the legend.
fn plot(
    result: &SynthResult,
    counts: &[Vec<(Stage, usize)>],
    occurring: &[Stage],
    title: &str,
    height: u32,
) -> String {
    let mut doc = SvgDoc::new(WIDTH, height);
    doc.text(
        (f64::from(WIDTH) / 2.0, 34.0),
        &TextStyle::new(20.0, Anchor::Middle, "#000000").bold(true),
        title,
    );
    doc.text(
        (BAR_X, TOP - 14.0),
        &TextStyle::new(13.0, Anchor::Start, "#444444"),
        "share of evaluated particles per stage (band order: valid first, most severe last)",
    );
    let grid = Paint::line("#DDDDDD", 1.0);
    let bottom = TOP + ROW * result.structures.len() as f64;
    for k in 0..=4 {
        let x = BAR_X + BAR_LEN * f64::from(k) / 4.0;
        doc.line((x, TOP - 6.0), (x, bottom), &grid);
        doc.text(
            (x, bottom + 14.0),
            &TextStyle::new(12.0, Anchor::Middle, "#666666"),
            &format!("{} %", 25 * k),
        );
    }
    for (row, (run, stages)) in result.structures.iter().zip(counts).enumerate() {
        let y = TOP + ROW * row as f64;
        doc.text((BAR_X - 10.0, y + BAR_H - 5.0), &TextStyle::new(14.0, Anchor::End, "#000000"), &run.name);
        let total: usize = stages.iter().map(|&(_, n)| n).sum();
        let mut x = BAR_X;
        for &(stage, n) in stages {
            let w = BAR_LEN * n as f64 / total as f64;
            let color = stage_color(stage);
            doc.rect(x, y, w, BAR_H, &Paint::filled(&hex(color), 1.0));
            if w >= LABEL_MIN_WIDTH {
                let text = if dark(color) { "#FFFFFF" } else { "#000000" };
                doc.text(
                    (x + w / 2.0, y + BAR_H - 5.0),
                    &TextStyle::new(11.0, Anchor::Middle, text),
                    &stage.code().to_string(),
                );
            }
            x += w;
        }
        doc.rect(BAR_X, y, BAR_LEN, BAR_H, &Paint::line("#555555", 0.8));
        let valid = stages.iter().find(|(s, _)| s.is_valid()).map_or(0, |&(_, n)| n);
        let share = if total > 0 { 100.0 * valid as f64 / total as f64 } else { 0.0 };
        doc.text(
            (BAR_X + BAR_LEN + 10.0, y + BAR_H - 5.0),
            &TextStyle::new(13.0, Anchor::Start, "#333333"),
            &format!("n = {total} · valid {share:.1} %"),
        );
    }
    let legend_top = bottom + 42.0;
    let col = (f64::from(WIDTH) - 40.0) / LEGEND_COLUMNS as f64;
    for (k, &stage) in occurring.iter().enumerate() {
        let (r, c) = (k / LEGEND_COLUMNS, k % LEGEND_COLUMNS);
        let (x, y) = (20.0 + col * c as f64, legend_top + LEGEND_ROW * r as f64);
        doc.rect(x, y - 11.0, 14.0, 14.0, &Paint::filled(&hex(stage_color(stage)), 1.0));
        doc.text(
            (x + 20.0, y),
            &TextStyle::new(12.0, Anchor::Start, "#000000"),
            &format!("{} {}", stage.code(), stage.name()),
        );
    }
    doc.finish()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::data::tests::sample_result;

    #[test]
    fn bars_follow_band_order_and_shares() {
        let mut r = sample_result();
        // 6-RUS:G6P4: 3 valid, 1 ref_ik_failed; add a param_base_size and a traj_ik_failed one.
        let mut p = r.structures[0].particles[1].clone();
        p.stage = Stage::ParamBaseSize;
        r.structures[0].particles.push(p.clone());
        p.stage = Stage::TrajIkFailed;
        r.structures[0].particles.push(p);
        let drawn = draw(&r).unwrap();
        assert_eq!(drawn.stem, "stage_mix");
        let svg = &drawn.svg;
        // Segments in band order: valid, 22, 32, 38 — left to right.
        let at =
            |code: &str| svg.find(&format!(">{code}</text>")).unwrap_or_else(|| panic!("segment {code}"));
        assert!(at("22") < at("32") && at("32") < at("38"));
        assert!(svg.contains("n = 6 · valid 50.0 %") && svg.contains("n = 2 · valid 100.0 %"));
        for name in ["0 valid", "22 traj_ik_failed", "32 ref_ik_failed", "38 param_base_size"] {
            assert!(svg.contains(name), "legend lacks {name}");
        }
        assert!(!svg.contains("traj_obstacle"), "only occurring stages are listed");
    }

    #[test]
    fn stage_colours_are_distinct() {
        let colors: Vec<_> = Stage::ALL.iter().map(|&s| stage_color(s)).collect();
        for (i, c) in colors.iter().enumerate() {
            assert!(!colors[i + 1..].contains(c), "stage {i} shares its colour");
        }
        // Every stage belongs to one group.
        for s in Stage::ALL {
            assert_eq!(GROUPS.iter().filter(|g| (g.0..=g.1).contains(&s.code())).count(), 1, "{s}");
        }
    }
}
