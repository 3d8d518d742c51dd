"""The rule that keeps every read and write in bounds, checked on the source.

Every ``dr.gather`` / ``dr.scatter*`` call in ``shading/`` and ``plugins/``
either passes an ``active`` mask (positionally or by keyword) or carries a
``# in bounds: <why>`` comment, on one of the call's lines or in the comment
block right above it, saying why its index can never leave the array.  A
float turned into an index with ``UInt32(dr.clip(...))`` or
``UInt32(dr.floor(...))`` is a defect on AVX2 CPUs (NaN -> 0x80000000, see
shading/bounds.py) and needs the same comment (or ``bounds.cell``).

This is a static check of the source, not of behaviour: the 8-wide render
lane (tests/test_lanes.py) and the bounds-check lane (tests/test_hostile_inputs.py)
are the behavioural ones.
"""
import ast
import os
import re

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PACKAGES = ("shading", "plugins", "scenes")

#: Dr.Jit calls that read or write memory at an index, and the position of
#: their ``active`` argument.
ACTIVE_POSITION = {
    "gather": 3,            # gather(dtype, source, index, active=True, mode=...)
    "scatter": 3,           # scatter(target, value, index, active=True, mode=...)
    "scatter_add": 3,
    "scatter_add_kahan": 4,
    "scatter_inc": 2,       # scatter_inc(target, index, active=True)
    "scatter_reduce": 4,    # scatter_reduce(op, target, value, index, active=True, ...)
}

MARK = "in bounds:"
FLOAT_TO_INDEX = re.compile(r"UInt32\(\s*dr\.(clip|floor|minimum|maximum)\(")


def sources():
    for pkg in PACKAGES:
        for base, _, files in os.walk(os.path.join(ROOT, pkg)):
            for f in sorted(files):
                if f.endswith(".py"):
                    yield os.path.join(base, f)


def _commented(lines, first, last):
    """Whether a line of [first, last] (1-based) or the comment block right
    above ``first`` carries the mark."""
    if any(MARK in lines[i - 1] for i in range(first, last + 1)):
        return True
    i = first - 1
    while i >= 1 and lines[i - 1].strip().startswith("#"):
        if MARK in lines[i - 1]:
            return True
        i -= 1
    return False


def memory_calls(path):
    """(name, first line, last line, has_active) of every gather/scatter call."""
    tree = ast.parse(open(path).read(), path)
    out = []
    for node in ast.walk(tree):
        if not isinstance(node, ast.Call):
            continue
        f = node.func
        if not (isinstance(f, ast.Attribute) and f.attr in ACTIVE_POSITION
                and isinstance(f.value, ast.Name) and f.value.id == "dr"):
            continue
        pos = ACTIVE_POSITION[f.attr]
        has_active = len(node.args) > pos or any(k.arg == "active" for k in node.keywords)
        if has_active:      # a literal True is no mask
            arg = node.args[pos] if len(node.args) > pos else \
                next(k.value for k in node.keywords if k.arg == "active")
            has_active = not (isinstance(arg, ast.Constant) and arg.value is True)
        out.append((f.attr, node.lineno, node.end_lineno, has_active))
    return out


def offenders():
    bad, n_calls = [], 0
    for path in sources():
        lines = open(path).read().splitlines()
        rel = os.path.relpath(path, ROOT)
        for name, a, b, has_active in memory_calls(path):
            n_calls += 1
            if not has_active and not _commented(lines, a, b):
                bad.append("%s:%d dr.%s without active= or '# %s'" % (rel, a, name, MARK))
        for k, line in enumerate(lines, 1):
            if FLOAT_TO_INDEX.search(line) and not _commented(lines, k, k):
                bad.append("%s:%d float to UInt32 index without bounds.cell or '# %s'"
                           % (rel, k, MARK))
    return bad, n_calls


def test_every_gather_and_scatter_is_masked_or_explained():
    bad, n_calls = offenders()
    print("%d gather/scatter calls checked" % n_calls)
    assert n_calls > 50, "the scan found too few calls: is it reading the right folders?"
    assert not bad, "\n".join(bad)


def test_rule_catches_an_unexplained_gather(tmp_path):
    """The checker itself: an unmasked, uncommented gather is reported, a
    masked one and a commented one are not."""
    p = tmp_path / "m.py"
    p.write_text("import drjit as dr\n"
                 "a = dr.gather(F, t, i)\n"
                 "b = dr.gather(F, t, i, ok)\n"
                 "# in bounds: i < n\n"
                 "c = dr.gather(F, t, i)\n"
                 "d = dr.gather(F, t, i, True)\n"
                 "dr.scatter_reduce(op, t, v, i)\n")
    calls = memory_calls(str(p))
    lines = p.read_text().splitlines()
    flagged = [a for _, a, b, act in calls if not act and not _commented(lines, a, b)]
    assert flagged == [2, 6, 7]
