"""gyrostab: a gateware generator for FPGA attitude stabilisation.

Implements, in Amaranth HDL, the system of M. J. Stepaniak, M. Uijt de Haag and F. van Graas,
"Field Programmable Gate Array-Based Attitude Stabilization" (2008). The gateware lives in
:mod:`hdl`, the bit-accurate models and analyses in :mod:`sim`, the board in :mod:`boards`;
this package holds the command-line tools (:mod:`gyrostab.cli`) and the resource report.
"""

from importlib.metadata import version as _version, PackageNotFoundError

try:
    __version__ = _version("gyrostab")
except PackageNotFoundError:        # running from a source tree that is not installed
    __version__ = "0+unknown"
