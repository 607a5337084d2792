"""Learners: RAM-Rmax (the paper's Algorithm 1), Rmax and Q-learning, the combination-lock
learners of the paper's "Learning Problems and Analysis" section, and MetRAMRmax (RAM-Rmax
that learns the types from candidate features; docs/learned-types.md), and TypeModel, a learned
t as a file that carries to other environments by type name (docs/transfer.md).

All follow the protocol of :mod:`ramrl.agents.base` (``begin_episode``, ``act``,
``observe``, ``state_dict`` / ``load_state_dict``, ``save`` / ``load``).
"""

from ramrl.agents.base import Agent, AgentBase
from ramrl.agents.explorer import Explorer, KappaOnlyRmax, eta_only_rmax
from ramrl.agents.met_ram_rmax import MetRAMRmax
from ramrl.agents.q_learning import QLearning
from ramrl.agents.ram_rmax import RAMRmax
from ramrl.agents.rmax import Rmax
from ramrl.agents.type_model import TypeModel

__all__ = ["Agent", "AgentBase", "Explorer", "KappaOnlyRmax", "MetRAMRmax", "QLearning",
           "RAMRmax", "Rmax", "TypeModel", "eta_only_rmax"]
