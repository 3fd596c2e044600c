"""The README is what users run: CI runs its set-up and test lines verbatim, and its Python snippets run."""

from __future__ import annotations

import re


def _fenced(repo, lang: str) -> list[str]:
    return re.findall(rf"```{lang}\n(.*?)```", (repo / "README.md").read_text(), flags=re.S)


def _section_block(repo, title: str) -> str:
    text = (repo / "README.md").read_text()
    section = text.split(f"## {title}\n", 1)[1]
    return re.search(r"```bash\n(.*?)\n```", section, flags=re.S).group(1).strip()


def test_ci_runs_the_readme_set_up_and_test_lines_verbatim(repo):
    ci = (repo / ".ci" / "run").read_text().splitlines()
    for title in ("Set up", "Test"):
        line = _section_block(repo, title)
        assert "\n" not in line, f"the README's {title} block must be one line"
        assert line in ci, f"README {title} line is not in .ci/run verbatim:\n{line}"


def test_readme_python_snippets_run_as_written(repo, tmp_path, monkeypatch):
    blocks = _fenced(repo, "python")
    assert blocks, "the README has Python snippets"
    monkeypatch.chdir(tmp_path)
    for k, code in enumerate(blocks):
        exec(compile(code, f"README.md python block {k}", "exec"), {"__name__": f"readme_block_{k}"})


def test_readme_exit_code_table_is_errors_py(repo):
    from smartposer.runtime_ref.errors import EXIT_CODES

    section = (repo / "README.md").read_text().split("## Exit codes\n", 1)[1].split("\n## ", 1)[0]
    rows = re.findall(r"^\| (\d+) \| `(EXIT_\w+)` \|", section, flags=re.M)
    assert {name: int(code) for code, name in rows} == EXIT_CODES
