"""The README's tour runs as written, on the bundled example (so the docs cannot rot)."""

import re
from pathlib import Path

from granel.cli import main

README = Path(__file__).resolve().parents[1] / "README.md"


def test_readme_tour_runs(tmp_path, monkeypatch, capsys):
    blocks = re.findall(r"```python\n(.*?)```", README.read_text(), flags=re.S)
    assert blocks, "README has no python block"
    monkeypatch.chdir(tmp_path)
    assert main(["example", "example.h5"]) == 0
    for block in blocks:
        exec(compile(block, str(README), "exec"), {})
    out = capsys.readouterr().out
    assert "coaxiality" in out and "Mohr-Coulomb" in out
