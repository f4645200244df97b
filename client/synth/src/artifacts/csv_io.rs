//! `pareto.csv`, `structures/<NAME>/pareto.csv` and `structures/<NAME>/parameters.csv`
//! (docs/interfaces.md §5).
//!
//! Floats are written with Rust's shortest round-trip `Display` (bit-exact on reading; `-0`,
//! `inf` and `-inf` included); NaN, missing parameters and absent values are empty fields.

use std::fs::File;
use std::io::{BufReader, BufWriter};
use std::path::Path;

use super::ArtifactError;
use super::table::{ObjectiveValue, ParametersTable, ParetoExtra, ParetoRow, ParetoTable};

/// Writes `table` as CSV with a header row.
pub(super) fn write_pareto_csv(table: &ParetoTable, path: &Path) -> Result<(), ArtifactError> {
    let csv_err = |source| ArtifactError::Csv { path: path.to_owned(), source };
    let file = File::create(path).map_err(ArtifactError::io(path))?;
    let mut w = ::csv::Writer::from_writer(BufWriter::new(file));
    w.write_record(table.header()).map_err(csv_err)?;
    let mut record: Vec<String> = Vec::new();
    for row in &table.rows {
        record.clear();
        record.push(row.structure.clone());
        record.extend(row.params.iter().map(|&v| field(v)));
        for o in &row.objectives {
            record.push(field(o.phys));
            record.push(field(o.norm));
        }
        record.push(row.soft_ok.to_string());
        let x = &row.extra;
        record.push(x.assembly_mode.map(|m| m.to_string()).unwrap_or_default());
        record.push(x.elbow_signs.clone().unwrap_or_default());
        record.extend([x.rated_power_w, x.link_outer_diameter_m, x.link_wall_thickness_m].map(field));
        w.write_record(&record).map_err(csv_err)?;
    }
    w.flush().map_err(ArtifactError::io(path))
}

/// Reads a Pareto table written by `prfit synth` (header and typed rows).
pub fn read_pareto_csv(path: impl AsRef<Path>) -> Result<ParetoTable, ArtifactError> {
    let path = path.as_ref();
    let csv_err = |source| ArtifactError::Csv { path: path.to_owned(), source };
    let file = File::open(path).map_err(ArtifactError::io(path))?;
    let mut r = ::csv::ReaderBuilder::new().has_headers(true).from_reader(BufReader::new(file));
    let header: Vec<String> = r.headers().map_err(csv_err)?.iter().map(str::to_owned).collect();
    let (parameters, objectives) =
        ParetoTable::layout_from_header(&header).map_err(|m| ArtifactError::format(path, m))?;
    let mut rows = Vec::new();
    for (line, record) in r.records().enumerate() {
        let record = record.map_err(csv_err)?;
        let bad = |what: &str, text: &str| {
            ArtifactError::format(path, format!("data row {}: {what} {text:?}", line + 1))
        };
        // The reader rejects records whose length differs from the header's.
        let cell = |k: usize| record.get(k).unwrap_or_default();
        let num = |k: usize| -> Result<Option<f64>, ArtifactError> {
            match cell(k) {
                "" => Ok(None),
                t => t.parse::<f64>().map(Some).map_err(|_| bad("not a number:", t)),
            }
        };
        let params = (0..parameters).map(|j| num(1 + j)).collect::<Result<_, _>>()?;
        let base = 1 + parameters;
        let objectives_row = objectives
            .iter()
            .enumerate()
            .map(|(k, name)| {
                Ok(ObjectiveValue {
                    name: name.clone(),
                    phys: num(base + 2 * k)?,
                    norm: num(base + 2 * k + 1)?,
                })
            })
            .collect::<Result<_, ArtifactError>>()?;
        let at = ParetoTable::soft_ok_column(&header);
        let soft_ok = match cell(at) {
            "true" => true,
            "false" => false,
            t => return Err(bad("soft_ok is neither true nor false:", t)),
        };
        let assembly_mode = match cell(at + 1) {
            "" => None,
            t => Some(t.parse::<i32>().map_err(|_| bad("assembly_mode is not an integer:", t))?),
        };
        let elbow_signs = match cell(at + 2) {
            "" => None,
            t if t.len() == 6 && t.bytes().all(|b| matches!(b, b'+' | b'-' | b'0')) => Some(t.to_owned()),
            t => return Err(bad("elbow_signs is not six of +, -, 0:", t)),
        };
        let extra = ParetoExtra {
            assembly_mode,
            elbow_signs,
            rated_power_w: num(at + 3)?,
            link_outer_diameter_m: num(at + 4)?,
            link_wall_thickness_m: num(at + 5)?,
        };
        rows.push(ParetoRow {
            structure: cell(0).to_owned(),
            params,
            objectives: objectives_row,
            soft_ok,
            extra,
        });
    }
    Ok(ParetoTable { parameters, objectives, rows })
}

/// Writes a parameters table as CSV with a header row.
pub(super) fn write_parameters_csv(table: &ParametersTable, path: &Path) -> Result<(), ArtifactError> {
    let csv_err = |source| ArtifactError::Csv { path: path.to_owned(), source };
    let file = File::create(path).map_err(ArtifactError::io(path))?;
    let mut w = ::csv::Writer::from_writer(BufWriter::new(file));
    w.write_record(&table.columns).map_err(csv_err)?;
    for row in &table.rows {
        w.write_record(row.iter().map(|&v| field(v))).map_err(csv_err)?;
    }
    w.flush().map_err(ArtifactError::io(path))
}

/// Reads `structures/<NAME>/parameters.csv` (header and numeric rows).
pub fn read_parameters_csv(path: impl AsRef<Path>) -> Result<ParametersTable, ArtifactError> {
    let path = path.as_ref();
    let csv_err = |source| ArtifactError::Csv { path: path.to_owned(), source };
    let file = File::open(path).map_err(ArtifactError::io(path))?;
    let mut r = ::csv::ReaderBuilder::new().has_headers(true).from_reader(BufReader::new(file));
    let columns: Vec<String> = r.headers().map_err(csv_err)?.iter().map(str::to_owned).collect();
    let mut rows = Vec::new();
    for (line, record) in r.records().enumerate() {
        let record = record.map_err(csv_err)?;
        let row = record
            .iter()
            .map(|t| match t {
                "" => Ok(None),
                t => t.parse::<f64>().map(Some).map_err(|_| {
                    ArtifactError::format(path, format!("data row {}: not a number: {t:?}", line + 1))
                }),
            })
            .collect::<Result<_, _>>()?;
        rows.push(row);
    }
    Ok(ParametersTable { columns, rows })
}

/// A float field: shortest round-trip text, empty for `None`.
fn field(v: Option<f64>) -> String {
    v.map(|x| x.to_string()).unwrap_or_default()
}
