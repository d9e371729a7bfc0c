"""Lens distortion in calibration.json, and the `charuco` calibrator's board recording and
`[calibration.board]` section."""

from __future__ import annotations

import json
from pathlib import Path

from scenes import CALIBRATION_FRAMES, CAMERAS, IMAGE_SIZE_PX, write_frames

from bad_input.case import Case, Setup, edit_scene_toml
from bad_input.run_cases import write_in_run
from bad_input.scene_cases import frames_of_size, steps, write_file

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


BOARD_SECTION = """
[calibration.board]
columns = 4
rows = 5
square_size_m = 0.054
marker_fraction = 0.75
dictionary = "DICT_4X4_50"
tie = "pose"
pose_translation = [0.4, 0.0, 0.0]
"""
FILE_SECTION = '[calibration.board]\nfile = "board.toml"\n'
POSE_TIE = 'tie = "pose"\npose_translation = [0.4, 0.0, 0.0]'
CHARUCO = ("calibrate", "{scene}", "--out", "{out}", "--calibrator", "charuco")


def with_board(change: str = "", old: str = "") -> Setup:
    """A setup adding `[calibration.board]` (its text's `old` replaced by `change`)."""
    return edit_scene_toml(lambda text: text + BOARD_SECTION.replace(old, change))


def board_videos(root: Path) -> None:
    """calibration/board/ of noise frames: videos in which no board is seen."""
    for index, camera in enumerate(CAMERAS):
        write_frames(root / "scene" / "calibration" / "board" / camera, CALIBRATION_FRAMES, index)


BOARD_CASES = [
    Case(
        "charuco calibrator without a board section",
        CHARUCO,
        ("calibration.board", "needs a [calibration.board] section"),
    ),
    Case(
        "board section without a board recording",
        CHARUCO,
        ("calibration/board", "recording folder not found", "['cam0', 'cam1']"),
        with_board(),
    ),
    Case(
        "board square size not positive",
        CHARUCO,
        ("[calibration.board]", "square_size_m > 0", "-0.054"),
        steps(with_board("-0.054", "0.054"), board_videos),
    ),
    Case(
        "board dictionary unknown",
        CHARUCO,
        ("[calibration.board], field 'dictionary'", "DICT_4X4_5"),
        steps(with_board('"DICT_4X4_5"', '"DICT_4X4_50"'), board_videos),
    ),
    Case(
        "board pose without its translation",
        CHARUCO,
        ("calibration.board.pose_translation", "an array of 3 numbers"),
        steps(with_board("", "pose_translation = [0.4, 0.0, 0.0]"), board_videos),
    ),
    Case(
        "board tie unknown",
        CHARUCO,
        ("calibration.board.tie", "one of ['grid', 'pose']", "'hand'"),
        steps(with_board('tie = "hand"', 'tie = "pose"'), board_videos),
    ),
    Case(
        "board pose fields with the grid tie",
        CHARUCO,
        ("calibration.board", "found ['pose_translation']"),
        steps(
            with_board('tie = "grid"\npose_translation = [0.4, 0.0, 0.0]', POSE_TIE),
            board_videos,
        ),
    ),
    Case(
        "board grid tie of too few points",
        CHARUCO,
        ("calibration.board.grid_points", "an integer >= 3", "found 2"),
        steps(with_board('tie = "grid"\ngrid_points = 2', POSE_TIE), board_videos),
    ),
    Case(
        "board file and board fields both",
        CHARUCO,
        ("calibration.board", "either `file` or the board's fields"),
        steps(with_board('file = "board.toml"\ncolumns = 4', "columns = 4"), board_videos),
    ),
    Case(
        "board file missing",
        CHARUCO,
        ("board.toml", "cannot read a board TOML file"),
        steps(edit_scene_toml(lambda text: text + FILE_SECTION), board_videos),
    ),
    Case(
        "board timestamps of too few rows",
        CHARUCO,
        (
            "calibration/board/timestamps.csv",
            "camera 'cam1'",
            f"expected {CALIBRATION_FRAMES} rows",
        ),
        steps(
            with_board(),
            board_videos,
            write_file(
                "calibration/board/timestamps.csv",
                "sync_index,cam_id,frame_time\n"
                + "".join(f"{i},cam0,{i / 10}\n" for i in range(CALIBRATION_FRAMES))
                + "0,cam1,0.0\n",
            ),
        ),
    ),
    Case(
        "board recording of another resolution",
        CHARUCO,
        ("calibration/board/cam0", f"{IMAGE_SIZE_PX[0]}x{IMAGE_SIZE_PX[1]} px", "found 16x12 px"),
        steps(with_board(), board_videos, frames_of_size("calibration/board/cam0", (16, 12), 4)),
    ),
    Case(
        "board never seen",
        CHARUCO,
        ("calibration/board/cam0", "no frame of 4 shows 4 or more corners", "check the board file"),
        steps(with_board(), board_videos),
    ),
]
