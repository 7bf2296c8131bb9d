"""The base of the kit's networks: a functional ``keras.Model`` whose config is its constructor arguments.

This is keras-hub's ``Backbone`` pattern. ``Functional.get_config`` describes the layer graph, which the
constructors do not take, so :meth:`PaperModel.get_config` starts from the name and trainable flag and
every subclass chains to it, adding its own arguments; ``from_config`` calls the constructor, which
rebuilds the graph. ``keras.models.load_model`` then needs only the registered class names.
"""

from __future__ import annotations

import keras

from paper_repro.errors import ModelError

DTYPE_POLICIES: tuple[str, ...] = ("float32", "mixed_bfloat16", "mixed_float16")
# Policies for prediction only (predict.dtype_policy): the trained weights cast once into a
# paper_repro.models.inference.InferenceNetwork of that dtype (variables in bfloat16, not float32 cast per call).
INFERENCE_POLICIES: tuple[str, ...] = ("bfloat16",)


def check_dtype_policy(dtype_policy: str) -> str:
    if dtype_policy not in DTYPE_POLICIES:
        raise ModelError(f"dtype_policy must be one of {', '.join(DTYPE_POLICIES)}. Received: {dtype_policy!r}")
    return dtype_policy


def check_positive_int(value: object, name: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise ModelError(f"{name} must be a positive integer. Received: {name}={value!r}")
    return value


class PaperModel(keras.Model):
    """A functional model rebuilt from its constructor arguments (see the module docstring)."""

    def get_config(self) -> dict:
        # Not Functional.get_config (a layer graph the constructors cannot take); subclasses chain to this.
        return {"name": self.name, "trainable": self.trainable}

    @classmethod
    def from_config(cls, config: dict):
        return cls(**config)
