//! One client process of the soak (`soak --worker --service NAME --seed U64 --deadline-ms MS
//! --until-ms T [--short]`, started by the driver).
//!
//! Until the wall clock reaches `T` (ms since 1970) it runs sessions: connect a new client,
//! load the models, send 1..=6 requests of the mix, disconnect. Every request is reported on
//! stdout as it happens, one line each:
//!
//! ```text
//! send <seq> <kind>
//! done <seq> <kind> <outcome> <latency_us> <particles> [<detail>]
//! ```
//!
//! (`kind`: [`Kind::name`]; `outcome`: [`Outcome::word`]). Exit status 0 at `T`; with `--short`
//! (a deliberately short deadline) [`EXIT_TIMED_OUT`] at the first timeout; 1 when stdout is gone
//! or the setup fails.

use std::io::{Stdout, Write};
use std::process::ExitCode;
use std::time::{Duration, SystemTime, UNIX_EPOCH};

use crate::args::Options;
use crate::workload::{Kind, Outcome, Recorder, Workload};

/// First argument that selects the worker mode.
pub const FLAG: &str = "--worker";
/// Exit status of a `--short` worker after its first timeout.
pub const EXIT_TIMED_OUT: u8 = 3;
/// Most requests of one session after the model loads.
const MAX_SESSION: u64 = 6;
/// Pause before connecting again after a failed connect.
const RECONNECT_PAUSE: Duration = Duration::from_millis(100);

/// Milliseconds since 1970 (the clock of `--until-ms`).
pub fn unix_ms() -> u64 {
    SystemTime::now().duration_since(UNIX_EPOCH).map_or(0, |d| d.as_millis() as u64)
}

/// [`Recorder`] writing the event lines.
struct Lines {
    seq: u64,
    out: Stdout,
    /// Writing failed (the driver is gone): stop.
    broken: bool,
}

impl Lines {
    fn line(&mut self, text: &str) {
        let mut out = self.out.lock();
        if writeln!(out, "{text}").and_then(|()| out.flush()).is_err() {
            self.broken = true;
        }
    }
}

impl Recorder for Lines {
    fn sent(&mut self, kind: Kind) {
        self.seq += 1;
        let text = format!("send {} {}", self.seq, kind.name());
        self.line(&text);
    }

    fn done(&mut self, kind: Kind, outcome: &Outcome, latency: Duration, particles: usize) {
        let detail = outcome.detail().replace(['\n', '\r'], " ");
        let text = format!(
            "done {} {} {} {} {particles} {detail}",
            self.seq,
            kind.name(),
            outcome.word(),
            latency.as_micros()
        );
        self.line(&text);
    }
}

/// Entry point of the worker mode (`argv` after [`FLAG`]).
pub fn main(argv: &[String]) -> ExitCode {
    match run(argv) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("soak worker: {e}");
            ExitCode::FAILURE
        }
    }
}

fn run(argv: &[String]) -> Result<ExitCode, String> {
    let o = Options::parse(argv, &["service", "seed", "deadline-ms", "until-ms"], &["short"])?;
    let service: String = o.require("service")?;
    let deadline = Duration::from_millis(o.require("deadline-ms")?);
    let until: u64 = o.require("until-ms")?;
    let short = o.flag("short");
    let mut workload = Workload::new(o.require("seed")?)?;
    let mut rec = Lines { seq: 0, out: std::io::stdout(), broken: false };
    let timed_out = |outcome: &Outcome| short && *outcome == Outcome::Timeout;
    while unix_ms() < until && !rec.broken {
        let Ok(mut client) = workload.connect(&service, deadline, &mut rec) else {
            std::thread::sleep(RECONNECT_PAUSE);
            continue;
        };
        let models = match workload.load(&mut client, &mut rec) {
            Ok(m) => m,
            Err(o) if timed_out(&o) => return Ok(ExitCode::from(EXIT_TIMED_OUT)),
            Err(_) => continue,
        };
        for _ in 0..workload.between(1, MAX_SESSION) {
            if unix_ms() >= until || rec.broken {
                break;
            }
            if timed_out(&workload.step(&mut client, &models, &mut rec)) {
                return Ok(ExitCode::from(EXIT_TIMED_OUT));
            }
        }
    }
    Ok(if rec.broken { ExitCode::FAILURE } else { ExitCode::SUCCESS })
}
