"""The one registry of control laws: every command that names a law asks here.

A law is named by one of

* a built-in name (:data:`BUILTIN_LAWS`: the paper's ``real_stereo`` and ``stacked_mono``),
* the name of a plug-in installed through the entry-point group ``vslog.laws``
  (``[project.entry-points."vslog.laws"] my_law = "mylab.laws:MyLaw"`` in its ``pyproject.toml``),
* ``MODULE:CLASS``: a class importable from a module on the path, or
* ``FILE.py:CLASS``: a class defined in a Python file.

Each resolves to a :class:`LawRef`: the law's ``name`` (the class attribute, which names the
log ``DIR/<name>.mcap``), the spec that imports it again, and, for a plug-in, the file its class
is defined in and that file's SHA-256, which the run log records (:func:`LawRef.metadata`) so
that a report, a replay or ``vslog run --from`` can import the same law again and tell whether
its source changed since.
"""

from __future__ import annotations

import hashlib
import importlib
import importlib.metadata
import importlib.util
import inspect
import re
import sys
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType
from typing import Any

from numpy.typing import ArrayLike

from ..errors import InvalidValue
from ..model import Rig
from .law import LAWS, ServoLaw

#: The built-in laws, by name (the paper's two, section 3).
BUILTIN_LAWS: dict[str, type[ServoLaw]] = LAWS
#: The entry-point group a package registers its laws in.
ENTRY_POINT_GROUP = "vslog.laws"
#: What a law's ``name`` may be: it names files (``DIR/<name>.mcap``) and report sections.
NAME_PATTERN = re.compile(r"[A-Za-z][A-Za-z0-9_.-]{0,63}")
#: Names no law may take: ``both`` is ``vslog run --law both``.
RESERVED_NAMES = ("both",)


@dataclass(frozen=True)
class LawRef:
    """A resolved law: its class and how it was named.

    Attributes:
        name: the law's ``name`` (the class attribute; it names the log ``DIR/<name>.mcap``).
        kind: "builtin", "entry_point", "module" or "file".
        spec: what imports it again (the built-in or entry-point name, ``MODULE:CLASS``,
            ``/abs/FILE.py:CLASS``).
        cls: the law's class.
        source: the file the class is defined in (None for a built-in).
        sha256: that file's content's hash (None for a built-in).
    """

    name: str
    kind: str
    spec: str
    cls: type[ServoLaw]
    source: str | None = None
    sha256: str | None = None

    @property
    def builtin(self) -> bool:
        return self.kind == "builtin"

    def metadata(self) -> dict | None:
        """The run metadata's ``law_plugin`` record (None for a built-in law: its logs stay as
        they were)."""
        if self.builtin:
            return None
        return {"name": self.name, "kind": self.kind, "spec": self.spec,
                "class": f"{self.cls.__module__}.{self.cls.__qualname__}", "source": self.source,
                "sha256": self.sha256}


def file_sha256(path: str | Path) -> str:
    """SHA-256 (hex) of a file's bytes (read in blocks: a run log may be large)."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def installed_laws() -> dict[str, importlib.metadata.EntryPoint]:
    """The plug-in laws installed through the ``vslog.laws`` entry-point group, by name."""
    return {ep.name: ep for ep in importlib.metadata.entry_points(group=ENTRY_POINT_GROUP)}


def law_names() -> tuple[str, ...]:
    """Every law that has a name: the built-ins, then the installed plug-ins."""
    return (*BUILTIN_LAWS, *sorted(set(installed_laws()) - set(BUILTIN_LAWS)))


def describe_choices() -> str:
    """What ``law`` may be, for help texts and error messages."""
    installed = sorted(set(installed_laws()) - set(BUILTIN_LAWS))
    names = ", ".join([*BUILTIN_LAWS, *installed])
    return f"{names}, MODULE:CLASS or FILE.py:CLASS"


def _fail(spec: str, problem: str) -> InvalidValue:
    return InvalidValue("law", f"{spec}: {problem}")


def _import_module(spec: str, module: str) -> ModuleType:
    try:
        return importlib.import_module(module)
    except Exception as exc:  # any failure of the user's module is bad input naming it
        raise _fail(spec, f"cannot import module {module!r} ({type(exc).__name__}: {exc})") from None


def _import_file(spec: str, path: Path) -> ModuleType:
    """The module of a law file, imported once per content (a module name from its hash)."""
    if not path.is_file():
        raise _fail(spec, f"no such file {str(path)!r}")
    digest = file_sha256(path)
    name = f"vslog_law_{re.sub(r'[^0-9A-Za-z_]', '_', path.stem)}_{digest[:12]}"
    if name in sys.modules:
        return sys.modules[name]
    mod_spec = importlib.util.spec_from_file_location(name, path)
    if mod_spec is None or mod_spec.loader is None:
        raise _fail(spec, f"{str(path)!r} is not a Python file")
    module = importlib.util.module_from_spec(mod_spec)
    sys.modules[name] = module  # before running it: dataclasses and pickling look it up
    try:
        mod_spec.loader.exec_module(module)
    except Exception as exc:
        del sys.modules[name]
        raise _fail(spec, f"cannot import {str(path)!r} ({type(exc).__name__}: {exc})") from None
    return module


def check_law_class(spec: str, cls: object, *, builtin: bool = False) -> type[ServoLaw]:
    """``cls`` itself, once checked to be a concrete :class:`ServoLaw` subclass with a usable ``name``.

    Args:
        spec: how the law was named, for the message.
        cls: the object checked.
        builtin: a built-in law's class (its name may be a built-in's).

    Raises:
        InvalidValue: naming ``law``, when ``cls`` is not such a class.
    """
    if not (isinstance(cls, type) and issubclass(cls, ServoLaw)):
        raise _fail(spec, f"{getattr(cls, '__qualname__', repr(cls))} is not a subclass of vslog.control.ServoLaw")
    if inspect.isabstract(cls):
        missing = ", ".join(sorted(getattr(cls, "__abstractmethods__", ())))
        raise _fail(spec, f"{cls.__qualname__} does not define {missing}")
    name = getattr(cls, "name", "")
    if not isinstance(name, str) or not NAME_PATTERN.fullmatch(name) or name in RESERVED_NAMES:
        raise _fail(spec, f"{cls.__qualname__}.name must be a name of letters, digits, '_', '.', '-' "
                          f"(a letter first, at most 64, not {', '.join(RESERVED_NAMES)}), got {name!r}")
    if not builtin and name in BUILTIN_LAWS:
        raise _fail(spec, f"{cls.__qualname__}.name {name!r} is a built-in law's name: give the plug-in its own")
    return cls


def _source_of(cls: type) -> tuple[str | None, str | None]:
    try:
        path = inspect.getsourcefile(cls)
    except (TypeError, OSError):
        path = None
    if path is None or not Path(path).is_file():
        return None, None
    path = str(Path(path).resolve())
    return path, file_sha256(path)


def resolve_law(spec: str) -> LawRef:
    """The law a spec names (see the module docstring).

    Args:
        spec: a built-in or installed law's name, ``MODULE:CLASS`` or ``FILE.py:CLASS`` (a law
            class itself is taken too, :func:`law_ref_of`).

    Raises:
        InvalidValue: ``("law", ...)`` naming the spec and what is wrong.
    """
    if isinstance(spec, type):
        return law_ref_of(spec)
    if not isinstance(spec, str) or not spec.strip():
        raise InvalidValue("law", f"must be a law name, MODULE:CLASS or FILE.py:CLASS, got {spec!r}")
    spec = spec.strip()
    if spec in BUILTIN_LAWS:
        return LawRef(spec, "builtin", spec, BUILTIN_LAWS[spec])
    if ":" not in spec:
        installed = installed_laws()
        if spec not in installed:
            raise _fail(spec, f"no such law (laws: {describe_choices()})")
        try:
            cls = installed[spec].load()
        except Exception as exc:
            raise _fail(spec, f"the {ENTRY_POINT_GROUP} entry point {installed[spec].value!r} does not import "
                              f"({type(exc).__name__}: {exc})") from None
        cls = check_law_class(spec, cls)
        source, sha = _source_of(cls)
        return LawRef(cls.name, "entry_point", spec, cls, source, sha)
    where, _, attr = spec.rpartition(":")
    if not where or not attr:
        raise _fail(spec, "write MODULE:CLASS or FILE.py:CLASS")
    if where.endswith(".py") or "/" in where or "\\" in where:
        path = Path(where).expanduser().resolve()
        module, kind = _import_file(spec, path), "file"
    else:
        module, kind = _import_module(spec, where), "module"
    obj: Any = module  # then whatever its attributes are
    for part in attr.split("."):
        if not hasattr(obj, part):
            raise _fail(spec, f"{where} has no {attr!r}")
        obj = getattr(obj, part)
    if any(obj is builtin for builtin in BUILTIN_LAWS.values()):
        return law_ref_of(obj)  # a built-in named by its import path
    cls = check_law_class(spec, obj)
    if kind == "file":
        return LawRef(cls.name, kind, f"{path}:{attr}", cls, str(path), file_sha256(path))
    source, sha = _source_of(cls)
    return LawRef(cls.name, kind, spec, cls, source, sha)


def law_ref_of(cls: type) -> LawRef:
    """The :class:`LawRef` of a law class given as an object.

    A built-in comes by name, a class of an importable module as ``MODULE:CLASS``, one of a
    script (``__main__``) as ``FILE.py:CLASS``.

    Args:
        cls: the law's class (e.g. of a law instance passed to ``run_experiment``).

    Raises:
        InvalidValue: naming ``law``, for a class that is no usable law or cannot be imported again.
    """
    for name, builtin in BUILTIN_LAWS.items():
        if cls is builtin:
            return LawRef(name, "builtin", name, builtin)
    spec = f"{cls.__module__}:{cls.__qualname__}"
    cls = check_law_class(spec, cls)
    source, sha = _source_of(cls)
    module = sys.modules.get(cls.__module__)
    from_file = cls.__module__ == "__main__" or cls.__module__.startswith("vslog_law_")
    if from_file and source is not None:
        return LawRef(cls.name, "file", f"{source}:{cls.__qualname__}", cls, source, sha)
    if module is None or "<locals>" in cls.__qualname__:
        raise _fail(spec, "the class cannot be imported again (define it at the top level of a module or file)")
    return LawRef(cls.name, "module", spec, cls, source, sha)


def make_law(law: str | LawRef, rig: Rig, s_star: ArrayLike, **options: Any) -> ServoLaw:
    """A law instance.

    Args:
        law: a name or spec (:func:`resolve_law`), or a resolved :class:`LawRef`.
        rig: the nominal rig.
        s_star: the desired features, px, 2N per point.
        **options: the :class:`ServoLaw` keywords (``lam``, ``gamma``, ``interaction``,
            ``depth``, ...).

    Raises:
        InvalidValue: ``("law", ...)`` naming a plug-in that fails to be made (an option refused
            by :class:`ServoLaw`'s own checks names that option).
    """
    ref = law if isinstance(law, LawRef) else resolve_law(law)
    if ref.builtin:
        return ref.cls(rig, s_star, **options)
    try:
        return ref.cls(rig, s_star, **options)
    except InvalidValue:
        raise  # a gain or option refused by ServoLaw's own checks: the caller names the option
    except Exception as exc:
        raise _fail(ref.spec, f"{ref.cls.__qualname__}(...) raised {type(exc).__name__}: {exc}") from None
