"""The simulator: blocks and springs (:mod:`.topology`), the numba step (:mod:`.kernels`),
the time loop (:mod:`.solver`), checkpoints, progress, and one impact run to a dataset
(:mod:`.run`).  Everything a run's result depends on lives here: its files are the
simulation code version (:func:`cdem.io.code_version` ``("sim")``)."""
