"""LaTeX text of the results chapter (thesis ch. 3): escaping, number formats, macro names.

One place for what the tables (tree_es.study.tables) and the chapter's macros and sections
(tree_es.study.paper) write into .tex files. Every piece of user text (environment ids and
keyword arguments, labels, experiment names, config values) goes through `tex_escape`.

Two families of number formats: the prose's (`fmt_number`, `fmt_signed` for changes,
`fmt_int`, `fmt_steps`, ...; a missing number is ``n/a``) and the tables' compact cells
(`cell_number`, `cell_steps`, `cell_wall`; a missing number is ``--``).

Macro names are letters only (TeX control words cannot hold digits or dashes), built from
three parts, quantity first: ``\\SolvedPct`` + environment + label, e.g.
``\\SolvedPctLunarLanderVThreeTreeLinear``. Environment ids and labels are cut at every
character that is neither letter nor digit, each piece is capitalised, and each run of
digits is spelled out in words: ``LunarLander-v3`` -> ``LunarLanderVThree``, ``tree/linear``
-> ``TreeLinear``, ``mlp`` -> ``Mlp``. Environment keyword arguments are appended as their
key (``True``), ``Not`` + key (``False``) or key + value, so ``LunarLander-v3`` with
``{"continuous": true}`` is ``LunarLanderVThreeContinuous``. See docs/paper.md.
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

MISSING = "n/a"
"""What a prose macro expands to when its number does not exist (e.g. no run solved)."""
NO_CELL = "--"
"""What a table cell shows when its number does not exist."""

_TEX_SPECIAL = {
    "\\": r"\textbackslash{}",
    "&": r"\&",
    "%": r"\%",
    "$": r"\$",
    "#": r"\#",
    "_": r"\_",
    "{": r"\{",
    "}": r"\}",
    "~": r"\textasciitilde{}",
    "^": r"\textasciicircum{}",
}


def tex_escape(text: Any) -> str:
    """Text safe for LaTeX's text mode: every special character escaped."""
    return "".join(_TEX_SPECIAL.get(c, c) for c in str(text))


def texttt(text: Any) -> str:
    r"""``\texttt{...}`` of escaped text (environment ids, config columns, file names)."""
    return rf"\texttt{{{tex_escape(text)}}}"


def textsf(text: Any) -> str:
    r"""``\textsf{...}`` of escaped text (model labels)."""
    return rf"\textsf{{{tex_escape(text)}}}"


def join(items: Sequence[str]) -> str:
    """An English list: 'a and b', 'a, b, and c'."""
    if len(items) <= 2:
        return " and ".join(items)
    return ", ".join(items[:-1]) + ", and " + items[-1]


def isnan(x: Any) -> bool:
    """True for None, NaN and anything that is not a number."""
    try:
        return x is None or math.isnan(float(x))
    except (TypeError, ValueError):
        return True


# -- prose numbers (macros) ----------------------------------------------------------------


def fmt_number(x: Any, digits: int = 1) -> str:
    """A real number with `digits` decimals; minus signs typeset as such; NaN -> n/a."""
    if isnan(x):
        return MISSING
    text = f"{float(x):.{digits}f}"
    if text.startswith("-") and float(text) == 0:
        text = text[1:]
    return text.replace("-", r"\ensuremath{-}")


def fmt_signed(x: Any, digits: int = 1) -> str:
    """A change with its sign: +12.3, \\ensuremath{-}0.5, 0.0; NaN -> n/a."""
    text = fmt_number(x, digits)
    return text if text == MISSING or text.startswith("\\") or float(text) == 0 else "+" + text


def fmt_int(n: Any) -> str:
    """An integer with thin spaces between thousands: 1234567 -> 1\\,234\\,567."""
    if isnan(n):
        return MISSING
    return f"{int(round(float(n))):,}".replace(",", r"\,").replace("-", r"\ensuremath{-}")


def fmt_steps(n: Any) -> str:
    """A count of environment steps: grouped below a million, else 1.23 million."""
    if isnan(n):
        return MISSING
    n = float(n)
    return fmt_int(n) if abs(n) < 1e6 else f"{n / 1e6:.2f} million"


def fmt_duration(seconds: Any) -> str:
    """A duration with its unit: 42 seconds, 12.5 minutes, 3.2 hours."""
    if isnan(seconds):
        return MISSING
    seconds = float(seconds)
    if seconds < 90:
        return f"{seconds:.0f} second" + ("" if round(seconds) == 1 else "s")
    if seconds < 90 * 60:
        return f"{seconds / 60:.1f} minutes"
    return f"{seconds / 3600:.1f} hours"


def fmt_percent(fraction: Any) -> str:
    """A fraction as a whole percent: 0.4 -> 40\\%."""
    return MISSING if isnan(fraction) else f"{round(100 * float(fraction))}\\%"


def fmt_seeds(seeds: Iterable[int]) -> str:
    """A set of seeds: a range when contiguous (0--9), else a comma list."""
    seeds = sorted({int(s) for s in seeds})
    if not seeds:
        return MISSING
    if len(seeds) > 2 and seeds == list(range(seeds[0], seeds[-1] + 1)):
        return f"{seeds[0]}--{seeds[-1]}"
    return join([str(s) for s in seeds])


# -- table cells ---------------------------------------------------------------------------


def cell_number(x: Any, digits: int = 1) -> str:
    """A table cell: fixed decimals, -- when missing."""
    return NO_CELL if isnan(x) or not math.isfinite(float(x)) else f"{float(x):.{digits}f}"


def cell_steps(n: Any) -> str:
    """Env steps in short form for a table cell: 950, 12k, 1.5M."""
    if isnan(n) or not math.isfinite(float(n)):
        return NO_CELL
    n = float(n)
    for div, unit in ((1e9, "G"), (1e6, "M"), (1e3, "k")):
        if abs(n) >= div:
            return f"{n / div:.1f}".rstrip("0").rstrip(".") + unit
    return f"{n:.0f}"


def cell_wall(seconds: Any) -> str:
    """Seconds as 35 s, 4.2 min or 1.3 h for a table cell."""
    if isnan(seconds) or not math.isfinite(float(seconds)):
        return NO_CELL
    seconds = float(seconds)
    if seconds < 120:
        return f"{seconds:.0f} s"
    if seconds < 3600:
        return f"{seconds / 60:.1f} min"
    return f"{seconds / 3600:.1f} h"


# -- macro names ---------------------------------------------------------------------------

_ONES = (
    "Zero One Two Three Four Five Six Seven Eight Nine Ten Eleven Twelve Thirteen Fourteen "
    "Fifteen Sixteen Seventeen Eighteen Nineteen".split()
)
_TENS = "_ _ Twenty Thirty Forty Fifty Sixty Seventy Eighty Ninety".split()


def spell_number(n: int) -> str:
    """A non-negative integer in CamelCase words: 3 -> Three, 21 -> TwentyOne, 100 -> OneHundred."""
    if n < 0:
        raise ValueError(f"spell_number: expected n >= 0, got {n}")
    if n < 20:
        return _ONES[n]
    if n < 100:
        return _TENS[n // 10] + (_ONES[n % 10] if n % 10 else "")
    if n < 1000:
        return _ONES[n // 100] + "Hundred" + (spell_number(n % 100) if n % 100 else "")
    if n < 1_000_000:
        return spell_number(n // 1000) + "Thousand" + (spell_number(n % 1000) if n % 1000 else "")
    return "".join(_ONES[int(d)] for d in str(n))


def letters(text: str) -> str:
    """Letters-only CamelCase of any text: pieces capitalised, digit runs spelled out."""
    parts = re.findall(r"[A-Za-z]+|\d+", str(text))
    return "".join(spell_number(int(p)) if p.isdigit() else p[0].upper() + p[1:] for p in parts)


def parse_kwargs(env_kwargs: Any) -> dict:
    """Environment keyword arguments from a mapping, a JSON cell of summary.csv, or nothing."""
    if isinstance(env_kwargs, Mapping):
        return dict(env_kwargs)
    if env_kwargs is None or (isinstance(env_kwargs, float) and math.isnan(env_kwargs)):
        return {}
    text = str(env_kwargs).strip()
    return json.loads(text) if text else {}


def env_macro(env: str, env_kwargs: Any = None) -> str:
    """Letters-only name of an environment with its keyword arguments (see the module doc)."""
    out = letters(env)
    for key, value in sorted(parse_kwargs(env_kwargs).items()):
        if value is True:
            out += letters(key)
        elif value is False:
            out += "Not" + letters(key)
        else:
            out += letters(key) + letters(str(value).replace(".", " Point ").replace("-", " Minus "))
    return out


def label_macro(label: str) -> str:
    """Letters-only name of a model label: tree/linear -> TreeLinear, mlp -> Mlp."""
    return letters(label)


def brace_macros(text: str) -> str:
    r"""``\Name`` followed by a space becomes ``\Name{}``, so TeX keeps the space."""
    return re.sub(r"(\\[A-Za-z]+)(?= )", r"\1{}", text)


def newcommands(macros: Mapping[str, str], header: str) -> str:
    """Macros as a LaTeX file of \\newcommand lines under a `%` header line."""
    bad = [k for k in macros if not re.fullmatch(r"[A-Za-z]+", k)]
    if bad:
        raise ValueError(f"macro names must be letters only: {bad}")
    lines = [f"% {header}"] + [f"\\newcommand{{\\{k}}}{{{v}}}" for k, v in macros.items()]
    return "\n".join(lines) + "\n"
