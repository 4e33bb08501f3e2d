"""Config loading: YAML + dotted overrides, unknown keys, types, ranges, round trips."""

from __future__ import annotations

from dataclasses import dataclass, field

import pytest

from rl_bridge.config import from_dict, load_config, make_parser, param, save_config, to_dict
from rl_bridge.errors import ConfigError


@dataclass
class OptimConfig:
    lr: float = param(3e-4, "learning rate", gt=0)
    epochs: int = param(10, "passes over the data", ge=1)
    schedule: str = param("cosine", "lr schedule", choices=["cosine", "constant"])


@dataclass
class DemoConfig:
    out: str = param("runs/demo", "run directory")
    init: str | None = param(None, "checkpoint to start from")
    optim: OptimConfig = field(default_factory=OptimConfig)
    families: list[str] = param(["clear"], "scenario families")


def test_defaults_file_and_overrides_layer_in_order(tmp_path):
    yaml = tmp_path / "c.yaml"
    yaml.write_text("optim:\n  lr: 0.01\n  epochs: 3\nout: runs/file\n")
    cfg = load_config(DemoConfig, yaml, ["optim.lr=1e-4", "families=[clear,parked]"])
    assert cfg.optim.lr == pytest.approx(1e-4)
    assert cfg.optim.epochs == 3
    assert cfg.out == "runs/file"
    assert cfg.families == ["clear", "parked"]
    assert cfg.optim.schedule == "cosine"


@pytest.mark.parametrize(
    ("override", "expected"),
    [
        ("optim.lrr=1", "unknown config key 'optim.lrr'; did you mean 'optim.lr'?"),
        ("optm.lr=1", "unknown config key 'optm'; did you mean 'optim'?"),
        ("optim.lr=fast", "config key 'optim.lr'"),
        ("optim.epochs=2.5", "config key 'optim.epochs'"),
        ("optim.epochs=0", "config key 'optim.epochs': 0 is out of range; it must be >= 1"),
        ("optim.lr=0", "it must be > 0"),
        ("optim.schedule=step", "'step' is not one of 'cosine', 'constant'"),
        ("optim.lr", "must look like key=value"),
    ],
)
def test_bad_overrides_name_the_key_and_what_is_allowed(override, expected):
    with pytest.raises(ConfigError) as err:
        load_config(DemoConfig, None, [override])
    assert expected in str(err.value)


def test_unknown_key_in_yaml_is_rejected(tmp_path):
    yaml = tmp_path / "c.yaml"
    yaml.write_text("optim:\n  epoch: 3\n")
    with pytest.raises(ConfigError, match=r"did you mean 'optim\.epochs'"):
        load_config(DemoConfig, yaml, [])


def test_missing_and_malformed_files(tmp_path):
    with pytest.raises(ConfigError, match="does not exist"):
        load_config(DemoConfig, tmp_path / "nope.yaml", [])
    bad = tmp_path / "bad.yaml"
    bad.write_text("optim: [unclosed\n")
    with pytest.raises(ConfigError, match="not valid YAML"):
        load_config(DemoConfig, bad, [])


def test_resolved_config_round_trips_through_run_dir_and_dict(tmp_path):
    cfg = load_config(DemoConfig, None, ["optim.lr=0.5", "init=a.pt"])
    path = save_config(cfg, tmp_path / "run")
    assert path.name == "config.yaml"
    assert load_config(DemoConfig, path, []) == cfg
    assert from_dict(DemoConfig, to_dict(cfg)) == cfg


def test_help_lists_every_key_with_its_rules(capsys):
    parser = make_parser(DemoConfig, "demo script")
    with pytest.raises(SystemExit):
        parser.parse_args(["--help"])
    out = capsys.readouterr().out
    for key in ("optim.lr", "optim.epochs", "optim.schedule", "families", "init", "out"):
        assert key in out
    assert "[>= 1]" in out
    assert "one of cosine, constant" in out
