"""Scenarios: the mission, the environment, the sensors and the injected faults, from YAML.

A scenario file is read with `safety_audit.profile.yamlio` (the product's one YAML reader, with its
limits on size, aliases, nesting, duplicate keys and numbers) and validated strictly: an unknown
key, a missing key or a value out of range is a :class:`~safety_audit.errors.ConfigError` that
names the key path (``faults[2].duration_s must be a number > 0, got -1``). The format is
documented in ``docs/simulator.md``; the shipped scenarios live in
``safety_audit/sim/scenarios/``.
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from types import MappingProxyType
from typing import TYPE_CHECKING, TypeVar

from safety_audit.errors import ConfigError
from safety_audit.profile.yamlio import Node, load_yaml, read_text, shorten
from safety_audit.sim._goto import Goal, GoToParams

if TYPE_CHECKING:
    from _typeshed import DataclassInstance

    _Spec = TypeVar("_Spec", bound=DataclassInstance)

__all__ = [
    "PRIMITIVES",
    "TARGETS",
    "BatterySpec",
    "CompassSpec",
    "EnvironmentSpec",
    "FaultSpec",
    "GnssSpec",
    "HeartbeatSpec",
    "ImuSpec",
    "MissionSpec",
    "OdometrySpec",
    "OnboardSpec",
    "Scenario",
    "SensorSpecs",
    "Waypoint",
    "WindSpec",
    "list_scenarios",
    "load_scenario",
    "parse_scenario",
    "scenario_names",
]

PRIMITIVES = ("line", "rotation", "acceleration_control")
"""The GoTo primitives of the shipped profile, which a fault's ``expect.affects`` may name."""

PHASES = ("rot1", "line", "rot2")

# For each target, its modes and each mode's parameters with their defaults (None: required).
_MODES: dict[str, dict[str, dict[str, float | None]]] = {
    "thruster": {
        "cutout": {},
        "surge": {},
        "loss": {},
        "stuck": {"value": math.nan},
        "gain": {"gain": None},
    },
    "gps": {
        "dropout": {},
        "no_fix": {},
        "jump": {"offset_east_m": 0.0, "offset_north_m": 0.0},
    },
    "compass": {"bias": {"bias_deg": None}, "stuck": {}, "noise": {"noise_deg": None}},
    "imu": {
        "spikes": {"spike_mps2": 3.0, "spike_rate_hz": 20.0},
        "bias": {"accel_bias_x_mps2": 0.0, "accel_bias_y_mps2": 0.0, "gyro_bias_z_radps": 0.0},
        "dropout": {},
    },
    "battery": {"sag": {"resistance_factor": 1.0, "ocv_drop_v": 0.0}},
    "link": {"loss": {}},
    "software.rotation": {"stall": {}, "reverse": {}},
    "software.line": {"stall": {}, "veer": {"offset_deg": None}},
}
_KIND_OF_TARGET = {
    "thruster.left": "thruster",
    "thruster.right": "thruster",
    "gps1": "gps",
    "gps2": "gps",
    "gps": "gps",
    "compass": "compass",
    "imu": "imu",
    "battery": "battery",
    "link": "link",
    "software.rotation": "software.rotation",
    "software.line": "software.line",
}
TARGETS = tuple(_KIND_OF_TARGET)
"""What a fault can target; ``gps`` is both receivers at once."""

_SCENARIO_DIR = "scenarios"


@dataclass(frozen=True, slots=True)
class Waypoint:
    """One GoTo goal of the mission.

    Attributes:
        name: Label, written into the GoTo's skill_start event (empty: not written).
        goal: Goal pose in ``map``.
        params: The GoTo's parameters.
    """

    name: str
    goal: Goal
    params: GoToParams


@dataclass(frozen=True, slots=True)
class MissionSpec:
    """The mission: where Zarco starts and the GoTos it runs, in order.

    Attributes:
        task: Task name of the mission events.
        start_x_m: Start east position in ``map``. [m]
        start_y_m: Start north position. [m]
        start_yaw_rad: Start ENU yaw. [rad]
        waypoints: The GoTo goals, in order (one lap).
        dwell_s: Pause at each waypoint before the next GoTo starts, thrusters off. [s]
        laps: How many times the waypoint list is run.
    """

    task: str
    start_x_m: float
    start_y_m: float
    start_yaw_rad: float
    waypoints: tuple[Waypoint, ...]
    dwell_s: float = 2.0
    laps: int = 1

    @property
    def gotos(self) -> tuple[Waypoint, ...]:
        """Every GoTo of the mission, laps unrolled."""
        return self.waypoints * self.laps


@dataclass(frozen=True, slots=True)
class OnboardSpec:
    """What the robot itself does about trouble.

    Attributes:
        abort_after_timeout_s: The robot aborts a GoTo this long after its timeout_s; None
            stops it at twice timeout_s (a hard limit of the mission manager). [s]
        link_loss_hold_s: After this long without a ground-station heartbeat the robot stops
            its thrusters until the link is back; None: it carries on. [s]
        publish_mode: Whether the onboard supervisor's mode is recorded on
            ``/zarco/supervisor/mode``.
        supervisor: The onboard supervisor's thresholds where they differ from the shipped
            profile's (``zcrit``, ``zzcrit``, ``zmin``, ``xcrit``, ``ycrit``, ``w``).
        ignore_timeout: The onboard supervisor does not apply the /timeout rule.
    """

    abort_after_timeout_s: float | None = None
    link_loss_hold_s: float | None = None
    publish_mode: bool = False
    supervisor: Mapping[str, float] = field(default_factory=lambda: MappingProxyType({}))
    ignore_timeout: bool = False


@dataclass(frozen=True, slots=True)
class WindSpec:
    """Wind over the river.

    Attributes:
        speed_mps: Mean wind speed. [m/s]
        from_deg: Direction it blows from, clockwise from north. [deg]
        gust_std_mps: Standard deviation of the gusts on the speed. [m/s]
        gust_tau_s: Correlation time of the gusts. [s]
    """

    speed_mps: float
    from_deg: float
    gust_std_mps: float = 0.0
    gust_tau_s: float = 5.0


@dataclass(frozen=True, slots=True)
class EnvironmentSpec:
    """Current, wind and waves.

    Attributes:
        current_east_mps: Uniform water current over the ground, east. [m/s]
        current_north_mps: North. [m/s]
        wind: Wind, or None for a calm day.
        wave_surge_std_n: Standard deviation of the wave surge force. [N]
        wave_yaw_std_nm: Standard deviation of the wave yaw moment. [N m]
        wave_tau_s: Correlation time of the wave forces. [s]
    """

    current_east_mps: float = 0.0
    current_north_mps: float = 0.0
    wind: WindSpec | None = None
    wave_surge_std_n: float = 1.0
    wave_yaw_std_nm: float = 0.25
    wave_tau_s: float = 4.0


@dataclass(frozen=True, slots=True)
class GnssSpec:
    """One RTK GNSS receiver.

    Attributes:
        rate_hz: Fix rate. [Hz]
        latency_ms: Age of a fix when it is logged. [ms]
        noise_m: Horizontal noise, per axis. [m]
        alt_noise_m: Vertical noise. [m]
        bias_east_m: Constant east bias. [m]
        bias_north_m: Constant north bias. [m]
    """

    rate_hz: float = 10.0
    latency_ms: float = 50.0
    noise_m: float = 0.01
    alt_noise_m: float = 0.02
    bias_east_m: float = 0.0
    bias_north_m: float = 0.0


@dataclass(frozen=True, slots=True)
class ImuSpec:
    """The IMU (orientation, body rates, body accelerations).

    Attributes:
        rate_hz: Sample rate. [Hz]
        latency_ms: Age of a sample when it is logged. [ms]
        accel_noise_mps2: Accelerometer noise. [m/s^2]
        gyro_noise_radps: Gyro noise. [rad/s]
        yaw_noise_deg: Noise of the orientation's yaw. [deg]
        accel_bias_x_mps2: Accelerometer bias, body x. [m/s^2]
        accel_bias_y_mps2: Body y. [m/s^2]
        accel_bias_z_mps2: Body z. [m/s^2]
        gyro_bias_z_radps: Gyro bias about z. [rad/s]
    """

    rate_hz: float = 100.0
    latency_ms: float = 10.0
    accel_noise_mps2: float = 0.03
    gyro_noise_radps: float = 0.003
    yaw_noise_deg: float = 0.3
    accel_bias_x_mps2: float = 0.004
    accel_bias_y_mps2: float = -0.003
    accel_bias_z_mps2: float = 0.01
    gyro_bias_z_radps: float = 0.0005


@dataclass(frozen=True, slots=True)
class CompassSpec:
    """The magnetic compass.

    Attributes:
        rate_hz: Sample rate. [Hz]
        latency_ms: Age of a sample when it is logged. [ms]
        noise_deg: Heading noise. [deg]
        bias_deg: Constant heading bias (a hard-iron offset left after calibration). [deg]
        declination_deg: Magnetic declination (west negative). [deg]
    """

    rate_hz: float = 20.0
    latency_ms: float = 20.0
    noise_deg: float = 0.4
    bias_deg: float = 0.0
    declination_deg: float = -1.2


@dataclass(frozen=True, slots=True)
class BatterySpec:
    """The lead-acid pack (12 cells, 24 V nominal) and its monitor.

    The open-circuit voltage is linear in the state of charge, from ``ocv_empty_v`` at 0 to
    ``ocv_empty_v + ocv_span_v`` at 1; under load the terminal voltage sags by the internal
    resistance times the current.

    Attributes:
        rate_hz: Monitor rate. [Hz]
        latency_ms: Age of a reading when it is logged. [ms]
        noise_v: Voltage noise. [V]
        capacity_ah: Capacity. [A h]
        start_soc: State of charge at the recording start. [1]
        hotel_a: Current of the electronics. [A]
        full_thrust_a: Current of one thruster at full thrust. [A]
        resistance_ohm: Internal resistance. [ohm]
        ocv_empty_v: Open-circuit voltage when empty. [V]
        ocv_span_v: Rise of the open-circuit voltage from empty to full. [V]
        cutoff_v: The thruster drives cut out below this terminal voltage. [V]
        restart_v: ...and start again above this one, after ``restart_s``. [V]
        restart_s: Restart delay of a drive after an under-voltage cut-out. [s]
    """

    rate_hz: float = 1.0
    latency_ms: float = 20.0
    noise_v: float = 0.01
    capacity_ah: float = 40.0
    start_soc: float = 0.86
    hotel_a: float = 1.8
    full_thrust_a: float = 9.0
    resistance_ohm: float = 0.035
    ocv_empty_v: float = 24.0
    ocv_span_v: float = 1.7
    cutoff_v: float = 21.0
    restart_v: float = 22.0
    restart_s: float = 1.0


@dataclass(frozen=True, slots=True)
class HeartbeatSpec:
    """The ground-station heartbeat over Wi-Fi, as the robot receives it.

    Attributes:
        rate_hz: Heartbeat rate. [Hz]
        latency_ms: Age of a heartbeat when it is logged. [ms]
        loss_prob: Probability that one heartbeat is lost, independently of the others. [1]
    """

    rate_hz: float = 1.0
    latency_ms: float = 30.0
    loss_prob: float = 0.0


@dataclass(frozen=True, slots=True)
class OdometrySpec:
    """How the onboard fusion reacts to its sensors' faults.

    Attributes:
        dr_drift_mps: Dead-reckoning drift while no GNSS receiver has a fix. [m/s]
        gps_tau_s: Time constant of the pull of the fused position to the GNSS fixes. [s]
        compass_tau_s: Time constant of the pull of the fused yaw to the compass. [s]
        jump_gate_m: With both receivers fixed, a receiver further than this from the other
            and from the fused position is rejected. [m]
        feedback_noise: Noise of the thruster feedback, normalised. [1]
    """

    dr_drift_mps: float = 0.05
    gps_tau_s: float = 1.0
    compass_tau_s: float = 2.0
    jump_gate_m: float = 1.0
    feedback_noise: float = 0.01


@dataclass(frozen=True, slots=True)
class SensorSpecs:
    """Every sensor's rate, latency, noise and bias."""

    gps1: GnssSpec = field(default_factory=lambda: GnssSpec(bias_east_m=0.012, bias_north_m=-0.008))
    gps2: GnssSpec = field(default_factory=lambda: GnssSpec(bias_east_m=-0.010, bias_north_m=0.015))
    imu: ImuSpec = field(default_factory=ImuSpec)
    compass: CompassSpec = field(default_factory=CompassSpec)
    battery: BatterySpec = field(default_factory=BatterySpec)
    heartbeat: HeartbeatSpec = field(default_factory=HeartbeatSpec)
    odometry: OdometrySpec = field(default_factory=OdometrySpec)


@dataclass(frozen=True, slots=True)
class FaultSpec:
    """One declared fault: what fails, how, when, for how long and how often.

    Occurrence ``i`` (0-based) starts ``start_s + i * every_s`` (plus a seeded uniform jitter
    of up to ``jitter_s`` either way) after the reference instant: the skill_start of GoTo
    ``goto``, or the start of its ``phase`` when one is given. A fault whose reference never
    happens is never injected.

    Attributes:
        id: Label (``F1``... when the file gives none).
        target: One of :data:`TARGETS`.
        mode: The failure mode (``cutout``, ``dropout``, ``bias``...).
        params: The mode's parameters, defaults filled in (units in the names).
        goto: Reference GoTo, 1-based.
        phase: Reference phase of that GoTo, or None for its skill_start.
        start_s: Start of the first occurrence after the reference. [s]
        duration_s: Length of each occurrence; None lasts to the end of the recording. [s]
        count: Number of occurrences.
        every_s: Period of the occurrences (when count > 1). [s]
        jitter_s: Largest random shift of each occurrence's start. [s]
        affects: GoTo primitives whose service the fault impairs: a perfect auditor raises a
            fault on each.
        persistence: ``intermittent`` or ``permanent``, as a perfect auditor classes it.
        source: ``hardware`` or ``software``, as a perfect auditor finds it.
        note: What the fault does, in a sentence.
    """

    id: str
    target: str
    mode: str
    params: Mapping[str, float]
    goto: int
    phase: str | None
    start_s: float
    duration_s: float | None
    count: int = 1
    every_s: float = 0.0
    jitter_s: float = 0.0
    affects: tuple[str, ...] = ()
    persistence: str = "intermittent"
    source: str = "hardware"
    note: str = ""


@dataclass(frozen=True, slots=True)
class Scenario:
    """A complete scenario.

    Attributes:
        name: Scenario name.
        description: One line, for ``safety-audit simulate --list``.
        summary: What happens and what a perfect auditor concludes, in prose.
        seed: Seed used when none is given.
        mission: Start pose and GoTos.
        onboard: The robot's own reactions.
        environment: Current, wind, waves.
        sensors: Rates, latencies, noise and biases.
        faults: Declared faults.
        source: The file it was read from (``package:`` for shipped ones).
        sha256: SHA-256 of the file's text.
    """

    name: str
    description: str
    mission: MissionSpec
    summary: str = ""
    seed: int = 0
    onboard: OnboardSpec = field(default_factory=OnboardSpec)
    environment: EnvironmentSpec = field(default_factory=EnvironmentSpec)
    sensors: SensorSpecs = field(default_factory=SensorSpecs)
    faults: tuple[FaultSpec, ...] = ()
    source: str = "<built>"
    sha256: str = ""


# --- loading ----------------------------------------------------------------------------------


def _package_files() -> dict[str, resources.abc.Traversable]:
    folder = resources.files("safety_audit.sim").joinpath(_SCENARIO_DIR)
    return {
        entry.name.removesuffix(".yaml"): entry
        for entry in folder.iterdir()
        if entry.name.endswith(".yaml")
    }


def scenario_names() -> tuple[str, ...]:
    """Return the names of the shipped scenarios, sorted."""
    return tuple(sorted(_package_files()))


def list_scenarios() -> tuple[tuple[str, str], ...]:
    """Return (name, one-line description) of every shipped scenario, sorted by name."""
    return tuple((s.name, s.description) for s in map(load_scenario, scenario_names()))


def load_scenario(scenario: str | Path) -> Scenario:
    """Read a shipped scenario by name, or a scenario file by path.

    Args:
        scenario: A shipped name (see :func:`scenario_names`), or the path of a YAML file.
            A string that names no shipped scenario is taken as a path.

    Returns:
        The validated scenario.

    Raises:
        ConfigError: Unknown name, unreadable file, or an invalid scenario (the message names
            the key path).
    """
    files = _package_files()
    if isinstance(scenario, str) and scenario in files:
        text = files[scenario].read_text(encoding="utf-8")
        return parse_scenario(text, source=f"package:{scenario}.yaml", name=scenario)
    path = Path(scenario)
    if not path.is_file():
        if isinstance(scenario, str) and path.suffix not in (".yaml", ".yml"):
            choices = ", ".join(sorted(files))
            msg = f"unknown scenario {shorten(scenario)}: give a scenario file or one of {choices}"
            raise ConfigError(msg)
        raise ConfigError(f"{path}: no such scenario file")
    text = read_text(path, "scenario")
    return parse_scenario(text, source=str(path))


def parse_scenario(text: str, source: str = "<string>", name: str | None = None) -> Scenario:
    """Validate a scenario's YAML text.

    Args:
        text: The YAML document.
        source: Where it came from, for messages.
        name: The name it must declare (a shipped file must carry its file name).

    Raises:
        ConfigError: The text is not a valid scenario.
    """
    doc = load_yaml(text, source)
    top = Node(doc, "", source, document="the scenario").mapping(
        required=("name", "description", "mission"),
        optional=("summary", "seed", "onboard", "environment", "sensors", "faults"),
    )
    declared = top["name"].string()
    if name is not None and declared != name:
        raise top["name"].fail(f"the file's name {name!r}")
    description = top["description"].string()
    if "\n" in description.strip():
        raise top["description"].fail("one line")
    mission = _mission(top["mission"])
    faults = tuple(
        _fault(node, i, len(mission.gotos))
        for i, node in enumerate(top["faults"].items() if "faults" in top else [])
    )
    ids = [f.id for f in faults]
    duplicates = sorted({i for i in ids if ids.count(i) > 1})
    if duplicates:
        raise top["faults"].error(f"has duplicate ids: {', '.join(duplicates)}")
    return Scenario(
        name=declared,
        description=description.strip(),
        summary=" ".join(top["summary"].string().split()) if "summary" in top else "",
        seed=top["seed"].integer() if "seed" in top else 0,
        mission=mission,
        onboard=_onboard(top["onboard"]) if "onboard" in top else OnboardSpec(),
        environment=_environment(top["environment"]) if "environment" in top else EnvironmentSpec(),
        sensors=_sensors(top["sensors"]) if "sensors" in top else SensorSpecs(),
        faults=faults,
        source=source,
        sha256=hashlib.sha256(text.encode("utf-8")).hexdigest(),
    )


def _numbers(
    node: Node, defaults: DataclassInstance, **bounds: dict[str, float | bool]
) -> dict[str, float]:
    """Read a flat mapping of numbers over a dataclass's defaults."""
    names = tuple(f.name for f in dataclasses.fields(defaults))
    given = node.mapping(optional=names)
    out: dict[str, float] = {}
    for key, child in given.items():
        limits = bounds.get(key, {})
        out[key] = child.number(
            minimum=_bound(limits, "minimum"),
            maximum=_bound(limits, "maximum"),
            positive=bool(limits.get("positive", False)),
        )
    return out


def _bound(limits: dict[str, float | bool], key: str) -> float | None:
    value = limits.get(key)
    return None if value is None or isinstance(value, bool) else float(value)


_POSITIVE: dict[str, float | bool] = {"positive": True}
_NON_NEGATIVE: dict[str, float | bool] = {"minimum": 0.0}


def _params(node: Node, base: GoToParams) -> GoToParams:
    values = _numbers(node, base, **dict.fromkeys(base.__dataclass_fields__, _POSITIVE))
    merged = {**{k: getattr(base, k) for k in base.__dataclass_fields__}, **values}
    return GoToParams(**merged)


def _mission(node: Node) -> MissionSpec:
    m = node.mapping(required=("start", "waypoints"), optional=("task", "goto", "dwell_s", "laps"))
    start = m["start"].mapping(required=("x_m", "y_m", "yaw_deg"))
    params = _params(m["goto"], GoToParams()) if "goto" in m else GoToParams()
    waypoints = []
    nodes = m["waypoints"].items()
    if not nodes:
        raise m["waypoints"].fail("a list of at least one waypoint")
    for w in nodes:
        wf = w.mapping(required=("x_m", "y_m", "theta_deg"), optional=("name", "goto"))
        waypoints.append(
            Waypoint(
                name=wf["name"].string() if "name" in wf else "",
                goal=Goal(
                    x_m=wf["x_m"].number(),
                    y_m=wf["y_m"].number(),
                    theta_rad=math.radians(wf["theta_deg"].number(minimum=-360.0, maximum=360.0)),
                ),
                params=_params(wf["goto"], params) if "goto" in wf else params,
            )
        )
    return MissionSpec(
        task=m["task"].string() if "task" in m else "inspection",
        start_x_m=start["x_m"].number(),
        start_y_m=start["y_m"].number(),
        start_yaw_rad=math.radians(start["yaw_deg"].number(minimum=-360.0, maximum=360.0)),
        waypoints=tuple(waypoints),
        dwell_s=m["dwell_s"].number(minimum=0.0, maximum=600.0) if "dwell_s" in m else 2.0,
        laps=m["laps"].integer(minimum=1) if "laps" in m else 1,
    )


_SUPERVISOR_KEYS = ("zcrit", "zzcrit", "zmin", "xcrit", "ycrit", "w")


def _onboard(node: Node) -> OnboardSpec:
    o = node.mapping(optional=("abort_after_timeout_s", "link_loss_hold_s", "supervisor"))
    abort = None
    if "abort_after_timeout_s" in o and not o["abort_after_timeout_s"].is_null():
        abort = o["abort_after_timeout_s"].number(minimum=0.0)
    hold = None
    if "link_loss_hold_s" in o and not o["link_loss_hold_s"].is_null():
        hold = o["link_loss_hold_s"].number(positive=True)
    publish, ignore, thresholds = False, False, {}
    if "supervisor" in o:
        s = o["supervisor"].mapping(optional=("publish_mode", "ignore_timeout", *_SUPERVISOR_KEYS))
        publish = s["publish_mode"].boolean() if "publish_mode" in s else False
        ignore = s["ignore_timeout"].boolean() if "ignore_timeout" in s else False
        for key in _SUPERVISOR_KEYS:
            if key in s:
                thresholds[key] = (
                    float(s[key].integer()) if key == "w" else s[key].number(minimum=0.0)
                )
    return OnboardSpec(
        abort_after_timeout_s=abort,
        link_loss_hold_s=hold,
        publish_mode=publish,
        supervisor=MappingProxyType(thresholds),
        ignore_timeout=ignore,
    )


def _environment(node: Node) -> EnvironmentSpec:
    e = node.mapping(optional=("current_mps", "wind", "waves"))
    east = north = 0.0
    if "current_mps" in e:
        c = e["current_mps"].mapping(optional=("east", "north"))
        east = c["east"].number(minimum=-2.0, maximum=2.0) if "east" in c else 0.0
        north = c["north"].number(minimum=-2.0, maximum=2.0) if "north" in c else 0.0
    wind = None
    if "wind" in e and not e["wind"].is_null():
        w = e["wind"].mapping(
            required=("speed_mps", "from_deg"), optional=("gust_std_mps", "gust_tau_s")
        )
        wind = WindSpec(
            speed_mps=w["speed_mps"].number(minimum=0.0, maximum=25.0),
            from_deg=w["from_deg"].number(minimum=-360.0, maximum=360.0),
            gust_std_mps=w["gust_std_mps"].number(minimum=0.0) if "gust_std_mps" in w else 0.0,
            gust_tau_s=w["gust_tau_s"].number(positive=True) if "gust_tau_s" in w else 5.0,
        )
    waves = EnvironmentSpec()
    if "waves" in e:
        v = e["waves"].mapping(optional=("surge_std_n", "yaw_std_nm", "tau_s"))
        waves = EnvironmentSpec(
            wave_surge_std_n=v["surge_std_n"].number(minimum=0.0) if "surge_std_n" in v else 1.0,
            wave_yaw_std_nm=v["yaw_std_nm"].number(minimum=0.0) if "yaw_std_nm" in v else 0.25,
            wave_tau_s=v["tau_s"].number(positive=True) if "tau_s" in v else 4.0,
        )
    return EnvironmentSpec(
        current_east_mps=east,
        current_north_mps=north,
        wind=wind,
        wave_surge_std_n=waves.wave_surge_std_n,
        wave_yaw_std_nm=waves.wave_yaw_std_nm,
        wave_tau_s=waves.wave_tau_s,
    )


_RATE = {"positive": True, "maximum": 100.0}
_LATENCY = {"minimum": 0.0, "maximum": 990.0}


def _rate_latency(node: Node, values: dict[str, float]) -> None:
    """Rates must divide the 100 Hz simulation step, latencies be whole steps of 10 ms."""
    if "rate_hz" in values:
        every = 100.0 / values["rate_hz"]
        if abs(every - round(every)) > 1e-9:
            raise node.mapping(optional=tuple(values))["rate_hz"].fail(
                "100 Hz divided by a whole number (100, 50, 20, 10, 5, 1...)"
            )
    if (
        "latency_ms" in values
        and abs(values["latency_ms"] / 10.0 - round(values["latency_ms"] / 10.0)) > 1e-9
    ):
        raise node.mapping(optional=tuple(values))["latency_ms"].fail("a multiple of 10 ms")


def _sensor(node: Node, base: _Spec, **bounds: dict[str, float | bool]) -> _Spec:
    values = _numbers(node, base, rate_hz=_RATE, latency_ms=_LATENCY, **bounds)
    _rate_latency(node, values)
    return dataclasses.replace(base, **values)


def _sensors(node: Node) -> SensorSpecs:
    s = node.mapping(
        optional=("gps1", "gps2", "imu", "compass", "battery", "heartbeat", "odometry")
    )
    base = SensorSpecs()
    noise = {
        "noise_m": _NON_NEGATIVE,
        "alt_noise_m": _NON_NEGATIVE,
        "noise_deg": _NON_NEGATIVE,
        "accel_noise_mps2": _NON_NEGATIVE,
        "gyro_noise_radps": _NON_NEGATIVE,
        "yaw_noise_deg": _NON_NEGATIVE,
    }
    gps1 = _sensor(s["gps1"], base.gps1, **noise) if "gps1" in s else base.gps1
    gps2 = _sensor(s["gps2"], base.gps2, **noise) if "gps2" in s else base.gps2
    imu = _sensor(s["imu"], base.imu, **noise) if "imu" in s else base.imu
    compass = _sensor(s["compass"], base.compass, **noise) if "compass" in s else base.compass
    battery = base.battery
    if "battery" in s:
        battery = _sensor(
            s["battery"],
            base.battery,
            noise_v=_NON_NEGATIVE,
            capacity_ah=_POSITIVE,
            start_soc={"minimum": 0.0, "maximum": 1.0},
            hotel_a=_NON_NEGATIVE,
            full_thrust_a=_NON_NEGATIVE,
            resistance_ohm=_NON_NEGATIVE,
            ocv_empty_v=_POSITIVE,
            ocv_span_v=_NON_NEGATIVE,
            cutoff_v=_NON_NEGATIVE,
            restart_v=_NON_NEGATIVE,
            restart_s=_NON_NEGATIVE,
        )
        if battery.restart_v < battery.cutoff_v:
            raise s["battery"].error("restart_v must be at least cutoff_v")
    heartbeat = base.heartbeat
    if "heartbeat" in s:
        heartbeat = _sensor(
            s["heartbeat"], base.heartbeat, loss_prob={"minimum": 0.0, "maximum": 1.0}
        )
    odometry = base.odometry
    if "odometry" in s:
        odometry = _sensor(
            s["odometry"],
            base.odometry,
            dr_drift_mps=_NON_NEGATIVE,
            gps_tau_s=_POSITIVE,
            compass_tau_s=_POSITIVE,
            jump_gate_m=_POSITIVE,
            feedback_noise=_NON_NEGATIVE,
        )
    return SensorSpecs(
        gps1=gps1,
        gps2=gps2,
        imu=imu,
        compass=compass,
        battery=battery,
        heartbeat=heartbeat,
        odometry=odometry,
    )


def _fault(node: Node, index: int, n_gotos: int) -> FaultSpec:
    f = node.mapping(
        required=("target", "mode", "start_s"),
        optional=("id", "goto", "phase", "duration_s", "repeat", "params", "expect"),
    )
    target = f["target"].choice(*TARGETS)
    kind = _KIND_OF_TARGET[target]
    modes = _MODES[kind]
    mode = f["mode"].choice(*modes)
    defaults = modes[mode]
    params: dict[str, float] = {}
    given = f["params"].mapping(optional=tuple(defaults)) if "params" in f else {}
    for key, default in defaults.items():
        if key in given:
            params[key] = given[key].number()
        elif default is None:
            raise ConfigError(f"{node.source}: missing key {node.path}.params.{key}")
        else:
            params[key] = default
    _check_params(f.get("params", node), target, mode, params)
    goto = f["goto"].integer(minimum=1) if "goto" in f else 1
    if goto > n_gotos:
        raise f["goto"].fail(f"at most the mission's {n_gotos} GoTo(s)")
    duration = None
    if "duration_s" in f and not f["duration_s"].is_null():
        duration = f["duration_s"].number(positive=True)
    count, every, jitter = 1, 0.0, 0.0
    if "repeat" in f:
        r = f["repeat"].mapping(required=("count", "every_s"), optional=("jitter_s",))
        count = r["count"].integer(minimum=1)
        every = r["every_s"].number(positive=True)
        jitter = r["jitter_s"].number(minimum=0.0) if "jitter_s" in r else 0.0
        if duration is None and count > 1:
            raise r["count"].error("cannot repeat a fault that lasts to the end (no duration_s)")
        if duration is not None and every - duration <= 2.0 * jitter:
            raise r["every_s"].fail(
                f"more than duration_s + 2 * jitter_s ({duration + 2.0 * jitter:g}) so that "
                "occurrences never overlap"
            )
    affects: tuple[str, ...] = ()
    persistence = "intermittent" if duration is not None else "permanent"
    source = "software" if target.startswith("software.") else "hardware"
    note = ""
    if "expect" in f:
        x = f["expect"].mapping(optional=("affects", "persistence", "source", "note"))
        if "affects" in x:
            affects = tuple(item.choice(*PRIMITIVES) for item in x["affects"].items())
        if "persistence" in x:
            persistence = x["persistence"].choice("intermittent", "permanent")
        if "source" in x:
            source = x["source"].choice("hardware", "software")
        if "note" in x:
            note = " ".join(x["note"].string().split())
    return FaultSpec(
        id=f["id"].string() if "id" in f else f"F{index + 1}",
        target=target,
        mode=mode,
        params=MappingProxyType(params),
        goto=goto,
        phase=f["phase"].choice(*PHASES) if "phase" in f else None,
        start_s=f["start_s"].number(minimum=0.0),
        duration_s=duration,
        count=count,
        every_s=every,
        jitter_s=jitter,
        affects=affects,
        persistence=persistence,
        source=source,
        note=note,
    )


def _check_params(where: Node, target: str, mode: str, params: dict[str, float]) -> None:
    if mode == "gain" and not 0.0 <= params["gain"] <= 2.0:
        raise where.error(f"gain must be within 0 and 2, got {params['gain']!r}")
    if (
        mode == "stuck"
        and target.startswith("thruster")
        and not (math.isnan(params["value"]) or -1.0 <= params["value"] <= 1.0)
    ):
        raise where.error(f"value must be within -1 and 1, got {params['value']!r}")
    if mode == "jump" and params["offset_east_m"] == params["offset_north_m"] == 0.0:
        raise where.error("a jump needs offset_east_m or offset_north_m")
    if mode == "noise" and params["noise_deg"] <= 0.0:
        raise where.error(f"noise_deg must be > 0, got {params['noise_deg']!r}")
    if mode == "spikes" and (params["spike_rate_hz"] <= 0.0 or params["spike_mps2"] <= 0.0):
        raise where.error("spike_mps2 and spike_rate_hz must be > 0")
    if mode == "sag":
        if params["resistance_factor"] < 1.0 or params["ocv_drop_v"] < 0.0:
            raise where.error("resistance_factor must be >= 1 and ocv_drop_v >= 0")
        if params["resistance_factor"] == 1.0 and params["ocv_drop_v"] == 0.0:
            raise where.error("a sag needs resistance_factor > 1 or ocv_drop_v > 0")
