"""The house rules, checked: floors and imports, one namespace that survives an app's own modules, nothing
generated in git, and the shipped default weights never stale."""

from __future__ import annotations

import ast
import os
import subprocess
import sys
import venv
from pathlib import Path

import numpy as np
import pytest

#: folder -> floor. An import may go down or sideways, never up; on floor 1 export is below training
#: (training imports the torch model and checkpoints from export; export never imports training).
FLOORS = {"runtime_ref": 0, "export": 1, "training": 1.5, "validation": 2, "live": 2, "ios_bridge": 2, "cli": 3}
LEGACY_TOP_LEVEL = set(FLOORS)


def _imports(repo, path: Path) -> list[tuple[int, str]]:
    """(line, absolute module name) of every import in a file; relative imports resolved against its package."""
    tree = ast.parse(path.read_text(), filename=str(path))
    package = ["smartposer", *path.parent.relative_to(repo).parts]
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package[: len(package) - node.level + 1]
                name = ".".join(base + ([node.module] if node.module else []))
            else:
                name = node.module or ""
            out.append((node.lineno, name))
    return out


def _modules(repo) -> dict[str, Path]:
    return {
        ".".join(["smartposer", *p.relative_to(repo).with_suffix("").parts]): p
        for folder in FLOORS
        for p in sorted((repo / folder).rglob("*.py"))
        if ".build" not in p.parts
    }


def test_no_import_runs_up_a_floor_and_every_import_uses_the_namespace(repo):
    bad = []
    for path in _modules(repo).values():
        if path.name == "__main__.py":  # entry points: nothing imports them (python -m only)
            continue
        top = path.relative_to(repo).parts[0]
        own = FLOORS[top]
        for line, name in _imports(repo, path):
            parts = name.split(".")
            where = f"{path.relative_to(repo)}:{line}"
            if parts[0] in LEGACY_TOP_LEVEL:
                bad.append(f"{where}: `{name}` outside the smartposer namespace")
            elif parts[0] == "smartposer" and len(parts) > 1 and FLOORS.get(parts[1], -1) > own:
                bad.append(f"{where}: {top} (floor {own}) imports {name} (floor {FLOORS[parts[1]]})")
    assert not bad, "\n".join(bad)


def test_runtime_ref_needs_numpy_only(repo):
    # onnxruntime: the optional backend (runtime_ref/ort_runtime.py), imported only when asked for
    allowed = {"numpy", "smartposer", "onnxruntime"} | set(sys.stdlib_module_names)
    bad = [
        f"{p.name}:{line}: {name}"
        for p in (repo / "runtime_ref").glob("*.py")
        for line, name in _imports(repo, p)
        if name.split(".")[0] not in allowed
        or (name.startswith("smartposer.") and not name.startswith("smartposer.runtime_ref"))
    ]
    assert not bad, bad


def test_no_import_circle_between_modules(repo):
    mods = _modules(repo)
    graph = {m: set() for m in mods}
    for m, path in mods.items():
        for _, name in _imports(repo, path):
            for cand in (name, name.rsplit(".", 1)[0]):
                if cand in mods and cand != m:
                    graph[m].add(cand)
                    break
            else:
                pkg = name + ".__init__"
                if pkg in mods and pkg != m:
                    graph[m].add(pkg)
    # a package's __init__ re-exporting its modules is not a circle of logic; skip edges into one's own __init__
    for m in graph:
        graph[m] = {d for d in graph[m] if not (d.endswith(".__init__") and m.startswith(d[: -len("__init__")]))}
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(m: str) -> None:
        state[m] = 1
        stack.append(m)
        for d in sorted(graph[m]):
            if state.get(d) == 1:
                raise AssertionError("import circle: " + " -> ".join(stack[stack.index(d) :] + [d]))
            if d not in state:
                visit(d)
        stack.pop()
        state[m] = 2

    for m in sorted(graph):
        if m not in state:
            visit(m)


def test_git_tracks_nothing_large_but_the_checkpoints(repo):
    files = (
        subprocess.run(["git", "ls-files", "-z"], cwd=repo, capture_output=True, check=True).stdout.decode().split("\0")
    )
    big = [
        f
        for f in files
        if f
        and (repo / f).is_file()
        and (repo / f).stat().st_size > 1024 * 1024
        and not f.startswith("export/default_checkpoint/")
    ]
    assert not big, f"generated or large files tracked: {big}"
    generated = [
        f for f in files if f.endswith(("bench.json", "bench.png", "parity.json")) or "onnxruntime_profile" in f
    ]
    assert not generated, generated


def test_shipped_default_weights_match_the_shipped_checkpoint():
    """The numpy-only default (package data) is the shipped checkpoint's bundle, array for array."""
    from smartposer.export.checkpoint import DEFAULT_CHECKPOINT, load_checkpoint, to_bundle
    from smartposer.runtime_ref.bundle import DEFAULT_BUNDLE, load_bundle

    fresh, shipped = to_bundle(load_checkpoint(DEFAULT_CHECKPOINT)), load_bundle(DEFAULT_BUNDLE)
    assert fresh.config == shipped.config and sorted(fresh.arrays) == sorted(shipped.arrays)
    for k in fresh.arrays:
        np.testing.assert_array_equal(np.asarray(fresh.arrays[k], np.float32), shipped.arrays[k], err_msg=k)


@pytest.fixture(scope="module")
def fresh_venv(repo, tmp_path_factory) -> Path:
    """The project installed (not editable) into a new venv with nothing else: the core install, numpy only."""
    root = tmp_path_factory.mktemp("venv")
    venv.create(root / "env", with_pip=True)
    py = root / "env" / "bin" / "python"
    res = subprocess.run(
        [
            str(py),
            "-m",
            "pip",
            "install",
            "-q",
            "--disable-pip-version-check",
            "-c",
            str(repo / "constraints.txt"),
            str(repo),
        ],
        capture_output=True,
        text=True,
        cwd=root,
    )
    assert res.returncode == 0, res.stderr[-3000:]
    return py


@pytest.mark.network
def test_installed_namespace_survives_an_apps_own_modules(fresh_venv, tmp_path):
    """From a folder holding its own export.py, validation.py, training.py and runtime_ref.py (each raising on
    import), the installed toolkit still imports, runs the default model and verifies an export."""
    app = tmp_path / "app"
    app.mkdir()
    for name in ("export", "validation", "training", "runtime_ref", "live", "cli"):
        (app / f"{name}.py").write_text(f"raise RuntimeError('the app\\'s own {name}.py was imported')\n")
    code = (
        "import numpy as np, json, sys\n"
        "from smartposer.runtime_ref import SmartPoserRuntime\n"
        "from smartposer.runtime_ref.synthetic import random_windows\n"
        "rt = SmartPoserRuntime.from_bundle()\n"
        "j, d = rt.predict_window(random_windows(np.random.default_rng(0), 1)[0])\n"
        "import importlib.util\n"
        "print(json.dumps({'finite': bool(np.isfinite(j).all()), 'shape': list(j.shape),"
        " 'torch': importlib.util.find_spec('torch') is not None}))\n"
    )
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    res = subprocess.run([str(fresh_venv), "-c", code], capture_output=True, text=True, cwd=app, env=env)
    assert res.returncode == 0, res.stderr[-3000:]
    assert '"finite": true' in res.stdout and '"shape": [125, 3, 3]' in res.stdout and '"torch": false' in res.stdout


@pytest.mark.network
def test_installed_cli_verifies_an_export_with_numpy_only(make_tiny_export, fresh_venv, tmp_path):
    from smartposer.runtime_ref.bundle import DEFAULT_BUNDLE

    app = tmp_path / "app"
    app.mkdir()
    (app / "validation.py").write_text("raise RuntimeError('shadowed')\n")
    folder = app / "exp"
    folder.mkdir()
    make_tiny_export(folder, DEFAULT_BUNDLE)
    smartposer = fresh_venv.parent / "smartposer"
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    res = subprocess.run([str(smartposer), "verify", "exp"], capture_output=True, text=True, cwd=app, env=env)
    assert res.returncode == 0, res.stdout + res.stderr
    assert "match the manifest" in res.stdout
    res = subprocess.run([str(smartposer), "--version"], capture_output=True, text=True, cwd=app, env=env)
    assert res.returncode == 0 and res.stdout.startswith("smartposer ")
    res = subprocess.run([str(smartposer), "export", "--out", "x"], capture_output=True, text=True, cwd=app, env=env)
    assert res.returncode == 5 and "smartposer-deploy[export]" in res.stderr and "Traceback" not in res.stderr, (
        res.stderr
    )


@pytest.mark.network
@pytest.mark.slow
def test_numpy_only_tests_run_on_the_core_install(repo, fresh_venv, tmp_path):
    """tests/runtime_ref needs the core install (numpy) plus the test tools (pytest, hypothesis, scipy as an
    oracle): no torch."""
    res = subprocess.run(
        [
            str(fresh_venv),
            "-m",
            "pip",
            "install",
            "-q",
            "--disable-pip-version-check",
            "-c",
            str(repo / "constraints.txt"),
            "pytest",
            "hypothesis",
            "scipy",
        ],
        capture_output=True,
        text=True,
    )
    assert res.returncode == 0, res.stderr[-3000:]
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    res = subprocess.run(
        [
            str(fresh_venv),
            "-m",
            "pytest",
            "-q",
            "-o",
            "addopts=",
            "-p",
            "no:cacheprovider",
            str(repo / "tests" / "runtime_ref"),
        ],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        env=env,
        timeout=600,
    )
    assert res.returncode == 0, res.stdout[-3000:] + res.stderr[-2000:]
    assert " passed" in res.stdout and "torch" not in res.stdout
