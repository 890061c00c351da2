from __future__ import annotations

import subprocess
import sys

import pytest

from depthbench.core.errors import NotBuiltError, RegistryError
from depthbench.core.registry import Registry


def test_lazy_declare_imports_on_get():
    reg = Registry("thing")
    reg.declare("json-dumps", "json:dumps", "serialise")
    assert reg.names() == ["json-dumps"] and not reg.entry("json-dumps").loaded
    import json

    assert reg.get("json-dumps") is json.dumps and reg.entry("json-dumps").loaded


def test_listing_does_not_import_plugins():
    code = ("import sys; from depthbench.cli.main import main; main(['list']); "
            "heavy = [m for m in ('depthbench.methods.selftune', 'depthbench.datasets.euroc', 'torch', 'h5py') "
            "if m in sys.modules]; print('HEAVY', heavy)")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert "selftune" in proc.stdout and "teacher-median" in proc.stdout and "euroc" in proc.stdout
    assert proc.stdout.strip().splitlines()[-1] == "HEAVY []"


def test_duplicates_rejected():
    reg = Registry("method")
    reg.declare("a", "json:dumps")
    with pytest.raises(RegistryError, match="method 'a' is already registered"):
        reg.declare("a", "json:loads")
    with pytest.raises(RegistryError, match="already registered"):
        reg.add("a", object())


def test_unknown_name_lists_known_and_suggests():
    reg = Registry("method")
    reg.declare("selftune", "json:dumps")
    reg.declare("monodepth2", "json:loads")
    with pytest.raises(RegistryError) as info:
        reg.get("selftun")
    assert str(info.value) == "unknown method 'selftun' (did you mean 'selftune'?); known: selftune, monodepth2"


def test_planned_and_broken_targets():
    reg = Registry("dataset")
    reg.declare("later", "json:dumps", status="planned")
    with pytest.raises(NotBuiltError, match="dataset 'later' is planned"):
        reg.get("later")
    reg.declare("broken", "json:no_such_thing")
    with pytest.raises(RegistryError, match="module json has no attribute 'no_such_thing'"):
        reg.get("broken")
    with pytest.raises(RegistryError, match="target must be 'module:attribute'"):
        reg.declare("bad", "json.dumps")


def test_decorator_registers_object():
    reg = Registry("method")

    @reg.register("mine")
    class Mine:
        """My own method."""

    assert reg.get("mine") is Mine and reg.entry("mine").summary == "My own method."
