//! `prfit eval`: fitness of normalized parameter vectors for one structure and task
//! (docs/interfaces.md §3, docs/model.md §5.6, §5.7).
//!
//! Particles come from a CSV file (one particle per row, columns in `prfit layout` order) or from
//! `--params` (repeatable, one particle each). In the CSV a leading UTF-8 byte-order mark, blank
//! lines and lines starting with `#` are skipped, and the first row may be a header of exactly the
//! model's parameter names ([`parse_csv`]). Rows are parsed strictly: a value that is not a number
//! is an input error naming the line (exit status 2). `nan`, `inf`, `-inf` parse as such and,
//! like rows with the wrong number of values and bound excursions, give the particle an
//! `invalid_input` result — a fitness, not an error; a stderr warning names each such particle
//! and why ([`warn_invalid`]). All particles of the right length form one batch on a rayon pool
//! of `--threads` threads (at most the available cores); results are printed in input order.
//! With `--detail` every particle is evaluated with its per-sample detail instead (same
//! evaluation; `eval_us` then includes recomputing the chosen mode's samples).

use std::fs;
use std::io::{self, Read, Write};
use std::num::NonZeroUsize;
use std::path::PathBuf;
use std::time::Instant;

use clap::ArgGroup;
use prfit_client::{BatchEvaluator, InProcess};
use prfit_core::evaluation::{Detail, Evaluation, Model, Workspace, evaluate_detail, evaluate_record};
use prfit_core::report::{Names, ParticleJson, physical_values};
use prfit_core::robot::params::ParamError;
use prfit_core::task::Constraint;
use rayon::prelude::*;

use crate::error::CliError;
use crate::evaluator;
use crate::lists::parse_positive;
use crate::model::ModelArgs;
use crate::table::{num, write_table};

/// Arguments of `prfit eval`.
#[derive(Debug, clap::Args)]
#[command(group(ArgGroup::new("particles").required(true).args(["params_file", "params"])))]
pub struct EvalArgs {
    #[command(flatten)]
    model: ModelArgs,

    /// CSV file of particles: one per row, normalized parameters in `prfit layout` order; `-`
    /// reads standard input. A leading UTF-8 byte-order mark, blank lines and lines starting
    /// with `#` are skipped. The first row may be a header: exactly the parameter names of
    /// `prfit layout` in that order; a first row of other non-numeric fields is refused.
    #[arg(long = "params-file", value_name = "CSV")]
    params_file: Option<PathBuf>,

    /// One particle: comma-separated normalized parameters (values may begin with `-`).
    /// Repeat the flag for several particles.
    #[arg(long, value_name = "P1,P2,...", allow_hyphen_values = true, value_parser = parse_row)]
    params: Vec<ParamRow>,

    /// Print a JSON array, one object per particle, instead of tables.
    #[arg(long)]
    json: bool,

    /// Add the per-sample detail of the chosen assembly mode: time, pose, joint angles and
    /// actuator torques.
    #[arg(long)]
    detail: bool,

    /// Worker threads (default: all cores; more than the available cores are not started;
    /// in-process evaluation only).
    #[arg(long, value_name = "N", value_parser = parse_positive)]
    threads: Option<NonZeroUsize>,

    /// Evaluate through a running `prfit-server` over shared memory instead of in-process
    /// (identical results; not with `--detail`).
    #[arg(long, conflicts_with = "detail")]
    server: bool,

    /// Service name of the server (default: `$PRFIT_SERVICE`, else `prfit`).
    #[arg(long, value_name = "NAME", requires = "server")]
    service: Option<String>,
}

/// The normalized parameters of one particle as given on the command line (`--params`).
#[derive(Clone, Debug, PartialEq)]
pub struct ParamRow(Vec<f64>);

/// Parses one particle: comma-separated numbers, whitespace around each ignored; `nan`, `inf`
/// and `-inf` are accepted (they make the particle `invalid_input`). Invisible characters in a
/// bad value are shown escaped (`\u{feff}`).
fn parse_values(s: &str) -> Result<Vec<f64>, String> {
    s.split(',')
        .enumerate()
        .map(|(k, part)| {
            let part = part.trim();
            part.parse::<f64>()
                .map_err(|_| format!("value {} (`{}`) is not a number", k + 1, part.escape_debug()))
        })
        .collect()
}

/// clap value parser of `--params`.
fn parse_row(s: &str) -> Result<ParamRow, String> {
    parse_values(s).map(ParamRow)
}

/// The particles of a run in input order.
#[derive(Debug, Default, PartialEq)]
struct Particles {
    /// Normalized parameter vectors.
    values: Vec<Vec<f64>>,
    /// The 1-based CSV line of each vector (`--params-file`); empty for `--params`.
    lines: Vec<usize>,
}

/// Parses the CSV text of `--params-file` (`source` names it in messages) for a model with the
/// parameter names `names` (layout order). Skipped: a leading UTF-8 byte-order mark, blank
/// lines and lines whose first non-blank character is `#`. The first remaining row is a header
/// if none of its fields is a number: accepted (and skipped) if its fields are `names` in order
/// (ASCII case and surrounding `"` ignored), else an input error with a hint.
fn parse_csv(text: &str, source: &str, names: &[&str]) -> Result<Particles, CliError> {
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    let rows = text.lines().enumerate().map(|(i, line)| (i + 1, line.trim()));
    let data = rows.filter(|(_, line)| !line.is_empty() && !line.starts_with('#'));
    let mut particles = Particles::default();
    for (k, (line, row)) in data.enumerate() {
        let at = |e: String| CliError::Input(format!("{source}: line {line}: {e}"));
        if k == 0 && row.split(',').all(|f| f.trim().parse::<f64>().is_err()) {
            check_header(row, names).map_err(at)?;
            continue;
        }
        particles.values.push(parse_values(row).map_err(at)?);
        particles.lines.push(line);
    }
    Ok(particles)
}

/// Checks a header row (all fields non-numeric) against the layout's parameter `names`.
fn check_header(row: &str, names: &[&str]) -> Result<(), String> {
    let fields: Vec<&str> = row.split(',').map(|f| f.trim().trim_matches('"').trim()).collect();
    let hint = "remove the row, or write the parameter names `prfit layout` lists, in its order";
    if fields.len() != names.len() {
        return Err(format!(
            "header row with {} fields, the model has {} parameters; {hint}",
            fields.len(),
            names.len()
        ));
    }
    match fields.iter().zip(names).position(|(f, n)| !f.eq_ignore_ascii_case(n)) {
        None => Ok(()),
        Some(k) => Err(format!(
            "header field {} is `{}`, the model's parameter {} is `{}`; {hint}",
            k + 1,
            fields[k].escape_debug(),
            k + 1,
            names[k]
        )),
    }
}

/// Warns on stderr about every particle that the evaluation rejects as `invalid_input` by its
/// values — wrong length, a non-finite value, a value outside its bounds (docs/model.md §1.7): one line
/// each with its index (and CSV line), then the count.
fn warn_invalid(model: &Model, particles: &Particles) {
    let mut n_invalid = 0;
    for (k, p) in particles.values.iter().enumerate() {
        let Err(e) = model.layout().validate(p) else { continue };
        n_invalid += 1;
        let at = match particles.lines.get(k) {
            Some(line) => format!("particle {k} (line {line})"),
            None => format!("particle {k}"),
        };
        crate::warn(&format!("{at}: {}; evaluated as invalid_input", invalid_reason(&e)));
    }
    if n_invalid > 0 {
        crate::warn(&format!(
            "{n_invalid} of {} particles are invalid_input by their values",
            particles.values.len()
        ));
    }
}

/// Why a vector is `invalid_input`, with 1-based columns.
fn invalid_reason(e: &ParamError) -> String {
    match *e {
        ParamError::WrongLength { expected, got } => format!("{got} values, the model has {expected}"),
        ParamError::NonFinite { index, name, value } => {
            format!("non-finite value {value} at column {} (`{name}`)", index + 1)
        }
        ParamError::OutOfBounds { index, name, value, lower, upper } => {
            format!(
                "value {value} at column {} (`{name}`) is outside its bounds [{lower}, {upper}]",
                index + 1
            )
        }
    }
}

impl EvalArgs {
    /// The particles in input order; `names` are the model's parameter names (CSV header).
    fn particles(&self, names: &[&str]) -> Result<Particles, CliError> {
        let Some(path) = &self.params_file else {
            return Ok(Particles {
                values: self.params.iter().map(|p| p.0.clone()).collect(),
                lines: Vec::new(),
            });
        };
        let source = path.display().to_string();
        let read_error =
            |e: io::Error| CliError::Input(format!("cannot read parameter file `{source}`: {e}"));
        let text = if source == "-" {
            let mut text = String::new();
            io::stdin().read_to_string(&mut text).map_err(read_error)?;
            text
        } else {
            fs::read_to_string(path).map_err(read_error)?
        };
        parse_csv(&text, &source, names)
    }
}

/// Runs `prfit eval`.
pub fn run(args: &EvalArgs) -> Result<(), CliError> {
    let (model, task_source) = args.model.compile_with_source()?;
    let names: Vec<&str> = model.layout().parameters().iter().map(|p| p.name).collect();
    let input = args.particles(&names)?;
    warn_invalid(&model, &input);
    let particles = &input.values;
    let (results, wall, threads) = if args.detail {
        let local = evaluator::in_process(args.threads)?;
        let start = Instant::now();
        let results = evaluate_with_detail(&local, &model, particles);
        (results, start.elapsed().as_secs_f64(), local.threads())
    } else {
        let mut evaluator =
            evaluator::evaluator(args.server, args.service.as_deref(), args.threads, &task_source)?;
        let start = Instant::now();
        let results = evaluate_particles(evaluator.as_mut(), &model, particles)?;
        (results, start.elapsed().as_secs_f64(), evaluator.threads())
    };

    let mut out = io::stdout().lock();
    let names = Names::new(&model);
    if args.json {
        write_json(&mut out, &names, &results)?;
    } else {
        let heading = Heading { model: &model, task: args.model.task_label(), threads, wall };
        write_report(&mut out, &heading, &names, &results)?;
    }
    out.flush()?;
    Ok(())
}

/// The result of one particle.
struct Outcome {
    evaluation: Evaluation,
    /// Wall time of the evaluation (µs).
    eval_us: f64,
    /// Per-sample detail, with `--detail` only.
    detail: Option<Detail>,
}

/// Evaluates `particles` in input order: the rows of the model's dimension as one batch with
/// `evaluator` (the flat-record path of the server, docs/model.md §9.3: in-process, or through
/// `prfit-server` with `--server`, records decoded with the local model's layout), the others one
/// by one here (the pipeline rejects their length as `invalid_input`; they cannot be sent).
fn evaluate_particles(
    evaluator: &mut dyn BatchEvaluator,
    model: &Model,
    particles: &[Vec<f64>],
) -> Result<Vec<Outcome>, CliError> {
    let (d, w) = (model.dimension(), model.record().width());
    let n_batch = particles.iter().filter(|p| p.len() == d).count();
    let batch: Vec<f64> = particles.iter().filter(|p| p.len() == d).flatten().copied().collect();
    let mut records = vec![f64::NAN; n_batch * w];
    evaluator.evaluate(model, &batch, &mut records).map_err(evaluator::system)?;
    outcomes(model, particles, &records)
}

/// The outcomes of `particles` in input order: the rows of the model's dimension take the
/// `records` (one per such row, in order), the others are evaluated here (`invalid_input`).
fn outcomes(model: &Model, particles: &[Vec<f64>], records: &[f64]) -> Result<Vec<Outcome>, CliError> {
    let (d, w) = (model.dimension(), model.record().width());
    let mut batch_records = records.chunks_exact(w);
    let mut ws = None;
    let mut single = vec![f64::NAN; w];
    particles
        .iter()
        .map(|p| {
            let record = if p.len() == d {
                batch_records.next().unwrap_or(&[])
            } else {
                let ws = ws.get_or_insert_with(|| Workspace::new(model));
                evaluate_record(model, p, ws, &mut single);
                &single[..]
            };
            Evaluation::read_record(model.record(), record)
                .map(|(evaluation, eval_us)| Outcome { evaluation, eval_us, detail: None })
                .ok_or_else(|| CliError::System("malformed result record".to_owned()))
        })
        .collect()
}

/// Evaluates `particles` with their per-sample detail on the pool of `local`, in input order
/// (one workspace per worker split, as in the batch path).
fn evaluate_with_detail(local: &InProcess, model: &Model, particles: &[Vec<f64>]) -> Vec<Outcome> {
    local.install(|| {
        particles
            .par_iter()
            .map_init(
                || Workspace::new(model),
                |ws, p| {
                    let start = Instant::now();
                    let (evaluation, detail) = evaluate_detail(model, p, ws);
                    let eval_us = start.elapsed().as_secs_f64() * 1e6;
                    Outcome { evaluation, eval_us, detail: Some(detail) }
                },
            )
            .collect()
    })
}

/// The JSON array, one particle per line.
fn write_json(out: &mut impl Write, names: &Names, results: &[Outcome]) -> io::Result<()> {
    write!(out, "[")?;
    for (k, outcome) in results.iter().enumerate() {
        writeln!(out, "{}", if k == 0 { "" } else { "," })?;
        let particle = ParticleJson {
            names,
            evaluation: &outcome.evaluation,
            eval_us: outcome.eval_us,
            detail: outcome.detail.as_ref(),
        };
        // `io::Error::from` keeps the kind of a write error (a broken pipe ends quietly).
        serde_json::to_writer(&mut *out, &particle).map_err(io::Error::from)?;
    }
    writeln!(out, "{}]", if results.is_empty() { "" } else { "\n" })
}

/// What the readable report states above the tables.
struct Heading<'a> {
    model: &'a Model,
    task: &'a str,
    threads: usize,
    /// Wall time of the whole batch (s).
    wall: f64,
}

/// Pose and torque columns of the readable detail table.
const DETAIL_COLUMNS: [&str; 13] =
    ["t", "x", "y", "z", "phi1", "phi2", "phi3", "tau1", "tau2", "tau3", "tau4", "tau5", "tau6"];

/// The readable report: a summary line per particle, the normalized objectives, and per particle
/// the physical and constraint values that were reached (and the samples with `--detail`).
fn write_report(out: &mut impl Write, h: &Heading, names: &Names, results: &[Outcome]) -> io::Result<()> {
    let m = h.model;
    writeln!(out, "structure  {} ({}), task {}", m.structure(), m.catalog_entry().name, h.task)?;
    let n_valid = results.iter().filter(|r| r.evaluation.stage.is_valid()).count();
    let plural = if results.len() == 1 { "" } else { "s" };
    writeln!(
        out,
        "{} particle{plural}, {n_valid} valid; {} threads, {:.3} s wall time",
        results.len(),
        h.threads,
        h.wall
    )?;
    if results.is_empty() {
        return Ok(());
    }

    writeln!(out, "\n{:<12}{:<28}{:>14}{:>6}{:>14}", "particle", "stage", "fval", "mode", "eval_us")?;
    for (k, r) in results.iter().enumerate() {
        let e = &r.evaluation;
        let mode = e.assembly_mode.map_or_else(|| "-".to_owned(), |m| m.to_string());
        writeln!(out, "{k:<12}{:<28}{:>14}{mode:>6}{:>14.1}", e.stage.name(), num(e.fval), r.eval_us)?;
    }

    let n_obj = names.objectives.len();
    let labels: Vec<String> = (0..results.len()).map(|k| k.to_string()).collect();
    let rows = labels.iter().zip(results).map(|(l, r)| (l, &r.evaluation.objectives[..n_obj]));
    write_table(out, "normalized objectives (minimized)", &names.objectives, rows)?;

    let hierarchy = Constraint::Hierarchy.name();
    for (k, r) in results.iter().enumerate() {
        let e = &r.evaluation;
        let physical = physical_values(names, e);
        let reached = physical.iter().any(|v| v.is_finite())
            || names.constraints.iter().zip(&e.constraints).any(|(n, g)| *n != hierarchy && g.is_finite());
        if reached {
            writeln!(out, "\nparticle {k}: physical values (SI)")?;
            for ((name, unit), v) in names.physical.iter().zip(&names.units).zip(&physical) {
                writeln!(out, "  {name:<22}{:>14}  {unit}", value_text(*v))?;
            }
            writeln!(out, "particle {k}: constraints G (<= 0 feasible)")?;
            for ((name, hard), v) in names.constraints.iter().zip(&names.hard).zip(&e.constraints) {
                let kind = if *hard { "hard" } else { "soft" };
                writeln!(out, "  {name:<22}{:>14}  {kind}", value_text(*v))?;
            }
        }
        if let Some(detail) = &r.detail {
            let title = format!(
                "particle {k}: {} samples of the chosen mode (s; x in frame 0, m and rad; tau in Nm; \
                 joint angles q with --json)",
                detail.samples.len()
            );
            let rows: Vec<[f64; 13]> = detail
                .samples
                .iter()
                .map(|d| {
                    let mut row = [d.t; 13];
                    row[1..7].copy_from_slice(&d.x);
                    row[7..].copy_from_slice(&d.tau);
                    row
                })
                .collect();
            let labels: Vec<String> = (0..rows.len()).map(|i| i.to_string()).collect();
            write_table(out, &title, &DETAIL_COLUMNS, labels.iter().zip(rows.iter().map(|r| &r[..])))?;
        }
    }
    Ok(())
}

/// A number, or `-` when not reached.
fn value_text(v: f64) -> String {
    if v.is_finite() { num(v) } else { "-".to_owned() }
}

#[cfg(test)]
mod tests {
    use super::*;
    use prfit_core::evaluation::DetailSample;
    use prfit_core::task::Task;

    #[test]
    fn values_parse_with_signs_and_non_finite_words() {
        assert_eq!(parse_values(" -0.5, 2,3e-1 ").unwrap(), [-0.5, 2.0, 0.3]);
        let v = parse_values("nan,NaN,inf,-inf,+Infinity").unwrap();
        assert!(v[0].is_nan() && v[1].is_nan());
        assert_eq!(v[2..], [f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY]);
        assert!(parse_values("1,,2").unwrap_err().contains("value 2 (``)"));
        assert!(parse_values("1;2").unwrap_err().contains("value 1 (`1;2`)"));
    }

    #[test]
    fn csv_errors_name_the_line_and_blank_lines_are_skipped() {
        let names = ["scale", "leg_a2"];
        let rows = parse_csv("1,2\r\n\n  \n3,4,5\n", "x.csv", &names).unwrap();
        assert_eq!(rows.values, vec![vec![1.0, 2.0], vec![3.0, 4.0, 5.0]]);
        assert_eq!(rows.lines, [1, 4]);
        let e = parse_csv("1,2\n\nscale,leg_a2\n", "x.csv", &names).unwrap_err().to_string();
        assert_eq!(e, "x.csv: line 3: value 1 (`scale`) is not a number");
        let e = parse_csv("1,x\u{200b}\n", "x.csv", &names).unwrap_err().to_string();
        assert_eq!(e, "x.csv: line 1: value 2 (`x\\u{200b}`) is not a number");
    }

    #[test]
    fn csv_bom_comments_and_header() {
        let names = ["scale", "leg_a2"];
        let text = "\u{feff}# comment\n\n \"Scale\", leg_a2\n  # more\n1,2\n";
        let rows = parse_csv(text, "x.csv", &names).unwrap();
        assert_eq!((rows.values, rows.lines), (vec![vec![1.0, 2.0]], vec![5]));
        let e = parse_csv("a,b,c\n1,2\n", "x.csv", &names).unwrap_err().to_string();
        assert!(e.starts_with("x.csv: line 1: header row with 3 fields, the model has 2 parameters"), "{e}");
        let e = parse_csv("scale,leg_b\n", "x.csv", &names).unwrap_err().to_string();
        assert!(e.contains("header field 2 is `leg_b`, the model's parameter 2 is `leg_a2`"), "{e}");
        // Only the first row may be a header.
        assert!(parse_csv("1,2\nscale,leg_a2\n", "x.csv", &names).is_err());
    }

    #[test]
    fn json_object_keys_order_and_nulls() {
        let model = Model::compile("6-RUS:G6P4", Task::hrc(), "hrc").unwrap();
        let names = Names::new(&model);
        let mut one = InProcess::with_threads(1).unwrap();
        let results =
            evaluate_particles(&mut one, &model, &[vec![f64::NAN; model.dimension()], vec![]]).unwrap();
        let mut out = Vec::new();
        write_json(&mut out, &names, &results).unwrap();
        let text = String::from_utf8(out).unwrap();
        let v: serde_json::Value = serde_json::from_str(&text).unwrap();
        assert_eq!(v.as_array().unwrap().len(), 2);
        let keys = ["fval", "stage", "objectives", "physical", "constraints", "assembly_mode", "eval_us"];
        let first = text.lines().nth(1).unwrap();
        let mut at = 0;
        for k in keys {
            let pos = first.find(&format!("\"{k}\":")).unwrap_or_else(|| panic!("{k} missing"));
            assert!(pos >= at, "{k} out of order");
            at = pos;
        }
        // Map keys in layout order (not sorted): constraints, then the physical extras.
        let names_at = |list: &[&str]| -> Vec<usize> {
            list.iter().map(|n| first.find(&format!("\"{n}\":")).expect("key present")).collect()
        };
        let positions = names_at(&names.constraints);
        assert!(positions.windows(2).all(|w| w[0] < w[1]), "{first}");
        assert!(first.find("\"link_outer_diameter\"") < first.find("\"constraints\""));
        for p in v.as_array().unwrap() {
            assert_eq!(p["stage"], "invalid_input");
            assert_eq!(p["fval"], 1e14);
            assert!(p["assembly_mode"].is_null() && p["physical"]["f1"].is_null());
            assert!(p["physical"]["link_wall_thickness"].is_null());
            assert!(p["physical"]["elbow_sign_1"].is_null());
        }
        let mut empty = Vec::new();
        write_json(&mut empty, &names, &[]).unwrap();
        assert_eq!(String::from_utf8(empty).unwrap(), "[]\n");
    }

    /// An outcome with two detail samples, the second with non-finite values.
    fn detailed(model: &Model) -> Outcome {
        let mut ws = Workspace::new(model);
        let evaluation = prfit_core::evaluation::evaluate(model, &[f64::NAN], &mut ws);
        let sample =
            DetailSample { t: 0.01, x: [0.1, 0.2, 0.9, 0.0, 0.1, -0.2], q: [[0.5; 6]; 6], tau: [1.5; 6] };
        let mut second = sample;
        second.t = f64::NAN;
        second.q[5][4] = f64::INFINITY;
        second.tau[2] = f64::NAN;
        Outcome { evaluation, eval_us: 3.0, detail: Some(Detail { samples: vec![sample, second] }) }
    }

    #[test]
    fn detail_json_per_sample() {
        let model = Model::compile("6-RUS:G6P4", Task::hrc(), "hrc").unwrap();
        let names = Names::new(&model);
        let mut out = Vec::new();
        write_json(&mut out, &names, &[detailed(&model)]).unwrap();
        let v: serde_json::Value = serde_json::from_slice(&out).unwrap();
        let detail = v[0]["detail"].as_array().expect("detail array");
        assert_eq!(detail.len(), 2);
        let s0 = detail[0].as_object().unwrap();
        assert_eq!(s0.keys().map(String::as_str).collect::<Vec<_>>(), ["q", "t", "tau", "x"]);
        assert_eq!(detail[0]["t"], 0.01);
        assert_eq!(detail[0]["x"][2], 0.9);
        assert_eq!(detail[0]["q"].as_array().unwrap().len(), 6);
        assert_eq!(detail[0]["q"][5].as_array().unwrap().len(), 6);
        assert!(detail[1]["t"].is_null() && detail[1]["q"][5][4].is_null() && detail[1]["tau"][2].is_null());
        assert_eq!(detail[1]["tau"][1], 1.5);
        // Without --detail there is no key at all.
        let plain = Outcome { detail: None, ..detailed(&model) };
        let mut out = Vec::new();
        write_json(&mut out, &names, &[plain]).unwrap();
        let v: serde_json::Value = serde_json::from_slice(&out).unwrap();
        assert!(v[0].get("detail").is_none());
    }

    #[test]
    fn readable_report_lists_particles_and_samples() {
        let model = Model::compile("6-RUS:G6P4", Task::hrc(), "hrc").unwrap();
        let names = Names::new(&model);
        let heading = Heading { model: &model, task: "hrc", threads: 2, wall: 0.5 };
        let mut out = Vec::new();
        write_report(&mut out, &heading, &names, &[detailed(&model)]).unwrap();
        let text = String::from_utf8(out).unwrap();
        for s in ["6-RUS:G6P4 (P6RRRRRR10V6G6P4A1), task hrc", "1 particle, 0 valid", "invalid_input", "tau6"]
        {
            assert!(text.contains(s), "`{s}` missing:\n{text}");
        }
        assert!(text.contains("2 samples of the chosen mode"), "{text}");
    }
}
