"""Where a learner comes from and where it is kept: fresh, a checkpoint, or an earlier run's MCAP log.

A checkpoint (``learner_checkpoint.npz``) holds Q, its version, the
arbitration generator's state and the update history, so a learner restored
from it continues bitwise (:meth:`~turbswim_ros.core.learner.Learner.restore`).
An MCAP log holds the Q matrices a run logged but no generator state: a
learner resumed from a log takes the Q, version and step logged at or before a
simulation time and draws its arbitration from the run seed like a fresh
learner (``docs/replay.md``). Errors are :class:`~turbswim_ros.core.params.ParameterError`
naming the parameter (``resume``, ``resume_time``), raised before a run starts.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from ..core.learner import Learner, UpdateHistory
from ..core.params import ParameterError

__all__ = ["CHECKPOINT_NAME", "ResumedLearner", "is_mcap", "learner_for_run", "save_checkpoint"]

CHECKPOINT_NAME = "learner_checkpoint.npz"


@dataclass
class ResumedLearner:
    """A learner for a run, and what to tell the user about where it came from."""

    learner: Learner
    notes: list[str] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)


def is_mcap(path: str | os.PathLike[str]) -> bool:
    """True when ``path`` is a file starting with the MCAP magic bytes (else: a checkpoint)."""
    from .mcap_read import MAGIC

    try:
        with open(path, "rb") as handle:
            return handle.read(len(MAGIC)) == MAGIC
    except OSError:
        return False


def learner_for_run(shape: tuple[int, int], learning: Mapping[str, Any], rng: np.random.Generator,
                    resume: str = "", resume_time: float = math.inf) -> ResumedLearner:
    """The learner a run starts from: fresh (``resume`` empty), a checkpoint, or an MCAP log's Q.

    ``shape`` is (states, actions) of the run's state space, ``learning`` its
    given learning parameters, ``rng`` the arbitration generator of a fresh
    learner (also used by one resumed from a log).
    """
    if resume and not Path(resume).is_file():
        raise ParameterError(f"parameter 'resume' = {resume!r} is invalid: no such checkpoint or MCAP file")
    from_log = bool(resume) and is_mcap(resume)
    if resume_time != math.inf and not from_log:
        raise ParameterError(f"parameter 'resume_time' = {resume_time!r} is invalid: it applies only "
                             "with resume:=<an MCAP log>")
    if from_log:
        return _from_log(shape, learning, rng, resume, resume_time)
    if resume:
        try:
            learner = Learner.restore(resume, params=learning)
        except ParameterError:
            raise
        except Exception as exc:          # a damaged, empty or foreign file: say which and why
            raise ParameterError(f"parameter 'resume' = {resume!r} is invalid: not a readable learner "
                                 f"checkpoint ({type(exc).__name__}: {exc})") from None
        _check_shape(resume, learner.q.shape, shape)
        notes = [f"resumed from checkpoint {resume}: Q version {learner.version}"]
        now = learner.params.as_dict()
        changed = {k: (v, now[k]) for k, v in learner.checkpoint_params.items() if now.get(k) != v}
        if changed:                       # e.g. a frozen policy: this run's values are used
            notes.append("learning parameters of this run differ from the checkpoint's: " + ", ".join(
                f"{k} {old!r} -> {new!r}" for k, (old, new) in changed.items()))
        return ResumedLearner(learner, notes)
    return ResumedLearner(Learner(shape[0], shape[1], learning, rng=rng))


def _check_shape(path: str, got: tuple[int, ...], want: tuple[int, int]) -> None:
    if tuple(got) != tuple(want):
        raise ParameterError(f"parameter 'resume' = {path!r} is invalid: its Q is {tuple(got)}, this "
                             f"state space needs {tuple(want)}")


def _from_log(shape: tuple[int, int], learning: Mapping[str, Any], rng: np.random.Generator,
              path: str, resume_time: float) -> ResumedLearner:
    from .mcap_read import McapError
    from .q_from_log import q_at_time

    try:
        recorded = q_at_time(path, None if math.isinf(resume_time) else resume_time)
    except McapError as exc:
        raise ParameterError(f"parameter 'resume' = {path!r} is invalid: {exc}") from None
    except ValueError as exc:
        raise ParameterError(f"parameter 'resume_time' = {resume_time!r} is invalid: {exc}") from None
    _check_shape(path, recorded.q.shape, shape)
    learner = Learner(shape[0], shape[1], learning, rng=rng)
    learner.resume_from(recorded.q, recorded.version)
    learner.history = UpdateHistory()
    learner.history.snapshot(recorded.version, recorded.step, recorded.q)
    out = ResumedLearner(learner, [f"resumed from {path} at t = {recorded.time:.9g} s (resume_time "
                                   f"{resume_time:g}): Q version {recorded.version}, step "
                                   f"{recorded.step}; {recorded.recovery}"])
    if not recorded.complete:
        out.warnings.append(f"{path} is damaged: Q taken from its readable part ({recorded.recovery})")
    out.warnings.append("a log holds no arbitration generator state: arbitration is seeded from "
                        "run.seed like a fresh learner's, not continued from the earlier run")
    return out


def save_checkpoint(learner: Learner, folder: Path) -> Path:
    """Write ``folder/learner_checkpoint.npz`` atomically (a temporary file renamed over it)."""
    final_path = folder / CHECKPOINT_NAME
    temporary = folder / ("." + CHECKPOINT_NAME)
    try:
        learner.checkpoint(temporary)
        os.replace(temporary, final_path)
    finally:
        if temporary.exists():
            temporary.unlink()
    return final_path
