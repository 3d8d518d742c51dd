"""Helpers shared by every plugin: reading and validating properties.

Every check raises :class:`ParameterError` with a message that names the
plugin, the parameter, the value given and what is allowed, so that a bad
scene fails at load time with one readable line (Mitsuba wraps it in its own
``RuntimeError``, the message intact).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional

import drjit as dr
import mitsuba as mi
import numpy as np


class ParameterError(ValueError):
    """A plugin property that is unknown, malformed or out of range."""


def _fmt_range(lo, hi) -> str:
    lo_s = "-inf" if lo is None else repr(float(lo))
    hi_s = "inf" if hi is None else repr(float(hi))
    return "[%s, %s]" % (lo_s, hi_s)


def check_keys(plugin: str, props: mi.Properties, allowed) -> None:
    """Reject property names the plugin does not know, listing those it does."""
    allowed = set(allowed)
    unknown = [k for k in props.keys() if k not in allowed]
    if unknown:
        raise ParameterError(
            "%s: unknown parameter%s %s; allowed: %s"
            % (plugin, "s" if len(unknown) > 1 else "",
               ", ".join(repr(k) for k in unknown), ", ".join(sorted(allowed))))


def check_range(plugin: str, name: str, value, lo=None, hi=None) -> None:
    """Raise unless every element of ``value`` is finite and in [lo, hi]."""
    arr = np.asarray(value, dtype=np.float64).ravel()
    if arr.size == 0:
        return
    vmin, vmax = float(arr.min()), float(arr.max())
    bad = (not np.all(np.isfinite(arr))) or (lo is not None and vmin < lo) \
        or (hi is not None and vmax > hi)
    if bad:
        shown = repr(float(arr[0])) if arr.size == 1 else (
            "%s" % np.array2string(arr, precision=4) if arr.size <= 4
            else "values in [%g, %g]" % (vmin, vmax))
        raise ParameterError("%s: parameter '%s' = %s is out of range; allowed: %s"
                             % (plugin, name, shown, _fmt_range(lo, hi)))


def get_float(plugin, props, name, default, lo=None, hi=None) -> float:
    """A scalar float property with a range check."""
    if name in props:
        try:
            value = float(props.get(name))
        except (TypeError, ValueError):
            raise ParameterError("%s: parameter '%s' must be a number, got %r"
                                 % (plugin, name, props.get(name))) from None
    else:
        value = float(default)
    check_range(plugin, name, value, lo, hi)
    return value


def get_bool(plugin, props, name, default: bool) -> bool:
    if name not in props:
        return bool(default)
    value = props.get(name)
    if isinstance(value, str):
        if value.lower() in ("true", "1", "yes"):
            return True
        if value.lower() in ("false", "0", "no"):
            return False
    elif isinstance(value, (bool, int)):
        return bool(value)
    raise ParameterError("%s: parameter '%s' = %r must be a boolean (true or false)"
                         % (plugin, name, value))


def get_choice(plugin, props, name, default: str, choices) -> str:
    value = str(props.get(name)) if name in props else default
    if value not in choices:
        raise ParameterError("%s: parameter '%s' = %r is not allowed; choose one of: %s"
                             % (plugin, name, value, ", ".join(choices)))
    return value


def texture_values(tex) -> np.ndarray:
    """Every numeric parameter value a texture holds (constant value, bitmap
    texels, checkerboard colours ...), flattened, for range checks."""
    chunks = []
    params = mi.traverse(tex)
    for key in params.keys():
        v = params[key]
        if isinstance(v, (mi.Transform3f, mi.Transform4f)) or "to_uv" in key:
            continue
        try:
            a = np.asarray(v, dtype=np.float64).ravel()
        except Exception:  # not numeric (a nested object)
            continue
        chunks.append(a)
    return np.concatenate(chunks) if chunks else np.zeros(0)


def get_texture(plugin, props, name, default, lo=None, hi=None, unbounded=False):
    """A float, RGB or any Mitsuba texture (bitmap, checkerboard, ...) with
    every value it holds checked against [lo, hi].

    ``unbounded=True`` skips Mitsuba's conversion of RGB values to a bounded
    reflectance spectrum (for quantities such as radiance that exceed 1)."""
    if name not in props:
        props[name] = float(default) if np.isscalar(default) else mi.ScalarColor3f(default)
    tex = props.get_unbounded_texture(name) if unbounded else props.get_texture(name)
    check_range(plugin, name, texture_values(tex), lo, hi)
    return tex


def get_angle_deg(plugin, props, name, default, lo, hi) -> float:
    """An angle in degrees, range-checked; returned in radians."""
    return math.radians(get_float(plugin, props, name, default, lo, hi))


#: Sampled directions with a density at or below this are dropped: the
#: chance of drawing one is < 4 pi PDF_MIN, and dividing by it keeps
#: weights finite.
PDF_MIN = 1e-20


def finish_mixture_sample(bs, wo, value, pdf, valid, chose_glossy, glossy_component: int):
    """Complete a BSDFSample3f drawn from a glossy + diffuse reflection
    mixture (one-sample MIS over the two lobes) and return ``(bs, weight)``.

    ``value`` is eval (f cos) and ``pdf`` the mixture density at ``wo``;
    ``glossy_component`` is the glossy lobe's index in ``m_components`` (the
    diffuse one is the other of 0 and 1).  Samples that are not ``valid`` or
    whose density is <= PDF_MIN get pdf 0 and weight 0."""
    import drjit as dr

    valid = mi.Bool(valid) & (pdf > PDF_MIN)
    bs.wo = wo
    bs.pdf = dr.select(valid, pdf, 0.0)
    bs.eta = 1.0
    bs.sampled_component = dr.select(chose_glossy, mi.UInt32(glossy_component),
                                     mi.UInt32(1 - glossy_component))
    bs.sampled_type = dr.select(chose_glossy, mi.UInt32(+mi.BSDFFlags.GlossyReflection),
                                mi.UInt32(+mi.BSDFFlags.DiffuseReflection))
    weight = value / dr.maximum(pdf, PDF_MIN)
    return bs, dr.select(valid, weight, 0.0)


# ---------------------------------------------------------------------------
# Parameter tables: one row per option, read, checked, printed and
# documented from the same place
# ---------------------------------------------------------------------------

def check_int(plugin, name, value, lo):
    """``value`` as an integer >= lo (a float with an integer value, or a
    numpy integer, is accepted), with one-line errors naming ``plugin`` and
    the parameter; lo = -1 is documented as 'infinite'."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        if isinstance(value, float) and value.is_integer():
            value = int(value)
        else:
            raise ParameterError("%s: parameter '%s' = %r must be an integer >= %d"
                                 % (plugin, name, value, lo))
    if value < lo:
        raise ParameterError("%s: parameter '%s' = %d is out of range; allowed: "
                             "integer >= %d%s" % (plugin, name, value, lo,
                                                  " (-1 = infinite)" if lo == -1 else ""))
    return int(value)


def get_int(plugin, props, name, default, lo):
    """The integer property ``name`` of ``props`` (``default`` when absent),
    checked by check_int."""
    if name not in props:
        return default
    return check_int(plugin, name, props.get(name), lo)


def _rgb_value(plugin, name, value):
    """A non-negative RGB triple from a number (grey) or three numbers."""
    try:
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            arr = np.full(3, float(value))
        else:
            arr = np.asarray(value, dtype=np.float64).ravel()
            if arr.size == 1:
                arr = np.full(3, float(arr[0]))
    except Exception:
        arr = None
    if arr is None or arr.size != 3:
        raise ParameterError("%s: parameter '%s' = %r must be an RGB value or a number >= 0"
                             % (plugin, name, value))
    check_range(plugin, name, arr, 0.0, None)
    return tuple(float(v) for v in arr)


@dataclass(frozen=True)
class Option:
    """One parameter of a plugin: the row of its table.

    ``kind``: 'choice' (``choices``), 'int', 'float', 'bool', 'rgb' (a
    number or three, >= 0), 'optional_float' (None or a float) or
    'numbers' (None, or ``count`` numbers, or with ``repeat`` any
    positive multiple of ``count``: a string "a, b, c" or a vector;
    integers when ``integer``; each in [lo, hi]).
    Numbers lie in [lo, hi] (None: open; ``lo_open``: > lo); ``special``
    lists values allowed outside that range (-1 'unlimited', 0 'auto'),
    ``odd`` asks an odd integer.  ``allowed`` overrides the generated text
    of the table's 'allowed' column; ``doc`` is its one-line meaning."""
    name: str
    kind: str
    default: object
    doc: str
    choices: tuple = ()
    lo: Optional[float] = None
    hi: Optional[float] = None
    lo_open: bool = False
    special: tuple = ()
    odd: bool = False
    allowed: str = ""
    count: int = 0
    integer: bool = False
    repeat: bool = False

    def rule(self) -> str:
        """What is allowed, as the error messages and the table say it."""
        if self.allowed:
            return self.allowed
        if self.kind == "choice":
            return ", ".join(self.choices)
        if self.kind == "bool":
            return "boolean"
        if self.kind == "rgb":
            return "RGB (or float) >= 0"
        if self.kind == "numbers":
            each = Option(self.name, "int" if self.integer else "float", None, "",
                          lo=self.lo, hi=self.hi, lo_open=self.lo_open).rule()
            how = ("a multiple of %d values" if self.repeat else "%d values") % self.count
            return "None, or %s, each %s" % (how, each.replace("integer ", "")
                                                     if self.integer else each) \
                + (" (integers)" if self.integer else "")
        what = ("odd integer" if self.odd else "integer") if self.kind == "int" else ""
        lo, hi = _num(self.lo), _num(self.hi)
        if self.lo is not None and self.hi is not None:
            rng = "in [%s, %s]" % (lo, hi)
        elif self.lo is not None:
            rng = "%s %s" % (">" if self.lo_open else ">=", lo)
        elif self.hi is not None:
            rng = "<= %s" % hi
        else:
            rng = ""
        text = " ".join(t for t in (what, rng) if t)
        if self.special:
            text = "%s, or %s" % (text, " or ".join(_num(s) for s in self.special))
        return text or "a number"

    def read(self, plugin: str, props):
        """The option's value from ``props`` (its default when absent),
        or a one-line ParameterError."""
        if self.name not in props:
            return self.default
        return self.check(plugin, props.get(self.name))

    def check(self, plugin: str, value):
        """``value`` checked and converted (a one-line ParameterError naming
        ``plugin``, the parameter, the value and what is allowed)."""
        if self.kind == "choice":
            if str(value) not in self.choices:
                raise ParameterError("%s: parameter '%s' = %r is not allowed; choose one of: %s"
                                     % (plugin, self.name, value, ", ".join(self.choices)))
            return str(value)
        if self.kind == "bool":
            if isinstance(value, str) and value.lower() in ("true", "1", "yes", "false", "0",
                                                            "no"):
                return value.lower() in ("true", "1", "yes")
            if isinstance(value, (bool, int, np.integer)):
                return bool(value)
            raise ParameterError("%s: parameter '%s' = %r must be a boolean (true or false)"
                                 % (plugin, self.name, value))
        if self.kind == "rgb":
            return _rgb_value(plugin, self.name, value)
        if self.kind == "numbers":
            return self._numbers(plugin, value)
        if self.kind == "optional_float" and value is None:
            return None
        if self.kind == "int":
            if isinstance(value, bool) or not (isinstance(value, (int, np.integer)) or (
                    isinstance(value, float) and value.is_integer())):
                self._fail(plugin, value, "must be an integer")
            value = int(value)
        else:
            try:
                value = float(value)
            except (TypeError, ValueError):
                self._fail(plugin, value, "must be a number")
        if value in self.special:
            return value
        ok = math.isfinite(value) and (self.lo is None or (value > self.lo if self.lo_open
                                                           else value >= self.lo)) \
            and (self.hi is None or value <= self.hi) and (not self.odd or value % 2 == 1)
        if not ok:
            self._fail(plugin, value, "is out of range")
        return value

    def _numbers(self, plugin, value):
        """None (absent: None, '' or 'none') or a tuple of ``count`` checked numbers."""
        if value is None or (isinstance(value, str) and value.strip().lower() in ("", "none")):
            return None
        try:
            if isinstance(value, str):
                items = [float(t) for t in value.replace(",", " ").split()]
            else:
                items = [float(t) for t in np.asarray(value, dtype=np.float64).ravel()]
        except (TypeError, ValueError):
            items = None
        if self.repeat:
            if items is None or not items or len(items) % self.count:
                self._fail(plugin, value, "must be a multiple of %d numbers" % self.count)
        elif items is None or len(items) != self.count:
            self._fail(plugin, value, "must be %d numbers" % self.count)
        each = Option(self.name, "int" if self.integer else "float", None, "", lo=self.lo,
                      hi=self.hi, lo_open=self.lo_open)
        try:
            return tuple(each.check(plugin, v) for v in items)
        except ParameterError:
            self._fail(plugin, value, "is out of range")

    def _fail(self, plugin, value, what):
        raise ParameterError("%s: parameter '%s' = %r %s; allowed: %s"
                             % (plugin, self.name, value, what, self.rule()))


def _num(x) -> str:
    if x is None:
        return ""
    return str(int(x)) if float(x).is_integer() else "%g" % x


def read_options(plugin: str, props, options, extra_allowed=()) -> dict:
    """``{name: value}`` of every option of the table ``options`` from
    ``props``, after rejecting names neither the table nor
    ``extra_allowed`` knows (one-line errors throughout)."""
    check_keys(plugin, props, [o.name for o in options] + list(extra_allowed))
    return {o.name: o.read(plugin, props) for o in options}


def options_table(options, width=42) -> str:
    """The reStructuredText table of ``options`` (name, default, allowed,
    meaning) for a plugin's docstring and the README."""
    rows = [(o.name, _default_text(o), o.rule(), o.doc) for o in options]
    heads = ("name", "default", "allowed", "meaning")
    widths = [max(len(heads[i]), *(len(r[i]) for r in rows)) for i in range(3)] + [width]
    rule = " ".join("=" * w for w in widths)
    out = [rule, " ".join(h.ljust(w) for h, w in zip(heads, widths)), rule]
    import textwrap
    for r in rows:
        lines = textwrap.wrap(r[3], width) or [""]
        out.append(" ".join(c.ljust(w) for c, w in zip(r[:3], widths[:3])) + " " + lines[0])
        for more in lines[1:]:
            out.append(" ".join(" " * w for w in widths[:3]) + " " + more)
    out.append(rule)
    return "\n".join(out)


def _default_text(o: Option) -> str:
    if o.kind == "bool":
        return "true" if o.default else "false"
    if o.kind == "rgb":
        d = o.default
        return _num(d[0]) if len(set(d)) == 1 else ", ".join(_num(v) for v in d)
    if o.default is None:
        return "None"
    if isinstance(o.default, (int, float)):
        return _num(o.default)
    return str(o.default)
