"""Imports a node of this package never uses, deferred: `DeferredModule` stands in for such
a module in `sys.modules` until something reads it, and `defer_unused_imports` puts the
stand-ins there before ROS starts (what each saves of a node's start-up is said where it is
named, `UNUSED_IMPORTS` and `PARTLY_USED`). Nothing here imports ROS: it runs before ROS is
imported.
"""
from __future__ import annotations

import importlib
import importlib.machinery
import importlib.util
import sys
import threading
import types
from typing import Optional, Sequence

#: Modules that ROS's generated message code imports and a node of this package never uses:
#: every service's type support loads service_msgs' ServiceEventInfo, whose module imports
#: numpy for a field only service introspection fills in from Python (numpy: about 100 ms
#: and 15 MiB of a node's start-up).
UNUSED_IMPORTS = ('numpy',)
#: Packages of which a node uses one attribute, from one submodule: package -> (submodule,
#: attribute). Every message type's support asks rosidl_generator_py for
#: import_type_support; the package's __init__ also imports its code generator, which
#: builds an IDL parser (lark) and a template engine (empy): 45 ms and 8 MiB.
PARTLY_USED = {'rosidl_generator_py': ('import_type_support_impl', 'import_type_support')}


class DeferredModule(types.ModuleType):
    """Stands in `sys.modules` for a module not loaded yet: an ``import`` of it binds this
    and costs nothing; the first read of an attribute it lacks loads the real module (once,
    whatever the thread), and every such read after that is the real module's. A package's
    stand-in has the package's ``__path__``, so its submodules load on their own.

    (The standard library's `importlib.util.LazyLoader` does not do here: on Python 3.11
    the import statement itself reads ``__spec__``, which loads the module.)
    """

    def __init__(self, name: str, spec: importlib.machinery.ModuleSpec):
        super().__init__(name)
        # What is read of every loaded module without using it: `import` reads __spec__,
        # `inspect.getmodule` (rclpy's logger calls it on each message) __file__.
        self.__spec__ = None
        self.__file__ = spec.origin
        if spec.submodule_search_locations is not None:
            self.__path__ = list(spec.submodule_search_locations)
        self._deferred_lock = threading.Lock()
        self._deferred_real: Optional[types.ModuleType] = None

    def __getattr__(self, attr: str):
        # Called only for what this stand-in lacks, i.e. everything of the real module.
        if attr.startswith('_deferred_'):
            raise AttributeError(attr)
        return getattr(self._deferred_load(), attr)

    def _deferred_load(self) -> types.ModuleType:
        with self._deferred_lock:
            if self._deferred_real is None:
                name = self.__name__
                if sys.modules.get(name) is self:
                    del sys.modules[name]
                self._deferred_real = importlib.import_module(name)
            return self._deferred_real


def defer_unused_imports(names: Sequence[str] = UNUSED_IMPORTS,
                         partly: Optional[dict[str, tuple[str, str]]] = None) -> None:
    """In a node's own process, before ROS starts: each module of `names` and each package
    of `partly` (default PARTLY_USED) that is installed and not loaded yet gets a
    `DeferredModule` in `sys.modules`; a package of `partly` is given the attribute it
    names, from its submodule, at once."""
    partly = PARTLY_USED if partly is None else partly
    for name in [*names, *partly]:
        spec = None if name in sys.modules else importlib.util.find_spec(name)
        if spec is None:
            continue
        stand_in = sys.modules[name] = DeferredModule(name, spec)
        if name not in partly:
            continue
        submodule, attribute = partly[name]
        try:
            value = getattr(importlib.import_module(f'{name}.{submodule}'), attribute)
        except (ImportError, AttributeError):
            del sys.modules[name]       # not as expected: the usual import will do
            continue
        setattr(stand_in, attribute, value)
