"""Model files (`tree.json`): the record a run saves of its incumbent (`model_record`), read
back through the safe read layer and checked against its metadata (`read_model_file`,
`load_model`), and `Agent`, a saved model acting on raw observations.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from .models import FORMAT, VERSION, model_from_dict
from .policy import Adapter, make_env
from .records import read_run_record
from .tree import TreeFormatError


def model_record(
    model: Any,
    env_id: str,
    env_kwargs: dict,
    adapter: Adapter,
    visits: list[int] | None = None,
    obs_scaling: str = "none",
    wrappers: tuple = (),
) -> dict[str, Any]:
    """The content of tree.json: the model with its env (and observation wrappers, if any),
    observation scaling and readable names."""
    return {
        "format": FORMAT,
        "version": VERSION,
        "env": env_id,
        "env_kwargs": env_kwargs,
        **({"wrappers": list(wrappers)} if wrappers else {}),
        "leaf": getattr(getattr(model, "tree", None), "leaf", None),
        "feature_names": adapter.feature_names,
        "action_names": adapter.action_names,
        "discrete": adapter.discrete,
        "obs_scaling": obs_scaling,
        "model": model.to_dict(),
        "visits": visits,
    }


def read_model_file(path: Path) -> dict[str, Any]:
    """Read and check a tree.json; raises TreeFormatError naming the file and the problem."""
    from .safeio import MODEL_BYTES, ReadError, load_json

    path = Path(path)
    if path.is_dir():
        raise TreeFormatError(f"{path}: is a folder; give the tree.json inside it")
    try:
        data = load_json(path, MODEL_BYTES, "tree.json")
    except ReadError as err:
        raise TreeFormatError(str(err)) from None
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise TreeFormatError(f"{path}: not a tree-es model file (expected format {FORMAT!r})")
    if data.get("version") != VERSION:
        raise TreeFormatError(
            f"{path}: model file version {data.get('version')!r} is not supported (this tree-es reads {VERSION})"
        )
    for key in ("env", "model"):
        if key not in data:
            raise TreeFormatError(f"{path}: missing key {key!r}")
    return data


def load_model(path: Path) -> tuple[Any, dict[str, Any]]:
    """The model stored in a tree.json and the file's metadata.

    Refused with a TreeFormatError naming the file: malformed structure, non-finite weights,
    bad visit counts, and a tree.json that does not match the run.json beside it."""
    path = Path(path)
    data = read_model_file(path)
    if path.name == "tree.json":
        read_run_record(path.parent)  # checks run.json's digests, this file's among them
    if not isinstance(data["env"], str) or not isinstance(data.get("env_kwargs") or {}, dict):
        raise TreeFormatError(f"{path}: 'env' must be an id and 'env_kwargs' an object")
    from .config import spec

    raw = data.get("wrappers") or []
    if not isinstance(raw, list) or spec("wrappers").problem(tuple(raw)):
        raise TreeFormatError(f"{path}: 'wrappers' must be a list of {spec('wrappers').allowed()}")
    try:
        model = model_from_dict(data["model"])
    except TreeFormatError as err:
        raise TreeFormatError(f"{path}: {err}") from None
    except Exception as err:  # noqa: BLE001 - any other malformed structure gets the same one line
        raise TreeFormatError(f"{path}: malformed model ({type(err).__name__}: {err})") from None
    if not np.all(np.isfinite(model.get_weights())):
        raise TreeFormatError(f"{path}: the model has non-finite weights (nan or inf)")
    _check_metadata(path, data, model_shape(model))
    visits = data.get("visits")
    if visits is not None and (
        not isinstance(visits, list)
        or len(visits) != getattr(model, "n_nodes", -1)
        or not all(isinstance(v, int) and not isinstance(v, bool) and v >= 0 for v in visits)
    ):
        raise TreeFormatError(f"{path}: 'visits' must be one count >= 0 per node ({getattr(model, 'n_nodes', '?')})")
    return model, data


def model_shape(model: Any) -> tuple[int, int]:
    """(inputs, outputs) of a tree or MLP model."""
    tree = getattr(model, "tree", None)
    if tree is not None:
        return int(tree.n_inputs), int(tree.n_outputs)
    sizes = model.layout().sizes
    return int(sizes[0]), int(sizes[-1])


def _check_metadata(path: Path, data: dict[str, Any], shape: tuple[int, int]) -> None:
    """The readable-name and scaling entries of a tree.json match the model they describe."""
    from .config import LEAVES, OBS_SCALINGS

    for key, n in (("feature_names", shape[0]), ("action_names", shape[1])):
        names = data.get(key)
        if names is not None and (
            not isinstance(names, list) or len(names) != n or not all(isinstance(x, str) for x in names)
        ):
            raise TreeFormatError(f"{path}: '{key}' must be {n} names, one per model {key.split('_')[0]}")
    if not isinstance(data.get("discrete", True), bool):
        raise TreeFormatError(f"{path}: 'discrete' must be true or false")
    if data.get("obs_scaling", "none") not in OBS_SCALINGS:
        raise TreeFormatError(f"{path}: 'obs_scaling' must be one of {', '.join(OBS_SCALINGS)}")
    if data.get("leaf") is not None and data.get("leaf") not in LEAVES:
        raise TreeFormatError(f"{path}: 'leaf' must be one of {', '.join(LEAVES)}")


class Agent:
    """A trained model acting in its env: raw observation in, env action out."""

    def __init__(self, model: Any, meta: dict[str, Any]) -> None:
        from .models import batched

        self.model = model
        self.meta = meta
        self.env_id: str = meta["env"]
        self.env_kwargs: dict = dict(meta.get("env_kwargs") or {})
        self.wrappers: tuple = tuple(meta.get("wrappers") or ())
        env = make_env(self.env_id, self.env_kwargs, wrappers=self.wrappers)
        leaf = getattr(getattr(model, "tree", None), "leaf", "linear")
        self.adapter = Adapter.for_env(env, self.env_id, leaf, meta.get("obs_scaling", "none"))
        env.close()
        self._policy = batched(model.layout(), model.get_weights()[None, :])

    def act(self, obs: np.ndarray) -> Any:
        """The action for one raw observation."""
        x = self.adapter.inputs(np.asarray(obs)[None, :])
        a = self.adapter.actions(self._policy.forward(x))[0]
        return int(a) if self.adapter.discrete else a.astype(np.float32)


def load_agent(path: Path) -> Agent:
    """An `Agent` for the model in a tree.json."""
    model, meta = load_model(path)
    return Agent(model, meta)
