"""Driving the Fortran solver step by step.

:class:`Simulation` owns one solver handle of the compiled extension::

    with Simulation("cases/sod.nml", out="sod.h5") as sim:
        sim.advance_to(0.1)
        rho = sim.state()["rho"]
        sim.run_to_end(progress=True)

:func:`run` does all of that in one call and returns the :class:`Results`.
"""

from __future__ import annotations

import os
import sys
import tempfile
import time as _time
from pathlib import Path

import numpy as np

from .case import Case
from .errors import CaseError, SimulationError, _text, load_api, raise_for_status
from .results import Results

__all__ = ["Simulation", "run"]

#: Integer fields (returned as int32); the real fields depend on the case (see Simulation.fields).
_INTEGER_FIELDS = ("id", "type", "material")
#: Fields the solver gives on request but does not write to the results (accelerations).
_ACCELERATIONS = ("ax", "ay", "az")
#: Solids, also on request only: the velocity gradient L_ab = dv_a/dx_b of the last evaluation
#: (the one the stress rates used), all nine components in any dimension.
_VELOCITY_GRADIENT = tuple(f"dv{a}_d{b}" for b in "xyz" for a in "xyz")


class Simulation:
    """A running simulation.

    Parameters
    ----------
    case_or_path:
        A :class:`Case` (written to a temporary case file that is kept until
        :meth:`close`) or the path of a case file.
    out:
        Path of the HDF5 results file, or ``None`` for no output file.
    restart:
        Continue the run of this case that wrote *out*, from the last
        complete frame of *out*, writing on into it: the steps are those of
        a run that never stopped, bit for bit (``sphsim --restart``).

    The solver writes frame 0 on creation and further frames when due.
    Always :meth:`close` the simulation (or use it as a context manager):
    closing writes the final frame and records the run's status in the file.
    If an advance fails, the simulation is closed at once (so the file records
    the failure) and :class:`SimulationError` is raised.
    """

    def __init__(self, case_or_path, out=None, restart: bool = False):
        self._handle = None
        self._tmpdir = None
        self._failed = False
        api = load_api()
        if isinstance(case_or_path, Case):
            self._tmpdir = tempfile.TemporaryDirectory(prefix="pysph_case_")
            self.case_path = case_or_path.write(Path(self._tmpdir.name) / "case.nml")
        else:
            self.case_path = Path(case_or_path)
            if not self.case_path.is_file():
                raise CaseError(f"case file not found: {self.case_path}")
        self.out = None if out is None else Path(out)
        if restart:
            if out is None:
                self._cleanup()
                raise CaseError("restart needs the results file to continue (out=...)")
            handle, status, message = api.api_restart(str(self.case_path), os.fspath(out))
        else:
            handle, status, message = api.api_create(
                str(self.case_path), "" if out is None else os.fspath(out)
            )
        if status != 0:
            if int(handle) > 0:  # a handle was allocated: release it, record the failure
                api.api_finish(handle)
            self._cleanup()
            raise_for_status(status, message)
        self._handle = handle

    # -- state -------------------------------------------------------------
    @property
    def closed(self) -> bool:
        """Whether the solver handle has been released."""
        return self._handle is None

    def _api(self):
        if self._handle is None:
            raise SimulationError("the simulation is closed")
        return load_api()

    @property
    def info(self) -> dict:
        """Current step, time and size: n_particles, dimension, step, time,
        dt, t_end, max_steps (``0`` = not set) and finished."""
        n, dim, step, t, dt, t_end, max_steps, finished = self._api().api_info(self._handle)
        return {
            "n_particles": int(n),
            "dimension": int(dim),
            "step": int(step),
            "time": float(t),
            "dt": float(dt),
            "t_end": float(t_end),
            "max_steps": int(max_steps),
            "finished": bool(finished),
        }

    @property
    def fields(self) -> tuple:
        """Names of the fields this simulation has (solids add stress, von Mises, plastic strain)."""
        names, status = self._api().api_field_names(self._handle)
        raise_for_status(status, "cannot list the fields")
        return tuple(_text(names).split()) + _INTEGER_FIELDS

    def field(self, name: str) -> np.ndarray:
        """Return one field at the current time, in particle-id order; besides :attr:`fields`,
        the accelerations of the last evaluation (``ax``, ``ay``, ``az``) and, for solids, its
        velocity gradient (``dvx_dx``, ``dvx_dy``, ..., ``dvz_dz``: dv_a/dx_b) can be asked for."""
        info = self.info
        requestable = _ACCELERATIONS[:info["dimension"]]
        if "sxx" in self.fields:
            requestable += _VELOCITY_GRADIENT
        if name not in self.fields and name not in requestable:
            raise KeyError(f"no field {name!r} in this {info['dimension']}-D simulation; fields: {self.fields}")
        values, status, message = self._api().api_get_field(
            self._handle, name, info["n_particles"]
        )
        raise_for_status(status, message, context=f"field {name!r}")
        values = np.array(values, dtype=np.float64)
        if name in _INTEGER_FIELDS:
            return np.rint(values).astype(np.int32)
        return values

    def state(self) -> dict:
        """Return every field available in this dimension as numpy arrays."""
        return {name: self.field(name) for name in self.fields}

    # -- advancing ---------------------------------------------------------
    def _advance(self, n_steps: int, t_target: float) -> dict:
        status, message = self._api().api_advance(self._handle, n_steps, t_target)
        if status != 0:
            # The run is over: finish so that the file records the failure,
            # then report the solver's own message.
            self._failed = True
            self._finish(raise_errors=False)
            raise_for_status(status, message)
        return self.info

    def advance(self, n_steps: int = 1) -> dict:
        """Advance exactly *n_steps* steps (fewer if the run ends); return :attr:`info`."""
        n_steps = int(n_steps)
        if n_steps < 1:
            raise ValueError(f"n_steps must be at least 1, not {n_steps}")
        return self._advance(n_steps, 0.0)

    def advance_to(self, t: float) -> dict:
        """Advance until time >= *t* (or the run ends); return :attr:`info`."""
        return self._advance(0, float(t))

    def run_to_end(self, progress: bool = False, stream=None) -> dict:
        """Advance until the case's end time or step limit; return :attr:`info`.

        The run advances in chunks of steps sized to take about a quarter of
        a second each, so Ctrl-C is noticed between chunks.  With *progress*
        a one-line progress bar is drawn on *stream* (default ``sys.stderr``).
        """
        bar = _ProgressBar(stream or sys.stderr) if progress else None
        info = self.info
        chunk = 1
        try:
            while not info["finished"]:
                start, before = _time.perf_counter(), info["step"]
                info = self.advance(chunk)
                done = info["step"] - before
                if done <= 0 and not info["finished"]:
                    self._failed = True
                    raise SimulationError(f"the solver made no progress at step {before}")
                per_step = (_time.perf_counter() - start) / max(done, 1)
                chunk = int(min(max(0.25 / max(per_step, 1e-9), 1), 4 * chunk, 100_000))
                if bar:
                    bar.update(info)
        finally:
            if bar:
                bar.close(info)
        return info

    # -- lifetime ----------------------------------------------------------
    def _finish(self, raise_errors: bool) -> None:
        if self._handle is None:
            return
        handle, self._handle = self._handle, None
        try:
            status, message = load_api().api_finish(handle)
        finally:
            self._cleanup()
        if raise_errors and not self._failed:
            raise_for_status(status, message)

    def _cleanup(self) -> None:
        if self._tmpdir is not None:
            self._tmpdir.cleanup()
            self._tmpdir = None

    def close(self) -> None:
        """Finish the run: write the final frame, record the status, close the file.

        Idempotent.  An error reported while finishing is raised only if no
        earlier error was raised by this simulation.
        """
        self._finish(raise_errors=True)

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb):
        if exc_type is not None:
            self._failed = True  # the exception in flight is the one to report
        self.close()

    def __del__(self):
        try:
            self._finish(raise_errors=False)
        except Exception:
            pass

    def __repr__(self):
        state = "closed" if self.closed else f"step={self.info['step']}"
        return f"Simulation({os.fspath(self.case_path)!r}, {state})"


class _ProgressBar:
    """One-line progress display, redrawn in place at most every 0.5 s."""

    width = 30
    interval = 0.5

    def __init__(self, stream):
        self.stream = stream
        self.start = _time.perf_counter()
        self.last = -self.interval
        self.length = 0

    @staticmethod
    def _fraction(info) -> float | None:
        parts = []
        if info["t_end"] > 0:
            parts.append(info["time"] / info["t_end"])
        if info["max_steps"] > 0:
            parts.append(info["step"] / info["max_steps"])
        if info["finished"]:
            return 1.0
        return min(max(parts), 1.0) if parts else None

    def update(self, info, force: bool = False) -> None:
        now = _time.perf_counter()
        if not force and now - self.last < self.interval:
            return
        self.last = now
        elapsed = now - self.start
        fraction = self._fraction(info)
        if fraction is None:
            bar, eta = "", "ETA ?"
        else:
            filled = int(round(self.width * fraction))
            bar = f"[{'#' * filled}{'-' * (self.width - filled)}] {100 * fraction:5.1f}%  "
            eta = "ETA " + (_clock(elapsed * (1 - fraction) / fraction) if fraction > 0 else "?")
        line = (f"{bar}step {info['step']}  t={info['time']:.4e}  "
                f"dt={info['dt']:.3e}  {eta}")
        pad = " " * max(self.length - len(line), 0)
        self.stream.write("\r" + line + pad)
        self.stream.flush()
        self.length = len(line)

    def close(self, info) -> None:
        self.update(info, force=True)
        self.stream.write(f"  ({_clock(_time.perf_counter() - self.start)} elapsed)\n")
        self.stream.flush()


def _clock(seconds: float) -> str:
    seconds = int(round(seconds))
    return f"{seconds // 3600}:{seconds // 60 % 60:02d}:{seconds % 60:02d}"


def run(case_or_path, out=None, progress: bool = False, restart: bool = False, ranks: int = 1,
        threads: int | None = None) -> Results:
    """Run a case to its end and return its :class:`Results`.

    With *restart*, continue the run that wrote *out* from its last complete
    frame instead of starting afresh (see :class:`Simulation`).

    With *ranks* > 1 the case runs as ``mpirun -np ranks sphsim`` (a build with
    MPI, meson option ``-Dmpi``), each rank with *threads* OpenMP threads; with
    *threads* alone it runs in one ``sphsim`` process of that many threads.
    Either way the results file is the same as that of a run in this process
    (:mod:`pysph_fortran.launch`).

    When *out* is ``None`` the results go to ``results.h5`` in a new
    temporary directory (``tempfile.mkdtemp``) that is **not** deleted; its
    path is ``Results.path``.  If the run fails, the results file is
    finalized (recording the failure) and :class:`SimulationError` propagates.
    """
    if out is None:
        out = Path(tempfile.mkdtemp(prefix="pysph_run_")) / "results.h5"
    if ranks != 1 or threads is not None:
        from .launch import run_sphsim

        out = Path(out)
        if isinstance(case_or_path, (str, os.PathLike)):
            case_path = Path(case_or_path)
        else:
            case_path = case_or_path.write(out.with_suffix(".nml"))
        run_sphsim(case_path, out, ranks=ranks, threads=threads, quiet=not progress, restart=restart)
        return Results(out)
    with Simulation(case_or_path, out=out, restart=restart) as sim:
        sim.run_to_end(progress=progress)
    return Results(out)
