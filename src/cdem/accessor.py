"""``ds.cdem``: an xarray accessor for the datasets cdem writes.

Registered by ``import cdem.accessor`` (and by :mod:`cdem.io`, which every reader of cdem
files imports; ``import cdem`` alone stays light for the command line)::

    import cdem.accessor  # noqa: F401  (registers ds.cdem)
    import xarray as xr

    run = xr.open_dataset("results/runs/v150.nc")
    run.cdem.config["material"]["density"]       # the resolved config the run was made with
    run.cdem.energy_fractions()                    # every energy over E0, over time
    run.node_velocity.sel(xyz="z")                 # the labelled Cartesian component

    summary = xr.open_dataset("results/summary.nc")
    summary.cdem.energy_fractions()                # the final energies over E0, per velocity
    summary.cdem.against_paper()                   # each number beside the paper's

Post-processing only: nothing here changes what a run computes.
"""

from __future__ import annotations

import json
import math

import numpy as np
import xarray as xr

from cdem.errors import CdemError
from cdem.paper import PAPER_BEHAVIOUR, PAPER_VALUES
from cdem.variables import ENERGY_LONG_NAMES, ENERGY_NAMES


class AccessorError(CdemError):
    """A ``ds.cdem`` method asked of a dataset that cannot answer it."""


@xr.register_dataset_accessor("cdem")
class CdemAccessor:
    """What a cdem dataset knows about itself: its kind, config and version, its energies
    over E0, and (for a summary) its numbers beside the paper's."""

    def __init__(self, ds: xr.Dataset):
        self._ds = ds

    @property
    def kind(self) -> str | None:
        """The file's ``cdem_kind`` ("mesh", "run", "fragments", "summary", ...); None if not cdem's."""
        return self._ds.attrs.get("cdem_kind")

    @property
    def version(self) -> str | None:
        """The cdem version of the file's code (for a fragments file, the run's; its
        ``source`` names the version that derived it)."""
        return self._ds.attrs.get("cdem_version")

    @property
    def config(self) -> dict:
        """The resolved config the file was made with (its ``config`` attribute, parsed)."""
        text = self._ds.attrs.get("config")
        if text is None:
            raise AccessorError(f"this {self.kind or 'non-cdem'} dataset carries no config (no 'config' attribute)")
        return json.loads(text)

    def _require(self, *kinds) -> None:
        if self.kind not in kinds:
            wanted = " or ".join(repr(k) for k in kinds)
            raise AccessorError(f"needs a {wanted} dataset, this one is {self.kind!r}")

    def energy_fractions(self) -> xr.Dataset:
        """Every energy of the balance E0 = Σ terms + residual (MODEL.md §4) over E0.

        For a run: the histories over ``time``; for a summary: the final values over
        ``impact_velocity``. Each variable keeps the energy's name, with units "1"; the
        block kinetic energy of eq. 7 is reported beside the terms, not one of them (its
        ``comment`` says so)."""
        self._require("run", "summary")
        ds = self._ds
        out = {}
        names = (*ENERGY_NAMES, "energy_residual")
        if self.kind == "run":
            e0 = float(ds["initial_kinetic_energy"]) if "initial_kinetic_energy" in ds else math.nan
            if not e0 > 0:
                raise AccessorError(f"this run has no positive initial_kinetic_energy (E0 = {e0})")
            sources = {name: ds[name] / e0 for name in names if name in ds}
        else:
            sources = {name: ds[f"{name}_fraction"] for name in names if f"{name}_fraction" in ds}
        if not sources:
            raise AccessorError(f"this {self.kind} dataset holds none of the energies {', '.join(names)}")
        for name, values in sources.items():
            long_name = ENERGY_LONG_NAMES.get(name, "energy residual E0 - sum of the terms")
            out[name] = values.assign_attrs(units="1", long_name=f"{long_name} / E0")
        if "kinetic_energy_block" in out:
            out["kinetic_energy_block"].attrs["comment"] = "paper eq. 7: beside the balance terms, not one of them"
        return xr.Dataset(out, attrs={"comment": "energies over the initial kinetic energy E0"})

    def against_paper(self):
        """The summary's numbers beside the paper's (Liu, Feng, Lin 2022; ``cdem.paper``):
        a pandas DataFrame indexed by impact velocity (m/s) with, for each quantity the paper
        reports, ``<name>``, ``paper_<name>`` and ``<name>_relative_difference`` (ours / the
        paper's − 1; NaN where the paper gives no number), in SI units and fractions, and
        the paper's qualitative ``paper_behaviour``."""
        import pandas as pd

        self._require("summary")
        ds = self._ds
        if "impact_velocity" not in ds.coords:
            raise AccessorError("this summary has no impact_velocity coordinate")
        velocities = np.asarray(ds["impact_velocity"].values, float)
        table = {}
        for name, values in PAPER_VALUES.items():  # the paper's numbers from cdem.paper, not the file
            if name not in ds:
                continue
            ours = np.asarray(ds[name].values, float)
            theirs = np.array([values.get(float(v), math.nan) for v in velocities])
            table[name], table[f"paper_{name}"] = ours, theirs
            table[f"{name}_relative_difference"] = ours / theirs - 1.0  # NaN where the paper gives none
        if not table:
            raise AccessorError(
                f"this summary holds none of the quantities the paper reports ({', '.join(PAPER_VALUES)})"
            )
        table["paper_behaviour"] = [PAPER_BEHAVIOUR.get(float(v), "") for v in velocities]
        return pd.DataFrame(table, index=pd.Index(velocities, name="impact velocity (m/s)"))
