"""Every name a user gives is checked against the names the tool reserves for itself.

An experiment keeps its settings under ``experiment:NAME`` and its runs as ``NAME/ARM/sSEED``; a run of
``alliance optimize`` under such a name would be read as part of an experiment, and an experiment named with a
``/`` would make run names that parse the wrong way.
"""

from __future__ import annotations

import pytest

OPT = ["optimize", "--problem", "paper", "--budget", "2", "--workers", "0", "--quiet", "--output", "best.json"]

NAMES = [
    ("an experiment's settings record", [*OPT, "--name", "experiment:paper-unconstrained"], "are the records of"),
    ("an experiment's run", [*OPT, "--name", "paper-unconstrained/alliance/s0"], "EXPERIMENT/ARM/sSEED"),
    ("a variant's run", [*OPT, "--name", "quick/ga/s12"], "EXPERIMENT/ARM/sSEED"),
    ("an experiment with a slash", ["experiment", "paper-unconstrained", "--name", "a/b"], "may not contain '/'"),
    ("an experiment named as a record", ["experiment", "paper-unconstrained", "--name", "experiment:x"], "begin with"),
    ("an empty name", [*OPT, "--name", ""], "a run name must be a non-empty"),
    ("a padded name", [*OPT, "--name", " mine "], "begin or end with spaces"),
]


@pytest.mark.parametrize("argv,message", [n[1:] for n in NAMES], ids=[n[0] for n in NAMES])
def test_a_reserved_name_is_refused_before_anything_is_recorded(refused, argv, message):
    assert message in refused(argv)


def test_names_that_only_look_alike_are_fine(tmp_path, monkeypatch):
    from alliance.cli import main

    monkeypatch.chdir(tmp_path)
    for name in ("experiments-of-mine", "a/b", "walk/s1"):  # "a/b" needs --output: the default file has no '/'
        assert main([*OPT, "--name", name]) == 0
