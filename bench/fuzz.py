"""Fuzz every parser a user's file or a peer's message reaches: at least 10,000 cases each.

Targets (:mod:`tests.fuzz_targets`): the wire decoder, env JSON, config TOML, stack files, model
files, ARIA frames, MAVLink datagrams into the PX4 endpoint, the multi-host fields of a stack file
(``stack-hosts``) and ``pdmp router``'s configuration checker on JSON trees and on any text read
as a ``--config`` file (``router-config-tree``, ``router-config-file``). A case is a valid seed
mutated (byte flips, a splice, a cut) or random bytes; it must be accepted or refused with the
parser's own error. Counted per target: ``cases``, ``crashes`` (any other exception), ``hangs``
(a case slower than ``--hang-s``), ``refused``; the JSON last line holds them and the totals.
``--targets`` runs only the named ones.

    python bench/fuzz.py [--cases 10000] [--seed 0] [--hang-s 2] [--targets NAME,...]
"""

from __future__ import annotations

import argparse
import json
import random
import sys
import time
import traceback
from pathlib import Path

# the repository root, not bench/, leads the import path: bench/drivers.py would shadow the
# drivers package
sys.path[0] = str(Path(__file__).resolve().parent.parent)


from tests.fuzz_targets import mutate, targets  # noqa: E402


def fuzz_one(target, cases: int, rng: random.Random, hang_s: float) -> dict:
    counts = {"cases": 0, "crashes": 0, "hangs": 0, "refused": 0, "examples": []}
    for _ in range(cases):
        if rng.random() < 0.2:
            data = rng.randbytes(rng.randrange(0, 512))
        else:
            seed = rng.choice(target.seeds)
            flips = [(rng.randrange(1 << 20), rng.randrange(256))
                     for _ in range(rng.randrange(0, 9))]
            cut = rng.randrange(1 << 20) if rng.random() < 0.3 else None
            splice = rng.randbytes(rng.randrange(0, 33)) if rng.random() < 0.3 else b""
            data = mutate(seed, flips, cut, splice, rng.randrange(1 << 20))
        started = time.perf_counter()
        try:
            target.run(data)
        except target.refusals:
            counts["refused"] += 1
        except Exception:  # noqa: BLE001 - a crash is what we count
            counts["crashes"] += 1
            if len(counts["examples"]) < 3:
                counts["examples"].append(traceback.format_exc(limit=3)[-400:])
        if time.perf_counter() - started > hang_s:
            counts["hangs"] += 1
        counts["cases"] += 1
    return counts


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases", type=int, default=10_000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--hang-s", type=float, default=2.0)
    parser.add_argument("--targets", default=None, metavar="NAME,...",
                        help="only these targets (default: every one)")
    args = parser.parse_args()
    rng = random.Random(args.seed)
    chosen = targets()
    if args.targets is not None:
        names = [name.strip() for name in args.targets.split(",") if name.strip()]
        unknown = sorted(set(names) - {target.name for target in chosen})
        if unknown:
            parser.error(f"--targets: unknown {unknown}; known: "
                         f"{[target.name for target in chosen]}")
        chosen = [target for target in chosen if target.name in names]
    report = {}
    for target in chosen:
        started = time.perf_counter()
        report[target.name] = fuzz_one(target, args.cases, rng, args.hang_s)
        report[target.name]["seconds"] = round(time.perf_counter() - started, 1)
        print(f"{target.name}: {report[target.name]}", file=sys.stderr, flush=True)
    totals = {key: sum(r[key] for r in report.values()) for key in ("cases", "crashes", "hangs")}
    print(json.dumps({"targets": report, **totals}))


if __name__ == "__main__":
    main()
