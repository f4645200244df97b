//! The request/response protocol of the server without its transport (schema/README.md §2–§5,
//! docs/model.md §9.3): eval request validation, eval response headers, and the control exchange
//! (header checks, dispatch to the control handler, response header). Works on the
//! plain `#[repr(C)]` headers of `prfit-schema` and byte/`f64` slices; the iceoryx2 side
//! (`crate::ipc`, `crate::server`) only moves them between ports and these functions.

use std::sync::Arc;
use std::time::{Duration, SystemTime, UNIX_EPOCH};

use prfit_schema::control::{ErrorBody, RecordInfo, error_reply};
use prfit_schema::{BatchStatus, ControlHeader, EvalRequestHeader, EvalResponseHeader, PROTOCOL_VERSION};

use crate::model::ServedModel;
use crate::registry::ModelRegistry;

/// Current wall clock in ns since the UNIX epoch (0 if the clock is before 1970).
pub fn unix_now_ns() -> u64 {
    SystemTime::now().duration_since(UNIX_EPOCH).map(|d| d.as_nanos() as u64).unwrap_or(0)
}

/// A request that passed [`validate_request`].
pub struct ValidRequest {
    /// The model to evaluate with.
    pub model: Arc<dyn ServedModel>,
    /// Time left until `deadline_unix_ns` at validation (`None`: no deadline). The server adds it
    /// to the monotonic receipt time once; realtime is compared only at this one point.
    pub time_left: Option<Duration>,
}

/// Checks a request before any indexing (docs/model.md §9.3): protocol version, reserved flags,
/// `n_particles·n_params == payload_len`, batch limit, known model, model dimension, deadline
/// (against the realtime clock `now_unix_ns`). Returns the model and the time left until the
/// deadline on success, else the status of the error response.
pub fn validate_request(
    header: &EvalRequestHeader,
    payload_len: usize,
    max_batch_particles: usize,
    registry: &mut ModelRegistry,
    now_unix_ns: u64,
) -> Result<ValidRequest, BatchStatus> {
    if header.protocol_version != PROTOCOL_VERSION {
        return Err(BatchStatus::ProtocolMismatch);
    }
    if header.flags != 0 {
        return Err(BatchStatus::Malformed);
    }
    let n = header.n_particles as usize;
    match n.checked_mul(header.n_params as usize) {
        Some(len) if len == payload_len => {}
        _ => return Err(BatchStatus::Malformed),
    }
    if n > max_batch_particles {
        return Err(BatchStatus::OversizedBatch);
    }
    let model = registry.get(header.model_id).ok_or(BatchStatus::UnknownModel)?;
    if model.dimension() != header.n_params as usize {
        return Err(BatchStatus::DimensionMismatch);
    }
    let time_left = match header.deadline_unix_ns {
        0 => None,
        d if now_unix_ns > d => return Err(BatchStatus::DeadlineExpired),
        d => Some(Duration::from_nanos(d - now_unix_ns)),
    };
    Ok(ValidRequest { model, time_left })
}

/// Eval response header for request `h` (schema/README.md §3): `n` records of the layout
/// `record` (`None` for an error without records), `compute_ns` from receipt to response.
pub fn response_header(
    h: &EvalRequestHeader,
    status: BatchStatus,
    record: Option<&RecordInfo>,
    n: usize,
    compute_ns: u64,
) -> EvalResponseHeader {
    let mut header = EvalResponseHeader {
        protocol_version: PROTOCOL_VERSION,
        batch_status: status.code(),
        batch_id: h.batch_id,
        model_id: h.model_id,
        compute_ns,
        ..Default::default()
    };
    if let Some(info) = record {
        header.n_particles = n as u32;
        header.record_width = info.width;
        header.n_objectives = info.n_objectives;
        header.n_constraints = info.n_constraints;
    }
    header
}

/// Answers one control request (schema/README.md §4, §5): checks the header (protocol version,
/// `reserved0`, `payload_len` against the `payload` received), refuses every command with
/// `shutting_down` while the server stops, else passes the payload to `dispatch`
/// ([`crate::state::ServerState::handle_control`]: status and JSON reply). Returns the response
/// header (echoing `request_id`) and the JSON body.
pub fn control_reply(
    h: &ControlHeader,
    payload: &[u8],
    shutting_down: bool,
    dispatch: impl FnOnce(&[u8]) -> (BatchStatus, Vec<u8>),
) -> (ControlHeader, Vec<u8>) {
    let refusal = if h.protocol_version != PROTOCOL_VERSION {
        Some((
            BatchStatus::ProtocolMismatch,
            format!("protocol version {} (server: {PROTOCOL_VERSION})", h.protocol_version),
        ))
    } else if h.reserved0 != 0 {
        Some((BatchStatus::Malformed, format!("reserved0 is {}, must be 0", h.reserved0)))
    } else if h.payload_len as usize != payload.len() {
        Some((BatchStatus::Malformed, format!("payload_len {} but {} bytes", h.payload_len, payload.len())))
    } else if shutting_down {
        Some((BatchStatus::ShuttingDown, "server is shutting down".to_owned()))
    } else {
        None
    };
    let (status, body) = match refusal {
        Some((status, message)) => (status, error_reply(&ErrorBody::new(status, message))),
        None => dispatch(payload),
    };
    let header = ControlHeader {
        protocol_version: PROTOCOL_VERSION,
        status: status.code(),
        request_id: h.request_id,
        payload_len: body.len() as u32,
        reserved0: 0,
    };
    (header, body)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::ServerConfig;
    use crate::model::{NULL_RECORD_WIDTH, NullFactory, NullModel};
    use crate::state::ServerState;
    use prfit_schema::control::parse_reply;
    use prfit_schema::model_id_of;

    fn registry() -> (ModelRegistry, u64) {
        let mut r = ModelRegistry::new(4);
        let id = model_id_of("null:3");
        r.insert(id, Arc::new(NullModel::new(3, 0).unwrap()));
        (r, id)
    }

    #[test]
    fn validation_statuses() {
        let (mut r, id) = registry();
        let ok = EvalRequestHeader::new(1, id, 2, 3, 0);
        assert_eq!(validate_request(&ok, 6, 10, &mut r, 0).ok().map(|v| v.time_left), Some(None));
        let zero = EvalRequestHeader { n_particles: 0, ..ok };
        assert!(validate_request(&zero, 0, 10, &mut r, 0).is_ok(), "zero particles are a valid batch");
        let later = EvalRequestHeader { deadline_unix_ns: 1_000_100, ..ok };
        assert_eq!(
            validate_request(&later, 6, 10, &mut r, 1_000).ok().and_then(|v| v.time_left),
            Some(Duration::from_nanos(999_100))
        );
        let v = |h: EvalRequestHeader, len: usize, r: &mut ModelRegistry| {
            validate_request(&h, len, 10, r, 100).err()
        };
        assert_eq!(
            v(EvalRequestHeader { protocol_version: 9, ..ok }, 6, &mut r),
            Some(BatchStatus::ProtocolMismatch)
        );
        assert_eq!(v(EvalRequestHeader { flags: 1, ..ok }, 6, &mut r), Some(BatchStatus::Malformed));
        assert_eq!(v(ok, 5, &mut r), Some(BatchStatus::Malformed));
        let huge = EvalRequestHeader { n_particles: u32::MAX, n_params: u32::MAX, ..ok };
        assert_eq!(v(huge, 6, &mut r), Some(BatchStatus::Malformed));
        assert_eq!(
            v(EvalRequestHeader { n_particles: 11, n_params: 3, ..ok }, 33, &mut r),
            Some(BatchStatus::OversizedBatch)
        );
        assert_eq!(
            v(EvalRequestHeader { model_id: id ^ 1, ..ok }, 6, &mut r),
            Some(BatchStatus::UnknownModel)
        );
        assert_eq!(
            v(EvalRequestHeader { n_params: 2, n_particles: 3, ..ok }, 6, &mut r),
            Some(BatchStatus::DimensionMismatch)
        );
        assert_eq!(
            v(EvalRequestHeader { deadline_unix_ns: 99, ..ok }, 6, &mut r),
            Some(BatchStatus::DeadlineExpired)
        );
        assert_eq!(v(EvalRequestHeader { deadline_unix_ns: 100, ..ok }, 6, &mut r), None);
    }

    #[test]
    fn response_header_fields() {
        let req = EvalRequestHeader::new(7, 0xabcd, 5, 3, 0);
        let model = NullModel::new(3, 0).unwrap();
        let h = response_header(&req, BatchStatus::Cancelled, Some(model.record_info()), 2, 1234);
        assert_eq!(
            (h.protocol_version, h.batch_status, h.batch_id, h.model_id, h.compute_ns),
            (PROTOCOL_VERSION, BatchStatus::Cancelled.code(), 7, 0xabcd, 1234)
        );
        assert_eq!(
            (h.n_particles, h.record_width as usize, h.n_objectives, h.n_constraints),
            (2, NULL_RECORD_WIDTH, 2, 1)
        );
        let e = response_header(&req, BatchStatus::UnknownModel, None, 5, 9);
        assert_eq!((e.batch_status, e.batch_id, e.model_id), (BatchStatus::UnknownModel.code(), 7, 0xabcd));
        assert_eq!((e.n_particles, e.record_width, e.n_objectives, e.n_constraints), (0, 0, 0, 0));
    }

    #[test]
    fn control_header_checks_and_dispatch() {
        let config = ServerConfig { threads: 1, null_model: true, ..Default::default() };
        let mut state = ServerState::new(config, Arc::new(NullFactory)).unwrap();
        let ping = br#"{"cmd":"ping"}"#;
        let ok = ControlHeader {
            protocol_version: PROTOCOL_VERSION,
            status: 0,
            request_id: 42,
            payload_len: ping.len() as u32,
            reserved0: 0,
        };
        let mut reply = |h: ControlHeader, shutting_down: bool| {
            let (rh, body) = control_reply(&h, ping, shutting_down, |p| state.handle_control(p));
            assert_eq!((rh.protocol_version, rh.request_id, rh.reserved0), (PROTOCOL_VERSION, 42, 0));
            assert_eq!(rh.payload_len as usize, body.len());
            (BatchStatus::from_code(rh.status).unwrap(), parse_reply(&body).map_err(|e| e.message))
        };
        let (status, body) = reply(ok, false);
        assert_eq!(status, BatchStatus::Ok);
        assert_eq!(body.unwrap()["protocol_version"], PROTOCOL_VERSION);
        let refused = [
            (ControlHeader { protocol_version: 9, ..ok }, false, BatchStatus::ProtocolMismatch),
            (ControlHeader { reserved0: 1, ..ok }, false, BatchStatus::Malformed),
            (ControlHeader { payload_len: 3, ..ok }, false, BatchStatus::Malformed),
            (ok, true, BatchStatus::ShuttingDown),
        ];
        let messages = [
            format!("protocol version 9 (server: {PROTOCOL_VERSION})"),
            "reserved0 is 1, must be 0".to_owned(),
            "payload_len 3 but 14 bytes".to_owned(),
            "server is shutting down".to_owned(),
        ];
        for ((h, shutting_down, want), message) in refused.into_iter().zip(messages) {
            assert_eq!(reply(h, shutting_down), (want, Err(message)), "{h:?}");
        }
        // Refused headers are not dispatched: only the one ping reached the control handler.
        assert_eq!(state.stats.reply(0).control_requests, 1);
    }
}
