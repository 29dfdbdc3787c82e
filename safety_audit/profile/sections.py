"""The parser of each section of a profile, one function a section, list item or value.

Each section function raises a `NodeError` where it cannot go on (the section is not a mapping),
and otherwise records a bad value in the sink and goes on with the next key or item, so that
one run finds every error. A spec whose own values are bad is left out of the result; the
names a document declares are kept apart (`_declared`), so that a reference to a declared but
invalid item is not reported a second time.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from itertools import pairwise
from pathlib import Path
from typing import Literal, ParamSpec, TypeVar, cast

from safety_audit.domains import (
    Availability,
    Extent,
    FaultSource,
    Occurrence,
    Severity,
    coerce,
)
from safety_audit.errors import ScoringError
from safety_audit.profile.overrides import pin_parameters
from safety_audit.profile.spec import (
    DERIVED_COLUMNS,
    MONITOR_RULES,
    OPTIONAL_ROLES,
    SIGNAL_ROLES,
    SIGNED_PARAMS,
    SKILL_PARAM_KEYS,
    DetectorParams,
    ModelParams,
    MonitorSpec,
    PrimitiveSpec,
    Profile,
    ProfileIssue,
    ReconfigPolicy,
    ResourceSpec,
    SignalSpec,
    SkillSpec,
    SupervisorParams,
    TaskSpec,
    ThresholdMode,
    TimeoutScope,
    UnknownPolicy,
)
from safety_audit.profile.yamlio import (
    Node,
    NodeError,
    shorten,
)


def parse_document(
    doc: object, source: str, sha256: str, overrides: Mapping[str, object]
) -> tuple[Profile | None, list[ProfileIssue]]:
    """Validate a profile document, every section, and find every issue in one reading.

    Args:
        doc: The document as `safety_audit.profile.yamlio.load_yaml` gave it, overrides applied.
        source: Where it came from, with its overrides (the profile's ``source``).
        sha256: The SHA-256 of its text with its overrides (the profile's ``sha256``).
        overrides: The overrides applied, whose skill parameters are pinned.

    Returns:
        The profile (None when there is an error), and every issue in document order.
    """
    sink: list[ProfileIssue] = []
    root = Node(doc, "", source, document="the profile", sink=sink)
    top = _collect(
        sink,
        root.mapping,
        required=("name", "signals", "tasks", "skills"),
        optional=("description", "supervisor", "model", "detectors", "resources", "types"),
        abort_on_missing=False,
    )
    if top is None:
        return None, sink
    resources = _collect(sink, _resources, top["resources"]) if "resources" in top else {}
    declared_resources = _declared(top.get("resources"))
    skills = (
        _collect(sink, _skills, top["skills"], resources or {}, declared_resources)
        if "skills" in top
        else None
    )
    signals = _collect(sink, _signals, top["signals"]) if "signals" in top else None
    declared_skills = _declared(top.get("skills"))
    tasks = _collect(sink, _tasks, top["tasks"], declared_skills) if "tasks" in top else None
    if skills is not None:
        _cross_check(skills, signals, _declared(top.get("signals")), top.get("skills"), sink)
    supervisor = _collect(sink, _supervisor, top.get("supervisor"))
    model = _collect(sink, _model, top.get("model"))
    detectors = _collect(sink, _detectors, top.get("detectors"), declared_skills)
    name = _collect(sink, top["name"].string) if "name" in top else None
    description = _collect(sink, top["description"].string) if "description" in top else ""
    types = _collect(sink, _types, top["types"]) if "types" in top else ()
    if supervisor is not None and tasks is not None:
        sink.extend(_threshold_notes(supervisor, tasks))
    if any(i.severity == "error" for i in sink):
        return None, sink
    if overrides and skills is not None:
        pin_parameters(skills, doc, overrides)
    profile = Profile(
        name=_known(name),
        description=_known(description),
        signals=_known(signals),
        tasks=_known(tasks),
        skills=_known(skills),
        supervisor=_known(supervisor),
        model=_known(model),
        detectors=_known(detectors),
        sha256=sha256,
        source=source,
        resources=resources or {},
        types=_known(types),
    )
    return profile, sink


_MAX_TYPE_PATHS = 64


def _types(node: Node) -> tuple[Path, ...]:
    """``types:``: a list of folders or files of message definitions (as written)."""
    items = node.items()
    if len(items) > _MAX_TYPE_PATHS:
        raise node.error(f"at most {_MAX_TYPE_PATHS} paths, got {len(items)}")
    return tuple(Path(item.string()) for item in items)


def _named(node: Node, parse: Callable[[str, Node], _T | None]) -> dict[str, _T]:
    """Each entry of a mapping whose keys the document names, parsed; a bad one is left out."""
    out: dict[str, _T] = {}
    for name, sub in node.free_mapping().items():
        spec = _collect(node.sink, parse, name, sub)
        if spec is not None:
            out[name] = spec
    return out


def _signals(node: Node) -> dict[str, SignalSpec]:
    return _named(node, _signal)


def _signal(name: str, sub: Node) -> SignalSpec | None:
    mark = len(sub.sink)
    keys = sub.mapping(
        required=("topic", "type", "fields"),
        optional=("period_s", "required", "stamp"),
    )
    topic = _collect(sub.sink, keys["topic"].string)
    msgtype = _collect(sub.sink, keys["type"].string)
    fields = _collect(sub.sink, _fields, keys["fields"])
    period_s = (
        _collect(sub.sink, keys["period_s"].number, positive=True) if "period_s" in keys else None
    )
    required = _collect(sub.sink, keys["required"].boolean) if "required" in keys else True
    stamp = _collect(sub.sink, keys["stamp"].choice, "log", "header") if "stamp" in keys else "log"
    if len(sub.sink) > mark or topic is None or msgtype is None or fields is None:
        return None
    return SignalSpec(
        name=name,
        topic=topic,
        msgtype=msgtype,
        fields=fields,
        period_s=period_s,
        required=bool(required),
        stamp=cast(Literal["log", "header"], stamp),
    )


def _fields(node: Node) -> dict[str, str]:
    mark = len(node.sink)
    fields: dict[str, str] = {}
    for col, path in node.free_mapping().items():
        value = _collect(node.sink, path.string)
        if value is not None:
            fields[col] = value
    if not node.value:
        raise node.fail("a mapping of at least one column to a field path")
    if len(node.sink) > mark:
        raise NodeError([])
    return fields


_D = TypeVar("_D", Severity, Extent, Occurrence, Availability)


def _domain(node: Node, enum: type[_D]) -> _D:
    value = node.value
    if not isinstance(value, enum) and (
        isinstance(value, bool) or not isinstance(value, int) or abs(value) > 1000
    ):
        raise node.fail("one of " + ", ".join(str(int(m)) for m in enum))
    try:
        return coerce(enum, node.value, node.path)
    except ScoringError as err:
        raise NodeError([ProfileIssue(node.path, str(err))]) from None


def _resources(node: Node) -> dict[str, ResourceSpec]:
    return _named(node, _resource)


def _resource(name: str, sub: Node) -> ResourceSpec:
    keys = sub.mapping(required=("units",), optional=("need",))
    units = tuple(u.string() for u in keys["units"].items())
    if not units or len(set(units)) != len(units):
        raise keys["units"].fail("a list of distinct unit names")
    need = keys["need"].integer(minimum=1) if "need" in keys else 1
    if need > len(units):
        raise keys["need"].fail(f"at most the number of units ({len(units)})")
    return ResourceSpec(name=name, units=units, need=need)


_MONITOR_COMMON = ("rule", "name", "source", "unit", "confirm_s", "heal_s", "permanent_after_s")
"""Keys every monitor may have, whatever its rule."""


def _monitor(
    node: Node, resources: Mapping[str, ResourceSpec], declared_resources: Sequence[str]
) -> MonitorSpec | None:
    if not isinstance(node.value, Mapping) or "rule" not in node.value:
        raise node.fail("a mapping with a rule")
    rule = node.child("rule").choice(*MONITOR_RULES)
    roles, required, optional = MONITOR_RULES[rule]
    more = OPTIONAL_ROLES.get(rule, ())
    mark = len(node.sink)
    keys = node.mapping(required=(*roles, *required), optional=(*_MONITOR_COMMON, *more, *optional))
    refs: dict[str, tuple[str, str]] = {}
    for role in (*roles, *(r for r in more if r in keys)):
        ref = _collect(node.sink, _ref, keys[role], signal_only=role in SIGNAL_ROLES.get(rule, ()))
        if ref is not None:
            refs[role] = ref
    params: dict[str, float] = {}
    for k in (*required, *optional):
        if k in keys:
            value = _collect(node.sink, keys[k].number, positive=k not in SIGNED_PARAMS)
            if value is not None:
                params[k] = value
    if rule == "watchdog":
        for key in ("confirm_s", "heal_s"):
            if key in keys:  # a silence is confirmed after factor periods and heals at a message
                node.sink.extend(
                    keys[key].fail("absent on a watchdog (its factor sets when it raises)").issues
                )
    if rule == "limit" and not any(k in keys for k in ("lo", "hi")):
        node.sink.extend(node.fail("a limit with lo, hi or both").issues)
    if rule == "limit" and "lo" in params and "hi" in params and params["lo"] >= params["hi"]:
        node.sink.extend(keys["hi"].fail(f"a number > lo ({params['lo']:g})").issues)
    unit = (
        _collect(node.sink, _unit, keys["unit"], resources, declared_resources)
        if "unit" in keys
        else None
    )
    name = _collect(node.sink, keys["name"].string) if "name" in keys else rule
    source = (
        _collect(node.sink, keys["source"].choice, *(s.value for s in FaultSource))
        if "source" in keys
        else "hardware"
    )
    confirm_s = (
        _collect(node.sink, keys["confirm_s"].number, minimum=0) if "confirm_s" in keys else 0.0
    )
    heal_s = _collect(node.sink, keys["heal_s"].number, minimum=0) if "heal_s" in keys else 0.0
    after_s = (
        _collect(node.sink, keys["permanent_after_s"].number, positive=True)
        if "permanent_after_s" in keys
        else None
    )
    if len(node.sink) > mark:
        return None
    return MonitorSpec(
        rule=rule,
        name=_known(name),
        refs=refs,
        params=params,
        source=FaultSource(_known(source)),
        unit=unit,
        confirm_s=_known(confirm_s),
        heal_s=_known(heal_s),
        permanent_after_s=after_s,
    )


def _ref(node: Node, *, signal_only: bool) -> tuple[str, str]:
    text = node.string()
    if signal_only:
        if "." in text:
            raise node.fail("a signal name")
        return (text, "")
    sig, dot, column = text.partition(".")
    if not dot or not sig or not column:
        raise node.fail("signal.column")
    return (sig, column)


def _unit(
    node: Node, resources: Mapping[str, ResourceSpec], declared_resources: Sequence[str]
) -> str:
    unit = node.string()
    res, dot, name = unit.partition(".")
    if res in declared_resources and res not in resources:
        return unit  # the resource is invalid, and reported where it is declared
    if not dot and res in resources:
        return unit  # the whole resource: its units cannot be told apart by this monitor
    if not dot or res not in resources or name not in resources[res].units:
        raise node.fail(
            "resource.unit naming a unit of a declared resource, or a declared resource"
        )
    return unit


def _skills(
    node: Node, resources: Mapping[str, ResourceSpec], declared_resources: Sequence[str]
) -> dict[str, SkillSpec]:
    out = _named(node, lambda name, sub: _skill(name, sub, resources, declared_resources))
    if not node.value:
        raise node.fail("a mapping of at least one skill")
    return out


def _skill(
    name: str, sub: Node, resources: Mapping[str, ResourceSpec], declared_resources: Sequence[str]
) -> SkillSpec:
    keys = sub.mapping(required=("primitives",), optional=("essential", "params", "active"))
    prims: list[PrimitiveSpec] = []
    for pname, pnode in keys["primitives"].free_mapping().items():
        prim = _collect(sub.sink, _primitive, pname, pnode, resources, declared_resources)
        if prim is not None:
            prims.append(prim)
    if not keys["primitives"].value:
        sub.sink.extend(keys["primitives"].fail("a mapping of at least one primitive").issues)
    params: dict[str, float] = {}
    if "params" in keys:
        pmap = _collect(sub.sink, keys["params"].mapping, optional=SKILL_PARAM_KEYS) or {}
        for k, v in pmap.items():
            value = _collect(sub.sink, v.number, positive=True)
            if value is not None:
                params[k] = value
    essential = _collect(sub.sink, keys["essential"].boolean) if "essential" in keys else True
    active = (
        _collect(sub.sink, keys["active"].choice, "events", "always")
        if "active" in keys
        else "events"
    )
    return SkillSpec(
        name=name,
        essential=bool(essential),
        primitives=tuple(sorted(prims, key=lambda p: p.name)),
        params=params,
        active=cast(Literal["events", "always"], active or "events"),
    )


def _primitive(
    name: str, node: Node, resources: Mapping[str, ResourceSpec], declared_resources: Sequence[str]
) -> PrimitiveSpec | None:
    sink = node.sink
    mark = len(sink)
    pkeys = node.mapping(
        required=("severity", "extent", "occurrence"),
        optional=("chi_by_source", "inputs", "resources", "monitors", "feeds"),
    )
    severity = _collect(sink, _domain, pkeys["severity"], Severity)
    extent = _collect(sink, _domain, pkeys["extent"], Extent)
    occurrence = _collect(sink, _domain, pkeys["occurrence"], Occurrence)
    used: list[str] = []
    for rnode in (_collect(sink, pkeys["resources"].items) or []) if "resources" in pkeys else []:
        res = _collect(sink, rnode.string)
        if res is not None and res not in declared_resources:
            sink.extend(rnode.fail("a resource declared under resources").issues)
        elif res is not None:
            used.append(res)
    monitors: list[MonitorSpec] = []
    names: list[str] = []
    for mnode in (_collect(sink, pkeys["monitors"].items) or []) if "monitors" in pkeys else []:
        mon = _collect(sink, _monitor, mnode, resources, declared_resources)
        if mon is not None:
            monitors.append(mon)
        if isinstance(mnode.value, Mapping):
            given = mnode.value.get("name", mnode.value.get("rule"))
            names.append(given if isinstance(given, str) else repr(given))
    if len(set(names)) != len(names):
        sink.extend(pkeys["monitors"].fail("monitors with distinct names (set name:)").issues)
    feeds: tuple[str, ...] = ()
    if "feeds" in pkeys:
        items = _collect(sink, pkeys["feeds"].items) or []
        feeds = tuple(f for f in (_collect(sink, i.string) for i in items) if f is not None)
        if extent is not None and extent is not Extent.EXTERNAL:
            sink.extend(pkeys["feeds"].fail("absent on a primitive of isolated extent (1)").issues)
    chi: dict[FaultSource, Availability] = {}
    if "chi_by_source" in pkeys:
        cmap = _collect(sink, pkeys["chi_by_source"].free_mapping) or {}
        for src, cnode in cmap.items():
            if src not in {s.value for s in FaultSource}:
                sink.append(
                    ProfileIssue(
                        cnode.path,
                        f"unknown key {cnode.path} (allowed here: hardware, software, unknown)",
                    )
                )
                continue
            value = _collect(sink, _domain, cnode, Availability)
            if value is not None:
                chi[FaultSource(src)] = value
    inputs: tuple[str, ...] = ()
    if "inputs" in pkeys:
        items = _collect(sink, pkeys["inputs"].items) or []
        inputs = tuple(i for i in (_collect(sink, n.string) for n in items) if i is not None)
    if len(sink) > mark or severity is None or extent is None or occurrence is None:
        return None
    return PrimitiveSpec(
        name=name,
        severity=severity,
        extent=extent,
        occurrence=occurrence,
        chi_by_source=chi,
        inputs=inputs,
        resources=tuple(used),
        monitors=tuple(monitors),
        feeds=feeds,
    )


def _tasks(node: Node, declared_skills: Sequence[str]) -> tuple[TaskSpec, ...]:
    out: list[TaskSpec] = []
    items = node.items()
    for item in items:
        task = _collect(node.sink, _task, item, declared_skills)
        if task is not None:
            out.append(task)
    if not items:
        raise node.fail("a list of at least one task")
    return tuple(out)


def _task(item: Node, declared_skills: Sequence[str]) -> TaskSpec | None:
    mark = len(item.sink)
    keys = item.mapping(required=("name", "skills"))
    name = _collect(item.sink, keys["name"].string)
    names: list[str] = []
    for sk in _collect(item.sink, keys["skills"].items) or []:
        skill = _collect(item.sink, sk.string)
        if skill is not None and skill not in declared_skills:
            item.sink.append(
                ProfileIssue(sk.path, f"{sk.path} names skill {shorten(skill)}, not declared")
            )
        elif skill is not None:
            names.append(skill)
    if len(item.sink) > mark or name is None:
        return None
    return TaskSpec(name=name, skills=tuple(names))


def _cross_check(
    skills: Mapping[str, SkillSpec],
    signals: Mapping[str, SignalSpec] | None,
    declared_signals: Sequence[str],
    skills_node: Node | None,
    sink: list[ProfileIssue],
) -> None:
    """What a primitive names elsewhere: signals (inputs, monitors) and skills (feeds)."""
    declared = _declared_primitives(skills_node)
    for skill in skills.values():
        for prim in skill.primitives:
            where = f"skills.{skill.name}.primitives.{prim.name}"
            for i, sig in enumerate(prim.inputs):
                if sig not in declared_signals and signals is not None:
                    path = f"{where}.inputs[{i}]"
                    msg = f"{path} names signal {shorten(sig)}, which signals does not declare"
                    sink.append(ProfileIssue(path, msg))
            for i, mon in enumerate(prim.monitors):
                if signals is not None:
                    sink.extend(
                        _check_refs(mon, signals, declared_signals, f"{where}.monitors[{i}]")
                    )
            for i, fed in enumerate(prim.feeds):
                fed_skill, dot, fed_prim = fed.partition(".")
                known = fed_skill in declared and fed_skill != skill.name
                if known and dot:
                    known = fed_prim in declared[fed_skill]
                if not known:
                    path = f"{where}.feeds[{i}]"
                    msg = (
                        f"{path} must name another declared skill, or one of its "
                        f"primitives as skill.primitive, got {shorten(fed)}"
                    )
                    sink.append(ProfileIssue(path, msg))


def _check_refs(
    mon: MonitorSpec, signals: Mapping[str, SignalSpec], declared: Sequence[str], where: str
) -> list[ProfileIssue]:
    """Every input of a monitor names a declared signal and one of its (derived) columns."""
    out: list[ProfileIssue] = []
    for role, (sig, column) in mon.refs.items():
        path = f"{where}.{role}"
        if sig not in declared:
            out.append(
                ProfileIssue(
                    path, f"{path} names signal {shorten(sig)}, which signals does not declare"
                )
            )
            continue
        if sig not in signals:
            continue  # declared, but invalid: reported where it is declared
        fields = signals[sig].fields
        if column and column not in fields:
            needs = DERIVED_COLUMNS.get(column)
            if needs is None or not all(f in fields for f in needs):
                known = ", ".join(
                    [
                        *fields,
                        *(d for d, n in DERIVED_COLUMNS.items() if all(f in fields for f in n)),
                    ]
                )
                msg = f"{path}: signal {sig} has no column {shorten(column)} (it has {known})"
                out.append(ProfileIssue(path, msg))
        if mon.rule == "frozen":
            out.extend(_check_frozen(mon, role, signals[sig], path))
        if mon.rule == "watchdog" and signals[sig].period_s is None:
            out.append(ProfileIssue(path, f"{path}: a watchdog needs signals.{sig}.period_s"))
        if not column and mon.rule == "distance_check":
            planar = {"lat_deg", "lon_deg"} <= set(fields) or {"x_m", "y_m"} <= set(fields)
            if not planar:
                msg = f"{path}: signal {sig} has neither lat_deg/lon_deg nor x_m/y_m"
                out.append(ProfileIssue(path, msg))
    return out


def _check_frozen(mon: MonitorSpec, role: str, spec: SignalSpec, path: str) -> list[ProfileIssue]:
    """A frozen monitor's inputs: ``y`` beside ``x``, a reference of another signal.

    And a window of at least 3 periods of ``x``, or it cannot tell frozen from slow.
    """
    x_sig = mon.refs["x"][0]
    if role == "y" and spec.name != x_sig:
        return [ProfileIssue(path, f"{path} must be a column of x's signal {shorten(x_sig)}")]
    if role == "reference" and spec.name == x_sig:
        msg = f"{path} must be another signal than x's: a frozen message freezes its reference"
        return [ProfileIssue(path, msg)]
    window = mon.params.get("window_s")
    if role == "x" and spec.period_s and window is not None and window < 3 * spec.period_s:
        where = path.rpartition(".")[0] + ".window_s"
        msg = (
            f"{where} ({window:g} s) must be at least 3 periods of {shorten(spec.name)} "
            f"({3 * spec.period_s:g} s): a shorter window cannot tell frozen from slow"
        )
        return [ProfileIssue(where, msg)]
    return []


_SUPERVISOR_KEYS = (
    "zcrit",
    "zzcrit",
    "zmin",
    "xcrit",
    "ycrit",
    "w",
    "abort_on_exhausted",
    "threshold_mode",
    "percent_reference",
    "reconfig_policy",
    "settle_s",
    "unknown_policy",
)

_RECONFIG_POLICIES = ("auto", "logged", "assume_success", "assume_failure", "score_drop")


def _supervisor(node: Node | None) -> SupervisorParams | None:
    if node is None:
        return SupervisorParams()
    sink = node.sink
    mark = len(sink)
    keys = node.mapping(optional=_SUPERVISOR_KEYS)
    base = SupervisorParams()

    def num(key: str, default: float) -> float | None:
        return _collect(sink, keys[key].number, minimum=0) if key in keys else default

    def pick(key: str, default: str, *options: str) -> str | None:
        return _collect(sink, keys[key].choice, *options) if key in keys else default

    ref = keys.get("percent_reference")
    zcrit, zzcrit, zmin = (
        num("zcrit", base.zcrit),
        num("zzcrit", base.zzcrit),
        num("zmin", base.zmin),
    )
    xcrit, ycrit = num("xcrit", base.xcrit), num("ycrit", base.ycrit)
    w = _collect(sink, keys["w"].integer) if "w" in keys else base.w
    abort = (
        _collect(sink, keys["abort_on_exhausted"].boolean)
        if "abort_on_exhausted" in keys
        else base.abort_on_exhausted
    )
    mode = pick("threshold_mode", base.threshold_mode, "absolute", "percent")
    reference = (
        _collect(sink, ref.number, positive=True)
        if ref is not None and ref.value is not None
        else None
    )
    policy = pick("reconfig_policy", base.reconfig_policy, *_RECONFIG_POLICIES)
    settle_s = (
        _collect(sink, keys["settle_s"].number, positive=True)
        if "settle_s" in keys
        else base.settle_s
    )
    unknown = pick("unknown_policy", base.unknown_policy, "hold", "worst")
    if len(sink) > mark:
        return None
    params = SupervisorParams(
        zcrit=_known(zcrit),
        zzcrit=_known(zzcrit),
        zmin=_known(zmin),
        xcrit=_known(xcrit),
        ycrit=_known(ycrit),
        w=_known(w),
        abort_on_exhausted=bool(abort),
        threshold_mode=cast(ThresholdMode, mode),
        percent_reference=reference,
        reconfig_policy=cast(ReconfigPolicy, policy),
        settle_s=_known(settle_s),
        unknown_policy=cast(UnknownPolicy, unknown),
    )
    errors: list[ProfileIssue] = []
    if params.ycrit > params.xcrit:
        msg = f"supervisor.ycrit ({params.ycrit:g}) must be <= xcrit ({params.xcrit:g}): hysteresis"
        errors.append(ProfileIssue("supervisor.ycrit", msg))
    if params.xcrit >= params.zzcrit:
        msg = f"supervisor.xcrit ({params.xcrit:g}) must be < zzcrit ({params.zzcrit:g})"
        errors.append(ProfileIssue("supervisor.xcrit", msg))
    if params.zmin >= params.zzcrit:
        msg = f"supervisor.zmin ({params.zmin:g}) must be < zzcrit ({params.zzcrit:g})"
        errors.append(ProfileIssue("supervisor.zmin", msg))
    if errors:
        raise NodeError(errors)
    return params


def _threshold_notes(params: SupervisorParams, tasks: tuple[TaskSpec, ...]) -> list[ProfileIssue]:
    """Thresholds that are legal but probably not meant (MODEL.md 4.7), as warnings."""
    notes: list[ProfileIssue] = []
    if params.zmin < params.xcrit:
        msg = (
            f"supervisor.zmin ({params.zmin:g}) < xcrit ({params.xcrit:g}): every Fault Mode "
            "entry reconfigures"
        )
        notes.append(ProfileIssue("supervisor.zmin", msg, "warning"))
    if params.ycrit > params.zmin:
        msg = (
            f"supervisor.ycrit ({params.ycrit:g}) > zmin ({params.zmin:g}): the supervisor "
            "returns to Normal above the reconfiguration threshold"
        )
        notes.append(ProfileIssue("supervisor.ycrit", msg, "warning"))
    if any(len(t.skills) == 1 for t in tasks) and params.zzcrit != params.zcrit:
        msg = (
            f"supervisor.zzcrit ({params.zzcrit:g}) != zcrit ({params.zcrit:g}) with a "
            "single-skill task: R and S are the same there, so the paper sets ZZcrit = Zcrit"
        )
        notes.append(ProfileIssue("supervisor.zzcrit", msg, "warning"))
    return notes


_MODEL_KEYS = (
    "cutpoints",
    "timeout_scope",
    "coefficients",
    "occurrence",
    "occurrence_rates_per_h",
    "dedupe_shared_faults",
)


def _model(node: Node | None) -> ModelParams | None:
    if node is None:
        return ModelParams()
    sink = node.sink
    mark = len(sink)
    keys = node.mapping(optional=_MODEL_KEYS)
    base = ModelParams()
    cutpoints = base.cutpoints
    if "cutpoints" in keys:
        got = _collect(sink, _increasing, keys["cutpoints"], 4, "four strictly increasing numbers")
        if got is not None:
            cutpoints = (got[0], got[1], got[2], got[3])
    coefficients = dict(base.coefficients)
    if "coefficients" in keys:
        cmap = _collect(sink, keys["coefficients"].mapping, optional=tuple(base.coefficients))
        for k, v in (cmap or {}).items():
            value = _collect(sink, v.number, positive=True)
            if value is not None:
                coefficients[k] = value
    rates = base.occurrence_rates_per_h
    if "occurrence_rates_per_h" in keys:
        got = _collect(
            sink,
            _increasing,
            keys["occurrence_rates_per_h"],
            3,
            "three strictly increasing rates",
            positive=True,
        )
        if got is not None:
            rates = (got[0], got[1], got[2])
    timeout_scope = (
        _collect(sink, keys["timeout_scope"].choice, "all", "active_only")
        if "timeout_scope" in keys
        else base.timeout_scope
    )
    occurrence = (
        _collect(sink, keys["occurrence"].choice, "declared", "observed")
        if "occurrence" in keys
        else base.occurrence
    )
    dedupe = (
        _collect(sink, keys["dedupe_shared_faults"].boolean)
        if "dedupe_shared_faults" in keys
        else base.dedupe_shared_faults
    )
    if len(sink) > mark:
        return None
    return ModelParams(
        cutpoints=cutpoints,
        timeout_scope=cast(TimeoutScope, timeout_scope),
        coefficients=coefficients,
        occurrence=cast(Literal["declared", "observed"], occurrence),
        occurrence_rates_per_h=rates,
        dedupe_shared_faults=bool(dedupe),
    )


def _increasing(
    node: Node, count: int, expected: str, *, positive: bool = False
) -> tuple[float, ...]:
    items = node.items()
    values = [i.number(positive=True) if positive else i.number(minimum=0) for i in items]
    if len(values) != count or any(b <= a for a, b in pairwise(values)):
        raise node.fail(expected)
    return tuple(values)


_DETECTOR_KEYS = (
    "distance_margin_m",
    "orientation_margin_deg",
    "thrust_tolerance",
    "thrust_min_s",
    "heal_s",
)


def _detectors(
    node: Node | None, declared_skills: Sequence[str]
) -> dict[str, DetectorParams] | None:
    out = {name: DetectorParams() for name in declared_skills}
    if node is None:
        return out
    sink = node.sink
    mark = len(sink)
    for name, sub in node.mapping(optional=tuple(declared_skills)).items():
        keys = _collect(sink, sub.mapping, optional=_DETECTOR_KEYS) or {}
        values: dict[str, float] = {}
        for k, v in keys.items():
            value = (
                _collect(sink, v.number, minimum=0)
                if k == "heal_s"
                else _collect(sink, v.number, positive=True)
            )
            if value is not None:
                values[k] = value
        out[name] = DetectorParams(**values)
    if len(sink) > mark:
        return None
    return out


# --- validation helpers -----------------------------------------------------------------------


_T = TypeVar("_T")
_P = ParamSpec("_P")


def _collect(
    sink: list[ProfileIssue], fn: Callable[_P, _T], *args: _P.args, **kwargs: _P.kwargs
) -> _T | None:
    """Call ``fn``; where it finds the value invalid, record why and return None."""
    try:
        return fn(*args, **kwargs)
    except NodeError as err:
        sink.extend(err.issues)
        return None


def _known(value: _T | None) -> _T:
    """A value parsed where no error was recorded, so never None."""
    if value is None:
        raise NodeError([ProfileIssue("", "internal error: a value was not parsed")])
    return value


def _declared(node: Node | None) -> tuple[str, ...]:
    """The names a mapping section declares, in order, whether or not their values are valid."""
    if node is None or not isinstance(node.value, Mapping):
        return ()
    return tuple(k for k in node.value if isinstance(k, str))


def _declared_primitives(skills: Node | None) -> dict[str, set[str]]:
    out: dict[str, set[str]] = {}
    if skills is None or not isinstance(skills.value, Mapping):
        return out
    for name, skill in skills.value.items():
        prims = skill.get("primitives") if isinstance(skill, Mapping) else None
        if isinstance(name, str):
            out[name] = (
                {p for p in prims if isinstance(p, str)} if isinstance(prims, Mapping) else set()
            )
    return out
