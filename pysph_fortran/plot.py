"""Plots of results files, rendered off-screen with matplotlib's Agg backend.

* 1-D: four panels (density, velocity, pressure, internal energy against
  ``x``), optionally with an exact solution drawn behind the particles;
  several frames are overlaid in the same panels.
* 2-D: particle positions ``(x, y)`` coloured by a field; axisymmetric cases
  are drawn in ``(r, z)`` (``x`` is the radius, ``y`` the height).
* 3-D: the ``(x, z)`` projection (a side view; ``z`` is usually the vertical),
  drawn back to front so that particles with the smallest ``y`` are on top.

Every 2-D/3-D plot has a colour bar labelled with the field and its SI unit
(:func:`field_label`), axes in metres at equal aspect and the frame time in
the title.  Wall particles (``type`` 2) are drawn faint grey and left out of
the colour scale, so the material stands out.  Several frames make a row of
snapshots sharing one colour scale.

:func:`plot_tracers` colours the material by tracer layers: equal-height
bands of the initial fill, followed through the run by particle id.
:func:`animate_results` writes one image per frame to an mp4 or GIF file with
one colour scale and one view for the whole run.

No pyplot state or GUI is involved, so this is safe in scripts and threads.
"""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
from matplotlib import animation
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.cm import ScalarMappable
from matplotlib.colors import BoundaryNorm, ListedColormap, Normalize
from matplotlib.figure import Figure

from .case import Case
from .results import Results
from .riemann import SHOCK_TUBE_NAMES, _first, shock_tube_exact

__all__ = [
    "plot_results", "snapshot_figure", "plot_tracers", "tracer_figure", "animate_results",
    "TracerLayers", "assign_layers", "field_label", "field_unit", "check_field",
    "shock_tube_exact", "SHOCK_TUBE_NAMES", "WALL_TYPE",
]

#: Case names (``run.name``) that are always treated as shock tubes.

#: The ``type`` of virtual wall particles (1 is a real particle, 3 a fixed one).
WALL_TYPE = 2

#: The two colours tracer layers alternate between, bottom layer first.
TRACER_COLOURS = ("tab:orange", "tab:blue")

_WALL_STYLE = {"color": "0.6", "alpha": 0.35}
_CMAP = "viridis"

# (particle field, exact-solution key, panel label) for the 1-D panels.
_PANELS_1D = (
    ("rho", "rho", "density (kg/m³)"),
    ("vx", "u", "velocity (m/s)"),
    ("p", "p", "pressure (Pa)"),
    ("e", "e", "internal energy (J/kg)"),
)

# Field name -> (what it is, SI unit).  A unit of None depends on the dimension and
# geometry: see field_unit.  Densities are true mass densities in every geometry (the
# solver writes them so), hence kg/m^3 even in 1-D and 2-D.
_FIELDS = {
    "x": ("position x", "m"),
    "y": ("position y", "m"),
    "z": ("position z", "m"),
    "vx": ("velocity vx", "m/s"),
    "vy": ("velocity vy", "m/s"),
    "vz": ("velocity vz", "m/s"),
    "speed": ("speed", "m/s"),
    "rho": ("density rho", "kg/m³"),
    "p": ("pressure p", "Pa"),
    "e": ("specific internal energy e", "J/kg"),
    "h": ("smoothing length h", "m"),
    "c": ("sound speed c", "m/s"),
    "mass": ("mass", None),
    "wall_force": ("wall force", None),
    "sxx": ("deviatoric stress sxx", "Pa"),
    "syy": ("deviatoric stress syy", "Pa"),
    "szz": ("deviatoric stress szz", "Pa"),
    "sxy": ("deviatoric stress sxy", "Pa"),
    "syz": ("deviatoric stress syz", "Pa"),
    "szx": ("deviatoric stress szx", "Pa"),
    "von_mises": ("von Mises stress", "Pa"),
    "plastic_strain": ("equivalent plastic strain", "-"),
    "volume_strain": ("volumetric strain ln(V0/V)", "-"),
    "id": ("particle id", "-"),
    "type": ("particle type", "-"),
    "material": ("material id", "-"),
}

# Axisymmetric results are in (r, z) but stored as x, y: name the fields after what they are.
_AXISYMMETRIC_NAMES = {
    "x": "radius r = x",
    "y": "height z = y",
    "vx": "radial velocity vx",
    "vy": "axial velocity vy",
    "sxx": "deviatoric stress s_rr = sxx",
    "syy": "deviatoric stress s_zz = syy",
    "szz": "hoop stress szz",
    "sxy": "deviatoric stress s_rz = sxy",
    "mass": "ring mass",
    "wall_force": "wall force on the ring",
}


def _geometry(results) -> str:
    return str(results.case_params.get("run.geometry") or "cartesian").strip().lower()


def field_unit(name: str, dimension: int = 2, geometry: str = "cartesian") -> str:
    """The SI unit of field *name* (``''`` if unknown).

    Masses and wall forces are per unit area in 1-D and per metre of depth in
    2-D plane strain; an axisymmetric particle is a whole ring (kg, N).
    """
    if name not in _FIELDS:
        return ""
    unit = _FIELDS[name][1]
    if unit is not None:
        return unit
    per = "" if dimension == 3 or geometry == "axisymmetric" else "/m²" if dimension == 1 else "/m"
    return ("kg" if name == "mass" else "N") + per


def field_label(name: str, dimension: int = 2, geometry: str = "cartesian") -> str:
    """A colour-bar label: what the field is and its unit, e.g. ``'density rho (kg/m³)'``."""
    if geometry == "axisymmetric" and name in _AXISYMMETRIC_NAMES:
        text = _AXISYMMETRIC_NAMES[name]
    else:
        text = _FIELDS.get(name, (name, ""))[0]
    unit = field_unit(name, dimension, geometry)
    return f"{text} ({unit})" if unit else text


class _View:
    """How a results file's coordinates land on the page: which axes, labels and depth order."""

    def __init__(self, results):
        self.dimension = results.dimension
        self.geometry = _geometry(results)
        if self.dimension == 3:
            self.horizontal, self.vertical, self.depth = "x", "z", "y"
        else:
            self.horizontal, self.vertical, self.depth = "x", "y", None
        if self.geometry == "axisymmetric":
            self.labels = ("r (m)", "z (m)")
        else:
            self.labels = (f"{self.horizontal} (m)", f"{self.vertical} (m)")

    def back_to_front(self, data, indices):
        """*indices* reordered so that the particles nearest the viewer are drawn last."""
        if self.depth is None:
            return indices
        return indices[np.argsort(-data[self.depth][indices], kind="stable")]

    def decorate(self, ax, title=None, extent=None) -> None:
        ax.set_xlabel(self.labels[0])
        ax.set_ylabel(self.labels[1])
        ax.set_aspect("equal")
        if extent is not None:
            ax.set_xlim(extent[0])
            ax.set_ylim(extent[1])
        if title:
            ax.set_title(title)


def _marker_size(n: int) -> float:
    return float(np.clip(2.0e4 / max(n, 1), 1.0, 20.0))


def check_field(results, field: str) -> None:
    """Raise :class:`KeyError` listing the fields unless *field* can be plotted."""
    if not len(results):
        raise IndexError(f"no frames in {results.path}")
    names = set(results.frame(0)) | {"speed"}
    if field not in names:
        raise KeyError(f"no field {field!r} (available: {', '.join(sorted(names - {'speed'}))}, speed)")


def _values(data: dict, field: str) -> np.ndarray:
    """A stored field, or ``'speed'`` computed from the velocity components."""
    if field == "speed":
        return np.sqrt(sum(data[v] ** 2 for v in ("vx", "vy", "vz") if v in data))
    if field not in data:
        raise KeyError(f"no field {field!r} (available: {', '.join(sorted(data))}, speed)")
    return np.asarray(data[field], dtype=float)


def _is_wall(data: dict) -> np.ndarray:
    """Which particles are virtual wall particles (none if the file has no ``type``)."""
    n = len(next(iter(data.values()))) if data else 0
    if "type" not in data:
        return np.zeros(n, dtype=bool)
    return np.asarray(data["type"]) == WALL_TYPE


def _frame_list(results, frames) -> list:
    """Frame indices as non-negative integers (negative ones count from the end)."""
    if frames is None:
        frames = [-1]
    elif np.isscalar(frames):
        frames = [frames]
    indices = [results._index(int(k)) for k in frames]
    if not indices:
        raise ValueError("no frames to plot")
    return indices


def _field_norm(results, field: str, frames) -> Normalize:
    """One colour scale for *field* over *frames*, from the non-wall particles."""
    low, high = np.inf, -np.inf
    for k in frames:
        data = results.frame(k)
        values = _values(data, field)[~_is_wall(data)]
        values = values[np.isfinite(values)]
        if values.size:
            low, high = min(low, values.min()), max(high, values.max())
    if not np.isfinite(low):
        low, high = 0.0, 1.0
    if high <= low:  # a uniform field: widen the scale so the colour bar can be drawn
        pad = 1.0e-6 * max(abs(low), 1.0)
        low, high = low - pad, high + pad
    return Normalize(vmin=float(low), vmax=float(high))


def _extent(results, view: _View, frames):
    """Axis limits holding every particle of *frames*, with a small margin."""
    lows, highs = [np.inf, np.inf], [-np.inf, -np.inf]
    for k in frames:
        for axis, name in enumerate((view.horizontal, view.vertical)):
            coordinate = results.field(name, k)
            if coordinate.size:
                lows[axis] = min(lows[axis], coordinate.min())
                highs[axis] = max(highs[axis], coordinate.max())
    limits = []
    for low, high in zip(lows, highs):
        if not np.isfinite(low):
            low, high = 0.0, 1.0
        margin = 0.03 * max(high - low, 1.0e-12)
        limits.append((float(low - margin), float(high + margin)))
    return tuple(limits)


def _frame_title(results, k: int) -> str:
    return f"t = {results.time(k):.5g} s"


def _new_figure(dimension: int, panels: int, extent=None) -> Figure:
    """An empty figure, shaped after the data's height-to-width ratio when *extent* is given."""
    if dimension == 1:
        size = (10.0, 7.5)
    else:
        panel_width = 6.4 if panels == 1 else 4.0
        if extent is None:
            panel_height = 0.75 * panel_width
        else:
            (x0, x1), (y0, y1) = extent
            ratio = (y1 - y0) / max(x1 - x0, 1e-300)
            panel_height = float(np.clip(ratio * panel_width, 0.3 * panel_width, 8.0))
            if ratio * panel_width > panel_height:   # a tall domain (a silo): narrow the panel
                panel_width = max(panel_height / ratio, 2.4)
        # room for the colour bar, the axis labels and the titles; whole tenths of an inch
        # keep the pixel size even, which mp4 encoders ask for
        width = float(np.clip(panel_width * panels + 1.6, 5.6, 24.0))   # 5.6: the title fits
        size = (round(width, 1), round(panel_height + 1.4, 1))
    fig = Figure(figsize=size, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _draw_walls(ax, data, view: _View, size: float) -> None:
    wall = np.flatnonzero(_is_wall(data))
    if wall.size:
        ax.scatter(data[view.horizontal][wall], data[view.vertical][wall], s=size,
                   linewidths=0, zorder=1, **_WALL_STYLE)


def snapshot_figure(results, frames=(-1,), field: str = "rho", exact=None, *,
                    norm=None, extent=None, fig=None) -> Figure:
    """Draw *frames* of a results file into a matplotlib :class:`Figure` and return it.

    2-D/3-D: one panel per frame in a row, particles coloured by *field* on
    one colour scale (from the material in those frames unless *norm* is
    given), with one colour bar labelled with the field and its unit; wall
    particles faint grey.  1-D: the four panels, the frames overlaid.

    *extent* fixes the axis limits (``((x0, x1), (y0, y1))`` in 2-D/3-D, a
    dict of panel name -> ``(low, high)`` plus ``'x'`` in 1-D); *fig* is
    drawn into instead of a new figure (it should be empty).
    """
    frames = _frame_list(results, frames)
    dimension = results.dimension
    if fig is None:
        shape = extent if extent is not None or dimension == 1 else _extent(results, _View(results), frames)
        fig = _new_figure(dimension, len(frames), None if dimension == 1 else shape)
    if dimension == 1:
        _plot_1d(fig, results, frames, exact, extent)
    else:
        _plot_field_row(fig, results, frames, field, norm, extent)
    if len(frames) == 1:
        k = frames[0]
        fig.suptitle(f"{results.name}    t = {results.time(k):.5g} s    (step {results.steps[k]})")
    else:
        fig.suptitle(results.name)
    return fig


def _plot_field_row(fig, results, frames, field, norm, extent) -> None:
    check_field(results, field)
    view = _View(results)
    if norm is None:
        norm = _field_norm(results, field, frames)
    axes = fig.subplots(1, len(frames), sharex=True, sharey=True, squeeze=False)[0]
    for ax, k in zip(axes, frames):
        data = results.frame(k)
        values = _values(data, field)
        size = _marker_size(len(values)) / len(frames)
        _draw_walls(ax, data, view, size)
        material = view.back_to_front(data, np.flatnonzero(~_is_wall(data)))
        ax.scatter(data[view.horizontal][material], data[view.vertical][material],
                   c=values[material], norm=norm, cmap=_CMAP, s=size, linewidths=0, zorder=2)
        view.decorate(ax, _frame_title(results, k) if len(frames) > 1 else None, extent)
    # A free-standing mappable carries the scale, so the bar does not depend on any one panel.
    fig.colorbar(ScalarMappable(norm=norm, cmap=_CMAP), ax=list(axes),
                 label=field_label(field, view.dimension, view.geometry),
                 shrink=1.0 if len(frames) == 1 else 0.8)


def _plot_1d(fig, results, frames, exact, extent) -> None:
    axes = fig.subplots(2, 2, sharex=True).ravel()
    several = len(frames) > 1
    # An exact solution may hold over part of the particles only (a Riemann problem's: away
    # from the tube's free ends); then the view is that part, so SPH and exact solution are
    # compared where both describe the same flow. The latest frame's range is the narrowest.
    shown = None
    if exact is not None and hasattr(exact, "valid_range"):
        shown = exact.valid_range(max(results.time(k) for k in frames))
    for number, k in enumerate(frames):
        data = results.frame(k)
        inside = slice(None) if shown is None else (data["x"] >= shown[0]) & (data["x"] <= shown[1])
        x = data["x"][inside]
        t = results.time(k)
        colour = f"C{number % 10}" if several else "tab:blue"
        solution = None
        if exact is not None and len(x):
            x_line = np.linspace(np.min(x), np.max(x), 1000)
            solution = exact(x_line, t)
        size = _marker_size(len(x))
        for ax, (name, key, label) in zip(axes, _PANELS_1D):
            if solution is not None:
                ax.plot(x_line, solution[key], color="black", lw=1.2, zorder=1,
                        label="exact" if number == 0 else None)
            if name in data:
                ax.scatter(x, data[name][inside], s=size, color=colour, zorder=2,
                           label=f"t = {t:.4g} s" if several else "SPH")
            ax.set_ylabel(label)
            ax.grid(alpha=0.3)
            if extent is not None and name in extent:
                ax.set_ylim(extent[name])
    if shown is not None:
        window = getattr(exact, "window", None)
        for ax in axes:
            ax.set_xlim(shown)
            if window is not None:
                for edge in window:
                    ax.axvline(edge, color="0.5", lw=0.8, ls="--", zorder=0,
                               label="error window" if ax is axes[0] and edge == window[0] else None)
        # constrained layout keeps the figure's x label clear of the panels' own
        fig.supxlabel(f"shown: {shown[0]:.3g} < x < {shown[1]:.3g} m, where the exact solution of "
                      "the infinite tube holds (the free ends' waves have not arrived)",
                      fontsize="small", color="0.3")
    if extent is not None and "x" in extent:
        axes[0].set_xlim(extent["x"])
    for ax in axes[2:]:
        ax.set_xlabel("x (m)")
    if several or exact is not None:
        axes[0].legend(loc="best", fontsize="small")


def _limits_1d(results, frames) -> dict:
    """Per-panel limits over *frames*, so an animated 1-D plot keeps still axes."""
    limits = {}
    stored = set(results.frame(frames[0]))
    for name in ["x"] + [panel[0] for panel in _PANELS_1D]:
        if name not in stored:
            continue
        values = np.concatenate([results.field(name, k) for k in frames])
        values = values[np.isfinite(values)]
        if not values.size:
            continue
        low, high = float(values.min()), float(values.max())
        margin = 0.05 * (high - low) if high > low else 0.05 * max(abs(low), 1.0)
        limits[name] = (low - margin, high + margin)
    return limits


def plot_results(results, path, frame: int = -1, field: str = "rho", exact=None, frames=None):
    """Plot one frame (or a row of *frames*) of a results file to an image file; return *path*.

    Parameters
    ----------
    results:
        A :class:`Results` or the path of a results file.
    path:
        Output image; the format follows the suffix (``.png``, ``.pdf``...).
    frame:
        Frame index, negative counting from the end (``-1`` = last).
    field:
        Colour field of 2-D/3-D plots (any stored field, or ``'speed'``).
    exact:
        1-D only: callable ``exact(x, t)`` returning a dict with ``rho``,
        ``u``, ``p`` and ``e`` arrays, drawn as lines behind the particles.
    frames:
        Several frame indices instead of *frame*: a row of snapshots sharing
        one colour scale (1-D: overlaid).

    :func:`snapshot_figure` returns the figure instead of saving it.
    """
    if not isinstance(results, Results):
        with Results(results) as opened:
            return plot_results(opened, path, frame=frame, field=field, exact=exact, frames=frames)
    fig = snapshot_figure(results, [frame] if frames is None else frames, field, exact)
    fig.savefig(path, dpi=120)
    return path


# -- tracer layers -------------------------------------------------------------------------

def assign_layers(heights, layers: int):
    """Split particles into *layers* equal-height bands of their extent; return (layer, edges).

    ``layer[i]`` is 0 for the bottom band up to ``layers - 1`` for the top one;
    ``edges`` are the ``layers + 1`` band boundaries.  Raises :class:`ValueError`
    if *layers* is not positive or a band would be empty (fewer rows of
    particles than layers).
    """
    layers = int(layers)
    if layers < 1:
        raise ValueError(f"the number of tracer layers must be at least 1, not {layers}")
    heights = np.asarray(heights, dtype=float)
    if not heights.size:
        raise ValueError("no material particles to split into tracer layers")
    edges = np.linspace(heights.min(), heights.max(), layers + 1)
    # Interior edges decide; the top particles belong to the top band, not one above it.
    layer = np.clip(np.searchsorted(edges[1:-1], heights, side="right"), 0, layers - 1)
    filled = np.bincount(layer, minlength=layers)
    if np.any(filled == 0):
        raise ValueError(f"only {np.count_nonzero(filled)} of {layers} tracer layers hold "
                         "particles: the initial fill has fewer rows than layers")
    return layer, edges


class TracerLayers:
    """Tracer layers of the material, fixed at one frame and followed by particle id.

    Build with :meth:`from_results` (the usual way: bands of the initial fill)
    or directly from the ids and heights of the particles to trace.
    """

    def __init__(self, ids, heights, layers: int):
        ids = np.asarray(ids, dtype=np.int64)
        layer, self.edges = assign_layers(heights, layers)
        order = np.argsort(ids, kind="stable")
        self.ids = ids[order]
        self.layer = layer[order]
        self.count = int(layers)

    @classmethod
    def from_results(cls, results, layers: int, frame: int = 0) -> TracerLayers:
        """Bands of the material (non-wall) particles by height in *frame* (default the first).

        The height is ``y`` in 2-D and axisymmetric cases, ``z`` in 3-D.
        """
        if results.dimension == 1:
            raise ValueError("tracer layers need a 2-D or 3-D case")
        data = results.frame(frame)
        if "id" not in data:
            raise KeyError(f"{results.path} has no 'id' field to follow tracer particles by")
        material = ~_is_wall(data)
        return cls(data["id"][material], data[_View(results).vertical][material], layers)

    def layer_of(self, ids) -> np.ndarray:
        """The layer (0 = bottom) of each particle id, ``-1`` for ids that were not traced."""
        ids = np.asarray(ids, dtype=np.int64)
        if not self.ids.size:
            return np.full(ids.shape, -1)
        position = np.clip(np.searchsorted(self.ids, ids), 0, self.ids.size - 1)
        traced = self.ids[position] == ids
        return np.where(traced, self.layer[position], -1)

    def counts(self, ids) -> np.ndarray:
        """How many of *ids* (e.g. one frame's) are in each layer, bottom first."""
        layer = self.layer_of(ids)
        return np.bincount(layer[layer >= 0], minlength=self.count)


def tracer_figure(results, layers: int = 7, frames=(-1,), *, tracers=None, extent=None,
                  fig=None) -> Figure:
    """Draw *frames* with the material coloured by tracer layer; return the :class:`Figure`.

    The layers are equal-height bands of the material in frame 0 (or the
    given :class:`TracerLayers` *tracers*), alternating two colours from the
    bottom; particles are followed by id, so removed ones simply vanish.
    Wall particles are faint grey.
    """
    frames = _frame_list(results, frames)
    if tracers is None:
        tracers = TracerLayers.from_results(results, layers)
    view = _View(results)
    if fig is None:
        fig = _new_figure(view.dimension, len(frames), extent or _extent(results, view, frames))
    colours = ListedColormap([TRACER_COLOURS[k % 2] for k in range(tracers.count)])
    bands = BoundaryNorm(np.arange(tracers.count + 1) + 0.5, tracers.count)
    axes = fig.subplots(1, len(frames), sharex=True, sharey=True, squeeze=False)[0]
    for ax, k in zip(axes, frames):
        data = results.frame(k)
        size = _marker_size(len(data[view.horizontal])) / len(frames)
        _draw_walls(ax, data, view, size)
        material = np.flatnonzero(~_is_wall(data))
        layer = tracers.layer_of(data["id"][material])
        untraced = material[layer < 0]   # material that was not there at the reference frame
        if untraced.size:
            ax.scatter(data[view.horizontal][untraced], data[view.vertical][untraced],
                       s=size, linewidths=0, zorder=1, color="0.3")
        traced = view.back_to_front(data, material[layer >= 0])
        ax.scatter(data[view.horizontal][traced], data[view.vertical][traced],
                   c=tracers.layer_of(data["id"][traced]) + 1, cmap=colours, norm=bands,
                   s=size, linewidths=0, zorder=2)
        view.decorate(ax, _frame_title(results, k), extent)
    ticks = np.arange(1, tracers.count + 1)
    fig.colorbar(ScalarMappable(norm=bands, cmap=colours), ax=list(axes), ticks=ticks,
                 label="tracer layer (1 = bottom of the initial fill)",
                 shrink=1.0 if len(frames) == 1 else 0.8)
    fig.suptitle(f"{results.name}: {tracers.count} tracer layers")
    return fig


def plot_tracers(results, path, layers: int = 7, frames=(-1,)):
    """Plot tracer layers (see :func:`tracer_figure`) at *frames* to an image file; return *path*."""
    if not isinstance(results, Results):
        with Results(results) as opened:
            return plot_tracers(opened, path, layers=layers, frames=frames)
    tracer_figure(results, layers, frames).savefig(path, dpi=120)
    return path


# -- animations ----------------------------------------------------------------------------

def _movie_writer(path: Path, fps: int):
    """The writer for *path* and the path it will write (a GIF beside an mp4 without ffmpeg)."""
    suffix = path.suffix.lower()
    if suffix == ".gif":
        return animation.PillowWriter(fps=fps), path
    if suffix == ".mp4":
        if animation.writers.is_available("ffmpeg"):
            return animation.FFMpegWriter(fps=fps), path
        gif = path.with_suffix(".gif")
        warnings.warn(f"ffmpeg is not on PATH: writing {gif} instead of {path}", stacklevel=3)
        return animation.PillowWriter(fps=fps), gif
    raise ValueError(f"animation file must end in .mp4 or .gif, not {path.name!r}")


def animate_results(results, path, field: str = "rho", fps: int = 10, every: int = 1,
                    tracers: int | None = None, exact=None, dpi: int = 100) -> Path:
    """Write every *every*-th frame of a results file to an animation; return the path written.

    *path* ending in ``.mp4`` is written with ffmpeg (matplotlib's
    ``FFMpegWriter``); if ffmpeg is not on ``PATH``, a GIF of the same name
    (suffix ``.gif``) is written instead, with a warning, and its path
    returned.  ``.gif`` is written with Pillow.  The colour scale and the
    axis limits are fixed over the animated frames, so colours and positions
    compare between images.  With *tracers* (a number of layers) the material
    is coloured by tracer layer instead of *field*; *exact* is drawn in 1-D as
    in :func:`plot_results`.
    """
    if not isinstance(results, Results):
        with Results(results) as opened:
            return animate_results(opened, path, field, fps, every, tracers, exact, dpi)
    if int(every) < 1 or int(fps) < 1:
        raise ValueError(f"fps and every must be positive (fps {fps}, every {every})")
    if Path(path).suffix.lower() not in (".mp4", ".gif"):
        raise ValueError(f"animation file must end in .mp4 or .gif, not {Path(path).name!r}")
    frames = list(range(0, len(results), int(every)))
    if not frames:
        raise IndexError(f"no frames in {results.path}")
    dimension = results.dimension
    if tracers is not None:
        layers = TracerLayers.from_results(results, tracers)
        extent = _extent(results, _View(results), frames)

        def draw(fig, k):
            tracer_figure(results, frames=[k], tracers=layers, extent=extent, fig=fig)
    else:
        if dimension == 1:
            extent, norm = _limits_1d(results, frames), None
        else:
            check_field(results, field)
            extent = _extent(results, _View(results), frames)
            norm = _field_norm(results, field, frames)

        def draw(fig, k):
            snapshot_figure(results, [k], field, exact, norm=norm, extent=extent, fig=fig)

    # Only now, after every check of the arguments, decide on the file (and warn about ffmpeg).
    writer, written = _movie_writer(Path(path), int(fps))
    fig = _new_figure(dimension, 1, None if dimension == 1 else extent)
    with writer.saving(fig, str(written), dpi):
        for k in frames:
            fig.clear()   # redrawn whole: the particle count may change between frames
            draw(fig, k)
            writer.grab_frame()
    return written


