"""Config validation (unknown keys and wrong types name the key) and the committed configs."""

from pathlib import Path

import pytest

from reconfig.cli import main
from train import config as train_config
from train.config import ConfigError

EXPERIMENTS = Path(__file__).resolve().parent.parent / "experiments"


@pytest.mark.parametrize(
    "override, message",
    [
        ("algo.bogus=1", "algo.bogus: unknown key"),
        ("nosuch.key=1", "nosuch: unknown table"),
        ('algo.gamma="high"', 'algo.gamma: expected a float, got "high"'),
        ("algo.gamma=1.5", "algo.gamma: must be within [0, 1]"),
        ("algo.num_envs=2.5", "algo.num_envs: expected an integer"),
        ("algo.num_envs=0", "algo.num_envs: must be > 0"),
        ("algo.name=dqn", "algo.name: must be one of"),
        ("network.shared=1", "network.shared: expected true or false"),
        ("network.channels=[8, -1]", "network.channels: must be a non-empty list of positive integers"),
        ('network.hidden=["a"]', "network.hidden[0]: expected an integer"),
        ("algo.lr_actor=-1e-3", "algo.lr_actor: must be >= 0"),
        ("algo.num_minibatches=5", "algo.num_minibatches: 5 does not divide"),
        ("algo.name=bc", "imitation.kind"),
        ("novalue", "expected key=value"),
    ],
)
def test_bad_values_are_rejected_naming_the_key(override, message):
    overrides = ["imitation.kind=\"gail\""] if override == "algo.name=bc" else []
    with pytest.raises(ConfigError) as err:
        train_config.load(None, overrides + [override])
    assert message in str(err.value)


def test_overrides_apply_and_keep_types():
    config = train_config.load(None, ["algo.lr_actor=3e-4", "network.channels=[8, 8]", "algo.name=sac"])
    assert config.algo.lr_actor == pytest.approx(3e-4)
    assert config.network.channels == (8, 8)
    assert config.algo.name == "sac"
    assert train_config.from_dict(config.to_dict()) == config


def test_toml_file_errors_name_the_file(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text("[algo]\ngama = 0.9\n")
    with pytest.raises(ConfigError, match=r"bad.toml: algo.gama: unknown key"):
        train_config.load(path)
    path.write_text("[algo\n")
    with pytest.raises(ConfigError, match="not valid TOML"):
        train_config.load(path)


@pytest.mark.parametrize("path", sorted(EXPERIMENTS.glob("*.toml")), ids=lambda p: p.name)
def test_committed_configs_are_valid(path):
    config = train_config.load(path)
    assert Path(EXPERIMENTS.parent / config.env.suite).is_file()


def test_paper_config_has_table_one_values():
    config = train_config.load(EXPERIMENTS / "paper.toml")
    a = config.algo
    assert (a.num_envs, a.gamma, a.batch_size, a.num_steps, a.buffer_size) == (32, 0.99, 64, 24, 480_000)
    assert config.train.total_steps == 400_000
    assert config.network.kind == "paper"


def test_cli_reports_a_bad_override_in_one_line(capsys):
    code = main(["train", "--config", str(EXPERIMENTS / "demo.toml"), "--set", "algo.gamma=2"])
    err = capsys.readouterr().err
    assert code == 2
    assert err.strip().count("\n") == 0 and "algo.gamma: must be within [0, 1]" in err
