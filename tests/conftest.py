"""Shared fixtures: the installed solver executable, the cases folder, the compiled API."""
import os
import subprocess
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
CASES = REPO / "cases"

#: True when the suite runs against the debug build (floating-point exceptions trap there).
DEBUG_BUILD = os.environ.get("PYSPH_DEBUG_BUILD") == "1"


def find_sphsim():
    """sphsim next to this Python (the virtual environment's bin/), else on PATH."""
    from pysph_fortran.study import sphsim_path

    return sphsim_path()


@pytest.fixture(scope="session")
def sphsim():
    return find_sphsim()


@pytest.fixture(scope="session")
def cases():
    return CASES


@pytest.fixture(scope="session")
def api():
    from pysph_fortran import _core
    return _core.pysph_api


def run_sphsim(*args, threads=None, check=False, timeout=600):
    """Run sphsim and return the CompletedProcess (text output)."""
    env = dict(os.environ)
    if threads is not None:
        env["OMP_NUM_THREADS"] = str(threads)
    return subprocess.run([find_sphsim(), *map(str, args)], capture_output=True, text=True,
                          env=env, check=check, timeout=timeout)


def floor_wall(x0, x1, dx, density, friction, velocity=None, open_time=0.0):
    """A &particles group of three wall layers below y = 0 from x0 to x1 (2D, normal +y):
    a floor segment of a case written as namelist text. ``velocity`` (x) moves it; an
    ``open_time`` > 0 opens it then."""
    text = f"""&particles
  shape = 'rectangle'
  x_min = {x0}, {-3 * dx}
  x_max = {x1}, 0.0
  spacing = {dx}
  density = {density}
  wall = .true.
  wall_normal = 0, 1
  friction = {friction}
"""
    if velocity is not None:
        text += f"  velocity = {velocity}, 0\n"
    if open_time > 0:
        text += f"  open_time = {open_time}\n"
    return text + "/\n"
