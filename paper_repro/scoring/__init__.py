"""Running a network over a sequence and scoring what it estimates: the layer below both ``train`` and ``predict``.

Training scores its validation sequences (``train.checkpoint_start``) as ``predict`` scores a test sequence, with the
same code; neither package imports the other. Importing this package loads nothing: each module is imported on its
own, and the light ones (:mod:`~.trajectory_errors`, :mod:`~.gains`, :mod:`~.shipped_weights`) load no TensorFlow, so
``evaluate`` and ``check --committed`` stay light.

- :mod:`~.relative_poses`: a network's per-pair poses over windows or streamed, under a dtype policy (Keras);
- :mod:`~.sequence_estimate`: one sequence's estimate, its fallback network and coverage record;
- :mod:`~.trained_network`: a trained network loaded from its run or the shipped copy;
- :mod:`~.shipped_weights`: where a run's trained model is (``runs/`` or ``results/<experiment>/weights/``),
  exporting the weights and their manifest;
- :mod:`~.trajectory_errors`: ATE and RPE on the TUM RGB-D protocol;
- :mod:`~.motion_scores`: where an estimate's ATE comes from (gains, rotation-only and translation-only ATE);
- :mod:`~.gains`: gain calibration of the per-pair motion (pure functions, ``calibration.json``);
- :mod:`~.pair_rpe`: per-frame RPE of a trained network on training, validation and test sequences.
"""
