"""The kept records' index (records/index.csv) and `cdem records list/show/index`."""

import shutil
from pathlib import Path

import pytest

from cdem.cli import main
from cdem.studies import record_index as ri

REPO = Path(__file__).resolve().parents[1]
RECORDS = REPO / "records"


def test_the_committed_index_lists_every_kept_file_as_it_is():
    """records/index.csv is up to date: one row per kept file, each row as the file says
    (`cdem records index` regenerates it)."""
    assert ri.stale_rows(RECORDS) == []
    rows = ri.read_index(RECORDS)
    assert {r["study"] for r in rows} >= {"paper_match", "numerics_check", "breakage"}
    assert all(r["date"] for r in rows)


def test_no_data_files_are_left_under_docs():
    data = [p for p in (REPO / "docs").rglob("*") if p.suffix in (".nc", ".csv", ".json", ".xml")]
    assert data == []


def test_rows_read_from_the_files(tmp_path):
    root = tmp_path / "records"
    kept = RECORDS / "paper_match" / "s2m0" / "face-max-rel0.05" / "v100.nc"
    (root / "paper_match" / "s2m0" / "face-max-rel0.05").mkdir(parents=True)
    shutil.copy(kept, root / "paper_match" / "s2m0" / "face-max-rel0.05" / "v100.nc")
    (root / "numerics_check" / "today" / "c" / "m5").mkdir(parents=True)
    (root / "numerics_check" / "today" / "c" / "m5" / "v25.csv").write_text(
        "model,velocity,code_version\nt,25,0.2.0+abc\n"
    )
    (root / "paper_match" / "reports").mkdir()
    (root / "paper_match" / "reports" / "held_out.json").write_text("{}")
    rows = {r["path"]: r for r in ri.build_index(root, today="2026-12-24")}
    nc = rows["paper_match/s2m0/face-max-rel0.05/v100.nc"]
    assert (nc["study"], nc["stage"], nc["run"], nc["velocity"], nc["kind"]) == (
        "paper_match",
        "s2m0",
        "face-max-rel0.05",
        "100",
        "run_record",
    )
    assert len(nc["config_hash"]) == 12 and nc["code"].startswith("0.1.0+")
    csv_row = rows["numerics_check/today/c/m5/v25.csv"]
    assert (csv_row["run"], csv_row["kind"], csv_row["code"]) == ("c/m5", "run_record", "0.2.0+abc")
    assert rows["paper_match/reports/held_out.json"]["kind"] == "report"
    assert {r["date"] for r in rows.values()} == {"2026-12-24"}  # not committed: the day indexed


def test_the_cli_lists_shows_and_reindexes(tmp_path, capsys):
    root = tmp_path / "records"
    (root / "breakage" / "coarse" / "d10" / "m1").mkdir(parents=True)
    shutil.copy(RECORDS / "breakage" / "coarse" / "d10" / "m1" / "v100.csv", root / "breakage/coarse/d10/m1/v100.csv")
    assert main(["records", "list", "--root", str(root)]) == 2  # no index yet: a clear error
    assert "no index" in capsys.readouterr().err
    assert main(["records", "index", "--root", str(root)]) == 0
    assert main(["records", "index", "--check", "--root", str(root)]) == 0
    assert main(["records", "list", "--root", str(root)]) == 0
    assert "breakage" in capsys.readouterr().out
    assert main(["records", "show", str(root / "breakage/coarse/d10/m1/v100.csv"), "--root", str(root)]) == 0
    out = capsys.readouterr().out
    assert "velocity: 100" in out and "specific_energy" in out
    # a new record makes the index stale until it is rebuilt; the old row keeps its date
    shutil.copy(root / "breakage/coarse/d10/m1/v100.csv", root / "breakage/coarse/d10/m1/v125.csv")
    assert ri.stale_rows(root) == ["breakage/coarse/d10/m1/v125.csv: not in the index"]
    assert main(["records", "index", "--check", "--root", str(root)]) == 4  # a check found differences
    assert "1 differences" in capsys.readouterr().err
    assert main(["records", "show", str(tmp_path / "elsewhere.nc"), "--root", str(root)]) == 2
    assert "not under the records folder" in capsys.readouterr().err


def test_version():
    import cdem

    with pytest.raises(SystemExit) as exc:
        main(["--version"])
    import tomllib
    from pathlib import Path

    pyproject = tomllib.loads((Path(__file__).resolve().parents[1] / "pyproject.toml").read_text())
    assert exc.value.code == 0 and cdem.__version__ == pyproject["project"]["version"]
    changelog = (Path(__file__).resolve().parents[1] / "CHANGELOG.md").read_text()
    assert f"## [{cdem.__version__}]" in changelog  # every version has its entry
