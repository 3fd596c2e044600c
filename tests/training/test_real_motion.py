"""Real people's motion in a recipe (``training.real_motion``, the recipe's ``[real]`` table): the split by
person holds (training never sees a validation or test person), sessions are made and named by source and
person, and a recipe that needs the library without being given it is one line. On synthetic takes in a
manifest of their own (``test_motion_library``'s fixture), so it runs without the shared data."""

from __future__ import annotations

from pathlib import Path

import pytest
from test_motion_library import _bvh, _entry  # the sibling test module (pytest puts tests/training on the path)

from smartposer.cli import main
from smartposer.runtime_ref.errors import EXIT_USAGE, UsageError
from smartposer.training import real_motion
from smartposer.training.motion_library import catalog
from smartposer.training.recipe import parse_recipe

RECIPE = Path("training/recipes/default.toml")


@pytest.fixture
def people(monkeypatch, tmp_path):
    """Four synthetic people of one 8 s take each (CMU rig), as files in ``tmp_path/files``."""
    files = {f"someone__cgspeed/p{i}/take.bvh": _bvh(960) for i in range(4)}
    es = [_entry(f, d, person=f"CMU-9{i}", group=f"CMU-9{i}") for i, (f, d) in enumerate(files.items())]
    monkeypatch.setattr(catalog, "_CACHE", es)
    root = tmp_path / "files"
    for f, d in files.items():
        (root / f).parent.mkdir(parents=True, exist_ok=True)
        (root / f).write_bytes(d)
    return root


def _plan(**kw) -> real_motion.RealPlan:
    base = dict(
        train_seeds=range(10, 12),
        seconds=10.0,
        weights={"cmu": 1.0},
        arm_transplant=0.0,
        validation_people=("CMU-91",),
        test_people=("CMU-92",),
        validation_seed=5,
    )
    return real_motion.RealPlan(**(base | kw))


def test_training_sees_only_the_training_people_and_held_out_sessions_name_their_person(people):
    plan = _plan()
    plan.check_people()
    bodies, arms = real_motion.training_pool(people, plan)
    seen = {p.name.split(":")[1] for p in bodies["cmu"]}
    assert seen == {"CMU-90", "CMU-93"} and arms == []
    assert all(p.duration_s <= real_motion.PIECE_S + 1e-9 for p in bodies["cmu"])
    recs = real_motion.training_sessions(bodies, arms, plan, lambda _s: None)
    assert [r.wearer for r in recs] == ["real-cmu-10", "real-cmu-11"]
    val = real_motion.held_out_sessions(people, plan, "validation")
    test = real_motion.held_out_sessions(people, plan, "test")
    assert {r.wearer.split(":")[1] for r in val} == {"CMU-91"} and {r.wearer.split(":")[1] for r in test} == {"CMU-92"}


def test_a_person_named_twice_or_unknown_is_refused(people):
    with pytest.raises(UsageError, match="both a validation and a test person"):
        _plan(test_people=("CMU-91",)).check_people()
    with pytest.raises(UsageError, match="no person 'CMU-77'"):
        _plan(validation_people=("CMU-77",)).check_people()


def test_the_real_motion_recipe_parses_and_its_split_is_the_model_cards(repo):
    assert real_motion.REAL_RECIPE.samefile(repo / RECIPE)  # the default of evaluate --set library and coverage
    r = parse_recipe(RECIPE)
    assert r.real is not None and r.quick_version().real is None  # the smoke run needs no library
    assert {"HDM05-bd", "HDM05-bk", "HDM05-dg"} <= set(r.real.test_people)
    card = (repo / "export" / "default_checkpoint" / "MODEL_CARD.md").read_text()
    for who in (*r.real.validation_people, *r.real.test_people):
        source, person = who.split("-", 1)
        assert person in card, who


def test_a_recipe_that_needs_the_library_without_it_is_one_line(tmp_path, capsys, repo):
    text = (repo / RECIPE).read_text().replace("real = false", "real = true")
    recipe = tmp_path / "r.toml"
    recipe.write_text(text)
    out = ["--out-dir", str(tmp_path / "o"), "--threads", "1"]
    assert main(["train", "--recipe", str(recipe), "--quick", *out]) == EXIT_USAGE
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--motion-dir" in err[0], err
    assert main(["train", "--motion-dir", str(tmp_path), "--out", str(tmp_path / "x.pt")]) == EXIT_USAGE
    assert "--motion-dir" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()  # refused before any work


@pytest.mark.slow
def test_evaluate_and_coverage_read_the_held_out_people_by_source(people, tmp_path, capsys, repo):
    """``evaluate --set library`` scores the recipe's validation people (a table row per source) and
    ``coverage --motion-dir`` plots the training people against them; through the CLI, on synthetic takes."""
    text = (repo / RECIPE).read_text()
    start = text.index("validation_people = ")
    end = text.index("validation_seed")
    recipe = tmp_path / "r.toml"
    recipe.write_text(text[:start] + 'validation_people = ["CMU-91"]\ntest_people = ["CMU-92"]\n' + text[end:])
    out = tmp_path / "ev"
    args = ["evaluate", "--set", "library", "--motion-dir", str(people), "--recipe", str(recipe), "--out", str(out)]
    assert main(args) == 0, capsys.readouterr().err
    report = capsys.readouterr().out
    assert "validation people (CMU-91)" in report and "\ncmu " in report
    assert main(["evaluate", "--set", "library", "--out", str(out)]) == EXIT_USAGE  # no --motion-dir
    cov = tmp_path / "cov"
    args = ["coverage", "--no-mocap", "--wearers", "1", "--seconds", "30", "--out", str(cov)]
    assert main([*args, "--motion-dir", str(people), "--recipe", str(recipe)]) == 0
    assert (cov / "arm_coverage.png").is_file()
