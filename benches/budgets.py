#!/usr/bin/env python3
"""The throughput budget table of docs/model.md §10.3 for two prfit builds, side by side.

usage: benches/budgets.py OLD_BIN_DIR NEW_BIN_DIR [--rounds 3] [--structures A,B] [--n 300]
                          [--ipc-repeat 2000] [--batch-seconds 4] [--skip-ipc]

Each BIN_DIR holds `prfit` and `prfit-server` of one build. Everything goes through the command
line of both builds (no bench of either build is needed), and every measurement alternates
between the builds round by round (old first in odd rounds, new first in even ones), so that the
load of a shared machine hits both alike. Printed: a markdown table old | new | old/new | budget,
then the per-stage and per-chain details it is made of.

Rows and how they are measured (all per-particle times are `eval_us` of `prfit eval --json
--threads 1`, the evaluation time of one particle inside the process; per particle the minimum
over the rounds, then the median over the particles):

* `ref_ik_failed` abort, median; any other reference-point abort (`ref_*`), median over all of
  them and the range of the per-stage medians: `--n` seeded uniform particles per structure in
  the `prfit layout` bounds, plus `--n` perturbations of the committed valid particles of the
  structure's leg chain (`server/core/src/fixtures/valid.rs`; every parameter moved uniformly by
  up to 5 % of its range), which end at the late reference-point stages. Classified by the stage
  the old build gives in the first round (a stage that differs between the builds is reported);
  the later rounds measure only the particles that end at a reference-point stage.
  The pre-checks before any IK (`ref_leg_too_short`, `ref_coupling_unreachable`) count in the
  detail table only.
* reference-point part of a valid particle: the first committed valid particle of the first
  committed structure of each leg chain (the `valid/<structure>` benches of `benches/fitness.rs`)
  on the HRC task with `configuration_jump` 1e-10 deg (a task file equal to the built-in task
  otherwise, docs/model.md §4.5): every mode stops at the first trajectory step, so the time is
  the reference-point group (what `benches/fitness.rs` calls `valid_reference_points`).
* valid particle, per sample per mode: (full − reference-point part) / (N_t × modes that entered
  the trajectory group). N_t is the length of `detail` of `prfit eval --detail`; the number of
  modes on the trajectory is not printed by the command line, so it comes from
  [`MODES_ON_TRAJECTORY`], the count the setup of `cargo bench -p prfit-benches --bench fitness`
  prints (a result of the evaluation, the same in every build whose results are unchanged).
* batch throughput 1 → 2 threads: `prfit bench --in-process` throughput of batches of 128
  uniform particles of `6-RUS:G6P4` for `--batch-seconds` each with `--threads 1` and `2`; the
  ratio 2 threads / 1 thread.
* IPC null 64×17 p50: `prfit bench --server --structure null:17 --batch 64` against a
  `prfit-server --null-model` of the same build (builds without that flag serve `null:<d>`
  always), `--ipc-repeat` round trips; median of the rounds' p50.
"""
import argparse
import json
import math
import os
import random
import re
import statistics
import subprocess
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
VALID_RS = os.path.join(HERE, "..", "server", "core", "src", "fixtures", "valid.rs")
#: Reference-point stages decided before any IK (docs/model.md §5.1): not counted as aborts after the IK.
PRE_CHECKS = {"ref_leg_too_short", "ref_coupling_unreachable"}
PERTURBATION = 0.05
#: Modes of the first committed valid particle of each structure that enter the trajectory group
#: (printed by the setup of `cargo bench -p prfit-benches --bench fitness`).
MODES_ON_TRAJECTORY = {"6-RUS:G8P4": 1, "6-RRRS:G6P4": 1, "6-RURU:G3P3": 1, "6-RRUU:G3P3": 3, "6-RUUR:G7P2": 1}

HRC_RS = os.path.join(HERE, "..", "server", "core", "src", "task", "hrc.rs")


def hrc_task_file(configuration_jump):
    """The task file equal to the built-in task (`HRC_TASK_TOML` in server/core/src/task/hrc.rs,
    docs/model.md §4.5) with the limit `configuration_jump` (deg) set."""
    with open(HRC_RS) as f:
        text = re.search(r'HRC_TASK_TOML: &str = r#"(.*?)"#;', f.read(), re.S).group(1)
    if "configuration_jump" in text:
        raise SystemExit(f"{HRC_RS}: HRC_TASK_TOML sets configuration_jump already")
    text, n = re.subn(r"(?m)^\[limits\]$", f"[limits]\nconfiguration_jump = {configuration_jump}", text)
    if n != 1:
        raise SystemExit(f"{HRC_RS}: HRC_TASK_TOML has no single [limits] table")
    return text


def run(args, **kw):
    return subprocess.run(args, check=True, capture_output=True, text=True, **kw).stdout


def valid_particles():
    """structure -> list of committed valid particles, parsed from valid.rs."""
    text = open(VALID_RS).read()
    text = text[text.index("pub const VALID"):]
    out = {}
    for chunk in text.split('structure: "')[1:]:
        name = chunk[: chunk.index('"')]
        out[name] = [[float(v) for v in re.findall(r"-?\d[\d.e+-]*", body)]
                     for body in re.findall(r"&\[([^\[\]]+)\]", chunk)]
    return out


def layout(binary, structure):
    lay = json.loads(run([binary, "layout", "--structure", structure, "--json"]))
    return [(p["lower"], p["upper"]) for p in lay["parameters"]]


def write_csv(rows):
    f = tempfile.NamedTemporaryFile("w", suffix=".csv", delete=False)
    for r in rows:
        f.write(",".join(repr(v) for v in r) + "\n")
    f.close()
    return f.name


def eval_records(binary, structure, path, task="hrc", extra=()):
    return json.loads(run([binary, "eval", "--structure", structure, "--params-file", path,
                           "--task", task, "--json", "--threads", "1", *extra]))


def rounds_order(rounds, builds):
    """Build order per round: alternating, so both see the same load."""
    return [builds if r % 2 == 0 else builds[::-1] for r in range(rounds)]


def fmt_us(us):
    if us is None or (isinstance(us, float) and math.isnan(us)):
        return "–"
    return f"{us / 1000:.2f} ms" if us >= 1000 else f"{us:.1f} µs"


def median(xs):
    return statistics.median(xs) if xs else float("nan")


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("old")
    ap.add_argument("new")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--structures", default="6-RUS:G6P4,6-RRRS:G6P4",
                    help="structures of the abort rows (default: %(default)s)")
    ap.add_argument("--n", type=int, default=200, help="uniform and near-valid particles each per structure")
    ap.add_argument("--seed", type=int, default=11)
    ap.add_argument("--ipc-repeat", type=int, default=2000)
    ap.add_argument("--batch-seconds", type=float, default=4.0)
    ap.add_argument("--skip-ipc", action="store_true")
    ap.add_argument("--modes", default="", help="modes on the trajectory per structure, e.g. "
                    "6-RUS:G6P4=12,6-RRRS:G6P4=8 (overrides MODES_ON_TRAJECTORY)")
    a = ap.parse_args()
    for item in filter(None, a.modes.split(",")):
        name, count = item.rsplit("=", 1)
        MODES_ON_TRAJECTORY[name] = int(count)
    builds = {"old": a.old, "new": a.new}
    prfit = {k: os.path.join(d, "prfit") for k, d in builds.items()}
    server = {k: os.path.join(d, "prfit-server") for k, d in builds.items()}
    order = rounds_order(a.rounds, ["old", "new"])
    valid = valid_particles()
    # The first committed structure of each leg chain, as `valid/<structure>` of benches/fitness.rs.
    chains = list({name.split(":")[0]: name for name in reversed(list(valid))}.values())[::-1]
    notes = []

    # --- reference-point aborts -------------------------------------------------------------
    times = {k: {} for k in builds}  # build -> (structure, i) -> [eval_us]
    stage_of = {}
    files = {}
    for s in a.structures.split(","):
        bounds = layout(prfit["new"], s)
        rng = random.Random(f"{a.seed}:{s}")
        rows = [[rng.uniform(lo, hi) for lo, hi in bounds] for _ in range(a.n)]
        chain = s.split(":")[0]
        base = valid.get(s) or [p for name, ps in valid.items() if name.split(":")[0] == chain
                                for p in ps if len(p) == len(bounds)]
        if base:
            for _ in range(a.n):
                p = rng.choice(base)
                rows.append([min(hi, max(lo, x + rng.uniform(-1, 1) * PERTURBATION * (hi - lo)))
                             for x, (lo, hi) in zip(p, bounds)])
        files[s] = rows
    # Round 1 evaluates every particle with both builds (the old one first: its stages classify);
    # the later rounds only the particles that end at a reference-point stage.
    for r, builds_in_round in enumerate(order):
        for k in builds_in_round:
            for s, rows in files.items():
                keep = [i for i in range(len(rows)) if r == 0 or stage_of[(s, i)].startswith("ref_")]
                path = write_csv([rows[i] for i in keep])
                for i, rec in zip(keep, eval_records(prfit[k], s, path)):
                    times[k].setdefault((s, i), []).append(rec["eval_us"])
                    if k == "old" and r == 0:
                        stage_of[(s, i)] = rec["stage"]
                    if k == "new" and r == 0 and stage_of[(s, i)] != rec["stage"]:
                        notes.append(f"{s} particle {i}: stage {stage_of[(s, i)]} (old) vs {rec['stage']} (new)")
                os.unlink(path)
    best = {k: {key: min(v) for key, v in t.items()} for k, t in times.items()}
    by_stage = {}
    for key, stage in stage_of.items():
        by_stage.setdefault(stage, []).append(key)
    stage_median = {k: {st: median([best[k][key] for key in keys]) for st, keys in by_stage.items()}
                    for k in builds}
    other_ref = [st for st in by_stage if st.startswith("ref_") and st != "ref_ik_failed" and st not in PRE_CHECKS]
    counted = [st for st in other_ref if len(by_stage[st]) >= 3]

    def other_median(k):
        return median([best[k][key] for st in other_ref for key in by_stage[st]])

    def other_range(k):
        ms = [stage_median[k][st] for st in counted]
        return f"{fmt_us(min(ms))} – {fmt_us(max(ms))}" if ms else "–"

    # --- valid particles: full and reference-point part ---------------------------------------
    task_file = tempfile.NamedTemporaryFile("w", suffix=".toml", delete=False)
    task_file.write(hrc_task_file("1e-10"))
    task_file.close()
    copies = 3
    valid_rows = {}
    for s in chains:
        p = valid[s][0]
        valid_rows[s] = write_csv([p] * copies)
    full = {k: {s: [] for s in chains} for k in builds}
    refpart = {k: {s: [] for s in chains} for k in builds}
    samples = {}
    for builds_in_round in order:
        for k in builds_in_round:
            for s, path in valid_rows.items():
                recs = eval_records(prfit[k], s, path)
                if any(r["stage"] != "valid" for r in recs):
                    notes.append(f"{s}: committed valid particle is {recs[0]['stage']} with the {k} build")
                full[k][s] += [r["eval_us"] for r in recs]
                recs = eval_records(prfit[k], s, path, task=task_file.name)
                if any(r["stage"] != "traj_configuration_jump" for r in recs):
                    notes.append(f"{s}: reference-point run ends at {recs[0]['stage']} with the {k} build")
                refpart[k][s] += [r["eval_us"] for r in recs]
    for s, path in valid_rows.items():
        one = write_csv([valid[s][0]])
        samples[s] = len(eval_records(prfit["new"], s, one, extra=["--detail"])[0]["detail"])
        os.unlink(one)
        os.unlink(path)
    os.unlink(task_file.name)
    full_us = {k: {s: min(v) for s, v in full[k].items()} for k in builds}
    ref_us = {k: {s: min(v) for s, v in refpart[k].items()} for k in builds}

    def per_sample_mode(k, s):
        modes = MODES_ON_TRAJECTORY.get(s)
        if not modes:
            return float("nan")
        return (full_us[k][s] - ref_us[k][s]) / (samples[s] * modes)

    # --- batch throughput 1 -> 2 threads --------------------------------------------------
    thr = {k: {1: [], 2: []} for k in builds}
    for builds_in_round in order:
        for k in builds_in_round:
            for t in (1, 2):
                out = json.loads(run([prfit[k], "bench", "--in-process", "--structure", "6-RUS:G6P4",
                                      "--batch", "128", "--warmup", "1", "--duration", str(a.batch_seconds),
                                      "--threads", str(t), "--json"]))
                thr[k][t].append(out["results"][0]["throughput_per_s"])
    scaling = {k: median(thr[k][2]) / median(thr[k][1]) for k in builds}

    # --- IPC --------------------------------------------------------------------------------
    p50 = {k: [] for k in builds}
    if not a.skip_ipc:
        for builds_in_round in order:
            for k in builds_in_round:
                service = f"prfit-budgets-{k}-{os.getpid()}"
                null_flag = ["--null-model"] if "--null-model" in run([server[k], "--help"]) else []
                srv = subprocess.Popen([server[k], *null_flag, "--service", service],
                                       stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
                try:
                    for attempt in range(50):
                        try:
                            out = json.loads(run([prfit[k], "bench", "--server", "--service", service,
                                                  "--structure", "null:17", "--batch", "64", "--repeat",
                                                  str(a.ipc_repeat), "--json"]))
                            break
                        except subprocess.CalledProcessError:
                            if attempt == 49:
                                raise
                            time.sleep(0.2)
                    p50[k].append(out["results"][0]["p50_us"])
                finally:
                    srv.terminate()
                    srv.wait()

    # --- table --------------------------------------------------------------------------------
    def ratio(o, n):
        return f"{o / n:.1f}×" if n and not math.isnan(o) and not math.isnan(n) and n > 0 else "–"

    def spread(k, values):
        vs = [v for v in values(k) if not math.isnan(v)]
        return f"{fmt_us(min(vs))} – {fmt_us(max(vs))}" if vs else "–"

    ik = {k: stage_median[k].get("ref_ik_failed", float("nan")) for k in builds}
    oth = {k: other_median(k) for k in builds}
    psm = lambda k: [per_sample_mode(k, s) for s in chains]
    print(f"# prfit budgets: old = {a.old}, new = {a.new}; {a.rounds} rounds, "
          f"{time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}, load {os.getloadavg()[0]:.1f} "
          f"on {os.cpu_count()} cores\n")
    print("| | old | new | old/new | budget |")
    print("|---|---|---|---|---|")
    print(f"| `ref_ik_failed` abort, median ({len(by_stage.get('ref_ik_failed', []))} particles) | "
          f"{fmt_us(ik['old'])} | {fmt_us(ik['new'])} | {ratio(ik['old'], ik['new'])} | ≤ 50 µs |")
    n_other = sum(len(by_stage[st]) for st in other_ref)
    print(f"| any other reference-point abort after the IK, median ({n_other} particles; per-stage medians) | "
          f"{fmt_us(oth['old'])} ({other_range('old')}) | {fmt_us(oth['new'])} ({other_range('new')}) | "
          f"{ratio(oth['old'], oth['new'])} | ≤ 500 µs |")
    ref_old, ref_new = ([ref_us[k][s] for s in chains] for k in ("old", "new"))
    print(f"| reference-point part of a valid particle (5 chains) | {fmt_us(min(ref_old))} – {fmt_us(max(ref_old))} | "
          f"{fmt_us(min(ref_new))} – {fmt_us(max(ref_new))} | "
          f"{ratio(statistics.median(ref_old), statistics.median(ref_new))} | ≤ 1 ms |")
    print(f"| valid particle, per sample per mode (5 chains) | {spread('old', psm)} | {spread('new', psm)} | "
          f"{ratio(median([x for x in psm('old') if not math.isnan(x)]), median([x for x in psm('new') if not math.isnan(x)]))} | ≤ 20 µs |")
    print(f"| batch throughput 1 → 2 threads (`prfit bench --in-process`, 6-RUS:G6P4 ×128) | "
          f"{scaling['old']:.2f}× | {scaling['new']:.2f}× | | ≥ 1.8× |")
    if p50["old"]:
        po, pn = median(p50["old"]), median(p50["new"])
        print(f"| IPC null 64×17 p50, Rust | {po:.1f} µs | {pn:.1f} µs | {ratio(po, pn)} | ≤ 15 µs |")

    if any(s not in MODES_ON_TRAJECTORY for s in chains):
        print("\nper sample per mode needs the modes on the trajectory (--modes); per sample over "
              "all modes, (full − reference part) / N_t: " + ", ".join(
                  f"{s} old {fmt_us((full_us['old'][s] - ref_us['old'][s]) / samples[s])} new "
                  f"{fmt_us((full_us['new'][s] - ref_us['new'][s]) / samples[s])}" for s in chains))
    print("\n## Reference-point stages (median eval_us, --threads 1)\n")
    print("| stage | particles | old | new | old/new |")
    print("|---|---|---|---|---|")
    for st in sorted(by_stage, key=lambda st: -len(by_stage[st])):
        o, n = stage_median["old"][st], stage_median["new"][st]
        print(f"| `{st}` | {len(by_stage[st])} | {fmt_us(o)} | {fmt_us(n)} | {ratio(o, n)} |")
    print("\n## Valid particles (first committed particle per chain)\n")
    print("| structure | samples | modes on trajectory | full old | full new | reference part old | "
          "reference part new | per sample per mode old | new |")
    print("|---|---|---|---|---|---|---|---|---|")
    for s in chains:
        print(f"| {s} | {samples[s]} | {MODES_ON_TRAJECTORY.get(s, '?')} | {fmt_us(full_us['old'][s])} | "
              f"{fmt_us(full_us['new'][s])} | {fmt_us(ref_us['old'][s])} | {fmt_us(ref_us['new'][s])} | "
              f"{fmt_us(per_sample_mode('old', s))} | {fmt_us(per_sample_mode('new', s))} |")
    print(f"\nbatch throughput (particles/s, median of rounds): old 1 thread {median(thr['old'][1]):.0f}, "
          f"2 threads {median(thr['old'][2]):.0f}; new 1 thread {median(thr['new'][1]):.0f}, "
          f"2 threads {median(thr['new'][2]):.0f}")
    if p50["old"]:
        print(f"IPC p50 per round (µs): old {p50['old']}, new {p50['new']}")
    for n in notes[:40]:
        print("note:", n)
    if len(notes) > 40:
        print(f"note: … {len(notes) - 40} more")


if __name__ == "__main__":
    sys.exit(main())
