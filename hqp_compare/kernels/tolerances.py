"""Numerical tolerances shared by the numpy reference path and the compiled kernels.

Each is defined here once; both paths import it, so they take the same rank, damping and
saturation decisions.
"""

#: float64 machine epsilon (``2^-52``): the scale of the Jacobi convergence test and of the
#: least-squares cutoff (``np.linalg.lstsq``'s default ``rcond``).
EPS = 2.220446049250313e-16
#: Relative tolerance (to ``max(1, s_max)``) under which a singular value counts as zero.
RANK_TOL = 1e-10
#: A block's LQ factors stand in for its SVD when the bound on its smallest singular value
#: clears the SVD's rank cut and damping threshold by this relative margin ...
LQ_MARGIN = 1e-6
#: ... and the bounds' condition number (``s_max`` bound over ``s_min`` bound) is under this:
#: the bounds' own round-off, about ``n eps cond``, then stays far inside the margin.
LQ_MAX_COND = 1e6
#: Relative excess over the box (to ``1 + max|bound|``) that counts as round-off of a scaling.
BOX_ROUNDOFF = 1e-12
#: SNS: smallest singular value of the saturated rows ``Z_S`` of the null-space basis (norm ~1)
#: under which a joint counts as not movable by the current task (fixed by the tasks above).
SATURABLE_TOL = 1e-8
#: SNS: a saturation leaving ``J_k Pbar`` with ``s_min <= COND_TOL * s_max`` is rank-deficient.
COND_TOL = 1e-8
#: Opt-SNS: a multiplier wrong-signed by more than this (relative to ``max(1, |y|_inf)``, ``y``
#: the move in the free space) releases its saturated joint.
MULTIPLIER_TOL = 1e-10
#: Opt-SNS: the multipliers come from an LQ factorisation of the working set's rows unless a
#: diagonal entry of its triangle is not above this times the largest (nearly rank-deficient
#: rows), when the SVD gives their minimum-norm least-squares value.
MULTIPLIER_RANK_TOL = 1e-8
#: Opt-SNS: components of a step direction ``d`` under ``STEP_TOL (1 + |d|_inf)`` block nothing.
STEP_TOL = 1e-14
