"""What a saved figure draws, as plain data, so that plot tests check the plotted numbers and labels, not a PNG's size.

Every figure of the project is written with matplotlib's Figure.savefig. `record_figures(sink)` wraps it so that each
save also puts describe(fig) into sink under the PNG's final name (online/plots.save_figure writes
".<stem>.tmp.png" and renames it to "<stem>.png"). In-process tests use the `saved_figures` fixture
(tests/conftest.py); a CLI run in a subprocess is started as `python -m tests.figures OUT.json MODULE ARGS...`
(probe_command), which runs MODULE as __main__ and keeps OUT.json up to date after each save.
"""

from __future__ import annotations

import json
import os
import runpy
import sys
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parents[1]


def png_name(path) -> str:
    name = Path(path).name
    if name.startswith(".") and name.endswith(".tmp.png"):  # save_figure's temp file, renamed into place
        name = name[1 : -len(".tmp.png")] + ".png"
    return name


def _floats(values) -> list[float]:
    import numpy as np

    return [float(v) for v in np.asarray(values, dtype=float).ravel()]


def describe(fig) -> dict:
    """Suptitle and, per axes in order: title, axis labels and limits, visibility, each line (label, x, y, line
    style), each collection (type, label, scatter points; a fill_between's x and y range), the legend's entries and
    the axes' texts."""
    suptitle = fig._suptitle.get_text() if fig._suptitle is not None else ""
    axes = []
    for ax in fig.axes:
        collections = []
        for c in ax.collections:
            item = {"type": type(c).__name__, "label": c.get_label()}
            if type(c).__name__ == "PathCollection":  # scatter
                item["x"], item["y"] = _floats(c.get_offsets()[:, 0]), _floats(c.get_offsets()[:, 1])
            else:
                points = [p.vertices for p in c.get_paths() if len(p.vertices)]
                if points:
                    xs, ys = (_floats([v for part in points for v in part[:, i]]) for i in (0, 1))
                    item["xmin"], item["xmax"], item["ymin"], item["ymax"] = min(xs), max(xs), min(ys), max(ys)
            collections.append(item)
        legend = ax.get_legend()
        axes.append({
            "title": ax.get_title(), "xlabel": ax.get_xlabel(), "ylabel": ax.get_ylabel(), "visible": ax.axison,
            "xlim": _floats(ax.get_xlim()), "ylim": _floats(ax.get_ylim()), "yscale": ax.get_yscale(),
            "lines": [{"label": ln.get_label(), "x": _floats(ln.get_xdata()), "y": _floats(ln.get_ydata()),
                       "ls": ln.get_linestyle()} for ln in ax.get_lines()],
            "collections": collections,
            "legend": [t.get_text() for t in legend.get_texts()] if legend is not None else [],
            "texts": [t.get_text() for t in ax.texts],
        })
    return {"suptitle": suptitle, "axes": axes}


def record_figures(sink: dict, out_json: Path | None = None):
    """Wrap Figure.savefig: each save records describe(fig) in sink[png_name(path)] (and rewrites out_json).
    Returns a function that undoes the wrap."""
    from matplotlib.figure import Figure

    original = Figure.savefig

    def savefig(self, fname, *args, **kwargs):
        sink[png_name(fname)] = describe(self)
        if out_json is not None:
            Path(out_json).write_text(json.dumps(sink))
        return original(self, fname, *args, **kwargs)

    Figure.savefig = savefig

    def undo():
        Figure.savefig = original

    return undo


def line(figure: dict, axes: int, label: str) -> dict:
    """The line labelled `label` (a prefix is enough) on figure["axes"][axes]."""
    found = [ln for ln in figure["axes"][axes]["lines"] if ln["label"].startswith(label)]
    assert len(found) == 1, (label, [ln["label"] for ln in figure["axes"][axes]["lines"]])
    return found[0]


def probe_command(out_json: Path, module: str, *args: str) -> list[str]:
    """argv that runs `python -m module args...` with its figures recorded in out_json."""
    return [sys.executable, "-m", "tests.figures", str(out_json), module, *args]


def probe_env(env: dict) -> dict:
    """env with the repository root on PYTHONPATH, so `-m tests.figures` imports from any working directory."""
    path = env.get("PYTHONPATH", "")
    return {**env, "PYTHONPATH": os.pathsep.join([str(REPO_ROOT), path]) if path else str(REPO_ROOT)}


if __name__ == "__main__":
    out, module, *argv = sys.argv[1:]
    record_figures({}, Path(out))
    sys.argv = [module, *argv]
    runpy.run_module(module, run_name="__main__", alter_sys=True)
