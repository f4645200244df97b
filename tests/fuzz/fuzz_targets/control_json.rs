//! Control-command front door (docs/model.md §9.3, schema/README.md §5):
//! `prfit_server::state::ServerState::handle_control` on the production model factory
//! ([`CoreFactory`]: `prfit-core` fitness models and the `null:<d>` dummy).
//!
//! The input is up to [`MAX_COMMANDS`] payloads, one per line, handled in order, so one input can
//! load a model and then use it. The state lives for the whole run like the server's: its model
//! cache spares recompiling a fitness model for every input (a crash found with a warm cache
//! replays on a fresh one, since a cached model equals a recompiled one). In a
//! payload, `@model` stands for the `model_id` of the last successful `load_model` of the input
//! (the id is a hash the fuzzer cannot guess). `load_model` requests with the dummy's busy-wait
//! option `sleep_us` are skipped: a long wait is that option's purpose.
//!
//! Invariants: never panics; every reply is a JSON object with a boolean `ok` that is true exactly
//! when the status is `ok`; an error reply's `error.code`/`error.status` are the header status.
#![no_main]

use std::sync::{Arc, Mutex, OnceLock};

use libfuzzer_sys::fuzz_target;
use prfit_schema::BatchStatus;
use prfit_schema::control::ControlRequest;
use prfit_server::state::ServerState;
use prfit_server::{CoreFactory, ServerConfig};
use serde_json::Value;

/// Payloads handled per input.
const MAX_COMMANDS: usize = 8;
/// Placeholder for the last loaded model id.
const MODEL_PLACEHOLDER: &[u8] = b"@model";

fn state() -> &'static Mutex<ServerState> {
    static STATE: OnceLock<Mutex<ServerState>> = OnceLock::new();
    STATE.get_or_init(|| {
        let config = ServerConfig { threads: 1, ..Default::default() }.validated().expect("config");
        Mutex::new(ServerState::new(config, Arc::new(CoreFactory)).expect("state"))
    })
}

/// `payload` with every [`MODEL_PLACEHOLDER`] replaced by `model_id`.
fn substitute(payload: &[u8], model_id: &str) -> Vec<u8> {
    let mut out = Vec::with_capacity(payload.len());
    let mut rest = payload;
    while !rest.is_empty() {
        if rest.starts_with(MODEL_PLACEHOLDER) {
            out.extend_from_slice(model_id.as_bytes());
            rest = &rest[MODEL_PLACEHOLDER.len()..];
        } else {
            out.push(rest[0]);
            rest = &rest[1..];
        }
    }
    out
}

/// Whether the payload is a `load_model` with the busy-wait option.
fn sleeps(payload: &[u8]) -> bool {
    matches!(serde_json::from_slice(payload), Ok(ControlRequest::LoadModel(l)) if l.options.contains_key("sleep_us"))
}

fuzz_target!(|data: &[u8]| {
    let mut guard = state().lock().unwrap_or_else(|e| e.into_inner());
    let state = &mut *guard;
    let mut model_id = String::from("0000000000000000");
    for line in data.split(|&b| b == b'\n').take(MAX_COMMANDS) {
        let payload = substitute(line, &model_id);
        if sleeps(&payload) {
            continue;
        }
        let (status, reply) = state.handle_control(&payload);
        let reply: Value = serde_json::from_slice(&reply).expect("reply is JSON");
        let ok = reply["ok"].as_bool().expect("reply has a boolean `ok`");
        assert_eq!(ok, status == BatchStatus::Ok, "{status:?} {reply}");
        if ok {
            if let Some(id) = reply["model_id"].as_str().filter(|_| reply.get("layout").is_some()) {
                model_id = id.to_owned();
            }
        } else {
            assert_eq!(reply["error"]["code"].as_i64(), Some(i64::from(status.code())), "{reply}");
            assert_eq!(reply["error"]["status"].as_str(), Some(status.name()), "{reply}");
        }
    }
});
