"""The XDMF sidecar `<stem>.xmf` written beside every results file, read back independently.

meshio (a test dependency, so a missing meshio fails here rather than skipping) is the
independent reader. Its XDMF reader, as of 5.3.5, accepts only interlaced XY/XYZ geometry
and an explicit connectivity array, and cannot read Function DataItems; the sidecar uses
X_Y / X_Y_Z geometry from the separate coordinate datasets, the implicit 0..n-1 numbering of
a Polyvertex topology and JOIN functions, so that the results file needs no extra arrays for
it. So meshio's TimeSeriesReader parses the sidecar (Xdmf version, temporal collection, its
grids) and reads every plain HDF DataItem with its own DataItem reader, which resolves
`<file>:/<path>` relative to the sidecar; the Function constructs (1D y = $0 - $0, the
velocity and stress JOINs, a stress's s_ii - p) are evaluated here from their child items as
meshio reads them. The rest of the
layout is checked with xml.etree against h5py.
"""
import shutil
import xml.etree.ElementTree as ET

import h5py
import meshio
import numpy as np
import pytest

import pysph_fortran as pf
from pysph_fortran.results import xdmf_path
from conftest import run_sphsim
from test_run_failures import colliding_streams


def draining_line(t_end=0.05):
    """50 gas particles moving right at 10 m/s; the domain ends at 1.2, so from about
    t = 0.025 s particles leave and the count falls frame by frame."""
    return pf.Case(
        run=dict(name="drain", dimension=1, t_end=t_end, output_interval=0.01, domain_min=[-0.1],
                 domain_max=[1.2]),
        materials=[dict(id=1, model="ideal_gas", gamma=1.4)],
        particles=[dict(shape="line", x_min=[0.0], x_max=[1.0], spacing=0.02, density=1.0, energy=1.0,
                        velocity=[10.0])],
    )


def gas_box():
    """125 gas particles in 3D drifting at (1, 2, 3) m/s; two frames."""
    return pf.Case(
        run=dict(name="box3", dimension=3, t_end=0.002, output_interval=0.001),
        materials=[dict(id=1, model="ideal_gas", gamma=1.4)],
        particles=[dict(shape="box", x_min=[0.0, 0.0, 0.0], x_max=[0.1, 0.1, 0.1], spacing=0.02,
                        density=1.0, energy=1.0, velocity=[1.0, 2.0, 3.0])],
    )


class Sidecar:
    """A sidecar read with meshio, Function items evaluated from their meshio-read children."""

    def __init__(self, path):
        self.reader = meshio.xdmf.TimeSeriesReader(path)
        self.grids = self.reader.collection

    def read(self, item):
        if item.get("ItemType") == "Function":
            children = [self.read(child) for child in item.findall("DataItem")]
            function = item.get("Function")
            if function == "$0 - $0":
                return children[0] - children[0]
            if function == "$0 - $1":
                return children[0] - children[1]
            assert function == "JOIN(" + ", ".join(f"${k}" for k in range(len(children))) + ")"
            return np.stack(children, axis=1)
        return self.reader._read_data_item(item)

    def points(self, k):
        """Frame k's positions, (n, 2) or (n, 3) as the geometry type says."""
        geometry = self.grids[k].find("Geometry")
        return np.stack([self.read(item) for item in geometry.findall("DataItem")], axis=1)

    def attribute(self, k, name):
        for attribute in self.grids[k].findall("Attribute"):
            if attribute.get("Name") == name:
                return self.read(attribute.find("DataItem"))
        raise KeyError(name)

    def time(self, k):
        return float(self.grids[k].find("Time").get("Value"))

    def close(self):
        self.reader.__exit__()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def load(h5_path):
    """Times, frames and dimension of a results file, read and closed again: h5py refuses to
    open a file twice in one process with different locking flags (Results opens it without
    locking, meshio with)."""
    with pf.Results(h5_path) as results:
        return results.times, list(results), results.dimension


def run_frames(case, out):
    """Run case into the results file out and return its frames (the file closed again)."""
    pf.run(case, out=out).close()
    return load(out)[1]


def check_layout(h5_path):
    """Every grid refers to its own Step group with that frame's count, datatypes and time,
    and lists every dataset of the frame; returns the number of grids."""
    sidecar = xdmf_path(h5_path)
    root = ET.parse(sidecar).getroot()
    assert root.tag == "Xdmf" and root.get("Version") == "3.0"
    (collection,) = root.find("Domain").findall("Grid")
    assert collection.get("GridType") == "Collection" and collection.get("CollectionType") == "Temporal"
    grids = collection.findall("Grid")
    times, frames, dim = load(h5_path)
    with h5py.File(h5_path, "r") as f:
        assert len(grids) == len(frames)
        for k, grid in enumerate(grids):
            group = f[f"Step#{k}"]
            n = group["x"].shape[0]
            assert grid.get("Name") == f"Step#{k}" and grid.get("GridType") == "Uniform"
            assert float(grid.find("Time").get("Value")) == times[k]
            topology = grid.find("Topology")
            assert topology.get("TopologyType") == "Polyvertex"
            assert topology.get("NumberOfElements") == str(n) and topology.get("NodesPerElement") == "1"
            assert grid.find("Geometry").get("GeometryType") == {1: "X_Y", 2: "X_Y", 3: "X_Y_Z"}[dim]
            for item in grid.iter("DataItem"):
                if item.get("ItemType") == "Function":
                    continue
                file_name, dataset = item.text.split(":")
                assert file_name == h5_path.name    # relative: the pair can move together
                assert dataset.startswith(f"/Step#{k}/")
                assert item.get("Dimensions") == str(n) == str(f[dataset].shape[0])
                assert item.get("Format") == "HDF"
                expected = ("Int", "4") if f[dataset].dtype == np.int32 else ("Float", "8")
                assert f[dataset].dtype in (np.int32, np.float64)
                assert (item.get("NumberType"), item.get("Precision")) == expected
            names = [a.get("Name") for a in grid.findall("Attribute")]
            assert sorted(set(names) - {"velocity", "stress"}) == sorted(group.keys())
            assert ("velocity" in names) == (dim >= 2)
            assert ("stress" in names) == (dim >= 2 and "sxx" in group)
    return len(grids)


def test_sphsim_writes_a_sidecar_meshio_reads(tmp_path, cases):
    out = tmp_path / "shock.h5"
    result = run_sphsim(cases / "planar_shock_2d.nml", "-o", out, "--quiet")
    assert result.returncode == 0, result.stderr
    assert xdmf_path(out) == tmp_path / "shock.xmf" and (tmp_path / "shock.xmf").exists()
    assert check_layout(out) >= 2
    # moved elsewhere together, the pair still reads: the sidecar names the file relatively
    moved = tmp_path / "moved"
    moved.mkdir()
    shutil.copy(out, moved / out.name)
    shutil.copy(xdmf_path(out), moved / "shock.xmf")
    times, frames, _ = load(out)
    first, last = frames[0], frames[-1]
    with Sidecar(moved / "shock.xmf") as sidecar:
        assert sidecar.reader.num_steps == len(frames)
        assert [sidecar.time(k) for k in range(len(frames))] == list(times)
        assert np.array_equal(sidecar.points(0), np.stack([first["x"], first["y"]], axis=1))
        assert np.array_equal(sidecar.attribute(len(frames) - 1, "rho"), last["rho"])
        assert np.array_equal(sidecar.attribute(len(frames) - 1, "id"), last["id"])
        velocity = sidecar.attribute(len(frames) - 1, "velocity")
        assert np.array_equal(velocity, np.stack([last["vx"], last["vy"]], axis=1))


def test_changing_particle_count_in_1d(tmp_path):
    out = tmp_path / "drain.h5"
    frames = run_frames(draining_line(), out)
    counts = [frame["x"].shape[0] for frame in frames]
    assert counts[0] == 50 and counts[-1] < counts[0]          # particles did leave
    assert check_layout(out) == len(frames)
    with Sidecar(xdmf_path(out)) as sidecar:
        for k, frame in enumerate(frames):
            points = sidecar.points(k)
            assert points.shape == (counts[k], 2)
            assert np.array_equal(points[:, 0], frame["x"])
            assert np.all(points[:, 1] == 0.0)                  # 1D: y = x - x
            assert np.array_equal(sidecar.attribute(k, "rho"), frame["rho"])


def test_3d_geometry_and_velocity(tmp_path):
    out = tmp_path / "box3.h5"
    frames = run_frames(gas_box(), out)
    assert check_layout(out) == len(frames) >= 2
    last = frames[-1]
    with Sidecar(xdmf_path(out)) as sidecar:
        assert np.array_equal(sidecar.points(len(frames) - 1), np.stack([last["x"], last["y"], last["z"]], 1))
        assert np.array_equal(sidecar.attribute(len(frames) - 1, "velocity"),
                              np.stack([last["vx"], last["vy"], last["vz"]], axis=1))


def elastic_block(dim):
    """A 2D (plane strain) or 3D elastic block squeezed by its initial velocity field, so every
    stress component and the pressure are non-zero after a few steps."""
    size = [0.01] * dim
    return pf.Case(
        run=dict(name=f"block{dim}", dimension=dim, t_end=2.0e-5, output_interval=1.0e-5),
        sph=dict(search="cell_list"),
        materials=[dict(id=1, model="elastic", reference_density=1000.0, youngs_modulus=1.0e7,
                        poisson_ratio=0.3)],
        particles=[dict(shape="rectangle" if dim == 2 else "box", x_min=[0.0] * dim, x_max=size,
                        spacing=0.002, density=1000.0,
                        velocity=[-1.0, 0.5, 0.25][:dim])],
    )


@pytest.mark.parametrize("dim", [2, 3])
def test_stress_is_a_tensor6_of_the_cauchy_stress(tmp_path, dim):
    out = tmp_path / f"block{dim}.h5"
    frames = run_frames(elastic_block(dim), out)
    assert check_layout(out) == len(frames)
    last = frames[-1]
    assert np.abs(last["p"]).max() > 0 and np.abs(last["sxy"]).max() > 0
    zero = np.zeros_like(last["p"])
    # XDMF's Tensor6 order: xx, xy, xz, yy, yz, zz; plane strain has no out-of-plane shear
    expected = np.stack([last["sxx"] - last["p"], last["sxy"], last["szx"] if dim == 3 else zero,
                         last["syy"] - last["p"], last["syz"] if dim == 3 else zero,
                         last["szz"] - last["p"]], axis=1)
    root = ET.parse(xdmf_path(out)).getroot()
    stress = [a for a in root.iter("Attribute") if a.get("Name") == "stress"]
    assert len(stress) == len(frames) and all(a.get("AttributeType") == "Tensor6" for a in stress)
    with Sidecar(xdmf_path(out)) as sidecar:
        assert np.array_equal(sidecar.attribute(len(frames) - 1, "stress"), expected)


@pytest.mark.parametrize("make_case", [draining_line, gas_box, lambda: elastic_block(2),
                                       lambda: elastic_block(3)])
def test_python_rewrite_equals_the_solvers_sidecar(tmp_path, make_case):
    # pysph_fortran.write_xdmf (for files without a sidecar) and the Fortran writer give the
    # same bytes: the layout has one definition, checked here
    out = tmp_path / "r.h5"
    pf.run(make_case(), out=out).close()
    written = xdmf_path(out).read_bytes()
    xdmf_path(out).unlink()
    assert pf.write_xdmf(out) == xdmf_path(out)
    assert xdmf_path(out).read_bytes() == written
    with pf.Results(out) as results:
        assert results.xdmf_path == xdmf_path(out)
        assert results.xdmf_text().encode() == written


def test_sidecar_names(tmp_path):
    case_path = draining_line(t_end=0.01).write(tmp_path / "drain.nml")
    for name, sidecar in [("run.v2.h5", "run.v2.xmf"), ("noext", "noext.xmf"), ("trailing.", "trailing..xmf"),
                          ("odd.xmf", "odd.xmf.xmf"), ("a&b.h5", "a&b.xmf")]:
        out = tmp_path / name
        assert xdmf_path(out) == tmp_path / sidecar
        result = run_sphsim(case_path, "-o", out, "--quiet")
        assert result.returncode == 0, result.stderr
        assert (tmp_path / sidecar).exists(), name
        assert check_layout(out) >= 2
        assert not (tmp_path / (sidecar + ".tmp")).exists()
    assert h5py.is_hdf5(tmp_path / "odd.xmf")   # the results file was not overwritten


def test_failed_run_keeps_a_valid_sidecar(tmp_path):
    out = tmp_path / "collide.h5"
    with pytest.raises(pf.SimulationError):
        pf.run(colliding_streams(output_interval=0.005), out=out)
    with pf.Results(out) as results:
        assert results.status.startswith("failed: ")
        frames = len(results)
        assert frames >= 2                       # a few frames were written before the failure
        assert results.run_info["frames"] == frames
        last = results.frame(-1)
    assert check_layout(out) == frames
    with Sidecar(xdmf_path(out)) as sidecar:
        assert sidecar.reader.num_steps == frames
        assert np.array_equal(sidecar.attribute(frames - 1, "rho"), last["rho"])
