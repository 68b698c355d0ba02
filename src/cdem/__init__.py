"""cdem-impact: Continuum-Discontinuum Element Method for impact crushing of brittle particles."""

from importlib.metadata import PackageNotFoundError
from importlib.metadata import version as _version

try:
    __version__ = _version("cdem-impact")
except PackageNotFoundError:  # running from a source tree without installation
    __version__ = "0.0.0+unknown"
