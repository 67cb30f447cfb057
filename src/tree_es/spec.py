"""What one setting accepts (`Spec`): its type, bounds, choices and special values, in
words (`allowed`), as a check (`problem`), as a parser of table cells and command-line
values (`parse`) and as JSON schema (`json_schema`). `tree_es.config` derives one Spec per
TrainConfig field from the field's annotation and metadata; the experiments table's own
columns (experiment, seeds) are Specs too (tree_es.experiments).
"""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass
from typing import Any

TRUE, FALSE = ("true", "yes", "on", "1"), ("false", "no", "off", "0")


class ConfigError(ValueError):
    """A configuration value is wrong; the message names the key and what is allowed."""


@dataclass(frozen=True)
class Special:
    """What one special value of a setting means (popsize 0: pycma's default), written once on
    its field and read wherever the value is shown: `meaning` in errors, docs and the schema,
    `cell` in a table ("": the value as it is), `prose` in the chapter's LaTeX ("": the value
    as a number) and `note`, a table note that explains the cell ("": none)."""

    meaning: str
    cell: str = ""
    prose: str = ""
    note: str = ""


@dataclass(frozen=True)
class Spec:
    """What one setting accepts, derived from its annotation and metadata.

    `kind` is one of int, float, bool, choice, text, json (a dict), sizes (tuple of ints),
    names (tuple of choices), name (text that names a folder: matching `pattern`, and never
    `/` or `..` nor over `max_len` bytes whatever the pattern). Table columns that are not
    TrainConfig fields (experiment, seeds) are Specs too (tree_es.experiments).
    """

    name: str
    kind: str
    doc: str = ""
    default: Any = None
    choices: tuple[str, ...] = ()
    ge: float | None = None
    gt: float | None = None
    le: float | None = None
    special: dict[Any, Special] = dataclasses.field(default_factory=dict)
    models: tuple[str, ...] | None = None  # the models it applies to (None: every model)
    hyper: int | None = None
    column: bool = True
    cell: str = ""
    pattern: str | None = None
    max_len: int | None = None

    # -- words ------------------------------------------------------------------------
    def allowed(self) -> str:
        """What the setting accepts, in words (the bound that `problem` enforces)."""
        if self.kind == "choice":
            return "one of " + ", ".join(self.choices)
        if self.kind == "names":
            return "names from " + ", ".join(self.choices) + " (comma-separated), or nothing"
        if self.kind == "bool":
            return "true or false"
        if self.kind == "json":
            return "a JSON object"
        if self.kind == "sizes":
            return "positive integer sizes such as 16 or 16,16" + (f", each <= {_num(self.le)}" if self.le else "")
        if self.kind == "text":
            return "text matching " + self.pattern if self.pattern else "non-empty text"
        if self.kind == "name":
            return (
                f"a name matching {self.pattern}, without / or .., of at most {self.max_len} characters "
                "(the file names made from it stay under 255 bytes)"
            )
        noun = "an integer" if self.kind == "int" else "a finite number"
        bounds = [f"{op} {_num(v)}" for op, v in ((">=", self.ge), (">", self.gt), ("<=", self.le)) if v is not None]
        text = noun + (" " + " and ".join(bounds) if bounds else "")
        extra = [f"{'empty' if _isnan(v) else _num(v)} ({sp.meaning})" for v, sp in self._outside().items()]
        return " or ".join([*extra, text]) if extra else text

    # -- checks -----------------------------------------------------------------------
    def normalize(self, value: Any) -> Any:
        """Lists as tuples (JSON has no tuples); everything else unchanged."""
        if self.kind in ("sizes", "names") and isinstance(value, list):
            return tuple(value)
        return value

    def problem(self, value: Any) -> str | None:
        """Why `value` is not allowed ("expected ..., got ..."), or None if it is."""
        if self._ok(value):
            return None
        return f"expected {self.allowed()}, got {value!r}"

    def special_of(self, value: Any) -> Special | None:
        """The special value `value` is (None counts as nan, as JSON writes it), or None."""
        if isinstance(value, bool) or not (value is None or _is_real(value)):
            return None
        for v, sp in self.special.items():
            if (_isnan(v) and (value is None or _isnan(value))) or (value is not None and value == v):
                return sp
        return None

    def _outside(self) -> dict[Any, Special]:
        """The special values the bounds do not admit (the ones `allowed` and the schema name)."""
        return {v: sp for v, sp in self.special.items() if not self._plain_ok(v)}

    def _ok(self, value: Any) -> bool:
        return any(_same(value, v) for v in self.special) or self._plain_ok(value)

    def _plain_ok(self, value: Any) -> bool:
        kind = self.kind
        if kind == "choice":
            return isinstance(value, str) and value in self.choices
        if kind == "names":
            return isinstance(value, tuple) and all(isinstance(v, str) and v in self.choices for v in value)
        if kind == "bool":
            return isinstance(value, bool)
        if kind == "json":
            return isinstance(value, dict) and all(isinstance(k, str) for k in value)
        if kind == "sizes":
            top = math.inf if self.le is None else self.le
            return isinstance(value, tuple) and bool(value) and all(_is_int(v) and 1 <= v <= top for v in value)
        if kind in ("text", "name"):
            import re

            return (
                isinstance(value, str)
                and bool(value.strip())
                and (self.pattern is None or re.fullmatch(self.pattern, value) is not None)
                and (kind == "text" or ("/" not in value and ".." not in value and "\0" not in value))
                and (self.max_len is None or len(value.encode()) <= self.max_len)
            )
        if kind == "int" and not _is_int(value):
            return False
        if kind == "float" and not (_is_real(value) and math.isfinite(value)):
            return False
        return (
            (self.ge is None or value >= self.ge)
            and (self.gt is None or value > self.gt)
            and (self.le is None or value <= self.le)
        )

    # -- text in ----------------------------------------------------------------------
    def parse(self, text: str) -> Any:
        """A table cell's or command-line value's text as the setting's type.

        Raises ValueError saying why; the bounds are checked by `problem`, not here.
        """
        text = text.strip()
        kind = self.kind
        if kind == "int":
            try:
                return int(text)
            except ValueError:
                try:
                    value = float(text)  # accept 1.5e6 for budgets
                except ValueError:
                    raise ValueError(f"{text!r} is not an integer") from None
                if not value.is_integer():
                    raise ValueError(f"{text!r} is not a whole number") from None
                return int(value)
        if kind == "float":
            if text == "" and any(_isnan(v) for v in self.special):
                return math.nan
            try:
                return float(text)
            except ValueError:
                raise ValueError(f"{text!r} is not a number") from None
        if kind == "bool":
            low = text.lower()
            if low in TRUE or low in FALSE:
                return low in TRUE
            raise ValueError(f"{text!r} is not true or false")
        if kind == "json":
            from .config import parse_env_kwargs

            return parse_env_kwargs(text, "")
        if kind == "sizes":
            try:
                return tuple(int(s) for s in text.replace(" ", "").split(","))
            except ValueError:
                raise ValueError(f"{text!r} is not comma-separated integers") from None
        if kind == "names":
            return tuple(s.strip() for s in text.split(",") if s.strip())
        return text

    def show(self, value: Any) -> str:
        """A value as a table cell or command-line value writes it (the inverse of `parse`)."""
        if self.kind == "json":
            return json.dumps(value, sort_keys=True) if value else ""
        if self.kind in ("sizes", "names"):
            return ",".join(map(str, value))
        if self.kind == "bool":
            return "true" if value else "false"
        if _isnan(value):
            return ""
        return str(value)

    # -- schema -----------------------------------------------------------------------
    def json_schema(self) -> dict[str, Any]:
        """The JSON-schema property of the setting (a parsed table row's value)."""
        kind = self.kind
        if kind == "choice":
            prop: dict[str, Any] = {"type": "string", "enum": list(self.choices)}
        elif kind == "names":
            prop = {"type": "array", "items": {"type": "string", "enum": list(self.choices)}}
        elif kind == "bool":
            prop = {"type": "boolean"}
        elif kind == "json":
            prop = {"type": "object"}
        elif kind == "sizes":
            item = {"type": "integer", "minimum": 1, **({"maximum": self.le} if self.le is not None else {})}
            prop = {"type": "array", "minItems": 1, "items": item}
        elif kind in ("text", "name"):
            prop = {"type": "string", "minLength": 1}
            if self.max_len is not None:
                prop["maxLength"] = self.max_len
            if self.pattern:
                prop["pattern"] = self.pattern
            if kind == "name":
                prop["not"] = {"pattern": "/|\\.\\."}
        else:
            prop = {"type": "integer" if kind == "int" else "number"}
            for key, value in (("minimum", self.ge), ("exclusiveMinimum", self.gt), ("maximum", self.le)):
                if value is not None:
                    prop[key] = value
            outside = self._outside()
            specials = [v for v in outside if not _isnan(v)]
            if specials or any(_isnan(v) for v in outside):
                alternatives = [{"const": v} for v in specials]
                if any(_isnan(v) for v in outside):
                    alternatives.append({"type": "null"})
                prop = {"anyOf": [*alternatives, prop]}
        text = self.doc + (f" In the table: {self.cell}." if self.cell else "")
        if text:
            prop["description"] = text
        if self.models is not None:
            prop["x-models"] = list(self.models)
        return prop


def _num(value: float) -> str:
    return str(int(value)) if float(value).is_integer() else repr(value)


def _isnan(value: Any) -> bool:
    return isinstance(value, float) and math.isnan(value)


def _same(value: Any, special: Any) -> bool:
    if _isnan(special):
        return _isnan(value)
    return type(value) is type(special) and value == special


def _is_int(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _is_real(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)
