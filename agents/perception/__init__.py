"""Load perception from the robot camera (paper section 2, phase 2).

Modules:
    markers: Marker detection, pose by PnP and load identification (OpenCV; the
        ``vision`` extra).
    tracker: Kalman tracker of a load's pose and twist with outlier gating,
        coasting and loss of track (numpy/scipy only).
    study: Marker pose accuracy, detection/identification rates and per-frame
        cost (``python -m agents.perception.study``).
    media: A frame and a robot-camera GIF with the detections drawn.

Importing this package imports neither OpenCV nor the simulator.
"""
