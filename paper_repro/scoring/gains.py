"""Gain calibration of a trained network's per-pair motion, fitted on validation sequences (a deviation).

A network trained with a squared-error loss shrinks its per-pair estimate toward the mean motion where its input
leaves it unsure (the error budget measures translation gains of 0.3-0.6 and rotation gains of 0.6-1.0 for the
study's networks, REPRODUCE.md section 11). Each pair's error is then partly a bias that repeats from pair to pair,
and a repeated bias adds up along the trajectory. The calibration divides each component of the estimated
per-pair motion ``[tx ty tz r1 r2 r3]`` (camera axes; ``r`` a rotation vector, radians) by its gain, the
least-squares regression of the estimate on the true motion over the validation pairs::

    gain_i = sum(est_i * true_i) / sum(true_i ** 2)

so that the estimate is unbiased on those pairs, at the price of its noise divided by the same gain. A component
whose gain is below ``min_gain`` (a network that barely estimates it, or not at all) is left alone: dividing
would amplify noise more than it removes bias. Fitted on validation pairs only, never on test sequences.

Pure functions here; :mod:`paper_repro.predict.calibrate` runs the networks over the validation sequences and writes
``calibration.json`` beside each model.
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from paper_repro.atomic import sha256_file
from paper_repro.errors import PaperReproError
from paper_repro.geometry import integrate_relative, pose_to_vector, relative_poses, vector_to_pose
from paper_repro.tum.files import Trajectory
from paper_repro.user_files import MODEL_CALIBRATION

CALIBRATION_FILE = MODEL_CALIBRATION  # "calibration.json"
AXES = ("tx", "ty", "tz", "r1", "r2", "r3")
CALIBRATION_VERSION = 1


@dataclasses.dataclass(frozen=True)
class Calibration:
    """The per-component gains a network's per-pair motion is divided by.

    gains: (6,) the divisors, 1.0 where a component is left alone.
    fitted_gains: (6,) the regression gains on the validation pairs, before ``min_gain`` was applied.
    min_gain: components fitted below this keep a divisor of 1.
    pairs: validation pairs fitted on; sequences: their names.
    model_sha256: the network the gains belong to ("" when not recorded).
    """

    gains: tuple[float, ...]
    fitted_gains: tuple[float, ...]
    min_gain: float
    pairs: int
    sequences: tuple[str, ...]
    model_sha256: str = ""

    def to_dict(self) -> dict:
        return {
            "version": CALIBRATION_VERSION,
            "axes": list(AXES),
            "gains": list(self.gains),
            "fitted_gains": list(self.fitted_gains),
            "min_gain": self.min_gain,
            "pairs": self.pairs,
            "sequences": list(self.sequences),
            "model_sha256": self.model_sha256,
        }

    @classmethod
    def from_dict(cls, d: dict, source: str = "calibration") -> Calibration:
        try:
            gains = tuple(float(g) for g in d["gains"])
            fitted = tuple(float(g) for g in d["fitted_gains"])
            sequences = tuple(str(s) for s in d["sequences"])
            out = cls(gains, fitted, float(d["min_gain"]), int(d["pairs"]), sequences, str(d.get("model_sha256", "")))
        except (KeyError, TypeError, ValueError) as e:
            raise PaperReproError(f"{source}: not a calibration record ({type(e).__name__}: {e})") from None
        if len(gains) != 6 or len(fitted) != 6 or not all(np.isfinite(gains)) or min(gains) <= 0:
            raise PaperReproError(f"{source}: expected 6 finite positive gains [tx ty tz r1 r2 r3], got {list(gains)}")
        return out


def fit_gains(est_vectors: np.ndarray, true_vectors: np.ndarray, min_gain: float) -> tuple[np.ndarray, np.ndarray]:
    """(gains, fitted): the per-component divisors and the raw regression gains of ``est`` on ``true``.

    est_vectors, true_vectors: (P, 6) per-pair motions ``[t (m), rotation vector (rad)]``. A component with no
    true motion (all zero) has no gain to fit and keeps 1.
    """
    est, true = np.asarray(est_vectors, dtype=np.float64), np.asarray(true_vectors, dtype=np.float64)
    if est.shape != true.shape or est.ndim != 2 or est.shape[1] != 6 or len(est) == 0:
        raise ValueError(f"expected two (P, 6) arrays with P > 0. Received: {est.shape} and {true.shape}")
    power = np.sum(true**2, axis=0)
    fitted = np.divide(np.sum(est * true, axis=0), power, out=np.ones(6), where=power > 0)
    gains = np.where(fitted >= min_gain, fitted, 1.0)
    return gains, fitted


def calibrate_relative(relative: np.ndarray, gains: Sequence[float] | np.ndarray) -> np.ndarray:
    """(N, 4, 4) per-pair motions with each component of ``[t, rotation vector]`` divided by its gain."""
    if len(relative) == 0:
        return np.zeros((0, 4, 4))
    return vector_to_pose(pose_to_vector(relative) / np.asarray(gains, dtype=np.float64))


def calibrated_trajectory(est: Trajectory, gains: Sequence[float] | np.ndarray) -> Trajectory:
    """``est`` with every per-pair motion calibrated (:func:`calibrate_relative`), chained again from its first
    pose at the same stamps. A held pose (identity motion, as across an image break) stays held."""
    poses = est.poses
    return Trajectory.from_poses(
        est.timestamps_s, integrate_relative(calibrate_relative(relative_poses(poses), gains), poses[0])
    )


def read_calibration(path: str | Path) -> Calibration:
    """A ``calibration.json`` written by :mod:`paper_repro.predict.calibrate`, or a one-line error naming the file."""
    path = Path(path)
    try:
        d = json.loads(path.read_text())
    except FileNotFoundError:
        raise PaperReproError(f"{path}: no such calibration file") from None
    except json.JSONDecodeError as e:
        raise PaperReproError(f"{path}: line {e.lineno}: not JSON ({e.msg})") from None
    if not isinstance(d, dict):
        raise PaperReproError(f"{path}: expected a JSON object with the calibration's gains")
    return Calibration.from_dict(d, str(path))


def calibration_path(model_file: str | Path) -> Path:
    """Where a model's calibration is kept: ``calibration.json`` beside ``model.keras``."""
    return Path(model_file).parent / CALIBRATION_FILE


CALIBRATED_HEADER = "per-pair motion divided by the gains"  # how a calibrated trajectory's header line begins


def read_model_calibration(model_file: str | Path, model_sha256: str, missing: str) -> tuple[Calibration, str]:
    """The calibration beside ``model_file`` and the trajectory header line that names its gains and its file.

    A missing file is a one-line error ending with ``missing`` (how to make one); a calibration fitted for another
    network (another sha256: a stale file) is refused."""
    path = calibration_path(model_file)
    if not path.is_file():
        raise PaperReproError(f"{path}: not found; {missing}")
    calibration = read_calibration(path)
    if calibration.model_sha256 and calibration.model_sha256 != model_sha256:
        raise PaperReproError(
            f"{path}: fitted for the model with sha256 {calibration.model_sha256}, not {model_file} "
            f"({model_sha256}); fit it again (paper-repro calibrate)"
        )
    gains = " ".join(f"{g:.4f}" for g in calibration.gains)
    header = (
        f"{CALIBRATED_HEADER} [{gains}] (tx ty tz r1 r2 r3) of {path} sha256 {sha256_file(path)}, "
        "fitted on validation sequences"
    )
    return calibration, header
