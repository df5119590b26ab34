"""Everything of VAO++ that touches bpy. ``register``/``unregister`` walk ``modules`` in order
(and back in reverse), so enable -> disable -> enable leaves nothing behind."""

from __future__ import annotations

import importlib

# Submodules with register()/unregister(). The GPU viewport part adds "viewport" here.
modules = ("props", "ui", "nodes", "render", "viewport")


def _modules():
    return [importlib.import_module(f".{name}", __package__) for name in modules]


def register():
    done = []
    try:
        for mod in _modules():
            mod.register()
            done.append(mod)
    except Exception:
        for mod in reversed(done):  # leave Blender as it was, then let Blender report it
            mod.unregister()
        raise


def unregister():
    for mod in reversed(_modules()):
        mod.unregister()
