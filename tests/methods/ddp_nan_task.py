"""Launched by test_distributed.py under torchrun (not a test module): a tiny regression task whose
loss is NaN on rank 1 only, at step 1. Each rank writes what the loop did to ``OUT/rank<r>.json``."""

from __future__ import annotations

import json
import os
import sys

import torch
from torch import nn

from depthbench.methods.training import LoopConfig, dist_context, finish_distributed, fit


class _Data(torch.utils.data.Dataset):
    def __len__(self):
        return 16

    def __getitem__(self, k):
        x = torch.full((2,), float(k))
        return {"x": x, "y": x.sum(dim=0, keepdim=True)}


class _Task:
    def __init__(self):
        torch.manual_seed(0)
        self.nets = {"net": nn.Linear(2, 1)}

    def modules(self):
        return self.nets

    def param_groups(self):
        return [{"params": list(self.nets["net"].parameters())}]

    def training_step(self, batch, step):
        loss = ((self.nets["net"](batch["x"]) - batch["y"]) ** 2).mean()
        if int(os.environ["RANK"]) == 1 and step == 1:
            loss = loss * float("nan")
        return {"loss": loss}


def main(out: str) -> None:
    ctx = dist_context()
    task = _Task()
    result = fit(task, _Data(), LoopConfig(epochs=1, batch_size=2, lr=1e-2), out, progress=False, ctx=ctx)
    net = task.nets["net"]
    params = net.weight.detach().flatten().tolist() + net.bias.detach().tolist()
    with open(os.path.join(out, f"rank{ctx.rank}.json"), "w") as f:
        json.dump({"skipped": result["skipped_non_finite"], "steps": result["steps"], "params": params,
                   "module_back": type(net) is nn.Linear}, f)
    finish_distributed(ctx)


if __name__ == "__main__":
    main(sys.argv[1])
