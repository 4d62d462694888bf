"""Files the user downloads: results as CSV or NPZ, the plots as a standalone HTML page.

Each function returns ``(filename, bytes)`` for ``server.send_file_download``. Pure apart
from a temporary directory when the Result writes files itself.
"""

from __future__ import annotations

import html
import io
import re
import tempfile
from pathlib import Path
from typing import Any, Sequence

import numpy as np
import plotly.graph_objects as go


def _slug(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", text).strip("_") or "wavetrain"


def _signals(result: Any) -> dict[str, np.ndarray]:
    return {"t": np.asarray(result.t), **{n: np.asarray(result[n]) for n in result.names()}}


def _via_file(result: Any, method: str, suffix: str) -> bytes | None:
    writer = getattr(result, method, None)
    if writer is None:
        return None
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / f"result{suffix}"
        writer(path)
        return path.read_bytes()


def result_csv(result: Any, stem: str) -> tuple[str, bytes]:
    """Every signal of `result` as CSV (``Result.to_csv`` when the solver offers it)."""
    data = _via_file(result, "to_csv", ".csv")
    if data is None:
        sig = _signals(result)
        buf = io.StringIO()
        buf.write(",".join(sig) + "\n")
        np.savetxt(buf, np.column_stack(list(sig.values())), delimiter=",", fmt="%.9g")
        data = buf.getvalue().encode()
    return f"{_slug(stem)}.csv", data


def result_npz(result: Any, stem: str) -> tuple[str, bytes]:
    """Every signal of `result` as a NumPy ``.npz`` archive (``Result.to_npz`` if present)."""
    data = _via_file(result, "to_npz", ".npz")
    if data is None:
        buf = io.BytesIO()
        np.savez_compressed(buf, **_signals(result))
        data = buf.getvalue()
    return f"{_slug(stem)}.npz", data


def plots_html(figures: Sequence[go.Figure], title: str) -> tuple[str, bytes]:
    """The figures in one standalone HTML page (plotly.js inlined: works offline)."""
    parts = []
    for i, fig in enumerate(figures):
        parts.append(fig.to_html(full_html=False, include_plotlyjs="inline" if i == 0 else False,
                                 default_width="100%"))
    page = (
        "<!DOCTYPE html>\n<html><head><meta charset='utf-8'>"
        f"<title>{html.escape(title)}</title></head>\n<body style='font-family:sans-serif'>"
        f"<h2>{html.escape(title)}</h2>\n" + "\n".join(parts) + "\n</body></html>\n"
    )
    return f"{_slug(title)}.html", page.encode()
