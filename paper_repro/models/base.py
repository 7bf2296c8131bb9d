"""The base of the kit's networks: a functional ``keras.Model`` whose config is its constructor arguments.

This is keras-hub's ``Backbone`` pattern. ``Functional.get_config`` describes the layer graph, which the
constructors do not take, so :meth:`PaperModel.get_config` starts from the name and trainable flag and
every subclass chains to it, adding its own arguments; ``from_config`` calls the constructor, which
rebuilds the graph. ``keras.models.load_model`` then needs only the registered class names. Like keras-hub's
backbones, the constructors take Keras' standard ``dtype`` argument (a policy name or ``DTypePolicy``) and give
it to every layer.
"""

from __future__ import annotations

import keras

from paper_repro.config.schema import DTYPE_POLICIES
from paper_repro.config.schema import INFERENCE_POLICIES as INFERENCE_POLICIES  # re-exported
from paper_repro.errors import ModelError

# DTYPE_POLICIES: model.dtype_policy's choices. INFERENCE_POLICIES: policies for prediction only
# (predict.dtype_policy): the trained weights cast once into a paper_repro.models.inference.InferenceNetwork of that
# dtype (variables in bfloat16, not float32 cast per call). Both the config schema's Literal types.


def resolve_dtype(dtype: str | keras.DTypePolicy | None) -> str:
    """The policy name of Keras' standard ``dtype`` argument (a name, a ``DTypePolicy``, or None for Keras' global
    policy), checked against :data:`DTYPE_POLICIES`."""
    name = keras.config.dtype_policy().name if dtype is None else getattr(dtype, "name", dtype)
    if name not in DTYPE_POLICIES:
        raise ModelError(f"dtype must be one of {', '.join(DTYPE_POLICIES)}. Received: dtype={name!r}")
    return str(name)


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
        config = dict(config)
        if "dtype_policy" in config:  # models saved before the kit took Keras' standard dtype argument
            config["dtype"] = config.pop("dtype_policy")
        return cls(**config)
