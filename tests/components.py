"""Helpers for tests of component construction."""

import gc
import warnings

from amaranth.hdl import Fragment, UnusedElaboratable


def rejection(build):
    """``(type, message)`` of the error ``build()`` raises, or None. The half-built component
    it leaves is collected here, where its UnusedElaboratable warning is expected and
    silenced."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UnusedElaboratable)
        try:
            build()
        except (TypeError, ValueError) as error:
            result = type(error), str(error)
        else:
            result = None
        gc.collect()
    return result


def elaborated(component):
    """``component``, elaborated as a conversion would (so its UnusedElaboratable warning is
    not raised), for a test that reads what it states: its signature, its latency."""
    Fragment.get(component, None)
    return component
