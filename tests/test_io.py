"""Aircraft files: the shipped data and clear errors for bad input."""

import re
from pathlib import Path

import jax
import numpy as np
import pytest
from tolerances import F32_IDENTITY

import jaxflight as jf

DATA = Path(jf.__file__).parent / "data" / "bourg.toml"


def write_variant(tmp_path, old, new, count=1):
    text = DATA.read_text()
    assert old in text, old
    path = tmp_path / "plane.toml"
    path.write_text(text.replace(old, new, count))
    return path


def test_bourg_loads_in_si_and_matches_file_numbers():
    a = jf.bourg()
    assert a.num_elements == 8 and a.element_names[6] == "fin"
    assert float(a.area[0]) == pytest.approx(31.2 * 0.3048**2)
    # the default's engine: a 180 hp propeller with 520 lbf static thrust (the seed's variant: 3000 lbf constant)
    assert float(a.max_thrust) == 0.0
    assert float(a.power) == pytest.approx(180 * 745.69987158227022)
    assert float(a.static_thrust) == pytest.approx(520 * 4.4482216152605)
    np.testing.assert_allclose(np.asarray(a.tables.aspect_ratio), [5.77] * 4 + [4.63] * 2 + [2.0, 0.0], rtol=F32_IDENTITY)
    assert float(jf.bourg("seed").max_thrust) == pytest.approx(3000 * 4.4482216152605)


def test_user_aircraft_with_any_number_of_elements(tmp_path):
    path = tmp_path / "glider.toml"
    path.write_text("""
name = "glider"
[units]
length = "m"
mass = "kg"
force = "N"
angle = "deg"
[propulsion]
max_thrust = 0.0
[tables.flat]
alpha = [-10.0, 0.0, 10.0]
cl = [-1.0, 0.0, 1.0]
cd = [0.05, 0.01, 0.05]
[[elements]]
name = "wing"
mass = 50.0
position = [0.0, 0.0, 0.0]
inertia = [10.0, 5.0, 15.0]
area = 10.0
table = "flat"
[[elements]]
name = "pod"
mass = 20.0
position = [1.0, 0.0, 0.0]
inertia = [1.0, 1.0, 1.0]
area = 0.5
drag_coefficient = 0.3
""")
    a = jf.load_aircraft(path)
    assert a.num_elements == 2
    assert float(a.mass) == 70.0
    out = jf.loads(a, jf.initial_state(airspeed=30.0), jf.Controls())
    assert np.all(np.isfinite(np.asarray(out.force)))


BAD = [
    ('mass = 6.56\n', '', "elements[0].mass", "missing"),
    ('name = "port aileron"\n', 'name = "port aileron"\ncolour = "red"\n', "elements[0].colour", "unknown field"),
    ("mass = 6.56\n", 'mass = "heavy"\n', "elements[0].mass", "must be a number"),
    ("mass = 6.56\n", "mass = -6.56\n", "elements[0].mass", "must be > 0"),
    ("mass = 6.56\n", "mass = 0.0\n", "elements[0].mass", "must be > 0"),
    ("area = 31.2\n", "area = 0.0\n", "elements[0].area", "must be > 0"),
    ("alpha    = [-8.0, -4.0, 0.0", "alpha    = [-8.0, -4.0, -4.0", "tables.cambered.alpha", "strictly increasing"),
    ("cl       = [-0.54, -0.2, 0.2, 0.57, 0.92, 1.21, 1.43, 1.4, 1.0]",
     "cl       = [-0.54, -0.2, 0.2, 0.57, 0.92, 1.21, 1.43, 1.4]", "tables.cambered.cl", "has 8 values"),
    ("cd       = [0.01,", "cd       = [nan,", "tables.cambered.cd[0]", "must be finite"),
    ("incidence = -3.5\n", "incidence = nan\n", "elements[0].incidence", "must be finite"),
    ('length = "ft"', 'length = "furlong"', "units.length", "unknown unit"),
    ('table = "cambered"\naspect_ratio = 5.77\nspan_efficiency = 0.85\nstall_warning = true\n'
     'deflection = { aileron = 1.0 }',
     'table = "wing"\nstall_warning = true\ndeflection = { aileron = 1.0 }', "elements[0].table", "no table named"),
    ("deflection = { aileron = 1.0 }", "deflection = { spoiler = 1.0 }", "elements[0].deflection.spoiler",
     "unknown control"),
    ("position = [14.5, 12.0, 2.5]", "position = [14.5, 12.0]", "elements[0].position", "must have 3 entries"),
]


@pytest.mark.parametrize("old,new,field,message", BAD)
def test_bad_files_give_one_clear_error(tmp_path, old, new, field, message):
    path = write_variant(tmp_path, old, new)
    with pytest.raises(jf.AircraftFileError) as info:
        jf.load_aircraft(path)
    text = str(info.value)
    assert str(path) in text and f"'{field}'" in text and message in text
    assert info.value.field == field
    # Raised on the host before any JAX code: no JAX frames in the traceback.
    frames = [str(entry.path) for entry in info.traceback]
    assert not any(re.search(r"[/\\]jax[/\\]", f) for f in frames)


def test_not_toml(tmp_path):
    path = tmp_path / "broken.toml"
    path.write_text("name = [unclosed\n")
    with pytest.raises(jf.AircraftFileError, match="not valid TOML"):
        jf.load_aircraft(path)


def test_seed_variant_and_unknown_variant():
    assert float(jf.bourg("seed").tables.cl[6, 0, 0]) == pytest.approx(0.16)
    with pytest.raises(ValueError, match="variant"):
        jf.bourg("modern")


def test_loaded_aircraft_follows_x64():
    with jax.enable_x64(True):
        assert jf.bourg().mass.dtype == np.float64
    assert jf.bourg().mass.dtype == np.float32
