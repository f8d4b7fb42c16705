"""The public API of ``pdmp`` is documented in numpydoc style.

Every public function and public method of every name in ``pdmp.__all__`` (a method is public
when its name does not start with ``_``; a hand-written ``__init__`` counts too, documented in
the class docstring as numpydoc asks) has a ``Parameters`` section when it takes parameters and
a ``Returns`` (or, for a generator, ``Yields``) section when its return annotation is not None.
Every docstring opens with a summary line, and every parameter is listed as ``name : type``
with an indented description under it. A dataclass or named tuple documents its fields the same
way in its class docstring (``Attributes`` or ``Parameters``). Properties are documented like
attributes and need neither section.

The type is not parsed: an entry whose ``type`` is prose passes, so this test finds missing and
terse entries, not wrong ones.
"""

from __future__ import annotations

import dataclasses
import inspect
import re

import pdmp

#: a numpydoc section header: the title on one line, a row of dashes under it
_SECTION = re.compile(r"^(?P<title>[A-Z][A-Za-z ]*)\n-{3,}$", re.MULTILINE)


def section_bodies(doc: str | None) -> dict[str, str]:
    """The numpydoc sections of a docstring, title to body (``{}`` for none)."""
    text = inspect.cleandoc(doc or "")
    matches = list(_SECTION.finditer(text))
    ends = [match.start() for match in matches[1:]] + [len(text)] * bool(matches)
    return {match["title"]: text[match.end():end].strip("\n")
            for match, end in zip(matches, ends, strict=True)}


def sections(doc: str | None) -> set[str]:
    """The numpydoc section titles of a docstring (``set()`` for none)."""
    return set(section_bodies(doc))


def entries(body: str) -> dict[str, str | None]:
    """The entries of a ``Parameters``-like section body: each name (``a, b : type`` lists two)
    to its type, or to None when the entry line has no `` : type`` or no indented description
    under it (the terse ``name : what it is`` form is not numpydoc)."""
    found: dict[str, str | None] = {}
    lines = body.splitlines()
    for index, line in enumerate(lines):
        if not line.strip() or line[0].isspace():
            continue
        names, colon, kind = line.partition(" : ")
        described = index + 1 < len(lines) and lines[index + 1][:1].isspace() \
            and bool(lines[index + 1].strip())
        for entry in names.split(","):
            found[entry.strip()] = kind.strip() if colon and kind.strip() and described else None
    return found


def _hand_written(function) -> bool:
    """Whether ``function`` was written in ``pdmp`` (not made by ``dataclasses`` or ``typing``)."""
    code = getattr(function, "__code__", None)
    return code is not None and not code.co_filename.startswith("<") \
        and function.__module__.split(".")[0] == "pdmp"


def _own_classes(cls: type) -> list[type]:
    """``cls`` and its bases defined in ``pdmp`` (whose methods ``cls`` offers too)."""
    return [base for base in cls.__mro__ if base.__module__.split(".")[0] == "pdmp"]


def public_callables() -> list[tuple[str, object, str | None]]:
    """``(qualified name, function, docstring to look in)`` for each public function and method
    of ``pdmp.__all__``; a hand-written ``__init__`` is looked for in its class docstring."""
    found: dict[int, tuple[str, object, str | None]] = {}
    for name in pdmp.__all__:
        obj = getattr(pdmp, name)
        if inspect.isfunction(obj):
            found.setdefault(id(obj), (name, obj, obj.__doc__))
        if not inspect.isclass(obj):
            continue
        for owner in _own_classes(obj):
            for attribute, raw in vars(owner).items():
                function = raw.__func__ if isinstance(raw, (staticmethod, classmethod)) else raw
                if not inspect.isfunction(function):
                    continue  # properties, constants, nested classes
                if attribute == "__init__" and _hand_written(function):
                    doc = owner.__doc__
                elif not attribute.startswith("_"):
                    doc = function.__doc__
                else:
                    continue
                found.setdefault(id(function), (f"{owner.__name__}.{attribute}", function, doc))
    return sorted(found.values(), key=lambda row: row[0])


def _parameters(function) -> list[str]:
    """The parameter names of ``function``, without a method's ``self`` or ``cls``."""
    names = list(inspect.signature(function).parameters)
    if names and names[0] in ("self", "cls") and "." in function.__qualname__:
        names = names[1:]
    return names


def _returns(function) -> bool:
    """Whether the return annotation of ``function`` says it returns something (not None)."""
    annotation = inspect.signature(function).return_annotation
    return annotation is not inspect.Signature.empty and annotation not in (None, "None")


def missing_sections() -> list[str]:
    """One line per gap in the docstring of a public function or method: no summary line, a
    section it needs, or a parameter that section does not list in numpydoc form."""
    offenders = []
    for name, function, doc in public_callables():
        if not inspect.cleandoc(doc or "").partition("\n")[0].strip():
            offenders.append(f"{name}: no docstring with a summary line")
        bodies = section_bodies(doc)
        found = set(bodies)
        parameters = _parameters(function)
        if parameters and "Parameters" not in found:
            offenders.append(f"{name}: takes {parameters} but has no Parameters")
        elif parameters:
            listed = entries(bodies["Parameters"])
            for parameter in parameters:
                kind = inspect.signature(function).parameters[parameter].kind
                star = {inspect.Parameter.VAR_POSITIONAL: "*",
                        inspect.Parameter.VAR_KEYWORD: "**"}.get(kind, "")
                key = star + parameter
                if key not in listed:
                    offenders.append(f"{name}: parameter {key} is not in Parameters")
                elif listed[key] is None:
                    offenders.append(f"{name}: parameter {key} has no `` : type`` line with an "
                                     "indented description under it")
        if _returns(function) and not found & {"Returns", "Yields"}:
            offenders.append(f"{name}: returns {inspect.signature(function).return_annotation}"
                             " but has no Returns")
    return offenders


def _own_fields(cls: type) -> list[str]:
    """The fields a dataclass or named tuple declares itself (not those of a dataclass base)."""
    if dataclasses.is_dataclass(cls):
        inherited = {field.name for base in cls.__mro__[1:] if dataclasses.is_dataclass(base)
                     for field in dataclasses.fields(base)}
        return [field.name for field in dataclasses.fields(cls) if field.name not in inherited]
    return list(getattr(cls, "_fields", ()))


def undocumented_fields() -> list[str]:
    """One line per field of a public dataclass or named tuple that its class docstring does not
    list (with a type and a description) in an ``Attributes`` or ``Parameters`` section."""
    offenders = []
    for name in pdmp.__all__:
        obj = getattr(pdmp, name)
        if not inspect.isclass(obj) or not _own_fields(obj):
            continue
        bodies = section_bodies(obj.__doc__)
        listed = {**entries(bodies.get("Parameters", "")), **entries(bodies.get("Attributes", ""))}
        for field in _own_fields(obj):
            if field not in listed:
                offenders.append(f"{name}: field {field} is not in Attributes")
            elif listed[field] is None:
                offenders.append(f"{name}: field {field} has no `` : type`` line with an "
                                 "indented description under it")
    return offenders


def test_the_walk_sees_functions_methods_and_hand_written_inits():
    names = {name for name, _, _ in public_callables()}
    assert "learn_primitive" in names                     # a function
    assert "GeneralizedPrimitive.plan" in names           # a method
    assert "KernelBasis.__init__" in names                # a hand-written __init__
    assert "PrimitiveSettings.__init__" not in names      # a dataclass's generated one
    assert "ManagedScenario.features" in names            # a protocol's method
    assert "ManagedScenario.__init__" not in names        # typing's, not written in pdmp
    assert not any(name.split(".")[-1].startswith("_") and not name.endswith("__init__")
                   for name in names)


def test_the_section_reader_finds_numpydoc_headers():
    doc = """Summary.

        Parameters
        ----------
        x : float
            A number.

        Returns
        -------
        float
            Twice ``x``.
        """
    assert sections(doc) == {"Parameters", "Returns"}
    assert sections("Summary, no sections.") == set()
    assert sections(None) == set()


def test_the_entry_reader_wants_a_type_and_a_description():
    body = inspect.cleandoc("""
        times, positions : np.ndarray
            The samples.
        terse : what it is, on one line
        untyped
            A description but no type.
        """)
    assert entries(body) == {"times": "np.ndarray", "positions": "np.ndarray", "terse": None,
                             "untyped": None}


def test_every_public_function_and_method_has_its_numpydoc_sections():
    offenders = missing_sections()
    assert not offenders, f"{len(offenders)} numpydoc gaps:\n" + "\n".join(offenders)


def test_every_public_dataclass_and_named_tuple_documents_its_fields():
    offenders = undocumented_fields()
    assert not offenders, "\n".join(offenders)
