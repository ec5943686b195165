"""One home per default (issue 36 item 4): the training configs' defaults live in the
dataclasses (:class:`PPOSettings`, :class:`TrainingConfig`, :class:`GeneralistConfig`), the
shipped ``default.yaml`` is checked equal to them, and a partial config file gets the shipped
attacker."""

from dataclasses import fields, replace
from pathlib import Path

import pytest

from baselines.attackers.generalist import GeneralistConfig
from baselines.attackers.ppo import TRAINING_DIR, TrainingConfig
from baselines.attackers.settings import PPOSettings
from secenv.cli import main
from secenv.errors import ConfigError
from secenv.inputs import load_yaml
from secenv.plan import load_plan

#: the shipped per-plan attacker (docs/learned_attackers.md, README): the chain filter, the
#: aim prior, the best of 200 validation episodes kept, 500,000 steps
SHIPPED = {
    "check_filter": "chain",
    "action_prior": "aim",
    "validation_episodes": 200,
    "timesteps": 500_000,
}


def _names(cls) -> list[str]:
    return [f.name for f in fields(cls)]


def test_shipped_yaml_equals_the_dataclass_defaults_field_by_field():
    data = load_yaml(TRAINING_DIR / "default.yaml")
    # the file lists every setting (it is the commented reference) and nothing else
    assert sorted(data) == sorted(_names(TrainingConfig))
    default = TrainingConfig()
    for name in _names(TrainingConfig):
        assert data[name] == getattr(default, name), name
    assert TrainingConfig.load("default") == default


def test_the_defaults_are_the_documented_shipped_attacker():
    default = TrainingConfig()
    assert {k: getattr(default, k) for k in SHIPPED} == SHIPPED


@pytest.mark.parametrize("path", sorted(TRAINING_DIR.glob("*.yaml")), ids=lambda p: p.stem)
def test_every_shipped_training_config_loads(path):
    cfg = TrainingConfig.load(path)
    assert TrainingConfig.load(path.stem) == cfg
    assert load_plan(cfg.plan).digest()  # its plan resolves from any directory


def test_a_file_with_only_timesteps_is_the_shipped_attacker_with_that_budget(tmp_path):
    f = tmp_path / "budget.yaml"
    f.write_text("timesteps: 4096\n")
    cfg = TrainingConfig.load(f)
    assert cfg == replace(TrainingConfig.load("default"), timesteps=4096)
    assert {k: getattr(cfg, k) for k in SHIPPED} == {**SHIPPED, "timesteps": 4096}
    # an empty file is the shipped config
    f.write_text("# nothing set\n")
    assert TrainingConfig.load(f) == TrainingConfig()


def _fake_train(monkeypatch) -> list[TrainingConfig]:
    import baselines.attackers.ppo as ppo

    seen: list[TrainingConfig] = []

    def fake_train(cfg, out, resume=False):
        seen.append(cfg)
        return Path(out) / "model.zip"

    monkeypatch.setattr(ppo, "train", fake_train)
    return seen


def test_train_command_gives_the_shipped_attacker(tmp_path, monkeypatch):
    """``secenv train`` with no config, with ``--plan``, and with a file setting only
    ``timesteps``: the shipped settings, with the plan or budget given."""
    seen = _fake_train(monkeypatch)
    monkeypatch.chdir(tmp_path)
    Path("budget.yaml").write_text("timesteps: 4096\n")
    assert main(["train", "--out", "a"]) == 0
    assert main(["train", "--plan", "thesis_4_5_1_naive", "--out", "b"]) == 0
    assert main(["train", "--config", "budget.yaml", "--out", "c"]) == 0
    plain, planned, budget = seen
    assert plain == TrainingConfig()
    assert replace(planned, plan=TrainingConfig().plan) == TrainingConfig()
    assert load_plan(planned.plan).digest() == load_plan("thesis_4_5_1_naive").digest()
    assert budget == replace(TrainingConfig(), timesteps=4096)


@pytest.mark.parametrize("cls", [TrainingConfig, GeneralistConfig])
def test_unknown_settings_are_an_error_naming_them(cls):
    with pytest.raises(ConfigError, match=r"here\.yaml: unknown .*\['learning_rat'\]"):
        cls.from_mapping({"timesteps": 10, "learning_rat": 0.1}, "here.yaml")
    with pytest.raises(ConfigError, match=r"here\.yaml: timesteps must be an integer >= 1"):
        cls.from_mapping({"timesteps": 0}, "here.yaml")
    with pytest.raises(ConfigError, match="expected a mapping"):
        cls.from_mapping([1, 2], "here.yaml")


def test_the_ppo_settings_are_declared_once_and_shared():
    ppo = _names(PPOSettings)
    assert len(ppo) >= 12
    for cls in (TrainingConfig, GeneralistConfig):
        assert issubclass(cls, PPOSettings) and _names(cls)[: len(ppo)] == ppo
    # the generalist's own defaults for many plans; the rest are the per-plan ones
    many, one = GeneralistConfig(), TrainingConfig()
    differ = {k for k in ppo if getattr(many, k) != getattr(one, k)}
    assert differ == {"timesteps", "net_arch", "checkpoint_every"}


@pytest.mark.parametrize(
    "change",
    [
        {"learning_rate": 0.0},
        {"gamma": 1.5},
        {"seed": -1},
        {"seed": 2**32},
        {"n_steps": 2.0},
        {"net_arch": [64, 0]},
        {"ent_coef": float("nan")},
        {"batch_size": True},
    ],
    ids=repr,
)
@pytest.mark.parametrize("cls", [TrainingConfig, GeneralistConfig])
def test_ppo_settings_are_checked_alike(cls, change):
    (name,) = change
    with pytest.raises(ConfigError, match=name):
        cls(**change)
    with pytest.raises(ConfigError, match=name):  # replace() checks too
        replace(cls(), **change)


@pytest.mark.parametrize(
    "change",
    [
        {"slots": 0},
        {"per_slot": 1.5},
        {"checks": 0},
        {"regions": -1},
        {"validation_plans": 0},
        {"validation_episodes": 0},
        {"train_secured": -2},
        {"held_out_vulnerable": "40"},
        {"deviation_certificate": "no"},
        {"family": "easy"},
        {"prior_init": 1},
        {"select_against_prior": "yes"},
        {"log_std_init": float("nan")},
    ],
    ids=repr,
)
def test_generalist_settings_are_checked(change):
    (name,) = change
    with pytest.raises(ConfigError, match=name):
        GeneralistConfig(**change)


def test_net_arch_is_one_type():
    assert GeneralistConfig(net_arch=(16,)).net_arch == [16]
    assert TrainingConfig(net_arch=(32, 32)) == TrainingConfig(net_arch=[32, 32])
