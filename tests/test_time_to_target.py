"""benchmarks/time_to_target.py's milestones (also what benchmarks/sweep_piece.py reports per
piece), on hand-made snapshot results."""

import importlib.util
import os

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def test_snapshot_milestones_by_hand():
    # four snapshots: standing, evaluated before the backward command existed (4 results: it
    # counts for no backward milestone and breaks none of the others); walking backward only;
    # walking forward too, v̂_x = 1.0 12 % off and a fall backward; tracking all four forward
    spec = importlib.util.spec_from_file_location("ttt", os.path.join(REPO, "benchmarks", "time_to_target.py"))
    ttt = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(ttt)
    assert ttt.SPEEDS == (0.5, 1.0, 1.5, 2.0) and ttt.BACKWARD_VX == -1.0

    def snap(t, vx, fell=()):
        cmds = ttt.SPEEDS + (ttt.BACKWARD_VX,)
        res = [{"command_vx": c, "mean_vx": v, "error": abs(v - c) / abs(c), "fell": i in fell}
               for i, (c, v) in enumerate(zip(cmds, vx))]
        forward = res[:len(ttt.SPEEDS)]
        return {"wall_s": t, "env_steps": 10 * t, "results": res,
                "tracks": all(r["error"] <= 0.1 and not r["fell"] for r in forward)}

    old = snap(1.0, [0.0, 0.0, 0.0, 0.0])
    snaps = [old, snap(2.0, [0.0, 0.0, 0.0, 0.0, -0.97]), snap(3.0, [0.5, 1.12, 1.5, 2.0, -1.0], fell=(4,)),
             snap(4.0, [0.5, 1.05, 1.5, 2.0, -1.0])]
    assert len(old["results"]) == 4
    m = ttt.milestones(snaps, [{"normalizer/obs_max_std": 1.5, "normalizer/critic_max_std": 2.0}])
    assert m["leaves_standing"] == {"wall_s": 3.0, "env_steps": 30.0}  # |v_x| > 0.3 at v̂_x = 1
    assert m["tracks_backward"] == {"wall_s": 2.0, "env_steps": 20.0}  # -0.97 is within 10 %
    assert m["tracks"] == {"0.5": {"wall_s": 3.0, "env_steps": 30.0}, "1": {"wall_s": 4.0, "env_steps": 40.0},
                           "1.5": {"wall_s": 3.0, "env_steps": 30.0}, "2": {"wall_s": 3.0, "env_steps": 30.0}}
    assert m["tracks_all"] == {"wall_s": 4.0, "env_steps": 40.0}  # a backward fall does not count against it
    assert m["normalizer_obs_max_std_max"] == 1.5 and m["normalizer_critic_max_std_max"] == 2.0
