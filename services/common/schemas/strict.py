"""The base of every request model: unknown fields are refused and nothing is coerced.

A typo (``budjet``) must be a 422, never a request served without the field; ``"5"``, ``true`` and
``1.0`` are not the integer 5. Rules over several fields raise ``fields_error`` so the 422 names each
field involved instead of "body".
"""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict
from pydantic_core import PydanticCustomError


class StrictModel(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True)


def fields_error(fields: tuple[str, ...], message: str) -> PydanticCustomError:
    """A whole-body rule broken: the error handler reports it once per field of ``fields``."""
    return PydanticCustomError("fields_rule", message, {"fields": ",".join(fields)})
