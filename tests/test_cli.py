"""The `polybot` command line: the demo (the README's main job) and error handling."""

import numpy as np
import pytest
from PIL import Image

from polybot import cli
from polybot.demo import SNAPSHOT_STEPS, UPSCALE


def test_demo_writes_contact_sheet_and_summary(tmp_path, capsys):
    out = tmp_path / "sheet.png"
    assert cli.main(["demo", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    for robot in ("widowx", "franka", "sawyer"):
        assert robot in printed
    sheet = np.asarray(Image.open(out))
    columns = 2 * len(SNAPSHOT_STEPS)
    assert sheet.shape[1] >= columns * 64 * UPSCALE and sheet.shape[0] >= 3 * 64 * UPSCALE
    assert sheet.std() > 20  # pictures, not an empty canvas
    assert not list(tmp_path.glob("*.tmp"))  # written atomically


def test_unknown_command_exits_nonzero():
    with pytest.raises(SystemExit) as exc:
        cli.main(["teleport"])
    assert exc.value.code == 2


def test_polybot_errors_become_messages(monkeypatch, capsys):
    from polybot.errors import UnknownNameError

    def boom(args):
        raise UnknownNameError("robot", "ur5", ["widowx", "franka", "sawyer"])

    monkeypatch.setitem(cli.COMMANDS, "demo", cli.Command("x", lambda p: None, boom))
    assert cli.main(["demo"]) == 2
    err = capsys.readouterr().err
    assert "ur5" in err and "widowx" in err and "Traceback" not in err
