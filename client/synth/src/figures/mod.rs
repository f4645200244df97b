//! The diagrams of `prfit synth` (docs/interfaces.md §5, docs/model.md §5.8), each written as
//! `figures/<stem>.svg` and a PNG rendering `figures/<stem>.png`:
//!
//! * [`pareto`] — two-objective Pareto diagrams per structure (paper Fig. 4), with the task's
//!   soft limits, robust axis ranges and, for f5–f6, lines of constant rated power;
//! * [`convergence`] — valid particles and f3–f4 hypervolume per iteration;
//! * [`stages`] — the stage mix per structure (where the particles fail);
//! * [`radar`] — radar charts comparing the selected designs of the leg chains (Fig. 6/7);
//! * [`robot`] — kinematic sketches of the selected designs in three views (Fig. 5).
//!
//! A structure has the same colour and marker in every figure, and no two plotted structures
//! share a colour ([`style::StructureStyles`]). Output is deterministic: the same result gives
//! byte-identical SVG and PNG files.

mod convergence;
mod pareto;
mod radar;
mod render;
mod robot;
mod stages;
mod style;

use std::path::{Path, PathBuf};

use crate::data::{Figure, SelectedDesign, SynthResult};
use crate::run::SynthTask;

/// Why the figures could not be written.
#[derive(Debug, thiserror::Error)]
pub enum FigureError {
    /// Creating the folder or writing a file failed.
    #[error("cannot write {path}: {source}")]
    Io {
        /// The folder or file.
        path: PathBuf,
        /// The cause.
        #[source]
        source: std::io::Error,
    },
    /// Drawing a chart failed.
    #[error("cannot draw figure {stem}: {message}")]
    Draw {
        /// File stem of the figure.
        stem: String,
        /// The cause.
        message: String,
    },
    /// Rendering the SVG to PNG failed.
    #[error("cannot render figure {stem} to PNG: {message}")]
    Render {
        /// File stem of the figure.
        stem: String,
        /// The cause.
        message: String,
    },
}

/// A drawn figure before writing.
struct Drawn {
    stem: String,
    title: String,
    caption: String,
    svg: String,
}

/// Writes every figure into `dir` (created if missing) and returns them in report order: the
/// Pareto diagrams `pareto_f3_f4`, `pareto_f3_f5`, `pareto_f1_f5`, `pareto_f5_f6` (those whose
/// objectives are reported), `convergence` and `stage_mix` (if the run has structures), per kind
/// of `designs` (`compromise`, `best_f1`, … in order of appearance) the radar chart
/// `radar_<kind>` of its designs, then per design the robot sketch `robot_<label>` (on `task`,
/// the run's task). Designs that
/// do not exist in `result` are skipped; a design whose sketch cannot be computed gets a figure
/// stating why. System fonts are loaded once; without fonts the PNG files lack text
/// (docs/interfaces.md §5, docs/model.md §5.8).
pub fn write_figures(
    result: &SynthResult,
    designs: &[SelectedDesign],
    task: &SynthTask,
    dir: &Path,
) -> Result<Vec<Figure>, FigureError> {
    std::fs::create_dir_all(dir).map_err(|source| FigureError::Io { path: dir.to_owned(), source })?;
    let renderer = render::Renderer::new();
    let mut figures = Vec::new();
    let mut emit = |drawn: Drawn| -> Result<(), FigureError> {
        let png = renderer
            .png(&drawn.svg)
            .map_err(|message| FigureError::Render { stem: drawn.stem.clone(), message })?;
        for (ext, bytes) in [("svg", drawn.svg.as_bytes()), ("png", png.as_slice())] {
            let path = dir.join(format!("{}.{ext}", drawn.stem));
            std::fs::write(&path, bytes).map_err(|source| FigureError::Io { path, source })?;
        }
        figures.push(Figure { stem: drawn.stem, title: drawn.title, caption: drawn.caption });
        Ok(())
    };
    let styles = style::StructureStyles::new(result);
    for pair in pareto::PAIRS {
        if let Some(drawn) = pareto::draw(result, &styles, pair)? {
            emit(drawn)?;
        }
    }
    if let Some(drawn) = convergence::draw(result, &styles)? {
        emit(drawn)?;
    }
    if let Some(drawn) = stages::draw(result) {
        emit(drawn)?;
    }
    let mut kinds: Vec<&str> = Vec::new();
    for d in designs {
        if !kinds.contains(&d.kind.as_str()) {
            kinds.push(&d.kind);
        }
    }
    for kind in kinds {
        let of_kind: Vec<&SelectedDesign> = designs.iter().filter(|d| d.kind == kind).collect();
        if let Some(drawn) = radar::draw(result, &styles, kind, &of_kind) {
            emit(drawn)?;
        }
    }
    for design in designs {
        if let Some(drawn) = robot::draw(result, design, task)? {
            emit(drawn)?;
        }
    }
    Ok(figures)
}

/// A design label as a file-name part: ASCII letters, digits, `-` and `_` kept, the rest `_`.
fn file_label(label: &str) -> String {
    let s: String = label
        .chars()
        .map(|c| if c.is_ascii_alphanumeric() || c == '-' || c == '_' { c } else { '_' })
        .collect();
    if s.is_empty() { "design".to_owned() } else { s }
}

#[cfg(test)]
mod tests {
    use prfit_core::evaluation::Stage;
    use resvg::{tiny_skia, usvg};

    use super::*;
    use crate::data::select_designs;
    use crate::data::tests::sample_result;

    fn read(dir: &Path, stem: &str, ext: &str) -> Vec<u8> {
        std::fs::read(dir.join(format!("{stem}.{ext}"))).expect("figure file exists")
    }

    /// Parses the SVG (no fonts needed) and decodes the PNG; checks the PNG is the SVG at
    /// [`render::PNG_SCALE`].
    fn check_files(dir: &Path, stem: &str) -> String {
        let svg = String::from_utf8(read(dir, stem, "svg")).expect("UTF-8 SVG");
        let tree = usvg::Tree::from_str(&svg, &usvg::Options::default()).expect("valid SVG");
        let png = read(dir, stem, "png");
        assert!(png.starts_with(b"\x89PNG\r\n\x1a\n"), "{stem}: PNG signature");
        let pixmap = tiny_skia::Pixmap::decode_png(&png).expect("PNG decodes");
        let scale = render::PNG_SCALE;
        let expected =
            ((tree.size().width() * scale).ceil() as u32, (tree.size().height() * scale).ceil() as u32);
        assert_eq!((pixmap.width(), pixmap.height()), expected, "{stem}: PNG size");
        svg
    }

    /// The sample result with the best-f3 design (6-RUS:G6P4, particle 2) given real parameters.
    fn result_with_real_robot() -> SynthResult {
        let mut r = sample_result();
        r.structures[0].particles[2].params = robot::tests::rus_g6p4().to_vec();
        r
    }

    #[test]
    fn writes_every_figure_as_svg_and_png_in_report_order() {
        let r = result_with_real_robot();
        let designs = select_designs(&r);
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("figures");
        let figures = write_figures(&r, &designs, &SynthTask::hrc(), &out).unwrap();
        let stems: Vec<&str> = figures.iter().map(|f| f.stem.as_str()).collect();
        // Only (f3, f4) of the Pareto pairs is reported by the sample (f1, f3, f4); one radar
        // chart per kind of selection, one sketch per selected design.
        let mut expected = vec![
            "pareto_f3_f4".to_owned(),
            "convergence".to_owned(),
            "stage_mix".to_owned(),
            "radar_compromise".to_owned(),
            "radar_best_f1".to_owned(),
            "radar_best_f3".to_owned(),
            "radar_best_f4".to_owned(),
        ];
        for chain in ["6-RUS", "6-RRRS"] {
            for kind in ["compromise", "best_f1", "best_f3", "best_f4"] {
                expected.push(format!("robot_{kind}_{chain}"));
            }
        }
        assert_eq!(stems, expected);
        for f in &figures {
            assert!(!f.title.is_empty() && f.caption.len() > 80, "{}", f.stem);
            let svg = check_files(&out, &f.stem);
            assert!(!svg.contains("NaN") && !svg.contains("inf"), "{}", f.stem);
        }
        // The 6-RUS compromise and best f3 are particle 2 of 6-RUS:G6P4 with real parameters: a
        // drawn sketch; the fake parameters of the others give a figure with the reason.
        let real = String::from_utf8(read(&out, "robot_best_f3_6-RUS", "svg")).unwrap();
        assert!(!real.contains("sketch unavailable") && real.matches("<polyline").count() > 20);
        let sketch = figures.iter().find(|f| f.stem == "robot_compromise_6-RUS").unwrap();
        assert!(sketch.title.contains("assembly mode") && sketch.title.contains("Compromise of 6-RUS"));
        let fake = String::from_utf8(read(&out, "robot_best_f1_6-RUS", "svg")).unwrap();
        assert!(fake.contains("sketch unavailable"));
    }

    #[test]
    fn transparency_marks_exactly_the_soft_violators() {
        let r = sample_result();
        let dir = tempfile::tempdir().unwrap();
        write_figures(&r, &[], &SynthTask::hrc(), dir.path()).unwrap();
        let svg = check_files(dir.path(), "pareto_f3_f4");
        let violators: usize = r
            .structures
            .iter()
            .map(|run| pareto::front_2d(run, 1, 2).0.iter().filter(|p| !p.soft_ok).count())
            .sum();
        // 6-RUS:G6P4's only (f3, f4) front member is particle 2, which exceeds the soft limit.
        assert_eq!(violators, 1);
        let transparent = format!("opacity=\"{}\"", style::SOFT_VIOLATION_OPACITY);
        assert_eq!(svg.matches(&transparent).count(), violators);
        // Opaque markers: the 6-RRRS:G6P4 member and the two legend entries.
        assert!(svg.contains("6-RUS:G6P4 (1)") && svg.contains("6-RRRS:G6P4 (1)"));
    }

    #[test]
    fn output_is_byte_identical_for_the_same_result() {
        let r = result_with_real_robot();
        let designs = select_designs(&r);
        let (a, b) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
        let figures = write_figures(&r, &designs, &SynthTask::hrc(), a.path()).unwrap();
        assert_eq!(write_figures(&r, &designs, &SynthTask::hrc(), b.path()).unwrap(), figures);
        for f in &figures {
            for ext in ["svg", "png"] {
                assert!(read(a.path(), &f.stem, ext) == read(b.path(), &f.stem, ext), "{}.{ext}", f.stem);
            }
        }
    }

    #[test]
    fn no_valid_designs_and_no_structures_do_not_panic() {
        let mut r = sample_result();
        let invalid = r.structures[0].particles[1].stage;
        assert_ne!(invalid, Stage::Valid);
        for run in &mut r.structures {
            for p in &mut run.particles {
                p.stage = invalid;
            }
        }
        r.update_pareto();
        let designs = select_designs(&r);
        assert!(designs.is_empty());
        let dir = tempfile::tempdir().unwrap();
        let figures = write_figures(&r, &designs, &SynthTask::hrc(), dir.path()).unwrap();
        let stems: Vec<&str> = figures.iter().map(|f| f.stem.as_str()).collect();
        assert_eq!(stems, ["pareto_f3_f4", "convergence", "stage_mix"]);
        assert!(check_files(dir.path(), "pareto_f3_f4").contains("no valid designs"));
        assert!(check_files(dir.path(), "convergence").contains("no valid designs"));
        assert!(check_files(dir.path(), "stage_mix").contains("ref_ik_failed"));

        r.structures.clear();
        r.combined_pareto.clear();
        assert!(write_figures(&r, &[], &SynthTask::hrc(), dir.path()).unwrap().is_empty());
        // A design pointing nowhere is skipped.
        let ghost = SelectedDesign {
            label: "best_f1_6-RUS".into(),
            kind: "best_f1".into(),
            chain: "6-RUS".into(),
            title: "Best f1 of 6-RUS".into(),
            member: (3, 7),
        };
        assert!(write_figures(&r, &[ghost], &SynthTask::hrc(), dir.path()).unwrap().is_empty());
    }

    #[test]
    fn all_four_pairs_with_the_paper_objectives() {
        let mut r = sample_result();
        for run in &mut r.structures {
            for (name, unit, max) in [("f5", "Nm", false), ("f6", "rad/s", false)] {
                run.objectives.push(crate::data::ObjectiveMeta {
                    name: name.into(),
                    unit: unit.into(),
                    maximize: max,
                });
            }
            for (k, p) in run.particles.iter_mut().enumerate() {
                let v = 100.0 + 37.0 * k as f64;
                p.norm.extend([v, 900.0 - v]);
                p.phys.extend([v / 10.0, f64::NAN]);
            }
        }
        let dir = tempfile::tempdir().unwrap();
        let figures = write_figures(&r, &[], &SynthTask::hrc(), dir.path()).unwrap();
        let stems: Vec<&str> = figures.iter().map(|f| f.stem.as_str()).collect();
        assert_eq!(
            stems,
            ["pareto_f3_f4", "pareto_f3_f5", "pareto_f1_f5", "pareto_f5_f6", "convergence", "stage_mix"]
        );
        // f6 has no physical values: nothing to plot, stated in the figure and the caption.
        assert!(check_files(dir.path(), "pareto_f5_f6").contains("no valid designs"));
        assert!(figures[3].caption.contains("without a physical value"));
    }

    #[test]
    fn soft_limits_are_drawn_from_the_constraint_metadata() {
        let mut r = sample_result();
        for run in &mut r.structures {
            run.constraints.push(crate::data::ConstraintMeta {
                name: "clamping_distance".into(),
                hard: false,
                limit: Some(1.5),
                unit: "m".into(),
            });
            for p in &mut run.particles {
                p.constraints.push(-1.0);
            }
        }
        let dir = tempfile::tempdir().unwrap();
        let figures = write_figures(&r, &[], &SynthTask::hrc(), dir.path()).unwrap();
        // The front members have f3 = 1.0 m and 2.1 m: the limit 1.5 m is inside the range.
        let svg = check_files(dir.path(), "pareto_f3_f4");
        assert!(svg.contains("f3 ≥ 1500 mm"), "limit label");
        // The dashed line (plotters draws dashes as segments) and the label in the limit colour.
        assert!(svg.matches("#B00020").count() > 2);
        assert!(figures[0].caption.contains("soft limit f3 ≥ 1500 mm"), "{}", figures[0].caption);
    }

    #[test]
    fn file_labels_are_safe() {
        assert_eq!(file_label("best_f1"), "best_f1");
        assert_eq!(file_label("a/b c"), "a_b_c");
        assert_eq!(file_label(""), "design");
    }
}
