"""Calibration: fit case parameters to measured values by bounded weighted least squares.

A TOML spec names the case (a case file, or a ``cases/make_*.py`` builder and the function
that writes the case text), the parameters to fit (case parameter paths with bounds, a start
and an optional log scale) and the experiments (per experiment: the changes that make it, the
metric read from its results, the measured value and its standard uncertainty).  The fit
minimises ``sum_i ((model_i - measured_i) / uncertainty_i)^2 / 2`` over the parameters inside
their bounds; ``docs/calibrate.md`` describes the spec in full.

Parameter paths follow the group and key names of the case file, as :class:`~.case.Case`
stores them: ``run.t_end``, ``sph.alpha``, ``material.youngs_modulus`` (the only material),
``material[2].youngs_modulus`` (the second ``&material`` group in file order),
``particles[*].friction`` (every ``&particles`` group that sets ``friction``), and
``build.speed`` (an argument of the builder function).

Method.  The default is :func:`scipy.optimize.least_squares` (trust region reflective, which
keeps every trial point inside the bounds) with a forward-difference Jacobian computed here,
so that its points run side by side.  The finite-difference step is a fixed fraction of each
parameter's range (``diff_step``, default 2 %), not SciPy's square root of machine epsilon:
the metrics of SPH runs are smooth in the parameters only down to the jitter of the time
step and frame sampling (the CFL step changes with the sound speed, zero crossings are
interpolated between frames), and a step of a few percent of the range stays far above that
jitter while the model stays close to linear across it.  A Gauss-Newton method then needs
a handful of Jacobians (n + 1 runs per experiment each, run in parallel) where a direct
search needs tens of sequential points, and the Jacobian at the solution gives the
parameter covariance and the singular values.  For metrics that jump (a count of particles
in a die), ``method = "nelder_mead"`` runs SciPy's bounded Nelder-Mead on the same cost;
its result still gets the Jacobian at the end, with the caveat that it is then only as good
as the metric's smoothness over one step.

Runs go through ``sphsim`` (one OpenMP thread each, ``workers`` at a time).  Each run lives in
``OUT/runs/<hash>/`` named by the SHA-256 of its case text (and of the particle files it
reads), with a ``record.json`` holding that text and the metrics read from it; a later call
finds the record and does not run the case again, so a calibration that was stopped resumes
where it was, and a repeated one reruns nothing.  ``OUT/calibration.json`` holds every
evaluation, the best parameters, each experiment's residual, the Jacobian, its singular
values, the valleys (directions the data leave free) and the covariance;
``OUT/calibration_fit.png`` and ``OUT/calibration_path.png`` are the figures.
:func:`predict` runs the fitted parameters at other experiments through the same records.
"""

from __future__ import annotations

import difflib
import hashlib
import importlib.util
import inspect
import json
import math
import re
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .case import REPEATED_GROUPS, SINGLE_GROUPS, Case
from .errors import CaseError, SimulationError

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

__all__ = ["SpecError", "CalibrationError", "Spec", "Parameter", "Experiment", "load_spec", "calibrate", "predict",
           "plot_fit", "plot_path", "METHODS"]

METHODS = ("least_squares", "nelder_mead")
#: group names that a parameter path may start with -> the Case attribute
_GROUPS = {**{name: name for name in SINGLE_GROUPS}, **REPEATED_GROUPS}
_PATH = re.compile(r"^(?P<group>[a-z_]+)(?:\[(?P<index>\*|[0-9]+)\])?\.(?P<key>[A-Za-z][A-Za-z0-9_]*)$")
_RECORD = "record.json"
#: the residual given to every experiment of a trial point whose run failed: far above any fit
FAILED_RESIDUAL = 1.0e6


class SpecError(CaseError):
    """The calibration spec is invalid; the message starts with ``FILE:LINE:``."""

    def __init__(self, path, line: int, message: str):
        super().__init__(f"{path}:{line}: {message}")
        self.path, self.line = Path(path), line


class CalibrationError(SimulationError):
    """A run that the fit needs failed or its metric could not be read."""


# ---------------------------------------------------------------------------------------------
# Where keys are in the TOML text (tomllib gives no positions for values)

def _strip_comment(line: str) -> str:
    quote = None
    for k, char in enumerate(line):
        if quote:
            if char == quote:
                quote = None
        elif char in "\"'":
            quote = char
        elif char == "#":
            return line[:k]
    return line


def _split_dotted(text: str) -> list:
    return [part.strip().strip("\"'") for part in re.findall(r'"[^"]*"|\'[^\']*\'|[^.]+', text)]


_KEY = r'("[^"]*"|\'[^\']*\'|[A-Za-z0-9_\-.]+)\s*='


def key_lines(text: str) -> dict:
    """Line numbers of the tables and keys of a TOML text: ``("case", "file")``,
    ``("parameters", 0)`` (the first ``[[parameters]]``), ``("parameters", 0, "start")``,
    ``("experiments", 1, "set", "run.t_end")``, including the keys of one-line inline tables."""
    lines, counts, table = {}, {}, ()
    for number, raw in enumerate(text.splitlines(), start=1):
        line = _strip_comment(raw).strip()
        array = re.match(r"^\[\[\s*(.+?)\s*\]\]$", line)
        header = re.match(r"^\[\s*([^\[\]]+?)\s*\]$", line)
        if array:
            parts = _split_dotted(array.group(1))
            name = ".".join(parts)
            counts[name] = counts.get(name, -1) + 1
            table = (*parts, counts[name])
            lines.setdefault(table, number)
        elif header:
            parts = _split_dotted(header.group(1))
            if parts[0] in counts and len(parts) > 1:   # a subtable of the latest array entry
                table = (parts[0], counts[parts[0]], *parts[1:])
            else:
                table = tuple(parts)
            lines.setdefault(table, number)
        else:
            match = re.match(_KEY, line)
            if not match:
                continue
            key = match.group(1).strip("\"'")
            lines.setdefault((*table, key), number)
            rest = line[match.end():].strip()
            if rest.startswith("{"):
                for inner in re.finditer(_KEY, rest[1:]):
                    lines.setdefault((*table, key, inner.group(1).strip("\"'")), number)
    return lines


class _Where:
    """Line lookup for a spec: the line of a key, else of the nearest table holding it."""

    def __init__(self, path: Path, text: str):
        self.path, self.lines = path, key_lines(text)

    def line(self, *key) -> int:
        for cut in range(len(key), 0, -1):
            if key[:cut] in self.lines:
                return self.lines[key[:cut]]
        return 1

    def error(self, key: tuple, message: str) -> SpecError:
        return SpecError(self.path, self.line(*key), message)


# ---------------------------------------------------------------------------------------------
# The spec

@dataclass
class Parameter:
    """One fitted parameter: a path, bounds, a start and the scale it is fitted in."""
    path: str
    start: float
    lower: float
    upper: float
    log: bool = False

    def to_unit(self, value: float) -> float:
        """The value as a fraction of the range, in the fitting scale (0 = lower, 1 = upper)."""
        f = math.log10 if self.log else float
        return (f(value) - f(self.lower)) / (f(self.upper) - f(self.lower))

    def from_unit(self, u: float) -> float:
        """The value at a fraction of the range; the start and the bounds come back exactly, so
        that the start's case text is the one the spec gives."""
        if u == self.to_unit(self.start):
            return self.start
        if u <= 0.0 or u >= 1.0:
            return self.lower if u <= 0.0 else self.upper
        f = math.log10 if self.log else float
        q = f(self.lower) + float(u) * (f(self.upper) - f(self.lower))
        value = 10.0 ** q if self.log else q
        return min(max(value, self.lower), self.upper)

    @property
    def span(self) -> float:
        """The range in the fitting scale (decades for a log scale)."""
        f = math.log10 if self.log else float
        return f(self.upper) - f(self.lower)


@dataclass
class Experiment:
    """One measurement: the changes that make the experiment, the metric and the value."""
    name: str
    metric: str
    measured: float
    uncertainty: float
    changes: dict = field(default_factory=dict)    # parameter path -> value
    options: dict = field(default_factory=dict)    # metric settings
    key: str | None = None                         # item of a dict-valued script metric


@dataclass
class Spec:
    """A calibration spec read by :func:`load_spec`."""
    path: Path
    parameters: list
    experiments: list
    case_file: Path | None = None
    builder: Path | None = None
    function: str = "case_text"
    arguments: dict = field(default_factory=dict)
    method: str = "least_squares"
    max_evaluations: int = 40
    diff_step: float = 0.02
    xtol: float = 1.0e-3
    ftol: float = 1.0e-6
    simplex_step: float = 0.1
    workers: int | None = None
    time_limit: float | None = None
    output: Path | None = None
    _builder_module: object = None

    # -- cases -------------------------------------------------------------------------------
    def base_case(self, build: dict | None = None) -> Case:
        """The case before any change: read from the file, or written by the builder with its
        arguments (those of ``[case] arguments`` updated by ``build``)."""
        from .study import _absolute_files

        if self.case_file is not None:
            return _absolute_files(Case.from_file(self.case_file), self.case_file.resolve().parent)
        arguments = {**self.arguments, **(build or {})}
        made = getattr(self.builder_module(), self.function)(**arguments)
        case = made if isinstance(made, Case) else Case.from_string(str(made))
        return _absolute_files(case, self.builder.resolve().parent)

    def builder_module(self):
        if self._builder_module is None:
            self._builder_module = _load_script(self.builder)
        return self._builder_module

    def case_for(self, experiment: Experiment, values) -> Case:
        """The case of one experiment with the fitted parameters at ``values``."""
        changes = {**experiment.changes, **{p.path: v for p, v in zip(self.parameters, values)}}
        build = {path[len("build."):]: v for path, v in changes.items() if path.startswith("build.")}
        case = self.base_case(build)
        for path, value in changes.items():
            if not path.startswith("build."):
                _set(case, path, value)
        return case


def _load_script(path: Path):
    spec = importlib.util.spec_from_file_location(f"_pysph_calibrate_{path.stem}", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _groups_at(case: Case, path: str) -> tuple:
    """The groups a case parameter path addresses and its key; ``ValueError`` if none."""
    match = _PATH.match(path)
    if not match:
        raise ValueError(f"'{path}' is not a parameter path (GROUP.KEY, GROUP[N].KEY, GROUP[*].KEY "
                         "or build.ARGUMENT)")
    group, index, key = match.group("group"), match.group("index"), match.group("key").lower()
    if group not in _GROUPS:
        raise ValueError(f"'{path}': no group '{group}' (one of {', '.join(_GROUPS)}, or build)")
    if group in SINGLE_GROUPS:
        if index is not None:
            raise ValueError(f"'{path}': &{group} appears once, it takes no index")
        return [getattr(case, group)], key
    groups = getattr(case, _GROUPS[group])
    if index is None:
        if len(groups) != 1:
            raise ValueError(f"'{path}': the case has {len(groups)} &{group} groups; say which with "
                             f"{group}[N].{key} (N from 1, in file order) or {group}[*].{key}")
        return groups, key
    if index == "*":
        having = [g for g in groups if g.get(key) is not None]
        if not having:
            raise ValueError(f"'{path}': no &{group} group of the case sets {key}")
        return having, key
    if not 1 <= int(index) <= len(groups):
        raise ValueError(f"'{path}': the case has {len(groups)} &{group} groups")
    return [groups[int(index) - 1]], key


def _set(case: Case, path: str, value) -> None:
    groups, key = _groups_at(case, path)
    for group in groups:
        group[key] = value


def _solver_parameters() -> dict | None:
    """The solver's parameter names by group, from its parameter table (None without the
    compiled extension)."""
    from .case import describe_parameters

    try:
        text = describe_parameters("text")
    except Exception:  # noqa: BLE001 - no extension: the case reader checks names at run time
        return None
    table, group = {}, None
    for line in text.splitlines():
        header = re.match(r"^&([a-z_]+)\s*$", line)
        if header:
            group = header.group(1)
            table[group] = set()
        elif group and re.match(r"^  [a-z][a-z0-9_]*\s", line):
            table[group].add(line.split()[0])
    return table


def _number(value, where: _Where, key: tuple, name: str, positive: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise where.error(key, f"{name} must be a finite number, not {value!r}")
    if positive and not value > 0.0:
        raise where.error(key, f"{name} must be positive, not {value!r}")
    return float(value)


def _flatten(table: dict, prefix: str = "") -> dict:
    """``{"run": {"t_end": 1}}`` and ``{"run.t_end": 1}`` alike -> ``{"run.t_end": 1}``."""
    out = {}
    for key, value in table.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict):
            out.update(_flatten(value, name + "."))
        else:
            out[name] = value
    return out


def load_spec(path) -> Spec:
    """Read and check a calibration spec; a :class:`SpecError` names the file and line of the
    first problem (an unknown parameter, bounds that do not contain the start, a missing or
    unknown metric, ...)."""
    from . import metrics

    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise SpecError(path, 1, f"cannot read the spec: {exc.strerror or exc}") from None
    where = _Where(path, text)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        found = re.search(r"line (\d+)", str(exc))
        raise SpecError(path, int(found.group(1)) if found else 1, f"not valid TOML: {exc}") from None
    folder = path.resolve().parent
    for name in data:
        if name not in ("case", "fit", "parameters", "experiments"):
            raise where.error((name,), f"unknown table [{name}] (expected [case], [fit], [[parameters]], "
                              "[[experiments]])")

    # [case]
    case_table = data.get("case")
    if not isinstance(case_table, dict):
        raise where.error(("case",), "the spec needs a [case] table with file = ... or builder = ...")
    for name in case_table:
        if name not in ("file", "builder", "function", "arguments"):
            raise where.error(("case", name), f"unknown key {name} in [case] (file, builder, function, arguments)")
    spec = Spec(path=path, parameters=[], experiments=[])
    if ("file" in case_table) == ("builder" in case_table):
        raise where.error(("case",), "[case] needs exactly one of file = ... and builder = ...")
    if "file" in case_table:
        spec.case_file = folder / str(case_table["file"])
        if not spec.case_file.is_file():
            raise where.error(("case", "file"), f"no case file {spec.case_file}")
        if "arguments" in case_table or "function" in case_table:
            raise where.error(("case", "arguments" if "arguments" in case_table else "function"),
                              "function and arguments belong to a builder, not a case file")
    else:
        spec.builder = folder / str(case_table["builder"])
        if not spec.builder.is_file():
            raise where.error(("case", "builder"), f"no builder script {spec.builder}")
        spec.function = str(case_table.get("function", "case_text"))
        spec.arguments = dict(case_table.get("arguments", {}))
        try:
            module = spec.builder_module()
        except Exception as exc:  # noqa: BLE001 - any failure to import the script
            raise where.error(("case", "builder"), f"cannot import {spec.builder}: {exc}") from None
        if not callable(getattr(module, spec.function, None)):
            raise where.error(("case", "function"), f"{spec.builder.name} has no function {spec.function}()")

    # [fit]
    fit = data.get("fit", {})
    known = {"method": str, "max_evaluations": int, "diff_step": float, "xtol": float, "ftol": float,
             "simplex_step": float, "workers": int, "time_limit": float, "output": str}
    for name, value in fit.items():
        if name not in known:
            raise where.error(("fit", name), f"unknown key {name} in [fit] ({', '.join(known)})")
        if known[name] is str:
            if not isinstance(value, str):
                raise where.error(("fit", name), f"{name} must be a string")
        else:
            value = _number(value, where, ("fit", name), name, positive=True)
            if known[name] is int:
                if value != int(value):
                    raise where.error(("fit", name), f"{name} must be a whole number")
                value = int(value)
        setattr(spec, name, value)
    if spec.method not in METHODS:
        raise where.error(("fit", "method"), f"unknown method {spec.method!r} (one of {', '.join(METHODS)})")
    if not spec.diff_step < 0.5:
        raise where.error(("fit", "diff_step"), "diff_step is a fraction of the range: below 0.5")
    if spec.output is not None:
        spec.output = folder / str(spec.output)

    # [[parameters]]
    params = data.get("parameters")
    if not isinstance(params, list) or not params:
        raise where.error(("parameters",), "the spec needs at least one [[parameters]] entry")
    solver = _solver_parameters()
    signature = None
    if spec.builder is not None:
        signature = inspect.signature(getattr(spec.builder_module(), spec.function))
    try:
        probe = spec.base_case()
    except Exception as exc:  # noqa: BLE001 - the case that every run starts from
        raise where.error(("case",), f"cannot make the case: {exc}") from None

    def check_path(name: str, key: tuple) -> None:
        if name.startswith("build."):
            if signature is None:
                raise where.error(key, f"'{name}': build.* parameters need a [case] builder")
            argument = name[len("build."):]
            takes_any = any(p.kind is p.VAR_KEYWORD for p in signature.parameters.values())
            if argument not in signature.parameters and not takes_any:
                raise where.error(key, f"unknown parameter '{name}': {spec.function}() takes "
                                  f"{', '.join(signature.parameters)}")
            return
        try:
            _groups_at(probe, name)
        except ValueError as exc:
            raise where.error(key, f"unknown parameter {exc}") from None
        group, item = _PATH.match(name).group("group"), _PATH.match(name).group("key").lower()
        if solver is not None and group in solver and item not in solver[group]:
            close = difflib.get_close_matches(item, sorted(solver[group]), n=1)
            hint = f"; did you mean {close[0]}?" if close else " (pysph-fortran describe lists them)"
            raise where.error(key, f"unknown parameter '{name}': the solver has no {item} in &{group}{hint}")

    for k, entry in enumerate(params):
        at = ("parameters", k)
        if not isinstance(entry, dict):
            raise where.error(at, "each [[parameters]] entry is a table")
        for name in entry:
            if name not in ("path", "start", "lower", "upper", "log"):
                raise where.error((*at, name), f"unknown key {name} in [[parameters]] (path, start, lower, upper, log)")
        for name in ("path", "start", "lower", "upper"):
            if name not in entry:
                raise where.error(at, f"parameter entry {k + 1} has no {name}")
        name = str(entry["path"])
        check_path(name, (*at, "path"))
        if any(p.path == name for p in spec.parameters):
            raise where.error((*at, "path"), f"parameter '{name}' is fitted twice")
        lower = _number(entry["lower"], where, (*at, "lower"), "lower")
        upper = _number(entry["upper"], where, (*at, "upper"), "upper")
        start = _number(entry["start"], where, (*at, "start"), "start")
        log = entry.get("log", False)
        if not isinstance(log, bool):
            raise where.error((*at, "log"), "log must be true or false")
        if not lower < upper:
            raise where.error((*at, "upper"), f"'{name}': upper bound {upper!r} is not above the lower bound {lower!r}")
        if not lower <= start <= upper:
            raise where.error((*at, "start"), f"'{name}': start {start!r} is outside the bounds "
                              f"[{lower!r}, {upper!r}]")
        if log and not lower > 0.0:
            raise where.error((*at, "lower"), f"'{name}': a log scale needs a positive lower bound")
        spec.parameters.append(Parameter(name, start, lower, upper, log))

    # [[experiments]]
    experiments = data.get("experiments")
    if not isinstance(experiments, list) or not experiments:
        raise where.error(("experiments",), "the spec needs at least one [[experiments]] entry")
    script_metric = re.compile(r"^(?P<script>[^:]+\.py):(?P<function>[A-Za-z_][A-Za-z0-9_]*)$")
    fitted = {p.path for p in spec.parameters}
    for k, entry in enumerate(experiments):
        at = ("experiments", k)
        if not isinstance(entry, dict):
            raise where.error(at, "each [[experiments]] entry is a table")
        allowed = ("name", "metric", "measured", "uncertainty", "set", "options", "key")
        for name in entry:
            if name not in allowed:
                raise where.error((*at, name), f"unknown key {name} in [[experiments]] ({', '.join(allowed)})")
        label = str(entry.get("name", f"experiment {k + 1}"))
        if any(e.name == label for e in spec.experiments):
            raise where.error((*at, "name"), f"two experiments are named {label!r}")
        if "metric" not in entry:
            raise where.error(at, f"experiment {label!r} has no metric (one of {', '.join(metrics.METRICS)}, "
                              "or SCRIPT.py:FUNCTION)")
        metric = str(entry["metric"])
        found = script_metric.match(metric)
        if metric not in metrics.METRICS:
            if not found:
                raise where.error((*at, "metric"), f"unknown metric {metric!r} (one of "
                                  f"{', '.join(metrics.METRICS)}, or SCRIPT.py:FUNCTION)")
            script = folder / found.group("script")
            if not script.is_file():
                raise where.error((*at, "metric"), f"no script {script} for metric {metric!r}")
            if spec.builder is not None and script.resolve() == spec.builder.resolve():
                module = spec.builder_module()
            else:
                try:
                    module = _load_script(script)
                except Exception as exc:  # noqa: BLE001
                    raise where.error((*at, "metric"), f"cannot import {script}: {exc}") from None
            if not callable(getattr(module, found.group("function"), None)):
                raise where.error((*at, "metric"), f"{script.name} has no function {found.group('function')}()")
            metric = f"{script.resolve()}:{found.group('function')}"
        for name in ("measured", "uncertainty"):
            if name not in entry:
                raise where.error(at, f"experiment {label!r} has no {name}")
        measured = _number(entry["measured"], where, (*at, "measured"), "measured")
        uncertainty = _number(entry["uncertainty"], where, (*at, "uncertainty"), "uncertainty", positive=True)
        changes = entry.get("set", {})
        if not isinstance(changes, dict):
            raise where.error((*at, "set"), "set is a table of parameter path = value")
        changes = _flatten(changes)
        for name in changes:
            check_path(name, (*at, "set", name))
            if name in fitted:
                raise where.error((*at, "set", name), f"'{name}' is fitted; an experiment cannot set it")
        options = entry.get("options", {})
        if not isinstance(options, dict):
            raise where.error((*at, "options"), "options is a table of the metric's settings")
        spec.experiments.append(Experiment(label, metric, measured, uncertainty, changes, options, entry.get("key")))
    if spec.method == "least_squares" and len(spec.experiments) < len(spec.parameters):
        pass   # allowed: the singular values then show the valley (the fit is underdetermined)
    return spec


# ---------------------------------------------------------------------------------------------
# Running and measuring

def _case_hash(text: str, case: Case) -> str:
    """The run's key: the SHA-256 of the case text and of the particle files it reads (a file
    written anew with other particles is another run)."""
    digest = hashlib.sha256(text.encode())
    for group in case.particles:
        if group.get("shape") == "file" and group.get("file"):
            try:
                digest.update(Path(group["file"]).read_bytes())
            except OSError:
                pass   # sphsim reports the missing file in the run's record
    return digest.hexdigest()[:20]


def _metric_tag(experiment: Experiment) -> str:
    from . import metrics

    options = json.dumps(experiment.options, sort_keys=True)
    return f"{experiment.metric} [{experiment.key or ''}] {options} metrics {metrics.VERSION}"


def _measure(experiment: Experiment, results_path: Path, case: Case) -> float:
    from .metrics import METRICS, measure
    from .results import Results

    if experiment.metric in METRICS:
        with Results(results_path) as results:
            return measure(results, experiment.metric, case, experiment.options)
    script, function = experiment.metric.rsplit(":", 1)
    value = getattr(_load_script(Path(script)), function)(str(results_path), **experiment.options)
    if isinstance(value, dict):
        if experiment.key is None or experiment.key not in value:
            raise ValueError(f"{Path(script).name}:{function} gives {', '.join(value)}; name one with key = ...")
        value = value[experiment.key]
    value = float(value)
    if not math.isfinite(value):
        raise ValueError(f"{experiment.metric} is not finite ({value})")
    return value


@dataclass
class _Job:
    text: str
    case: Case
    experiments: list   # the experiments that read this run


def _run_job(job: _Job, folder: Path, timeout: float | None) -> dict:
    """Run one case (or reuse its record), then read every metric its experiments need."""
    from .study import Variant, _run_one

    variant = Variant(folder.name, "calibrate", ", ".join(e.name for e in job.experiments), job.case,
                      job.case.name or "case", {})
    record = _run_one(variant, folder, 1, timeout)
    reused = bool(record.pop("reused", False))
    values = record.setdefault("calibrate_metrics", {})
    changed = False
    for experiment in job.experiments:
        tag = _metric_tag(experiment)
        if tag in values:
            continue
        changed = True
        if not str(record.get("status", "")).startswith("completed"):
            values[tag] = {"error": f"run {record.get('status')}: {record.get('reason', '')}".strip(": ")}
            continue
        try:
            values[tag] = {"value": _measure(experiment, folder / "results.h5", job.case)}
        except (ValueError, KeyError, IndexError, OSError) as exc:
            values[tag] = {"error": str(exc)}
    if changed:
        (folder / _RECORD).write_text(json.dumps(record, indent=1) + "\n")
    record["reused"] = reused
    return record


class _Budget(Exception):
    """The evaluation limit was reached."""


class _Fit:
    """Evaluations of the cost at points in the unit box, run in parallel and remembered."""

    def __init__(self, spec: Spec, out_dir: Path, workers: int, max_evaluations: int, timeout, stream):
        self.spec, self.out_dir, self.workers = spec, out_dir, workers
        self.max_evaluations, self.timeout, self.stream = max_evaluations, timeout, stream
        self.evaluations, self.memo = [], {}
        self.runs_done = self.runs_reused = 0
        self.run_seconds = []      # wall seconds of the batches that ran something
        self.started = time.perf_counter()
        self.pool = ThreadPoolExecutor(max_workers=workers)

    def close(self):
        self.pool.shutdown(wait=True)

    # -- evaluating ------------------------------------------------------------------------
    def values_at(self, u) -> list:
        return [p.from_unit(x) for p, x in zip(self.spec.parameters, u)]

    def evaluate(self, points, kind: str, charge: bool = True) -> list:
        """The evaluations at ``points`` (unit-box vectors), running what is not known yet."""
        points = [np.clip(np.asarray(u, dtype=float), 0.0, 1.0) for u in points]
        fresh = [u for u in dict.fromkeys(tuple(u) for u in points) if u not in self.memo]
        if charge and len(self.evaluations) + len(fresh) > self.max_evaluations:
            raise _Budget()
        jobs, wanted = {}, []
        for u in fresh:
            values = self.values_at(u)
            cases = []
            for experiment in self.spec.experiments:
                case = self.spec.case_for(experiment, values)
                text = case.to_string()
                key = _case_hash(text, case)
                jobs.setdefault(key, _Job(text, case, []))
                if experiment not in jobs[key].experiments:
                    jobs[key].experiments.append(experiment)
                cases.append(key)
            wanted.append((u, values, cases))
        batch_start = time.perf_counter()
        futures = {key: self.pool.submit(_run_job, job, self.out_dir / "runs" / key, self.timeout)
                   for key, job in jobs.items()}
        records = {key: future.result() for key, future in futures.items()}
        ran = sum(1 for r in records.values() if not r["reused"])
        self.runs_done += ran
        self.runs_reused += len(records) - ran
        if ran:
            self.run_seconds.append((time.perf_counter() - batch_start, len(fresh)))
        for u, values, keys in wanted:
            model, residuals, problems = [], [], []
            for experiment, key in zip(self.spec.experiments, keys):
                result = records[key]["calibrate_metrics"][_metric_tag(experiment)]
                if "value" in result:
                    model.append(result["value"])
                    residuals.append((result["value"] - experiment.measured) / experiment.uncertainty)
                else:
                    model.append(None)
                    residuals.append(FAILED_RESIDUAL)
                    problems.append(f"{experiment.name} (runs/{key}): {result['error']}")
            evaluation = {"index": len(self.evaluations), "kind": kind,
                          "parameters": {p.path: v for p, v in zip(self.spec.parameters, values)},
                          "unit": [float(x) for x in u], "model": {e.name: m for e, m in zip(self.spec.experiments, model)},
                          "residuals": {e.name: r for e, r in zip(self.spec.experiments, residuals)},
                          "cost": 0.5 * float(np.sum(np.square(residuals))), "runs": keys,
                          "failed": problems}
            self.memo[u] = evaluation
            self.evaluations.append(evaluation)
        if fresh:
            self.progress(None if charge else kind)
        return [self.memo[tuple(u)] for u in points]

    def residual(self, u, kind: str = "step") -> np.ndarray:
        evaluation = self.evaluate([u], kind)[0]
        return np.array(list(evaluation["residuals"].values()))

    def jacobian(self, u, charge: bool = True) -> np.ndarray:
        """Forward differences in the unit box, steps of ``diff_step`` (backward at the upper
        bound), the n points run side by side."""
        u = np.clip(np.asarray(u, dtype=float), 0.0, 1.0)
        steps = np.array([self.spec.diff_step if x + self.spec.diff_step <= 1.0 else -self.spec.diff_step for x in u])
        points = [u] + [u + steps[i] * np.eye(len(u))[i] for i in range(len(u))]
        evaluations = self.evaluate(points, "jacobian" if charge else "final jacobian", charge=charge)
        rows = [np.array(list(e["residuals"].values())) for e in evaluations]
        for e in evaluations:
            if e["failed"]:
                raise CalibrationError("a run of the finite-difference Jacobian failed: " + "; ".join(e["failed"]))
        return np.column_stack([(rows[i + 1] - rows[0]) / steps[i] for i in range(len(u))])

    # -- reporting -------------------------------------------------------------------------
    def best(self) -> dict:
        """The evaluation of least cost among the points the search visited (the final
        Jacobian's extra points are not searched from)."""
        searched = [e for e in self.evaluations if e["kind"] != "final jacobian"] or self.evaluations
        return min(searched, key=lambda e: e["cost"])

    def progress(self, extra: str | None = None) -> None:
        """One line: the evaluation count, the runs, the best cost so far and the ETA; ``extra``
        names points outside the evaluation limit (the final Jacobian, predictions)."""
        if self.stream is None:
            return
        elapsed = _duration(time.perf_counter() - self.started)
        if extra is not None:
            print(f"calibrate: {extra} points done, runs {self.runs_done} new {self.runs_reused} kept, "
                  f"{elapsed} so far", file=self.stream, flush=True)
            return
        best = self.best()
        shown = ", ".join(f"{p.path.rsplit('.', 1)[-1]} {best['parameters'][p.path]:.5g}" for p in self.spec.parameters)
        left = max(0, self.max_evaluations - len(self.evaluations))
        if self.run_seconds:
            per = sum(s for s, _ in self.run_seconds) / sum(n for _, n in self.run_seconds)
            eta = f"ETA <= {_duration(per * left)} ({left} evaluations left of the limit)"
        else:
            eta = "ETA: no runs timed yet"
        print(f"calibrate: evaluation {len(self.evaluations)}/{self.max_evaluations}, runs {self.runs_done} new "
              f"{self.runs_reused} kept, best cost {best['cost']:.4g} ({shown}), {elapsed} so far, {eta}",
              file=self.stream, flush=True)


def _duration(seconds: float) -> str:
    if seconds < 90.0:
        return f"{seconds:.0f} s"
    if seconds < 5400.0:
        return f"{seconds / 60.0:.1f} min"
    return f"{seconds / 3600.0:.1f} h"


def _fit_least_squares(fit: _Fit, u0: np.ndarray) -> str:
    from scipy.optimize import least_squares

    try:
        result = least_squares(fit.residual, u0, jac=lambda u: fit.jacobian(u), bounds=(0.0, 1.0), method="trf",
                               x_scale=1.0, xtol=fit.spec.xtol, ftol=fit.spec.ftol, gtol=1.0e-10,
                               max_nfev=fit.max_evaluations)
    except _Budget:
        return f"stopped at the limit of {fit.max_evaluations} evaluations"
    return f"least_squares: {result.message}"


def _fit_nelder_mead(fit: _Fit, u0: np.ndarray) -> str:
    from scipy.optimize import minimize

    n = len(u0)
    simplex = [u0.copy()]
    for i in range(n):   # steps into the box from the start
        vertex = u0.copy()
        vertex[i] += fit.spec.simplex_step if u0[i] + fit.spec.simplex_step <= 1.0 else -fit.spec.simplex_step
        simplex.append(vertex)
    try:
        fit.evaluate(simplex, "simplex")   # the first n + 1 points side by side
        result = minimize(lambda u: fit.evaluate([u], "step")[0]["cost"], u0, method="Nelder-Mead",
                          bounds=[(0.0, 1.0)] * n,
                          options={"initial_simplex": np.array(simplex), "xatol": fit.spec.xtol,
                                   "fatol": fit.spec.ftol,
                                   # SciPy counts repeated points too; the limit is the module's
                                   "maxfev": 100 * fit.max_evaluations})
    except _Budget:
        return f"stopped at the limit of {fit.max_evaluations} evaluations"
    return f"nelder_mead: {result.message}"


#: a singular value below this fraction of the largest marks a valley (condition number > 1000)
VALLEY = 1.0e-3


def _uncertainty(spec: Spec, jacobian_unit: np.ndarray, best: dict) -> dict:
    """Singular values and vectors of the Jacobian of the weighted residuals per unit range of
    each parameter (in its scale), the valleys (directions of singular values below ``VALLEY``
    times the largest, zero ones included when there are fewer experiments than parameters), and
    the covariance ``(J^T J)^-1`` in the fitting scale, from the singular values: ``None`` when
    there is a valley, since the data then bound no such covariance."""
    params = spec.parameters
    n = len(params)
    spans = np.array([p.span for p in params])
    _, singular, vt = np.linalg.svd(jacobian_unit, full_matrices=True)
    singular = np.concatenate([singular, np.zeros(n - singular.size)])   # m < n: the rest are zero
    largest = float(singular.max()) if singular.size else 0.0
    valleys = [{"singular_value": float(s), "direction": dict(zip([p.path for p in params], v.tolist()))}
               for s, v in zip(singular, vt) if not s > VALLEY * largest]
    m = len(spec.experiments)
    chi2 = 2.0 * best["cost"]
    out = {
        "scale": ["log10" if p.log else "linear" for p in params],
        "jacobian": (jacobian_unit / spans).tolist(),      # per unit of value (per decade if log)
        "singular_values": singular.tolist(),
        "singular_vectors": vt.tolist(),
        "condition_number": float(largest / singular.min()) if singular.min() > 0.0 else None,
        "valleys": valleys,
        "covariance": None, "correlation": None,
        "standard_deviation": {p.path: None for p in params},
        "chi_square": chi2,
        "reduced_chi_square": chi2 / (m - n) if m > n else None,
        "note": ("singular values of the Jacobian of the weighted residuals per unit range of each "
                 "parameter (in its scale); a valley is a singular vector whose singular value is "
                 f"below {VALLEY:g} of the largest: the data do not pin that combination down. "
                 "Covariance (J^T J)^-1 in the fitting scale (log10 for log parameters), from the "
                 "stated uncertainties, none when there is a valley; standard deviations in the "
                 "parameters' units."),
    }
    if valleys:
        return out
    covariance_unit = vt.T @ np.diag(1.0 / singular ** 2) @ vt
    covariance = covariance_unit * np.outer(spans, spans)
    sigma = np.sqrt(np.diag(covariance))
    out["covariance"] = covariance.tolist()
    out["correlation"] = (covariance / np.outer(sigma, sigma)).tolist()
    for p, s in zip(params, sigma):
        value = best["parameters"][p.path]
        out["standard_deviation"][p.path] = float(value * math.log(10.0) * s) if p.log else float(s)
    return out


def calibrate(spec_path, out_dir=None, workers: int | None = None, max_evaluations: int | None = None,
              time_limit: float | None = None, stream="stderr", figures: bool = True) -> dict:
    """Fit the parameters of a spec; write ``calibration.json`` (and the figures) into
    ``out_dir`` and return its content.  ``workers``, ``max_evaluations`` and ``time_limit``
    override the spec's ``[fit]`` values."""
    import os

    spec = load_spec(spec_path)
    out_dir = Path(out_dir or spec.output or Path.cwd() / spec.path.stem).resolve()
    out_dir.mkdir(parents=True, exist_ok=True)
    workers = workers or spec.workers or max(1, os.cpu_count() or 1)
    limit = max_evaluations or spec.max_evaluations
    stream = sys.stderr if stream == "stderr" else stream
    fit = _Fit(spec, out_dir, workers, limit, time_limit or spec.time_limit, stream)
    u0 = np.array([p.to_unit(p.start) for p in spec.parameters])
    try:
        start = fit.evaluate([u0], "start")[0]
        if start["failed"]:
            raise CalibrationError("the runs at the start point failed: " + "; ".join(start["failed"]))
        message = (_fit_least_squares if spec.method == "least_squares" else _fit_nelder_mead)(fit, u0)
        best = fit.best()
        jac = fit.jacobian(np.array(best["unit"]), charge=False)
    finally:
        fit.close()
    table = {
        "spec": str(spec.path.resolve()),
        "case": str(spec.case_file or spec.builder),
        "output": str(out_dir),
        "method": spec.method, "diff_step": spec.diff_step, "message": message,
        "parameters": [{"path": p.path, "start": p.start, "lower": p.lower, "upper": p.upper, "log": p.log,
                        "best": best["parameters"][p.path], "at_bound": best["unit"][k] in (0.0, 1.0)}
                       for k, p in enumerate(spec.parameters)],
        "best": {"evaluation": best["index"], "parameters": best["parameters"], "cost": best["cost"]},
        "experiments": [{"name": e.name, "metric": e.metric, "measured": e.measured, "uncertainty": e.uncertainty,
                         "set": e.changes, "start": start["model"][e.name], "fitted": best["model"][e.name],
                         "residual": best["residuals"][e.name]} for e in spec.experiments],
        "uncertainty": _uncertainty(spec, jac, best),
        "runs": {"new": fit.runs_done, "kept": fit.runs_reused},
        "evaluations": fit.evaluations,
        "wall_seconds": time.perf_counter() - fit.started,
    }
    (out_dir / "calibration.json").write_text(json.dumps(table, indent=1) + "\n")
    if figures:
        plot_fit(table, out_dir / "calibration_fit.png")
        plot_path(table, out_dir / "calibration_path.png")
    return table


def predict(spec_path, values: dict, experiments, out_dir, workers: int | None = None,
            time_limit: float | None = None, stream=None) -> dict:
    """The model's metric for other experiments (e.g. speeds outside the fitted ones) at the
    parameter ``values`` (path -> value, e.g. ``table["best"]["parameters"]``), run through
    the same records as the calibration in ``out_dir``.  ``experiments`` are
    :class:`Experiment` objects (their measured value and uncertainty only give the residual).
    Returns ``{name: value or None}`` and, under ``"failed"``, what went wrong."""
    import dataclasses
    import os

    spec = load_spec(spec_path)
    spec = dataclasses.replace(spec, experiments=list(experiments))
    missing = [p.path for p in spec.parameters if p.path not in values]
    if missing:
        raise ValueError(f"no value for {', '.join(missing)}")
    fit = _Fit(spec, Path(out_dir).resolve(), workers or spec.workers or max(1, os.cpu_count() or 1), 0,
               time_limit or spec.time_limit, stream)
    try:
        u = np.array([p.to_unit(values[p.path]) for p in spec.parameters])
        evaluation = fit.evaluate([u], "prediction", charge=False)[0]
    finally:
        fit.close()
    return {**evaluation["model"], "failed": evaluation["failed"]}


# ---------------------------------------------------------------------------------------------
# Figures

def plot_fit(table: dict, image) -> None:
    """Measured (with its uncertainty) against the model at the start and at the fit, one
    column per experiment, and each experiment's weighted residual."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    experiments = table["experiments"]
    figure = Figure(figsize=(max(5.0, 1.3 * len(experiments) + 2.5), 6.0), constrained_layout=True)
    FigureCanvasAgg(figure)
    top, bottom = figure.subplots(2, 1, sharex=True, gridspec_kw={"height_ratios": [3, 1]})
    x = np.arange(len(experiments))
    top.errorbar(x, [e["measured"] for e in experiments], yerr=[e["uncertainty"] for e in experiments],
                 fmt="o", color="black", capsize=4, label="measured")
    top.plot(x, [np.nan if e["start"] is None else e["start"] for e in experiments], "x", color="tab:grey",
             label="model at the start")
    top.plot(x, [np.nan if e["fitted"] is None else e["fitted"] for e in experiments], "s", color="tab:red",
             mfc="none", markersize=9, label="model at the fit")
    metrics = sorted({Path(e["metric"]).name for e in experiments})
    top.set_ylabel(", ".join(metrics))
    top.legend(fontsize=8)
    top.grid(alpha=0.3)
    best = ", ".join(f"{k} = {v:.4g}" for k, v in table["best"]["parameters"].items())
    top.set_title(f"calibration: {best}", fontsize=9)
    bottom.bar(x, [e["residual"] for e in experiments], color="tab:red", alpha=0.6)
    bottom.axhline(0.0, color="black", linewidth=0.8)
    bottom.set_ylabel("(model - measured)\n/ uncertainty", fontsize=8)
    bottom.set_xticks(x, [e["name"] for e in experiments], fontsize=8, rotation=15)
    bottom.grid(alpha=0.3)
    figure.savefig(image, dpi=120)


def plot_path(table: dict, image) -> None:
    """The path of the fit: the cost of every evaluation (the running best as a line) and
    each parameter against the evaluation count, Jacobian points marked apart."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    evaluations = table["evaluations"]
    params = [p["path"] for p in table["parameters"]]
    figure = Figure(figsize=(7.0, 2.2 * (len(params) + 1) + 0.5), constrained_layout=True)
    FigureCanvasAgg(figure)
    axes = figure.subplots(len(params) + 1, 1, sharex=True, squeeze=False)[:, 0]
    index = np.array([e["index"] for e in evaluations])
    cost = np.array([e["cost"] for e in evaluations])
    jac = np.array([e["kind"] in ("jacobian", "final jacobian") for e in evaluations])
    floor = max(cost[cost > 0].min() * 0.5, 1e-12) if np.any(cost > 0) else 1e-12
    axes[0].semilogy(index[~jac], np.maximum(cost[~jac], floor), "o", color="tab:blue", label="trial points")
    axes[0].semilogy(index[jac], np.maximum(cost[jac], floor), ".", color="tab:grey", label="Jacobian points")
    axes[0].semilogy(index, np.maximum(np.minimum.accumulate(cost), floor), "-", color="black", label="best so far")
    axes[0].set_ylabel("cost")
    axes[0].legend(fontsize=8)
    axes[0].grid(alpha=0.3, which="both")
    for ax, entry in zip(axes[1:], table["parameters"]):
        values = np.array([e["parameters"][entry["path"]] for e in evaluations])
        ax.plot(index[~jac], values[~jac], "o-", color="tab:blue", markersize=4)
        ax.plot(index[jac], values[jac], ".", color="tab:grey")
        ax.axhline(entry["best"], color="tab:red", linewidth=0.8)
        if entry["log"]:
            ax.set_yscale("log")
        ax.set_ylabel(entry["path"], fontsize=8)
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel("evaluation")
    figure.savefig(image, dpi=120)
