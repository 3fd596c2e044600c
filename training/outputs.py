"""What ``train --recipe`` writes into ``--out-dir``, checked before any work: a run that refuses its output
only after hours of training loses the hours, and one that writes the checkpoints and then refuses
``recipe_run.json`` leaves a partial output. The same rules as every other output: absent, or (with
``--force``) a regular file, not a link, that is recognisably an output of ours."""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path

from smartposer.runtime_ref.errors import UsageError
from smartposer.runtime_ref.files import check_replaceable, json_with_keys

#: the summary ``train --recipe`` writes beside the checkpoints
RECIPE_RUN = "recipe_run.json"
#: an earlier ``recipe_run.json``, by its fields: the only file of that name a recipe run replaces
recipe_run_of_ours = json_with_keys("recipe", "recipe_sha256", "models", max_bytes=16 << 20)


def _checkpoint_of_ours(path: Path) -> None:
    from smartposer.export.checkpoint import load_checkpoint

    load_checkpoint(path)


def check_recipe_outputs(out_dir: str | Path, checkpoints: Iterable[str], force: bool) -> list[Path]:
    """``out_dir`` and every file a recipe run will write in it (``checkpoints``' names and ``RECIPE_RUN``):
    an existing one is refused without ``force``, and with it replaced only if it is a checkpoint (by
    loading it) or a ``recipe_run.json`` (by its fields) of ours; a link, a folder or a foreign file is a
    ``UsageError`` naming it. Returns the paths that will be written."""
    out_dir = Path(out_dir)
    if out_dir.is_symlink():
        raise UsageError(f"--out-dir {out_dir}: is a symbolic link; give the folder itself")
    if out_dir.exists() and not out_dir.is_dir():
        raise UsageError(f"--out-dir {out_dir}: exists and is not a folder")
    paths = [out_dir / name for name in checkpoints]
    for path in paths:
        check_replaceable(path, force, _checkpoint_of_ours, "checkpoint written by this toolkit", UsageError)
    run = out_dir / RECIPE_RUN
    check_replaceable(run, force, recipe_run_of_ours, "recipe_run.json written by `train --recipe`", UsageError)
    return [*paths, run]
