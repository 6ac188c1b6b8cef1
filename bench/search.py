#!/usr/bin/env python3
"""Neighbour-search benchmark: direct, cell list and position code against scipy's cKDTree.

    python bench/search.py [--quick] [--out DIR] [--rounds K] [--no-snapshot]

Every configuration (method, sort, N, thread count) runs in its own worker process (this script
re-invoked with the hidden ``--worker`` option), so that OMP_NUM_THREADS is set before the
extension is imported and each configuration's peak RSS is clean. Results go to
DIR/search.json, DIR/search.png and DIR/search_table2.png (DIR defaults to bench/results next
to this script, bench/results/quick with --quick). See bench/README.md for what is measured and the numbers of a full run.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import math
import os
import platform
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
REPO = HERE.parent

H_FACTOR = 1.2          # h / lattice spacing for the lattice benchmark
JITTER = 0.1            # Gaussian jitter / spacing
SKIN_FACTOR = 0.3       # territory expansion / max h (solver default)
BOX_FACTOR = 0.0        # position-code box side / max h: 0 = the solver default, the territory
BOX_SIDE = 2.0 + SKIN_FACTOR   # radius (support 2 h + skin), resolved: 2.3 h
THESIS_BOX_FACTOR = 1.5  # the thesis's box side, timed beside it in the phases part
SEED = 20070101

# Thesis (Gustafsson 2007, Table 2): Taylor bar, 2.0 GHz Intel Centrino Duo, CPU seconds a step.
THESIS_N = [2203, 4636, 10503, 28135]
THESIS_PAIRS = [100_000, 215_000, 510_000, 1_400_000]
THESIS_DIRECT = [0.52, 1.86, 8.72, 55.74]
THESIS_POSITION = [0.22, 0.49, 1.11, 3.42]
THESIS_RATIO = [2.4, 3.8, 7.9, 16.3]
BAR_DIAMETER = 7.6      # mm
BAR_LENGTH = 25.4       # mm

AXIS_SPAN = 2 ** 21     # position-code bits an axis (fortran/src/search/position_code.f90)
PHASE_NAMES = ("codes", "sort", "reorder", "candidates", "local")   # api_time_phases
CFG = {"min_repeats": 1, "single_limit": 8.0}   # set by main()


# --------------------------------------------------------------------------------------------
# Point sets (deterministic: every worker rebuilds the same points from the same parameters)
# --------------------------------------------------------------------------------------------

def lattice_points(n: int, seed: int = SEED, shuffle: bool = True) -> np.ndarray:
    """n points of a unit cubic lattice (nearly a cube, the last layer partly filled) with
    Gaussian jitter JITTER, in random order. Shape (3, n)."""
    side = math.ceil(n ** (1.0 / 3.0))
    layers = math.ceil(n / (side * side))
    k = np.arange(side * side * layers)[:n]
    grid = np.stack([k % side, (k // side) % side, k // (side * side)]).astype(np.float64)
    rng = np.random.default_rng(seed + n)
    x = grid + JITTER * rng.standard_normal(grid.shape)
    if shuffle:
        x = x[:, rng.permutation(n)]
    return np.asfortranarray(x)


def position_codes(x: np.ndarray, box: float) -> np.ndarray:
    """The position codes the Fortran global search computes (same grid: bounding-box origin,
    box side `box`, code = bx + 2^21 (by + 2^21 bz))."""
    origin = x.min(axis=1)
    upper = x.max(axis=1)
    side = max(box, float(np.max((upper - origin) / (AXIS_SPAN - 2))))
    boxes = ((upper - origin) / side).astype(np.int64) + 1
    b = ((x - origin[:, None]) / side).astype(np.int64)
    b = np.clip(b, 0, (boxes - 1)[:, None])
    return b[0] + AXIS_SPAN * (b[1] + AXIS_SPAN * b[2])


def resort_case(n: int, sigma: float, seed: int = SEED):
    """Input of a re-sort: x_before = the lattice points (random order), x_after = the same
    particles moved by a Gaussian displacement of sigma lattice spacings. Also the Spearman
    footrule sum |new rank - old rank| of the codes (old order = code order at x_before, stable,
    as the Fortran radix sort), which bounds the insertion sort's shifts I:
    footrule/2 <= I <= footrule."""
    x_before = lattice_points(n, seed)
    x_after = x_before.copy()
    if sigma > 0:
        rng = np.random.default_rng(seed + 7 * n + int(round(sigma * 1e6)))
        x_after += sigma * rng.standard_normal(x_after.shape)
    box = BOX_SIDE * H_FACTOR
    order = np.argsort(position_codes(x_before, box), kind="stable")
    codes = position_codes(x_after[:, order], box)
    new_rank = np.empty(n, dtype=np.int64)
    new_rank[np.argsort(codes, kind="stable")] = np.arange(n)
    footrule = int(np.abs(new_rank - np.arange(n)).sum())
    return np.asfortranarray(x_before), np.asfortranarray(x_after), footrule


def taylor_bar_points(spacing: float) -> np.ndarray:
    """Cubic lattice (spacing in mm, cell centres) inside the Taylor bar cylinder: axis z,
    diameter BAR_DIAMETER, length BAR_LENGTH. In generator order (not shuffled)."""
    r = 0.5 * BAR_DIAMETER
    nxy = int(BAR_DIAMETER / spacing)
    nz = int(BAR_LENGTH / spacing)
    c = (np.arange(nxy) + 0.5) * spacing - r
    z = (np.arange(nz) + 0.5) * spacing
    zz, yy, xx = np.meshgrid(z, c, c, indexing="ij")
    inside = xx ** 2 + yy ** 2 <= r * r
    x = np.stack([xx[inside], yy[inside], zz[inside]])
    return np.asfortranarray(x)


def taylor_bar_setup(n_target: int, pairs_target: int) -> dict:
    """Spacing whose lattice count is closest to n_target, and h (uniform) whose pair count
    (r < 2h) is closest to pairs_target, with 2h midway between two distance shells."""
    from scipy.spatial import cKDTree

    volume = math.pi * (0.5 * BAR_DIAMETER) ** 2 * BAR_LENGTH
    s0 = (volume / n_target) ** (1.0 / 3.0)
    best = None
    for s in np.linspace(0.93 * s0, 1.07 * s0, 1401):
        count = taylor_bar_points(float(s)).shape[1]
        if best is None or abs(count - n_target) < abs(best[1] - n_target):
            best = (float(s), count)
    spacing, count = best
    x = taylor_bar_points(spacing)
    # Lattice distances are spacing * sqrt(k), k integer: count pairs per shell.
    pairs = cKDTree(x.T).query_pairs(r=2.0 * 1.8 * spacing, output_type="ndarray")
    d = np.linalg.norm(x[:, pairs[:, 0]] - x[:, pairs[:, 1]], axis=0) / spacing
    k = np.rint(d * d).astype(np.int64)
    shells, per_shell = np.unique(k, return_counts=True)
    cumulative = np.cumsum(per_shell)
    i = int(np.argmin(np.abs(cumulative - pairs_target)))
    upper_k = shells[i + 1] if i + 1 < len(shells) else shells[i] + 1
    cutoff = 0.5 * (math.sqrt(shells[i]) + math.sqrt(upper_k)) * spacing   # = 2h
    return {"n_target": n_target, "n": int(count), "spacing_mm": spacing,
            "h_mm": cutoff / 2.0, "h_over_spacing": cutoff / 2.0 / spacing,
            "pairs_expected": int(cumulative[i]), "pairs_thesis": pairs_target}


def build_points(spec: dict):
    """Points and h for a worker spec; also returns extra facts to record."""
    geometry = spec["geometry"]
    extra = {}
    if geometry == "lattice":
        x = lattice_points(spec["n"])
        h = np.full(x.shape[1], H_FACTOR)
    elif geometry == "taylor_bar":
        x = taylor_bar_points(spec["spacing"])
        h = np.full(x.shape[1], spec["h"])
    else:
        raise ValueError(geometry)
    return x, h, extra


# --------------------------------------------------------------------------------------------
# Worker (one configuration per process)
# --------------------------------------------------------------------------------------------

def rss_mb() -> float:
    """Peak resident set of this process in MB: VmHWM from /proc/self/status. (ru_maxrss of
    RUSAGE_SELF is recorded too, but on Linux it also keeps the high-water mark of the memory
    image replaced by exec, i.e. of the parent at fork time, so it is never below the parent's
    RSS.)"""
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) / 1024.0
    except (OSError, ValueError):
        pass
    return ru_maxrss_mb()


def ru_maxrss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0   # Linux: kB


def worker(spec: dict) -> dict:
    kind = spec["kind"]
    out = {"spec": spec}
    if kind == "bandwidth":
        n = int(spec["bytes"]) // 8
        a = np.ones(n)
        b = np.empty_like(a)
        best = math.inf
        for _ in range(spec.get("repeats", 5)):
            t0 = time.perf_counter()
            np.copyto(b, a)
            best = min(best, time.perf_counter() - t0)
        out.update(seconds=best, array_bytes=8 * n,
                   copy_gb_s=8 * n / best / 1e9, read_write_gb_s=2 * 8 * n / best / 1e9)
        out["rss_peak_mb"] = rss_mb()
        out["ru_maxrss_mb"] = ru_maxrss_mb()
        return out

    if spec.get("snapshot"):
        sys.path.insert(0, spec["snapshot"])
    if kind == "resort":
        return worker_resort(spec, out)

    x, h, extra = build_points(spec)
    out.update(extra)
    out["n"] = int(x.shape[1])
    budget = spec["budget"]
    max_repeats = spec["max_repeats"]
    if kind == "ckdtree":
        from scipy.spatial import cKDTree
        import scipy
        out["scipy"] = scipy.__version__
        points = np.ascontiguousarray(x.T)
        r = 2.0 * float(h.max())
        out["rss_before_mb"] = rss_mb()
        times = []
        while True:
            t0 = time.perf_counter()
            tree = cKDTree(points)
            pairs = tree.query_pairs(r=r, output_type="ndarray")
            times.append(time.perf_counter() - t0)
            n_pairs = int(pairs.shape[0])
            del tree, pairs
            if len(times) >= max_repeats or times[0] > spec["single_limit"] or (
                    len(times) >= spec["min_repeats"] and sum(times) + min(times) > budget):
                break
        out.update(full=min(times), local=min(times), n_pairs=n_pairs, n_candidates=None,
                   repeats=len(times), threads=1, status=0)
        out["rss_peak_mb"] = rss_mb()
        out["ru_maxrss_mb"] = ru_maxrss_mb()
        return out

    api = load_api(out)
    if kind == "phases":
        phases = api.api_time_phases(spec.get("box_factor", BOX_FACTOR), SKIN_FACTOR, x, h, spec["repeats"])
        out["phases_s"] = dict(zip(PHASE_NAMES, (float(t) for t in phases)))
        out["full_s"] = float(sum(phases))
        return out
    out["rss_before_mb"] = rss_mb()
    args = (spec["method"], spec["sort"], BOX_FACTOR, SKIN_FACTOR, x, h)
    full, local, n_pairs, n_cand, status = api.api_time_search(*args, 1)
    repeats = 1
    if status == 0 and full < spec["single_limit"] and max_repeats > 1:
        r = int(budget / max(full + local, 1e-6)) - 1
        r = int(max(spec["min_repeats"] - 1, min(max_repeats - 1, r)))
        f2, l2, n_pairs, n_cand, status = api.api_time_search(*args, r)
        full, local = min(full, f2), min(local, l2)
        repeats += r
    out.update(full=full, local=local, n_pairs=int(n_pairs), n_candidates=int(n_cand),
               repeats=repeats, status=int(status))
    out["rss_peak_mb"] = rss_mb()
    out["ru_maxrss_mb"] = ru_maxrss_mb()
    return out


def load_api(out: dict):
    from pysph_fortran import _core
    api = _core.pysph_api
    out["threads"] = int(api.api_threads())
    out["extension_file"] = _core.__file__
    st = os.stat(_core.__file__)
    out["extension_stamp"] = f"{st.st_mtime:.0f}-{st.st_size}"
    return api


def worker_resort(spec: dict, out: dict) -> dict:
    """api_time_resort: the sort alone of a global search after the particles moved from
    x_before to x_after (the solver's path: previous order kept, codes recomputed, sorted)."""
    api = load_api(out)
    x_before, x_after, _ = resort_case(spec["n"], spec["sigma"])
    out["n"] = spec["n"]
    out["sorts"] = {}
    for sort in spec["sorts"]:
        best, used, descents, repeats, t_sum = math.inf, None, None, 0, 0.0
        while True:
            seconds, used, descents = api.api_time_resort(sort, BOX_SIDE, x_before, x_after,
                                                          H_FACTOR)
            best = min(best, seconds)
            t_sum += seconds
            repeats += 1
            if repeats >= spec["max_repeats"] or seconds > spec["single_limit"] or (
                    repeats >= spec["min_repeats"] and t_sum > spec["budget"]):
                break
        out["sorts"][sort] = {"seconds": best, "used": {2: "insertion", 3: "radix"}.get(int(used),
                              int(used)), "descents": int(descents), "repeats": repeats}
    out["rss_peak_mb"] = rss_mb()
    return out


def run_worker(spec: dict, threads: int, timeout: float = 900.0) -> dict:
    """Run one configuration; retry twice on a crash (the installed package may be in the middle
    of being rebuilt by someone else)."""
    for attempt in range(3):
        result = run_worker_once(spec, threads, timeout)
        if "error" not in result or result["error"].startswith("timeout"):
            break
        time.sleep(10)
    result["attempts"] = attempt + 1
    return result


def run_worker_once(spec: dict, threads: int, timeout: float) -> dict:
    spec = dict(spec, min_repeats=CFG["min_repeats"], single_limit=CFG["single_limit"],
                snapshot=CFG.get("snapshot"))
    env = dict(os.environ)
    env.update(OMP_NUM_THREADS=str(threads), OPENBLAS_NUM_THREADS="1", MKL_NUM_THREADS="1")
    cmd = [sys.executable, str(Path(__file__).resolve()), "--worker", json.dumps(spec)]
    t0 = time.perf_counter()
    load = os.getloadavg()[0]
    try:
        p = subprocess.run(cmd, env=env, cwd=tempfile.gettempdir(), capture_output=True,
                           text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        return {"spec": spec, "error": f"timeout after {timeout} s", "threads_requested": threads}
    if p.returncode != 0:
        return {"spec": spec, "error": p.stderr.strip()[-2000:], "threads_requested": threads}
    result = json.loads(p.stdout.strip().splitlines()[-1])
    result["threads_requested"] = threads
    result["wall_process_s"] = time.perf_counter() - t0
    result["loadavg_1min_before"] = load
    if spec.get("snapshot") and "extension_file" in result and not str(
            result["extension_file"]).startswith(spec["snapshot"]):
        result["warning"] = f"imported {result['extension_file']}, not the snapshot"
    if kind_uses_threads(spec) and result.get("threads") != threads:
        result["warning"] = f"api_threads() = {result.get('threads')}, wanted {threads}"
    return result


def kind_uses_threads(spec: dict) -> bool:
    return spec["kind"] in ("search", "resort", "phases")


def phases_part(cfg) -> list:
    """Where a position-code search from scratch spends its time (api_time_phases, 1 thread):
    codes, radix sort, reorder, candidate lists (global search), local search."""
    rows = []
    for n in cfg["phases_n"]:
        for box_factor in (BOX_FACTOR, THESIS_BOX_FACTOR):
            spec = {"kind": "phases", "geometry": "lattice", "n": n, "repeats": cfg["phases_repeats"],
                    "budget": 0.0, "max_repeats": 1, "box_factor": box_factor}
            r = run_worker(spec, 1)
            if "phases_s" in r:
                total = r["full_s"]
                box = BOX_SIDE if box_factor == 0 else box_factor
                log(f"  N={r['n']:8d}, box {box:.1f} h: " + ", ".join(
                    f"{k} {v:.4f} s ({100 * v / total:.0f} %)" for k, v in r["phases_s"].items()))
            rows.append(r)
    return rows


# --------------------------------------------------------------------------------------------
# The benchmark
# --------------------------------------------------------------------------------------------

def machine_info() -> dict:
    info = {"nproc": os.cpu_count(), "platform": platform.platform(),
            "python": sys.version.split()[0], "numpy": np.__version__}
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    info["cpu_model"] = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    try:
        with open("/proc/meminfo") as f:
            info["mem_total_kb"] = int(f.readline().split()[1])
    except (OSError, ValueError, IndexError):
        pass
    try:
        info["nproc_cmd"] = int(subprocess.run(["nproc"], capture_output=True, text=True).stdout)
    except (OSError, ValueError):
        pass
    return info


def extension_info(snapshot: str | None = None) -> dict:
    code = ("import sys; sys.path.insert(0, sys.argv[1]) if len(sys.argv) > 1 else None;"
            "import json, hashlib, os, pysph_fortran, scipy; from pysph_fortran import _core;"
            "p = _core.__file__; print(json.dumps({'extension': p, 'mtime': os.path.getmtime(p),"
            "'sha256': hashlib.sha256(open(p, 'rb').read()).hexdigest(),"
            "'version': getattr(pysph_fortran, '__version__', None), 'scipy': scipy.__version__,"
            "'package_dir': os.path.dirname(pysph_fortran.__file__),"
            "'api_time_search_doc': _core.pysph_api.api_time_search.__doc__.split(chr(10))[0],"
            "'api_time_resort_doc': (getattr(_core.pysph_api, 'api_time_resort', None).__doc__ or '')"
            ".split(chr(10))[0] if hasattr(_core.pysph_api, 'api_time_resort') else None}))")
    p = subprocess.run([sys.executable, "-c", code] + ([snapshot] if snapshot else []),
                       capture_output=True, text=True, cwd=tempfile.gettempdir())
    if p.returncode != 0:
        return {"error": p.stderr.strip()[-1000:]}
    info = json.loads(p.stdout)
    try:
        info["git_head"] = subprocess.run(["git", "-C", str(REPO), "rev-parse", "HEAD"],
                                          capture_output=True, text=True).stdout.strip()
        info["git_dirty_files"] = subprocess.run(
            ["git", "-C", str(REPO), "status", "--short", "--", "fortran"],
            capture_output=True, text=True).stdout.split("\n")
        info["git_dirty_files"] = [s for s in info["git_dirty_files"] if s.strip()]
    except OSError:
        pass
    return info


def log(msg: str) -> None:
    print(msg, flush=True)


def fmt_result(r: dict) -> str:
    if "error" in r:
        return "ERROR " + r["error"].splitlines()[-1] if r["error"] else "ERROR"
    s = f"full {r['full']:.4g} s"
    if r.get("local") is not None and r["local"] != r["full"]:
        s += f", local {r['local']:.4g} s"
    s += f", pairs {r['n_pairs']}, x{r['repeats']}, RSS {r['rss_peak_mb']:.0f} MB"
    if r.get("status"):
        s += f", STATUS {r['status']}"
    return s


METHODS = [  # (label, kind, method, sort, thread counts)
    ("direct", "search", "direct", "auto", (1, 2)),
    ("cell_list", "search", "cell_list", "auto", (1, 2)),
    ("position_code radix", "search", "position_code", "radix", (1, 2)),
    ("position_code insertion", "search", "position_code", "insertion", (1, 2)),
    ("cKDTree", "ckdtree", None, None, (1,)),
]


def lattice_part(ns, cfg) -> list:
    results = []
    last = {}   # (label, threads) -> (n, full) of the last N run
    for n in ns:
        for label, kind, method, sort, thread_counts in METHODS:
            for threads in thread_counts:
                key = (label, threads)
                limit = cfg["o_n2_limit"] if label in ("direct", "position_code insertion") else math.inf
                if key in last:
                    n0, t0 = last[key]
                    predicted = t0 * (n / n0) ** 2 if math.isfinite(limit) else t0 * n / n0
                    if predicted > limit:
                        log(f"  N={n:>8} {label:<24} {threads}T skipped (predicted {predicted:.0f} s"
                            f" > {limit} s)")
                        results.append({"label": label, "n": n, "threads_requested": threads,
                                        "skipped": f"predicted {predicted:.1f} s > {limit} s"})
                        last[key] = (n, predicted)
                        continue
                spec = {"kind": kind, "geometry": "lattice", "n": n, "method": method, "sort": sort,
                        "budget": cfg["budget"], "max_repeats": cfg["max_repeats"]}
                r = run_worker(spec, threads)
                r["label"] = label
                r["n"] = n
                results.append(r)
                log(f"  N={n:>8} {label:<24} {threads}T {fmt_result(r)}")
                if "error" not in r:
                    last[key] = (n, r["full"])
    return results


def merge_round(best: dict, new: dict) -> dict:
    """Fold another round of the same configuration into `best`: the fastest full time (with its
    repeats and load), the fastest local time, the largest RSS; every round's times kept."""
    keep = {k: best[k] for k in ("label", "n") if k in best}
    if "error" in new:
        best.setdefault("round_errors", []).append(new["error"][-300:])
        return best
    if "error" in best:
        errors = best.get("round_errors", []) + [best["error"][-300:]]
        return dict(new, **keep, round_errors=errors, rounds_full=[new["full"]],
                    rounds_local=[new["local"]])
    rounds_full = best.get("rounds_full", [best["full"]]) + [new["full"]]
    rounds_local = best.get("rounds_local", [best["local"]]) + [new["local"]]
    rounds_load = best.get("rounds_loadavg", [best.get("loadavg_1min_before")]) + [
        new.get("loadavg_1min_before")]
    rss = max(best.get("rss_peak_mb", 0), new.get("rss_peak_mb", 0))
    merged = dict(new, **keep) if new["full"] < best["full"] else best
    merged.update(local=min(rounds_local), rounds_full=rounds_full, rounds_local=rounds_local,
                  rounds_loadavg=rounds_load, rss_peak_mb=rss, rounds=len(rounds_full))
    return merged


def more_rounds(results: list, rounds: int, what: str) -> None:
    """Run every configuration in `results` that ran (not skipped) rounds - 1 more times, in
    passes over the whole list, so a burst of load from other jobs hits one round only."""
    for k in range(2, rounds + 1):
        log(f"{what}: round {k} of {rounds}")
        for i, r in enumerate(results):
            if "skipped" in r or "spec" not in r:
                continue
            new = run_worker(r["spec"], r["threads_requested"])
            results[i] = merge_round(r, new)
            log(f"  N={results[i].get('n'):>8} {r.get('label', ''):<24} {r['threads_requested']}T "
                f"this round {fmt_result(new)}")


def resort_part(cfg, insertion_rate) -> list:
    """Re-sort cost (api_time_resort, one thread: both sorts are serial) for each N and motion."""
    results = []
    for n in cfg["resort_n"]:
        for sigma in cfg["resort_sigma"]:
            _, _, footrule = resort_case(n, sigma)
            predicted = footrule / insertion_rate
            sorts = ["radix", "auto"]
            if predicted <= cfg["o_n2_limit"]:
                sorts.insert(0, "insertion")
            spec = {"kind": "resort", "n": n, "sigma": sigma, "sorts": sorts,
                    "budget": cfg["budget"], "max_repeats": cfg["max_repeats"]}
            r = run_worker(spec, 1)
            r.update(label="resort", n=n, sigma=sigma, footrule=footrule,
                     insertion_predicted_max_s=predicted)
            if "insertion" not in sorts:
                r["insertion_skipped"] = (f"footrule {footrule:.3g}: up to {predicted:.0f} s "
                                          f"predicted")
            results.append(r)
            if "error" in r:
                log(f"  N={n:>8} sigma={sigma:<7} ERROR {r['error'].splitlines()[-1]}")
                continue
            parts = [f"{k} {v['seconds'] * 1e3:.3g} ms" + (f" (used {v['used']})" if k == "auto" else "")
                     for k, v in r["sorts"].items()]
            desc = next(iter(r["sorts"].values()))["descents"]
            log(f"  N={n:>8} sigma={sigma:<7} descents {desc:>8} footrule {footrule:.3g}: "
                + ", ".join(parts) + ("" if "insertion" in sorts else ", insertion skipped"))
    return results


def resort_summary(resort, lattice) -> dict:
    """Per N: where insertion beats radix, whether 'auto' picked the faster, and the sort's
    share of a whole full search."""
    out = {"per_n": {}, "lines": []}
    for n in sorted({r["n"] for r in resort if "sorts" in r}):
        rows = sorted((r for r in resort if r["n"] == n and "sorts" in r), key=lambda r: r["sigma"])
        full = find(lattice, "position_code radix", 1, n)
        entry = {"insertion_faster_at_sigma": [], "auto_choices": [], "auto_picked_slower_at_sigma": []}
        for r in rows:
            so = r["sorts"]
            ins, rad, auto = so.get("insertion"), so["radix"], so["auto"]
            faster = "insertion" if ins and ins["seconds"] < rad["seconds"] else "radix"
            if faster == "insertion":
                entry["insertion_faster_at_sigma"].append(r["sigma"])
            entry["auto_choices"].append({"sigma": r["sigma"], "descents": auto["descents"],
                                          "used": auto["used"], "faster": faster})
            if ins and auto["used"] != faster:
                entry["auto_picked_slower_at_sigma"].append(r["sigma"])
        entry["radix_seconds"] = min(r["sorts"]["radix"]["seconds"] for r in rows)
        if full:
            entry["radix_share_of_full_search"] = entry["radix_seconds"] / full["full"]
        out["per_n"][str(n)] = entry
        out["lines"].append(
            f"N={n}: insertion faster than radix at sigma {entry['insertion_faster_at_sigma']}; "
            f"auto picked the slower sort at sigma {entry['auto_picked_slower_at_sigma']}; radix "
            f"re-sort {entry['radix_seconds'] * 1e3:.3g} ms"
            + (f" = {100 * entry['radix_share_of_full_search']:.2g}% of a full search" if full else ""))
    return out


def table2_part(cfg) -> list:
    rows = []
    for n_target, pairs_target, t_d, t_p, ratio in zip(THESIS_N, THESIS_PAIRS, THESIS_DIRECT,
                                                       THESIS_POSITION, THESIS_RATIO):
        setup = taylor_bar_setup(n_target, pairs_target)
        log(f"  Taylor bar N={setup['n']} (target {n_target}), spacing {setup['spacing_mm']:.4f} mm,"
            f" h = {setup['h_over_spacing']:.3f} spacing, {setup['pairs_expected']} pairs"
            f" (thesis {pairs_target})")
        row = dict(setup, thesis_direct_s=t_d, thesis_position_s=t_p, thesis_ratio=ratio,
                   runs=[])
        for label, method, sort in (("direct", "direct", "auto"), ("cell_list", "cell_list", "auto"),
                                    ("position_code radix", "position_code", "radix")):
            for threads in cfg["table2_threads"]:
                spec = {"kind": "search", "geometry": "taylor_bar", "spacing": setup["spacing_mm"],
                        "h": setup["h_mm"], "method": method, "sort": sort,
                        "budget": cfg["budget"], "max_repeats": cfg["max_repeats"]}
                r = run_worker(spec, threads)
                r["label"] = label
                r["n"] = setup["n"]
                row["runs"].append(r)
                log(f"    {label:<24} {threads}T {fmt_result(r)}")
        rows.append(row)
        table2_ratios(row)
    return rows


def table2_ratios(row: dict) -> None:
    for threads in (1, 2):
        d = find(row["runs"], "direct", threads)
        p = find(row["runs"], "position_code radix", threads)
        c = find(row["runs"], "cell_list", threads)
        if d and p:
            row[f"ratio_full_{threads}T"] = d["full"] / p["full"]
            row[f"ratio_local_{threads}T"] = d["full"] / p["local"]
        if d and c:
            row[f"ratio_cell_{threads}T"] = d["full"] / c["full"]
    row["pairs_measured"] = (find(row["runs"], "direct", 1) or {}).get("n_pairs")
    log(f"    N={row['n']}: ratio direct/position code: full {row.get('ratio_full_1T', float('nan')):.1f}"
        f" (1T), {row.get('ratio_full_2T', float('nan')):.1f} (2T); local alone "
        f"{row.get('ratio_local_1T', float('nan')):.1f} (1T); thesis {row['thesis_ratio']}")


def find(results, label, threads, n=None, **match):
    for r in results:
        if r.get("label") != label or r.get("threads_requested") != threads:
            continue
        if n is not None and r.get("n") != n:
            continue
        if any(r.get(k) != v for k, v in match.items()):
            continue
        if "error" in r or "skipped" in r or r.get("status", 0) != 0:
            return None
        return r
    return None


def derive(lattice, bandwidth):
    """Pairs per second, memory-traffic estimates and pair-count agreement."""
    bw = bandwidth.get("read_write_gb_s")
    for r in lattice:
        if "full" not in r:
            continue
        r["pairs_per_s_full"] = r["n_pairs"] / r["full"]
        r["pairs_per_s_local"] = r["n_pairs"] / r["local"]
        t = r.get("threads") or 1
        r["pairs_per_s_per_thread_full"] = r["pairs_per_s_full"] / t
        if r.get("n_candidates"):
            # Rough array traffic: the local search reads the candidate list (4 B each) and
            # writes the pair list (two 4 B entries a pair); the full search also writes the
            # candidate list once.
            local_bytes = 4 * r["n_candidates"] + 8 * r["n_pairs"]
            full_bytes = local_bytes + 4 * r["n_candidates"]
            r["traffic_local_gb_s"] = local_bytes / r["local"] / 1e9
            r["traffic_full_gb_s"] = full_bytes / r["full"] / 1e9
            if bw:
                r["traffic_local_over_copy"] = r["traffic_local_gb_s"] / bw
                r["traffic_full_over_copy"] = r["traffic_full_gb_s"] / bw
    agreement = {}
    for n in sorted({r["n"] for r in lattice}):
        counts = {f"{r['label']} {r.get('threads_requested')}T": r["n_pairs"]
                  for r in lattice if r.get("n") == n and "n_pairs" in r}
        agreement[str(n)] = {"all_equal": len(set(counts.values())) <= 1, "counts": counts}
    return agreement


def targets(lattice, table2, n_b, n_c):
    verdicts = {}
    # (a) Table 2 ratios.
    checks = []
    for row in table2:
        ours = row.get("ratio_full_1T")
        checks.append({"n": row["n"], "ours_full_1T": ours, "ours_full_2T": row.get("ratio_full_2T"),
                       "ours_local_1T": row.get("ratio_local_1T"), "thesis": row["thesis_ratio"],
                       "pass": ours is not None and ours >= row["thesis_ratio"]})
    verdicts["a_table2_ratio_ge_thesis"] = {
        "rule": "at every N of Table 2, direct/position-code full-search ratio (1 thread) >= thesis",
        "checks": checks, "pass": all(c["pass"] for c in checks) if checks else None}
    # (b) N = n_b, one thread.
    p = find(lattice, "position_code radix", 1, n_b)
    c = find(lattice, "cell_list", 1, n_b)
    k = find(lattice, "cKDTree", 1, n_b)
    b = {"rule": f"N={n_b}, 1 thread: position code (radix) >= 2x faster than cKDTree build+query_pairs"
                 " and <= 1.5x the cell list's time", "n": n_b}
    if p and c and k:
        b.update(position_full=p["full"], position_local=p["local"], cell_list=c["full"],
                 ckdtree=k["full"],
                 speedup_vs_ckdtree_full=k["full"] / p["full"],
                 speedup_vs_ckdtree_local=k["full"] / p["local"],
                 position_over_cell_full=p["full"] / c["full"],
                 position_over_cell_local=p["local"] / c["full"])
        b["pass_vs_ckdtree_full"] = b["speedup_vs_ckdtree_full"] >= 2.0
        b["pass_vs_cell_full"] = b["position_over_cell_full"] <= 1.5
        b["pass_vs_ckdtree_local"] = b["speedup_vs_ckdtree_local"] >= 2.0
        b["pass_vs_cell_local"] = b["position_over_cell_local"] <= 1.5
        b["pass_full"] = b["pass_vs_ckdtree_full"] and b["pass_vs_cell_full"]
        b["pass_local"] = b["pass_vs_ckdtree_local"] and b["pass_vs_cell_local"]
        b["pass"] = b["pass_full"]
    else:
        b["pass"] = False
        b["note"] = "a measurement is missing"
    verdicts["b_position_vs_ckdtree_and_cell"] = b
    # (c) N = n_c pairs per second per core.
    c1 = find(lattice, "position_code radix", 1, n_c)
    c2 = find(lattice, "position_code radix", 2, n_c)
    cc = {"rule": f"N={n_c}: position code (radix, full search) >= 5e7 pairs/s per core "
                  "(1 thread; 2 threads / 2)", "n": n_c, "threshold": 5e7}
    if c1:
        cc["pairs_per_s_1T_full"] = c1["n_pairs"] / c1["full"]
        cc["pairs_per_s_1T_local"] = c1["n_pairs"] / c1["local"]
        cc["pass_1T_full"] = cc["pairs_per_s_1T_full"] >= 5e7
        cc["pass_1T_local"] = cc["pairs_per_s_1T_local"] >= 5e7
    if c2:
        cc["pairs_per_s_per_core_2T_full"] = c2["n_pairs"] / c2["full"] / 2
        cc["pairs_per_s_per_core_2T_local"] = c2["n_pairs"] / c2["local"] / 2
        cc["pass_2T_full"] = cc["pairs_per_s_per_core_2T_full"] >= 5e7
        cc["pass_2T_local"] = cc["pairs_per_s_per_core_2T_local"] >= 5e7
    cc["pass"] = bool(c1 and c2 and cc["pass_1T_full"] and cc["pass_2T_full"])
    cc["pass_local"] = bool(c1 and c2 and cc["pass_1T_local"] and cc["pass_2T_local"])
    verdicts["c_pairs_per_second_per_core"] = cc
    return verdicts


# --------------------------------------------------------------------------------------------
# Plots
# --------------------------------------------------------------------------------------------

STYLE = {"direct": ("tab:red", "o"), "cell_list": ("tab:blue", "s"),
         "position_code radix": ("tab:green", "^"), "position_code insertion": ("tab:olive", "v"),
         "cKDTree": ("black", "D")}


def plot(data, out_dir: Path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    lattice = data["lattice"]
    fig, axes = plt.subplots(1, 3, figsize=(19, 6.2))
    ax_t, ax_p, ax_r = axes
    ns_all = sorted({r["n"] for r in lattice})
    for label, _, _, _, thread_counts in METHODS:
        color, marker = STYLE[label]
        for threads in thread_counts:
            rows = [r for r in lattice if r.get("label") == label and r.get("threads_requested") == threads
                    and "full" in r and r.get("status", 0) == 0]
            if not rows:
                continue
            n = np.array([r["n"] for r in rows])
            full = np.array([r["full"] for r in rows])
            ls = "-" if threads == 1 else "--"
            name = f"{label} ({threads} thread{'s' if threads > 1 else ''})"
            if label == "cKDTree":
                name = "scipy cKDTree build + query_pairs (1 thread)"
            ax_t.loglog(n, full, ls, color=color, marker=marker, label=name + (", full" if
                        label.startswith("position") else ""), alpha=0.9 if threads == 1 else 0.6)
            ax_p.loglog(n, [r["n_pairs"] / r["full"] for r in rows], ls, color=color, marker=marker,
                        label=name, alpha=0.9 if threads == 1 else 0.6)
            if label == "position_code radix":
                local = np.array([r["local"] for r in rows])
                ax_t.loglog(n, local, ls, color="tab:purple", marker="x",
                            label=f"position code local search alone ({threads}T)",
                            alpha=0.9 if threads == 1 else 0.6)
                ax_p.loglog(n, [r["n_pairs"] / r["local"] for r in rows], ls, color="tab:purple",
                            marker="x", label=f"position code local alone ({threads}T)",
                            alpha=0.9 if threads == 1 else 0.6)
    # Guide lines anchored at the smallest N of cell list (N log N) and direct (N^2).
    ng = np.array([ns_all[0], ns_all[-1]], dtype=float)
    ng = np.geomspace(ns_all[0], ns_all[-1], 30)
    anchor = find(lattice, "cell_list", 1, ns_all[0])
    if anchor:
        t0 = anchor["full"] * 0.5
        ax_t.loglog(ng, t0 * ng * np.log(ng) / (ns_all[0] * math.log(ns_all[0])), ":", color="gray",
                    label=r"$\propto N \log N$ guide")
    anchor = find(lattice, "direct", 1, ns_all[0])
    if anchor:
        t0 = anchor["full"] * 2.0
        ax_t.loglog(ng, t0 * (ng / ns_all[0]) ** 2, "-.", color="gray", label=r"$\propto N^2$ guide")
    ax_t.set_ylim(top=100)
    ax_t.set_xlabel("N (particles)")
    ax_t.set_ylabel("wall time per search (s), best of repeats")
    ax_t.set_title(f"3D jittered lattice, h = {H_FACTOR} spacing (~57 neighbours)")
    ax_t.legend(fontsize=7, loc="upper left")
    ax_t.grid(True, which="both", alpha=0.3)
    ax_p.axhline(5e7, color="gray", ls=":", label="target 5e7 pairs/s per core")
    ax_p.set_xlabel("N (particles)")
    ax_p.set_ylabel("pairs found per second (n_pairs / time)")
    ax_p.set_title("Search throughput (full search unless marked local)")
    ax_p.legend(fontsize=7, loc="lower left")
    ax_p.grid(True, which="both", alpha=0.3)

    resort = [r for r in data["resort"] if "sorts" in r]
    sigmas = sorted({r["sigma"] for r in resort})
    pos = {sg: i for i, sg in enumerate(sigmas)}
    for n, ls in zip(sorted({r["n"] for r in resort}), ("-", "--", ":")):
        rows = sorted((r for r in resort if r["n"] == n), key=lambda r: r["sigma"])
        for sort, color, marker in (("insertion", "tab:olive", "v"), ("radix", "tab:green", "^"),
                                    ("auto", "tab:orange", "o")):
            pts = [(pos[r["sigma"]], r["sorts"][sort]["seconds"]) for r in rows if sort in r["sorts"]]
            if not pts:
                continue
            ax_r.semilogy(*zip(*pts), ls, color=color, marker=marker, ms=4 if sort == "auto" else 6,
                          label=f"sort {sort}, N={n:.0e}")
            if sort == "auto":
                for r in rows:
                    v = r["sorts"].get("auto")
                    if v:
                        ax_r.annotate(v["used"][0].upper(), (pos[r["sigma"]], v["seconds"]),
                                      textcoords="offset points", xytext=(4, 4), fontsize=6,
                                      color="tab:orange")
        full = find(lattice, "position_code radix", 1, n)
        if full:
            ax_r.axhline(full["full"], color="gray", ls=ls, lw=0.8,
                         label=f"whole full search (radix), N={n:.0e}")
    ax_r.set_xticks(range(len(sigmas)))
    ax_r.set_xticklabels([f"{sg:g}" for sg in sigmas], fontsize=7, rotation=45)
    ax_r.set_xlabel("motion since the last sort: Gaussian σ (lattice spacings; skin = 0.36)")
    ax_r.set_ylabel("re-sort time (s), api_time_resort, 1 thread")
    ax_r.set_title("Re-sort of the position codes after motion\n(auto: I = insertion used, "
                   "R = radix used)", fontsize=10)
    ax_r.legend(fontsize=6, loc="upper left")
    ax_r.grid(True, which="both", alpha=0.3)
    fig.suptitle(f"Neighbour search, {data['machine'].get('cpu_model', '?')}, "
                 f"nproc {data['machine'].get('nproc')}" + ("  [QUICK]" if data["quick"] else ""))
    fig.tight_layout()
    fig.savefig(out_dir / "search.png", dpi=120)
    plt.close(fig)

    table2 = data["table2"]
    if table2:
        fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(13, 5.2))
        n = [row["n"] for row in table2]
        ax1.loglog(THESIS_N, THESIS_RATIO, "k-o", label="thesis (2007, CPU s per step)")
        for key, name, style in (("ratio_full_1T", "ours, full search, 1 thread", "g-^"),
                                 ("ratio_full_2T", "ours, full search, 2 threads", "g--^"),
                                 ("ratio_local_1T", "ours, local search alone, 1 thread", "m-x"),
                                 ("ratio_cell_1T", "ours, direct / cell list, 1 thread", "b:s")):
            vals = [row.get(key) for row in table2]
            if all(v is not None for v in vals):
                ax1.loglog(n, vals, style, label=name)
        ax1.set_xlabel("N (particles)")
        ax1.set_ylabel("time ratio direct / position code")
        ax1.set_title("Thesis Table 2 (Taylor bar) as ratios")
        ax1.legend(fontsize=8)
        ax1.grid(True, which="both", alpha=0.3)
        ax2.loglog(THESIS_N, THESIS_DIRECT, "r-o", label="thesis direct (CPU s per step)")
        ax2.loglog(THESIS_N, THESIS_POSITION, "g-o", label="thesis position code (CPU s per step)")
        for label, color in (("direct", "tab:red"), ("position_code radix", "tab:green"),
                             ("cell_list", "tab:blue")):
            vals = [(row["n"], find(row["runs"], label, 1)) for row in table2]
            vals = [(nn, r["full"]) for nn, r in vals if r]
            if vals:
                ax2.loglog(*zip(*vals), "--^", color=color, label=f"ours {label}, 1 thread (s per search)")
        ax2.set_xlabel("N (particles)")
        ax2.set_ylabel("seconds")
        ax2.set_title("Absolute times (thesis: whole step; ours: search alone)")
        ax2.legend(fontsize=8)
        ax2.grid(True, which="both", alpha=0.3)
        fig.tight_layout()
        fig.savefig(out_dir / "search_table2.png", dpi=120)
        plt.close(fig)


# --------------------------------------------------------------------------------------------

def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="reduced set (N <= 1e5), under a minute")
    parser.add_argument("--out", type=Path, default=None,
                        help="output directory (default bench/results, --quick bench/results/quick)")
    parser.add_argument("--rounds", type=int, default=None,
                        help="passes over the lattice and Table 2 configurations, best kept "
                             "(default 3, --quick 1)")
    parser.add_argument("--no-snapshot", action="store_true",
                        help="import the installed package live in every worker instead of a "
                             "copy taken at the start (a rebuild during the run then mixes builds)")
    parser.add_argument("--worker", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)

    if args.worker:
        # Never import the source tree's pysph_fortran: only the installed package.
        sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != REPO]
        print(json.dumps(worker(json.loads(args.worker))))
        return 0

    quick = args.quick
    global CFG
    if quick:
        cfg = {"ns": [1000, 3000, 10000, 30000, 100000], "budget": 0.3, "max_repeats": 3,
               "o_n2_limit": 1.5, "min_repeats": 2, "single_limit": 1.0, "resort_n": [10000, 100000],
               "resort_sigma": [0.0, 0.001, 0.01, 0.1, 1.0], "table2": True, "table2_threads": [1], "n_b": 100000, "n_c": 100000,
               "phases_n": [100000], "phases_repeats": 2}
    else:
        cfg = {"ns": [1000, 3000, 10000, 30000, 100000, 300000, 1000000], "budget": 2.0,
               "max_repeats": 10, "o_n2_limit": 20.0, "min_repeats": 3, "single_limit": 8.0, "resort_n": [100000, 1000000],
               "resort_sigma": [0.0, 1e-4, 3e-4, 0.001, 0.003, 0.01, 0.03, 0.1, 0.3, 1.0],
               "table2": True, "table2_threads": [1, 2], "n_b": 100000, "n_c": 1000000,
               "phases_n": [100000, 1000000], "phases_repeats": 3}
    cfg["rounds"] = args.rounds if args.rounds else (1 if quick else 3)
    CFG = cfg
    if args.out is None:
        args.out = HERE / "results" / ("quick" if quick else "")
    out_dir = args.out if args.out.is_absolute() else Path.cwd() / args.out
    out_dir.mkdir(parents=True, exist_ok=True)
    t_start = time.time()

    data = {"quick": quick, "started": time.strftime("%Y-%m-%d %H:%M:%S"),
            "machine": machine_info(), "config": cfg,
            "parameters": {"h_over_spacing": H_FACTOR, "jitter_over_spacing": JITTER,
                           "box_factor": BOX_FACTOR, "box_side_over_h": BOX_SIDE,
                           "thesis_box_factor": THESIS_BOX_FACTOR, "skin_factor": SKIN_FACTOR,
                           "kernel_support": "2h (cubic spline), r < 2 (h_i + h_j)/2",
                           "point_order": "random permutation (lattice part)", "seed": SEED},
            "notes": [
                "Times are best-of-repeats wall seconds from api_time_search (full search from "
                "scratch; for the position code: codes + sort + reorder + candidate lists + local "
                "search; 'local' = the position code's local search alone). The position code's "
                "timed searches follow two untimed ones, so its kept buffers are warm as in a run; "
                "the phases part (api_time_phases) starts each repeat from fresh arrays.",
                "cKDTree: scipy.spatial.cKDTree(points).query_pairs(r=2h, output_type='ndarray'), "
                "tree build + query, timed in Python; query_pairs is single-threaded.",
                "Each configuration runs in its own process with OMP_NUM_THREADS set; "
                "rss_peak_mb is that process's peak RSS, VmHWM from /proc/self/status (includes "
                "Python, numpy and the points; rss_before_mb is the value just before the timed "
                "search). ru_maxrss_mb (getrusage RUSAGE_SELF) is recorded as well but on Linux it "
                "carries over the parent's RSS at fork time across exec.",
                "api_time_search always searches from scratch (sorted_before = false), so its sort "
                "'auto' is radix. The re-sort is measured separately with api_time_resort: codes "
                "of x_before sorted (untimed), particles moved to x_after in that order, codes "
                "recomputed and sorted (timed, one thread: both sorts are serial). Motion: "
                "Gaussian displacement sigma (lattice spacings) of every particle.",
                "Other jobs may share the CPU: compare ratios measured side by side. The lattice "
                "and Table 2 configurations run in `rounds` passes (each configuration once per "
                "pass, in a fresh process); the fastest full time and the fastest local time over "
                "the passes are kept (rounds_full / rounds_local / rounds_loadavg list them).",
            ]}
    if not args.no_snapshot:
        # Pin one build for the whole run: others may rebuild the installed package meanwhile.
        live = extension_info()
        if "package_dir" in live:
            snap = tempfile.mkdtemp(prefix="pysph_bench_")
            shutil.copytree(live["package_dir"], Path(snap) / "pysph_fortran",
                            ignore=shutil.ignore_patterns("__pycache__"))
            cfg["snapshot"] = snap
    data["extension_at_start"] = extension_info(cfg.get("snapshot"))
    log(f"machine: {data['machine'].get('cpu_model')}, nproc {data['machine'].get('nproc')}")
    log(f"extension: {data['extension_at_start'].get('extension')} "
        f"(sha256 {data['extension_at_start'].get('sha256', '?')[:12]})")

    log("bandwidth (numpy copy of a 400 MB array):")
    bandwidth = run_worker({"kind": "bandwidth", "bytes": 400_000_000,
                            "repeats": 3 if quick else 5}, 1)
    data["bandwidth"] = bandwidth
    log(f"  copy {bandwidth.get('copy_gb_s', float('nan')):.2f} GB/s "
        f"({bandwidth.get('read_write_gb_s', float('nan')):.2f} GB/s read + write)")

    log("lattice benchmark:")
    lattice = lattice_part(cfg["ns"], cfg)
    more_rounds(lattice, cfg["rounds"], "lattice benchmark")
    data["lattice"] = lattice

    # Insertion-sort shift rate for predicting the re-sort runs: random order has ~N^2/4 shifts.
    rate = 5e8
    for r in lattice:
        if r.get("label") == "position_code insertion" and r.get("threads_requested") == 1 and "full" in r:
            radix = find(lattice, "position_code radix", 1, r["n"])
            if radix and r["full"] > radix["full"] * 1.5:
                rate = (r["n"] ** 2 / 4) / (r["full"] - radix["full"])
    data["insertion_shift_rate_per_s"] = rate

    log("re-sort after motion (api_time_resort, 1 thread):")
    data["resort"] = resort_part(cfg, rate)

    data["table2"] = []
    if cfg["table2"]:
        log("thesis Table 2 (Taylor bar):")
        data["table2"] = table2_part(cfg)
        if cfg["rounds"] > 1:
            for row in data["table2"]:
                more_rounds(row["runs"], cfg["rounds"], f"Table 2, N={row['n']}")
                table2_ratios(row)

    log("where a position-code search spends its time (api_time_phases, 1 thread):")
    data["phases"] = phases_part(cfg)

    data["resort_summary"] = resort_summary(data["resort"], lattice)
    for line in data["resort_summary"]["lines"]:
        log("  " + line)
    data["pair_count_agreement"] = derive(lattice, bandwidth)
    data["targets"] = targets(lattice, data["table2"], cfg["n_b"], cfg["n_c"])
    every = lattice + data["resort"] + [r for row in data["table2"] for r in row["runs"]]
    data["extension_stamps_seen"] = sorted({r["extension_stamp"] for r in every
                                            if r.get("extension_stamp")})
    if len(data["extension_stamps_seen"]) > 1:
        data["notes"].append("WARNING: workers loaded more than one build of the extension "
                             "(extension_stamp = mtime-size in each result).")
    data["extension_installed_at_end"] = extension_info()
    if cfg.get("snapshot"):
        data["notes"].append(
            "Workers imported a copy of the installed package taken at the start "
            f"(sha256 {data['extension_at_start'].get('sha256')}); the installed extension at the "
            f"end had sha256 {data['extension_installed_at_end'].get('sha256')}.")
        shutil.rmtree(cfg["snapshot"], ignore_errors=True)
    elif data["extension_installed_at_end"].get("sha256") != data["extension_at_start"].get("sha256"):
        data["notes"].append("WARNING: the installed extension changed during the run.")
        log("WARNING: the installed extension changed during the run")
    data["elapsed_s"] = time.time() - t_start

    log("targets:")
    for name, v in data["targets"].items():
        verdict = {True: "PASS", False: "FAIL", None: "NOT MEASURED"}[v["pass"]]
        log(f"  {name}: {verdict}  ({v['rule']})")
    b = data["targets"]["b_position_vs_ckdtree_and_cell"]
    if "speedup_vs_ckdtree_full" in b:
        log(f"    cKDTree/position full {b['speedup_vs_ckdtree_full']:.2f}x, local "
            f"{b['speedup_vs_ckdtree_local']:.2f}x; position/cell full {b['position_over_cell_full']:.2f},"
            f" local {b['position_over_cell_local']:.2f}")
    c = data["targets"]["c_pairs_per_second_per_core"]
    for k in ("pairs_per_s_1T_full", "pairs_per_s_1T_local", "pairs_per_s_per_core_2T_full",
              "pairs_per_s_per_core_2T_local"):
        if k in c:
            log(f"    {k} = {c[k]:.3g}")
    for n, a in data["pair_count_agreement"].items():
        if not a["all_equal"]:
            log(f"  WARNING pair counts differ at N={n}: {a['counts']}")

    with open(out_dir / "search.json", "w") as f:
        json.dump(data, f, indent=1, default=float)
    plot(data, out_dir)
    log(f"wrote {out_dir / 'search.json'}, {out_dir / 'search.png'}"
        + (f", {out_dir / 'search_table2.png'}" if data["table2"] else "")
        + f" in {data['elapsed_s']:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
