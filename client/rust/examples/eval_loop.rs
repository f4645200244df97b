//! Evaluates particle sets many times through a running `prfit-server` and prints every record
//! bit for bit (the Rust side of the mixed-client test, `client/python/tests/test_mixed_clients.py`).
//!
//! ```text
//! eval_loop [--service NAME] [--task hrc|FILE] [--rounds R] [--batch B] [--ready FILE --go FILE]
//!           [--deadline S] [--discarded] STRUCTURE=CSV...
//! ```
//!
//! Each `STRUCTURE=CSV` loads a model (`null:<d>` or a real structure on `--task`) and reads its
//! particles (one per row, comma-separated, no header). With `--ready`/`--go` (a common start of
//! several clients) it then creates the file `--ready` and waits up to 60 s for the file `--go`.
//! Each of `R` rounds sends the particles in batches of at most `B`, alternating between the
//! models batch by batch. Output, once at the end: one line `<model> <round> <row> <record as
//! 16-hex-digit f64 bit patterns...>` per record, then `# <first send> <last response>` in ns
//! since 1970, and with `--discarded` a last line `discarded <count>` (responses the client
//! discarded as answers to other requests, `Client::discarded_responses`). `--deadline` sets the
//! per-call deadline in seconds (default 120). Exit status 1 on any error.

use std::io::{BufWriter, Write};
use std::path::Path;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use prfit_client::Client;

/// Longest wait for the `--go` file.
const GO_TIMEOUT: Duration = Duration::from_secs(60);

/// Command line of the example.
struct Args {
    service: Option<String>,
    task: String,
    rounds: usize,
    batch: usize,
    ready: Option<String>,
    go: Option<String>,
    deadline: Duration,
    discarded: bool,
    models: Vec<(String, String)>,
}

fn parse_args() -> Result<Args, String> {
    let mut args = Args {
        service: None,
        task: "hrc".into(),
        rounds: 1,
        batch: 64,
        ready: None,
        go: None,
        deadline: Duration::from_secs(120),
        discarded: false,
        models: vec![],
    };
    let mut it = std::env::args().skip(1);
    while let Some(a) = it.next() {
        let mut value = |name: &str| it.next().ok_or_else(|| format!("{name} needs a value"));
        let number =
            |name: &str, v: String| v.parse::<u64>().map_err(|_| format!("{name}: `{v}` is not a number"));
        match a.as_str() {
            "--service" => args.service = Some(value("--service")?),
            "--task" => args.task = value("--task")?,
            "--rounds" => args.rounds = number("--rounds", value("--rounds")?)? as usize,
            "--batch" => args.batch = (number("--batch", value("--batch")?)? as usize).max(1),
            "--ready" => args.ready = Some(value("--ready")?),
            "--go" => args.go = Some(value("--go")?),
            "--deadline" => {
                let v = value("--deadline")?;
                args.deadline = v
                    .parse::<f64>()
                    .ok()
                    .and_then(|s| Duration::try_from_secs_f64(s).ok())
                    .ok_or_else(|| format!("--deadline: `{v}` is not a number of seconds"))?;
            }
            "--discarded" => args.discarded = true,
            spec => {
                let (structure, csv) =
                    spec.split_once('=').ok_or_else(|| format!("`{spec}` is not STRUCTURE=CSV"))?;
                args.models.push((structure.to_owned(), csv.to_owned()));
            }
        }
    }
    if args.models.is_empty() {
        return Err("usage: eval_loop [--service NAME] [--task T] [--rounds R] [--batch B] \
                    [--ready FILE --go FILE] [--deadline S] [--discarded] STRUCTURE=CSV..."
            .into());
    }
    Ok(args)
}

/// Rows of a CSV file of numbers.
fn read_csv(path: &str) -> Result<Vec<Vec<f64>>, String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("{path}: {e}"))?;
    text.lines()
        .filter(|l| !l.trim().is_empty())
        .map(|l| {
            l.split(',')
                .map(|v| v.trim().parse::<f64>().map_err(|_| format!("{path}: `{v}` is not a number")))
                .collect()
        })
        .collect()
}

fn unix_ns() -> u64 {
    SystemTime::now().duration_since(UNIX_EPOCH).map(|d| d.as_nanos() as u64).unwrap_or(0)
}

/// One loaded model with its particles, flattened row-major.
struct Set {
    model_id: u64,
    dim: usize,
    /// Record width of the model.
    width: usize,
    x: Vec<f64>,
}

fn run() -> Result<(), String> {
    let args = parse_args()?;
    let mut builder = Client::builder().deadline(args.deadline);
    if let Some(s) = &args.service {
        builder = builder.service(s.as_str());
    }
    let mut client = builder.connect().map_err(|e| e.to_string())?;
    let task_source = if args.task == "hrc" {
        "hrc".to_owned()
    } else {
        std::fs::read_to_string(&args.task).map_err(|e| format!("{}: {e}", args.task))?
    };
    let mut sets = Vec::new();
    for (structure, csv) in &args.models {
        let task = if structure.starts_with("null:") { "hrc" } else { task_source.as_str() };
        let handle = client.load_model(structure, task, Default::default()).map_err(|e| e.to_string())?;
        if handle.dim == 0 {
            return Err(format!("{structure}: model of dimension 0"));
        }
        let rows = read_csv(csv)?;
        if let Some(r) = rows.iter().find(|r| r.len() != handle.dim) {
            return Err(format!(
                "{csv}: a row has {} values, {structure} has dimension {}",
                r.len(),
                handle.dim
            ));
        }
        let width = (handle.record.width as usize).max(1);
        sets.push(Set { model_id: handle.model_id, dim: handle.dim, width, x: rows.concat() });
    }

    if let Some(ready) = &args.ready {
        std::fs::write(ready, b"").map_err(|e| format!("{ready}: {e}"))?;
    }
    if let Some(go) = &args.go {
        let since = Instant::now();
        while !Path::new(go).exists() {
            if since.elapsed() > GO_TIMEOUT {
                return Err(format!("{go} did not appear within {GO_TIMEOUT:?}"));
            }
            std::thread::sleep(Duration::from_millis(1));
        }
    }
    let n_chunks = sets.iter().map(|s| (s.x.len() / s.dim).div_ceil(args.batch)).max().unwrap_or(0);
    // Per round, per set: the records of all its rows in order.
    let mut records: Vec<Vec<Vec<f64>>> = vec![vec![Vec::new(); sets.len()]; args.rounds];
    let t0 = unix_ns();
    for round in &mut records {
        for chunk in 0..n_chunks {
            for (set, out) in sets.iter().zip(round.iter_mut()) {
                let rows = set.x.chunks(args.batch * set.dim).nth(chunk);
                if let Some(rows) = rows {
                    let n = rows.len() / set.dim;
                    let result = client.evaluate(set.model_id, rows, n).map_err(|e| e.to_string())?;
                    out.extend_from_slice(&result.records);
                }
            }
        }
    }
    let t1 = unix_ns();

    let mut out = BufWriter::new(std::io::stdout().lock());
    let io = |e: std::io::Error| e.to_string();
    for (r, round) in records.iter().enumerate() {
        for (m, (values, set)) in round.iter().zip(&sets).enumerate() {
            for (i, rec) in values.chunks_exact(set.width).enumerate() {
                write!(out, "{m} {r} {i}").map_err(io)?;
                for v in rec {
                    write!(out, " {:016x}", v.to_bits()).map_err(io)?;
                }
                writeln!(out).map_err(io)?;
            }
        }
    }
    writeln!(out, "# {t0} {t1}").map_err(io)?;
    if args.discarded {
        writeln!(out, "discarded {}", client.discarded_responses()).map_err(io)?;
    }
    out.flush().map_err(io)
}

fn main() -> std::process::ExitCode {
    match run() {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("eval_loop: {e}");
            std::process::ExitCode::FAILURE
        }
    }
}
