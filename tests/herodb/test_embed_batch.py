"""Concurrent text embeddings go to the model in batches: texts that arrive while one model
call runs are embedded together in the next, each caller gets its own text's vector, and a
bad text fails only its own caller."""
from __future__ import annotations

import threading
import time

import numpy as np
import pytest

from herodb.embed.batch import TextBatcher
from herodb.errors import InvalidArgument


class GatedEmbedder:
    """Records each batch; the first call waits for `release` (so others queue behind it)."""
    model_id, dim, has_image_tower = "test-gated:3", 3, False

    def __init__(self) -> None:
        self.batches: list[list[str]] = []
        self.started, self.release = threading.Event(), threading.Event()

    def embed_text(self, texts):
        self.batches.append(list(texts))
        self.started.set()
        assert self.release.wait(10)
        if any("bad" in t for t in texts):
            raise InvalidArgument("a bad text", field="texts")
        return np.asarray([[len(t), float(sum(map(ord, t))), 1.0] for t in texts], np.float32)


def expected(text: str) -> np.ndarray:
    return np.asarray([len(text), float(sum(map(ord, text))), 1.0], np.float32)


def run_concurrently(batcher: TextBatcher, embedder: GatedEmbedder, texts: list[str]):
    """texts[0] starts a model call; the others arrive while it runs."""
    results: dict[int, object] = {}

    def call(i: int) -> None:
        try:
            results[i] = batcher.embed(texts[i])
        except Exception as exc:  # noqa: BLE001 - checked by the test
            results[i] = exc

    first = threading.Thread(target=call, args=(0,))
    first.start()
    assert embedder.started.wait(10)
    rest = [threading.Thread(target=call, args=(i,)) for i in range(1, len(texts))]
    for t in rest:
        t.start()
    deadline = time.monotonic() + 10
    while len(batcher._queue) < len(rest) and time.monotonic() < deadline:
        time.sleep(0.005)
    embedder.release.set()
    for t in [first, *rest]:
        t.join(10)
    return [results[i] for i in range(len(texts))]


def test_texts_waiting_behind_a_model_call_go_in_one_batch():
    e = GatedEmbedder()
    b = TextBatcher(e)
    texts = ["find the bed"] + [f"find chair {i}" for i in range(7)] + ["find chair 3"]
    got = run_concurrently(b, e, texts)
    assert [len(x) for x in e.batches] == [1, 7]     # the repeated text is embedded once
    assert sorted(e.batches[1]) == sorted(set(texts[1:]))
    for text, vec in zip(texts, got):
        np.testing.assert_array_equal(vec, expected(text))


def test_a_bad_text_fails_only_its_caller():
    e = GatedEmbedder()
    b = TextBatcher(e)
    texts = ["find the bed", "find the sofa", "a bad text", "find the lamp"]
    got = run_concurrently(b, e, texts)
    assert isinstance(got[2], InvalidArgument)
    for i in (0, 1, 3):
        np.testing.assert_array_equal(got[i], expected(texts[i]))


def test_a_caller_alone_is_embedded_at_once():
    e = GatedEmbedder()
    e.release.set()
    b = TextBatcher(e)
    for text in ("one", "two"):
        np.testing.assert_array_equal(b.embed(text), expected(text))
    assert e.batches == [["one"], ["two"]] and b._queue == [] and not b._busy


def test_an_error_reaches_the_caller():
    e = GatedEmbedder()
    e.release.set()
    with pytest.raises(InvalidArgument, match="bad"):
        TextBatcher(e).embed("bad")
