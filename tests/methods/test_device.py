"""Device selection and mixed precision: resolve_device, amp, the Autocast wrapper, the loop, the CLI."""

from __future__ import annotations

import pytest
import torch
from torch import nn
from torch.utils.data import Dataset

from depthbench.cli.main import main
from depthbench.core.errors import ConfigError
from depthbench.methods.device import Autocast, amp_dtype, autocast_module, resolve_device
from depthbench.methods.training import LoopConfig, NetworkTask, fit, unwrap


@pytest.fixture
def two_gpus(monkeypatch):
    """Pretend CUDA is available with two devices (nothing is allocated on them)."""
    monkeypatch.setattr(torch.cuda, "is_available", lambda: True)
    monkeypatch.setattr(torch.cuda, "device_count", lambda: 2)


def test_resolve_device_without_cuda():
    assert torch.cuda.is_available() is False  # the test machine
    assert resolve_device("auto") == torch.device("cpu") == resolve_device("cpu")
    with pytest.raises(ConfigError, match=r"^device 'cuda': CUDA is not available \(torch .*, "
                                          r"torch\.cuda\.is_available\(\) is False\); use --device cpu or auto$"):
        resolve_device("cuda")
    with pytest.raises(ConfigError, match=r"^device must be auto, cpu, cuda or cuda:N, got 'gpu'$"):
        resolve_device("gpu")


def test_resolve_device_with_cuda(two_gpus):
    assert resolve_device("auto") == torch.device("cuda:0") == resolve_device("cuda")
    assert resolve_device("cuda:1") == torch.device("cuda:1")
    assert resolve_device("cpu") == torch.device("cpu")
    assert resolve_device("cuda", local_rank=1) == torch.device("cuda:1")  # torchrun: the process's GPU
    with pytest.raises(ConfigError, match=r"device 'cuda:2': only 2 CUDA device\(s\) visible"):
        resolve_device("cuda:2")
    with pytest.raises(ConfigError, match=r"under torchrun each process uses its LOCAL_RANK GPU"):
        resolve_device("cuda:1", local_rank=0)


def test_amp_modes(monkeypatch):
    cpu, gpu = torch.device("cpu"), torch.device("cuda:0")
    assert amp_dtype("off", gpu) is None and amp_dtype("auto", cpu) is None
    assert amp_dtype("bf16", cpu) is torch.bfloat16 and amp_dtype("fp16", gpu) is torch.float16
    monkeypatch.setattr(torch.cuda, "is_bf16_supported", lambda *a, **k: True)
    assert amp_dtype("auto", gpu) is torch.bfloat16
    monkeypatch.setattr(torch.cuda, "is_bf16_supported", lambda *a, **k: False)
    assert amp_dtype("auto", gpu) is None
    with pytest.raises(ConfigError, match=r"amp must be one of off, auto, bf16, fp16, got 'half'"):
        amp_dtype("half", cpu)
    with pytest.raises(ConfigError, match=r"config: loop\.amp must be one of off, auto, bf16, fp16, got 'half'"):
        from depthbench.core.config import from_dict

        from_dict(LoopConfig, {"amp": "half"})
    with pytest.raises(ConfigError, match=r"loop\.device must be auto, cpu, cuda or cuda:N, got 'tpu'"):
        LoopConfig(device="tpu")


def test_autocast_wrapper_runs_the_network_in_bf16_and_returns_float32():
    torch.manual_seed(0)
    conv = nn.Conv2d(3, 4, 3, padding=1)
    seen = []
    conv.register_forward_hook(lambda m, i, o: seen.append(o.dtype))
    x = torch.randn(2, 3, 8, 8)
    wrapped = autocast_module(conv, torch.bfloat16, torch.device("cpu"))
    assert isinstance(wrapped, Autocast) and unwrap(wrapped) is conv
    assert autocast_module(conv, None, torch.device("cpu")) is conv
    out = wrapped(x)
    full = conv(x)
    assert seen == [torch.bfloat16, torch.float32]
    assert out.dtype == torch.float32 and not torch.equal(out, full)
    assert torch.allclose(out, full, atol=0.05, rtol=0.02)  # bf16: about three significant digits
    assert list(wrapped.state_dict()) == ["module.weight", "module.bias"]  # the loop checkpoints unwrapped


class _Ones(Dataset):
    def __len__(self):
        return 10

    def __getitem__(self, k):
        return {"x": torch.ones(1, 4, 4)}


class _Task(NetworkTask):
    """Loss = ``weight`` x the network's output sum; records the dtype the convolution ran in."""

    def __init__(self, weight: float):
        torch.manual_seed(0)
        super().__init__(None, nn.Conv2d(1, 1, 3, padding=1))
        self.weight, self.dtypes = weight, []
        self.nets["network"].register_forward_hook(lambda m, i, o: self.dtypes.append(o.dtype))

    def training_step(self, batch, step):
        out = self.nets["network"](batch["x"])
        assert out.dtype == torch.float32  # the loss is computed in full precision
        return {"loss": self.weight * out.sum()}


def test_fit_with_bf16_autocast_on_cpu(tmp_path):
    task = _Task(1.0)
    before = task.nets["network"].weight.detach().clone()
    result = fit(task, _Ones(), LoopConfig(epochs=1, batch_size=2, lr=0.1, device="cpu", amp="bf16"), tmp_path,
                 progress=False)
    assert result["steps"] == 5 and result["skipped_non_finite"] == 0
    assert set(task.dtypes) == {torch.bfloat16}
    net = task.nets["network"]
    assert type(net) is nn.Conv2d  # the loop's Autocast wrapper lived for the run only
    assert net.weight.dtype == torch.float32 and not torch.equal(net.weight.detach(), before)
    assert "network" in torch.load(tmp_path / "checkpoint.pt", weights_only=False)["modules"]


def test_fit_with_fp16_scales_the_loss_and_skips_overflows_without_counting_them(tmp_path):
    # d loss / d weight (centre tap) = 100 x 16 pixels; times the scaler's initial 2^16 it overflows
    # float16 (max 65504) until the scale is 2^5: the first 11 batches are skipped while the
    # scaler halves its scale, the other 9 update the weights
    task = _Task(100.0)
    weights = []
    step = task.training_step

    def recording(batch, k):
        weights.append(unwrap(task.nets["network"]).weight.detach().clone())
        return step(batch, k)

    task.training_step = recording
    result = fit(task, _Ones(), LoopConfig(epochs=2, batch_size=1, lr=0.1, device="cpu", amp="fp16"), tmp_path,
                 progress=False)
    assert set(task.dtypes) == {torch.float16}
    # counted as non-finite batches, 11 of 20 would have stopped the run (more than max(3, 10 // 10))
    assert result["steps"] == 20 and result["skipped_non_finite"] == 0
    updated = [int(not torch.equal(a, b)) for a, b in zip(weights, weights[1:])]
    assert updated == [0] * 11 + [1] * 8


def test_cli_device(synthetic_root, tiny_checkpoint, tmp_path, capsys):
    common = ["--preset", "tiny", "--dataset", "synthetic", "--no-progress", "--set", f"data.root={synthetic_root}",
              "--set", f"student.checkpoint={tiny_checkpoint}", "--set", f"teacher.checkpoint={tiny_checkpoint}"]
    run_dir = tmp_path / "gpu"
    assert main(["run", "selftune", *common, "--device", "cuda", "--run-dir", str(run_dir)]) == 2
    err = capsys.readouterr().err
    assert err == ("depthbench run: error: device 'cuda': CUDA is not available "
                   f"(torch {torch.__version__}, torch.cuda.is_available() is False); use --device cpu or auto\n")
    assert not run_dir.exists()
    assert main(["run", "selftune", *common, "--device", "tpu"]) == 2
    assert "loop.device must be auto, cpu, cuda or cuda:N, got 'tpu'" in capsys.readouterr().err
    assert main(["run", "pretrain-teacher", "--preset", "tiny", "--device", "tpu"]) == 2
    assert "loop.device must be auto" in capsys.readouterr().err
    median = tmp_path / "median"
    assert main(["run", "teacher-median", "--preset", "tiny", "--dataset", "synthetic", "--no-progress",
                 "--set", f"data.root={synthetic_root}", "--set", f"teacher.checkpoint={tiny_checkpoint}",
                 "--set", "teacher.network=tiny", "--device", "cpu", "--run-dir", str(median)]) == 0
    assert "device: cpu" in (median / "config.yaml").read_text()
