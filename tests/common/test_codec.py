import json

import numpy as np
import pytest
from pydantic import BaseModel, ValidationError

from services.common.codec import Array, CodecError, array_to_wire, pack, unpack, wire_to_array


class Cloud(BaseModel):
    name: str
    points: Array


def test_json_form_round_trips_dtype_and_shape() -> None:
    a = np.arange(24, dtype=np.float32).reshape(2, 4, 3)
    wire = json.loads(json.dumps(array_to_wire(a)))
    assert wire["datatype"] == "FP32" and wire["shape"] == [2, 4, 3]
    back = wire_to_array(wire)
    assert back.dtype == np.float32 and np.array_equal(back, a)


def test_binary_document_keeps_arrays_and_the_rest() -> None:
    doc = {"scene": "k-1", "objects": [{"id": 3, "pts": np.ones((5, 3), np.float32)}], "mask": np.eye(2, dtype=bool)}
    back = unpack(pack(doc))
    assert back["scene"] == "k-1" and back["objects"][0]["id"] == 3
    assert back["objects"][0]["pts"].shape == (5, 3) and back["mask"].dtype == np.bool_


def test_pydantic_field_accepts_both_forms_and_emits_json_form() -> None:
    pts = np.zeros((4, 3), np.float32)
    from_json = Cloud.model_validate({"name": "a", "points": array_to_wire(pts)})
    from_binary = Cloud.model_validate(unpack(pack({"name": "a", "points": pts})))
    assert np.array_equal(from_json.points, from_binary.points)
    assert from_json.model_dump(mode="json")["points"]["shape"] == [4, 3]


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_values_are_rejected_with_the_field_named(bad: float) -> None:
    wire = array_to_wire(np.array([[0.0, bad, 1.0]], np.float32))
    with pytest.raises(ValidationError) as err:
        Cloud.model_validate({"name": "a", "points": wire})
    assert err.value.errors()[0]["loc"] == ("points",)
    assert "NaN or infinite" in str(err.value)


def test_shape_and_data_length_must_agree() -> None:
    with pytest.raises(CodecError, match="needs 6"):
        wire_to_array({"datatype": "FP32", "shape": [2, 3], "data": [1.0, 2.0]})
    with pytest.raises(CodecError, match="unknown datatype"):
        wire_to_array({"datatype": "COMPLEX", "shape": [1], "data": [1]})


def test_garbage_is_not_a_binary_document() -> None:
    with pytest.raises(CodecError):
        unpack(b"\x00\x01 definitely not safetensors")


def test_unsupported_dtype_cannot_travel() -> None:
    with pytest.raises(CodecError, match="cannot travel"):
        pack({"x": np.zeros(2, dtype=np.complex64)})
