//! The soak driver: server lifecycle, client processes and chaos, accounting, checks, report.

use std::collections::{BTreeMap, BTreeSet};
use std::io::{BufRead, BufReader};
use std::os::unix::process::ExitStatusExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitCode, ExitStatus, Stdio};
use std::sync::mpsc::{Receiver, RecvTimeoutError, Sender, channel};
use std::time::{Duration, Instant};

use prfit_client::Client;
use prfit_client::prfit_schema::{PROTOCOL_VERSION, ipc};
use prfit_core::math::SplitMix64;

use crate::args::Options;
use crate::worker::{EXIT_TIMED_OUT, FLAG, unix_ms};
use crate::workload::{Kind, Outcome, Recorder, Workload, between};

/// Default number of client processes.
const DEFAULT_CLIENTS: usize = 8;
/// Default duration of the run (s).
const DEFAULT_DURATION_S: u64 = 600;
/// Default evaluation threads of the server.
const DEFAULT_SERVER_THREADS: usize = 2;
/// Per-call deadline of the clients with a normal deadline (and of the driver's own client).
const DEADLINE: Duration = Duration::from_secs(30);
/// Range of the deliberately short deadlines (ms).
const SHORT_DEADLINE_MS: (u64, u64) = (3, 30);
/// Share of client incarnations that run with a short deadline.
const SHORT_SHARE: f64 = 0.2;
/// Range of the pause between two kills (ms).
const KILL_INTERVAL_MS: (u64, u64) = (250, 1500);
/// Requests of the warm-up client before the start RSS is taken.
const WARM_UP_REQUESTS: usize = 40;
/// Time clients get beyond [`DEADLINE`] to finish after the end of the run.
const DRAIN_GRACE: Duration = Duration::from_secs(10);
/// Pause after the clients finished, so that the server's dead-node cleanup (1 s tick) has run.
const SETTLE: Duration = Duration::from_secs(2);
/// Longest wait for the server's exit after SIGTERM, and for its `/dev/shm` entries to vanish.
const EXIT_TIMEOUT: Duration = Duration::from_secs(10);
/// RSS is "flat" when end ≤ start × factor + slack.
const RSS_FACTOR: f64 = 1.5;
/// See [`RSS_FACTOR`] (KiB).
const RSS_SLACK_KIB: u64 = 32 * 1024;
/// Reasons kept per kind of finding.
const KEEP_FINDINGS: usize = 10;

/// Entry point of the driver mode.
pub fn main(argv: &[String]) -> ExitCode {
    let failures = match Options::parse(argv, &["clients", "duration", "seed", "server-threads"], &[])
        .and_then(|o| Settings::new(&o))
        .and_then(|s| soak(&s))
    {
        Ok(failures) => failures,
        Err(e) => vec![e],
    };
    if failures.is_empty() {
        println!("soak OK");
        ExitCode::SUCCESS
    } else {
        println!("soak FAILED: {}", failures.join("; "));
        ExitCode::FAILURE
    }
}

/// Settings of one run.
struct Settings {
    clients: usize,
    duration: Duration,
    seed: u64,
    server_threads: usize,
}

impl Settings {
    fn new(o: &Options) -> Result<Self, String> {
        let clients = o.get("clients", DEFAULT_CLIENTS)?;
        if clients == 0 {
            return Err("--clients must be at least 1".into());
        }
        let time_seed = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_nanos() as u64);
        Ok(Self {
            clients,
            duration: Duration::from_secs(o.get("duration", DEFAULT_DURATION_S)?),
            seed: o.get("seed", time_seed)?,
            server_threads: o.get("server-threads", DEFAULT_SERVER_THREADS)?,
        })
    }
}

/// Sends signal `name` (`TERM`, `KILL`) to `pid`; whether it was delivered.
fn send_signal(pid: u32, name: &str) -> bool {
    Command::new("kill")
        .args([format!("-{name}"), pid.to_string()])
        .stderr(Stdio::null())
        .status()
        .is_ok_and(|s| s.success())
}

/// Resident memory of a process (`/proc/<pid>/status`, KiB): the total `VmRSS` and its anonymous
/// and shared-memory parts (the latter: mapped iceoryx2 segments).
#[derive(Clone, Copy)]
struct Rss {
    total: u64,
    anon: u64,
    shmem: u64,
}

impl Rss {
    fn of(pid: u32) -> Option<Self> {
        let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
        let field = |name: &str| -> Option<u64> {
            let line = status.lines().find_map(|l| l.strip_prefix(name)?.strip_prefix(':'))?;
            line.trim().trim_end_matches("kB").trim().parse().ok()
        };
        Some(Self { total: field("VmRSS")?, anon: field("RssAnon")?, shmem: field("RssShmem")? })
    }
}

/// KiB as MiB.
fn mib(kib: u64) -> f64 {
    kib as f64 / 1024.0
}

impl std::fmt::Display for Rss {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{:.1} MiB (anonymous {:.1}, shared memory {:.1})",
            mib(self.total),
            mib(self.anon),
            mib(self.shmem)
        )
    }
}

/// Pids of the processes that created the iceoryx2 resource `name` (a `/dev/shm` entry): the
/// node and port ids in the name are iceoryx2 `UniqueSystemId`s, u128 values in decimal that
/// hold the creator's pid in bits 64..96. Other processes of the same user (other servers and
/// tests) share the prefix, so leaks are attributed to the soak's processes by these pids. (An
/// entry without ids, iceoryx2's persistent node counter `…node.<version>.global_mgmt`, is
/// created once per user and never removed by design.)
fn creator_pids(name: &str) -> impl Iterator<Item = u32> + '_ {
    name.split(|c: char| !c.is_ascii_digit())
        .filter_map(|t| t.parse::<u128>().ok())
        .filter(|v| v >> 64 != 0)
        .map(|v| (v >> 64) as u32)
}

/// The `/dev/shm` entries of the prfit prefix (`prfit<uid>_`, schema/README.md §1.1).
fn shm_entries(prefix: &str) -> BTreeSet<String> {
    let Ok(dir) = std::fs::read_dir("/dev/shm") else {
        return BTreeSet::new();
    };
    dir.filter_map(|e| e.ok()?.file_name().into_string().ok()).filter(|n| n.starts_with(prefix)).collect()
}

/// `$PRFIT_SERVER_BIN`, else `prfit-server` in the directory above this example's.
fn server_binary() -> Result<PathBuf, String> {
    if let Some(p) = std::env::var_os("PRFIT_SERVER_BIN") {
        let p = PathBuf::from(p);
        return if p.is_file() {
            Ok(p)
        } else {
            Err(format!("PRFIT_SERVER_BIN={} is not a file", p.display()))
        };
    }
    let exe = std::env::current_exe().map_err(|e| format!("cannot locate this executable: {e}"))?;
    let dir = exe.parent().and_then(Path::parent).unwrap_or(Path::new("."));
    let bin = dir.join("prfit-server");
    if bin.is_file() {
        Ok(bin)
    } else {
        Err(format!(
            "prfit-server not found at {}: build it with `cargo build --release -p prfit-server` \
             or set PRFIT_SERVER_BIN",
            bin.display()
        ))
    }
}

/// The spawned `prfit-server`; SIGKILLed on drop if still running. Its log goes to a file.
struct Server {
    child: Child,
    log: PathBuf,
}

impl Server {
    fn start(bin: &Path, service: &str, threads: usize) -> Result<Self, String> {
        let help = Command::new(bin).arg("--help").output().map_err(|e| format!("{}: {e}", bin.display()))?;
        let null_model = String::from_utf8_lossy(&help.stdout).contains("--null-model");
        let log = std::env::temp_dir().join(format!("{service}-server.log"));
        let file = std::fs::File::create(&log).map_err(|e| format!("{}: {e}", log.display()))?;
        let mut cmd = Command::new(bin);
        cmd.args(["--service", service, "--threads", &threads.to_string()]);
        if null_model {
            cmd.arg("--null-model");
        }
        cmd.stdin(Stdio::null()).stdout(Stdio::null()).stderr(file);
        println!(
            "soak: {} --service {service} --threads {threads}{}",
            bin.display(),
            if null_model { " --null-model" } else { "" }
        );
        let child = cmd.spawn().map_err(|e| format!("cannot start {}: {e}", bin.display()))?;
        Ok(Self { child, log })
    }

    fn pid(&self) -> u32 {
        self.child.id()
    }

    /// `Some(status)` once the server has exited.
    fn exited(&mut self) -> Option<ExitStatus> {
        self.child.try_wait().ok().flatten()
    }

    /// SIGTERM, then the exit status within [`EXIT_TIMEOUT`].
    fn terminate(&mut self) -> Result<ExitStatus, String> {
        if !send_signal(self.pid(), "TERM") {
            return Err("SIGTERM could not be delivered".into());
        }
        let since = Instant::now();
        while since.elapsed() < EXIT_TIMEOUT {
            if let Some(s) = self.exited() {
                return Ok(s);
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        Err(format!("still running {EXIT_TIMEOUT:?} after SIGTERM"))
    }
}

impl Drop for Server {
    fn drop(&mut self) {
        if self.exited().is_none() {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

/// Counters of one client slot over all its incarnations.
#[derive(Default)]
struct ClientStats {
    incarnations: u64,
    kills: u64,
    calls: u64,
    ok: u64,
    statuses: u64,
    short_timeouts: u64,
    lost: u64,
    mismatches: u64,
    crashes: u64,
    /// Requests in flight when the client was killed (not lost: nobody waits for them).
    abandoned: u64,
    particles: u64,
    /// Latencies of successful requests (µs), connects excluded.
    latencies_us: Vec<u64>,
}

/// Nearest-rank percentile `p` (0..=1) of sorted `v`.
fn percentile(v: &[u64], p: f64) -> Option<u64> {
    let rank = ((p * v.len() as f64).ceil() as usize).clamp(1, v.len().max(1));
    v.get(rank - 1).copied()
}

/// One running client process.
struct Incarnation {
    child: Child,
    id: u64,
    short: bool,
    /// Requests sent and not answered yet: seq → kind and time sent.
    pending: BTreeMap<u64, (Kind, Instant)>,
    /// Signal sent by the chaos.
    killed: Option<&'static str>,
}

/// A client slot: the current process and the statistics.
#[derive(Default)]
struct Slot {
    current: Option<Incarnation>,
    stats: ClientStats,
}

/// Output of a client process, tagged with slot and incarnation.
enum Msg {
    Line(usize, u64, String),
    Eof(usize, u64),
}

/// Findings kept for the report (first [`KEEP_FINDINGS`] of each kind) and status counts.
#[derive(Default)]
struct Findings {
    mismatches: Vec<String>,
    lost: Vec<String>,
    crashes: Vec<String>,
    statuses: BTreeMap<String, u64>,
    kills_by_signal: BTreeMap<&'static str, u64>,
}

fn keep(list: &mut Vec<String>, text: String) {
    if list.len() < KEEP_FINDINGS {
        list.push(text);
    }
}

/// The client processes of one run and their accounting.
struct Fleet {
    exe: PathBuf,
    service: String,
    seed: u64,
    until_ms: u64,
    rng: SplitMix64,
    slots: Vec<Slot>,
    tx: Sender<Msg>,
    rx: Receiver<Msg>,
    findings: Findings,
    /// Pid of every client process started.
    pids: BTreeSet<u32>,
}

impl Fleet {
    /// Starts a new incarnation in `slot`.
    fn spawn(&mut self, slot: usize) -> Result<(), String> {
        let id = self.slots[slot].stats.incarnations;
        let short = self.rng.next_f64() < SHORT_SHARE;
        let deadline_ms = if short {
            between(&mut self.rng, SHORT_DEADLINE_MS.0, SHORT_DEADLINE_MS.1)
        } else {
            DEADLINE.as_millis() as u64
        };
        let seed = SplitMix64::derive(self.seed, &[slot as u64, id]).next_u64();
        let mut cmd = Command::new(&self.exe);
        cmd.arg(FLAG).args(["--service", &self.service, "--seed", &seed.to_string()]).args([
            "--deadline-ms",
            &deadline_ms.to_string(),
            "--until-ms",
            &self.until_ms.to_string(),
        ]);
        if short {
            cmd.arg("--short");
        }
        let mut child = cmd
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .spawn()
            .map_err(|e| format!("cannot start a client process: {e}"))?;
        self.pids.insert(child.id());
        let stdout = child.stdout.take().ok_or("client stdout missing")?;
        let tx = self.tx.clone();
        std::thread::spawn(move || {
            for line in BufReader::new(stdout).lines() {
                let Ok(line) = line else { break };
                if tx.send(Msg::Line(slot, id, line)).is_err() {
                    return;
                }
            }
            let _ = tx.send(Msg::Eof(slot, id));
        });
        let s = &mut self.slots[slot];
        s.stats.incarnations += 1;
        s.current = Some(Incarnation { child, id, short, pending: BTreeMap::new(), killed: None });
        Ok(())
    }

    /// The current incarnation of `slot` if it is `id`.
    fn current(&mut self, slot: usize, id: u64) -> Option<(&mut Incarnation, &mut ClientStats)> {
        let s = self.slots.get_mut(slot)?;
        let inc = s.current.as_mut().filter(|i| i.id == id)?;
        Some((inc, &mut s.stats))
    }

    /// Accounts one event line of a client.
    fn on_line(&mut self, slot: usize, id: u64, line: &str) {
        let Some((inc, st)) = self.current(slot, id) else { return };
        let who = format!("client {slot}#{id}");
        let mut f = line.splitn(7, ' ');
        let (verb, seq, kind) =
            (f.next(), f.next().and_then(|s| s.parse().ok()), f.next().and_then(Kind::parse));
        let (Some(seq), Some(kind)) = (seq, kind) else {
            st.crashes += 1;
            keep(&mut self.findings.crashes, format!("{who}: unreadable output `{line}`"));
            return;
        };
        if verb == Some("send") {
            st.calls += 1;
            inc.pending.insert(seq, (kind, Instant::now()));
            return;
        }
        inc.pending.remove(&seq);
        let (word, latency, particles) = (f.next(), f.next().and_then(|s| s.parse::<u64>().ok()), f.next());
        let detail = f.next().unwrap_or("").to_owned();
        let what = format!("{who} {} #{seq}", kind.name());
        match word {
            Some("ok") => {
                st.ok += 1;
                st.particles += particles.and_then(|p| p.parse::<u64>().ok()).unwrap_or(0);
                if kind != Kind::Connect {
                    st.latencies_us.extend(latency);
                }
            }
            Some("status") => {
                st.statuses += 1;
                *self.findings.statuses.entry(detail).or_default() += 1;
            }
            Some("timeout") if inc.short => st.short_timeouts += 1,
            Some("timeout") => {
                st.lost += 1;
                keep(&mut self.findings.lost, format!("{what}: no response within {DEADLINE:?}"));
            }
            Some("mismatch") => {
                st.mismatches += 1;
                keep(&mut self.findings.mismatches, format!("{what}: {detail}"));
            }
            Some("lost") => {
                st.lost += 1;
                keep(&mut self.findings.lost, format!("{what}: {detail}"));
            }
            _ => {
                st.crashes += 1;
                keep(&mut self.findings.crashes, format!("{who}: unreadable output `{line}`"));
            }
        }
    }

    /// Reaps the incarnation `id` of `slot` after its output ended; restarts the slot if `restart`.
    fn on_exit(&mut self, slot: usize, id: u64, restart: bool) -> Result<(), String> {
        let Some(mut inc) = self.slots[slot].current.take_if(|i| i.id == id) else {
            return Ok(());
        };
        let status = inc.child.wait().map_err(|e| format!("waiting for a client: {e}"))?;
        let st = &mut self.slots[slot].stats;
        let unanswered = inc.pending.len() as u64;
        let normal = status.success() || (inc.short && status.code() == Some(EXIT_TIMED_OUT.into()));
        if inc.killed.is_some() && status.signal().is_some() {
            st.kills += 1;
            st.abandoned += unanswered;
        } else if !normal || unanswered > 0 {
            st.crashes += 1;
            st.lost += unanswered;
            let text = format!("client {slot}#{id}: exited with {status}, {unanswered} requests unanswered");
            keep(&mut self.findings.crashes, text);
        }
        if restart { self.spawn(slot) } else { Ok(()) }
    }

    /// Kills (SIGKILL or SIGTERM) a client that waits for a response: at random, or (every other
    /// time) the one waiting longest for a batch, whose batch the server most likely evaluates
    /// right now. `false` if no client waits.
    fn kill_one(&mut self) -> bool {
        // (slot, time the oldest batch was sent) of every client waiting for a response.
        let waiting: Vec<(usize, Option<Instant>)> = (0..self.slots.len())
            .filter_map(|s| {
                let i = self.slots[s].current.as_ref().filter(|i| i.killed.is_none())?;
                let mut pending = i.pending.values().filter(|(k, _)| *k != Kind::Connect).peekable();
                pending.peek()?;
                Some((s, pending.filter(|(k, _)| k.is_batch()).map(|(_, t)| *t).min()))
            })
            .collect();
        let oldest = waiting.iter().filter_map(|&(s, t)| Some((t?, s))).min().map(|(_, s)| s);
        let slot = match oldest {
            Some(s) if self.rng.next_u64() & 1 == 0 => s,
            _ if waiting.is_empty() => return false,
            _ => waiting[between(&mut self.rng, 0, waiting.len() as u64 - 1) as usize].0,
        };
        let signal = if self.rng.next_u64() & 1 == 0 { "KILL" } else { "TERM" };
        if let Some(inc) = self.slots[slot].current.as_mut()
            && send_signal(inc.child.id(), signal)
        {
            inc.killed = Some(signal);
            *self.findings.kills_by_signal.entry(signal).or_default() += 1;
        }
        true
    }

    /// Runs the clients until `end` with chaos, then lets them finish; returns when all exited
    /// (stuck ones are killed after [`DEADLINE`] + [`DRAIN_GRACE`] and count as crashed).
    fn run(&mut self, end: Instant) -> Result<(), String> {
        for slot in 0..self.slots.len() {
            self.spawn(slot)?;
        }
        let interval = |rng: &mut SplitMix64| {
            Duration::from_millis(between(rng, KILL_INTERVAL_MS.0, KILL_INTERVAL_MS.1))
        };
        let mut next_kill = Instant::now() + interval(&mut self.rng);
        let hard_stop = end + DEADLINE + DRAIN_GRACE;
        while self.slots.iter().any(|s| s.current.is_some()) {
            let now = Instant::now();
            if now >= hard_stop {
                self.kill_stuck();
                break;
            }
            match self.rx.recv_timeout(Duration::from_millis(10)) {
                Ok(Msg::Line(slot, id, line)) => self.on_line(slot, id, &line),
                Ok(Msg::Eof(slot, id)) => self.on_exit(slot, id, Instant::now() < end)?,
                Err(RecvTimeoutError::Timeout | RecvTimeoutError::Disconnected) => {}
            }
            if now < end && now >= next_kill && self.kill_one() {
                next_kill = now + interval(&mut self.rng);
            }
        }
        Ok(())
    }

    fn kill_stuck(&mut self) {
        for (slot, s) in self.slots.iter_mut().enumerate() {
            if let Some(mut inc) = s.current.take() {
                let _ = inc.child.kill();
                let _ = inc.child.wait();
                s.stats.crashes += 1;
                s.stats.lost += inc.pending.len() as u64;
                let text = format!("client {slot}#{}: still running after the end, killed", inc.id);
                keep(&mut self.findings.crashes, text);
            }
        }
    }
}

/// [`Recorder`] of the warm-up: keeps every outcome that is not `ok`.
#[derive(Default)]
struct Tally {
    calls: usize,
    failed: Vec<String>,
}

impl Recorder for Tally {
    fn sent(&mut self, _: Kind) {
        self.calls += 1;
    }

    fn done(&mut self, kind: Kind, outcome: &Outcome, _: Duration, _: usize) {
        if *outcome != Outcome::Ok {
            self.failed.push(format!("{} {} {}", kind.name(), outcome.word(), outcome.detail()));
        }
    }
}

/// Warm-up with one client and no chaos (every request must succeed); `Err` if no connection.
fn warm_up(service: &str, seed: u64) -> Result<Tally, String> {
    let mut workload = Workload::new(seed)?;
    let mut tally = Tally::default();
    let mut client = workload
        .connect(service, DEADLINE, &mut tally)
        .map_err(|o| format!("cannot connect to the server: {}", o.detail()))?;
    if let Ok(models) = workload.load(&mut client, &mut tally) {
        for _ in 0..WARM_UP_REQUESTS {
            workload.step(&mut client, &models, &mut tally);
        }
    }
    Ok(tally)
}

/// A fresh client's `ping` at the end.
fn final_ping(service: &str) -> Result<(), String> {
    let mut client = Client::builder()
        .service(service)
        .deadline(DEADLINE)
        .connect_timeout(DEADLINE)
        .connect()
        .map_err(|e| e.to_string())?;
    let reply = client.ping().map_err(|e| e.to_string())?;
    if reply.protocol_version == PROTOCOL_VERSION {
        Ok(())
    } else {
        Err(format!("protocol version {}", reply.protocol_version))
    }
}

/// Runs the soak; returns the failed checks (empty = OK). `Err` if it could not run at all.
fn soak(s: &Settings) -> Result<Vec<String>, String> {
    let bin = server_binary()?;
    let exe = std::env::current_exe().map_err(|e| format!("cannot locate this executable: {e}"))?;
    let uid = ipc::current_uid().map_err(|e| e.to_string())?;
    let prefix = format!("prfit{uid}_");
    let service = format!("prfit-soak-{}", std::process::id());
    println!("soak: {} clients, {} s, seed {}, service {service}", s.clients, s.duration.as_secs(), s.seed);
    let shm_before = shm_entries(&prefix);
    let mut server = Server::start(&bin, &service, s.server_threads)?;
    let mut failures = Vec::new();

    let warm = warm_up(&service, SplitMix64::derive(s.seed, &[u64::MAX]).next_u64()).map_err(|e| {
        let status = server.exited().map_or_else(String::new, |st| format!(" (server exited: {st})"));
        format!("{e}{status}; server log {}", server.log.display())
    })?;
    if let Some(first) = warm.failed.first() {
        failures.push(format!(
            "warm-up: {} of {} requests failed, first: {first}",
            warm.failed.len(),
            warm.calls
        ));
    }
    let rss_start = Rss::of(server.pid()).ok_or("cannot read the server's VmRSS")?;

    let (tx, rx) = channel();
    let mut fleet = Fleet {
        exe,
        service: service.clone(),
        seed: s.seed,
        until_ms: unix_ms() + s.duration.as_millis() as u64,
        rng: SplitMix64::derive(s.seed, &[u64::MAX - 1]),
        slots: (0..s.clients).map(|_| Slot::default()).collect(),
        tx,
        rx,
        findings: Findings::default(),
        pids: BTreeSet::from([std::process::id(), server.pid()]),
    };
    let start = Instant::now();
    fleet.run(start + s.duration)?;
    let elapsed = start.elapsed().min(s.duration).max(Duration::from_millis(1));

    std::thread::sleep(SETTLE);
    let early_exit = server.exited();
    let ping = final_ping(&service);
    let rss_end = Rss::of(server.pid());
    let exit = match early_exit {
        Some(status) => Err(format!("the server exited during the soak with {status}")),
        None => server.terminate(),
    };
    let since = Instant::now();
    let (leaked, foreign) = loop {
        let (leaked, foreign): (Vec<String>, Vec<String>) = shm_entries(&prefix)
            .difference(&shm_before)
            .cloned()
            .partition(|n| creator_pids(n).any(|pid| fleet.pids.contains(&pid)));
        if leaked.is_empty() || since.elapsed() >= EXIT_TIMEOUT {
            break (leaked, foreign);
        }
        std::thread::sleep(Duration::from_millis(100));
    };

    print_clients(&fleet.slots, elapsed);
    let total = |f: fn(&ClientStats) -> u64| fleet.slots.iter().map(|s| f(&s.stats)).sum::<u64>();
    let f = &fleet.findings;
    let list =
        |m: &BTreeMap<String, u64>| m.iter().map(|(k, v)| format!("{k} {v}")).collect::<Vec<_>>().join(", ");
    let kills: BTreeMap<String, u64> =
        f.kills_by_signal.iter().map(|(k, v)| (format!("SIG{k}"), *v)).collect();
    println!(
        "kills sent: {}; requests abandoned by killed clients: {}",
        list(&kills),
        total(|s| s.abandoned)
    );
    println!(
        "documented error statuses: {}",
        if f.statuses.is_empty() { "none".into() } else { list(&f.statuses) }
    );
    println!("warm-up: {} requests, {} failed", warm.calls, warm.failed.len());
    let limit = (rss_start.total as f64 * RSS_FACTOR) as u64 + RSS_SLACK_KIB;
    let rss_text = rss_end.map_or("unreadable".into(), |e| e.to_string());
    println!("server RSS after warm-up: {rss_start}");
    println!("server RSS at the end:    {rss_text}; limit {:.1} MiB", mib(limit));
    println!(
        "/dev/shm {prefix}*: {} entries before the start; after shutdown {} leaked by the soak's \
         processes, {} new ones of other processes",
        shm_before.len(),
        leaked.len(),
        foreign.len()
    );
    println!("final ping: {}", ping.as_ref().map_or_else(|e| format!("failed: {e}"), |()| "ok".into()));
    println!("server exit on SIGTERM: {}", exit.as_ref().map_or_else(Clone::clone, ToString::to_string));
    for (title, items) in [("mismatch", &f.mismatches), ("lost", &f.lost), ("client failure", &f.crashes)] {
        for item in items {
            println!("{title}: {item}");
        }
    }

    let (mismatches, lost, crashes) = (total(|s| s.mismatches), total(|s| s.lost), total(|s| s.crashes));
    if mismatches > 0 {
        failures.push(format!("{mismatches} mismatched responses"));
    }
    if lost > 0 {
        failures.push(format!("{lost} lost responses"));
    }
    if crashes > 0 {
        failures.push(format!("{crashes} client processes failed"));
    }
    if total(|s| s.ok) == 0 {
        failures.push("no successful request".into());
    }
    match rss_end {
        Some(end) if end.total <= limit => {}
        Some(end) => failures.push(format!(
            "server RSS grew from {:.1} to {:.1} MiB (limit {:.1} MiB)",
            mib(rss_start.total),
            mib(end.total),
            mib(limit)
        )),
        None => failures.push("server RSS unreadable at the end".into()),
    }
    if !leaked.is_empty() {
        failures.push(format!("{} /dev/shm entries leaked: {}", leaked.len(), leaked.join(" ")));
    }
    if let Err(e) = ping {
        failures.push(format!("final ping failed: {e}"));
    }
    match exit {
        Ok(status) if status.success() => {}
        Ok(status) => failures.push(format!("server exited with {status} on SIGTERM")),
        Err(e) => failures.push(format!("server: {e}")),
    }
    if failures.is_empty() {
        let _ = std::fs::remove_file(&server.log);
    } else {
        println!("server log: {}", server.log.display());
    }
    Ok(failures)
}

/// The per-client table and the min/max of latency and throughput over the clients.
fn print_clients(slots: &[Slot], elapsed: Duration) {
    let secs = elapsed.as_secs_f64();
    println!(
        "{:>6} {:>5} {:>5} {:>7} {:>7} {:>6} {:>8} {:>5} {:>8} {:>8} {:>8} {:>8} {:>11}",
        "client",
        "runs",
        "kills",
        "calls",
        "ok",
        "status",
        "short_to",
        "lost",
        "mismatch",
        "p50_ms",
        "p99_ms",
        "calls/s",
        "particles/s"
    );
    let ms = |v: Option<u64>| v.map_or("-".to_owned(), |us| format!("{:.2}", us as f64 / 1000.0));
    // Per client: p50 and p99 (ms), calls/s, particles/s.
    let mut columns: [Vec<f64>; 4] = Default::default();
    for (i, slot) in slots.iter().enumerate() {
        let s = &slot.stats;
        let mut lat = s.latencies_us.clone();
        lat.sort_unstable();
        let (p50, p99) = (percentile(&lat, 0.50), percentile(&lat, 0.99));
        let (rate, prate) = (s.ok as f64 / secs, s.particles as f64 / secs);
        println!(
            "{i:>6} {:>5} {:>5} {:>7} {:>7} {:>6} {:>8} {:>5} {:>8} {:>8} {:>8} {rate:>8.1} {prate:>11.0}",
            s.incarnations,
            s.kills,
            s.calls,
            s.ok,
            s.statuses,
            s.short_timeouts,
            s.lost,
            s.mismatches,
            ms(p50),
            ms(p99)
        );
        for (column, v) in columns.iter_mut().zip([
            p50.map(|us| us as f64 / 1000.0),
            p99.map(|us| us as f64 / 1000.0),
            Some(rate),
            Some(prate),
        ]) {
            column.extend(v);
        }
    }
    let [(a, b), (c, d), (e, f), (g, h)] = columns.map(|v| {
        (v.iter().copied().fold(f64::INFINITY, f64::min), v.iter().copied().fold(f64::NEG_INFINITY, f64::max))
    });
    println!("latency over clients: p50 {a:.2}..{b:.2} ms, p99 {c:.2}..{d:.2} ms (min..max)");
    println!("throughput over clients: {e:.1}..{f:.1} calls/s, {g:.0}..{h:.0} particles/s (min..max)");
}
