"""Hang-dry (thesis 6.2): two mobile manipulators fetch a cloth, carry it around 0..3 boxes and
hang it on a hanger, in six phases learned as a seg-PDMP from 20 optimized demonstrations.

Modules
-------
settings     ``configs/hang-dry.toml`` as validated dataclasses; the six phase names.
body         the robots' and the cloth's dimensions read from the simulator's URDF files,
             forward and inverse kinematics of the 4-DoF arm on its differential-drive base.
environment  the JSON environment (starts, pile, hanger, boxes) and its parsing.
layout       the via-points that end each phase, the environments' feasibility checks, the
             20 demonstration environments and the random held-out family.
geometry     exact clearances of bases, arms and the held cloth; the cloth's length check.
optimizer    the demonstrator: one casadi/IPOPT trajectory optimization per phase.
demos        the demonstration set: parallel generation, cache, committed copy in ``data/``.
features     each phase's environment parameters and the situation features of the decision.
online       the online planner: decide, aim, plan (closed form), check, search if needed.
scenario     :class:`HangDry`: learning, planning, validation, Table 6.2, figures.
plots        thesis Fig. 6.7-6.9 (matplotlib, imported on demand).

State ``q = [x, y, psi, q1..q4]`` of the left robot then the right robot (N = 14).
"""

from planner.scenarios.hangdry.scenario import HangDry, expected_sequence
from planner.scenarios.hangdry.settings import PHASES, HangDryConfig

__all__ = ["HangDry", "HangDryConfig", "PHASES", "expected_sequence"]
