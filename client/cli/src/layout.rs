//! `prfit layout --structure NAME [--task FILE|hrc] [--json]`: the parameter vector, objectives,
//! constraints and flat record of one model (INTERFACES.md §3, SPEC.md §1.7, §5.3, §5.4, §9.3).

use std::io::{self, Write};

use prfit_core::evaluation::Model;
use prfit_core::evaluation::model::{RECORD_EXTRAS, RECORD_HEAD};
use serde::Serialize;

use crate::error::CliError;
use crate::model::ModelArgs;
use crate::table::num;

/// Arguments of `prfit layout`.
#[derive(Debug, clap::Args)]
pub struct LayoutArgs {
    #[command(flatten)]
    model: ModelArgs,

    /// Print one JSON object instead of tables.
    #[arg(long)]
    json: bool,
}

/// Runs `prfit layout`.
pub fn run(args: &LayoutArgs) -> Result<(), CliError> {
    let model = args.model.compile()?;
    let layout = LayoutJson::new(&model);
    let mut out = io::stdout().lock();
    if args.json {
        serde_json::to_writer(&mut out, &layout).map_err(io::Error::other)?;
        writeln!(out)?;
    } else {
        write_report(&mut out, &layout, args.model.task_label())?;
    }
    out.flush()?;
    Ok(())
}

/// The `prfit layout --json` object: the keys of INTERFACES.md §3 in that order, plus
/// `model_id` (16 hex digits, SPEC.md §9.3) and `record` (the flat record layout).
#[derive(Debug, Serialize)]
pub struct LayoutJson<'a> {
    structure: String,
    catalog_name: &'a str,
    model_id: String,
    parameters: Vec<ParameterJson<'a>>,
    objectives: Vec<ObjectiveJson>,
    constraints: Vec<ConstraintJson>,
    record: RecordJson,
}

/// One normalized parameter (SPEC.md §1.7).
#[derive(Debug, Serialize)]
struct ParameterJson<'a> {
    name: &'static str,
    lower: f64,
    upper: f64,
    unit: &'static str,
    meaning: &'a str,
}

/// One reported objective (SPEC.md §5.3); `direction` of the physical value.
#[derive(Debug, Serialize)]
struct ObjectiveJson {
    name: &'static str,
    direction: &'static str,
    unit: &'static str,
}

/// One reported constraint (SPEC.md §5.4); `limit` is `null` where it depends on the joint kind.
#[derive(Debug, Serialize)]
struct ConstraintJson {
    name: &'static str,
    hard: bool,
    limit: Option<f64>,
    unit: &'static str,
}

/// The flat per-particle record of the wire (SPEC.md §9.3): `fields` names every entry in order
/// (`obj_norm:<o>`, `obj_phys:<o>`, `g:<c>`), `objective_weights` are the aggregate weights of
/// the objectives (0 = reported only).
#[derive(Debug, Serialize)]
struct RecordJson {
    width: usize,
    fields: Vec<String>,
    objective_weights: Vec<f64>,
}

impl<'a> LayoutJson<'a> {
    /// The layout of `model`.
    pub fn new(model: &'a Model) -> Self {
        let record = model.record();
        let parameters = model
            .layout()
            .parameters()
            .iter()
            .map(|p| ParameterJson {
                name: p.name,
                lower: p.lower,
                upper: p.upper,
                unit: p.unit,
                meaning: &p.meaning,
            })
            .collect();
        let objectives = record
            .objectives
            .iter()
            .map(|o| ObjectiveJson { name: o.name(), direction: o.direction().name(), unit: o.unit() })
            .collect();
        let constraints = record
            .constraints
            .iter()
            .map(|c| ConstraintJson {
                name: c.constraint.name(),
                hard: c.hard,
                limit: c.limit.filter(|v| v.is_finite()),
                unit: c.unit,
            })
            .collect();
        let mut fields: Vec<String> = RECORD_HEAD.iter().map(|s| s.to_string()).collect();
        fields.extend(record.objectives.iter().map(|o| format!("obj_norm:{}", o.name())));
        fields.extend(record.objectives.iter().map(|o| format!("obj_phys:{}", o.name())));
        fields.extend(record.constraints.iter().map(|c| format!("g:{}", c.constraint.name())));
        fields.extend(RECORD_EXTRAS.iter().map(|s| s.to_string()));
        debug_assert_eq!(fields.len(), record.width());
        LayoutJson {
            structure: model.structure().short_name(),
            catalog_name: &model.catalog_entry().name,
            model_id: format!("{:016x}", model.id()),
            parameters,
            objectives,
            constraints,
            record: RecordJson { width: record.width(), fields, objective_weights: record.weights.clone() },
        }
    }
}

/// The readable report: the same content as tables.
fn write_report(out: &mut impl Write, l: &LayoutJson, task: &str) -> io::Result<()> {
    writeln!(out, "structure     {}", l.structure)?;
    writeln!(out, "catalog name  {}", l.catalog_name)?;
    writeln!(out, "task          {task}")?;
    writeln!(out, "model id      {}", l.model_id)?;

    writeln!(out, "\nparameters ({}; CSV column order)", l.parameters.len())?;
    writeln!(out, "{:>3}  {:<24}{:>14}{:>14}  {:<5} meaning", "#", "name", "lower", "upper", "unit")?;
    for (k, p) in l.parameters.iter().enumerate() {
        writeln!(
            out,
            "{:>3}  {:<24}{:>14}{:>14}  {:<5} {}",
            k + 1,
            p.name,
            num(p.lower),
            num(p.upper),
            p.unit,
            p.meaning
        )?;
    }

    writeln!(out, "\nobjectives (normalized values are minimized)")?;
    writeln!(out, "{:<16}{:<11}{:<7}{:>8}", "name", "direction", "unit", "weight")?;
    for (o, w) in l.objectives.iter().zip(&l.record.objective_weights) {
        writeln!(out, "{:<16}{:<11}{:<7}{:>8}", o.name, o.direction, o.unit, w)?;
    }

    writeln!(out, "\nconstraints (G <= 0 feasible)")?;
    writeln!(out, "{:<20}{:<6}{:>14}  unit", "name", "kind", "limit")?;
    for c in &l.constraints {
        let limit = c.limit.map_or_else(|| "-".to_owned(), num);
        let kind = if c.hard { "hard" } else { "soft" };
        writeln!(out, "{:<20}{:<6}{:>14}  {}", c.name, kind, limit, c.unit)?;
    }

    writeln!(out, "\nrecord ({} values per particle)", l.record.width)?;
    writeln!(out, "{}", l.record.fields.join(" "))
}

#[cfg(test)]
mod tests {
    use super::*;
    use prfit_core::task::Task;

    #[test]
    fn json_keys_and_record_fields() {
        let model = Model::compile("6-RUS:G6P4", Task::hrc(), "hrc").unwrap();
        let l = LayoutJson::new(&model);
        let text = serde_json::to_string(&l).unwrap();
        let v: serde_json::Value = serde_json::from_str(&text).unwrap();
        let keys = ["structure", "catalog_name", "model_id", "parameters", "objectives", "constraints"];
        let mut at = 0;
        for k in keys.iter().chain(&["record"]) {
            let pos = text.find(&format!("\"{k}\":")).unwrap_or_else(|| panic!("{k} missing"));
            assert!(pos >= at, "{k} out of order");
            at = pos;
        }
        assert_eq!(v["model_id"].as_str().unwrap().len(), 16);
        assert_eq!(v["record"]["fields"].as_array().unwrap().len(), model.record().width());
        assert_eq!(v["record"]["width"], model.record().width());
        assert_eq!(v["record"]["fields"][4], "obj_norm:f1");
        let mut out = Vec::new();
        write_report(&mut out, &l, "hrc").unwrap();
        let report = String::from_utf8(out).unwrap();
        for s in ["P6RRRRRR10V6G6P4A1", "base_pair_distance", "f6", "hierarchy", "link_wall_thickness"] {
            assert!(report.contains(s), "`{s}` missing:\n{report}");
        }
    }
}
