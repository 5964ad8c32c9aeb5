"""The run's one text model on Ray (`ingest.fleet`): held by the driver, reached by the
workers' text verifiers through a model-less relay actor.

Kept apart from `ingest.fleet` and light to import: the relay actor's process imports this
module to unpickle its class, and `ingest.fleet` pulls the ingest stack's configuration
(scipy, Open3D) that the relay never needs, at Ray's start-up when both cores are busy.
"""
from __future__ import annotations

import asyncio
import time
import uuid
from typing import Any

from ingest.background import in_background


class TextRelay:
    """A Ray actor (asyncio, no model, no CPU reserved) between the workers' text verifiers and
    the driver, which holds the run's one text model: the driver starts loading it (MiniLM,
    seconds of imports) before Ray has even started, and embeds while the workers build."""

    def __init__(self) -> None:
        self._asks: asyncio.Queue = asyncio.Queue()
        self._answers: dict[int, asyncio.Future] = {}
        self._next = 0

    async def embed_text(self, texts: list[str]):
        key, self._next = self._next, self._next + 1
        self._answers[key] = asyncio.get_running_loop().create_future()
        await self._asks.put((key, texts))
        return await self._answers[key]

    async def asks(self) -> list[tuple[int, list[str]]]:
        """The texts waiting for the driver (at least one ask; blocks until there is one)."""
        batch = [await self._asks.get()]
        while not self._asks.empty():
            batch.append(self._asks.get_nowait())
        return batch

    async def answer(self, key: int, vectors) -> None:
        self._answers.pop(key).set_result(vectors)


class DriverTexts:
    """The driver's side of `TextRelay`: the model loads on a thread from construction (so
    beside `ray.init`); `serve` answers the asks that `pending` resolved to."""

    def __init__(self, spec: str) -> None:
        self.spec, self._threads = spec, None
        self.pending = None             # the relay's next `asks`, once it is started
        self._name = f"herodb-text-relay-{uuid.uuid4().hex}"
        # an interrupted run does not wait for the model at exit; a failed load is raised
        # where the driver embeds
        self._model = in_background(lambda: _load_embedder(spec), "text-model")

    def handle(self) -> RemoteTextEmbedder:
        """The workers' handle, usable before `start`: it finds the relay by name when its
        verifier first asks (after the worker's imports and fusion, seconds later)."""
        return RemoteTextEmbedder(self._name, self.spec)

    def start(self, ray) -> None:
        """Create the relay. Called after the first builds are submitted, so that they take the
        worker processes Ray prestarted and the relay's own process boots while they run."""
        # restarted if its process dies; a worker's call is then retried on the new one
        self._relay = ray.remote(TextRelay).options(
            name=self._name, num_cpus=0, max_restarts=-1, max_task_retries=-1).remote()
        self.pending = self._relay.asks.remote()

    def serve(self, ray) -> None:
        try:
            asks = ray.get(self.pending)
        except ray.exceptions.RayActorError:     # the relay restarted: its asks come again
            asks = []
        if asks and self._threads is None:
            # one text at a time, beside the workers: a second torch thread only spins against
            # them for the cores (5x the CPU per text on this 2-core machine)
            import torch
            self._threads = torch.get_num_threads()
            torch.set_num_threads(1)
        for key, texts in asks:
            self._relay.answer.remote(key, self._model.result().embed_text(texts))
        self.pending = self._relay.asks.remote()

    def close(self) -> None:
        if self._threads is not None:
            import torch
            torch.set_num_threads(self._threads)


def _load_embedder(spec: str):
    from herodb.embed import load_embedder      # on the loading thread: seconds of imports
    return load_embedder(spec)


class RemoteTextEmbedder:
    """A worker's handle on the run's `TextRelay` (text only). Texts embedded once in this
    worker process are answered from memory: every build asks for the verifier's prompts
    and mostly for labels an earlier house had (the model is fixed for the run)."""

    has_image_tower = False

    def __init__(self, relay_name: str, model_id: str) -> None:
        self.relay_name, self.model_id = relay_name, model_id
        self.wait_s = 0.0           # seconds this process spent waiting for the relay

    def embed_text(self, texts):
        import numpy as np
        texts = list(texts)
        if not texts:
            return self._ask([])        # the model's own empty answer (its width)
        known = _TEXT_VECTORS.setdefault(self.model_id, {})
        missing = list(dict.fromkeys(t for t in texts if t not in known))
        if missing:
            known.update(zip(missing, self._ask(missing)))
        return np.stack([known[t] for t in texts])

    def _ask(self, texts: list[str]):
        import numpy as np
        import ray
        t0 = time.perf_counter()
        try:
            return np.asarray(ray.get(_relay(ray, self.relay_name).embed_text.remote(texts)),
                              np.float32)
        finally:
            self.wait_s += time.perf_counter() - t0

    def embed_images(self, images):
        from herodb.errors import FailedPrecondition
        raise FailedPrecondition(f"{self.model_id} embeds text only")


_TEXT_VECTORS: dict[str, dict[str, Any]] = {}    # model id -> text -> vector, per worker process
_RELAYS: dict[str, Any] = {}                     # relay name -> actor handle, per worker process


def _relay(ray, name: str, wait_s: float = 30.0):
    """The relay actor called `name`. The driver creates it right after submitting the first
    builds, long before their verifiers ask; a lookup that comes first anyway waits for it."""
    deadline = time.monotonic() + wait_s
    while name not in _RELAYS:
        try:
            _RELAYS[name] = ray.get_actor(name)
        except ValueError:                   # not registered yet
            if time.monotonic() > deadline:
                raise
            time.sleep(0.05)
    return _RELAYS[name]
