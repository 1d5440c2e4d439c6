import numpy as np
import pytest
from matplotlib import image as mpimg

from sim.flightlog import FlightLog, synthetic_flip_log
from sim.metrics import compute_metrics
from sim.plots import plot_run, snapshots_figure, timeseries_figure


def _png_ok(path, min_bytes=20_000):
    assert path.exists() and path.suffix == ".png"
    assert path.stat().st_size > min_bytes
    img = mpimg.imread(str(path))
    assert img.ndim == 3 and img.shape[0] > 300 and img.shape[1] > 600
    rgb = img[..., :3]
    # not blank: a fair share of non-white pixels and many distinct colours
    assert (rgb.min(axis=2) < 0.9).mean() > 0.01
    c = (rgb * 255).astype(np.uint32).reshape(-1, 3)
    assert len(np.unique(c[:, 0] << 16 | c[:, 1] << 8 | c[:, 2])) > 50
    return img


def disturbance_log():
    """Hover, a hit at 1 s (tilt to 25 deg, motors reverse briefly, ESO peak 50), recovery."""
    t = np.arange(1501) * 0.002
    th = np.radians(25) * np.clip((t - 1.0) / 0.1, 0, 1) * np.exp(-np.clip(t - 1.1, 0, None) / 0.2)
    d = np.zeros((len(t), 26))
    d[:, 0] = t
    d[:, 3] = 2.0 - 0.15 * np.exp(-(((t - 1.3) / 0.15) ** 2))
    d[:, 7] = np.cos(th / 2)
    d[:, 8] = np.sin(th / 2)
    d[:, 11] = np.gradient(th, t)
    hit = np.exp(-(((t - 1.05) / 0.05) ** 2))
    d[:, 14:18] = 1240.0 + np.outer(hit, [400.0, -1500.0, 400.0, -1500.0])
    d[:, 18:22] = d[:, 14:18]
    d[:, 23] = 50.0 * hit
    return FlightLog(d, disturbance_onset_s=1.0, w_max_rad_s=1750.0, meta={"scenario": "hit"})


def test_plot_run_flip_log(tmp_path):
    log = synthetic_flip_log(overshoot_frac=0.02)
    m = compute_metrics(log)
    paths = plot_run(log, m, tmp_path / "out", prefix="flip")
    assert [p.name for p in paths] == ["flip_timeseries.png", "flip_snapshots.png"]
    for p in paths:
        _png_ok(p)


def test_plot_run_disturbance_log(tmp_path):
    log = disturbance_log()
    paths = plot_run(log, compute_metrics(log), tmp_path)
    for p in paths:
        _png_ok(p)


def test_thresholds_are_drawn_dashed():
    log = synthetic_flip_log((0.5,), duration_s=1.5)
    fig = timeseries_figure(
        log, compute_metrics(log), w_max_rad_s=1750.0, eso_threshold_rad_s2=60.0, motor_speed_fraction=0.9
    )
    ax_att, ax_mot, ax_eso, ax_alt = fig.axes[:4]

    def dashed_levels(ax):
        out = set()
        for ln in ax.get_lines():
            y = np.asarray(ln.get_ydata(), float)
            if ln.get_linestyle() == "--" and len(np.unique(y)) == 1:
                out.add(round(float(y[0]), 6))
        return out

    assert {1575.0, -1575.0} <= dashed_levels(ax_mot)
    assert 60.0 in dashed_levels(ax_eso)
    assert {90.0, -90.0} <= dashed_levels(ax_att)
    # the plotted data are the log's: motor 1 and altitude
    m1 = [ln for ln in ax_mot.get_lines() if ln.get_label() == "M1"][0]
    assert np.array_equal(m1.get_ydata(), log["m1"])
    alt = [ln for ln in ax_alt.get_lines() if "altitude" in ln.get_label()][0]
    assert np.array_equal(alt.get_ydata(), log["pz"])
    # elevation starts at +90 and ends at -90 deg (flip to inverted)
    el = [ln for ln in ax_att.get_lines() if ln.get_label().startswith("elevation")][0]
    assert el.get_ydata()[0] == pytest.approx(90.0) and el.get_ydata()[-1] == pytest.approx(-90.0)


def test_snapshots_draw_the_attitude(tmp_path):
    log = synthetic_flip_log((0.5,), duration_s=2.0)
    fig = snapshots_figure(log, n_snapshots=5)
    ax = fig.axes[0]
    green = [ln for ln in ax.get_lines() if ln.get_color() == "tab:green"]
    # body-z arrow shafts: 0.3 m long (the rest are arrow-head barbs)
    green = [ln for ln in green if abs(np.linalg.norm(np.diff(np.array(ln.get_data_3d()), axis=1)) - 0.3) < 1e-9]
    assert len(green) == 5  # one body-z arrow per snapshot
    # first snapshot upright: arrow points up; last one inverted: arrow points down
    z0 = green[0].get_data_3d()[2]
    z1 = green[-1].get_data_3d()[2]
    assert z0[1] - z0[0] == pytest.approx(0.3, abs=1e-6)
    assert z1[1] - z1[0] == pytest.approx(-0.3, abs=1e-2)
    with pytest.raises(ValueError):
        plot_run(FlightLog(log.data), None, tmp_path)  # no w_max known


def test_plot_run_needs_two_rows(tmp_path):
    log = FlightLog(synthetic_flip_log((), duration_s=0.01).data[:1], w_max_rad_s=1750.0)
    with pytest.raises(ValueError):
        plot_run(log, None, tmp_path)
