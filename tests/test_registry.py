"""Controllers by name: a registered controller is one a flight file may name."""

from __future__ import annotations

import pytest

from slungload.control import registry
from slungload.derive.errors import UserError
from slungload.flight import setup
from slungload.scenarios.flight import SCENARIO_DIR, load_scenario


@pytest.fixture
def clean_registry(monkeypatch):
    monkeypatch.setattr(registry, "CONTROLLERS", dict(registry.CONTROLLERS))
    monkeypatch.setattr(setup, "CONTROLLERS", registry.CONTROLLERS)
    return registry.CONTROLLERS


def _flight(tmp_path, controller: str, compare: str = "[]"):
    text = (SCENARIO_DIR / "paper-two-quad.toml").read_text()
    assert 'controller = "lqt"' in text
    path = tmp_path / "mine.toml"
    path.write_text(text.replace('controller = "lqt"',
                                 f'controller = "{controller}"\ncompare = {compare}', 1)
                    .replace('compare = ["lqr"]\n', ""))
    return path


def test_a_registered_controller_can_be_named_in_a_file(tmp_path, clean_registry):
    path = _flight(tmp_path, "mine", '["lqt"]')
    with pytest.raises(UserError, match=r"mine.toml: controller: unknown controller 'mine'; "
                       r"choose one of lqt, lqr, tvlqr, nmpc \(register your own"):
        load_scenario(path)
    registry.register_controller("mine", setup.CONTROLLERS["lqt"])
    s = load_scenario(path)
    assert s.controller == "mine" and s.compare == ("lqt",)
    # ... and it flies: the factory is the LQT's, so the flight is the LQT flight.
    prepared = setup.prepare(s)
    assert type(prepared.law.controller).__name__ == "LQTController"


def test_built_in_names_and_bad_names_are_refused(clean_registry):
    with pytest.raises(ValueError, match="'lqt' is a built-in controller"):
        registry.register_controller("lqt", lambda s: None)
    for bad in ("", "Mine", "1st", "a-b", "x" * 33, None):
        with pytest.raises(ValueError, match="lower-case letters"):
            registry.register_controller(bad, lambda s: None)
    assert registry.controller_names() == ("lqt", "lqr", "tvlqr", "nmpc")
