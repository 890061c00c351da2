"""``depthbench synth``: the command line writes complete sequences and reports bad names."""

from __future__ import annotations

import numpy as np

from depthbench.cli.main import main


def test_synth_command_writes_scannet_export(tmp_path, capsys):
    code = main(
        ["synth", "scannet-export", "--out", str(tmp_path), "--sequences", "scene0000_00", "--frames", "2", "--quiet"]
    )
    assert code == 0
    assert "scene0000_00" in capsys.readouterr().out
    seq = tmp_path / "scene0000_00"
    assert len(list((seq / "pose").glob("*.txt"))) == 2
    assert np.loadtxt(seq / "intrinsic" / "intrinsic_depth.txt")[0, 0] > 500
    assert not list(tmp_path.glob("*.partial"))


def test_synth_unknown_sequence_is_a_one_line_error(tmp_path, capsys):
    code = main(["synth", "euroc-asl", "--out", str(tmp_path), "--sequences", "V9_09_nope", "--quiet"])
    assert code == 2
    err = capsys.readouterr().err.strip()
    assert "V9_09_nope" in err and "V1_01_easy" in err and len(err.splitlines()) == 1
    assert not any(tmp_path.iterdir())
