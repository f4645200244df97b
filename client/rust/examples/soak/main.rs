//! Bounded soak of `prfit-server` (docs/model.md §9): one real server, N concurrent client processes,
//! chaos, and end-to-end checks.
//!
//! ```text
//! cargo build --release -p prfit-server
//! cargo run --release -p prfit-client --example soak -- [--clients N] [--duration S] [--seed U64]
//!                                                       [--server-threads T]
//! ```
//!
//! Defaults: 8 clients, 600 s, a time-based seed (printed), 2 server threads. The server binary is
//! `$PRFIT_SERVER_BIN`, else `prfit-server` in the directory above this example's
//! (`target/release/`). The driver starts the server on a private service name (with
//! `--null-model` when `prfit-server --help` lists it), warms it up, and re-executes this program
//! with the hidden `--worker` option as the client processes ([`worker`]).
//!
//! Workload of every client ([`workload`]): sessions of a few requests on a fresh connection
//! (connect, `load_model` ×3, then a mix of `null:17` batches of 1..=256 particles — some on the
//! busy-waiting `sleep_us` variant —, `6-RUS:G6P4` batches of random particles and the committed
//! valid particles, `evaluate_detail` and `ping`), every response compared with the expected
//! result: the `null` formula (schema/README.md §5) or in-process `prfit_core` evaluation, bit
//! for bit except `eval_us`.
//!
//! Chaos ([`driver`]): random clients are killed (SIGKILL or SIGTERM) while they wait for a
//! response and restarted at once; about one client incarnation in five runs with a deadline of a
//! few milliseconds and exits at its first timeout.
//!
//! Checks (exit status 1 and `soak FAILED: <reasons>` on any failure, else `soak OK`): no
//! mismatched response, no lost response (a surviving client's request without a response or a
//! documented error status before its deadline), no crashed or stuck client, server RSS
//! (`VmRSS`) after the run ≤ 1.5 × after warm-up + 32 MiB, the server answers `ping` at the end
//! and exits 0 on SIGTERM, no `/dev/shm` entry of prefix `prfit<uid>_` left after it stopped
//! that was not there before it started and was created by one of the soak's processes (other
//! servers of the same user share the prefix). Printed per client: requests by outcome, kills,
//! incarnations, p50/p99 latency of successful requests and throughput.

mod args;
mod driver;
mod worker;
mod workload;

use std::process::ExitCode;

fn main() -> ExitCode {
    prfit_client::quiet_ipc_logging();
    let argv: Vec<String> = std::env::args().skip(1).collect();
    match argv.split_first() {
        Some((first, rest)) if first == worker::FLAG => worker::main(rest),
        _ => driver::main(&argv),
    }
}
