"""Scene names print as themselves: no NUL, newlines, bidi overrides or other invisibles."""
from __future__ import annotations

import pytest

import herodb
from factories import small_house
from herodb.errors import InvalidArgument


@pytest.mark.parametrize("name", ["a\x00b", "two\nlines", "tab\there", "evil\u202egnp.exe",
                                  "zero\u200bwidth", "\u2066isolate", " padded", "padded ",
                                  "", "x" * 201, "line\u2028sep"])
def test_spoofing_names_are_refused(tmp_path, name):
    with herodb.open(tmp_path / "db") as db:
        with pytest.raises(InvalidArgument, match="scene name") as info:
            db.write_scene(name, small_house(5))
        assert info.value.field == "name"
        assert db.scenes() == []


@pytest.mark.parametrize("name", ["kitchen", "Wohnung 3 – Küche", "部屋-1", "a.b_c"])
def test_ordinary_names_are_kept(tmp_path, name):
    with herodb.open(tmp_path / "db") as db:
        db.write_scene(name, small_house(5))
        assert [s.name for s in db.scenes()] == [name]
