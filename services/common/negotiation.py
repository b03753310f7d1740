"""JSON or binary, chosen per request, at the edge of a route: ``respond`` encodes a response model,
``parse_body`` decodes a request body into one. Binary is asked for with
``Accept: application/x-safetensors`` or ``?format=binary``, and sent with that Content-Type."""

from __future__ import annotations

import json
from typing import Any, TypeVar

from fastapi import Request, Response
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from pydantic import BaseModel, ValidationError

from services.common.codec import BINARY_MEDIA_TYPE, CodecError, pack, unpack
from services.common.errors import ApiError

M = TypeVar("M", bound=BaseModel)

BINARY_RESPONSE_DOC: dict[int | str, dict[str, Any]] = {
    200: {
        "content": {
            BINARY_MEDIA_TYPE: {
                "schema": {"type": "string", "format": "binary"},
                "description": "The same document as the JSON answer: a safetensors file, arrays as "
                "tensors, the rest as JSON in the metadata key 'ifr.json'. Ask with "
                f"'Accept: {BINARY_MEDIA_TYPE}' or '?format=binary'.",
            }
        }
    }
}


def wants_binary(request: Request) -> bool:
    fmt = request.query_params.get("format")
    if fmt is not None and fmt not in {"json", "binary"}:
        raise ApiError(422, "validation_error", "format must be 'json' or 'binary'")
    return fmt == "binary" or BINARY_MEDIA_TYPE in request.headers.get("accept", "")


def respond(request: Request, model: BaseModel, status_code: int = 200) -> Response:
    if wants_binary(request):
        return Response(pack(model.model_dump(mode="python")), status_code, media_type=BINARY_MEDIA_TYPE)
    return JSONResponse(model.model_dump(mode="json"), status_code)


async def parse_body(request: Request, model: type[M]) -> M:
    """Decode a JSON or binary body and validate it; errors are 422s naming the field."""
    raw = await request.body()
    content_type = request.headers.get("content-type", "").split(";")[0].strip()
    try:
        if content_type == BINARY_MEDIA_TYPE:
            document: Any = unpack(raw)
        elif content_type in {"", "application/json"}:
            document = json.loads(raw or b"null")
        else:
            raise ApiError(
                415, "unsupported_media_type", f"send application/json or {BINARY_MEDIA_TYPE}"
            )
    except (CodecError, ValueError) as exc:
        raise RequestValidationError([{"loc": ("body",), "msg": str(exc), "type": "value_error"}]) from None
    try:
        return model.model_validate(document)
    except ValidationError as exc:
        errors = [{**e, "loc": ("body", *e["loc"])} for e in exc.errors(include_url=False)]
        raise RequestValidationError(errors) from None


class BodyDoc(dict[str, Any]):
    """``openapi_extra`` that remembers its model, so the app factory can put the model (and what it
    nests) into the OpenAPI components that the ``$ref`` names: FastAPI registers only declared bodies."""

    def __init__(self, model: type[BaseModel]) -> None:
        super().__init__(
            requestBody={
                "required": True,
                "content": {
                    "application/json": {"schema": {"$ref": f"#/components/schemas/{model.__name__}"}},
                    BINARY_MEDIA_TYPE: {"schema": {"type": "string", "format": "binary"}},
                },
            }
        )
        self.model = model


def body_doc(model: type[BaseModel]) -> BodyDoc:
    """``openapi_extra`` for a route that reads its body with ``parse_body``: documents both encodings."""
    return BodyDoc(model)


def register_body_schemas(spec: dict[str, Any], models: list[type[BaseModel]]) -> None:
    """Add ``models`` and their nested definitions to ``spec``'s components (in place)."""
    components = spec.setdefault("components", {}).setdefault("schemas", {})
    for model in models:
        schema = model.model_json_schema(ref_template="#/components/schemas/{model}")
        for name, definition in schema.pop("$defs", {}).items():
            components.setdefault(name, definition)
        components.setdefault(model.__name__, schema)
