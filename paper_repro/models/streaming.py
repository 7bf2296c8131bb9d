"""Streaming odometry: one frame pair per call through an :class:`~paper_repro.models.InferenceNetwork`, the pose
LSTM's state carried from pair to pair (what a robot at 10 Hz runs)."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
import tensorflow as tf

from paper_repro.errors import ModelError
from paper_repro.models.inference import InferenceNetwork

__all__ = ["StreamingOdometry"]


class StreamingOdometry:
    """One frame pair per call, the pose LSTM state carried from the previous pair (what a robot at 10 Hz runs).

    Args:
        network: an :class:`InferenceNetwork`.
        batch_size: independent streams run together (1 for a robot).
        reset_every: reset the state to zeros every ``reset_every`` pairs; ``None`` carries it for ever.
        pipelined: run pair ``t``'s encoders and pair ``t - 1``'s pose LSTM in one call
            (:meth:`InferenceNetwork.pipelined_step_function`). A call then returns the pose of the pair before
            (``None`` on the first call after :meth:`flush`), one frame later (100 ms at 10 Hz); :meth:`flush`
            returns the last one. The poses are those of the plain stream.

    What a stream equals:

    - the first ``T`` poses after a reset are exactly :meth:`InferenceNetwork.windowed` (and the Keras model)
      on those ``T`` pairs;
    - with ``reset_every = train.window`` a stream over a segment equals :func:`paper_repro.predict.predict`'s
      windows on every pair except the segment's last, partial window (prediction moves that window back to
      end on the segment's last pair and runs it again from zeros; a live stream cannot know where the segment
      ends). :func:`paper_repro.predict.stream_relative` replays prediction's windows exactly, state reset at
      each window's first pair;
    - with ``reset_every = None`` the state runs on over the whole sequence: a different function from the one
      the network was trained on (windows of ``train.window`` pairs from a zero state).
    """

    def __init__(
        self,
        network: InferenceNetwork,
        *,
        batch_size: int = 1,
        reset_every: int | None = None,
        pipelined: bool = False,
    ):
        if reset_every is not None and (isinstance(reset_every, bool) or not isinstance(reset_every, int)):
            raise ModelError(f"reset_every must be a positive integer or None. Received: {reset_every!r}")
        if reset_every is not None and reset_every < 1:
            raise ModelError(f"reset_every must be a positive integer or None. Received: {reset_every!r}")
        self.network = network
        self.batch_size = batch_size
        self.reset_every = reset_every
        self.pipelined = bool(pipelined)
        self._pending: tuple[tuple[tf.Tensor, ...], bool] | None = None  # pipelined: a pair's input, fresh start
        self.state = network.initial_state(batch_size)
        self.pairs_since_reset = 0
        self._fresh = True

    def reset(self) -> None:
        """Start the next pair from the zero state (a new segment). A pair still pending (pipelined) keeps the
        state of the segment it belongs to."""
        self._fresh = True

    def _starts_fresh(self) -> bool:
        """Whether the pair now arriving starts from the zero state (a reset, or ``reset_every`` pairs since one)."""
        if self.reset_every is not None and self.pairs_since_reset == self.reset_every:
            self._fresh = True
        fresh, self._fresh = self._fresh, False
        self.pairs_since_reset = 1 if fresh else self.pairs_since_reset + 1
        return fresh

    def _state_for(self, fresh: bool) -> tuple[tf.Tensor, ...]:
        return self.network.initial_state(self.batch_size) if fresh else self.state

    def __call__(self, pair: Mapping[str, Any]) -> np.ndarray | None:
        """The pose ``(B, 6)`` of one frame pair ``{name: (B, ...)}`` (pipelined: of the pair before, or
        ``None`` when there is none); the state moves on one pair."""
        fresh = self._starts_fresh()
        if not self.pipelined:
            pose, self.state = self.network.step(pair, self._state_for(fresh))
            return pose.numpy()
        if self._pending is None:
            self._pending = (self.network.pending(pair), fresh)
            return None
        pending, pending_fresh = self._pending
        pose, next_pending, self.state = self.network.pipelined_step(pair, pending, self._state_for(pending_fresh))
        self._pending = (next_pending, fresh)
        return pose.numpy()

    def flush(self) -> np.ndarray | None:
        """Pipelined: the pose of the pair still pending (``None`` if there is none, and always when not
        pipelined, where no pair waits)."""
        if self._pending is None:
            return None
        pending, fresh = self._pending
        pose, self.state = self.network.pending_pose(pending, self._state_for(fresh))
        self._pending = None
        return pose.numpy()
