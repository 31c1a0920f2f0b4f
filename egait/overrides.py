"""Any field of a TrainConfig from the command line: `--set PATH=VALUE`.

    --set env.terrain=rough_slope --set ppo.learning_rate=3e-4 --set env.reward.aux_scales.orientation=0
    --set env.randomization=off --set env.reward=paper_anymal --set env.reset_joint_scale=0.8,1.2

PATH is the attribute path from the TrainConfig, as in Python (`cfg.ppo.learning_rate`). Its last
part may also name one entry of a named-scale field (`env.reward.aux_scales.orientation`). VALUE
is read as the field's annotation says: bool (true/false), int (3, 3.0 or 2e8), finite float,
string, a tuple as comma-separated values (brackets optional; empty for ()), None for an
optional field, and for a whole sub-config the name of one of its named forms (the class's
constructors such as `RandomizationConfig.off()`, and the reward presets).

All overrides of one command line are applied together, and the result is built and validated
exactly as a config built in Python is (`egait.config`), so that two overrides that only make
sense together (`ppo.num_envs` and `ppo.minibatches`) are checked as a pair. Every refusal is an
`OverrideError`, one line naming the override and what is allowed.
"""

from __future__ import annotations

import dataclasses
import inspect
import math
import re
import typing
from typing import Any, Sequence

from egait import config as C

SEPARATOR = "="
_TRUE, _FALSE = ("true", "yes", "on", "1"), ("false", "no", "off", "0")
# the names under which a sub-config can be given whole, beyond its own constructors
_NAMED_EXTRA = {C.RewardConfig: lambda: dict(C.REWARD_PRESETS)}


class OverrideError(ValueError):
    """An override that cannot be applied; the message is one line naming it."""


@dataclasses.dataclass(frozen=True)
class Override:
    """One `PATH=VALUE` of the command line, not yet checked against a config.

    path: the dotted attribute path ("ppo.learning_rate"); text: the value as typed."""

    path: str
    text: str

    @property
    def spelled(self) -> str:
        return f"{self.path}{SEPARATOR}{self.text}"


def parse(text: str) -> Override:
    """`PATH=VALUE` → Override. Raises OverrideError for text without a path or an `=`."""
    path, sep, value = text.partition(SEPARATOR)
    path = path.strip()
    if not sep or not re.fullmatch(r"[A-Za-z_]\w*(\.\w+)*", path):
        raise OverrideError(f"{text!r}: must be PATH=VALUE with PATH a config field, e.g. ppo.learning_rate=3e-4")
    return Override(path=path, text=value.strip())


# ---------------------------------------------------------------------------------------------
# paths


@dataclasses.dataclass(frozen=True)
class _Target:
    """Where an override lands: the config class and field it sets, the field's annotation,
    and the entry of a named-scale field (or None)."""

    owner: type
    field: str
    hint: Any
    entry: str | None


def _is_named_pairs(hint) -> bool:
    """tuple[tuple[str, float], ...]: a field of named scales (RewardConfig.aux_scales)."""
    args = typing.get_args(hint)
    return (typing.get_origin(hint) is tuple and len(args) == 2 and args[1] is Ellipsis
            and typing.get_args(args[0]) == (str, float))


def _fields(cls) -> dict[str, Any]:
    return {f.name: C._field_types(cls)[f.name] for f in dataclasses.fields(cls)}


def _resolve(path: str) -> _Target:
    """The field `path` names in a TrainConfig. Raises OverrideError listing the fields
    allowed where the path goes wrong."""
    parts = path.split(".")
    cls, where = C.TrainConfig, "TrainConfig"
    for i, part in enumerate(parts):
        fields = _fields(cls)
        if part not in fields:
            raise OverrideError(f"{path}: {where} has no field {part!r}; allowed {sorted(fields)}{_suggest(path)}")
        hint, rest = fields[part], parts[i + 1:]
        if dataclasses.is_dataclass(hint) and rest:
            cls, where = hint, f"{where}.{part}"
            continue
        if rest and _is_named_pairs(hint) and len(rest) == 1:
            return _Target(cls, part, hint, rest[0])
        if rest:
            raise OverrideError(f"{path}: {where}.{part} is a value, it has no field {rest[0]!r}")
        return _Target(cls, part, hint, None)
    raise AssertionError(path)  # the loop returns or raises


def all_paths() -> list[str]:
    """Every path `--set` takes, the named-scale entries of the default config included."""
    out = []

    def walk(cls, prefix, value):
        for name, hint in _fields(cls).items():
            sub = getattr(value, name)
            if dataclasses.is_dataclass(hint):
                walk(hint, f"{prefix}{name}.", sub)
                continue
            out.append(prefix + name)
            if _is_named_pairs(hint):
                out.extend(f"{prefix}{name}.{k}" for k, _ in sub)

    walk(C.TrainConfig, "", C.TrainConfig())
    return out


def _suggest(path: str) -> str:
    """'; did you mean X?' for the paths that end as `path` does (its last part), if few do."""
    last = path.split(".")[-1]
    near = [p for p in all_paths() if p.split(".")[-1] == last and p != path]
    return f"; did you mean {' or '.join(near)}?" if 0 < len(near) <= 3 else ""


# ---------------------------------------------------------------------------------------------
# values


def _plain(hint, text: str, name: str):
    """`text` read as a value of the plain annotation `hint` (bool, int, float, str)."""
    low = text.lower()
    if hint is bool:
        if low in _TRUE or low in _FALSE:
            return low in _TRUE
        raise OverrideError(f"{name}: must be true or false, got {text!r}")
    if hint is str:
        return text
    try:
        number = float(text)
    except ValueError:
        number = math.nan
    if hint is int:
        if math.isfinite(number) and number == int(number):
            return int(number)
        raise OverrideError(f"{name}: must be a whole number, got {text!r}")
    if hint is float:
        if math.isfinite(number):
            return number
        raise OverrideError(f"{name}: must be a finite number, got {text!r}")
    raise OverrideError(f"{name}: fields of type {hint} cannot be set from the command line")


def _items(text: str) -> list[str]:
    """The comma-separated items of a tuple written `a,b`, `(a, b)` or `[a, b]` ([] when empty)."""
    inner = text.strip()
    if inner[:1] in "([" and inner[-1:] in ")]":
        inner = inner[1:-1]
    return [s.strip() for s in inner.split(",")] if inner.strip() else []


def _value(hint, text: str, name: str):
    """`text` read as a value of the annotation `hint`."""
    args = typing.get_args(hint)
    if type(None) in args:  # X | None
        if text.lower() in ("none", "null"):
            return None
        (inner,) = [a for a in args if a is not type(None)]
        return _value(inner, text, name)
    if typing.get_origin(hint) is tuple:
        items = _items(text)
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_value(args[0], s, name) for s in items)
        if len(items) != len(args):
            raise OverrideError(f"{name}: must be {len(args)} comma-separated values ({C._what(hint)}), got {text!r}")
        return tuple(_value(a, s, name) for a, s in zip(args, items))
    return _plain(hint, text, name)


def named_forms(cls) -> dict[str, Any]:
    """The names a whole sub-config of class `cls` can be set to: its constructors that need
    no argument (`RandomizationConfig.off`, ...) and, for rewards, the reward presets."""
    forms = {}
    for name, member in inspect.getmembers(cls, inspect.ismethod):
        if name.startswith("_") or member.__self__ is not cls:
            continue
        required = [p for p in inspect.signature(member).parameters.values()
                    if p.default is p.empty and p.kind not in (p.VAR_KEYWORD, p.VAR_POSITIONAL)]
        if not required:
            forms[name] = member
    extra = _NAMED_EXTRA.get(cls)
    forms.update({k: (lambda v=v: v) for k, v in (extra() if extra else {}).items()})
    return forms


def _set(tree: dict, target: _Target, path: str, override: Override) -> None:
    """Writes the value of `override` into `tree` (a TrainConfig's `to_dict()`) at `path`."""
    *parents, _ = path.split(".")
    if target.entry is not None:
        parents = parents[:-1]
    node = tree
    for p in parents:
        node = node[p]
    name = f"{override.spelled} ({target.owner.__name__}.{target.field})"
    if dataclasses.is_dataclass(target.hint):
        forms = named_forms(target.hint)
        if override.text not in forms:
            raise OverrideError(f"{name}: a whole {target.hint.__name__} is set by name, one of {sorted(forms)}; "
                                f"or set one of its fields ({path}.FIELD=VALUE)")
        node[target.field] = forms[override.text]().to_dict()
    elif target.entry is not None:
        scale = _plain(float, override.text, name)
        pairs = dict(node[target.field])
        pairs[target.entry] = scale
        node[target.field] = tuple(pairs.items())
    else:
        node[target.field] = _value(target.hint, override.text, name)


def apply(cfg: C.TrainConfig, overrides: Sequence[Override]) -> C.TrainConfig:
    """`cfg` with every override applied at once, built and validated as any TrainConfig.

    Raises:
      OverrideError: a path that names no field, a value its field does not take, a path
        given twice, or a config that the overrides make invalid (naming the overrides whose
        field the config's own message names, else all of them).
    """
    if not overrides:
        return cfg
    seen = {}
    tree = cfg.to_dict()
    for o in overrides:
        if o.path in seen:
            raise OverrideError(f"{o.path}: set twice ({seen[o.path].spelled} and {o.spelled}); give it once")
        seen[o.path] = o
        _set(tree, _resolve(o.path), o.path, o)
    try:
        return C.from_dict(C.TrainConfig, tree)
    except ValueError as e:
        blamed = [o for o in overrides if _names(str(e), _resolve(o.path))] or list(overrides)
        raise OverrideError(f"{', '.join(o.spelled for o in blamed)}: {e}") from None


def _names(message: str, target: _Target) -> bool:
    """Whether a config's error message is about `target`'s field."""
    return f"{target.owner.__name__}.{target.field}" in message or f".{target.field}" in message


def changed_paths(a: C.TrainConfig, b: C.TrainConfig) -> list[tuple[str, Any, Any]]:
    """The fields in which two configs differ: [(path, value in a, value in b)], sorted."""
    fa, fb = C._flatten(a.to_dict()), C._flatten(b.to_dict())
    return [(k, fa.get(k), fb.get(k)) for k in sorted(set(fa) | set(fb)) if fa.get(k) != fb.get(k)]
