//! The fitness models of `prfit-core` behind the server's model seam (docs/model.md §9.3, §10.2):
//! [`CoreFactory`] compiles `load_model` requests into [`CoreModel`]s; `null:<d>` is delegated
//! to [`NullFactory`].
//!
//! Records are written by the core's own record writer ([`Evaluation::write_record`]) with one
//! [`Workspace`] per pool worker, so a server record equals the in-process record of `prfit eval`
//! bit for bit except `eval_us`. The pipeline runs as `evaluate_with` under a [`Stopwatch`]: the
//! time per stage group is summed per worker and collected by [`ServedModel::take_group_times`]. The layout and detail objects come from
//! [`prfit_core::report`], the same builders `prfit layout --json` and `prfit eval --json` use.
//!
//! Loading checks the memory budget (`max_model_bytes`, [`FactoryContext::max_model_bytes`]):
//! a model whose workspaces for all pool threads plus the model itself exceed it is refused with
//! `model_error` naming the numbers, so a task with a tiny `ts` or many reference points cannot
//! make a worker's workspace allocation abort the server.

use std::sync::Arc;
use std::time::Instant;

use prfit_core::evaluation::model::RECORD_EXTRAS;
use prfit_core::evaluation::{Evaluation, Model, Workspace, evaluate_detail, evaluate_with};
use prfit_core::input::parse_task_file;
use prfit_core::memory::MemoryBudget;
use prfit_core::report::{Names, ParticleJson, layout_value};
use prfit_core::robot::catalog::Catalog;
use prfit_core::task::Task;
use prfit_schema::control::{LoadModel, RecordInfo};
use serde_json::Value;

use crate::group_times::{GroupTimes, Stopwatch};
use crate::model::{FactoryContext, LoadError, ModelFactory, NullFactory, PerThread, ServedModel};

/// Task source of the built-in HRC task (docs/model.md §4.4) in `load_model` and descriptions.
pub const BUILTIN_TASK: &str = "hrc";

/// One compiled `prfit-core` model with per-worker scratch.
pub struct CoreModel {
    model: Model,
    description: String,
    record: RecordInfo,
    layout: Value,
    names: Names,
    scratch: PerThread<Scratch>,
}

/// The scratch of one pool worker: its workspace and the group times of its particles.
struct Scratch {
    ws: Workspace,
    times: GroupTimes,
}

impl Scratch {
    fn new(model: &Model) -> Self {
        Self { ws: Workspace::new(model), times: GroupTimes::default() }
    }
}

impl CoreModel {
    /// Wraps `model` for a pool of `threads` workers; `description` is its canonical description.
    pub fn new(model: Model, description: String, threads: usize) -> Self {
        let names = Names::new(&model);
        let record = RecordInfo::with_extras(&names.objectives, &names.constraints, &RECORD_EXTRAS);
        debug_assert_eq!(record.width as usize, model.record().width());
        let layout = layout_value(&model);
        Self { model, description, record, layout, names, scratch: PerThread::new(threads) }
    }

    /// The compiled model.
    pub fn model(&self) -> &Model {
        &self.model
    }
}

impl ServedModel for CoreModel {
    fn description(&self) -> &str {
        &self.description
    }

    fn dimension(&self) -> usize {
        self.model.dimension()
    }

    fn record_info(&self) -> &RecordInfo {
        &self.record
    }

    fn layout_json(&self) -> &Value {
        &self.layout
    }

    /// The record with `eval_us` = 0 (the server sets it, [`ServedModel::evaluate`]).
    fn evaluate(&self, row: &[f64], out: &mut [f64]) {
        let model = &self.model;
        let evaluation: Evaluation = self.scratch.with(
            || Scratch::new(model),
            |s| evaluate_with(model, row, &mut s.ws, &mut Stopwatch::new(&mut s.times)),
        );
        evaluation.write_record(model.record(), 0.0, out);
    }

    /// The core maps non-finite parameters to its own `invalid_input` record (docs/model.md §5.2).
    fn evaluate_invalid_input(&self, row: &[f64], out: &mut [f64]) {
        self.evaluate(row, out);
    }

    fn take_group_times(&self) -> GroupTimes {
        let mut sum = GroupTimes::default();
        self.scratch.for_each(|s| sum.add(&s.times.take()));
        sum
    }

    fn evaluate_detail(&self, row: &[f64]) -> Value {
        let model = &self.model;
        let start = Instant::now();
        let (evaluation, detail) =
            self.scratch.with(|| Scratch::new(model), |s| evaluate_detail(model, row, &mut s.ws));
        let eval_us = start.elapsed().as_secs_f64() * 1e6;
        ParticleJson { names: &self.names, evaluation: &evaluation, eval_us, detail: Some(&detail) }
            .to_value()
    }
}

/// Factory of the `prfit-core` fitness models; `null:<d>` goes to [`NullFactory`].
///
/// Request: `structure` = short (`6-RUS:G6P4[:mirror]`) or catalog name of an admitted
/// structure (docs/model.md §1.6), `task` = `"hrc"` or the text of a task file (docs/model.md §4.5), no
/// options. The canonical description is `"<short structure name>\n<task source>"`, the string
/// [`Model::id`] hashes, so the server's `model_id` equals the `model_id` of `prfit layout`.
#[derive(Debug, Clone, Copy, Default)]
pub struct CoreFactory;

impl CoreFactory {
    /// Validates `request` and returns its task and canonical description (no compilation).
    fn parse(request: &LoadModel) -> Result<(Task, String), LoadError> {
        if let Some((k, _)) = request.options.iter().next() {
            return Err(LoadError::InvalidOptions(format!("fitness models take no options (got {k:?})")));
        }
        let catalog = Catalog::builtin();
        let (entry, structure) = catalog
            .resolve_structure(&request.structure)
            .map_err(|e| LoadError::UnknownStructure(e.to_string()))?;
        entry.admission().map_err(|e| LoadError::Compile(e.to_string()))?;
        let task = if request.task.trim() == BUILTIN_TASK {
            Task::hrc()
        } else {
            parse_task_file(&request.task).map_err(|e| LoadError::InvalidTask(e.to_string()))?
        };
        let source = if request.task.trim() == BUILTIN_TASK { BUILTIN_TASK } else { request.task.as_str() };
        Ok((task, format!("{}\n{source}", structure.short_name())))
    }

    /// Compiles the fitness model of `request` (not `null:<d>`) for a pool of `ctx.threads`
    /// workers within the memory budget `ctx.max_model_bytes`: the model `load_model` serves, for
    /// evaluation in the caller's process (the Python wheel's `prfit.LocalEvaluator`,
    /// docs/interfaces.md §6). Errors are those of `load_model` (`model_error`).
    pub fn compile(request: &LoadModel, ctx: &FactoryContext) -> Result<CoreModel, LoadError> {
        let (_, description) = Self::parse(request)?;
        Self::compile_described(request, &description, ctx)
    }

    /// [`CoreFactory::compile`] with the canonical `description` of `request` already known.
    fn compile_described(
        request: &LoadModel,
        description: &str,
        ctx: &FactoryContext,
    ) -> Result<CoreModel, LoadError> {
        let (task, _) = Self::parse(request)?;
        let source = description.split_once('\n').map_or(BUILTIN_TASK, |(_, s)| s);
        let model = Model::compile(&request.structure, task, source)
            .map_err(|e| LoadError::Compile(e.to_string()))?;
        MemoryBudget::new(ctx.max_model_bytes)
            .check(Workspace::memory_need(&model, ctx.threads))
            .map_err(|e| LoadError::Compile(format!("{e} (server setting `max_model_bytes`)")))?;
        Ok(CoreModel::new(model, description.to_owned(), ctx.threads))
    }
}

impl ModelFactory for CoreFactory {
    /// `null:<d>`, then the short name of every catalog row that `Model::compile` admits for the
    /// HRC task (docs/model.md §1.6, with the numeric rank check for rows of unknown rank).
    fn structures(&self) -> Vec<String> {
        let mut names = NullFactory.structures();
        let hrc = Task::hrc();
        for entry in Catalog::builtin().entries().iter().filter(|e| Model::admit(e, &hrc).is_ok()) {
            let name = entry.structure.short_name();
            if !names.contains(&name) {
                names.push(name);
            }
        }
        names
    }

    fn describe(&self, request: &LoadModel) -> Result<String, LoadError> {
        if request.structure.trim().starts_with("null:") {
            return NullFactory.describe(request);
        }
        Self::parse(request).map(|(_, description)| description)
    }

    fn load(
        &self,
        request: &LoadModel,
        description: &str,
        ctx: &FactoryContext,
    ) -> Result<Arc<dyn ServedModel>, LoadError> {
        if request.structure.trim().starts_with("null:") {
            return NullFactory.load(request, description, ctx);
        }
        Ok(Arc::new(Self::compile_described(request, description, ctx)?))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use prfit_core::evaluation::{StageGroup, evaluate_record};
    use prfit_core::fixtures::valid::VALID_6_RUS_G6P4;
    use prfit_core::math::SplitMix64;
    use prfit_core::task::HRC_TASK_TOML;
    use prfit_schema::{RecordLayout, model_id_of};

    fn load(structure: &str, task: &str) -> Result<Arc<dyn ServedModel>, LoadError> {
        let req = LoadModel { structure: structure.into(), task: task.into(), options: Default::default() };
        let d = CoreFactory.describe(&req)?;
        CoreFactory.load(&req, &d, &FactoryContext { threads: 1, max_model_bytes: u64::MAX })
    }

    #[test]
    fn load_checks_the_memory_budget_for_all_threads() {
        let req = LoadModel::new("6-RUS:G6P4");
        let d = CoreFactory.describe(&req).unwrap();
        let need = Workspace::memory_need(&Model::compile("6-RUS:G6P4", Task::hrc(), "hrc").unwrap(), 4);
        let ctx = |max_model_bytes| FactoryContext { threads: 4, max_model_bytes };
        assert!(CoreFactory.load(&req, &d, &ctx(need.total())).is_ok());
        let Err(LoadError::Compile(m)) = CoreFactory.load(&req, &d, &ctx(need.total() - 1)) else {
            panic!("a model one byte over its budget must be refused");
        };
        assert!(m.contains("4 threads") && m.contains("max_model_bytes"), "{m}");
    }

    #[test]
    fn describe_is_canonical_and_matches_the_core_model_id() {
        let f = CoreFactory;
        let short = f.describe(&LoadModel::new("6-RUS:G6P4")).unwrap();
        assert_eq!(short, "6-RUS:G6P4\nhrc");
        assert_eq!(f.describe(&LoadModel::new("P6RRRRRR10V6G6P4A1")).unwrap(), short);
        let model = Model::compile("6-RUS:G6P4", Task::hrc(), "hrc").unwrap();
        assert_eq!(model_id_of(&short), model.id());
        let toml = LoadModel { task: HRC_TASK_TOML.into(), ..LoadModel::new("6-RUS:G6P4") };
        assert_eq!(f.describe(&toml).unwrap(), format!("6-RUS:G6P4\n{HRC_TASK_TOML}"));
        assert_eq!(f.describe(&LoadModel::new("null:3")).unwrap(), "null:3");
    }

    #[test]
    fn describe_rejects_bad_requests() {
        let f = CoreFactory;
        assert!(matches!(f.describe(&LoadModel::new("6-XYZ:G1P1")), Err(LoadError::UnknownStructure(_))));
        let bad_task = LoadModel { task: "[task]\nbogus = 1\n".into(), ..LoadModel::new("6-RUS:G6P4") };
        assert!(matches!(f.describe(&bad_task), Err(LoadError::InvalidTask(_))));
        let mut opts = LoadModel::new("6-RUS:G6P4");
        opts.options.insert("x".into(), Value::from(1));
        assert!(matches!(f.describe(&opts), Err(LoadError::InvalidOptions(_))));
        let s = f.structures();
        assert!(s.iter().any(|n| n == "6-RUS:G6P4") && s.iter().any(|n| n == "null:<d>"), "{s:?}");
    }

    #[test]
    fn records_match_in_process_and_detail_has_extras() {
        let m = load("6-RUS:G6P4", "hrc").unwrap();
        let model = Model::compile("6-RUS:G6P4", Task::hrc(), "hrc").unwrap();
        let w = m.record_info().width as usize;
        assert_eq!(w, model.record().width());
        assert_eq!(m.record_info().layout().n_extras, 8);
        assert_eq!(m.layout_json(), &layout_value(&model));
        let row = vec![0.1; m.dimension()];
        let (mut got, mut want) = (vec![f64::NAN; w], vec![f64::NAN; w]);
        m.evaluate(&row, &mut got);
        evaluate_record(&model, &row, &mut Workspace::new(&model), &mut want);
        for k in (0..w).filter(|&k| k != RecordLayout::EVAL_US) {
            assert_eq!(got[k].to_bits(), want[k].to_bits(), "entry {k}");
        }
        let v = m.evaluate_detail(&[f64::NAN]);
        assert_eq!(v["stage"], "invalid_input");
        assert!(v["physical"].get("link_wall_thickness").is_some());
        assert!(v["physical"]["elbow_sign_6"].is_null(), "no mode, no elbow signs");
        assert!(v["detail"].is_array());
    }

    #[test]
    fn group_times_of_the_evaluated_particles() {
        let m = load("6-RUS:G6P4", "hrc").unwrap();
        assert!(m.take_group_times().is_empty());
        let w = m.record_info().width as usize;
        let mut out = vec![f64::NAN; w];
        let mut rng = SplitMix64::new(11);
        let bounds = Model::compile("6-RUS:G6P4", Task::hrc(), "hrc").unwrap();
        let mut rows: Vec<Vec<f64>> = vec![VALID_6_RUS_G6P4.to_vec()];
        rows.extend((0..30).map(|_| {
            bounds.layout().parameters().iter().map(|p| rng.uniform(p.lower, p.upper)).collect::<Vec<_>>()
        }));
        let t = Instant::now();
        for row in &rows {
            m.evaluate(row, &mut out);
        }
        let wall_ns = t.elapsed().as_nanos() as u64;
        let times = m.take_group_times();
        let [p, r, traj, post, design] = StageGroup::ALL.map(StageGroup::index);
        // Every particle passes the parameter group; fewer reach each later group; the valid one
        // reaches post; the design search is not needed with the default section.
        assert_eq!(times.count[p], rows.len() as u64);
        assert!(times.count[r] <= times.count[p] && times.count[traj] <= times.count[r]);
        assert!(times.count[post] >= 1 && times.count[post] <= times.count[traj]);
        assert_eq!((times.count[design], times.ns[design]), (0, 0));
        assert!(times.ns[traj] > 0 && times.ns[post] > 0, "{times:?}");
        let sum: u64 = times.ns.iter().sum();
        assert!(sum <= wall_ns, "{sum} ns in groups within {wall_ns} ns");
        assert!(m.take_group_times().is_empty(), "taken");
    }
}
