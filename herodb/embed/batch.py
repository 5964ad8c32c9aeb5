"""Concurrent text embeddings of one embedder, run as batches.

Callers that miss the cache at the same time (a server's worker threads) would each run the
model on one text. Here the first caller runs the model on every text waiting at that moment;
texts arriving while it runs wait and go together in the next batch, led by the oldest of them.
Nobody waits for a timer: a caller alone is embedded at once, and a batch is as large as the
queue that built up behind the one before (at most `max_batch` texts). One model call runs at
a time per embedder, which leaves the cores to the model's own threads."""
from __future__ import annotations

import threading
import weakref
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from herodb.errors import FailedPrecondition


@dataclass(eq=False)
class _Wait:
    text: str
    ready: threading.Event = field(default_factory=threading.Event)
    vector: np.ndarray | None = None
    error: BaseException | None = None
    lead: bool = False                 # woken to run the next batch, not with a result


class TextBatcher:
    def __init__(self, embedder: Any, max_batch: int = 64) -> None:
        self.embedder, self.max_batch = embedder, max_batch
        self._lock = threading.Lock()
        self._queue: list[_Wait] = []   # not empty only while a batch runs
        self._busy = False
        self.batches = 0                # model calls made (for tests and benchmarks)

    def embed(self, text: str) -> np.ndarray:
        """The unit float32 vector of `text` (as `embedder.embed_text([text])[0]`)."""
        me = _Wait(text)
        with self._lock:
            self._queue.append(me)
            lead, self._busy = not self._busy, True
        if not lead:
            me.ready.wait()
            lead = me.lead
        if lead:
            self._run_batch()
        if me.error is not None:
            raise me.error
        assert me.vector is not None
        return me.vector

    def _run_batch(self) -> None:
        with self._lock:                # the leader's own wait is first in the queue
            batch, self._queue = self._queue[:self.max_batch], self._queue[self.max_batch:]
        try:
            self._embed(batch)
        finally:
            with self._lock:
                if self._queue:         # hand over: the oldest waiting caller leads next
                    self._queue[0].lead = True
                    self._queue[0].ready.set()
                else:
                    self._busy = False
            for w in batch:
                if w.vector is None and w.error is None:    # the model call was interrupted
                    w.error = FailedPrecondition("the text embedding was interrupted")
                w.lead = False
                w.ready.set()

    def _embed(self, batch: list[_Wait]) -> None:
        texts = list(dict.fromkeys(w.text for w in batch))      # each distinct text once
        self.batches += 1
        try:
            vectors = np.asarray(self.embedder.embed_text(texts), np.float32)
        except Exception as exc:  # noqa: BLE001 - raised in each caller's thread
            if len(texts) == 1:
                for w in batch:
                    w.error = exc
            else:   # one bad text must not fail the others: one by one
                for w in batch:
                    self._embed_one(w)
            return
        rows = dict(zip(texts, vectors))
        for w in batch:
            w.vector = rows[w.text].copy()      # not a view keeping the batch alive

    def _embed_one(self, w: _Wait) -> None:
        try:
            w.vector = np.asarray(self.embedder.embed_text([w.text])[0], np.float32)
        except Exception as exc:  # noqa: BLE001 - raised in the caller's thread
            w.error = exc


_BATCHERS: "weakref.WeakKeyDictionary[Any, TextBatcher]" = weakref.WeakKeyDictionary()
_BATCHERS_LOCK = threading.Lock()


def batcher_of(embedder: Any) -> TextBatcher:
    """The one batcher of `embedder` (per embedder object, so a re-registered model gets its
    own)."""
    with _BATCHERS_LOCK:
        if embedder not in _BATCHERS:
            _BATCHERS[embedder] = TextBatcher(embedder)
        return _BATCHERS[embedder]
