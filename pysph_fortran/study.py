"""Studies: families of variants of a case, run side by side and measured.

``accuracy_speed``
    resolution levels, kernels, density forms and neighbour searches of one or more cases (give
    the 3-D and the axisymmetric form of a scene as two cases to compare model forms); each
    variant's wall time and error against the case's ``&reference`` (:mod:`.metrics`); a JSON
    table and a chart of error against wall time with the Pareto front.
``stability``
    the settings where SPH is known to fail (time step past the CFL limit, smoothing length too
    small or too large, artificial stress off, summation density at free surfaces); each run is
    classified by :mod:`.failures`; a JSON map and a figure.

Every variant runs in its own folder under the study's output folder, through the ``sphsim``
executable with one OpenMP thread, as many at a time as ``workers`` (default: the machine's
cores).  A variant whose folder already holds the record of the same case text is not run
again, so an interrupted study resumes where it stopped.
"""

from __future__ import annotations

import copy
import importlib.util
import json
import math
import os
import shutil
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor, as_completed
from pathlib import Path

from .case import Case
from .errors import CaseError

__all__ = ["Variant", "accuracy_speed_variants", "leaner_forms", "stability_variants", "refine", "run_study",
           "accuracy_speed", "stability", "pareto_front", "sphsim_path", "DEFAULT_LEVELS"]

#: Spacing factors of the resolution levels by dimension (1 = the case as shipped): three levels
#: that a 2-core machine runs in minutes.
DEFAULT_LEVELS = {1: (2.0, 1.0, 0.5, 0.25), 2: (1.5, 1.0, 0.75), 3: (1.5, 1.0, 0.75)}
KERNELS = ("cubic_spline", "quintic_spline", "wendland_c2")
DENSITY_FORMS = ("summation", "continuity")
SEARCHES = ("direct", "cell_list", "position_code")
_RECORD = "record.json"


class Variant:
    """One run of a study: a name unique in the study, the family it belongs to, a short label
    for charts, and the case to run."""

    def __init__(self, name: str, family: str, label: str, case: Case, source: str, settings: dict):
        self.name, self.family, self.label, self.case = name, family, label, case
        self.source = source            # the case name it was derived from
        self.settings = settings        # what was changed, for the JSON table

    def __repr__(self):
        return f"Variant({self.name!r}, family={self.family!r})"


# ---------------------------------------------------------------------------------------------
# Building variants

def _absolute_files(case: Case, case_dir: Path) -> Case:
    """A copy whose particle files are absolute paths (variants run in other folders)."""
    case = case.copy()
    for group in case.particles:
        if group.get("file"):
            path = Path(group["file"])
            group["file"] = str(path if path.is_absolute() else (case_dir / path).resolve())
    return case


def _file_generator(case: Case, case_dir: Path):
    """The ``refine(case, factor, folder)`` of the ``cases/make_*.py`` script that writes this
    case's particle files (it lists the case in its ``CASES``), or ``None``."""
    for script in sorted(case_dir.glob("make_*.py")):
        spec = importlib.util.spec_from_file_location(f"_pysph_case_maker_{script.stem}", script)
        module = importlib.util.module_from_spec(spec)
        try:
            spec.loader.exec_module(module)
        except Exception:  # a maker that does not import here cannot refine
            continue
        if case.name in getattr(module, "CASES", ()) and hasattr(module, "refine"):
            return module.refine
    return None


def refine(case: Case, factor: float, case_dir: Path, folder: Path) -> Case:
    """The case with every particle spacing (and explicit smoothing length) times ``factor``.

    Lattice generators are scaled in place: walls built as rectangles keep their thickness (so
    get more layers), segments get more layers, a fixed time step and step count scale with the
    spacing so the Courant number stays.  Cases built from particle files need the ``refine``
    of the script that writes them (see :func:`_file_generator`); without one a ``ValueError``.
    """
    if factor == 1.0:
        return case.copy()
    if any(g.get("shape") == "file" for g in case.particles):
        maker = _file_generator(case, case_dir)
        if maker is None:
            raise ValueError(f"case {case.name!r} reads particle files and no cases/make_*.py "
                             "script offers refine() for it")
        folder.mkdir(parents=True, exist_ok=True)
        return maker(case.copy(), factor, folder)
    case = case.copy()
    _keep_wall_layers(case, factor)
    for group in case.particles:
        group["spacing"] = float(group["spacing"]) * factor
        if group.get("h") is not None:
            group["h"] = float(group["h"]) * factor
        if group.get("shape") == "segment" and group.get("layers") is not None:
            group["layers"] = int(math.ceil(float(group["layers"]) / factor))
    if float(case.run.get("dt") or 0.0) > 0.0:
        case.run["dt"] = float(case.run["dt"]) * factor
        if int(case.run.get("n_steps") or 0) > 0:
            case.run["n_steps"] = int(round(int(case.run["n_steps"]) / factor))
    return case


def _keep_wall_layers(case: Case, factor: float) -> None:
    """Scale the thickness of walls built as rectangles or boxes with the spacing, so a wall
    keeps its number of layers (a wall thinner than the kernel support lets material through).
    The thickness is where a wall's box sticks out of the material's bounding box by at most
    eight spacings; longer overhangs (a floor reaching beyond the column) are kept."""
    boxes = [(g["x_min"], g["x_max"]) for g in case.particles
             if not g.get("wall") and g.get("shape") in ("rectangle", "box")]
    if not boxes:
        return
    lo = [min(float(b[0][d]) for b in boxes) for d in range(len(boxes[0][0]))]
    hi = [max(float(b[1][d]) for b in boxes) for d in range(len(boxes[0][0]))]
    for group in case.particles:
        if not group.get("wall") or group.get("shape") not in ("rectangle", "box"):
            continue
        reach = 8.0 * float(group["spacing"])
        x_min, x_max = [float(v) for v in group["x_min"]], [float(v) for v in group["x_max"]]
        for d in range(len(lo)):
            if 0.0 < lo[d] - x_min[d] <= reach:
                x_min[d] = lo[d] - (lo[d] - x_min[d]) * factor
            if 0.0 < x_max[d] - hi[d] <= reach:
                x_max[d] = hi[d] + (x_max[d] - hi[d]) * factor
        group["x_min"], group["x_max"] = x_min, x_max


#: The families of an accuracy study that swap one &sph setting at spacing factor ``at``: the
#: setting, its choices, the solver's default for it, and a choice's label on the chart.
_SPH_FAMILIES = (
    ("kernel", KERNELS, "cubic_spline", lambda kernel: kernel.replace("_spline", "")),
    ("density", DENSITY_FORMS, "summation", str),
    ("search", SEARCHES, "direct", lambda search: search.replace("_", " ")),
)


def _set_sph_choice(case: Case, family: str, choice: str) -> None:
    """Set ``case.sph[family] = choice`` and drop the settings the variant must not carry over:
    the density filter interval on a switch to continuity density, and the position code's
    box, skin and sort on a switch to any other search."""
    case.sph[family] = choice
    if family == "density" and choice == "continuity":
        case.sph.pop("density_filter_interval", None)
    if family == "search" and choice != "position_code":
        for key in ("search_box", "search_skin", "search_sort"):
            case.sph.pop(key, None)


def _level_name(factor: float) -> str:
    return "base" if factor == 1.0 else f"dx{factor:g}"


def accuracy_speed_variants(case_path, levels=None, at: float = 1.0, families=None, scratch=None) -> list:
    """The variants of one case: resolution levels (spacing factors ``levels``); and at spacing
    factor ``at`` every other kernel, the other density form and the other searches.
    ``families`` limits them to some of ``resolution``, ``kernel``, ``density``, ``search``.
    Refined particle files are written under ``scratch`` (default: a temporary folder); a study
    passes a folder of its own so that the cases, and so the records, are the same next time."""
    case_path = Path(case_path)
    case_dir = case_path.resolve().parent
    base = _absolute_files(Case.from_file(case_path), case_dir)
    name = base.name or case_path.stem
    levels = tuple(levels or DEFAULT_LEVELS[int(base.dimension)])
    families = set(families or ("resolution", "kernel", "density", "search"))
    out = []
    scratch = Path(scratch) if scratch is not None else Path(os.environ.get("TMPDIR", "/tmp")) / f"pysph_study_{os.getpid()}"

    def refined(factor, tag):
        return refine(base, factor, case_dir, scratch / name / tag)

    if "resolution" in families:
        for factor in levels:
            out.append(Variant(f"{name}/{_level_name(factor)}", "resolution", f"dx x{factor:g}",
                               refined(factor, _level_name(factor)), name, {"spacing_factor": factor}))
    anchor = refined(at, "anchor")
    suffix = "" if at == 1.0 else f"_{_level_name(at)}"
    for family, choices, default, label in _SPH_FAMILIES:
        if family not in families:
            continue
        current = base.sph.get(family, default)
        for choice in choices:
            if choice != current:
                case = anchor.copy()
                _set_sph_choice(case, family, choice)
                out.append(Variant(f"{name}/{family}_{choice}{suffix}", family, label(choice), case, name,
                                   {family: choice, "spacing_factor": at}))
    if not any(v.name == f"{name}/base" for v in out):   # the case as shipped is always a point
        out.insert(0, Variant(f"{name}/base", "resolution", "dx x1", base.copy(), name, {"spacing_factor": 1.0}))
    return out


# ---------------------------------------------------------------------------------------------
# Running variants

def sphsim_path() -> str:
    """The installed sphsim: beside this Python (a virtual environment's bin/), else on PATH."""
    beside = Path(sys.executable).parent / "sphsim"
    if beside.exists():
        return str(beside)
    found = shutil.which("sphsim")
    if found is None:
        raise FileNotFoundError("sphsim is not installed beside this Python nor on PATH (run 'bash .ci/setup')")
    return found


def _run_one(variant: Variant, folder: Path, threads: int, timeout: float | None) -> dict:
    """Run one variant with sphsim in its own folder (or reuse its record); return the record."""
    from .results import Results

    folder.mkdir(parents=True, exist_ok=True)
    text = variant.case.to_string()
    record_path = folder / _RECORD
    if record_path.exists():
        try:
            record = json.loads(record_path.read_text())
        except json.JSONDecodeError:
            record = {}
        if record.get("case_text") == text:
            record["reused"] = True
            return record
    case_file = folder / "case.nml"
    case_file.write_text(text)
    out = folder / "results.h5"
    if out.exists():
        out.unlink()
    record = {"name": variant.name, "family": variant.family, "label": variant.label,
              "case": variant.source, "settings": variant.settings, "case_text": text}
    start = time.perf_counter()
    try:
        done = subprocess.run([sphsim_path(), str(case_file), "-o", str(out), "--quiet"], capture_output=True,
                              text=True, timeout=timeout, env=dict(os.environ, OMP_NUM_THREADS=str(threads)))
        returncode, message = done.returncode, (done.stderr or done.stdout).strip()
    except subprocess.TimeoutExpired:
        returncode, message = -1, f"stopped after the study's time limit of {timeout:g} s"
    record["elapsed_seconds"] = time.perf_counter() - start
    record["exit_status"] = returncode
    if returncode == 2:
        record["status"] = "not applicable"
        record["reason"] = message.splitlines()[-1] if message else "case refused"
    elif out.exists():
        try:
            with Results(out) as results:
                record.update(_describe_run(results))
        except Exception as exc:  # noqa: BLE001 - an unreadable file is part of the record
            record["status"] = "failed: results unreadable"
            record["reason"] = str(exc)
        if returncode == -1:
            record["status"] = "failed: time limit"
            record["reason"] = message
    else:
        record["status"] = "failed: no results"
        record["reason"] = message.splitlines()[-1] if message else f"sphsim exit status {returncode}"
    record_path.write_text(json.dumps(record, indent=1) + "\n")
    return record


def _describe_run(results) -> dict:
    info = results.run_info
    return {"status": results.status, "particles": int(results.n_particles),
            "steps": int(info.get("steps", 0)), "time": float(info.get("time", 0.0)),
            "wall_seconds": float(info.get("wall_total", 0.0)), "threads": int(info.get("threads", 1))}


def _evaluation_tag(evaluate) -> str:
    """Which evaluation a record has had: a kept run is evaluated again when the metrics or the
    failure detectors have changed since."""
    from . import failures, metrics

    return f"{evaluate.__name__} metrics {metrics.VERSION} failures {failures.VERSION}"


def run_study(variants, out_dir, workers: int | None = None, threads: int = 1, progress=None,
              timeout: float | None = None, evaluate=None) -> list:
    """Run the variants (``workers`` at a time), calling ``evaluate(record, results_path)`` on
    each finished one that has no evaluation yet; return the records in the variants' order."""
    out_dir = Path(out_dir)
    workers = workers or max(1, (os.cpu_count() or 1) // threads)
    records = [None] * len(variants)
    with ThreadPoolExecutor(max_workers=workers) as pool:
        futures = {pool.submit(_run_one, v, out_dir / v.name, threads, timeout): k for k, v in enumerate(variants)}
        for done_count, future in enumerate(as_completed(futures), start=1):
            k = futures[future]
            record = future.result()
            folder = out_dir / variants[k].name
            if evaluate is not None and record.get("evaluated") != _evaluation_tag(evaluate):
                evaluate(record, folder / "results.h5")
                record["evaluated"] = _evaluation_tag(evaluate)
                saved = {key: value for key, value in record.items() if key != "reused"}
                (folder / _RECORD).write_text(json.dumps(saved, indent=1) + "\n")
            records[k] = record
            if progress is not None:
                progress(done_count, len(variants), record)
    return records


# ---------------------------------------------------------------------------------------------
# Accuracy against speed

def pareto_front(records) -> list:
    """Names of the stable records that no other stable record beats in both wall time and error."""
    usable = sorted((r for r in records if r.get("error") is not None and r.get("wall_seconds")
                     and (r.get("stability") or {}).get("outcome", "stable") == "stable"),
                    key=lambda r: (r["wall_seconds"], r["error"]))
    front, best = [], math.inf
    for record in usable:
        # a run counts as better only beyond round-off (the searches give the same result to it)
        if record["error"] < best * (1.0 - 1e-9):
            front.append(record["name"])
            best = record["error"]
    return front


def _evaluate_accuracy(record: dict, results_path: Path) -> None:
    """The error against the reference, and the stability detectors' verdict: a run they
    flag keeps its error in the table but is left off the Pareto front."""
    from .failures import classify
    from .metrics import evaluate
    from .results import Results

    record["error"] = None
    if not str(record.get("status", "")).startswith("completed"):
        return
    with Results(results_path) as results:
        try:
            record.update(evaluate(results))
        except ValueError as exc:
            record["status"] = "completed; metric failed"
            record["reason"] = str(exc)
        record["stability"] = classify(results)


def _progress_printer(stream):
    def show(k, n, record):
        detail = record.get("status", "?")
        if record.get("error") is not None:
            detail = f"error {record['error']:.4g}"
        elif record.get("reason"):
            detail += f" ({record['reason'][:90]})"
        wall = record.get("wall_seconds")
        reused = ", kept from an earlier run" if record.get("reused") else ""
        timing = f", {wall:.1f} s" if wall else ""
        print(f"[{k}/{n}] {record['name']}: {detail}{timing}{reused}", file=stream, flush=True)
    return show


def leaner_forms(case_path, folder) -> list:
    """Case files of the cheaper model forms that :func:`pysph_fortran.advise.advise` finds for
    a case (e.g. the axisymmetric form of a 3D cylinder), written into ``folder``."""
    from .advise import advise

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for form in advise(case_path)["forms"]:
        if form.get("exactness") == "as given" or not form.get("case_text"):
            continue
        case = Case.from_string(form["case_text"])
        path = folder / f"{case.name}.nml"
        path.write_text(form["case_text"])
        paths.append(path)
    return paths


def accuracy_speed(case_paths, out_dir, levels=None, at: float = 1.0, families=None, workers=None,
                   stream="stderr", timeout=None, forms: bool = False) -> dict:
    """Run the accuracy-speed study of one or more cases; write ``accuracy_speed.json`` and
    ``accuracy_speed.png`` into ``out_dir`` and return the table.  With ``forms``, the leaner
    model forms that ``advise`` finds for each case run too, at the resolution levels."""
    from .metrics import reference_of

    out_dir = Path(out_dir).resolve()   # absolute: the refined cases name their particle files by it
    out_dir.mkdir(parents=True, exist_ok=True)
    variants, listed = [], []
    for path in case_paths:
        reference_of(Case.from_file(path))  # fail before running anything
        listed.append(path)
        variants += accuracy_speed_variants(path, levels=levels, at=at, families=families,
                                            scratch=out_dir / "particle_files")
        if forms:
            for form_path in leaner_forms(path, out_dir / "forms"):
                variants += accuracy_speed_variants(form_path, levels=levels, families=("resolution",),
                                                    scratch=out_dir / "particle_files")
                listed.append(form_path)
    stream = sys.stderr if stream == "stderr" else stream   # looked up now: pytest swaps sys.stderr
    printer = _progress_printer(stream) if stream is not None else None
    records = run_study(variants, out_dir, workers=workers, progress=printer, timeout=timeout,
                        evaluate=_evaluate_accuracy)
    table = {"study": "accuracy-speed", "cases": [str(p) for p in listed],
             "threads_per_run": 1, "variants": [_public(r) for r in records],
             "pareto": pareto_front(records)}
    (out_dir / "accuracy_speed.json").write_text(json.dumps(table, indent=1) + "\n")
    plot_accuracy_speed(table, out_dir / "accuracy_speed.png")
    return table


def _public(record: dict) -> dict:
    return {k: v for k, v in record.items() if k not in ("case_text", "reused", "evaluated")}


_FAMILY_COLOURS = {"resolution": "tab:blue", "kernel": "tab:orange", "density": "tab:green",
                   "search": "tab:purple"}
_CASE_MARKERS = "osD^vP*X"


def plot_accuracy_speed(table: dict, image) -> None:
    """Error against wall time on log axes, one labelled point per variant, the Pareto front
    drawn as a step line; variants without an error are listed under the chart."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    records = table["variants"]
    cases = list(dict.fromkeys(r["case"] for r in records))
    figure = Figure(figsize=(9, 6.5), constrained_layout=True)
    FigureCanvasAgg(figure)
    ax = figure.add_subplot()
    front = set(table.get("pareto", []))
    placed = []   # label anchors in log coordinates, to stack labels of points that coincide
    for record in records:
        if record.get("error") is None or not record.get("wall_seconds"):
            continue
        marker = _CASE_MARKERS[cases.index(record["case"]) % len(_CASE_MARKERS)]
        error = max(record["error"], 1e-6)
        colour = _FAMILY_COLOURS.get(record["family"], "grey")
        unstable = (record.get("stability") or {}).get("outcome", "stable") != "stable"
        ax.scatter(record["wall_seconds"], error, marker=marker, s=60 if record["name"] in front else 36,
                   color="none" if unstable else colour, zorder=3,
                   edgecolors=colour if unstable else ("black" if record["name"] in front else "none"))
        tag = record["label"] if len(cases) == 1 else f"{record['case']}: {record['label']}"
        if unstable:
            tag += f" ({record['stability']['reason']})"
        anchor = (math.log10(record["wall_seconds"]), math.log10(error))
        stack = sum(1 for a in placed if abs(a[0] - anchor[0]) < 0.08 and abs(a[1] - anchor[1]) < 0.03)
        placed.append(anchor)
        ax.annotate(tag, (record["wall_seconds"], error), textcoords="offset points", xytext=(4, 3 - 9 * stack),
                    fontsize=7)
    points = sorted((r["wall_seconds"], max(r["error"], 1e-6)) for r in records if r["name"] in front)
    if points:
        xs, ys = zip(*points)
        ax.step(xs, ys, where="post", color="black", linewidth=1, label="Pareto front", zorder=2)
    for family, colour in _FAMILY_COLOURS.items():
        if any(r["family"] == family for r in records):
            ax.scatter([], [], color=colour, label=family)
    for k, name in enumerate(cases):
        ax.scatter([], [], marker=_CASE_MARKERS[k % len(_CASE_MARKERS)], color="grey", label=name)
    if any((r.get("stability") or {}).get("outcome", "stable") != "stable" for r in records if r.get("error") is not None):
        ax.scatter([], [], color="none", edgecolors="grey", label="flagged by the stability detectors")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("wall time of the run, s (1 thread)")
    metrics = sorted({r.get("metric") for r in records if r.get("metric")})
    ax.set_ylabel("error: " + ", ".join(_error_label(m) for m in metrics))
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8, loc="best")
    missing = [f"{r['name']}: {r.get('status')}" for r in records if r.get("error") is None]
    title = "accuracy against speed: " + ", ".join(cases)
    if missing:   # under the title, where no point or legend can sit
        import textwrap

        title += "\n" + "\n".join(textwrap.shorten("not on the chart: " + m, 130) for m in missing)
    ax.set_title(title, fontsize=9)
    figure.savefig(image, dpi=120)


def _error_label(metric: str) -> str:
    return "L1 density error" if metric == "riemann_l1" else f"|{metric.replace('_', ' ')} / reference - 1|"


# ---------------------------------------------------------------------------------------------
# Stability

#: Courant numbers past the limit that the stability study runs with a fixed time step.
UNSTABLE_COURANT = (1.5, 3.0)
#: Smoothing length / spacing: too few neighbours, and so many that cubic-spline pairs clump.
H_FACTORS = (0.8, 2.5)


def _first_time_step(case: Case) -> float:
    """The CFL time step the solver takes first for this case at Courant number 0.3."""
    from .simulation import Simulation

    probe = case.copy()
    probe.run.update(dt=None, cfl=0.3, n_steps=1, t_end=None, allow_unstable=None)
    with Simulation(probe) as sim:
        sim.advance(1)
        dt = sim.info["dt"]
    if not dt > 0.0:
        raise ValueError(f"case {case.name!r}: no CFL time step to scale (dt = {dt})")
    return dt


def stability_variants(case_path, t_end: float | None = None, spacing_factor: float = 1.0, scratch=None) -> list:
    """The case as shipped, then the settings where SPH is known to fail: a fixed time step at
    Courant numbers past the limit, smoothing lengths too small and too large, artificial
    stress off (where the case has it), the axis mirror off (axisymmetric cases), tension
    cracking off (Drucker-Prager), summation density (where the case uses continuity)."""
    case_path = Path(case_path)
    base = _absolute_files(Case.from_file(case_path), case_path.resolve().parent)
    name = base.name or case_path.stem
    if spacing_factor != 1.0:   # e.g. a coarser lattice, so that the sweep runs in minutes
        scratch = Path(scratch) if scratch is not None else Path(os.environ.get("TMPDIR", "/tmp")) / f"pysph_study_{os.getpid()}"
        base = refine(base, spacing_factor, case_path.resolve().parent, scratch / name / f"dx{spacing_factor:g}")
    if t_end is not None:
        if int(base.run.get("n_steps") or 0) > 0 and float(base.run.get("dt") or 0.0) > 0.0:
            base.run["n_steps"] = max(1, int(round(t_end / float(base.run["dt"]))))
        base.run["t_end"] = t_end
    out = [Variant(f"{name}/as shipped", "default", "as shipped", base.copy(), name, {})]

    dt0 = _first_time_step(base)
    duration = float(base.run.get("t_end") or 0.0)
    if int(base.run.get("n_steps") or 0) > 0 and float(base.run.get("dt") or 0.0) > 0.0:
        duration = int(base.run["n_steps"]) * float(base.run["dt"])
    for courant in UNSTABLE_COURANT:
        case = base.copy()
        case.run.update(dt=dt0 * courant / 0.3, allow_unstable=True, cfl=None, n_steps=None, t_end=duration)
        out.append(Variant(f"{name}/courant {courant:g}", "time step", f"Courant {courant:g}", case, name,
                           {"courant": courant, "dt": dt0 * courant / 0.3}))
    if any(g.get("h") is not None for g in base.particles):
        # the case sets h itself: halve and double it
        for scale in (0.5, 2.0):
            case = base.copy()
            for group in case.particles:
                if group.get("h") is not None:
                    group["h"] = float(group["h"]) * scale
            out.append(Variant(f"{name}/h x{scale:g}", "smoothing length", f"h x{scale:g}", case, name,
                               {"h_scale": scale}))
    else:
        for factor in H_FACTORS:
            case = base.copy()
            case.sph["h_factor"] = factor
            out.append(Variant(f"{name}/h {factor:g} dx", "smoothing length", f"h = {factor:g} dx", case, name,
                               {"h_factor": factor}))
    if float(base.sph.get("artificial_stress") or 0.0) > 0.0:
        case = base.copy()
        case.sph["artificial_stress"] = 0.0
        out.append(Variant(f"{name}/no artificial stress", "tensile instability", "artificial stress off",
                           case, name, {"artificial_stress": 0.0}))
    if str(base.run.get("geometry", "cartesian")) == "axisymmetric":
        case = base.copy()
        case.run["axis_mirror"] = False
        out.append(Variant(f"{name}/axis mirror off", "symmetry axis", "axis mirror off", case, name,
                           {"axis_mirror": False}))
    if any(str(m.get("model")) == "drucker_prager" for m in base.materials):
        case = base.copy()
        for material in case.materials:
            if str(material.get("model")) == "drucker_prager":
                material["tension_cracking"] = False
        out.append(Variant(f"{name}/no tension cracking", "tension", "tension cracking off", case, name,
                           {"tension_cracking": False}))
    if base.sph.get("density") == "continuity":
        case = base.copy()
        case.sph["density"] = "summation"
        case.sph.pop("density_filter_interval", None)
        out.append(Variant(f"{name}/summation density", "free surface", "summation density", case, name,
                           {"density": "summation"}))
    return out


def _evaluate_stability(record: dict, results_path: Path) -> None:
    from .failures import classify
    from .results import Results

    if record.get("status") == "not applicable":
        record.update(outcome="not applicable", time=None, detail="")
        return
    if not results_path.exists():
        record.update(outcome="failed", reason=record.get("reason", "no results"), time=None, detail="")
        return
    with Results(results_path) as results:
        verdict = classify(results)
    if record.get("status") == "failed: time limit":
        verdict = {"outcome": "failed", "reason": "time limit", "time": record.get("time"),
                   "detail": record.get("reason", "")}
    record.update(verdict)


def stability(case_paths, out_dir, t_end=None, workers=None, stream="stderr", timeout=None,
              spacing_factor: float = 1.0) -> dict:
    """Run the stability study of one or more cases; write ``stability.json`` and
    ``stability.png`` into ``out_dir`` and return the map."""
    out_dir = Path(out_dir).resolve()   # absolute: the refined cases name their particle files by it
    out_dir.mkdir(parents=True, exist_ok=True)
    variants = []
    for path in case_paths:
        variants += stability_variants(path, t_end=t_end, spacing_factor=spacing_factor,
                                       scratch=out_dir / "particle_files")

    stream = sys.stderr if stream == "stderr" else stream

    def show(k, n, record):
        when = f" at t = {record['time']:.4g} s" if record.get("time") is not None and record["outcome"] == "failed" else ""
        why = f": {record['reason']}" if record.get("reason") and record["outcome"] != "stable" else ""
        print(f"[{k}/{n}] {record['name']}: {record['outcome']}{why}{when}", file=stream, flush=True)

    records = run_study(variants, out_dir, workers=workers, progress=show if stream is not None else None,
                        timeout=timeout, evaluate=_evaluate_stability)
    table = {"study": "stability", "cases": [str(p) for p in case_paths], "spacing_factor": spacing_factor,
             "t_end": t_end,
             "runs": [_public(r) for r in records]}
    (out_dir / "stability.json").write_text(json.dumps(table, indent=1) + "\n")
    plot_stability(table, out_dir / "stability.png")
    return table


_OUTCOME_COLOURS = {"stable": "#8fd18f", "failed": "#f08c8c", "incomplete": "#f0d08c", "not applicable": "#dddddd"}


def plot_stability(table: dict, image) -> None:
    """One row per case, one cell per setting, coloured by outcome and labelled with the reason
    and the time of failure."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.patches import Patch, Rectangle

    runs = table["runs"]
    cases = list(dict.fromkeys(r["case"] for r in runs))
    settings = list(dict.fromkeys(r["label"] for r in runs))
    figure = Figure(figsize=(max(6.0, 1.9 * len(settings)), 1.2 + 1.0 * len(cases)), constrained_layout=True)
    FigureCanvasAgg(figure)
    ax = figure.add_subplot()
    for run in runs:
        col, row = settings.index(run["label"]), cases.index(run["case"])
        ax.add_patch(Rectangle((col, row), 1, 1, facecolor=_OUTCOME_COLOURS.get(run["outcome"], "white"),
                               edgecolor="white", linewidth=2))
        text = run["outcome"]
        if run["outcome"] == "failed":
            text = run.get("reason", "failed")
            if run.get("time") is not None:
                text += f"\nt = {run['time']:.3g} s"
        ax.text(col + 0.5, row + 0.5, text, ha="center", va="center", fontsize=7, wrap=True)
    ax.set_xlim(0, len(settings))
    ax.set_ylim(len(cases), 0)
    ax.set_xticks([k + 0.5 for k in range(len(settings))], settings, fontsize=8, rotation=20)
    ax.set_yticks([k + 0.5 for k in range(len(cases))], cases, fontsize=8)
    ax.tick_params(length=0)
    for spine in ax.spines.values():
        spine.set_visible(False)
    ax.legend(handles=[Patch(color=c, label=o) for o, c in _OUTCOME_COLOURS.items()], fontsize=7,
              loc="upper center", bbox_to_anchor=(0.5, -0.25), ncol=4, frameon=False)
    ax.set_title("stability: settings against outcome", fontsize=10)
    figure.savefig(image, dpi=120)
