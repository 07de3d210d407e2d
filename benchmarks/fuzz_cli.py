"""Fuzz the command line with many more cases than the test does, and print the count table.

The generators, the forked runner and the classification are those of tests/unit/test_fuzz_cli.py (loaded
from there by path): scene files for ``scene check``/``check FILE``, ``check`` options, ``envelope``,
``flow --name``, sampling plans for ``sample`` (the campaign's runs stubbed out) and ``run --out`` (a tiny
LAMMPS run each, so far fewer of them). A case ends in the project's own error or a valid answer; a
traceback, a hang, an impossible value answered, a user's file lost, a file written outside the output
folder, or anything else is counted and its first distinct causes are listed.

    python benchmarks/fuzz_cli.py                      # 400 cases per command, 20 runs
    python benchmarks/fuzz_cli.py --examples 100 --commands check envelope --json out.json
    python benchmarks/fuzz_cli.py --seed 7             # other cases than the test's (derandomized) ones

Exit status 1 when any case failed.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import sys
import time
from pathlib import Path

TEST_FILE = Path(__file__).resolve().parents[1] / "tests" / "unit" / "test_fuzz_cli.py"


def load_fuzz():
    spec = importlib.util.spec_from_file_location("fiberdesign_fuzz_cli", TEST_FILE)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


def main(argv: list[str] | None = None) -> int:
    fuzz = load_fuzz()
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--examples", type=int, default=400, help="generated cases per command (default 400)")
    parser.add_argument("--run-examples", type=int, default=20,
                        help="generated `run` cases (each starts LAMMPS, ~3 s; default 20)")
    parser.add_argument("--timeout", type=float, default=30.0, help="wall-time limit of one case, s (default 30)")
    parser.add_argument("--commands", nargs="+", choices=list(fuzz.FAMILIES), default=list(fuzz.FAMILIES),
                        help="which commands (default all)")
    parser.add_argument("--seed", type=int, help="hypothesis seed (default: derandomized, the test's cases)")
    parser.add_argument("--no-explicit", action="store_true", help="leave out the test's explicit examples")
    parser.add_argument("--failures", type=int, default=6, help="distinct failing causes listed per command")
    parser.add_argument("--json", metavar="FILE", help="write the counts and the failing cases as JSON")
    args = parser.parse_args(argv)

    tallies, start = [], time.monotonic()
    for command in args.commands:
        examples = args.run_examples if command == "run" else args.examples
        t0 = time.monotonic()
        print(f"{command}: {examples} generated cases ...", file=sys.stderr, flush=True)
        tally = fuzz.fuzz(command, examples=examples, timeout=args.timeout, seed=args.seed,
                          explicit=not args.no_explicit)
        print(f"{command}: {tally.counts['tried']} cases in {time.monotonic() - t0:.1f} s, "
              f"{tally.failed} failing", file=sys.stderr, flush=True)
        tallies.append(tally)
    print(fuzz.table(tallies))
    print(f"({time.monotonic() - start:.1f} s)")
    for tally in tallies:
        if tally.failed:
            print("\n" + tally.message(args.failures))
    if args.json:
        Path(args.json).write_text(json.dumps({
            "examples": args.examples, "run_examples": args.run_examples, "timeout_s": args.timeout,
            "seed": args.seed, "seconds": round(time.monotonic() - start, 1),
            "commands": [t.as_dict(failures=50) for t in tallies]}, indent=2, default=str))
    return 1 if any(t.failed for t in tallies) else 0


if __name__ == "__main__":
    sys.exit(main())
