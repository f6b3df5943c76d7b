"""The ground controllers quadlift can fly, by name or by import path.

Built in: the paper's adaptive sliding mode and its two baselines, all one class
(``quadlift.control.ground.GroundController``) in three modes. Anything else is a user's
class named ``package.module:Class``, a subclass of ``quadlift.control.base.GroundControl``
(docs/CONTROLLERS.md), importable where it flies (the ground station's process). The
vehicles' onboard attitude loop follows the built-in kind (SM and FL fly constant-gain
attitude loops, as in the paper's comparison); a user's controller flies over the onboard
ASM loop.
"""

import importlib
import re

BUILTIN = {
    "asm": "adaptive sliding mode (the paper)",
    "sm": "sliding mode with constant gains",
    "fl": "feedback linearisation",
}
_PATH = re.compile(r"[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z_][A-Za-z0-9_]*)*:[A-Za-z_][A-Za-z0-9_]*")
HELP = (f"{', '.join(f'{k} ({v})' for k, v in BUILTIN.items())}, or a class of your own as "
        f"package.module:Class (docs/CONTROLLERS.md)")


class ControllerError(ValueError):
    """A controller that cannot be used; ``str(e)`` is one line."""


def is_spec(text: str) -> bool:
    """A built-in name or a well-formed import path (not yet imported)."""
    return text in BUILTIN or bool(_PATH.fullmatch(text))


def controller_class(spec: str) -> type:
    """The class a built-in name or an import path names (imported, checked)."""
    from quadlift.control.base import GroundControl

    if spec in BUILTIN:
        from quadlift.control.ground import GroundController

        return GroundController
    if not _PATH.fullmatch(spec):
        raise ControllerError(f"got {spec!r}; must be {HELP}")
    module, name = spec.split(":")
    try:
        mod = importlib.import_module(module)
    except ImportError as e:
        raise ControllerError(f"{spec}: cannot import {module!r} ({e})") from None
    except Exception as e:  # noqa: BLE001 - the user's module failed while importing
        raise ControllerError(f"{spec}: importing {module!r} failed: {type(e).__name__}: {e}") from None
    cls = getattr(mod, name, None)
    if cls is None:
        raise ControllerError(f"{spec}: module {module!r} has no {name!r}")
    if not (isinstance(cls, type) and issubclass(cls, GroundControl)):
        raise ControllerError(f"{spec}: is not a ground controller class (a subclass of "
                              f"quadlift.control.base.GroundControl)")
    return cls


def make_controller(mission, spec: str | None = None):
    """The ground controller ``spec`` (default: the mission's ``controller.kind``) for ``mission``,
    inside the phase machine of its ``[operation]`` when it has one."""
    spec = spec or mission.controller.kind
    ctrl = controller_class(spec)(mission, spec)
    if mission.operation.enabled:  # from the ground and back (quadlift.control.operation)
        from quadlift.control.operation import Operation

        return Operation(mission, ctrl)
    return ctrl


def onboard_kind(spec: str) -> str:
    """The onboard attitude loop's mode a controller flies over."""
    return spec if spec in BUILTIN else "asm"
