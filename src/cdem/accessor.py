"""``ds.cdem``: an xarray accessor for the datasets cdem writes (registered by ``import cdem``).

    import cdem  # noqa: F401  (registers the accessor)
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

import numpy as np
import xarray as xr

from cdem.errors import CdemError
from cdem.paper import PAPER_VALUES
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
        """The cdem version that wrote the file."""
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

        For a run: the histories over ``time`` (the block kinetic energy of eq. 7 and the
        residual included); for a summary: the final values over ``impact_velocity``.
        Each variable keeps the energy's name, with units "1"."""
        self._require("run", "summary")
        ds = self._ds
        out = {}
        if self.kind == "run":
            e0 = float(ds["initial_kinetic_energy"])
            for name in (*ENERGY_NAMES, "energy_residual"):
                if name in ds:
                    long_name = ENERGY_LONG_NAMES.get(name, ds[name].attrs.get("long_name", name))
                    out[name] = (ds[name] / e0).assign_attrs(units="1", long_name=f"{long_name} / E0")
        else:
            for name in (*ENERGY_NAMES, "energy_residual"):
                if f"{name}_fraction" in ds:
                    out[name] = ds[f"{name}_fraction"].assign_attrs(units="1")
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
        table = {}
        for name in PAPER_VALUES:
            if name not in ds:
                continue
            ours = np.asarray(ds[name].values, float)
            theirs = np.asarray(ds[f"paper_{name}"].values, float)
            with np.errstate(divide="ignore", invalid="ignore"):
                table[name], table[f"paper_{name}"] = ours, theirs
                table[f"{name}_relative_difference"] = np.where(theirs != 0, ours / theirs - 1.0, np.nan)
        if "paper_behaviour" in ds:
            table["paper_behaviour"] = ds["paper_behaviour"].values
        index = pd.Index(np.asarray(ds["impact_velocity"].values, float), name="impact velocity (m/s)")
        return pd.DataFrame(table, index=index)
