"""The README is built from docs/*.md and holds the two fresh-machine commands that CI also runs."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def test_readme_is_up_to_date_with_docs():
    r = subprocess.run([sys.executable, str(ROOT / "docs" / "build_readme.py"), "--check"], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr


def test_readme_quick_start_commands_and_ci_agree():
    text = (ROOT / "README.md").read_text()
    quick = text.split("## Quick start")[1].split("## Commands")[0]
    blocks = [b.strip() for b in quick.split("```")[1::2]]
    assert len(blocks) == 2, "exactly two commands for a fresh machine"
    assert blocks[0].endswith("sglafollow replay")
    assert blocks[1].endswith(".venv/bin/pytest")
    ci = (ROOT / ".ci" / "run").read_text()
    assert "pip install -q -e '.[test]'" in ci and ".venv/bin/pytest" in ci and "exit 5" in ci
