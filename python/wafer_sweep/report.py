"""What a sweep writes: ``sweep.csv``, ``sweep_hist.png``, ``sweep_heatmap.png`` and
``sweep_summary.md``.

The CSV has one row per run, sorted by run index: ``run``, ``controller``, the varied
parameters (spec names and order), the FMU values of varied ``delta_A``/``delta_B``
(``plant.viscous_friction``, ``plant.force_constant``), ``seed`` (the plant's noise seed),
``stop_time`` (only with ``stop_time = "duration"``), ``status`` (ok, diverged, failed),
``rms_error`` [m], ``peak_error`` [m], ``current_rms`` [A] (for a diverged run: up to the
point where it stopped; empty for a failed run), ``diverged_at`` [s] and ``message`` (the
FMU's warnings and errors, or the exception). Floats are written with ``repr`` (shortest
round trip), so the same spec and seed give the same bytes.

A study of a plant of one's own (:mod:`wafer_sweep.loop_study`) has no ``seed`` and no
derived columns, and its result columns are ``rms_error``, ``peak_error`` (measured -
reference), ``rms_true_error``, ``peak_true_error`` (true position - reference) [m], ``ma``,
``msd`` [m], ``settling_time`` [s], ``current_rms``, ``current_peak`` [A] and
``saturation_duty``; its summary adds the largest RMS of the true error.
"""

from __future__ import annotations

import csv
import io
import math
import os
from pathlib import Path

import numpy as np

from .spec import DERIVED

UM = 1e6  # m -> um
DEFAULT_PLANT = {"delta_A": 0.3, "delta_B": -0.15}


def _fmt(x) -> str:
    if x is None:
        return ""
    if isinstance(x, bool):
        return "true" if x else "false"
    if isinstance(x, float):
        return repr(x) if math.isfinite(x) else str(x)
    return str(x)


def _ident_columns(study) -> list[str]:
    """The columns that say which run a row is."""
    return ["run", "controller", *study.varied, *study.derived_columns, *(["seed"] if study.seed_column else [])]


def columns(study) -> list[str]:
    cols = _ident_columns(study)
    if study.stop_time == "duration":
        cols.append("stop_time")
    return cols + ["status", *study.metric_columns, "message"]


def _row(study, run, res) -> dict:
    row = {"run": run.index, "controller": run.controller, **run.params, **run.derived}
    if study.seed_column:
        row["seed"] = run.seed
    row.update({k: res.get(k) for k in ("status", *study.metric_columns, "message", "stop_time")})
    return row


def rows(study, runs, results) -> list[dict]:
    by_index = {r["index"]: r for r in results}
    out = []
    for run in sorted(runs, key=lambda r: r.index):
        res = by_index.get(run.index)
        if res is None:
            raise ValueError(f"run {run.index} has no result")
        out.append(_row(study, run, res))
    return out


def _lines(cols, table) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    for row in table:
        w.writerow([_fmt(row.get(c)) for c in cols])
    return buf.getvalue()


def header_text(study) -> str:
    return _lines(columns(study), [{c: c for c in columns(study)}])


def csv_text(study, runs, results) -> str:
    return header_text(study) + _lines(columns(study), rows(study, runs, results))


def write_csv(path: str | Path, study, runs, results) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_bytes(csv_text(study, runs, results).encode("utf-8"))
    tmp.replace(path)
    return path


# --------------------------------------------------------------------------------------
# sweep.csv while the sweep runs, and resuming from it
# --------------------------------------------------------------------------------------


class ResumeError(ValueError):
    """The CSV to resume from does not belong to this study; the message says why."""


def study_identity(study, runs) -> dict:
    """What a partial sweep.csv must have been written for (kept beside it while it grows):
    the archive, the number of runs, the fixed values, the stop time and a digest of every
    run's start values."""
    import hashlib

    h = hashlib.sha256()
    for r in runs:
        h.update(repr((r.index, sorted(r.start_values.items()), r.stop_time)).encode())
    return {
        "fmu_sha256": hashlib.sha256(Path(study.fmu).read_bytes()).hexdigest(),
        "runs": len(runs),
        "columns": columns(study),
        "fixed": {k: study.fixed[k] for k in sorted(study.fixed)},
        "stop_time": study.stop_time,
        "runs_sha256": h.hexdigest(),
        **study.identity_extra(),
    }


def identity_path(csv_path: Path) -> Path:
    return Path(csv_path).with_name(Path(csv_path).name + ".partial.json")


class CsvWriter:
    """``sweep.csv`` written as results arrive: each row is appended (and on disk, one write
    per group of rows) as soon as it and every earlier run are done, so the file is always
    the header and the first runs in run order, and complete it is byte for byte the file
    of a serial sweep. `done` (resume) is the number of rows the file already holds."""

    def __init__(self, path: str | Path, study, runs, done: int = 0):
        self.path = Path(path)
        self.study = study
        self.cols = columns(study)
        self.runs = sorted(runs, key=lambda r: r.index)
        self.next = done
        self.waiting: dict[int, dict] = {}
        self.path.parent.mkdir(parents=True, exist_ok=True)
        import json

        ident = identity_path(self.path)
        ident.write_text(json.dumps(study_identity(study, self.runs), indent=1) + "\n")
        if done:
            self.fd = os.open(self.path, os.O_WRONLY | os.O_APPEND)
        else:
            self.fd = os.open(self.path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
            os.write(self.fd, header_text(study).encode("utf-8"))

    @property
    def written(self) -> int:
        """Runs in the file."""
        return self.next

    def add(self, results) -> None:
        for r in results:
            self.waiting[r["index"]] = r
        table = []
        while self.next < len(self.runs) and self.runs[self.next].index in self.waiting:
            run = self.runs[self.next]
            table.append(_row(self.study, run, self.waiting.pop(run.index)))
            self.next += 1
        if table:
            data = memoryview(_lines(self.cols, table).encode("utf-8"))
            while data:
                data = data[os.write(self.fd, data):]

    def close(self, complete: bool = False) -> None:
        if self.fd is not None:
            os.close(self.fd)
            self.fd = None
        if complete:
            identity_path(self.path).unlink(missing_ok=True)


def _parse_float(s: str):
    return None if s == "" else float(s)


def read_partial(path: str | Path, study, runs, default_step: float) -> tuple[list[dict], int]:
    """The results in a (partial) sweep.csv of this study, for --resume: (results of its
    first rows, in run order; its length in bytes up to the last complete row). Raises
    ResumeError naming what does not match: the file, its columns, a row's run, controller,
    parameter or seed, or (from the identity kept beside a partial file) the archive, the
    fixed values, the stop time or the runs."""
    import json

    path = Path(path)
    if not path.is_file():
        raise ResumeError(f"--resume: {path}: no such file (nothing to resume; run without --resume)")
    raw = path.read_bytes()
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as e:
        raise ResumeError(f"--resume: {path} is not a sweep.csv (not UTF-8 text: {e})") from e
    runs = sorted(runs, key=lambda r: r.index)
    cols = columns(study)
    head = header_text(study)
    if not text.startswith(head):
        got = text.split("\n", 1)[0]
        raise ResumeError(f"--resume: {path} has the columns {got!r}; this spec writes {head.strip()!r}")
    ident = identity_path(path)
    if ident.is_file():
        try:
            have = json.loads(ident.read_text())
        except ValueError as e:
            raise ResumeError(f"--resume: {ident}: unreadable ({e})") from e
        want = json.loads(json.dumps(study_identity(study, runs)))
        names = {"fmu_sha256": f"the archive's SHA-256 ({study.fmu})", "runs": "the number of runs",
                 "columns": "the columns", "fixed": "[fixed]", "stop_time": "stop_time",
                 "runs_sha256": "the runs' start values (a parameter, seed or controller of the spec)",
                 "archives_sha256": "the SHA-256 of the plant, controller and trajectory archives",
                 "loop": "the plant's mapping, interface and tolerances"}
        for key, label in names.items():
            if key in want and have.get(key) != want[key]:
                raise ResumeError(f"--resume: {path} was written for another study: {label} is {have.get(key)!r} "
                                  f"there, this spec gives {want[key]!r} (from {ident})")
    ident_cols = _ident_columns(study)
    pos = len(head)
    results = []
    try:
        table = list(csv.reader(io.StringIO(text[pos:], newline="")))
    except csv.Error as e:
        raise ResumeError(f"--resume: {path} is not a sweep.csv: {e}") from e
    if len(table) > len(runs):
        raise ResumeError(f"--resume: {path} has {len(table)} rows; this spec has {len(runs)} runs")
    for i, fields in enumerate(table):
        # Rows are written whole and end with a newline; a last row without one was cut
        # off by an interruption: it is dropped and its run done again.
        cut = i == len(table) - 1 and not text.endswith("\n")
        run = runs[i]
        row = dict(zip(cols, fields))
        expect = _row(study, run, {})
        bad = next((c for c in ident_cols if row.get(c) != _fmt(expect[c])), None)
        if bad is not None:
            if cut:
                break
            raise ResumeError(f"--resume: {path} row {i + 1} (run {run.index}): {bad} = {row.get(bad)!r}; "
                              f"this spec has {bad} = {_fmt(expect[bad])!r} for run {run.index}")
        try:
            res = _result_of(row, run, study, default_step)
        except (ValueError, KeyError) as e:
            if cut:
                break
            raise ResumeError(f"--resume: {path} row {i + 1} (run {run.index}) is not a result: {e}") from e
        line = _lines(cols, [_row(study, run, res)])
        if not text.startswith(line, pos):
            if cut:
                break
            raise ResumeError(f"--resume: {path} row {i + 1} (run {run.index}) is not as the sweep writes it: "
                              f"{text[pos:pos + len(line)]!r}, expected {line!r}")
        results.append(res)
        pos += len(line)
    return results, len(text[:pos].encode("utf-8"))


def _result_of(row: dict, run, study, default_step: float) -> dict:
    """A run's result from its CSV row (the inverse of _row)."""
    if row["status"] not in ("ok", "diverged", "failed"):
        raise ValueError(f"status = {row['status']!r}, expected ok, diverged or failed")
    res = {"index": run.index, "status": row["status"], "message": row["message"]}
    for k in study.metric_columns:
        res[k] = (row[k] or None) if k == "margins_from" else _parse_float(row[k])
    if "stop_time" in row:
        res["stop_time"] = _parse_float(row["stop_time"])
    else:  # a number in the spec: the run's whole number of internal steps (as the run computes it)
        step = float(run.start_values.get("step", default_step))
        res["stop_time"] = max(1, round(float(run.stop_time) / step)) * step
    return res


# --------------------------------------------------------------------------------------
# Figures
# --------------------------------------------------------------------------------------


_MPL_LOADING = None  # the thread importing matplotlib while the runs go on (preload_figures)


def _import_mpl() -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot  # noqa: F401  (pyplot, the colour maps, the font list)
    from matplotlib.font_manager import FontProperties, findfont, get_font

    get_font(findfont(FontProperties()))  # the default font, opened once


def preload_figures() -> None:
    """Starts importing matplotlib in a background thread, so that the import (about 0.7 s,
    more on a loaded machine) overlaps the runs instead of following them: the client
    mostly waits for the FMU child or the cluster meanwhile. `_plt` waits for it."""
    global _MPL_LOADING
    if _MPL_LOADING is None:
        import threading

        _MPL_LOADING = threading.Thread(target=_import_mpl, name="import matplotlib", daemon=True)
        _MPL_LOADING.start()


def _plt():
    if _MPL_LOADING is not None:
        _MPL_LOADING.join()
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


# zlib level 1 instead of PIL's 6: the figures' PNGs are about 2 % larger, written in a
# fraction of the time (the pixels are the same).
PNG_COMPRESS_LEVEL = 1


def _png(fig) -> bytes:
    # The layout is done (tight_layout); without a layout engine left on the figure,
    # savefig draws it once, not a second time to lay it out again.
    fig.set_layout_engine(None)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110, metadata={"Software": None},
                pil_kwargs={"compress_level": PNG_COMPRESS_LEVEL})
    return buf.getvalue()


def _write(path: Path, png: bytes) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(png)
    return path


FIGURES = {"hist": "sweep_hist.png", "heatmap": "sweep_heatmap.png"}  # kind -> file name


def figure_png(kind: str, study, table: list[dict]) -> bytes | None:
    """One figure of the sweep as PNG bytes: ``"hist"`` (histograms_png) or ``"heatmap"``
    (heatmap_png; None when the study has no heatmap). Draws wherever it is called: in the
    sweep's process, or on a cluster's worker (engine.draw_figures), with the same bytes
    where matplotlib and its fonts are the same."""
    if kind == "hist":
        return histograms_png(study, table)
    if kind == "heatmap":
        return heatmap_png(study, table)
    raise ValueError(f"figure {kind!r}: expected one of {', '.join(FIGURES)}")


def histograms_png(study, table: list[dict]) -> bytes:
    """RMS-error histograms, one panel per controller, on common bins."""
    plt = _plt()
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    names = [c for c, _ in study.controllers]
    ok = [r["rms_error"] * UM for r in table if r["status"] == "ok"]
    fig, axes = plt.subplots(len(names), 1, sharex=True, figsize=(8.0, 1.9 * len(names) + 1.3), squeeze=False)
    log = False
    if ok:
        lo, hi = min(ok), max(ok)
        if lo > 0 and hi / lo > 3:
            log = True
            bins = np.geomspace(lo / 1.02, hi * 1.02, 41)
        else:
            pad = 0.02 * (hi - lo) or 0.01 * abs(hi) or 1e-3
            bins = np.linspace(lo - pad, hi + pad, 41)
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for i, (ax, name) in enumerate(zip(axes[:, 0], names)):
        mine = [r for r in table if r["controller"] == name]
        x = [r["rms_error"] * UM for r in mine if r["status"] == "ok"]
        n_div = sum(r["status"] == "diverged" for r in mine)
        n_fail = sum(r["status"] == "failed" for r in mine)
        handles = []
        if x:
            ax.hist(x, bins=bins, color=colors[i % len(colors)], alpha=0.85)
            med = float(np.median(x))
            ax.axvline(med, color="k", ls="--", lw=1)
            handles.append(Patch(color=colors[i % len(colors)], alpha=0.85, label=f"ok: {len(x)} runs"))
            handles.append(Line2D([], [], color="k", ls="--", lw=1, label=f"median {med:.3g} um"))
        else:
            ax.text(0.5, 0.5, "no successful run", transform=ax.transAxes, ha="center", va="center")
        handles.append(Patch(color="none", label=f"diverged: {n_div}, failed: {n_fail}"))
        ax.legend(handles=handles, loc="best", fontsize=8, title=name, title_fontsize=9)
        ax.set_ylabel("runs")
        ax.grid(alpha=0.3)
    if log:
        from matplotlib.ticker import LogLocator, NullFormatter, ScalarFormatter

        ax = axes[-1, 0]
        ax.set_xscale("log")
        ax.xaxis.set_major_locator(LogLocator(subs=(1.0, 2.0, 3.0, 5.0)))
        ax.xaxis.set_minor_locator(LogLocator(subs=(4.0, 6.0, 7.0, 8.0, 9.0)))
        ax.xaxis.set_minor_formatter(NullFormatter())
        fmt = ScalarFormatter()
        fmt.set_scientific(False)
        ax.xaxis.set_major_formatter(fmt)
    axes[-1, 0].set_xlabel("RMS tracking error [um]" + ("  (log scale)" if log else ""))
    fig.suptitle(f"{study.model_name}: RMS tracking error per controller ({study.n_runs} runs; diverged and failed runs are counted, not binned)", fontsize=9)
    fig.tight_layout()
    png = _png(fig)
    plt.close(fig)
    return png


def _grid_values(study, name):
    for d in study.grid:
        if d.name == name:
            return sorted(set(d.values))
    return None


def _norm(z):
    """A logarithmic colour scale when the values span more than a factor 20."""
    from matplotlib.colors import LogNorm, Normalize

    v = np.asarray(z, float)
    v = v[np.isfinite(v)]
    if v.size and v.min() > 0 and v.max() / v.min() > 20:
        return LogNorm(v.min(), v.max())
    return Normalize(v.min(), v.max()) if v.size else None


def _even(v) -> bool:
    if len(v) < 3:
        return True
    d = np.diff(np.asarray(v, float))
    return bool(np.all(np.abs(d - d[0]) <= 1e-9 * max(1.0, abs(d[0]))))


def _edges(v):
    v = np.asarray(v, float)
    if len(v) == 1:
        return np.array([v[0] - 0.5, v[0] + 0.5])
    mid = (v[1:] + v[:-1]) / 2
    return np.concatenate([[v[0] - (mid[0] - v[0])], mid, [v[-1] + (v[-1] - mid[-1])]])


def _cell_labels(fig, ax, cells, fontsize: float) -> None:
    """Each cell's value written at its centre, (x, y) in data coordinates, in its colour:
    one collection of the labels' outlines (matplotlib's own text-to-path conversion,
    centred on their ink) per panel, drawn at once, instead of one Text per cell (484 on an
    11 x 11 grid of 4 panels: most of the figure's drawing). Left out of tight_layout's
    measurements: the labels are inside their cells."""
    from matplotlib.collections import PathCollection
    from matplotlib.font_manager import FontProperties
    from matplotlib.path import Path as MplPath
    from matplotlib.textpath import text_to_path
    from matplotlib.transforms import Affine2D

    if not cells:
        return
    prop = FontProperties(size=fontsize)
    scale = fontsize / text_to_path.FONT_SCALE  # the outlines come at FONT_SCALE points
    outlines: dict[str, MplPath] = {}
    paths = []
    for _, text, _ in cells:
        path = outlines.get(text)
        if path is None:
            verts, codes = text_to_path.get_text_path(prop, text)
            verts = np.asarray(verts, float) * scale
            lo, hi = verts.min(axis=0), verts.max(axis=0)
            path = outlines[text] = MplPath(verts - (lo + hi) / 2, codes)
        paths.append(path)
    # Points -> inches -> pixels at the dpi the figure is saved with.
    points = Affine2D().scale(1 / 72) + fig.dpi_scale_trans
    labels = PathCollection(paths, offsets=[xy for xy, _, _ in cells], offset_transform=ax.transData,
                            transform=points, facecolors=[c for _, _, c in cells], edgecolors="none",
                            linewidths=0, in_layout=False)
    ax.add_collection(labels, autolim=False)


def heatmap_png(study, table: list[dict]) -> bytes | None:
    """RMS over the two heatmap parameters, one panel per controller: the mean over the
    ok runs of each grid cell (the other dimensions, seeds and samples), with a cross on
    cells where a run diverged and a plus where one failed; a scatter when a parameter is
    random."""
    if study.heatmap is None:
        return None
    plt = _plt()
    from matplotlib.lines import Line2D

    px, py = study.heatmap
    names = [c for c, _ in study.controllers]
    ncols = 2 if len(names) > 1 else 1
    nrows = math.ceil(len(names) / ncols)
    fig, axes = plt.subplots(nrows, ncols, figsize=(6.4 * ncols, 5.0 * nrows), squeeze=False)
    xs, ys = _grid_values(study, px), _grid_values(study, py)
    gridded = xs is not None and ys is not None
    cmap = plt.get_cmap("viridis").with_extremes(bad="0.85")
    show_default = (px, py) == ("delta_A", "delta_B") and not any(n in study.fixed for n in DEFAULT_PLANT)
    legend = []
    shown_default = False
    for k, name in enumerate(names):
        ax = axes[k // ncols, k % ncols]
        mine = [r for r in table if r["controller"] == name]
        if gridded:
            z = np.full((len(ys), len(xs)), np.nan)
            acc: dict[tuple[int, int], list[float]] = {}
            div, fail = set(), set()
            for r in mine:
                cell = (ys.index(r[py]), xs.index(r[px]))
                if r["status"] == "ok":
                    acc.setdefault(cell, []).append(r["rms_error"] * UM)
                elif r["status"] == "diverged":
                    div.add(cell)
                else:
                    fail.add(cell)
            for cell, v in acc.items():
                z[cell] = float(np.mean(v))
            # Evenly spaced values on their own axis; otherwise one cell per value.
            cx = xs if _even(xs) else list(range(len(xs)))
            cy = ys if _even(ys) else list(range(len(ys)))
            m = ax.pcolormesh(_edges(cx), _edges(cy), np.ma.masked_invalid(z), cmap=cmap, shading="flat", norm=_norm(z))
            if cx is not xs:
                ax.set_xticks(cx, [f"{v:g}" for v in xs], rotation=90 if len(xs) > 8 else 0)
            if cy is not ys:
                ax.set_yticks(cy, [f"{v:g}" for v in ys])
            if len(xs) * len(ys) <= 15 * 15:
                finite = z[np.isfinite(z)]
                mid = (finite.min() + finite.max()) / 2 if finite.size else 0
                cells = [((cx[j], cy[i]), f"{v:.3g}", "w" if v < mid else "k")
                         for (i, j), v in np.ndenumerate(z) if np.isfinite(v)]
                _cell_labels(fig, ax, cells, fontsize=6)
            for cells, marker, color in ((div, "x", "r"), (fail, "+", "m")):
                if cells:
                    ax.plot([cx[j] for _, j in cells], [cy[i] for i, _ in cells], marker, color=color, ms=9, mew=2, ls="none")
            if show_default and (cx is not xs or cy is not ys):
                show_here = False
            else:
                show_here = show_default
        else:
            okr = [r for r in mine if r["status"] == "ok"]
            c = np.array([r["rms_error"] * UM for r in okr])
            m = ax.scatter([r[px] for r in okr], [r[py] for r in okr], c=c, cmap=cmap, s=14, norm=_norm(c))
            for status, marker, color in (("diverged", "x", "r"), ("failed", "+", "m")):
                pts = [r for r in mine if r["status"] == status]
                if pts:
                    ax.plot([r[px] for r in pts], [r[py] for r in pts], marker, color=color, ms=7, mew=1.5, ls="none")
            show_here = show_default
        n_div = sum(r["status"] == "diverged" for r in mine)
        n_fail = sum(r["status"] == "failed" for r in mine)
        shown_default = shown_default or show_here
        if show_here:
            ax.plot([DEFAULT_PLANT[px]], [DEFAULT_PLANT[py]], "*", color="orange", mec="k", ms=13)
        cb = fig.colorbar(m, ax=ax)
        cb.set_label("RMS tracking error [um]" + (" (cell mean)" if gridded else ""))
        ok_v = [r["rms_error"] * UM for r in mine if r["status"] == "ok"]
        rng = f"RMS {min(ok_v):.3g} to {max(ok_v):.3g} um" if ok_v else "no successful run"
        ax.set_title(f"{name}: {rng}; diverged {n_div}, failed {n_fail}", fontsize=10)
        ax.set_xlabel(study.label(px))
        ax.set_ylabel(study.label(py))
    for k in range(len(names), nrows * ncols):
        axes[k // ncols, k % ncols].set_visible(False)
    legend.append(Line2D([], [], marker="x", color="r", mew=2, ls="none", label="a run diverged"))
    legend.append(Line2D([], [], marker="+", color="m", mew=2, ls="none", label="a run failed"))
    if shown_default:
        legend.append(Line2D([], [], marker="*", color="orange", mec="k", ms=12, ls="none",
                             label="default plant (delta_A = +0.3, delta_B = -0.15)"))
    if gridded:
        legend.append(Line2D([], [], marker="s", color="0.85", ms=10, ls="none", label="no successful run"))
    fig.legend(handles=legend, loc="lower center", ncol=len(legend), fontsize=9, frameon=False)
    fig.suptitle(f"{study.model_name}: RMS tracking error over {px} x {py}", fontsize=11)
    fig.tight_layout(rect=(0, 0.04, 1, 0.97))
    png = _png(fig)
    plt.close(fig)
    return png


# --------------------------------------------------------------------------------------
# Summary
# --------------------------------------------------------------------------------------


def _where(study, r) -> str:
    return ", ".join(f"{n} = {r[n]:.4g}" if isinstance(r[n], float) else f"{n} = {r[n]}" for n in study.varied) or "-"


def summary(study, table: list[dict]) -> str:
    """A Markdown table per controller: counts, RMS range, best and worst case, where runs
    diverged."""
    lines = [
        (f"{study.description}\n\n" if study.description else "")
        + f"Sweep of {study.model_name}: {study.n_runs} runs"
        + (f", grid {' x '.join(f'{d.name} ({len(d.values)})' for d in study.grid)}" if study.grid else "")
        + (f", {study.samples} samples of {', '.join(d.name for d in study.random) or 'the noise seed'} (seed {study.seed})" if study.random or study.noise_seeds == "random" else "")
        + (f", noise seeds {study.noise_seeds}" if isinstance(study.noise_seeds, list) else ""),
        "",
        "| controller | runs | ok | diverged | failed | RMS min [um] | RMS median [um] | RMS max [um] | peak max [um] | worst case (largest RMS) | best case |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    true = "rms_true_error" in study.metric_columns
    if true:
        lines[-2] = lines[-2].replace("| peak max [um] |", "| peak max [um] | true-error RMS max [um] |")
        lines[-1] += "---|"
    notes = []
    for name, _ in study.controllers:
        mine = [r for r in table if r["controller"] == name]
        ok = [r for r in mine if r["status"] == "ok"]
        div = [r for r in mine if r["status"] == "diverged"]
        fail = [r for r in mine if r["status"] == "failed"]
        if ok:
            v = np.array([r["rms_error"] for r in ok]) * UM
            worst = max(ok, key=lambda r: r["rms_error"])
            best = min(ok, key=lambda r: r["rms_error"])
            peak = max(r["peak_error"] for r in ok) * UM
            true_max = f" {max(r['rms_true_error'] for r in ok) * UM:.3f} |" if true else ""
            lines.append(f"| {name} | {len(mine)} | {len(ok)} | {len(div)} | {len(fail)} | {v.min():.3f} | {np.median(v):.3f} | "
                         f"{v.max():.3f} | {peak:.3f} |{true_max} {_where(study, worst)} | {_where(study, best)} |")
        else:
            lines.append(f"| {name} | {len(mine)} | 0 | {len(div)} | {len(fail)} | | | | | | |" + (" |" if true else ""))
        for label, group in (("diverged", div), ("failed", fail)):
            if not group:
                continue
            ranges = []
            for n in study.varied:
                vals = [r[n] for r in group]
                if all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in vals):
                    lo, hi = min(vals), max(vals)
                    ranges.append(f"{n} = {lo:.4g}" if lo == hi else f"{n} in [{lo:.4g}, {hi:.4g}]")
            extra = ""
            if label == "diverged":
                at = [r["diverged_at"] for r in group if r["diverged_at"] is not None]
                if at:
                    extra = f"; stopped between t = {min(at):.4g} s and {max(at):.4g} s"
            else:
                extra = f"; first message: {group[0]['message'][:160]}"
            notes.append(f"- {name}: {len(group)} run{'s' if len(group) > 1 else ''} {label} ({', '.join(ranges) or 'no varied parameter'}){extra}")
    if notes:
        lines += [""] + notes
    else:
        lines += ["", "- no run diverged or failed"]
    return "\n".join(lines) + "\n"


# --------------------------------------------------------------------------------------
# The HTML report
# --------------------------------------------------------------------------------------

#: How many of the worst runs the report lists per controller.
REPORT_WORST = 10


def _markdown_html(text: str) -> str:
    """The summary's Markdown (paragraphs, one pipe table, "- " items) as HTML."""
    import html

    out, items, in_table = [], [], False
    for line in text.splitlines():
        if line.startswith("|"):
            cells = [c.strip() for c in line.strip().strip("|").split("|")]
            if all(set(c) <= set("-:") for c in cells):
                continue
            tag = "td" if in_table else "th"
            if not in_table:
                out.append("<table>")
                in_table = True
            out.append("<tr>" + "".join(f"<{tag}>{html.escape(c)}</{tag}>" for c in cells) + "</tr>")
            continue
        if in_table:
            out.append("</table>")
            in_table = False
        if line.startswith("- "):
            items.append(f"<li>{html.escape(line[2:])}</li>")
            continue
        if items:
            out.append("<ul>" + "".join(items) + "</ul>")
            items = []
        if line.strip():
            out.append(f"<p>{html.escape(line)}</p>")
    if in_table:
        out.append("</table>")
    if items:
        out.append("<ul>" + "".join(items) + "</ul>")
    return "\n".join(out)


def html_report(study, table: list[dict], pngs: dict[str, bytes | None], summary_text: str) -> str:
    """``sweep_report.html``: one self-contained page (the figures inline as PNG data): what
    was run, the summary, the figures, each controller's worst runs with all their
    parameters and figures, and every failed run with its message."""
    import base64
    import html

    esc = html.escape
    result_cols = [c for c in study.metric_columns if c != "diverged_at"]
    param_cols = [*study.varied, *study.derived_columns]

    def cell(r, c):
        x = r.get(c)
        if isinstance(x, float) and c not in param_cols and c not in ("saturation_duty", "settling_time") \
                and not c.startswith("pid_"):
            return f"{x * UM:.4g}" if math.isfinite(x) else str(x)
        return esc(_fmt(x))

    def unit(c):
        if c in param_cols:
            return f" [{study.unit(c)}]" if study.unit(c) != "-" else ""
        if c.startswith(("rms_", "peak_", "ma", "msd")) and c not in ("pid_ms",):
            return " [um]"
        return {"current_rms": " [A]", "current_peak": " [A]", "settling_time": " [s]",
                "pid_phase_margin_deg": " [deg]", "pid_crossover_hz": " [Hz]", "pid_gain_margin_db": " [dB]"}.get(c, "")

    def rows_table(rs, cols):
        head = "".join(f"<th>{esc(c)}{esc(unit(c))}</th>" for c in cols)
        body = "".join("<tr>" + "".join(f"<td>{cell(r, c) if c not in ('run', 'controller', 'status', 'message') else esc(_fmt(r.get(c)))}</td>"
                                        for c in cols) + "</tr>" for r in rs)
        return f"<table><tr>{head}</tr>{body}</table>"

    parts = [f"<h1>Sweep of {esc(study.model_name)}</h1>"]
    if study.description:
        parts.append(f"<p>{esc(study.description)}</p>")
    fixed = ", ".join(f"{k} = {_fmt(v)}" for k, v in sorted(study.fixed.items())) or "none"
    stop = study.stop_time if isinstance(study.stop_time, str) else f"{study.stop_time:g} s"
    parts.append(f"<p>{esc(study.what())}; {study.n_runs} runs; stop time {esc(stop)}; fixed: {esc(fixed)}; "
                 f"varied: {esc(', '.join(study.varied) or 'nothing')}.</p>")
    parts.append("<h2>Summary</h2>" + _markdown_html(summary_text))
    for kind, name in FIGURES.items():
        png = pngs.get(kind)
        if png:
            data = base64.b64encode(png).decode("ascii")
            parts.append(f'<h2>{esc(name)}</h2><img alt="{esc(name)}" src="data:image/png;base64,{data}">')
    cols = ["run", *param_cols, "status", *result_cols]
    for name, _ in study.controllers:
        ok = sorted((r for r in table if r["controller"] == name and r["status"] == "ok"),
                    key=lambda r: -(r["rms_error"] or 0.0))
        if ok:
            parts.append(f"<h2>{esc(name)}: the {min(REPORT_WORST, len(ok))} runs of largest RMS error</h2>")
            parts.append(rows_table(ok[:REPORT_WORST], cols))
    bad = [r for r in table if r["status"] != "ok"]
    parts.append(f"<h2>Runs that diverged or failed ({len(bad)})</h2>")
    parts.append(rows_table(bad, ["run", "controller", *param_cols, "status", "message"]) if bad else "<p>none</p>")
    style = ("body{font-family:sans-serif;max-width:1400px;margin:2em auto;padding:0 1em}"
             "table{border-collapse:collapse;margin:1em 0;font-size:0.9em}"
             "td,th{border:1px solid #bbb;padding:0.2em 0.5em;text-align:right}"
             "th{background:#eee}img{max-width:100%}")
    return ("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
            f"<title>Sweep of {esc(study.model_name)}</title><style>{style}</style></head><body>\n"
            + "\n".join(parts) + "\n</body></html>\n")


def write_all(out: str | Path, study, runs, results, stats=None, drawn=None) -> dict[str, Path]:
    """sweep.csv, sweep_hist.png, sweep_heatmap.png (when two parameters vary), sweep_summary.md,
    sweep_report.html (the self-contained report).
    `drawn` maps a figure's kind (FIGURES) to its PNG bytes drawn elsewhere (on the
    cluster's workers: engine.draw_figures); the others are drawn here. `stats` (an
    engine.Stats) gets the time of each as a phase."""
    from contextlib import nullcontext

    def phase(name):
        return nullcontext() if stats is None else stats.phase(name)

    out = Path(out)
    drawn = drawn or {}
    with phase("CSV"):
        table = rows(study, runs, results)
        paths = {"csv": write_csv(out / "sweep.csv", study, runs, results)}
    pngs = {}
    with phase("figures"):
        for kind, name in FIGURES.items():
            png = pngs[kind] = drawn[kind] if kind in drawn else figure_png(kind, study, table)
            if png is not None:
                paths[kind] = _write(out / name, png)
    with phase("summary"):
        text = summary(study, table)
        (out / "sweep_summary.md").write_text(text)
        (out / "sweep_report.html").write_text(html_report(study, table, pngs, text))
    paths["summary"] = out / "sweep_summary.md"
    paths["report"] = out / "sweep_report.html"
    return paths
