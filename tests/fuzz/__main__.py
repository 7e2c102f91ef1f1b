"""``python -m tests.fuzz``: the long fuzz campaign (``make fuzz``); prints progress and a summary table.

Exit status 0 when the oracle holds (no crash, every probe answered, every service stopped with 0 on SIGINT,
every kind of bad input sent counted), 1 otherwise. New crash reproducers are written to ``--save-crashes``.
"""

from __future__ import annotations

import argparse
import signal
import sys
import time
from pathlib import Path

from tests.fuzz.harness import CORPUS_DIR, Campaign, known_crasher


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m tests.fuzz", description=__doc__)
    p.add_argument("--inputs", type=int, default=1_000_000, help="inputs over the bus and sockets (1,000,000)")
    p.add_argument("--max-s", type=float, default=3600.0, help="stop after this many seconds anyway (3600)")
    p.add_argument("--rate", type=float, default=3000.0, help="inputs per second (3000)")
    p.add_argument("--files", type=int, default=200, help="mutated scenario/mission files, a process each (200)")
    p.add_argument("--seed", type=int, default=None, help="random seed (default: from the clock, printed)")
    p.add_argument("--progress-every", type=int, default=50_000, help="a progress line every N inputs")
    p.add_argument("--max-restarts", type=int, default=20, help="restarts of a crashing service before its "
                   "inputs are no longer sent (20)")  # fmt: skip
    p.add_argument("--save-crashes", type=Path, default=CORPUS_DIR, help=f"where reproducers go ({CORPUS_DIR})")
    p.add_argument("--log-dir", type=Path, default=Path("out/fuzz"), help="each service's output (out/fuzz)")
    p.add_argument("--only", action="append", choices=("traffic", "boat", "sim", "monitor"), default=None,
                   help="fuzz only the inputs of this service (repeatable; all still run)")  # fmt: skip
    p.add_argument("--no-triage", action="store_true", help="do not bisect crashes down to one input")
    p.add_argument("--skip-known", action="store_true",
                   help="do not send the known crashers (docs/fuzzing.md, The corpus)")  # fmt: skip
    args = p.parse_args(argv)
    seed = args.seed if args.seed is not None else int(time.time()) % 100_000
    print(f"fuzz: seed {seed}, {args.inputs} inputs at {args.rate:g}/s, {args.files} files", flush=True)
    campaign = Campaign(
        seed=seed,
        inputs=args.inputs,
        max_s=args.max_s,
        rate=args.rate,
        files=args.files,
        progress_every=args.progress_every,
        triage=not args.no_triage,
        max_restarts=args.max_restarts,
        save_dir=args.save_crashes,
        exclude=known_crasher if args.skip_known else None,
        only=frozenset(args.only) if args.only else None,
        log_dir=args.log_dir,
        log=lambda line: print(line, flush=True),
    )

    def on_signal(signum: int, frame: object) -> None:
        if campaign.stop.is_set():
            raise KeyboardInterrupt  # a second one: stop now (the processes are still terminated)
        print(f"fuzz: {signal.Signals(signum).name}: ending the campaign, then the report", flush=True)
        campaign.stop.set()

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    report = campaign.run()
    print(report.table(), flush=True)
    failures = report.failures
    for line in failures:
        print(f"FAIL: {line}", flush=True)
    print("fuzz: oracle " + ("FAILED" if failures else "held"), flush=True)
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
