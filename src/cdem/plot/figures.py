"""Figs. 6-12 of the study (MODEL.md section 7) and the breakage-index figure, drawn
from the datasets alone.

:func:`make_figures` reads the summary, run and fragments datasets written by
``cdem summary``, ``cdem run`` and ``cdem fragments`` and writes each figure as
PNG (150 dpi) and PDF into one directory; it never reruns physics.

Conventions shared by all figures: one colour per impact velocity, from a fixed
mapping of 25-150 m/s onto a colormap (:func:`velocity_color`), so a velocity
has the same colour everywhere; the paper's numbers (Liu et al. 2022, MODEL.md
section 6, stored as ``paper_*`` in the summary) are drawn as star/diamond
markers labelled "Liu et al. 2022" beside ours; sizes in mm, times in µs.

matplotlib is imported inside the functions (Agg canvas, no pyplot state), so
importing this module is cheap (the workflow imports it for FIGURE_NAMES).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from cdem.paper import PAPER_DURATION
from cdem.variables import ENERGY_LABELS, ENERGY_NAMES

#: The paper's figures (Figs. 6-12), output base names in order.
PAPER_FIGURE_NAMES = (
    "fig06_grading",
    "fig07_d50",
    "fig08_fracture_degree",
    "fig09_damage_degree",
    "fig10_degrees_vs_velocity",
    "fig11_damage_factors",
    "fig12_energy",
)
#: Figures the paper does not have: the JKMRC breakage index (docs/breakage.md).
EXTRA_FIGURE_NAMES = ("t10_breakage_index",)
#: Output base names, in order (the workflow's targets are NAME.png and NAME.pdf).
FIGURE_NAMES = PAPER_FIGURE_NAMES + EXTRA_FIGURE_NAMES
FORMATS = ("png", "pdf")
DPI = 150
PAPER_LABEL = "Liu et al. 2022"
PAPER_DURATION_US = 1e6 * PAPER_DURATION  # the paper's simulated time, at which it reports its final values

#: The velocity range the colours span (m/s); velocities outside take the end colours.
VELOCITY_RANGE = (25.0, 150.0)
_CMAP = "plasma"
_CMAP_SPAN = (0.0, 0.85)  # skip plasma's pale yellow end (poor contrast on white)

# Paper marker styles (ours: filled circles/triangles/squares on lines).
_PAPER_STYLE = dict(markeredgecolor="black", markeredgewidth=1.0, linestyle="none", zorder=5)
_PAPER_SIZES = {"*": 14, "D": 8}  # similar visual weight
_PAPER_MARKERS = ("*", "D")  # first and second quantity of a figure

# Energy histories of Fig. 12: (variable, label, colour, line style).
# colour and line style of each energy history (names and legend labels: cdem.variables)
_ENERGY_LINES = {
    "kinetic_energy": ("tab:blue", "-"),
    "kinetic_energy_block": ("tab:blue", ":"),
    "element_strain_energy": ("tab:orange", "-"),
    "spring_strain_energy": ("tab:green", "-"),
    "spring_fracture_energy": ("tab:red", "-"),
    "friction_energy": ("tab:purple", "-"),
    "damping_energy": ("tab:brown", "-"),
    "wall_strain_energy": ("tab:pink", "-"),
    "wall_friction_energy": ("tab:olive", "-"),
}
_ENERGY_STYLES = tuple((name, ENERGY_LABELS[name], *_ENERGY_LINES[name]) for name in ENERGY_NAMES)

# The paper's three stages (MODEL.md section 6), in µs.
_STAGES = ((0.0, 5.0, "I"), (5.0, 20.0, "II"), (20.0, None, "III"))
_STAGES_LABEL = "paper's stages: I contact, II damage\nand breaking, III fragments flying"


def velocity_color(velocity):
    """RGBA colour of an impact velocity (m/s): a fixed position on the colormap."""
    import matplotlib

    lo, hi = VELOCITY_RANGE
    t = min(max((float(velocity) - lo) / (hi - lo), 0.0), 1.0)
    a, b = _CMAP_SPAN
    return matplotlib.colormaps[_CMAP](a + (b - a) * t)


def _vlabel(velocity):
    return f"{float(velocity):g} m/s"


def _new_figure(width=6.4, height=4.6, **subplots):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(**subplots)
    return fig, axes


def _save(fig, outdir, name):
    """Write `fig` as NAME.png and NAME.pdf in `outdir`, each via a temporary file + rename."""
    from cdem.io import atomic_output

    written = []
    for ext in FORMATS:
        path = Path(outdir) / f"{name}.{ext}"
        metadata = {"CreationDate": None} if ext == "pdf" else None  # reproducible PDFs
        with atomic_output(path) as tmp:
            fig.savefig(tmp, format=ext, dpi=DPI, metadata=metadata)
        written.append(path)
    return written


def _paper(marker):
    """Line2D style of a paper marker."""
    return dict(marker=marker, markersize=_PAPER_SIZES.get(marker, 10), **_PAPER_STYLE)


def _paper_handle(marker, label):
    from matplotlib.lines import Line2D

    return Line2D([], [], color="white", label=label, **_paper(marker))


def _series_handle(marker, linestyle, label):
    from matplotlib.lines import Line2D

    return Line2D([], [], marker=marker, linestyle=linestyle, color="0.3", markerfacecolor="0.5", label=label)


def _by_velocity(datasets):
    return sorted(datasets, key=lambda ds: float(ds["impact_velocity"].values))


def _finite(x, y):
    x, y = np.asarray(x, float), np.asarray(y, float)
    keep = np.isfinite(x) & np.isfinite(y)
    return x[keep], y[keep]


# ---------------------------------------------------------------------------
# The figures
# ---------------------------------------------------------------------------
def _grading_staircase(ds):
    """(size mm, passing %) of a fragments dataset's grading curve (positive sizes, finite passing)."""
    size = np.asarray(ds["grading_size"].values, float) * 1e3
    passing = np.asarray(ds["grading_passing"].values, float) * 100
    keep = np.isfinite(size) & np.isfinite(passing) & (size > 0)
    return size[keep], passing[keep]


#: How far (a factor on the size) the grading curve's 0 % and 100 % levels are drawn
#: beyond the smallest and the largest fragment.
_GRADING_TAIL = math.sqrt(2.0)


def grading_step_xy(size, passing):
    """The vertices (x, y) of a grading curve drawn as the step function it is.

    The cumulative mass passing is right-continuous: 0 below the smallest size,
    passing[k] on [size[k], size[k+1]), 100 % from the largest size on. With
    matplotlib's ``drawstyle="steps-post"`` the vertices are the sizes, preceded by
    the smallest size / _GRADING_TAIL at 0 % and followed by the largest size *
    _GRADING_TAIL at the last passing, so each fragment is a vertical riser at its
    size whose height is its mass share.
    """
    size = np.asarray(size, float)
    passing = np.asarray(passing, float)
    if size.size == 0:
        return size, passing
    x = np.concatenate([[size[0] / _GRADING_TAIL], size, [size[-1] * _GRADING_TAIL]])
    y = np.concatenate([[0.0], passing, [passing[-1]]])
    return x, y


def fig_grading(summary, fragments):
    """Fig. 6: grading curves, mass passing (%) vs equivalent diameter (mm, log).

    Each curve is the empirical mass distribution drawn as the step function it is
    (:func:`grading_step_xy`): flat between fragment sizes, a vertical riser at each
    size as high as that size's share of the mass. An open circle on the 50 % line
    marks our D50 (cdem.post.fragments.d50): the size whose riser crosses 50 %.
    """
    fig, ax = _new_figure()
    for ds in _by_velocity(fragments):
        v = float(ds["impact_velocity"].values)
        color = velocity_color(v)
        size, passing = _grading_staircase(ds)
        if size.size:
            x, y = grading_step_xy(size, passing)
            ax.plot(x, y, drawstyle="steps-post", color=color, linewidth=1.3, label=_vlabel(v))
        if "d50" in ds and np.isfinite(float(ds["d50"].values)) and float(ds["d50"].values) > 0:
            ax.plot(
                [float(ds["d50"].values) * 1e3],
                [50.0],
                marker="o",
                markersize=6,
                markerfacecolor="white",
                markeredgecolor=color,
                markeredgewidth=1.5,
                linestyle="none",
                zorder=4,
            )
    ax.axhline(50.0, color="0.6", linestyle=":", linewidth=1)
    ax.text(0.01, 50.0, " D50", transform=ax.get_yaxis_transform(), va="bottom", color="0.4")
    handles, labels = ax.get_legend_handles_labels()
    from matplotlib.lines import Line2D

    handles.append(
        Line2D(
            [],
            [],
            marker="o",
            markerfacecolor="white",
            markeredgecolor="0.3",
            linestyle="none",
            label="D50 (ours): the size whose step crosses 50 %",
        )
    )
    if "paper_d50" in summary:
        for v, d in zip(summary["impact_velocity"].values, summary["paper_d50"].values):
            if np.isfinite(d):
                ax.plot([d * 1e3], [50.0], color=velocity_color(v), **_paper("*"))
        handles.append(_paper_handle("*", f"{PAPER_LABEL}, D50"))
    ax.set_xscale("log")
    ax.set_ylim(0, 102)
    ax.set_xlabel("Equivalent diameter (mm)")
    ax.set_ylabel("Mass passing (%)")
    ax.set_title("Fig. 6  Grading curves (empirical mass distribution)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(handles=handles, loc="upper left", fontsize="small")
    return fig


def _vs_velocity(ax, summary, series, scale, paper=True):
    """Plot summary variables vs velocity: ours as coloured markers on grey lines, paper stars."""
    velocities = summary["impact_velocity"].values
    colors = [velocity_color(v) for v in velocities]
    handles = []
    for k, (name, label, marker, linestyle) in enumerate(series):
        x, y = _finite(velocities, summary[name].values * scale)
        ax.plot(x, y, color="0.5", linestyle=linestyle, zorder=2)
        keep = np.isfinite(np.asarray(summary[name].values, float))
        ax.scatter(x, y, c=[c for c, ok in zip(colors, keep) if ok], marker=marker, s=50, edgecolors="0.2", zorder=3)
        handles.append(_series_handle(marker, linestyle, label))
        pname = f"paper_{name}"
        if paper and pname in summary:
            pmarker = _PAPER_MARKERS[k % len(_PAPER_MARKERS)]
            pv = np.asarray(summary[pname].values, float) * scale
            for v, p in zip(velocities, pv):
                if np.isfinite(p):
                    ax.plot([v], [p], color=velocity_color(v), **_paper(pmarker))
            if np.isfinite(pv).any():
                handles.append(_paper_handle(pmarker, f"{PAPER_LABEL}, {label}"))
    ax.set_xlabel("Impact velocity (m/s)")
    ax.grid(True, alpha=0.3)
    return handles


def fig_d50(summary):
    """Fig. 7: D50 (mm) vs impact velocity."""
    fig, ax = _new_figure()
    handles = _vs_velocity(ax, summary, [("d50", "D50 (equivalent diameter)", "o", "-")], 1e3)
    if "d50_sieve" in summary:
        handles += _vs_velocity(ax, summary, [("d50_sieve", "D50 (sieve size)", "s", "--")], 1e3, paper=False)
    if "d50_lab" in summary and np.isfinite(np.asarray(summary["d50_lab"].values, float)).any():
        handles += _vs_velocity(
            ax, summary, [("d50_lab", "D50, sieve analysis (√2 series, sieve size)", "^", ":")], 1e3, paper=False
        )
    ax.set_ylim(bottom=0)
    ax.set_ylabel("D50 (mm)")
    ax.set_title("Fig. 7  Median fragment size D50")
    ax.legend(handles=handles, fontsize="small", loc="best")
    return fig


def _stages(ax, t_end_us):
    """Shade and number the paper's three stages where the runs reach them.

    Returns a legend handle explaining the numbers (None if no stage is drawn).
    """
    from matplotlib.patches import Patch

    drawn = False
    for k, (a, b, label) in enumerate(_STAGES):
        if a >= t_end_us:
            break
        b = t_end_us if b is None else min(b, t_end_us)
        if k % 2 == 0:
            ax.axvspan(a, b, color="0.93", zorder=0)
        ax.text(
            (a + b) / 2,
            0.985,
            label,
            transform=ax.get_xaxis_transform(),
            ha="center",
            va="top",
            fontsize="x-small",
            color="0.4",
        )
        drawn = True
    return Patch(facecolor="0.93", edgecolor="none", label=_STAGES_LABEL) if drawn else None


def fig_degree_history(summary, runs, name, title, ylabel):
    """Figs. 8-9: a degree (%) vs time (µs), one curve per velocity; paper finals as stars."""
    fig, ax = _new_figure(width=8.4)
    t_end = 0.0
    for ds in _by_velocity(runs):
        v = float(ds["impact_velocity"].values)
        t, y = _finite(ds["time"].values * 1e6, ds[name].values * 100)
        ax.plot(t, y, color=velocity_color(v), label=_vlabel(v))
        if t.size:
            t_end = max(t_end, float(t[-1]))
    handles, _ = ax.get_legend_handles_labels()
    pname = f"paper_{name}"
    if pname in summary and t_end > 0:
        # The paper's values are at the end of its runs, 150.67 us; drawn at our end
        # time if ours are shorter (the legend says which time they belong to).
        pv = np.asarray(summary[pname].values, float) * 100
        for v, p in zip(summary["impact_velocity"].values, pv):
            if np.isfinite(p):
                ax.plot([min(t_end, PAPER_DURATION_US)], [p], color=velocity_color(v), clip_on=False, **_paper("*"))
        if np.isfinite(pv).any():
            handles.append(_paper_handle("*", f"{PAPER_LABEL}, at {PAPER_DURATION_US:g} µs"))
    stages = _stages(ax, t_end)
    if stages is not None:
        handles.append(stages)
    ax.set_xlim(0, t_end if t_end > 0 else None)
    ax.set_ylim(bottom=0)
    ax.set_xlabel("Time (µs)")
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(True, alpha=0.3)
    fig.legend(handles=handles, fontsize="small", loc="outside right upper")
    return fig


def fig_degrees_vs_velocity(summary):
    """Fig. 10: final fracture and damage degree (%) vs impact velocity."""
    fig, ax = _new_figure()
    handles = _vs_velocity(
        ax,
        summary,
        [
            ("fracture_degree", "fracture degree $D_f$", "o", "-"),
            ("damage_degree", "damage degree $D_d$", "^", "--"),
        ],
        100.0,
    )
    ax.set_ylim(bottom=0)
    ax.set_ylabel("Final degree (%)")
    ax.set_title("Fig. 10  Fracture and damage degree")
    ax.legend(handles=handles, fontsize="small", loc="best")
    return fig


def fig_damage_factors(summary):
    """Fig. 11: mean tensile and shear damage factors F_AT, F_AC vs impact velocity.

    F_AT, F_AC: plain means over the fragments with an interior interface (eqs. 18-21,
    cdem.post.fragments); their mass-weighted means beside them where the summary has them.
    """
    fig, ax = _new_figure()
    handles = _vs_velocity(
        ax,
        summary,
        [
            ("mean_tensile_damage", "tensile $F_{AT}$", "o", "-"),
            ("mean_shear_damage", "shear $F_{AC}$", "s", "--"),
        ],
        1.0,
    )
    weighted = [
        (name, label, marker, ":")
        for name, label, marker in (
            ("mean_tensile_damage_mass_weighted", "tensile, mass-weighted", "v"),
            ("mean_shear_damage_mass_weighted", "shear, mass-weighted", "D"),
        )
        if name in summary and np.isfinite(np.asarray(summary[name].values, float)).any()
    ]
    if weighted:
        handles += _vs_velocity(ax, summary, weighted, 1.0, paper=False)
    ax.set_ylim(bottom=0)
    ax.set_ylabel("Mean damage factor (1)")
    ax.set_title("Fig. 11  Mean damage factors of the fragments")
    ax.legend(handles=handles, fontsize="small", loc="best")
    return fig


def fig_energy(runs):
    """Fig. 12: energies / E0 vs time (µs), one panel per velocity, residual included."""
    runs = _by_velocity(runs)
    n = max(len(runs), 1)
    ncols = min(3, n)
    nrows = math.ceil(n / ncols)
    fig, axes = _new_figure(
        width=4.0 * ncols, height=3.1 * nrows + 1.0, nrows=nrows, ncols=ncols, sharex=True, sharey=True, squeeze=False
    )
    flat = axes.ravel()
    for ax, ds in zip(flat, runs):
        v = float(ds["impact_velocity"].values)
        e0 = float(ds["initial_kinetic_energy"].values)
        t = ds["time"].values * 1e6
        for name, label, color, style in _ENERGY_STYLES:
            if name in ds:
                ax.plot(t, ds[name].values / e0, color=color, linestyle=style, label=label)
        if "energy_residual" in ds:
            ax.plot(
                t, ds["energy_residual"].values / e0, color="black", linestyle="--", linewidth=1.0, label="residual"
            )
        ax.set_title(_vlabel(v), color=velocity_color(v), fontweight="bold")
        for side in ax.spines.values():
            side.set_edgecolor(velocity_color(v))
        ax.axhline(0.0, color="0.7", linewidth=0.6)
        ax.grid(True, alpha=0.3)
    for ax in flat[len(runs) :]:
        ax.set_visible(False)
    for ax in axes[-1]:
        ax.set_xlabel("Time (µs)")
    for ax in axes[:, 0]:
        ax.set_ylabel("Energy / $E_0$ (1)")
    if runs:
        handles, labels = flat[0].get_legend_handles_labels()
        fig.legend(handles, labels, loc="outside lower center", ncol=5, fontsize="small")
    fig.suptitle("Fig. 12  Energy histories normalised by the initial kinetic energy $E_0$")
    return fig


# markers of the t_n family (Fig. t10), one per n; their lines in shades of grey
_T_FAMILY_MARKERS = {2: "o", 4: "s", 25: "^", 50: "v", 75: "D"}


def _fit_label(summary):
    """Legend label of the t10 fit, or None where the summary has no fit."""
    if "t10_fit_status" not in summary or str(summary["t10_fit_status"].values) != "ok":
        return None
    a, b = float(summary["t10_fit_A"].values), float(summary["t10_fit_b"].values)
    sa, sb = float(summary["t10_fit_A_standard_error"].values), float(summary["t10_fit_b_standard_error"].values)
    return f"fit $t_{{10}} = A\\,(1 - e^{{-b E_{{cs}}}})$\nA = {a:.3g} ± {sa:.2g} %, b = {b:.3g} ± {sb:.2g} t/kWh"


def fig_breakage_index(summary):
    """JKMRC breakage index (not in the paper; docs/breakage.md), two panels.

    Left: t10 (%) against the specific comminution energy E_cs (kWh/t), one marker
    per velocity in its colour, and the fit t10 = A (1 - exp(-b E_cs)) with A, b and
    their standard errors in the legend (or the reason there is no fit). Right: the
    t-family, t_n against t10 for n = 2, 4, 25, 50, 75 (one marker shape per n,
    marker faces in the velocity colours), with t10 itself as the diagonal.
    """
    import textwrap

    from matplotlib.lines import Line2D

    fig, (ax, bx) = _new_figure(width=11.0, height=4.8, ncols=2)
    velocities = np.asarray(summary["impact_velocity"].values, float)
    e_cs = np.asarray(summary["specific_comminution_energy"].values, float)
    t10 = np.asarray(summary["t10"].values, float)
    for v, e, t in zip(velocities, e_cs, t10):
        if np.isfinite(e) and np.isfinite(t):
            ax.plot(
                [e],
                [t],
                marker="o",
                markersize=8,
                color=velocity_color(v),
                markeredgecolor="0.2",
                linestyle="none",
                label=_vlabel(v),
                zorder=3,
            )
    label = _fit_label(summary)
    e_max = float(np.nanmax(e_cs)) if np.isfinite(e_cs).any() else 1.0
    if label is not None:
        from cdem.post.summary import t10_model

        grid = np.linspace(0.0, 1.1 * e_max, 200)
        a, b = float(summary["t10_fit_A"].values), float(summary["t10_fit_b"].values)
        ax.plot(grid, t10_model(grid, a, b), color="0.2", linestyle="-", linewidth=1.2, label=label, zorder=2)
    elif "t10_fit_status" in summary:
        status = textwrap.fill(f"no fit: {summary['t10_fit_status'].values}", 48)
        ax.text(
            0.03,
            0.97,
            status,
            transform=ax.transAxes,
            va="top",
            ha="left",
            fontsize="x-small",
            color="0.3",
            bbox=dict(facecolor="white", edgecolor="0.7", alpha=0.9),
        )
    ax.set_xlim(0.0, 1.1 * e_max)
    ax.set_ylim(0.0, max(ax.get_ylim()[1], 1.0))  # at least 0-1 % where nothing breaks
    ax.set_xlabel("Specific comminution energy $E_{cs} = v^2/2$ (kWh/t)")
    ax.set_ylabel("$t_{10}$: mass passing 1/10 of the initial size (%)")
    ax.set_title("$t_{10}$ against specific energy", fontsize=11)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize="small", loc="lower right")

    t_n = summary["breakage_index"]
    ns = [int(n) for n in summary["breakage_n"].values]
    order = np.argsort(np.where(np.isfinite(t10), t10, np.inf), kind="stable")
    handles = []
    greys = np.linspace(0.15, 0.6, max(len(ns) - 1, 1))
    k = 0
    for n in ns:
        if n == 10:
            continue
        y = np.asarray(t_n.sel(breakage_n=n).values, float)
        x_line, y_line = _finite(t10[order], y[order])
        marker = _T_FAMILY_MARKERS.get(n, "o")
        shade = str(greys[k])
        k += 1
        bx.plot(x_line, y_line, color=shade, linewidth=1.0, zorder=2)
        for v, xv, yv in zip(velocities, t10, y):
            if np.isfinite(xv) and np.isfinite(yv):
                bx.plot(
                    [xv],
                    [yv],
                    marker=marker,
                    markersize=6,
                    color=velocity_color(v),
                    markeredgecolor=shade,
                    linestyle="none",
                    zorder=3,
                )
        handles.append(Line2D([], [], color=shade, marker=marker, markerfacecolor="white", label=f"$t_{{{n}}}$"))
    top = 1.1 * max(float(np.nanmax(t10)) if np.isfinite(t10).any() else 0.0, 1.0)  # at least 0-1.1 %
    bx.plot([0.0, top], [0.0, top], color="0.7", linestyle="--", linewidth=1.0)
    handles.append(Line2D([], [], color="0.7", linestyle="--", label="$t_{10}$ (diagonal)"))
    bx.set_xlim(0.0, top)
    bx.set_ylim(0.0, 102.0)
    bx.set_xlabel("$t_{10}$ (%)")
    bx.set_ylabel("$t_n$: mass passing 1/n of the initial size (%)")
    bx.set_title("$t$-family: $t_n$ against $t_{10}$ (marker colour: velocity)", fontsize=11)
    bx.grid(True, alpha=0.3)
    bx.legend(handles=handles, fontsize="small", loc="upper left")
    fig.suptitle("JKMRC breakage index (sieve-like size, initial size = sphere diameter; not in the paper)")
    return fig


def make_figures(summary_path, run_paths, fragment_paths, outdir):
    """Draw Figs. 6-12 and the breakage-index figure from the datasets and write NAME.png
    and NAME.pdf to `outdir`.

    Returns the list of paths written (in FIGURE_NAMES order, PNG before PDF).
    Raises cdem.io.CdemInputError naming a file that is missing or of the wrong kind.
    """
    from cdem.io import open_cdem_dataset

    summary = open_cdem_dataset(summary_path, "summary")
    runs = [open_cdem_dataset(p, "run") for p in run_paths]
    fragments = [open_cdem_dataset(p, "fragments") for p in fragment_paths]
    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)

    builders = {
        "fig06_grading": lambda: fig_grading(summary, fragments),
        "fig07_d50": lambda: fig_d50(summary),
        "fig08_fracture_degree": lambda: fig_degree_history(
            summary, runs, "fracture_degree", "Fig. 8  Fracture degree $D_f$", "Fracture degree $D_f$ (%)"
        ),
        "fig09_damage_degree": lambda: fig_degree_history(
            summary, runs, "damage_degree", "Fig. 9  Damage degree $D_d$", "Damage degree $D_d$ (%)"
        ),
        "fig10_degrees_vs_velocity": lambda: fig_degrees_vs_velocity(summary),
        "fig11_damage_factors": lambda: fig_damage_factors(summary),
        "fig12_energy": lambda: fig_energy(runs),
        "t10_breakage_index": lambda: fig_breakage_index(summary),
    }
    written = []
    for name in FIGURE_NAMES:
        fig = builders[name]()
        written += _save(fig, outdir, name)
    return written


# ---------------------------------------------------------------------------
# Ensemble bands (Figs. 7, 10, 11 over a mesh ensemble) and the model study
# ---------------------------------------------------------------------------
