"""A Gymnasium environment for learning-based control studies: the flexible aircraft (Flexible,
in-process) in JSBSim's moderate turbulence, driven through the additive surface commands.

    import gymnasium
    import flexbridge.gym  # registers flexbridge/FlexibleJet-v0
    env = gymnasium.make("flexbridge/FlexibleJet-v0", conf="conf3", task="gust-hold")
    obs, info = env.reset(seed=0)
    obs, reward, terminated, truncated, info = env.step(env.action_space.sample())

`gymnasium.make("flexbridge.gym:flexbridge/FlexibleJet-v0", ...)` imports this module itself.
Needs gymnasium (`pip install ./bridge[gym]`); the rest of flexbridge does not.
"""

import math
import os
from typing import Any, Dict, List, Optional, Sequence, Tuple

import gymnasium
import numpy as np
from gymnasium import spaces

from . import fdm as _fdm
from .aircraft import SURFACES
from .client import DaemonError
from .conversions import FT_M
from .errors import BridgeError
from .fdm import CRUISE_IC, load_fdm
from .flexible import Flexible

ENV_ID = "flexbridge/FlexibleJet-v0"
TASKS = ("gust-hold",)

# Moderate turbulence as scripts/confN_turbulence.xml sets it (src/jsbsim/scripts.rs), the seed
# first: setting simulation/randomseed reseeds the executive's generator the Milspec model draws on.
RANDOMSEED = "simulation/randomseed"
TURBULENCE = (("atmosphere/turb-type", 3.0),  # Milspec: MIL-F-8785C Dryden
              ("atmosphere/turbulence/milspec/windspeed_at_20ft_AGL-fps", 50.0),
              ("atmosphere/turbulence/milspec/severity", 4.0))  # moderate

RIGID_NAMES = ("dV_m_s", "alpha_rad", "beta_rad", "p_rad_s", "q_rad_s", "r_rad_s", "phi_rad",
               "dtheta_rad", "dh_m")
# The sane envelope, |value| below these: the observation space's bounds. Hands-off in moderate
# turbulence stays far inside (conf3: |alpha| < 2 deg, |phi| < 7 deg, |eta_i| < 7, |eta_dot_i| < 10);
# past them the aircraft is upset, or the wing beyond about its limit load (|eta| 10 is
# watch.DEFAULT_ETA_BOUND, some 2.7 times conf3's 1-g bending, 12 times conf1's).
RIGID_LIMITS = (50.0, math.radians(15.0), math.radians(15.0), 1.0, 0.5, 0.5, math.radians(60.0),
                math.radians(30.0), 1000.0)
ETA_LIMIT = 10.0
ETA_DOT_LIMIT = 200.0  # 1/s; bang-bang 20 deg commands reach 80 on conf3


def repository_root() -> str:
    """The flexsim repository this package sits in (the parent of bridge/), JSBSim's root."""
    return os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def known_confs(root: str) -> List[str]:
    """The configurations under root/aircraft the bridge can fly: those with their JSBSim file,
    their cruise initial condition and their flexsim data (not the real-time -rt variants)."""
    aircraft = os.path.join(root, "aircraft")
    return sorted(name for name in os.listdir(aircraft)
                  if all(os.path.isfile(os.path.join(aircraft, name, f))
                         for f in (f"{name}.xml", f"{CRUISE_IC}.xml", "flex-model.toml")))


class FlexibleJetEnv(gymnasium.Env):
    """flexsim's flexible aircraft (`conf`, at `level`) flown from its coupled trim at the
    paper's cruise condition through moderate turbulence (JSBSim's Milspec Dryden model, wind
    50 ft/s at 20 ft, severity 4, as scripts/confN_turbulence.xml), the agent adding surface
    commands.

    Task "gust-hold": hold the trim through the gusts while keeping the first wing bending
    mode's excursion (eta1's RMS about its trim, what a gust-load alleviation study lowers) small,
    with little control.

    Each `reset(seed=...)` builds a fresh JSBSim executive at aircraft/<conf>/cruise.xml, a
    Flexible (in-process core), runs the coupled trim in calm air, then turns the turbulence on
    with simulation/randomseed drawn from `np_random` (`info["randomseed"]`): one seed, the same
    gusts, the same episode bit for bit. It then flies one frame, whose reply holds the flexible
    state at the trim.

    Observation (float64, 9 + 2n, n the modes: 8 for conf1, 9 for conf2 and conf3), all at one
    instant, the time of the step's last frame (`info["time_s"]`): the airspeed's deviation from
    the trim (m/s), alpha, beta (rad), the body rates p, q, r (rad/s), phi, theta's deviation
    from the trim (rad), the altitude's deviation from the trim (m), eta_1..n, eta_dot_1..n (1/s).
    The bounds are the sane envelope (RIGID_LIMITS, ETA_LIMIT, ETA_DOT_LIMIT).

    Action: Box(-1, 1, (8,)), times `max_command_rad`, into fcs/<s>-cmd-rad for s in
    aircraft.SURFACES (dei deo: inner, outer elevator; dasi daso: inner, outer symmetric
    aileron; daai daao: inner, outer anti-symmetric aileron; drl dru: lower, upper rudder; the
    paper's signs, docs/conventions.md), the commands that pass through the actuators (lag,
    rate limit, +-20 deg) and add to the pilot's surfaces; clipped to [-1, 1], held for
    `action_every` JSBSim frames (120 Hz: 12 frames, a 10 Hz agent).

    Reward of a step, minus a weighted sum of squares:

        -( W_Q q^2 + W_THETA dtheta^2 + W_P p^2 + W_PHI phi^2 + W_H dh^2
           + W_ETA mean_k ((eta1_k - eta1*) / eta1*)^2 + W_U sum_i a_i^2 )

    with q, dtheta, p, phi, dh from the step's observation, eta1_k the first mode's amplitude at
    each of the step's frames (`info["eta1_frames"]`), eta1* its trim value (`info["eta1_trim"]`;
    the term is 0 at the rigid level, which has no flexible state), a the clipped action. Each
    weight is 1 / (the term's RMS hands-off in this turbulence, rounded), so with zero action
    each term is of order 1 (its mean over 20 s 0.2 to 2 on conf1-3; h's 0.5 to 5, the altitude
    drifting 2 to 7 m RMS): q 0.015 rad/s, theta 0.008 rad, p 0.03 rad/s, phi 0.05 rad, h 3 m,
    and eta1's excursion 0.2 of its 1-g value (conf1 0.15, conf3 1.1 in amplitude). W_U makes full
    deflection of all eight surfaces cost 1. `info["reward_terms"]` holds the seven terms.

    `terminated` when the observation leaves its space (the envelope: |alpha| or |beta| > 15 deg,
    |phi| > 60 deg, |eta_i| > 10, ...), is not finite, or the core or JSBSim fails
    (`info["error"]`); the observation returned is then clipped to the space (the last one
    before a failure), and the reward loses TERMINATION_COST for this and every step the episode
    had left: more than flying them hands-off would cost, so that crashing never pays for itself. `truncated` after `episode_s` of flight.
    `info`: time_s, eta1 (at time_s), loads (the five incremental loads at time_s, N and N m).
    """

    metadata = {"render_modes": []}

    W_Q = 1.0 / 0.015 ** 2
    W_THETA = 1.0 / 0.008 ** 2
    W_P = 1.0 / 0.03 ** 2
    W_PHI = 1.0 / 0.05 ** 2
    W_H = 1.0 / 3.0 ** 2
    W_ETA = 1.0 / 0.2 ** 2
    W_U = 1.0 / len(SURFACES)
    # Per step ended early: far more than a hands-off step costs (4 to 8).
    TERMINATION_COST = 100.0

    def __init__(self, conf: str = "conf3", task: str = "gust-hold", level: str = "dynamic",
                 root: Optional[str] = None, episode_s: float = 20.0, action_every: int = 12,
                 max_command_rad: float = math.radians(5.0), render_mode: Optional[str] = None) -> None:
        """`conf`: confN under root/aircraft. `task`: one of TASKS. `level`: "rigid",
        "quasi-static" or "dynamic". `root`: JSBSim's root, the folder holding aircraft/ (default
        the repository this package is in). `episode_s`: the flight time of an episode.
        `action_every`: JSBSim frames an action is held. `max_command_rad`: the command of an
        action of 1."""
        super().__init__()
        if task not in TASKS:
            raise BridgeError(f"task {task!r}: expected one of {', '.join(TASKS)}")
        if render_mode is not None:
            raise BridgeError(f"render_mode {render_mode!r}: FlexibleJetEnv renders nothing; give none")
        root = repository_root() if root is None else os.path.abspath(os.fspath(root))
        if not os.path.isdir(os.path.join(root, "aircraft")):
            raise BridgeError(f"no aircraft/ under {root}: give root= the flexsim repository (the "
                              f"folder holding aircraft/ and scripts/, `flexsim gen-aircraft` writes them)")
        confs = known_confs(root)
        if conf not in confs:
            raise BridgeError(f"conf {conf!r}: no such aircraft under {root}/aircraft; expected one of "
                              f"{', '.join(confs) or 'none (run `flexsim gen-aircraft`)'}")
        if not (isinstance(action_every, int) and action_every >= 1):
            raise BridgeError(f"action_every {action_every!r}: give a whole number of frames, at least 1")
        if not (math.isfinite(max_command_rad) and max_command_rad > 0):
            raise BridgeError(f"max_command_rad {max_command_rad!r}: give a command in rad above 0")
        if not (math.isfinite(episode_s) and episode_s > 0):
            raise BridgeError(f"episode_s {episode_s!r}: give a flight time in seconds above 0")
        self.conf, self.task, self.level, self.root = conf, task, level, root
        self.episode_s, self.action_every, self.max_command_rad = episode_s, action_every, max_command_rad
        self.render_mode = None
        # The spaces need the number of modes: a session opened (no trim) and closed tells it,
        # and checks the level before any episode.
        probe = Flexible(load_fdm(root, None, conf), conf, level, eta_bound=None)
        self.n_modes = probe.n_modes
        self.frame_s = probe.fdm.get_delta_t()
        probe.close()
        self.max_steps = max(1, math.ceil(episode_s / (action_every * self.frame_s) - 1e-9))
        high = np.array(RIGID_LIMITS + (ETA_LIMIT,) * self.n_modes + (ETA_DOT_LIMIT,) * self.n_modes)
        self.observation_space = spaces.Box(-high, high, dtype=np.float64)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(len(SURFACES),), dtype=np.float64)
        self._flex: Optional[Flexible] = None
        self._ended = True
        self._steps = 0
        self._trim = (0.0, 0.0, 0.0)  # vt (m/s), theta (rad), h (m)
        self._eta1_trim = 0.0
        self._obs = np.zeros(self.observation_space.shape)

    def reset(self, *, seed: Optional[int] = None,
              options: Optional[Dict[str, Any]] = None) -> Tuple[np.ndarray, Dict[str, Any]]:
        """A new episode from the coupled trim (see the class); `options` takes none."""
        super().reset(seed=seed)
        if options:
            raise BridgeError(f"reset options {sorted(options)}: FlexibleJetEnv takes none")
        self._close_flex()
        self._ended = True  # until this episode is ready: a failed reset leaves nothing to step
        randomseed = int(self.np_random.integers(0, 2 ** 31 - 1))
        fdm = load_fdm(self.root, None, self.conf)
        flex = Flexible(fdm, self.conf, self.level, eta_bound=None)  # the envelope ends episodes
        self._flex = flex
        flex.trim()
        plane = flex.plane
        self._trim = (plane.vt.get_double_value() * FT_M, plane.theta.get_double_value(),
                      plane.h.get_double_value() * FT_M)
        fdm[RANDOMSEED] = randomseed
        for name, value in TURBULENCE:
            fdm[name] = value
        rigid, time_s = self._rigid()
        flex.run()
        self._eta1_trim = flex.eta[0]
        self._obs = self._observation(rigid)
        self._steps, self._ended = 0, False
        info = self._info(time_s)
        info["randomseed"] = randomseed
        return self._obs.copy(), info

    def step(self, action: Sequence[float]) -> Tuple[np.ndarray, float, bool, bool, Dict[str, Any]]:
        """Holds `action` for `action_every` frames; (observation, reward, terminated, truncated,
        info) as the class says."""
        if self._ended:
            raise BridgeError("the episode has ended (or never began): call reset() first")
        a = np.asarray(action, dtype=np.float64)
        if a.shape != self.action_space.shape or not np.all(np.isfinite(a)):
            raise BridgeError(f"action {action!r}: give {len(SURFACES)} finite numbers in [-1, 1] "
                              f"({' '.join(SURFACES)})")
        a = np.clip(a, -1.0, 1.0)
        self._steps += 1
        flex = self._flex
        n = self.action_every
        eta1 = np.empty(n)
        try:
            flex.plane.set_commands((a * self.max_command_rad).tolist())
            for k in range(n):
                if k == n - 1:  # the state at the time of the frame's reply, as the eta in it
                    rigid, time_s = self._rigid()
                flex.run()
                eta1[k] = flex.eta[0]
            obs = self._observation(rigid)
        except (BridgeError, DaemonError, _fdm.jsbsim.BaseError) as e:
            self._ended = True
            info = {"time_s": self._flex.fdm.get_sim_time(), "error": str(e)}
            return self._obs.copy(), -self._termination_cost(), True, False, info
        terms = self._reward_terms(obs, eta1, a)
        reward = -math.fsum(terms.values())
        terminated = not self.observation_space.contains(obs)
        if terminated:
            obs = np.clip(np.nan_to_num(obs), self.observation_space.low, self.observation_space.high)
            reward = reward - self._termination_cost() if math.isfinite(reward) else -self._termination_cost()
        truncated = not terminated and self._steps >= self.max_steps
        self._ended = terminated or truncated
        self._obs = obs
        info = self._info(time_s)
        info.update(eta1_frames=eta1, reward_terms=terms)
        return obs.copy(), reward, terminated, truncated, info

    def close(self) -> None:
        """Ends the episode's session. Idempotent."""
        self._close_flex()
        self._ended = True

    def _termination_cost(self) -> float:
        return self.TERMINATION_COST * (self.max_steps - self._steps + 1)

    def _reward_terms(self, obs: np.ndarray, eta1: np.ndarray, a: np.ndarray) -> Dict[str, float]:
        _, _, _, p, q, _, phi, dtheta, dh = obs[:len(RIGID_NAMES)].tolist()
        trim = self._eta1_trim  # 0 at the rigid level: no term
        eta_ms = float(np.mean(((eta1 - trim) / trim) ** 2)) if trim != 0 else 0.0
        return {"q": self.W_Q * q * q, "theta": self.W_THETA * dtheta * dtheta, "p": self.W_P * p * p,
                "phi": self.W_PHI * phi * phi, "h": self.W_H * dh * dh, "eta1": self.W_ETA * eta_ms,
                "action": self.W_U * float(np.dot(a, a))}

    def _rigid(self) -> Tuple[List[float], float]:
        """The rigid part of the observation now, and the time (s)."""
        plane = self._flex.plane
        v0, theta0, h0 = self._trim
        g = lambda node: node.get_double_value()
        return ([g(plane.vt) * FT_M - v0, g(plane.alpha), g(plane.beta), g(plane.p), g(plane.q),
                 g(plane.r), g(plane.phi), g(plane.theta) - theta0, g(plane.h) * FT_M - h0],
                g(plane.time))

    def _observation(self, rigid: List[float]) -> np.ndarray:
        flex = self._flex
        return np.array(rigid + list(flex.eta) + list(flex.eta_dot), dtype=np.float64)

    def _info(self, time_s: float) -> Dict[str, Any]:
        flex = self._flex
        return {"time_s": time_s, "eta1": flex.eta[0], "eta1_trim": self._eta1_trim,
                "loads": flex.loads._asdict()}

    def _close_flex(self) -> None:
        flex, self._flex = self._flex, None
        if flex is not None:
            try:
                flex.close()
            except (BridgeError, DaemonError):
                pass  # a session a failure ended: nothing of it is needed any more


if ENV_ID not in gymnasium.registry:  # a reload would warn of an override
    gymnasium.register(id=ENV_ID, entry_point="flexbridge.gym:FlexibleJetEnv")
