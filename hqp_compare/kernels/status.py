"""Status codes returned by the kernels (one numbering for all of them)."""

#: Success.
OK = 0
#: A scaled command left the box by more than round-off (the box excludes zero).
BOX_FAILED = 1
#: A Jacobi SVD did not converge (non-finite input).
NO_CONVERGENCE = 2
#: SNS: a saturation state that cannot hold (rank-deficient or unsaturable).
REJECTED = 3
#: A task's entries are huge or tiny: rescale it as a whole (``balanced``), then solve again.
RESCALE = 4
#: A kernel's work space is smaller than it needs (a caller's mistake).
SMALL_WORK = 5
#: The rows of a stack need the general path (a fixed joint, a zero row, a task without rows).
GENERAL = 6
