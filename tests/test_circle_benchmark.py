"""benchmarks/circle.py refuses, before anything loads, a directory without a policy and an
output that exists (unless --force), naming the argument; its phases split the turn's records."""

import importlib.util
import os

import numpy as np
import pytest

from egait import eval as ev

_PATH = os.path.join(os.path.dirname(__file__), "..", "benchmarks", "circle.py")
_spec = importlib.util.spec_from_file_location("circle_benchmark", _PATH)
circle = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(circle)


def test_bad_input_is_refused_and_nothing_is_overwritten(tmp_path, capsys):
    pol = tmp_path / "pol"
    pol.mkdir()
    (pol / "policy.npz").write_bytes(b"not read before the checks")
    (tmp_path / "old.json").write_text("mine")
    (tmp_path / "fig.svg").write_text("mine too")
    cases = [
        ([str(tmp_path)], "--json", str(tmp_path / "new.json"), "POLICY_DIR", "holds no policy.npz"),
        ([str(pol)], "--json", str(tmp_path / "old.json"), "--json", "exists: pass --force"),
        ([str(pol), "--figure", str(tmp_path / "fig.png")], "--json", str(tmp_path / "new.json"), "--figure",
         "fig.svg exists: pass --force"),
        ([str(pol)], "--json", str(tmp_path), "--json", "is a directory"),
        ([str(pol), "--starts", "0"], "--json", str(tmp_path / "new.json"), "--starts", "must be a whole number ≥ 1"),
    ]
    for args, flag, out, named, allowed in cases:
        with pytest.raises(SystemExit) as e:
            circle.main(args + [flag, out])
        err = capsys.readouterr().err.strip().splitlines()[-1]
        assert e.value.code == 2 and f"error: argument {named}: " in err and allowed in err, err
    assert (tmp_path / "old.json").read_text() == "mine" and (tmp_path / "fig.svg").read_text() == "mine too"
    assert not (tmp_path / "new.json").exists()


def _result(vx, wz, accumulated=None):
    """A CircleResult of a robot standing `accumulated / T` m off the 2 m circle (T = len(vx))."""
    n = len(vx)
    off = 0.0 if accumulated is None else accumulated / n
    return ev.CircleResult(trajectory=np.repeat([[0.0, -off]], n, 0), heading=np.zeros(n), vx=vx, wz=wz,
                           centre=np.array([0.0, 2.0]), command=(1.0, 0.5), dt=0.02, fell=False)


def test_over_starts_gives_each_start_and_their_spread():
    rs = [_result(np.full(10, v), np.full(10, 0.5), a) for v, a in ((0.9, 3.0), (1.0, 1.0), (0.8, 2.0))]
    s = circle.over_starts(rs)
    assert s["accumulated_error"] == {"each": pytest.approx([3.0, 1.0, 2.0]), "median": pytest.approx(2.0),
                                      "min": pytest.approx(1.0), "max": pytest.approx(3.0)}
    assert s["mean_vx"]["each"] == pytest.approx([0.9, 1.0, 0.8]) and s["fell"] == 0
    # a standing robot traces no circle: no radius, and no spread of none
    assert s["fit_radius_m"] == {"each": [None, None, None]}


def test_phases_split_the_turn_at_one_second():
    # 0.2 m/s and 0.6 rad/s for the first 50 steps (1 s), then 1.0 m/s and 0.45 rad/s for 100
    vx = np.r_[np.full(50, 0.2), np.full(100, 1.0)]
    wz = np.r_[np.full(50, 0.6), np.full(100, 0.45)]
    first, rest = circle.phases(_result(vx, wz))
    assert (first["from_s"], first["to_s"], rest["to_s"]) == (0.0, 1.0, 3.0)
    assert (first["mean_vx"], first["mean_wz"]) == pytest.approx((0.2, 0.6))
    assert (rest["mean_vx"], rest["mean_wz"]) == pytest.approx((1.0, 0.45))
    # a turn shorter than a second is one phase
    assert circle.phases(_result(vx[:20], wz[:20])) == [{"from_s": 0.0, "to_s": 0.4, "mean_vx": pytest.approx(0.2),
                                                         "mean_wz": pytest.approx(0.6)}]


def test_error_vs_centre_offset_of_circles_off_centre():
    # right-radius semicircles about centres δ = 1, 2, 4 cm off (0, 2) along x: e(θ) = δ sin θ to
    # first order, Σe ≈ (2/π)·δ·T (second order: under 1 % at these δ), proportional to δ
    theta = np.arange(314) * np.pi / 313
    rs = []
    for delta in (0.01, 0.02, 0.04):
        traj = np.stack([2.0 * np.sin(theta) + delta, 2.0 - 2.0 * np.cos(theta)], 1)
        rs.append(ev.CircleResult(trajectory=traj, heading=theta, vx=np.ones(314), wz=np.full(314, 0.5),
                                  centre=np.array([0.0, 2.0]), command=(1.0, 0.5), dt=0.02, fell=False))
    out = circle.error_vs_centre_offset(rs + [_result(np.ones(5), np.ones(5))])  # a standing run is left out
    assert out["runs"] == 3 and out["pearson_r"] == pytest.approx(1.0, abs=1e-3)
    assert out["m_step_per_m"] == pytest.approx(2 / np.pi * 314, rel=0.01)
