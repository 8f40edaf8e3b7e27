"""The options object: validated once, one list of choices per field, read by the command line."""

from __future__ import annotations

import pytest

from anyorder.cli import build_parser
from anyorder.errors import InputError
from anyorder.options import CLASSES, ENGINES, MODES, ORACLES, STRATEGIES, CertifyOptions, OracleOptions


@pytest.mark.parametrize("bad, message", [
    ({"mode": "offline"}, "unknown mode"),
    ({"engine": "z3"}, "unknown engine"),
    ({"strategy": "random"}, "unknown strategy"),
    ({"classes": "some"}, "unknown classes"),
    ({"buffer": -1}, "buffer"),
    ({"buffer": True}, "buffer"),
    ({"max_plans": -1}, "plan cap"),
    ({"max_nodes": 1.5}, "node cap"),
    ({"counterexamples": 0}, "counterexamples"),
    ({"workers": 0}, "workers"),
    ({"time_limit": 0}, "time limit"),
    ({"oracle": "synthetic"}, "OracleOptions"),
])
def test_every_bad_field_is_refused_on_construction(bad, message):
    with pytest.raises(InputError, match=message):
        CertifyOptions(**bad)


@pytest.mark.parametrize("bad, message", [
    ({"kind": "physics"}, "unknown oracle"),
    ({"keep_probability": 1.5}, "keep-probability"),
    ({"seed": "x"}, "seed"),
    ({"resolution": 0.0}, "resolution"),
])
def test_bad_oracle_settings_are_refused(bad, message):
    with pytest.raises(InputError, match=message):
        OracleOptions(**bad)


def test_replace_validates_again_and_json_round_trips():
    opts = CertifyOptions(mode="qop", buffer=2, time_limit=5.0, oracle=OracleOptions("synthetic", 0.25, seed=3))
    assert CertifyOptions.from_json(opts.to_json()) == opts
    with pytest.raises(InputError, match="buffer"):
        opts.replace(buffer=-2)
    with pytest.raises(InputError, match="unknown certify options"):
        CertifyOptions.from_json({**opts.to_json(), "colour": "red"})
    with pytest.raises(AttributeError):
        opts.mode = "ndop"  # frozen


def _choices(command: str, flag: str) -> tuple[str, ...]:
    sub = next(a for a in build_parser()._actions if a.dest == "command").choices[command]
    return tuple(next(a for a in sub._actions if flag in a.option_strings).choices)


@pytest.mark.parametrize("command", ["certify", "batch"])
def test_the_command_line_offers_exactly_the_fields_choices(command):
    assert _choices(command, "--mode") == MODES
    assert _choices(command, "--engine") == ENGINES
    assert _choices(command, "--strategy") == STRATEGIES
    assert _choices(command, "--classes") == CLASSES
    assert _choices(command, "--oracle") == ORACLES
