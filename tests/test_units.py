"""core.mesh units check: an object whose size is implausible for its declared units is flagged,
with the unit that would make it plausible; plausible objects (and the examples) never are."""

from __future__ import annotations

import pytest
import trimesh

from core import plan
from core.examples import list_examples, load_example
from core.mesh import PLAUSIBLE_SIZE_M, UNITS, load_mesh, suggest_units, units_warning

SMALL = {"sampling": {"num_grasps": 4, "seed": 0}, "robustness": {"num_perturbations": 4}}


def _loaded(largest: float, units: str) -> trimesh.Trimesh:
    """A box whose file coordinates span ``largest`` (file units) on its longest side, loaded in ``units``."""
    box = trimesh.creation.box(extents=(largest, largest / 2, largest / 4))
    return load_mesh(box, units=units)


@pytest.mark.parametrize(
    ("file_size", "true_units", "declared", "words"),
    [
        (0.3, "m", "mm", ["0.3 mm across", "(mm)", "small", "read as metres it would be 300 mm", "units=m"]),
        (100.0, "mm", "m", ["100 m across", "(m)", "large", "read as millimetres it would be 100 mm",
                            "units=mm"]),
        (10.0, "cm", "m", ["10 m across", "read as centimetres it would be 100 mm", "units=cm"]),
        (4.0, "in", "m", ["4 m across", "read as inches it would be 102 mm", "units=in"]),
    ],
)
def test_implausible_size_suggests_the_unit_the_file_is_really_in(
    file_size: float, true_units: str, declared: str, words: list[str]
) -> None:
    warning, suggested = units_warning(_loaded(file_size, declared), declared)
    assert suggested == true_units
    assert warning is not None
    for word in words:
        assert word in warning, (word, warning)
    assert "plausible: 5 mm to 2 m" in warning


@pytest.mark.parametrize("units", sorted(UNITS))
def test_a_plausible_object_in_every_unit_gets_no_warning(units: str) -> None:
    file_size = 0.1 / UNITS[units]  # 100 mm across whatever the unit
    assert units_warning(_loaded(file_size, units), units) == (None, None)


def test_thresholds_are_inclusive_and_just_outside_them_warns() -> None:
    lo, hi = PLAUSIBLE_SIZE_M
    assert (lo, hi) == (0.005, 2.0)
    for size in (lo, hi):
        mesh = _loaded(size, "m")
        assert float(mesh.extents.max()) == size  # the box really is on the edge
        assert units_warning(mesh, "m") == (None, None)
    small, _ = units_warning(_loaded(0.00499, "m"), "m")
    large, _ = units_warning(_loaded(2.01, "m"), "m")
    assert small is not None and "4.99 mm across" in small and "small" in small
    assert large is not None and "2.01 m across" in large and "large" in large


def test_suggestion_prefers_the_unit_nearest_a_typical_size() -> None:
    # 0.3 mm declared mm: metres gives 300 mm, inches 7.6 mm (both plausible); 300 mm is nearer 100 mm
    assert suggest_units(0.0003, "mm") == "m"
    # 20 m declared m: cm gives 200 mm, mm 20 mm, inches 508 mm; 200 mm is nearest (×2)
    assert suggest_units(20.0, "m") == "cm"
    # just under 5 mm declared mm: inches 127 mm beats cm 49.9 mm
    assert suggest_units(0.00499, "mm") == "in"
    assert suggest_units(0.1, "mm") is None  # plausible: nothing to suggest


def test_no_unit_helps_says_so_without_a_suggestion() -> None:
    warning, suggested = units_warning(_loaded(1e-6, "m"), "m")  # 1 µm in metres: other units only shrink it
    assert suggested is None
    assert warning is not None and "no other unit makes it plausible" in warning
    warning, suggested = units_warning(_loaded(8000.0, "mm"), "mm")  # 8 m in mm: other units only grow it
    assert suggested is None and "8 m across" in warning


def test_examples_stored_in_metres_get_no_warning() -> None:
    names = [e["name"] for e in list_examples()]
    assert names
    for name in names:
        assert units_warning(load_example(name), "m") == (None, None), name


def test_plan_result_carries_the_warning_when_told_the_units() -> None:
    mesh = _loaded(0.3, "mm")  # the 0.3 m mallet uploaded as millimetres
    told = plan(mesh, SMALL, units="mm")
    assert any("units=m" in w and "0.3 mm across" in w for w in told.warnings), told.warnings
    assert not any("across" in w for w in plan(mesh, SMALL).warnings)  # units unknown: no claim


def test_plan_of_a_path_loads_it_in_the_given_units(tmp_path) -> None:
    path = tmp_path / "mallet.stl"
    trimesh.creation.box(extents=(0.3, 0.05, 0.05)).export(path)  # metres
    right = plan(path, SMALL, units="m")
    assert right.object.bounds[1][0] == pytest.approx(0.15)
    assert not any("across" in w for w in right.warnings)
    wrong = plan(path, SMALL, units="mm")
    assert wrong.object.bounds[1][0] == pytest.approx(0.00015)
    assert any("units=m" in w for w in wrong.warnings)
