"""Config validation (unknown keys and wrong types name the key) and the committed configs."""

from pathlib import Path

import pytest

from reconfig.cli import main
from train import config as train_config
from train.config import ConfigError

EXPERIMENTS = Path(__file__).resolve().parents[2] / "experiments"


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
        ("algo.lr_actor=-1e-3", "algo.lr_actor: must be > 0"),
        ("algo.lr_actor=nan", "algo.lr_actor: must be a finite number, got nan"),
        ("algo.lr_critic=inf", "algo.lr_critic: must be a finite number, got inf"),
        ("imitation.lr=0", "imitation.lr: must be > 0"),
        ("algo.disc_lr=0.0", "algo.disc_lr: must be > 0"),
        ("algo.ent_coef=-inf", "algo.ent_coef: must be a finite number"),
        ("algo.vf_coef=-0.5", "algo.vf_coef: must be >= 0"),
        ("algo.max_grad_norm=0", "algo.max_grad_norm: must be > 0"),
        ("algo.tau=0", "algo.tau: must be > 0"),
        ("env.step_cost=nan", "env.step_cost: must be a finite number"),
        ("train.seed=-1", "train.seed: must be >= 0"),
        ("env.goals=-3", "env.goals: must be >= 0"),
        ("train.total_steps=99999999999999999999", "train.total_steps: must be at most"),
        ("train.total_steps=1" + "0" * 5000, "number too large"),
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


def _write(path: Path, text: str) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    return path


def test_toml_paths_are_relative_to_the_file_and_overrides_to_the_working_dir(tmp_path, monkeypatch):
    suite = _write(tmp_path / "cfg" / "suites" / "s.json", "{}")
    _write(tmp_path / "other.json", "{}")
    config_path = _write(tmp_path / "cfg" / "run.toml", '[env]\nsuite = "suites/s.json"\nheldout = "suites/s.json"\n')
    monkeypatch.chdir(tmp_path)
    config = train_config.load(Path("cfg/run.toml"))
    assert Path(config.env.suite).resolve() == suite.resolve()
    assert Path(config.env.heldout).resolve() == suite.resolve()
    config = train_config.load(config_path, ['env.heldout="other.json"'])
    assert config.env.heldout == "other.json"  # --set: the working directory
    monkeypatch.chdir(tmp_path / "cfg")
    assert Path(train_config.load(config_path).env.suite).resolve() == suite.resolve()


@pytest.mark.parametrize("key", ["env.suite", "env.heldout", "imitation.expert"])
def test_a_missing_input_file_is_caught_at_load_naming_the_key(tmp_path, key):
    with pytest.raises(ConfigError, match=rf"{key}: .*nosuch.json: no such file"):
        train_config.load(None, [f'{key}="{tmp_path / "nosuch.json"}"'])
    with pytest.raises(ConfigError, match=rf"{key}: .*: not a regular file"):
        train_config.load(None, [f'{key}="{tmp_path}"'])


def test_unreadable_config_files_get_one_line(tmp_path):
    bad = _write(tmp_path / "latin1.toml", "x")
    bad.write_bytes(b'[train]\nout = "caf\xe9"\n')
    with pytest.raises(ConfigError, match="latin1.toml: not UTF-8 text"):
        train_config.load(bad)
    with pytest.raises(ConfigError, match="missing.toml: no such file"):
        train_config.load(tmp_path / "missing.toml")
    with pytest.raises(ConfigError, match="not a regular file"):
        train_config.load(tmp_path)
    big = _write(tmp_path / "big.toml", "# " + "x" * train_config.MAX_CONFIG_BYTES)
    with pytest.raises(ConfigError, match="big.toml: larger than"):
        train_config.load(big)
    huge = _write(tmp_path / "huge.toml", "[train]\nseed = 1" + "0" * 5000 + "\n")
    with pytest.raises(ConfigError, match="huge.toml: not valid TOML"):
        train_config.load(huge)


def test_changed_keys_name_what_differs_and_which_are_safe():
    old = train_config.load(None).to_dict()
    new = train_config.load(None, ["algo.lr_actor=3e-4", "env.heldout=\"\"", "train.shard=\"none\"",
                                   "train.out=\"elsewhere\""]).to_dict()
    assert train_config.changed_keys(old, new) == ["algo.lr_actor", "train.shard"]
    assert train_config.unsafe_changes(["algo.lr_actor", "train.shard", "env.heldout"]) == ["algo.lr_actor"]


def test_env_params_are_built_from_the_env_table_by_field_name():
    import dataclasses

    from envs.env import EnvParams
    from train.data import env_params

    assert {f.name for f in dataclasses.fields(EnvParams)} <= {f.name for f in dataclasses.fields(train_config.EnvConfig)}
    config = train_config.load(None, ["env.illegal_penalty=0.25", "env.step_cost=0.5"], check_files=False)
    params = env_params(config.env)
    assert (params.illegal_penalty, params.step_cost, params.max_steps) == (0.25, 0.5, config.env.max_steps)
    with pytest.raises(ConfigError, match="env.illegal_penalty: must be >= 0"):
        train_config.load(None, ["env.illegal_penalty=-1"], check_files=False)
