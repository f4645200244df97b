//! `prfit layout --structure NAME [--task FILE|hrc] [--json]`: the parameter vector, objectives,
//! constraints and flat record of one model (docs/interfaces.md §3, docs/model.md §1.7, §5.3, §5.4, §9.3).

use std::io::{self, Write};

use prfit_core::report::LayoutJson;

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
        serde_json::to_writer(&mut out, &layout).map_err(io::Error::from)?;
        writeln!(out)?;
    } else {
        write_report(&mut out, &layout, args.model.task_label())?;
    }
    out.flush()?;
    Ok(())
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
    use prfit_core::evaluation::Model;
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
