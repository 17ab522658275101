"""The paper's notation in LaTeX math: symbols, expressions, types, and equations broken into lines.

The spec's canonical text is LaTeX for a symbol but not for all of an expression: an operation
named ``motors_to_joints`` would set ``t`` and ``j`` as subscripts, ``x^i^{-1}`` is a double
superscript and ``??`` is no TeX. So symbols are written from their index positions
(``{}^{e}_{x}c_{1,1}^{i}``), names of operations and fields upright, and everything checked by
matplotlib's mathtext as well as meant for LaTeX (amsmath).
"""
from __future__ import annotations

import re

from . import document as doc

GREEK = {
    "α": "alpha", "β": "beta", "γ": "gamma", "δ": "delta", "ε": "varepsilon", "ζ": "zeta", "η": "eta",
    "θ": "theta", "ι": "iota", "κ": "kappa", "λ": "lambda", "μ": "mu", "ν": "nu", "ξ": "xi", "π": "pi",
    "ρ": "rho", "σ": "sigma", "τ": "tau", "φ": "phi", "χ": "chi", "ψ": "psi", "ω": "omega", "Γ": "Gamma",
    "Δ": "Delta", "Θ": "Theta", "Λ": "Lambda", "Ξ": "Xi", "Π": "Pi", "Σ": "Sigma", "Φ": "Phi", "Ψ": "Psi",
    "Ω": "Omega",
}

#: How each operator is written in equations and named on its dataflow block.
OPERATOR_TEX = {"*": r"\cdot", "/": "/", "+": "+", "-": "-", "??": r"\mathrm{??}",
                "and": r"\wedge", "or": r"\vee", "<": "<", "<=": r"\leq", ">": ">", ">=": r"\geq",
                "==": "=", "!=": r"\neq"}
INVERSE_TEX = r"(\cdot)^{-1}"
NEG_TEX = r"-(\cdot)"
#: ``period`` is the element's own period; ``none`` an absent value.
KEYWORD_TEX = {"none": r"\varnothing", "true": r"\mathrm{true}", "false": r"\mathrm{false}", "period": r"\Delta t",
               "now": r"t^{i}"}

_PRECEDENCE = {"or": -2, "and": -1, "<": 0, "<=": 0, ">": 0, ">=": 0, "==": 0, "!=": 0,
               "??": 1, "+": 2, "-": 2, "*": 3, "/": 3}
_WORD = re.compile(r"[A-Za-z][A-Za-z]+")


def escape_name(text: str) -> str:
    """An identifier set upright: ``motors_to_joints`` -> ``\\mathrm{motors\\_to\\_joints}``."""
    return r"\mathrm{" + text.replace("_", r"\_") + "}"


def _letter(main: str) -> str:
    if main in GREEK:
        return "\\" + GREEK[main]
    return main if len(main) == 1 else escape_name(main)


def _component(c: str) -> str:
    return escape_name(c) if _WORD.fullmatch(c) else c


def symbol_tex(s: doc.Sym, instant: str | None = None) -> str:
    r"""``^e_x c_{1,1}`` at ``i`` -> ``{}^{e}_{x}c_{1,1}^{i}``; ``hsv_low`` -> ``\mathrm{hsv\_low}``."""
    if not (s.ls or s.lb) and len(s.main) > 1 and s.main not in GREEK and \
            all(_WORD.fullmatch(c) for c in s.rb):  # a plain identifier, e.g. min_area
        out = escape_name("_".join((s.main,) + s.rb))
    else:
        out = ""
        if s.ls or s.lb:
            out = "{}"
            if s.ls:
                out += "^{" + ",".join(s.ls) + "}"
            if s.lb:
                out += "_{" + ",".join(s.lb) + "}"
        out += _letter(s.main)
        if s.rb:
            out += "_{" + ",".join(_component(c) for c in s.rb) + "}"
    sup = s.rs + ((instant,) if instant else ())
    if sup:
        out += "^{" + ",".join(sup) + "}"
    return out


def field_tex(memory: doc.Sym, field: doc.Sym, instant: str | None) -> str:
    return symbol_tex(memory, instant) + "." + symbol_tex(field)


def _needs_parens(e: doc.Expr) -> bool:
    return isinstance(e, (doc.Binary, doc.Neg, doc.Inverse)) or (isinstance(e, doc.Ref) and bool(e.instant)) or \
        (isinstance(e, doc.Number) and e.text.startswith("-")) or \
        (isinstance(e, doc.Field) and bool(e.field.rs))


def _juxtaposed(left: doc.Expr, right: doc.Expr) -> bool:
    """Compositions are written as the paper writes them, side by side; numbers get a dot."""
    return not (isinstance(left, doc.Number) or isinstance(right, doc.Number))


#: A piece of an expression's LaTeX and the nesting depth of the place before it where a line may
#: break: 0 between the operands of the outermost operator, 1 between the arguments of its calls, ...
Piece = tuple[str, int]


def pieces(e: doc.Expr, parent: int = 0) -> list[Piece]:
    """The LaTeX of an expression in pieces; ``"".join(t for t, _ in pieces(e))`` is all of it."""
    if isinstance(e, doc.Ref):
        return [(symbol_tex(e.sym, e.instant), 0)]
    if isinstance(e, doc.Field):
        if isinstance(e.obj, doc.Ref) and e.obj.role == "memory":
            return [(field_tex(e.obj.sym, e.field, e.obj.instant), 0)]
        obj = expr_tex(e.obj)  # a record field: ({}^{R}_{x}r_{1,1,1}^{i}).K needs no brackets
        obj = obj if isinstance(e.obj, (doc.Ref, doc.Field)) else "(" + obj + ")"
        return [(obj + "." + symbol_tex(e.field), 0)]
    if isinstance(e, doc.Number):
        return [(e.text, 0)]
    if isinstance(e, doc.String):
        return [(r"\mathtt{" + re.sub(r"[^A-Za-z0-9 ._:-]", "", e.value).replace("_", r"\_") + "}", 0)]
    if isinstance(e, doc.Keyword):
        return [(KEYWORD_TEX[e.name], 0)]
    if isinstance(e, doc.ListOf):
        return _bracketed("[", [pieces(i) for i in e.items], "]")
    if isinstance(e, doc.Call):  # as written (an operation written in the spec too)
        return _bracketed(escape_name(e.operation) + "(", [pieces(a) for a in e.args], ")")
    if isinstance(e, doc.Named):  # (inside an expansion, which formulas do not show)
        return [(symbol_tex(e.sym), 0)]
    if isinstance(e, doc.Literal):
        return _bracketed(type_tex(e.type) + "(", [pieces(a) for a in e.args], ")")
    if isinstance(e, doc.Inverse):
        inner = pieces(e.operand, 10)
        if _needs_parens(e.operand):
            return _wrap("(", inner, ")^{-1}")
        return _wrap("", inner, "^{-1}")
    if isinstance(e, doc.Neg):
        out = _wrap("-", pieces(e.operand, 5), "")
        return _wrap("(", out, ")") if parent > 4 else out
    if isinstance(e, doc.Conditional):  # the loosest: bracketed inside anything
        parts = [pieces(x) for x in (e.condition, e.then, e.otherwise)]
        out = _wrap(r"\mathbf{if}\ ", parts[0], "") + _wrap(r"\ \mathbf{then}\ ", parts[1], "") + \
            _wrap(r"\ \mathbf{else}\ ", parts[2], "")
        return _wrap("(", out, ")") if parent != 0 else out  # (0: a whole expression, an argument)
    if isinstance(e, doc.Binary):
        p = _PRECEDENCE[e.op]
        left, right = pieces(e.left, p), pieces(e.right, p + 1)
        if p == 0:  # comparisons do not chain, and a ?? compared reads better bracketed: (a ?? 0) <= b
            left, right = pieces(e.left, 2), pieces(e.right, 2)
        if e.op == "*" and _juxtaposed(e.left, e.right):
            op = r"\,"
        else:
            op = {"??": r"\ \mathrm{??}\ "}.get(e.op, " " + OPERATOR_TEX[e.op] + " ")
        out = left + [(op + right[0][0], 0)] + right[1:]
        return _wrap("(", out, ")") if p < parent else out
    raise TypeError(type(e).__name__)


def joined(ps: list[Piece]) -> str:
    return "".join(t for t, _ in ps)


def _wrap(opening: str, ps: list[Piece], closing: str) -> list[Piece]:
    ps = list(ps)
    ps[0] = (opening + ps[0][0], ps[0][1])
    ps[-1] = (ps[-1][0] + closing, ps[-1][1])
    return ps


def _bracketed(opening: str, items: list[list[Piece]], closing: str) -> list[Piece]:
    if not items:
        return [(opening + closing, 0)]
    out: list[Piece] = []
    for n, item in enumerate(items):
        item = [(t, d + 1) for t, d in item]
        item[0] = (item[0][0], 1)
        if n < len(items) - 1:
            item[-1] = (item[-1][0] + ", ", item[-1][1])
        out.extend(item)
    return _wrap(opening, out, closing)


def expr_tex(e: doc.Expr) -> str:
    return joined(pieces(e))


def target_tex(s: doc.Statement) -> str:
    if s.kind == "local":
        return symbol_tex(s.target)
    if s.kind == "memory" and s.field is not None:
        return field_tex(s.target, s.field, "i+1")
    return symbol_tex(s.target, "i+1")


_TYPE_TOKEN = re.compile(r'\s*(<-|"[^"]*"|\?[A-Za-z0-9_]*|[A-Za-z0-9]+(?:_(?:\{[^{}]*\}|[A-Za-z0-9\']+))*|.)')


def type_tex(text: str) -> str:
    r"""A checked type as text (``optional[T[E_c <- E_d']]``) in math: ``T[E_c \leftarrow E_{d'}]``."""
    out = []
    for m in _TYPE_TOKEN.finditer(text):
        tok = m.group(1)
        if tok == "<-":
            out.append(r" \leftarrow ")
        elif tok.startswith('"'):
            out.append(r"\mathtt{" + tok[1:-1].replace("_", r"\_") + "}")
        elif tok in "{}":
            out.append("\\" + tok)
        elif tok == ",":
            out.append(", ")
        elif tok == ":":
            out.append(" : ")
        elif tok[:1].isalnum():
            base, _, qual = tok.partition("_")
            if len(base) > 1 and not base.isdigit():
                out.append(escape_name(tok) + r"\ " if tok in ("record", "opaque") else escape_name(tok))
            else:
                out.append(base + ("_{" + qual.strip("{}") + "}" if qual else ""))
        else:
            out.append(tok)
    return "".join(out).strip()


def function_args(f: doc.Function, element: doc.Element) -> list[str]:
    """The arguments of ``{}^{c,e}f_{1,3}(\\ldots)`` as in eqs. 1-3: the memory and the input buffers
    it reads, at instant i, in the element's order (through the values of instant i+1 it reads from
    the function that writes them: what that one reads)."""
    read_inputs: set[str] = set()
    reads_memory = _reads(f, element, read_inputs, {f.sym.spec})
    args = [symbol_tex(element.memory, "i")] if reads_memory and element.memory is not None else []
    args += [symbol_tex(b.sym, "i") for b in element.inputs if b.sym.spec in read_inputs]
    return args


def _reads(f: doc.Function, element: doc.Element, inputs: set[str], seen: set[str]) -> bool:
    """Adds the input buffers ``f`` reads to ``inputs``; whether it reads the memory."""
    memory = False
    for s in f.statements:
        for node in doc.walk(s.value):
            if isinstance(node, doc.Ref) and node.role == "input":
                inputs.add(node.sym.spec)
            elif isinstance(node, doc.Ref) and node.instant == "i+1" and node.role in ("output", "memory"):
                for writer in _writers(f, element, node.role, node.sym.spec):
                    if writer.sym.spec not in seen:
                        seen.add(writer.sym.spec)
                        memory |= _reads(writer, element, inputs, seen)
            elif isinstance(node, doc.Ref) and node.role == "memory":
                memory = True
    return memory


def _writers(f: doc.Function, element: doc.Element, role: str, target: str) -> list[doc.Function]:
    """The functions run with ``f`` (of its index, in a control subsystem) that write ``target``."""
    index = f.sym.rb[1:] if element.sym.main == "c" else ()
    return [g for g in element.functions if g is not f and (g.sym.rb[1:] == index or element.sym.main != "c")
            and any(s.kind == role and s.target.spec == target for s in g.statements)]


def function_outputs(f: doc.Function, element: doc.Element) -> list[str]:
    written = [s for s in f.statements if s.kind != "local"]
    outs = [symbol_tex(s.target, "i+1") for s in written if s.kind == "output"]
    if any(s.kind == "memory" for s in written) and element.memory is not None:
        outs.append(symbol_tex(element.memory, "i+1"))
    return outs


def signature_tex(f: doc.Function, element: doc.Element) -> tuple[str, str]:
    """``({}^{e}_{y}c_{1,1}^{i+1}, {}^{c,e}f_{1,3}({}^{c}c_1^{i}, \\ldots))`` as left and right side."""
    outs = function_outputs(f, element)
    lhs = outs[0] if len(outs) == 1 else r"\left(" + ", ".join(outs) + r"\right)"
    return lhs, symbol_tex(f.sym) + "(" + ", ".join(function_args(f, element)) + ")"


def break_lines(ps: list[Piece], width, limit: float, offset: float = 0.0, indent: float = 10.0) -> list[str]:
    """Lines no wider than ``limit`` where possible (``width`` measures a TeX string; the first line
    starts ``offset`` in, the others ``offset + indent``), breaking at the outermost places first.
    A line's width is taken as the sum of its pieces' widths (each piece is set once)."""
    def fits(line: list[Piece], first: bool) -> bool:
        return sum(width(t) for t, _ in line) + offset + (0.0 if first else indent) <= limit

    def split(ps: list[Piece], first: bool) -> list[str]:
        if len(ps) == 1 or fits(ps, first):
            return [joined(ps).strip()]
        for level in sorted({d for _, d in ps[1:]}):
            units: list[list[Piece]] = []  # runs of pieces between the places to break at this level
            for p in ps:
                if units and p[1] > level:
                    units[-1].append(p)
                else:
                    units.append([p])
            groups: list[list[Piece]] = []
            current = units[0]
            for unit in units[1:]:
                if fits(current + unit, first and not groups):
                    current = current + unit
                else:
                    groups.append(current)
                    current = unit
            groups.append(current)
            if len(groups) > 1:
                return [line for k, g in enumerate(groups) for line in split(g, first and k == 0)]
        return [joined(ps).strip()]

    return split(ps, True)
