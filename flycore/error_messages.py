"""Pydantic validation errors in the user's words, one (field, message) pair each.

"Extra inputs are not permitted" becomes "unknown field 'x' (did you mean 'y'?)"; a
bound names the whole range and unit; of a union (a set-point is a number or a signal)
only the member the input was meant for speaks, and pydantic's member labels
(``tagged-union[...]``, ``function-after[...]``) never reach the field path, which is
the path `--set` and `Simulation.set` take. flycore.scenario turns the pairs into
`ScenarioError` and its one-line text (`format_error`).
"""

from __future__ import annotations

import difflib
import re
from types import UnionType
from typing import Annotated, Any, Union, get_args, get_origin

from pydantic import BaseModel, ValidationError
from pydantic.fields import FieldInfo


def _unwrap(tp: Any) -> Any:
    while get_origin(tp) is Annotated:
        tp = get_args(tp)[0]
    return tp


def _union_members(tp: Any) -> list | None:
    if get_origin(tp) in (Union, UnionType):
        return [_unwrap(a) for a in get_args(tp) if a is not type(None)]
    return None


def _is_model(tp: Any) -> bool:
    return isinstance(tp, type) and issubclass(tp, BaseModel)


def _branch(members: list, key: Any) -> tuple[bool, Any]:
    """(True, member) when `key` is pydantic's label of a union member, not a field."""
    if not isinstance(key, str):
        return False, None
    for m in members:
        if _is_model(m):
            kind = m.model_fields.get("kind")
            if key == m.__name__ or (key.startswith("function-") and
                                     key.rstrip("]").endswith(" " + m.__name__)):
                return True, m
            if kind is not None and key in get_args(kind.annotation):
                return True, m
        elif key == getattr(m, "__name__", None):
            return True, m
    if key.startswith("tagged-union["):
        return True, next((m for m in members if _union_members(m)), None)
    if key in ("float", "int", "str", "bool", "none") or "[" in key:
        return True, None
    return False, None


def _walk(loc: tuple, root: Any) -> tuple[str, list[int], FieldInfo | None, Any]:
    """Follow a pydantic error location through the schema.

    Returns the user's dotted path (union labels dropped), the positions in `loc` of the
    union labels, the FieldInfo of the last field (for its bounds) and the type there.
    """
    tp, shown, labels, info = root, [], [], None
    for i, key in enumerate(loc):
        tp = _unwrap(tp)
        members = _union_members(tp)
        if members is not None:
            is_label, member = _branch(members, key)
            if is_label:
                labels.append(i)
                tp = member
                continue
            tp = next((m for m in members if _is_model(m) and key in m.model_fields), None)
        shown.append(str(key))
        if _is_model(tp) and key in tp.model_fields:
            info = tp.model_fields[key]
            tp = info.annotation
        elif get_origin(tp) in (list, tuple):
            args = [a for a in get_args(tp) if a is not Ellipsis]
            tp = args[min(key, len(args) - 1)] if isinstance(key, int) and args else None
        elif get_origin(tp) is dict:
            tp = get_args(tp)[1]
        else:
            tp = None
    return ".".join(shown), labels, info, tp


def _fields_of(tp: Any) -> list[str]:
    tp = _unwrap(tp)
    members = _union_members(tp) or [tp]
    return [name for m in members if _is_model(m) for name in m.model_fields]


def _shown(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 40 else ""


def _bounds(info: FieldInfo | None) -> str | None:
    """"≥ 0 and ≤ 2000 Hz" from a field's constraints and unit (its description's
    last parenthesis)."""
    if info is None:
        return None
    low = high = ""
    for m in info.metadata:
        for attr, sign, low_side in (("gt", ">", True), ("ge", "≥", True),
                                     ("lt", "<", False), ("le", "≤", False)):
            v = getattr(m, attr, None)
            if v is not None:
                if low_side:
                    low = f"{sign} {v:g}"
                else:
                    high = f"{sign} {v:g}"
    if not (low or high):
        return None
    text = " and ".join(x for x in (low, high) if x)
    unit = _unit(info.description or "")
    return f"{text} {unit}" if unit else text


def _unit(description: str) -> str | None:
    """The unit in a field's description: its last parenthesis ("wing length R (m)"), or
    the description itself when it is just a unit ("m/s", "rad/s, counter-clockwise")."""
    found = re.search(r"\(([^()]*)\)\s*$", description)
    if found:
        return found.group(1)
    head = description.split(",")[0].strip()
    return head if head and " " not in head and len(head) <= 10 else None


_TYPES = {"float": "a number", "int": "a whole number", "bool": "true or false",
          "str": "a text", "NoneType": "null"}


def _expected(tp: Any) -> str:
    """In words: what a union (or a single type) accepts."""
    tp = _unwrap(tp)
    members = _union_members(tp)
    if members is None:
        if _is_model(tp):
            kind = tp.model_fields.get("kind")
            if kind is not None:
                return f"kind {kind.default!r}"
            return "a mapping of fields"
        return _TYPES.get(getattr(tp, "__name__", ""), str(tp))
    words, kinds = [], []
    for m in members:
        inner = _union_members(m)
        for x in inner or [m]:
            if _is_model(x) and "kind" in x.model_fields:
                kinds.append(repr(x.model_fields["kind"].default))
            elif not inner:
                words.append(_expected(x))
    if kinds:
        words.append(f"a signal (kind: {', '.join(kinds)})")
    return " or ".join(dict.fromkeys(words))


def _message(e: dict, info: FieldInfo | None, tp: Any, loc: tuple, root: Any) -> str:
    kind, got = e["type"], _shown(e.get("input"))
    ctx = e.get("ctx") or {}
    if kind == "extra_forbidden":
        field = str(loc[-1])
        parent = _walk(loc[:-1], root)[3]
        near = difflib.get_close_matches(field, _fields_of(parent), n=1)
        hint = f" (did you mean {near[0]!r}?)" if near else ""
        return f"unknown field {field!r}{hint}"
    if kind == "missing":
        return "required field missing"
    if kind in ("greater_than", "greater_than_equal", "less_than", "less_than_equal"):
        text = _bounds(info) or e["msg"].replace("Input should be ", "")
        return f"must be {text}" + (f" (got {got})" if got else "")
    if kind == "finite_number":
        return f"must be a finite number (got {got})"
    if kind == "literal_error":
        options = ctx.get("expected", "")
        near = difflib.get_close_matches(str(e.get("input")), re.findall(r"'([^']*)'", options),
                                         n=1)
        hint = f" (did you mean {near[0]!r}?)" if near else ""
        return f"must be one of {options} (got {got}){hint}"
    if kind == "union_tag_invalid":
        return (f"kind {ctx.get('tag')!r} is not one of {ctx.get('expected_tags')}")
    if kind == "union_tag_not_found":
        return f"needs a kind: {_expected(tp)}"
    if kind in ("too_short", "too_long"):
        n = ctx.get("min_length") if kind == "too_short" else ctx.get("max_length")
        bound = "at least" if kind == "too_short" else "at most"
        return f"must have {bound} {n} item{'s' if n != 1 else ''}" + (
            f" (got {got})" if got else "")
    if kind.startswith(("float_", "int_", "bool_", "string_", "model_", "dict_", "list_",
                        "tuple_", "is_instance", "none_")):
        return f"must be {_expected(tp)}" + (f" (got {got})" if got else "")
    msg = e["msg"].removeprefix("Value error, ").removeprefix("Assertion failed, ")
    return msg


_TYPE_ERRORS = ("float_", "int_", "bool_", "string_", "model_", "dict_", "list_", "tuple_",
                "is_instance", "none_")


def problems_of(err: ValidationError, root: Any, prefix: tuple = ()
                ) -> list[tuple[str | None, str]]:
    """Pydantic's errors as (dotted field, message) pairs in the user's words.

    ``root`` is the type the locations start from (the Scenario); ``prefix`` the
    location of the validated model inside it, for errors of a sub-model.
    Of a union (a set-point is a number or a signal), only the member the input was
    meant for speaks; when none fits, one message lists what is accepted.
    """
    errors = [dict(e, loc=tuple(prefix) + tuple(e["loc"])) for e in err.errors()]
    walked = [_walk(e["loc"], root) for e in errors]
    # Group by the first union label: keep the branches that got past the type check.
    groups: dict[tuple, dict[Any, list[int]]] = {}
    for i, (e, (_, labels, _, _)) in enumerate(zip(errors, walked, strict=True)):
        if labels:
            at = labels[0]
            groups.setdefault(e["loc"][:at], {}).setdefault(e["loc"][at], []).append(i)
    drop: set[int] = set()
    merged: dict[int, str] = {}
    for union_loc, branches in groups.items():
        def shallow(i: int, union_loc=union_loc) -> bool:
            e = errors[i]
            return (len(e["loc"]) == len(union_loc) + 1 and
                    e["type"].startswith(_TYPE_ERRORS + ("union_tag_",)))
        deep = {b: ix for b, ix in branches.items() if not all(map(shallow, ix))}
        if not deep:  # no member accepted the input's type: say what would be accepted
            first, *rest = [i for ix in branches.values() for i in ix]
            e = errors[first]
            if e["type"].startswith("union_tag_") and len(branches) == 1:
                continue
            tags = [errors[i] for i in [first, *rest] if errors[i]["type"] == "union_tag_invalid"]
            if tags:
                merged[first] = _message(tags[0], None, None, tags[0]["loc"], root)
            else:
                got = _shown(e["input"])
                merged[first] = f"must be {_expected(_walk(union_loc, root)[3])}" + (
                    f" (got {got})" if got else "")
            drop.update(rest)
            continue
        # The member with the fewest structural mismatches (unknown or missing fields).
        best = min(deep, key=lambda b, deep=deep: (
            sum(errors[i]["type"] in ("extra_forbidden", "missing") for i in deep[b]),
            len(deep[b])))
        drop.update(i for b, ix in branches.items() if b != best for i in ix)
    out: list[tuple[str, str]] = []
    for i, (e, (path, _, info, tp)) in enumerate(zip(errors, walked, strict=True)):
        if i in drop:
            continue
        if e["type"] == "missing" and e["loc"] and isinstance(e["loc"][-1], int):
            # A short fixed-length list (a vector): the list is wrong, not its element.
            path, _, info, tp = _walk(e["loc"][:-1], root)
            n = len([a for a in get_args(_unwrap(tp)) if a is not Ellipsis])
            out.append((path or None, f"must have {n} values (got {_shown(e['input'])})"))
            continue
        msg = merged.get(i) or _message(e, info, tp, e["loc"], root)
        out.append((path or None, msg))
    # An unknown field that is a typo of a missing one: the typo is the news.
    typos = {(p.rsplit(".", 1)[0] if "." in p else "", m.split("'")[3])
             for p, m in out if p and m.startswith("unknown field") and "did you mean" in m}
    out = [(p, m) for p, m in out if not (
        m == "required field missing" and p and
        ((p.rsplit(".", 1)[0] if "." in p else ""), p.rsplit(".", 1)[-1]) in typos)]
    return list(dict.fromkeys(out))
