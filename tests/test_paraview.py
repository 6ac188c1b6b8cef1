"""ParaView reads the XDMF sidecar as intended: velocity as a vector, stress as a symmetric
tensor, the values those of the HDF5 file. Runs pvbatch on examples/paraview/render.py when
pvbatch is on PATH; skipped otherwise. Marked `viewer` (select with -m viewer, or leave out with
-m 'not viewer')."""
import json
import os
import shutil
import subprocess

import numpy as np
import pytest

import pysph_fortran as pf
from conftest import REPO
from test_xdmf import elastic_block

pytestmark = pytest.mark.viewer

PVBATCH = shutil.which("pvbatch")


def pvbatch_command():
    """pvbatch, under xvfb-run when there is no display and xvfb-run exists (Debian's build
    renders through X)."""
    if os.environ.get("DISPLAY") or not shutil.which("xvfb-run"):
        return [PVBATCH]
    return ["xvfb-run", "-a", PVBATCH]


@pytest.mark.skipif(PVBATCH is None, reason="pvbatch (ParaView) is not on PATH")
@pytest.mark.parametrize("dim", [2, 3])
def test_paraview_reads_velocity_vectors_and_stress_tensors(tmp_path, dim):
    out = tmp_path / f"block{dim}.h5"
    pf.run(elastic_block(dim), out=out).close()
    with pf.Results(out) as results:
        last = results.frame(-1)
    picture = tmp_path / "block.png"
    for attempt in range(3):
        result = subprocess.run([*pvbatch_command(), str(REPO / "examples" / "paraview" / "render.py"),
                                 str(out.with_suffix(".xmf")), str(picture)],
                                capture_output=True, text=True, timeout=300)
        # two xvfb-run -a started at once can pick the same display; the loser gets no X
        # connection and aborts before reading anything: try again on a fresh display
        if "bad X server connection" not in result.stderr:
            break
    assert result.returncode == 0, result.stdout + result.stderr
    line = next(line for line in result.stdout.splitlines() if line.startswith("ARRAYS "))
    arrays = json.loads(line[len("ARRAYS "):])["arrays"]
    # vectors come out with three components (a 2D vector padded with zero) and the Tensor6
    # as a full 3 x 3 tensor, or as its six components, depending on the reader's version
    assert arrays["velocity"]["components"] == 3
    assert arrays["stress"]["components"] in (6, 9)
    velocity = arrays["velocity"]["ranges"]
    assert velocity[0] == pytest.approx([last["vx"].min(), last["vx"].max()])
    xx = last["sxx"] - last["p"]
    assert arrays["stress"]["ranges"][0] == pytest.approx([xx.min(), xx.max()])
    assert arrays["rho"]["ranges"][0] == pytest.approx([last["rho"].min(), last["rho"].max()])
    assert picture.stat().st_size > 5_000
