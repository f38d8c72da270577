"""Fixtures of the primitives tests: the bartender demos (session scope), one torch thread."""

from __future__ import annotations

import pytest

torch = pytest.importorskip("torch")
torch.set_num_threads(1)


@pytest.fixture(scope="session")
def bartender():
    from bayeskino.demos import make_bartender_demos

    return make_bartender_demos(5, seed=0)
