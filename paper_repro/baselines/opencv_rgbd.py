"""Frame-to-frame dense RGB-D odometry with OpenCV (``cv2.Odometry``, RGB_DEPTH: photometric + ICP).

A thin wrapper over OpenCV 5's API that speaks the kit's conventions: RGB uint8 images, depth in float32
metres (0 = no measurement), and relative poses as ``T_0^-1 T_1`` (the later camera's pose in the earlier
camera's frame, :func:`paper_repro.geometry.relative_poses`). OpenCV's ``compute(src, dst)`` returns
``Rt`` with ``Rt @ p_src = p_dst`` (it maps points from the source camera's frame into the destination
camera's frame), which is ``T_dst^-1 T_src``; so with ``src = frame 0`` the kit's motion is ``Rt^-1``
(checked against TUM ground truth in tests/test_synth.py). OpenCV's own default settings are used except
the camera matrix.
"""

from __future__ import annotations

import cv2
import numpy as np

from paper_repro.errors import PaperReproError
from paper_repro.tum.sequences import Camera


class OdometryError(PaperReproError):
    """OpenCV's odometry did not converge for a frame pair."""


ODOMETRY_TYPES = ("RGB_DEPTH", "DEPTH", "RGB")  # photometric + ICP (the baseline), ICP alone, photometric alone


class RGBDOdometry:
    """OpenCV RGB-D odometry for one camera; :meth:`prepare` each frame once, then pair them.

    ``kind`` is OpenCV's odometry type (:data:`ODOMETRY_TYPES`); the baseline uses ``"RGB_DEPTH"``.
    """

    def __init__(self, camera: Camera, kind: str = "RGB_DEPTH"):
        if kind not in ODOMETRY_TYPES:
            raise ValueError(f"kind must be one of {', '.join(ODOMETRY_TYPES)}. Received: kind={kind!r}")
        settings = cv2.OdometrySettings()
        settings.setCameraMatrix(camera.matrix.astype(np.float32))  # OpenCV insists on float32 here
        odometry_type = getattr(cv2, f"OdometryType_{kind}")
        self._odometry = cv2.Odometry(odometry_type, settings, cv2.OdometryAlgoType_COMMON)

    def prepare(self, rgb: np.ndarray, depth_m: np.ndarray):
        """An OpenCV odometry frame from (H, W, 3) uint8 RGB and (H, W) depth in metres (0 = none)."""
        if rgb.shape[:2] != depth_m.shape or rgb.ndim != 3:
            raise ValueError(f"expected (H, W, 3) RGB and (H, W) depth. Received: {rgb.shape}, {depth_m.shape}")
        gray = cv2.cvtColor(np.ascontiguousarray(rgb), cv2.COLOR_RGB2GRAY)
        depth = np.ascontiguousarray(depth_m, dtype=np.float32)
        frame = cv2.OdometryFrame(depth, gray)  # OpenCV 5 order: depth first, then image
        self._odometry.prepareFrame(frame)
        return frame

    def relative_pose(self, frame0, frame1) -> np.ndarray:
        """(4, 4) motion ``T_0^-1 T_1`` from prepared frame 0 to prepared frame 1; raises :class:`OdometryError`."""
        ok, rt = self._odometry.compute(frame0, frame1)
        if not ok:
            raise OdometryError("OpenCV RGB-D odometry failed to converge for this frame pair")
        return np.linalg.inv(np.asarray(rt, dtype=np.float64))


def estimate_relative_pose(
    rgb0: np.ndarray, depth0_m: np.ndarray, rgb1: np.ndarray, depth1_m: np.ndarray, camera: Camera
) -> np.ndarray:
    """(4, 4) relative pose ``T_0^-1 T_1`` between two RGB-D frames (RGB uint8, depth float metres, 0 = none)."""
    odometry = RGBDOdometry(camera)
    return odometry.relative_pose(odometry.prepare(rgb0, depth0_m), odometry.prepare(rgb1, depth1_m))
