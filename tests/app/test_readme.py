"""The README is a short front page: what the project is, the two fresh-machine commands that CI also runs, the
layout and one section per command, each linking to the ``docs/*.md`` page that holds the rest. Every relative
link of the README and of the docs pages resolves (file, and heading anchor where one is given)."""
from __future__ import annotations

import re
from pathlib import Path

from app.cli import build_parser

ROOT = Path(__file__).resolve().parents[2]
README = ROOT / "README.md"
MAX_README_LINES = 250
LINK = re.compile(r"!?\[[^\]]*\]\(([^)\s]+)\)")


def _section(text: str, heading: str) -> str:
    """The text of the ``## `` section whose heading starts with ``heading``, up to the next ``## `` heading."""
    start = text.index("\n" + heading)
    end = text.find("\n## ", start + 1)
    return text[start:end if end >= 0 else len(text)]


def github_anchor(heading: str) -> str:
    """The anchor GitHub gives a Markdown heading: lower case, punctuation except ``-`` and ``_`` dropped, spaces
    to ``-``."""
    return re.sub(r"[^\w\- ]", "", heading.strip().lower()).replace(" ", "-")


def _anchors(page: Path) -> set[str]:
    text = re.sub(r"```.*?```", "", page.read_text(encoding="utf-8"), flags=re.S)
    return {github_anchor(m.group(1)) for m in re.finditer(r"^#{1,6} (.+)$", text, flags=re.M)}


def _commands() -> list[str]:
    sub = build_parser()._subparsers._group_actions[0]
    return list(sub.choices)


def test_readme_quick_start_commands_and_ci_agree():
    quick = _section(README.read_text(encoding="utf-8"), "## Quick start")
    blocks = [b.strip() for b in quick.split("```")[1::2]]
    assert len(blocks) == 2, "exactly two commands for a fresh machine"
    assert blocks[0] == "python3 -m venv .venv && .venv/bin/pip install -e . && .venv/bin/sglafollow replay"
    assert blocks[1] == "python3 -m venv .venv && .venv/bin/pip install -e '.[test]' && .venv/bin/pytest"
    ci = (ROOT / ".ci" / "run").read_text()
    assert "pip install -q -e '.[test]'" in ci and ".venv/bin/pytest" in ci and "exit 5" in ci


def test_readme_is_a_short_front_page():
    lines = README.read_text(encoding="utf-8").splitlines()
    assert len(lines) <= MAX_README_LINES, f"README.md has {len(lines)} lines; move detail into docs/*.md"


def test_every_command_has_a_readme_section_that_links_its_docs_page():
    jobs = _section(README.read_text(encoding="utf-8"), "## Jobs")
    sections = re.split(r"\n(?=### )", jobs)[1:]
    for command in _commands():
        section = next((s for s in sections if f"`{command}`" in s.splitlines()[0]), None)
        assert section is not None, f"README has no ### section for `sglafollow {command}`"
        assert re.search(r"\]\(docs/[\w-]+\.md", section), f"the README section of {command} links no docs page"


def test_every_relative_link_of_the_readme_and_the_docs_resolves():
    pages = [README, *sorted((ROOT / "docs").glob("*.md"))]
    checked = 0
    for page in pages:
        text = re.sub(r"```.*?```", "", page.read_text(encoding="utf-8"), flags=re.S)
        for target in LINK.findall(text):
            if re.match(r"[a-z][a-z0-9+.-]*:", target):  # http:, https:, mailto:
                continue
            path, _, anchor = target.partition("#")
            file = (page.parent / path).resolve() if path else page
            assert file.is_file(), f"{page.relative_to(ROOT)}: link to missing file {target}"
            if anchor:
                assert file.suffix == ".md", f"{page.relative_to(ROOT)}: anchor into a non-Markdown file {target}"
                assert anchor in _anchors(file), f"{page.relative_to(ROOT)}: no heading #{anchor} in {path or page.name}"
            checked += 1
    assert checked > 20


def test_the_anchor_rule_matches_github():
    assert github_anchor("Choosing a tracker: the options of every command") == \
        "choosing-a-tracker-the-options-of-every-command"
    assert github_anchor("Running on a Ray cluster (`--ray-address`)") == "running-on-a-ray-cluster---ray-address"
