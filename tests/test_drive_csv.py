"""The logged-drive CSV: round trip and precise errors."""

from pathlib import Path

import numpy as np
import pytest

from smo_can.errors import DriveFormatError
from smo_can.io.drive_csv import SENSOR_COLUMNS, Drive, read_drive_csv, write_drive_csv
from smo_can.scoring.evaluate import error_stats

HEADER = ",".join(SENSOR_COLUMNS)


def small_drive() -> Drive:
    t = np.arange(5) * 0.01
    return Drive(t, 0.1 * t, 0.2 * t, 0.3 * t, 0.4 * t, 10.0 + t,
                 reference={"rear_slip_angle": -t}, extra={"mu": np.full(5, 0.3)}, name="x")


def test_round_trip_keeps_every_column(tmp_path: Path) -> None:
    path = tmp_path / "drive.csv"
    original = small_drive()
    write_drive_csv(original, path)
    again = read_drive_csv(path)
    for name in SENSOR_COLUMNS:
        np.testing.assert_array_equal(again.column(name), original.column(name))
    np.testing.assert_array_equal(again.reference["rear_slip_angle"], -original.time)
    np.testing.assert_array_equal(again.extra["mu"], original.extra["mu"])
    assert again.name == "drive"


def write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "d.csv"
    path.write_text(text)
    return path


def test_unknown_columns_are_kept_aside_and_order_does_not_matter(tmp_path: Path) -> None:
    cols = [*reversed(SENSOR_COLUMNS), "comment_free_number"]
    text = ",".join(cols) + "\n" + ",".join(["1"] * 6 + ["7"]) + "\n" + ",".join(
        ["1"] * 5 + ["2"] + ["7"]
    ) + "\n"
    drive = read_drive_csv(write(tmp_path, text))
    assert list(drive.time) == [1.0, 2.0]
    assert "comment_free_number" in drive.extra
    assert drive.reference == {}


@pytest.mark.parametrize(
    ("text", "pattern"),
    [
        ("", "empty file"),
        ("time,yaw_rate\n0,0\n", r"missing required column\(s\) steering_wheel_angle"),
        (HEADER + "\n", "no data rows"),
        (HEADER + "\n0,0,0,0,0,1\n0.01,0,abc,0,0,1\n", r"row 3, column yaw_rate: 'abc'.*rad/s"),
        (HEADER + "\n0,0,0,0,0,1\n0.01,0,0,0,0\n", "row 3: 5 cells, header has 6"),
        (HEADER + "\n0.02,0,0,0,0,1\n0.01,0,0,0,0,1\n", r"row 3, column time: 0.01 s goes back"),
        (HEADER + "\n0,0,0,0,0,1\n-0.01,0,0,0,0,1\n", "goes back in time"),
        (HEADER + "\n0,0,0,0,0,1\ninf,0,0,0,0,1\n", r"row 3, column time: inf is not a finite"),
        (HEADER + ",rear_slip_angle\n0,0,0,0,0,1,x\n", r"row 2, column rear_slip_angle: 'x'"),
        (HEADER + "\n0,0,0,nan,0,1\n", r"row 2, column lateral_acceleration: NaN"),
    ],
)
def test_errors_name_row_and_column(tmp_path: Path, text: str, pattern: str) -> None:
    with pytest.raises(DriveFormatError, match=pattern):
        read_drive_csv(write(tmp_path, text))


def test_measured_data_quirks_are_read(tmp_path: Path) -> None:
    """A repeated timestamp, a gap in the reference, a text column of another tool."""
    text = (HEADER + ",rear_slip_angle,maneuver\n"
            "0,0,0,0,0,10,0.01,start\n"
            "0.01,0,0,0,0,10,,J-turn\n"
            "0.01,0,0,0,0,10,0.02,J-turn\n")
    drive = read_drive_csv(write(tmp_path, text))
    assert list(drive.time) == [0.0, 0.01, 0.01]
    assert np.isnan(drive.reference["rear_slip_angle"][1])
    assert np.all(np.isnan(drive.extra["maneuver"]))
    assert error_stats(np.zeros(3), drive.reference["rear_slip_angle"], np.ones(3)).count == 2


def test_missing_file(tmp_path: Path) -> None:
    with pytest.raises(DriveFormatError, match="drive file not found"):
        read_drive_csv(tmp_path / "none.csv")
