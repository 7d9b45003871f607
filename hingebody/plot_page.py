"""The one place a picture is sized and saved: report pages, A4 at most, 150 dpi.

Every picture of the package is a plain :class:`matplotlib.figure.Figure` on its own Agg
canvas (no pyplot state), drawn once and saved by :func:`save`.
"""

from __future__ import annotations

from pathlib import Path

from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

DPI = 150
A4 = (8.27, 11.69)  # [in] portrait; a picture is at most this wide and this tall
WIDTH = 8.0  # [in] a full-width picture


def figure(width: float = WIDTH, height: float = 6.0, **kw) -> Figure:
    """A figure on its own Agg canvas, ``width`` × ``height`` inches, clipped to A4."""
    fig = Figure(figsize=(min(width, A4[0]), min(height, A4[1])), **kw)
    FigureCanvasAgg(fig)
    return fig


def save(fig: Figure, path: str | Path) -> Path:
    """``fig`` as a PNG at :data:`DPI`; the folder is made."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    # zlib level 1: a hinge sheet's PNG encodes in a fifth of the default's time, some 40 % larger
    fig.savefig(path, dpi=DPI, pil_kwargs={"compress_level": 1})
    return path


def legend_outside(fig: Figure, ax, ncol: int = 3, **kw) -> None:
    """The legend of ``ax`` under the figure's axes, where it covers no data and no axis label."""
    handles, labels = ax.get_legend_handles_labels()
    if handles:
        fig.legend(handles, labels, loc="outside lower center", ncol=min(ncol, len(labels)), fontsize=8, **kw)
