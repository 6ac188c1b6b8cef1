"""The README's first figure: the shock tube is drawn where the exact solution of the infinite
tube holds, not over the free ends of the expanding gas."""
import numpy as np
import pytest

import pysph_fortran as pf
from conftest import CASES
from pysph_fortran.plot import shock_tube_exact, snapshot_figure


@pytest.fixture(scope="module")
def tube(tmp_path_factory):
    """The README's command 1: the shipped shock tube to t = 0.2 s (about a second)."""
    out = tmp_path_factory.mktemp("tube") / "tube.h5"
    pf.run(CASES / "shock_tube.nml", out=out).close()
    with pf.Results(out) as results:
        yield results


def test_exact_solution_holds_between_the_waves_from_the_free_ends(tube):
    exact = shock_tube_exact(tube.case)     # the case as the solver resolved it
    low, high = exact.valid_range(0.2)
    # left end -0.6 + c_L t with c_L = sqrt(1.4), right end 0.6 - c_R t with c_R = sqrt(1.4 * 0.4 * 1.795)
    assert low == pytest.approx(-0.6 + np.sqrt(1.4) * 0.2)
    assert high == pytest.approx(0.6 - np.sqrt(1.4 * 0.4 * 1.795) * 0.2)
    assert exact.window == (-0.35, 0.35)
    assert exact.valid_range(0.0) == (-0.6, 0.6)


def test_shock_tube_plot_shows_only_where_the_exact_solution_holds(tube):
    exact = shock_tube_exact(tube.case)
    fig = snapshot_figure(tube, [-1], exact=exact)
    x = tube.frame(-1)["x"]
    low, high = exact.valid_range(0.2)
    assert x.min() < low - 0.2 and x.max() > high + 0.2     # the free ends have run far out
    panels = [ax for ax in fig.axes if ax.get_xlabel() == "x (m)"]
    assert panels and all(ax.get_xlim() == pytest.approx((low, high)) for ax in panels)
    for ax in fig.axes:
        for points in ax.collections:
            offsets = np.asarray(points.get_offsets())
            if len(offsets):
                assert offsets[:, 0].min() >= low and offsets[:, 0].max() <= high
