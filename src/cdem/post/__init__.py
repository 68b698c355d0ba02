"""Post-processing of run files: fragments and grading (:mod:`.fragments`), the study
summary (:mod:`.summary`), diagnostics of the final state (:mod:`.diagnostics`).
Reads datasets only; never reruns physics.  Code version: ``code_version("post")``."""
