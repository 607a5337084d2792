"""The ``learner`` fixture: (make_agent, make_env) for each kind of learner in turn."""

from __future__ import annotations

import pytest
from learners import KINDS, factories


@pytest.fixture(params=KINDS)
def learner(request):
    """(make_agent(seed, **params), make_env) for each learner of tests/agents/learners.py."""
    return factories(request.param)
