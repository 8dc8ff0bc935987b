"""The campaign spec (TOML or JSON): validated strictly, expanded into tasks, hashed.

Schema (docs/campaigns.md has the full table)::

    name = "irrt-budget"          # letters, digits, - and _ (names the results directory)
    kind = "plan"                 # plan | fly | fly-mavlink
    planner = "irrtoptacc"        # unless swept in [factors]
    repetitions = 20              # or seeds = [1, 2, ...] (explicit scenario seeds)
    seed = 1                      # base of the derived seeds
    time_limit_s = 60             # per task: the planner's solver calls (and flight caps)
    [scenario]                    # the generator's parameters (scenarios.ScenarioParams)
    mission = "line"
    [options]                     # planner options (OPTIONS), fixed for every task
    irrt_samples = 400
    [factors]                     # swept: each a non-empty list of levels (cartesian product)
    obstacle_density = [0.0, 0.1, 0.2, 0.3]
    irrt_samples = [100, 400, 1600]

A factor is ``planner``, a scenario parameter or a planner option. Every level is validated
as the task would use it, before any task runs; ``SpecError`` names the field
(``factors.planner[1]``, ``scenario.obstacle_density``). Seeds: repetition r gets
``derive_seed(seed, r)`` (or ``seeds[r]``), the same for every factor level, so levels and
planners are compared on the same missions (common random numbers).
"""

from __future__ import annotations

import hashlib
import itertools
import json
import tomllib
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from companion.planner import DISCRETE_PLANNERS, PLANNERS
from ecoswarm.campaign.scenarios import ScenarioParams
from ecoswarm.campaign.task import KINDS, Task

CAMPAIGN_PLANNERS: tuple[str, ...] = (*PLANNERS, "auto")
MAX_TASKS = 1_000_000


class SpecError(ValueError):
    """A spec that cannot run; ``field`` is the dotted path of the culprit."""

    def __init__(self, message: str, field: str) -> None:
        super().__init__(f"{field}: {message}")
        self.message, self.field = message, field


class Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, frozen=True)


class PlannerOptions(Strict):
    """Task options a campaign may set or sweep (None: the default). Where each goes:
    ``OPTIONS_TO_PLANNING`` into companion.planning Options, MissionSpec fields into the
    mission, the flight options to the fly runners."""

    irrt_samples: int | None = Field(None, ge=1, le=1_000_000,
                                     description="IRRT* budget in iterations (deterministic)")
    irrt_time_s: float | None = Field(None, gt=0.0, le=60.0,
                                      description="IRRT* wall budget (not deterministic)")
    irrt_margin_m: float | None = Field(None, ge=0.0, le=10.0)
    irrt_corridor_m: float | None = Field(None, gt=0.0, le=50.0, description="IRRTOPT* d")
    polygon_sides: int | None = Field(None, ge=3, le=64)
    optacc_substeps: int | None = Field(None, ge=0, le=64)
    mip_gap: float | None = Field(None, ge=0.0, le=1.0)
    allocation: Literal["per_segment", "uniform", "thesis", "energy"] | None = None
    corridor_m: float | None = Field(None, gt=0.0, le=100.0, description="minenergy corridor")
    waypoint_radius_m: float | None = Field(None, gt=0.0, le=50.0)
    time_budget_s: float | None = Field(None, gt=0.0, le=36_000.0)
    tracking_allowance_m: float | None = Field(None, ge=0.0, le=10.0)
    # read by the fly runners (ecoswarm.campaign.fly), not by the planners
    turbulence_m_s: float | None = Field(None, ge=0.0, le=10.0, description="SIM_WIND_TURB")
    sensor_noise: bool | None = Field(None, description="the SITL's seeded sensor noise")
    speedup: float | None = Field(None, gt=0.0, le=1000.0, description="fly-mavlink: "
                                                                        "simulated/wall")


OPTIONS_TO_PLANNING = {"irrt_samples": "irrt_iterations", "irrt_time_s": "irrt_time_s",
                       "irrt_margin_m": "irrt_margin_m", "irrt_corridor_m": "corridor_m",
                       "polygon_sides": "polygon_sides", "optacc_substeps": "optacc_substeps",
                       "mip_gap": "mip_gap"}
SCENARIO_FIELDS = tuple(ScenarioParams.model_fields)
OPTION_FIELDS = tuple(PlannerOptions.model_fields)
FACTOR_NAMES = ("planner", *SCENARIO_FIELDS, *OPTION_FIELDS)
Name = Annotated[str, Field(pattern=r"^[A-Za-z0-9][A-Za-z0-9_-]{0,63}$")]


class CampaignSpec(Strict):
    name: Name
    kind: Literal[KINDS]  # type: ignore[valid-type]
    planner: str | None = None
    repetitions: int | None = Field(None, ge=1, le=100_000)
    seeds: tuple[Annotated[int, Field(ge=1, lt=2 ** 31)], ...] | None = None
    seed: int = Field(1, ge=1, lt=2 ** 31)
    time_limit_s: float = Field(120.0, gt=0.0, le=86_400.0)
    scenario: dict[str, Any] = Field(default_factory=dict)
    options: dict[str, Any] = Field(default_factory=dict)
    factors: dict[str, list[Any]] = Field(default_factory=dict)

    @model_validator(mode="after")
    def _repetitions(self) -> CampaignSpec:
        if (self.repetitions is None) == (self.seeds is None):
            raise ValueError("give exactly one of repetitions and seeds")
        if self.seeds is not None and len(set(self.seeds)) != len(self.seeds):
            raise ValueError("seeds must be distinct")
        return self

    @property
    def seed_list(self) -> tuple[int, ...]:
        if self.seeds is not None:
            return self.seeds
        return tuple(derive_seed(self.seed, r) for r in range(self.repetitions or 0))

    @property
    def spec_hash(self) -> str:
        """sha256 of the canonical JSON of the validated spec (12 hex characters)."""
        text = json.dumps(self.model_dump(mode="json"), sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(text.encode()).hexdigest()[:12]

    @property
    def directory_name(self) -> str:
        return f"{self.name}-{self.spec_hash}"


def derive_seed(base: int, repetition: int) -> int:
    """Seed of repetition ``repetition`` (1 .. 2**31-1), a hash: nearby bases do not share."""
    digest = hashlib.sha256(f"ecoswarm-campaign:{base}:{repetition}".encode()).digest()
    return int.from_bytes(digest[:4], "big") % (2 ** 31 - 1) + 1


def _loc(loc: tuple) -> str:
    out = ""
    for part in loc:
        out += f"[{part}]" if isinstance(part, int) else (f".{part}" if out else str(part))
    return out


def _first_error(exc: ValidationError, prefix: str = "") -> SpecError:
    err = exc.errors()[0]
    where = _loc(tuple(err["loc"]))
    field = f"{prefix}.{where}" if prefix and where else (prefix or where or "spec")
    return SpecError(err["msg"].removeprefix("Value error, "), field)


def load_spec(path: Path) -> CampaignSpec:
    """Read and validate a spec file (``.toml`` or ``.json``). SpecError names the field."""
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise SpecError(f"cannot read {path}: {exc.strerror}", "spec") from exc
    try:
        doc = tomllib.loads(text) if path.suffix.lower() == ".toml" else json.loads(text)
    except (tomllib.TOMLDecodeError, json.JSONDecodeError) as exc:
        raise SpecError(f"not valid {path.suffix.lstrip('.').upper() or 'JSON'}: {exc}",
                        "spec") from exc
    return validate_spec(doc)


def validate_spec(doc: Any) -> CampaignSpec:
    """The validated spec of a parsed document; every factor level checked as it will run."""
    if not isinstance(doc, dict):
        raise SpecError("a campaign spec is a table (object)", "spec")
    try:
        spec = CampaignSpec(**doc)
    except ValidationError as exc:
        raise _first_error(exc) from None
    for name, levels in spec.factors.items():
        if name not in FACTOR_NAMES:
            raise SpecError(f"unknown factor; factors are planner, a scenario parameter "
                            f"({', '.join(SCENARIO_FIELDS)}) or a planner option "
                            f"({', '.join(OPTION_FIELDS)})", f"factors.{name}")
        if not levels:
            raise SpecError("a factor needs at least one level", f"factors.{name}")
        if name in spec.scenario or name in spec.options or (name == "planner" and
                                                             spec.planner is not None):
            raise SpecError("set both fixed and as a factor", f"factors.{name}")
    _check_scenario(spec.scenario, "scenario")
    _check_options(spec.options, "options")
    if spec.planner is None and "planner" not in spec.factors:
        raise SpecError("give a planner, or sweep it in [factors]", "planner")
    if spec.planner is not None:
        _check_planner(spec, spec.planner, "planner")
    for name, levels in spec.factors.items():
        if len(levels) != len({json.dumps(v, sort_keys=True) for v in levels}):
            raise SpecError("levels must be distinct", f"factors.{name}")
        for i, level in enumerate(levels):
            field = f"factors.{name}[{i}]"
            if name == "planner":
                _check_planner(spec, level, field)
            elif name in SCENARIO_FIELDS:
                _check_scenario({**spec.scenario, name: level}, "scenario", field)
            else:
                _check_options({**spec.options, name: level}, "options", field)
    n = n_tasks(spec)
    if n > MAX_TASKS:
        raise SpecError(f"{n} tasks is more than {MAX_TASKS}", "factors")
    _check_combinations(spec)
    return spec


def _check_planner(spec: CampaignSpec, planner: Any, field: str) -> None:
    if planner not in CAMPAIGN_PLANNERS:
        raise SpecError(f"unknown planner {planner!r}; one of {', '.join(CAMPAIGN_PLANNERS)}",
                        field)
    if planner == "auto" and spec.kind == "plan":
        raise SpecError("auto is ArduCopter's AUTO, flown not planned: use kind fly", field)


def _check_scenario(params: dict, prefix: str, field: str | None = None) -> None:
    try:
        ScenarioParams(**params)
    except ValidationError as exc:
        err = _first_error(exc, prefix)
        raise SpecError(err.message, field or err.field) from None


def _check_options(options: dict, prefix: str, field: str | None = None) -> None:
    try:
        PlannerOptions(**options)
    except ValidationError as exc:
        err = _first_error(exc, prefix)
        raise SpecError(err.message, field or err.field) from None


def _check_combinations(spec: CampaignSpec) -> None:
    """OPT*/IRRTOPT* plan start to goal: their tasks need ``mission = "line"``."""
    planners = spec.factors.get("planner", [spec.planner])
    missions = spec.factors.get("mission", [spec.scenario.get("mission", "polygon")])
    if any(p in DISCRETE_PLANNERS for p in planners) and any(m != "line" for m in missions):
        where = "factors.mission" if "mission" in spec.factors else "scenario.mission"
        raise SpecError("the OPT*/IRRTOPT* planners plan start to goal: mission must be "
                        "\"line\" for them", where)


def n_tasks(spec: CampaignSpec) -> int:
    n = len(spec.seed_list)
    for levels in spec.factors.values():
        n *= len(levels)
    return n


def expand(spec: CampaignSpec) -> list[Task]:
    """Every task: the cartesian product of the factor levels × the seeds (repetitions)."""
    names = list(spec.factors)
    tasks = []
    for combo in itertools.product(*(spec.factors[n] for n in names)):
        level = dict(zip(names, combo, strict=True))
        planner = level.get("planner", spec.planner)
        scenario = ScenarioParams(**{**spec.scenario, **{k: v for k, v in level.items()
                                                         if k in SCENARIO_FIELDS}})
        options = {**spec.options, **{k: v for k, v in level.items() if k in OPTION_FIELDS}}
        options = PlannerOptions(**options).model_dump(exclude_none=True)
        for r, seed in enumerate(spec.seed_list):
            tasks.append(Task(spec.spec_hash, spec.kind, str(planner), seed, r,
                              scenario.model_dump(mode="json"), options, spec.time_limit_s))
    return tasks


def factor_columns(spec: CampaignSpec) -> list[str]:
    """The swept factor names (the report's grouping columns)."""
    return list(spec.factors)
