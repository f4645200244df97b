//! Criterion benches of the IPC path against a real `prfit-server` process (docs/model.md §9, §10.3):
//!
//! * `ipc/rust_null_64x17`: one `prfit-client` round trip of a 64 × 17 batch on the `null:17`
//!   transport dummy (budget: p50 ≤ 15 µs);
//! * `ipc/hrc_in_process_64` vs `ipc/hrc_server_64`: the same 64 seeded random particles of
//!   `6-RUS:G6P4` on the HRC task, evaluated by `evaluate_batch` in this process and through the
//!   server, both on [`THREADS`] worker thread(s): the difference is the IPC overhead of a real
//!   batch;
//! * `ipc/hrc_valid_in_process_4` vs `ipc/hrc_valid_server_4`: a valid particle repeated 4 times
//!   (full evaluation, the expensive case).
//!
//! The server binary is `$PRFIT_SERVER_BIN`, else `prfit-server` in the profile directory of this
//! bench (`target/release` for `cargo bench`); build it first with
//! `cargo build --release -p prfit-server`. Without it only the in-process benches run. The
//! Python client's round trip is measured by `client/python/bench/bench_ipc.py`.

use std::hint::black_box;
use std::path::PathBuf;
use std::time::Duration;

use criterion::Criterion;
use prfit_client::Client;
use prfit_core::evaluation::{Model, evaluate_batch_in};
use prfit_core::math::SplitMix64;
use prfit_core::task::Task;
use prfit_testkit::server::{ServerProcess, built_server_binary};
use prfit_testkit::valid::VALID;

/// Worker threads of the in-process pool and of the server.
const THREADS: usize = 1;
/// Real structure of the HRC benches.
const STRUCTURE: &str = "6-RUS:G6P4";
/// A valid particle of `6-RUS:G6P4` on the HRC task (shared test data).
fn valid_rus_g6p4() -> &'static [f64] {
    let set = VALID.iter().find(|s| s.structure == STRUCTURE).expect("valid 6-RUS:G6P4 particles");
    set.particles[0]
}

/// A server on a unique service name (`$PRFIT_SERVER_BIN`, else `prfit-server` in the profile
/// directory), stopped and reaped on drop.
fn start_server() -> Result<ServerProcess, String> {
    let binary = std::env::var_os("PRFIT_SERVER_BIN").map(PathBuf::from).or_else(built_server_binary).ok_or(
        "prfit-server binary not found: build it with `cargo build --release -p prfit-server` \
         or set PRFIT_SERVER_BIN",
    )?;
    let service = format!("prfit-bench-ipc-{}", std::process::id());
    ServerProcess::spawn_binary(&binary, service, &["--threads", &THREADS.to_string(), "--null-model"])
        .map_err(|e| format!("cannot start {}: {e}", binary.display()))
}

fn connect(server: &ServerProcess) -> Result<Client, String> {
    Client::builder()
        .service(server.service.as_str())
        .connect_timeout(Duration::from_secs(10))
        .deadline(Duration::from_secs(120))
        .connect()
        .map_err(|e| format!("cannot connect to the server: {e}"))
}

/// `n` particles uniform in `bounds`, row-major, from SplitMix64(`seed`).
fn particles(bounds: &[(f64, f64)], n: usize, seed: u64) -> Vec<f64> {
    let mut rng = SplitMix64::new(seed);
    (0..n).flat_map(|_| bounds.iter().map(|&(lo, hi)| rng.uniform(lo, hi)).collect::<Vec<_>>()).collect()
}

/// The HRC batches: 64 random particles and the valid particle 4 times.
struct HrcBatches {
    model: Model,
    random: Vec<f64>,
    valid: Vec<f64>,
}

impl HrcBatches {
    fn new() -> Result<Self, String> {
        let model = Model::compile(STRUCTURE, Task::hrc(), "hrc").map_err(|e| e.to_string())?;
        let bounds: Vec<(f64, f64)> =
            model.layout().parameters().iter().map(|p| (p.lower, p.upper)).collect();
        let random = particles(&bounds, 64, 1);
        let valid = valid_rus_g6p4().repeat(4);
        Ok(Self { model, random, valid })
    }
}

fn bench_in_process(c: &mut Criterion, hrc: &HrcBatches) -> Result<(), String> {
    let pool = rayon::ThreadPoolBuilder::new().num_threads(THREADS).build().map_err(|e| e.to_string())?;
    let width = hrc.model.record().width();
    let mut group = c.benchmark_group("ipc");
    for (name, x, samples) in
        [("hrc_in_process_64", &hrc.random, 30), ("hrc_valid_in_process_4", &hrc.valid, 10)]
    {
        let mut out = vec![f64::NAN; x.len() / hrc.model.dimension() * width];
        group.sample_size(samples);
        group.bench_function(name, |b| {
            b.iter(|| evaluate_batch_in(&pool, &hrc.model, black_box(x), &mut out).is_ok())
        });
    }
    group.finish();
    Ok(())
}

fn bench_server(c: &mut Criterion, hrc: &HrcBatches, server: &ServerProcess) -> Result<(), String> {
    let mut client = connect(server)?;
    let err = |e: prfit_client::ClientError| e.to_string();
    let null = client.load_model("null:17", "hrc", Default::default()).map_err(err)?;
    let real = client.load_model(STRUCTURE, "hrc", Default::default()).map_err(err)?;
    if real.model_id != hrc.model.id() || real.dim != hrc.model.dimension() {
        return Err("the server's 6-RUS:G6P4 model differs from the in-process one".into());
    }
    let x_null = particles(&[(-1.0, 1.0); 17], 64, 1);
    let mut out = vec![f64::NAN; 64 * real.record.width.max(null.record.width) as usize];
    // One checked round trip each before measuring (errors end the bench, never a panic inside).
    client.evaluate_into(null.model_id, &x_null, 64, &mut out).map_err(err)?;
    client.evaluate_into(real.model_id, &hrc.valid, 4, &mut out).map_err(err)?;

    // Failed round trips are counted while measuring and reported afterwards.
    let mut failures = 0usize;
    let mut group = c.benchmark_group("ipc");
    group.sample_size(100);
    group.bench_function("rust_null_64x17", |b| {
        b.iter(|| {
            failures +=
                usize::from(client.evaluate_into(null.model_id, black_box(&x_null), 64, &mut out).is_err())
        })
    });
    for (name, x, samples) in [("hrc_server_64", &hrc.random, 30), ("hrc_valid_server_4", &hrc.valid, 10)] {
        let n = x.len() / real.dim;
        group.sample_size(samples);
        group.bench_function(name, |b| {
            b.iter(|| {
                failures +=
                    usize::from(client.evaluate_into(real.model_id, black_box(x), n, &mut out).is_err())
            })
        });
    }
    group.finish();
    if failures > 0 {
        return Err(format!("{failures} round trips failed while measuring"));
    }
    Ok(())
}

fn main() {
    let mut criterion = Criterion::default().configure_from_args();
    let hrc = match HrcBatches::new() {
        Ok(h) => h,
        Err(e) => {
            eprintln!("ipc bench: {e}");
            std::process::exit(1);
        }
    };
    if let Err(e) = bench_in_process(&mut criterion, &hrc) {
        eprintln!("ipc bench: in-process: {e}");
    }
    match start_server() {
        Ok(server) => {
            if let Err(e) = bench_server(&mut criterion, &hrc, &server) {
                eprintln!("ipc bench: server: {e}");
            }
        }
        Err(e) => eprintln!("ipc bench: server benches skipped: {e}"),
    }
    criterion.final_summary();
}
