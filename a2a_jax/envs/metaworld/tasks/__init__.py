"""Registry of the ported MetaWorld tasks: our name -> module under this package.

Adding one of metaworld's other tasks: write ``tasks/<name>.py`` with ``TASK = Task(...)``
(reset / objects / evaluate, see ``a2a_jax.envs.metaworld.task``), its expert in
``experts.py``, and list it here. Models and constants come from the installed metaworld.
"""

from __future__ import annotations

import importlib

from a2a_jax.envs.metaworld.task import Task

TASK_MODULES = {
    "assembly": "assembly",
    "dial-turn": "dial_turn",
    "reach": "reach",
    "peg-unplug-side": "peg_unplug_side",
    "lever-pull": "lever_pull",
    "coffee-push": "coffee_push",
    "door-close": "door_close",
    "door-open": "door_open",
    "window-close": "window_close",
    "window-open": "window_open",
    "drawer-close": "drawer_close",
    "drawer-open": "drawer_open",
    "soccer": "soccer",
    "button-press": "button_press",
}


def task_names() -> list[str]:
    return list(TASK_MODULES)


def get_task(name: str) -> Task:
    if name not in TASK_MODULES:
        raise KeyError(f"unknown MetaWorld task {name!r}; valid tasks: {task_names()}")
    return importlib.import_module(f"{__name__}.{TASK_MODULES[name]}").TASK
