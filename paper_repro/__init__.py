"""paper_repro: a reproducibility kit for RGB-D + inertial SLAM with recurrent and convolutional networks.

The package is split into a pure core (``geometry``, ``imu``, ``models``, ``evaluate``) and thin edges
(``tum`` for files, ``cli`` for the command line). Heavy dependencies (TensorFlow) are imported only by
the modules that need them, so the file-level commands start quickly. Progress goes through ``logging``
(``paper_repro.<module>`` loggers); only the CLI attaches a handler (:mod:`paper_repro.log`).
"""

import logging

logging.getLogger(__name__).addHandler(logging.NullHandler())

__version__ = "0.1.0"
