"""Pretraining of the encoders on exact optical flow (``paper-repro pretrain``; a deviation from the paper).

:mod:`~paper_repro.pretrain.pairs` makes the frame pairs and their flow (numpy), :mod:`~paper_repro.pretrain.flow_net`
the FlowNetS-style network around an encoder (Keras), :mod:`~paper_repro.pretrain.run` the command (files); the
encoder files it writes are read back through the variant :mod:`paper_repro.variants.pretrained_encoders`. Importing
this package loads neither TensorFlow nor Keras.
"""
