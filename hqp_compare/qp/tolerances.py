"""Tolerances of the QP solver layer (relative to ``1 + |b|`` for each finite bound ``b`` unless
stated); the acceptance checks (a)-(d) and pipeline steps are those of :mod:`hqp_compare.qp`."""

#: Default constraint violation beyond which an uncertified answer is rejected (check c).
FEASIBILITY_TOL = 1e-6
#: Default objective excess over the reference point, relative to ``1 + |f(z_ref)|``, beyond
#: which an answer is rejected (check d).
OBJECTIVE_TOL = 1e-8
#: Widening of the constraints for the degenerate-vertex retry (step 5).
BOX_MARGIN = 1e-7
#: Distances to a bound tried, in order, by :func:`~.polish.polish` to guess the active set.
ACTIVE_TOLS = (1e-9, 1e-7, 1e-5, 1e-3)
#: Stationarity residual of a KKT certificate, relative to ``1 + |q| + |lam|`` (or ``|P z + q|``).
KKT_TOL = 1e-9
#: Slack within which a certified point satisfies its constraints and sits on its active ones.
CERTIFICATE_SLACK = 1e-12
#: Distance to a bound (relative to ``1 + |b|``) at which a row of an accepted answer is guessed
#: active for the next step's warm start (only a guess: the next answer is certified).
ACTIVE_GUESS_TOL = 1e-9
#: Components of a step ``C s`` under ``STEP_TOL (1 + |C s|_inf)`` block nothing in the primal
#: active-set iterations of :func:`~.active_set.primal_active_set`.
STEP_TOL = 1e-14
