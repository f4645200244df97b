//! Control-plane JSON commands of `<prefix>/control` (docs/model.md §9.3).
//!
//! A request payload is one UTF-8 JSON object `{"cmd": NAME, ...}`; the response payload is one
//! JSON object with `"ok": true` and the command's reply fields, or `"ok": false` and an
//! [`ErrorBody`] under `"error"`. The response [`ControlHeader`](crate::ControlHeader)`::status`
//! carries the same status code as `error.code` (0 on success). Unknown fields are ignored, so
//! newer clients may send optional fields to older servers of the same protocol version.

use serde::{Deserialize, Serialize};
use serde_json::{Map, Value};

use crate::{BatchStatus, Record, RecordLayout, stage_name};
use serde_json::json;

/// A control command (`"cmd"` selects the variant).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "cmd", rename_all = "snake_case")]
pub enum ControlRequest {
    /// Server identity, versions and limits → [`ServerInfoReply`].
    ServerInfo,
    /// Structures the server's model factory accepts → [`ListStructuresReply`].
    ListStructures,
    /// Compiles (or finds in the cache) a model → [`LoadModelReply`].
    LoadModel(LoadModel),
    /// Drops a model from the cache → [`UnloadModelReply`].
    UnloadModel {
        /// Model identifier (16 hex digits).
        model_id: String,
    },
    /// Evaluates one particle with per-sample detail → [`EvaluateDetailReply`].
    EvaluateDetail {
        /// Model identifier (16 hex digits).
        model_id: String,
        /// Normalized parameter vector (model dimension entries).
        params: Vec<f64>,
    },
    /// Liveness check → [`PingReply`].
    Ping,
    /// Server statistics → [`StatsReply`].
    Stats {
        /// Reset the counters after reading them.
        #[serde(default)]
        reset: bool,
    },
}

/// Arguments of `load_model`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LoadModel {
    /// Structure name (`6-RUS:G6P4`, catalog name, or `null:<d>` for the transport dummy).
    pub structure: String,
    /// `"hrc"` (built-in task, the default) or the text of a task TOML file (docs/model.md §4.5).
    #[serde(default = "default_task")]
    pub task: String,
    /// Model options (JSON object; meaning defined by the model factory).
    #[serde(default)]
    pub options: Map<String, Value>,
}

fn default_task() -> String {
    "hrc".to_owned()
}

impl LoadModel {
    /// `load_model` for `structure` with the built-in HRC task and no options.
    pub fn new(structure: impl Into<String>) -> Self {
        Self { structure: structure.into(), task: default_task(), options: Map::new() }
    }
}

/// Error object of a failed command (`{"ok": false, "error": {...}}`).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct ErrorBody {
    /// [`BatchStatus`] code (negative).
    pub code: i32,
    /// [`BatchStatus::name`] of the code.
    pub status: String,
    /// Human-readable explanation.
    pub message: String,
}

impl ErrorBody {
    /// Error body for `status` with `message`.
    pub fn new(status: BatchStatus, message: impl Into<String>) -> Self {
        Self { code: status.code(), status: status.name().to_owned(), message: message.into() }
    }
}

/// Reply of `server_info`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct ServerInfoReply {
    /// Server program name (`prfit-server`).
    pub server: String,
    /// Server package version.
    pub version: String,
    /// Wire protocol version ([`PROTOCOL_VERSION`](crate::PROTOCOL_VERSION)).
    pub protocol_version: u32,
    /// iceoryx2 version of the services.
    pub iceoryx2_version: String,
    /// Service prefix of this instance.
    pub service: String,
    /// Worker threads of the evaluation pool.
    pub threads: u32,
    /// Largest accepted batch (particles).
    pub max_batch_particles: u32,
    // --- scheduling and per-client limits (README §6) ---
    /// Particles per evaluation chunk (config `chunk_particles`; 0 = automatic, about 5 ms of
    /// compute per chunk).
    pub chunk_particles: u32,
    /// Particles queued or in flight per client port before `client_limit` (effective value).
    pub max_client_particles: u32,
    /// Client ports of one process that may hold queued eval requests before `client_limit`.
    pub max_clients_per_process: u32,
    /// Capacity of the model LRU cache.
    pub model_cache_capacity: u32,
    /// Models currently loaded.
    pub models_loaded: u32,
    /// Largest accepted control payload in bytes; longer ones get `payload_too_large` unparsed
    /// (README §5).
    pub max_control_bytes: u32,
    /// Whether the `null:<d>` transport dummy (and its `sleep_us` option) is served
    /// (`prfit-server --null-model`, README §5).
    pub null_model: bool,
    /// Process id of the server.
    pub pid: u32,
    /// Memory budget of one loaded model (bytes): workspaces of all threads plus the model; a
    /// larger `load_model` gets `model_error`.
    pub max_model_bytes: u64,
}

/// Reply of `list_structures`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct ListStructuresReply {
    /// Accepted structure names or patterns (`null:<d>` stands for any dimension d ≥ 1).
    pub structures: Vec<String>,
}

/// Record layout as announced by `load_model` (docs/model.md §9.3).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct RecordInfo {
    /// `f64` per record.
    pub width: u32,
    /// Number of objectives.
    pub n_objectives: u32,
    /// Number of constraints.
    pub n_constraints: u32,
    /// Name of every record entry, in order (see [`record_fields`]); the entries after the
    /// constraints are the extras (`width − (4 + 2·n_objectives + n_constraints)` of them).
    pub fields: Vec<String>,
}

impl RecordInfo {
    /// Record info for the given objective and constraint names (no extras).
    pub fn new<S: AsRef<str>>(objectives: &[S], constraints: &[S]) -> Self {
        Self::with_extras(objectives, constraints, &[] as &[&str])
    }

    /// Record info with trailing physical `extras` after the constraints (e.g.
    /// [`crate::RECORD_EXTRAS`], docs/model.md §5.7).
    pub fn with_extras<S: AsRef<str>, E: AsRef<str>>(
        objectives: &[S],
        constraints: &[S],
        extras: &[E],
    ) -> Self {
        let layout = RecordLayout::new(objectives.len() as u32, constraints.len() as u32)
            .with_extras(extras.len() as u32);
        let mut fields = record_fields(objectives, constraints);
        fields.extend(extras.iter().map(|e| e.as_ref().to_owned()));
        Self {
            width: layout.width() as u32,
            n_objectives: layout.n_objectives,
            n_constraints: layout.n_constraints,
            fields,
        }
    }

    /// The [`RecordLayout`] of this info (`n_extras` from the width, as for
    /// [`crate::EvalResponseHeader::record_layout`]).
    pub fn layout(&self) -> RecordLayout {
        let base = RecordLayout::new(self.n_objectives, self.n_constraints);
        let n_extras = (self.width as usize).saturating_sub(base.width());
        base.with_extras(u32::try_from(n_extras).unwrap_or(0))
    }
}

/// Entry names of a record: `fval, stage_code, assembly_mode, eval_us, obj_norm:<o>…, obj_phys:<o>…, g:<c>…`.
pub fn record_fields<S: AsRef<str>>(objectives: &[S], constraints: &[S]) -> Vec<String> {
    let mut f: Vec<String> =
        ["fval", "stage_code", "assembly_mode", "eval_us"].iter().map(|s| (*s).to_owned()).collect();
    f.extend(objectives.iter().map(|o| format!("obj_norm:{}", o.as_ref())));
    f.extend(objectives.iter().map(|o| format!("obj_phys:{}", o.as_ref())));
    f.extend(constraints.iter().map(|c| format!("g:{}", c.as_ref())));
    f
}

/// Reply of `load_model`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LoadModelReply {
    /// Model identifier: 16 hex digits of FNV-1a-64 of the canonical model description.
    pub model_id: String,
    /// Canonical model description the identifier is computed from.
    pub description: String,
    /// Number of parameters per particle.
    pub dim: u32,
    /// Record layout of eval responses for this model.
    pub record: RecordInfo,
    /// Parameter/objective/constraint layout as printed by `prfit layout --json` (docs/interfaces.md §3).
    pub layout: Value,
}

/// Reply of `unload_model`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct UnloadModelReply {
    /// The identifier of the request.
    pub model_id: String,
    /// Whether the model was loaded before.
    pub unloaded: bool,
}

/// Reply of `evaluate_detail`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EvaluateDetailReply {
    /// The identifier of the request.
    pub model_id: String,
    /// One particle object as in `prfit eval --json --detail` (docs/interfaces.md §3).
    pub result: Value,
}

/// Reply of `ping`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct PingReply {
    /// Server wall clock, ns since the UNIX epoch.
    pub time_unix_ns: u64,
    /// Wire protocol version of the server.
    pub protocol_version: u32,
}

/// Per-stage counters of [`StatsReply`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StageStats {
    /// Stage code (docs/model.md §5.2).
    pub code: u32,
    /// Stage name.
    pub stage: String,
    /// Particles that ended in this stage.
    pub count: u64,
    /// Summed evaluation time of those particles, µs.
    pub total_us: f64,
}

/// Per-status counters of [`StatsReply`].
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct StatusCount {
    /// Status name.
    pub status: String,
    /// Status code.
    pub code: i32,
    /// Number of batches answered with this status.
    pub count: u64,
}

/// Reply of `stats`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StatsReply {
    /// Time since start or the last reset, s.
    pub uptime_s: f64,
    /// Eval batches answered (any status).
    pub batches: u64,
    /// Particles evaluated in successful batches.
    pub particles: u64,
    /// Summed batch compute time (`compute_ns` of successful batches), s.
    pub compute_s: f64,
    /// Control requests answered.
    pub control_requests: u64,
    /// Models currently loaded.
    pub models_loaded: u32,
    /// Batches per status (nonzero counts only).
    pub batch_status: Vec<StatusCount>,
    /// Particles per final stage (nonzero counts only, code order).
    pub stages: Vec<StageStats>,
    /// Time per stage group for each model that evaluated particles (most recent first; added in
    /// this version, absent from older servers).
    #[serde(default)]
    pub models: Vec<ModelStats>,
}

/// Particles and time per stage group of one model in [`StatsReply::models`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ModelStats {
    /// Model id (16 lower-case hex digits).
    pub model_id: String,
    /// Structure: the first line of the model's description (`6-RUS:G6P4`, `null:17`).
    pub structure: String,
    /// Particles evaluated (including the finished prefixes of cancelled batches).
    pub particles: u64,
    /// Summed evaluation time of those particles (`eval_us`), µs.
    pub total_us: f64,
    /// Time per stage group in pipeline order (docs/model.md §5.1), groups never reached left
    /// out; empty for a model without stage groups (`null:<d>`).
    pub groups: Vec<GroupStats>,
}

/// Time of one stage group in [`ModelStats::groups`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GroupStats {
    /// Group name: `parameter_checks`, `reference_points`, `trajectory`, `post` or
    /// `design_search`.
    pub group: String,
    /// Particles that reached the group.
    pub count: u64,
    /// Time spent in the group summed over those particles, µs (the groups of a particle add up
    /// to its `eval_us` but for the clock readings).
    pub total_us: f64,
}

/// Converts a record into the `prfit eval --json` particle object (docs/interfaces.md §3); NaN → null.
/// `physical` holds the physical objective values followed by the extras (named by the trailing
/// `fields`, e.g. `link_outer_diameter`, `link_wall_thickness`), as `prfit eval` prints them.
pub fn record_json(info: &RecordInfo, values: &[f64]) -> Value {
    let num = |v: f64| if v.is_finite() { json!(v) } else { Value::Null };
    let layout = info.layout();
    let Some(r) = Record::new(layout, values) else {
        return Value::Null;
    };
    let n_obj = info.n_objectives as usize;
    let names = |prefix: &str| -> Vec<&str> {
        info.fields.iter().filter_map(|f| f.strip_prefix(prefix)).collect::<Vec<_>>()
    };
    let (obj_names, con_names) = (names("obj_norm:"), names("g:"));
    let mut objectives = Map::new();
    let mut physical = Map::new();
    for k in 0..n_obj {
        let name = obj_names.get(k).copied().unwrap_or("?").to_owned();
        objectives.insert(name.clone(), num(r.obj_norm()[k]));
        physical.insert(name, num(r.obj_phys()[k]));
    }
    let extra_names = info.fields.get(layout.extras_offset()..).unwrap_or(&[]);
    for (k, v) in r.extras().iter().enumerate() {
        physical.insert(extra_names.get(k).map_or("?", String::as_str).to_owned(), num(*v));
    }
    let mut constraints = Map::new();
    for (k, g) in r.constraints().iter().enumerate() {
        constraints.insert(con_names.get(k).copied().unwrap_or("?").to_owned(), num(*g));
    }
    json!({
        "fval": num(r.fval()),
        "stage": r.stage_code().and_then(stage_name),
        "objectives": objectives,
        "physical": physical,
        "constraints": constraints,
        "assembly_mode": r.assembly_mode(),
        "eval_us": num(r.eval_us()),
    })
}

/// Serializes a success reply: the fields of `body` plus `"ok": true`.
pub fn ok_reply<T: Serialize>(body: &T) -> Vec<u8> {
    let mut v = serde_json::to_value(body).unwrap_or_else(|_| Value::Object(Map::new()));
    if let Value::Object(m) = &mut v {
        m.insert("ok".to_owned(), Value::Bool(true));
    }
    serde_json::to_vec(&v).unwrap_or_else(|_| b"{\"ok\":true}".to_vec())
}

/// Serializes an error reply `{"ok": false, "error": {...}}`.
pub fn error_reply(error: &ErrorBody) -> Vec<u8> {
    let v = serde_json::json!({ "ok": false, "error": error });
    serde_json::to_vec(&v).unwrap_or_else(|_| b"{\"ok\":false}".to_vec())
}

/// Splits a reply into its body (`Ok`) or its error (`Err`); a reply without a boolean `ok` is
/// reported as a [`BatchStatus::Malformed`] error.
pub fn parse_reply(bytes: &[u8]) -> Result<Value, ErrorBody> {
    let v: Value = serde_json::from_slice(bytes)
        .map_err(|e| ErrorBody::new(BatchStatus::Malformed, format!("reply is not JSON: {e}")))?;
    match v.get("ok").and_then(Value::as_bool) {
        Some(true) => Ok(v),
        Some(false) => Err(v
            .get("error")
            .and_then(|e| serde_json::from_value(e.clone()).ok())
            .unwrap_or_else(|| ErrorBody::new(BatchStatus::Malformed, "error reply without error body"))),
        None => Err(ErrorBody::new(BatchStatus::Malformed, "reply without boolean \"ok\"")),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn commands_parse_from_documented_json() {
        let r: ControlRequest = serde_json::from_str(r#"{"cmd":"ping"}"#).unwrap();
        assert_eq!(r, ControlRequest::Ping);
        let r: ControlRequest = serde_json::from_str(r#"{"cmd":"load_model","structure":"null:3"}"#).unwrap();
        assert_eq!(r, ControlRequest::LoadModel(LoadModel::new("null:3")));
        let r: ControlRequest =
            serde_json::from_str(r#"{"cmd":"stats","reset":true,"future_field":1}"#).unwrap();
        assert_eq!(r, ControlRequest::Stats { reset: true });
        let r: ControlRequest = serde_json::from_str(r#"{"cmd":"stats"}"#).unwrap();
        assert_eq!(r, ControlRequest::Stats { reset: false });
        let r: ControlRequest =
            serde_json::from_str(r#"{"cmd":"evaluate_detail","model_id":"ab","params":[1,2.5]}"#).unwrap();
        assert_eq!(r, ControlRequest::EvaluateDetail { model_id: "ab".into(), params: vec![1.0, 2.5] });
        assert!(serde_json::from_str::<ControlRequest>(r#"{"cmd":"nope"}"#).is_err());
        assert!(serde_json::from_str::<ControlRequest>(r#"{"cmd":"load_model"}"#).is_err());
        let json = serde_json::to_string(&ControlRequest::UnloadModel { model_id: "01".into() }).unwrap();
        assert_eq!(json, r#"{"cmd":"unload_model","model_id":"01"}"#);
    }

    #[test]
    fn replies_round_trip() {
        let body = PingReply { time_unix_ns: 5, protocol_version: 1 };
        let v = parse_reply(&ok_reply(&body)).unwrap();
        assert_eq!(serde_json::from_value::<PingReply>(v).unwrap(), body);
        let e = ErrorBody::new(BatchStatus::BadCommand, "x");
        assert_eq!(parse_reply(&error_reply(&e)), Err(e));
        assert_eq!(parse_reply(b"[]").unwrap_err().code, BatchStatus::Malformed.code());
        assert_eq!(parse_reply(b"{").unwrap_err().code, BatchStatus::Malformed.code());
    }

    #[test]
    fn stats_of_older_servers_parse_without_models() {
        let old = r#"{"ok":true,"uptime_s":1.5,"batches":2,"particles":3,"compute_s":0.1,
            "control_requests":4,"models_loaded":1,"batch_status":[],"stages":[]}"#;
        let r: StatsReply = serde_json::from_value(parse_reply(old.as_bytes()).unwrap()).unwrap();
        assert_eq!((r.particles, r.models.len()), (3, 0));
        let group = GroupStats { group: "trajectory".into(), count: 2, total_us: 7.5 };
        let model = ModelStats {
            model_id: "0123456789abcdef".into(),
            structure: "6-RUS:G6P4".into(),
            particles: 3,
            total_us: 9.0,
            groups: vec![group],
        };
        let r = StatsReply { models: vec![model], ..r };
        let v = serde_json::to_value(&r).unwrap();
        assert_eq!(v["models"][0]["groups"][0]["group"], "trajectory");
        assert_eq!(serde_json::from_value::<StatsReply>(v).unwrap(), r);
    }

    #[test]
    fn record_json_names_and_nulls() {
        let info = RecordInfo::new(&["f1"], &["g1"]);
        let v = record_json(&info, &[2.0, 0.0, 1.0, 3.5, 0.25, f64::NAN, -1.0]);
        assert_eq!(v["fval"], 2.0);
        assert_eq!(v["stage"], "valid");
        assert_eq!(v["assembly_mode"], 1);
        assert_eq!(v["eval_us"], 3.5);
        assert_eq!(v["objectives"]["f1"], 0.25);
        assert_eq!(v["physical"]["f1"], Value::Null);
        assert_eq!(v["constraints"]["g1"], -1.0);
        assert_eq!(record_json(&info, &[1.0]), Value::Null);

        let info = RecordInfo::with_extras(&["f1"], &["g1"], &crate::RECORD_EXTRAS);
        assert_eq!((info.width, info.layout().n_extras), (15, 8));
        assert_eq!(info.fields[7..9], ["link_outer_diameter", "link_wall_thickness"]);
        assert_eq!(info.fields[14], "elbow_sign_6");
        let mut values = vec![2.0, 0.0, 1.0, 3.5, 0.25, 0.5, -1.0, 0.04, f64::NAN];
        values.extend([1.0, -1.0, 0.0, 1.0, 1.0, -1.0]);
        let v = record_json(&info, &values);
        assert_eq!(v["constraints"].as_object().unwrap().len(), 1);
        assert_eq!(v["physical"]["f1"], 0.5);
        assert_eq!(v["physical"]["link_outer_diameter"], 0.04);
        assert_eq!(v["physical"]["link_wall_thickness"], Value::Null);
        assert_eq!(
            (v["physical"]["elbow_sign_2"].as_f64(), v["physical"]["elbow_sign_3"].as_f64()),
            (Some(-1.0), Some(0.0))
        );
    }

    #[test]
    fn record_info_fields() {
        let info = RecordInfo::new(&["f1", "f2"], &["g1"]);
        assert_eq!(info.width, 9);
        assert_eq!(info.fields.len(), 9);
        assert_eq!(info.fields[4], "obj_norm:f1");
        assert_eq!(info.fields[7], "obj_phys:f2");
        assert_eq!(info.fields[8], "g:g1");
        assert_eq!(info.layout().width(), 9);
    }

    /// JSON numbers in control commands (`evaluate_detail` parameters, layout bounds, task
    /// values) parse to exactly the `f64` they were printed from, in every build of every crate
    /// (serde_json `float_roundtrip`, enabled once for the workspace). Without it about 30 % of
    /// these random doubles come back off by an ulp or two.
    #[test]
    fn json_floats_round_trip_exactly() {
        let mut state = 0x9e37_79b9_7f4a_7c15_u64;
        let mut off = 0;
        for _ in 0..200_000 {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            let x = f64::from_bits(state);
            if !x.is_finite() {
                continue;
            }
            let text = serde_json::to_string(&x).unwrap();
            let back: f64 = serde_json::from_str(&text).unwrap();
            off += usize::from(back.to_bits() != x.to_bits());
        }
        assert_eq!(off, 0, "{off} values did not round-trip through JSON");
    }
}
