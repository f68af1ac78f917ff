"""The README's Quick start commands and Python API examples run as written (in a temporary
folder, in this order, the Quick start making the files the examples read)."""

import re
import shlex
from pathlib import Path

from reconfig import cli

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text()


def _blocks(lang: str, after: str = "") -> list[str]:
    text = README[README.index(after):] if after else README
    return re.findall(rf"```{lang}\n(.*?)```", text, flags=re.S)


def test_quick_start_then_python_api(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "experiments").symlink_to(ROOT / "experiments")
    quick = _blocks("sh", after="## Quick start")[0]
    commands = [line.split("#")[0].strip() for line in quick.splitlines()]
    commands = [c for c in commands if c.startswith("reconfig ")]
    assert any(c.startswith("reconfig check") for c in commands)
    for command in commands:
        assert cli.main(shlex.split(command)[1:]) == 0, (command, capsys.readouterr().err)
    assert "legal" in capsys.readouterr().out and (tmp_path / "plan.json").exists()
    examples = _blocks("python", after="## Python API")
    assert len(examples) >= 2
    for code in examples:
        exec(compile(code, "README.md", "exec"), {"__name__": "readme"})
