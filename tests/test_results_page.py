"""docs/results.md is generated from the kept records (cdem records results) and must not
go stale: regenerated here from records/ and compared with the committed page."""

from pathlib import Path

import pandas as pd
import xarray as xr

from cdem.studies import results_page

REPO = Path(__file__).resolve().parents[1]


def test_the_results_page_is_current():
    page = (REPO / "docs" / "results.md").read_text(encoding="utf-8")
    assert results_page.render(REPO / "records") == page, "docs/results.md is out of date: run `cdem records results`"
    assert (REPO / "docs" / "img" / results_page.CONVERGENCE_FIGURE).exists()


def test_the_page_quotes_the_records():
    """The default study's table is the kept summary's, digit for digit at 3 significant digits."""
    page = (REPO / "docs" / "results.md").read_text(encoding="utf-8")
    t = pd.read_csv(REPO / "records" / "default" / "summary.csv")
    for _, row in t.iterrows():
        d50 = results_page._fmt(row["d50 (mm)"])
        assert f"| {results_page._fmt(row['impact velocity (m/s)'])} | {d50} |" in page
    with xr.open_dataset(REPO / "records" / "default" / "summary.nc") as ds:
        version = ds.attrs["cdem_version"]
    assert f"11,422 tets, cdem {version}" in page  # the mesh and the code the record names


def test_a_missing_record_says_so(tmp_path):
    text = results_page.render(tmp_path)
    assert "Not recorded yet" in text and "| --- |" not in text
