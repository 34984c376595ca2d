"""Record what the library computes, to prove a refactor changes nothing, bit for bit.

    python benchmarks/record_outputs.py --out /tmp/before.json            # before the change
    python benchmarks/record_outputs.py --out /tmp/after.json --compare /tmp/before.json

It trains, with the default method and one seed each, every built-in task and
every task of the suite's sets (``benchmarks/suite/*/``; ``--skip`` leaves
out slow ones), the reagent tasks with seeds 0-2, and the paper's rows
(``--method paper`` on the 2-D cases, seeds 0-2). For each run it records the SHA-256
of the learned theta, the cost, the robustness, the updates, the rollouts and
the route, as hex of the float64 where a float is recorded, so that equal
means equal to the last bit. ``--compare`` prints the runs that differ and
exits 1 if any does. Only the package's public face (``pibb_tl``) is used, so
the same script runs on both sides of a reorganisation.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
import time
from pathlib import Path

import numpy as np

import pibb_tl

SUITE = Path(__file__).resolve().parent / "suite"


def _hex(x: float) -> str:
    return float(x).hex()


def _record(task: str, method: str, seed: int) -> dict:
    start = time.perf_counter()
    result = pibb_tl.train(task, method=method, seed=seed, progress=False)
    theta = np.ascontiguousarray(result.theta, dtype=np.float64)
    return {
        "theta_sha256": hashlib.sha256(theta.tobytes()).hexdigest(),
        "cost": _hex(result.cost),
        "robustness": _hex(result.robustness),
        "satisfied": bool(result.satisfied),
        "updates": int(result.updates),
        "rollouts": int(result.rollouts),
        "route": list(result.route),
        "wall_s": round(time.perf_counter() - start, 2),
    }


def runs(skip: set[str]) -> list[tuple[str, str, int]]:
    """(task, method, seed) of every recorded run."""
    out: list[tuple[str, str, int]] = []
    for name in sorted(pibb_tl.builtin_tasks()):
        seeds = range(3) if name.startswith("ur5e-reagent") else range(1)
        out += [(name, "reliable", s) for s in seeds]
    for path in sorted(SUITE.glob("*/*.toml")):
        if path.stem not in skip:
            out.append((str(path), "reliable", 0))
    for name in ("case1", "case2-prefer-a", "case2-prefer-b"):
        out += [(name, "paper", s) for s in range(3)]
    return [r for r in out if Path(r[0]).stem not in skip]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", required=True, help="JSON file to write")
    parser.add_argument("--compare", help="a JSON file of an earlier run to compare with")
    parser.add_argument("--skip", nargs="*", default=["ur5e-wash-dwell"], help="task names left out")
    parser.add_argument("--only", nargs="*", help="record only these task names")
    args = parser.parse_args(argv)
    plan = runs(set(args.skip))
    if args.only:
        plan = [r for r in plan if Path(r[0]).stem in set(args.only)]
    recorded: dict[str, dict] = {}
    for task, method, seed in plan:
        key = f"{Path(task).stem} {method} seed {seed}"
        recorded[key] = _record(task, method, seed)
        print(f"{key}: {recorded[key]['theta_sha256'][:12]} {recorded[key]['wall_s']} s", flush=True)
    Path(args.out).write_text(json.dumps(recorded, indent=1))
    if not args.compare:
        return 0
    before = json.loads(Path(args.compare).read_text())
    differ = 0
    for key, now in recorded.items():
        then = before.get(key)
        if then is None:
            print(f"{key}: not in {args.compare}")
            continue
        fields = [f for f in now if f != "wall_s" and now[f] != then.get(f)]
        if fields:
            differ += 1
            print(f"DIFFERS {key}: {', '.join(fields)}")
    print(f"{len(recorded) - differ} of {len(recorded)} runs the same bit for bit")
    return 1 if differ else 0


if __name__ == "__main__":
    sys.exit(main())
