"""Duty cycles and range precision of the range model, and the link trade study
(dyncrb.link_trade)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from dyncrb._validation import ParameterError


@pytest.fixture(scope="module")
def shell(tmp_path_factory, scenario_text, small_shell):
    """The small test shell over 20 minutes: scenario, range model, trajectory and STMs."""
    from dyncrb.bounds.joint import step_transition_matrices
    from dyncrb.measurement.model import RangeModel
    from dyncrb.propagation.initial import initial_states
    from dyncrb.propagation.j2 import propagate_numerical
    from dyncrb.scenario import load_scenario

    path = tmp_path_factory.mktemp("link_trade") / "scenario.toml"
    path.write_text(scenario_text(*small_shell(1200.0)), encoding="utf-8")
    sc = load_scenario(path)
    r0, v0 = initial_states(sc.constellation, sc.propagation.init)
    traj = propagate_numerical(r0, v0, sc.t_s, rtol=sc.propagation.rtol, with_stm=True)
    return sc, RangeModel.from_scenario(sc, traj), traj, step_transition_matrices(traj.stm)


def test_link_classes_are_a_proper_colouring(shell):
    _sc, model, _traj, _phi = shell
    cls = model.link_classes()
    assert cls.max() + 1 == 4  # the +grid of an even shell: 4 classes
    for c in range(4):
        ends = model.links[cls == c].ravel()
        assert np.unique(ends).size == ends.size  # no satellite twice in a class


@pytest.mark.parametrize(("d", "T"), [(1.0, 4), (0.75, 4), (0.5, 4), (1.0, 3), (0.5, 3)])
def test_round_robin_duty_cycle(shell, d, T):
    _sc, model, _traj, _phi = shell
    m = model.with_duty_cycle(d, terminals=T, slot_epochs=2)
    f = d * T / 4
    up = m.link_active.sum() / model.link_active.sum()
    assert abs(up - f) < 0.05  # a fraction f of the visible links (slots at the span's end)
    assert np.all(m.link_active <= model.link_active)
    for k in range(m.n_times):
        per_sat = np.bincount(m.links[m.link_active[k]].ravel(), minlength=m.n_sats)
        assert per_sat.max() <= min(T, math.ceil(4 * f))
    # every class is up about a fraction f of the slots (the classes left off rotate)
    cls = model.link_classes()
    vis = model.link_active
    for c in range(4):
        sel = cls == c
        assert abs(m.link_active[:, sel].sum() / vis[:, sel].sum() - f) < 0.1
    # constant over each slot of 2 epochs
    np.testing.assert_array_equal(m.link_active[0::2][: m.n_times // 2],
                                  m.link_active[1::2][: m.n_times // 2])


def test_random_duty_cycle_and_errors(shell):
    _sc, model, _traj, _phi = shell
    m = model.with_duty_cycle(0.5, schedule="random", rng=np.random.default_rng(1))
    assert abs(m.link_active.sum() / model.link_active.sum() - 0.5) < 0.05
    with pytest.raises(ParameterError, match=r"needs a generator"):
        model.with_duty_cycle(0.5, schedule="random")
    with pytest.raises(ParameterError, match=r"schedule = 'sometimes'"):
        model.with_duty_cycle(0.5, schedule="sometimes")
    with pytest.raises(ParameterError, match=r"fraction = 0 "):
        model.with_duty_cycle(0.0)
    with pytest.raises(ParameterError, match=r"sigma_m = -1"):
        model.with_sigma(-1.0)


def test_flat_prior_q0_bounds_scale_exactly_as_sigma(shell):
    # the information scales as 1 / sigma^2: instantaneous, per-satellite PCRB and the joint
    # Q = 0 PCRB (anchored and relative) scale exactly as sigma
    from dyncrb.bounds.crb import crb_neighbours_known
    from dyncrb.bounds.dynamic import per_satellite_position_rcrb
    from dyncrb.bounds.graph import joint_pcrb_graph

    sc, model, traj, Phi = shell
    levels = np.concatenate([s.plane_slot()[0] for s in sc.constellation.shells])

    def bounds(m):
        out = []
        for case in ("anchored", "anchorless"):
            mm = m if case == "anchored" else m.without_stations()
            D, L = mm.information_blocks(traj.r_m)
            out.append(crb_neighbours_known(D).rcrb_m())
            out.append(per_satellite_position_rcrb(sc.t_s, Phi, D))
            out.append(joint_pcrb_graph(sc.t_s, traj.r_m, traj.v_m_s, Phi, mm.links, D, L,
                                        gauge="none" if case == "anchored" else "rotation_z",
                                        levels=levels, position_only=True).position_rcrb_m())
        return out

    base = bounds(model)
    k = 7.3
    scaled = bounds(model.with_sigma(k * model.sigma_m))
    n_t = model.n_times
    for i, (a, b) in enumerate(zip(base, scaled, strict=True)):
        fin = np.isfinite(a)
        assert fin[-1].all()
        np.testing.assert_array_equal(np.isfinite(b), fin)
        if i % 3 < 2:  # instantaneous, per-satellite PCRB: 6 x 6 and 3 x 3 inverses
            np.testing.assert_allclose(b[fin], k * a[fin], rtol=1e-12)
        elif i == 2:  # anchored joint, once the first epochs' near-singular inverses are past
            np.testing.assert_allclose(b[n_t // 2:], k * a[n_t // 2:], rtol=1e-10)
        else:
            # relative (anchorless) joint: the inverse of an information with weak x/y
            # rotation modes is accurate to about 1e-6 here (docs/joint_dense.md: the same as
            # its change under a renumbering of the satellites)
            np.testing.assert_allclose(b[-1], k * a[-1], rtol=1e-5)


def test_terminal_presets_and_link_parameters():
    from dyncrb.link_trade import TERMINALS, Terminal, parse_terminal, terminal
    from dyncrb.measurement.range import timing_sigma_from_link

    # the paper's link requirement gives its 1.83 m (gamma = 298605 km^-2) to its rounding
    assert abs(TERMINALS["paper"].sigma_m / (1.0 / math.sqrt(298605e-6)) - 1.0) < 5e-3
    for t in TERMINALS.values():
        assert t.sigma_m > 0
        assert t.source
    t = parse_terminal("mine:1e6:1e-3:2.5e7:100")
    ref = Terminal.from_link("x", 1e6, 1e-3, 2.5e7, 100.0)
    assert t.sigma_m == ref.sigma_m == pytest.approx(
        299792458.0 * timing_sigma_from_link(1e6, 1e-3, 2.5e7, 100.0))
    with pytest.raises(ParameterError, match=r"NAME:B_HZ:T_S:F_HZ:SNR"):
        parse_terminal("mine:1e6")
    with pytest.raises(ParameterError, match=r"terminal = 'laser9000'"):
        terminal("laser9000")


def test_link_trade_study_summary_resume_and_scaling(shell, tmp_path, monkeypatch):
    import dyncrb.link_trade as lt

    sc = shell[0].with_time(duration_s=600.0)
    kw = {"sigmas_m": (0.1, 1.0, 10.0), "fractions": (1.0, 0.5), "terminal_counts": (4,),
          "clock_planes": 2, "progress": False}
    s = lt.run_link_trade(sc, tmp_path, **kw)
    for mode in lt.CLOCK_MODES:
        assert set(s["clock_modes"][mode]) == {
            "per_satellite_pcrb_m", "joint_pcrb_m", "per_satellite_pcrb_m_anchorless",
            "joint_pcrb_m_anchorless"}
    planes = np.concatenate([sh.plane_slot()[0] for sh in sc.constellation.shells])
    info = s["clock_modes_info"]
    assert info["joint_planes"] == 2
    assert info["joint_sats"] == int(np.isin(planes, np.unique(planes)[:2]).sum())
    for key in ("sigma_m", "instantaneous_m", "per_satellite_pcrb_m", "joint_pcrb_q0_m"):
        assert len(s["sigma_sweep"][key]) == 3
    for key in ("fraction", "schedule", "per_satellite_pcrb_m", "joint_pcrb_q0_m"):
        assert len(s["duty_cycle"][key]) == 4  # 2 schedules x 2 fractions
    assert len(s["presets"]) == len(lt.TERMINALS)
    dev = lt.scaling_check(s)
    assert max(v for k, v in dev.items() if "joint" not in k) < 1e-12
    assert dev["joint_pcrb_q0_anchored"] < 1e-8
    assert dev["joint_pcrb_q0_anchorless"] < 1e-4
    # two-way ranging with clocks is the synchronised bound (joint on the same planes)
    cm = s["clock_modes"]
    assert cm["two_way"]["per_satellite_pcrb_m"] == pytest.approx(
        cm["synchronised"]["per_satellite_pcrb_m"], rel=1e-8)
    assert cm["one_way"]["per_satellite_pcrb_m"] >= cm["two_way"]["per_satellite_pcrb_m"]
    # full duty with either schedule takes every visible link: the same bounds
    dc = s["duty_cycle"]
    full = [k for k, f in enumerate(dc["fraction"]) if f == 1.0]
    assert len(full) == 2
    assert dc["joint_pcrb_q0_anchored"][full[0]] == dc["joint_pcrb_q0_anchored"][full[1]]
    assert dc["links_per_epoch"][full[0]] == pytest.approx(
        shell[1].link_active[: sc.t_s.size].sum(axis=1).mean())
    json.dumps(s, allow_nan=False)
    # a rerun resumes every point from disk
    monkeypatch.setattr(lt, "_point", lambda *a, **k: pytest.fail("recomputed a point"))
    monkeypatch.setattr(lt, "_clock_point", lambda *a, **k: pytest.fail("recomputed"))
    s2 = lt.run_link_trade(sc, tmp_path, **kw)
    assert s2["sigma_sweep"] == s["sigma_sweep"]


def test_link_trade_points_in_parallel_equal_the_serial_run(shell, tmp_path):
    import dyncrb.link_trade as lt

    sc = shell[0].with_time(duration_s=300.0)
    kw = {"sigmas_m": (0.5, 2.0), "fractions": (0.5,), "terminal_counts": (4,),
          "clock_planes": 2, "progress": False}
    one = lt.run_link_trade(sc, tmp_path / "one", **kw)
    two = lt.run_link_trade(sc, tmp_path / "two", workers=3, **kw)
    for key in ("sigma_sweep", "duty_cycle", "clock_modes", "clock_modes_info"):
        assert two[key] == one[key], key
    strip = [{k: v for k, v in r.items() if k != "s"} for r in one["presets"]]
    assert [{k: v for k, v in r.items() if k != "s"} for r in two["presets"]] == strip
    assert len(list((tmp_path / "two" / "points").glob("*.json"))) == len(
        list((tmp_path / "one" / "points").glob("*.json")))
    with pytest.raises(ParameterError, match=r"workers = 0"):
        lt.run_link_trade(sc, tmp_path / "bad", workers=0, **kw)


def test_cli_link_trade_bad_terminal(tmp_path, capsys):
    from dyncrb.cli import main

    assert main(["study", "link-trade", "--out", str(tmp_path), "--quick",
                 "--terminal", "x:1"]) == 2
    err = capsys.readouterr().err
    assert "NAME:B_HZ:T_S:F_HZ:SNR" in err
    assert "Traceback" not in err
