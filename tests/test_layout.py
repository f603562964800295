"""The named layout of the kernel's constants (coordpf_env.layout, step_kernel.FLEET).

Each part declares its fields; the offsets follow from the sizes, the packed array
holds every value where its name says, and a value that does not fit its field is
refused instead of spilling into the next one.
"""

from __future__ import annotations

import dataclasses
from typing import ClassVar

import numpy as np
import pytest

from coordpf_env import step_kernel as SK
from coordpf_env.conditions import CURRENTS, ShearCurrent
from coordpf_env.core import FleetCore
from coordpf_env.layout import Field, Layout
from coordpf_env.reward import PENALTIES, SCALES, TERMS
from coordpf_env.scenario import get_scenario
from coordpf_env.vehicles import AUV3DOF, MODELS


def test_offsets_follow_the_declared_sizes() -> None:
    lay = Layout("demo", (Field("a", 1, ""), Field("b", 3, ""), Field("c", 2, "")))
    assert (lay["a"], lay["b"], lay["c"], lay.size) == (0, 1, 4, 6)
    arr = lay.pack({"a": 7.0, "b": [1.0, 2.0], "c": (5.0, 6.0)})
    np.testing.assert_array_equal(arr, [7.0, 1.0, 2.0, 0.0, 5.0, 6.0])  # b padded


def test_every_field_of_the_fleet_layout_has_its_own_slots() -> None:
    """No two fields share a slot, and every slot belongs to a field."""
    owner = np.full(SK.FLEET.size, -1)
    for k, f in enumerate(SK.FLEET.fields):
        start = SK.FLEET[f.name]
        assert (owner[start:start + f.size] == -1).all(), f.name
        owner[start:start + f.size] = k
    assert (owner >= 0).all()


def test_part_sizes_come_from_their_declarations() -> None:
    sizes = {f.name: f.size for f in SK.FLEET.fields}
    assert sizes["vehicle_params"] == max(len(m.kernel_fields) for m in MODELS.values()) == 9
    assert sizes["current_params"] == max(c.KERNEL_SIZE for c in CURRENTS.values()) == 7
    assert sizes["weights"] == len(PENALTIES) + 1 == len(TERMS) - 1
    assert sizes["scales"] == len(PENALTIES)


@pytest.mark.parametrize("name", ["paper", "paper_dynamic", "paper_auv", "racetrack",
                                  "paper_harsh"])
def test_a_fleet_packs_its_values_by_name(name: str) -> None:
    """Read back by offset, the constants are the scenario's own numbers."""
    sc = get_scenario(name)
    core = FleetCore(sc)
    fleet, vehicles = core.kernel
    assert fleet.shape == (SK.FLEET.size,)
    assert fleet[SK.MODEL] == sc.vehicle.code
    assert fleet[SK.SUBSTEP] == sc.dt / sc.substeps and fleet[SK.TARGET_GAIN] == sc.k1
    assert fleet[SK.COORDINATION_GAIN] == sc.k_v and fleet[SK.CORRIDOR] == sc.corridor
    assert fleet[SK.MAX_STEPS] == sc.max_steps
    assert tuple(fleet[SK.INPUT_MAX:SK.INPUT_MAX + 2]) == core.input_max
    params = sc.vehicle.kernel_params()
    np.testing.assert_array_equal(fleet[SK.VEHICLE_PARAMS:SK.VEHICLE_PARAMS + len(params)],
                                  params)
    for k, p in enumerate(PENALTIES):
        assert fleet[SK.WEIGHTS + k] == getattr(sc.reward, p.term)
        assert fleet[SK.SCALES + k] == SCALES[p.term]
    assert fleet[SK.WEIGHTS + len(PENALTIES)] == sc.reward.effort
    np.testing.assert_array_equal(vehicles[SK.OFFSET_ROW], sc.offsets)
    np.testing.assert_array_equal(vehicles[SK.FOLLOWER_ROW], np.arange(sc.n_vehicles) > 0)


def test_shear_current_parameters_sit_in_their_field() -> None:
    sc = get_scenario("paper_current", conditions=dataclasses.replace(
        get_scenario("paper_current").conditions,
        current=ShearCurrent(speed=0.2, direction=0.3, gradient=0.01, max_flow=0.5)))
    fleet, _ = FleetCore(sc).kernel
    kind, params = sc.conditions.current.kernel_params()
    assert fleet[SK.CURRENT] == kind
    np.testing.assert_array_equal(fleet[SK.CURRENT_PARAMS:SK.CURRENT_PARAMS + 7], params)


def test_a_value_longer_than_its_field_is_refused() -> None:
    """A model with more parameters than the layout declares cannot overwrite the next
    field: packing it raises, naming the field."""

    @dataclasses.dataclass(frozen=True)
    class BigAUV(AUV3DOF):
        kernel_fields: ClassVar[tuple[str, ...]] = (*AUV3DOF.kernel_fields, "mass")

    sc = get_scenario("paper_auv", vehicle=BigAUV())
    with pytest.raises(ValueError, match=r"fleet constants\.vehicle_params: 10 value\(s\)"):
        FleetCore(sc)


def test_bad_layouts_and_values_raise() -> None:
    with pytest.raises(ValueError, match="declared twice"):
        Layout("demo", (Field("a", 1, ""), Field("a", 1, "")))
    with pytest.raises(ValueError, match="size must be >= 1"):
        Layout("demo", (Field("a", 0, ""),))
    lay = Layout("demo", (Field("a", 1, ""), Field("b", 2, "")))
    with pytest.raises(ValueError, match=r"unknown field\(s\) \['c'\], missing field\(s\) \['b'\]"):
        lay.pack({"a": 1.0, "c": 2.0})
    with pytest.raises(ValueError, match=r"demo\.b: 3 value\(s\)"):
        lay.pack({"a": 1.0, "b": [1.0, 2.0, 3.0]})
    rows = Layout("rows", (Field("d", 1, ""),))
    with pytest.raises(ValueError, match=r"rows\.d: must be one row of 3 values"):
        rows.pack_rows({"d": [1.0, 2.0]}, 3)
