//! The two batch evaluators give the same records (docs/model.md §5.6): in-process over
//! `evaluate_batch` and through a real `prfit-server` whose batch limit splits the batch into
//! several requests. Needs `cargo build --release -p prfit-server` first.

use std::time::Duration;

use prfit_client::{BatchEvaluator, ClientError, EvaluatorError, InProcess, ServerEvaluator};
use prfit_core::evaluation::Model;
use prfit_core::math::SplitMix64;
use prfit_core::task::Task;
use prfit_testkit::server::ServerProcess;
use prfit_testkit::valid::VALID;

const STRUCTURE: &str = "6-RUS:G6P4";
/// The server's `max_batch_particles`: the batch of [`particles`] takes three requests.
const MAX_BATCH: usize = 3;
/// Index of `eval_us` in a record (docs/model.md §9.3), the only value that varies between runs.
const EVAL_US: usize = 3;

/// The committed valid particles of [`STRUCTURE`] followed by seeded uniform ones in the bounds.
fn particles(model: &Model) -> Vec<f64> {
    let valid = VALID.iter().find(|v| v.structure == STRUCTURE).expect("valid particles of the structure");
    let mut x: Vec<f64> = valid.particles.iter().flat_map(|p| p.iter().copied()).collect();
    let bounds: Vec<(f64, f64)> = model.layout().parameters().iter().map(|p| (p.lower, p.upper)).collect();
    let mut rng = SplitMix64::new(11);
    for _ in 0..5 {
        x.extend(bounds.iter().map(|&(lo, hi)| rng.uniform(lo, hi)));
    }
    x
}

/// The records as bits, `eval_us` left out.
fn comparable(records: &[f64], width: usize) -> Vec<Vec<u64>> {
    records
        .chunks_exact(width)
        .map(|r| r.iter().enumerate().filter(|(k, _)| *k != EVAL_US).map(|(_, v)| v.to_bits()).collect())
        .collect()
}

#[test]
fn server_and_in_process_evaluators_agree() {
    let config = std::env::temp_dir().join(format!("prfit-evaluators-{}.toml", std::process::id()));
    std::fs::write(&config, format!("threads = 1\nmax_batch_particles = {MAX_BATCH}\n"))
        .expect("write config");
    let server = ServerProcess::spawn(
        format!("prfit-evaluators-{}", std::process::id()),
        &["--config", config.to_str().expect("UTF-8 path")],
    );
    let model = Model::compile(STRUCTURE, Task::hrc(), "hrc").expect("admitted structure");
    let (d, w) = (model.dimension(), model.record().width());
    let x = particles(&model);
    let n = x.len() / d;
    assert!(n > 2 * MAX_BATCH, "{n} particles do not need three requests");

    let mut local = InProcess::new();
    let mut expected = Vec::new();
    assert_eq!(local.evaluate_vec(&model, &x, &mut expected).expect("in-process").compute_ns, None);

    let mut remote = ServerEvaluator::attach(Some(&server.service), Duration::from_secs(20)).expect("attach");
    let _ = std::fs::remove_file(&config);
    assert_eq!((remote.kind(), remote.threads(), remote.max_batch_particles()), ("server", 1, MAX_BATCH));
    let mut records = vec![f64::NAN; n * w];
    let evaluated = remote.evaluate(&model, &x, &mut records).expect("server");
    assert!(evaluated.compute_ns.is_some());
    assert_eq!(comparable(&records, w), comparable(&expected, w));
    assert!(records.chunks_exact(w).all(|r| r[EVAL_US] >= 0.0), "eval_us of every particle");
    // A second batch reuses the loaded model; a buffer that is not the batch is refused unsent.
    let mut again = Vec::new();
    remote.evaluate_vec(&model, &x[..d], &mut again).expect("server, one particle");
    assert_eq!(comparable(&again, w), comparable(&expected[..w], w));
    let e = remote.evaluate(&model, &x, &mut records[..w]).unwrap_err();
    assert!(matches!(e, EvaluatorError::Batch(_)), "{e:?}");
    assert!(remote.as_server().is_some());
    assert_eq!(remote.client().discarded_responses(), 0);

    // A task the server refuses to load is its command error.
    let mut bad = ServerEvaluator::attach(Some(&server.service), Duration::from_secs(20))
        .expect("attach")
        .with_task_source("not a task file");
    let e = bad.evaluate(&model, &x[..d], &mut vec![0.0; w]).unwrap_err();
    assert!(matches!(e, EvaluatorError::Server(ClientError::Command(_))), "{e:?}");
}
