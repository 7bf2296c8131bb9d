"""The dataset boundary: TUM RGB-D files, timestamp association, the sequence registry, downloads.

Import the submodule you need (:mod:`~paper_repro.tum.files`, :mod:`~paper_repro.tum.images`,
:mod:`~paper_repro.tum.associate`, :mod:`~paper_repro.tum.sequences`, :mod:`~paper_repro.tum.layout`,
:mod:`~paper_repro.tum.download`): the package itself imports nothing, so reading the registry does not load
SciPy (geometry, for trajectories) or OpenCV (images).
"""
