"""Which of a parameter's stated values to take: ``nominal`` or ``actual`` (a module of
its own, without numpy or pydantic, so that the CLI can name the choices when it starts)."""

from typing import Literal

Which = Literal["nominal", "actual"]
WHICH = ("nominal", "actual")
