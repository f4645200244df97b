//! `pareto.csv` and `structures/<NAME>/pareto.csv` (docs/interfaces.md §5).
//!
//! Floats are written with Rust's shortest round-trip `Display` (bit-exact on reading; `-0`,
//! `inf` and `-inf` included); NaN and missing parameters are empty fields.

use std::fs::File;
use std::io::{BufReader, BufWriter};
use std::path::Path;

use super::ArtifactError;
use super::table::{ObjectiveValue, ParetoRow, ParetoTable};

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
        let soft_ok = match cell(header.len() - 1) {
            "true" => true,
            "false" => false,
            t => return Err(bad("soft_ok is neither true nor false:", t)),
        };
        rows.push(ParetoRow { structure: cell(0).to_owned(), params, objectives: objectives_row, soft_ok });
    }
    Ok(ParetoTable { parameters, objectives, rows })
}

/// A float field: shortest round-trip text, empty for `None`.
fn field(v: Option<f64>) -> String {
    v.map(|x| x.to_string()).unwrap_or_default()
}
