"""Lens distortion in calibration.json, and the `charuco` calibrator's board recording and
`[calibration.board]` section."""

from __future__ import annotations

import json

from bad_input.case import Case
from bad_input.run_cases import write_in_run

CAMERA = {"dlt": [1.0] * 11, "reprojection_rms_px": 0.1, "point_count": 27}
ROBOT = {"T_ref_from_robot": [[1.0, 0, 0, 0], [0, 1.0, 0, 0], [0, 0, 1.0, 0], [0, 0, 0, 1.0]]}


def calibration_text(distortion: object) -> str:
    """A calibration.json whose camera cam0 has `distortion`."""
    cameras = {"cam0": {**CAMERA, "distortion": distortion}, "cam1": CAMERA}
    return json.dumps({"reference_robot": "left", "cameras": cameras, "robots": {"left": ROBOT}})


LENS_CASES = [
    Case(
        "calibration.json distortion of 4 coefficients",
        ("reconstruct", "{run}"),
        ("calibration.json", "CameraCalibration.distortion: expected shape (5), found (4,)"),
        write_in_run("calibration.json", calibration_text([0.1, 0.0, 0.0, 0.0])),
    ),
]
