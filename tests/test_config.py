import pytest

from rfob_cli.io.toml import load_config
from rfob_cli.errors import ConfigError

KEYS = {"mass", "k_env", "env"}


def test_keys_normalised(tmp_path):
    f = tmp_path / "c.toml"
    f.write_text('mass = 0.05\nk-env = 1e4\nenv = "stiff"\n')
    assert load_config(f, KEYS) == {"mass": 0.05, "k_env": 1e4, "env": "stiff"}


@pytest.mark.parametrize("text, pattern", [
    ("mass = ", r"not valid TOML"),
    ("colour = 1", r"unknown key 'colour'.*known keys: env, k-env, mass"),
    ("mass = [1, 2]", r"must be a number"),
    ('mass = "0.03"', r"key 'mass' .* must be a number, got '0.03'"),
    ("mass = true", r"must be a number, got True"),
    ("env = 3", r"key 'env' .* must be a string"),
    ("k-env = 1\nk_env = 2", r"given twice"),
])
def test_bad_files(tmp_path, text, pattern):
    f = tmp_path / "c.toml"
    f.write_text(text)
    with pytest.raises(ConfigError, match=pattern):
        load_config(f, KEYS)


def test_missing_file(tmp_path):
    with pytest.raises(ConfigError, match="cannot read"):
        load_config(tmp_path / "nope.toml", KEYS)
