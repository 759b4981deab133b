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


def test_biodyn_id_on_a_trc_trial_loads_neither_the_marker_defined_model_nor_vaughans_regressions():
    """``biodyn id`` imports these only where it uses them (a C3D static with Plug-in Gait measurements; leg
    measurements given to ``segments18_spec``): the start-up of every other trial skips them."""
    code = (
        "import sys, biodyn.pipeline._id, biodyn.pipeline._backends._gait18\n"
        "from biodyn.engines import build_18seg\n"
        "build_18seg(height_m=1.8, mass_kg=72.6)\n"
        "print(sorted({'biodyn.models.marker_model', 'biodyn.anthropometry.vaughan'} & set(sys.modules)))\n"
        "from biodyn.anthropometry.vaughan import LowerLimbMeasurements\n"
        "from biodyn.models.segments18 import segments18_spec\n"
        "m = LowerLimbMeasurements(thigh_length_m=0.44, mid_thigh_circumference_m=0.52, calf_length_m=0.43,"
        " calf_circumference_m=0.38, foot_length_m=0.27, malleolus_height_m=0.072, malleolus_width_m=0.072,"
        " foot_breadth_m=0.10)\n"
        "s0, s1 = segments18_spec(height_m=1.8, mass_kg=72.6), segments18_spec(height_m=1.8, mass_kg=72.6,"
        " measurements=m)\n"
        "mass = [{g.name: g.mass for g in s.segments}['thigh_r'] for s in (s0, s1)]\n"
        "print(mass[0] != mass[1])\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split("\n")
    assert out[0] == "[]"
    assert out[1] == "True"  # with measurements the thighs come from Vaughan's regressions
