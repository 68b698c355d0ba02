"""Figures of the studies: convergence (error against wall time, cohesive zone),
stability map, mesh ensemble (Figs. 7, 10, 11 with bands) and model study.

Drawn from the study tables only; the paper's figures are in :mod:`cdem.plot.figures`,
whose colours, markers and paper references these share.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from cdem.studies.convergence import ERROR_METRICS, point_label, series_label
from cdem.studies.stability import RESIDUAL_FLAG

from .figures import (
    _PAPER_MARKERS,
    PAPER_LABEL,
    _finite,
    _new_figure,
    _paper,
    _save,
)

#: Figures the ensemble target redraws with mean +- spread bands (own directory).
ENSEMBLE_FIGURE_NAMES = ("fig07_d50", "fig10_degrees_vs_velocity", "fig11_damage_factors")

#: Figure of the model study (docs/model_needs.md).
MODEL_STUDY_FIGURE_NAMES = ("model_study",)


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
        for j in range(len(alphas)):
            for k in range(len(f)):
                stable = bool(sub["stable"].values[j, k])
                res = float(sub["max_energy_residual"].values[j, k])
                poor = stable and res > RESIDUAL_FLAG
                ax.scatter(
                    k,
                    j,
                    s=260,
                    marker="o" if stable else "X",
                    c=("tab:orange" if poor else "tab:green") if stable else "tab:red",
                    edgecolors="k",
                    linewidths=0.5,
                    zorder=3,
                )
                if stable and res > 1e-3:
                    ax.annotate(
                        f"{100 * res:.2g} %",
                        (k, j),
                        xytext=(0, -17),
                        textcoords="offset points",
                        ha="center",
                        fontsize=7,
                    )
                if not stable:
                    t = float(sub["diverged_at"].values[j, k]) * 1e6
                    ax.annotate(
                        f"{t:.2g} µs", (k, j), xytext=(0, -17), textcoords="offset points", ha="center", fontsize=7
                    )
        ax.axvline(np.searchsorted(f, 1.0, side="right") - 0.5, color="0.5", ls="--", lw=0.8)
        ax.set_xticks(range(len(f)), [f"{x:g}" for x in f])
        ax.set_yticks(range(len(alphas)), [f"{a:g}" for a in alphas])
        ax.set_xlim(-0.5, len(f) - 0.5)
        ax.set_ylim(-0.6, len(alphas) - 0.4)
        ax.set_xlabel("Δt / Δt_crit (solver's estimate)")
        dur = ds.attrs.get("duration")
        ax.set_title(
            f"{v:g} m/s, {int(ds['n_tets'].max()):,} tets" + (f", {1e6 * float(dur):g} µs" if dur else ""), fontsize=10
        )
        ax.grid(alpha=0.3)
    axes[0][0].set_ylabel("spring stiffness factor α")
    handles = [
        plt.Line2D([], [], marker="o", ls="", mfc="tab:green", mec="k", ms=10, label="stable"),
        plt.Line2D(
            [],
            [],
            marker="o",
            ls="",
            mfc="tab:orange",
            mec="k",
            ms=10,
            label=f"not detected, but |residual| > {100 * RESIDUAL_FLAG:g} % E0",
        ),
        plt.Line2D([], [], marker="X", ls="", mfc="tab:red", mec="k", ms=10, label="diverged (SimulationDiverged)"),
    ]
    axes[0][-1].legend(handles=handles, loc="upper left", fontsize=8, bbox_to_anchor=(1.0, 1.0))
    fig.suptitle(
        "Stability map: runs stopped by the solver's blow-up detection (×, time of detection); "
        "labels on stable runs: largest |energy residual| / E0",
        fontsize=10,
    )
    fig.tight_layout()
    for p in paths:
        Path(p).parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(p, dpi=150)
    plt.close(fig)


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
    panels = [
        ("d50", "D50: |ΔD50| / D50_finest", True),
        ("largest_fragment", "largest fragment: |Δ mass fraction|", True),
        ("fracture_degree", "D_f: |ΔD_f| (fraction)", True),
        ("damage_degree", "D_d: |ΔD_d| (fraction)", True),
        ("broken_area", "broken interface area: relative error", True),
        ("energy_residual", "max |residual| / E0", True),
        ("contact_time", "Hertz contact time: relative error", True),
        ("peak_force", "Hertz peak force: relative error", True),
    ]
    fig, axes = plt.subplots(2, 4, figsize=(19, 8.5))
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
            ax.plot(
                wall[order],
                np.where(e[order] > 0, e[order], np.nan),
                color=colors[g],
                marker=markers[g],
                ls=":",
                lw=0.8,
                ms=6,
                label=series_label(g, ds),
            )
            for i in idx:
                case = {
                    "n_tets": int(ds["n_tets"].values[i]),
                    "spring_stiffness_factor": float(ds["spring_stiffness_factor"].values[i]),
                    "time_step_factor": float(ds["time_step_factor"].values[i]),
                }
                ax.annotate(
                    point_label(case, g),
                    (wall[i], e[i] if e[i] > 0 else np.nan),
                    xytext=(4, 3),
                    textcoords="offset points",
                    fontsize=7,
                    color=colors[g],
                )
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
    fig.suptitle(
        f"Error against wall time ({ds.attrs['reference_case']} is the reference; "
        f"cheapest within tolerance: {ds.attrs['cheapest_within_tolerance'] or 'none'})",
        fontsize=11,
    )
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
        a1.scatter(h[s], lz[s], marker=markers[g], color=colors[g], label=series_label(g, ds), zorder=3)
        for i in np.nonzero(s)[0]:
            a1.annotate(
                point_label(
                    {
                        "n_tets": int(ds["n_tets"].values[i]),
                        "spring_stiffness_factor": float(ds["spring_stiffness_factor"].values[i]),
                        "time_step_factor": float(ds["time_step_factor"].values[i]),
                    },
                    g,
                ),
                (h[i], lz[i]),
                xytext=(4, 3),
                textcoords="offset points",
                fontsize=7,
                color=colors[g],
            )
    hh = np.linspace(np.nanmin(h) * 0.8, np.nanmax(h) * 1.15, 10)
    a1.plot(hh, hh, "k--", lw=0.8, label="zone = element length")
    a1.axhline(static, color="0.5", ls=":", label=f"static zone E Gft/σt0² = {static:.1f} mm")
    if "in_under_resolved_series" in ds and ds["in_under_resolved_series"].values.any():
        g_ur = float(np.nanmin(ds["fracture_energy_factor"].values))
        a1.axhline(
            static * g_ur,
            color="tab:red",
            ls=":",
            lw=0.8,
            label=f"static zone with Gf x {g_ur:g} = {static * g_ur:.2f} mm",
        )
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
        a2.plot(r[s], ds["d50"].values[s] * 1e3, marker=markers[g], color=colors[g], label=series_label(g, ds))
        for i in s:
            a2.annotate(
                f"{int(ds['n_tets'].values[i]):,}",
                (r[i], ds["d50"].values[i] * 1e3),
                xytext=(4, 3),
                textcoords="offset points",
                fontsize=7,
            )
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


_SERIES_COLORS = ("tab:blue", "tab:red")


def _bands(ax, ens, series, scale):
    """Mean line, mean +- spread*std band, min-max whiskers, members as faint points, paper markers."""
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    v = np.asarray(ens["impact_velocity"].values, float)
    k_spread = float(ens.attrs.get("spread", 1.0))
    n_members = int(ens.sizes.get("seed", 1))
    handles = []
    width = 0.012 * (v.max() - v.min() if v.size > 1 else 1.0)
    for k, (name, label, marker, linestyle) in enumerate(series):
        color = _SERIES_COLORS[k % len(_SERIES_COLORS)]
        offset = (k - (len(series) - 1) / 2) * width  # members of two series side by side
        mean = np.asarray(ens[f"{name}_mean"].values, float) * scale
        std = np.asarray(ens[f"{name}_std"].values, float) * scale
        ok = np.isfinite(mean)
        ax.fill_between(
            v[ok],
            (mean - k_spread * std)[ok],
            (mean + k_spread * std)[ok],
            color=color,
            alpha=0.22,
            linewidth=0,
            zorder=1,
        )
        ax.plot(
            v[ok],
            mean[ok],
            color=color,
            linestyle=linestyle,
            marker=marker,
            markersize=6,
            markeredgecolor="0.2",
            zorder=3,
        )
        if name in ens:
            members = np.asarray(ens[name].values, float) * scale  # (seed, velocity)
            for row in members:
                x, y = _finite(v + offset, row)
                ax.scatter(x, y, s=10, color=color, alpha=0.35, linewidths=0, zorder=2)
        handles.append(
            Line2D(
                [],
                [],
                color=color,
                linestyle=linestyle,
                marker=marker,
                markeredgecolor="0.2",
                label=f"{label}, mean of {n_members} meshes",
            )
        )
        handles.append(Patch(facecolor=color, alpha=0.22, label=f"mean $\\pm$ {k_spread:g} std"))
        pname = f"paper_{name}"
        if pname in ens:
            pmarker = _PAPER_MARKERS[k % len(_PAPER_MARKERS)]
            pv = np.asarray(ens[pname].values, float) * scale
            keep = np.isfinite(pv)
            if keep.any():
                ax.plot(v[keep], pv[keep], color=color, **_paper(pmarker))
                handles.append(Line2D([], [], color=color, label=f"{PAPER_LABEL}, {label}", **_paper(pmarker)))
    handles.append(
        Line2D([], [], linestyle="none", marker="o", markersize=4, color="0.4", alpha=0.5, label="ensemble members")
    )
    ax.set_xlabel("Impact velocity (m/s)")
    ax.grid(True, alpha=0.3)
    return handles


def fig_d50_bands(ens):
    """Fig. 7 over the ensemble: D50 (mm), mean +- spread and members."""
    fig, ax = _new_figure()
    handles = _bands(ax, ens, [("d50", "D50", "o", "-")], 1e3)
    ax.set_ylim(bottom=0)
    ax.set_ylabel("D50 (mm)")
    ax.set_title("Fig. 7  Median fragment size D50: mesh ensemble")
    ax.legend(handles=handles, fontsize="small", loc="best")
    return fig


def fig_degrees_bands(ens):
    """Fig. 10 over the ensemble: final D_f and D_d (%)."""
    fig, ax = _new_figure()
    handles = _bands(ax, ens, [("fracture_degree", "$D_f$", "o", "-"), ("damage_degree", "$D_d$", "^", "--")], 100.0)
    ax.set_ylim(bottom=0)
    ax.set_ylabel("Final degree (%)")
    ax.set_title("Fig. 10  Fracture and damage degree: mesh ensemble")
    ax.legend(handles=handles, fontsize="x-small", loc="lower right")
    return fig


def fig_damage_factors_bands(ens):
    """Fig. 11 over the ensemble: F_AT and F_AC."""
    fig, ax = _new_figure()
    handles = _bands(
        ax, ens, [("mean_tensile_damage", "$F_{AT}$", "o", "-"), ("mean_shear_damage", "$F_{AC}$", "s", "--")], 1.0
    )
    ax.set_ylim(bottom=0)
    ax.set_ylabel("Mean damage factor (1)")
    ax.set_title("Fig. 11  Mean damage factors: mesh ensemble")
    ax.legend(handles=handles, fontsize="x-small", loc="lower right")
    return fig


def make_ensemble_figures(ensemble_path, outdir):
    """Figs. 7, 10, 11 with ensemble bands from an ensemble dataset (cdem.studies.ensemble)."""
    from cdem.io import open_cdem_dataset

    ens = open_cdem_dataset(ensemble_path, "ensemble")
    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    builders = {
        "fig07_d50": fig_d50_bands,
        "fig10_degrees_vs_velocity": fig_degrees_bands,
        "fig11_damage_factors": fig_damage_factors_bands,
    }
    written = []
    for name in ENSEMBLE_FIGURE_NAMES:
        written += _save(builders[name](ens), outdir, name)
    return written


#: Panels of the model-study figure: (quantity, label, scale).
_MODEL_PANELS = (
    ("d50", "D50 (mm)", 1e3),
    ("fracture_degree", "fracture degree $D_f$ (%)", 100.0),
    ("damage_degree", "damage degree $D_d$ (%)", 100.0),
    ("friction_energy_fraction", "friction energy / $E_0$ (%)", 100.0),
    ("damping_energy_fraction", "damping energy / $E_0$ (%)", 100.0),
    ("spring_fracture_energy_fraction", "fracture energy / $E_0$ (%)", 100.0),
    ("kinetic_energy_fraction", "kinetic energy / $E_0$ (%)", 100.0),
    ("wall_friction_energy_fraction", "wall friction / $E_0$ (%)", 100.0),
)


def fig_model_study(ms):
    """Each variant's value per mesh (points) and mean, against the baseline's ensemble band."""
    panels = [p for p in _MODEL_PANELS if p[0] in ms]
    ncols = 4
    nrows = math.ceil(len(panels) / ncols)
    fig, axes = _new_figure(width=13.0, height=2.9 * nrows + 0.6, nrows=nrows, ncols=ncols, squeeze=False)
    variants = [str(v) for v in ms["variant"].values]
    x = np.arange(len(variants))
    for ax, (name, label, scale) in zip(axes.ravel(), panels):
        vals = np.asarray(ms[name].values, float) * scale
        if f"{name}_ensemble_mean" in ms:
            m = float(ms[f"{name}_ensemble_mean"].values) * scale
            sd = float(ms[f"{name}_ensemble_std"].values) * scale
            ax.axhspan(m - sd, m + sd, color="tab:blue", alpha=0.18, linewidth=0)
            ax.axhline(m, color="tab:blue", linewidth=0.8)
        for i in range(len(variants)):
            y = vals[i]
            ax.scatter(np.full(y.shape, x[i]), y, s=14, color="0.35", alpha=0.7, zorder=3)
            ax.plot([x[i] - 0.25, x[i] + 0.25], [np.nanmean(y)] * 2, color="tab:red", linewidth=2, zorder=4)
        ax.set_xticks(x, variants, rotation=35, ha="right", fontsize="small")
        ax.set_title(label, fontsize="medium")
        ax.grid(True, axis="y", alpha=0.3)
    for ax in axes.ravel()[len(panels) :]:
        ax.set_visible(False)
    v = ms.attrs.get("impact_velocity", float("nan"))
    n = ms.attrs.get("ensemble_members", "?")
    fig.suptitle(
        f"Model study at {float(v):g} m/s: points = meshes, red = mean over meshes, "
        f"blue band = ensemble mean $\\pm$ std of the baseline ({n} meshes)",
        fontsize="medium",
    )
    return fig


def make_model_study_figures(model_study_path, outdir):
    """The model-study figure (PNG and PDF) from the dataset of cdem.studies.model_study.build_model_study."""
    import xarray as xr

    ms = xr.load_dataset(model_study_path)
    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    return _save(fig_model_study(ms), outdir, MODEL_STUDY_FIGURE_NAMES[0])


#: Figures of each oblique-impact angle against the normal case (``snakemake oblique``).
OBLIQUE_FIGURE_NAMES = ("fig07_d50", "fig12_energy")

_OBLIQUE_COLORS = ("tab:blue", "tab:red")


def _angle_of(ds):
    return float(ds["impact_angle"].values) if "impact_angle" in ds else 0.0


def fig_d50_oblique(normal, oblique):
    """Fig. 7 of an oblique series: D50 (mm) vs impact velocity (the speed), normal
    impact and the oblique angle side by side (summary datasets), paper markers."""
    fig, ax = _new_figure()
    handles = []
    for color, ds in zip(_OBLIQUE_COLORS, (normal, oblique)):
        label = f"{_angle_of(ds):g}° from the normal"
        for name, marker, style, what in (("d50", "o", "-", "D50"), ("d50_sieve", "s", "--", "D50 sieve size")):
            if name not in ds:
                continue
            x, y = _finite(ds["impact_velocity"].values, np.asarray(ds[name].values, float) * 1e3)
            (line,) = ax.plot(x, y, color=color, marker=marker, linestyle=style, markeredgecolor="0.2")
            line.set_label(f"{what}, {label}")
            handles.append(line)
    pv = np.asarray(normal["paper_d50"].values, float) * 1e3 if "paper_d50" in normal else np.array([])
    keep = np.isfinite(pv)
    if keep.any():
        (paper,) = ax.plot(normal["impact_velocity"].values[keep], pv[keep], color="white", **_paper("*"))
        paper.set_label(f"{PAPER_LABEL} (normal impact)")
        handles.append(paper)
    ax.set_ylim(bottom=0)
    ax.set_xlabel("Impact speed (m/s)")
    ax.set_ylabel("D50 (mm)")
    ax.grid(True, alpha=0.3)
    ax.set_title(f"Fig. 7  D50: impact {_angle_of(oblique):g}° from the normal against normal impact")
    ax.legend(handles=handles, fontsize="small", loc="best")
    return fig


def fig_energy_oblique(normal_runs, oblique_runs):
    """Fig. 12 of an oblique series: energies / E0 vs time, one panel per impact speed;
    the oblique runs solid, the normal runs at the same speed dashed (run datasets)."""
    from .figures import _ENERGY_STYLES, _by_velocity

    normal = {round(float(ds["impact_velocity"].values), 6): ds for ds in normal_runs}
    runs = _by_velocity(oblique_runs)
    ncols = min(3, max(len(runs), 1))
    nrows = math.ceil(max(len(runs), 1) / ncols)
    fig, axes = _new_figure(
        width=4.0 * ncols, height=3.1 * nrows + 1.2, nrows=nrows, ncols=ncols, sharex=True, sharey=True, squeeze=False
    )
    flat = axes.ravel()
    angle = _angle_of(runs[0]) if runs else 0.0
    for ax, ds in zip(flat, runs):
        v = float(ds["impact_velocity"].values)
        for run, style, width in ((ds, "-", 1.4), (normal.get(round(v, 6)), "--", 0.9)):
            if run is None:
                continue
            e0 = float(run["initial_kinetic_energy"].values)
            t = run["time"].values * 1e6
            for name, label, color, _ in _ENERGY_STYLES:
                if name in run and name != "kinetic_energy_block":
                    ax.plot(t, run[name].values / e0, color=color, linestyle=style, linewidth=width, label=label)
        ax.set_title(f"{v:g} m/s")
        ax.axhline(0.0, color="0.7", linewidth=0.6)
        ax.grid(True, alpha=0.3)
    for k, ax in enumerate(flat):  # empty panels hidden; time on the bottom row, energy on the left column
        ax.set_visible(k < len(runs))
        ax.set_xlabel("Time (µs)" if k >= len(flat) - ncols else "")
        ax.set_ylabel("Energy / $E_0$ (1)" if k % ncols == 0 else "")
    if runs:
        from matplotlib.lines import Line2D

        handles, labels = flat[0].get_legend_handles_labels()
        seen = {}
        for h, lab in zip(handles, labels):
            seen.setdefault(lab, h)
        extra = [
            Line2D([], [], color="0.3", linestyle="-", label=f"{angle:g}° from the normal"),
            Line2D([], [], color="0.3", linestyle="--", linewidth=0.9, label="normal impact (0°)"),
        ]
        fig.legend(
            [*seen.values(), *extra],
            [*seen, *(h.get_label() for h in extra)],
            loc="outside lower center",
            ncol=5,
            fontsize="small",
        )
    fig.suptitle(
        f"Fig. 12  Energy histories / $E_0$: impact {angle:g}° from the normal (solid) against normal impact (dashed)"
    )
    return fig


def make_oblique_figures(normal_summary, oblique_summary, normal_runs, oblique_runs, outdir):
    """Figs. 7 and 12 of one oblique angle against the normal case (OBLIQUE_FIGURE_NAMES,
    PNG and PDF in ``outdir``), from the two summaries and the two sets of run files."""
    from cdem.io import open_cdem_dataset

    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    normal = open_cdem_dataset(normal_summary, "summary")
    oblique = open_cdem_dataset(oblique_summary, "summary")
    n_runs = [open_cdem_dataset(p, "run") for p in normal_runs]
    o_runs = [open_cdem_dataset(p, "run") for p in oblique_runs]
    written = _save(fig_d50_oblique(normal, oblique), outdir, "fig07_d50")
    written += _save(fig_energy_oblique(n_runs, o_runs), outdir, "fig12_energy")
    return written
