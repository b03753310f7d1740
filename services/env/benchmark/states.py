"""Object-state vocabulary (AI2-THOR names where one fits) and the effects that change states.

An effect is always defined relative to the responder's INITIAL state, so that acting on a trigger
gives the same observation every time, whatever was touched before.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

# AI2-THOR's names, plus two this benchmark needs: isCold (AI2-THOR models it as a temperature)
# and isHung (a roll or towel on its holder), isWrittenOn (a page that a pen marks), isHot (a pan on a
# lit burner).
STATES: tuple[str, ...] = (
    "isToggled",
    "isOpen",
    "isSliced",
    "isCooked",
    "isFilled",
    "isDirty",
    "isCold",
    "isHung",
    "isWrittenOn",
    "isHot",
)

EffectKind = Literal["flip", "set_true", "set_false"]


@dataclass(frozen=True)
class Effect:
    """What acting on a trigger does to one state of a responder."""

    state: str
    kind: EffectKind

    def apply(self, initial: bool) -> bool:
        if self.kind == "flip":
            return not initial
        return self.kind == "set_true"

    def initial_value(self) -> bool | None:
        """The initial value this effect needs to cause a visible change (None: any)."""
        if self.kind == "flip":
            return None
        return self.kind == "set_false"


TOGGLE = Effect("isToggled", "flip")
OPEN = Effect("isOpen", "flip")
SLICE = Effect("isSliced", "set_true")
COOK = Effect("isCooked", "set_true")
FILL = Effect("isFilled", "set_true")
EMPTY = Effect("isFilled", "set_false")
CLEAN = Effect("isDirty", "set_false")
CHILL = Effect("isCold", "set_true")
HANG = Effect("isHung", "flip")  # the holder takes down / puts back what hangs on it
HEAT = Effect("isHot", "set_true")
WRITE = Effect("isWrittenOn", "set_true")
