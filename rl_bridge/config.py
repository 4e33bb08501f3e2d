"""Typed configs: dataclasses filled from a YAML file plus dotted command-line overrides.

Every script's config is a dataclass tree. OmegaConf merges, in order, the dataclass defaults,
the YAML file given with ``--config`` and ``key.sub=value`` overrides, and rejects unknown keys and
ill-typed values. Ranges and choices are declared in each field's metadata (``help``, ``ge``,
``gt``, ``le``, ``lt``, ``choices``) and checked after the merge, so a bad value is reported with
the field, the value and what is allowed. ``envs`` declares its scenario configs the same way
without importing this module.
"""

from __future__ import annotations

import argparse
import dataclasses
import difflib
import math
import sys
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any, TypeVar

from omegaconf import DictConfig, ListConfig, OmegaConf
from omegaconf.errors import ConfigKeyError, OmegaConfBaseException, ValidationError

from envs.errors import WorkerError
from rl_bridge.errors import ConfigError, UserError

T = TypeVar("T")

_BOUNDS: dict[str, tuple[Callable[[Any, Any], bool], str]] = {
    "ge": (lambda v, b: v >= b, ">="),
    "gt": (lambda v, b: v > b, ">"),
    "le": (lambda v, b: v <= b, "<="),
    "lt": (lambda v, b: v < b, "<"),
}


def param(default: Any = dataclasses.MISSING, help: str = "", **rules: Any) -> Any:
    """A dataclass field with its help text and validation rules (ge/gt/le/lt/choices).

    Mutable defaults (lists, dicts) are wrapped in a default factory.
    """
    metadata = {"help": help, **rules}
    if isinstance(default, list | dict):
        value = default
        return dataclasses.field(default_factory=lambda: type(value)(value), metadata=metadata)
    return dataclasses.field(default=default, metadata=metadata)


def _fields(schema: Any, prefix: str = "") -> Iterator[tuple[str, dataclasses.Field, Any]]:
    """Yield (dotted key, field, value-or-default) for every leaf and group of a dataclass tree."""
    for f in dataclasses.fields(schema):
        key = f"{prefix}{f.name}"
        value = getattr(schema, f.name) if not isinstance(schema, type) else _default(f)
        yield key, f, value
        if dataclasses.is_dataclass(value):
            yield from _fields(value, f"{key}.")


def _default(f: dataclasses.Field) -> Any:
    if f.default is not dataclasses.MISSING:
        return f.default
    if f.default_factory is not dataclasses.MISSING:
        return f.default_factory()
    return "???"


def valid_keys(schema: type) -> list[str]:
    """All dotted keys that a config of this schema accepts."""
    return [key for key, _, _ in _fields(schema)]


def _closest(key: str, schema: type) -> str:
    keys = valid_keys(schema)
    match = difflib.get_close_matches(key, keys, n=1, cutoff=0.0)
    if not match:
        return ""
    # A misspelt leaf in the right group is more useful than a match anywhere.
    group = key.rsplit(".", 1)[0] + "." if "." in key else ""
    in_group = [k for k in keys if k.startswith(group) and k.count(".") == key.count(".")]
    best = difflib.get_close_matches(key, in_group, n=1, cutoff=0.0) or match
    return f"; did you mean '{best[0]}'?"


def _finite(value: Any) -> bool:
    """No NaN or inf in a number, or in a list or mapping of them."""
    if isinstance(value, float):
        return math.isfinite(value)
    if isinstance(value, list | tuple):
        return all(map(_finite, value))
    if isinstance(value, dict):
        return all(map(_finite, value.values()))
    return True


def _check_rules(cfg: Any) -> None:
    for key, f, value in _fields(cfg):
        rules = f.metadata
        if value is None:
            continue
        if not _finite(value):
            raise ConfigError(f"config key '{key}': {value!r} is not a finite number")
        if "choices" in rules and value not in rules["choices"]:
            allowed = ", ".join(repr(c) for c in rules["choices"])
            raise ConfigError(f"config key '{key}': {value!r} is not one of {allowed}")
        for name, (ok, symbol) in _BOUNDS.items():
            if name in rules and not ok(value, rules[name]):
                bound = rules[name]
                raise ConfigError(
                    f"config key '{key}': {value!r} is out of range; it must be {symbol} {bound}"
                )


def load_config(schema: type[T], config_file: str | Path | None, overrides: Sequence[str]) -> T:
    """Defaults <- YAML file <- ``key=value`` overrides, validated; returns a ``schema``."""
    layers: list[DictConfig | ListConfig] = []
    if config_file is not None:
        path = Path(config_file)
        if not path.is_file():
            raise ConfigError(f"config file {path} does not exist")
        try:
            layer = OmegaConf.load(path)
        except Exception as exc:
            reason = " ".join(str(exc).split())
            raise ConfigError(f"config file {path} is not valid YAML: {reason}") from None
        if not isinstance(layer, DictConfig):
            raise ConfigError(f"config file {path} must be a mapping of config keys, not a list")
        layers.append(layer)
    for item in overrides:
        if "=" not in item:
            raise ConfigError(f"override {item!r} must look like key=value (e.g. train.lr=1e-4)")
    return _build(schema, layers, overrides)


def load_run_config(
    schema: type[T], config_file: str | Path | None, overrides: Sequence[str], resume: bool
) -> T:
    """A training script's config. With ``resume`` the run's saved ``config.yaml`` is the config,
    never rewritten: an override is refused unless it equals the saved value, naming the keys
    that differ (a changed setting would silently mix two runs in one)."""
    cfg = load_config(schema, config_file, overrides)
    saved_path = Path(cfg.out) / "config.yaml"
    if not resume or not saved_path.is_file():
        return cfg
    saved = load_config(schema, saved_path, [])
    given, kept = OmegaConf.structured(cfg), OmegaConf.structured(saved)
    differ = []
    for key in dict.fromkeys(item.split("=", 1)[0] for item in overrides):
        new, old = OmegaConf.select(given, key), OmegaConf.select(kept, key)
        if new != old:
            differ.append(f"{key} (saved {old!r}, given {new!r})")
    if differ:
        raise ConfigError(
            f"--resume: {'; '.join(differ)} differ from the run's {saved_path}; resume without "
            "them, or start a new run in another out=DIR"
        )
    return saved


def _build(schema: type[T], layers: list[Any], overrides: Sequence[str] = ()) -> T:
    """Merge the layers and the dotted overrides onto the schema, then validate."""
    try:
        layers = [*layers, OmegaConf.from_dotlist(list(overrides))]
        cfg = OmegaConf.to_object(OmegaConf.merge(OmegaConf.structured(schema), *layers))
    except ConfigKeyError as exc:
        key = exc.full_key or str(exc.key)
        raise ConfigError(f"unknown config key '{key}'{_closest(key, schema)}") from None
    except ValidationError as exc:
        raise ConfigError(
            f"config key '{exc.full_key}': {exc.msg.splitlines()[0]}"
            f" (expected {_type_name(schema, exc.full_key)})"
        ) from None
    except OmegaConfBaseException as exc:
        raise ConfigError(f"bad config: {str(exc).splitlines()[0]}") from None
    _check_rules(cfg)
    return cfg  # type: ignore[return-value]


def _type_name(schema: type, key: str) -> str:
    for k, f, _ in _fields(schema):
        if k == key:
            return getattr(f.type, "__name__", str(f.type))
    return "a value of the declared type"


def to_yaml(cfg: Any) -> str:
    return OmegaConf.to_yaml(OmegaConf.structured(cfg))


def to_dict(cfg: Any) -> dict[str, Any]:
    """Plain nested dict (for checkpoints, which must hold only primitives)."""
    return OmegaConf.to_container(OmegaConf.structured(cfg), resolve=True)  # type: ignore[return-value]


def from_dict(schema: type[T], data: dict[str, Any]) -> T:
    """Rebuild a config saved with `to_dict` (e.g. from a checkpoint), validated like a file."""
    return _build(schema, [OmegaConf.create(data)])


def save_config(cfg: Any, run_dir: str | Path) -> Path:
    """Write the resolved config as ``config.yaml`` in the run directory."""
    path = Path(run_dir) / "config.yaml"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(to_yaml(cfg))
    return path


def _help_table(schema: type) -> str:
    lines = ["config keys (override with key=value):"]
    for key, f, value in _fields(schema):
        if dataclasses.is_dataclass(value):
            continue
        rules = [
            f"{symbol} {f.metadata[name]}"
            for name, (_, symbol) in _BOUNDS.items()
            if name in f.metadata
        ]
        if "choices" in f.metadata:
            rules.append("one of " + ", ".join(map(str, f.metadata["choices"])))
        extra = f" [{'; '.join(rules)}]" if rules else ""
        lines.append(f"  {key} = {value!r}{extra}\n      {f.metadata.get('help', '')}")
    return "\n".join(lines)


def make_parser(
    schema: type, description: str, default_config: str | Path | None = None
) -> argparse.ArgumentParser:
    """An argparse parser with ``--config FILE`` and free ``key=value`` overrides.

    Scripts may add their own flags (``--resume``) before parsing, with
    ``parse_intermixed_args`` so that flags and overrides come in any order.
    """
    parser = argparse.ArgumentParser(
        description=description,
        epilog=_help_table(schema),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument(
        "--config",
        default=str(default_config) if default_config else None,
        help=f"YAML config file (default: {default_config})",
    )
    parser.add_argument("overrides", nargs="*", metavar="key=value", help="dotted overrides")
    return parser


def run_cli(main: Callable[[], Any]) -> None:
    """Run a script's main; user errors become one line on stderr and exit code 2."""
    try:
        main()
    except (UserError, WorkerError) as exc:
        message = " ".join(part.strip() for part in str(exc).splitlines() if part.strip())
        print(f"error: {message}", file=sys.stderr)
        sys.exit(2)
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        sys.exit(130)
