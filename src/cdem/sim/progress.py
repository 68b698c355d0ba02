"""Progress reporting of a run (a tracker called at every output time)."""

from __future__ import annotations

import math
import sys


def print_progress(stream=None, every: float | None = None):
    """A progress callback: simulated time, step rate and ETA.

    On a terminal a single self-updating bar (at most 10 updates/s); otherwise (a
    Snakemake log) plain lines, one every ``every`` seconds (default 10) and at the end.
    """
    stream = stream or sys.stderr
    tty = hasattr(stream, "isatty") and stream.isatty()
    every = (0.1 if tty else 10.0) if every is None else every
    last = [-math.inf]

    def callback(t, done, total, wall):
        if wall - last[0] < every and done < total:
            return
        last[0] = wall
        rate = done / wall if wall > 0 else 0.0
        eta = (total - done) / rate if rate > 0 else float("nan")
        frac = done / total
        text = f"t = {t * 1e6:8.3f} us  step {done}/{total}  {rate:7.0f} steps/s  ETA {eta:6.1f} s"
        if tty:
            bar = "#" * int(30 * frac) + "-" * (30 - int(30 * frac))
            print(f"\r[{bar}] {100 * frac:5.1f} %  {text}", end="\n" if done >= total else "", file=stream, flush=True)
        else:
            print(f"{100 * frac:5.1f} %  {text}", file=stream, flush=True)

    return callback
