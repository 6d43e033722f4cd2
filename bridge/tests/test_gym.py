"""The Gymnasium environment (flexbridge.gym): Gymnasium's own checker, seeded determinism, the
documented reward recomputed, what it flies against a plain Flexible loop, its errors, its
registration."""

import math
import warnings

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from conftest import ROOT
from flexbridge import BridgeError, Flexible
from flexbridge.aircraft import SURFACES
from flexbridge.conversions import FT_M
from flexbridge.fdm import load_fdm
from flexbridge.gym import ENV_ID, TURBULENCE, FlexibleJetEnv

# 2 s: 20 agent steps of 12 frames, enough for the gusts to move the aircraft, quick to fly.
SHORT_S = 2.0


def actions(seed: int, n: int) -> list:
    return list(np.random.default_rng(seed).uniform(-1.0, 1.0, size=(n, len(SURFACES))))


def fly(env: FlexibleJetEnv, seed: int, acts: list) -> list:
    """(observation, reward, terminated, truncated) of each step from reset(seed=seed)."""
    obs, _ = env.reset(seed=seed)
    out = [(obs, None, False, False)]
    for a in acts:
        obs, reward, terminated, truncated, _ = env.step(a)
        out.append((obs, reward, terminated, truncated))
    return out


def test_gymnasium_checker_passes_without_warnings():
    env = gymnasium.make(ENV_ID, conf="conf3", task="gust-hold", episode_s=SHORT_S)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped)
    env.close()
    assert [str(w.message) for w in caught] == []


def test_a_seed_gives_the_same_episode_bit_for_bit_another_seed_other_gusts():
    a = FlexibleJetEnv(conf="conf3", episode_s=SHORT_S)
    b = FlexibleJetEnv(conf="conf3", episode_s=SHORT_S)
    acts = actions(1, a.max_steps)
    assert a.max_steps == 20
    # Stepped in turn: each executive's gusts are its own, not a generator the two share.
    a.reset(seed=7)
    b.reset(seed=7)
    for k, act in enumerate(acts):
        sa, sb = a.step(act), b.step(act)
        assert np.array_equal(sa[0], sb[0]) and sa[1:4] == sb[1:4], f"step {k + 1}"
        assert sa[3] == (k + 1 == a.max_steps)  # truncated after episode_s, not before
        assert not sa[2]
    assert sa[4]["time_s"] == pytest.approx(SHORT_S)
    # The same env reset to the seed again flies the episode again; another seed other gusts
    # from the same trim.
    again = fly(a, 7, acts[:5])
    first = fly(b, 7, acts[:5])
    other = fly(b, 8, acts[:5])
    for (x, rx, *dx), (y, ry, *dy) in zip(again, first):
        assert np.array_equal(x, y) and rx == ry and dx == dy
    assert np.array_equal(other[0][0], first[0][0])
    assert not np.array_equal(other[5][0], first[5][0])
    assert other[5][1] != first[5][1]
    a.close()
    b.close()


def test_the_reward_is_the_documented_sum_of_squares():
    env = FlexibleJetEnv(conf="conf3", episode_s=SHORT_S)
    obs0, info = env.reset(seed=3)
    eta1_trim = obs0[9]
    assert info["eta1"] == eta1_trim == info["eta1_trim"] and abs(eta1_trim) > 1  # conf3's -3.76
    acts = actions(2, 6)
    acts[2] = np.array([1.5, -2.0, 0.3, 0.0, 0.0, 0.0, 0.0, 0.0])  # clipped before use and cost
    for a in acts:
        obs, reward, terminated, truncated, info = env.step(a)
        assert not terminated and not truncated
        eta1 = info["eta1_frames"]
        assert len(eta1) == env.action_every and eta1[-1] == info["eta1"] == obs[9]
        _, _, _, p, q, _, phi, dtheta, dh = obs[:9]
        u = np.clip(a, -1.0, 1.0)
        cost = (env.W_Q * q ** 2 + env.W_THETA * dtheta ** 2 + env.W_P * p ** 2 + env.W_PHI * phi ** 2
                + env.W_H * dh ** 2 + env.W_ETA * np.mean(((eta1 - eta1_trim) / eta1_trim) ** 2)
                + env.W_U * np.sum(u ** 2))
        assert reward == pytest.approx(-cost, rel=1e-12, abs=0)
        assert sum(info["reward_terms"].values()) == pytest.approx(-reward, rel=1e-12)
    assert set(info["loads"]) == {"dL", "dY", "dRoll", "dM", "dN"}
    env.close()


def test_the_env_flies_what_a_flexible_loop_flies():
    """The documented episode, built by hand: the trim, the turbulence at the env's JSBSim seed,
    one frame, then each action held 12 frames; the observation is the state at the time of
    the step's last frame, with the flexible state of that frame's reply."""
    env = FlexibleJetEnv(conf="conf2", episode_s=SHORT_S)
    obs, info = env.reset(seed=11)
    acts = actions(4, 3)
    steps = [env.step(a) for a in acts]
    env.close()
    fdm = load_fdm(ROOT, None, "conf2")
    with Flexible(fdm, "conf2") as flex:
        flex.trim()
        v0, theta0 = fdm["velocities/vt-fps"] * FT_M, fdm["attitude/theta-rad"]
        h0 = fdm["position/h-sl-ft"] * FT_M
        fdm["simulation/randomseed"] = info["randomseed"]
        for name, value in TURBULENCE:
            fdm[name] = value
        flex.run()
        assert flex.eta == tuple(obs[9:9 + flex.n_modes])
        for a, (obs, _, _, _, info) in zip(acts, steps):
            for s, c in zip(SURFACES, a):
                fdm[f"fcs/{s}-cmd-rad"] = c * math.radians(5.0)
            eta1 = []
            for k in range(12):
                if k == 11:
                    rigid = [fdm["velocities/vt-fps"] * FT_M - v0, fdm["aero/alpha-rad"],
                             fdm["aero/beta-rad"], fdm["velocities/p-rad_sec"],
                             fdm["velocities/q-rad_sec"], fdm["velocities/r-rad_sec"],
                             fdm["attitude/phi-rad"], fdm["attitude/theta-rad"] - theta0,
                             fdm["position/h-sl-ft"] * FT_M - h0]
                    time_s = fdm.get_sim_time()
                flex.run()
                eta1.append(flex.eta[0])
            assert list(obs) == rigid + list(flex.eta) + list(flex.eta_dot)
            assert list(info["eta1_frames"]) == eta1 and info["time_s"] == time_s
            assert info["loads"] == flex.loads._asdict()


def test_leaving_the_envelope_terminates_and_costs_the_steps_left():
    env = FlexibleJetEnv(conf="conf3", episode_s=SHORT_S, max_command_rad=math.radians(20.0))
    env.reset(seed=0)
    roll = np.array([0.0, 0.0, 0.0, 0.0, 1.0, 1.0, 0.0, 0.0])  # full anti-symmetric ailerons
    for k in range(1, env.max_steps + 1):
        obs, reward, terminated, truncated, _ = env.step(roll)
        if terminated:
            break
    assert terminated and not truncated, "a full roll command for 2 s stayed inside 60 deg of bank"
    assert obs in env.observation_space and abs(obs[6]) == pytest.approx(math.radians(60.0))
    assert reward <= -env.TERMINATION_COST * (env.max_steps - k + 1)
    with pytest.raises(BridgeError, match="reset"):
        env.step(roll)
    env.close()
    env.close()  # idempotent


def test_unknown_task_conf_or_root_is_a_clear_error(tmp_path):
    with pytest.raises(BridgeError, match="task 'hover'.*gust-hold"):
        FlexibleJetEnv(task="hover")
    with pytest.raises(BridgeError, match="conf 'conf9'.*conf1, conf2, conf3"):
        FlexibleJetEnv(conf="conf9")
    with pytest.raises(BridgeError, match="no aircraft/ under .*give root="):
        FlexibleJetEnv(root=str(tmp_path))
    with pytest.raises(BridgeError, match="call reset"):
        FlexibleJetEnv(conf="conf1").step(np.zeros(len(SURFACES)))


def test_gymnasium_make_builds_it_by_its_id():
    env = gymnasium.make(ENV_ID, conf="conf1", task="gust-hold", episode_s=SHORT_S)
    assert isinstance(env.unwrapped, FlexibleJetEnv) and env.unwrapped.n_modes == 8
    obs, _ = env.reset(seed=0)
    assert obs.shape == (9 + 2 * 8,) and obs in env.observation_space
    obs, reward, terminated, truncated, _ = env.step(np.zeros(len(SURFACES)))
    assert obs in env.observation_space and math.isfinite(reward) and not terminated
    env.close()
    # The module-import form imports flexbridge.gym itself (here it is imported already).
    env = gymnasium.make("flexbridge.gym:" + ENV_ID, conf="conf1")
    assert env.unwrapped.conf == "conf1"
    env.close()
