"""Figures of the breakage-probability study (cdem.studies.breakage, docs/breakage.md).

``master_curve``: P_B against f_Mat · x · k · (W_m,kin − W_m,min) for every size with
each size's own fit, and the curve 1 − exp(−z) on which the sizes collapse if the
Vogel–Peukert form holds; ``probability``: P_B against W_m,kin per size, the points with
their Clopper–Pearson intervals and each fitted curve.  One colour per diameter in both;
the mesh check's finer resolution in the same colour, open markers and dashed.
"""

from __future__ import annotations

import numpy as np

FIGURE_NAMES = ("master_curve", "probability")
_COARSE = "coarse"


def _colours(diameters):
    import matplotlib.pyplot as plt

    cmap = plt.get_cmap("viridis")
    ds = sorted(set(float(d) for d in diameters))
    return {d: cmap(0.1 + 0.75 * i / max(len(ds) - 1, 1)) for i, d in enumerate(ds)}


def _series(prob, fit_table):
    """(resolution, diameter, points, fit row) per fitted series, coarse first."""
    out = []
    for _, f in fit_table.sort_values(["resolution", "diameter"]).iterrows():
        p = prob[(prob.resolution == f.resolution) & np.isclose(prob.diameter, f.diameter)].sort_values("velocity")
        out.append((f.resolution, float(f.diameter), p, f))
    return sorted(out, key=lambda s: (s[0] != _COARSE, s[1]))


def _label(res, d, f):
    text = f"D = {1e3 * d:g} mm" + ("" if res == _COARSE else f" ({res} mesh)")
    if f.status == "ok":
        text += f": f_Mat = {f.f_mat:.3g} kg/(J m), W_m,min = {f.w_min:.3g} J/kg"
    else:
        text += " (fit not determined)"
    return text


def _points(ax, xs, p, res, d, f, colour):
    """The points of one series with their binomial intervals (open squares: not coarse)."""
    fine = res != _COARSE
    err = np.vstack([p.probability - p.probability_low, p.probability_high - p.probability])
    ax.errorbar(
        xs,
        p.probability,
        yerr=err,
        fmt="s" if fine else "o",
        color=colour,
        mfc="none" if fine else colour,
        capsize=2,
        label=_label(res, d, f),
    )


def _finish(fig, ax, title, paths):
    import matplotlib.pyplot as plt

    ax.set_ylabel(r"breakage probability $P_B$ (1)")
    ax.set_ylim(-0.03, 1.03)
    ax.legend(fontsize=7, loc="best", framealpha=0.8)
    ax.set_title(title, fontsize=9)
    fig.tight_layout()
    for path in paths:
        fig.savefig(path, dpi=150)
    plt.close(fig)


def make_breakage_figures(prob, fit_table, impacts, outputs):
    """Draw both figures; ``outputs``: {name: [paths]} (every format of each name)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    colours = _colours(fit_table.diameter)
    series = _series(prob, fit_table)

    fig, ax = plt.subplots(figsize=(6.4, 4.4))
    zmax = 0.0
    for res, d, p, f in series:
        if f.status != "ok":
            continue
        z = f.f_mat * d * impacts * np.maximum(p.specific_energy.to_numpy() - f.w_min, 0.0)
        zmax = max(zmax, float(z.max()))
        _points(ax, z, p, res, d, f, colours[d])
    zz = np.concatenate([[0.0], np.geomspace(1e-3, max(zmax, 3.0) * 1.05, 300)])
    ax.plot(zz, -np.expm1(-zz), "k-", lw=1.2, label=r"$P_B = 1 - \exp(-z)$")
    # sharp transitions give large f_Mat, so z spans decades: linear below 0.1, logarithmic above
    ax.set_xscale("symlog", linthresh=0.1, linscale=0.5)
    ax.set_xlim(left=-0.01)
    ax.set_xlabel(r"$z = f_\mathrm{Mat}\, x\, k\, (W_\mathrm{m,kin} - W_\mathrm{m,min})$ (1, linear below 0.1)")
    _finish(fig, ax, "Master curve: every size with its own fit", outputs["master_curve"])

    fig, ax = plt.subplots(figsize=(6.4, 4.4))
    wmax = float(prob.specific_energy.max()) if len(prob) else 1.0
    ww = np.linspace(0.0, wmax * 1.05, 400)
    for res, d, p, f in series:
        fine = res != _COARSE
        _points(ax, p.specific_energy, p, res, d, f, colours[d])
        if f.status == "ok":
            pb = -np.expm1(-f.f_mat * d * impacts * np.maximum(ww - f.w_min, 0.0))
            ax.plot(ww, pb, "--" if fine else "-", color=colours[d], lw=1.2)
    ax.set_xlabel(r"mass-specific impact energy $W_\mathrm{m,kin} = v^2/2$ (J/kg)")
    _finish(
        fig, ax, "Points: broken / runs with 95 % Clopper–Pearson intervals; lines: ML fits", outputs["probability"]
    )
