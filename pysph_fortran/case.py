"""Case descriptions: the Fortran namelist file, as Python dictionaries.

A case file holds the namelist groups ``&run`` and ``&sph`` (once each)
followed by any number of ``&material``, ``&particles`` and ``&wall`` groups::

    &run
        name = 'sod'
        dimension = 1
        t_end = 0.2
    /
    &material
        id = 1
        model = 'ideal_gas'
        gamma = 1.4
    /

:class:`Case` reads such files with :mod:`f90nml` and writes them with its
own small writer, which quotes strings, writes logicals as ``.true.`` /
``.false.`` and writes floats with :func:`repr` so that every value reads
back bit for bit.
"""

from __future__ import annotations

import copy
import functools
import math
import numbers
import os
import re
import tempfile
from pathlib import Path

import numpy as np

from .errors import CaseError, ResultsIOError, load_api, raise_for_status

__all__ = ["Case", "describe_parameters", "format_value", "parameter_default"]

#: Groups that appear at most once, in the order they are written.  ``&reference`` (what the
#: studies measure the case against) is written only when it has parameters.
SINGLE_GROUPS = ("run", "sph", "reference")
#: Repeated groups: file group name -> ``Case`` attribute.
REPEATED_GROUPS = {"material": "materials", "particles": "particles", "wall": "walls"}

_NAME = re.compile(r"^[A-Za-z][A-Za-z0-9_]*$")
_MAX_LINE = 100


def _format_scalar(value) -> str:
    """Format one scalar as Fortran namelist input."""
    if value is None:
        return ""  # a null value inside a list
    if isinstance(value, (bool, np.bool_)):
        return ".true." if value else ".false."
    if isinstance(value, numbers.Integral):
        return str(int(value))
    if isinstance(value, numbers.Real):
        return repr(float(value))
    if isinstance(value, numbers.Complex):
        value = complex(value)
        return f"({value.real!r}, {value.imag!r})"
    if isinstance(value, (bytes, np.bytes_)):
        value = bytes(value).decode()
    if isinstance(value, str):
        return "'" + value.replace("'", "''") + "'"
    raise TypeError(f"cannot write a value of type {type(value).__name__} to a namelist")


def format_value(value) -> str | None:
    """Format a parameter value as namelist input; ``None`` means "omit it".

    Lists, tuples and numpy arrays become comma-separated values (``None``
    items become null values); empty sequences and ``None`` are omitted.
    """
    if value is None:
        return None
    if isinstance(value, np.ndarray):
        value = value.tolist()
    if isinstance(value, (list, tuple)):
        items = list(value)
        while items and items[-1] is None:
            items.pop()
        if not items:
            return None
        return ", ".join(_format_scalar(item) for item in items)
    if isinstance(value, dict):
        raise TypeError("nested (derived-type) parameters are not supported")
    return _format_scalar(value)


def _wrap(key: str, text: str, indent: str = "    ") -> list[str]:
    """Split a long ``key = v1, v2, ...`` assignment over several records."""
    line = f"{indent}{key} = {text}"
    if len(line) <= _MAX_LINE or ", " not in text or "'" in text:
        return [line]
    lines, current = [], f"{indent}{key} ="
    for item in text.split(", "):
        if len(current) + len(item) + 2 > _MAX_LINE and not current.endswith("="):
            lines.append(current + ",")
            current = indent * 2 + item
        else:
            current += (" " if current.endswith("=") else ", ") + item
    lines.append(current)
    return lines


def _plain(value):
    """Convert f90nml containers to plain Python lists and dicts."""
    if isinstance(value, dict):
        return {str(k).lower(): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    return value


def _group(params, where: str) -> dict:
    """Validate and normalise one group: a new dict with lower-case keys."""
    if params is None:
        return {}
    if not isinstance(params, dict):
        raise TypeError(f"{where} must be a dict, not {type(params).__name__}")
    group = {}
    for key, value in params.items():
        if not isinstance(key, str) or not _NAME.match(key):
            raise CaseError(f"invalid parameter name {key!r} in {where}")
        group[key.lower()] = copy.deepcopy(value)
    return group


class Case:
    """An SPH case: the namelist groups of a case file.

    Parameters
    ----------
    run, sph:
        Parameters of the ``&run`` and ``&sph`` groups.
    reference:
        The optional ``&reference`` group: the error metric and reference value that
        ``pysph-fortran study`` measures the case against.
    materials, particles:
        One dict per ``&material`` / ``&particles`` group, in file order.

    Parameter names are case-insensitive in Fortran and are stored in lower
    case.  Values may be ``int``, ``float``, ``bool``, ``str`` or lists of
    those; ``None`` values are not written, so the solver uses its default.
    A one-element list is written as a single value, so it reads back as a
    scalar; ``==`` treats the two as equal.
    """

    def __init__(self, run=None, sph=None, materials=None, particles=None, walls=None, reference=None):
        self.run = _group(run, "&run")
        self.sph = _group(sph, "&sph")
        self.reference = _group(reference, "&reference")
        self.materials = [_group(m, "&material") for m in (materials or [])]
        self.particles = [_group(p, "&particles") for p in (particles or [])]
        self.walls = [_group(w, "&wall") for w in (walls or [])]

    # -- reading -----------------------------------------------------------
    @classmethod
    def from_string(cls, text: str) -> "Case":
        """Parse case-file text (Fortran namelist syntax)."""
        import f90nml  # imported lazily: only needed for reading

        try:
            namelist = f90nml.reads(text)
        except Exception as exc:  # f90nml raises assorted exception types
            raise CaseError(f"cannot parse case file: {exc}") from exc
        groups = {"run": None, "sph": None, "reference": None, "materials": [], "particles": [], "walls": []}
        for name, value in namelist.items():
            name = name.lower()
            # f90nml gives one Namelist for a group that appears once and a
            # list-like Cogroup when it is repeated.
            entries = list(value) if isinstance(value, (list, tuple)) else [value]
            if name in SINGLE_GROUPS:
                if len(entries) != 1:
                    raise CaseError(f"group &{name} appears {len(entries)} times")
                groups[name] = _plain(entries[0])
            elif name in REPEATED_GROUPS:
                groups[REPEATED_GROUPS[name]].extend(_plain(e) for e in entries)
            else:
                known = ", ".join("&" + g for g in (*SINGLE_GROUPS, *REPEATED_GROUPS))
                raise CaseError(f"unknown namelist group &{name} (expected {known})")
        return cls(**groups)

    @classmethod
    def from_file(cls, path) -> "Case":
        """Read a case file."""
        text = Path(path).read_text()
        try:
            return cls.from_string(text)
        except CaseError as exc:
            raise CaseError(f"{path}: {exc}") from None

    # -- writing -----------------------------------------------------------
    def groups(self):
        """Yield ``(group_name, params)`` in file order."""
        for name in SINGLE_GROUPS:
            params = getattr(self, name)
            if name == "reference" and not any(v is not None for v in params.values()):
                continue  # optional: an empty &reference would lack its required metric
            yield name, params
        for name, attr in REPEATED_GROUPS.items():
            for params in getattr(self, attr):
                yield name, params

    def to_string(self) -> str:
        """Return the case as namelist text that the Fortran solver reads."""
        lines = []
        for name, params in self.groups():
            lines.append(f"&{name}")
            for key, value in params.items():
                text = format_value(value)
                if text is not None:
                    lines.extend(_wrap(key, text))
            lines.append("/")
            lines.append("")
        return "\n".join(lines)

    def write(self, path) -> Path:
        """Write the case file to *path* and return the path."""
        path = Path(path)
        path.write_text(self.to_string())
        return path

    # -- editing -----------------------------------------------------------
    def copy(self) -> "Case":
        """Return a deep copy."""
        return copy.deepcopy(self)

    def add_material(self, **params) -> dict:
        """Append a ``&material`` group and return its dict.

        When no ``id`` is given, the next free integer id is assigned.
        """
        group = _group(params, "&material")
        if group.get("id") is None:
            ids = [m.get("id") for m in self.materials]
            next_id = max([i for i in ids if isinstance(i, int)], default=0) + 1
            group = {"id": next_id, **{k: v for k, v in group.items() if k != "id"}}
        self.materials.append(group)
        return group

    def add_particles(self, **params) -> dict:
        """Append a ``&particles`` (generator) group and return its dict."""
        group = _group(params, "&particles")
        self.particles.append(group)
        return group

    def add_wall(self, **params) -> dict:
        """Append a ``&wall`` (rigid frictionless plane) group and return its dict."""
        group = _group(params, "&wall")
        self.walls.append(group)
        return group

    # -- convenience -------------------------------------------------------
    @property
    def name(self) -> str | None:
        """The case name, ``run.name``."""
        return self.run.get("name")

    @property
    def dimension(self) -> int | None:
        """The spatial dimension, ``run.dimension``."""
        return self.run.get("dimension")

    def material(self, material_id) -> dict | None:
        """Return the material group with the given ``id`` (or ``None``)."""
        for group in self.materials:
            if group.get("id") == material_id:
                return group
        return None

    def check(self) -> None:
        """Validate the case with the Fortran reader; raise :class:`CaseError`.

        Requires the compiled extension.
        """
        api = load_api()
        with tempfile.TemporaryDirectory(prefix="pysph_case_") as tmp:
            path = self.write(Path(tmp) / "case.nml")
            status, message = api.api_check_case(str(path))
        raise_for_status(status, message)

    def __eq__(self, other):
        if not isinstance(other, Case):
            return NotImplemented
        return _same(list(self.groups()), list(other.groups()))

    def __repr__(self):
        return (
            f"Case(run={self.run!r}, sph={self.sph!r}, "
            f"materials={self.materials!r}, particles={self.particles!r}, walls={self.walls!r}, "
            f"reference={self.reference!r})"
        )


def _same(a, b) -> bool:
    """Equality as the Fortran reader sees it.

    ``None`` values are ignored (they are not written), NaN equals NaN, and a
    one-element list equals its element: ``x_min = 0.5`` and ``x_min = [0.5]``
    give the same namelist input, and read back as the scalar.
    """
    if isinstance(a, (list, tuple)) and len(a) == 1 and not isinstance(b, (list, tuple)):
        a = a[0]
    if isinstance(b, (list, tuple)) and len(b) == 1 and not isinstance(a, (list, tuple)):
        b = b[0]
    if isinstance(a, dict) and isinstance(b, dict):
        a = {k: v for k, v in a.items() if v is not None}
        b = {k: v for k, v in b.items() if v is not None}
        return a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    return bool(a == b)


def describe_parameters(fmt: str = "text") -> str:
    """Return the table of case parameters known to the solver.

    Parameters
    ----------
    fmt:
        ``'text'`` (aligned plain text) or ``'markdown'``.

    Requires the compiled extension.
    """
    if fmt not in ("text", "markdown"):
        raise ValueError(f"fmt must be 'text' or 'markdown', not {fmt!r}")
    api = load_api()
    with tempfile.TemporaryDirectory(prefix="pysph_describe_") as tmp:
        path = os.path.join(tmp, "parameters.txt")
        status, message = api.api_describe(path, fmt)
        raise_for_status(status, message)
        try:
            with open(path, encoding="utf-8", errors="replace") as stream:
                return stream.read()
        except OSError as exc:
            raise ResultsIOError(f"parameter table was not written: {exc}") from exc


@functools.lru_cache(maxsize=1)
def _table_defaults() -> dict:
    """{(group, name): default as written} from the solver's own parameter table."""
    table, group = {}, None
    for line in describe_parameters("text").splitlines():
        if line.startswith("&"):
            group = line[1:].strip()
        elif group and line.startswith("  ") and not line.startswith("   "):
            fields = re.split(r"\s{2,}", line.strip())
            if len(fields) >= 3:
                table[(group, fields[0])] = fields[2]
    return table


def parameter_default(group: str, name: str):
    """The solver's default of ``&group name``, read from its parameter table (the one place
    defaults are kept): a float, bool or str, or None for a required parameter.

    Raises KeyError for a parameter the table does not have.
    """
    text = _table_defaults()[(group, name)]
    if text == "(required)":
        return None
    if text in (".true.", ".false."):
        return text == ".true."
    if len(text) >= 2 and text[0] == text[-1] == "'":
        return text[1:-1]
    try:
        return float(text)
    except ValueError:
        return text
