"""Logic blocks: switch, relational operator, logical operator."""
from __future__ import annotations

import numpy as np

from blocksim.block import Block, In, Out, Param, WidthError
from blocksim.registry import register

#: Switch criteria; the packed code is the index in this tuple.
SWITCH_CRITERIA = ("u2>=threshold", "u2>threshold", "u2!=0")
#: Relational operators; the packed code is the index in this tuple.
RELATIONAL_OPERATORS = ("==", "!=", "<", "<=", ">", ">=")
#: Logical operators; the packed code is the index in this tuple.
LOGIC_OPERATORS = ("AND", "OR", "NAND", "NOR", "XOR", "NOT")


@register
class Switch(Block):
    """Pass the first or the third input depending on the control input (Simulink's Switch).

    Equations: y_i = u1_i if c(control_i) else u3_i, with c one of
    control >= threshold, control > threshold, control != 0 (NaN fails every criterion but != 0).
    """

    type_name = "logic.Switch"
    params = {"criterion": Param("choice", "u2>=threshold", choices=SWITCH_CRITERIA, structural=True,
                                 doc="test applied to the control input"),
              "threshold": Param("float", 0.0, doc="threshold of the criterion")}
    inputs = {
        "u1": In(doc="passed when the criterion holds"),
        "control": In(doc="width 1 or n: the control signal, 'u2' in the criterion (scalar: one decision for "
                           "every element)"),
        "u3": In(width="u1", doc="passed when the criterion fails"),
    }
    outputs = {"y": Out(width="u1", doc="the selected input")}

    def configure(self, in_widths):
        super().configure(in_widths)
        n = in_widths.get("u1")
        if n is None:
            n = in_widths.get("u3")
        c = in_widths.get("control")
        if n is not None and c is not None and c not in (1, n):
            raise WidthError("control", f"input 'control' must have width 1 or {n} (the width of 'u1'), got {c}")
        return {"y": n}

    def pack(self):
        return np.array([float(SWITCH_CRITERIA.index(self.values["criterion"])), self.values["threshold"]])

    @staticmethod
    def output(t, x, z, u, p, y):
        n = y.size
        nc = u.size - 2 * n
        code = p[0]
        thr = p[1]
        for i in range(n):
            c = u[n + i] if nc == n else u[n]
            if code == 0.0:
                ok = c >= thr
            elif code == 1.0:
                ok = c > thr
            else:
                ok = c != 0.0
            if ok:
                y[i] = u[i]
            else:
                y[i] = u[n + nc + i]


@register
class Relational(Block):
    """Compare two inputs elementwise; 1.0 where the relation holds, 0.0 elsewhere.

    Equations: y_i = 1 if u1_i ⊙ u2_i else 0, ⊙ one of ==, !=, <, <=, >, >= (IEEE: a NaN operand
    makes every relation false except !=).
    """

    type_name = "logic.Relational"
    params = {"operator": Param("choice", "==", choices=RELATIONAL_OPERATORS, structural=True, doc="the relation")}
    inputs = {"u1": In(doc="left operand"), "u2": In(doc="width 1 or n: right operand (a scalar is compared with every element)")}
    outputs = {"y": Out(width="u1", doc="1.0 or 0.0 per element")}

    def configure(self, in_widths):
        n = in_widths.get("u1")
        m = in_widths.get("u2")
        if n is not None and m is not None and m not in (1, n):
            raise WidthError("u2", f"input 'u2' must have width 1 or {n} (the width of 'u1'), got {m}")
        return {"y": n}

    def pack(self):
        return np.array([float(RELATIONAL_OPERATORS.index(self.values["operator"]))])

    @staticmethod
    def output(t, x, z, u, p, y):
        n = y.size
        m = u.size - n
        code = p[0]
        for i in range(n):
            a = u[i]
            b = u[n + i] if m == n else u[n]
            if code == 0.0:
                ok = a == b
            elif code == 1.0:
                ok = a != b
            elif code == 2.0:
                ok = a < b
            elif code == 3.0:
                ok = a <= b
            elif code == 4.0:
                ok = a > b
            else:
                ok = a >= b
            y[i] = 1.0 if ok else 0.0


@register
class Logic(Block):
    """Logical operator over inputs (Simulink's Logical Operator); nonzero is true.

    Equations: with k_i the number of true inputs at element i (a NaN counts as true):
    AND: k_i = N; OR: k_i >= 1; NAND: not AND; NOR: not OR; XOR: k_i odd;
    NOT: y_i = 1 if u1_i == 0. With one input and an operator other than NOT, the operator
    is applied across the elements of u1 and y is a scalar (as Simulink does).
    NOT always has exactly one input port; ``n_inputs`` is ignored for it.
    """

    type_name = "logic.Logic"
    params = {"operator": Param("choice", "AND", choices=LOGIC_OPERATORS, structural=True, doc="the logical operator"),
              "n_inputs": Param("int", 2, min=1, structural=True, doc="number of input ports (not for NOT)")}
    outputs = {"y": Out(width="u1", doc="1.0 or 0.0")}

    def _n_ports(self):
        return 1 if self.values["operator"] == "NOT" else self.values["n_inputs"]

    def input_ports(self):
        return {f"u{j + 1}": In(width="u1", doc=f"operand {j + 1} of {self._n_ports()} (``n_inputs``; NOT: one)")
                for j in range(self._n_ports())}

    def configure(self, in_widths):
        out = super().configure(in_widths)
        if self._n_ports() == 1 and self.values["operator"] != "NOT":
            return {"y": 1}
        w = None
        for name in self.input_ports():
            if in_widths.get(name) is not None:
                w = in_widths[name]
                break
        out["y"] = w
        return out

    def pack(self):
        return np.array([float(LOGIC_OPERATORS.index(self.values["operator"]))])

    @staticmethod
    def output(t, x, z, u, p, y):
        n = y.size
        g = u.size // n  # values combined into each output element
        code = p[0]
        for i in range(n):
            k = 0
            for j in range(g):
                if u[j * n + i] != 0.0:
                    k += 1
            if code == 0.0:
                ok = k == g
            elif code == 1.0:
                ok = k >= 1
            elif code == 2.0:
                ok = k != g
            elif code == 3.0:
                ok = k == 0
            elif code == 4.0:
                ok = (k % 2) == 1
            else:
                ok = k == 0
            y[i] = 1.0 if ok else 0.0
