"""The QP solver layer: one interface over qpsolvers and the persistent native objects of daqp,
proxsuite (proxqp) and OSQP.

Every backend solves one small dense problem

    minimize    f(z) = 1/2 z^T P z + q^T z
    subject to  lb <= C z <= ub            (C = None: the plain box lb <= z <= ub)

with ``P`` of shape ``(d, d)`` symmetric positive definite (daqp and quadprog need definiteness;
the callers add a tiny regularisation), ``C`` of shape ``(m, d)`` and finite ``lb <= ub``.

Pipeline of :meth:`.backend.QPBackend.solve`, each step tried only if the previous ones gave
nothing:

1. the unconstrained minimiser ``-P^{-1} q`` (Cholesky), if it is feasible: exact, no solver call;
2. ``d = 1``: the closed form (interval of feasible ``z``, clamped minimiser): exact;
3. the solver, warm-started where the backend keeps state (see below), then cold on a fresh
   object if the warm answer is not accepted;
4. :func:`.polish.polish` from the caller's reference point ``z_ref`` (known feasible), ending
   with a primal active-set method started there;
5. the solver on the constraints widened by ``BOX_MARGIN (1 + |b|)`` at each bound ``b``, its
   answer then polished against the true constraints -- a degenerate vertex (``z_ref`` on many
   constraints at once) makes active-set solvers report "infeasible" and interior points stall.

Infinite bounds are unbounded sides: rows with both sides infinite are dropped before step 1, and
every tolerance refers to each side's own finite bound (``certify.side_scales``).

Acceptance of a solver answer ``z`` (steps 3 and 5). :func:`.polish.polish` first refines ``z``
on the face of its active constraints and returns a point only with a KKT certificate of
optimality; such a point is accepted whatever status the solver reported (a certificate is a
proof). Otherwise ``z`` itself is accepted only if all of these hold:

a. the backend reported success (daqp exit flag 1, proxqp ``PROXQP_SOLVED``, OSQP ``solved``,
   qpsolvers ``Solution.found`` not False); raised exceptions count as failures;
b. ``z`` is finite with shape ``(d,)``;
c. ``z`` is feasible within ``feasibility_tol (1 + |b|)`` of each finite bound ``b``;
d. when the caller gives a feasible reference point ``z_ref``,
   ``f(z) <= f(z_ref) + objective_tol (1 + |f(z_ref)|)``: a solver stopping early or misled by a
   warm start can never return something worse than a point we already have.

Persistence and warm starts. With ``warm_start=True`` the daqp, proxqp and OSQP backends keep one
solver object per *slot*, a hashable key chosen by the caller (e.g. the level index and the level's
size), update its data in place and start from that slot's previous solution (daqp: its previous
working set; proxqp: ``WARM_START_WITH_PREVIOUS_RESULT``; OSQP: its previous primal and dual
iterates). A warm answer that is not accepted is never returned: the same problem is solved again
cold on a fresh object, and only that answer counts (proxsuite 0.8 misreports "primal infeasible"
after some warm starts; see ``docs/pitfalls.md#proxqp-warm-start``). The other backends go through
``qpsolvers.solve_problem`` and are stateless. With ``warm_start=False`` every problem is solved on
a fresh object from scratch. :meth:`.backend.QPBackend.reset` forgets every slot.

Modules: :mod:`.solvers` (which solvers exist, their default settings and
:func:`~.solvers.make_backend`), :mod:`.backend` (the interface and the pipeline), one module per
backend (:mod:`.daqp_backend`, :mod:`.proxqp_backend`, :mod:`.osqp_backend`,
:mod:`.qpsolvers_backend`), :mod:`.answer` (:class:`~.answer.QPAnswer`), :mod:`.certify` (checks
b-d and the KKT certificate), :mod:`.polish` (step 4 and the refinement of answers),
:mod:`.one_variable` (step 2) and :mod:`.tolerances` (``BOX_MARGIN`` and the other tolerances);
before any of it, the strategies' warm starts on the previous step's active sets, compiled and
certified: :mod:`.active_set` (the face solves and ``weighted``'s QP) and :mod:`.cascade`
(``hqp``'s levels and whole cascade).
The layer knows nothing of strategies; a solver's package is imported when its first backend is
made. Errors are :class:`~hqp_compare.errors.BackendError`.
"""
