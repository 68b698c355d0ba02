"""Solver state on disk: a run killed part-way resumes from its last save.

The checkpoint is keyed by the run's inputs (config, mesh, velocity) and the
simulator's code version (:func:`cdem.io.code_version` of ``sim``), so an edit of the
post-processing or the figures keeps a killed run's checkpoint valid.
"""

from __future__ import annotations

import logging
import os
from pathlib import Path

import numpy as np

from cdem.io import atomic_output

log = logging.getLogger(__name__)


def log_info(msg: str) -> None:
    log.info(msg)


class Checkpoint:
    """Full solver state on disk, written atomically every ``interval`` of simulated time.

    ``key`` identifies the inputs (config, mesh, velocity, code); a saved state with
    another key, or an unreadable file, is ignored (with a message) and the run starts
    from t = 0.  :meth:`remove` after a successful run.
    """

    def __init__(self, path, interval: float, key: str, log=None):
        self.path, self.interval, self.key = Path(path), float(interval), str(key)
        self.log = log or log_info

    def save(self, sim, rows: list, times: list, e0: float, wall_time: float) -> None:
        keys = sorted(rows[0])
        arrays = {f"state_{name}": getattr(sim, name) for name in sim.STATE}
        arrays.update(
            key=np.array(self.key),
            row_keys=np.array(keys),
            rows=np.array([[r[k] for k in keys] for r in rows]),
            times=np.array(times),
            n_steps=np.array(sim.n_steps),
            e0=np.array(e0),
            wall_time=np.array(wall_time),
            snapshot_count=np.array(len(sim.snapshots)),
        )
        for i, snap in enumerate(sim.snapshots):
            arrays.update({f"snap{i}_{name}": np.asarray(value) for name, value in snap.items()})
        with atomic_output(self.path) as tmp, open(tmp, "wb") as fh:
            np.savez(fh, **arrays)
            fh.flush()
            os.fsync(fh.fileno())

    def load(self) -> dict | None:
        if not self.path.is_file():
            return None
        try:
            with np.load(self.path, allow_pickle=False) as z:
                data = {name: z[name] for name in z.files}
        except Exception as exc:  # truncated or foreign file: start afresh
            self.log(f"ignoring unreadable checkpoint {self.path} ({type(exc).__name__}); starting at t = 0")
            return None
        if str(data.get("key", "")) != self.key:
            self.log(f"ignoring checkpoint {self.path}: it belongs to other inputs or code; starting at t = 0")
            return None
        keys = [str(k) for k in data["row_keys"]]
        n_steps = int(data["n_steps"])
        self.log(f"resuming from checkpoint {self.path} at step {n_steps}")
        return {
            "n_steps": n_steps,
            "e0": float(data["e0"]),
            "wall_time": float(data["wall_time"]),
            "times": [float(t) for t in data["times"]],
            "rows": [{k: float(v) for k, v in zip(keys, row)} for row in data["rows"]],
            "state": {name[6:]: data[name] for name in data if name.startswith("state_")},
            "snapshots": [
                {name[len(f"snap{i}_") :]: data[name] for name in data if name.startswith(f"snap{i}_")}
                for i in range(int(data["snapshot_count"]))
            ],
        }

    def remove(self) -> None:
        self.path.unlink(missing_ok=True)
