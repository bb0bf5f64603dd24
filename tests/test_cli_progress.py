"""Progress bars: pack, moduli and sweep show one by default on a terminal and none when piped."""

import io
import shutil
import sys
from pathlib import Path

import pytest

from openmm_sc.cli import main

REFERENCE = Path(__file__).parent / "data" / "alpha3_p1e-2_n200_seed1.h5"


class Terminal(io.StringIO):
    """A stderr that says it is a terminal."""

    def isatty(self):
        return True


def _commands(tmp_path):
    shutil.copyfile(REFERENCE, tmp_path / "moduli.h5")
    return {
        "pack": ["pack", "--n", "40", "--alpha", "1", "--phi", "0.3", "--out", str(tmp_path / "pack.h5"),
                 "--allow-small-box"],
        "moduli": ["moduli", str(tmp_path / "moduli.h5"), "--bulk", "--steps", "1"],
        "sweep": ["sweep", "--alpha", "1", "--phi", "0.3", "--n", "40", "--seeds", "1", "--store",
                  str(tmp_path / "store"), "--allow-small-box", "--threads", "--workers", "1"],
    }


@pytest.mark.parametrize("command", ["pack", "moduli", "sweep"])
@pytest.mark.parametrize("terminal", [True, False])
def test_progress_bar_by_default_only_on_a_terminal(command, terminal, tmp_path, monkeypatch, capsys):
    stderr = Terminal() if terminal else io.StringIO()
    monkeypatch.setattr(sys, "stderr", stderr)
    assert main(_commands(tmp_path)[command]) == 0
    bar = stderr.getvalue()
    if terminal:
        assert "%|" in bar, bar
    else:
        assert "%|" not in bar, bar
    assert "%|" not in capsys.readouterr().out  # the bar never goes to stdout


def test_no_progress_silences_the_bar_on_a_terminal(tmp_path, monkeypatch):
    stderr = Terminal()
    monkeypatch.setattr(sys, "stderr", stderr)
    assert main(_commands(tmp_path)["pack"] + ["--no-progress"]) == 0
    assert "%|" not in stderr.getvalue()
