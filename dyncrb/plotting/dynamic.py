"""Figures of the static-vs-dynamic study (bounds against time, ratios, eigen-spectrum)."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from dyncrb._typing import FloatArray


def _finite_mean(x: FloatArray) -> FloatArray:
    y = np.where(np.isfinite(x), x, np.nan)
    with np.errstate(all="ignore"):
        out = np.full(y.shape[0], np.nan)
        ok = ~np.all(np.isnan(y), axis=1)
        out[ok] = np.nanmean(y[ok], axis=1)
    return out


def plot_bounds_vs_time(ax: Any, t_s: FloatArray, series: Mapping[str, FloatArray], *,
                        title: str | None = None) -> dict[str, Any]:
    """Constellation-mean bound [m] of each series (label -> (n_times, n_sats)) on a log axis.

    The mean at each epoch is over the satellites with a finite bound (NaN where none is).

    Parameters
    ----------
    ax : matplotlib.axes.Axes
        Axes to draw on.
    t_s : ndarray, shape (n_times,)
        Epochs [s] (plotted in minutes).
    series : mapping of str -> ndarray, shape (n_times, n_sats)
        Label -> position bound ``sqrt(tr P)`` of every satellite [m].
    title : str, optional
        Axes title.

    Returns
    -------
    dict
        ``{label: Line2D}`` for every series and ``"legend"`` (Legend).
    """
    out = {}
    for label, x in series.items():
        (out[label],) = ax.plot(np.asarray(t_s) / 60.0, _finite_mean(x), label=label,
                                linewidth=1.4)
    ax.set_yscale("log")
    ax.set_xlabel("Time [min]")
    ax.set_ylabel("Mean position bound sqrt(tr P) [m]")
    ax.grid(True, which="both", color="0.88", linewidth=0.5)
    if title:
        ax.set_title(title)
    out["legend"] = ax.legend(fontsize="small", framealpha=0.9)
    return out


def plot_ratio_vs_time(ax: Any, t_s: FloatArray, ratios: Mapping[str, FloatArray], *,
                       title: str | None = None) -> dict[str, Any]:
    """Ratio of constellation means (label -> (numerator, denominator) arrays) over time.

    Each curve is the mean over satellites of the finite numerator values divided by that of
    the denominator, on a log axis with a dotted line at 1.

    Parameters
    ----------
    ax : matplotlib.axes.Axes
        Axes to draw on.
    t_s : ndarray, shape (n_times,)
        Epochs [s] (plotted in minutes).
    ratios : mapping of str -> (ndarray, ndarray)
        Label -> ``(numerator, denominator)``, each of shape (n_times, n_sats) [m], e.g. the
        joint and the per-satellite bound.
    title : str, optional
        Axes title.

    Returns
    -------
    dict
        ``{label: Line2D}`` for every ratio and ``"legend"`` (Legend).
    """
    out = {}
    for label, (num, den) in ratios.items():
        (out[label],) = ax.plot(np.asarray(t_s) / 60.0, _finite_mean(num) / _finite_mean(den),
                                label=label)
    ax.axhline(1.0, color="0.4", linestyle=":", linewidth=1.0)
    ax.set_yscale("log")
    ax.set_xlabel("Time [min]")
    ax.set_ylabel("Joint / per-satellite bound")
    ax.grid(True, which="both", color="0.88", linewidth=0.5)
    if title:
        ax.set_title(title)
    out["legend"] = ax.legend(fontsize="small")
    return out


def plot_eigen_spectrum(ax: Any, eigenvalues_rel: FloatArray, overlap: Mapping[str, list],
                        *, n_show: int = 40, title: str | None = None) -> dict[str, Any]:
    """Smallest relative eigenvalues of the scaled information, weak modes annotated.

    The text box names, for each of the (up to) three weakest modes, the rigid motion it
    overlaps most.

    Parameters
    ----------
    ax : matplotlib.axes.Axes
        Axes to draw on.
    eigenvalues_rel : ndarray, shape (n_modes,)
        Eigenvalues of the scaled information over the largest, ascending (weakest first;
        ``gauge_analysis(...)["eigenvalues_rel_all"]``).  Absolute values are plotted,
        floored at 1e-20.
    overlap : mapping of str -> list of float
        Rigid-mode name -> ``|<e_k, m>|`` for the weak modes ``k = 0, 1, ...``
        (``gauge_analysis(...)["overlap"]``); must not be empty.
    n_show : int
        Number of eigenvalues plotted (default 40).
    title : str, optional
        Axes title (default: "Weakest modes of the anchorless information").

    Returns
    -------
    dict
        ``"eig"`` (Line2D of the eigenvalues) and ``"modes"`` (Text of the annotation).
    """
    w = np.abs(np.asarray(eigenvalues_rel)[:n_show])
    w = np.maximum(w, 1e-20)
    k = np.arange(1, w.size + 1)
    out = {"eig": ax.semilogy(k, w, "o", markersize=3.5, color="tab:blue")[0]}
    lines = []
    for j in range(min(3, len(next(iter(overlap.values()))))):
        best = max(overlap, key=lambda m: overlap[m][j])
        lines.append(f"mode {j + 1}: {best.replace('_', ' ')} (overlap {overlap[best][j]:.3f})")
    out["modes"] = ax.text(0.98, 0.04, "\n".join(lines), transform=ax.transAxes,
                           ha="right", va="bottom", fontsize="small",
                           bbox={"facecolor": "white", "edgecolor": "0.7"})
    ax.set_xlabel("Mode (weakest first)")
    ax.set_ylabel("Eigenvalue / largest (scaled information)")
    ax.grid(True, which="both", color="0.88", linewidth=0.5)
    ax.set_title(title or "Weakest modes of the anchorless information")
    return out


def render_static_vs_dynamic_figures(res: Any, out_dir: str | Path, *, dpi: int = 120
                                     ) -> list[Path]:
    """Write the study's PNG figures; ``res`` is a :class:`dyncrb.comparison.StaticVsDynamic`.

    Parameters
    ----------
    res : StaticVsDynamic
        Results of :func:`dyncrb.comparison.run_static_vs_dynamic`.
    out_dir : str or Path
        Folder for the figures (created if missing; existing files are overwritten).
    dpi : int
        Resolution of the PNG files (default 120).

    Returns
    -------
    list of Path
        In order: ``bound_vs_time_anchored.png`` and ``bound_vs_time_anchorless.png``
        (:func:`plot_bounds_vs_time`, with the dense joint bounds with process noise added,
        dashed), ``joint_over_per_satellite.png``
        (:func:`plot_ratio_vs_time`, with the dense sub-constellation ratios added) and, when
        ``res.gauge`` is not empty, ``eigen_spectrum.png`` (:func:`plot_eigen_spectrum`).
    """
    from matplotlib.figure import Figure

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for case in ("anchored", "anchorless"):
        fig = Figure(figsize=(9, 5))
        ax = fig.add_subplot()
        series = {"instantaneous (paper, neighbours known)": res.instantaneous[case]}
        for q, d in res.per_satellite.items():
            series[f"per-satellite PCRB, q = {q:g} m²/s³"] = d[case]
        series["joint PCRB, q = 0" + (" (relative)" if case == "anchorless" else "")] = \
            res.joint_q0[case]
        plot_bounds_vs_time(ax, res.t_s, series, title=f"Static vs dynamic bounds ({case})")
        n_sub, n = res.info.get("n_sub_sats"), res.info.get("n_sats")
        where = "" if n_sub == n else f", first {n_sub} satellites"
        for q, d in res.sub_joint.items():
            if case in d:  # the dense joint bound with process noise, on its own epochs
                ax.plot(res.sub_t_s / 60.0, _finite_mean(d[case]), linestyle="--",
                        label=f"joint PCRB, q = {q:g} m²/s³ (dense{where})"
                        + (" (relative)" if case == "anchorless" else ""))
        if res.sub_joint:
            ax.legend(fontsize="small")
        p = out / f"bound_vs_time_{case}.png"
        fig.savefig(p, dpi=dpi, bbox_inches="tight")
        paths.append(p)
    fig = Figure(figsize=(9, 5))
    ax = fig.add_subplot()
    ratios = {f"{case}, full constellation, q = 0": (res.joint_q0[case],
                                                    res.per_satellite[0.0][case])
              for case in ("anchored", "anchorless") if 0.0 in res.per_satellite}
    plot_ratio_vs_time(ax, res.t_s, ratios, title="How optimistic is 'neighbours known'?")
    for q, d in res.sub_joint.items():
        for case, joint in d.items():
            ax.plot(res.sub_t_s / 60.0, _finite_mean(joint)
                    / _finite_mean(res.sub_per_satellite[q][case]),
                    linestyle="--" if case == "anchored" else ":",
                    label=f"{case}, dense joint, q = {q:g}")
    ax.legend(fontsize="x-small")
    p = out / "joint_over_per_satellite.png"
    fig.savefig(p, dpi=dpi, bbox_inches="tight")
    paths.append(p)
    if res.gauge:
        fig = Figure(figsize=(8, 5))
        ax = fig.add_subplot()
        plot_eigen_spectrum(ax, res.gauge["eigenvalues_rel_all"], res.gauge["overlap"],
                            title=f"Weakest modes, anchorless, Q = 0, {res.gauge.get('on', '')}")
        p = out / "eigen_spectrum.png"
        fig.savefig(p, dpi=dpi, bbox_inches="tight")
        paths.append(p)
    return paths


__all__ = [
    "plot_bounds_vs_time",
    "plot_eigen_spectrum",
    "plot_ratio_vs_time",
    "render_static_vs_dynamic_figures",
]
