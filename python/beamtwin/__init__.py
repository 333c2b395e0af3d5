"""The beamtwin digital twin from Python.

A thin layer over the Rust library (the extension module ``beamtwin._beamtwin``): the same
backend, tick loop, laws and log reader as the ``beamtwin`` command line.

- :class:`Twin` — the twin a tick at a time under your D/A command (``reset``, ``step``,
  ``step_many`` with the loop in Rust, ``modes``, ``linearize``, ``tick_s``).
- :class:`TwinBatch` — several twins stepped together in parallel (the vector env's).
- :class:`Law` — a shipped law (``"apf"``, ...) or a controller file, stepped on samples.
- :func:`simulate` — one whole run as ``beamtwin simulate`` does it.
- :func:`read_log` — every channel of an MCAP run log as NumPy columns.
- :func:`modes` — the band table of a rig.
- :func:`identify`, :func:`compare` — what ``beamtwin identify`` and ``compare`` print as JSON.
- :mod:`beamtwin.gym` — a Gymnasium environment, ``beamtwin/Beam-v0``.

Errors of the library raise :class:`BeamtwinError` (a ``ValueError``) naming the key, argument
or file.
"""

from ._beamtwin import BeamtwinError, Law, Twin, TwinBatch, __version__, compare, identify, modes, read_log, simulate

__all__ = [
    "BeamtwinError",
    "Law",
    "Twin",
    "TwinBatch",
    "__version__",
    "compare",
    "identify",
    "modes",
    "read_log",
    "simulate",
]
