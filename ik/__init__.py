"""Inverse kinematics: a configuration that reaches a goal, clear of obstacles and of itself.

Each attempt is a CLF-CBF descent (:class:`planners.ClfCbfPlanner`) from one seed, polished by
damped Gauss-Newton steps under the same barrier rows, and verified independently before it is
returned; a position beyond the sum of the frame's links (:func:`reach`) is refused at once.
Imports only :mod:`robots`, :mod:`goals` and :mod:`planners` among the project's
packages.
"""

from ik.solver import IkAttempt, IkParams, IkResult, IkStatus, Reach, reach, solve_ik

__all__ = ["IkAttempt", "IkParams", "IkResult", "IkStatus", "Reach", "reach", "solve_ik"]
