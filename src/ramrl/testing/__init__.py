"""Contract checks that users can run on their own environments and agents.

:func:`check_env` is Gymnasium's :func:`gymnasium.utils.env_checker.check_env` (with no
warnings allowed) plus ramrl's own checks that an environment's RAM really is its model;
:func:`check_agent` is the learner protocol of :mod:`ramrl.agents.base`, like
scikit-learn's ``check_estimator``. Both run over every registered ``ramrl/`` id and every
ramrl agent in the test suite, and raise :class:`CheckFailure` (an ``AssertionError``)
naming what failed::

    from ramrl.testing import check_env
    check_env(gymnasium.make("ramrl/MarbleMaze-v0"))
"""

from ramrl.errors import CheckFailure
from ramrl.testing.agent_checks import check_agent
from ramrl.testing.env_checks import BAD_ACTIONS, check_env

__all__ = ["BAD_ACTIONS", "CheckFailure", "check_agent", "check_env"]
