"""biodyn._lazy: the packages' deferred attribute import (PEP 562)."""
import subprocess
import sys

import pytest

from biodyn._lazy import lazy_attributes


def test_a_lazy_name_loads_its_module_once_and_is_cached():
    ns: dict = {}
    getattr_, dir_ = lazy_attributes("biodyn", {"lazy_attributes": "_lazy"}, ns, ["lazy_attributes"])
    assert getattr_("lazy_attributes") is lazy_attributes
    assert ns["lazy_attributes"] is lazy_attributes  # cached: the next access bypasses __getattr__
    assert dir_() == ["lazy_attributes"]


def test_an_unknown_name_raises_attribute_error_naming_the_package_or_goes_to_missing():
    getattr_, _ = lazy_attributes("biodyn.io", {}, {}, [])
    with pytest.raises(AttributeError, match="'biodyn.io' has no attribute 'nope'"):
        getattr_("nope")
    getattr2, _ = lazy_attributes("biodyn.io", {}, {}, [], missing=lambda n: n.upper())
    assert getattr2("old") == "OLD"


def test_importing_the_packages_loads_none_of_their_lazy_modules():
    code = (
        "import sys, biodyn.io, biodyn.signal, biodyn.estimation, biodyn.pipeline, biodyn.engines\n"
        "lazy = {f'{p.__name__}.{m}' for p in (biodyn.io, biodyn.signal, biodyn.estimation, biodyn.pipeline,"
        " biodyn.engines) for m in p._LAZY.values()}\n"
        "print(sorted(lazy & set(sys.modules)))\n"
        "import biodyn.io as io; io.read_trc\n"
        "print('biodyn.io.opensim_files' in sys.modules)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split("\n")
    assert out[0] == "[]"
    assert out[1] == "True"
