"""Snapshots with colour bars, tracer layers and animations (pysph_fortran.plot, `plot` command).

Most checks use a short, coarse column collapse (about 2 s): 200 material particles on a floor
and a side wall, some of them running out of the domain and removed before the end.
"""
import math
import shutil
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest
from PIL import Image

import pysph_fortran as pf
from conftest import CASES
from pysph_fortran.plot import (TracerLayers, animate_results, assign_layers, field_label,
                                field_unit, plot_tracers, snapshot_figure, tracer_figure)
from test_results_reader import write_results

CLI = [str(Path(sys.executable).parent / "pysph-fortran")]
SPACING = 0.01
ROWS = 10   # rows of material particles: the column is 0.1 m high


@pytest.fixture(scope="module")
def collapse(tmp_path_factory):
    """Results of a coarse column collapse to 0.2 s, 11 frames; particles leave at x > 0.23."""
    case = pf.Case.from_file(CASES / "column_collapse_2d.nml")
    case.run.update(t_end=0.2, output_interval=0.02, domain_min=[-0.1, -0.1], domain_max=[0.23, 0.2])
    case.particles[0].update(x_max=[0.2, 0.1], spacing=SPACING)
    case.particles[1].update(x_min=[-3 * SPACING, -3 * SPACING], x_max=[0.4, 0.0], spacing=SPACING)
    case.particles[2].update(x_min=[-3 * SPACING, 0.0], x_max=[0.0, 0.15], spacing=SPACING)
    out = tmp_path_factory.mktemp("collapse") / "collapse.h5"
    pf.run(case, out=out).close()
    with pf.Results(out) as results:
        assert results.status == "completed" and len(results) == 11
        material = [int(np.sum(results.frame(k)["type"] == 1)) for k in (0, -1)]
    assert material[0] == 20 * ROWS and material[1] < material[0], "no particle was removed"
    return out


def cli(*args):
    return subprocess.run([*CLI, *map(str, args)], capture_output=True, text=True, cwd=Path.home())


def colour_bar_labels(fig):
    """The labels of the colour-bar axes of a figure (the axes with a colour bar in them)."""
    return [ax.get_ylabel() for ax in fig.axes if ax.get_label() == "<colorbar>"]


# -- snapshots -----------------------------------------------------------------------------

@pytest.mark.parametrize("field, unit", [("rho", "(kg/m³)"), ("p", "(Pa)"), ("speed", "(m/s)"),
                                         ("von_mises", "(Pa)"), ("plastic_strain", "(-)"),
                                         ("mass", "(kg/m)"), ("wall_force", "(N/m)")])
def test_snapshot_colour_bar_names_the_field_and_its_unit(collapse, field, unit):
    with pf.Results(collapse) as results:
        fig = snapshot_figure(results, [-1], field)
    labels = colour_bar_labels(fig)
    assert len(labels) == 1 and labels[0].endswith(unit)
    panel = fig.axes[0]
    assert (panel.get_xlabel(), panel.get_ylabel()) == ("x (m)", "y (m)")
    assert panel.get_aspect() == 1.0
    assert "t = 0.2 s" in fig.get_suptitle()


def test_row_of_snapshots_shares_one_colour_scale_without_the_walls(collapse):
    with pf.Results(collapse) as results:
        fig = snapshot_figure(results, [0, 5, -1], "speed")
        top = max(np.sqrt(results.field("vx", k) ** 2 + results.field("vy", k) ** 2)
                  [results.field("type", k) != 2].max() for k in (0, 5, -1))
        walls = int(np.sum(results.frame(0)["type"] == 2))
        titles = [f"t = {results.time(k):.5g} s" for k in (0, 5, -1)]
    panels = [ax for ax in fig.axes if ax.get_label() != "<colorbar>"]
    assert [ax.get_title() for ax in panels] == titles and titles[0] == "t = 0 s"
    assert len(colour_bar_labels(fig)) == 1
    coloured = [ax.collections[-1] for ax in panels]
    assert len({(c.norm.vmin, c.norm.vmax) for c in coloured}) == 1
    assert coloured[0].norm.vmax == pytest.approx(top)
    # the walls are their own faint grey collection, drawn under the material
    wall_points = panels[0].collections[0]
    assert len(wall_points.get_offsets()) == walls
    assert wall_points.get_facecolor()[0][3] < 0.5


def test_wall_particles_do_not_set_the_colour_scale(tmp_path):
    path = write_results(tmp_path / "box.h5", dimension=2)
    with h5py.File(path, "a") as f:
        for name in ("Step#0", "Step#2", "Step#10"):
            f[name]["type"][:10] = 2
            f[name]["rho"][:10] = 1.0e6
    with pf.Results(path) as results:
        fig = snapshot_figure(results, [0, -1], "rho")
        material = results.field("rho", -1)[10:]
    scale = fig.axes[1].collections[-1].norm
    assert scale.vmax == pytest.approx(material.max()) and scale.vmax < 1.0e6
    assert len(fig.axes[1].collections[0].get_offsets()) == 10


def test_axisymmetric_and_3d_axes_and_units(tmp_path):
    path = write_results(tmp_path / "rings.h5", dimension=2)
    with h5py.File(path, "a") as f:
        f["case"].attrs["run.geometry"] = np.bytes_(b"axisymmetric".ljust(32))
    with pf.Results(path) as results:
        fig = snapshot_figure(results, [0], "mass")
    assert (fig.axes[0].get_xlabel(), fig.axes[0].get_ylabel()) == ("r (m)", "z (m)")
    assert colour_bar_labels(fig) == ["ring mass (kg)"]
    with pf.Results(write_results(tmp_path / "cube.h5", dimension=3)) as results:
        fig = snapshot_figure(results, [0, -1], "vx")
    assert fig.axes[0].get_ylabel() == "z (m)" and colour_bar_labels(fig) == ["velocity vx (m/s)"]
    assert field_unit("mass", 1) == "kg/m²" and field_unit("wall_force", 3) == "N"
    assert field_label("szz", 2, "axisymmetric") == "hoop stress szz (Pa)"


# -- tracer layers -------------------------------------------------------------------------

def test_layers_are_equal_height_bands_each_holding_particles():
    heights = np.repeat(np.arange(ROWS) * SPACING + 0.5 * SPACING, 20)   # a 20 x 10 lattice
    layer, edges = assign_layers(heights, 7)
    assert np.allclose(np.diff(edges), (heights.max() - heights.min()) / 7)
    assert set(layer) == set(range(7))
    order = np.argsort(heights, kind="stable")
    assert np.all(np.diff(layer[order]) >= 0), "layers must rise with height"
    assert layer[heights.argmin()] == 0 and layer[heights.argmax()] == 6
    for bad in (0, -3):
        with pytest.raises(ValueError, match="at least 1"):
            assign_layers(heights, bad)
    with pytest.raises(ValueError, match="fewer rows than layers"):
        assign_layers(heights, 2 * ROWS)


def test_layers_follow_ids_when_particles_are_removed():
    ids = np.array([10, 11, 12, 13, 14, 15])
    heights = np.array([0.0, 0.0, 1.0, 1.0, 2.0, 2.0])
    tracers = TracerLayers(ids[::-1], heights[::-1], 3)   # any order
    # later: 11 and 14 removed, the rest reordered and moved (heights no longer matter)
    later = np.array([15, 10, 13, 12])
    np.testing.assert_array_equal(tracers.layer_of(later), [2, 0, 1, 1])
    np.testing.assert_array_equal(tracers.layer_of([9, 16, 12]), [-1, -1, 1])
    np.testing.assert_array_equal(tracers.counts(later), [1, 2, 1])


def test_tracer_layers_of_a_run(collapse, tmp_path):
    with pf.Results(collapse) as results:
        tracers = TracerLayers.from_results(results, 7)
        first, last = results.frame(0), results.frame(-1)
        assert np.all(tracers.counts(first["id"]) > 0) and tracers.counts(first["id"]).sum() == 200
        assert np.all(tracers.layer_of(first["id"][first["type"] == 2]) == -1), "walls traced"
        # the removed particles are missing at the end; the rest keep their frame-0 layer
        kept = last["id"][last["type"] == 1]
        assert tracers.counts(kept).sum() == len(kept) < 200
        start = dict(zip(first["id"], first["y"]))
        low = [i for i in kept if start[i] < first["y"][first["type"] == 1].min() + 1e-9]
        assert np.all(tracers.layer_of(low) == 0)
        fig = tracer_figure(results, 7, [0, -1])
        assert colour_bar_labels(fig) == ["tracer layer (1 = bottom of the initial fill)"]
        image = plot_tracers(results, tmp_path / "layers.png", layers=7, frames=[0, -1])
    assert Image.open(image).format == "PNG"


def test_tracers_use_z_in_3d(tmp_path):
    path = write_results(tmp_path / "cube.h5", dimension=3)
    with pf.Results(path) as results:
        tracers = TracerLayers.from_results(results, 3)
        frame = results.frame(0)
    # 40 random points in the unit cube: the band follows z, not y
    expected, _ = assign_layers(frame["z"], 3)
    np.testing.assert_array_equal(tracers.layer_of(frame["id"]), expected)


# -- animations ----------------------------------------------------------------------------

def test_gif_animation_has_one_image_per_kept_frame(collapse, tmp_path):
    written = animate_results(collapse, tmp_path / "speed.gif", field="speed", fps=5, every=2)
    assert written == tmp_path / "speed.gif"
    with Image.open(written) as movie:
        assert movie.format == "GIF"
        assert movie.n_frames == math.ceil(11 / 2)
        assert movie.info.get("duration") == 200   # 5 frames per second


def test_mp4_with_ffmpeg_else_a_gif_beside_it(collapse, tmp_path):
    asked = tmp_path / "movie.mp4"
    if shutil.which("ffmpeg"):
        written = animate_results(collapse, asked, every=5)
        assert written == asked and asked.read_bytes()[4:8] == b"ftyp"
        return
    with pytest.warns(UserWarning, match="ffmpeg"):
        written = animate_results(collapse, asked, every=5)
    assert written == tmp_path / "movie.gif" and not asked.exists()
    with Image.open(written) as movie:
        assert movie.n_frames == 3


def test_tracer_animation(collapse, tmp_path):
    written = animate_results(collapse, tmp_path / "layers.gif", tracers=7, every=4)
    with Image.open(written) as movie:
        assert movie.n_frames == 3


def test_animation_rejects_other_formats(collapse, tmp_path):
    with pytest.raises(ValueError, match="mp4 or .gif"):
        animate_results(collapse, tmp_path / "movie.avi")


# -- command line --------------------------------------------------------------------------

def test_cli_snapshots_tracers_and_animation(collapse, tmp_path):
    row = tmp_path / "row.png"
    result = cli("plot", collapse, "-o", row, "--frames", "0,5,-1", "--field", "p")
    assert result.returncode == 0, result.stderr
    assert Image.open(row).format == "PNG"
    layers = tmp_path / "layers.png"
    result = cli("plot", collapse, "-o", layers, "--tracers", "7", "--frame", "-1")
    assert result.returncode == 0 and layers.exists(), result.stderr
    movie = tmp_path / "movie.mp4"
    result = cli("plot", collapse, "--animate", movie, "--every", "5", "--fps", "4")
    assert result.returncode == 0, result.stderr
    written = movie if shutil.which("ffmpeg") else movie.with_suffix(".gif")
    assert written.exists() and f"animation written to {written}" in result.stdout
    if written != movie:
        assert "ffmpeg" in result.stderr
    assert not collapse.with_suffix(".png").exists(), "--animate alone writes no still image"


@pytest.mark.parametrize("options, message", [
    (["--field", "nonsense"], "available: "),
    (["--tracers", "0"], "must be at least 1"),
    (["--tracers", str(ROWS + 5)], "fewer rows than layers"),
    (["--every", "0"], "must be at least 1"),
    (["--frames", "0,x"], "comma-separated"),
    (["--frame", "0", "--frames", "0,1"], "not allowed with"),
    (["--animate", "movie.avi"], "mp4 or .gif"),
    (["--frames", "0,99"], "out of range"),
])
def test_cli_bad_plot_options_exit_2(collapse, tmp_path, options, message):
    result = cli("plot", collapse, "-o", tmp_path / "x.png", *options)
    assert result.returncode == 2, (result.stdout, result.stderr)
    assert message in result.stderr
    if "nonsense" in options:
        assert "rho" in result.stderr and "von_mises" in result.stderr
