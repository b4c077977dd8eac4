"""The flat module paths of hydroilqr 0.1 (``hydroilqr.solver``, ``hydroilqr.io``, ...), kept
importable after the package moved into layers.

An old path imports as the module that now holds its contents (the same module object, so
attributes set on one are seen through the other), or, where one old module became several, as a
read-only view that looks each name up in them. Nothing is imported until an old path is used.
"""

from __future__ import annotations

import importlib
import importlib.abc
import importlib.util
import sys
import types
import warnings

#: Old module -> the new modules that hold its public names (searched in order).
LEGACY_MODULES: dict[str, tuple[str, ...]] = {
    "hydroilqr.errors": ("hydroilqr.core.errors",),
    "hydroilqr.state": ("hydroilqr.core.state",),
    "hydroilqr.result": ("hydroilqr.core.result",),
    "hydroilqr.io": ("hydroilqr.storage.results", "hydroilqr.storage.atomic",
                     "hydroilqr.storage.bundles", "hydroilqr.tasks.saved"),
    "hydroilqr.dynamics": ("hydroilqr.model.dynamics",),
    "hydroilqr.contact": ("hydroilqr.model.contact",),
    "hydroilqr.statics": ("hydroilqr.model.statics",),
    "hydroilqr.meshes": ("hydroilqr.model.meshes",),
    "hydroilqr.resources": ("hydroilqr.model.resources",),
    "hydroilqr.frame_costs": ("hydroilqr.costs.frame",),
    "hydroilqr.diagnostics": ("hydroilqr.ilqr.diagnosis", "hydroilqr.costs.seeking"),
    "hydroilqr.boxqp": ("hydroilqr.ilqr.boxqp",),
    "hydroilqr.solver": ("hydroilqr.ilqr.solver", "hydroilqr.ilqr.options",
                         "hydroilqr.ilqr.backward", "hydroilqr.ilqr.line_search",
                         "hydroilqr.ilqr.state", "hydroilqr.ilqr.stop"),
    "hydroilqr.portfolio": ("hydroilqr.ilqr.portfolio",),
    "hydroilqr.mpc": ("hydroilqr.control.receding", "hydroilqr.control.checkpoint",
                      "hydroilqr.control.windows"),
    "hydroilqr.playback": ("hydroilqr.control.playback",),
    "hydroilqr.benchmark": ("hydroilqr.tasks.benchmark",),
    "hydroilqr.robustness": ("hydroilqr.tasks.robustness",),
    "hydroilqr.sweeps": ("hydroilqr.tasks.sweeps",),
    "hydroilqr.viewer": ("hydroilqr.viz.html_page", "hydroilqr.viz.live",
                         "hydroilqr.viz.snapshots", "hydroilqr.viz.camera",
                         "hydroilqr.viz.contact_surfaces", "hydroilqr.viz.scene"),
    "hydroilqr.plots": ("hydroilqr.viz.plots",),
    "hydroilqr.progress": ("hydroilqr.viz.progress",),
    "hydroilqr.examples": ("hydroilqr.tasks",),
    "hydroilqr.examples.base": ("hydroilqr.tasks.base",),
    "hydroilqr.examples.cart_pole_wall": ("hydroilqr.tasks.cart_pole_wall",),
    "hydroilqr.examples.kinova_ball": ("hydroilqr.tasks.kinova_ball",),
    "hydroilqr.examples.mini_cheetah": ("hydroilqr.tasks.mini_cheetah.task",
                                        "hydroilqr.tasks.mini_cheetah.gait",
                                        "hydroilqr.tasks.mini_cheetah.example"),
    "hydroilqr.examples.model_file": ("hydroilqr.tasks.spec.parse",
                                      "hydroilqr.tasks.spec.builder",
                                      "hydroilqr.tasks.spec.problem",
                                      "hydroilqr.tasks.spec.example"),
}


class _View(types.ModuleType):
    """An old module that became several: each attribute is looked up in the new ones."""

    def __init__(self, name: str, targets: tuple[str, ...]) -> None:
        super().__init__(name, f"Old path of {', '.join(targets)}.")
        self._targets = targets

    def __getattr__(self, attr: str):
        if attr.startswith("__"):
            raise AttributeError(attr)
        for target in self._targets:
            module = importlib.import_module(target)
            if hasattr(module, attr):
                return getattr(module, attr)
        raise AttributeError(f"module {self.__name__!r} has no attribute {attr!r}")

    def __dir__(self) -> list[str]:
        names = set()
        for target in self._targets:
            names |= {n for n in dir(importlib.import_module(target)) if not n.startswith("_")}
        return sorted(names)


class _LegacyFinder(importlib.abc.MetaPathFinder, importlib.abc.Loader):
    def find_spec(self, fullname, path=None, target=None):
        if fullname not in LEGACY_MODULES:
            return None
        is_package = any(name.startswith(fullname + ".") for name in LEGACY_MODULES)
        return importlib.util.spec_from_loader(fullname, self, is_package=is_package)

    def create_module(self, spec):
        targets = LEGACY_MODULES[spec.name]
        warnings.warn(f"{spec.name} is now {' / '.join(targets)}; the old path keeps working",
                      DeprecationWarning, stacklevel=2)
        if len(targets) == 1:
            return importlib.import_module(targets[0])
        return _View(spec.name, targets)

    def exec_module(self, module) -> None:
        pass  # the module it stands for is already executed


def install() -> None:
    """Makes the old module paths importable (once per process)."""
    # First: an old submodule path (hydroilqr.examples.base) would otherwise be found by the
    # path finder in the new package's directory and run a second time as another module.
    if not any(isinstance(finder, _LegacyFinder) for finder in sys.meta_path):
        sys.meta_path.insert(0, _LegacyFinder())
