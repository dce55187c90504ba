"""Configs: one frozen dataclass per component, loaded from ``configs/*.yaml`` with
``key=value`` command-line overrides (dotted keys reach nested dataclasses).

    cfg = load_config(DemoConfig, "demo", ["task=door-open", "render.height=128"])

* A YAML file may start from another: ``base: indomain`` (a config name or a path) merges this
  file's keys over that file's; files list only what differs from their base / the dataclass.
* A nested section whose dataclass has a ``from_name`` classmethod may be given as one string
  (``reward.large=animatelcm``: :meth:`a2a_jax.pretrained.AnimateDiffConfig.from_name`) or as a
  mapping of its fields over the default its parent declares, or over the value a base file or
  the config file named (``reward.large.latent_size=8`` over ``reward.large: animatelcm``).
* Values are checked when the config loads: types (numbers as a user writes them, ``1e-4``,
  ``.5``, ``5.``), and the bounds / choices / output suffixes a field declares with
  :func:`setting` (``n_envs: int = setting(1, min=1)``).
* A field's one-line meaning (``a2a VERB --help``) is its ``setting(help=...)`` or else its
  comment in the dataclass source (on the field's line, or the comment lines right above it).
"""

from __future__ import annotations

import dataclasses
import difflib
import functools
import importlib.resources
import inspect
import io
import math
import pathlib
import re
import tokenize
import types
import typing
from typing import Any, Callable, Iterable, Sequence, TypeVar

import yaml

from a2a_jax.errors import UserError


def _config_dir() -> pathlib.Path:
    """The repository's ``configs/`` beside this package in a checkout (identified by its
    pyproject.toml: an editable install or PYTHONPATH), else the installed package data
    ``a2a_jax.configs`` (a wheel)."""
    root = pathlib.Path(__file__).resolve().parents[1]
    if (root / "pyproject.toml").is_file() and (root / "configs").is_dir():
        return root / "configs"
    return pathlib.Path(str(importlib.resources.files("a2a_jax.configs")))


CONFIG_DIR = _config_dir()

T = TypeVar("T")

# A number as YAML 1.2 writes it (PyYAML's YAML 1.1 reads 1e-4 and 1E-3 as strings).
_NUMBER = re.compile(r"[-+]?(\.[0-9]+|[0-9][0-9_]*(\.[0-9_]*)?)([eE][-+]?[0-9]+)?|[-+]?\.(inf|Inf|INF)|\.(nan|NaN|NAN)")


class ConfigError(UserError, ValueError):
    """A config file or override names an unknown key or a value of the wrong type or range."""


def setting(default: Any = dataclasses.MISSING, *, help: str = "", min: float | None = None,
            max: float | None = None, choices: Iterable[str] | Callable[[], Iterable[str]] | None = None,
            suffix: tuple[str, ...] | None = None, check: Callable[[Any], Any] | None = None,
            default_factory: Any = dataclasses.MISSING) -> Any:
    """A config field with declared limits, checked by :func:`from_dict` on every value given
    (each element of a tuple): ``min`` / ``max`` (inclusive), ``choices`` (names, or a function
    returning them, read lazily from a registry), ``suffix`` (e.g. ``(".gif", ".mp4")``; ``""``
    always passes), ``check`` (raises ``ValueError`` / ``KeyError`` with a message)."""
    meta = {k: v for k, v in dict(help=help, min=min, max=max, choices=choices, suffix=suffix, check=check).items()
            if v not in (None, "")}
    return dataclasses.field(default=default, default_factory=default_factory, metadata=meta)


DATA_FILES = ("prompts.yaml", "corpus_captions.yaml")  # tables read by name, not verb configs


def config_names(root: pathlib.Path | None = None) -> list[str]:
    """Every config under ``configs/`` by name (``"demo"``, ``"paper/table1"``), the data tables excluded."""
    root = root or CONFIG_DIR
    return sorted(p.relative_to(root).with_suffix("").as_posix() for p in root.rglob("*.yaml")
                  if p.name not in DATA_FILES)


def config_path(name_or_path: str | pathlib.Path) -> pathlib.Path:
    """``"demo"`` -> ``configs/demo.yaml``; an existing path is returned as is."""
    path = pathlib.Path(name_or_path)
    if path.suffix in (".yaml", ".yml"):
        if not path.exists():
            raise ConfigError(f"config file {str(path)!r} does not exist; give an existing .yaml path or a config name")
        return path
    path = CONFIG_DIR / f"{name_or_path}.yaml"
    if not path.exists():
        raise ConfigError(f"no config named {str(name_or_path)!r}{_closest(str(name_or_path), config_names())}; "
                          f"known: {', '.join(config_names())}")
    return path


def read_yaml(name_or_path: str | pathlib.Path, inherit: bool = True) -> dict[str, Any]:
    """The mapping of a config file, with its ``base:`` chain merged under it (``inherit=False``:
    ``base`` is an ordinary key, for configs with a field of that name, e.g. AnimateDiffConfig's)."""
    return functools.reduce(merge, read_layers(name_or_path, inherit=inherit), {})


def read_layers(name_or_path: str | pathlib.Path, _chain: tuple[pathlib.Path, ...] = (),
                inherit: bool = True) -> list[dict[str, Any]]:
    """The mappings of a config file's ``base:`` chain, the first base first and the file last."""
    path = config_path(name_or_path)
    if path.resolve() in _chain:
        raise ConfigError(f"config {str(path)!r} is its own base (chain: {' -> '.join(map(str, _chain))})")
    try:
        values = yaml.safe_load(path.read_text()) or {}
    except yaml.YAMLError as e:
        raise ConfigError(f"config file {str(path)!r} is not valid YAML ({' '.join(str(e).split())}); fix the file")
    if not isinstance(values, dict):
        raise ConfigError(f"config file {str(path)!r} must hold a mapping of keys, got {type(values).__name__}")
    base = values.pop("base", None) if inherit else None
    if base is None:
        return [values]
    if not isinstance(base, str):
        raise ConfigError(f"base: in {str(path)!r} must name one config, got {base!r}")
    return [*read_layers(base, (*_chain, path.resolve())), values]


def parse_overrides(overrides: Sequence[str]) -> dict[str, Any]:
    """``["a.b=3", "c=[1, 2]"]`` -> ``{"a": {"b": 3}, "c": [1, 2]}`` (values parsed as YAML)."""
    tree: dict[str, Any] = {}
    for item in overrides:
        if "=" not in item:
            raise ConfigError(f"override {item!r} is not of the form key=value (see a2a VERB --help)")
        key, raw = item.split("=", 1)
        node = tree
        *parents, leaf = key.strip().split(".")
        for part in parents:
            node = node.setdefault(part, {})
            if not isinstance(node, dict):
                raise ConfigError(f"override {item!r} conflicts with an earlier one")
        try:
            node[leaf] = yaml.safe_load(raw) if raw.strip() else ""
        except yaml.YAMLError:
            raise ConfigError(f"override {item!r}: the value is not valid YAML; quote it or fix the brackets")
    return tree


def merge(base: dict[str, Any], update: dict[str, Any]) -> dict[str, Any]:
    """Recursive dict merge; ``update`` wins."""
    out = dict(base)
    for k, v in update.items():
        out[k] = merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


def from_dict(cls: type[T], values: dict[str, Any], where: str = "", base: T | None = None) -> T:
    """Builds dataclass ``cls`` from a nested dict, refusing unknown keys, bad types and values
    outside the declared limits. Keys not given keep their value in ``base`` (default: the
    dataclass defaults); a nested section starts from the default its parent declares."""
    if not isinstance(values, dict):
        raise ConfigError(f"{where.rstrip('.') or cls.__name__} must be a mapping, got {values!r}")
    fields = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(set(values) - set(fields))
    if unknown:
        hint = _closest(unknown[0], fields)
        raise ConfigError(f"unknown key(s) {unknown} in {where.rstrip('.') or cls.__name__}{hint}; "
                          f"valid keys: {sorted(fields)}")
    hints = typing.get_type_hints(cls)
    kwargs = {}
    for name, value in values.items():
        default = getattr(base, name) if base is not None else _default(fields[name])
        kwargs[name] = _coerce(hints[name], value, f"{where}{name}", default)
        _check_limits(fields[name], kwargs[name], f"{where}{name}")
    try:
        return dataclasses.replace(base, **kwargs) if base is not None else cls(**kwargs)
    except (ValueError, KeyError) as e:  # a dataclass's own consistency check (__post_init__)
        raise ConfigError(f"{where.rstrip('.') or cls.__name__}: {_message(e)}") from e


def _default(field: dataclasses.Field) -> Any:
    if field.default is not dataclasses.MISSING:
        return field.default
    return field.default_factory() if field.default_factory is not dataclasses.MISSING else None


def _message(e: BaseException) -> str:
    return " ".join(str(e.args[0] if isinstance(e, KeyError) and e.args else e).split())


def _closest(name: str, known: Iterable[str]) -> str:
    match = difflib.get_close_matches(name, list(known), n=1)
    return f" (did you mean {match[0]!r}?)" if match else ""


def _coerce(hint: Any, value: Any, where: str, default: Any = None) -> Any:
    origin = typing.get_origin(hint)
    if dataclasses.is_dataclass(hint) and isinstance(value, str) and hasattr(hint, "from_name"):
        try:
            return hint.from_name(value)
        except (ValueError, KeyError) as e:
            raise ConfigError(f"{where}: {_message(e)}") from e
    if dataclasses.is_dataclass(hint):
        return from_dict(hint, value, where + ".", default if isinstance(default, hint) else None)
    if dict in (hint, origin) and isinstance(value, dict) and isinstance(default, dict):
        return merge(default, value)  # a mapping field: keys over its value so far
    if origin in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(hint) if a is not type(None)]
        if value is None:
            return None
        return _coerce(args[0], value, where) if len(args) == 1 else value
    if origin is tuple:
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{where} must be a list, got {value!r}")
        args = typing.get_args(hint)
        elem = args[0] if args else Any
        return tuple(_coerce(elem, v, where) for v in value)
    if hint is float:
        number = _number(value)
        if number is None:
            raise ConfigError(f"{where} must be a number (e.g. 1e-4, 0.5), got {value!r}")
        return number
    if hint is int:
        number = _number(value)
        if number is None or not math.isfinite(number) or number != int(number):
            raise ConfigError(f"{where} must be a whole number, got {value!r}")
        return int(number)
    if hint in (str, bool) and not isinstance(value, hint):
        raise ConfigError(f"{where} must be {hint.__name__}, got {value!r}")
    return value


def _number(value: Any) -> float | None:
    """int / float / a YAML 1.2 number string -> float; anything else (bool, list, text) -> None."""
    if isinstance(value, bool):
        return None
    if isinstance(value, (int, float)):
        return float(value)
    if isinstance(value, str) and _NUMBER.fullmatch(value.strip()):
        return float(value.strip().replace("_", "").lower().replace(".inf", "inf").replace(".nan", "nan"))
    return None


def _check_limits(field: dataclasses.Field, value: Any, where: str) -> None:
    meta = field.metadata
    if value is None or not meta:
        return
    for v in value if isinstance(value, tuple) else (value,):
        if "min" in meta and isinstance(v, (int, float)) and not v >= meta["min"]:
            raise ConfigError(f"{where} must be >= {meta['min']}, got {v!r}")
        if "max" in meta and isinstance(v, (int, float)) and not v <= meta["max"]:
            raise ConfigError(f"{where} must be <= {meta['max']}, got {v!r}")
        if "choices" in meta:
            known = list(meta["choices"]() if callable(meta["choices"]) else meta["choices"])
            if v not in known:
                raise ConfigError(f"{where} must be one of {', '.join(known)}, got {v!r}{_closest(str(v), known)}")
        if "suffix" in meta and v != "" and not str(v).endswith(meta["suffix"]):
            raise ConfigError(f"{where} must end in {' or '.join(meta['suffix'])}, got {v!r}")
        if "check" in meta:
            try:
                meta["check"](v)
            except (ValueError, KeyError) as e:
                raise ConfigError(f"{where}: {_message(e)}") from e


def load_config(cls: type[T], name_or_path: str | pathlib.Path, overrides: Sequence[str] = ()) -> T:
    """YAML file (by name in ``configs/`` or path) + ``key=value`` overrides -> ``cls``: each file of
    the ``base:`` chain, then the overrides, applies over the config built so far (:func:`from_dict`'s
    ``base``), so a mapping given for a section an earlier layer named by one string sets fields of
    the named value (``reward.large: animatelcm`` + ``reward.large.dtype=float32``: AnimateLCM in float32)."""
    inherit = "base" not in {f.name for f in dataclasses.fields(cls)}
    cfg = None
    for layer in [*read_layers(name_or_path, inherit=inherit), parse_overrides(overrides)]:
        cfg = from_dict(cls, layer, base=cfg)
    return cfg


def split_cli_args(default_name: str, args: Sequence[str]) -> tuple[str, list[str]]:
    """A verb's argv ``[config=NAME_OR_PATH] [key=value ...]`` -> (config name, overrides)."""
    names = [a.split("=", 1)[1] for a in args if a.startswith("config=")]
    if len(names) > 1:
        raise ConfigError(f"config= given {len(names)} times: {names}; give one")
    return (names[0] if names else default_name), [a for a in args if not a.startswith("config=")]


def load_cli_config(cls: type[T], default_name: str, args: Sequence[str]) -> T:
    """A verb's argv ``[config=NAME_OR_PATH] [key=value ...]`` -> ``cls``: the file named by
    ``config=`` (else ``default_name``) with the other items as overrides."""
    return load_config(cls, *split_cli_args(default_name, args))


def to_dict(cfg: Any) -> dict[str, Any]:
    return dataclasses.asdict(cfg)


def startable_configs(cls: type, default: str) -> list[str]:
    """The shipped configs a verb of config ``cls`` can start from: ``default`` and every other
    config that sets something and loads as ``cls``."""
    names = [default]
    for name in config_names():
        if name == default or not read_yaml(name):
            continue
        try:
            load_config(cls, name)
        except ConfigError:
            continue
        names.append(name)
    return names


# --- help ----------------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class KeyHelp:
    """One row of ``a2a VERB --help``."""

    key: str  # dotted
    type: str
    default: str
    meaning: str
    limits: str


def describe(cls: type, prefix: str = "", defaults: Any = None) -> list[KeyHelp]:
    """Every key of config ``cls`` (nested dataclasses flattened to dotted keys, with the defaults
    their parent gives them; the items of a tuple of dataclasses as ``key[].field``)."""
    rows = []
    hints = typing.get_type_hints(cls)
    comments = field_comments(cls)
    for f in dataclasses.fields(cls):
        hint, key = hints[f.name], prefix + f.name
        default = getattr(defaults, f.name) if defaults is not None else _default(f)
        if dataclasses.is_dataclass(hint):
            rows += describe(hint, key + ".", default)
            continue
        rows.append(KeyHelp(key, _type_name(hint), _yaml_inline(default),
                            f.metadata.get("help") or comments.get(f.name, ""), _limits(f.metadata)))
        item = typing.get_args(hint)[0] if typing.get_origin(hint) is tuple and typing.get_args(hint) else None
        if dataclasses.is_dataclass(item):
            rows += describe(item, key + "[].")
    return rows


def _type_name(hint: Any) -> str:
    name = hint.__name__ if isinstance(hint, type) else str(hint)
    return re.sub(r"\b(?:\w+\.)+(\w+)", r"\1", name)


def _yaml_inline(value: Any) -> str:
    return yaml.safe_dump(_plain(value), default_flow_style=True, width=10**6).strip().removesuffix("\n...").strip()


def _plain(value: Any) -> Any:
    if dataclasses.is_dataclass(value):
        return _plain(dataclasses.asdict(value))
    if isinstance(value, (tuple, list)):
        return [_plain(v) for v in value]
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    return value


def _limits(meta: typing.Mapping[str, Any]) -> str:
    parts = [f"{op} {meta[k]}" for k, op in (("min", ">="), ("max", "<=")) if k in meta]
    if "choices" in meta and not callable(meta["choices"]):
        parts.append("one of " + " | ".join(meta["choices"]))
    elif "choices" in meta:
        parts.append("a known name")
    if "suffix" in meta:
        parts.append("ends in " + " | ".join(meta["suffix"]))
    return ", ".join(parts)


@functools.cache
def field_comments(cls: type) -> dict[str, str]:
    """Field name -> its comment in the source of the class that declares it (``cls`` or a
    dataclass it inherits from): the comment on the field's line, else the comment lines right
    above it (joined)."""
    out: dict[str, str] = {}
    for klass in reversed(cls.__mro__):
        if dataclasses.is_dataclass(klass):
            out.update(_declared_comments(klass))
    return out


def _declared_comments(cls: type) -> dict[str, str]:
    try:
        lines, _ = inspect.getsourcelines(cls)
    except (OSError, TypeError):
        return {}
    source = "".join(lines)
    text = source.splitlines()
    comments: dict[int, str] = {}
    for tok in tokenize.generate_tokens(io.StringIO(source).readline):
        if tok.type == tokenize.COMMENT:
            comments[tok.start[0]] = tok.string.lstrip("#").strip()
    names = {f.name for f in dataclasses.fields(cls)}
    out = {}
    for number, line in enumerate(text, 1):
        match = re.match(r"\s+(\w+)\s*:", line)
        if not match or match.group(1) not in names or match.group(1) in out:
            continue
        if number in comments and not line.lstrip().startswith("#"):
            out[match.group(1)] = comments[number]
            continue
        above: list[str] = []
        while (prev := number - 1 - len(above)) in comments and text[prev - 1].lstrip().startswith("#"):
            above.insert(0, comments[prev])
        if above:
            out[match.group(1)] = " ".join(above)
    return out
