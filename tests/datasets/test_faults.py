"""Faults of the machine, not of the input: a full disk during prepare, kill -9 during prepare
and during a run. Each ends cleanly: one line naming the output, nothing half-written, and a
rerun (or --resume) that gives exactly what an uninterrupted run gives."""

from __future__ import annotations

import errno
import os
import shutil
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import h5py
import numpy as np
import pytest
import torch

from depthbench.cli.main import main
from depthbench.core.errors import OutputError
from depthbench.datasets import format as format_module
from depthbench.datasets.format import SequenceWriter

REPO = Path(__file__).resolve().parents[2]
PREPARE = ["prepare", "synthetic", "--preset", "tiny", "--size", "64x96", "--sequences", "V1_01_easy", "--no-progress"]
ENOSPC_MESSAGE = ("Can't write data (file write failed: time = Tue Dec 15 20:12:50 2026, filename = 'x.h5.partial', "
                  "file descriptor = 3, errno = 28, error message = 'No space left on device')")


def _leftovers(root: Path) -> list[str]:
    return sorted(str(p.relative_to(root)) for p in root.rglob("*") if p.is_file())


@pytest.mark.parametrize("where", ["frame", "flush"])
def test_disk_full_during_prepare_is_one_line_and_leaves_nothing(tmp_path, capsys, monkeypatch, where):
    """An injected ENOSPC from HDF5 (as h5py raises it) while writing frames or flushing at the end."""
    calls = {"n": 0}
    original = h5py.Dataset.__setitem__

    def failing_setitem(self, key, value):
        calls["n"] += 1
        if calls["n"] == 12:
            raise OSError(errno.ENOSPC, ENOSPC_MESSAGE)
        return original(self, key, value)

    def failing_flush(self):
        raise RuntimeError(f"Unable to synchronously flush file ({ENOSPC_MESSAGE})")

    if where == "frame":
        monkeypatch.setattr(h5py.Dataset, "__setitem__", failing_setitem)
    else:
        monkeypatch.setattr(h5py.File, "flush", failing_flush)
    out = tmp_path / "data"
    assert main([*PREPARE, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err == (f"depthbench prepare: error: {out / 'synthetic' / 'V1_01_easy.h5'}: cannot write: the disk is "
                   "full (ENOSPC)\n")
    assert _leftovers(out) == []


@pytest.mark.parametrize("compression", ["gzip", "lzf"])
def test_a_failed_write_closes_the_file_once_and_removes_it(tmp_path, monkeypatch, compression):
    """After the error the writer is closed: nothing is flushed again at exit (HDF5 crashed there).

    gzip frames are stored as encoded chunks (``_store_chunk``), lzf ones through h5py's writes."""
    path = tmp_path / "s.h5"
    w = SequenceWriter(path, dataset="d", sequence="s", K=np.diag([10.0, 10.0, 1.0]), width=8, height=4, channels=1,
                       compression=compression)
    w.add_frame(1, np.zeros((4, 8), np.uint8))

    def fail(*args):
        raise OSError(errno.ENOSPC, ENOSPC_MESSAGE)

    if compression == "gzip":
        monkeypatch.setattr(format_module, "_store_chunk", fail)
    else:
        monkeypatch.setattr(h5py.Dataset, "__setitem__", fail)
    with pytest.raises(OutputError, match=r"s\.h5: cannot write: the disk is full \(ENOSPC\)"):
        w.add_frame(2, np.zeros((4, 8), np.uint8))
    monkeypatch.undo()
    assert not w._f.id.valid and not path.exists() and not (tmp_path / "s.h5.partial").exists()
    w.abort()  # a second clean-up is harmless


def _can_mount_tmpfs() -> bool:
    if shutil.which("unshare") is None:
        return False
    probe = subprocess.run(["unshare", "-r", "-m", "sh", "-c", "mount -t tmpfs -o size=64k tmpfs /mnt || "
                            "mount -t tmpfs -o size=64k tmpfs /tmp"], capture_output=True)
    return probe.returncode == 0


@pytest.mark.skipif(not _can_mount_tmpfs(), reason="needs unshare -r -m to mount a private tmpfs")
def test_disk_full_on_a_real_small_tmpfs(tmp_path):
    """prepare into a 256 KB tmpfs: exit 2, one line naming the output, no segfault, nothing left."""
    mount = tmp_path / "small"
    mount.mkdir()
    script = (f"mount -t tmpfs -o size=256k tmpfs {mount} && "
              f"{sys.executable} -m depthbench.cli.main prepare synthetic --preset tiny --size 256x384 "
              f"--sequences V1_01_easy --no-progress --out {mount}/data; echo \"rc=$?\"; "
              f"find {mount} -type f")
    proc = subprocess.run(["unshare", "-r", "-m", "sh", "-c", script], capture_output=True, text=True, cwd=REPO,
                          timeout=300)
    lines = proc.stdout.strip().splitlines()
    assert lines == ["rc=2"], proc.stdout  # and no file left in the tmpfs
    assert proc.stderr == (f"depthbench prepare: error: {mount}/data/synthetic/V1_01_easy.h5: cannot write: the disk "
                           "is full (ENOSPC)\n")


# -- kill -9 ---------------------------------------------------------------------------------------
def _python(code: str) -> subprocess.Popen:
    env = dict(os.environ, PYTHONPATH=str(REPO))
    return subprocess.Popen([sys.executable, "-c", textwrap.dedent(code)], cwd=REPO, env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)


def _kill_when(proc: subprocess.Popen, marker: Path, timeout_s: float = 240.0) -> None:
    start = time.monotonic()
    while not marker.exists():
        if proc.poll() is not None:
            raise AssertionError(f"the process ended before the kill point: {proc.stderr.read()}")
        if time.monotonic() - start > timeout_s:
            proc.kill()
            raise AssertionError("the kill point was never reached")
        time.sleep(0.02)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert proc.returncode == -signal.SIGKILL


def test_kill_9_during_prepare_then_rerun_gives_the_same_file(tmp_path):
    out, ref, marker = tmp_path / "killed", tmp_path / "clean", tmp_path / "frame3"
    code = f"""
        import time
        from pathlib import Path
        from depthbench.datasets.format import SequenceWriter
        from depthbench.cli.main import main
        original = SequenceWriter.add_frame
        def add_frame(self, *args, **kwargs):
            i = original(self, *args, **kwargs)
            if i == 3:
                Path({str(marker)!r}).touch()
                time.sleep(600)
            return i
        SequenceWriter.add_frame = add_frame
        main({[*PREPARE, "--out", str(out)]!r})
    """
    _kill_when(_python(code), marker)
    final = out / "synthetic" / "V1_01_easy.h5"
    assert not final.exists() and (out / "synthetic" / "V1_01_easy.h5.partial").exists()
    assert main([*PREPARE, "--out", str(out)]) == 0
    assert main([*PREPARE, "--out", str(ref)]) == 0
    assert _leftovers(out) == ["synthetic/V1_01_easy.h5"]
    with h5py.File(final, "r") as a, h5py.File(ref / "synthetic" / "V1_01_easy.h5", "r") as b:
        for name in ("frames/t_ns", "frames/image", "frames/depth", "poses/gt", "poses/vio-sim", "imu/gyro"):
            np.testing.assert_array_equal(a[name][()], b[name][()])


#: A small task for the shared training loop whose steps draw from the torch, numpy and Python RNGs
#: (as augmentation does), so that a resume matches only if every RNG state was restored.
LOOP_TASK = """
import random
import numpy as np
import torch
from depthbench.methods.training import LoopConfig, fit, seed_everything

class Data(torch.utils.data.Dataset):
    def __len__(self):
        return 16
    def __getitem__(self, i):
        return {"x": torch.full((4,), float(i)), "y": torch.tensor([float(i % 3)])}

class Task:
    def __init__(self):
        seed_everything(0)  # as every method does before building its task
        self.nets = {"net": torch.nn.Linear(4, 1)}
    def modules(self):
        return self.nets
    def param_groups(self):
        return [{"params": list(self.nets["net"].parameters())}]
    def training_step(self, batch, step):
        noise = torch.rand(1) + float(np.random.rand()) + random.random()
        pred = self.nets["net"](batch["x"] * noise)
        return {"loss": ((pred - batch["y"]) ** 2).mean()}

CONFIG = LoopConfig(epochs=3, batch_size=4, lr=1e-2, seed=3)
"""


def test_kill_9_during_training_then_resume_gives_the_same_weights(tmp_path):
    from depthbench.methods.training import fit

    loop: dict = {}
    exec(LOOP_TASK, loop)
    task = loop["Task"]()
    fit(task, loop["Data"](), loop["CONFIG"], tmp_path / "a", progress=False)
    marker = tmp_path / "epoch2"
    code = LOOP_TASK + f"""
import time
from pathlib import Path
original = Task.training_step
def step(self, batch, k):
    if k == 5:  # inside epoch 2, after the checkpoint of epoch 1
        Path({str(marker)!r}).touch()
        time.sleep(600)
    return original(self, batch, k)
Task.training_step = step
fit(Task(), Data(), CONFIG, {str(tmp_path / "b")!r}, progress=False)
"""
    _kill_when(_python(code), marker)
    assert (tmp_path / "b" / "checkpoint.pt").exists()
    resumed = loop["Task"]()
    result = fit(resumed, loop["Data"](), loop["CONFIG"], tmp_path / "b", resume=True, progress=False)
    assert result["steps"] == 12
    for name, value in task.nets["net"].state_dict().items():
        assert torch.equal(value, resumed.nets["net"].state_dict()[name]), name
