//! JSON reports of a compiled model, shared by `prfit` and `prfit-server` (docs/interfaces.md §3,
//! docs/model.md §5.7, §9.3): the layout object of `prfit layout --json` (also the `layout` of the
//! server's `load_model` reply) and the per-particle object of `prfit eval --json [--detail]`
//! (also the `result` of the server's `evaluate_detail`).
//!
//! Both are `Serialize` views that borrow the model and the result; object keys come out in the
//! documented order when serialized directly (a `serde_json::Value` sorts them). Non-finite
//! numbers are written as `null` (not reached).

use serde::Serialize;
use serde::ser::{SerializeMap, SerializeSeq, Serializer};

use crate::evaluation::model::{RECORD_EXTRA_UNITS, RECORD_EXTRAS, RECORD_HEAD};
use crate::evaluation::{Detail, DetailSample, Evaluation, Model};

// ---------------------------------------------------------------------------------------------
// Layout
// ---------------------------------------------------------------------------------------------

/// The `prfit layout --json` object: the keys of docs/interfaces.md §3 in that order, plus
/// `model_id` (16 hex digits, docs/model.md §9.3) and `record` (the flat record layout).
#[derive(Debug, Clone, Serialize)]
pub struct LayoutJson<'a> {
    /// Short structure name, e.g. `6-RUS:G6P4`.
    pub structure: String,
    /// Catalog name, e.g. `P6RRRRRR10V6G6P4A1`.
    pub catalog_name: &'a str,
    /// [`Model::id`] as 16 lower-case hex digits.
    pub model_id: String,
    /// The normalized parameters in vector order (docs/model.md §1.7).
    pub parameters: Vec<ParameterJson<'a>>,
    /// The reported objectives in record order (docs/model.md §5.3).
    pub objectives: Vec<ObjectiveJson>,
    /// The reported constraints in record order (docs/model.md §5.4).
    pub constraints: Vec<ConstraintJson>,
    /// The flat record (docs/model.md §9.3).
    pub record: RecordJson,
}

/// One normalized parameter (docs/model.md §1.7).
#[derive(Debug, Clone, Serialize)]
pub struct ParameterJson<'a> {
    /// Parameter name.
    pub name: &'static str,
    /// Lower bound of the normalized value.
    pub lower: f64,
    /// Upper bound of the normalized value.
    pub upper: f64,
    /// Unit of the physical value.
    pub unit: &'static str,
    /// What the parameter sets.
    pub meaning: &'a str,
}

/// One reported objective (docs/model.md §5.3).
#[derive(Debug, Clone, Serialize)]
pub struct ObjectiveJson {
    /// Objective name (`f1` …).
    pub name: &'static str,
    /// `min` or `max`: direction of the physical value.
    pub direction: &'static str,
    /// SI unit of the physical value.
    pub unit: &'static str,
}

/// One reported constraint (docs/model.md §5.4).
#[derive(Debug, Clone, Serialize)]
pub struct ConstraintJson {
    /// Constraint name.
    pub name: &'static str,
    /// Whether it is a hard constraint.
    pub hard: bool,
    /// Limit, `null` where it depends on the joint kind.
    pub limit: Option<f64>,
    /// Unit of the raw value.
    pub unit: &'static str,
}

/// The flat per-particle record of the wire (docs/model.md §9.3).
#[derive(Debug, Clone, Serialize)]
pub struct RecordJson {
    /// `f64` per record.
    pub width: usize,
    /// Name of every entry in order: [`RECORD_HEAD`], `obj_norm:<o>`…, `obj_phys:<o>`…,
    /// `g:<c>`…, [`RECORD_EXTRAS`].
    pub fields: Vec<String>,
    /// Aggregate weight of every objective (0 = reported only).
    pub objective_weights: Vec<f64>,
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
        LayoutJson {
            structure: model.structure().short_name(),
            catalog_name: &model.catalog_entry().name,
            model_id: prfit_vocab::format_model_id(model.id()),
            parameters,
            objectives,
            constraints,
            record: RecordJson {
                width: record.width(),
                fields: record_fields(model),
                objective_weights: record.weights.clone(),
            },
        }
    }
}

/// Names of every record entry of `model`, in record order (docs/model.md §9.3).
pub fn record_fields(model: &Model) -> Vec<String> {
    let record = model.record();
    let mut fields: Vec<String> = RECORD_HEAD.iter().map(|s| s.to_string()).collect();
    fields.extend(record.objectives.iter().map(|o| format!("obj_norm:{}", o.name())));
    fields.extend(record.objectives.iter().map(|o| format!("obj_phys:{}", o.name())));
    fields.extend(record.constraints.iter().map(|c| format!("g:{}", c.constraint.name())));
    fields.extend(RECORD_EXTRAS.iter().map(|s| s.to_string()));
    debug_assert_eq!(fields.len(), record.width());
    fields
}

/// The layout object of `model` as a JSON value (keys sorted).
pub fn layout_value(model: &Model) -> serde_json::Value {
    serde_json::to_value(LayoutJson::new(model)).unwrap_or(serde_json::Value::Null)
}

// ---------------------------------------------------------------------------------------------
// Particles
// ---------------------------------------------------------------------------------------------

/// Output names of one model, in record order.
#[derive(Debug, Clone, PartialEq)]
pub struct Names {
    /// Reported objectives.
    pub objectives: Vec<&'static str>,
    /// Units of [`Names::physical`].
    pub units: Vec<&'static str>,
    /// Objectives, then the [`RECORD_EXTRAS`]: link section and elbow signs (docs/model.md §5.7).
    pub physical: Vec<&'static str>,
    /// Reported constraints.
    pub constraints: Vec<&'static str>,
    /// Hard flag of every constraint.
    pub hard: Vec<bool>,
}

impl Names {
    /// The names of `model`.
    pub fn new(model: &Model) -> Self {
        let record = model.record();
        let objectives: Vec<_> = record.objectives.iter().map(|o| o.name()).collect();
        let units = record.objectives.iter().map(|o| o.unit()).chain(RECORD_EXTRA_UNITS).collect();
        let physical = objectives.iter().copied().chain(RECORD_EXTRAS).collect();
        Names {
            objectives,
            units,
            physical,
            constraints: record.constraints.iter().map(|c| c.constraint.name()).collect(),
            hard: record.constraints.iter().map(|c| c.hard).collect(),
        }
    }
}

/// Physical objective values followed by the link section and the elbow signs (NaN without a
/// mode), in [`Names::physical`] order.
pub fn physical_values(names: &Names, e: &Evaluation) -> Vec<f64> {
    let n = names.objectives.len();
    let signs = e.elbow_signs.map_or([f64::NAN; 6], |s| s.map(f64::from));
    e.physical[..n].iter().chain(&e.link_section).chain(&signs).copied().collect()
}

/// A finite number, or `None` (`null` in JSON: not reached).
fn finite(v: f64) -> Option<f64> {
    v.is_finite().then_some(v)
}

/// A JSON object `name -> number or null`, keys in layout order.
struct Named<'a> {
    names: &'a [&'static str],
    values: &'a [f64],
}

impl Serialize for Named<'_> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let mut map = s.serialize_map(Some(self.names.len()))?;
        for (name, &v) in self.names.iter().zip(self.values) {
            map.serialize_entry(name, &finite(v))?;
        }
        map.end()
    }
}

/// One detail sample as `{"t", "x", "q", "tau"}` (s, m and rad, rad, Nm).
struct SampleJson<'a>(&'a DetailSample);

impl Serialize for SampleJson<'_> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let d = self.0;
        let mut map = s.serialize_map(Some(4))?;
        map.serialize_entry("t", &finite(d.t))?;
        map.serialize_entry("x", &d.x.map(finite))?;
        map.serialize_entry("q", &d.q.each_ref().map(|q| q.map(finite)))?;
        map.serialize_entry("tau", &d.tau.map(finite))?;
        map.end()
    }
}

/// The samples of a detail as a JSON array.
struct DetailJson<'a>(&'a Detail);

impl Serialize for DetailJson<'_> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let mut seq = s.serialize_seq(Some(self.0.samples.len()))?;
        for sample in &self.0.samples {
            seq.serialize_element(&SampleJson(sample))?;
        }
        seq.end()
    }
}

/// The `prfit eval --json` object of one particle (docs/interfaces.md §3): `fval`, `stage`,
/// `objectives`, `physical` (objectives and link section), `constraints`, `assembly_mode`,
/// `eval_us` (µs), and `detail` (the chosen mode's samples) when given.
#[derive(Clone, Copy)]
pub struct ParticleJson<'a> {
    /// Output names of the model.
    pub names: &'a Names,
    /// The result.
    pub evaluation: &'a Evaluation,
    /// Evaluation wall time (µs).
    pub eval_us: f64,
    /// Per-sample detail (`--detail`), omitted when `None`.
    pub detail: Option<&'a Detail>,
}

impl Serialize for ParticleJson<'_> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let (names, e) = (self.names, self.evaluation);
        let physical = physical_values(names, e);
        let mut map = s.serialize_map(None)?;
        map.serialize_entry("fval", &finite(e.fval))?;
        map.serialize_entry("stage", e.stage.name())?;
        map.serialize_entry("objectives", &Named { names: &names.objectives, values: &e.objectives })?;
        map.serialize_entry("physical", &Named { names: &names.physical, values: &physical })?;
        map.serialize_entry("constraints", &Named { names: &names.constraints, values: &e.constraints })?;
        map.serialize_entry("assembly_mode", &e.assembly_mode)?;
        map.serialize_entry("eval_us", &finite(self.eval_us))?;
        if let Some(detail) = self.detail {
            map.serialize_entry("detail", &DetailJson(detail))?;
        }
        map.end()
    }
}

impl ParticleJson<'_> {
    /// The object as a JSON value (keys sorted).
    pub fn to_value(&self) -> serde_json::Value {
        serde_json::to_value(self).unwrap_or(serde_json::Value::Null)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::evaluation::{Workspace, evaluate};
    use crate::task::Task;

    #[test]
    fn layout_and_particle_objects() {
        let model = Model::compile("6-RUS:G6P4", Task::hrc(), "hrc").unwrap();
        let l = layout_value(&model);
        assert_eq!(l["structure"], "6-RUS:G6P4");
        assert_eq!(l["record"]["fields"].as_array().unwrap().len(), model.record().width());
        let w = model.record().width();
        assert_eq!(l["record"]["fields"][w - 7], "link_wall_thickness");
        assert_eq!(l["record"]["fields"][w - 1], "elbow_sign_6");
        assert_eq!(l["parameters"].as_array().unwrap().len(), model.dimension());

        let names = Names::new(&model);
        let e = evaluate(&model, &[f64::NAN], &mut Workspace::new(&model));
        let v = ParticleJson { names: &names, evaluation: &e, eval_us: 2.5, detail: None }.to_value();
        assert_eq!(v["stage"], "invalid_input");
        assert_eq!(v["eval_us"], 2.5);
        assert_eq!(v["physical"]["link_outer_diameter"], serde_json::Value::Null);
        assert_eq!(v["physical"]["elbow_sign_1"], serde_json::Value::Null);
        assert_eq!(v["objectives"].as_object().unwrap().len(), names.objectives.len());
        assert!(v.get("detail").is_none());
        let detail = Detail { samples: Vec::new() };
        let v = ParticleJson { names: &names, evaluation: &e, eval_us: f64::NAN, detail: Some(&detail) };
        let v = v.to_value();
        assert_eq!(
            (v["eval_us"].clone(), v["detail"].clone()),
            (serde_json::Value::Null, serde_json::json!([]))
        );
    }
}
