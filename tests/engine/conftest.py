import os
import sys

import numpy as np
import pytest

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
if REPO not in sys.path:
    sys.path.insert(0, REPO)

SHARED_MESHES = os.path.join(os.path.dirname(REPO), "shared", "data", "meshes")


def shared_mesh(name):
    """Path of a real mesh in ../shared/data/meshes; fail (not skip) under CI when absent."""
    path = os.path.join(SHARED_MESHES, name)
    if not os.path.exists(path):
        if os.environ.get("CI"):
            pytest.fail(f"shared mesh missing in CI: {path}")
        pytest.skip(f"shared mesh not found: {path}")
    return path


@pytest.fixture(scope="session")
def sample_cache():
    from freecad_pcs.engine import samples

    cache = {}

    def get(name, **kw):
        key = (name, tuple(sorted(kw.items())))
        if key not in cache:
            cache[key] = samples.make_sample(name, **kw)
        return cache[key]
    return get


@pytest.fixture
def rng():
    return np.random.RandomState(0)
