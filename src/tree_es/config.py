"""Run configuration: one frozen dataclass, the single source of every run setting.

Every knob of a training run (thesis 2.1 fitness, 2.3 model, 1.2.2 CMA-ES, 2.3.3 growth)
is a field here. Its annotation is its type (`Literal` for choices), and its metadata hold
its help text, bounds, the models it applies to and its place in the paper's
hyperparameter table. `spec(name)` turns that into a `Spec`, from which everything else is
derived: the checks below, the CLI options (tree_es.cli), the experiments table's cell
parsing and checks, its JSON schema and its documentation (tree_es.experiments), and the
paper's hyperparameter list (`hyperparameters()`). Unknown keys and bad values raise
`ConfigError`, which names the key and what is allowed, in the words of the bound enforced.
"""

from __future__ import annotations

import dataclasses
import json
import math
import typing
from dataclasses import dataclass, field
from functools import cache
from typing import Any, Literal

from .optimizer import Settings
from .spec import ConfigError, Spec, Special

Model = Literal["tree", "linear", "mlp"]
Leaf = Literal["constant", "linear", "perceptron"]
Growth = Literal["off", "random", "visits"]
Backend = Literal["gymnasium", "envpool"]
ObsScaling = Literal["none", "bounds", "running"]
Stagnation = Literal["train", "validation"]
GrowthRestart = Literal["cold", "warm", "sigma"]
Restart = Literal["none", "ipop", "bipop"]
Wrapper = Literal["FlattenObservation", "TimeAwareObservation", "GrayscaleObservation"]
"""Gymnasium observation wrappers (gymnasium.wrappers, no arguments) a run may apply, in order."""

MODELS: tuple[str, ...] = typing.get_args(Model)
LEAVES: tuple[str, ...] = typing.get_args(Leaf)
GROWTH: tuple[str, ...] = typing.get_args(Growth)
BACKENDS: tuple[str, ...] = typing.get_args(Backend)
OBS_SCALINGS: tuple[str, ...] = typing.get_args(ObsScaling)
STAGNATION: tuple[str, ...] = typing.get_args(Stagnation)
GROWTH_RESTARTS: tuple[str, ...] = typing.get_args(GrowthRestart)
RESTARTS: tuple[str, ...] = typing.get_args(Restart)
WRAPPERS: tuple[str, ...] = typing.get_args(Wrapper)
TREE: tuple[str, ...] = ("tree",)


NAN_IS_NULL: tuple[str, ...] = ("solve_threshold", "fall_penalty")
"""Float fields whose nan ("the environment's own") is null in JSON."""

_MISSING = object()

#: observation index of the hull's horizontal velocity, per environment whose training
#: episodes can be shaped (`fall_penalty`, `progress_steps`); its sum over steps is the
#: distance walked, in the observation's units
FORWARD_VELOCITY: dict[str, int] = {"BipedalWalker-v3": 2, "BipedalWalkerHardcore-v3": 2}
#: the reward BipedalWalker gives, alone, on the step it falls or leaves the terrain
FALL_REWARD = -100.0
#: BipedalWalker's course from the start to the finish line (84 world units) in summed
#: horizontal-velocity observations (the observation is 0.3 * vel.x * VIEWPORT_W / SCALE /
#: FPS and a step moves the hull vel.x / FPS: 6 per world unit)
COURSE = 504.0
#: share of the course a walker must cover in a test episode that reaches the step limit to
#: count as walking rather than standing
WALK_SHARE = 0.1


def shaping_problem(env: str) -> str | None:
    """Why training episodes of `env` cannot be shaped, or None."""
    if env in FORWARD_VELOCITY:
        return None
    return (
        f"fall_penalty and progress_steps: training episodes can be shaped only for "
        f"{', '.join(FORWARD_VELOCITY)}, not {env}"
    )


# Upper bounds of the settings, from what one machine can hold and do. Memory: a population
# is popsize x n_weights doubles and CMA-ES keeps n_weights^2 ones (`validate.check_resources`
# checks the product for the env at hand). Time: episodes x steps; an env step takes about a
# microsecond to a millisecond, so 10^6 steps are seconds to minutes and 10^11 days.
MAX_POPSIZE = 10_000  # x 4,000 weights = 320 MB per population copy
MAX_HIDDEN = 4096  # units of one mlp layer: two such layers are 16.8 M weights
MAX_NODES = 4095  # a complete tree of depth 11; its weights grow with the env's inputs
MAX_EPISODES = 1000  # training episodes per individual: popsize x this x steps per generation
MAX_VAL_EPISODES = 100_000  # validation or test episodes: 10^8 steps of a 1,000-step env
MAX_NSTEPS = 10**7  # steps of one episode
MAX_ENV_STEPS = 10**12  # a training budget of about a week at 10^6 steps/s
MAX_COUNT = 10**9  # generations, patience and periods counted in generations
MAX_SIGMA = 1e4  # step sizes and init scales: weights beyond 10^4 times the inputs saturate any node
MIN_SIGMA = 1e-12  # a step size below this does not move doubles of order 1
MAX_SEED = 2**63 - 1  # seeds are 64-bit integers (numpy's SeedSequence entropy)


def setting(
    doc: str,
    default: Any = dataclasses.MISSING,
    *,
    factory: Any = dataclasses.MISSING,
    ge: float | None = None,
    gt: float | None = None,
    le: float | None = None,
    special: dict[Any, str | Special] | None = None,
    models: tuple[str, ...] | None = None,
    hyper: int | None = None,
    column: bool = True,
    cell: str = "",
) -> Any:
    """A TrainConfig field with its documentation and constraints in the field's metadata.

    `special` names values that mean something other than their number (popsize 0), as a
    `Special` or just its meaning; those outside the bounds are allowed too;
    `hyper` is the field's place in the paper's hyperparameter table (None: not shown);
    `column` whether it is a column of the experiments table; `cell` how a table cell or a
    command-line value writes it, when that is not the obvious text.
    """
    meta = {
        "doc": doc,
        "ge": ge,
        "gt": gt,
        "le": le,
        "special": {v: sp if isinstance(sp, Special) else Special(sp) for v, sp in (special or {}).items()},
        "models": models,
        "hyper": hyper,
        "column": column,
        "cell": cell,
    }
    if factory is not dataclasses.MISSING:
        return field(default_factory=factory, metadata=meta)
    return field(default=default, metadata=meta)


@dataclass(frozen=True)
class TrainConfig:
    """Everything that defines one training run. Two equal configs give equal result files."""

    env: str = setting(
        "Gymnasium environment id, e.g. LunarLander-v3, or module:Env-v0 to import the module that registers it first.",
        "CartPole-v1",
    )
    env_kwargs: dict[str, Any] = setting(
        'Keyword arguments for gymnasium.make, e.g. {"hardcore": true}; each is checked against '
        "the env's constructor (type of its default).",
        factory=dict,
        cell='a JSON object, e.g. {"hardcore": true}; empty = {}',
    )
    model: Model = setting(
        "tree: the thesis's binary tree, grown on stagnation; linear: one linear node, never "
        "grown; mlp: a tanh network (continuous baselines).",
        "tree",
    )
    leaf: Leaf = setting(
        "Leaf function of the tree (constant, linear, perceptron). Forced to linear for "
        "model=linear and unused for model=mlp.",
        "linear",
        models=TREE,
    )
    hidden: tuple[int, ...] = setting(
        "Hidden layer sizes of the mlp model.",
        (16,),
        ge=1,
        le=MAX_HIDDEN,
        models=("mlp",),
        hyper=9,
        cell="comma-separated, e.g. 16 or 16,16",
    )
    init_depth: int = setting(
        "Depth of the complete tree the run starts from (0 = a single leaf; default 1, one split "
        "and two leaves: see docs/decisions.md).",
        1,
        ge=0,
        le=8,
        special={0: Special("a single leaf", cell="0 (one leaf)")},
        models=TREE,
        hyper=6,
    )
    growth: Growth = setting(
        "Architecture search on stagnation: off; random (thesis Algorithm 3, leaf picked by a "
        "random walk); visits (split the leaf visited most on validation episodes).",
        "random",
        models=TREE,
        hyper=7,
    )
    patience: int = setting(
        "Generations without an improvement of more than min_delta before the tree grows.",
        50,
        ge=1,
        le=MAX_COUNT,
        models=TREE,
        hyper=4,
    )
    stagnation: Stagnation = setting(
        "What patience watches: train (the best training score of each generation, as in the "
        "thesis) or validation (the best validation score on fixed seeds, less noisy; default).",
        "validation",
        models=TREE,
        hyper=21,
    )
    min_delta: float = setting(
        "Smallest improvement of the best score that resets patience.",
        0.0,
        ge=0,
        models=TREE,
        hyper=5,
    )
    max_nodes: int = setting(
        "The tree does not grow beyond this many nodes.",
        15,
        ge=1,
        le=MAX_NODES,
        models=TREE,
        hyper=8,
    )
    popsize: int = setting(
        "CMA-ES population size (0 = pycma's default 4 + 3 ln n; see TrainConfig.cma_popsize).",
        0,
        ge=2,
        le=MAX_POPSIZE,
        special={
            0: Special(
                "pycma's default",
                cell="pycma default",
                prose=r"pycma's default (\(4 + \lfloor 3 \ln n \rfloor\) for \(n\) weights)",
                note=r"pycma default: $4 + \lfloor 3 \ln n \rfloor$ for $n$ weights.",
            )
        },
        hyper=1,
    )
    sigma0: float = setting("Initial CMA-ES step size.", 0.5, ge=MIN_SIGMA, le=MAX_SIGMA, hyper=2)
    restarts: Restart = setting(
        "Population of CMA-ES restarts that are not growths (on pycma's stop conditions or a "
        "stalled incumbent): none (the same), ipop (doubled at each restart) or bipop "
        "(alternating doubled populations with small ones at smaller step sizes).",
        "none",
        hyper=24,
    )
    restart_patience: int = setting(
        "Restart CMA-ES when the incumbent's validation score has not improved for this many "
        "generations and the model cannot grow (0 = only on pycma's own stop conditions).",
        0,
        ge=1,
        le=MAX_COUNT,
        special={0: "only pycma's stop conditions"},
        hyper=25,
    )
    diagonal: int = setting(
        "Separable CMA-ES (a diagonal covariance, pycma's CMA_diagonal): 0 = full covariance, "
        "-1 = separable in every generation, N >= 2 = separable for the first N generations of "
        "each start.",
        0,
        ge=2,
        le=MAX_COUNT,
        special={0: "full covariance", -1: "separable throughout"},
        hyper=26,
    )
    mirrored: bool = setting(
        "Mirrored sampling: half of each population is the other half reflected through the mean.",
        False,
        hyper=27,
    )
    growth_restart: GrowthRestart = setting(
        "How CMA-ES restarts after a growth: cold (fresh covariance and sigma0, as in the "
        "thesis), warm (keep step size and covariance of the old weights; copied nodes "
        "inherit their source's) or sigma (keep the step size, fresh covariance).",
        "cold",
        models=TREE,
        hyper=22,
    )
    growth_sigma: float = setting(
        "Step size CMA-ES restarts with after a growth (0 = use sigma0).",
        0.0,
        ge=0,
        le=MAX_SIGMA,
        special={0.0: Special("sigma0", cell="sigma0")},
        models=TREE,
        hyper=18,
    )
    init_scale: float = setting(
        "Initial weights are drawn uniformly from [-init_scale, init_scale].",
        0.1,
        ge=0,
        le=MAX_SIGMA,
        hyper=19,
    )
    episodes: int = setting(
        "Training episodes per fitness evaluation (mean return; default 2: see docs/decisions.md).",
        2,
        ge=1,
        le=MAX_EPISODES,
        hyper=3,
    )
    nsteps: int = setting(
        "Step limit per episode (Algorithm 1's nsteps; 0 = the env's own time limit).",
        0,
        ge=0,
        le=MAX_NSTEPS,
        special={
            0: Special(
                "the env's own time limit",
                cell="env limit",
                note="env limit: the environment's own time limit per episode.",
            )
        },
        hyper=17,
    )
    max_env_steps: int = setting(
        "Budget: stop after this many training env steps.",
        3_000_000,
        ge=0,
        le=MAX_ENV_STEPS,
        hyper=10,
    )
    max_generations: int = setting(
        "Budget: stop after this many generations (0 = no limit).",
        0,
        ge=0,
        le=MAX_COUNT,
        special={0: Special("no limit", cell="none")},
        hyper=11,
    )
    validate_every: int = setting(
        "Score the generation's best and CMA-ES's mean on the validation seeds every this "
        "many generations; the best of them is the incumbent (default 10: validation then costs "
        "about a fifth of the training steps; see docs/decisions.md).",
        10,
        ge=1,
        le=MAX_COUNT,
        hyper=12,
    )
    val_episodes: int = setting(
        "Validation episodes (fixed seeds, disjoint from others).", 30, ge=1, le=MAX_VAL_EPISODES, hyper=13
    )
    test_episodes: int = setting(
        "Held-out test episodes for the final incumbent.", 100, ge=1, le=MAX_VAL_EPISODES, hyper=14
    )
    solve_threshold: float = setting(
        "Score that counts as solved (nan = the env spec's reward_threshold).",
        math.nan,
        special={
            math.nan: Special(
                "the env spec's reward_threshold",
                cell="spec",
                note=r"\texttt{solve\_threshold} spec: the environment's \texttt{reward\_threshold}.",
            )
        },
        hyper=15,
        cell="a number; empty = the env spec's reward_threshold",
    )
    stop_on_solve: bool = setting(
        "Stop the search early once the incumbent's validation mean minus one standard error "
        "reaches the solve threshold (otherwise the whole budget is used).",
        True,
        hyper=16,
    )
    obs_scaling: ObsScaling = setting(
        "none: raw observations; bounds: scale by the observation space's finite bounds to "
        "[-1, 1]; running: standardize by the running mean and standard deviation of the "
        "training observations (ARS), folded into the saved weights (docs/decisions.md).",
        "none",
        hyper=23,
    )
    fall_penalty: float = setting(
        "Training episodes only: the reward of a fall (BipedalWalker's -100) is replaced by this "
        "(nan = the environment's own); validation and test episodes are never changed.",
        math.nan,
        ge=-1000,
        le=1000,
        special={math.nan: Special("the environment's own", cell="env's own")},
        hyper=28,
        cell="a number; empty = the environment's own",
    )
    progress_steps: int = setting(
        "Training episodes only: end an episode when the hull has not moved forward past its "
        "furthest point for this many steps (0 = never; BipedalWalker only).",
        0,
        ge=1,
        le=MAX_NSTEPS,
        special={0: "never"},
        hyper=29,
    )
    backend: Backend = setting("Simulator: gymnasium (reference) or envpool (batched C++).", "gymnasium", hyper=20)
    seed: int = setting(
        "Run seed; every random stream of the run is derived from it.", 0, ge=0, le=MAX_SEED, column=False
    )
    checkpoint_every: int = setting("Write a checkpoint every this many generations.", 10, ge=1, le=MAX_COUNT)
    wrappers: tuple[Wrapper, ...] = setting(
        "Gymnasium observation wrappers applied in order after gymnasium.make, e.g. "
        "FlattenObservation for Dict or Tuple observations (gymnasium backend only).",
        factory=tuple,
        cell="comma-separated names, e.g. FlattenObservation; empty = none",
    )

    # ---- validation -------------------------------------------------------------------
    def __post_init__(self) -> None:
        for s in specs().values():
            value = s.normalize(getattr(self, s.name))
            problem = s.problem(value)
            if problem:
                raise ConfigError(f"{s.name}: {problem}")
            object.__setattr__(self, s.name, value)
        if self.max_env_steps == 0 and self.max_generations == 0:
            raise ConfigError("max_env_steps and max_generations are both 0: the run would never stop")
        if self.wrappers and self.backend != "gymnasium":
            raise ConfigError(f"wrappers: only the gymnasium backend applies wrappers, not {self.backend}")
        if (self.progress_steps or not math.isnan(self.fall_penalty)) and shaping_problem(self.env):
            raise ConfigError(shaping_problem(self.env))
        if self.model == "linear":
            object.__setattr__(self, "leaf", "linear")
            object.__setattr__(self, "init_depth", 0)
            object.__setattr__(self, "growth", "off")

    # ---- derived values ---------------------------------------------------------------
    @property
    def grows(self) -> bool:
        """Whether architecture search is on for this run."""
        return self.model == "tree" and self.growth != "off"

    @property
    def label(self) -> str:
        """Short name of the model variant used in figures: tree/linear, linear, mlp."""
        return f"tree/{self.leaf}" if self.model == "tree" else self.model

    def optimizer_settings(self) -> Settings:
        """What this config says about CMA-ES itself (tree_es.optimizer)."""
        return Settings(popsize=self.popsize, diagonal=self.diagonal, mirrored=self.mirrored)

    def cma_popsize(self, n_weights: int) -> int:
        """The first population CMA-ES runs with for `n_weights` weights: popsize, or for 0
        pycma's default int(4 + 3 ln n)."""
        return self.optimizer_settings().population(n_weights)

    @property
    def shapes_training(self) -> bool:
        """Whether training episodes differ from the environment's (fall penalty, progress end)."""
        return bool(self.progress_steps) or not math.isnan(self.fall_penalty)

    # ---- (de)serialisation ------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dict of every field."""
        out = dataclasses.asdict(self)
        out["hidden"] = list(self.hidden)
        out["wrappers"] = list(self.wrappers)
        for name in NAN_IS_NULL:
            if math.isnan(out[name]):
                out[name] = None
        return out

    @classmethod
    def from_dict(cls, data: dict[str, Any], where: str = "config") -> TrainConfig:
        """Build from a dict, refusing unknown keys; `where` prefixes error messages."""
        if not isinstance(data, dict):
            raise ConfigError(f"{where}: expected a JSON object of config fields, got {type(data).__name__}")
        names = [f.name for f in dataclasses.fields(cls)]
        unknown = sorted(set(data) - set(names))
        if unknown:
            raise ConfigError(
                f"{where}: unknown key(s) {', '.join(map(str, unknown))}; allowed: {', '.join(sorted(names))}"
            )
        kwargs = dict(data)
        for name in NAN_IS_NULL:
            if name in kwargs and kwargs[name] is None:
                kwargs[name] = math.nan
        if isinstance(kwargs.get("env_kwargs"), str):
            kwargs["env_kwargs"] = parse_env_kwargs(kwargs["env_kwargs"], where)
        try:
            return cls(**kwargs)
        except ConfigError as err:
            raise ConfigError(f"{where}: {err}") from None

    def differs_from(self, recorded: dict[str, Any]) -> list[str]:
        """The keys in which a recorded config dict (a run.json's, a checkpoint's) differs from
        this config's `to_dict`, sorted. A key the record lacks counts as its default (a setting
        added after the record was written, which did not exist then: its default is what
        that run did); a key this config lacks counts as different."""
        mine, defaults = self.to_dict(), TrainConfig().to_dict()
        return sorted(
            k for k in set(recorded) | set(mine) if recorded.get(k, defaults.get(k, _MISSING)) != mine.get(k, _MISSING)
        )

    def fingerprint(self) -> str:
        """Stable JSON of the fields that define the run's results (used by checkpoints)."""
        return json.dumps(self.to_dict(), sort_keys=True)

    # NaN (the env's own solve threshold) equals itself here: Python 3.13's dataclass __eq__
    # compares field by field, where nan != nan, unlike the tuple comparison of 3.11 and 3.12
    def __eq__(self, other: object) -> bool:
        return isinstance(other, TrainConfig) and self.to_dict() == other.to_dict()

    def __hash__(self) -> int:
        return hash(self.fingerprint())


@cache
def specs() -> dict[str, Spec]:
    """Field name -> Spec of every TrainConfig field, in declaration order."""
    hints = typing.get_type_hints(TrainConfig)
    out: dict[str, Spec] = {}
    for f in dataclasses.fields(TrainConfig):
        kind, choices = _kind(hints[f.name])
        default = f.default if f.default_factory is dataclasses.MISSING else f.default_factory()
        meta = f.metadata
        out[f.name] = Spec(
            f.name,
            kind,
            meta["doc"],
            default,
            choices,
            meta["ge"],
            meta["gt"],
            meta["le"],
            meta["special"],
            meta["models"],
            meta["hyper"],
            meta["column"],
            meta["cell"],
        )
    return out


def spec(name: str) -> Spec:
    """The Spec of one TrainConfig field."""
    return specs()[name]


def hyperparameters() -> tuple[str, ...]:
    """The fields the paper's hyperparameter table shows, in its order."""
    shown = [s for s in specs().values() if s.hyper is not None]
    return tuple(s.name for s in sorted(shown, key=lambda s: s.hyper))  # type: ignore[arg-type, return-value]


def applies(name: str, model: str) -> bool:
    """Whether a field matters to runs of `model` (tables write -- where it does not)."""
    models = specs()[name].models
    return models is None or model in models


def field_docs() -> dict[str, str]:
    """Field name -> one-line documentation, for the CLI and config/README.md."""
    return {name: s.doc for name, s in specs().items()}


def _kind(hint: Any) -> tuple[str, tuple[str, ...]]:
    """A field's kind (see Spec) and choices, from its type annotation."""
    origin = typing.get_origin(hint)
    if origin is Literal:
        return "choice", tuple(typing.get_args(hint))
    if origin is tuple:
        item = typing.get_args(hint)[0]
        return ("names", tuple(typing.get_args(item))) if typing.get_origin(item) is Literal else ("sizes", ())
    if origin is dict or hint is dict:
        return "json", ()
    return {bool: "bool", int: "int", float: "float", str: "text"}[hint], ()


def parse_env_kwargs(text: Any, where: str = "env_kwargs") -> dict:
    """Parse a JSON object of environment keyword arguments with a clear error."""
    prefix = f"{where}: " if where else ""
    if text is None or (isinstance(text, float) and math.isnan(text)) or str(text).strip() == "":
        return {}
    try:
        value = json.loads(text)
    except json.JSONDecodeError as err:
        raise ConfigError(f"{prefix}env_kwargs is not valid JSON ({err.msg} at column {err.colno}): {text!r}") from None
    if not isinstance(value, dict):
        raise ConfigError(f'{prefix}env_kwargs must be a JSON object such as {{"hardcore": true}}, got {text!r}')
    return value
