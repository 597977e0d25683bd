"""One loader for every parameter set of the project: dataclass fields carry their rules.

A parameter set is a (frozen) dataclass whose fields say what they accept through
:func:`setting`; :func:`load` builds one from a plain mapping (a YAML section) and refuses, with
one :class:`ConfigError` line starting with the dotted key path, anything else::

    @dataclass(frozen=True)
    class Servo:
        bandwidth: float = setting(8.0, dim="frequency", gt=0)
        stops: tuple[float, float] = setting((-0.5, 0.5), dim="angle")
        mode: str = setting("lag", choices=("lag", "none"))

    load(Servo, {"bandwidth": "7Hz"}, where="actuator")   # Servo(bandwidth=7.0, ...)
    load(Servo, {"bandwidth": "7deg"}, where="actuator")
    # ConfigError: actuator.bandwidth: '7deg' is an angle; expected a frequency (Hz)

What the field's type annotation accepts:

* ``float``: a finite number; with ``dim`` also a unit string of that dimension
  (:mod:`gra_contract.units`), converted to SI.  Without ``dim`` strings are refused.
* ``int``: an integer (an integral float such as ``4.0`` is taken; ``True`` is not).
* ``bool``, ``str`` (optionally one of ``choices``).
* ``X | None``: ``None`` or an X.
* ``tuple[X, ...]``, ``tuple[X, X, X]``, ``list[X]``: a YAML list (fixed length when the tuple
  says so; ``broadcast=True`` lets one X fill a fixed-length tuple).  The rules apply to items.
* ``dict[str, X]`` / ``Mapping[str, X]``: a mapping with string keys (``keys`` restricts them);
  the rules apply to the values.  ``dict[str, Any]`` is passed through (shallow copy).
* another dataclass: a nested mapping, loaded recursively (or an instance, kept as is).

:func:`validate` applies the same rules to an already-built instance (call it from
``__post_init__`` so direct construction is checked too); :func:`load_yaml` reads a YAML file,
refusing duplicate keys and naming the file in every error.
"""

from __future__ import annotations

import dataclasses
import functools
import re
import types
import typing
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import yaml

from gra_contract.units import UnitError, check_dimension, parse_quantity, si_unit

_META = "gra_contract.config"
#: A field's dimension: a name of :data:`gra_contract.units.DIMENSIONS`, ``None``
#: (dimensionless), or a function of the fields loaded before it (e.g. a fault's ``value`` is an
#: angle or a fraction depending on its ``kind``).
Dim = str | None | Callable[[Mapping[str, Any]], str | None]


class ConfigError(ValueError):
    """A configuration value is refused; the message starts with its dotted key path."""


@dataclasses.dataclass(frozen=True)
class Rule:
    """What a field accepts beyond its type (see :func:`setting`)."""

    dim: Dim = None
    gt: float | None = None
    ge: float | None = None
    le: float | None = None
    lt: float | None = None
    choices: tuple[Any, ...] | None = None
    integer: bool = False
    keys: tuple[str, ...] | None = None
    broadcast: bool = False


_NO_RULE = Rule()


def setting(
    default: Any = dataclasses.MISSING, *, default_factory: Any = dataclasses.MISSING,
    dim: Dim = None, gt: float | None = None, ge: float | None = None, le: float | None = None,
    lt: float | None = None, choices: Sequence[Any] | None = None, integer: bool = False,
    keys: Sequence[str] | None = None, broadcast: bool = False,
) -> Any:
    """A dataclass field with loading rules (the ``field(...)`` of a parameter set).

    Parameters
    ----------
    default, default_factory
        As for :func:`dataclasses.field`; with neither the key is required.
    dim : str, None or callable
        Dimension of a number (``"angle"``, ``"time"`` ...): unit strings of it are converted to
        SI, others refused.  A callable gets the fields loaded so far and returns the dimension.
    gt, ge, le, lt : float, optional
        Bounds (SI) on the number, or on every item of a list/mapping.
    choices : sequence, optional
        The values a string (or every string of a list) may take.
    integer : bool
        The number must be integral (as an ``int`` annotation).
    keys : sequence of str, optional
        The keys a mapping field may have.
    broadcast : bool
        One number may stand for all items of a fixed-length tuple.
    """
    if not callable(dim):
        check_dimension(dim)
    rule = Rule(dim, gt, ge, le, lt, None if choices is None else tuple(choices), integer,
                None if keys is None else tuple(keys), broadcast)
    return dataclasses.field(default=default, default_factory=default_factory,
                             metadata={_META: rule})


def load(cls: type, mapping: Any, where: str = "", *, error: type[Exception] = ConfigError) -> Any:
    """Build the dataclass ``cls`` from a plain mapping, checking every key by its field's rule.

    Parameters
    ----------
    cls : dataclass type
    mapping : mapping
        Keys are field names; missing keys take the field's default.
    where : str
        Dotted path of the mapping (``"observer"``), the start of every message.
    error : exception class
        Raised instead of :class:`ConfigError` (e.g. a module's own ``ObserverError``); it is
        called with the one-line message.

    Returns
    -------
    cls
        Built from the given keys only (the others keep the dataclass defaults), so its
        ``__post_init__`` runs as usual.

    Raises
    ------
    ConfigError (or ``error``)
        On a value that is not a mapping, an unknown key (the message lists the known ones), a
        missing required key, a wrong type, a unit of the wrong dimension or a value out of
        range, e.g. ``observer.estimation.u_ref: must be > 0 rad, got -1``.
    """
    if not isinstance(mapping, Mapping):
        raise error(f"{where or '<root>'}: must be a mapping, got "
                    f"{type(mapping).__name__} {_quote(mapping)}")
    fields = _fields(cls)
    unknown = [k for k in mapping if k not in fields]
    if unknown:
        names = ", ".join(_join(where, k) for k in unknown)
        raise error(f"{names}: unknown key{'s' if len(unknown) > 1 else ''} (known: "
                    f"{', '.join(fields)})")
    done: dict[str, Any] = {}
    given: dict[str, Any] = {}
    for name, (f, tp) in fields.items():
        if name in mapping:
            given[name] = done[name] = _convert(tp, _rule(f), mapping[name], _join(where, name),
                                                error, done)
        elif f.default is not dataclasses.MISSING:
            done[name] = f.default
        elif f.default_factory is not dataclasses.MISSING:
            done[name] = f.default_factory()
        else:
            raise error(f"{_join(where, name)}: required key missing")
    return cls(**given)


def validate(obj: Any, where: str = "", *, error: type[Exception] = ConfigError) -> None:
    """Check (and convert to SI, in place) the fields of a built dataclass instance.

    Meant for ``__post_init__`` of a frozen parameter set, so that ``Params(rate="7Hz")`` is
    converted and ``Params(rate=-1)`` refused as :func:`load` would.

    Raises
    ------
    ConfigError (or ``error``)
        As :func:`load`.
    """
    done: dict[str, Any] = {}
    for name, (f, tp) in _fields(type(obj)).items():
        done[name] = _convert(tp, _rule(f), getattr(obj, name), _join(where, name), error, done)
        object.__setattr__(obj, name, done[name])


def _join(where: str, key: Any) -> str:
    return f"{where}.{key}" if where else str(key)


def _rule(f: dataclasses.Field) -> Rule:
    return f.metadata.get(_META, _NO_RULE)


@functools.cache
def _fields(cls: type) -> dict[str, tuple[dataclasses.Field, Any]]:
    """The init fields of ``cls`` with their resolved annotations."""
    if not dataclasses.is_dataclass(cls):
        raise TypeError(f"{cls!r} is not a dataclass")
    hints = typing.get_type_hints(cls)
    return {f.name: (f, hints[f.name]) for f in dataclasses.fields(cls) if f.init}


def _convert(tp: Any, rule: Rule, value: Any, path: str, error: type[Exception],
             done: Mapping[str, Any]) -> Any:
    """``value`` checked and converted as the annotation ``tp`` and ``rule`` say."""
    origin, args = typing.get_origin(tp), typing.get_args(tp)
    if tp is Any:
        return value
    if origin in (typing.Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        options = [a for a in args if a is not type(None)]
        for option in options[:-1]:
            try:
                return _convert(option, rule, value, path, error, done)
            except error:
                pass
        return _convert(options[-1], rule, value, path, error, done)
    if dataclasses.is_dataclass(tp):
        return value if isinstance(value, tp) else load(tp, value, path, error=error)
    if origin in (tuple, list, Sequence):
        return _sequence(origin, args, rule, value, path, error, done)
    if origin in (dict, Mapping):
        return _mapping(args[1], rule, value, path, error, done)
    if tp is bool:
        if not isinstance(value, bool):
            raise error(f"{path}: must be true or false, got {_quote(value)}")
        return value
    if tp is str:
        if not isinstance(value, str):
            raise error(f"{path}: must be a string, got {type(value).__name__} {_quote(value)}")
        return _choice(rule, value, path, error)
    if tp in (int, float):
        return _number(tp is int or rule.integer, rule, value, path, error, done)
    if isinstance(tp, type) and not isinstance(value, tp):
        raise error(f"{path}: must be {tp.__name__}, got {type(value).__name__} {_quote(value)}")
    return value


def _choice(rule: Rule, value: Any, path: str, error: type[Exception]) -> Any:
    if rule.choices is not None and value not in rule.choices:
        raise error(f"{path}: must be one of {list(rule.choices)}, got {_quote(value)}")
    return value


def _number(integer: bool, rule: Rule, value: Any, path: str, error: type[Exception],
            done: Mapping[str, Any]) -> float | int:
    dim = rule.dim(done) if callable(rule.dim) else rule.dim
    kind = "an integer" if integer else "a number"
    if isinstance(value, bool) or not isinstance(value, int | float | str) or (
            isinstance(value, str) and (rule.dim is None or integer)):
        raise error(f"{path}: must be {kind}, got {type(value).__name__} {_quote(value)}")
    try:
        x = parse_quantity(value, path, dim)
    except UnitError as exc:
        raise error(str(exc)) from None
    if integer and not x.is_integer():
        raise error(f"{path}: must be an integer, got {_quote(value)}")
    if ((rule.gt is not None and not x > rule.gt) or (rule.ge is not None and not x >= rule.ge)
            or (rule.lt is not None and not x < rule.lt)
            or (rule.le is not None and not x <= rule.le)):
        raise error(f"{path}: must be {_range_text(rule)}{si_unit(dim)}, got {_quote(value)}")
    _choice(rule, x, path, error)
    return int(x) if integer else x


#: Longest quoted value in a message; a longer one is cut, with its length said.
_QUOTE_MAX = 60


def _quote(value: Any) -> str:
    """A value for a message: a string as written (cut when long), a number with ``:g``."""
    if isinstance(value, float):
        return f"{value:g}"
    text = repr(value)
    if len(text) <= _QUOTE_MAX:
        return text
    size = f"{len(value)} characters" if isinstance(value, str) else type(value).__name__
    return f"{text[:_QUOTE_MAX - 5]}... ({size})"


def _range_text(rule: Rule) -> str:
    lo, lo_open = (rule.gt, True) if rule.gt is not None else (rule.ge, False)
    hi, hi_open = (rule.lt, True) if rule.lt is not None else (rule.le, False)
    if lo is not None and hi is not None:
        return f"in {'(' if lo_open else '['}{lo:g}, {hi:g}{')' if hi_open else ']'}"
    if lo is not None:
        return f"{'>' if lo_open else '>='} {lo:g}"
    return f"{'<' if hi_open else '<='} {hi:g}"


def _sequence(origin: Any, args: tuple[Any, ...], rule: Rule, value: Any, path: str,
              error: type[Exception], done: Mapping[str, Any]) -> tuple[Any, ...] | list[Any]:
    fixed = origin is tuple and not (len(args) == 2 and args[1] is Ellipsis)
    item_types = list(args) if fixed else [args[0] if args else Any]
    if rule.broadcast and fixed and not isinstance(value, list | tuple):
        value = [value] * len(item_types)
    if not isinstance(value, list | tuple):
        raise error(f"{path}: must be a list, got {type(value).__name__} {_quote(value)}")
    if fixed and len(value) != len(item_types):
        raise error(f"{path}: must have {len(item_types)} items, got {len(value)}: {_quote(value)}")
    items = [_convert(item_types[i] if fixed else item_types[0], rule, v, f"{path}[{i}]", error,
                      done) for i, v in enumerate(value)]
    return items if origin is list else tuple(items)


def _mapping(item_type: Any, rule: Rule, value: Any, path: str, error: type[Exception],
             done: Mapping[str, Any]) -> dict[str, Any]:
    if not isinstance(value, Mapping):
        raise error(f"{path}: must be a mapping, got {type(value).__name__} {_quote(value)}")
    out: dict[str, Any] = {}
    for key, item in value.items():
        if not isinstance(key, str):
            raise error(f"{path}: keys must be strings, got {key!r}")
        if rule.keys is not None and key not in rule.keys:
            raise error(f"{path}.{key}: unknown key (known: {', '.join(rule.keys)})")
        out[key] = _convert(item_type, rule, item, f"{path}.{key}", error, done)
    return out


# -- YAML files ---------------------------------------------------------------------------------
class _DuplicateKeyError(Exception):
    """Raised inside the YAML constructor; :func:`load_yaml` adds the file name."""


class YamlLoader(yaml.SafeLoader):
    """Safe loader that refuses duplicate keys and reads ``4.0e9`` as a float (as YAML 1.2)."""

    def construct_mapping(self, node: yaml.MappingNode, deep: bool = False) -> dict[Any, Any]:
        seen: dict[Any, int] = {}
        for key_node, _ in node.value:
            if not isinstance(key_node, yaml.ScalarNode) or key_node.tag.endswith(":merge"):
                continue
            key = self.construct_object(key_node)
            line = key_node.start_mark.line + 1
            if key in seen:
                raise _DuplicateKeyError(f"line {line}: duplicate key {key!r} (first at line "
                                 f"{seen[key]})")
            seen[key] = line
        return super().construct_mapping(node, deep=deep)


YamlLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"""^[-+]?(?:\d[\d_]*)?(?:\.\d*)?[eE][-+]?\d+$|^[-+]?\d[\d_]*\.\d*$|"""
               r"""^[-+]?\.\d+$|^[-+]?\.(?:inf|Inf|INF)$|^\.(?:nan|NaN|NAN)$"""),
    list("-+0123456789."),
)


def load_yaml(path: str | Path, *, what: str = "YAML file",
              error: type[Exception] = ConfigError) -> Any:
    """Read a YAML file with :class:`YamlLoader`; every error names the file.

    Parameters
    ----------
    path : str or Path
    what : str
        What the file is (``"scenario"``), for the messages.
    error : exception class
        Raised instead of :class:`ConfigError`.

    Raises
    ------
    ConfigError (or ``error``)
        One line each for a missing file, a directory, an unreadable or binary (not UTF-8 text)
        file, invalid YAML (with the line) and a duplicate key (with both lines).
    """
    p = Path(path)
    if not p.exists():
        raise error(f"{p}: no such {what}")
    if p.is_dir():
        raise error(f"{p}: is a directory, not a {what}")
    try:
        data = p.read_bytes()
    except OSError as exc:
        raise error(f"{p}: cannot read {what} ({exc.strerror or exc})") from None
    try:
        if b"\0" in data:
            raise UnicodeError
        text = data.decode("utf-8")
    except UnicodeError:
        raise error(f"{p}: not a text file (binary data); expected a {what}") from None
    try:
        return yaml.load(text, Loader=YamlLoader)  # noqa: S506 - a SafeLoader subclass
    except _DuplicateKeyError as exc:
        raise error(f"{p}: {exc}") from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        at = f"line {mark.line + 1}: " if mark is not None else ""
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        raise error(f"{p}: not valid YAML: {at}{problem}") from None
