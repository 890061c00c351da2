"""Bad command-line input is one line and exit 2, never a traceback; decoder noise is captured."""

from __future__ import annotations

import json
import os
import struct
import threading
import zlib

import cv2
import numpy as np
import pytest

from depthbench.cli.main import main
from depthbench.core.errors import InputError
from depthbench.core.io import capture_native_stderr
from depthbench.datasets.images import decode_image, read_image


def _one_error(capsys, command: str) -> str:
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith(f"depthbench {command}: error: "), err
    return err.strip().split(": error: ", 1)[1]


def test_size_above_the_limit_is_refused_before_any_work(tmp_path, capsys):
    assert main(["prepare", "synthetic", "--out", str(tmp_path), "--size", "40000x60000"]) == 2
    assert _one_error(capsys, "prepare") == ("--size 40000x60000: each side must be at most 8192 pixels "
                                             "(a 40000x60000 RGB frame alone is 6.7 GiB)")
    assert not any(tmp_path.iterdir())


@pytest.mark.parametrize("command", ["prepare", "predict", "synth"])
def test_out_that_is_a_file(tmp_path, capsys, command, small_sequence):
    blocker = tmp_path / "taken"
    blocker.write_text("a file")
    argv = {"prepare": ["prepare", "synthetic", "--out", str(blocker), "--preset", "tiny"],
            "predict": ["predict", "--run", str(tmp_path), "--data", str(small_sequence), "--out", str(blocker)],
            "synth": ["synth", "euroc-asl", "--out", str(blocker / "sub")]}[command]
    assert main(argv) == 2
    message = _one_error(capsys, command)
    assert message.startswith(f"{blocker}: is a file, expected a folder"), message


def test_predict_stride_zero(tmp_path, small_sequence, capsys):
    assert main(["predict", "--run", str(tmp_path), "--data", str(small_sequence), "--out", str(tmp_path / "p"),
                 "--stride", "0"]) == 2
    assert _one_error(capsys, "predict") == "--stride must be >= 1, got 0"


def _predictions(folder, shapes):
    folder.mkdir()
    for i, shape in enumerate(shapes):
        np.save(folder / f"{i:06d}.npy", np.full(shape, 2.0, np.float32))
    return folder


@pytest.mark.parametrize("shape", [(0, 0), (48, 0), (9000, 4)])
def test_eval_refuses_empty_or_huge_npy_predictions(small_sequence, tmp_path, capsys, shape):
    pred = _predictions(tmp_path / "pred", [(48, 64)] + [shape] * 5)
    assert main(["eval", "--data", str(small_sequence), "--pred", str(pred)]) == 2
    message = _one_error(capsys, "eval")
    assert message == (f"{pred / '000001.npy'}: expected an (H, W) float array of depth in metres with 1 <= H, W <= "
                       f"8192, got {shape} float32")


def test_eval_refuses_a_truncated_npy(small_sequence, tmp_path, capsys):
    pred = _predictions(tmp_path / "pred", [(48, 64)] * 6)
    data = (pred / "000002.npy").read_bytes()
    (pred / "000002.npy").write_bytes(data[: len(data) // 2])
    assert main(["eval", "--data", str(small_sequence), "--pred", str(pred)]) == 2
    assert _one_error(capsys, "eval").startswith(f"{pred / '000002.npy'}: not a readable .npy file (")


def test_eval_warns_when_it_clipped_most_of_the_prediction(small_sequence, tmp_path, capsys):
    """All-negative depths are clipped to the minimum and scored: a warning line says so."""
    pred = tmp_path / "pred"
    pred.mkdir()
    for i in range(6):
        np.save(pred / f"{i:06d}.npy", np.full((48, 64), -3.0, np.float32))
    assert main(["eval", "--data", str(small_sequence), "--pred", str(pred), "--json"]) == 0
    out, err = capsys.readouterr()
    result = json.loads(out)
    assert result["clipped_fraction"] == 1.0 and result["n_frames"] == 6
    assert err == (f"depthbench eval: warning: {pred}: 100.0 % of the scored pixels' predictions were outside "
                   "[0.1, 10] m and were clipped before scoring (negative, inverse or wrongly scaled depth? "
                   "--inverse is for inverse depth)\n")


def test_eval_is_silent_when_little_is_clipped(small_sequence, tmp_path, capsys):
    pred = tmp_path / "pred"
    pred.mkdir()
    for i in range(6):
        d = np.full((48, 64), 2.0, np.float32)
        d[:2] = 50.0  # 2 of 48 rows beyond the 10 m range: 4.2 %
        np.save(pred / f"{i:06d}.npy", d)
    assert main(["eval", "--data", str(small_sequence), "--pred", str(pred), "--json"]) == 0
    out, err = capsys.readouterr()
    assert json.loads(out)["clipped_fraction"] == pytest.approx(2 / 48) and err == ""


# -- decoder noise ----------------------------------------------------------------------------------
def _png_with_bad_text_chunk() -> bytes:
    """A valid 4 x 4 PNG with an ancillary tEXt chunk whose CRC is wrong: libpng warns and decodes it."""
    data = cv2.imencode(".png", np.full((4, 4), 7, np.uint8))[1].tobytes()
    end = data.rfind(b"IEND") - 4
    body = b"tEXt" + b"Comment\x00hello"
    chunk = struct.pack(">I", len(body) - 4) + body + struct.pack(">I", (zlib.crc32(body) + 1) & 0xFFFFFFFF)
    return data[:end] + chunk + data[end:]


def test_libpng_warnings_are_captured_not_printed(capfd):
    data = _png_with_bad_text_chunk()
    with capture_native_stderr() as native:
        cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)
    assert native.first_line == "libpng warning: tEXt: CRC error"
    image = decode_image(data, cv2.IMREAD_UNCHANGED, "warn.png")
    assert image.shape == (4, 4) and int(image[0, 0]) == 7
    assert capfd.readouterr().err == ""


def test_decoder_errors_are_one_line_with_the_decoder_message(tmp_path, capfd):
    png = cv2.imencode(".png", np.random.default_rng(0).integers(0, 60000, (480, 640), dtype=np.uint16))[1].tobytes()
    bad = tmp_path / "cut.png"
    bad.write_bytes(png[: len(png) // 2])
    with pytest.raises(InputError) as info:
        read_image(bad, cv2.IMREAD_UNCHANGED, what="depth image", frame=3)
    assert str(info.value).startswith(f"{bad}: frame 3: cannot decode the depth image (truncated, damaged or not "
                                      "an image; the decoder said: libpng error: ")
    (tmp_path / "empty.png").write_bytes(b"")
    with pytest.raises(InputError, match=r"empty\.png: empty file, expected an encoded image"):
        read_image(tmp_path / "empty.png", cv2.IMREAD_UNCHANGED)
    with pytest.raises(InputError, match=r"nope\.png: no such image file"):
        read_image(tmp_path / "nope.png", cv2.IMREAD_UNCHANGED)
    assert capfd.readouterr().err == ""


@pytest.mark.parametrize("summary, message", [
    (b"{not json", "summary.json:1: not valid JSON (Expecting property name enclosed in double quotes)"),
    (b"\xff\xfe", "summary.json:1: not a text run summary (byte 0xff is not UTF-8)"),
    (b"[1, 2]", "summary.json: not a run summary (expected a JSON object with a 'method')"),
])
def test_predict_refuses_a_run_summary_it_cannot_read(tmp_path, small_sequence, capsys, summary, message):
    run = tmp_path / "run"
    run.mkdir()
    (run / "summary.json").write_bytes(summary)
    assert main(["predict", "--run", str(run), "--data", str(small_sequence), "--out", str(tmp_path / "p")]) == 2
    assert _one_error(capsys, "predict") == f"{run}/{message}"
    partial = tmp_path / "other.partial"
    partial.mkdir()
    (partial / "summary.json").write_text('{"method": "selftune"}')
    assert main(["predict", "--run", str(partial), "--data", str(small_sequence), "--out", str(tmp_path / "p")]) == 2
    assert _one_error(capsys, "predict") == f"{partial}/summary.json: not a finished run (no summary.json)"


def _capture_in_thread(line: bytes, entered: threading.Event, leave: threading.Event, out: dict) -> threading.Thread:
    """A thread that captures descriptor 2, prints ``line`` on it, and stays inside until ``leave``."""

    def run():
        with capture_native_stderr() as native:
            os.write(2, line)
            entered.set()
            leave.wait(10)
        out["native"] = native

    thread = threading.Thread(target=run)
    thread.start()
    return thread


def test_captures_in_threads_share_one_redirection_and_restore_descriptor_2(capfd):
    # two threads decoding at once (prepare --workers 2 in threads): both captures see their own
    # line, know they overlapped, and descriptor 2 is the terminal's again once both have ended
    entered, leave, out = threading.Event(), threading.Event(), {}
    thread = _capture_in_thread(b"first thread\n", entered, leave, out)
    assert entered.wait(10)
    with capture_native_stderr() as mine:
        os.write(2, b"second thread\n")
    leave.set()
    thread.join(10)
    assert "second thread" in mine.text and mine.shared
    assert out["native"].text.splitlines()[0] == "first thread" and out["native"].shared
    os.write(2, b"after both\n")
    assert capfd.readouterr().err == "after both\n"
    with capture_native_stderr() as alone:  # nothing else running: its own text, not shared
        os.write(2, b"on its own\n")
    assert alone.text == "on its own\n" and not alone.shared
    assert capfd.readouterr().err == ""


def test_failed_decode_beside_another_thread_quotes_its_own_decoder(tmp_path, capfd, monkeypatch):
    # another thread's capture prints a line while this decode runs: the failed decode runs again
    # alone (once that capture has ended), so the message quotes libpng, not the other thread
    from depthbench.datasets import images

    png = cv2.imencode(".png", np.random.default_rng(0).integers(0, 60000, (480, 640), dtype=np.uint16))[1].tobytes()
    entered, go, printed, leave = (threading.Event() for _ in range(4))

    def other_thread():
        with capture_native_stderr():
            entered.set()
            go.wait(10)
            os.write(2, b"another frame's warning\n")
            printed.set()
            leave.wait(10)

    real = cv2.imdecode

    def imdecode_beside_the_other(buf, flags):  # the other thread prints in the middle of this decode
        go.set()
        printed.wait(10)
        return real(buf, flags)

    monkeypatch.setattr(images.cv2, "imdecode", imdecode_beside_the_other)
    thread = threading.Thread(target=other_thread)
    thread.start()
    assert entered.wait(10)
    threading.Timer(0.2, leave.set).start()
    with pytest.raises(InputError) as info:
        decode_image(png[: len(png) // 2], cv2.IMREAD_UNCHANGED, "cut.png", frame=5)
    thread.join(10)
    assert str(info.value).startswith("cut.png: frame 5: cannot decode the image (truncated, damaged or not an "
                                      "image; the decoder said: libpng error: ")
    assert capfd.readouterr().err == ""
