//! Child processes of the transport tests (`tests/transport.rs`, docs/model.md §9.4): a client that
//! gets killed in the middle of a request, and a process holding a stale, incompatible service.
//! `cargo test -p prfit-server` builds it into `target/<profile>/examples/`.
//!
//! * `transport_helper client <service> <n>`: connects, loads `null:4` with 150 ms per particle,
//!   prints `sending`, then blocks in a batch of `n` particles until it is killed (prints
//!   `unexpectedly finished` if the batch returns);
//! * `transport_helper stale-service <service>`: creates `<service>/eval` with a QoS the server
//!   does not accept, prints `created`, and waits (60 s) to be killed.

use std::process::ExitCode;
use std::time::Duration;

use iceoryx2::prelude::*;
use prfit_client::Client;
use prfit_schema::{EvalRequestHeader, EvalResponseHeader, ServiceNames};
use serde_json::{Map, json};

/// Per-particle compute time of the client's model, µs: its batch outlives the test's kill.
const SLOW_SLEEP_US: u64 = 150_000;

fn client(service: &str, n: usize) -> Result<(), String> {
    let mut client = Client::builder()
        .service(service)
        .deadline(Duration::from_secs(60))
        .connect_timeout(Duration::from_secs(30))
        .connect()
        .map_err(|e| format!("connect: {e}"))?;
    let mut opts = Map::new();
    opts.insert("sleep_us".into(), json!(SLOW_SLEEP_US));
    let h = client.load_model("null:4", "hrc", opts).map_err(|e| format!("load_model: {e}"))?;
    println!("sending");
    let _ = client.evaluate(h.model_id, &vec![0.5; n * 4], n);
    println!("unexpectedly finished");
    Ok(())
}

fn stale_service(service: &str) -> Result<(), String> {
    let config = prfit_schema::ipc::ipc_config().map_err(|e| e.to_string())?;
    let node = NodeBuilder::new().config(&config).create::<ipc::Service>().map_err(|e| e.to_string())?;
    let name = ServiceName::new(&ServiceNames::new(service).eval).map_err(|e| e.to_string())?;
    let _stale = node
        .service_builder(&name)
        .request_response::<[f64], [f64]>()
        .request_user_header::<EvalRequestHeader>()
        .response_user_header::<EvalResponseHeader>()
        .max_clients(3)
        .enable_fire_and_forget_requests(true)
        .create()
        .map_err(|e| e.to_string())?;
    println!("created");
    std::thread::sleep(Duration::from_secs(60));
    Ok(())
}

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let result = match args.iter().map(String::as_str).collect::<Vec<_>>()[..] {
        ["client", service, n] => {
            n.parse().map_err(|e| format!("particles {n:?}: {e}")).and_then(|n| client(service, n))
        }
        ["stale-service", service] => stale_service(service),
        _ => Err("usage: transport_helper client <service> <n> | stale-service <service>".to_owned()),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("transport_helper: {e}");
            ExitCode::FAILURE
        }
    }
}
