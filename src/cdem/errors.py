"""The user errors of cdem and the exit codes of the ``cdem`` command.

Every error that bad input can cause (a config key, an input file, a study config, a
command's argument) is a :class:`CdemError`: its message names the key or the file, and
``cdem`` prints it on one line and exits with :data:`EXIT_USER_ERROR`, before any output
is written.  A run whose integration blows up raises
:class:`cdem.sim.solver.SimulationDiverged` (:data:`EXIT_DIVERGED`).  Anything else is a
bug: ``cdem`` lets its traceback through (exit code 1, Python's own).

| exit code | meaning |
| --- | --- |
| 0 | done |
| 1 | a bug: an unexpected exception, with its traceback |
| 2 | bad input (:class:`CdemError`; an unwritable output, an argparse usage error) |
| 3 | the run diverged (:class:`~cdem.sim.solver.SimulationDiverged`) |
| 4 | a check found differences (:class:`DifferenceFound`: `cdem records index --check`, `cdem study compare-records`, `cdem study keep --refuse-different`, `cdem study harvest`) |
"""

from __future__ import annotations

EXIT_OK = 0
EXIT_BUG = 1
EXIT_USER_ERROR = 2
EXIT_DIVERGED = 3
EXIT_DIFFERENT = 4


class CdemError(ValueError):
    """Bad input: the message names the config key, file or argument.  (A ValueError too,
    so that code catching ValueError from the package keeps working.)"""


class DifferenceFound(CdemError):
    """A check that compares (records, kept files, an index) found differences; the message
    says which.  ``cdem`` exits with :data:`EXIT_DIFFERENT`."""
