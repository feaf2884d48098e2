"""Learned policies shipped as safetensors weights plus a JSON manifest.

The actor of a stable-baselines3 PPO ``MlpPolicy`` (tanh MLP, Gaussian head)
or SAC ``MlpPolicy`` (ReLU MLP, tanh-squashed Gaussian head) and the
observation statistics of ``VecNormalize`` are exported by
:func:`export_sb3` to ``<name>.safetensors`` (tensors only: no pickle, a
malicious file cannot run code) and ``<name>.json`` (how it was made). At
evaluation time :class:`LearnedPolicy` runs the actor in numpy, so scoring a
learned policy needs neither torch nor stable-baselines3.

Tensor names: ``pi.<k>.weight`` / ``pi.<k>.bias`` for the hidden layers in
order, ``action.weight`` / ``action.bias`` for the mean head, ``obs_mean``
and ``obs_var`` for the normaliser (optional). A phase-conditioned actor
(manifest ``"arch": "phase_experts"``, see :data:`ARCHS`) stores one such MLP
per phase under ``expert.<i>.`` and shares the normaliser. The manifest's ``activation``
(``tanh`` or ``relu``, default ``tanh``) and ``squash`` (``true``: the mean goes
through ``tanh``, as SAC's does) say how to run them.

Reproducibility: each dense layer is :func:`dense`, a compiled fixed-order loop
(float64, one accumulator per output summed over the inputs in index order, then the
bias; no fast-math, so no reassociation or fused multiply-add), not ``x @ w.T``:
BLAS picks its kernel by CPU (``OPENBLAS_CORETYPE``) and splits sums by thread
count, which changed the learned rows' digits between machines. A rollout of a
learned policy is then bitwise the same for any BLAS thread count or kernel choice
(``tests/policies/test_learned_weights.py`` checks it in subprocesses). ``tanh``
comes from the C library's ``tanh`` in the same kernel (not numpy's SIMD-dispatched
one); two machines agree bitwise when their libm's ``tanh`` does.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
from numba import njit

from cobot_envs import atomic

WEIGHTS_DIR = Path(__file__).parent / "weights"


#: Actor architectures a manifest's ``arch`` may name: one MLP (default), or one MLP per
#: phase (``expert.<i>.`` tensors) picked by the argmax of the observation columns
#: ``gate.start:gate.stop`` (the phase one-hot): :mod:`baselines.train.phase_experts`.
ARCHS = ("mlp", "phase_experts")

def normalise_observations(x: np.ndarray, mean: np.ndarray, var: np.ndarray,
                           clip: float) -> np.ndarray:
    """The exported actors' input normalisation (SB3 ``VecNormalize``'s): standardised by
    the stored mean and variance, clipped to ``[-clip, clip]``."""
    return np.clip((x - mean) / np.sqrt(var + 1e-8), -clip, clip)


#: Hidden-layer activations of the exported actors, as :func:`dense`'s ``activation`` code.
ACTIVATIONS: dict[str, int] = {"identity": 0, "tanh": 1, "relu": 2}


@njit(cache=True)
def dense(x: np.ndarray, w: np.ndarray, b: np.ndarray, activation: int) -> np.ndarray:
    """``act(x @ w.T + b)`` for rows ``x`` (n, in), ``w`` (out, in), ``b`` (out,), in a fixed
    order: ``sum_k x[i, k] * w[j, k]`` accumulated over ``k = 0, 1, ...``, then ``+ b[j]``,
    then the activation (0 identity, 1 tanh, 2 relu). Bitwise independent of BLAS."""
    n, m = x.shape[0], w.shape[0]
    out = np.empty((n, m))
    for i in range(n):
        for j in range(m):
            acc = 0.0
            for k in range(w.shape[1]):
                acc += x[i, k] * w[j, k]
            v = acc + b[j]
            if activation == 1:
                v = math.tanh(v)
            elif activation == 2:
                v = max(v, 0.0)
            out[i, j] = v
    return out


class WeightsError(ValueError):
    """A weights or manifest file is missing, corrupt or does not match its task."""


def _load_tensors(path: Path) -> dict[str, np.ndarray]:
    try:
        from safetensors.numpy import load_file
    except ImportError as exc:  # pragma: no cover - safetensors is a core dependency
        raise WeightsError("loading learned weights needs the 'safetensors' package") from exc
    if not path.is_file():
        raise WeightsError(f"weights file {path} does not exist")
    try:
        return dict(load_file(str(path)))
    except Exception as exc:  # noqa: BLE001 - any parse failure is a corrupt file
        raise WeightsError(f"weights file {path} is not a valid safetensors file "
                           f"(pickled or corrupt payloads are refused): {exc}") from None


class LearnedPolicy:
    """Numpy inference of an exported PPO actor, with SB3's ``predict`` signature.

    Args:
        weights: Path of the ``.safetensors`` file; the manifest is the ``.json``
            beside it.
        observation_dim: Expected observation size (checked against the file).
        action_dim: Expected action size (checked against the file).
    """

    def __init__(self, weights: str | Path, observation_dim: int | None = None,
                 action_dim: int | None = None) -> None:
        self.path = Path(weights)
        tensors = _load_tensors(self.path)
        manifest_path = self.path.with_suffix(".json")
        try:
            self.manifest: dict[str, Any] = json.loads(manifest_path.read_text())
        except FileNotFoundError:
            raise WeightsError(f"manifest {manifest_path} for weights {self.path} is missing") from None
        except json.JSONDecodeError as exc:
            raise WeightsError(f"manifest {manifest_path} is not valid JSON: {exc}") from None
        arch = self.manifest.get("arch", "mlp")
        if arch not in ARCHS:
            raise WeightsError(f"manifest of {self.path}: arch must be one of {list(ARCHS)}, "
                               f"got {arch!r}")
        #: ``None`` for one MLP; else the observation columns whose argmax picks the expert
        self.gate: tuple[int, int] | None = None
        if arch == "mlp":
            self.experts = [self._mlp(tensors, "")]
        else:
            gate = self.manifest.get("gate", {})
            try:
                start, stop = int(gate["start"]), int(gate["stop"])
            except (KeyError, TypeError, ValueError):
                raise WeightsError(f"manifest of {self.path}: arch 'phase_experts' needs "
                                   f"gate.start and gate.stop (the phase one-hot columns), got "
                                   f"{gate!r}") from None
            self.experts = [self._mlp(tensors, f"expert.{i}.") for i in range(stop - start)]
            if stop - start < 1 or f"expert.{stop - start}.action.weight" in tensors:
                raise WeightsError(f"weights file {self.path}: the gate has {stop - start} "
                                   f"columns, the file another number of experts")
            self.gate = (start, stop)
        self.layers, self.head = self.experts[0]
        self.obs_mean = tensors.get("obs_mean")
        self.obs_var = tensors.get("obs_var")
        self.clip_obs = float(self.manifest.get("clip_obs", 10.0))
        activation = self.manifest.get("activation", "tanh")
        if activation not in ("tanh", "relu"):
            raise WeightsError(f"manifest of {self.path}: activation must be one of "
                               f"['relu', 'tanh'], got {activation!r}")
        self._act = ACTIVATIONS[activation]
        self.squash = bool(self.manifest.get("squash", False))
        shapes = set()
        for layers, head in self.experts:
            dims = [w.shape for w, _ in layers] + [head[0].shape]
            for (out_a, _), (_, in_b) in zip(dims[:-1], dims[1:]):
                if out_a != in_b:
                    raise WeightsError(f"weights file {self.path}: layer shapes {dims} do not chain")
            shapes.add((int(dims[0][1]), int(head[0].shape[0])))
        if len(shapes) != 1:
            raise WeightsError(f"weights file {self.path}: the experts' (input, output) sizes "
                               f"differ: {sorted(shapes)}")
        self.observation_dim, self.action_dim = shapes.pop()
        if self.gate is not None and self.gate[1] > self.observation_dim:
            raise WeightsError(f"weights file {self.path}: gate columns {self.gate} lie outside "
                               f"the observation (size {self.observation_dim})")
        for name, want, got in (("observation", observation_dim, self.observation_dim),
                                ("action", action_dim, self.action_dim)):
            if want is not None and want != got:
                raise WeightsError(f"weights file {self.path} expects {name} size {got}, the "
                                   f"environment has {want} (trained on another task config?)")

    def _mlp(self, tensors: dict[str, np.ndarray], prefix: str
             ) -> tuple[list[tuple[np.ndarray, np.ndarray]], tuple[np.ndarray, np.ndarray]]:
        """The hidden layers and action head stored under ``prefix``."""
        layers: list[tuple[np.ndarray, np.ndarray]] = []
        k = 0
        while f"{prefix}pi.{k}.weight" in tensors:
            layers.append((np.ascontiguousarray(tensors[f"{prefix}pi.{k}.weight"], np.float64),
                           np.ascontiguousarray(tensors[f"{prefix}pi.{k}.bias"], np.float64)))
            k += 1
        if f"{prefix}action.weight" not in tensors or f"{prefix}action.bias" not in tensors:
            raise WeightsError(f"weights file {self.path} has no action head {prefix}action "
                               f"(tensors: {sorted(tensors)})")
        return layers, (np.ascontiguousarray(tensors[f"{prefix}action.weight"], np.float64),
                        np.ascontiguousarray(tensors[f"{prefix}action.bias"], np.float64))

    def _mean(self, rows: np.ndarray, expert: int) -> np.ndarray:
        """The action mean of one expert for normalised ``rows`` (n, observation_dim)."""
        layers, head = self.experts[expert]
        for w, b in layers:
            rows = dense(rows, w, b, self._act)
        return dense(rows, head[0], head[1], ACTIVATIONS["tanh" if self.squash else "identity"])

    def _forward(self, obs: np.ndarray) -> np.ndarray:
        x = np.asarray(obs, dtype=np.float64)
        if x.shape[-1] != self.observation_dim:
            raise ValueError(f"observation has size {x.shape[-1]}, policy {self.path.name} "
                             f"expects {self.observation_dim}")
        if self.obs_mean is not None and self.obs_var is not None:
            x = normalise_observations(x, self.obs_mean, self.obs_var, self.clip_obs)
        rows = np.ascontiguousarray(x.reshape(-1, self.observation_dim))
        if self.gate is None:
            mean = self._mean(rows, 0)
        else:  # each row through the expert its (raw) phase one-hot names
            raw = np.asarray(obs, dtype=np.float64).reshape(-1, self.observation_dim)
            pick = np.argmax(raw[:, self.gate[0]:self.gate[1]], axis=1)
            mean = np.empty((rows.shape[0], self.action_dim))
            for e in np.unique(pick):
                mean[pick == e] = self._mean(np.ascontiguousarray(rows[pick == e]), int(e))
        mean = mean.reshape(*x.shape[:-1], self.action_dim)
        return mean if self.squash else np.clip(mean, -1.0, 1.0)

    def predict(self, observation: Any, state: Any = None, episode_start: Any = None,
                deterministic: bool = True) -> tuple[Any, Any]:
        """Mean action (deterministic) for one observation, a batch, or a dict of agents."""
        del episode_start, deterministic  # the exported actor is always its mean
        if isinstance(observation, dict):
            return {a: self._forward(o).astype(np.float32) for a, o in observation.items()}, state
        return self._forward(observation).astype(np.float32), state


def shipped_weights(name: str) -> Path:
    """Path of the weights shipped as ``name`` (may not exist).

    Names are ``cobot evaluate`` rows: ``navigation-1`` (one robot), ``navigation``
    (the 4-robot row), ``approach``, ... (a task name is its main row's name).
    """
    return WEIGHTS_DIR / f"{name}.safetensors"


def export_sb3(model: Any, path: str | Path, manifest: dict[str, Any],
               vec_normalize: Any = None) -> Path:
    """Write an SB3 PPO or SAC actor (and VecNormalize statistics) as safetensors + manifest,
    each written atomically (:mod:`cobot_envs.atomic`).

    A centralised-critic policy (:class:`baselines.train.central_critic.CentralCriticPolicy`)
    is exported as its decentralised actor: the first ``actor_dim`` inputs only."""
    from safetensors.numpy import save_file

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    policy = model.policy
    tensors: dict[str, np.ndarray] = {}
    if hasattr(policy, "actor"):  # SAC: ReLU latent_pi, mu head, tanh squashing
        hidden, head = policy.actor.latent_pi, policy.actor.mu
        manifest = {**manifest, "activation": "relu", "squash": True}
    else:  # PPO: tanh policy_net, action_net head, clipped Gaussian mean
        hidden, head = policy.mlp_extractor.policy_net, policy.action_net
        manifest = {**manifest, "activation": "tanh", "squash": False}
    linear = [m for m in hidden if hasattr(m, "weight")]
    # a centralised-critic policy's actor reads only the first actor_dim inputs
    keep = getattr(policy, "actor_dim", None)
    for k, layer in enumerate(linear):
        weight = layer.weight.detach().cpu().numpy().astype(np.float32)
        tensors[f"pi.{k}.weight"] = weight[:, :keep] if k == 0 and keep else weight
        tensors[f"pi.{k}.bias"] = layer.bias.detach().cpu().numpy().astype(np.float32)
    tensors["action.weight"] = head.weight.detach().cpu().numpy().astype(np.float32)
    tensors["action.bias"] = head.bias.detach().cpu().numpy().astype(np.float32)
    if vec_normalize is not None and getattr(vec_normalize, "norm_obs", False):
        tensors["obs_mean"] = vec_normalize.obs_rms.mean[:keep].astype(np.float64)
        tensors["obs_var"] = vec_normalize.obs_rms.var[:keep].astype(np.float64)
        manifest = {**manifest, "clip_obs": float(vec_normalize.clip_obs)}
    # each file atomically, the weights first: a kill between the two leaves new weights
    # beside the previous export's manifest, never a torn file
    with atomic.atomic_path(path) as tmp:
        save_file({k: np.ascontiguousarray(v) for k, v in tensors.items()}, str(tmp))
    atomic.write_json(path.with_suffix(".json"), manifest, indent=2)
    return path
