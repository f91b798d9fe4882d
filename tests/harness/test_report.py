"""`alliance report`: a tiny experiment end to end, the claims on records whose answer is known, bad input."""

from __future__ import annotations

import math

import numpy as np
import pytest

from alliance.cli import main
from alliance.cli.outputs import LEDGER
from alliance.harness import FINISHED, InMemoryStorage, SQLiteStorage
from alliance.harness.experiments import PAPER_CONSTRAINED, PAPER_UNCONSTRAINED, experiment_record_name
from alliance.harness.report import REPORT_FILES, claims, holm, load_experiment_data, running_time, vargha_delaney
from alliance.optim.problem import Evaluation

TINY = ["--budget", "8", "--seeds", "2", "--arms", "alliance,ga", "--duration", "0.2", "--workers", "0", "--quiet"]


@pytest.fixture(scope="module")
def tiny_reports(tmp_path_factory):
    """A tiny experiment run for real (both parts, the limit chosen by auto) and its report written twice."""
    folder = tmp_path_factory.mktemp("tiny")
    db = str(folder / "runs.sqlite")
    assert main(["experiment", "paper-unconstrained", "--db", db, *TINY]) == 0
    assert main(["experiment", "paper-constrained", "--db", db, "--energy-limit", "auto", *TINY]) == 0
    assert main(["report", "--db", db, "--out", str(folder / "one")]) == 0
    assert main(["report", "--db", db, "--out", str(folder / "two")]) == 0
    return folder


def test_tiny_experiment_end_to_end_report(tiny_reports):
    text = (tiny_reports / "one" / "report.md").read_text()
    for part in (
        "## The paper's claims",
        "(a) every AA run",
        "(b) the GA is less reliable",
        "(c) with the energy budget",
        "(d) constrained gaits prefer",
        "Summary per arm",
        "best gait at a 1 ms step",
        "## Table 2",
        "0.93",
        "Shafii et al",
        "energy limit: **",
        "chosen by the rule",
    ):
        assert part in text, part
    assert text.count("INCONCLUSIVE") == 4  # two runs per arm are too few for any verdict
    for stem in (
        "figure1-unconstrained",
        "figure1-constrained",
        "figure3-unconstrained",
        "figure4-constrained",
        "energy-speed-unconstrained",
        "energy-speed-constrained",
        "gait-periods",
    ):
        for ext in ("png", "svg"):
            assert (tiny_reports / "one" / f"{stem}.{ext}").stat().st_size > 1000
            assert f"{stem}.png" in text or stem.startswith("figure1")


def test_the_same_records_give_the_same_report(tiny_reports):
    one, two = tiny_reports / "one", tiny_reports / "two"
    names = sorted(p.name for p in one.iterdir() if p.name != LEDGER)  # the ledger holds report.md's date's hash
    assert names == sorted(p.name for p in two.iterdir() if p.name != LEDGER)
    assert set(names) <= set(REPORT_FILES)  # what the command checks before it writes is all it writes
    for name in names:
        a, b = (one / name).read_bytes(), (two / name).read_bytes()
        if name == "report.md":
            strip = lambda t: [line for line in t.decode().splitlines() if not line.startswith("Date: ")]  # noqa: E731
            assert strip(a) == strip(b)
        else:
            assert a == b, name


# -- the claims on synthetic records ----------------------------------------------------------------


def _synthetic(storage, experiment, limit, finals, reach, periods, energy=100.0):
    """Runs whose best gait (distance ``finals[arm][i]``, period ``periods[arm][i]``) is found at episode ``reach``."""
    exp = experiment.changed(budget=600, seeds=range(len(next(iter(finals.values())))), only=list(finals), duration=0.2)
    storage.open_run(experiment_record_name(exp.name), exp.settings(limit))
    resources = () if limit is None else (energy,)
    for arm in exp.arms:
        for i, seed in enumerate(exp.seeds):
            name = exp.run_name(arm, seed)
            storage.open_run(name, {"method": arm.method, "seed": seed})
            for k in range(exp.budget):
                d = finals[arm.name][i] if k >= reach[arm.name][i] else 21.0
                point = [periods[arm.name][i]] + [0.5] * 8 if k == reach[arm.name][i] else [0.5] * 9
                point[1] = k / 1000  # every point differs
                storage.record(
                    name,
                    k,
                    point,
                    Evaluation(d, resources, info={"speed": (21.63 - d) / 20, "energy": energy, "fell": False}),
                )
            storage.set_status(name, FINISHED)
    storage.set_status(experiment_record_name(exp.name), FINISHED)


def _verdicts(aa, ga, aa_c, ga_c, reach_aa, period_u, period_c):
    storage = InMemoryStorage()
    n = len(aa)
    _synthetic(
        storage,
        PAPER_UNCONSTRAINED,
        None,
        {"alliance": aa, "ga": ga},
        {"alliance": reach_aa, "ga": [300] * n},
        {"alliance": period_u, "ga": period_u},
    )
    _synthetic(
        storage,
        PAPER_CONSTRAINED,
        500.0,
        {"alliance": aa_c, "ga": ga_c},
        {"alliance": reach_aa, "ga": [300] * n},
        {"alliance": period_c, "ga": period_c},
    )
    found = claims(
        load_experiment_data(storage, "paper-unconstrained"), load_experiment_data(storage, "paper-constrained")
    )
    return {c.key: c.verdict for c in found}, found


def test_claims_that_hold():
    verdicts, found = _verdicts(
        aa=[5.0, 5.2, 5.4, 5.6, 5.8, 6.0],
        ga=[11.0, 12.0, 13.0, 14.0, 15.0, 16.0],
        aa_c=[6.0, 6.2, 6.4, 6.6, 6.8, 7.0],
        ga_c=[17.0, 18.0, 19.0, 19.5, 20.0, 20.5],
        reach_aa=[100, 200, 300, 400, 520, 580],
        period_u=[0.30, 0.32, 0.34, 0.36, 0.38, 0.40],
        period_c=[0.60, 0.62, 0.64, 0.66, 0.68, 0.70],
    )
    assert verdicts == {"a": "holds", "b": "holds", "c": "holds", "d": "holds"}, found


def test_claims_that_do_not_hold():
    verdicts, found = _verdicts(
        aa=[11.0, 12.0, 13.0, 14.0, 15.0, 16.0],
        ga=[5.0, 5.2, 5.4, 5.6, 5.8, 6.0],
        aa_c=[18.0, 18.2, 18.4, 18.6, 18.8, 19.0],
        ga_c=[3.0, 3.2, 3.4, 3.6, 3.8, 4.0],  # the GA's lead: 8 m -> 15 m
        reach_aa=[550, 560, 570, 580, 590, 599],
        period_u=[0.60, 0.62, 0.64, 0.66, 0.68, 0.70],
        period_c=[0.30, 0.32, 0.34, 0.36, 0.38, 0.40],
    )
    assert verdicts == {"a": "does not hold", "b": "does not hold", "c": "does not hold", "d": "does not hold"}, found


def test_claim_a_needs_half_the_runs_close_early():
    # Every AA run good, but only 2 of 6 close within 500 episodes.
    verdicts, _ = _verdicts(
        aa=[5.0] * 6,
        ga=[5.0] * 6,
        aa_c=[5.0] * 6,
        ga_c=[5.0] * 6,
        reach_aa=[100, 200, 520, 540, 560, 580],
        period_u=[0.5] * 6,
        period_c=[0.5] * 6,
    )
    assert verdicts["a"] == "does not hold"
    assert verdicts["d"] == "inconclusive"  # no difference


def test_statistics():
    assert vargha_delaney([1, 2, 3], [4, 5, 6]) == 1.0 and vargha_delaney([4], [1]) == 0.0
    assert holm([0.01, 0.02, math.nan]) == [0.02, 0.02, pytest.approx(math.nan, nan_ok=True)]
    assert np.allclose(holm([0.04, 0.01, 0.03]), [0.06, 0.03, 0.06])


# -- bad input -------------------------------------------------------------------------------------


def test_report_of_no_such_file_or_experiment(tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["report", "--db", str(tmp_path / "none.sqlite"), "--out", str(out)]) == 2
    assert "no records file" in capsys.readouterr().err
    db = tmp_path / "other.sqlite"
    with SQLiteStorage(db) as storage:
        storage.open_run("a-run", {"method": "random", "seed": 0})
    data = db.read_bytes()
    assert main(["report", "--db", str(db), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert "holds neither 'paper-unconstrained' nor 'paper-constrained'" in err and len(err.splitlines()) == 1
    assert not out.exists() and db.read_bytes() == data


def test_report_of_an_unfinished_experiment_warns_and_draws_what_exists(tmp_path, capsys):
    db = tmp_path / "runs.sqlite"
    with SQLiteStorage(db) as storage:
        exp = PAPER_UNCONSTRAINED.changed(budget=600, seeds=range(3), only=["alliance", "ga"], duration=0.2)
        storage.open_run(experiment_record_name(exp.name), exp.settings(None))
        name = exp.run_name("alliance", 0)
        storage.open_run(name, {"method": "alliance", "seed": 0})
        for k in range(5):
            storage.record(
                name,
                k,
                [0.5, k / 10] + [0.5] * 7,
                Evaluation(20.0 - k, (), info={"speed": 0.1, "energy": 50.0, "fell": False}),
            )
    out = tmp_path / "out"
    assert main(["report", "--db", str(db), "--out", str(out), "--no-recheck"]) == 0
    err = capsys.readouterr().err
    assert "warning: 'paper-unconstrained' is unfinished" in err and "warning: 'paper-constrained' is not in" in err
    text = (out / "report.md").read_text()
    assert "**unfinished**: 6 runs" in text and "paper-unconstrained/alliance/s0 (5/600 episodes)" in text
    assert (out / "figure3-unconstrained.png").exists()


def test_report_of_an_empty_experiment_says_there_is_nothing_to_report_and_writes_nothing(tmp_path, capsys):
    db = tmp_path / "runs.sqlite"
    with SQLiteStorage(db) as storage:
        exp = PAPER_CONSTRAINED.changed(budget=10, seeds=range(2), only=["alliance", "ga"], duration=0.2)
        storage.open_run(experiment_record_name(exp.name), exp.settings(300.0))
    out = tmp_path / "out"
    assert main(["report", "--db", str(db), "--out", str(out)]) == 2
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and "nothing to report: 'paper-constrained'" in err[0] and "no recorded episode" in err[0]
    assert not out.exists()


def test_report_into_a_place_that_cannot_hold_a_folder_is_one_line_and_writes_nothing(tmp_path, capsys):
    db = tmp_path / "runs.sqlite"
    with SQLiteStorage(db) as storage:
        exp = PAPER_UNCONSTRAINED.changed(budget=10, seeds=range(1), only=["alliance"], duration=0.2)
        storage.open_run(experiment_record_name(exp.name), exp.settings(None))
    data = db.read_bytes()
    a_file = tmp_path / "report.md"
    a_file.write_text("mine")
    for out, fragment in (
        (a_file, "it is a file, not a folder"),
        (a_file / "sub", "report.md is a file, not a folder"),
    ):
        assert main(["report", "--db", str(db), "--out", str(out), "--no-recheck"]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert (
            len(err) == 1
            and err[0].startswith("alliance report: error: cannot write the report")
            and fragment in err[0]
        )
    assert a_file.read_text() == "mine" and db.read_bytes() == data


def test_the_rate_column_counts_the_simulated_episodes_only(tmp_path):
    db = tmp_path / "runs.sqlite"
    with SQLiteStorage(db) as storage:
        exp = PAPER_UNCONSTRAINED.changed(budget=3, seeds=range(1), only=["ga"], duration=0.2)
        storage.open_run(experiment_record_name(exp.name), exp.settings(None))
        name = exp.run_name("ga", 0)
        storage.open_run(name, {"method": "ga", "seed": 0})
        point = [0.5] * 9
        info = {"speed": 0.1, "energy": 50.0, "fell": False}
        storage.record(name, 0, point, Evaluation(20.0, (), info=info, seconds=2.0), "vm:1")
        storage.record(name, 1, [0.4, *point[1:]], Evaluation(19.0, (), info=info, seconds=2.0), "vm:1")
        storage.record(name, 2, point, Evaluation(20.0, (), info=info, seconds=0.0), "copy of 0")
        storage.set_status(name, FINISHED)
    out = tmp_path / "out"
    assert main(["report", "--db", str(db), "--out", str(out), "--no-recheck"]) == 0
    text = (out / "report.md").read_text()
    header = next(line for line in text.splitlines() if "episodes simulated per worker-second" in line)
    row = next(line for line in text.splitlines() if line.startswith("| ga | 1 |"))
    column = header.split(" | ").index("episodes simulated per worker-second")
    assert row.split(" | ")[column] == "0.5"  # 2 simulated episodes in 4 s; the copy is not one of them


def test_running_time_leaves_out_the_stops():
    # two parts of 100 s each (records every 10 s), a stop of an hour between them
    written = [1000.0 + 10 * k for k in range(11)] + [4700.0 + 10 * k for k in range(11)]
    assert running_time(written[::-1]) == (200.0, 3800.0, 1)
    assert running_time([5.0]) == (0.0, 0.0, 0)


def test_the_report_says_how_long_the_experiment_ran(tiny_reports):
    text = (tiny_reports / "one" / "report.md").read_text()
    lines = [line for line in text.splitlines() if line.startswith("- time: **")]
    assert len(lines) == 2, "one time line per experiment"
    assert all("of wall time while running" in line and "of worker time" in line for line in lines)
