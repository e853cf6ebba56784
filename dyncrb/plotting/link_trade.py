"""Figures of the link trade study (:mod:`dyncrb.link_trade`): bound vs range sigma, bound vs
terminal duty cycle, and the ranging modes side by side."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

_KINDS = (("instantaneous", "instantaneous (paper)"),
          ("per_satellite_pcrb", "per-satellite PCRB, q = 0"),
          ("joint_pcrb_q0", "joint PCRB, q = 0"))


def _nan(xs: list) -> np.ndarray:
    return np.array([np.nan if x is None else x for x in xs], dtype=float)


def plot_bound_vs_sigma(ax: Any, summary: dict[str, Any]) -> list[Any]:
    """Log-log: every bound against the range sigma, anchored (solid) and anchorless
    (dashed), with the terminal presets marked on the joint anchored curve."""
    sw = summary["sigma_sweep"]
    s = np.asarray(sw["sigma_m"])
    arts = []
    for (k, label), colour in zip(_KINDS, ("C0", "C1", "C2"), strict=True):
        for case, ls in (("anchored", "-"), ("anchorless", "--")):
            rel = " (relative)" if case == "anchorless" and k == "joint_pcrb_q0" else ""
            arts += ax.loglog(s, _nan(sw[f"{k}_{case}"]), ls, color=colour, marker="o", ms=3,
                              label=f"{label}, {case}{rel}")
    first = True
    for p in summary.get("presets", []):
        y = p["joint_pcrb_q0_m"]["anchored"]
        if y is not None:
            arts.append(ax.scatter([p["sigma_m"]], [y], marker="*", s=80, color="k", zorder=5,
                                   label="terminals (joint PCRB, anchored)" if first else None))
            first = False
            ax.annotate(p["name"], (p["sigma_m"], y), textcoords="offset points",
                        xytext=(4, -10), fontsize="x-small")
    ax.set_xlabel("inter-satellite range sigma [m]")
    ax.set_ylabel("mean over satellites of sqrt(tr P_pos) [m]")
    ax.set_title(f"Bounds vs range precision ({summary['scenario']}, after "
                 f"{summary['duration_s'] / 60:.0f} min)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize="x-small")
    return arts


def plot_bound_vs_duty(ax: Any, summary: dict[str, Any], kind: str = "joint_pcrb_q0"
                       ) -> list[Any]:
    """A bound (anchored) against the terminal duty cycle.

    One line per schedule and terminal count.

    Parameters
    ----------
    ax : matplotlib.axes.Axes
        Axes to draw on (log y-axis).
    summary : dict
        Summary of :func:`dyncrb.link_trade.run_link_trade`; its ``"duty_cycle"`` table is
        read: ``fraction``, ``schedule``, ``terminals`` and ``<kind>_anchored`` (one entry per
        point, bounds in [m], None where there is none).
    kind : {"instantaneous", "per_satellite_pcrb", "joint_pcrb_q0"}
        Which bound to plot (default ``"joint_pcrb_q0"``).

    Returns
    -------
    list of matplotlib.lines.Line2D
        One line per terminal count (descending) and schedule (round-robin, random).
    """
    dc = summary["duty_cycle"]
    f = np.asarray(dc["fraction"])
    y = _nan(dc[f"{kind}_anchored"])
    arts = []
    for T in sorted(set(dc["terminals"]), reverse=True):
        for sched, mk in (("round_robin", "o-"), ("random", "s--")):
            sel = (np.asarray(dc["terminals"]) == T) & (np.asarray(dc["schedule"]) == sched)
            order = np.argsort(f[sel])
            arts += ax.plot(f[sel][order], y[sel][order], mk,
                            label=f"{T} terminals, {sched.replace('_', '-')}")
    ax.set_xlabel("terminal duty cycle (fraction of time on)")
    ax.set_ylabel(f"{dict(_KINDS)[kind]}, anchored [m]")
    ax.set_yscale("log")
    ax.set_title("Bound vs duty cycle")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize="x-small")
    return arts


def plot_clock_modes(ax: Any, summary: dict[str, Any]) -> list[Any]:
    """Bars: per-satellite and joint PCRB per ranging mode (anchored); a joint bound that is
    singular (no finite value) is marked so at the foot of its bar's place."""
    from dyncrb.link_trade import CLOCK_MODES

    cm = summary["clock_modes"]
    modes = [m for m in CLOCK_MODES if m in cm] + [m for m in cm if m not in CLOCK_MODES]
    x = np.arange(len(modes))
    ps = _nan([cm[m]["per_satellite_pcrb_m"] for m in modes])
    jt = _nan([cm[m]["joint_pcrb_m"] for m in modes])
    info = summary.get("clock_modes_info", {})
    patch = (f"first {info['joint_planes']} planes, {info['joint_sats']} satellites"
             if "joint_sats" in info else "sub-constellation")
    arts = [ax.bar(x - 0.2, ps, 0.4, label="per-satellite PCRB (all satellites)"),
            ax.bar(x + 0.2, jt, 0.4, label=f"joint PCRB ({patch})")]
    ax.set_xticks(x, [m.replace("_", "-").replace("way-", "way\n") for m in modes])
    ax.set_yscale("log")
    for k in np.flatnonzero(~np.isfinite(jt)):
        arts.append(ax.annotate("singular", (x[k] + 0.2, 0.02), xycoords=("data", "axes fraction"),
                                rotation=90, ha="center", va="bottom", fontsize="small"))
    ax.set_ylabel("mean over satellites of sqrt(tr P_pos) [m], anchored")
    ax.set_title(f"Ranging modes with clock states ({info.get('clock', '')})")
    ax.legend(fontsize="x-small")
    return arts


def render_link_trade_figures(summary: dict[str, Any], out_dir: str | Path, *,
                              dpi: int = 120) -> list[Path]:
    """Write ``bound_vs_sigma.png``, ``bound_vs_duty_cycle.png`` and ``clock_modes.png``.

    Parameters
    ----------
    summary : dict
        Summary of :func:`dyncrb.link_trade.run_link_trade`, with its ``"sigma_sweep"``,
        ``"duty_cycle"`` and ``"clock_modes"`` tables.
    out_dir : str or Path
        Folder for the figures (created if missing; existing files are overwritten).
    dpi : int
        Resolution of the PNG files (default 120).

    Returns
    -------
    list of Path
        The three files, in that order (:func:`plot_bound_vs_sigma`,
        :func:`plot_bound_vs_duty`, :func:`plot_clock_modes`).
    """
    from matplotlib.figure import Figure

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for name, fn in (("bound_vs_sigma", plot_bound_vs_sigma),
                     ("bound_vs_duty_cycle", plot_bound_vs_duty),
                     ("clock_modes", plot_clock_modes)):
        fig = Figure(figsize=(8, 5))
        fn(fig.add_subplot(), summary)
        p = out / f"{name}.png"
        fig.savefig(p, dpi=dpi, bbox_inches="tight")
        paths.append(p)
    return paths


__all__ = ["plot_bound_vs_duty", "plot_bound_vs_sigma", "plot_clock_modes",
           "render_link_trade_figures"]
