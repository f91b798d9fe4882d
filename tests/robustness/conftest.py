"""What the robustness tables share: a command line run in this process, in a folder whose files are watched."""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

import pytest

from alliance.cli import main


def digests(folder: Path) -> dict[str, str]:
    """Every file under ``folder`` and the SHA-256 of its bytes (FIFOs and devices are never opened)."""
    out = {}
    for root, _, files in os.walk(folder):
        for name in files:
            path = Path(root, name)
            out[os.path.relpath(path, folder)] = hashlib.sha256(path.read_bytes()).hexdigest() if path.is_file() else ""
    return out


@pytest.fixture
def refused(tmp_path, capsys):
    """``refused(argv)``: run ``argv`` in a fresh folder (in this process), assert that it was refused (exit 2,
    one line on stderr, no file changed or made) and return that line."""

    def check(argv: list[str]) -> str:
        return _refused(argv, tmp_path, capsys)

    return check


def _refused(argv: list[str], folder: Path, capsys) -> str:
    before = digests(folder)
    cwd = os.getcwd()
    os.chdir(folder)
    try:
        status = main(argv)
    except SystemExit as exc:  # argparse's own refusals
        status = exc.code
    finally:
        os.chdir(cwd)
    err = [line for line in capsys.readouterr().err.splitlines() if line.strip()]
    assert status == 2, err
    assert len(err) == 1, err
    assert digests(folder) == before
    return err[0]
