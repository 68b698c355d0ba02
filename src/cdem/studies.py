"""Numerical studies of issue 4: speed against accuracy, and where the method fails.

* Convergence (``snakemake convergence``): one impact over mesh resolutions, spring
  stiffness factors and time-step factors; per run the wall time and the errors of
  D50, fracture degree, damage degree and energy residual against the finest run, and
  for the elastic case the Hertz contact time and peak force against the analytic
  values (MODEL.md §6); the Pareto front of error against wall time and the cheapest
  setting within a tolerance of the finest.
* Stability (``snakemake stability``): short runs over time-step factor × spring
  stiffness factor × velocity at dt = factor × the solver's critical-step estimate,
  classified stable / unstable by the solver's own blow-up detection.

The study configs are ``config/convergence.yaml`` and ``config/stability.yaml``; the
workflow rules only call the functions here (``python -m cdem.studies ...``).
"""
from __future__ import annotations

import argparse
import copy
import json
import math
import sys
from pathlib import Path

import numpy as np

# ---------------------------------------------------------------------------
# Study configs
# ---------------------------------------------------------------------------
CONVERGENCE_DEFAULTS = {
    "results": None,
    "threads_per_run": 1,
    "duration": 30.0e-6,
    "output_interval": 0.1e-6,
    "fracture_velocity": 100.0,
    "elastic_velocity": 25.0,
    "resolutions": [1500, 5000, 12000, 30000, 79901],
    "elastic_resolutions": [1500, 5000, 12000, 30000, 79901],
    "mid_resolution": 12000,
    "spring_stiffness_factors": [1.0, 10.0, 100.0],
    "time_step_factors": [0.25, 0.5, 0.8, 1.0],
    "baseline": {"spring_stiffness_factor": 10.0, "time_step_factor": 0.5},
    # a series with the fracture energies scaled down so that the cohesive zone
    # E Gf / sigma^2 is shorter than the elements: what D50 does when fractures are
    # under-resolved (errors not against the finest: another material)
    "under_resolved": {"fracture_energy_factor": 0.01, "resolutions": [1500, 5000, 12000]},
    "tolerance": {"d50": 0.10, "fracture_degree": 0.05, "damage_degree": 0.05, "energy_residual": 0.01},
}

STABILITY_DEFAULTS = {
    "results": None,
    "threads_per_run": 1,
    "target_tets": 1500,
    "duration": 5.0e-6,
    "output_interval": 0.1e-6,
    "time_step_factors": [0.5, 0.8, 1.0, 1.1, 1.2, 1.4, 2.0],
    "spring_stiffness_factors": [1.0, 10.0, 100.0],
    "velocities": [25.0, 150.0],
}

def _merge(defaults: dict, given: dict | None, where: str) -> dict:
    out = copy.deepcopy(defaults)
    for key, value in (given or {}).items():
        if key not in defaults:
            raise ValueError(f"{where}: unknown key {key!r} (known: {', '.join(sorted(defaults))})")
        if isinstance(defaults[key], dict):
            if not isinstance(value, dict):
                raise ValueError(f"{where}.{key}: must be a mapping")
            known = set(ERROR_METRICS) if key == "tolerance" else set(defaults[key])
            unknown = set(value) - known
            if unknown:
                raise ValueError(f"{where}.{key}: unknown key(s) {sorted(unknown)}")
            out[key].update(value)
        else:
            out[key] = value
    return out


def _load_section(path, section: str, defaults: dict) -> dict:
    import yaml

    path = Path(path)
    data = {}
    if path.is_file():
        data = yaml.safe_load(path.read_text()) or {}
    if not isinstance(data, dict) or not isinstance(data.get(section, {}), dict):
        raise ValueError(f"{path}: expected a mapping with a '{section}' section")
    cfg = _merge(defaults, data.get(section), f"{path}: {section}")
    for key in ("duration", "output_interval"):
        cfg[key] = float(cfg[key])
        if not (cfg[key] > 0 and math.isfinite(cfg[key])):
            raise ValueError(f"{path}: {section}.{key} = {cfg[key]}: must be a finite number > 0")
    if cfg["output_interval"] > cfg["duration"]:
        raise ValueError(f"{path}: {section}.output_interval must be <= duration")
    if int(cfg["threads_per_run"]) < 1:
        raise ValueError(f"{path}: {section}.threads_per_run must be >= 1")
    return cfg


def load_convergence_config(path="config/convergence.yaml") -> dict:
    cfg = _load_section(path, "convergence", CONVERGENCE_DEFAULTS)
    cfg["resolutions"] = [int(n) for n in cfg["resolutions"]]
    cfg["elastic_resolutions"] = [int(n) for n in cfg["elastic_resolutions"]]
    cfg["mid_resolution"] = int(cfg["mid_resolution"])
    ur = cfg["under_resolved"]
    ur["resolutions"] = [int(n) for n in ur.get("resolutions") or []]
    ur["fracture_energy_factor"] = float(ur["fracture_energy_factor"])
    if not ur["fracture_energy_factor"] > 0:
        raise ValueError(f"{path}: convergence.under_resolved.fracture_energy_factor must be > 0")
    for key in ("spring_stiffness_factors", "time_step_factors"):
        cfg[key] = [float(x) for x in cfg[key]]
        if not all(0 < x for x in cfg[key]):
            raise ValueError(f"{path}: convergence.{key}: every factor must be > 0")
    if any(x > 1 for x in cfg["time_step_factors"]):
        raise ValueError(f"{path}: convergence.time_step_factors: must be <= 1 (the stability map probes above)")
    if len(cfg["resolutions"]) < 2:
        raise ValueError(f"{path}: convergence.resolutions: need at least two")
    return cfg


def load_stability_config(path="config/stability.yaml") -> dict:
    cfg = _load_section(path, "stability", STABILITY_DEFAULTS)
    cfg["target_tets"] = int(cfg["target_tets"])
    for key in ("time_step_factors", "spring_stiffness_factors", "velocities"):
        cfg[key] = [float(x) for x in cfg[key]]
        if not cfg[key] or not all(x > 0 and math.isfinite(x) for x in cfg[key]):
            raise ValueError(f"{path}: stability.{key}: a non-empty list of numbers > 0")
    return cfg


def label(value) -> str:
    """File-name label of a number: 100.0 -> '100', 0.25 -> '0.25'."""
    return f"{float(value):.6f}".rstrip("0").rstrip(".")


def case_name(velocity, tets, alpha, factor, fracture=True, fracture_energy_factor=1.0) -> str:
    return (f"v{label(velocity)}_t{int(tets)}_a{label(alpha)}_f{label(factor)}" + ("" if fracture else "_elastic")
            + ("" if fracture_energy_factor == 1.0 else f"_g{label(fracture_energy_factor)}"))


def convergence_cases(cfg: dict) -> dict:
    """The runs of the convergence study: name -> settings (builtin types only).

    ``groups`` lists the series a run belongs to: ``resolution`` (fracture case),
    ``stiffness`` and ``time_step`` (at the mid resolution), ``elastic`` (fracture off).
    A run shared by several series (the baseline at the mid resolution) is run once.
    """
    base = cfg["baseline"]
    alpha0, f0 = float(base["spring_stiffness_factor"]), float(base["time_step_factor"])
    cases: dict[str, dict] = {}

    def add(group, velocity, tets, alpha, factor, fracture, gf=1.0):
        name = case_name(velocity, tets, alpha, factor, fracture, gf)
        case = cases.setdefault(name, {
            "velocity": float(velocity), "target_tets": int(tets), "spring_stiffness_factor": float(alpha),
            "time_step_factor": float(factor), "fracture": bool(fracture), "fracture_energy_factor": float(gf),
            "groups": [],
        })
        if group not in case["groups"]:
            case["groups"].append(group)

    v, mid = cfg["fracture_velocity"], cfg["mid_resolution"]
    for n in cfg["resolutions"]:
        add("resolution", v, n, alpha0, f0, True)
    for a in cfg["spring_stiffness_factors"]:
        add("stiffness", v, mid, a, f0, True)
    for f in cfg["time_step_factors"]:
        add("time_step", v, mid, alpha0, f, True)
    for n in cfg["elastic_resolutions"]:
        add("elastic", cfg["elastic_velocity"], n, alpha0, f0, False)
    under = cfg.get("under_resolved") or {}
    for n in under.get("resolutions", []):
        add("under_resolved", v, n, alpha0, f0, True, float(under["fracture_energy_factor"]))
    return cases


def reference_case(cfg: dict) -> str:
    """The finest fracture run: the reference of every fracture metric."""
    base = cfg["baseline"]
    return case_name(cfg["fracture_velocity"], max(cfg["resolutions"]), base["spring_stiffness_factor"],
                     base["time_step_factor"], True)


def stability_cells(cfg: dict) -> dict:
    """One job per (spring stiffness factor, velocity): name -> settings."""
    return {
        f"a{label(a)}_v{label(v)}": {"spring_stiffness_factor": a, "velocity": v}
        for a in cfg["spring_stiffness_factors"] for v in cfg["velocities"]
    }


# ---------------------------------------------------------------------------
# Metrics and errors
# ---------------------------------------------------------------------------
def hertz(cfg_or_params: dict, velocity: float) -> dict:
    """Hertz impact of an elastic sphere on a rigid plane (MODEL.md §6)."""
    m = cfg_or_params
    E, nu, rho, d = m["youngs_modulus"], m["poisson_ratio"], m["density"], m["diameter"]
    R = d / 2.0
    mass = rho * math.pi * d**3 / 6.0
    e_star = E / (1.0 - nu**2)
    delta = (15.0 * mass * velocity**2 / (16.0 * e_star * math.sqrt(R))) ** 0.4
    return {
        "contact_time": 2.87 * (mass**2 / (R * e_star**2 * velocity)) ** 0.2,
        "peak_force": 4.0 / 3.0 * e_star * math.sqrt(R) * delta**1.5,
        "max_indentation": delta,
    }


def contact_metrics(time, force, threshold=1e-3) -> dict:
    """Contact time and peak of a wall-force history.

    The contact starts at the first sample with force above ``threshold`` × peak and
    ends at the first sample after the peak where it falls back below it; both crossings
    are linearly interpolated between samples.  A contact still on at the last sample has
    contact time NaN.
    """
    t = np.asarray(time, float)
    f = np.asarray(force, float)
    if f.size == 0 or not np.isfinite(f).all() or f.max() <= 0:
        return {"contact_time": math.nan, "peak_force": math.nan}
    i_peak = int(np.argmax(f))
    peak = float(f[i_peak])
    thr = threshold * peak

    def crossing(i0, i1):  # f[i0] and f[i1] on both sides of thr
        f0, f1 = f[i0], f[i1]
        return t[i0] + (thr - f0) * (t[i1] - t[i0]) / (f1 - f0) if f1 != f0 else t[i1]

    above = np.nonzero(f > thr)[0]
    first = int(above[0])
    start = t[0] if first == 0 else crossing(first - 1, first)
    after = np.nonzero(f[i_peak:] <= thr)[0]
    if after.size == 0:
        return {"contact_time": math.nan, "peak_force": peak}
    j = i_peak + int(after[0])
    return {"contact_time": float(crossing(j - 1, j) - start), "peak_force": peak}


def run_metrics(run, fragments=None) -> dict:
    """The scalars of one run (and its fragments) that the convergence study compares."""
    e0 = float(run.initial_kinetic_energy)
    out = {
        "wall_time": float(run.wall_time),
        "n_tets": int(run.n_tets),
        "n_steps": int(run.n_steps),
        "tet_steps": float(run.n_tets) * float(run.n_steps),
        "ns_per_tet_step": 1e9 * float(run.wall_time) / (float(run.n_tets) * float(run.n_steps)),
        "time_step": float(run.time_step),
        "critical_time_step": float(run.critical_time_step),
        "fracture_degree": float(run.fracture_degree[-1]),
        "damage_degree": float(run.damage_degree[-1]),
        "energy_residual": float(np.abs(run.energy_residual).max()) / e0 if e0 > 0 else math.nan,
        "cohesive_zone_length": float(run.cohesive_zone_length),
        "cohesive_zone_length_static": float(run.cohesive_zone_length_static),
        "element_length": float(run.element_length),
        "cohesive_zone_resolution": float(run.cohesive_zone_resolution),
        "d50": float(fragments.d50) if fragments is not None else math.nan,
        "broken_area": float((run.spring_area * run.spring_broken).sum()) if "spring_broken" in run else math.nan,
        "n_fragments": int(fragments.sizes.get("fragment", 0)) if fragments is not None else -1,
    }
    out.update(contact_metrics(run.time.values, run.wall_force.values))
    ke = run.kinetic_energy.values
    out["rebound_energy"] = float(ke[-1]) / e0 if e0 > 0 else math.nan
    return out


def relative_error(value, reference):
    """|value − reference| / |reference| (NaN when either is missing or the reference is 0)."""
    value, reference = np.asarray(value, float), float(reference)
    if not math.isfinite(reference) or reference == 0:
        return np.full(value.shape, np.nan)
    return np.abs(value - reference) / abs(reference)


def absolute_error(value, reference):
    return np.abs(np.asarray(value, float) - float(reference))


# metric -> (kind, reference) ; kind "relative" or "absolute"; reference "finest", "zero" or "hertz"
ERROR_METRICS = {
    "d50": ("relative", "finest"),
    "broken_area": ("relative", "finest"),
    "fracture_degree": ("absolute", "finest"),
    "damage_degree": ("absolute", "finest"),
    "energy_residual": ("absolute", "zero"),
    "contact_time": ("relative", "hertz"),
    "peak_force": ("relative", "hertz"),
}


def pareto_front(cost, error) -> np.ndarray:
    """Indices of the non-dominated points (lower cost and lower error are better),
    sorted by cost.  A point is dominated if another has cost <= and error <= with one
    strictly smaller.  NaN points are never on the front."""
    cost, error = np.asarray(cost, float), np.asarray(error, float)
    ok = np.nonzero(np.isfinite(cost) & np.isfinite(error))[0]
    order = ok[np.lexsort((error[ok], cost[ok]))]
    front, best = [], math.inf
    for i in order:
        if error[i] < best:
            front.append(int(i))
            best = error[i]
    return np.array(front, dtype=int)


def cheapest_within(cost, errors: dict, tolerances: dict):
    """Index of the cheapest point whose every error in ``tolerances`` is <= its tolerance
    (``errors`` and ``tolerances`` keyed by metric); None if none qualifies."""
    cost = np.asarray(cost, float)
    ok = np.isfinite(cost)
    for metric, tol in tolerances.items():
        e = np.asarray(errors[metric], float)
        ok &= np.isfinite(e) & (e <= tol)
    idx = np.nonzero(ok)[0]
    return int(idx[np.argmin(cost[idx])]) if idx.size else None


# ---------------------------------------------------------------------------
# Stability map
# ---------------------------------------------------------------------------
def stability_point(blocks, params, velocity: float, factor: float, duration: float, output_interval: float,
                    dt_critical: float | None = None) -> dict:
    """One short impact at dt = ``factor`` × the solver's critical-step estimate.

    Goes through :class:`cdem.solver.Simulation` with an explicit ``dt`` (which bypasses
    the time_step_factor <= 1 check: the point is to probe above the limit) and
    classifies the run by the solver's own blow-up detection
    (:class:`cdem.solver.SimulationDiverged`).  Returns stable (bool), the time of
    divergence (NaN if stable), the largest |energy residual| / E0 sampled, steps and
    wall time.
    """
    import time as _time

    from .solver import Simulation, SimulationDiverged

    if dt_critical is None:
        dt_critical = Simulation(blocks, params).dt_critical
    sim = Simulation(blocks, params, dt=factor * dt_critical)
    sim.v[2, :] = -float(velocity)
    t0 = _time.perf_counter()
    out = {"time_step_factor": float(factor), "time_step": float(sim.dt), "critical_time_step": float(dt_critical)}
    try:
        hist = sim.run(duration, output_interval)
    except SimulationDiverged as exc:
        out.update(stable=False, diverged_at=float(sim.time), max_energy_residual=math.nan, message=str(exc))
    else:
        e0 = float(sim.initial_kinetic_energy)
        out.update(stable=True, diverged_at=math.nan,
                   max_energy_residual=float(np.abs(hist["energy_residual"]).max() / e0) if e0 > 0 else math.nan,
                   message="")
    out.update(n_steps=int(sim.n_steps), wall_time=_time.perf_counter() - t0)
    return out


def stability_cell(cfg: dict, points, tets, spring_stiffness_factor: float, velocity: float, factors,
                   duration: float, output_interval: float):
    """All time-step factors of one (stiffness factor, velocity) cell of the map: a Dataset."""
    import xarray as xr

    from .io import provenance_attrs
    from .solver import Parameters, Simulation
    from .topology import build_blocks

    cfg = copy.deepcopy(cfg)
    cfg["numerics"]["spring_stiffness_factor"] = float(spring_stiffness_factor)
    cfg["numerics"]["time_step_factor"] = 1.0  # the estimate itself; the runs set dt explicitly
    params = Parameters.from_config(cfg)
    blocks = build_blocks(points, tets)
    dt_critical = Simulation(blocks, params).dt_critical
    rows = [stability_point(blocks, params, velocity, f, duration, output_interval, dt_critical) for f in factors]
    for r in rows:
        print(f"alpha = {spring_stiffness_factor:g}, v = {velocity:g} m/s, dt = {r['time_step_factor']:g} x "
              f"{dt_critical:.3e} s: {'stable' if r['stable'] else 'UNSTABLE'}"
              + (f" (diverged at {1e6 * r['diverged_at']:.3f} us)" if not r["stable"] else ""), file=sys.stderr)
    f = np.array([r["time_step_factor"] for r in rows])
    ds = xr.Dataset(
        {
            "stable": (("time_step_factor",), np.array([int(r["stable"]) for r in rows], np.int8),
                       {"units": "1", "long_name": "1: ran to the end; 0: stopped by the solver's blow-up detection (SimulationDiverged)"}),
            "diverged_at": (("time_step_factor",), np.array([r["diverged_at"] for r in rows]),
                            {"units": "s", "long_name": "simulated time at which the blow-up was detected (NaN: stable)"}),
            "max_energy_residual": (("time_step_factor",), np.array([r["max_energy_residual"] for r in rows]),
                                    {"units": "1", "long_name": "largest |energy residual| / E0 over the outputs (stable runs)"}),
            "n_steps": (("time_step_factor",), np.array([r["n_steps"] for r in rows], np.int64),
                        {"units": "1", "long_name": "time steps taken"}),
            "wall_time": (("time_step_factor",), np.array([r["wall_time"] for r in rows]),
                          {"units": "s", "long_name": "wall-clock time of the run"}),
            "time_step": (("time_step_factor",), f * dt_critical, {"units": "s", "long_name": "time step"}),
            "critical_time_step": ((), dt_critical, {"units": "s", "long_name": "the solver's critical time step estimate"}),
            "spring_stiffness_factor": ((), float(spring_stiffness_factor), {"units": "1", "long_name": "spring stiffness factor alpha"}),
            "impact_velocity": ((), float(velocity), {"units": "m s-1", "long_name": "impact velocity"}),
            "n_tets": ((), int(blocks.n_tets), {"units": "1", "long_name": "number of blocks (tetrahedra)"}),
        },
        coords={"time_step_factor": ("time_step_factor", f, {"units": "1", "long_name": "time step over the solver's critical-step estimate"})},
    )
    ds.attrs.update(provenance_attrs(cfg, kind="stability_cell"))
    ds.attrs["messages"] = json.dumps([r["message"] for r in rows])
    return ds


def stability_table(cells):
    """Combine cell Datasets into one over (impact_velocity, spring_stiffness_factor, time_step_factor)."""
    import xarray as xr

    parts = []
    for c in cells:
        c = c.copy()
        a, v = float(c.spring_stiffness_factor), float(c.impact_velocity)
        c = c.drop_vars(["spring_stiffness_factor", "impact_velocity"])
        c = c.expand_dims(impact_velocity=[v], spring_stiffness_factor=[a])
        parts.append(c)
    ds = xr.combine_by_coords(parts, combine_attrs="drop_conflicts")
    ds["critical_time_step"].attrs.update(units="s", long_name="the solver's critical time step estimate")
    ds["impact_velocity"].attrs.update(units="m s-1", long_name="impact velocity")
    ds["spring_stiffness_factor"].attrs.update(units="1", long_name="spring stiffness factor alpha")
    ds["time_step_factor"].attrs.update(units="1", long_name="time step over the solver's critical-step estimate")
    # the largest stable factor per (velocity, alpha): the measured limit over the estimate
    st = ds["stable"].values.astype(bool)
    f = ds["time_step_factor"].values
    limit = np.full(st.shape[:2], np.nan)
    for i in range(st.shape[0]):
        for j in range(st.shape[1]):
            ok = f[st[i, j]]
            limit[i, j] = ok.max() if ok.size else np.nan
    ds["largest_stable_factor"] = (("impact_velocity", "spring_stiffness_factor"), limit,
                                   {"units": "1", "long_name": "largest time-step factor that ran stably"})
    ds.attrs["title"] = "CDEM stability map: time-step factor x spring stiffness factor x impact velocity"
    ds.attrs["cdem_kind"] = "stability_table"
    return ds


RESIDUAL_FLAG = 0.01  # a run the detection lets through with a larger energy residual is marked in the map


def stability_figure(ds, paths):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    vel = ds["impact_velocity"].values
    alphas = ds["spring_stiffness_factor"].values
    f = ds["time_step_factor"].values
    fig, axes = plt.subplots(1, len(vel), figsize=(4.8 * len(vel) + 1.5, 3.8), sharey=True, squeeze=False)
    for ax, v in zip(axes[0], vel):
        sub = ds.sel(impact_velocity=v)
        for j, a in enumerate(alphas):
            for k, fk in enumerate(f):
                stable = bool(sub["stable"].values[j, k])
                res = float(sub["max_energy_residual"].values[j, k])
                poor = stable and res > RESIDUAL_FLAG
                ax.scatter(k, j, s=260, marker="o" if stable else "X",
                           c=("tab:orange" if poor else "tab:green") if stable else "tab:red", edgecolors="k",
                           linewidths=0.5, zorder=3)
                if stable and res > 1e-3:
                    ax.annotate(f"{100 * res:.2g} %", (k, j), xytext=(0, -17), textcoords="offset points",
                                ha="center", fontsize=7)
                if not stable:
                    t = float(sub["diverged_at"].values[j, k]) * 1e6
                    ax.annotate(f"{t:.2g} µs", (k, j), xytext=(0, -17), textcoords="offset points",
                                ha="center", fontsize=7)
        ax.axvline(np.searchsorted(f, 1.0, side="right") - 0.5, color="0.5", ls="--", lw=0.8)
        ax.set_xticks(range(len(f)), [f"{x:g}" for x in f])
        ax.set_yticks(range(len(alphas)), [f"{a:g}" for a in alphas])
        ax.set_xlim(-0.5, len(f) - 0.5)
        ax.set_ylim(-0.6, len(alphas) - 0.4)
        ax.set_xlabel("Δt / Δt_crit (solver's estimate)")
        dur = ds.attrs.get("duration")
        ax.set_title(f"{v:g} m/s, {int(ds['n_tets'].max()):,} tets" + (f", {1e6 * float(dur):g} µs" if dur else ""), fontsize=10)
        ax.grid(alpha=0.3)
    axes[0][0].set_ylabel("spring stiffness factor α")
    handles = [plt.Line2D([], [], marker="o", ls="", mfc="tab:green", mec="k", ms=10, label="stable"),
               plt.Line2D([], [], marker="o", ls="", mfc="tab:orange", mec="k", ms=10,
                          label=f"not detected, but |residual| > {100 * RESIDUAL_FLAG:g} % E0"),
               plt.Line2D([], [], marker="X", ls="", mfc="tab:red", mec="k", ms=10, label="diverged (SimulationDiverged)")]
    axes[0][-1].legend(handles=handles, loc="upper left", fontsize=8, bbox_to_anchor=(1.0, 1.0))
    fig.suptitle("Stability map: runs stopped by the solver's blow-up detection (×, time of detection); "
                 "labels on stable runs: largest |energy residual| / E0", fontsize=10)
    fig.tight_layout()
    for p in paths:
        Path(p).parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(p, dpi=150)
    plt.close(fig)


# ---------------------------------------------------------------------------
# Convergence table and figures
# ---------------------------------------------------------------------------
SERIES_LABELS = {
    "resolution": "mesh resolution (α = 10, Δt = 0.5 Δt_crit)",
    "stiffness": "spring stiffness factor α",
    "time_step": "time-step factor",
    "elastic": "elastic 25 m/s, mesh resolution",
    "under_resolved": "Gf x 0.01 (cohesive zone < element), mesh resolution",
}


def _point_label(case: dict, group: str) -> str:
    if group in ("resolution", "elastic", "under_resolved"):
        return f"{case['n_tets']:,}"
    if group == "stiffness":
        return f"α={case['spring_stiffness_factor']:g}"
    return f"f={case['time_step_factor']:g}"


def convergence_table(study: dict, runs: dict, fragments: dict):
    """The convergence table: one row per case, metrics and errors.

    ``study``: the study JSON (``study``, ``cases``, ``reference``, ``base``);
    ``runs`` / ``fragments``: case name -> Dataset (fragments only for fracture cases).
    Errors of the fracture cases are against ``study['reference']`` (the finest run);
    the energy residual is its own error (exact value 0); the elastic cases' contact time
    and peak force are against Hertz.
    """
    import xarray as xr

    cases = study["cases"]
    names = list(cases)
    rows = {n: run_metrics(runs[n], fragments.get(n)) for n in names}
    ref = rows[study["reference"]]
    base = study["base"]
    hz = hertz({**base["material"], "diameter": base["scene"]["diameter"]}, study["study"]["elastic_velocity"])
    metrics = ["wall_time", "n_tets", "n_steps", "tet_steps", "ns_per_tet_step", "time_step", "critical_time_step", "d50", "n_fragments",
               "fracture_degree", "damage_degree", "energy_residual", "contact_time", "peak_force",
               "broken_area", "rebound_energy", "cohesive_zone_length", "cohesive_zone_length_static", "element_length",
               "cohesive_zone_resolution"]
    col = {m: np.array([rows[n][m] for n in names]) for m in metrics}
    fracture = np.array([bool(cases[n]["fracture"]) for n in names])
    gf = np.array([float(cases[n].get("fracture_energy_factor", 1.0)) for n in names])
    same_material = gf == 1.0
    err = {}
    for m, (kind, against) in ERROR_METRICS.items():
        if against == "finest":
            e = relative_error(col[m], ref[m]) if kind == "relative" else absolute_error(col[m], ref[m])
            e = np.where(fracture & same_material, e, np.nan)
        elif against == "zero":
            e = np.abs(col[m])
        else:
            e = relative_error(col[m], hz[m])
            e = np.where(fracture, np.nan, e)
        err[m] = e
    units = {"wall_time": "s", "n_tets": "1", "n_steps": "1", "tet_steps": "1", "ns_per_tet_step": "ns", "time_step": "s", "critical_time_step": "s",
             "d50": "m", "n_fragments": "1", "fracture_degree": "1", "damage_degree": "1", "energy_residual": "1",
             "contact_time": "s", "peak_force": "N", "broken_area": "m2", "rebound_energy": "1", "cohesive_zone_length": "m",
             "cohesive_zone_length_static": "m", "element_length": "m", "cohesive_zone_resolution": "1"}
    long = {
        "wall_time": "wall-clock time of the solver loop", "n_tets": "number of blocks (tetrahedra)",
        "n_steps": "number of time steps", "time_step": "time step",
        "tet_steps": "blocks x time steps (machine-independent cost)",
        "ns_per_tet_step": "wall time per block and time step", "critical_time_step": "estimated critical time step",
        "d50": "D50 of the grading curve (equivalent sphere diameter)", "n_fragments": "number of fragments",
        "fracture_degree": "fracture degree D_f at the end of the run", "damage_degree": "damage degree D_d at the end of the run",
        "energy_residual": "largest |energy residual| over the outputs / E0",
        "contact_time": "contact time from the wall-force history", "peak_force": "peak wall force",
        "rebound_energy": "kinetic energy at the end / E0",
        "broken_area": "broken interface area (sum of A_c over broken springs) at the end: D_f x total interface area",
        "cohesive_zone_length": "median cohesive-zone length E Gft / sigma_peak^2 (rate-enhanced strength)",
        "cohesive_zone_length_static": "cohesive-zone length at the static strength",
        "element_length": "median spring length L (mean block altitude)",
        "cohesive_zone_resolution": "cohesive-zone length over element length (< 1: under-resolved)",
    }
    err_long = {
        "d50": "relative error of D50 against the finest run",
        "broken_area": "relative error of the broken interface area against the finest run", "fracture_degree": "absolute error of D_f against the finest run",
        "damage_degree": "absolute error of D_d against the finest run", "energy_residual": "largest |energy residual| / E0 (exact: 0)",
        "contact_time": "relative error of the contact time against Hertz", "peak_force": "relative error of the peak force against Hertz",
    }
    v = {m: (("case",), col[m], {"units": units[m], "long_name": long[m]}) for m in metrics}
    for m, e in err.items():
        v[f"{m}_error"] = (("case",), e, {"units": "1", "long_name": err_long[m]})
    for key in ("velocity", "target_tets", "spring_stiffness_factor", "time_step_factor"):
        v[key] = (("case",), np.array([cases[n][key] for n in names]),
                  {"units": {"velocity": "m s-1"}.get(key, "1"), "long_name": key.replace("_", " ")})
    v["fracture"] = (("case",), fracture.astype(np.int8), {"units": "1", "long_name": "1: fracture on; 0: elastic"})
    v["fracture_energy_factor"] = (("case",), gf, {"units": "1", "long_name": "factor on Gft and Gfs (1: the paper's)"})
    for g in SERIES_LABELS:
        v[f"in_{g}_series"] = (("case",), np.array([int(g in cases[n]["groups"]) for n in names], np.int8),
                               {"units": "1", "long_name": f"1: the run belongs to the {SERIES_LABELS[g]} series"})
    # cheapest fracture setting within tolerance of the finest, and the Pareto front per metric
    tol = study["study"]["tolerance"]
    errors = {m: err[m] for m in tol}
    cost = np.where(fracture & same_material, col["wall_time"], np.nan)
    best = cheapest_within(cost, errors, tol)
    best_steps = cheapest_within(np.where(fracture & same_material, col["tet_steps"], np.nan), errors, tol)
    for m in ERROR_METRICS:
        c = np.where(np.isfinite(err[m]), col["wall_time"], np.nan)
        if ERROR_METRICS[m][1] == "finest":
            c[names.index(study["reference"])] = np.nan  # the reference has error 0 by definition
        on = np.zeros(len(names), np.int8)
        on[pareto_front(c, err[m])] = 1
        v[f"pareto_{m}"] = (("case",), on, {"units": "1", "long_name": f"1: on the Pareto front of wall time against the {m} error"})
    ds = xr.Dataset(v, coords={"case": ("case", np.array(names, dtype=object), {"long_name": "run name"})})
    ds["hertz_contact_time"] = ((), hz["contact_time"], {"units": "s", "long_name": f"Hertz contact time at {study['study']['elastic_velocity']:g} m/s"})
    ds["hertz_peak_force"] = ((), hz["peak_force"], {"units": "N", "long_name": f"Hertz peak force at {study['study']['elastic_velocity']:g} m/s"})
    ds.attrs.update(
        title="CDEM convergence study: wall time against error",
        cdem_kind="convergence_table",
        reference_case=study["reference"],
        tolerance=json.dumps(tol, sort_keys=True),
        cheapest_within_tolerance=names[best] if best is not None else "",
        cheapest_within_tolerance_by_tet_steps=names[best_steps] if best_steps is not None else "",
        study=json.dumps(study["study"], sort_keys=True),
    )
    return ds


def table_to_csv(ds, path):
    df = ds.drop_vars([k for k in ds.data_vars if ds[k].ndim == 0]).to_dataframe()
    df.to_csv(path, float_format="%.6g")


def convergence_figures(ds, paths):
    """Error against wall time per metric (Pareto front drawn), and cohesive zone vs element size."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = list(ds["case"].values)
    wall = ds["wall_time"].values
    ref = ds.attrs["reference_case"]
    tol = json.loads(ds.attrs["tolerance"])
    colors = {"resolution": "tab:blue", "stiffness": "tab:orange", "time_step": "tab:green", "elastic": "tab:purple"}
    markers = {"resolution": "o", "stiffness": "s", "time_step": "^", "elastic": "D"}
    panels = [("d50", "D50: |ΔD50| / D50_finest", True), ("fracture_degree", "D_f: |ΔD_f| (fraction)", True),
              ("damage_degree", "D_d: |ΔD_d| (fraction)", True),
              ("broken_area", "broken interface area: relative error", True),
              ("energy_residual", "max |residual| / E0", True),
              ("contact_time", "Hertz contact time: relative error", True), ("peak_force", "Hertz peak force: relative error", True)]
    fig, axes = plt.subplots(2, 4, figsize=(19, 8.5))
    axes.ravel()[-1].axis("off")
    for ax, (m, title, logy) in zip(axes.ravel(), panels):
        e = ds[f"{m}_error"].values
        floor = None
        for g in ("resolution", "stiffness", "time_step", "elastic"):
            inside = ds[f"in_{g}_series"].values.astype(bool) & np.isfinite(e)
            if ERROR_METRICS[m][1] == "finest":
                inside &= np.array([n != ref for n in names])
            if not inside.any():
                continue
            idx = np.nonzero(inside)[0]
            y = e[idx]
            pos = y[y > 0]
            floor = min(floor or math.inf, pos.min() / 3 if pos.size else 1e-6)
            y = np.where(y > 0, y, np.nan)
            order = idx[np.argsort(wall[idx])]
            ax.plot(wall[order], np.where(e[order] > 0, e[order], np.nan), color=colors[g], marker=markers[g], ls=":",
                    lw=0.8, ms=6, label=SERIES_LABELS[g])
            for i in idx:
                case = {"n_tets": int(ds["n_tets"].values[i]), "spring_stiffness_factor": float(ds["spring_stiffness_factor"].values[i]),
                        "time_step_factor": float(ds["time_step_factor"].values[i])}
                ax.annotate(_point_label(case, g), (wall[i], e[i] if e[i] > 0 else np.nan), xytext=(4, 3),
                            textcoords="offset points", fontsize=7, color=colors[g])
        front = np.nonzero(ds[f"pareto_{m}"].values.astype(bool))[0]
        if front.size:
            front = front[np.argsort(wall[front])]
            xs, ys = [], []
            for k, i in enumerate(front):  # staircase: the best error reachable within a wall time
                xs += [wall[i]] if k == 0 else [wall[i], wall[i]]
                ys += [e[i]] if k == 0 else [ys[-1], e[i]]
            xs.append(wall[front].max() * 3)
            ys.append(ys[-1])
            ax.plot(xs, ys, color="k", lw=1.2, alpha=0.6, label="Pareto front", zorder=1)
        if m in tol:
            ax.axhline(tol[m], color="tab:red", ls="--", lw=0.9, label=f"tolerance {tol[m]:g}")
        ax.set_xscale("log")
        if logy:
            ax.set_yscale("log")
        ax.set_xlabel("wall time (s)")
        ax.set_title(title, fontsize=10)
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=7, loc="best")
    fig.suptitle(f"Error against wall time ({ds.attrs['reference_case']} is the reference; "
                 f"cheapest within tolerance: {ds.attrs['cheapest_within_tolerance'] or 'none'})", fontsize=11)
    fig.tight_layout()
    for p in [p for p in paths if "error_vs_wall_time" in str(p)]:
        Path(p).parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(p, dpi=130)
    plt.close(fig)

    # cohesive zone against element size (fracture runs), D50 coloured by resolution ratio
    fr = ds["fracture"].values.astype(bool)
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(11, 4.2))
    h = ds["element_length"].values * 1e3
    lz = ds["cohesive_zone_length"].values * 1e3
    static = float(ds["cohesive_zone_length_static"].values[fr][0]) * 1e3 if fr.any() else math.nan
    colors["under_resolved"], markers["under_resolved"] = "tab:red", "v"
    for g in ("resolution", "stiffness", "time_step", "under_resolved"):
        if f"in_{g}_series" not in ds:
            continue
        s = ds[f"in_{g}_series"].values.astype(bool) & fr
        a1.scatter(h[s], lz[s], marker=markers[g], color=colors[g], label=SERIES_LABELS[g], zorder=3)
        for i in np.nonzero(s)[0]:
            a1.annotate(_point_label({"n_tets": int(ds["n_tets"].values[i]), "spring_stiffness_factor": float(ds["spring_stiffness_factor"].values[i]),
                                      "time_step_factor": float(ds["time_step_factor"].values[i])}, g),
                        (h[i], lz[i]), xytext=(4, 3), textcoords="offset points", fontsize=7, color=colors[g])
    hh = np.linspace(np.nanmin(h) * 0.8, np.nanmax(h) * 1.15, 10)
    a1.plot(hh, hh, "k--", lw=0.8, label="zone = element length")
    a1.axhline(static, color="0.5", ls=":", label=f"static zone E Gft/σt0² = {static:.1f} mm")
    if "in_under_resolved_series" in ds and ds["in_under_resolved_series"].values.any():
        g_ur = float(np.nanmin(ds["fracture_energy_factor"].values))
        a1.axhline(static * g_ur, color="tab:red", ls=":", lw=0.8, label=f"static zone with Gf x {g_ur:g} = {static * g_ur:.2f} mm")
    a1.set_yscale("log")
    a1.set_xlabel("element length L (mm, median spring length)")
    a1.set_ylabel("cohesive-zone length (mm, median, rate-enhanced)")

    a1.legend(fontsize=7)
    a1.grid(alpha=0.3)
    r = ds["cohesive_zone_resolution"].values
    for g in ("resolution", "under_resolved"):
        if f"in_{g}_series" not in ds or not ds[f"in_{g}_series"].values.any():
            continue
        s = np.nonzero(ds[f"in_{g}_series"].values.astype(bool))[0]
        s = s[np.argsort(ds["n_tets"].values[s])]
        a2.plot(r[s], ds["d50"].values[s] * 1e3, marker=markers[g], color=colors[g], label=SERIES_LABELS[g])
        for i in s:
            a2.annotate(f"{int(ds['n_tets'].values[i]):,}", (r[i], ds["d50"].values[i] * 1e3), xytext=(4, 3),
                        textcoords="offset points", fontsize=7)
    a2.set_xscale("log")
    a2.axvline(1.0, color="tab:red", ls="--", lw=0.9, label="zone = element (below: under-resolved)")
    a2.set_xlabel("cohesive-zone length / element length")
    a2.set_ylabel("D50 (mm)")
    a2.set_title("D50 against the resolution of the cohesive zone", fontsize=10)
    a2.legend(fontsize=7)
    a2.grid(alpha=0.3)
    fig.tight_layout()
    for p in [p for p in paths if "cohesive_zone" in str(p)]:
        Path(p).parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(p, dpi=130)
    plt.close(fig)


def _case_of(path) -> str:
    return Path(path).name[: -len(".nc")] if str(path).endswith(".nc") else Path(path).stem


# ---------------------------------------------------------------------------
# Command line (called by the workflow rules)
# ---------------------------------------------------------------------------
def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m cdem.studies", description=__doc__.split("\n")[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    p = sub.add_parser("convergence", help="table and figures of the convergence study")
    p.add_argument("--study", required=True, help="study JSON written by the workflow")
    p.add_argument("--runs", nargs="+", required=True)
    p.add_argument("--fragments", nargs="*", default=[])
    p.add_argument("--table", required=True, help="netCDF output")
    p.add_argument("--csv", required=True)
    p.add_argument("--figures", nargs="+", required=True, help="PNG/PDF outputs")
    p = sub.add_parser("stability-cell", help="one (stiffness, velocity) cell of the stability map")
    p.add_argument("--config", help="cdem YAML config (defaults: the paper's)")
    p.add_argument("--mesh", required=True)
    p.add_argument("--spring-stiffness-factor", type=float, required=True)
    p.add_argument("--velocity", type=float, required=True)
    p.add_argument("--time-step-factors", type=float, nargs="+", required=True)
    p.add_argument("--duration", type=float, required=True)
    p.add_argument("--output-interval", type=float, required=True)
    p.add_argument("--threads", type=int, default=None)
    p.add_argument("-o", "--output", required=True)
    p = sub.add_parser("stability", help="table and figure of the stability map")
    p.add_argument("--cells", nargs="+", required=True)
    p.add_argument("--table", required=True)
    p.add_argument("--csv", required=True)
    p.add_argument("--figures", nargs="+", required=True)
    args = ap.parse_args(argv)

    import xarray as xr

    from .io import write_netcdf_atomic

    if args.cmd == "convergence":
        import yaml

        study = yaml.safe_load(Path(args.study).read_text())
        runs = {_case_of(p): xr.load_dataset(p) for p in args.runs}
        frags = {_case_of(p): xr.load_dataset(p) for p in args.fragments}
        ds = convergence_table(study, runs, frags)
        write_netcdf_atomic(ds, args.table)
        table_to_csv(ds, args.csv)
        convergence_figures(ds, args.figures)
        print(ds[["n_tets", "wall_time", "d50", "fracture_degree", "damage_degree", "d50_error",
                  "fracture_degree_error", "damage_degree_error", "energy_residual_error", "contact_time_error",
                  "peak_force_error", "cohesive_zone_resolution"]].to_dataframe().to_string(), file=sys.stderr)
        print(f"cheapest within tolerance {ds.attrs['tolerance']}: {ds.attrs['cheapest_within_tolerance'] or 'none'}",
              file=sys.stderr)
    elif args.cmd == "stability-cell":
        from .config import load_config
        from .mesh import read_mesh

        if args.threads:
            import numba

            numba.set_num_threads(max(1, min(args.threads, numba.config.NUMBA_NUM_THREADS)))
        cfg = load_config(args.config, ())
        points, tets, _ = read_mesh(args.mesh)
        ds = stability_cell(cfg, points, tets, args.spring_stiffness_factor, args.velocity, args.time_step_factors,
                            args.duration, args.output_interval)
        ds.attrs["duration"] = args.duration
        write_netcdf_atomic(ds, args.output)
    else:
        ds = stability_table([xr.load_dataset(p) for p in args.cells])
        write_netcdf_atomic(ds, args.table)
        table_to_csv(ds, args.csv)
        stability_figure(ds, args.figures)
        print(ds["stable"].to_dataframe().unstack("time_step_factor").to_string(), file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
