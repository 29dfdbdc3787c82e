"""Definition texts are parsed once per process: the same types each time, never shared state."""

from __future__ import annotations

from safety_audit.readers import _decode

POINT = "float64 x\nfloat64 y\nfloat64 z\n"


def test_a_definition_parsed_twice_gives_the_same_types_and_a_fresh_dict() -> None:
    _decode._parse_cached.cache_clear()
    first = _decode._parse_definition("geometry_msgs/msg/Point", "msg", POINT)
    first["tampered/msg/Type"] = first["geometry_msgs/msg/Point"]
    second = _decode._parse_definition("geometry_msgs/msg/Point", "msg", POINT)
    assert "tampered/msg/Type" not in second
    assert second == _decode._parse_uncached("geometry_msgs/msg/Point", "msg", POINT)
    assert _decode._parse_cached.cache_info().hits == 1


def test_a_long_definition_is_not_kept() -> None:
    _decode._parse_cached.cache_clear()
    long_text = POINT + "#" + "x" * _decode._PARSED_CHARS + "\n"
    parsed = _decode._parse_definition("geometry_msgs/msg/Point", "msg", long_text)
    assert "geometry_msgs/msg/Point" in parsed
    assert _decode._parse_cached.cache_info().currsize == 0
