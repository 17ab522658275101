"""Indexed symbols in the paper's notation.

A symbol is a main letter (or name) with up to four index positions around it::

    ^{left sup}_{left sub} main_{right sub}^{right sup}      e.g.  ^{c,e}f_{1,2}   ^e_x c_{1,1}^{i+1}

The lexer matches a whole symbol as one token; :func:`parse_symbol` splits it. Greek letters may
be written ``\\Theta`` or ``Θ``; both give the same canonical symbol.
"""
from __future__ import annotations

import functools
import keyword
import re
from dataclasses import dataclass

GREEK = {
    "alpha": "α", "beta": "β", "gamma": "γ", "delta": "δ", "epsilon": "ε", "varepsilon": "ε",
    "zeta": "ζ", "eta": "η", "theta": "θ", "iota": "ι", "kappa": "κ", "lambda": "λ", "mu": "μ",
    "nu": "ν", "xi": "ξ", "pi": "π", "rho": "ρ", "sigma": "σ", "tau": "τ", "phi": "φ",
    "chi": "χ", "psi": "ψ", "omega": "ω", "Gamma": "Γ", "Delta": "Δ", "Theta": "Θ",
    "Lambda": "Λ", "Xi": "Ξ", "Pi": "Π", "Sigma": "Σ", "Phi": "Φ", "Psi": "Ψ", "Omega": "Ω",
}
GREEK_NAMES = {v: k for k, v in GREEK.items() if k != "varepsilon"}

def _part(name: str, single: str) -> str:
    return r"(?:\{(?P<" + name + r"b>[^{}\n]*)\}|(?P<" + name + r"s>" + single + r"))"



_SYMBOL_RE = re.compile(
    r"^(?:(?:\^" + _part("ls", "[A-Za-z0-9]") + r")?(?:_" + _part("lb", "[A-Za-z0-9]+") + r")?[ \t]*)?"
    r"(?P<main>\\[A-Za-z]+|[A-Za-z\u0370-\u03ff][A-Za-z0-9\u0370-\u03ff]*)"
    r"(?:_" + _part("rb", "[A-Za-z0-9'_]+") + r")?"
    r"(?:\^" + _part("rs", "[A-Za-z0-9]") + r")?$"
)
_IDENT_RE = re.compile(r"^[A-Za-z][A-Za-z0-9_]*$")


class SymbolError(ValueError):
    """A token that the lexer accepted as a symbol but whose parts are malformed."""


@dataclass(frozen=True)
class Symbol:
    """An indexed symbol. Index positions are tuples of comma-separated components."""

    main: str
    left_sup: tuple[str, ...] = ()
    left_sub: tuple[str, ...] = ()
    right_sub: tuple[str, ...] = ()
    right_sup: tuple[str, ...] = ()

    @property
    def is_plain(self) -> bool:
        """A plain identifier: no indices other than an identifier-like right subscript."""
        return not (self.left_sup or self.left_sub or self.right_sup)

    def without_right_sup(self) -> "Symbol":
        return Symbol(self.main, self.left_sup, self.left_sub, self.right_sub, ())

    def text(self) -> str:
        """Canonical source form, valid LaTeX in math mode up to the ``\\`` of Greek letters."""
        return self._text

    @functools.cached_property
    def _text(self) -> str:
        """text(), once per symbol: it is the key of every name lookup of the checker."""
        out = ""
        if self.left_sup:
            out += "^" + _group(self.left_sup)
        if self.left_sub:
            out += "_" + _group(self.left_sub)
        last_left = self.left_sub or self.left_sup
        if last_left and _group(last_left)[0] != "{":
            out += " "  # ^0_E T, not ^0_ET: keep the main letter apart from an unbraced index
        main = self.main
        if main in GREEK_NAMES:
            main = "\\" + GREEK_NAMES[main]
        out += main
        if self.right_sub:
            if len(self.right_sub) == 1 and re.fullmatch(r"[A-Za-z0-9'_]+", self.right_sub[0]) and \
                    (len(self.right_sub[0]) == 1 or not (self.left_sup or self.left_sub)):
                out += "_" + self.right_sub[0]
            else:
                out += "_{" + ",".join(self.right_sub) + "}"
        if self.right_sup:
            out += "^" + _group(self.right_sup)
        return out

    def python_name(self) -> str:
        """A Python identifier derived from the symbol, for generated code."""
        parts: list[str] = []
        main = GREEK_NAMES.get(self.main) or "".join(
            c if c.isascii() else GREEK_NAMES.get(c, f"u{ord(c):04x}") for c in self.main)
        for group in (self.left_sup, self.left_sub):
            parts.extend(python_part(x) for x in group)
        parts.append(main)
        parts.extend(python_part(x) for x in self.right_sub)
        name = "_".join(p for p in parts if p)
        name = name if name[:1].isalpha() else "s_" + name
        return name + "_" if keyword.iskeyword(name) else name  # `\lambda` is not `lambda`

    def __str__(self) -> str:
        return self.text()


def _group(items: tuple[str, ...]) -> str:
    if len(items) == 1 and len(items[0]) == 1:
        return items[0]
    return "{" + ",".join(items) + "}"


def python_part(component: str) -> str:
    """One index component as part of a Python identifier (``d'`` -> ``dprime``)."""
    return (component.replace("'", "prime").replace("+", "plus").replace("-", "minus")
            .replace(" ", ""))


def _components(braced: str | None, single: str | None) -> tuple[str, ...]:
    if braced is not None:
        parts = tuple(p.strip() for p in braced.split(","))
        for p in parts:
            if not re.fullmatch(r"[A-Za-z0-9'+\-]+", p):
                raise SymbolError(f"index component `{p}` is not a letter, a number or an instant like i+1"
                                  if p else "an index component is empty")
        return parts
    if single is not None:
        return (single,)
    return ()


@functools.lru_cache(maxsize=8192)
def parse_symbol(text: str) -> Symbol:
    """Split a SYMBOL token into its index positions (raises :class:`SymbolError`). Symbols are
    immutable: the same text, written again and again in a spec, is split once."""
    m = _SYMBOL_RE.match(text)
    if not m:
        raise SymbolError(f"{text!r} is not a symbol")
    main = m.group("main")
    if main.startswith("\\"):
        name = main[1:]
        if name not in GREEK:
            raise SymbolError(f"\\{name} is not a Greek letter: write e.g. \\Theta, \\lambda, \\omega")
        main = GREEK[name]
    return Symbol(
        main=main,
        left_sup=_components(m.group("lsb"), m.group("lss")),
        left_sub=_components(m.group("lbb"), m.group("lbs")),
        right_sub=_components(m.group("rbb"), m.group("rbs")),
        right_sup=_components(m.group("rsb"), m.group("rss")),
    )


def malformed_reason(text: str) -> str:
    """Why :func:`parse_symbol` refuses ``text`` (a hint for the diagnostic), or "" if it does not."""
    try:
        parse_symbol(text)
    except SymbolError as exc:
        return str(exc)
    return ""


def is_identifier(text: str) -> bool:
    return bool(_IDENT_RE.match(text))
