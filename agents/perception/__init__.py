"""Load perception from the robot camera (paper section 2, phase 2).

Modules:
    markers: Marker detection, pose by PnP and load identification (OpenCV; the
        ``vision`` extra).
    tracker: Kalman tracker of a load's pose and twist with outlier gating,
        coasting and loss of track (numpy/scipy only).
    detector: ``MarkerLoadDetector``, the pipeline as the cargo tasks' load detector
        (``load_detector="markers"``; camera, markers, PnP, identification, tracker).
    servo: Visual servoing: the scripted approach with the camera pointed at the
        tracked load (``ServoApproachPolicy``, ``point_camera``).
    servo_study: Closed-loop success, markers vs abstract detector, and the Fig. 6-style
        plot (``python -m agents.perception.servo_study``).
    study: Marker pose accuracy, detection/identification rates and per-frame
        cost (``python -m agents.perception.study``).
    media: A frame and a robot-camera GIF with the detections drawn.

Importing this package imports neither OpenCV nor the simulator.
"""
