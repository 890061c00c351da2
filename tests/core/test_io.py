from __future__ import annotations

import pytest

from depthbench.core.io import atomic_dir, atomic_path, write_text_atomic


def test_atomic_path_renames_on_success(tmp_path):
    target = tmp_path / "sub" / "out.txt"
    with atomic_path(target) as tmp:
        tmp.write_text("hello")
        assert tmp.name == "out.txt.partial" and not target.exists()
    assert target.read_text() == "hello" and not tmp.exists()


def test_atomic_path_leaves_nothing_on_error(tmp_path):
    target = tmp_path / "out.txt"
    target.write_text("old")
    with pytest.raises(ValueError):
        with atomic_path(target) as tmp:
            tmp.write_text("half")
            raise ValueError("boom")
    assert target.read_text() == "old" and not (tmp_path / "out.txt.partial").exists()


def test_atomic_dir(tmp_path):
    target = tmp_path / "seq"
    with atomic_dir(target) as tmp:
        (tmp / "a").write_text("1")
    with pytest.raises(RuntimeError):
        with atomic_dir(target) as tmp:
            (tmp / "b").write_text("2")
            raise RuntimeError
    assert sorted(p.name for p in target.iterdir()) == ["a"]
    with atomic_dir(target) as tmp:
        (tmp / "c").write_text("3")
    assert sorted(p.name for p in target.iterdir()) == ["c"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["seq"]


def test_write_text_atomic(tmp_path):
    write_text_atomic(tmp_path / "x.txt", "abc")
    assert (tmp_path / "x.txt").read_text() == "abc"


def test_input_errors_survive_pickling():
    import pickle

    from depthbench.core.errors import FormatError, InputError

    for err in (InputError("a/b.csv", "bad header", line=3), FormatError("x.h5", "missing /camera/K")):
        back = pickle.loads(pickle.dumps(err))
        assert type(back) is type(err) and str(back) == str(err) and back.line == err.line
