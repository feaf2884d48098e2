"""Checkpoints of ``cobot train`` that ``--resume`` reads without unpickling anything.

A checkpoint is ``checkpoints/model_<steps>_steps.zip`` (SB3's archive) next to
``vecnormalize_<steps>_steps.safetensors`` (observation and return statistics)
and ``vecnormalize_<steps>_steps.json`` (clip ranges, gamma, flags), each written
atomically (:mod:`cobot_envs.atomic`), the archive last: an archive on disk means a whole
checkpoint. ``--resume`` takes the newest checkpoint whose files read back whole
(:func:`latest_checkpoint`; an unreadable one, e.g. cut by a kill under older code, is
named on stderr and skipped). On resume the
model is built afresh from the run's config and only its tensors are read from the
archive (``set_parameters``: torch's ``weights_only`` loader, which refuses code),
never the archive's cloudpickled ``data`` entry; the statistics come from the
safetensors file. A run directory that holds a pickled normaliser
(``vecnormalize_*.pkl``, what SB3's ``VecNormalize.save`` writes) is refused: a
crafted pickle would run code when loaded.
"""

from __future__ import annotations

import json
import re
import sys
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from cobot_envs import atomic


class UnsafeCheckpoint(ValueError):
    """A checkpoint that would have to be unpickled, or whose tensors cannot be read safely."""


#: Members every SB3 checkpoint archive holds (``model.save``).
SB3_MEMBERS: tuple[str, ...] = ("data", "policy.pth")


def zip_damage(path: Path, members: tuple[str, ...]) -> str | None:
    """Why the zip archive ``path`` (an SB3 checkpoint, a ``torch.save`` file) cannot be read
    back whole: not a zip, a member failing its CRC, or one of ``members`` (a name, or the
    last part of one: ``data.pkl`` matches ``archive/data.pkl``) missing; None when whole.

    The members matter: an archive cut in half can still open as a zip, namely the archive
    nested in it (SB3's ``policy.pth`` is itself a zip), with the outer archive's members
    gone."""
    try:
        with zipfile.ZipFile(path) as archive:
            bad = archive.testzip()
            names = archive.namelist()
    except (OSError, zipfile.BadZipFile, EOFError) as exc:
        return f"{type(exc).__name__}: {exc}"
    if bad is not None:
        return f"member {bad} fails its CRC check"
    missing = [m for m in members if not any(n == m or n.endswith("/" + m) for n in names)]
    return f"no member {', '.join(missing)} (a cut archive)" if missing else None


def checkpoint_damage(run: Path, steps: int) -> str | None:
    """Why ``run``'s checkpoint at ``steps`` is not whole (archive or normaliser unreadable,
    normaliser missing); None when it is. A pickled normaliser is not damage: loading refuses
    it (:func:`load_normaliser`)."""
    ck = run / "checkpoints"
    why = zip_damage(ck / f"model_{steps}_steps.zip", SB3_MEMBERS)
    if why is not None:
        return why
    stem = ck / f"vecnormalize_{steps}_steps"
    if stem.with_suffix(".pkl").exists():
        return None
    try:
        from safetensors.numpy import load_file

        load_file(str(stem.with_suffix(".safetensors")))
        json.loads(stem.with_suffix(".json").read_text())
    except Exception as exc:  # noqa: BLE001 - missing or unparsable: not a whole checkpoint
        return f"normaliser {stem.name}: {type(exc).__name__}: {exc}"
    return None


def latest_checkpoint(run: Path, skipped: list[str] | None = None) -> tuple[Path, int] | None:
    """The newest whole ``model_<steps>_steps.zip`` of ``run`` and its step count (None if
    none); each newer one that is not whole is named in one line on stderr, skipped and
    its name appended to ``skipped``."""
    found = []
    for p in (run / "checkpoints").glob("model_*_steps.zip"):
        m = re.fullmatch(r"model_(\d+)_steps", p.stem)
        if m:
            found.append((int(m.group(1)), p))
    for steps, p in sorted(found, reverse=True):
        why = checkpoint_damage(run, steps)
        if why is None:
            return p, steps
        print(f"--resume: skipping checkpoint {p} (unreadable: {why})", file=sys.stderr)
        if skipped is not None:
            skipped.append(p.name)
    return None


def save_normaliser(vec_normalize: Any, stem: Path) -> None:
    """Write ``vec_normalize``'s statistics to ``<stem>.safetensors`` and ``<stem>.json``."""
    from safetensors.numpy import save_file

    tensors = {}
    for name in ("obs_rms", "ret_rms"):
        rms = getattr(vec_normalize, name)
        tensors[f"{name}.mean"] = np.ascontiguousarray(rms.mean, dtype=np.float64).reshape(-1)
        tensors[f"{name}.var"] = np.ascontiguousarray(rms.var, dtype=np.float64).reshape(-1)
        tensors[f"{name}.count"] = np.array([rms.count], dtype=np.float64)
    with atomic.atomic_path(stem.with_suffix(".safetensors")) as tmp:
        save_file(tensors, str(tmp))
    meta = {k: (bool(v) if isinstance(v, bool) else float(v)) for k, v in (
        ("norm_obs", vec_normalize.norm_obs), ("norm_reward", vec_normalize.norm_reward),
        ("clip_obs", vec_normalize.clip_obs), ("clip_reward", vec_normalize.clip_reward),
        ("gamma", vec_normalize.gamma), ("epsilon", vec_normalize.epsilon))}
    atomic.write_json(stem.with_suffix(".json"), meta, indent=2)


def load_normaliser(venv: Any, stem: Path) -> Any:
    """A ``VecNormalize`` around ``venv`` with the statistics saved at ``stem`` (no pickle).

    Raises:
        UnsafeCheckpoint: only a pickled ``<stem>.pkl`` is there, or the files are unreadable.
    """
    from safetensors.numpy import load_file
    from stable_baselines3.common.vec_env import VecNormalize

    tensors_path, meta_path = stem.with_suffix(".safetensors"), stem.with_suffix(".json")
    if not tensors_path.is_file() or not meta_path.is_file():
        pickled = stem.with_suffix(".pkl")
        what = f"only a pickled normaliser {pickled.name} (refused: unpickling runs code)" \
            if pickled.exists() else "no normaliser"
        raise UnsafeCheckpoint(f"checkpoint {stem.parent}: {what}; --resume needs "
                               f"{tensors_path.name} and {meta_path.name}")
    try:
        tensors = load_file(str(tensors_path))
        meta = json.loads(meta_path.read_text())
    except Exception as exc:  # noqa: BLE001 - any parse failure is a corrupt checkpoint
        raise UnsafeCheckpoint(f"normaliser {tensors_path} is unreadable: {exc}") from None
    vec = VecNormalize(venv, norm_obs=bool(meta["norm_obs"]), norm_reward=bool(meta["norm_reward"]),
                       clip_obs=meta["clip_obs"], clip_reward=meta["clip_reward"],
                       gamma=meta["gamma"], epsilon=meta["epsilon"])
    for name in ("obs_rms", "ret_rms"):
        rms = getattr(vec, name)
        shape = np.shape(rms.mean)
        rms.mean = tensors[f"{name}.mean"].reshape(shape).copy()
        rms.var = tensors[f"{name}.var"].reshape(shape).copy()
        rms.count = float(tensors[f"{name}.count"][0])
    return vec


def save_checkpoint(model: Any, run: Path) -> Path:
    """Save normaliser statistics and model as ``checkpoints/*_<steps>_steps``, atomically,
    the model archive last (its presence marks a whole checkpoint)."""
    ck = run / "checkpoints"
    ck.mkdir(parents=True, exist_ok=True)
    env = model.get_env()
    if env is not None and hasattr(env, "obs_rms"):
        save_normaliser(env, ck / f"vecnormalize_{model.num_timesteps}_steps")
    path = ck / f"model_{model.num_timesteps}_steps.zip"
    with atomic.atomic_path(path) as tmp:
        model.save(tmp)
    return path


def load_parameters(model: Any, path: Path, steps: int) -> None:
    """Load the tensors (policy, optimisers, entropy coefficient) of checkpoint ``path`` into
    ``model``, built afresh with the run's config, and set its step count; nothing is unpickled
    (torch's ``weights_only`` loader).

    Raises:
        UnsafeCheckpoint: the archive's tensors cannot be read by the safe loader.
    """
    from stable_baselines3.common.save_util import load_from_zip_file, recursive_setattr

    try:
        model.set_parameters(str(path), exact_match=True, device="cpu")
        _, _, variables = load_from_zip_file(str(path), device="cpu", load_data=False)
    except Exception as exc:  # noqa: BLE001 - a refused or corrupt archive
        raise UnsafeCheckpoint(f"checkpoint {path} cannot be loaded safely (tensors only, no "
                               f"pickled objects): {type(exc).__name__}: {exc}") from None
    for name, value in (variables or {}).items():
        recursive_setattr(model, f"{name}.data", value.data)
    model.num_timesteps = steps
