//! `particles.parquet` and the Parquet twins of the Pareto tables (docs/interfaces.md §5), written
//! with the low-level Parquet API: a schema message, one row group per
//! [`ROW_GROUP_ROWS`](super::ROW_GROUP_ROWS) rows, SNAPPY pages, definition levels for the
//! optional columns (NaN and missing parameters are NULL).

use std::fs::File;
use std::path::Path;
use std::sync::Arc;

use parquet::basic::Compression;
use parquet::column::writer::ColumnWriter;
use parquet::data_type::ByteArray;
use parquet::file::properties::WriterProperties;
use parquet::file::reader::FileReader;
use parquet::file::serialized_reader::SerializedFileReader;
use parquet::file::writer::SerializedFileWriter;
use parquet::record::Field;
use parquet::schema::parser::parse_message_type;

use super::table::{
    self, ObjectiveValue, PARETO_EXTRA_COLUMNS, ParetoExtra, ParetoRow, ParetoTable, ParticleRow,
};
use super::{ArtifactError, ROW_GROUP_ROWS};
use crate::data::{SynthResult, elbow_signs_text};

/// Physical column type.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Kind {
    Utf8,
    Int32,
    Double,
    Bool,
}

/// One column of a schema.
struct ColumnSpec {
    name: String,
    kind: Kind,
    optional: bool,
}

impl ColumnSpec {
    fn new(name: impl Into<String>, kind: Kind, optional: bool) -> Self {
        Self { name: name.into(), kind, optional }
    }
}

/// One value of a row (`None` = NULL).
enum Cell<'a> {
    Str(&'a str),
    /// An optional string, owned (built per row).
    Text(Option<String>),
    Int(Option<i32>),
    Double(Option<f64>),
    Bool(bool),
}

/// Buffered values of one column of the current row group.
enum Values {
    Utf8(Vec<ByteArray>),
    Int32(Vec<i32>),
    Double(Vec<f64>),
    Bool(Vec<bool>),
}

/// A column's values and, for optional columns, its definition levels (1 = value, 0 = NULL).
struct Buffer {
    values: Values,
    def: Option<Vec<i16>>,
}

/// Row-wise writer of a flat table.
struct TableWriter<'p> {
    path: &'p Path,
    writer: SerializedFileWriter<File>,
    buffers: Vec<Buffer>,
    rows: usize,
    group_rows: usize,
}

impl<'p> TableWriter<'p> {
    /// Creates `path` with the flat schema `message <message> { columns }`, writing a row group
    /// every `group_rows` rows.
    fn create(
        path: &'p Path,
        message: &str,
        columns: &[ColumnSpec],
        group_rows: usize,
    ) -> Result<Self, ArtifactError> {
        let mut text = format!("message {message} {{\n");
        for c in columns {
            if c.name.is_empty() || !c.name.bytes().all(|b| b.is_ascii_alphanumeric() || b == b'_') {
                return Err(ArtifactError::Inconsistent(format!(
                    "unusable Parquet column name {:?}",
                    c.name
                )));
            }
            let repetition = if c.optional { "optional" } else { "required" };
            let ty = match c.kind {
                Kind::Utf8 => "binary",
                Kind::Int32 => "int32",
                Kind::Double => "double",
                Kind::Bool => "boolean",
            };
            let annotation = if c.kind == Kind::Utf8 { " (UTF8)" } else { "" };
            text.push_str(&format!("  {repetition} {ty} {}{annotation};\n", c.name));
        }
        text.push('}');
        let pq = |source| ArtifactError::Parquet { path: path.to_owned(), source };
        let schema = parse_message_type(&text).map_err(pq)?;
        let props = WriterProperties::builder().set_compression(Compression::SNAPPY).build();
        let file = File::create(path).map_err(ArtifactError::io(path))?;
        let writer = SerializedFileWriter::new(file, Arc::new(schema), Arc::new(props)).map_err(pq)?;
        let buffers = columns
            .iter()
            .map(|c| Buffer {
                values: match c.kind {
                    Kind::Utf8 => Values::Utf8(Vec::new()),
                    Kind::Int32 => Values::Int32(Vec::new()),
                    Kind::Double => Values::Double(Vec::new()),
                    Kind::Bool => Values::Bool(Vec::new()),
                },
                def: c.optional.then(Vec::new),
            })
            .collect();
        Ok(Self { path, writer, buffers, rows: 0, group_rows: group_rows.max(1) })
    }

    /// Appends one row (one cell per column, in schema order).
    fn push(&mut self, row: &[Cell]) -> Result<(), ArtifactError> {
        if row.len() != self.buffers.len() {
            return Err(ArtifactError::format(self.path, "row length differs from the schema"));
        }
        for (b, cell) in self.buffers.iter_mut().zip(row) {
            let defined = match (&mut b.values, cell) {
                (Values::Utf8(v), Cell::Str(s)) => {
                    v.push(ByteArray::from(*s));
                    true
                }
                (Values::Utf8(v), Cell::Text(x)) => {
                    x.as_deref().map(|s| v.push(ByteArray::from(s))).is_some()
                }
                (Values::Int32(v), Cell::Int(x)) => x.map(|x| v.push(x)).is_some(),
                (Values::Double(v), Cell::Double(x)) => x.map(|x| v.push(x)).is_some(),
                (Values::Bool(v), Cell::Bool(x)) => {
                    v.push(*x);
                    true
                }
                _ => return Err(ArtifactError::format(self.path, "cell type differs from the schema")),
            };
            match &mut b.def {
                Some(def) => def.push(i16::from(defined)),
                None if !defined => {
                    return Err(ArtifactError::format(self.path, "NULL in a required column"));
                }
                None => {}
            }
        }
        self.rows += 1;
        if self.rows >= self.group_rows { self.flush_group() } else { Ok(()) }
    }

    /// Writes the buffered rows as one row group.
    fn flush_group(&mut self) -> Result<(), ArtifactError> {
        if self.rows == 0 {
            return Ok(());
        }
        let path = self.path;
        let pq = |source| ArtifactError::Parquet { path: path.to_owned(), source };
        let mut group = self.writer.next_row_group().map_err(pq)?;
        for b in &mut self.buffers {
            let mut column = group
                .next_column()
                .map_err(pq)?
                .ok_or_else(|| ArtifactError::format(path, "missing column"))?;
            let def = b.def.as_deref();
            let written = match (column.untyped(), &b.values) {
                (ColumnWriter::ByteArrayColumnWriter(w), Values::Utf8(v)) => w.write_batch(v, def, None),
                (ColumnWriter::Int32ColumnWriter(w), Values::Int32(v)) => w.write_batch(v, def, None),
                (ColumnWriter::DoubleColumnWriter(w), Values::Double(v)) => w.write_batch(v, def, None),
                (ColumnWriter::BoolColumnWriter(w), Values::Bool(v)) => w.write_batch(v, def, None),
                _ => return Err(ArtifactError::format(path, "column writer type differs from the schema")),
            };
            written.map_err(pq)?;
            column.close().map_err(pq)?;
            match &mut b.values {
                Values::Utf8(v) => v.clear(),
                Values::Int32(v) => v.clear(),
                Values::Double(v) => v.clear(),
                Values::Bool(v) => v.clear(),
            }
            if let Some(d) = &mut b.def {
                d.clear();
            }
        }
        group.close().map_err(pq)?;
        self.rows = 0;
        Ok(())
    }

    /// Writes the last row group and the footer.
    fn finish(mut self) -> Result<(), ArtifactError> {
        self.flush_group()?;
        let path = self.path;
        self.writer
            .close()
            .map(|_| ())
            .map_err(|source| ArtifactError::Parquet { path: path.to_owned(), source })
    }
}

/// Writes `particles.parquet`: every particle of every structure, in run and evaluation order.
pub(super) fn write_particles_parquet(result: &SynthResult, path: &Path) -> Result<(), ArtifactError> {
    let n = table::param_count(result.structures.iter());
    let names = table::objective_names(result.structures.iter());
    let mut columns = vec![
        ColumnSpec::new("structure", Kind::Utf8, false),
        ColumnSpec::new("iteration", Kind::Int32, false),
    ];
    columns.extend(table::param_columns(n).map(|c| ColumnSpec::new(c, Kind::Double, true)));
    columns.extend([
        ColumnSpec::new("fval", Kind::Double, false),
        ColumnSpec::new("stage", Kind::Utf8, false),
        ColumnSpec::new("stage_code", Kind::Int32, false),
        ColumnSpec::new("assembly_mode", Kind::Int32, true),
        ColumnSpec::new("elbow_signs", Kind::Utf8, true),
    ]);
    columns.extend(table::objective_columns(&names).map(|c| ColumnSpec::new(c, Kind::Double, true)));
    columns
        .extend([ColumnSpec::new("valid", Kind::Bool, false), ColumnSpec::new("soft_ok", Kind::Bool, false)]);

    let mut w = TableWriter::create(path, "particles", &columns, ROW_GROUP_ROWS)?;
    let mut row = Vec::with_capacity(columns.len());
    for run in &result.structures {
        let indices = table::objective_indices(run, &names);
        for p in &run.particles {
            let iteration = i32::try_from(p.iteration).map_err(|_| {
                ArtifactError::Inconsistent(format!("iteration {} out of range", p.iteration))
            })?;
            let value =
                |v: &[f64], k: Option<usize>| k.and_then(|k| v.get(k)).copied().and_then(table::value);
            row.clear();
            row.push(Cell::Str(&run.name));
            row.push(Cell::Int(Some(iteration)));
            row.extend((0..n).map(|j| Cell::Double(p.params.get(j).copied().and_then(table::value))));
            row.push(Cell::Double(Some(p.fval)));
            row.push(Cell::Str(p.stage.name()));
            row.push(Cell::Int(Some(i32::from(p.stage.code()))));
            row.push(Cell::Int(p.assembly_mode.map(i32::from)));
            row.push(Cell::Text(p.elbow_signs.as_ref().map(elbow_signs_text)));
            for &k in &indices {
                row.push(Cell::Double(value(&p.phys, k)));
                row.push(Cell::Double(value(&p.norm, k)));
            }
            row.push(Cell::Bool(p.is_valid()));
            row.push(Cell::Bool(p.soft_ok(&run.constraints)));
            w.push(&row)?;
        }
    }
    w.finish()
}

/// Writes a Pareto table with the columns of its CSV form.
pub(super) fn write_pareto_parquet(t: &ParetoTable, path: &Path) -> Result<(), ArtifactError> {
    write_pareto_parquet_grouped(t, path, ROW_GROUP_ROWS)
}

/// [`write_pareto_parquet`] with row groups of `group_rows` rows.
pub(super) fn write_pareto_parquet_grouped(
    t: &ParetoTable,
    path: &Path,
    group_rows: usize,
) -> Result<(), ArtifactError> {
    let mut columns = vec![ColumnSpec::new("structure", Kind::Utf8, false)];
    columns.extend(table::param_columns(t.parameters).map(|c| ColumnSpec::new(c, Kind::Double, true)));
    columns.extend(table::objective_columns(&t.objectives).map(|c| ColumnSpec::new(c, Kind::Double, true)));
    columns.push(ColumnSpec::new("soft_ok", Kind::Bool, false));
    let extra_kinds = [Kind::Int32, Kind::Utf8, Kind::Double, Kind::Double, Kind::Double];
    columns.extend(PARETO_EXTRA_COLUMNS.iter().zip(extra_kinds).map(|(c, k)| ColumnSpec::new(*c, k, true)));
    let mut w = TableWriter::create(path, "pareto", &columns, group_rows)?;
    let mut row = Vec::with_capacity(columns.len());
    for r in &t.rows {
        row.clear();
        row.push(Cell::Str(&r.structure));
        row.extend(r.params.iter().map(|&v| Cell::Double(v)));
        for o in &r.objectives {
            row.push(Cell::Double(o.phys));
            row.push(Cell::Double(o.norm));
        }
        row.push(Cell::Bool(r.soft_ok));
        let x = &r.extra;
        row.push(Cell::Int(x.assembly_mode));
        row.push(Cell::Text(x.elbow_signs.clone()));
        row.extend([x.rated_power_w, x.link_outer_diameter_m, x.link_wall_thickness_m].map(Cell::Double));
        w.push(&row)?;
    }
    w.finish()
}

/// Column names and rows (fields in schema order) of a Parquet file.
fn read_rows(path: &Path) -> Result<(Vec<String>, Vec<Vec<Field>>), ArtifactError> {
    let pq = |source| ArtifactError::Parquet { path: path.to_owned(), source };
    let file = File::open(path).map_err(ArtifactError::io(path))?;
    let reader = SerializedFileReader::new(file).map_err(pq)?;
    let names = reader
        .metadata()
        .file_metadata()
        .schema_descr()
        .columns()
        .iter()
        .map(|c| c.name().to_owned())
        .collect();
    let mut rows = Vec::new();
    for row in reader.get_row_iter(None).map_err(pq)? {
        rows.push(row.map_err(pq)?.into_columns().into_iter().map(|(_, f)| f).collect());
    }
    Ok((names, rows))
}

/// Typed access to the fields of one row read back.
struct Fields<'a> {
    path: &'a Path,
    names: &'a [String],
    fields: &'a [Field],
}

impl Fields<'_> {
    fn get(&self, k: usize) -> Result<&Field, ArtifactError> {
        self.fields.get(k).ok_or_else(|| ArtifactError::format(self.path, format!("row lacks column {k}")))
    }

    fn bad(&self, k: usize, what: &str) -> ArtifactError {
        let name = self.names.get(k).map_or("?", String::as_str);
        ArtifactError::format(
            self.path,
            format!("column {name}: expected {what}, found {:?}", self.fields.get(k)),
        )
    }

    fn string(&self, k: usize) -> Result<String, ArtifactError> {
        match self.get(k)? {
            Field::Str(s) => Ok(s.clone()),
            _ => Err(self.bad(k, "a string")),
        }
    }

    fn text(&self, k: usize) -> Result<Option<String>, ArtifactError> {
        match self.get(k)? {
            Field::Str(s) => Ok(Some(s.clone())),
            Field::Null => Ok(None),
            _ => Err(self.bad(k, "a string")),
        }
    }

    fn int(&self, k: usize) -> Result<Option<i32>, ArtifactError> {
        match self.get(k)? {
            Field::Int(v) => Ok(Some(*v)),
            Field::Null => Ok(None),
            _ => Err(self.bad(k, "an INT32")),
        }
    }

    fn double(&self, k: usize) -> Result<Option<f64>, ArtifactError> {
        match self.get(k)? {
            Field::Double(v) => Ok(Some(*v)),
            Field::Null => Ok(None),
            _ => Err(self.bad(k, "a DOUBLE")),
        }
    }

    fn bool(&self, k: usize) -> Result<bool, ArtifactError> {
        match self.get(k)? {
            Field::Bool(v) => Ok(*v),
            _ => Err(self.bad(k, "a BOOLEAN")),
        }
    }
}

/// Reads `particles.parquet`, rows in file order.
pub fn read_particles_parquet(path: impl AsRef<Path>) -> Result<Vec<ParticleRow>, ArtifactError> {
    let path = path.as_ref();
    let (names, rows) = read_rows(path)?;
    let col = |name: &str| {
        names
            .iter()
            .position(|n| n == name)
            .ok_or_else(|| ArtifactError::format(path, format!("no column {name}")))
    };
    let (structure, iteration, fval, stage, stage_code, assembly_mode, valid, soft_ok) = (
        col("structure")?,
        col("iteration")?,
        col("fval")?,
        col("stage")?,
        col("stage_code")?,
        col("assembly_mode")?,
        col("valid")?,
        col("soft_ok")?,
    );
    // Absent in files written before the column existed.
    let elbow_signs = names.iter().position(|n| n == "elbow_signs");
    let params: Vec<usize> = table::param_columns(names.len()).map_while(|c| col(&c).ok()).collect();
    // Objective columns: `<name>_phys` immediately followed by `<name>_norm`.
    let mut objectives: Vec<(String, usize)> = Vec::new();
    for (k, n) in names.iter().enumerate() {
        if let Some(base) = n.strip_suffix("_phys") {
            if names.get(k + 1).and_then(|m| m.strip_suffix("_norm")) != Some(base) {
                return Err(ArtifactError::format(path, format!("{n} is not followed by {base}_norm")));
            }
            objectives.push((base.to_owned(), k));
        }
    }
    rows.iter()
        .map(|fields| {
            let f = Fields { path, names: &names, fields };
            Ok(ParticleRow {
                structure: f.string(structure)?,
                iteration: f.int(iteration)?.ok_or_else(|| f.bad(iteration, "a value"))?,
                params: params.iter().map(|&k| f.double(k)).collect::<Result<_, _>>()?,
                fval: f.double(fval)?.ok_or_else(|| f.bad(fval, "a value"))?,
                stage: f.string(stage)?,
                stage_code: f.int(stage_code)?.ok_or_else(|| f.bad(stage_code, "a value"))?,
                assembly_mode: f.int(assembly_mode)?,
                elbow_signs: elbow_signs.map(|k| f.text(k)).transpose()?.flatten(),
                objectives: objectives
                    .iter()
                    .map(|(name, k)| {
                        Ok(ObjectiveValue { name: name.clone(), phys: f.double(*k)?, norm: f.double(k + 1)? })
                    })
                    .collect::<Result<_, ArtifactError>>()?,
                valid: f.bool(valid)?,
                soft_ok: f.bool(soft_ok)?,
            })
        })
        .collect()
}

/// Reads a Pareto table written as Parquet (`pareto.parquet`, `structures/<NAME>/pareto.parquet`).
pub fn read_pareto_parquet(path: impl AsRef<Path>) -> Result<ParetoTable, ArtifactError> {
    let path = path.as_ref();
    let (names, rows) = read_rows(path)?;
    let (parameters, objectives) =
        ParetoTable::layout_from_header(&names).map_err(|m| ArtifactError::format(path, m))?;
    let at = ParetoTable::soft_ok_column(&names);
    let rows = rows
        .iter()
        .map(|fields| {
            let f = Fields { path, names: &names, fields };
            let base = 1 + parameters;
            Ok(ParetoRow {
                structure: f.string(0)?,
                params: (1..base).map(|k| f.double(k)).collect::<Result<_, _>>()?,
                objectives: objectives
                    .iter()
                    .enumerate()
                    .map(|(j, name)| {
                        let k = base + 2 * j;
                        Ok(ObjectiveValue { name: name.clone(), phys: f.double(k)?, norm: f.double(k + 1)? })
                    })
                    .collect::<Result<_, ArtifactError>>()?,
                soft_ok: f.bool(at)?,
                extra: ParetoExtra {
                    assembly_mode: f.int(at + 1)?,
                    elbow_signs: f.text(at + 2)?,
                    rated_power_w: f.double(at + 3)?,
                    link_outer_diameter_m: f.double(at + 4)?,
                    link_wall_thickness_m: f.double(at + 5)?,
                },
            })
        })
        .collect::<Result<_, ArtifactError>>()?;
    Ok(ParetoTable { parameters, objectives, rows })
}
