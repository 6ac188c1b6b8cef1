"""Reading simulation results (HDF5 files in the H5Part layout).

A results file holds one group per output frame, ``Step#0``, ``Step#1``, ...,
each with attributes ``TimeValue`` and ``Step`` and one 1-D dataset per
particle field (``x``, ``vx``, ``rho``, ...), plus a ``/case`` group with the
case text and resolved parameters and a ``/run`` group with the run status
and wall-clock timings.

Files of killed or failed runs are readable too: nothing here assumes the
run completed.

The solver also writes an XDMF sidecar ``<stem>.xmf`` beside each results
file (ParaView opens it as a time series of particle sets); :func:`write_xdmf`
writes the same sidecar for an existing file, e.g. one from an older version.
"""

from __future__ import annotations

import os
import re
from pathlib import Path

import h5py
import numpy as np

from .case import REPEATED_GROUPS, SINGLE_GROUPS, Case
from .errors import ResultsIOError, _text

__all__ = ["Results", "WALL_PHASES", "write_xdmf", "xdmf_path"]

#: Wall-clock timing attributes of ``/run``, in pipeline order.
WALL_PHASES = ("search", "density", "forces", "update", "output")

_FRAME = re.compile(r"^Step#(\d+)$")
_PARAM = re.compile(r"^(\w+)(?:\((\d+)\))?\.(\w+)$")


def _decode(value):
    """Turn an HDF5 attribute value into a plain Python value."""
    if isinstance(value, (bytes, np.bytes_, str)):
        return _text(value)
    if isinstance(value, np.ndarray):
        if value.dtype.kind in "SUO":
            items = [_decode(v) for v in value.ravel().tolist()]
            return items[0] if value.ndim == 0 else items
        return value.item() if value.ndim == 0 else value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    return value


def _open(path) -> h5py.File:
    """Open read-only without HDF5 file locking, so running or killed runs open."""
    try:
        return h5py.File(path, "r", locking=False)
    except (TypeError, ValueError):
        pass  # this h5py/HDF5 cannot switch locking off: open normally below
    except OSError as exc:
        raise ResultsIOError(f"cannot open results file {os.fspath(path)}: {exc}") from exc
    try:
        return h5py.File(path, "r")
    except OSError as exc:
        raise ResultsIOError(f"cannot open results file {os.fspath(path)}: {exc}") from exc


class Results:
    """Read-only access to a results file.

    Use as a context manager (or call :meth:`close`)::

        with Results("sod.h5") as res:
            rho = res.field("rho")          # last frame
            print(res.times, res.status)

    Frames are ordered by the number after ``Step#``; ``frame(-1)`` is the
    last one.
    """

    def __init__(self, path):
        self.path = Path(path)
        self._file = _open(self.path)
        names = [n for n in self._file.keys() if _FRAME.match(n)]
        names = sorted(names, key=lambda n: int(_FRAME.match(n).group(1)))
        # The solver records the number of complete frames after each one. A frame beyond that
        # count is kept only if it reads whole (a run killed between a frame and its record);
        # the one a killed run was writing is dropped with everything after it.
        try:
            recorded = int(np.ravel(self._file["run"].attrs["frames"])[0])
        except (KeyError, OSError, RuntimeError, IndexError, ValueError):
            recorded = 0
        attrs = []
        for k, name in enumerate(names):
            try:
                group = self._file[name]
                if k >= recorded and not self._whole(group, names[0] if k > 0 else None):
                    break
                attrs.append(group.attrs)
            except (KeyError, OSError, RuntimeError):
                break
        #: frames listed in the file that cannot be read (a run killed while writing one)
        self.incomplete_frames = len(names) - len(attrs)
        self._frames = names[: len(attrs)]
        self.times = np.array([float(a.get("TimeValue", np.nan)) for a in attrs])
        self.steps = np.array([int(a.get("Step", -1)) for a in attrs], dtype=np.int64)

    def _whole(self, group, first_name) -> bool:
        """Whether a frame has every field of the first frame, each readable and of one length."""
        fields = set(group.keys())
        if first_name is not None and not set(self._file[first_name].keys()) <= fields:
            return False
        lengths = {group[name].shape[0] for name in fields if isinstance(group[name], h5py.Dataset)}
        for name in fields:
            group[name][-1:]                      # raises if the data are not there
        return len(lengths) <= 1 and "TimeValue" in group.attrs

    # -- frames ------------------------------------------------------------
    def __len__(self) -> int:
        return len(self._frames)

    def __iter__(self):
        for k in range(len(self)):
            yield self.frame(k)

    def _index(self, k: int) -> int:
        n = len(self._frames)
        if not -n <= k < n:
            raise IndexError(f"frame {k} out of range ({n} frames in {self.path})")
        return k % n

    def frame(self, k: int = -1) -> dict:
        """Return the datasets of frame *k* as a dict of numpy arrays."""
        group = self._file[self._frames[self._index(k)]]
        return {name: group[name][()] for name in group if isinstance(group[name], h5py.Dataset)}

    def field(self, name: str, k: int = -1) -> np.ndarray:
        """Return one field (e.g. ``'rho'``) of frame *k*."""
        group = self._file[self._frames[self._index(k)]]
        if name not in group:
            available = ", ".join(sorted(group))
            raise KeyError(f"no field {name!r} in frame {k} (available: {available})")
        return group[name][()]

    def time(self, k: int = -1) -> float:
        """Return the simulated time of frame *k*."""
        return float(self.times[self._index(k)])

    def removed_mass(self) -> np.ndarray:
        """Mass that has left the domain (``&run domain_min/domain_max``) by each frame."""
        return np.array([float(np.ravel(self._file[name].attrs.get("RemovedMass", 0.0))[0])
                         for name in self._frames])

    # -- metadata ----------------------------------------------------------
    def _attrs(self, group: str) -> dict:
        if group not in self._file:
            return {}
        return {key: _decode(value) for key, value in self._file[group].attrs.items()}

    @property
    def case_text(self) -> str:
        """The case file's text as stored in ``/case`` (``''`` if absent)."""
        return self._attrs("case").get("text", "")

    @property
    def case_params(self) -> dict:
        """Resolved case parameters, e.g. ``{'run.dimension': 1, 'material(1).gamma': 1.4}``."""
        params = self._attrs("case")
        params.pop("text", None)
        return params

    @property
    def case(self) -> Case | None:
        """The resolved parameters as a :class:`Case` (``None`` if none stored).

        Built from :attr:`case_params` (which include solver defaults); falls
        back to parsing :attr:`case_text`.
        """
        params = self.case_params
        groups = {"run": {}, "sph": {}, "reference": {}, "materials": {}, "particles": {}, "walls": {}}
        for key, value in params.items():
            match = _PARAM.match(key)
            if not match:
                continue
            group, index, name = match.group(1).lower(), match.group(2), match.group(3)
            if group in SINGLE_GROUPS:
                groups[group][name] = value
            elif group in REPEATED_GROUPS:
                k = int(index) if index else 1
                groups[REPEATED_GROUPS[group]].setdefault(k, {})[name] = value
        if any(groups.values()):
            for attr in REPEATED_GROUPS.values():
                groups[attr] = [groups[attr][k] for k in sorted(groups[attr])]
            return Case(**groups)
        if self.case_text:
            return Case.from_string(self.case_text)
        return None

    @property
    def run_info(self) -> dict:
        """Attributes of ``/run`` (status, steps, time, frames, wall times...)."""
        return self._attrs("run")

    @property
    def status(self) -> str:
        """``'running'``, ``'completed'``, ``'failed: <reason>'`` or ``'unknown'``."""
        return str(self.run_info.get("status", "unknown"))

    @property
    def name(self) -> str:
        """The case name (``run.name``), or the file name without suffix."""
        return str(self.case_params.get("run.name") or self.path.stem)

    @property
    def dimension(self) -> int:
        """Spatial dimension, from ``run.dimension`` or else the stored coordinates."""
        dim = self.case_params.get("run.dimension")
        if dim is not None:
            return int(dim)
        if not self._frames:
            raise ValueError(f"{self.path}: no dimension stored and no frames")
        group = self._file[self._frames[0]]
        return 3 if "z" in group else 2 if "y" in group else 1

    @property
    def n_particles(self) -> int:
        """Number of particles in the last frame (0 without frames)."""
        if not self._frames:
            return 0
        group = self._file[self._frames[-1]]
        for name in ("id", "x", "rho"):
            if name in group:
                return int(group[name].shape[0])
        return 0

    def summary(self) -> str:
        """A multi-line, human-readable description of the file."""
        info = self.run_info
        lines = [
            f"file:       {self.path}",
            f"case:       {self.name}",
            f"status:     {self.status}",
        ]
        if "code_version" in info:
            lines.append(f"code:       pysph-fortran {info['code_version']}")
        if len(self):
            lines.append(
                f"frames:     {len(self)} (steps {self.steps[0]} .. {self.steps[-1]})"
            )
            lines.append(f"time:       {self.times[0]:.6g} .. {self.times[-1]:.6g}")
        else:
            lines.append("frames:     0")
        try:
            dim = f", {self.dimension}-D"
        except ValueError:
            dim = ""
        lines.append(f"particles:  {self.n_particles}{dim}")
        if "steps" in info:
            lines.append(f"steps:      {info['steps']} (time {info.get('time', float('nan')):.6g})")
        if "threads" in info:
            lines.append(f"threads:    {info['threads']}")
        if int(info.get("ranks", 1)) > 1 and "rank_particles" in info:
            lines.append(f"MPI ranks:  {info['ranks']} (at the last frame: owned and halo particles, "
                         "seconds of halo exchange and of global searches)")
            for r, (own, halo, exchange, search) in enumerate(zip(
                    info["rank_particles"], info["rank_halo"], info["rank_exchange_seconds"],
                    info["rank_migration_seconds"])):
                lines.append(f"  rank {r:<4d}{int(own):10d} owned {int(halo):8d} halo "
                             f"{exchange:9.3f} s exchange {search:9.3f} s search")
        total = info.get("wall_total")
        phases = [(p, info[f"wall_{p}"]) for p in WALL_PHASES if f"wall_{p}" in info]
        if phases or total is not None:
            lines.append("wall time:")
            for phase, seconds in phases:
                share = f"  {100 * seconds / total:5.1f} %" if total else ""
                lines.append(f"  {phase:<10s}{seconds:10.3f} s{share}")
            if total is not None:
                lines.append(f"  {'total':<10s}{total:10.3f} s")
        return "\n".join(lines)

    @property
    def xdmf_path(self) -> Path:
        """The XDMF sidecar's path (see :func:`xdmf_path`); it may not exist for old files."""
        return xdmf_path(self.path)

    def xdmf_text(self) -> str:
        """The XDMF sidecar describing this file's whole frames, as the solver writes it."""
        data_file = _xml_text(self.path.name)
        lines = ['<?xml version="1.0" ?>', '<Xdmf Version="3.0">', "  <Domain>",
                 '    <Grid Name="particles" GridType="Collection" CollectionType="Temporal">']
        for k, name in enumerate(self._frames):
            group = self._file[name]
            fields = {n: group[n] for n in group if isinstance(group[n], h5py.Dataset)}
            lines += _xdmf_grid(f"{data_file}:/{name}", name, self.times[k], fields)
        lines += ["    </Grid>", "  </Domain>", "</Xdmf>"]
        return "\n".join(lines) + "\n"

    # -- lifetime ----------------------------------------------------------
    def close(self) -> None:
        """Close the file (idempotent)."""
        if getattr(self, "_file", None) is not None:
            self._file.close()
            self._file = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def __repr__(self):
        if self._file is None:
            return f"Results({os.fspath(self.path)!r}, closed)"
        return f"Results({os.fspath(self.path)!r}, frames={len(self)}, status={self.status!r})"


# -- XDMF sidecar -----------------------------------------------------------
# The same text as fortran/src/io/xdmf_writer.f90 writes (its header comment describes the
# layout); tests/test_xdmf.py checks the two agree byte for byte.

def xdmf_path(results_path) -> Path:
    """``<stem>.xmf`` beside a results file, by the solver's rule: the last suffix of the name
    (a dot neither first nor last) is replaced, else ``.xmf`` is appended; a results file named
    ``*.xmf`` gets ``.xmf`` appended so the sidecar never overwrites it."""
    path = Path(results_path)
    name = path.name
    dot = name.rfind(".")
    sidecar = name[:dot] + ".xmf" if 0 < dot < len(name) - 1 else name + ".xmf"
    return path.with_name(name + ".xmf" if sidecar == name else sidecar)


def write_xdmf(results_path) -> Path:
    """(Re)write the XDMF sidecar of an existing results file and return its path.

    The text goes to a temporary file first and is renamed over the sidecar, so a reader
    never sees half of it.
    """
    with Results(results_path) as results:
        text = results.xdmf_text()
        target = results.xdmf_path
    temporary = target.with_name(target.name + ".tmp")
    temporary.write_text(text)
    os.replace(temporary, target)
    return target


def _xml_text(text: str) -> str:
    return text.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;")


def _fortran_es(value: float) -> str:
    """``value`` as Fortran's ``es24.16e3`` writes it (trimmed): 17 significant digits."""
    mantissa, exponent = f"{value:.16E}".split("E")
    return f"{mantissa}E{int(exponent):+04d}"


def _xdmf_grid(prefix: str, name: str, time: float, fields: dict) -> list:
    """One frame's Uniform grid; *fields* maps dataset names to datasets."""
    n = next(iter(fields.values())).shape[0] if fields else 0

    def item(field):
        kind = 'NumberType="Int" Precision="4"' if fields[field].dtype.kind in "iu" else \
            'NumberType="Float" Precision="8"'
        return f'<DataItem Dimensions="{n}" {kind} Format="HDF">{prefix}/{field}</DataItem>'

    dim = 3 if "z" in fields else 2 if "y" in fields else 1
    lines = [f'      <Grid Name="{name}" GridType="Uniform">',
             f'        <Time Value="{_fortran_es(float(time))}"/>',
             f'        <Topology TopologyType="Polyvertex" NumberOfElements="{n}" NodesPerElement="1"/>']
    if dim == 1:
        lines += ['        <Geometry GeometryType="X_Y">', "          " + item("x"),
                  f'          <DataItem ItemType="Function" Function="$0 - $0" Dimensions="{n}">',
                  "            " + item("x"), "          </DataItem>"]
    else:
        axes = "xyz"[:dim]
        lines.append(f'        <Geometry GeometryType="{"_".join(axes.upper())}">')
        lines += ["          " + item(axis) for axis in axes]
    lines.append("        </Geometry>")
    for field in sorted(fields):
        lines += [f'        <Attribute Name="{field}" AttributeType="Scalar" Center="Node">',
                  "          " + item(field), "        </Attribute>"]
    components = ["vx", "vy", "vz"][:dim]
    if dim >= 2 and all(c in fields for c in components):
        joined = ", ".join(f"${k}" for k in range(dim))
        lines += ['        <Attribute Name="velocity" AttributeType="Vector" Center="Node">',
                  f'          <DataItem ItemType="Function" Function="JOIN({joined})" '
                  f'Dimensions="{n} {dim}">']
        lines += ["            " + item(c) for c in components]
        lines += ["          </DataItem>", "        </Attribute>"]
    stored = {"p", "sxx", "syy", "szz", "sxy"} | ({"syz", "szx"} if dim == 3 else set())
    if dim >= 2 and stored <= set(fields):
        # Cauchy stress s - p I in XDMF's Tensor6 order xx, xy, xz, yy, yz, zz; plane strain's
        # out-of-plane shears are zero ($0 - $0 of sxx)
        def normal(name):
            return [f'            <DataItem ItemType="Function" Function="$0 - $1" Dimensions="{n}">',
                    "              " + item(name), "              " + item("p"), "            </DataItem>"]

        def shear(name):
            if name in fields:
                return ["            " + item(name)]
            return [f'            <DataItem ItemType="Function" Function="$0 - $0" Dimensions="{n}">',
                    "              " + item("sxx"), "            </DataItem>"]

        lines += ['        <Attribute Name="stress" AttributeType="Tensor6" Center="Node">',
                  '          <DataItem ItemType="Function" Function="JOIN($0, $1, $2, $3, $4, $5)" '
                  f'Dimensions="{n} 6">']
        lines += normal("sxx") + shear("sxy") + shear("szx" if dim == 3 else "") + normal("syy")
        lines += shear("syz" if dim == 3 else "") + normal("szz")
        lines += ["          </DataItem>", "        </Attribute>"]
    lines.append("      </Grid>")
    return lines
