"""C printer: IR instructions to C99 statements, in double or float.

One C operation per IR operation, so that the counts of `ir.Program.ops` are
what the compiled step executes (an instrumented build checks it). Float code
is float all the way: `sinf`/`cosf`/`fabsf`..., `f`-suffixed literals.
"""
from __future__ import annotations

import numpy as np

from .ir import Instr, Operand, Program

_CALLS = {"sqrt": "sqrt", "sin": "sin", "cos": "cos", "tan": "tan", "exp": "exp", "log": "log", "pow": "pow",
          "atan2": "atan2", "atan": "atan", "fabs": "fabs", "fmin": "fmin", "fmax": "fmax"}
_INFIX = {"add": "+", "sub": "-", "mul": "*", "div": "/"}
_CMP = {"lt": "<", "le": "<=", "eq": "==", "ne": "!="}


def literal(value: float, scalar: str) -> str:
    """A C literal of the scalar type: shortest round-trip digits, `f` suffix for float, negatives parenthesised."""
    if scalar == "float":
        text = str(np.float32(value))  # numpy prints a float32 with the fewest digits that round-trip
    else:
        text = repr(float(value))
    if text in ("inf", "-inf", "nan"):
        raise ValueError(f"printer: constant {value!r} has no C literal")
    if "e" not in text and "." not in text:
        text += ".0"
    if scalar == "float":
        text += "f"
    return f"({text})" if text.startswith("-") else text


class Printer:
    """Prints one Program; `names` maps each input (and output) vector to its C spelling."""

    def __init__(self, scalar: str, real: str, names: dict[str, str]) -> None:
        if scalar not in ("double", "float"):
            raise ValueError(f"printer: scalar = {scalar!r}: expected 'double' or 'float'")
        self.scalar, self.real, self.names = scalar, real, names
        self.suffix = "f" if scalar == "float" else ""

    def operand(self, o: Operand) -> str:
        if o.kind == "t":
            return f"t{o.ref}"
        if o.kind == "in":
            return f"{self.names[o.ref]}[{o.index}]"
        return literal(o.ref, self.scalar)

    def expression(self, ins: Instr) -> str:
        a = [self.operand(x) for x in ins.args]
        op = ins.op
        if op in _INFIX:
            return f"{a[0]} {_INFIX[op]} {a[1]}"
        if op == "neg":
            return f"-{a[0]}"
        if op == "twice":
            return f"{a[0]} + {a[0]}"
        if op == "sq":
            return f"{a[0]} * {a[0]}"
        if op == "inv":
            return f"{literal(1.0, self.scalar)} / {a[0]}"
        if op in _CALLS:
            return f"{_CALLS[op]}{self.suffix}({', '.join(a)})"
        if op in _CMP:
            return f"({self.real})({a[0]} {_CMP[op]} {a[1]})"
        if op == "sign":
            return f"({self.real})(({a[0]} > {literal(0.0, self.scalar)}) - ({a[0]} < {literal(0.0, self.scalar)}))"
        if op == "not":
            return f"({self.real})({a[0]} == {literal(0.0, self.scalar)})"
        if op == "if_else_zero":
            return f"({a[0]} != {literal(0.0, self.scalar)} ? {a[1]} : {literal(0.0, self.scalar)})"
        raise NotImplementedError(f"printer: no C form for {op}")

    def body(self, program: Program) -> list[str]:
        return [f"const {self.real} t{ins.out} = {self.expression(ins)};" for ins in program.body]

    def writes(self, program: Program, targets: dict[str, str]) -> list[str]:
        """Assignments of the outputs; `targets` maps each output vector to its C spelling."""
        return [f"{targets[n]}[{i}] = {self.operand(o)};" for n, i, o in program.writes]
