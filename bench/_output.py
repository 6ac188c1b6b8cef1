"""How the benchmark scripts write their results: figures, and a JSON table with its figure.
The scripts import it from their own folder."""
import json


def pyplot():
    """matplotlib.pyplot on the Agg backend: the benchmarks write image files, often on
    machines without a display. Imported when a figure is drawn, so the measuring code of a
    script runs (and its tests import it) without matplotlib."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def label(ax, xlabel, ylabel, title=None, **legend):
    """Axis labels, an optional title and the legend (``legend`` goes to ``ax.legend``)."""
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    if title is not None:
        ax.set_title(title)
    ax.legend(**legend)


def save(fig, path, dpi=120):
    """Lay the figure out tightly and write it to path."""
    fig.tight_layout()
    fig.savefig(path, dpi=dpi)


def write_results(out, stem, result, plot):
    """Write OUT/stem.json (the result, indented) and OUT/stem.png drawn by ``plot(result,
    path)``, making OUT if need be; returns the two paths."""
    out.mkdir(parents=True, exist_ok=True)
    table, image = out / f"{stem}.json", out / f"{stem}.png"
    table.write_text(json.dumps(result, indent=2) + "\n")
    plot(result, image)
    return table, image
