"""Deployment: trained policies exported for robots (ONNX, ``torch.export``) and a numpy-only runtime.

``rsac_rl.deploy.runtime`` needs only numpy (and onnxruntime for ONNX files): a robot's software builds the
observation from its position, target and lidar ranges with :func:`~rsac_rl.deploy.runtime.observation` and
calls :class:`~rsac_rl.deploy.runtime.OnnxPolicy`; a steering robot (``unicycle``, ``ackermann``) also gives
its heading and previous command and gets its next command (:mod:`rsac_rl.deploy.steering`).
``rsac_rl.deploy.export`` (torch) writes the files.
"""
