"""The README's first example runs as written and prints what the README shows."""

from __future__ import annotations

import re
from pathlib import Path

README = Path(__file__).resolve().parents[1] / "README.md"


def _blocks(kind: str) -> list[str]:
    return re.findall(rf"```{kind}\n(.*?)```", README.read_text(), flags=re.S)


def test_first_example_runs_and_prints_what_the_readme_shows(capsys):
    code = _blocks("python")[0]
    assert "from bondgraph import BondGraph" in code
    exec(compile(code, "README.md", "exec"), {})
    printed = capsys.readouterr().out.strip().splitlines()
    shown = _blocks("text")[0].strip().splitlines()
    assert printed == shown


def test_quick_start_has_exactly_two_commands():
    section = README.read_text().split("## Quick start", 1)[1].split("\n## ", 1)[0]
    (block,) = re.findall(r"```bash\n(.*?)```", section, flags=re.S)
    commands = [c for c in block.splitlines() if c.strip() and not c.startswith("#")]
    assert commands == ["pip install -e . && scara-fdi", "pip install -e '.[test]' && pytest"]
