"""Every number a parser reads is bounded before it is converted: a whole number of thousands of digits, in any
place a user can type or file one, is one clear line (exit 2) that names the place, and nothing is written.

Python refuses to turn more than 4,300 digits into an ``int`` with a ``ValueError`` that names nothing the
user typed; every JSON the command line reads goes through :func:`alliance.optim._json.loads_bounded`, every
argparse value has its message cut to a readable length, and the counts that would allocate are bounded.
"""

from __future__ import annotations

import pytest

HUGE = "9" * 5000
OPT = ["optimize", "--problem", "paper", "--budget", "2", "--workers", "0", "--quiet"]

#: (name, command line, what its one line must say). {file} is a parameters file holding the huge number.
NUMBERS = [
    ("--option", [*OPT, "--option", f"n_tribes={HUGE}"], "--option n_tribes: a whole number of 5000 digits"),
    ("--option in a list", [*OPT, "--method", "cma", "--option", f"x0=[{HUGE}]"], "--option x0: a whole number"),
    ("--perturb", [*OPT, "--perturb", f'{{"push": {HUGE}}}'], "--perturb: a whole number of 5000 digits"),
    ("--params JSON", ["walk", "--params", f"[0.5, {HUGE}, 1, 1, 1, 1, 1, 1, 0.1]"], "--params: a whole number"),
    ("--params-file", ["walk", "--params-file", "{file}"], "the parameters file big.json: a whole number"),
    ("--arm", ["experiment", "paper-unconstrained", "--arm", f"x=ga,population={HUGE}"], "--arm x: population"),
    ("--budget", [*OPT, "--budget", HUGE], "invalid int value: '9999999999999999999999999999999999999999...'"),
    ("--seed", [*OPT, "--seed", HUGE], "(5000 characters)"),
    ("--seeds", ["experiment", "paper-unconstrained", "--seeds", HUGE], "--seeds expects a count"),
    ("--seeds range", ["experiment", "paper-unconstrained", "--seeds", f"0-{HUGE}"], "--seeds expects a count"),
    ("--energy-limit", [*OPT, "--energy-limit", HUGE], "--energy-limit must be a positive number of joules"),
    ("--duration", ["walk", "--duration", HUGE], "duration must be a positive number of seconds, got inf"),
]


@pytest.mark.parametrize("argv,message", [n[1:] for n in NUMBERS], ids=[n[0] for n in NUMBERS])
def test_a_huge_number_anywhere_is_one_line_that_names_its_place(tmp_path, refused, argv, message):
    (tmp_path / "big.json").write_text(f"[0.5, {HUGE}, 1, 1, 1, 1, 1, 1, 0.1]")
    line = refused([a.replace("{file}", "big.json") for a in argv])
    assert message in line
    assert len(line) < 400  # the number is not echoed in full
