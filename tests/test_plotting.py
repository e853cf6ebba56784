"""Smoke and behaviour tests of dyncrb.plotting on small synthetic data (headless, Figure API)."""

from __future__ import annotations

import importlib.util
from types import SimpleNamespace

import numpy as np
import pytest
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import PolyCollection
from matplotlib.figure import Figure
from mpl_toolkits.mplot3d.art3d import Line3DCollection

from dyncrb.plotting import _geo
from dyncrb.plotting.paper import (
    _finite_stats,
    plot_ground_track,
    plot_network_3d,
    plot_rcrb_boxplots,
    plot_rcrb_time,
    plot_rcrb_vs_longitude,
    plot_station_map,
    render_paper_figures,
)

R_E = 6371e3
N_PLANES, N_PER_PLANE, N_TIMES = 3, 4, 20
HAVE_LAND = importlib.util.find_spec("global_land_mask") is not None


def _render(fig: Figure) -> None:
    """Really draw a figure (a bare Figure's default canvas does not render)."""
    FigureCanvasAgg(fig).draw()


def _segments_dx(x: np.ndarray) -> np.ndarray:
    """|dx| of consecutive drawn points (NaN separators break segments)."""
    dx = np.abs(np.diff(np.asarray(x, dtype=float)))
    return dx[np.isfinite(dx)]


@pytest.fixture(scope="module")
def scenario() -> SimpleNamespace:
    """3 planes x 4 satellites on circular 53 deg orbits, 20 epochs over one orbit."""
    a = R_E + 550e3
    inc = np.radians(53.0)
    mu = 3.986004418e14
    n_mean = np.sqrt(mu / a**3)
    w_earth = 7.2921150e-5
    t = np.linspace(0.0, 2 * np.pi / n_mean, N_TIMES)
    raan = np.repeat(np.arange(N_PLANES) * 2 * np.pi / N_PLANES, N_PER_PLANE)
    u0 = np.tile(np.arange(N_PER_PLANE) * 2 * np.pi / N_PER_PLANE, N_PLANES)
    u = u0[None, :] + n_mean * t[:, None]  # (n_times, n_sats)
    x_orb, y_orb = a * np.cos(u), a * np.sin(u)
    r = np.stack(
        [
            x_orb * np.cos(raan) - y_orb * np.cos(inc) * np.sin(raan),
            x_orb * np.sin(raan) + y_orb * np.cos(inc) * np.cos(raan),
            y_orb * np.sin(inc),
        ],
        axis=-1,
    )
    lat = np.arcsin(r[..., 2] / a)
    lon = np.arctan2(r[..., 1], r[..., 0]) - w_earth * t[:, None]
    lon = (lon + np.pi) % (2 * np.pi) - np.pi
    links = []
    for p in range(N_PLANES):
        for k in range(N_PER_PLANE):
            i = p * N_PER_PLANE + k
            links.append((i, p * N_PER_PLANE + (k + 1) % N_PER_PLANE))
            links.append((i, ((p + 1) % N_PLANES) * N_PER_PLANE + k))
    st_lat = np.radians([-41.5, 51.5, 35.0, -33.9, 64.0])
    st_lon = np.radians([-72.9, -0.1, 179.0, 151.2, -150.0])
    cov = 600e3
    # ground-station visibility by central angle between sub-satellite point and station
    cosc = np.sin(lat[..., None]) * np.sin(st_lat) + np.cos(lat[..., None]) * np.cos(
        st_lat
    ) * np.cos(lon[..., None] - st_lon)
    visible = (np.arccos(np.clip(cosc, -1, 1)) * R_E < cov).sum(axis=-1)
    rng = np.random.default_rng(1)
    anchored = 10.0 + rng.gamma(2.0, 2.0, size=(N_TIMES, N_PLANES * N_PER_PLANE))
    anchorless = anchored + 0.5
    anchorless[3, 5] = np.inf  # singular FIM at one epoch
    ids = tuple(f"s{p + 1:02d}{k + 1:03d}" for p in range(N_PLANES) for k in range(N_PER_PLANE))
    return SimpleNamespace(
        t_s=t,
        sat_ids=ids,
        r_m=r,
        links=np.array(links, dtype=np.int64),
        rcrb_anchorless_m=anchorless,
        rcrb_anchored_m=anchored,
        subsat_lat_rad=lat,
        subsat_lon_rad=lon,
        gs_visible_count=visible,
        station_lat_rad=st_lat,
        station_lon_rad=st_lon,
        station_names=("Puerto Montt", "London", "Pacific", "Sydney", "Alaska"),
        gs_coverage_radius_m=cov,
        highlight_id="s01001",
        box_ids=("s01001", "s02001", "s03001"),
    )


def test_finite_stats_ignore_inf_and_nan() -> None:
    x = np.array([[1.0, 3.0, np.inf], [np.inf, np.inf, np.nan], [2.0, 2.0, 5.0]])
    mean, lo, hi, n = _finite_stats(x)
    np.testing.assert_allclose(mean[[0, 2]], [2.0, 3.0])
    np.testing.assert_allclose(lo[[0, 2]], [1.0, 2.0])
    np.testing.assert_allclose(hi[[0, 2]], [3.0, 5.0])
    assert np.isnan(mean[1])
    assert np.isnan(lo[1])
    assert np.isnan(hi[1])
    np.testing.assert_array_equal(n, [2, 0, 3])


def test_plot_rcrb_time_excludes_inf_from_mean() -> None:
    t = np.arange(5) * 10.0
    x = np.full((5, 3), 10.0)
    x[:, 0] = 4.0
    x[2, 0] = np.inf  # excluded: mean of (10, 10) at that epoch
    x[4, :] = np.inf  # nothing finite: a gap, no warning
    ax = Figure().add_subplot()
    art = plot_rcrb_time(ax, t, x, highlight_m=x[:, 0], title="")
    assert {"mean", "min", "max", "band", "highlight", "legend"} <= set(art)
    mean = np.asarray(art["mean"].get_ydata(), dtype=float)
    np.testing.assert_allclose(mean[:4], [8.0, 8.0, 10.0, 8.0])
    assert np.isnan(mean[4])
    np.testing.assert_allclose(np.asarray(art["max"].get_ydata())[:4], 10.0)
    np.testing.assert_allclose(np.asarray(art["min"].get_ydata())[:4], [4.0, 4.0, 10.0, 4.0])
    h = np.asarray(art["highlight"].get_ydata(), dtype=float)
    assert np.isnan(h[2])
    assert h[0] == 4.0
    assert ax.get_xlabel() == "Time [s]"
    assert "[m]" in ax.get_ylabel()
    assert ax.get_title() == ""
    _render(ax.figure)  # renders without warnings


def test_plot_rcrb_boxplots_whiskers_at_extremes() -> None:
    data = {"a": np.array([1.0, 2.0, 3.0, 10.0]), "b": np.array([5.0, np.inf, 6.0, 7.0])}
    ax = Figure().add_subplot()
    art = plot_rcrb_boxplots(ax, data)
    assert len(art["boxes"]) == 2
    assert len(art["medians"]) == 2
    caps = [np.asarray(c.get_ydata(), dtype=float)[0] for c in art["caps"]]
    np.testing.assert_allclose(caps, [1.0, 10.0, 5.0, 7.0])  # (min, max) per box, inf dropped
    np.testing.assert_allclose(np.asarray(art["medians"][0].get_ydata())[0], 2.5)
    assert [t.get_text() for t in ax.get_xticklabels()] == ["a", "b"]


def test_break_at_wrap_interpolates_edges() -> None:
    lon = np.array([170.0, 178.0, -176.0, -170.0])
    lat = np.array([0.0, 1.0, 4.0, 5.0])
    x, y = _geo.break_at_wrap(lon, lat)
    np.testing.assert_allclose(x[[0, 1, 2, 4, 5, 6]], [170, 178, 180, -180, -176, -170])
    assert np.isnan(x[3])
    assert np.isnan(y[3])
    np.testing.assert_allclose(y[[2, 4]], 1.0 + 3.0 * 2.0 / 6.0)  # 1/3 of the way at 180
    # westward crossing and no crossing
    x, y = _geo.break_at_wrap(np.array([-179.0, 179.0]), np.array([0.0, 2.0]))
    np.testing.assert_allclose(x[[0, 1, 3, 4]], [-179, -180, 180, 179])
    x, _ = _geo.break_at_wrap(np.array([10.0, 20.0]), np.array([0.0, 1.0]))
    np.testing.assert_array_equal(x, [10.0, 20.0])


def test_small_circles_radius_wrap_and_pole() -> None:
    lat, lon = _geo.small_circle_deg(-41.5, -72.9, 5.0, n=60)
    p1, l1 = np.radians(-41.5), np.radians(-72.9)
    p2, l2 = np.radians(lat), np.radians(lon)
    c = np.arccos(np.sin(p1) * np.sin(p2) + np.cos(p1) * np.cos(p2) * np.cos(l2 - l1))
    np.testing.assert_allclose(np.degrees(c), 5.0, atol=1e-9)
    # a circle on the date line gets a copy on the other side of the map
    polys = _geo.circle_polygons(np.array([0.0]), np.array([179.0]), 5.0)
    assert len(polys) == 2
    assert any(p[:, 0].min() < -180 for p in polys)
    assert any(p[:, 0].max() > 180 for p in polys)
    # a circle around the pole is closed along the pole
    lat, lon = _geo.small_circle_deg(88.0, 0.0, 5.0)
    assert lat.max() == 90.0
    assert np.ptp(lon) == pytest.approx(360.0)


def test_ground_track_breaks_at_wrap(scenario: SimpleNamespace) -> None:
    t = np.linspace(0.0, 1.0, 50)
    lon = np.radians(150.0 + 100.0 * t)  # crosses 180 deg
    lat = np.radians(40.0 * np.sin(2 * np.pi * t))
    mask = (t > 0.2) & (t < 0.5)
    ax = Figure().add_subplot()
    art = plot_ground_track(
        ax, lat, lon, station_lat_rad=scenario.station_lat_rad,
        station_lon_rad=scenario.station_lon_rad, coverage_radius_m=600e3,
        highlight_mask=mask,
    )
    for key in ("track", "highlight"):
        x = np.asarray(art[key].get_xdata(), dtype=float)
        assert np.isnan(x).any()  # broken at the edge
        assert _segments_dx(x).max() < 180.0
        assert np.nanmin(x) >= -180.0
        assert np.nanmax(x) <= 180.0
    assert isinstance(art["coverage"], PolyCollection)
    assert len(art["stations"].get_xdata()) == 5
    assert ax.get_xlim() == (-180.0, 180.0)
    assert ax.get_ylim() == (-90.0, 90.0)
    assert "[deg]" in ax.get_xlabel()
    _render(ax.figure)


def test_map_without_land_data(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(_geo, "land_grid", lambda step=30: None)
    ax = Figure().add_subplot()
    art = plot_station_map(ax, np.radians([10.0]), np.radians([20.0]), coverage_radius_m=6e5)
    assert "land" not in art
    assert "coverage" in art
    ax2 = Figure().add_subplot()
    art2 = plot_ground_track(ax2, np.zeros(3), np.radians([0.0, 1.0, 2.0]), coastlines=False)
    assert "land" not in art2
    assert "highlight" not in art2


@pytest.mark.skipif(not HAVE_LAND, reason="optional global-land-mask not installed")
def test_land_grid_from_optional_package() -> None:
    grid = _geo.land_grid()
    assert grid is not None
    lat, lon, land = grid
    assert land.shape == (lat.size, lon.size)
    assert lon[0] == -180.0
    assert lon[-1] == 180.0

    def at(la: float, lo: float) -> bool:
        return bool(land[np.abs(lat - la).argmin(), np.abs(lon - lo).argmin()])

    assert at(48.75, 2.25)
    assert at(-25.0, 135.0)
    assert at(40.0, -100.0)
    assert not at(0.0, -30.0)
    assert not at(-40.0, 90.0)
    ax = Figure().add_subplot()
    assert len(plot_station_map(ax, np.zeros(1), np.zeros(1))["land"]) == 2


def test_station_map_with_names(scenario: SimpleNamespace) -> None:
    ax = Figure().add_subplot()
    art = plot_station_map(
        ax, scenario.station_lat_rad, scenario.station_lon_rad,
        coverage_radius_m=scenario.gs_coverage_radius_m, names=scenario.station_names,
    )
    assert len(art["names"]) == 5
    assert art["names"][0].get_text() == "Puerto Montt"
    # the station at 179 deg has its circle drawn on both sides of the map
    assert len(art["coverage"].get_paths()) == 6
    with pytest.raises(ValueError, match="names"):
        plot_station_map(ax, scenario.station_lat_rad, scenario.station_lon_rad, names=["x"])


def test_rcrb_vs_longitude_breaks_at_wrap() -> None:
    t = np.linspace(0.0, 1.0, 40)
    lon = np.radians(120.0 + 120.0 * t)
    r = 10.0 + np.sin(6 * t)
    r[5] = np.inf
    ax = Figure().add_subplot()
    art = plot_rcrb_vs_longitude(ax, lon, r, mean_m=r + 1, min_m=r - 2, max_m=r + 5)
    assert {"rcrb", "mean", "band", "legend"} <= set(art)
    for key in ("rcrb", "mean"):
        assert _segments_dx(art[key].get_xdata()).max() < 180.0
    for path in art["band"].get_paths():  # each band polygon stays on one side of the map
        assert np.ptp(path.vertices[:, 0]) < 180.0
    assert len(art["band"].get_paths()) >= 2
    _render(ax.figure)


def test_network_3d(scenario: SimpleNamespace) -> None:
    fig = Figure()
    ax = fig.add_subplot(projection="3d")
    art = plot_network_3d(ax, scenario.r_m[0], scenario.links, highlight=0)
    n_links = scenario.links.shape[0]
    assert isinstance(art["links"], Line3DCollection)
    assert isinstance(art["highlight_links"], Line3DCollection)
    n_hl = int((scenario.links == 0).any(axis=1).sum())
    _render(fig)  # Line3DCollection segments are the 2-D projections, set at draw time
    assert len(art["highlight_links"].get_segments()) == n_hl == 4
    assert len(art["links"].get_segments()) == n_links - n_hl
    assert "earth" in art
    assert "satellites" in art
    assert "[km]" in ax.get_xlabel()
    assert ax.get_xlim()[1] == pytest.approx((R_E + 550e3) / 1e3)
    ax2 = Figure().add_subplot(projection="3d")
    art2 = plot_network_3d(ax2, scenario.r_m[0, :2], np.zeros((0, 2), int), earth_radius_m=None)
    assert "links" not in art2
    assert "earth" not in art2


def test_render_paper_figures(scenario: SimpleNamespace, tmp_path, capsys) -> None:
    out = tmp_path / "figs" / "nested"
    paths = render_paper_figures(scenario, out, dpi=50, progress=True)
    names = [p.name for p in paths]
    # one progress line per figure, numbered, with its time
    lines = capsys.readouterr().err.splitlines()
    assert [ln.split()[1] for ln in lines] == names
    assert all(ln.split()[0] == f"[{k}/6]" and ln.endswith(" s") for k, ln in
               enumerate(lines, start=1))
    assert names == [
        "fig1_network_3d.png",
        "fig2_station_map.png",
        "fig3_rcrb_anchored.png",
        "fig4_ground_track.png",
        "fig6_rcrb_anchorless.png",
        "fig7_boxplots.png",
    ]
    for p in paths:
        assert p.parent == out
        assert p.stat().st_size > 1000
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_render_rejects_unknown_highlight(scenario: SimpleNamespace, tmp_path) -> None:
    bad = SimpleNamespace(**{**vars(scenario), "highlight_id": "s99999"})
    with pytest.raises(ValueError, match="highlight_id"):
        render_paper_figures(bad, tmp_path)
