"""Independent references for the physics tests: exact solutions (:mod:`.analytic`) and a
lumped-parameter scipy model (:mod:`.lumped`). Nothing here imports the wave solver
(only the model dataclasses of ``solver.model``)."""
