"""Pictures of what the two methods see and decide (PNG).

Two kinds of output:

* **overlays** (NumPy + OpenCV, fast enough for every frame of a video):
  :func:`overlay` tints the traversable pixels of a frame and draws the safe
  window or the reference box, the adaptation footprint and a caption;
  :func:`colourize` maps a score map to colours;
* **figures** (matplotlib, the Agg backend, no display needed):
  :func:`cue_histograms_figure` (the generative model's cue histograms with
  the fitted mixture of truncated exponentials over them, the paper's Fig. 2
  and Fig. 4a), :func:`posterior_figure` (its posterior map),
  :func:`similarity_figure` (TARTS's similarity map and the threshold on the
  score histogram, §3.4.2), :func:`roc_figure` (ROC curves as in the
  generative paper's Fig. 6), :func:`series_figure` (a measure per frame)
  and :func:`adaptation_figure` (the footprint projected into the chosen
  past view, TARTS §3.5).

Every ``*_figure`` function returns a matplotlib ``Figure``;
:func:`save_figure` writes it atomically (``travrs.io``). matplotlib is
imported when a figure is made, never at ``import travrs``.
"""

from __future__ import annotations

import io as _io
from pathlib import Path
from typing import Any, Mapping, Optional, Sequence, Tuple, Union

import numpy as np

from . import _args
from .io import write_bytes_atomic

__all__ = [
    "TRAVERSABLE",
    "overlay",
    "inset",
    "colourize",
    "side_by_side",
    "truncated_exponential_pdf",
    "cue_histograms_figure",
    "posterior_figure",
    "similarity_figure",
    "roc_figure",
    "series_figure",
    "adaptation_figure",
    "save_figure",
    "figure_as_image",
]

#: Tint of the traversable pixels (RGB).
TRAVERSABLE = (40, 220, 90)
_WINDOW = (255, 215, 0)  # safe window / reference box
_FOOTPRINT = (255, 60, 200)  # adaptation footprint
_MISSED = (230, 40, 40)  # ground truth traversable, predicted not


def _rgb(image: np.ndarray, name: str = "image") -> np.ndarray:
    a = np.asarray(image)
    if a.dtype != np.uint8 or a.ndim != 3 or a.shape[2] != 3 or a.shape[0] == 0 or a.shape[1] == 0:
        raise ValueError(f"{name}: expected an H×W×3 uint8 RGB array (H, W ≥ 1), got {a.dtype} array of shape {a.shape}")
    return a


def _mask(mask: np.ndarray, shape: Tuple[int, ...], name: str) -> np.ndarray:
    m = np.asarray(mask, dtype=bool)
    if m.shape != shape:
        raise ValueError(f"{name}: expected shape {shape} (the image's), got {m.shape}")
    return m


def overlay(
    image: np.ndarray,
    mask: Optional[np.ndarray],
    *,
    alpha: float = 0.45,
    safe_window: Optional[Tuple[int, int, int, int]] = None,
    footprint: Optional[np.ndarray] = None,
    truth: Optional[np.ndarray] = None,
    caption: Optional[str] = None,
) -> np.ndarray:
    """The frame with the traversable mask tinted green and its outline drawn.

    Args:
        image: ``H×W×3`` uint8 RGB.
        mask: ``H×W`` bool, traversable (None: no tint).
        alpha: tint opacity.
        safe_window: ``(x, y, w, h)`` drawn as a yellow box: the generative
            model's safe window, or the region TARTS took its reference from.
        footprint: ``H×W`` bool, drawn as a magenta outline and hatch (the
            footprint of the path driven, in this view).
        truth: ``H×W`` bool ground truth: missed traversable pixels are
            tinted red.
        caption: one line of text in the top-left corner.

    Returns:
        A new ``H×W×3`` uint8 RGB image.
    """
    import cv2

    img = _rgb(image)
    shape = img.shape[:2]
    alpha = _args.real("alpha", alpha, lo=0.0, hi=1.0)
    if caption is not None and not isinstance(caption, str):
        raise TypeError(f"caption: expected a string, got {caption!r}")
    res = img.copy()

    def tint(where: np.ndarray, colour: Tuple[int, int, int]) -> None:
        solid = np.full_like(img, 0)
        solid[..., 0], solid[..., 1], solid[..., 2] = colour
        blended = cv2.addWeighted(img, 1.0 - alpha, solid, alpha, 0.0)
        cv2.copyTo(blended, where.view(np.uint8), res)

    if mask is not None:
        m = _mask(mask, shape, "mask")
        tint(m, TRAVERSABLE)
        if truth is not None:
            tint(_mask(truth, shape, "truth") & ~m, _MISSED)
    thick = max(1, round(min(shape) / 240))
    if mask is not None:
        cs, _ = cv2.findContours(m.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
        cv2.drawContours(res, cs, -1, TRAVERSABLE, thick)
    if footprint is not None:
        f = _mask(footprint, shape, "footprint")
        hatch = f & (((np.arange(shape[0])[:, None] + np.arange(shape[1])[None, :]) // max(2, 3 * thick)) % 2 == 0)
        res[hatch] = (0.5 * res[hatch] + 0.5 * np.asarray(_FOOTPRINT)).astype(np.uint8)
        cs, _ = cv2.findContours(f.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
        cv2.drawContours(res, cs, -1, _FOOTPRINT, thick)
    if safe_window is not None:
        x, y, w, h = _args.int_tuple("safe_window", safe_window, 4)
        # Clipped to the image (OpenCV refuses coordinates beyond ±2³¹).
        x0, y0 = max(x, -1), max(y, -1)
        x1, y1 = min(x + w - 1, shape[1]), min(y + h - 1, shape[0])
        if w > 0 and h > 0 and x0 <= x1 and y0 <= y1:
            cv2.rectangle(res, (x0, y0), (x1, y1), _WINDOW, thick)
    if caption:
        scale = max(0.35, min(shape) / 600)
        (tw, th), base = cv2.getTextSize(caption, cv2.FONT_HERSHEY_SIMPLEX, scale, 1)
        cv2.rectangle(res, (0, 0), (tw + 6, th + base + 6), (0, 0, 0), -1)
        cv2.putText(res, caption, (3, th + 3), cv2.FONT_HERSHEY_SIMPLEX, scale, (255, 255, 255), 1, cv2.LINE_AA)
    return res


def inset(frame: np.ndarray, past: np.ndarray, footprint: Optional[np.ndarray],
          caption: str = "update: footprint in past view") -> np.ndarray:
    """``frame`` with a small copy of the past view ``past`` (the footprint
    outlined in it, see :func:`overlay`), a third of the frame's width, in the
    top-right corner: what TARTS's adaptation used at this frame (§3.5)."""
    import cv2

    img = _rgb(frame, "frame")
    h, w = img.shape[:2]
    small = overlay(_rgb(past, "past"), None, footprint=footprint, caption=caption)
    if w < 4 or h < 4:  # no room for an inset: the frame as it is
        return img.copy()
    # A third of the frame's width, at least 16 px where the frame allows.
    sw = min(max(16, w // 3), w - 2)
    sh = max(1, int(round(past.shape[0] * sw / past.shape[1])))
    small = cv2.resize(small, (sw, sh), interpolation=cv2.INTER_AREA)
    out = img.copy()
    sh = min(sh, h - 2)
    out[1:1 + sh, w - sw - 1:w - 1] = small[:sh]
    cv2.rectangle(out, (w - sw - 2, 0), (w - 1, sh + 1), (255, 255, 255), 1)
    return out


def colourize(values: np.ndarray, vmin: float, vmax: float, cmap: str = "viridis") -> np.ndarray:
    """An ``H×W`` score map as ``H×W×3`` uint8 RGB through a matplotlib
    colour map, values clipped to ``[vmin, vmax]`` (NaN drawn black)."""
    from matplotlib import colormaps

    v = np.asarray(values, dtype=np.float64)
    if not (np.isfinite(vmin) and np.isfinite(vmax) and vmax > vmin):
        raise ValueError(f"vmin, vmax: expected finite numbers with vmin < vmax, got {vmin}, {vmax}")
    if cmap not in colormaps:
        raise ValueError(f"cmap: expected a matplotlib colour map name such as 'viridis', got {cmap!r}")
    lut = (np.asarray(colormaps[cmap](np.linspace(0, 1, 256)))[:, :3] * 255 + 0.5).astype(np.uint8)
    idx = np.clip((v - vmin) / (vmax - vmin) * 255 + 0.5, 0, 255)
    out = lut[np.nan_to_num(idx).astype(np.intp)]
    out[np.isnan(v)] = 0
    return out


def side_by_side(images: Sequence[np.ndarray], gap: int = 4) -> np.ndarray:
    """Images of equal height joined left to right with a white gap."""
    ims = [_rgb(i, f"images[{k}]") for k, i in enumerate(images)]
    if not ims:
        raise ValueError("images: expected at least one image, got none")
    gap = _args.integer("gap", gap, 0, 1 << 16)
    h = ims[0].shape[0]
    if any(i.shape[0] != h for i in ims):
        raise ValueError(f"images: expected equal heights, got {[i.shape[0] for i in ims]}")
    parts = []
    for k, i in enumerate(ims):
        if k:
            parts.append(np.full((h, gap, 3), 255, np.uint8))
        parts.append(i)
    return np.concatenate(parts, axis=1)


# --------------------------------------------------------------------------
# Generative model
# --------------------------------------------------------------------------


def truncated_exponential_pdf(x: np.ndarray, rate: float, g_max: float, cls: int) -> np.ndarray:
    """Density of class ``cls`` (1: traversable, eq. 5; 2: not, eq. 6) of the
    generative model's truncated exponentials on ``[0, g_max]``:
    ``f(x; u) = (u/g) e^{−ux/g} / (1 − e^{−u})`` with ``u = α₁g`` (class 1)
    or ``u = −α₂g`` (class 2), the uniform ``1/g`` at ``u = 0``
    (``docs/generative.md``, "Likelihoods"). Zero outside ``[0, g_max]``.

    For drawing only; the model itself evaluates these in Rust."""
    x = np.asarray(x, dtype=np.float64)
    g = float(g_max)
    if not (np.isfinite(g) and g > 0):
        return np.zeros_like(x)
    u = float(rate) * g if cls == 1 else -float(rate) * g
    t = x / g
    if abs(u) < 1e-9:
        f = np.full_like(x, 1.0 / g)
    elif u > 0:
        f = (u / g) * np.exp(-u * t) / -np.expm1(-u)
    else:  # u < 0: the same density mirrored, written without overflow
        f = (-u / g) * np.exp(-u * (t - 1.0)) / -np.expm1(u)
    return np.where((x >= 0) & (x <= g), f, 0.0)


def _figure(w: float, h: float, layout: Any = "constrained") -> Any:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(w, h), dpi=100, layout=layout)
    FigureCanvasAgg(fig)
    return fig


def cue_histograms_figure(result: Any, title: Optional[str] = None, bins: int = 60) -> Any:
    """The generative model's six cues on one frame: for each cue, the
    histogram of the superpixels' G-statistics (weighted by superpixel size,
    as in eq. 7) with the fitted mixture drawn over it: ``π₁ f₁ + π₂ f₂``,
    the truncated exponentials of eq. 5–6 at the fitted rates, ``π₁`` the
    size-weighted share of the posterior "traversable" (the paper's Fig. 2
    and Fig. 4a). The histogram is also split by the MAP decision.

    Args:
        result: a :class:`travrs.GenerativeResult`.
    """
    from matplotlib.ticker import NullLocator

    from .generative import CUES

    bins = _args.integer("bins", bins, 1, 10_000)
    cues = np.asarray(result.cues, dtype=np.float64)
    sizes = np.asarray(result.sizes, dtype=np.float64)
    post = np.asarray(result.superpixel_probability, dtype=np.float64)
    rates = np.asarray(result.params["rates"], dtype=np.float64)
    g_max = np.asarray(result.params["g_max"], dtype=np.float64)
    active = set(result.params.get("active", CUES))
    pi1 = float((post * sizes).sum() / max(sizes.sum(), 1.0))
    fig = _figure(12, 6.6, layout=None)  # fixed margins: constrained layout of six log axes takes seconds
    axes = fig.subplots(2, 3)
    fig.subplots_adjust(left=0.06, right=0.99, top=0.9, bottom=0.17, wspace=0.22, hspace=0.42)
    trav = post >= 0.5
    total = max(float(sizes.sum()), 1.0)
    for j, (ax, name) in enumerate(zip(axes.ravel(), CUES)):
        x = cues[:, j] if cues.ndim == 2 and cues.shape[0] else np.zeros(0)
        g = float(g_max[j]) if j < len(g_max) and np.isfinite(g_max[j]) and g_max[j] > 0 else (float(x.max()) if x.size else 1.0)
        g = g if g > 0 else 1.0
        edges = np.linspace(0.0, g, bins + 1)
        width = edges[1] - edges[0]
        floor = 1e-3 / g
        if x.size:
            h_t, _ = np.histogram(x[trav], edges, weights=sizes[trav])
            h_n, _ = np.histogram(x[~trav], edges, weights=sizes[~trav])
            d_t, d_n = h_t / (total * width), h_n / (total * width)
            ax.stairs(d_t + d_n, edges, baseline=floor, fill=True, color="#999999", alpha=0.75,
                      label="superpixels decided not traversable")
            ax.stairs(np.maximum(d_t, floor), edges, baseline=floor, fill=True, color="#5cb85c", alpha=0.9,
                      label="superpixels decided traversable")
        label = name.replace("_", " ")
        if name in active and rates.shape == (len(CUES), 2):
            xs = np.linspace(0.0, g, 800)
            f1 = pi1 * truncated_exponential_pdf(xs, rates[j, 0], g, 1)
            f2 = (1 - pi1) * truncated_exponential_pdf(xs, rates[j, 1], g, 2)
            ax.plot(xs, f1, color="#1a7f37", lw=1.6, label="π₁·f₁, traversable (eq. 5)")
            ax.plot(xs, f2, color="#b31d28", lw=1.6, label="π₂·f₂, not traversable (eq. 6)")
            ax.plot(xs, f1 + f2, color="black", lw=1.0, ls="--", label="mixture π₁f₁ + π₂f₂")
            ax.set_title(f"{label}: α₁ = {rates[j, 0]:.3g}, α₂ = {rates[j, 1]:.3g}", fontsize=10)
        else:
            ax.set_title(f"{label} (not used)", fontsize=10)
        ax.set_yscale("log")
        ax.yaxis.set_minor_locator(NullLocator())  # minor log ticks cost seconds of layout and say little
        top = max([floor * 10] + [float(np.max(a.get_ydata())) for a in ax.get_lines()]
                  + ([float(np.max((h_t + h_n) / (total * width)))] if x.size else []))
        ax.set_ylim(floor, top * 2.0)
        ax.set_xlim(0, g)
        ax.set_xlabel("G-statistic to the safe window")
        if j % 3 == 0:
            ax.set_ylabel("density (size-weighted, log)")
    handles, labels = axes.ravel()[0].get_legend_handles_labels()
    for ax in axes.ravel()[1:]:
        hh, ll = ax.get_legend_handles_labels()
        for a, b in zip(hh, ll):
            if b not in labels:
                handles.append(a)
                labels.append(b)
    fig.legend(handles, labels, loc="lower center", ncol=5, fontsize=8)
    it = result.params.get("iterations")
    fig.suptitle(title or f"Generative model: cues and fitted truncated exponentials (π₁ = {pi1:.2f}, EM iterations: {it})")
    return fig


def posterior_figure(image: np.ndarray, result: Any, title: Optional[str] = None) -> Any:
    """Frame with the safe window, the posterior ``P(traversable | x)`` map
    (eq. 1) and the MAP mask (eq. 2) of a :class:`travrs.GenerativeResult`."""
    img = _rgb(image)
    fig = _figure(13, 3.9)
    a, b, c = fig.subplots(1, 3)
    a.imshow(overlay(img, None, safe_window=result.safe_window))
    a.set_title("frame and safe window")
    im = b.imshow(np.asarray(result.probability), vmin=0, vmax=1, cmap="viridis")
    b.set_title("posterior P(traversable)")
    fig.colorbar(im, ax=b, shrink=0.85)
    c.imshow(overlay(img, result.mask, safe_window=result.safe_window))
    c.set_title("decision (log ratio ≥ 0)")
    for ax in (a, b, c):
        ax.set_axis_off()
    if title:
        fig.suptitle(title)
    return fig


# --------------------------------------------------------------------------
# TARTS
# --------------------------------------------------------------------------


def similarity_figure(image: np.ndarray, result: Any, title: Optional[str] = None, bins: int = 50) -> Any:
    """TARTS on one frame (§3.4.2): the min–max normalised similarity map,
    the histogram of the superpixel scores with the threshold ``τ`` chosen by
    the segmenter (valley-emphasis Otsu by default), and the mask
    (``score ≥ τ``) on the frame. ``result`` is a :class:`travrs.PrototypeResult`."""
    img = _rgb(image)
    bins = _args.integer("bins", bins, 1, 10_000)
    fig = _figure(13, 3.9)
    a, b, c = fig.subplots(1, 3)
    im = a.imshow(np.asarray(result.similarity), vmin=0, vmax=1, cmap="magma")
    a.set_title("similarity to the prototype")
    fig.colorbar(im, ax=a, shrink=0.85)
    s = np.asarray(result.scores, dtype=np.float64)
    s = s[np.isfinite(s)]
    tau = float(result.threshold)
    if s.size:
        edges = np.linspace(0.0, 1.0, bins + 1)
        lo, _ = np.histogram(s[s < tau], edges)
        hi, _ = np.histogram(s[s >= tau], edges)
        b.stairs(lo, edges, fill=True, color="#999999", label="below τ")
        b.stairs(hi, edges, fill=True, color="#5cb85c", label="traversable (≥ τ)")
    b.axvline(tau, color="#b31d28", lw=2, label=f"τ = {tau:.3f}")
    b.set_xlim(0, 1)
    b.set_xlabel("normalised similarity of a superpixel")
    b.set_ylabel("superpixels")
    b.legend(fontsize=8)
    b.set_title("score histogram and threshold" + ("" if result.contrast else " (no contrast)"))
    c.imshow(overlay(img, result.mask))
    c.set_title("decision")
    a.set_axis_off()
    c.set_axis_off()
    if title:
        fig.suptitle(title)
    return fig


def adaptation_figure(current: np.ndarray, past: np.ndarray, footprint: np.ndarray, caption: str = "") -> Any:
    """TARTS's online adaptation (§3.5): the current frame, and the chosen
    past view with the footprint of the path driven since the last update
    projected into it (the pixels whose patch features become ``f_new``)."""
    fig = _figure(10, 3.9)
    a, b = fig.subplots(1, 2)
    a.imshow(_rgb(current))
    a.set_title("now: the robot has driven the footprint")
    b.imshow(overlay(past, None, footprint=footprint))
    b.set_title("chosen past view, footprint projected")
    for ax in (a, b):
        ax.set_axis_off()
    if caption:
        fig.suptitle(caption)
    return fig


# --------------------------------------------------------------------------
# Evaluation
# --------------------------------------------------------------------------


def roc_figure(curves: Mapping[str, Any], points: Optional[Mapping[str, Tuple[float, float]]] = None,
               title: str = "ROC") -> Any:
    """ROC curves (true- against false-positive rate) of
    :class:`travrs.metrics.RocCurve` objects by name, with the AUC in the
    legend, and optional operating points ``{name: (fpr, tpr)}`` (the
    method's own decision) marked."""
    fig = _figure(5.6, 5.2)
    ax = fig.subplots()
    for name, c in curves.items():
        (line,) = ax.plot(c.fpr, c.tpr, lw=1.6, label=f"{name} (AUC {c.auc:.3f})")
        if points and name in points:
            fx, ty = points[name]
            ax.plot([fx], [ty], "o", color=line.get_color(), ms=7, mec="black")
    ax.plot([0, 1], [0, 1], color="#bbbbbb", lw=1, ls=":")
    ax.set_xlim(0, 1)
    ax.set_ylim(0, 1.01)
    ax.set_xlabel("false-positive rate")
    ax.set_ylabel("true-positive rate (recall)")
    ax.set_title(title)
    ax.legend(fontsize=8, loc="lower right")
    ax.grid(alpha=0.3)
    return fig


def series_figure(series: Mapping[str, Sequence[float]], ylabel: str, title: str,
                  x: Optional[Sequence[float]] = None, xlabel: str = "frame",
                  spans: Sequence[Tuple[float, float, str]] = ()) -> Any:
    """A measure per frame for several methods (e.g. IoU along a drive),
    with optional shaded spans ``(x0, x1, label)``."""
    fig = _figure(9, 3.6)
    ax = fig.subplots()
    for x0, x1, lab in spans:
        ax.axvspan(x0, x1, color="#f0e0a0", alpha=0.6, label=lab)
    for name, v in series.items():
        xs = np.arange(len(v)) if x is None else np.asarray(x)
        ax.plot(xs, np.asarray(v, dtype=np.float64), lw=1.4, label=name)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_ylim(0, 1.01)
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="lower left")
    return fig


def save_figure(fig: Any, path: Union[str, Path]) -> Path:
    """Renders a figure to PNG and writes it atomically."""
    buf = _io.BytesIO()
    fig.savefig(buf, format="png")
    return write_bytes_atomic(path, buf.getvalue())


def figure_as_image(fig: Any) -> np.ndarray:
    """A figure rendered to an ``H×W×3`` uint8 RGB array."""
    fig.canvas.draw()
    return np.ascontiguousarray(np.asarray(fig.canvas.buffer_rgba())[:, :, :3])

