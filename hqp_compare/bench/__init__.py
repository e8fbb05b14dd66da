"""The step-time benchmark (``hqp-compare bench``): the timing of every strategy
(:mod:`.benchmark`) and its URDF robot cases (:mod:`.robots`)."""
