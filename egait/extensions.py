"""Research code's own reward terms, observation terms and env class, named by import path.

A run names the modules it extends egait with in `EnvConfig.extensions` (import paths, such
as ``"my_lab.terms"``); config.json records them, and every command that rebuilds the run
(train, resume, export, play, reproduce, sweep) imports them again from there. A module
declares what it adds as module attributes, one registration each:

    REWARD_TERMS = (rewards.RewardTerm("trunk_height", trunk_height, positive=False, scale=-10.0),)
    OBSERVATION_TERMS = (obs.ObservationTerm("foot_height", 4, (1.0,) * 4, 0.0, foot_height),)
    ENV = MyEnv   # an egait.env.Env subclass (or any EnvConfig → Environment callable)

Nothing is registered anywhere: the terms and the env of a config are read from the modules
*that config* names (`load`), so importing a module changes no other run of the process. A
named module's reward terms enter the reward at their registered scale unless
`RewardConfig.term_scales` gives another (0 turns a term off); its observation terms are
appended, in order, to the policy's step observation (and so to the critic's).

Import paths resolve as Python resolves them, then against the current directory (as
`python -m` does): a ``my_terms.py`` beside where the command runs is found without
PYTHONPATH. This module imports only the standard library; the user's modules import what
they need (JAX, for their terms). `RewardTerm` is defined here (and importable from
`egait.rewards`), so that a config is checked without JAX.
"""

from __future__ import annotations

import dataclasses
import importlib
import importlib.machinery
import importlib.util
import math
import os
import re
import sys
import types
from typing import Any, Callable, Mapping

# the module attributes read, and what each holds
REWARD_ATTR, OBSERVATION_ATTR, ENV_ATTR = "REWARD_TERMS", "OBSERVATION_TERMS", "ENV"
_IMPORT_PATH = re.compile(r"[A-Za-z_]\w*(\.[A-Za-z_]\w*)*")


class ExtensionError(ValueError):
    """An extension module that cannot be used; the message is one line naming it."""


@dataclasses.dataclass(frozen=True)
class RewardTerm:
    """One reward term: its one registration.

    Attributes:
      name: the term's name: its key in the logged terms (`reward/NAME`) and in the config's
        scales.
      fn: f(inputs: egait.rewards.RewardInputs, cfg: RewardConfig) → [...] the term's unscaled value f_k,
        one value per env.
      positive: a positive term (R_motion, R_en: Σ s_k f_k, scale ≥ 0); else an auxiliary
        penalty (R_aux: exp(Σ s_k f_k) in the paper's composition, scale ≤ 0).
      scale: the default scale s_k. A built-in term's scale is RewardConfig's: the field of
        its name for a positive term (the energy term's the traced α_en), `aux_scales[name]`
        for a penalty (absent: 0), and `scale` is that default. A term of an extension module
        (`egait.extensions`) takes `RewardConfig.term_scales[name]` where given, else `scale`.
    """

    name: str
    fn: Callable
    positive: bool = False
    scale: float = 0.0

    def __post_init__(self):
        if not (isinstance(self.name, str) and self.name.isidentifier()) or self.name == "aux":
            raise ValueError(f"RewardTerm.name must be an identifier other than 'aux', got {self.name!r}")
        if not callable(self.fn):
            raise ValueError(f"RewardTerm {self.name!r}: fn must be a function f(inputs, cfg), got {self.fn!r}")
        if not isinstance(self.scale, (int, float)) or isinstance(self.scale, bool) or not math.isfinite(self.scale):
            raise ValueError(f"RewardTerm {self.name!r}: scale must be a finite number, got {self.scale!r}")
        if (self.scale < 0) if self.positive else (self.scale > 0):
            raise ValueError(f"RewardTerm {self.name!r}: a {'positive' if self.positive else 'penalty'} term's scale "
                             f"must be {'≥' if self.positive else '≤'} 0, got {self.scale}")


@dataclasses.dataclass(frozen=True)
class Extensions:
    """What the modules of one config add (`load`).

    reward_terms: name → `egait.rewards.RewardTerm`, in the modules' order.
    observation_terms: name → `egait.obs.ObservationTerm`, in order.
    env: the env class (an EnvConfig → Environment callable) one module names, else None.
    module_of: the module each term and the env came from ("env" for the env), for messages.
    """

    reward_terms: Mapping[str, Any] = dataclasses.field(default_factory=dict)
    observation_terms: Mapping[str, Any] = dataclasses.field(default_factory=dict)
    env: Callable | None = None
    module_of: Mapping[str, str] = dataclasses.field(default_factory=dict)


def import_module(path: str) -> types.ModuleType:
    """The module of import path `path`, searched on sys.path, then in the current directory.

    Raises:
      ExtensionError: `path` is not an import path, or no module of that path can be imported
        (the import's own error, on one line).
    """
    if not isinstance(path, str) or not _IMPORT_PATH.fullmatch(path):
        raise ExtensionError(f"EnvConfig.extensions: {path!r} is not an import path (such as 'my_lab.terms')")
    top = path.split(".")[0]
    try:
        if top not in sys.modules and importlib.util.find_spec(top) is None:
            _import_from_cwd(top)
        return importlib.import_module(path)
    except ExtensionError:
        raise
    except Exception as e:  # the user's module may fail in any way; say which and how, on one line
        reason = " ".join(str(e).split()) or type(e).__name__
        raise ExtensionError(f"EnvConfig.extensions: cannot import {path!r} ({type(e).__name__}: {reason}); it must "
                             "be importable from sys.path or the current directory") from None


def _import_from_cwd(top: str) -> None:
    """Imports the top-level module or package `top` from the current directory, as `python -m`
    would find it there, without changing sys.path."""
    spec = importlib.machinery.PathFinder.find_spec(top, [os.getcwd()])
    if spec is None or spec.loader is None:
        raise ModuleNotFoundError(f"No module named {top!r}")
    module = importlib.util.module_from_spec(spec)
    sys.modules[top] = module
    try:
        spec.loader.exec_module(module)
    except BaseException:
        del sys.modules[top]
        raise


def load(paths: tuple[str, ...]) -> Extensions:
    """The reward terms, observation terms and env class that the modules `paths` declare.

    Args:
      paths: import paths (`EnvConfig.extensions`), in order.
    Returns:
      their `Extensions` (empty for ()).
    Raises:
      ExtensionError: a module that cannot be imported, a path given twice, an attribute that
        is not a sequence of terms of the right type, a term name given twice, or two modules
        that both name an env.
    """
    if len(set(paths)) != len(paths):
        raise ExtensionError(f"EnvConfig.extensions names a module twice: {list(paths)}")
    rewards: dict[str, Any] = {}
    observations: dict[str, Any] = {}
    module_of: dict[str, str] = {}
    env = None
    for path in paths:
        module = import_module(path)
        for attr, into in ((REWARD_ATTR, rewards), (OBSERVATION_ATTR, observations)):
            if not hasattr(module, attr):
                continue
            entries, kind = getattr(module, attr), _term_class(attr)
            if isinstance(entries, (str, bytes)) or not isinstance(entries, (tuple, list)):
                raise ExtensionError(f"{path}.{attr} must be a tuple of {kind.__name__}, got {type(entries).__name__}")
            for t in entries:
                if not isinstance(t, kind):
                    raise ExtensionError(f"{path}.{attr}: every entry must be an egait {kind.__name__}, got {t!r}")
                if t.name in into:
                    raise ExtensionError(f"{path}.{attr}: {t.name!r} is declared by {module_of[t.name]} too")
                into[t.name] = t
                module_of[t.name] = path
        if hasattr(module, ENV_ATTR):
            if not callable(module.ENV):
                raise ExtensionError(f"{path}.{ENV_ATTR} must be an env class (EnvConfig → Environment), got "
                                     f"{module.ENV!r}")
            if env is not None:
                raise ExtensionError(f"EnvConfig.extensions: {module_of['env']} and {path} both name an {ENV_ATTR}; "
                                     "a run has one env class")
            env, module_of["env"] = module.ENV, path
    return Extensions(reward_terms=types.MappingProxyType(rewards),
                      observation_terms=types.MappingProxyType(observations), env=env,
                      module_of=types.MappingProxyType(module_of))


def _term_class(attr: str) -> type:
    """The class of the entries of module attribute `attr`."""
    if attr == REWARD_ATTR:
        return RewardTerm
    from egait.obs import ObservationTerm

    return ObservationTerm


def check_env_config(cfg) -> None:
    """Refuses an `egait.config.EnvConfig` whose reward names a term its extensions do not
    declare, or scales one with the wrong sign. Imports the config's modules (and so
    whatever they import) only when it names some.

    Raises:
      ExtensionError: one line naming the field.
    """
    scales = cfg.reward.term_scales
    names = [n for n, _ in scales]
    if len(set(names)) != len(names):
        raise ExtensionError(f"RewardConfig.term_scales names a term twice: {names}")
    if not cfg.extensions and not scales:
        return
    terms = load(cfg.extensions).reward_terms
    for name, value in scales:
        if name not in terms:
            raise ExtensionError(f"RewardConfig.term_scales: unknown term {name!r}; the terms of EnvConfig.extensions "
                                 f"{list(cfg.extensions)} are {list(terms)}")
        if (value < 0) if terms[name].positive else (value > 0):
            kind, sign = ("a positive term", "≥ 0") if terms[name].positive else ("a penalty", "≤ 0")
            raise ExtensionError(f"RewardConfig.term_scales[{name!r}] must be {sign} ({name!r} is {kind}), got {value}")
