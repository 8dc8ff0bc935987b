"""Report section "Signing end to end": the signing scenario's table and the cost of signing.

Runs ecoswarm.reliability.signing_scenario (two keyed SITL vehicles, companion, GCS and a
foreign process attacking every hop) and times, in this process, packing a COMMAND_LONG
unsigned and signed and verifying a signed one (µs per frame, median and p95 of batches).
Goals: every legit command works, every foreign frame is rejected and counted at the hop it
was sent to, nothing happens that the vehicle was not told.
"""

from __future__ import annotations

import statistics
import tempfile
import time
from pathlib import Path

from ecoswarm.reliability import Section
from ecoswarm.reliability.signing_scenario import (
    ScenarioResult,
    arm_msg,
    encoder,
    run_scenario,
)
from ecoswarm_common.signing import SignatureChecker, is_signed, refresh_timestamp

BATCH = 200  # frames per timed batch


def _batches_us(fn, batches: int) -> list[float]:  # noqa: ANN001 - a no-argument callable
    """µs per call, one figure per batch of BATCH calls."""
    out = []
    for _ in range(batches):
        t0 = time.perf_counter()
        for _ in range(BATCH):
            fn()
        out.append((time.perf_counter() - t0) * 1e6 / BATCH)
    return out


def signing_cost_us(batches: int) -> dict[str, list[float]]:
    """Per-frame cost of pack (unsigned, signed) and of verification with the replay rule."""
    key = bytes(range(32))
    plain, signed = encoder(255, 190, None), encoder(255, 190, key)
    msg = arm_msg(1)

    def pack_signed() -> bytes:
        refresh_timestamp(signed)
        return msg.pack(signed)

    frames = [bytes(pack_signed()) for _ in range(batches * BATCH)]
    checker = SignatureChecker(key)
    it = iter(frames)
    return {
        "pack unsigned": _batches_us(lambda: msg.pack(plain), batches),
        "pack + sign": _batches_us(pack_signed, batches),
        "verify (signature + replay rule)": _batches_us(
            lambda: checker.accept((f := next(it)), 76, is_signed(f)), batches),
    }


def _p95(xs: list[float]) -> float:
    return sorted(xs)[min(len(xs) - 1, int(round(0.95 * (len(xs) - 1))))]


def render(result: ScenarioResult, cost: dict[str, list[float]]) -> tuple[str, bool, dict]:
    legit_ok = sum(result.legit.values())
    sent = sum(a.sent for a in result.attacks)
    rejected = sum(min(a.rejected, a.sent) for a in result.attacks)
    effects = [a for a in result.attacks if a.effect]
    missed = [a for a in result.attacks if a.rejected < a.sent]
    false_rejects = sum(result.baseline_rejected.values())
    goals = (legit_ok == len(result.legit) and not effects and not missed and result.safe
             and false_rejects == 0)
    lines = ["Two SITL vehicles (sysid 1 flying in GUIDED at 5 m, sysid 2 disarmed), companion "
             "and GCS, one key per vehicle from one key store. A foreign pymavlink process "
             "(sysid 250, or claiming sysid 1) sends each frame to one hop; replays are "
             "genuine signed frames captured on the wire between companion and GCS (the tap "
             "of a fault-free FaultProxy).", "",
             "| legit command (GCS REST API) | result |", "|---|---|"]
    lines += [f"| {k} | {'ok' if v else '**FAILED**'} |" for k, v in result.legit.items()]
    lines += ["", "Legit frames rejected before the attacks (goal 0): " + ", ".join(
        f"{hop} {n}" for hop, n in result.baseline_rejected.items()) + "."]
    lines += ["", "| hop | attack | frames sent | rejected (hop's counter) | effect |",
              "|---|---|---:|---:|---|"]
    for a in result.attacks:
        lines.append(f"| {a.hop} | {a.attack} | {a.sent} | {a.rejected} | "
                     f"{'**YES**' if a.effect else 'none'} |")
    lines += ["", f"Foreign frames rejected: {rejected} of {sent} "
              f"({100.0 * rejected / max(sent, 1):.1f} %); attacks with an effect: "
              f"{len(effects)}; vehicles safe at the end: {'yes' if result.safe else '**NO**'}.",
              "", "| per frame (COMMAND_LONG) | median µs | p95 µs |", "|---|---:|---:|"]
    for name, xs in cost.items():
        lines.append(f"| {name} | {statistics.median(xs):.1f} | {_p95(xs):.1f} |")
    if not goals:
        misses = [f"{a.hop}/{a.attack}: {a.rejected} of {a.sent} rejected" for a in missed]
        misses += [f"{a.hop}/{a.attack} had an effect" for a in effects]
        if legit_ok < len(result.legit):
            misses.append(f"{len(result.legit) - legit_ok} legit command(s) failed")
        if false_rejects:
            misses.append(f"{false_rejects} legit frame(s) rejected")
        if not result.safe:
            misses.append("a vehicle is not where it was left")
        lines += ["", "**Goal missed:** " + "; ".join(misses)]
    if result.notes:
        lines += ["", "Notes: " + "; ".join(result.notes)]
    figures = {
        "legit_success_pct": round(100.0 * legit_ok / max(len(result.legit), 1), 1),
        "foreign_frames_sent": sent, "foreign_frames_rejected": rejected,
        "attacks_with_effect": len(effects), "legit_frames_rejected": false_rejects,
        "sign_us_median": round(statistics.median(cost["pack + sign"])
                                - statistics.median(cost["pack unsigned"]), 2),
        "verify_us_median": round(statistics.median(
            cost["verify (signature + replay rule)"]), 2),
    }
    return "\n".join(lines) + "\n", goals, figures


def run(quick: bool) -> Section:
    with tempfile.TemporaryDirectory(prefix="ecoswarm-signing-") as tmp:
        result = run_scenario(Path(tmp), speedup=5.0, copies=5 if quick else 25)
    cost = signing_cost_us(20 if quick else 200)
    markdown, goals, figures = render(result, cost)
    return Section("Signing end to end", markdown, goals, figures)
