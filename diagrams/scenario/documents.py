"""Scenario documents: reading YAML, inheritance, overrides and the checks that name the field.

A scenario file is a YAML mapping of the fields of :class:`active_damping.diagrams.scenario.schema.Scenario`. On top of
what ``pydrake.common.yaml.yaml_load_typed`` does with it, this module

- refuses duplicate keys (YAML's last-one-wins would hide a typo);
- resolves ``base: NAME`` (a shipped scenario's name, or a path relative to the file): the file
  states only what differs from its base, mappings merge field by field, lists and values replace;
- applies ``--set dotted.field=value`` overrides as one more layer on top;
- resolves typed variants (a field typed as a ``typing.Union`` of config dataclasses, each with
  its ``type_name``): a part's block says ``type: name`` (or just ``name``) and may carry only the
  fields of that type; changing the type keeps the fields both types have and drops the others,
  so ``--set controller.type=impedance`` on the paper scenario works;
- walks the result against the schema, so an unknown key, a wrong type or a non-finite number is
  reported with its dotted path, and converts numbers YAML 1.1 reads as strings (``1e-6``).

The layers (the base chain's files, the file, the overrides) are merged, checked and tagged in
one walk of the schema (:func:`resolve`), which gives the document ``yaml_load_typed`` reads.
"""

import dataclasses
import functools
import math
import re
import typing
from pathlib import Path

import yaml

SCENARIO_DIRECTORY = Path(__file__).resolve().parents[1] / "scenarios"


class ScenarioError(ValueError):
    """An invalid scenario; the message names the offending field."""


# Typed variants.

def variant_classes(annotation) -> dict | None:
    """{type name: class} of a field typed as a ``typing.Union`` of config dataclasses (a typed
    variant), else None."""
    if typing.get_origin(annotation) is not typing.Union:
        return None
    members = typing.get_args(annotation)
    if not all(dataclasses.is_dataclass(member) for member in members):
        return None
    return {member.type_name: member for member in members}


def variant_names(schema, field_name) -> list[str]:
    """The type names a variant field of ``schema`` takes (e.g. ``Scenario``, ``"controller"``)."""
    return list(variant_classes(_hints(schema)[field_name]))



@functools.cache
def _hints(schema) -> dict:
    return typing.get_type_hints(schema)


class _UniqueKeyLoader(yaml.SafeLoader):
    """PyYAML's safe loader, refusing a key given twice in one mapping, its numbers read as YAML
    1.2 reads them (what a user means): ``010`` is ten, not eight, ``1.0e9`` and ``1e-6`` are
    numbers, ``0x10`` and ``0o10`` say their base, ``1_000`` is a string."""


# YAML 1.1's number resolvers (octal 010, sexagesimal 1:30, 1.0e9 a string) give way to YAML
# 1.2's core schema.
_UniqueKeyLoader.yaml_implicit_resolvers = {
    first: [(tag, regexp) for tag, regexp in resolvers
            if tag not in ("tag:yaml.org,2002:int", "tag:yaml.org,2002:float")]
    for first, resolvers in yaml.SafeLoader.yaml_implicit_resolvers.items()}
_UniqueKeyLoader.add_implicit_resolver(
    "tag:yaml.org,2002:int", re.compile(r"^(?:[-+]?[0-9]+|0o[0-7]+|0x[0-9a-fA-F]+)$"),
    list("-+0123456789"))
_UniqueKeyLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float", re.compile(
        r"^(?:[-+]?(?:\.[0-9]+|[0-9]+(?:\.[0-9]*)?)(?:[eE][-+]?[0-9]+)?"
        r"|[-+]?\.(?:inf|Inf|INF)|\.(?:nan|NaN|NAN))$"), list("-+.0123456789"))


def _construct_int(loader, node):
    text = loader.construct_scalar(node)
    if text.startswith("0o"):
        return int(text[2:], 8)
    if text.startswith("0x"):
        return int(text[2:], 16)
    return int(text, 10)


def _construct_float(loader, node):
    text = loader.construct_scalar(node).lower()
    return {".inf": float("inf"), "+.inf": float("inf"), "-.inf": float("-inf"),
            ".nan": float("nan")}.get(text) if "inf" in text or "nan" in text else float(text)


_UniqueKeyLoader.add_constructor("tag:yaml.org,2002:int", _construct_int)
_UniqueKeyLoader.add_constructor("tag:yaml.org,2002:float", _construct_float)


def _construct_mapping(loader, node, deep=False):
    loader.flatten_mapping(node)
    seen = set()
    for key_node, _ in node.value:
        key = loader.construct_object(key_node, deep=deep)
        if key in seen:
            raise yaml.constructor.ConstructorError(
                None, None, f"duplicate key {key!r} (line {key_node.start_mark.line + 1})",
                key_node.start_mark)
        seen.add(key)
    return loader.construct_mapping(node, deep=deep)


_UniqueKeyLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _construct_mapping)


def scenario_path(name_or_path, relative_to=None) -> Path:
    """A bare name such as ``paper`` means ``diagrams/scenarios/paper.yaml``; a path (anything
    with a folder or a ``.yaml`` suffix, or that exists) is taken relative to ``relative_to`` (a
    folder) when given and not absolute."""
    text = str(name_or_path)
    candidate = Path(text)
    as_path = (candidate.suffix in (".yaml", ".yml") or "/" in text or "\\" in text
               or (candidate if relative_to is None else relative_to / candidate).exists())
    if not as_path:
        path = SCENARIO_DIRECTORY / f"{text}.yaml"
        if not path.is_file():
            known = ", ".join(sorted(p.stem for p in SCENARIO_DIRECTORY.glob("*.yaml")))
            raise ScenarioError(f"scenario: no scenario named {text!r} (known: {known})")
        return path
    path = candidate if relative_to is None or candidate.is_absolute() else relative_to / candidate
    if path.is_dir():
        raise ScenarioError(f"scenario: {path} is a folder, not a scenario file")
    if path.exists() and not path.is_file():
        raise ScenarioError(f"scenario: {path} is not a regular file (a device or a pipe, say)")
    if not path.is_file():
        raise ScenarioError(f"scenario: {path}: no such file")
    return path


def read_document(path: Path, empty_hint="state the scenario's fields, or start from a shipped "
                                          "one with e.g. 'base: paper'") -> dict:
    """One YAML file as a mapping; a clear error for invalid YAML, a duplicate key, or nothing
    (``empty_hint`` says what the file should hold)."""
    try:
        with open(path, encoding="utf-8") as stream:
            data = yaml.load(stream, Loader=_UniqueKeyLoader)
    except yaml.YAMLError as error:
        message = " ".join(str(error).split())
        raise ScenarioError(f"{path.name}: not valid YAML ({message})") from None
    except UnicodeDecodeError as error:
        raise ScenarioError(f"{path.name}: not UTF-8 text (byte {error.start} is "
                            f"{error.object[error.start]:#04x})") from None
    except OSError as error:
        raise ScenarioError(f"{path}: cannot be read ({error.strerror})") from None
    if data is None:
        raise ScenarioError(f"{path.name}: the file is empty; {empty_hint}")
    if not isinstance(data, dict):
        raise ScenarioError(f"{path.name}: expected a mapping of fields at the top level")
    return data


# A scenario file's layers.

def scenario_layers(path: Path) -> list:
    """The documents of the scenario file ``path`` and of its ``base`` chain, the furthest base
    first: each layer states what differs from the one before. Only the file's own layer keeps a
    ``name`` and ``description``; without a name of its own the scenario is named after the
    file (its stem, with any character a name cannot hold, a space say, as ``_``)."""
    layers, chain, file = [], (), path
    while True:
        if file.resolve() in chain:
            names = " -> ".join(p.name for p in chain + (file.resolve(),))
            raise ScenarioError(f"{file.name}: base: the scenarios inherit in a circle ({names})")
        chain += (file.resolve(),)
        data = _files_from(read_document(file), file.parent)
        if layers:
            data.pop("name", None)
            data.pop("description", None)
        base_name = data.pop("base", None)
        layers.insert(0, data)
        if base_name is None:
            break
        if not isinstance(base_name, str):
            raise ScenarioError(f"{file.name}: base: expected a scenario name or path, got "
                                f"{base_name!r}")
        try:
            file = scenario_path(base_name, relative_to=file.parent)
        except ScenarioError as error:
            raise ScenarioError(f"{file.name}: base: "
                                f"{str(error).removeprefix('scenario: ')}") from None
    if "name" not in layers[-1]:
        layers[-1] = {**layers[-1], "name": re.sub(r"[^\w-]", "_", path.stem)}
    return layers


# The fields that name a file, read relative to the scenario file that names them (as ``base``
# is): (the path of groups, the field).
FILE_FIELDS = ((("sensing", "measurement"), "replay"),)


def _files_from(data, folder: Path):
    """``data`` with its file fields' relative paths made absolute from ``folder``."""
    for groups, name in FILE_FIELDS:
        node = data
        for group in groups:
            node = node.get(group) if isinstance(node, dict) else None
        if isinstance(node, dict) and isinstance(node.get(name), str):
            value = Path(node[name]).expanduser()
            if not value.is_absolute():
                node[name] = str((folder / value).resolve())
    return data


# Overrides.

def _set_path(data, keys, value, dotted):
    node = data
    for key in keys[:-1]:
        child = node.get(key)
        if isinstance(child, str):  # a variant given by its type name alone
            child = {"type": child}
        elif child is None:
            child = {}
        if not isinstance(child, dict):
            raise ScenarioError(f"{dotted}: {key} is not a group of fields")
        node[key] = child
        node = child
    node[keys[-1]] = value


def _plain(value):
    """``value`` with numpy scalars and arrays, at any depth of mappings and lists, as plain
    Python (what a notebook hands over)."""
    if hasattr(value, "tolist"):   # numpy scalars and arrays
        return value.tolist()
    if isinstance(value, dict):
        return {key: _plain(item) for key, item in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(item) for item in value]
    return value


def parse_value(value):
    """An override's value: YAML text (``[8.0]``, ``true``, ``null``, ``3``) is parsed, anything
    else is taken as it is; numpy values, at any depth, become plain Python."""
    if isinstance(value, str):
        try:
            return _numbers(yaml.load(f"value: {value}", Loader=_UniqueKeyLoader)["value"])
        except Exception:  # a string that is not YAML stays a string
            return value
    return _plain(value)


def override_document(overrides) -> dict:
    """``{"dotted.field": value}`` as one nested document."""
    document = {}
    for dotted, value in (overrides or {}).items():
        keys = str(dotted).split(".")
        if not all(keys):
            raise ScenarioError(f"{dotted}: not a dotted field name")
        _set_path(document, keys, parse_value(value), dotted)
    return document


# The one walk: layers merged, checked against the schema and tagged for yaml_load_typed.

def resolve(schema, layers, defaults=None, path=""):
    """The document ``yaml_load_typed`` reads for ``schema`` from ``layers`` (mappings, each over
    the ones before): groups merge field by field, variants by type (see the module docstring),
    everything else replaces; on the way, an unknown key, a wrong type or a non-finite number is
    a ScenarioError naming its dotted path, numbers written as strings become numbers, and each
    variant is tagged with its class. The layers are left as they were."""
    defaults = schema() if defaults is None else defaults
    fields = _fields(schema)
    values = {}
    for layer in layers:
        if not isinstance(layer, dict):
            raise ScenarioError(f"{path or 'scenario'}: expected a mapping, got {layer!r}")
        for key, value in layer.items():
            if key not in fields:
                where = f"{path}.{key}" if path else str(key)
                raise ScenarioError(f"{where}: unknown field (known: {', '.join(fields)})")
            values.setdefault(key, []).append(value)
    result = {}
    for key, given in values.items():
        where = f"{path}.{key}" if path else key
        kind, info = fields[key]
        if kind == "value":
            result[key] = _check_value(info, given[-1], where)
            continue
        if kind == "group":
            # A value that is not a mapping replaces the ones before (and is refused).
            start = 0
            for index, value in enumerate(given):
                if not isinstance(value, dict):
                    start = index
            result[key] = resolve(info, given[start:], getattr(defaults, key), where)
            continue
        result[key] = _resolve_variant(info, given, getattr(defaults, key), where)
    return result


def _resolve_variant(classes, given, default, where):
    """A variant's layers: a type name alone or a mapping, each may change the type; a change
    keeps the fields both types have."""
    name = type(default).type_name
    layers = []
    for value in given:
        if isinstance(value, str):
            value = {"type": value}
        if not isinstance(value, dict):
            kind = next(iter(classes.values())).variant_kind
            raise ScenarioError(f"{where}: expected a {kind} type name or a mapping of fields, "
                                f"got {value!r}")
        new = value.get("type", name)
        if not isinstance(new, str) or new not in classes:
            kind = next(iter(classes.values())).variant_kind
            raise ScenarioError(f"{where}.type: unknown {kind} type {new!r} (known: "
                                f"{', '.join(classes)})")
        cls = classes[new]
        if new != name:
            known = _fields(cls)
            for layer in layers:
                for key in list(layer):
                    if key not in known:
                        del layer[key]
            name = new
        own = dict(value)
        own.pop("type", None)
        layers.append(own)
    cls = classes[name]
    tagged = resolve(cls, layers, cls() if type(default) is not cls else default, where)
    tagged["_tag"] = "!" + cls.__name__
    return tagged


@functools.cache
def _fields(schema) -> dict:
    """{field: ("variant", {name: class}) | ("group", dataclass) | ("value", annotation)} of a
    config dataclass, in the order of its fields."""
    hints = _hints(schema)
    fields = {}
    for f in dataclasses.fields(schema):
        annotation = hints[f.name]
        classes = variant_classes(annotation)
        if classes is not None:
            fields[f.name] = ("variant", classes)
        elif dataclasses.is_dataclass(annotation):
            fields[f.name] = ("group", annotation)
        else:
            fields[f.name] = ("value", _value_kind(annotation))
    return fields


def _value_kind(annotation):
    """(list?, scalar type, None allowed?) of a field's annotation."""
    if typing.get_origin(annotation) is list:
        (item,) = typing.get_args(annotation)
        return True, item, False
    args = typing.get_args(annotation)
    if typing.get_origin(annotation) is typing.Union:
        (scalar,) = (a for a in args if a is not type(None))
        return False, scalar, type(None) in args
    return False, annotation, False


def _check_value(kind, value, where):
    is_list, scalar_type, optional = kind
    if is_list:
        if not isinstance(value, list):
            raise ScenarioError(f"{where}: expected a list, got {value!r}")
        checked = []
        for index, item in enumerate(value):
            checked.append(_check_scalar(scalar_type, item, f"{where}[{index}]"))
        return checked
    if value is None and optional:
        return None
    return _check_scalar(scalar_type, value, where)


def _check_scalar(scalar_type, value, where):
    """The value, checked against (and for numbers written as strings, converted to) its type."""
    if scalar_type is float and isinstance(value, str):
        try:
            value = float(value)
        except ValueError:
            pass
    if scalar_type is float:
        ok = isinstance(value, (int, float)) and not isinstance(value, bool)
        if ok and not math.isfinite(value):
            raise ScenarioError(f"{where}: must be a finite number, got {value!r}")
    elif scalar_type is int:
        ok = isinstance(value, int) and not isinstance(value, bool)
    elif scalar_type is bool:
        ok = isinstance(value, bool)
    elif scalar_type is str:
        ok = isinstance(value, str)
    else:
        ok = True
    if not ok:
        raise ScenarioError(f"{where}: expected {scalar_type.__name__}, got {value!r}")
    return value


def _numbers(value):
    """YAML 1.1 reads 1e-6 as a string; numbers written that way are numbers all the same."""
    if isinstance(value, list):
        return [_numbers(item) for item in value]
    if isinstance(value, str):
        try:
            return float(value)
        except ValueError:
            return value
    return value


# Writing a resolved scenario back.

def to_document(config) -> dict:
    """Every field of a config tree as plain data, each variant with its ``type``: loading the
    result gives the same tree."""
    result = {}
    for f in dataclasses.fields(config):
        value = getattr(config, f.name)
        if variant_classes(_hints(type(config))[f.name]) is not None:
            result[f.name] = {"type": type(value).type_name, **to_document(value)}
        elif dataclasses.is_dataclass(value):
            result[f.name] = to_document(value)
        elif isinstance(value, (list, tuple)):
            result[f.name] = list(value)
        else:
            result[f.name] = value
    return result


def dump_document(document: dict, header: str = "") -> str:
    text = yaml.safe_dump(document, sort_keys=False, default_flow_style=None, width=100)
    return header + text


def parse_overrides(items):
    """``--set KEY=VALUE`` items as a mapping of dotted fields to values (text, read as YAML later)."""
    overrides = {}
    for item in items:
        key, separator, value = item.partition("=")
        if not separator or not key.strip():
            raise ScenarioError(f"--set {item!r}: expected KEY=VALUE")
        overrides[key.strip()] = value.strip()
    return overrides
