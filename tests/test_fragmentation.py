"""Verification on dynamic fragmentation (cdem.studies.fragmentation; pre-registered in
docs/mesh_objective.md): the homogeneous-rate peak, the expanding bar against the
cohesive-fragmentation results of Zhou, Molinari & Ramesh, the intact spring's
Mohr–Coulomb peak, and the study's config, records and table.
"""

import math
from pathlib import Path

import numpy as np
import pytest

from cdem.sim.solver import Parameters
from cdem.studies import fragmentation as fr

REPO = Path(__file__).resolve().parents[1]
#: the benchmarks' numerics (config/fragmentation.yaml, pinned): undamped, at the step of
#: 0.2.0 without mass scaling (a uniform bar would get the whole budget)
UNDAMPED = dict(local_damping=0.0, time_step_method="power", time_step_factor=0.9, mass_scaling_ratio=None)


@pytest.mark.parametrize("rate", [1e3, 1e4])
@pytest.mark.parametrize("measure", ["face", "principal"])
def test_the_homogeneous_rate_peak_is_eq5_at_the_prescribed_rate(measure, rate):
    """Eq. 5 driven by a block measure with ``max`` memory reaches σt0 (1 + ε̇)^(1/3) on the
    faces normal to a bar stretched at ε̇ (measured 1.012-1.014 at 10³ /s, the running
    maximum of the blocks' ringing in the undamped bar; 1.000 at 10⁴ /s); tolerance 2 %,
    the pre-registered criterion."""
    p = Parameters(**UNDAMPED, strain_rate_measure=measure, strain_rate_memory="max")
    r = fr.homogeneous_rate_peak(p, rate)
    assert r["law_peak"] == pytest.approx(12e6 * (1 + rate) ** (1 / 3), rel=1e-3)  # σt0 of config/config.yaml
    assert r["ratio"] == pytest.approx(1.0, abs=0.02)


@pytest.mark.parametrize("weibull", [None, 10.0])
def test_the_rate_independent_law_peaks_at_its_static_strength(weibull):
    """R0_no_rate, and R0 (Weibull strengths) against each face's own σt0 w."""
    p = Parameters(**UNDAMPED, rate_exponent_tensile=0.0, rate_exponent_shear=0.0, weibull_modulus=weibull)
    r = fr.homogeneous_rate_peak(p, 1e3)
    assert r["law_peak"] == p.tensile_strength
    assert r["ratio"] == pytest.approx(1.0, abs=0.02)  # measured 1.0001
    if weibull:  # the first face to soften is not at the configured strength
        assert abs(r["peak"] / p.tensile_strength - 1.0) > 0.02


def test_reference_sizes():
    """The normalisation and the three reference curves, by hand for the default material
    (E = 60 GPa, ρ = 3200 kg/m³, σt0 = 12 MPa, Gft = 100 J/m²)."""
    p = Parameters()
    s = fr.cohesive_scales(p)
    assert s["length"] == pytest.approx(60e9 * 100 / 12e6**2)  # 41.7 mm
    assert s["rate"] == pytest.approx(math.sqrt(60e9 / 3200) * 12e6 / (60e9 * s["length"]))  # 20.8 /s
    assert fr.zmr_mean_size(p, s["rate"]) == pytest.approx(s["length"] * 4.5 / 5.5)
    # the three-term form (Amendment 5) at eps-dot/eps-dot0 = 1 and 16 (16^(1/4) = 2, 16^(3/4) = 8)
    assert fr.zmr_three_term_size(p, s["rate"]) == pytest.approx(s["length"] * 4.5 / 7.17)
    assert fr.zmr_three_term_size(p, 16 * s["rate"]) == pytest.approx(s["length"] * 4.5 / (1 + 1.54 + 43.2))
    assert fr.grady_size(p, 1e3) == pytest.approx((24 * 100 / (3200 * 1e6)) ** (1 / 3))
    # Glenn & Chudnovsky tends to Grady at high rates and lies above ZMR everywhere here
    assert fr.glenn_chudnovsky_size(p, 1e6) == pytest.approx(fr.grady_size(p, 1e6), rel=0.01)
    for rate in (1e2, 1e3, 1e4, 1e5):
        assert fr.glenn_chudnovsky_size(p, rate) > fr.zmr_mean_size(p, rate)


def test_the_expanding_bar_of_a_rate_independent_law_fragments_at_the_cohesive_size():
    """Mott's problem with the rate-independent cohesive law (R0 without random
    strengths) at 10³ /s, h = s_ZMR/8: the central fragments' mean size against Zhou,
    Molinari & Ramesh's fit (measured −8.3 %; the registered ±25 %; at s_ZMR/4 every
    face breaks, 0.77 mm), and the booked
    fracture energy at least Gft per broken area (every broken spring dissipated Gft A_c,
    the softened unbroken ones more)."""
    p = Parameters(**UNDAMPED, rate_exponent_tensile=0.0, rate_exponent_shear=0.0)
    s = fr.zmr_mean_size(p, 1e3)
    r = fr.expanding_bar(p, 1e3, s / 8, 30 * s)
    assert r["n_fragments_central"] >= 5
    assert r["mean_size"] == pytest.approx(s, rel=0.25)
    assert r["mass_weighted_size"] >= r["mean_size"]
    assert r["energy_per_broken_area"] >= p.tensile_fracture_energy


@pytest.mark.parametrize("weibull", [{}, {"weibull_modulus": 10.0, "weibull_reference_area": 1e-6, "weibull_seed": 3}])
def test_the_intact_springs_mohr_coulomb_peak(weibull):
    """Under a compression F_n, an intact interface starts to soften in shear at
    F_n tan φ + c A (the friction term of the intact law, eqs. 3-4), rate effect off; with
    Weibull strengths (R0) at F_n tan φ + c0 w A, w the face's strength factor drawn
    independently here from the face's area and the seed's first uniform number."""
    import test_interface_law as il

    blocks, sim = il.two_blocks(rate_exponent_tensile=0.0, rate_exponent_shear=0.0, **weibull)
    p = sim.params
    area = blocks.face_area.sum()
    w = 1.0
    if weibull:  # one face: w = (A_ref/A)^(1/m) (-ln(1 - U))^(1/m)
        u = np.random.default_rng(3).random()
        w = (1e-6 / area) ** 0.1 * (-math.log(1.0 - u)) ** 0.1
        assert abs(w - 1.0) > 0.05  # a case that would notice a factor left out
    k_area = sim.k_normal.sum() / area
    u_n = 0.5 * p.cohesion / k_area  # a compression of half the cohesion, below any failure
    il.drive(sim, [0.0, 0.0, -1.0], 100, u_n / 100)
    f_n = sim.spring_force.sum(axis=1)[2]  # on B: pushed back up
    assert f_n == pytest.approx(0.5 * p.cohesion * area, rel=1e-9)
    expected = f_n * math.tan(math.radians(p.friction_angle)) + p.cohesion * w * area
    u_peak = expected / (sim.shear_ratio * k_area * area)
    n = 4000
    _, hist = il.drive(sim, [1.0, 0.0, 0.0], n, 2.0 * u_peak / n)
    assert sim.softening_c.all()
    peak = max(abs(h[0][0]) for h in hist)
    assert peak == pytest.approx(expected, rel=1e-3)  # the step's overshoot: 2 u_peak / 4000
    assert peak > (w + 0.2) * p.cohesion * area  # the friction term is there (tan φ F_n ≈ 0.42 c A)


def test_config_is_checked_against_its_schema(tmp_path):
    cfg = fr.load_fragmentation_config(REPO / "config" / "fragmentation.yaml")
    assert set(cfg["models"]) >= {"P", "P_paper", "R0_no_rate"}
    assert len(fr.points(cfg)) == len(cfg["models"]) * len(cfg["rates"]) * (1 + len(cfg["bar"]["cells_per_size"]))
    bad = tmp_path / "f.yaml"
    bad.write_text((REPO / "config" / "fragmentation.yaml").read_text().replace("tolerance: 0.02", "tolerance: 2"))
    with pytest.raises(fr.FragmentationInputError, match="homogeneous.tolerance"):
        fr.load_fragmentation_config(bad)
    bad.write_text((REPO / "config" / "fragmentation.yaml").read_text().replace("rates:", "ratez:"))
    with pytest.raises(fr.FragmentationInputError, match="ratez|rates"):
        fr.load_fragmentation_config(bad)


def test_records_table_and_verdicts(tmp_path):
    """Two models' records through the table: the verdict columns follow the registered
    rule (here on synthetic bar records whose sizes are known)."""
    cfg = fr.load_fragmentation_config(REPO / "config" / "fragmentation.yaml")
    paths = []
    for model, sizes in (("A", (1.0e-3, 1.01e-3, 1.02e-3)), ("B", (1.0e-3, 0.8e-3, 0.6e-3))):
        row = dict.fromkeys(fr.RECORD_COLUMNS, np.nan)
        row.update(model=model, benchmark="homogeneous", rate=1e3, cells_per_size=0, peak_ratio=1.01)
        paths.append(tmp_path / f"{model}_h.csv")
        fr.write_record(row, paths[-1])
        for cells, size in zip((4, 8, 16), sizes):
            row = dict.fromkeys(fr.RECORD_COLUMNS, np.nan)
            row.update(model=model, benchmark="bar", rate=1e3, cells_per_size=cells, mean_size=size)
            row.update(fracture_energy_density=1e5, zmr_size=1.0e-3, code_version="x")
            paths.append(tmp_path / f"{model}_{cells}.csv")
            fr.write_record(row, paths[-1])
    tab = fr.table(paths)
    v = fr.verdicts(tab, cfg).set_index("model")
    assert bool(v.loc["A", "objective"]) and bool(v.loc["A", "matches_reference"]) and bool(v.loc["A", "peak_ok"])
    assert not bool(v.loc["B", "objective"])  # 0.8 -> 0.6 mm: 25 % from h/2 to h/4
    # a rate-dependent law is judged against ZMR at its own peak (registered)
    v = fr.verdicts(tab, cfg, {("A", 1e3): 2.0e-3}).set_index("model")
    assert v.loc["A", "size_vs_reference"] == pytest.approx(1.02e-3 / 2.0e-3 - 1.0)
    assert not bool(v.loc["A", "matches_reference"])
    p = Parameters()
    assert fr.reference_size(p, 1e3) == pytest.approx(fr.zmr_mean_size(p, 1e3, strength=fr.law_peak(p, 1e3)))
    text = fr.markdown(tab, cfg)
    assert "## Verdicts" in text and "| A |" in text
    # both fits side by side: A's finest 1.02 mm against 1.0 (registered) and 2.0 mm (three-term)
    refs = {("A", 1e3): 1.0e-3, ("B", 1e3): 1.0e-3}
    check = fr.fit_check(tab, cfg, refs, {("A", 1e3): 2.0e-3, ("B", 1e3): 0.5e-3}).set_index("model")
    assert check.loc["A", "size_vs_registered"] == pytest.approx(0.02)
    assert check.loc["A", "size_vs_three_term"] == pytest.approx(-0.49)
    assert bool(check.loc["A", "within_registered"]) and not bool(check.loc["A", "within_three_term"])
    assert "## The reference fit" in fr.markdown(tab, cfg, refs, {("A", 1e3): 2.0e-3, ("B", 1e3): 0.5e-3})
    with pytest.raises(fr.FragmentationInputError, match="not a fragmentation record"):
        (tmp_path / "x.csv").write_text("a,b\n1,2\n")
        fr.table([tmp_path / "x.csv"])
