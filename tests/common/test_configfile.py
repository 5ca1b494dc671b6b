"""The bottom layer's readers: one flag parser for TOML values and URL text, one check that an
output path can be written."""

from __future__ import annotations

import pytest

from common.configfile import parse_bool
from common.errors import UserError
from common.paths import check_writable, open_for_writing


@pytest.mark.parametrize("text, value", [
    (True, True), (False, False), ("1", True), ("0", False), ("TRUE", True), ("false", False),
    ("yes", True), ("No", False), ("on", True), ("off", False)])
def test_flags_in_every_spelling(text, value):
    assert parse_bool(text) is value


@pytest.mark.parametrize("bad", ["", "2", "enabled", 1, None])
def test_other_values_are_not_flags(bad):
    with pytest.raises(ValueError):
        parse_bool(bad)


def test_an_output_path_that_cannot_be_written_is_one_line(tmp_path):
    (tmp_path / "file").write_text("x")
    with pytest.raises(UserError, match=r"^--out .*/file/s.csv: cannot write: .*/file is a "
                                        r"file, not a directory$"):
        check_writable(tmp_path / "file" / "s.csv", "--out")
    with pytest.raises(UserError, match=r"^--record .*: is a directory$"):
        check_writable(tmp_path, "--record")
    with open_for_writing(tmp_path / "new" / "deeper" / "s.csv", "--out") as f:
        f.write("ok")
    assert (tmp_path / "new" / "deeper" / "s.csv").read_text() == "ok"
