"""A study config saved with a UTF-8 byte-order mark (as editors on Windows do) reads as without one."""

import codecs

import pytest
from conftest import config_text

from soilstudy import study
from soilstudy.errors import ConfigError


def _config_text() -> str:
    # the standard config, its lab data found from anywhere
    return config_text("study.toml")


def test_a_config_with_a_byte_order_mark_reads_as_without_one(tmp_path):
    plain, bom = tmp_path / "plain.toml", tmp_path / "bom.toml"
    plain.write_text(_config_text(), encoding="utf-8")
    bom.write_bytes(codecs.BOM_UTF8 + _config_text().encode("utf-8"))
    assert bom.read_bytes()[:3] == b"\xef\xbb\xbf"
    a, b = study.load_config(plain), study.load_config(bom)
    assert b.name == a.name == "default" and b.space == a.space and b.fixed == a.fixed
    assert b.goals == a.goals and b.extension == a.extension


def test_a_config_that_is_not_utf8_fails_with_one_line_saying_so(tmp_path):
    p = tmp_path / "latin1.toml"
    p.write_bytes(_config_text().replace("# The study space", "# Die Böden").encode("latin-1"))
    with pytest.raises(ConfigError, match="not UTF-8 text"):
        study.load_config(p)
    with pytest.raises(ConfigError, match="config file not found"):
        study.load_config(tmp_path / "absent.toml")
