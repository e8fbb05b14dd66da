"""The step-time benchmark (``hqp-compare bench``): the timing of every strategy
(:mod:`.benchmark`), its URDF robot cases (:mod:`.robots`) and its peers, other IK libraries
timed on the same problems (:mod:`.peers`)."""
