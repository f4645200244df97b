#!/usr/bin/env python3
"""Yield of `prfit synth` against pymoo's NSGA-II on the same evaluation budget and seeds
(docs/model.md §5.8).

usage: benches/yield_vs_nsga2.py [--bin-dir target/release] [--structures LIST]
                                 [--particles 80] [--iterations 80] [--seeds 1,2,3]
                                 [--settings uniform/penalty/reference,uniform/penalty/feasible]
                                 [--no-nsga2] [--nsga2-constraints all|hard] [--out DIR]
                                 [--json FILE]

Settings of the built-in synthesis are `INIT/DOMINANCE[/GUIDANCE]` (`--init`, `--dominance`,
`--guidance` of `prfit synth`; without GUIDANCE `prfit synth`'s default); each runs `prfit synth --in-process --quiet` once per seed and reads its
`summary.json` and `structures/<NAME>/pareto.csv`. NSGA-II runs through the project's Python
client and adapter (`prfit.adapters.PymooProblem`, normalized objectives f1..f6 with the penalty
for invalid particles, raw constraints G with `unreached = 1e6`) against a `prfit-server` that the
script starts on a private service and stops at the end: population = `--particles`,
generations = `--iterations + 1` (the budget `particles × (iterations + 1)` of a synth run), pymoo
seed = the seed. Run it with the venv of `client/python/run_tests.sh`
(`target/python-venv/bin/python benches/yield_vs_nsga2.py ...`), which has the wheel and pymoo.

Printed: a markdown table, one row per setting and seed: evaluations, leg chains with a valid
design (of 5), structures with a valid design, valid particles in all, then the valid count per
structure and the hypervolume of each chain's f3–f4 front (normalized objectives, minimized,
reference point (1000, 1000), as a fraction of 1e6; `-` without valid designs).
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
import uuid
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
DEFAULT_STRUCTURES = (
    "6-RUS:G6P4,6-RUS:G8P4,6-RRRS:G6P4,6-RRRS:G8P4,6-RURU:G3P3,6-RURU:G5P5,"
    "6-RUUR:G8P2,6-RUUR:G6P2,6-RRUU:G3P3,6-RRUU:G8P4"
)
CHAINS = ("6-RUS", "6-RRRS", "6-RURU", "6-RUUR", "6-RRUU")
#: Reference point of the f3–f4 hypervolume (normalized objectives are at most 1e3).
HV_REFERENCE = (1000.0, 1000.0)


def chain_of(structure: str) -> str:
    """`6-RUS:G6P4` → `6-RUS` (catalog names are not expected here)."""
    return structure.split(":")[0]


def hypervolume_2d(points: list[tuple[float, float]], reference=HV_REFERENCE) -> float:
    """Area dominated by `points` (minimization) inside the box up to `reference`, as a fraction
    of the box: a sweep in ascending first objective adds the strip each new best second
    objective opens."""
    area, best_b = 0.0, reference[1]
    for a, b in sorted(p for p in points if p[0] < reference[0] and p[1] < reference[1]):
        if b < best_b:
            area += (reference[0] - a) * (best_b - b)
            best_b = b
    return area / (reference[0] * reference[1])


def synth_run(bin_dir: Path, args, setting: str, seed: int, out: Path) -> dict:
    """One `prfit synth` run; per structure the valid count and the f3–f4 points of its Pareto set."""
    init, dominance, *guidance = setting.split("/")
    cmd = [
        str(bin_dir / "prfit"), "synth", "--in-process", "--quiet", "--out", str(out),
        "--structures", args.structures, "--particles", str(args.particles),
        "--iterations", str(args.iterations), "--seed", str(seed),
        "--init", init, "--dominance", dominance,
        *(["--guidance", guidance[0]] if guidance else []),
    ]
    t0 = time.monotonic()
    subprocess.run(cmd, check=True, stdin=subprocess.DEVNULL)
    wall = time.monotonic() - t0
    summary = json.loads((out / "summary.json").read_text())
    structures = {}
    for s in summary["structures"]:
        points = []
        pareto = out / "structures" / s["name"] / "pareto.csv"
        if pareto.is_file():
            with open(pareto, newline="") as f:
                for row in csv.DictReader(f):
                    points.append((float(row["f3_norm"]), float(row["f4_norm"])))
        structures[s["name"]] = {"evaluations": s["evaluations"], "valid": s["valid"], "f3f4": points}
    return {"wall_s": wall, "structures": structures}


class Server:
    """A private `prfit-server` for the NSGA-II runs (SIGTERM at the end)."""

    def __init__(self, bin_dir: Path, log: Path):
        self.service = f"prfit-yield-{os.getpid()}-{uuid.uuid4().hex[:8]}"
        self.log = open(log, "wb")
        self.proc = subprocess.Popen(
            [str(bin_dir / "prfit-server"), "--service", self.service],
            stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=self.log,
        )

    def stop(self) -> None:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(timeout=20)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        self.log.close()


def nsga2_run(client, args, structure: str, seed: int) -> dict:
    """NSGA-II on one structure; every evaluated particle's validity and f3–f4 values."""
    import numpy as np
    from prfit import adapters
    from pymoo.algorithms.moo.nsga2 import NSGA2
    from pymoo.optimize import minimize

    base = adapters.PymooProblem

    class Recording(base):
        """The adapter's problem, keeping every evaluation's validity and objectives."""

        def __init__(self, *a, **kw):
            super().__init__(*a, **kw)
            self.valid: list[bool] = []
            self.f3f4: list[tuple[float, float]] = []
            names = list(self.prfit_model.objective_names)
            self.k3, self.k4 = names.index("f3"), names.index("f4")

        def _evaluate(self, x, out, *a, **kw):
            super()._evaluate(x, out, *a, **kw)
            r = self.last_result
            valid = np.asarray(r.valid, dtype=bool)
            self.valid.extend(valid.tolist())
            objectives = np.asarray(r.objectives)
            for row in objectives[valid]:
                self.f3f4.append((float(row[self.k3]), float(row[self.k4])))

    problem = Recording(client, structure, constraints=args.nsga2_constraints)
    t0 = time.monotonic()
    minimize(problem, NSGA2(pop_size=args.particles), ("n_gen", args.iterations + 1), seed=seed, verbose=False)
    wall = time.monotonic() - t0
    return {"evaluations": len(problem.valid), "valid": int(sum(problem.valid)), "f3f4": problem.f3f4, "wall_s": wall}


def row(setting: str, seed: int, structures: dict, names: list[str]) -> dict:
    per_chain: dict[str, list] = {c: [] for c in CHAINS}
    for name in names:
        per_chain.setdefault(chain_of(name), []).extend(structures[name]["f3f4"])
    valid = {name: structures[name]["valid"] for name in names}
    chains_valid = sorted({chain_of(n) for n in names if valid[n] > 0})
    return {
        "setting": setting,
        "seed": seed,
        "evaluations": sum(structures[n]["evaluations"] for n in names),
        "chains_valid": len(chains_valid),
        "structures_valid": sum(1 for n in names if valid[n] > 0),
        "valid": sum(valid.values()),
        "valid_per_structure": valid,
        "hv_f3f4": {c: (hypervolume_2d(p) if p else None) for c, p in per_chain.items()},
    }


def print_table(rows: list[dict], names: list[str]) -> None:
    chains = [c for c in CHAINS if any(chain_of(n) == c for n in names)]
    head = ["setting", "seed", "evals", "chains", "structs", "valid"] + names + [f"HV {c}" for c in chains]
    print("| " + " | ".join(head) + " |")
    print("|" + "---|" * len(head))
    for r in rows:
        hv = [("-" if r["hv_f3f4"].get(c) is None else f"{r['hv_f3f4'][c]:.4f}") for c in chains]
        cells = [r["setting"], str(r["seed"]), str(r["evaluations"]), f"{r['chains_valid']}/{len(chains)}",
                 f"{r['structures_valid']}/{len(names)}", str(r["valid"])]
        cells += [str(r["valid_per_structure"][n]) for n in names] + hv
        print("| " + " | ".join(cells) + " |")


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--bin-dir", type=Path, default=REPO / "target" / "release")
    p.add_argument("--structures", default=DEFAULT_STRUCTURES)
    p.add_argument("--particles", type=int, default=80)
    p.add_argument("--iterations", type=int, default=80)
    p.add_argument("--seeds", default="1,2,3")
    p.add_argument("--settings", default="uniform/penalty/reference,uniform/penalty/feasible")
    p.add_argument("--no-nsga2", action="store_true", help="only the built-in synthesis")
    p.add_argument("--nsga2-constraints", default="all", help="constraints of the adapter: all or hard")
    p.add_argument("--out", type=Path, help="keep the synth results here (default: a temporary folder)")
    p.add_argument("--json", type=Path, help="also write the rows as JSON")
    args = p.parse_args()
    names = [s.strip() for s in args.structures.split(",") if s.strip()]
    seeds = [int(s) for s in args.seeds.split(",") if s.strip()]
    settings = [s.strip() for s in args.settings.split(",") if s.strip()]
    for s in settings:
        if len(s.split("/")) not in (2, 3):
            p.error(f"setting {s!r} is not INIT/DOMINANCE[/GUIDANCE]")
    if not (args.bin_dir / "prfit").is_file():
        p.error(f"{args.bin_dir / 'prfit'} not found: cargo build --release -p prfit-cli -p prfit-server")

    rows: list[dict] = []
    with tempfile.TemporaryDirectory(prefix="yield-") as tmp:
        out_root = args.out or Path(tmp)
        for setting in settings:
            for seed in seeds:
                out = out_root / f"{setting.replace('/', '-')}-seed{seed}"
                run = synth_run(args.bin_dir, args, setting, seed, out)
                rows.append(row(f"synth {setting}", seed, run["structures"], names))
                print(f"synth {setting} seed {seed}: {rows[-1]['valid']} valid ({run['wall_s']:.0f} s)", file=sys.stderr)
        if not args.no_nsga2:
            import prfit

            server = Server(args.bin_dir, Path(tmp) / "server.log")
            try:
                with prfit.Client(server.service, 600.0, connect_timeout=60.0) as client:
                    for seed in seeds:
                        structures = {n: nsga2_run(client, args, n, seed) for n in names}
                        rows.append(row("NSGA-II", seed, structures, names))
                        print(f"NSGA-II seed {seed}: {rows[-1]['valid']} valid", file=sys.stderr)
            finally:
                server.stop()
    print_table(rows, names)
    if args.json:
        args.json.write_text(json.dumps(rows, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
