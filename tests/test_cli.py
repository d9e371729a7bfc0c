"""The command line: help on every command, and clear errors for bad runs."""

from __future__ import annotations

import pytest

from workbench.framework.cli import STAGE_COMMANDS, main
from workbench.framework.table import ENTRIES, STAGE_TABLE, STAGES, downstream

COMMANDS = ["run", "plugins", "simulate", *STAGE_COMMANDS]


@pytest.mark.parametrize("command", COMMANDS)
def test_every_command_has_help(command: str, capsys: pytest.CaptureFixture) -> None:
    with pytest.raises(SystemExit) as exit_status:
        main([command, "--help"])
    assert exit_status.value.code == 0
    assert "usage: workbench " + command in capsys.readouterr().out


def test_a_stage_alone_on_a_folder_that_is_no_run(tmp_path, capsys) -> None:
    assert main(["segment", str(tmp_path)]) == 2
    error = capsys.readouterr().err
    assert "no scene recorded" in error and "Traceback" not in error


def test_every_file_a_stage_reads_is_written_by_an_earlier_stage() -> None:
    written: set[str] = set()
    for entry in STAGE_TABLE:
        assert set(entry.reads) <= written, entry.name
        written |= set(entry.writes)
    assert [entry.name for entry in STAGE_TABLE if entry.from_scene] == ["tracker", "calibrator"]


def test_a_rerun_makes_stale_the_stages_that_read_its_outputs() -> None:
    assert downstream("segmenter") == ("planner", "executor")
    assert downstream("calibrator") == STAGES[2:]
    assert downstream("bundle_selector") == ("planner", "executor")
    assert downstream("executor") == ()


def test_every_stage_has_a_flag_on_run(capsys: pytest.CaptureFixture) -> None:
    with pytest.raises(SystemExit):
        main(["run", "--help"])
    usage = capsys.readouterr().out
    assert all(f"--{stage.replace('_', '-')} NAME" in usage for stage in STAGES)


def test_the_summary_says_when_no_single_robot_can_follow_a_member() -> None:
    reason = "robot 'left': out of reach at waypoint 3; robot 'right': out of reach at waypoint 0"
    figures = {
        "selected": None,
        "members": {"demo": {"cost_m2": 0.01, "feasible": False, "reason": reason}},
    }
    line = ENTRIES["bundle_selector"].headline(figures)
    assert line.startswith("no single robot can follow any of the 1 members, none selected")
    assert reason in line and "None" not in line


def test_the_summary_reads_only_the_common_calibration_quality() -> None:
    quality = {
        "reprojection_rms_px": {"cam0": 0.123, "cam1": 0.171},
        "leave_one_out_rms_mm": None,
        "warnings": [],
        "extras": {"its_own_figure": 1.0},
    }
    line = ENTRIES["calibrator"].headline(quality)
    assert line == "reprojection 0.12-0.17 px, leave-one-out not measured"
    quality["leave_one_out_rms_mm"] = 0.344
    assert ENTRIES["calibrator"].headline(quality).endswith("leave-one-out 0.34 mm")


@pytest.mark.parametrize(
    ("setting", "expected"),
    [
        ("executor.nosuch=1", "executor 'pybullet': unknown parameter ['nosuch']"),
        ("tracker.gate_sigma=abc", "parameter 'gate_sigma' expects a float > 0, found 'abc'"),
        ("planner.step_m=1.2.3", "parameter 'step_m' expects a float > 0, found '1.2.3'"),
    ],
)
def test_a_bad_parameter_stops_the_run_before_any_stage_or_file(
    tmp_path, capsys, setting: str, expected: str
) -> None:
    """Every stage's parameters are checked when the pipeline is made: the last stage's typo
    does not wait for the six stages before it, and no run folder is begun."""
    out = tmp_path / "run"
    assert main(["run", "--out", str(out), "--set", setting]) == 2
    error = capsys.readouterr().err
    assert expected in error and "Traceback" not in error
    assert not out.exists()
