"""``cobot train --bc-episodes N``: start PPO from a behaviour-cloned actor.

The scripted baseline of the task (the same one ``cobot evaluate`` scores)
flies ``N`` seeded episodes in the *training* configuration; its actions are
recorded next to the observations every robot saw. The PPO actor's mean
(``mlp_extractor.policy_net`` + ``action_net``) is then fitted to them by
mean-squared error on the ``VecNormalize``-normalised observations, whose
statistics are set from the same data. PPO fine-tunes from there on the
task's own reward. The critic is not pre-trained. What was done (episodes,
samples, the scripted success during collection, the fit error before and
after) goes into the manifest, so a reader knows the learned policy started
from imitation.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from baselines.common.seeds import DEMONSTRATION_SEED

#: Correlation time (s) of the ``noise`` that :func:`collect` adds to the flown actions, and
#: its duty cycle: on for ``NOISE_ON`` s, then off for ``NOISE_OFF`` s (the scripted policy
#: recovers and can meet the tolerances and hold times that noise would never let it meet).
NOISE_TAU, NOISE_ON, NOISE_OFF = 0.5, 1.5, 3.0


def collect(task: str, env_config: dict[str, Any], episodes: int, seed: int = DEMONSTRATION_SEED,
            actor: Any = None, variant: str | None = None, bar: Any = None,
            noise: float = 0.0) -> tuple[np.ndarray, np.ndarray, float]:
    """Observations, scripted actions (clipped to [-1, 1]) and the success rate of the
    policy that flew, over ``episodes`` seeded episodes of ``task`` under ``env_config``.

    Args:
        actor: ``None``: the scripted policy flies (behaviour cloning). Otherwise a policy
            with SB3's ``predict`` flies and the scripted one only labels the states it
            visits (DAgger): the data then covers the learner's own mistakes.
        variant: The scripted variant (e.g. ``decentralised`` for transport); None = default.
        bar: A tqdm bar advanced by one per episode (None: no progress shown).
        noise: Stationary standard deviation of an Ornstein-Uhlenbeck disturbance
            (correlation time :data:`NOISE_TAU`, one per robot and action component,
            seeded by the episode, on in bursts: :data:`NOISE_ON`, :data:`NOISE_OFF`)
            added to the *flown* action, never to the label
            (DART-style: the scripted policy is recorded correcting off-course states
            that it would not visit on its own). 0 = off.
    """
    if noise < 0.0:
        raise ValueError(f"collect: noise must be >= 0, got {noise}")
    from agents.policies.registry import make_scripted
    from cobot_envs import registry

    env = registry.parallel_env(task, **env_config)
    expert = make_scripted(task, env, variant)
    obs_rows: list[np.ndarray] = []
    act_rows: list[np.ndarray] = []
    wins = 0
    hz = env.task.config.control_hz
    decay = float(np.exp(-1.0 / (NOISE_TAU * hz)))
    period, burst = int(round((NOISE_ON + NOISE_OFF) * hz)), int(round(NOISE_ON * hz))
    for ep in range(episodes):
        obs, _ = env.reset(seed=seed + ep)
        expert.reset()  # per-episode memory (phases, held loads) starts afresh
        rng = np.random.default_rng(seed + ep)
        drift = {a: np.zeros(env.action_space(a).shape) for a in env.possible_agents}
        infos: dict[str, Any] = {}
        step = 0
        while env.agents:
            label, _ = expert.predict(obs)
            for agent in env.agents:
                obs_rows.append(np.asarray(obs[agent], dtype=np.float64))
                act_rows.append(np.clip(np.asarray(label[agent], dtype=np.float64), -1.0, 1.0))
            act = label if actor is None else actor.predict(obs)[0]
            if noise > 0.0 and step % period < burst:
                for agent in env.agents:
                    drift[agent] = decay * drift[agent] + noise * np.sqrt(1.0 - decay ** 2) * \
                        rng.standard_normal(drift[agent].shape)
                act = {a: np.clip(act[a] + drift[a], -1.0, 1.0) for a in env.agents}
            step += 1
            obs, _, _, _, step_infos = env.step(act)
            infos.update(step_infos)
        wins += int(any(bool(i.get("success")) for i in infos.values()))
        if bar is not None:
            bar.update(1)
            bar.set_postfix(success=f"{wins}/{ep + 1}")
    env.close()
    return np.array(obs_rows), np.array(act_rows), wins / max(episodes, 1)


class ModelActor:
    """SB3 PPO ``model``'s deterministic actor on raw observations (normalised with
    ``vec_normalize``'s statistics), with ``predict`` over an agent dict."""

    def __init__(self, model: Any, vec_normalize: Any) -> None:
        self.model, self.vec_normalize = model, vec_normalize

    def predict(self, observation: dict[str, np.ndarray]) -> tuple[dict[str, np.ndarray], None]:
        """Mean actions of every agent."""
        agents = list(observation)
        x = self.vec_normalize.normalize_obs(np.array([observation[a] for a in agents]))
        act, _ = self.model.predict(x, deterministic=True)
        return dict(zip(agents, act, strict=True)), None


def dagger(model: Any, vec_normalize: Any, task: str, env_config: dict[str, Any],
           episodes: int, iterations: int, epochs: int = 30, seed: int = 0,
           variant: str | None = None, weighting: str = "uniform",
           noise: float = 0.0) -> dict[str, Any]:
    """Behaviour cloning on ``episodes`` scripted episodes, then ``iterations`` DAgger
    rounds of ``episodes`` learner episodes labelled by the scripted policy, refitting
    on everything gathered after each. ``weighting`` is passed to :func:`clone`, ``noise``
    to :func:`collect` for the scripted episodes.
    Returns the record for the manifest. A tqdm bar counts the episodes flown (scripted,
    then learner) and names the phase."""
    from tqdm import tqdm

    bar = tqdm(total=episodes * (1 + iterations), desc=f"imitate {task}: scripted demos",
               unit="ep")
    obs, act, scripted = collect(task, env_config, episodes, variant=variant, bar=bar,
                                 noise=noise)
    bar.set_description(f"imitate {task}: fit")
    record: dict[str, Any] = {"episodes": episodes, "variant": variant, "weighting": weighting,
                              **({"noise": noise} if noise else {}),
                              "scripted_success": scripted, "bc_samples": int(obs.shape[0]),
                              **clone(model, vec_normalize, obs, act, epochs=epochs, seed=seed,
                                      weighting=weighting)}
    rounds = []
    for k in range(iterations):
        bar.set_description(f"imitate {task}: DAgger {k + 1}/{iterations}")
        o, a, learner = collect(task, env_config, episodes, seed=DEMONSTRATION_SEED + (k + 1) * episodes,
                                actor=ModelActor(model, vec_normalize), variant=variant, bar=bar)
        obs, act = np.concatenate([obs, o]), np.concatenate([act, a])
        bar.set_description(f"imitate {task}: fit {k + 1}/{iterations}")
        fit = clone(model, vec_normalize, obs, act, epochs=epochs, seed=seed + k + 1,
                    weighting=weighting)
        rounds.append({"learner_success": learner, "samples": int(obs.shape[0]), **fit})
    bar.close()
    record["samples"] = int(obs.shape[0])  # with the DAgger rounds' data
    record["dagger"] = rounds
    return record


#: Ways :func:`clone` weights its samples.
WEIGHTINGS = ("uniform", "precision")

#: ``precision`` weighting: samples weigh ``1 / (rms(action) + PRECISION_FLOOR)``.
PRECISION_FLOOR = 0.05


def sample_weights(actions: np.ndarray, weighting: str = "uniform") -> np.ndarray:
    """Per-sample loss weights (mean 1) for :func:`clone`.

    ``uniform``: all 1. ``precision``: ``1 / (rms(a) + PRECISION_FLOOR)``, so the small
    corrective actions of the last centimetres before a goal (where a shared imitation
    learner tends to settle short) weigh up to ``1 / PRECISION_FLOOR`` times more than
    the saturated actions of the transit, whose errors matter less."""
    if weighting not in WEIGHTINGS:
        raise ValueError(f"behaviour-cloning weighting must be one of {WEIGHTINGS}, "
                         f"got {weighting!r}")
    if weighting == "uniform":
        return np.ones(actions.shape[0])
    w = 1.0 / (np.sqrt((np.asarray(actions) ** 2).mean(axis=1)) + PRECISION_FLOOR)
    return w / w.mean()  # type: ignore[no-any-return]


def clone(model: Any, vec_normalize: Any, observations: np.ndarray, actions: np.ndarray,
          epochs: int = 30, batch_size: int = 256, learning_rate: float = 1e-3,
          seed: int = 0, weighting: str = "uniform") -> dict[str, float]:
    """Fit the PPO actor mean of ``model`` to ``actions`` by a mean-squared error weighted
    per sample by :func:`sample_weights`; returns the (unweighted) MSE before and after
    on the whole data set. Sets ``vec_normalize``'s observation statistics from the data."""
    import torch as th

    if observations.shape[0] != actions.shape[0] or observations.shape[0] == 0:
        raise ValueError(f"behaviour cloning needs matching, non-empty data; got "
                         f"{observations.shape[0]} observations and {actions.shape[0]} actions")
    wt = th.as_tensor(sample_weights(actions, weighting), dtype=th.float32)[:, None]
    rms = vec_normalize.obs_rms
    rms.mean = observations.mean(axis=0)
    rms.var = observations.var(axis=0)
    rms.count = float(observations.shape[0])
    xt = th.as_tensor(vec_normalize.normalize_obs(observations), dtype=th.float32)
    yt = th.as_tensor(actions, dtype=th.float32)
    policy = model.policy
    params = list(policy.mlp_extractor.policy_net.parameters()) + \
        list(policy.action_net.parameters())

    def mean_action(batch: th.Tensor) -> th.Tensor:
        return policy.action_net(policy.mlp_extractor.forward_actor(batch))

    before, after = fit_mean(mean_action, params, xt, yt, wt, epochs, batch_size, learning_rate,
                             th.Generator().manual_seed(seed))
    return {"mse_before": before, "mse_after": after}


def fit_mean(mean_action: Any, params: list[Any], xt: Any, yt: Any, wt: Any, epochs: int,
             batch_size: int, learning_rate: float, gen: Any) -> tuple[float, float]:
    """Adam on ``params`` for the per-sample weighted MSE (weights ``wt``, (n, 1)) of
    ``mean_action(xt)`` to ``yt``, ``epochs`` passes of minibatches shuffled by the torch
    generator ``gen``; returns the unweighted MSE of the clipped mean before and after."""
    import torch as th

    def mse() -> float:
        with th.no_grad():
            return float(((mean_action(xt).clamp(-1, 1) - yt) ** 2).mean())

    before = mse()
    opt = th.optim.Adam(params, lr=learning_rate)
    n = xt.shape[0]
    for _ in range(epochs):
        order = th.randperm(n, generator=gen)
        for start in range(0, n, batch_size):
            idx = order[start:start + batch_size]
            loss = (wt[idx] * (mean_action(xt[idx]) - yt[idx]) ** 2).mean()
            opt.zero_grad()
            loss.backward()
            opt.step()
    return before, mse()
