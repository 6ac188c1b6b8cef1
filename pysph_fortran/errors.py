"""Exceptions, and the glue that turns the extension's status codes into them.

The Fortran API reports failure through an integer status and a message:

====== ================================ =====================
status meaning                          exception
====== ================================ =====================
0      success                          (none)
2      bad case file or bad input       :class:`CaseError`
3      the run failed (NaN, dt collapse) :class:`SimulationError`
4      reading or writing a file failed :class:`ResultsIOError`
====== ================================ =====================

Any other non-zero status raises the base class :class:`PysphError`.

This module also holds two small helpers shared by the modules that talk to
the compiled extension: :func:`load_api`, which imports ``_core`` on first
use, and :func:`_text`, which decodes the character values f2py returns.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "PysphError",
    "CaseError",
    "SimulationError",
    "ResultsIOError",
    "STATUS_OK",
    "STATUS_CASE",
    "STATUS_RUNTIME",
    "STATUS_IO",
    "raise_for_status",
    "load_api",
]

STATUS_OK = 0
STATUS_CASE = 2
STATUS_RUNTIME = 3
STATUS_IO = 4


class PysphError(Exception):
    """Base class of every error raised by :mod:`pysph_fortran`."""


class CaseError(PysphError):
    """The case description is invalid (status 2)."""


class SimulationError(PysphError):
    """The simulation failed while running (status 3)."""


class ResultsIOError(PysphError, OSError):
    """A results or case file could not be read or written (status 4)."""


_EXCEPTIONS = {
    STATUS_CASE: CaseError,
    STATUS_RUNTIME: SimulationError,
    STATUS_IO: ResultsIOError,
}


def _text(value) -> str:
    """Decode a character value coming from f2py or h5py into a clean ``str``.

    Accepts ``str``, ``bytes``, ``numpy.bytes_`` and numpy arrays of dtype
    ``S``/``S1``/``U`` (or of small unsigned integers).  Null bytes are
    treated as padding; leading and trailing blanks are removed.
    """
    if value is None:
        return ""
    if isinstance(value, str):
        text = value
    elif isinstance(value, (bytes, bytearray, np.bytes_)):
        text = bytes(value).decode("utf-8", errors="replace")
    elif isinstance(value, np.ndarray):
        kind = value.dtype.kind
        if kind == "S":
            text = b"".join(value.ravel().tolist()).decode("utf-8", errors="replace")
        elif kind == "U":
            text = "".join(value.ravel().tolist())
        elif kind in "ui":
            text = bytes(value.astype(np.uint8).ravel().tolist()).decode(
                "utf-8", errors="replace"
            )
        else:
            text = str(value)
    else:
        text = str(value)
    return text.replace("\x00", " ").strip()


def raise_for_status(status, message="", context: str | None = None) -> None:
    """Raise the exception matching a Fortran status code; do nothing for 0.

    Parameters
    ----------
    status:
        Integer status returned by an API call.
    message:
        The accompanying message (``str``, ``bytes`` or a character array).
    context:
        Optional prefix, e.g. the name of the file involved.
    """
    status = int(status)
    if status == STATUS_OK:
        return
    text = _text(message) or f"unspecified error (status {status})"
    if context:
        text = f"{context}: {text}"
    raise _EXCEPTIONS.get(status, PysphError)(text)


_API = None


def load_api():
    """Return the ``pysph_api`` module of the compiled extension.

    The extension is imported only on first use so that the pure-Python parts
    of the package (``Case``, ``Results``, plotting) work without it.

    Raises
    ------
    ImportError
        With an explanation when ``pysph_fortran._core`` is not built.
    """
    global _API
    if _API is None:
        try:
            from . import _core
        except ImportError as exc:
            raise ImportError(
                "the compiled extension pysph_fortran._core is not available "
                f"({exc}). Build and install the package (for example "
                "`pip install .` from the source tree) to run simulations; "
                "Case, Results and the plotting helpers work without it."
            ) from exc
        _API = _core.pysph_api
    return _API
