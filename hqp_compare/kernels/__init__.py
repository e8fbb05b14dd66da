"""Compiled (numba) kernels: the analytic strategies, SNS / Opt-SNS and the CLIK step.

Each accelerated computation exists twice: the pure-numpy reference (the strategy modules
:mod:`hqp_compare.strategies.projection` and :mod:`~hqp_compare.strategies.sns`, and the tasks
of :mod:`hqp_compare.robots`) and a kernel here, equal to it up to floating-point round-off
(``tests/test_kernels.py`` checks both on random and degenerate problems):

- :mod:`.projection`: the contributions ``qdot_k`` (augmented or successive projection) and
  the combination of ``unconstrained``, ``clip``, ``uniform`` or ``alpha``, in one call;
- :mod:`.sns` (on the saturation states of :mod:`.sns_states`): ``sns`` and ``sns-optimal``;
- :mod:`.planar_clik`: the simulator's task evaluation on a planar arm and its bookkeeping;
- :mod:`.robot_clik`: the same on a pinocchio robot, around pinocchio's kinematics (its
  reference: the tasks' own methods, to the bit);
- :mod:`.jacobi_svd`, :mod:`.pseudo_inverse`, :mod:`.null_space_bases`, :mod:`.linalg` and
  :mod:`.box`: the Jacobi SVDs, pseudo-inverse factors, bases, small products and box helpers
  they share; :mod:`.status` their status codes, :mod:`.tolerances` the tolerances both paths use;
- :mod:`.unowned`: views of a kernel's arguments without numba's reference counts (SNS's store);
- :mod:`.deferred_codegen`: machine code only for the kernels called from Python (the helpers
  they call keep their LLVM IR only).

:mod:`.backend` holds the numba/numpy switch and :func:`~.backend.jit`, the decorator of every
compiled function of the package. Per-step results that are pure round-off in both backends
(e.g. the ``alpha`` scale of a contribution with no freedom left) may differ.

Compilation. Kernels compile lazily on their first call and are cached on disk (``cache=True``),
so that later processes (the runner's workers included) load them instead of compiling:
see :func:`.warm_up.warm_up` for the costs. numba looks for a writable cache directory
(``NUMBA_CACHE_DIR``, ``__pycache__`` next to the source, its user-wide cache directory); where
there is none the kernels are compiled in every process instead. Editing a kernel's file or any
file of this package (the kernels it calls, the tolerances it reads) invalidates its cache.

This package imports only numpy, :mod:`hqp_compare.errors` and itself; numba is imported the
first time a kernel is compiled.
"""
