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
        raise _invalid_body(str(exc)) from None
    except RecursionError:
        raise _invalid_body("body is nested too deeply") from None
    try:
        return model.model_validate(document)
    except RecursionError:
        raise _invalid_body("body is nested too deeply") from None
    except ValidationError as exc:
        errors = [{**e, "loc": ("body", *e["loc"])} for e in exc.errors(include_url=False)]
        raise RequestValidationError(errors) from None


def _invalid_body(message: str) -> RequestValidationError:
    return RequestValidationError([{"loc": ("body",), "msg": message, "type": "value_error"}])


BINARY_LAYOUT = (
    f"The binary form ({BINARY_MEDIA_TYPE}) is a safetensors file: every array of the document is one "
    "tensor (any tensor names; dtype and shape as the JSON form's datatype and shape), and the metadata "
    "key 'ifr.json' holds the rest of the document as JSON text, each array replaced by "
    '{"$array": "<tensor name>"}. No pickle; any safetensors writer can make one, e.g. '
    "safetensors.numpy.save({'points': P, 'centres': C, 'scales': S}, metadata={'ifr.json': "
    'json.dumps({"scene": {"points": {"$array": "points"}, "centres": {"$array": "centres"}, '
    '"scales": {"$array": "scales"}}})}). services.common.codec.pack builds it from a dict of ndarrays.'
)


def array_fields(model: type[BaseModel]) -> list[str]:
    """Dotted paths of the array fields of ``model`` and of the models it nests (the tensors of its
    binary form)."""
    schema = model.model_json_schema()
    definitions = schema.get("$defs", {})

    def walk(node: dict[str, Any], prefix: str, depth: int) -> list[str]:
        found: list[str] = []
        for name, prop in node.get("properties", {}).items():
            options = [prop, *prop.get("anyOf", [])]
            for option in options:
                ref = option.get("$ref", "")
                if "datatype" in option.get("properties", {}):
                    found.append(prefix + name)
                elif ref and depth < 4:
                    found += walk(definitions[ref.rsplit("/", 1)[-1]], f"{prefix}{name}.", depth + 1)
        return found

    return walk(schema, "", 0)


class BodyDoc(dict[str, Any]):
    """``openapi_extra`` that remembers its model, so the app factory can put the model (and what it
    nests) into the OpenAPI components that the ``$ref`` names: FastAPI registers only declared bodies."""

    def __init__(self, model: type[BaseModel]) -> None:
        tensors = array_fields(model)
        binary = {
            "schema": {"type": "string", "format": "binary", "description": BINARY_LAYOUT},
            "x-ifr-tensors": tensors,
        }
        description = f"JSON, or the binary form with the arrays {', '.join(tensors)} as tensors. {BINARY_LAYOUT}"
        super().__init__(
            requestBody={
                "required": True,
                "description": description if tensors else "JSON, or the same document in the binary form.",
                "content": {
                    "application/json": {"schema": {"$ref": f"#/components/schemas/{model.__name__}"}},
                    BINARY_MEDIA_TYPE: binary,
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
