"""Bad scene folders: scene.toml, recordings, robot.csv."""

from __future__ import annotations

import shutil
import tomllib
from collections.abc import Callable
from pathlib import Path

import cv2
import numpy as np
import tomli_w

from bad_input.case import Case, Setup

# ---- Scene folders: scene.toml, recordings, robot.csv --------------------------------------

RUN = ("run", "{scene}", "--out", "{out}")
ROBOT_CSV = "calibration/left/robot.csv"
TIMESTAMPS = "calibration/left/timestamps.csv"
TIMES_HEADER = "sync_index,cam_id,frame_time\n"


def frame_times(cameras: tuple[str, ...], count: int) -> str:
    """timestamps.csv rows of `count` frames of each camera, 0.1 s apart."""
    return "".join(f"{k},{camera},{k / 10}\n" for k in range(count) for camera in cameras)


def edit_settings(change: Callable[[dict], object]) -> Setup:
    """A setup that changes the tiny scene's parsed scene.toml with `change` (in place)."""

    def setup(root: Path) -> None:
        file = root / "scene" / "scene.toml"
        settings = tomllib.loads(file.read_text(encoding="utf-8"))
        change(settings)
        file.write_text(tomli_w.dumps(settings), encoding="utf-8")

    return setup


def write_file(relative: str, content: str | bytes | None) -> Setup:
    """A setup that replaces a file or folder of the tiny scene with `content` (None: an empty
    folder)."""

    def setup(root: Path) -> None:
        target = root / "scene" / relative
        if target.is_dir():
            shutil.rmtree(target)
        target.unlink(missing_ok=True)
        if content is None:
            target.mkdir(parents=True)
        elif isinstance(content, bytes):
            target.write_bytes(content)
        else:
            target.write_text(content, encoding="utf-8")

    return setup


def gripper(**fields: object) -> Callable[[dict], object]:
    """A change giving the robot the Panda's gripper preset with `fields` over it."""
    return lambda s: s["robots"][0].update(gripper={"preset": "panda", **fields})


def with_urdf(text: str) -> Setup:
    """A setup that gives the robot a URDF of its own, beside scene.toml, holding `text`."""

    def setup(root: Path) -> None:
        (root / "scene" / "arm.urdf").write_text(text, encoding="utf-8")
        edit_settings(lambda s: s["robots"][0].update(urdf="arm.urdf"))(root)

    return setup


def rename(relative: str, new: str) -> Setup:
    """A setup that renames a file or folder of the tiny scene."""
    return lambda root: (root / "scene" / relative).rename(root / "scene" / new)


def frames_of_size(relative: str, size_px: tuple[int, int], count: int) -> Setup:
    """A setup that replaces a PNG-frame video by `count` black frames of `size_px`."""

    def setup(root: Path) -> None:
        folder = root / "scene" / relative
        shutil.rmtree(folder)
        folder.mkdir()
        for index in range(count):
            image = np.zeros((size_px[1], size_px[0], 3), np.uint8)
            cv2.imwrite(str(folder / f"{index:06d}.png"), image)

    return setup


def steps(*setups: Setup) -> Setup:
    """A setup running `setups` in order."""
    return lambda root: [setup(root) for setup in setups] and None


def marker(index: int, **fields: object) -> Callable[[dict], object]:
    """A change of the object's marker `index`."""
    return lambda s: s["object"]["markers"][index].update(fields)


def placement(**fields: object) -> Callable[[dict], object]:
    """A change of the left robot's placement in the cell."""
    return lambda s: s["cell"]["robots"]["left"].update(fields)


SCENE_CASES = [
    Case("empty scene.toml", RUN, ("scene.toml", "'cameras'", "found nothing"),
         write_file("scene.toml", "")),
    Case("scene.toml not UTF-8", RUN, ("scene.toml", "expected UTF-8", "0xe9"),
         write_file("scene.toml", 'name = "caf\xe9"\n'.encode("latin-1"))),
    Case("scene.toml a folder", RUN, ("scene.toml", "expected a file, found a folder"),
         write_file("scene.toml", None)),
    Case("scene.toml syntax", RUN, ("scene.toml", "not valid TOML"),
         write_file("scene.toml", "name = [unclosed\n")),
    Case("misspelt demonstration translation", RUN,
         ("'demonstration'", "['translaton']", "did you mean 'translation'?"),
         edit_settings(lambda s: s.update(demonstration={"translaton": [0.1, 0.0, 0.0]}))),
    Case("misspelt hand markers", RUN, ("'hand.markers'", "'markrs' a misspelling of 'markers'"),
         edit_settings(lambda s: s["hand"].update(markrs=s["hand"].pop("markers")))),
    Case("misspelt section", RUN, ("['hnd']", "at the top level", "did you mean 'hand'?"),
         edit_settings(lambda s: s.update(hnd=s.pop("hand")))),
    Case("misspelt marker colour", RUN, ("'object.markers[1]'", "did you mean 'color'?"),
         edit_settings(lambda s: s["object"]["markers"][1].update(colour=[1, 2, 3]))),
    Case("misspelt joint offsets", RUN, ("'cell.robots.left'", "did you mean 'joint_offsets'?"),
         edit_settings(placement(joint_offset=[0.0] * 7))),
    Case("placement of no robot", RUN, ("'cell.robots'", "['right']", "['left']"),
         edit_settings(lambda s: s["cell"]["robots"].update(right={"base_position": [1, 0, 0]}))),
    Case("plugin table not a table", RUN, ("'plugins'", "a table"),
         edit_settings(lambda s: s.update(plugins=3))),
    Case("fps zero", RUN, ("'cameras.fps'", "positive number, found 0"),
         edit_settings(lambda s: s["cameras"].update(fps=0))),
    Case("fps a string", RUN, ("'cameras.fps'", "found '30'"),
         edit_settings(lambda s: s["cameras"].update(fps="30"))),
    Case("fps a boolean", RUN, ("'cameras.fps'", "found True"),
         edit_settings(lambda s: s["cameras"].update(fps=True))),
    Case("camera names a string", RUN, ("'cameras.names'", "at least 2"),
         edit_settings(lambda s: s["cameras"].update(names="cam0,cam1"))),
    Case("camera name with a slash", RUN, ("'cameras.names[1]'", "plain file name", "'cam/1'"),
         edit_settings(lambda s: s["cameras"].update(names=["cam0", "cam/1"]))),
    Case("marker colour of 4 values", RUN, ("'calibration.marker.color'", "3 integers 0-255"),
         edit_settings(lambda s: s["calibration"]["marker"].update(color=[255, 0, 255, 0]))),
    Case("object size zero", RUN, ("'object.size'", "positive extents"),
         edit_settings(lambda s: s["object"].update(size=[0.05, 0.0, 0.05]))),
    Case("duplicated marker names", RUN, ("'object.markers'", "unique names", "['red']"),
         edit_settings(marker(1, name="red"))),
    Case("hand marker named as an object marker", RUN, ("'hand.markers'", "['red']"),
         edit_settings(lambda s: s["hand"]["markers"][0].update(name="red"))),
    Case("object markers on one line", RUN, ("'object.markers'", "not all on one line"),
         edit_settings(lambda s: [marker(i, position=[0.01 * i, 0.0, 0.0])(s) for i in range(4)])),
    Case("two markers of one colour", RUN, ("'object.markers[3].color'", "the colour of 'red'"),
         edit_settings(marker(3, color=[230, 40, 40]))),
    Case("a hand marker of an object marker's colour", RUN,
         ("'hand.markers[0].color'", "the colour of 'green'"),
         edit_settings(lambda s: s["hand"]["markers"][0].update(color=[40, 200, 60]))),
    Case("marker position in millimetres", RUN, ("'object.markers[1].position'", "on or near"),
         edit_settings(marker(1, position=[25.0, 15.0, 0.0]))),
    Case("marker position not a number", RUN, ("'object.markers[0].position'", "3 numbers"),
         edit_settings(marker(0, position=[float("nan"), 0.0, 0.0]))),
    Case("no robots", RUN, ("'robots'", "at least 1 tables", "found []"),
         edit_settings(lambda s: s.update(robots=[]))),
    Case("reference robot not a robot", RUN, ("'calibration.reference_robot'", "['left']"),
         edit_settings(lambda s: s["calibration"].update(reference_robot="right"))),
    Case("robot name leaving its folder", RUN, ("'robots[0].name'", "plain file name", "'../x'"),
         edit_settings(lambda s: s["robots"][0].update(name="../x"))),
    Case("URDF an absolute path", RUN, ("'robots[0].urdf'", "no absolute path", "/etc/passwd"),
         edit_settings(lambda s: s["robots"][0].update(urdf="/etc/passwd"))),
    Case("URDF out of the scene folder", RUN, ("'robots[0].urdf'", "'..'"),
         edit_settings(lambda s: s["robots"][0].update(urdf="../scene/../../x.urdf"))),
    Case("URDF not XML", RUN, ("'robots[0].urdf'", "arm.urdf is not XML"), with_urdf("hello")),
    Case("URDF of another XML", RUN, ("'robots[0].urdf'", "<html>, not <robot>"),
         with_urdf("<html><body/></html>")),
    Case("URDF without links", RUN, ("'robots[0].urdf'", "without any <link>"),
         with_urdf('<robot name="arm"/>')),
    Case("URDF joint without links", RUN, ("'robots[0].urdf'", "joint 'j'"),
         with_urdf('<robot name="arm"><link name="a"/><joint name="j" type="revolute"/></robot>')),
    Case("2 joint offsets on a 7-joint arm", RUN,
         ("'cell.robots.left.joint_offsets'", "7 angles", "found [0.1, 0.2]"),
         edit_settings(placement(joint_offsets=[0.1, 0.2]))),
    Case("home of 6 joints", RUN, ("'cell.robots.left.home'", "7 angles"),
         edit_settings(placement(home=[0.0] * 6))),
    Case("marker link not in the URDF", RUN, ("'calibration.marker.link'", "panda_hand"),
         edit_settings(lambda s: s["calibration"]["marker"].update(link="hand"))),
    Case("gripper preset unknown", RUN, ("'robots[0].gripper'", "['panda'", "'kuka'"),
         edit_settings(lambda s: s["robots"][0].update(gripper="kuka"))),
    Case("gripper neither preset nor table", RUN, ("'robots[0].gripper'", "a gripper preset"),
         edit_settings(lambda s: s["robots"][0].update(gripper=3))),
    Case("gripper hand link not in the URDF", RUN,
         ("'robots[0].gripper.hand'", "a link of franka_panda/panda.urdf", "'panda_palm'"),
         edit_settings(gripper(hand="panda_palm"))),
    Case("gripper tool link not in the URDF", RUN, ("'robots[0].gripper.tool'", "'tcp'"),
         edit_settings(gripper(tool="tcp"))),
    Case("gripper finger joint not in the URDF", RUN,
         ("'robots[0].gripper.finger_joints'", "movable joints", "panda_finger_joint9"),
         edit_settings(gripper(finger_joints=["panda_finger_joint1", "panda_finger_joint9"]))),
    Case("gripper finger positions of another count", RUN,
         ("'robots[0].gripper.finger_open'", "2 positions, one per finger joint"),
         edit_settings(gripper(finger_open=[0.04]))),
    Case("gripper finger joint that does not move", RUN,
         ("'robots[0].gripper.finger_open'", "other than the closed ones", "[0.04, 0.0]"),
         edit_settings(gripper(finger_open=[0.04, 0.0]))),
    Case("gripper rest posture of 6 joints", RUN,
         ("'robots[0].gripper.home'", "7 angles (deg), one per arm joint"),
         edit_settings(gripper(home=[0.0] * 6))),
    Case("gripper driven joint not a finger joint", RUN,
         ("'robots[0].gripper.finger_driven'", "finger joints among", "panda_joint7"),
         edit_settings(gripper(finger_driven=["panda_joint7"]))),
    Case("gripper field unknown", RUN, ("'robots[0].gripper'", "'finger_joint'"),
         edit_settings(gripper(finger_joint="panda_finger_joint1"))),
    Case("gripper without a preset lacks a field", RUN,
         ("'robots[0].gripper.finger'", "a non-empty string, found nothing"),
         edit_settings(lambda s: s["robots"][0].update(gripper={"hand": "panda_hand"}))),
]  # fmt: skip

RECORDING_CASES = [
    Case("videos of other camera names", RUN,
         ("demonstrations/demo1", "no video for camera 'cam0'", "found ['cam1', 'camA']"),
         rename("demonstrations/demo1/cam0", "demonstrations/demo1/camA")),
    Case("another resolution than calibration", RUN,
         ("demonstrations/demo1/cam0", "32x24 px", "found 16x12 px"),
         frames_of_size("demonstrations/demo1/cam0", (16, 12), 5)),
    Case("frames of two sizes", RUN, ("000002.png", "every frame of a video has one size"),
         lambda root: cv2.imwrite(
             str(root / "scene/demonstrations/demo1/cam1/000002.png"), np.zeros((5, 5, 3))
         )),
    Case("a recording without frames", RUN, ("demonstrations/demo1/cam0", "found none"),
         write_file("demonstrations/demo1/cam0", None)),
    Case("cameras of one recording differ in frame count", RUN,
         ("demonstrations/demo1", "same frame count"),
         frames_of_size("demonstrations/demo1/cam1", (32, 24), 7)),
    Case("an empty video file", RUN, ("demonstrations/demo1/cam0.mp4", "cannot open"),
         steps(write_file("demonstrations/demo1/cam0", None),
               rename("demonstrations/demo1/cam0", "demonstrations/demo1/cam0.mp4"),
               write_file("demonstrations/demo1/cam0.mp4", b""))),
    Case("two videos of one camera", RUN,
         ("demonstrations/demo1", "one video for camera 'cam0'", "['cam0', 'cam0.mp4']"),
         write_file("demonstrations/demo1/cam0.mp4", b"")),
    Case("a frame that is not a PNG", RUN, ("000001.png", "not a readable PNG"),
         write_file("calibration/left/cam0/000001.png", "text")),
    Case("calibration folder misnamed", RUN, ("calibration/left", "found ['Left']"),
         rename("calibration/left", "calibration/Left")),
    Case("no demonstrations", RUN, ("demonstrations", "at least one demonstration"),
         write_file("demonstrations", None)),
    Case("timestamps of one camera only", RUN, ("timestamps.csv", "found none for ['cam1']"),
         write_file(TIMESTAMPS, TIMES_HEADER + frame_times(("cam0",), 4))),
    Case("timestamps of too few frames", RUN,
         ("timestamps.csv", "camera 'cam0' (4 frames), found 3"),
         write_file(TIMESTAMPS, TIMES_HEADER + frame_times(("cam0", "cam1"), 3))),
    Case("timestamps not numbers", RUN, ("timestamps.csv", "line 3", "frame_time in seconds"),
         write_file(TIMESTAMPS, TIMES_HEADER + "0,cam0,0.0\n0,cam1,soon\n")),
    Case("timestamps header", RUN, ("timestamps.csv", "missing frame_time"),
         write_file(TIMESTAMPS, "sync_index,cam_id,time\n0,cam0,0.0\n")),
    Case("timestamps not increasing", RUN, ("timestamps.csv", "frame_time does not increase"),
         write_file(TIMESTAMPS, TIMES_HEADER + "0,cam0,0.0\n1,cam0,0.1\n2,cam0,0.2\n3,cam0,0.3\n"
                    "0,cam1,0.0\n1,cam1,0.2\n2,cam1,0.1\n3,cam1,0.3\n")),
]  # fmt: skip

ROBOT_CSV_CASES = [
    Case("robot.csv in millimetres", RUN, ("robot.csv", "line 2", "in metres", "millimetres?"),
         write_file(ROBOT_CSV, "frame,x,y,z\n1,400,0,200\n3,500,100,250\n")),
    Case("robot.csv beyond reach", RUN, ("robot.csv", "line 3", "within the robot's reach"),
         write_file(ROBOT_CSV, "frame,x,y,z\n1,0.4,0,0.2\n3,4.0,0,2.0\n")),
    Case("robot.csv not UTF-8", RUN, ("robot.csv", "expected UTF-8"),
         write_file(ROBOT_CSV, "frame,x,y,z\n1,0.4,0,0.2\xb5\n".encode("latin-1"))),
    Case("robot.csv a folder", RUN, ("robot.csv", "expected a file, found a folder"),
         write_file(ROBOT_CSV, None)),
    Case("robot.csv missing", RUN, ("robot.csv", "file not found"),
         lambda root: (root / "scene" / ROBOT_CSV).unlink()),
    Case("robot.csv header", RUN, ("robot.csv", "expected the header 'frame,x,y,z'"),
         write_file(ROBOT_CSV, "frame;x;y;z\n1;0.4;0;0.2\n")),
    Case("robot.csv frames out of order", RUN, ("robot.csv", "line 3", "must increase"),
         write_file(ROBOT_CSV, "frame,x,y,z\n3,0.4,0,0.2\n1,0.5,0,0.2\n")),
    Case("robot.csv frame past the video", RUN, ("robot.csv", "0..3"),
         write_file(ROBOT_CSV, "frame,x,y,z\n1,0.4,0,0.2\n4,0.5,0,0.2\n")),
    Case("robot.csv not finite", RUN, ("robot.csv", "finite x, y, z"),
         write_file(ROBOT_CSV, "frame,x,y,z\n1,0.4,nan,0.2\n")),
    Case("robot.csv without rows", RUN, ("robot.csv", "at least one rest frame"),
         write_file(ROBOT_CSV, "frame,x,y,z\n")),
]  # fmt: skip
