"""The documents a newcomer meets: a short README, and every link in it and in docs/ resolving to a file."""

from __future__ import annotations

import re

MAX_README_LINES = 250


def test_readme_is_short(repo):
    lines = (repo / "README.md").read_text().splitlines()
    assert len(lines) <= MAX_README_LINES, f"README.md has {len(lines)} lines; move detail to docs/ or the model card"


def test_relative_links_resolve(repo):
    docs = [
        repo / "README.md",
        repo / "CHANGELOG.md",
        repo / "export" / "default_checkpoint" / "MODEL_CARD.md",
        *sorted((repo / "docs").glob("*.md")),
    ]
    broken = []
    for doc in docs:
        for target in re.findall(r"\]\(([^)#\s]+)(?:#[^)]*)?\)", doc.read_text()):
            if "://" in target:
                continue
            if not (doc.parent / target).exists():
                broken.append(f"{doc.relative_to(repo)}: {target}")
    assert not broken, broken


def test_model_card_is_packaged_with_the_checkpoints(repo):
    text = (repo / "pyproject.toml").read_text()
    assert '"default_checkpoint/*.md"' in text and (repo / "export" / "default_checkpoint" / "MODEL_CARD.md").is_file()
