"""Cartesian DMPs in pure numpy (no Drake, no torch).

from drake_polish.dmp import CartesianDmp
dmp = CartesianDmp.fit(t, p, q, n_basis=50)
t, p, q = dmp.rollout(dt=0.02, coupling=None)
C = dmp.target_coupling(t_c, p_c, q_c)
"""

from drake_polish.dmp.basis import PhaseKernels, phase, phase_velocity  # noqa: F401
from drake_polish.dmp.cartesian import (  # noqa: F401
    CartesianDmp,
    DmpState,
    DmpTrajectory,
    Rollout,
    fit_parameters,
    tcp_motion,
)
from drake_polish.dmp.expected_force import ExpectedForce  # noqa: F401
from drake_polish.dmp.skill import Skill, load_skill, save_skill  # noqa: F401
