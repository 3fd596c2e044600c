"""tests/runtime_ref runs on the core install (numpy only): its ``runtime`` is the shipped default model's
numpy bundle, not the torch-seeded models of the other packages' tests."""

from __future__ import annotations

import pytest

from smartposer.runtime_ref import SmartPoserRuntime


@pytest.fixture(scope="session")
def runtime() -> SmartPoserRuntime:
    return SmartPoserRuntime.from_bundle()
