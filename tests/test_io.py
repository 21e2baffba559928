"""Output sets (evplan.io): one set per run, staged and moved together; never a file evplan did
not write touched; a bad output folder refused before anything is computed."""

from __future__ import annotations

import json

import pytest

from evplan.cli import main
from evplan.errors import OutputError
from evplan.io import MANIFEST_NAME, OutputSet


def test_output_set_never_touches_a_users_file(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    (out / "summary.json").write_text("my own summary")
    with pytest.raises(OutputError, match="not written by evplan"):
        OutputSet(out, ["summary.json", "timeseries.csv"])
    assert (out / "summary.json").read_text() == "my own summary"
    with OutputSet(out, ["a.csv", "sub/b.csv"]) as s:
        s.write("a.csv", "1")
        s.write("sub/b.csv", "2")
    assert (out / "notes.txt").read_text() == "mine"
    manifest = json.loads((out / MANIFEST_NAME).read_text())
    assert set(manifest["files"]) == {"a.csv", "sub/b.csv"}
    # a later run replaces its own files; one that writes less removes its stale ones
    with OutputSet(out, ["a.csv", "sub/b.csv"]) as s:
        s.write("a.csv", "3")
    assert (out / "a.csv").read_text() == "3"
    assert not (out / "sub").exists()
    # an evplan file the user edited is theirs now
    (out / "a.csv").write_text("edited")
    with pytest.raises(OutputError, match="changed since evplan wrote it"):
        OutputSet(out, ["a.csv"])


def test_failed_run_leaves_the_previous_set(tmp_path):
    out = tmp_path / "o"
    with OutputSet(out, ["x.csv", "y.csv"]) as s:
        s.write("x.csv", "old x")
        s.write("y.csv", "old y")
    with pytest.raises(RuntimeError), OutputSet(out, ["x.csv", "y.csv"]) as s:
        s.write("x.csv", "new x")
        raise RuntimeError("solver crashed")
    assert (out / "x.csv").read_text() == "old x"
    assert sorted(p.name for p in out.iterdir()) == [MANIFEST_NAME, "x.csv", "y.csv"]


@pytest.mark.parametrize("kind", ["file", "empty"])
def test_bad_out_fails_before_computing(tmp_path, capsys, kind):
    target = tmp_path / "afile"
    target.write_text("x")
    out = str(target) if kind == "file" else ""
    code = main(["simulate", "--vehicle", "nissan_leaf_30kwh", "--cycle", "udds", "--out", out])
    cap = capsys.readouterr()
    assert code == 2
    assert cap.err.startswith("evplan: error:")
    assert "SOC" not in cap.out  # nothing was computed
    assert target.read_text() == "x"


def test_simulate_wrote_line_lists_what_was_written(tmp_path, capsys):
    out = tmp_path / "r"
    assert (
        main(["simulate", "--vehicle", "nissan_leaf_30kwh", "--cycle", "nedc", "--out", str(out)])
        == 0
    )
    line = next(x for x in capsys.readouterr().out.splitlines() if "wrote" in x)
    assert "timeseries.csv" in line and "summary.json" in line
    assert sorted(p.name for p in out.iterdir()) == [
        MANIFEST_NAME,
        "summary.json",
        "timeseries.csv",
    ]
    doc = json.loads((out / "summary.json").read_text())
    assert doc["summary"]["depleted"] is False


def test_a_folder_never_holds_two_runs(tmp_path, capsys):
    """Was: optimize then simulate into one folder left the optimum's PDF and profile
    beside the simulation's files. A run's results replace every earlier run's, whichever
    command wrote them; a single file written on request and a file the user changed stay."""
    out = tmp_path / "d"
    leaf = ["--vehicle", "nissan_leaf_30kwh"]
    assert main(["simulate", *leaf, "--cycle", "udds", "--out", str(out)]) == 0
    assert main(["vehicles", "template", "--out", str(out / "car.toml")]) == 0
    assert main(["range", *leaf, "--cycle", "udds", "--out", str(out)]) == 0
    assert "removed the earlier run's timeseries.csv" in capsys.readouterr().out
    assert sorted(p.name for p in out.iterdir() if not p.name.startswith(".")) == [
        "car.toml",
        "per_cycle.csv",
        "soc_trace.csv",
        "summary.json",
    ]
    (out / "per_cycle.csv").write_text("mine\n")  # the user's now: never removed
    assert main(["simulate", *leaf, "--cycle", "hwfet", "--out", str(out)]) == 0
    names = sorted(p.name for p in out.iterdir() if not p.name.startswith("."))
    assert names == ["car.toml", "per_cycle.csv", "summary.json", "timeseries.csv"]
    assert (out / "per_cycle.csv").read_text() == "mine\n"
    assert json.loads((out / "summary.json").read_text())["summary"]["cycle"] == "hwfet"


def test_an_aborted_set_removes_the_folders_it_created(tmp_path):
    """Was: an interrupted reproduce left its empty output folder."""
    out = tmp_path / "new" / "run"
    with pytest.raises(RuntimeError), OutputSet(out, ["a/x.csv", "b/y.csv"]) as s:
        s.write("a/x.csv", "1")
        s.write("b/y.csv", "2")
        raise RuntimeError("interrupted")
    assert not (tmp_path / "new").exists()


def test_an_output_folder_nothing_can_be_created_in_is_refused_before_the_work(
    tmp_path, monkeypatch
):
    """A permission check alone passed for root in /proc: the whole trip was planned, then
    the folder failed. A probe file is tried (and removed) when the output set opens."""
    import tempfile

    from evplan.io import OutputError, OutputSet

    def refuse(*_a, **_k):
        raise PermissionError("read-only")

    monkeypatch.setattr(tempfile, "mkstemp", refuse)
    with pytest.raises(OutputError, match="no permission to write"):
        OutputSet(tmp_path / "out", ["summary.json"])
    monkeypatch.undo()
    OutputSet(tmp_path / "out", ["summary.json"])  # a writable folder opens
    assert list(tmp_path.iterdir()) == []  # and the probe left nothing behind
