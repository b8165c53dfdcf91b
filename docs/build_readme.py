"""Build README.md from its parts: ``docs/readme_head.md`` followed by the section files in ``SECTIONS``.

The section files are the single source of each part of the documentation (tests check some of them, e.g.
that ``docs/control.md`` lists every configuration key); README.md holds them all so a reader needs one
file. Run ``python docs/build_readme.py`` after editing a part; ``--check`` exits 1 if README.md is stale.
"""
from __future__ import annotations

import sys
from pathlib import Path

DOCS = Path(__file__).resolve().parent
README = DOCS.parent / "README.md"
SECTIONS = ("tracker.md", "replay.md", "control.md", "mavlink.md", "benchmarks.md", "report.md", "training.md",
            "tuning.md")


def build() -> str:
    parts = [(DOCS / "readme_head.md").read_text(encoding="utf-8").rstrip()]
    for name in SECTIONS:
        parts.append((DOCS / name).read_text(encoding="utf-8").rstrip())
    return "\n\n".join(parts) + "\n"


def main(argv: list[str]) -> int:
    text = build()
    if "--check" in argv:
        if README.read_text(encoding="utf-8") != text:
            print("README.md is out of date: run python docs/build_readme.py", file=sys.stderr)
            return 1
        return 0
    README.write_text(text, encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
