"""Plots of one run in the paper's style (Fig. 4 time series, Fig. 5 snapshot strip).

Uses matplotlib's Agg canvas through the object API (no pyplot, no global backend change):
safe headless and inside other programs.

    paths = plot_run(log, metrics, "out/run1")   # -> [.../run_timeseries.png, .../run_snapshots.png]
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from mpl_toolkits.mplot3d import Axes3D  # noqa: F401  (registers the 3d projection)

from .flightlog import FlightLog
from .frames import body_z_axis, quat_to_rotmat
from .metrics import elevation_rad, flip_plane_elevation_rad, flip_windows, tilt_error_rad

__all__ = [
    "plot_run",
    "plot_timeseries",
    "plot_snapshots",
    "timeseries_figure",
    "snapshots_figure",
    "display_elevation_rad",
]

# PX4 quad-X numbering (configs/paper.toml): 1 front-right, 2 rear-left, 3 front-left, 4 rear-right
_A = 0.21 / math.sqrt(2.0)
DEFAULT_MOTOR_POSITIONS_M = ((_A, -_A, 0.0), (-_A, _A, 0.0), (_A, _A, 0.0), (-_A, -_A, 0.0))
_MOTOR_COLORS = ("tab:blue", "tab:orange", "tab:green", "tab:red")


def display_elevation_rad(log: FlightLog, flip_window_s: float = 3.0) -> np.ndarray:
    """asin(b3_z), except inside commanded-flip windows where the unwrapped in-plane elevation
    (sim.metrics) is used, so that an overshoot beyond +-90 deg is visible."""
    elev = elevation_rad(log).copy()
    for _, i0, i1, target in flip_windows(log, flip_window_s):
        if i1 - i0 >= 2:
            elev[i0:i1] = flip_plane_elevation_rad(log, i0, i1, start_up=target < 0)
    return elev


def _event_lines(ax, log: FlightLog, label: bool):
    first_c = first_d = True
    for e in log.flips:
        color = "0.35" if e.cause == "command" else "tab:purple"
        lab = None
        if label and e.cause == "command" and first_c:
            lab, first_c = "flip command", False
        elif label and e.cause == "disturbance" and first_d:
            lab, first_d = "disturbance flip", False
        ax.axvline(e.t_s, color=color, lw=0.8, ls=":", label=lab)
    if log.disturbance_onset_s is not None:
        ax.axvline(
            log.disturbance_onset_s, color="tab:brown", lw=1.0, ls="-.", label="disturbance onset" if label else None
        )


def _fmt(v, spec: str) -> str:
    if v is None:
        return "-"
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_fmt(x, spec) for x in v) + "]"
    return format(v, spec)


def _summary(metrics: dict | None) -> str:
    if not metrics:
        return ""
    parts = []
    if metrics.get("recovered") is not None:
        parts.append(f"recovered={metrics['recovered']} in {_fmt(metrics.get('recovery_time_s'), '.2f')} s")
    parts.append(f"crashed={metrics.get('crashed')}")
    parts.append(f"final mode={metrics.get('final_mode')}")
    if metrics.get("eso_peak_rad_s2") is not None:
        parts.append(f"ESO peak={metrics['eso_peak_rad_s2']:.1f} rad/s²")
    if metrics.get("flip_rise_90_s"):
        parts.append(f"rise90={_fmt(metrics['flip_rise_90_s'], '.3f')} s")
        parts.append(f"overshoot={_fmt(metrics['flip_overshoot_pct'], '.1f')} %")
        parts.append(f"drop={_fmt(metrics['altitude_drop_per_flip_m'], '.2f')} m")
    return ",  ".join(parts)


def timeseries_figure(
    log: FlightLog,
    metrics: dict | None = None,
    *,
    w_max_rad_s: float,
    eso_threshold_rad_s2: float = 60.0,
    motor_speed_fraction: float = 0.9,
    title: str | None = None,
    dpi: int = 110,
) -> Path:
    """Fig. 4 style: elevation (and tilt error), motor speeds with +-fraction*w_max dashed,
    ESO xy-norm with its threshold dashed, altitude. Axes: fig.axes[0..3]."""
    t = log.t
    fig = Figure(figsize=(12, 10.5), dpi=dpi)
    FigureCanvasAgg(fig)
    axs = fig.subplots(4, 1, sharex=True)

    ax = axs[0]
    ax.plot(
        t,
        np.degrees(display_elevation_rad(log)),
        color="tab:blue",
        lw=1.4,
        label="elevation of body z over world xy-plane",
    )
    ax.plot(t, np.degrees(tilt_error_rad(log)), color="0.6", lw=0.9, label="tilt error to desired axis")
    for y in (90.0, -90.0):
        ax.axhline(y, color="k", lw=0.8, ls="--")
    _event_lines(ax, log, label=True)
    ax.set_ylabel("angle [deg]")
    ax.set_yticks([-90, -45, 0, 45, 90, 135, 180])
    ax.set_ylim(-110, 190)
    ax.legend(loc="upper left", bbox_to_anchor=(1.005, 1.0), fontsize=7, borderaxespad=0.0)
    ax.set_title("(a) attitude", loc="left", fontsize=9)

    ax = axs[1]
    for j in range(4):
        ax.plot(t, log.motors[:, j], color=_MOTOR_COLORS[j], lw=1.0, label=f"M{j + 1}")
    thr = motor_speed_fraction * w_max_rad_s
    ax.axhline(thr, color="k", lw=0.9, ls="--", label=f"±{motor_speed_fraction:.0%} w_max = ±{thr:.0f} rad/s")
    ax.axhline(-thr, color="k", lw=0.9, ls="--")
    ax.axhline(0.0, color="0.7", lw=0.6)
    _event_lines(ax, log, label=False)
    ax.set_ylim(-1.1 * w_max_rad_s, 1.1 * w_max_rad_s)
    ax.set_ylabel("motor speed [rad/s]")
    ax.legend(loc="upper left", bbox_to_anchor=(1.005, 1.0), fontsize=7, borderaxespad=0.0)
    ax.set_title("(b) motor speeds (measured, signed)", loc="left", fontsize=9)

    ax = axs[2]
    eso_xy = np.hypot(log.eso[:, 0], log.eso[:, 1])
    ax.plot(t, eso_xy, color="tab:red", lw=1.2, label="‖ESO estimate‖ xy")
    ax.axhline(eso_threshold_rad_s2, color="k", lw=0.9, ls="--", label=f"threshold {eso_threshold_rad_s2:g} rad/s²")
    _event_lines(ax, log, label=False)
    ax.set_ylim(0.0, max(1.25 * eso_threshold_rad_s2, 1.1 * float(np.nanmax(eso_xy))))
    ax.set_ylabel("disturbance [rad/s²]")
    ax.legend(loc="upper left", bbox_to_anchor=(1.005, 1.0), fontsize=7, borderaxespad=0.0)
    ax.set_title("(c) ESO angular-acceleration disturbance estimate", loc="left", fontsize=9)

    ax = axs[3]
    ax.plot(t, log["pz"], color="tab:green", lw=1.2, label="altitude z (ENU)")
    _event_lines(ax, log, label=False)
    if metrics and metrics.get("altitude_drop_per_flip_m"):
        for e, d in zip(log.commanded_flips(), metrics["altitude_drop_per_flip_m"], strict=True):
            if d is None:
                continue
            z_c = float(np.interp(e.t_s, t, log["pz"]))
            ax.annotate(
                f"-{d:.2f} m", xy=(e.t_s, z_c - d), xytext=(4, -2), textcoords="offset points", fontsize=7, va="top"
            )
    zr = float(np.nanmax(log["pz"]) - np.nanmin(log["pz"]))
    pad = max(0.1, 0.15 * zr)
    ax.set_ylim(float(np.nanmin(log["pz"])) - pad, float(np.nanmax(log["pz"])) + pad)
    ax.set_ylabel("altitude [m]")
    ax.set_xlabel("time [s]")
    ax.legend(loc="upper left", bbox_to_anchor=(1.005, 1.0), fontsize=7, borderaxespad=0.0)
    ax.set_title("(d) altitude", loc="left", fontsize=9)
    for a in axs:
        a.grid(True, lw=0.4, alpha=0.5)
    axs[-1].set_xlim(float(t[0]), float(t[-1]))

    name = title or str(log.meta.get("scenario", "run"))
    fig.suptitle(name, fontsize=11)
    s = _summary(metrics)
    if s:
        fig.text(0.5, 0.945, s, ha="center", fontsize=7.5, color="0.25")
    fig.tight_layout(rect=(0, 0, 1, 0.94))
    return fig


def plot_timeseries(log: FlightLog, metrics: dict | None, path: str | Path, **kw) -> Path:
    """timeseries_figure(...) saved as PNG at path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    timeseries_figure(log, metrics, **kw).savefig(path)
    return path


def _snapshot_window(log: FlightLog) -> tuple[float, float]:
    """The first flip (command or disturbance) until it settles (tilt error < 5 deg, + 0.2 s;
    at most 2 s, not past the next flip); else 1.5 s from the disturbance onset; else all."""
    t = log.t
    if log.flips:
        tf = log.flips[0].t_s
        later = [e.t_s for e in log.flips if e.t_s > tf]
        i0 = int(np.searchsorted(t, tf))
        err = tilt_error_rad(log)[i0:]
        # first settle after having left the upright/inverted envelope
        left = np.flatnonzero(err > math.radians(20.0))
        t_end = tf + 2.0
        if len(left):
            back = np.flatnonzero(err[left[0] :] < math.radians(5.0))
            if len(back):
                t_end = min(t_end, float(t[i0 + left[0] + back[0]]) + 0.2)
        t1 = min([t_end] + later)
        return max(float(t[0]), tf - 0.1), min(float(t[-1]), t1)
    if log.disturbance_onset_s is not None:
        to = log.disturbance_onset_s
        return max(float(t[0]), to - 0.1), min(float(t[-1]), to + 1.5)
    return float(t[0]), float(t[-1])


def snapshots_figure(
    log: FlightLog,
    *,
    n_snapshots: int = 8,
    window_s: tuple[float, float] | None = None,
    motor_positions_m: Sequence[Sequence[float]] = DEFAULT_MOTOR_POSITIONS_M,
    spacing_m: float = 0.7,
    title: str | None = None,
    dpi: int = 110,
) -> Path:
    """Fig. 5 style: small quadrotor drawings (arms, rotor discs coloured by the sign of the
    motor speed, body z arrow) at evenly spaced times of the flip (or of the disturbance, or
    of the whole run). Snapshots are spread along the horizontal direction in which the body
    z axis tips (strip offset k*spacing_m added to the true position), seen from the side, so
    that the drawings do not overlap when the vehicle flips in place; altitude is true."""
    t = log.t
    t_a, t_b = window_s if window_s is not None else _snapshot_window(log)
    times = np.linspace(t_a, t_b, n_snapshots)
    idx = np.clip(np.searchsorted(t, times), 0, len(t) - 1)

    # flip direction: horizontal direction of b3 where it is most tilted in the window
    i_a, i_b = int(np.searchsorted(t, t_a)), int(np.searchsorted(t, t_b, side="right"))
    b3w = body_z_axis(log.quat[i_a : max(i_b, i_a + 1)])
    k = int(np.argmax(np.hypot(b3w[:, 0], b3w[:, 1])))
    d = b3w[k, :2]
    d = d / np.hypot(*d) if np.hypot(*d) > 1e-6 else np.array([1.0, 0.0])
    d3 = np.array([d[0], d[1], 0.0])

    fig = Figure(figsize=(13, 3.8), dpi=dpi)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(projection="3d")
    arms = np.asarray(motor_positions_m, dtype=float)
    n_m = len(arms)
    ring = np.linspace(0, 2 * np.pi, 25)
    r_disc = 0.055
    z_len = 0.3

    # camera: exactly perpendicular to the strip, slightly from above; with an orthographic
    # projection the strip then has no depth, so heights along it read true
    azim = math.degrees(math.atan2(-d[0], d[1]))
    elev = 15.0
    view = np.array(
        [
            math.cos(math.radians(azim)) * math.cos(math.radians(elev)),
            math.sin(math.radians(azim)) * math.cos(math.radians(elev)),
            math.sin(math.radians(elev)),
        ]
    )

    # strip-offset trajectory (thin) through the window
    sel = slice(i_a, max(i_b, i_a + 1))
    frac = (t[sel] - t_a) / max(t_b - t_a, 1e-9)
    traj = log.pos[sel] + np.outer(frac * (n_snapshots - 1) * spacing_m, d3)
    ax.plot(traj[:, 0], traj[:, 1], traj[:, 2], color="0.6", lw=0.8, ls="--", clip_on=False)

    pts = [traj]
    for s, i in enumerate(idx):
        p = log.pos[i] + s * spacing_m * d3
        r = quat_to_rotmat(log.quat[i])
        motors_w = p + arms @ r.T
        b3 = r[:, 2]
        for m in range(n_m):
            front = arms[m, 0] > 0
            ax.plot(*np.stack([p, motors_w[m]]).T, color="tab:orange" if front else "0.15", lw=2.0, clip_on=False)
            w = log.motors[i, m] if m < 4 else 0.0
            col = "tab:blue" if w > 20 else ("tab:red" if w < -20 else "0.6")
            circ = motors_w[m][:, None] + r[:, 0:1] * (r_disc * np.cos(ring)) + r[:, 1:2] * (r_disc * np.sin(ring))
            ax.plot(*circ, color=col, lw=1.2, clip_on=False)
        tip = p + z_len * b3
        ax.plot(*np.stack([p, tip]).T, color="tab:green", lw=2.0, clip_on=False)
        # arrow head in the plane of b3 and the screen (a marker would always point up)
        side = np.cross(b3, view)
        side = side / np.linalg.norm(side) if np.linalg.norm(side) > 1e-6 else r[:, 0]
        for sgn in (-1.0, 1.0):
            barb = tip - 0.08 * b3 + sgn * 0.035 * side
            ax.plot(*np.stack([tip, barb]).T, color="tab:green", lw=2.0, clip_on=False)
        z_low = min(float(motors_w[:, 2].min()), float(tip[2]), float(p[2])) - 0.1
        ax.text(p[0], p[1], z_low, f"{t[i]:.2f} s\nz {p[2]:.2f} m", fontsize=7, ha="center", va="top", color="0.2")
        pts.append(np.vstack([motors_w, tip[None, :], [p[0], p[1], z_low - 0.2]]))

    allp = np.vstack(pts)
    lo, hi = allp.min(axis=0), allp.max(axis=0)
    span = np.maximum(hi - lo, 0.3)
    mid = 0.5 * (lo + hi)
    lo, hi = mid - 0.52 * span, mid + 0.52 * span
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_zlim(lo[2], hi[2])
    ax.set_box_aspect(tuple(hi - lo), zoom=2.0)
    ax.view_init(elev=elev, azim=azim)
    ax.set_proj_type("ortho")
    # horizontal coordinates carry the strip offset: no ticks there; altitude is true
    ax.set_xticks([])
    ax.set_yticks([])
    ax.set_xlabel("")
    ax.set_ylabel("")
    ax.set_zlabel("altitude z [m]")
    name = title or str(log.meta.get("scenario", "run"))
    fig.suptitle(f"{name}: snapshots {t_a:.2f}–{t_b:.2f} s", fontsize=10)
    fig.text(
        0.5,
        0.03,
        f"time → (snapshots spread {spacing_m:g} m apart along the direction the body z axis "
        "tips; altitude true).  green: body z axis;  rotor discs: blue w > 0, red w < 0;  "
        "orange: front arms",
        ha="center",
        fontsize=8,
        color="0.25",
    )
    fig.subplots_adjust(left=0.0, right=0.97, bottom=0.0, top=1.0)
    return fig


def plot_snapshots(log: FlightLog, path: str | Path, **kw) -> Path:
    """snapshots_figure(...) saved as PNG at path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    snapshots_figure(log, **kw).savefig(path)
    return path


def plot_run(
    log: FlightLog,
    metrics: dict | None,
    out_dir: str | Path,
    *,
    w_max_rad_s: float | None = None,
    eso_threshold_rad_s2: float = 60.0,
    motor_speed_fraction: float = 0.9,
    prefix: str = "run",
    n_snapshots: int = 8,
    dpi: int = 110,
) -> list[Path]:
    """Write <prefix>_timeseries.png and <prefix>_snapshots.png into out_dir; return paths.
    w_max_rad_s defaults to log.w_max_rad_s."""
    w_max = w_max_rad_s if w_max_rad_s is not None else log.w_max_rad_s
    if w_max is None:
        raise ValueError("w_max_rad_s is needed (argument or log.w_max_rad_s)")
    if len(log) < 2:
        raise ValueError("need at least 2 rows to plot")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    return [
        plot_timeseries(
            log,
            metrics,
            out / f"{prefix}_timeseries.png",
            w_max_rad_s=w_max,
            eso_threshold_rad_s2=eso_threshold_rad_s2,
            motor_speed_fraction=motor_speed_fraction,
            dpi=dpi,
        ),
        plot_snapshots(log, out / f"{prefix}_snapshots.png", n_snapshots=n_snapshots, dpi=dpi),
    ]


_GROUND_NAMES = {-1: "disarmed", 0: "flying", 1: "landed", 2: "takeoff"}
_GROUND_COLORS = {-1: "0.85", 0: "white", 1: "tab:brown", 2: "gold"}


def flight_figure(log: FlightLog, flight: dict, metrics: dict | None = None, *, title: str = "") -> Figure:
    """A flight from the ground (sim/flight.py): altitude and setpoint, motor speeds, tilt and the
    force estimate, over the controller's ground state (shaded)."""
    t = log.t
    ft, gs = flight["t"], flight["ground"]
    fig = Figure(figsize=(11, 9), constrained_layout=True)
    FigureCanvasAgg(fig)
    axs = fig.subplots(4, 1, sharex=True)

    def shade(ax):
        i0 = 0
        for i in range(1, len(gs) + 1):
            if i == len(gs) or gs[i] != gs[i0]:
                if gs[i0] != 0:
                    ax.axvspan(ft[i0], ft[min(i, len(ft) - 1)], color=_GROUND_COLORS[int(gs[i0])], alpha=0.25, lw=0)
                i0 = i

    ax = axs[0]
    shade(ax)
    ax.plot(t, log.pz, label="altitude (plant)")
    ax.plot(ft, flight["z_sp"], "--", color="k", lw=1, label="setpoint")
    ax.set_ylabel("z [m]")
    for g, c in _GROUND_COLORS.items():
        if g != 0 and np.any(gs == g):
            ax.fill_between([], [], color=c, alpha=0.25, label=_GROUND_NAMES[g])
    ax.legend(loc="upper right", fontsize=8, ncol=3)
    ax = axs[1]
    shade(ax)
    for i in range(4):
        ax.plot(t, log.motors[:, i], color=_MOTOR_COLORS[i], lw=0.8, label=f"motor {i + 1}")
    ax.set_ylabel("rotor speed [rad/s]")
    ax.legend(loc="upper right", fontsize=8, ncol=4)
    ax = axs[2]
    shade(ax)
    q = log.quat
    ax.plot(t, np.degrees(np.arccos(np.clip(1.0 - 2.0 * (q[:, 1] ** 2 + q[:, 2] ** 2), -1, 1))), color="tab:purple")
    ax.set_ylabel("tilt [deg]")
    ax = axs[3]
    shade(ax)
    ax.plot(ft, flight["f_xi_z"], color="tab:gray")
    ax.set_ylabel("force estimate z [N]")
    ax.set_xlabel("t [s]")
    f = (metrics or {}).get("flight", {})
    head = title or (metrics or {}).get("description", "")
    if f:
        head += (
            f"\nlift-off {_fmt(f.get('liftoff_s'), '.2f')} s, hover error {_fmt(f.get('hover_error_m'), '.3f')} m,"
            f" touchdown {_fmt(f.get('touchdown_s'), '.2f')} s,"
            f" landed detected {_fmt(f.get('landed_detected_s'), '.2f')} s,"
            f" disarmed {_fmt(f.get('disarmed_s'), '.2f')} s, max tilt {_fmt(f.get('max_tilt_deg'), '.1f')} deg"
        )
    fig.suptitle(head, fontsize=10)
    return fig


def plot_flight(log: FlightLog, flight: dict, metrics: dict | None, path: str | Path, **kw) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    flight_figure(log, flight, metrics, **kw).savefig(path)
    return path
