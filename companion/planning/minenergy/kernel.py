"""The energy of one speed-NLP interval as a compiled CasADi function (with its derivatives).

    c(b₀, b₁; p) = P(V, a) · dt   (J),   p = (Δs, t (3), κ (3), w (3))      see ``speed.py``
    dt = 2 Δs / (√(b₀+ε) + √(b₁+ε)),  a = (b₁ − b₀)/(2Δs) t + ½(b₀ + b₁) κ,  V = (Δs/dt) t − w

The power law (``power.casadi_power``, Glauert inflow by Newton steps inside a drag fixed point)
costs ~10 k operations for its Hessian; CasADi's virtual machine needs ~120 µs per interval for
it, compiled C ~10 µs. So ``interval_energy`` generates C for c, its gradient in b and its
Hessian in b (the parameter blocks declared structurally zero: IPOPT never differentiates the
parameters), compiles it once per machine with the system C compiler into the user cache
(``$XDG_CACHE_HOME/ecoswarm``, named by a hash of the airframe constants and this code) and
loads it with ``casadi.external``, which finds ``jac_…`` and ``jac_jac_…`` by name. Generated C
and the compiler's output stay in a temporary directory inside the cache (the compiler runs
there), never in the working directory. Without a compiler, or when compiling fails or takes
more than ``COMPILE_TIMEOUT_S``, it falls back to the same function uncompiled (correct, ~10×
slower) and leaves a ``.failed`` marker so later processes do not retry.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import tempfile
from functools import lru_cache
from pathlib import Path

from companion.planning.minenergy.power import PowerModel, casadi_power

NAME = "minenergy_interval"
EPS_B = 1e-4  # m²/s² under the square roots (finite derivatives at rest)
VERSION = "1"  # bump when the expression changes: the cache key
COMPILE_TIMEOUT_S = 60.0  # then the uncompiled fallback, not retried (a ``.failed`` marker)


def _functions(model: PowerModel):
    import casadi as ca

    power = casadi_power(model)
    x, p = ca.SX.sym("x", 2), ca.SX.sym("p", 10)
    b0, b1, ds = x[0], x[1], p[0]
    tan, kap, wind = p[1:4], p[4:7], p[7:10]
    dt = 2.0 * ds / (ca.sqrt(b0 + EPS_B) + ca.sqrt(b1 + EPS_B))
    acc = (b1 - b0) / (2.0 * ds) * tan + 0.5 * (b0 + b1) * kap
    vel = (ds / dt) * tan - wind
    c = power(vel, acc) * dt
    f = ca.Function(NAME, [x, p], [c])
    out = ca.SX.sym("out", 1)
    grad = ca.jacobian(c, x)
    jac = ca.Function(f"jac_{NAME}", [x, p, out], [grad, ca.SX(1, 10)],
                      ["i0", "i1", "out_o0"], ["jac_o0_i0", "jac_o0_i1"])
    hess = ca.jacobian(grad.T, x)
    gx, gp = ca.SX.sym("g_x", 1, 2), ca.SX.sym("g_p", 1, 10)
    jac_jac = ca.Function(
        f"jac_jac_{NAME}", [x, p, out, gx, gp],
        [hess, ca.SX(2, 10), ca.SX(2, 1), ca.SX(10, 2), ca.SX(10, 10), ca.SX(10, 1)],
        ["i0", "i1", "out_o0", "out_jac_o0_i0", "out_jac_o0_i1"],
        ["jac_jac_o0_i0_i0", "jac_jac_o0_i0_i1", "jac_jac_o0_i0_out_o0", "jac_jac_o0_i1_i0",
         "jac_jac_o0_i1_i1", "jac_jac_o0_i1_out_o0"])
    return f, jac, jac_jac


def _cache_dir() -> Path:
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "ecoswarm"


def _key(model: PowerModel) -> str:
    import casadi as ca

    text = f"{VERSION}|{ca.__version__}|{model!r}|{Path(__file__).read_text(encoding='utf-8')}"
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def _compile(model: PowerModel, target: Path) -> None:
    import casadi as ca

    target.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=target.parent) as tmp:
        gen = ca.CodeGenerator(f"{NAME}.c")
        for fn in _functions(model):
            gen.add(fn)
        gen.generate(tmp + os.sep)
        lib = Path(tmp) / f"{NAME}.so"
        # cwd = the temporary directory: nothing lands in the caller's working directory
        subprocess.run(["cc", "-O1", "-fPIC", "-shared", f"{NAME}.c", "-o", str(lib)],
                       check=True, capture_output=True, timeout=COMPILE_TIMEOUT_S, cwd=tmp)
        os.replace(lib, target)  # atomic: concurrent processes see a whole library or none


@lru_cache(maxsize=4)
def interval_energy(model: PowerModel):
    """CasADi Function c(x (2), p (10)) → J of the module docstring, compiled when possible."""
    import casadi as ca

    if shutil.which("cc") is None:
        return _functions(model)[0]
    target = _cache_dir() / f"{NAME}_{_key(model)}.so"
    failed = target.with_suffix(".failed")
    try:
        if not target.exists() and not failed.exists():
            _compile(model, target)
        return ca.external(NAME, str(target))
    except (OSError, subprocess.SubprocessError, RuntimeError):
        try:  # do not pay a failing or too slow compile again in every process
            failed.parent.mkdir(parents=True, exist_ok=True)
            failed.touch()
        except OSError:
            pass
        return _functions(model)[0]
