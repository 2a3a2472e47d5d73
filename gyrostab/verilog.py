"""Verilog output: the converter every emitted file goes through, and the files of the
registered blocks (:mod:`gyrostab.blocks`), each with a header naming generator and
parameters. This module imports nothing of the project but its version, so that the boards can
use the converter without building the block registry.

Why not ``amaranth.back.verilog.convert`` as it is: it keeps the design's processes as
``always @*`` blocks (Yosys ``proc -nomux``). A process that drives some bits of a signal only
with constants, such as a unit's ``sub`` input a configuration never sets, becomes
``always @* x[48] = 1'h0;``. That block has an empty sensitivity list, so event-driven
simulators (Icarus Verilog; ISim and ModelSim alike) never run it and the bits stay ``x``.
Synthesis and Verilator are unaffected (upstream: amaranth issue 1629). :func:`convert`
lowers the processes completely (``proc``: multiplexers and flip-flops), so the Verilog has
continuous assignments and clocked blocks only and simulates the same everywhere.
"""

import hashlib
import os
import re

from amaranth.back import rtlil
from amaranth.hdl import Const, Fragment, Value
from amaranth.hdl._ir import PortDirection     # as amaranth.back.rtlil.convert uses it
from amaranth.lib import wiring
# The Yosys Amaranth itself runs (its built-in one unless AMARANTH_USE_YOSYS says otherwise).
from amaranth._toolchain.yosys import find_yosys

from . import __version__


__all__ = ["signature_ports", "convert", "convert_with_names", "portable_sources",
           "rtlil_to_verilog", "header", "emit_verilog", "CACHE_VARIABLE"]


#: The environment variable naming a directory that keeps conversions, by their Yosys script
#: and Yosys's version (unset: every conversion runs Yosys).
CACHE_VARIABLE = "GYROSTAB_VERILOG_CACHE"


#: Attributes that only mean something to Amaranth (as ``strip_internal_attrs`` removes them).
_INTERNAL_ATTRS = ("generator", "top", "src", "amaranth.hierarchy", "amaranth.decoding")


_ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
_SITE = os.sep + "site-packages" + os.sep
_SOURCE_FILE = re.compile(r'(?<=[" |])(/[^":|]+)(?=:)')


def _portable(path):
    # The project's files from its root, installed packages' from site-packages.
    if path.startswith(_ROOT + os.sep):
        return os.path.relpath(path, _ROOT)
    if _SITE in path:
        return path.split(_SITE, 1)[1]
    return os.path.basename(path)


def portable_sources(text):
    """The RTLIL ``text`` with the absolute paths of its ``src`` attributes made portable
    (relative to the project, or to site-packages), so that every checkout emits the same
    bytes."""
    return re.sub(r'attribute \\src "[^"]*"',
                  lambda attr: _SOURCE_FILE.sub(lambda f: _portable(f[1]), attr[0]), text)


def rtlil_to_verilog(text, strip_internal_attrs=False):
    """Verilog for the RTLIL ``text``, its processes lowered (see the module docstring) and
    its source locations portable (:func:`portable_sources`)."""
    script = [f"read_rtlil <<rtlil\n{portable_sources(text)}\nrtlil", "proc -norom",
              "memory_collect"]
    if strip_internal_attrs:
        removes = " ".join(f"-remove {a}" for a in _INTERNAL_ATTRS)
        script += [f"attrmap {removes}", f"attrmap -modattr {removes}"]
    # Without -norename: Yosys's internal names ($procmux$N) would name Verilog functions.
    script.append("write_verilog")
    return _run_cached("\n".join(script))


def _yosys():
    # The Yosys every conversion runs (and whose version a kept one is keyed by).
    return find_yosys(lambda version: version >= (0, 40))


def _run_cached(script):
    yosys = _yosys()
    cache = os.environ.get(CACHE_VARIABLE)
    if not cache:
        return yosys.run(["-q", "-"], script)
    key = hashlib.sha256(f"{yosys.__name__} {yosys.version()}\n{script}".encode()).hexdigest()
    path = os.path.join(cache, key[:32] + ".v")
    if os.path.exists(path):
        with open(path) as f:
            return f.read()
    text = yosys.run(["-q", "-"], script)
    os.makedirs(cache, exist_ok=True)
    partial = f"{path}.{os.getpid()}"
    with open(partial, "w") as f:
        f.write(text)
    os.replace(partial, path)           # whole or not at all, for a process reading it
    return text


def signature_ports(component):
    """The ports of ``component``'s signature, named and directed as
    ``amaranth.back.rtlil.convert`` names them, without its constant members: an always-ready
    stream's ``ready`` is the constant 1, not a wire, and Amaranth makes no port of it."""
    ports = {}
    for path, member, value in component.signature.flatten(component):
        value = Value.cast(value)
        if isinstance(value, Const):
            continue
        direction = PortDirection.Input if member.flow == wiring.In else PortDirection.Output
        ports["__".join(map(str, path))] = (value, direction)
    return ports


def convert(elaboratable, name="top", ports=None):
    """Verilog for ``elaboratable`` (a component's ports come from its signature)."""
    if ports is None and isinstance(elaboratable, wiring.Component):
        ports = signature_ports(elaboratable)
    return rtlil_to_verilog(rtlil.convert(elaboratable, name=name, ports=ports))


def convert_with_names(component, name="top"):
    """:func:`convert` of a component, and where its signals went: a map from each signal
    to its Verilog ``(module, ..., wire)`` (the module path is the instance path)."""
    # As amaranth.back.rtlil.convert, which drops the names.
    text, names = rtlil.convert_fragment(Fragment.get(component, None),
                                         signature_ports(component), name)
    return rtlil_to_verilog(text), names


def header(block):
    params = ", ".join(f"{k}={v}" for k, v in block.params.items()) or "none"
    return (f"// {block.name}: {block.title}\n"
            f"// Generated by gyrostab {__version__} (Amaranth HDL); do not edit.\n"
            f"// Parameters: {params}\n")


def emit_verilog(out_dir, blocks, progress=None):
    """Write ``<name>.v`` for every :class:`gyrostab.blocks.Block` of ``blocks`` into
    ``out_dir``; return the paths. ``progress(name)`` is called after each block."""
    os.makedirs(out_dir, exist_ok=True)
    paths = []
    for block in blocks:
        text = convert(block.build(), name=block.name)
        path = os.path.join(out_dir, f"{block.name}.v")
        with open(path, "w") as f:
            f.write(header(block) + text)
        paths.append(path)
        if progress is not None:
            progress(block.name)
    return paths
