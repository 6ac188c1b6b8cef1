"""Running a case through the ``sphsim`` executable, on one rank or several.

A run on several MPI ranks is ``mpirun -np N sphsim CASE -o OUT``: MPI lives in the
executable, never in the Python process.  :func:`run_sphsim` builds that command, sets the
OpenMP thread count of every rank, and turns the exit status into the package's exceptions
(2 :class:`CaseError`, 3 :class:`SimulationError`, 4 :class:`ResultsIOError`).
:func:`build_info` says whether the installed ``sphsim`` was built with MPI (meson option
``-Dmpi``).
"""
from __future__ import annotations

import functools
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

from .errors import CaseError, PysphError, ResultsIOError, SimulationError

__all__ = ["build_info", "mpi_command", "run_sphsim"]

#: Environment for Open MPI where the machine needs it: allowed as root (CI containers), more
#: ranks than cores allowed, and waiting ranks yield their core (an oversubscribed run would
#: otherwise spin).  Values already set by the user are kept.
OPEN_MPI_DEFAULTS = {
    "OMPI_ALLOW_RUN_AS_ROOT": "1",
    "OMPI_ALLOW_RUN_AS_ROOT_CONFIRM": "1",
    "OMPI_MCA_rmaps_base_oversubscribe": "1",
    "OMPI_MCA_mpi_yield_when_idle": "1",
}


@functools.lru_cache(maxsize=None)
def build_info(sphsim: str | None = None) -> dict:
    """``{"version": ..., "mpi": bool, "mpi_library": str}`` of an ``sphsim`` (default: the
    installed one), from ``sphsim --version``."""
    from .study import sphsim_path

    done = subprocess.run([sphsim or sphsim_path(), "--version"], capture_output=True, text=True, check=True)
    text = done.stdout.strip()
    version = re.match(r"sphsim \(([^)]*)\)", text)
    mpi = re.search(r"\(MPI: (.*)\)\s*$", text)
    return {"version": version.group(1) if version else text, "mpi": mpi is not None,
            "mpi_library": mpi.group(1).strip() if mpi else ""}


def mpi_command(ranks: int, sphsim: str | None = None) -> list[str]:
    """The launcher prefix for *ranks* ranks: ``[]`` for one, ``[mpirun, -np, N]`` otherwise.

    Raises :class:`PysphError` when *ranks* > 1 and the build has no MPI or there is no
    ``mpirun``, saying what to install or rebuild."""
    if ranks < 1:
        raise ValueError(f"ranks must be at least 1, got {ranks}")
    if ranks == 1:
        return []
    if not build_info(sphsim)["mpi"]:
        raise PysphError(
            f"ranks={ranks} needs a build with MPI, and this sphsim has none: install MPI "
            "(Debian: apt-get install openmpi-bin libopenmpi-dev) and rebuild with the meson "
            "option -Dmpi=enabled (bash .ci/setup does both)")
    launcher = shutil.which("mpirun") or shutil.which("mpiexec")
    if launcher is None:
        raise PysphError(f"ranks={ranks} needs mpirun (or mpiexec) on PATH; install openmpi-bin")
    return [launcher, "-np", str(ranks)]


def run_sphsim(case_path, out, ranks: int = 1, threads: int | None = None, quiet: bool = True,
               restart: bool = False, sphsim: str | None = None, stream=None) -> Path:
    """Run the case file *case_path* with ``sphsim`` on *ranks* MPI ranks of *threads* OpenMP
    threads each (default: OpenMP's own choice), writing *out*.  The progress lines of rank 0
    go to *stream* (default stdout) unless *quiet*.  Returns *out*; a failed run raises with
    sphsim's own message (the results file then records the frames written so far)."""
    from .study import sphsim_path

    exe = sphsim or sphsim_path()
    command = mpi_command(ranks, exe) + [exe, str(case_path)]
    command += ["--restart", str(out)] if restart else ["-o", str(out)]
    if quiet:
        command.append("--quiet")
    env = dict(os.environ)
    if ranks > 1:
        for key, value in OPEN_MPI_DEFAULTS.items():
            env.setdefault(key, value)
        env.setdefault("OMP_WAIT_POLICY", "passive")
    if threads is not None:
        env["OMP_NUM_THREADS"] = str(threads)
    done = subprocess.run(command, env=env, stdout=None if not quiet else subprocess.DEVNULL,
                          stderr=subprocess.PIPE, text=True)
    if done.returncode == 0:
        return Path(out)
    lines = [line for line in done.stderr.splitlines() if line.startswith("sphsim")]
    message = " ".join(line.split("error: ", 1)[-1] for line in lines if "error:" in line) or \
        done.stderr.strip()[-2000:] or f"sphsim exit status {done.returncode}"
    exception = {2: CaseError, 3: SimulationError, 4: ResultsIOError}.get(done.returncode, PysphError)
    raise exception(message)
