"""CLI option parsing shared by the commands and the benchmark scripts."""

import os

import pytest

from coronarybench.cli.options import check_out_dir, parse_overrides, parse_value, slug
from coronarybench.errors import InputError


def test_set_values_are_typed():
    assert parse_value("3") == 3 and isinstance(parse_value("3"), int)
    assert parse_value("2.5e-3") == pytest.approx(2.5e-3)
    assert parse_value("True") is True and parse_value("false") is False
    assert parse_value("None") is None
    assert parse_value("workhorse-sb") == "workhorse-sb"
    assert parse_overrides(("a=1", "b=x=y")) == {"a": 1, "b": "x=y"}


def test_a_set_without_equals_is_an_input_error():
    with pytest.raises(InputError, match="key=value"):
        parse_overrides(("motion",))


def test_out_dir_is_created_and_an_unwritable_one_is_named(tmp_path):
    assert check_out_dir(str(tmp_path / "a" / "b")).is_dir()
    blocker = tmp_path / "file"
    blocker.write_text("")
    with pytest.raises(InputError, match="not writable") as err:
        check_out_dir(str(blocker / "sub"))
    assert str(blocker) in str(err.value)
    if os.geteuid() != 0:  # root writes through permissions
        ro = tmp_path / "ro"
        ro.mkdir(mode=0o500)
        with pytest.raises(InputError):
            check_out_dir(str(ro))


def test_slug_keeps_file_name_characters():
    assert slug("vmr:/data/0063_1001") == "vmr-data-0063_1001"
    assert slug("///") == "dataset"
