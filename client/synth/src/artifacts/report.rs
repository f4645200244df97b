//! `report.html` (docs/interfaces.md §5): a self-contained summary report. Inline CSS; the only
//! external references are the figures `figures/<stem>.svg`. Every string is HTML-escaped and
//! the output depends on the result only.

use std::fmt::Write as _;

use prfit_core::task::Objective;

use super::summary::{Best, best_values};
use crate::convergence::{self, convergence, describe};
use crate::data::{Figure, ObjectiveMeta, SelectedDesign, StructureRun, SynthResult, compromise_objectives};
use crate::markup::escape;
use crate::units::{ObjectiveDisplay, display_unit};

const STYLE: &str = "body{font-family:system-ui,sans-serif;margin:2em auto;max-width:75em;color:#222;\
line-height:1.4}h1,h2,h3{color:#134}table{border-collapse:collapse;margin:.5em 0 1.5em}\
th,td{border:1px solid #ccc;padding:.25em .6em;text-align:right}th{background:#eef2f6}\
td.l,th.l{text-align:left}td.key{font-weight:bold;background:#f6f9e8}tr.novalid td{color:#999}\
small{color:#777}figure{margin:1.5em 0}figure img{max-width:100%;border:1px solid #ddd}\
figcaption{margin-top:.3em}dt{font-weight:bold;margin-top:.5em}code{background:#f3f3f3;padding:0 .2em}";

/// A value with 4 significant digits (`–` for none).
fn num(v: Option<f64>) -> String {
    match v {
        None => "–".to_owned(),
        Some(v) if !v.is_finite() => v.to_string(),
        Some(0.0) => "0".to_owned(),
        Some(v) => {
            let e = v.abs().log10().floor();
            if (-3.0..6.0).contains(&e) {
                let decimals = (3.0 - e).max(0.0) as usize;
                format!("{v:.decimals$}")
            } else {
                format!("{v:.3e}")
            }
        }
    }
}

/// Physical value with its normalized value below.
fn value_cell(phys: Option<f64>, norm: Option<f64>) -> String {
    format!("{}<br><small>{}</small>", escape(&num(phys)), escape(&num(norm)))
}

/// Renders the report.
pub(super) fn render(result: &SynthResult, designs: &[SelectedDesign], figures: &[Figure]) -> String {
    let metas = objective_metas(result);
    let criteria = criteria(result, &metas);
    let bests: Vec<Vec<Best>> = result.structures.iter().map(best_values).collect();

    let mut h = String::new();
    h.push_str("<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n");
    h.push_str("<title>prfit synth report</title>\n<style>");
    h.push_str(STYLE);
    h.push_str("</style>\n</head>\n<body>\n<h1>Combined structural and dimensional synthesis</h1>\n");
    settings_section(&mut h, result);
    structures_section(&mut h, result, figures);
    ranking_section(&mut h, result, &criteria, &bests);
    designs_section(&mut h, result, designs, &metas);
    figures_section(&mut h, figures);
    objectives_section(&mut h, result, &metas);
    h.push_str("</body>\n</html>\n");
    h
}

/// Every reported objective of the run, first appearance wins.
fn objective_metas(result: &SynthResult) -> Vec<&ObjectiveMeta> {
    let mut metas: Vec<&ObjectiveMeta> = Vec::new();
    for o in result.structures.iter().flat_map(|r| &r.objectives) {
        if !metas.iter().any(|m| m.name == o.name) {
            metas.push(o);
        }
    }
    metas
}

/// The ranking criteria: the optimized objectives (all reported ones if none is selected).
fn criteria<'a>(result: &SynthResult, metas: &[&'a ObjectiveMeta]) -> Vec<&'a ObjectiveMeta> {
    let selected: Vec<&str> = result
        .structures
        .iter()
        .flat_map(|r| r.selected.iter().filter_map(|&k| r.objectives.get(k)))
        .map(|o| o.name.as_str())
        .collect();
    let chosen: Vec<&ObjectiveMeta> =
        metas.iter().copied().filter(|m| selected.contains(&m.name.as_str())).collect();
    if chosen.is_empty() { metas.to_vec() } else { chosen }
}

/// `name [unit]` column heading in the display unit (`crate::units`; `–` = dimensionless).
fn heading(m: &ObjectiveMeta) -> String {
    format!("{} [{}]", escape(&m.name), escape(unit_of(m)))
}

/// The display unit of an objective, `–` if dimensionless.
fn unit_of(m: &ObjectiveMeta) -> &'static str {
    let unit = ObjectiveDisplay::new(m).unit;
    if unit.is_empty() { "–" } else { unit }
}

/// A physical value (SI) of objective `m` in its display unit.
fn shown(m: &ObjectiveMeta, phys: Option<f64>) -> Option<f64> {
    phys.map(|v| ObjectiveDisplay::new(m).value(v))
}

/// The best value of objective `name` of structure `s`.
fn best_of(run: &StructureRun, bests: &[Best], name: &str) -> Best {
    run.objectives
        .iter()
        .position(|o| o.name == name)
        .and_then(|k| bests.get(k).copied())
        .unwrap_or(Best { phys: None, norm: None })
}

fn settings_section(h: &mut String, r: &SynthResult) {
    let s = &r.settings;
    let evaluations: usize = r.structures.iter().map(|run| run.particles.len()).sum();
    let rows: [(&str, String); 11] = [
        ("Task", s.task.clone()),
        ("Evaluator", s.evaluator.clone()),
        (
            "Structures",
            match &s.shard {
                Some(shard) => format!(
                    "{} of {} (shard {}/{}: {})",
                    s.structures.len(),
                    shard.structures.len(),
                    shard.index,
                    shard.count,
                    s.structures.join(", ")
                ),
                None => format!("{} ({})", s.structures.len(), s.structures.join(", ")),
            },
        ),
        ("Particles per swarm", s.particles.to_string()),
        ("Iterations", s.iterations.to_string()),
        ("Time limit", s.time_limit_s.map_or("none".to_owned(), |t| format!("{} s", num(Some(t))))),
        ("Seed", s.seed.to_string()),
        ("Optimized objectives", s.objectives.join(", ")),
        (
            "Wall time",
            format!(
                "{} s{}",
                num(Some(r.wall_s)),
                if r.time_limited { " (ended by the time limit)" } else { "" }
            ),
        ),
        ("Evaluations", evaluations.to_string()),
        ("Combined Pareto set", format!("{} designs", r.combined_pareto.len())),
    ];
    h.push_str("<h2>Run</h2>\n<table>\n");
    for (k, v) in rows {
        let _ = writeln!(h, "<tr><th class=\"l\">{}</th><td class=\"l\">{}</td></tr>", escape(k), escape(&v));
    }
    h.push_str("</table>\n");
}

fn structures_section(h: &mut String, r: &SynthResult, figures: &[Figure]) {
    h.push_str(
        "<h2>Structures</h2>\n<table>\n<tr><th class=\"l\">Structure</th><th class=\"l\">Catalog name</th>",
    );
    h.push_str(
        "<th class=\"l\">Chain</th><th>Evaluations</th><th>Valid</th><th>Pareto</th><th>Iterations</th>",
    );
    h.push_str("<th>Wall time [s]</th><th class=\"l\">f3–f4 front</th></tr>\n");
    let mut moving = Vec::new();
    for run in &r.structures {
        let trend = convergence(run).trend;
        if trend.is_some_and(|t| t.moving) {
            moving.push(run.name.as_str());
        }
        let _ = writeln!(
            h,
            "<tr><td class=\"l\">{}</td><td class=\"l\">{}</td><td class=\"l\">{}</td><td>{}</td><td>{}</td>\
             <td>{}</td><td>{}</td><td>{}</td><td class=\"l\">{}</td></tr>",
            escape(&run.name),
            escape(&run.catalog_name),
            escape(&run.chain),
            run.particles.len(),
            run.valid_count(),
            run.pareto.len(),
            run.iterations,
            escape(&num(Some(run.wall_s))),
            escape(&describe(trend.as_ref())),
        );
    }
    h.push_str("</table>\n");
    let _ = writeln!(
        h,
        "<p>The f3–f4 front of a structure is still moving when the hypervolume of its valid designs in \
         normalized f3 and f4 (reference point (f3, f4) = ({}, {})) grew by more than {} % over the last \
         {} % of the iterations.</p>",
        convergence::REFERENCE[0],
        convergence::REFERENCE[1],
        100.0 * convergence::MOVING_THRESHOLD,
        100.0 * convergence::WINDOW_FRACTION
    );
    if moving.is_empty() {
        h.push_str("<p>No front is still moving.</p>\n");
    } else {
        let _ = writeln!(
            h,
            "<p><strong>Still moving:</strong> {} — more iterations would likely improve {}.</p>",
            escape(&moving.join(", ")),
            if moving.len() == 1 { "this front" } else { "these fronts" }
        );
    }
    let refs: Vec<String> = ["convergence", "stage_mix"]
        .iter()
        .filter_map(|stem| figures.iter().find(|f| f.stem == *stem))
        .map(|f| format!("<a href=\"figures/{}.svg\">{}</a>", escape(&f.stem), escape(&f.title)))
        .collect();
    if !refs.is_empty() {
        let _ = writeln!(
            h,
            "<p>Per iteration and per stage (where the particles fail): {}.</p>",
            refs.join("; ")
        );
    }
}

fn ranking_section(h: &mut String, r: &SynthResult, criteria: &[&ObjectiveMeta], bests: &[Vec<Best>]) {
    h.push_str(
        "<h2>Ranking of the structures</h2>\n<p>One table per optimized objective, best structure first \
                (by the best normalized value over its valid designs). Cells: best physical value over the \
                valid designs, normalized value below (smaller is better). Structures without a valid design \
                come last.</p>\n",
    );
    for c in criteria {
        let mut order: Vec<(u8, f64, usize)> = r
            .structures
            .iter()
            .enumerate()
            .map(|(s, run)| match (run.valid_count(), best_of(run, &bests[s], &c.name).norm) {
                (0, _) => (2, 0.0, s),
                (_, None) => (1, 0.0, s),
                (_, Some(v)) => (0, v, s),
            })
            .collect();
        order.sort_by(|a, b| a.0.cmp(&b.0).then(a.1.total_cmp(&b.1)).then(a.2.cmp(&b.2)));
        let dir = if c.maximize { "maximized" } else { "minimized" };
        let _ = writeln!(
            h,
            "<h3>{} ({} [{}], {dir})</h3>",
            escape(&c.name),
            escape(title_of(&c.name)),
            escape(unit_of(c))
        );
        h.push_str("<table>\n<tr><th>Rank</th><th class=\"l\">Structure</th>");
        for m in criteria {
            let _ = write!(h, "<th>{}</th>", heading(m));
        }
        h.push_str("<th>Pareto</th><th>Valid</th><th>Evaluations</th></tr>\n");
        for (rank, &(tier, _, s)) in order.iter().enumerate() {
            let run = &r.structures[s];
            let (class, rank_text, note) = match tier {
                2 => (" class=\"novalid\"", "–".to_owned(), " <small>(no valid design)</small>"),
                _ => ("", (rank + 1).to_string(), ""),
            };
            let _ =
                write!(h, "<tr{class}><td>{rank_text}</td><td class=\"l\">{}{note}</td>", escape(&run.name));
            for m in criteria {
                let b = best_of(run, &bests[s], &m.name);
                let key = if m.name == c.name { " class=\"key\"" } else { "" };
                let _ = write!(h, "<td{key}>{}</td>", value_cell(shown(m, b.phys), b.norm));
            }
            let _ = writeln!(
                h,
                "<td>{}</td><td>{}</td><td>{}</td></tr>",
                run.pareto.len(),
                run.valid_count(),
                run.particles.len()
            );
        }
        h.push_str("</table>\n");
    }
}

fn designs_section(h: &mut String, r: &SynthResult, designs: &[SelectedDesign], metas: &[&ObjectiveMeta]) {
    h.push_str("<h2>Selected designs</h2>\n");
    if designs.is_empty() {
        h.push_str("<p>No valid design was found.</p>\n");
        return;
    }
    let weighed = compromise_objectives(r).join(" and ");
    let _ = write!(
        h,
        "<p>Per leg chain, as the paper's §5, from the chain's Pareto set (the valid designs of its \
         structures that no other of them dominates in the optimized objectives): the compromise \
         <code>compromise_&lt;chain&gt;</code> has the smallest equally weighted sum of {} (each scaled to \
         [0, 1] over the combined Pareto set); <code>best_&lt;f&gt;_&lt;chain&gt;</code> is the best in f \
         (f1, f3, f4 as far as optimized). Physical values, normalized below; rated power = f5·f6.</p>\n\
         <table>\n<tr><th class=\"l\">Design</th><th class=\"l\">Structure</th><th>Iteration</th>",
        escape(&weighed)
    );
    for m in metas {
        let _ = write!(h, "<th>{}</th>", heading(m));
    }
    h.push_str("<th>Rated power [W]</th><th>Soft limits</th></tr>\n");
    for d in designs {
        let run = &r.structures[d.member.0];
        let p = &run.particles[d.member.1];
        let _ = write!(
            h,
            "<tr><td class=\"l\">{}<br><small>{}</small></td><td class=\"l\">{}</td><td>{}</td>",
            escape(&d.title),
            escape(&d.label),
            escape(&run.name),
            p.iteration
        );
        for m in metas {
            let k = run.objectives.iter().position(|o| o.name == m.name);
            let at = |v: &[f64]| k.and_then(|k| v.get(k)).copied().filter(|x| !x.is_nan());
            let _ = write!(h, "<td>{}</td>", value_cell(shown(m, at(&p.phys)), at(&p.norm)));
        }
        let soft = if p.soft_ok(&run.constraints) { "met" } else { "violated" };
        let power = num(run.rated_power_w(d.member.1));
        let _ = writeln!(h, "<td>{}</td><td>{soft}</td></tr>", escape(&power));
    }
    h.push_str("</table>\n");
}

fn figures_section(h: &mut String, figures: &[Figure]) {
    if figures.is_empty() {
        return;
    }
    h.push_str("<h2>Figures</h2>\n");
    for f in figures {
        let _ = writeln!(
            h,
            "<figure>\n<img src=\"figures/{}.svg\" alt=\"{}\">\n<figcaption><strong>{}.</strong> {}</figcaption>\n</figure>",
            escape(&f.stem),
            escape(&f.title),
            escape(&f.title),
            escape(&f.caption)
        );
    }
}

/// Title of a known objective (empty if unknown).
fn title_of(name: &str) -> &'static str {
    name.parse::<Objective>().map_or("", |o| o.text().title)
}

fn objectives_section(h: &mut String, r: &SynthResult, metas: &[&ObjectiveMeta]) {
    h.push_str(
        "<h2>Objectives</h2>\n<p>Every objective has a physical value and a normalized value in [0, 1000) \
                that the swarms minimize; the Pareto sets compare the normalized values of the optimized \
                objectives of valid designs. Tables and figures of this report show one unit per quantity \
                (lengths in mm, angles in deg, torques in Nm, masses in kg, speeds in rad/s, power in W); \
                <code>summary.json</code>, the CSV and Parquet files keep SI units.</p>\n<dl>\n",
    );
    // f1..f6 always, the reference objectives if reported.
    for o in Objective::ALL {
        let meta = metas.iter().find(|m| m.name == o.name());
        if meta.is_none() && !o.is_paper_objective() {
            continue;
        }
        let own = ObjectiveMeta { name: o.name().to_owned(), unit: o.unit().to_owned(), maximize: false };
        let text = o.text();
        let _ = writeln!(
            h,
            "<dt>{} — {} [{}]</dt><dd>{}</dd>",
            escape(o.name()),
            escape(text.title),
            escape(unit_of(meta.copied().unwrap_or(&own))),
            escape(&text.explanation())
        );
    }
    for m in metas.iter().filter(|m| title_of(&m.name).is_empty()) {
        let dir = if m.maximize { "larger" } else { "smaller" };
        let _ = writeln!(h, "<dt>{} [{}]</dt><dd>{dir} is better.</dd>", escape(&m.name), escape(unit_of(m)));
    }
    h.push_str(
        "</dl>\n<h3>Soft thresholds</h3>\n<p>A hard limit discards a design (its stage is the violated \
                constraint). A soft limit does not: a design that violates one stays valid and may be \
                Pareto-optimal, but it is marked <code>soft_ok = false</code> in the tables and drawn \
                transparent in the figures.</p>\n",
    );
    let mut soft: Vec<String> = Vec::new();
    for run in &r.structures {
        for c in run.constraints.iter().filter(|c| !c.hard) {
            let bound = c.bound_objective().and_then(|(o, lower)| {
                let meta = run.objectives.get(run.objective_index(o.name())?)?;
                Some((ObjectiveDisplay::new(meta), lower))
            });
            let text = match (c.limit, bound) {
                (Some(l), Some((d, lower))) => {
                    format!("{} {} {} ({})", d.name, if lower { "≥" } else { "≤" }, d.format(l), c.name)
                }
                (Some(l), None) => {
                    let (unit, factor) = display_unit(&c.unit);
                    format!("{} (limit {} {unit})", c.name, num(Some(l * factor)))
                }
                (None, _) => c.name.clone(),
            };
            if !soft.contains(&text) {
                soft.push(text);
            }
        }
    }
    if !soft.is_empty() {
        let items: Vec<String> = soft.iter().map(|s| format!("<li>{}</li>", escape(s))).collect();
        let _ = writeln!(h, "<p>Soft limits of this run:</p>\n<ul>{}</ul>", items.concat());
    }
}
