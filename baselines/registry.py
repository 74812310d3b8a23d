"""The scripted controllers by name: an open registry of ``name -> factory(env) -> policy``.

A controller is registered with one line::

    from baselines import register
    register("proportional", make_proportional, supports=("wmr",), description="…")

and from then on ``baselines.make("proportional", env)`` builds it, ``baselines.names(env)``
lists it for the envs it supports, ``ftform compare`` runs it as a row and ``ftform
benchmark proportional`` scores it (docs/extending.md, "A new controller").

A factory takes the env a policy is built from (a PettingZoo env or any object with
``.core``) and returns a policy with the baselines' calling convention:
``reset(seed=None, ids=None)`` and ``act((B, N, O)) -> (B, N, A)`` (``__call__`` on a
dict through :func:`baselines.interface.dispatch` is optional; the rollouts of ``ftform
compare`` and ``ftform benchmark`` call ``act``).  ``supports`` says which envs it applies
to: None (every env), a model family or a tuple of them (``ControlSpec.family``), or a
callable ``supports(spec) -> bool`` of the env's :class:`ftform_env.control_spec.ControlSpec`
that may raise :class:`ftform_env.benchmarks.NotApplicable` with its own reason.  Building
it for an env it does not support raises ``NotApplicable`` saying why.

The built-in entries (the family, WMR or HMAS, is read from the env):

==============================  =============================================================
name                            policy
==============================  =============================================================
``zero``                        :class:`ZeroPolicy`: zero input and zero messages (the uncontrolled team)
``fixed_time``                  the distributed fixed-time law, default parameters
``linear``                      the linear consensus law (same observer), default parameters
``fixed_time:tuned``            WMR: ``params="tuned"``, the preset of the env's scenario
``linear:tuned``                WMR: ``params="tuned"`` of the linear law
``tracking``                    WMR: the Kanayama + rate-PI tracking law with the leader-age
                                predictor (:mod:`baselines.tracking`), default parameters
``tracking:tuned``              WMR: its preset tuned for the env's scenario
``<law>:tuned:<scenario>``      WMR: the preset of ``fixed_time``, ``linear`` or ``tracking``
                                tuned for ``<scenario>`` (``ideal``, ``qbot_realistic``)
``fixed_time:alternate``        WMR: ``WMRParams.alternate()``
``fixed_time:aggressive``       WMR: ``WMRParams.aggressive()``
``fixed_time:jacobi:aggressive`` WMR: the one-round Jacobi closure with ``WMRParams.aggressive()`` (a reference)
==============================  =============================================================

Controllers registered outside the process (a shell's ``ftform compare``, Ray workers) come
from modules imported on the registry's first use (:func:`load_plugins`): the entry points
of the group ``ftform.controllers`` of installed packages, and the modules or ``.py``
files named in the environment variable ``FTFORM_CONTROLLERS`` (separated by
``os.pathsep``), each holding its registration line.

A name that does not apply to the env (a WMR parameter set on the HMAS, a tuned preset
that does not exist) raises :class:`ftform_env.benchmarks.NotApplicable` saying why, never
a silent substitute.  An unknown name raises :class:`UnknownBaselineError` listing the
registered ones.  The scripted laws behind the built-in entries are themselves a table,
``(family, law) -> policy class`` (:func:`law_class`, :func:`register_law`).
"""
from __future__ import annotations

import importlib
import os
from dataclasses import dataclass
from typing import Any, Callable, Dict, Iterator, Mapping, Optional, Tuple

import numpy as np

from ftform_env.benchmarks import NotApplicable

from .interface import dispatch
from .io import UsageError, import_user_module

__all__ = ["LAWS", "BUILTIN_LAWS", "named_params_families", "Controller", "Baseline", "ZeroPolicy",
           "UnknownBaselineError", "BASELINES", "SHIPPED", "register", "make", "names", "get", "laws", "register_law",
           "tuned_laws", "law_class", "load_plugins", "PluginError", "ENTRY_POINT_GROUP", "PLUGINS_VARIABLE",
           "baseline_names", "get_baseline", "make_baseline"]

#: (model family, law, "module:class") of the shipped scripted laws, imported on first use
BUILTIN_LAWS = (("wmr", "fixed-time", "baselines.policies:FixedTimeWMRPolicy"),
                ("wmr", "linear", "baselines.policies:LinearConsensusWMRPolicy"),
                ("hmas", "fixed-time", "baselines.policies:FixedTimeHMASPolicy"),
                ("hmas", "linear", "baselines.policies:LinearConsensusPolicy"),
                ("wmr", "tracking", "baselines.tracking:TrackingWMRPolicy"))

#: (family, law) -> policy class, or its "module:class" until first use
_LAW_TABLE: Dict[Tuple[str, str], Any] = {(f, law): where for f, law, where in BUILTIN_LAWS}


#: a POLICY word of ``ftform benchmark`` (each task's own reference), never a controller name
_RESERVED = ("reference",)


def named_params_families() -> Tuple[str, ...]:
    """The robot models with named and tuned parameter sets (``Capabilities.tuned_presets``;
    :mod:`baselines.presets`)."""
    from ftform_env.model_registry import get_model, model_names

    return tuple(n for n in model_names() if get_model(n).capabilities.tuned_presets)


def laws() -> Tuple[str, ...]:
    """``"zero"`` and every law of the law table (:func:`register_law`), in table order."""
    return ("zero",) + tuple(dict.fromkeys(law for _, law in _LAW_TABLE))


#: the shipped laws a :class:`Baseline` may run
LAWS = laws()


class UnknownBaselineError(LookupError):
    """A controller name that is not registered."""


def _spec(env):
    """What a controller may know about the plant (``env.control_spec()``; a ControlSpec as is)."""
    from ftform_env.control_spec import ControlSpec, control_spec_of

    return env if isinstance(env, ControlSpec) else control_spec_of(env)


def law_class(family: str, law: str):
    """The policy class of a scripted ``law`` (``"fixed-time"``, ``"linear"``, ``"tracking"``)
    for a robot model ``family`` (``"wmr"``, ``"hmas"``); ``NotApplicable`` for a model without it."""
    try:
        cls = _LAW_TABLE[(family, law)]
    except (KeyError, TypeError):
        raise NotApplicable(f"no scripted {law!r} law for the {family!r} robot model") from None
    if isinstance(cls, str):
        module, _, attr = cls.partition(":")
        cls = _LAW_TABLE[(family, law)] = getattr(importlib.import_module(module), attr)
    return cls


def register_law(family: str, law: str, cls, overwrite: bool = False) -> None:
    """Add the policy class of ``law`` for the robot model ``family`` to :func:`law_class`'s
    table (``cls(env, mode=…)`` builds it; the ``<law>`` entries of the registry then apply
    to that model).  A taken (family, law) is a ``ValueError`` unless ``overwrite``."""
    for what, value in (("family", family), ("law", law)):
        if not isinstance(value, str) or not value:
            raise TypeError(f"register_law: {what} must be a non-empty string, got {value!r}")
    if law == "zero":
        raise ValueError("register_law: 'zero' is the zero input of every model, not a law to register")
    if not callable(cls):
        raise TypeError(f"register_law: cls must be a policy class, got {type(cls).__name__}")
    if (family, law) in _LAW_TABLE and not overwrite:
        raise ValueError(f"register_law: the {law!r} law of the {family!r} model is registered already; "
                         "pass overwrite=True to replace it")
    _LAW_TABLE[(family, law)] = cls


class ZeroPolicy:
    """Zero normalised input and zero messages for every agent: the uncontrolled team
    (what scores 0 in ``ftform benchmark``)."""

    def __init__(self, env):
        spec = _spec(env)
        self.n, self.action_dim = spec.n, spec.action_dim
        self.agents = [f"follower_{i}" for i in range(self.n)]

    def reset(self, seed: Optional[int] = None, ids=None) -> None:
        """Nothing to forget (accepted for the uniform interface)."""

    def act(self, obs: np.ndarray) -> np.ndarray:
        """(B, N, O) observations -> (B, N, A) zeros."""
        return np.zeros(np.shape(obs)[:-1] + (self.action_dim,))

    def __call__(self, observations):
        return dispatch(self.act, self.agents, observations)


@dataclass(frozen=True)
class Baseline:
    """The factory of a shipped scripted baseline: a law of :func:`law_class` with a
    parameter set and a closure.

    Parameters
    ----------
    name : str
        The registry name.
    description : str
        One line for tables and ``ftform benchmark --help``.
    law : str
        ``"zero"`` or a law of :func:`laws` (``"fixed-time"``, ``"linear"``, ``"tracking"``).
    params : str or None
        The WMR parameter-set name (``"default"``, ``"alternate"``, ``"aggressive"``,
        ``"tuned"``, ``"tuned:<scenario>"``); None: the family's default.
    mode : str or None
        The closure (``"distributed"``, ``"jacobi"``, ``"centralized"``); None: the default.
    """

    name: str
    description: str
    law: str
    params: Optional[str] = None
    mode: Optional[str] = None

    def __post_init__(self):
        if self.law not in laws():
            raise ValueError(f"Baseline {self.name}: law must be one of {laws()}, got {self.law!r}")

    @property
    def tuned(self) -> bool:
        """Whether it loads a tuned preset (``params`` ``"tuned"`` or ``"tuned:<scenario>"``)."""
        return self.params is not None and self.params.startswith("tuned")

    def preset(self, env) -> Optional[Tuple[str, str]]:
        """``(scenario, law)`` of the tuned preset this baseline loads on ``env`` (None if none)."""
        if not self.tuned:
            return None
        scen = self.params.split(":", 1)[1] if ":" in self.params else _spec(env).scenario
        return scen, self.law

    def check(self, env) -> bool:
        """True where this baseline has a meaning (its ``supports``), else NotApplicable saying why."""
        if self.law == "zero":
            return True
        spec = _spec(env)
        law_class(spec.family, self.law)
        if self.params is None:
            return True
        fams = named_params_families()
        if spec.family not in fams:
            where = " / ".join(f.upper() for f in fams)
            raise NotApplicable(f"baseline {self.name!r}: the parameter set {self.params!r} exists for the {where} env "
                                f"only (no tuned or named {spec.family.upper()} preset)")
        pre = self.preset(spec)
        if pre is not None:
            from .presets import UnknownPresetError, load_preset

            try:
                load_preset(*pre)
            except UnknownPresetError as e:
                raise NotApplicable(f"baseline {self.name!r}: {e}") from None
        return True

    def __call__(self, env):
        """Build the policy for ``env`` (NotApplicable if this baseline has no meaning there)."""
        self.check(env)
        if self.law == "zero":
            return ZeroPolicy(env)
        extra = {} if self.mode is None else {"mode": self.mode}
        cls = law_class(_spec(env).family, self.law)
        if self.params is None:
            return cls(env, **extra)
        return cls(env, params=self.params, **extra)


@dataclass(frozen=True)
class Controller:
    """A registered controller (see :func:`register`).

    Attributes
    ----------
    name : str
        The registry name (``ftform benchmark NAME``).
    factory : callable
        ``factory(env) -> policy``.
    supports : None, tuple of str or callable
        Every env; the model families it applies to; or ``supports(spec) -> bool`` of the
        env's ControlSpec (it may raise NotApplicable with its reason).
    description : str
        One line for tables and the benchmark's ``policy`` record.
    compare : str or None
        Its row label in ``ftform compare`` (None: no row).
    """

    name: str
    factory: Callable[[Any], Any]
    supports: Any = None
    description: str = ""
    compare: Optional[str] = None

    def reason(self, env) -> Optional[str]:
        """Why this controller does not apply to ``env`` (None: it applies)."""
        if self.supports is None:
            return None
        spec = _spec(env)
        if isinstance(self.supports, tuple):
            if spec.family in self.supports:
                return None
            return (f"controller {self.name!r} supports the {', '.join(self.supports)} robot model"
                    f"{'s' if len(self.supports) > 1 else ''}, not {spec.family!r}")
        try:
            ok = self.supports(spec)
        except NotApplicable as e:
            return str(e)
        return None if ok else (f"controller {self.name!r} does not support this env (the {spec.family!r} model, "
                                f"scenario {spec.scenario!r})")

    def applies(self, env) -> bool:
        """Whether :meth:`reason` is None."""
        return self.reason(env) is None

    def __call__(self, env):
        """The policy for ``env``: ``factory(env)``, or NotApplicable saying why not."""
        why = self.reason(env)
        if why is not None:
            raise NotApplicable(why)
        return self.factory(env)

    # what a shipped baseline's factory says of itself (None / False for another factory)
    @property
    def law(self) -> Optional[str]:
        return getattr(self.factory, "law", None)

    @property
    def params(self) -> Optional[str]:
        return getattr(self.factory, "params", None)

    @property
    def mode(self) -> Optional[str]:
        return getattr(self.factory, "mode", None)

    @property
    def tuned(self) -> bool:
        """Whether it loads a tuned preset (``ftform compare --no-tuned`` leaves it out)."""
        return bool(getattr(self.factory, "tuned", False))

    def preset(self, env) -> Optional[Tuple[str, str]]:
        """``(scenario, law)`` of the tuned preset it loads on ``env`` (None if none)."""
        fn = getattr(self.factory, "preset", None)
        return fn(env) if callable(fn) else None


#: name -> Controller, in registration order
_REGISTRY: Dict[str, Controller] = {}


def _supports(name: str, supports):
    if supports is None or callable(supports):
        return supports
    fams = (supports,) if isinstance(supports, str) else supports
    try:
        fams = tuple(fams)
    except TypeError:
        fams = None
    if not fams or not all(isinstance(f, str) and f for f in fams):
        raise TypeError(f"register({name!r}): supports must be None, a model family, a tuple of families or a "
                        f"callable supports(spec) -> bool, got {supports!r}")
    return fams


def register(name: str, factory: Callable[[Any], Any], supports=None, *, description: Optional[str] = None,
             compare=True, overwrite: bool = False) -> Controller:
    """Register a controller under ``name``.

    Parameters
    ----------
    name : str
        The registry name: non-empty, no white space, not ``"reference"``.
    factory : callable
        ``factory(env) -> policy``: ``env`` is a PettingZoo env or an object with ``.core``;
        the policy has ``reset(seed=None, ids=None)`` and ``act((B, N, O)) -> (B, N, A)``
        (normalised inputs in [−1, 1], then the message slots).
    supports : None, str, tuple of str or callable
        Where it applies: every env (None), the model families named
        (``ControlSpec.family``), or ``supports(spec) -> bool`` of the env's ControlSpec
        (it may raise NotApplicable with its own reason).
    description : str, optional
        One line (default: the first line of the factory's docstring, else the name).
    compare : bool or str
        Its row in ``ftform compare``: True (labelled ``name``), a label, or False (no row).
    overwrite : bool
        Replace a controller registered under ``name`` (else that is a ``ValueError``).

    Returns
    -------
    Controller
        The registered record.
    """
    if not isinstance(name, str) or not name or any(c.isspace() for c in name):
        raise ValueError(f"register: a controller name must be a non-empty string without white space, got {name!r}")
    if name in _RESERVED:
        raise ValueError(f"register: {name!r} is reserved (ftform benchmark {name} runs each task's own reference)")
    if not callable(factory):
        raise TypeError(f"register({name!r}): factory must be a callable factory(env) -> policy, got "
                        f"{type(factory).__name__}")
    if name in _REGISTRY and not overwrite:
        raise ValueError(f"register: a controller named {name!r} is registered already ({_REGISTRY[name].description}); "
                         "pass overwrite=True to replace it")
    if description is None:
        doc = (getattr(factory, "description", None) or getattr(factory, "__doc__", None) or "").strip()
        description = doc.splitlines()[0] if doc else name
    label = name if compare is True else (compare or None)
    if label is not None:
        if not isinstance(label, str):
            raise TypeError(f"register({name!r}): compare must be True, False or a row label, got {compare!r}")
        other = next((c.name for c in _REGISTRY.values() if c.compare == label and c.name != name), None)
        if other is not None:
            raise ValueError(f"register({name!r}): the compare row {label!r} is {other!r}'s; pass another compare label")
    entry = Controller(name, factory, _supports(name, supports), str(description), label)
    _REGISTRY[name] = entry
    return entry


#: the entry-point group of installed packages' controllers (a module whose import registers
#: them, or a callable that registers them when called without arguments)
ENTRY_POINT_GROUP = "ftform.controllers"
#: the environment variable naming further modules or ``.py`` files to import (``os.pathsep``-separated)
PLUGINS_VARIABLE = "FTFORM_CONTROLLERS"
_plugins_loaded = False


class PluginError(UsageError):
    """A controller module of ``FTFORM_CONTROLLERS`` or an entry point that does not import."""


def _import_plugin(item: str) -> None:
    try:
        import_user_module(item, "ftform_controllers")
    except FileNotFoundError:
        raise PluginError(f"{PLUGINS_VARIABLE}: no file {item}") from None
    except Exception as e:  # the user's module failed: say which and how, without a traceback
        raise PluginError(f"{PLUGINS_VARIABLE}: importing {item!r} failed: {type(e).__name__}: {e}") from None


def load_plugins() -> None:
    """Import, once per process, the controllers registered outside it: the entry points of
    :data:`ENTRY_POINT_GROUP` and the items of ``$FTFORM_CONTROLLERS`` (:class:`PluginError`
    naming the one that fails).  Called by :func:`get`, :func:`names` and :data:`BASELINES`."""
    global _plugins_loaded
    if _plugins_loaded:
        return
    _plugins_loaded = True  # first: the modules' own register calls must not come back here
    from importlib.metadata import entry_points

    for ep in entry_points(group=ENTRY_POINT_GROUP):
        try:
            obj = ep.load()
            if callable(obj):
                obj()
        except Exception as e:
            raise PluginError(f"the {ENTRY_POINT_GROUP} entry point {ep.name!r} ({ep.value}) failed: "
                              f"{type(e).__name__}: {e}") from None
    for item in os.environ.get(PLUGINS_VARIABLE, "").split(os.pathsep):
        if item.strip():
            _import_plugin(item.strip())


def get(name: str) -> Controller:
    """The registered controller ``name`` (:class:`UnknownBaselineError` listing the names)."""
    load_plugins()
    try:
        return _REGISTRY[name]
    except (KeyError, TypeError):
        raise UnknownBaselineError(f"unknown scripted baseline {name!r}; registered: {', '.join(_REGISTRY)}") from None


def make(name: str, env) -> Any:
    """The policy of controller ``name`` built for ``env`` (NotApplicable where it does not apply)."""
    return get(name)(env)


def names(env=None) -> Tuple[str, ...]:
    """The registered names in registration order; with ``env``, those that apply to it."""
    load_plugins()
    return tuple(n for n, c in _REGISTRY.items() if env is None or c.applies(env))


def tuned_laws() -> Tuple[str, ...]:
    """The laws of the registered entries that load a tuned preset (what ``ftform tune`` tunes)."""
    return tuple(dict.fromkeys(c.law for c in _REGISTRY.values() if c.tuned and c.law))


class _Table(Mapping):
    """The registry as a read-only mapping ``name -> Controller``; ``BASELINES[name] =
    factory`` is ``register(name, factory, overwrite=True)``."""

    def __getitem__(self, name: str) -> Controller:
        load_plugins()
        return _REGISTRY[name]

    def __iter__(self) -> Iterator[str]:
        load_plugins()
        return iter(_REGISTRY)

    def __len__(self) -> int:
        load_plugins()
        return len(_REGISTRY)

    def __setitem__(self, name: str, factory) -> None:
        register(name, factory, overwrite=True)

    def __repr__(self) -> str:
        return f"BASELINES({', '.join(_REGISTRY)})"


#: name -> Controller (callable: ``BASELINES[name](env)`` builds the policy)
BASELINES: Mapping[str, Controller] = _Table()


def _register_shipped() -> None:
    def law(name, description, law_name, params=None, mode=None, compare=False):
        b = Baseline(name, description, law_name, params, mode)
        register(name, b, supports=b.check, description=description, compare=compare)

    ft, lin = "distributed fixed-time law", "linear consensus law (same observer)"
    trk = "Kanayama + rate-PI tracking law with the leader-age predictor (WMR)"
    law("zero", "zero input and zero messages (the uncontrolled team)", "zero", compare="zero input")
    law("fixed_time", f"the {ft}, default parameters", "fixed-time", compare="fixed-time")
    law("linear", f"the {lin}, default parameters", "linear", compare="linear")
    law("fixed_time:tuned", f"the {ft}, the tuned preset of the env's scenario (WMR)", "fixed-time", "tuned",
        compare="fixed-time (tuned)")
    law("linear:tuned", f"the {lin}, the tuned preset of the env's scenario (WMR)", "linear", "tuned",
        compare="linear (tuned)")
    law("tracking", f"the {trk}, default parameters", "tracking", compare="tracking")
    law("tracking:tuned", f"the {trk}, the tuned preset of the env's scenario", "tracking", "tuned",
        compare="tracking (tuned)")
    for key, name, what, wmr in (("fixed_time", "fixed-time", ft, " (WMR)"), ("linear", "linear", lin, " (WMR)"),
                                 ("tracking", "tracking", trk, "")):
        law(f"{key}:tuned:ideal", f"the {what}, the preset tuned for the ideal scenario{wmr}", name, "tuned:ideal")
        law(f"{key}:tuned:qbot_realistic", f"the {what}, the preset tuned for qbot_realistic{wmr}", name,
            "tuned:qbot_realistic")
    # the presets tuned on a task of ftform-bench v1 (ftform tune --task; baselines/presets/<task>.json)
    from ftform_env.conditions import SCENARIOS

    from .presets import available_presets

    for stem, tuned in available_presets().items():
        if stem in SCENARIOS:
            continue
        for key, name, what, wmr in (("fixed_time", "fixed-time", ft, " (WMR)"), ("linear", "linear", lin, " (WMR)"),
                                     ("tracking", "tracking", trk, "")):
            if name in tuned:
                law(f"{key}:tuned:{stem}", f"the {what}, the preset tuned on the ftform-bench v1 task {stem}{wmr}",
                    name, f"tuned:{stem}")
    law("fixed_time:alternate", f"the {ft}, WMRParams.alternate() (WMR)", "fixed-time", "alternate")
    law("fixed_time:aggressive", f"the {ft}, WMRParams.aggressive() (WMR)", "fixed-time", "aggressive")
    law("fixed_time:jacobi:aggressive", "the one-round Jacobi closure with WMRParams.aggressive() (WMR, a reference)",
        "fixed-time", "aggressive", "jacobi")


_register_shipped()

#: the names the package registers itself (the shipped baselines), in registration order
SHIPPED: Tuple[str, ...] = tuple(_REGISTRY)


def baseline_names() -> Tuple[str, ...]:
    """The registered names, in registration order (:func:`names`)."""
    return names()


def get_baseline(name: str) -> Controller:
    """The registered controller ``name`` (:func:`get`)."""
    return get(name)


def make_baseline(name: str, env) -> Any:
    """``get_baseline(name)(env)``: the policy, built for ``env`` (:func:`make`)."""
    return make(name, env)
