"""The README's quick start runs as written."""

from __future__ import annotations

import re
from pathlib import Path

README = Path(__file__).resolve().parents[1] / "README.md"


def test_readme_quick_start_runs(tmp_path, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)  # the quick start writes a figure
    blocks = re.findall(r"```python\n(.*?)```", README.read_text(), flags=re.S)
    assert blocks, "README has no python block"
    for code in blocks:
        exec(compile(code, str(README), "exec"), {})


def test_readme_opens_with_the_two_commands() -> None:
    bash = re.findall(r"```bash\n(.*?)\n```", README.read_text(), flags=re.S)
    assert "pneuctl reproduce" in bash[0]
    assert "pytest" in bash[1] and "cargo test" in bash[1]
